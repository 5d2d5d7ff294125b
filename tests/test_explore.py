"""granmix explore: URL state, the curve against the library, the server's endpoints."""

from __future__ import annotations

import csv
import io
import json
import math
import time

import urllib.error
import urllib.parse
import urllib.request

import numpy as np
import pytest

import granmix.theory
from granmix.cli._options import heating_from_options, mixture_from_options
from granmix.explore._curve import compute_curve
from granmix.explore._jobs import ExploreCase, Limits, dsmc_request
from granmix.explore._server import plotly_js_path, running
from granmix.explore import create_app
from granmix.explore._state import FieldError
from granmix.explore import State, build_point, parse_state, to_query
from granmix.figures._points import point_key
from granmix.runs import RunSize as DSMCSettings
from granmix.heating import ElasticBath, Tracer, WhiteNoise
from granmix.mixture import Mixture, close_packing
from granmix.theory import steady_state

ISSUE_QUERY = {"dim": "3", "mass": "1,3.6", "alpha": "0.85", "heating": "white-noise"}


def point(**query):
    return build_point(parse_state(query))


# ------------------------------------------------------------------ state
def test_issue_query_is_the_cli_point():
    p = point(**ISSUE_QUERY)
    cli = mixture_from_options(3, ("1,3.6",), (), (), ("0.85",), "boltzmann", None)
    np.testing.assert_array_equal(p.mixture.mass, cli.mass)
    np.testing.assert_array_equal(p.mixture.restitution, cli.restitution)
    assert p.heating == WhiteNoise(noise=1.0)
    assert p.axis == "alpha" and p.pair == (0, 1) and p.closure == "gaussian"


def test_pair_alphas_and_heating_species():
    p = point(mass="1,2,3", alpha11="0.7", alpha22="0.9", alpha12="0.8", alpha13="1",
              alpha23="1", alpha33="1", heating="elastic-bath",
              bath="3", x="alpha12")
    a = p.mixture.restitution
    assert (a[0, 0], a[1, 1], a[0, 1], a[1, 0]) == (0.7, 0.9, 0.8, 0.8)
    assert a[2, 2] == 1.0 and a[0, 2] == 1.0  # pairs not given are elastic, as on the CLI
    assert p.heating == ElasticBath(bath=2, temperature=1.0)  # 1-based in the URL
    assert point(heating="tracer", tracer="2", temperature="3").heating == Tracer(1, 3.0)


def test_default_axis_follows_the_alpha_given():
    assert point().axis == "alpha"
    assert point(alpha11="0.7", alpha22="0.9", alpha12="0.8").axis == "alpha12"
    assert point(mass="1", alpha11="0.7").axis == "alpha11"


def test_every_heating_of_the_command_line_is_offered():
    """Energy input m_i xi0^2 is white noise (eq:gamma); the Gaussian thermostat gives
    the free-cooling ratios; energy input without its values names the power control."""
    white = compute_curve(point(**ISSUE_QUERY)).temperature_ratio
    power = compute_curve(point(**{**ISSUE_QUERY, "heating": "energy-input",
                                   "power": "1,3.6"})).temperature_ratio
    assert power == pytest.approx(white, rel=1e-12)
    cooling = compute_curve(point(**{**ISSUE_QUERY, "heating": "free-cooling"}))
    thermostat = compute_curve(point(**{**ISSUE_QUERY, "heating": "gaussian-thermostat"}))
    assert thermostat.temperature_ratio == pytest.approx(cooling.temperature_ratio, rel=1e-10)
    with pytest.raises(FieldError) as info:
        build_point(parse_state({**ISSUE_QUERY, "heating": "energy-input"}))
    assert info.value.field == "power"


def test_packing_makes_density_a_composition():
    p = point(mass="1,2", number_density="1,3", packing="0.2", chi="bmcsl")
    assert float(p.mixture.packing) == pytest.approx(0.2, rel=1e-14)
    assert p.mixture.number_fraction.tolist() == pytest.approx([0.25, 0.75])


@pytest.mark.parametrize("query, field, words", [
    ({"mass": "1,x"}, "mass", "'x' is not a number"),
    ({"alpha": "1.5"}, "alpha", "[0, 1]"),
    ({"mass": "1,2", "diameter": "1"}, "diameter", "expected 2 values"),
    ({"dim": "two"}, "dim", "not an integer"),
    ({"heating": "tracer", "tracer": "3"}, "tracer", "1..2"),
    ({"heating": "boiling"}, "heating", "unknown mechanism"),
    ({"chi": "bmcsl", "dim": "2", "packing": "0.3"}, "chi", "3D"),
    ({"packing": "-1"}, "packing", "> 0"),
    ({"x": "colour"}, "x", "unknown axis"),
    ({"alpha11": "0.7", "alpha22": "0.9", "alpha12": "0.8", "x": "alpha"}, "x", "one pair"),
    ({"alpha": "0.9", "alpha12": "0.8"}, "alpha", "not both"),
    ({"closure": "nonsense"}, "closure", "unknown closure"),
    ({"ratio": "13"}, "ratio", "outside 1..2"),
    ({"noise": "0"}, "noise", "> 0"),
    ({"xmin": "0.5", "xmax": "0.2"}, "xmax", "larger than xmin"),
    ({"sauce": "1"}, "species", "unknown parameter"),
    ({"dim": "1" * 400}, "dim", "at most 1000000"),
    ({"dim": "9" * 5000}, "dim", "not an integer"),
])
def test_bad_values_name_their_control(query, field, words):
    with pytest.raises(FieldError) as info:
        compute_curve(build_point(parse_state(query)))
    assert info.value.field == field
    assert words in str(info.value)
    assert str(info.value).split(":")[0].split()[0] in (field, "sauce")


def test_every_bad_control_is_named_at_once():
    """Several bad values: each control gets its own message (the page marks them all,
    not only the first); one that depends on a bad one (the heating's species on the
    mixture) waits for it."""
    from granmix.explore._state import FieldErrors

    query = {"alpha": "1.5", "noise": "abc", "y": "zzz", "xmin": "x", "bath": "7",
             "heating": "elastic-bath"}
    with pytest.raises(FieldErrors) as info:
        build_point(parse_state(query))
    errors = info.value.errors
    assert list(errors) == ["alpha", "noise", "y", "xmin"]  # bath: after the mixture
    assert info.value.field == "alpha" and str(info.value) == errors["alpha"]
    for field, message in errors.items():
        assert message.split(":")[0] == field, message
    # the mixture good again: the bath species is checked against it
    with pytest.raises(FieldErrors) as info:
        build_point(parse_state({**query, "alpha": "0.9", "noise": "1"}))
    assert list(info.value.errors) == ["bath", "y", "xmin"]


@pytest.mark.parametrize("query", [
    {"packing": "1e308"},  # densities of 1e307: their sum overflowed (a warning, a 500)
    {"x": "packing"},  # dilute: the packing only sets the density scale, past 1 here
    {"x": "packing", "xmax": "5"},
])
def test_dilute_packing_is_a_density_scale(query):
    """With chi = 1 the packing fraction is a density scale: gamma does not depend
    on it, at 1e308 or along the packing axis past close packing, and nothing warns."""
    base = {"mass": "1,2", "alpha": "0.9", "heating": "white-noise"}
    ref = compute_curve(build_point(parse_state(base)))
    curve = compute_curve(build_point(parse_state({**base, **query})))
    assert curve.temperature_ratio == pytest.approx(ref.temperature_ratio, rel=1e-12)
    if "x" in query:
        assert max(curve.x) > close_packing(3)
        assert np.allclose(np.array(curve.y[0]), ref.temperature_ratio, rtol=1e-12)


def test_query_round_trip():
    query = {"dim": "2", "mass": "1,2,5", "diameter": "1,1,2", "alpha12": "0.8",
             "alpha11": "0.7", "heating": "tracer", "tracer": "2", "x": "number-fraction",
             "y": "each", "chi": "jenkins-mancini", "packing": "0.1"}
    state = parse_state(query)
    again = parse_state(to_query(state))
    assert again == state
    assert to_query(State())["mass"] == "1,1"


def test_closure_list_follows_the_theory(monkeypatch):
    assert point().solver_options == {}
    monkeypatch.setattr(granmix.theory, "CLOSURES", ("gaussian", "sonine"), raising=False)
    p = point(closure="sonine")
    assert p.solver_options == {"closure": "sonine"}


# ------------------------------------------------------------------ curve
def test_current_point_is_granmix_ratio():
    curve = compute_curve(point(**ISSUE_QUERY))
    mixture = mixture_from_options(3, ("1 3.6",), (), (), ("0.85",), "boltzmann", None)
    heating = heating_from_options("white-noise", 1.0, 1.0, 2, 1, 2)
    assert curve.temperature_ratio == steady_state(mixture, heating).temperature_ratio
    assert f"{curve.temperature_ratio:.6g}" == "0.700665"  # README's granmix ratio output
    assert len(curve.x) >= 200 and curve.point_x == 0.85


def test_curve_passes_through_the_point_and_matches_single_solves():
    # the batch along alpha against single-point solves at a few abscissae
    curve = compute_curve(point(mass="1,3.6", alpha="0.85", x="alpha"))
    x = np.array(curve.x)
    y = np.array(curve.y[0])
    for k in (10, 100, 170):
        one = Mixture.create([1, 3.6], restitution=x[k])
        assert y[k] == pytest.approx(steady_state(one, WhiteNoise()).temperature_ratio,
                                     rel=1e-12)
    assert np.isnan(y[-1])  # alpha = 1 under white noise: no steady state, left out
    assert curve.curve_failures == 1
    assert np.interp(0.85, x, y) == pytest.approx(curve.point_y[0], rel=1e-4)


def test_mass_ratio_axis_tracer_closed_form():
    # tracer limit: gamma = (1 + a12)/(2 + (m2/m1)(1 - a12)), independent of alpha11, alpha22
    curve = compute_curve(point(mass="1,2", alpha="0.6", heating="tracer", x="mass-ratio"))
    x, y = np.array(curve.x), np.array(curve.y[0])
    assert curve.log_x and x[0] <= 0.1 and x[-1] >= 10
    np.testing.assert_allclose(y, 1.6 / (2 + x * 0.4), rtol=1e-10)


def test_each_temperature_over_mixture_temperature():
    curve = compute_curve(point(mass="1,2,4", number_density="1,2,1", alpha="0.8", y="each",
                                x="number-fraction"), points=25)
    assert curve.series == ["T1/T", "T2/T", "T3/T"]
    y = np.array(curve.y)
    x1 = np.array(curve.x)
    # T = sum x_i T_i: the number-weighted mean of T_i/T is 1 at every point
    others = (1 - x1) / 3.0
    weights = np.stack([x1, 2 * others, others])
    np.testing.assert_allclose(np.sum(weights * y, axis=0), 1.0, rtol=1e-9)


def test_packing_axis_stops_at_close_packing():
    curve = compute_curve(point(mass="1,2", chi="bmcsl", packing="0.2", x="packing"))
    assert max(curve.x) < math.pi / (3 * math.sqrt(2))
    assert curve.point_x == pytest.approx(0.2)
    with pytest.raises(FieldError) as info:
        compute_curve(point(mass="1,2", chi="bmcsl", packing="0.2", x="packing", xmax="0.8"))
    assert info.value.field == "xmax"


# ------------------------------------------------------------------ server
class Reply:
    def __init__(self, status, headers, content):
        self.status_code, self.headers, self.content = status, headers, content

    @property
    def text(self):
        return self.content.decode()

    def json(self):
        return json.loads(self.content)


class Client:
    """A few HTTP calls against the real server (uvicorn on a free local port)."""

    def __init__(self, url):
        self.url = url.rstrip("/")

    def request(self, method, path, params=None):
        url = self.url + path + ("?" + urllib.parse.urlencode(params) if params else "")
        req = urllib.request.Request(url, method=method)
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return Reply(r.status, {k.lower(): v for k, v in r.headers.items()}, r.read())
        except urllib.error.HTTPError as exc:
            with exc:
                return Reply(exc.code, {k.lower(): v for k, v in exc.headers.items()},
                             exc.read())

    def get(self, path, params=None):
        return self.request("GET", path, params)

    def post(self, path, params=None):
        return self.request("POST", path, params)

    def delete(self, path, params=None):
        return self.request("DELETE", path, params)


@pytest.fixture
def client(tmp_path):
    with running(create_app(cache_dir=tmp_path / "dsmc")) as url:
        yield Client(url)


def test_page_and_assets_are_local(client):
    page = client.get("/")
    assert page.status_code == 200 and 'id="temperature-ratio"' in page.text
    assert "http" not in page.text.replace("http-equiv", "")  # nothing from the network
    for path in ("/static/app.js", "/static/style.css"):
        reply = client.get(path)
        assert reply.status_code == 200 and "http://" not in reply.text
    assert client.get("/vendor/plotly.min.js").content == plotly_js_path().read_bytes()


def test_curve_endpoint(client):
    reply = client.get("/api/curve", params=ISSUE_QUERY)
    body = reply.json()
    assert reply.status_code == 200 and body["ok"]
    assert f"{body['curve']['temperature_ratio']:.6g}" == "0.700665"
    assert body["query"]["mass"] == "1,3.6"
    bad = client.get("/api/curve?mass=1,3.6&alpha=1.5")
    assert bad.status_code == 422
    assert list(bad.json()["errors"]) == ["alpha"]
    assert "Traceback" not in bad.text
    both = client.get("/api/curve?mass=1,3.6&alpha=1.5&xmax=abc")
    assert both.status_code == 422 and list(both.json()["errors"]) == ["alpha", "xmax"]


def test_no_steady_state_is_said(client):
    body = client.get("/api/curve?mass=1,2&alpha=1").json()
    assert body["ok"] and body["curve"]["success"] is False
    assert body["curve"]["temperature_ratio"] is None  # never a plausible number
    assert "no steady state" in body["curve"]["message"]


def test_csv_export(client):
    reply = client.get("/api/curve.csv", params={**ISSUE_QUERY, "x": "mass-ratio"})
    assert reply.status_code == 200 and "attachment" in reply.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(reply.text)))
    assert rows[0] == ["mass-ratio", "T1/T2"]
    values = {float(r[0]): float(r[1]) for r in rows[1:]}
    assert len(values) >= 200
    curve = compute_curve(point(**ISSUE_QUERY, x="mass-ratio"))
    assert values[curve.x[37]] == curve.y[0][37]
    assert client.get("/api/curve.csv?dim=0").status_code == 422


def test_options(client):
    body = client.get("/api/options").json()
    assert body["closures"] == list(getattr(granmix.theory, "CLOSURES", ("gaussian",)))
    assert "tracer" in body["heatings"] and "mass-ratio" in body["axes"]


# ------------------------------------------------------------------ DSMC
def test_dsmc_request_limits():
    p = point(**ISSUE_QUERY)
    small = Limits(max_particles=1000, max_collisions=1e4)
    for query, field in (({"particles": "5000"}, "particles"),
                         ({"particles": "1000", "collisions": "50"}, "collisions"),
                         ({"particles": "50"}, "particles"), ({"seed": "-1"}, "seed"),
                         ({"collisions": "0"}, "collisions")):
        with pytest.raises(FieldError) as info:
            dsmc_request(p, {"particles": "500", "collisions": "10", **query}, small)
        assert info.value.field == field
    with pytest.raises(FieldError) as info:
        dsmc_request(point(heating="tracer"), {}, small)
    assert info.value.field == "heating"
    with pytest.raises(FieldError) as info:
        dsmc_request(point(dim="1"), {}, small)
    assert info.value.field == "dsmc"


def test_dsmc_key_is_the_point_caches_key():
    p = point(**ISSUE_QUERY)
    case, settings, seed = dsmc_request(p, {"particles": "500", "collisions": "10"}, Limits())
    assert settings == DSMCSettings(particles=500, collisions=10.0)
    key = point_key(case, settings, seed)
    assert key == point_key(ExploreCase(p.mixture, p.heating), settings, seed)
    other, _, _ = dsmc_request(point(**{**ISSUE_QUERY, "alpha": "0.8"}), {}, Limits())
    assert point_key(other, settings, seed) != key
    assert point_key(case, settings, seed + 1) != key


def _wait(client, job, seconds=900):
    # long only where the numba kernels are compiled for the first time (a cold cache)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        state = client.get(f"/api/dsmc/{job}").json()
        if state["state"] not in ("queued", "running"):
            return state
        time.sleep(0.1)
    raise AssertionError("DSMC job did not finish")


def test_dsmc_job_runs_caches_and_one_per_page(client, tmp_path):
    query = {**ISSUE_QUERY, "page": "p1", "particles": "300", "collisions": "8", "seed": "3"}
    started = client.post("/api/dsmc", params=query)
    assert started.status_code == 202
    busy = client.post("/api/dsmc", params=query)
    assert busy.status_code == 409 and "already runs" in busy.json()["errors"]["dsmc"]
    done = _wait(client, started.json()["id"])
    assert done["state"] == "done", done
    assert done["cached"] is False
    gamma, err = done["temperature_ratio"], done["temperature_ratio_err"]
    assert err > 0 and done["z"] == pytest.approx((gamma - done["theory"]) / err)
    assert abs(done["z"]) < 6  # a short run, but the theory at the 1 % level
    assert len(list((tmp_path / "dsmc").rglob("*.json"))) == 1
    again = client.post("/api/dsmc", params=query).json()
    assert again["state"] == "done" and again["cached"] is True
    assert again["temperature_ratio"] == gamma
    refused = client.post("/api/dsmc", params={**query, "particles": "10000000"})
    assert refused.status_code == 422 and "particles" in refused.json()["errors"]


def test_dsmc_cancel(client, tmp_path):
    query = {**ISSUE_QUERY, "page": "p2", "particles": "20000", "collisions": "4000"}
    job = client.post("/api/dsmc", params=query).json()["id"]
    time.sleep(0.3)
    assert client.delete(f"/api/dsmc/{job}").status_code == 200
    state = _wait(client, job, 30)
    assert state["state"] == "cancelled"
    assert not list((tmp_path / "dsmc").rglob("*.json"))  # nothing cached
    assert client.get("/api/dsmc/nope").status_code == 404


# ------------------------------------------------------------------ command line
def test_cli_bad_options_exit_2(capsys):
    from granmix.cli import main

    for args, name in ((["--port", "70000"], "port"), (["--max-particles", "3"],
                                                        "max-particles")):
        with pytest.raises(SystemExit) as info:
            main(["explore", "--no-browser", *args])
        assert info.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"Error: {name}:") and "\n" not in err


def test_cli_port_in_use_is_one_line(capsys):
    from granmix.cli import main
    from granmix.explore._server import bind

    sock = bind("127.0.0.1", 0)
    try:
        with pytest.raises(SystemExit) as info:
            main(["explore", "--no-browser", "--port", str(sock.getsockname()[1])])
    finally:
        sock.close()
    assert info.value.code == 2
    assert capsys.readouterr().err.startswith("Error: port: cannot listen on 127.0.0.1:")


def test_simulate_reports_progress_to_a_callable():
    from granmix.dsmc import simulate

    seen = []
    mix = Mixture.create([1.0, 2.0], restitution=0.8)
    res = simulate(mix, WhiteNoise(), particles=200, collisions=6, burn_in=2, seed=4,
                   progress=seen.append)
    assert seen[0] == 0.0 and seen[-1] == 1.0 and seen == sorted(seen) and len(seen) >= 3
    again = simulate(mix, WhiteNoise(), particles=200, collisions=6, burn_in=2, seed=4)
    assert again.temperature_ratio == res.temperature_ratio  # reporting changes nothing

    class Stop(Exception):
        pass

    def stop(fraction):
        if fraction > 0:
            raise Stop
    with pytest.raises(Stop):
        simulate(mix, WhiteNoise(), particles=200, collisions=6, burn_in=2, seed=4,
                 progress=stop)


def test_cli_serves_prints_its_url_and_stops_on_ctrl_c(tmp_path):
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "granmix", "explore", "--no-browser",
                             "--cache", str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("granmix explore: http://127.0.0.1:")
        url = line.split()[2]
        body = Client(url).get("/api/curve", {"mass": "1,3.6", "alpha": "0.85"}).json()
        assert f"{body['curve']['temperature_ratio']:.6g}" == "0.700665"
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == 0 and "Traceback" not in err


def test_checks_wait_for_the_servers_slot_and_cancel_while_queued():
    from granmix.explore._jobs import Jobs

    jobs = Jobs(None, Limits())
    with jobs._run_lock:  # another page's check holds the server's one DSMC slot
        job = jobs.start("p", point(**ISSUE_QUERY), {"particles": "200", "collisions": "2"})
        time.sleep(0.05)
        assert job.state == "queued"
        jobs.cancel(job.id)
        assert job.state == "cancelled" and not job.active
    time.sleep(0.1)
    assert job.state == "cancelled" and job.record is None
    # the page may start another check once its first is no longer active
    with jobs._run_lock:
        second = jobs.start("p", point(**ISSUE_QUERY), {"particles": "200", "collisions": "2"})
        jobs.cancel(second.id)
