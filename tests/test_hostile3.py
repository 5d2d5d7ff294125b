"""Hostile inputs and faults, round 3: the Python API, signals of sweeps and
reproductions, the explorer.

What the first two modules did not try: values of every Python and numpy kind
(numpy scalars, 0-d arrays, bools, complex, Fraction, Decimal, text, None, masked
arrays, ragged lists, integers beyond the float range) through every public
builder and solver, and SIGTERM/SIGINT of ``granmix sweep`` and ``granmix
reproduce`` mid-run, then a resume.  A bad value is a :class:`ParameterError`
naming its parameter in one line; never a TypeError, a ValueError of numpy's, a
ZeroDivisionError from a compiled kernel or a RuntimeWarning.
"""

from __future__ import annotations

import warnings
from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest

from granmix import (ElasticBath, EnergyInput, FreeCooling, GaussianThermostat, Mixture, Tracer,
                     WhiteNoise, heating_from_name)
from granmix.errors import ParameterError
from granmix.theory import (collision_frequency, collisional_loss, cooling_rates, relax,
                            steady_state, temperature_rates)

M = Mixture.binary(2.0, restitution=0.9)


def refused(param, call):
    """``call()`` raises a ParameterError for ``param`` in one line, and warns nothing."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ParameterError) as info:
            call()
    assert info.value.param == param, str(info.value)
    assert "\n" not in str(info.value)


#: values numpy reads as a float by a guess, and the words of the refusal
NOT_NUMBERS = [(True, "truth value"), (np.bool_(False), "truth value"), ("2", "text"),
               (b"2", "text"), (2 + 1j, "complex"), (np.complex128(2), "complex"),
               (object(), "not a number"), ({"a": 1}, "not a number"),
               (np.ma.masked_array([1.0, 2.0], mask=[0, 1]), "masked"),
               (np.array(["1", "2"]), "text"), (10**400, "floating-point range")]

#: (parameter the error names, builder given the hostile value)
BUILDERS = [
    ("mass", lambda v: Mixture.create([1.0, v], restitution=0.9)),
    ("diameter", lambda v: Mixture.create([1.0, 2.0], [1.0, v], restitution=0.9)),
    ("number_density", lambda v: Mixture.create([1.0, 2.0], None, [1.0, v], restitution=0.9)),
    ("alpha", lambda v: Mixture.create([1.0, 2.0], restitution=v)),
    ("alpha", lambda v: Mixture.create([1.0, 2.0], restitution={"*": 0.9, "12": v})),
    ("alpha12", lambda v: Mixture.binary(2.0, alpha11=0.9, alpha22=0.9, alpha12=v)),
    ("mass_ratio", lambda v: Mixture.binary(v, restitution=0.9)),
    ("packing", lambda v: Mixture.create([1.0, 2.0], restitution=0.9, packing=v,
                                         correlation="bmcsl")),
    ("chi", lambda v: Mixture.create([1.0, 2.0], restitution=0.9,
                                     correlation=[[1.0, v], [v, 1.0]])),
    ("noise", lambda v: WhiteNoise(v)),
    ("temperature", lambda v: FreeCooling(v)),
    ("temperature", lambda v: GaussianThermostat(v)),
    ("temperature", lambda v: ElasticBath(temperature=v)),
    ("temperature", lambda v: Tracer(temperature=v)),
    ("power", lambda v: EnergyInput([1.0, v])),
    ("noise", lambda v: heating_from_name("white-noise", noise=v)),
    ("initial_temperatures", lambda v: relax(M, WhiteNoise(), [1.0, v], duration=1.0)),
    ("temperatures", lambda v: collisional_loss(M, [1.0, v])),
    ("xtol", lambda v: steady_state(M, WhiteNoise(), xtol=v)),
]


@pytest.mark.parametrize("param,build", BUILDERS, ids=[f"{p}-{i}" for i, (p, _) in
                                                       enumerate(BUILDERS)])
@pytest.mark.parametrize("value,words", NOT_NUMBERS,
                         ids=[type(v).__name__ for v, _ in NOT_NUMBERS])
def test_values_that_are_no_numbers_are_refused(param, build, value, words):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ParameterError) as info:
            build(value)
    assert info.value.param == param, str(info.value)
    assert "\n" not in str(info.value)
    # a mapping given as the whole restitution is read as pair labels, and refused so
    assert words in info.value.reason or isinstance(value, dict), str(info.value)


#: numbers of other kinds read as the float they are: the same answer as the float
NUMBERS = [np.float32(2.0), np.array(2.0), Fraction(2, 1), Decimal("2"), np.int8(2), 2,
           np.float64(2.0)]


@pytest.mark.parametrize("value", NUMBERS, ids=[type(v).__name__ for v in NUMBERS])
def test_numbers_of_every_kind_give_the_float_answer(value):
    expect = steady_state(Mixture.create([1.0, 2.0], restitution=0.9), WhiteNoise(2.0))
    got = [steady_state(Mixture.create([1.0, value], restitution=0.9), WhiteNoise(2.0)),
           steady_state(Mixture.binary(value, restitution=0.9), WhiteNoise(value)),
           steady_state(Mixture.create([1.0, 2.0], restitution=0.9), WhiteNoise(value))]
    for res in got:
        assert res.success
        np.testing.assert_array_equal(res.temperatures, expect.temperatures)


#: (parameter named, call) for shapes, types and structures no builder can read
SHAPES = [
    ("mass", lambda: Mixture.create([1.0, [2.0, 3.0]], restitution=0.9)),
    ("mass", lambda: Mixture.create([], restitution=0.9)),
    ("mass", lambda: Mixture.create(np.ones((2, 0)), restitution=0.9)),
    ("diameter", lambda: Mixture.create([1.0, 2.0], [1.0, [2.0]], restitution=0.9)),
    ("chi", lambda: Mixture.create([1.0, 2.0], restitution=0.9, correlation=["bmcsl"])),
    ("chi", lambda: Mixture.create(np.ones((3, 2)), restitution=0.9,
                                   correlation=np.ones((4, 2, 2)))),
    ("mass_ratio", lambda: Mixture.binary([2.0, 3.0], diameter_ratio=[1.0, 2.0, 3.0])),
    ("alpha", lambda: Mixture.create([1.0, 2.0], restitution={"*": "abc"})),
    ("alpha", lambda: Mixture.create([1.0, 2.0], restitution={"*": 0.9, "12": np.nan})),
    ("mass", lambda: Mixture(mass="ab", diameter=[1.0, 1.0], number_density=[1.0, 1.0],
                             restitution=np.eye(2))),
    ("diameter", lambda: M.replace(mass=np.ones(3))),
    ("dim", lambda: M.replace(dim=True)),
    ("dim", lambda: Mixture.create([1.0, 2.0], dim=np.ma.masked_array([1, 2], mask=[0, 1]))),
    ("foo", lambda: M.replace(foo=1)),
    ("index", lambda: Mixture.binary([2.0, 3.0], restitution=0.9).point(5)),
    ("index", lambda: M.point(0)),
    ("index", lambda: Mixture.binary([2.0, 3.0], restitution=0.9).point(slice(None))),
    ("power", lambda: EnergyInput([[1.0, 2.0], [1.0, 2.0]])),
    ("power", lambda: steady_state(M, EnergyInput(lambda T: np.ones(3)))),
    ("power", lambda: steady_state(M, EnergyInput(lambda T: "x"))),
    ("heating", lambda: heating_from_name(["white-noise"])),
    ("closure", lambda: steady_state(M, WhiteNoise(), closure=["sonine"])),
    ("method", lambda: steady_state(M, WhiteNoise(), method=["hybrid"])),
    ("xtol", lambda: steady_state(M, WhiteNoise(), xtol=-1.0)),
    ("xtol", lambda: steady_state(M, WhiteNoise(), xtol=np.nan)),
    ("mixture", lambda: steady_state({"mass": [1, 2]}, WhiteNoise())),
    ("mixture", lambda: relax(None, WhiteNoise(), [1.0, 1.0])),
    ("temperatures", lambda: temperature_rates(M, WhiteNoise(), [-1.0, 1.0])),
    ("temperatures", lambda: cooling_rates(M, [1.0])),
    ("temperatures", lambda: collision_frequency(M, [-1.0, 1.0])),
]


@pytest.mark.parametrize("param,call", SHAPES, ids=[f"{p}-{i}" for i, (p, _) in
                                                    enumerate(SHAPES)])
def test_unreadable_structures_are_refused_by_name(param, call):
    refused(param, call)


#: results near the float range and the compiled kernels' edges: an answer or a
#: failure with its reason, never an exception or a RuntimeWarning
EDGES = [
    lambda: steady_state(Mixture.binary(1e300, restitution=0.9), WhiteNoise(), closure="sonine"),
    lambda: steady_state(Mixture.binary(1e300, restitution=0.9), Tracer(), closure="sonine-full"),
    lambda: steady_state(Mixture.create([1.0, 2.0], [1e308, 1.0], restitution=0.9), WhiteNoise()),
    lambda: steady_state(M, FreeCooling(1e308)),
    lambda: steady_state(M, Tracer(temperature=1e308)),
    lambda: steady_state(M, FreeCooling(2**70)),
    lambda: steady_state(Mixture.create([1.0, 2.0, 4.0], restitution=0.8),
                         EnergyInput([1.0, 1.0, 1.0])),
    lambda: steady_state(Mixture.create(np.arange(1.0, 7.0), restitution=0.85),
                         EnergyInput(np.ones(6)), closure="sonine-a3"),
]


@pytest.mark.parametrize("call", EDGES, ids=[str(i) for i in range(len(EDGES))])
def test_edges_are_an_answer_or_a_reason(call):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = call()
        res.to_dict(), res.to_xarray(), res.to_dataframe(), res.mixture_temperature
    if res.success:
        assert np.all(np.isfinite(res.temperatures)) and np.all(res.temperatures > 0)
    else:
        assert np.isnan(res.temperature_ratio) and res.message


def test_packing_near_the_float_maximum_is_refused_without_a_warning():
    refused("packing", lambda: Mixture.create([1.0, 2.0], restitution=0.9, packing=1e308,
                                              correlation="bmcsl"))


def test_mixture_temperature_near_the_float_maximum():
    # FreeCooling's temperature is the mixture temperature by definition
    res = steady_state(M, FreeCooling(1e308))
    assert res.success and res.mixture_temperature == pytest.approx(1e308, rel=1e-12)
    assert steady_state(M, FreeCooling(1.0)).mixture_temperature == pytest.approx(1.0,
                                                                                   rel=1e-14)


def test_energy_input_of_many_species_is_sized_by_the_mixture():
    # three species under constant inputs: the hybrid solver took the input as two
    mix = Mixture.create([1.0, 2.0, 4.0], restitution=0.8)
    res = steady_state(mix, EnergyInput([1.0, 2.0, 3.0]))
    assert res.success
    np.testing.assert_allclose(collisional_loss(mix, res.temperatures), [1.0, 2.0, 3.0],
                               rtol=1e-8)


def test_relax_far_from_the_steady_state_is_bounded():
    # T1 = 1e-300 next to T2 = 1: the rates of ln T1 are 1e300, the integration would
    # step for ever; it gives up after MAX_EVALUATIONS with the reason
    import time

    from granmix.theory import _transient

    start = time.monotonic()
    old, _transient.MAX_EVALUATIONS = _transient.MAX_EVALUATIONS, 2000
    try:
        res = relax(M, WhiteNoise(), [1e-300, 1.0], duration=1.0)
    finally:
        _transient.MAX_EVALUATIONS = old
    assert not res.success and "more than 2000 evaluations" in res.message
    assert res.temperatures.shape == (0, 2) and time.monotonic() - start < 30
    ok = relax(M, WhiteNoise(), [1.0, 1.0], duration=1.0)
    assert ok.success and ok.nfev < 2000


@pytest.mark.parametrize("closure", ["gaussian", "sonine-full"])
@pytest.mark.parametrize("heating", [FreeCooling(1e-250), ElasticBath(temperature=1e-250),
                                     FreeCooling(1e250)], ids=["cold", "cold-bath", "hot"])
def test_relax_whose_rates_leave_the_floats_says_so(heating, closure):
    """At temperatures of 1e-250 every rate, ~ nu T ~ T^(3/2), underflowed to 0: the
    three-species free-cooling "transient" stayed at its start, gamma = 1 with success
    (0.912 at any other scale), and the elastic bath's at 2 (0.627).  It is now no
    integration, with the reason; at 1e250 the rates overflow alike."""
    mix = Mixture.create([1.0, 2.0, 3.0], restitution=0.85)
    scale = heating.temperature
    res = relax(mix, heating, [2.0 * scale] * 3, closure=closure)
    assert not res.success and res.message.startswith("not integrated: the energy rates")
    assert res.temperatures.shape == (0, 3)
    ok = relax(mix, type(heating)(temperature=1.0), [2.0, 2.0, 2.0], closure=closure)
    assert ok.success


@pytest.mark.parametrize("kw,param", [({"duration": -1.0}, "duration"),
                                      ({"duration": np.inf}, "duration"),
                                      ({"times": []}, "times"), ({"times": [0.0, np.nan]}, "times"),
                                      ({"method": "Newton"}, "method"), ({"rtol": -1.0}, "rtol"),
                                      ({"atol": "x"}, "atol"),
                                      ({"closure": "sonine", "initial_a2": ["a", "b"]},
                                       "initial_a2")])
def test_relax_options_are_checked(kw, param):
    refused(param, lambda: relax(M, WhiteNoise(), [1.0, 1.0], **kw))


def test_relax_of_one_species():
    res = relax(Mixture.create([1.0], restitution=0.9), WhiteNoise(), [1.0], duration=1.0)
    assert res.success and np.all(res.temperature_ratio == 1.0)


# ------------------------------------------------------- signals mid-run
def test_a_signal_inside_numba_callbacks_is_delivered_again(monkeypatch):
    # numba calls back into Python (to unpickle constants) from compiled code; an
    # exception raised there by a signal handler became a SystemError traceback
    import signal
    import time
    from types import SimpleNamespace

    from granmix import _procs

    old = signal.getsignal(signal.SIGTERM)
    try:
        _procs.interrupt_on_signals()
        inside = SimpleNamespace(f_code=SimpleNamespace(
            co_filename=f"/site-packages/numba/core/serialize.py"))
        assert _procs._interrupt(signal.SIGTERM, inside) is None  # deferred, not raised
        with pytest.raises(_procs.Terminated):
            for _ in range(500):
                time.sleep(0.01)  # the signal comes again, here, outside numba
    finally:
        signal.signal(signal.SIGTERM, old)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    with pytest.raises(KeyboardInterrupt):
        _procs._interrupt(signal.SIGINT, None)


SIGNAL_SPEC = """title = "signals"
[mixture]
alpha = 0.9
[axes]
mass_ratio = [1.0, 2.0, 3.0, 4.0]
[compute]
theory = true
dsmc = {particles = 2000, collisions = 20, seed = 5}
"""
TIMING = ("wall_seconds", "collisions_per_second")


def _granmix(args, cwd, signum=None, ready=None):
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-m", "granmix", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    if signum is not None:
        deadline = time.monotonic() + 300
        while proc.poll() is None and not ready() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before the signal"
        proc.send_signal(signum)
    _, err = proc.communicate(timeout=600)
    return proc.returncode, err.decode()


def _without_timings(folder):
    import csv

    import xarray as xr

    with open(folder / "r.csv", newline="") as fh:
        rows = [{k: v for k, v in row.items() if not k.endswith(TIMING)}
                for row in csv.DictReader(fh)]
    with xr.open_dataset(folder / "r.nc", engine="h5netcdf") as ds:
        data = ds.load()
    return rows, data.drop_vars([v for v in data.variables if str(v).endswith(TIMING)])


def _signal_status(signum):
    import signal

    return 128 + signal.SIGTERM if signum == signal.SIGTERM else 130


def _sweep_signal(tmp_path, signum):
    ref, run = tmp_path / "ref", tmp_path / "run"
    args = ["sweep", "s.toml", "--out", "r.nc", "--csv", "-q", "--workers", "1"]
    for folder in (ref, run):
        folder.mkdir()
        (folder / "s.toml").write_text(SIGNAL_SPEC)
    assert _granmix(args, ref)[0] == 0
    code, err = _granmix(args, run, signum,
                         lambda: any((run / "r.nc.points").glob("dsmc-*.json")))
    assert code == _signal_status(signum), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "run the same command again to resume" in err
    assert not (run / "r.nc").exists() and not (run / "r.csv").exists()
    assert not [p for p in run.rglob("*") if ".tmp" in p.name]
    kept = list((run / "r.nc.points").glob("dsmc-*.json"))
    assert kept, "the store lost the finished points"
    code, err = _granmix(args, run)
    assert code == 0, err
    rows, data = _without_timings(run)
    rows_ref, data_ref = _without_timings(ref)
    assert rows == rows_ref and data.identical(data_ref)


def test_sweep_sigterm_mid_run_resumes_to_the_same_results(tmp_path):
    import signal

    _sweep_signal(tmp_path, signal.SIGTERM)


@pytest.mark.slow
def test_sweep_sigint_mid_run_resumes_to_the_same_results(tmp_path):
    import signal

    _sweep_signal(tmp_path, signal.SIGINT)


@pytest.mark.slow
@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT"])
def test_reproduce_signal_mid_run_resumes_to_the_same_figures(tmp_path, signame):
    # --quick: theory everywhere and three tiny DSMC points, the smallest reproduction;
    # report.md says how many points came from the cache and how long each step took,
    # every figure (PNG, PDF, CSV) is the same bytes
    import signal

    signum = getattr(signal, signame)
    ref, run = tmp_path / "ref", tmp_path / "run"
    args = ["reproduce", "--quick", "--out", "out", "--cache", "cache", "--workers", "1",
            "--no-progress"]
    for folder in (ref, run):
        folder.mkdir()
    assert _granmix(args, ref)[0] == 0
    code, err = _granmix(args, run, signum, lambda: any((run / "cache").rglob("*.json")))
    assert code == _signal_status(signum), err
    assert "Traceback" not in err and err.strip().splitlines()[-1] in (
        "Terminated (SIGTERM).", "Aborted.")
    assert not [p for p in run.rglob("*") if ".tmp" in p.name]
    assert not (run / "out" / "report.md").exists()
    code, err = _granmix(args, run)
    assert code == 0, err
    figures = sorted(p.relative_to(ref) for p in (ref / "out").rglob("*")
                     if p.is_file() and p.name != "report.md")
    assert figures
    for name in figures:
        assert (run / name).read_bytes() == (ref / name).read_bytes(), name


# ---------------------------------------------------------------- engines
#: (parameter named, call): the engines compute in the units given, so that speeds
#: beyond 1e+-50 overflow their moments (a warning) or underflow their step (a
#: ZeroDivisionError, or a run that never ends for T = 1e308)
ENGINES = [
    ("noise", lambda sim: sim(M, WhiteNoise(1e-300))),
    ("noise", lambda sim: sim(M, WhiteNoise(1e300))),
    ("temperature", lambda sim: sim(M, FreeCooling(1e300))),
    ("initial_temperatures", lambda sim: sim(M, WhiteNoise(), initial_temperatures=[1e308, 1e308])),
    ("initial_temperatures", lambda sim: sim(M, WhiteNoise(), initial_temperatures=["1", "1"])),
    ("initial_temperatures", lambda sim: sim(M, WhiteNoise(), initial_temperatures=[True, 1.0])),
    # temperatures whose series' variances overflow (T2 = 1.7e300 at m2/m1 = 1e300)
    ("noise", lambda sim: sim(Mixture.binary(1e300, restitution=0.9), WhiteNoise())),
    # a mass ratio at which the theory finds no steady state: the engine starts at
    # T_i = 1, so v2^2 = 1e150 (DSMC ran, with T1/T2 = 2.06 where the theory gives
    # 7.8e98 at m2/m1 = 1e-100)
    ("mass", lambda sim: sim(Mixture.binary(1e-150, restitution=0.9), FreeCooling())),
    ("mass", lambda sim: sim(Mixture.binary(1e-320, restitution=0.9), FreeCooling())),
    # collision rates that overflow: the DSMC run never ended
    ("diameter", lambda sim: sim(Mixture.create([1.0, 2.0], [1e300, 1.0], restitution=0.9),
                                 WhiteNoise())),
]


@pytest.mark.parametrize("engine", ["dsmc", "md"])
@pytest.mark.parametrize("param,call", ENGINES, ids=[f"{p}-{i}" for i, (p, _) in
                                                     enumerate(ENGINES)])
def test_engine_runs_outside_the_float_range_are_refused(engine, param, call):
    import functools

    from granmix.dsmc import simulate as dsmc
    from granmix.md import simulate as md

    if engine == "md":
        mix = Mixture.create([1.0, 2.0], restitution=0.9, packing=0.1, correlation="bmcsl")

        def sim(given, heating, **kw):
            return md(mix if given is M else given, heating, particles=200, collisions=4,
                      burn_in=1, **kw)
    else:
        sim = functools.partial(dsmc, particles=200, collisions=4, burn_in=1)
    refused(param, lambda: call(sim))


def test_engine_speed_range_keeps_ordinary_runs():
    from granmix.dsmc import simulate

    loud = simulate(M, WhiteNoise(1e100), particles=200, collisions=4, burn_in=1, seed=2)
    base = simulate(M, WhiteNoise(1.0), particles=200, collisions=4, burn_in=1, seed=2)
    assert loud.temperature_ratio == pytest.approx(base.temperature_ratio, rel=1e-10)


def test_checkpoint_that_is_no_path_is_refused():
    from granmix.dsmc import simulate

    refused("checkpoint", lambda: simulate(M, WhiteNoise(), particles=200, collisions=4,
                                           burn_in=1, checkpoint=3))


@pytest.mark.parametrize("make", ["missing", "garbage", "empty", "folder", "fifo", "none"])
def test_open_results_of_what_is_no_results_file(tmp_path, make):
    import os

    from granmix.sweep import open_results

    path = tmp_path / "r.nc"
    if make == "garbage":
        path.write_bytes(b"\x89HDF not really")
    elif make == "empty":
        path.write_bytes(b"")
    elif make == "folder":
        path.mkdir()
    elif make == "fifo":
        os.mkfifo(path)  # opening it to read would block for ever
    refused("path", lambda: open_results(None if make == "none" else path))


def _sweep_calls(tmp_path):
    import granmix.sweep as sweep

    spec = sweep.parse_spec("[axes]\nalpha = [0.8, 0.9]\n")
    out = tmp_path / "r.nc"
    return [
        ("spec", lambda: sweep.parse_spec(b"[axes]\nalpha = [0.9]\n")),
        ("spec", lambda: sweep.parse_spec(None)),
        ("spec", lambda: sweep.load_spec(None)),
        ("spec", lambda: sweep.run_sweep(None, out)),
        ("out", lambda: sweep.run_sweep(spec, None)),
        ("workers", lambda: sweep.run_sweep(spec, out, workers=True)),
        ("workers", lambda: sweep.run_sweep(spec, out, workers="2")),
        ("engine", lambda: sweep.run_sweep(spec, out, engine=3)),
        ("connect_timeout", lambda: sweep.run_sweep(spec, out, connect_timeout=np.nan)),
        ("ds", lambda: sweep.write_csv({"a": 1}, tmp_path / "x.csv")),
        ("ds", lambda: sweep.write_netcdf({"a": 1}, tmp_path / "x2.nc")),
        ("task", lambda: sweep.evaluate_point(None)),
        ("spec", lambda: sweep.assemble(None, None, {})),
    ]


@pytest.mark.parametrize("case", range(13))
def test_sweep_functions_refuse_what_they_cannot_take(tmp_path, case):
    param, call = _sweep_calls(tmp_path)[case]
    refused(param, call)
    assert not (tmp_path / "r.nc").exists()


# --------------------------------------------------------------- explorer
EXPLORE = [
    ({"mass": ",".join(["1"] * 51), "alpha": "0.9"}, "mass", "at most 50"),
    ({"mass": "1e308,1e-308", "alpha": "0.9", "x": "mass-ratio"}, "mass", "leaves the axis"),
]


@pytest.mark.parametrize("query,field,words", EXPLORE, ids=[w for _, _, w in EXPLORE])
def test_explorer_refuses_curves_it_cannot_draw(query, field, words):
    import json
    import urllib.error
    import urllib.parse
    import urllib.request

    from granmix.explore import create_app
    from granmix.explore._server import running

    with running(create_app()) as url:
        for path in ("api/curve", "api/curve.csv"):
            with pytest.raises(urllib.error.HTTPError) as info:
                urllib.request.urlopen(url + path + "?" + urllib.parse.urlencode(query),
                                       timeout=60)
            assert info.value.code == 422
            body = info.value.read().decode()
            if path == "api/curve":
                errors = json.loads(body)["errors"]
                assert list(errors) == [field] and words in errors[field]
            else:
                assert words in body and len(body.strip().splitlines()) == 1


@pytest.mark.parametrize("engine", ["dsmc", "md"])
def test_a_step_past_a_quarter_of_the_production_is_refused_before_running(engine):
    # a step of 1e10 collisions per particle ran for ever in EDMD (one step of it,
    # for a run of 12), only to report that the run was too short
    from granmix.dsmc import simulate as dsmc
    from granmix.md import simulate as md

    mix = Mixture.create([1.0, 2.0], restitution=0.9, packing=0.1, correlation="bmcsl")
    sim = md if engine == "md" else dsmc
    for step, workers in ((1e10, 1), (3.5, 1), (2.0, 2)):
        refused("step", lambda: sim(mix, WhiteNoise(), particles=200, collisions=12,
                                    burn_in=1, step=step, workers=workers))
    # at most MAX_STEP = 10 whatever the run's length: a step is one kernel call, and a
    # run answers SIGTERM and checkpoints only between two (a step of 1e10 ignored kill)
    refused("step", lambda: sim(mix, WhiteNoise(), particles=200, collisions=1e6,
                                burn_in=1, step=20.0))
    res = sim(mix, WhiteNoise(), particles=200, collisions=12, burn_in=1, step=3.0)
    assert res.temperatures.shape == (2,)  # a quarter of the production: 4 batch means


def test_more_workers_than_can_be_made_are_refused_before_they_are_made():
    from granmix.md import simulate

    mix = Mixture.create([1.0, 2.0], restitution=0.9, packing=0.1, correlation="bmcsl")
    refused("workers", lambda: simulate(mix, WhiteNoise(), particles=200, collisions=12,
                                        workers=10**20))


def test_packing_in_many_dimensions_names_the_packing():
    # the unit ball's volume underflows beyond d = 340: infinite densities before
    refused("packing", lambda: Mixture.create([1.0, 2.0], restitution=0.9, dim=400,
                                              packing=0.1))
    refused("packing", lambda: Mixture.create([1.0, 2.0], [1.0, 1e200], restitution=0.9,
                                              dim=30, packing=0.1))
    mix = Mixture.create([1.0, 2.0], restitution=0.9, dim=30, packing=0.1)
    assert mix.packing == pytest.approx(0.1, rel=1e-12)


def test_md_command_names_the_dimension_before_the_packing():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "granmix", "md", "--mass", "1", "2",
                          "--alpha", "0.9", "--dim", "400", "--packing", "0.1"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == ["Error: dim: EDMD needs d = 2 or 3, got 400"]


def test_md_white_noise_without_dissipation_has_no_steady_state():
    # EDMD measured a ratio (0.94, success True) where DSMC says no steady state
    from granmix.errors import NoSteadyStateError
    from granmix.md import simulate

    mix = Mixture.create([1.0, 2.0], restitution=1.0, packing=0.1)
    with pytest.raises(NoSteadyStateError) as info:
        simulate(mix, WhiteNoise(), particles=200, collisions=12, burn_in=1)
    assert info.value.param == "alpha" and "no steady state" in str(info.value)
    res = simulate(mix, WhiteNoise(), particles=200, collisions=12, burn_in=1,
                   initial_temperatures=[1.0, 1.0])
    assert not res.success and "nothing dissipates" in res.message
    assert simulate(mix, None, particles=200, collisions=12, burn_in=1).success


def test_md_kick_rates_and_recentring_intervals_at_the_edges():
    # kicks = 1e-320 overflowed the kick variance xi0^2/rate (a warning); a recentring
    # interval of 1e20 collisions overflowed the kernel's int64 parameters (a traceback)
    from granmix.md import simulate

    mix = Mixture.create([1.0, 2.0], restitution=0.9, packing=0.1)
    for kicks in (1e-320, 0.005):
        refused("kicks", lambda: simulate(mix, WhiteNoise(), particles=200, collisions=12,
                                          burn_in=1, kicks=kicks))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        far = simulate(mix, WhiteNoise(), particles=200, collisions=12, burn_in=1,
                       recenter=1e20)
    assert np.all(np.isfinite(far.temperatures))


def test_md_memory_counts_the_neighbour_lists_only_where_they_are_used():
    # diameters 1 and 1e-6 at packing 0.1 (cell scans, no lists) were refused for the
    # 541 GiB their lists would take at a packing that uses them
    from granmix.md import simulate
    from granmix.md._run import memory_estimate

    def mix(phi):
        return Mixture.create([1.0, 1.0], [1.0, 1e-6], restitution=0.9, packing=phi)

    dilute, _ = memory_estimate(mix(0.1), 200, 12, 1, 1)
    dense, _ = memory_estimate(mix(0.4), 200, 12, 1, 1)
    assert dilute < 2**24 < 2**36 < dense
    res = simulate(mix(0.1), WhiteNoise(), particles=200, collisions=12, burn_in=1)
    assert np.all(np.isfinite(res.temperatures))


@pytest.mark.parametrize("big", [10**400, -10**400, 10**5000], ids=["401", "-401", "5001"])
@pytest.mark.parametrize("engine,param", [
    *[("dsmc", p) for p in ("particles", "collisions", "burn_in", "seed", "workers",
                            "samples", "step", "checkpoint_interval")],
    *[("md", p) for p in ("particles", "seed", "kicks", "tc", "recenter")]])
def test_an_integer_past_the_float_range_is_refused_by_name(engine, param, big):
    """math.isfinite of such an integer raised OverflowError (a traceback)."""
    import granmix.dsmc
    import granmix.md

    packing = 0.1 if engine == "md" else None
    mix = Mixture.create([1.0, 2.0], restitution=0.9, packing=packing)
    run = getattr(granmix, engine).simulate
    kwargs = {"particles": 200, "collisions": 8, param: big}
    refused(param, lambda: run(mix, WhiteNoise(), **kwargs))


@pytest.mark.parametrize("dim", [10**6 + 1, 10**400, 10**5000], ids=["1e6+1", "401", "5001"])
def test_a_dimension_past_the_limit_is_refused_by_name(dim):
    """close_packing(10**400) raised OverflowError; the message prints no
    integer of thousands of digits (Python refuses to)."""
    from granmix.mixture import MAX_DIM

    refused("dim", lambda: Mixture.create([1.0, 2.0], restitution=0.9, dim=dim))
    with pytest.raises(ParameterError, match=f"^dim: at most {MAX_DIM} "):
        Mixture.create([1.0, 2.0], dim=dim)


def test_number_fractions_of_densities_near_the_float_maximum():
    """Densities of 1e308 summed past the float maximum: NaN fractions and a warning."""
    mix = Mixture.create([1.0, 2.0], [1.0, 1.0], [1e308, 0.5e308], restitution=0.9)
    assert np.allclose(mix.number_fraction, [2 / 3, 1 / 3], rtol=1e-15)
    plain = Mixture.create([1.0, 2.0, 3.0], [1.0, 1.0, 1.0], [1.0, 2.0, 7.0])
    assert np.array_equal(plain.number_fraction, plain.number_density / 10.0)


def test_the_command_line_refuses_an_integer_past_the_float_range():
    import subprocess
    import sys

    for option in ("--particles", "--seed"):
        out = subprocess.run([sys.executable, "-m", "granmix", "dsmc", "--mass", "1", "2",
                              "--alpha", "0.9", option, "1" + "0" * 400],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 2 and "Traceback" not in out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and option[2:] in lines[0] and "401 digits" in lines[0]


def test_a_failed_steady_state_gives_no_temperatures_but_an_unbounded_one():
    """No plausible number beside a failure: the unresolved mass ratio 1e-320 gave
    T2 = inf (written as such by ratio --table), the out-of-range tracer its finite
    temperatures; where nothing dissipates the temperatures are infinite: the answer."""
    from granmix.theory import steady_state

    res = steady_state(Mixture.binary(1e-320, restitution=0.9), WhiteNoise())
    assert not res.success and np.all(np.isnan(res.temperatures))
    assert np.all(np.isnan(res.cooling_rates))
    grows = steady_state(Mixture.binary(2.0, restitution=1.0), WhiteNoise())
    assert not grows.success and np.all(np.isposinf(grows.temperatures))


# ---------------------------------------------------- the public rates and runs, round 4
@pytest.mark.parametrize("density", [[1.0], [1.0, np.nan], [1.0, -1.0], "x", [[1.0, 2.0, 3.0]],
                                     [1.0, np.inf], 2**2000])
def test_a_bad_partner_density_is_refused_by_name(density):
    """``number_density`` of collisional_loss and cooling_rates (the partners'
    densities) is read like the mixture's own: a wrong number of values, NaN,
    negative or infinite ones, text and integers past the floats are refused by
    name (an IndexError or a broadcasting ValueError before)."""
    for f in (collisional_loss, cooling_rates):
        refused("number_density", lambda: f(M, [1.0, 1.0], number_density=density))
    assert np.allclose(collisional_loss(M, [1.0, 1.0], number_density=[1.0, 1.0]),
                       collisional_loss(M, [1.0, 1.0]))


def test_losses_beyond_the_floats_are_infinite_without_a_warning():
    """At T = 1e308 the energy losses overflow: +-inf or NaN, never a RuntimeWarning
    (as cooling_rates already did); finite where they are."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loss = collisional_loss(M, [1.0, 1e308])
        rate = temperature_rates(M, WhiteNoise(), [1.0, 1e308])
    assert not np.all(np.isfinite(loss)) and not np.all(np.isfinite(rate))
    assert np.all(np.isfinite(temperature_rates(M, WhiteNoise(), [1.0, 2.0])))


def test_temperature_rates_checks_its_heating_and_mixture():
    """temperature_rates refuses what relax refuses: a bath species the mixture does
    not have (an IndexError before), a heating or mixture of another type, a batch."""
    refused("bath", lambda: temperature_rates(M, ElasticBath(bath=2), [1.0, 1.0]))
    refused("tracer", lambda: temperature_rates(M, Tracer(tracer=5), [1.0, 1.0]))
    refused("heating", lambda: temperature_rates(M, "white-noise", [1.0, 1.0]))
    refused("mixture", lambda: temperature_rates("M", WhiteNoise(), [1.0, 1.0]))
    batch = Mixture.create([1.0, 2.0], [1.0, 1.0], [[1.0, 1.0], [1.0, 2.0]])
    refused("mixture", lambda: temperature_rates(batch, WhiteNoise(), [1.0, 1.0]))


def test_relax_tolerances_reach_the_solver_as_floats():
    """An integer tolerance past 2^63 (2^70) reached solve_ivp as a Python int, which
    it read as an object array (TypeError); it is now a float.  A relative tolerance
    below solve_ivp's smallest (100 machine epsilons) is refused by name instead of
    raised by scipy with a UserWarning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = relax(M, WhiteNoise(), [1.0, 2.0], atol=2**70, duration=1.0)
    assert tr.success
    refused("rtol", lambda: relax(M, WhiteNoise(), [1.0, 2.0], rtol=1e-320))
    refused("rtol", lambda: relax(M, WhiteNoise(), [1.0, 2.0], rtol=1e-15))
    assert relax(M, WhiteNoise(), [1.0, 2.0], rtol=2.3e-14, duration=1.0).success


def test_relax_at_densities_whose_default_duration_is_beyond_the_floats():
    """Densities of 1e-320: 200 collision times overflow, and the default output
    times were made by numpy with a RuntimeWarning; the run is 'not integrated'
    (its rates' scale leaves RATE_RANGE) without one."""
    tiny = Mixture.create([1.0, 2.0], [1.0, 1.0], [9.55e-321, 9.55e-321], restitution=0.9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = relax(tiny, WhiteNoise(), [1.0, 2.0])
    assert not tr.success and tr.message.startswith("not integrated")


@pytest.mark.parametrize("engine", ["dsmc", "md"])
def test_the_engines_refuse_a_batch_and_a_kick_of_another_type(engine):
    """A mixture with batch axes is refused by name by both engines' first check
    (the EDMD memory estimate raised a TypeError on it), a kick that is no name by
    DSMC (a list raised 'unhashable type'), and densities spanning past the floats
    (1e-320 and 1) by name without an overflow warning (EDMD)."""
    import importlib

    sim = importlib.import_module(f"granmix.{engine}").simulate
    batch = Mixture.create([1.0, 2.0], [1.0, 1.0], [[1.0, 1.0]], restitution=0.9)
    if engine == "md":
        batch = Mixture.create([1.0, 2.0], [1.0, 1.0], [[0.05, 0.05]], restitution=0.9)
    refused("mixture", lambda: sim(batch, WhiteNoise(), particles=200, collisions=4))
    span = Mixture.create([1.0, 2.0], [1.0, 1.0], [1e-320, 1.0], restitution=0.9)
    # (DSMC splits the particles by number fraction first: no particle of species 1)
    refused("number_density" if engine == "md" else "particles",
            lambda: sim(span, FreeCooling(), particles=200, collisions=4))
    if engine == "dsmc":
        refused("kick", lambda: sim(M, WhiteNoise(), particles=200, collisions=4,
                                    kick=["gaussian"]))


def test_compare_with_theory_refuses_what_is_no_result():
    """compare_with_theory of something that is no engine result (a number, a dict)
    raised AttributeError; a result of another number of species compared its
    temperatures by broadcasting.  Both are refused by name."""
    from granmix.dsmc import compare_with_theory, simulate

    refused("result", lambda: compare_with_theory(M, WhiteNoise(), 0.5))
    refused("result", lambda: compare_with_theory(M, WhiteNoise(), {"temperature_ratio": 1}))
    res = simulate(M, WhiteNoise(), particles=400, collisions=20, burn_in=5)
    three = Mixture.create([1.0, 2.0, 3.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0], restitution=0.9)
    refused("result", lambda: compare_with_theory(three, WhiteNoise(), res))
    assert np.isfinite(compare_with_theory(M, WhiteNoise(), res).z_ratio)


@pytest.mark.parametrize("kw,param", [({"scheduler": 5}, "scheduler"),
                                      ({"scheduler_file": 5}, "scheduler-file"),
                                      ({"client": 5}, "client"), ({"log": 5}, "log"),
                                      ({"scheduler": "tcp://h:1", "scheduler_file": "f"},
                                       "scheduler")])
def test_run_sweep_checks_its_cluster_options_before_it_starts(tmp_path, kw, param):
    """run_sweep's cluster options and log were used only where DSMC points ran: a
    theory sweep accepted scheduler=5 or client=5 silently, and log=5 raised
    "'int' object is not callable" after the theory was solved.  They are checked
    by name first (two cluster options at once too), and nothing is written."""
    from granmix.sweep import parse_spec, run_sweep

    spec = parse_spec('[mixture]\ndim = 3\n[heating]\nname = "white-noise"\n[axes]\n'
                      'mass_ratio = [1, 2]\nalpha = [0.9]\n[compute]\ntheory = true\n')
    refused(param, lambda: run_sweep(spec, tmp_path / "r.nc", **kw))
    assert list(tmp_path.iterdir()) == []


def test_open_results_of_an_empty_path_asks_for_a_path():
    """open_results('') is no "folder ." (Path('') is the current folder): the empty
    path itself is named."""
    from granmix.sweep import open_results

    with pytest.raises(ParameterError, match="is empty") as info:
        open_results("")
    assert info.value.param == "path"


def test_short_option_after_per_species_values_is_an_option():
    """``--number-density 1 -1 -q``: the values stop at ``-q`` (it was read as a third
    value, 'number_density: '-q' is not a number'); negative values such as ``-1`` and
    ``-inf`` stay values."""
    from granmix.cli import join_multi_values

    assert join_multi_values(["--number-density", "1", "-1", "-q", "--json"]) == [
        "--number-density=1 -1", "-q", "--json"]
    assert join_multi_values(["--mass", "1", "-inf", "-h"]) == ["--mass=1 -inf", "-h"]
    assert join_multi_values(["--alpha", "-NaN", "-1e-3"]) == ["--alpha=-NaN -1e-3"]


def test_every_reader_names_what_a_path_that_is_no_file_is(tmp_path):
    """One check (granmix._atomic.not_regular) for the readers of specs, tables,
    records and results: each names what the path is, read off the file system."""
    import os
    import socket

    from granmix._atomic import not_regular
    from granmix.sweep import open_results

    (tmp_path / "f").write_text("x")
    os.mkfifo(tmp_path / "p")
    (tmp_path / "d").mkdir()
    sock = socket.socket(socket.AF_UNIX)
    try:
        sock.bind(str(tmp_path / "s"))
        (tmp_path / "l").symlink_to(tmp_path / "p")
        assert not_regular(tmp_path / "f") is None
        assert [not_regular(tmp_path / k) for k in "pdsl"] == [
            "a FIFO", "a folder", "a socket", "a FIFO"]
        assert not_regular("/dev/null") == "a character device"
    finally:
        sock.close()
    with pytest.raises(FileNotFoundError):
        not_regular(tmp_path / "missing")
    with pytest.raises(ParameterError, match="is a FIFO, not a sweep"):
        open_results(tmp_path / "p")


@pytest.mark.parametrize("engine", ["dsmc", "md"])
def test_a_refused_checkpoint_leaves_no_lock_file_behind(tmp_path, engine):
    """A checkpoint refused (a foreign file at it, here at the second replica's path)
    left a '.NAME.lock' beside the user's file, and the first replica's lock taken:
    now the run takes all its locks or none, and takes away the lock files it made."""
    import importlib

    from granmix.errors import OutputError

    simulate = importlib.import_module(f"granmix.{engine}").simulate
    extra = {"packing": 0.1} if engine == "md" else {}
    mix = Mixture.binary(1.0, 1.0, 1.0, 0.9, **extra)
    foreign = tmp_path / "run.ckpt.r1"
    foreign.write_text("my notes\n")
    with pytest.raises(OutputError, match="not a granmix"):
        simulate(mix, WhiteNoise(), particles=200, collisions=4, burn_in=1, workers=2,
                 checkpoint=tmp_path / "run.ckpt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.ckpt.r1"]
    assert foreign.read_text() == "my notes\n"
    # a lock file that was there before (another run's, now finished) stays
    (tmp_path / ".run.ckpt.r1.lock").touch()
    with pytest.raises(OutputError, match="not a granmix"):
        simulate(mix, WhiteNoise(), particles=200, collisions=4, burn_in=1, workers=2,
                 checkpoint=tmp_path / "run.ckpt")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.ckpt.r1.lock", "run.ckpt.r1"]


def test_a_path_with_a_nul_byte_is_named_not_a_value_error():
    """'a\\x00b' reached os.stat and raised ValueError ('embedded null byte') from the
    readers and the writer; each now says, in its own error, that no file has that name."""
    from granmix.dsmc import simulate
    from granmix.errors import OutputError, SpecError
    from granmix.sweep import load_spec, open_results

    bad = "run\x00.nc"
    with pytest.raises(ParameterError, match="NUL byte") as info:
        open_results(bad)
    assert info.value.param == "path"
    with pytest.raises(SpecError, match="NUL byte"):
        load_spec(bad)
    with pytest.raises(OutputError, match="NUL byte") as info:
        simulate(M, WhiteNoise(), particles=200, collisions=4, burn_in=1, checkpoint=bad)
    assert info.value.param == "checkpoint"


def test_run_sweep_names_a_csv_path_that_cannot_be_one(tmp_path):
    """run_sweep(csv='c\x00.csv') raised ValueError comparing the paths, csv=5 TypeError."""
    import granmix.sweep as sweep
    from granmix.errors import OutputError

    spec = sweep.parse_spec("[axes]\nalpha = [0.8, 0.9]\n")
    with pytest.raises(OutputError, match="NUL byte") as info:
        sweep.run_sweep(spec, tmp_path / "r.nc", csv="c\x00.csv")
    assert info.value.param == "csv"
    refused("csv", lambda: sweep.run_sweep(spec, tmp_path / "r.nc", csv=5))
    assert list(tmp_path.iterdir()) == []
    # the writers name their own parameter, for a number as for a NUL byte (TypeError,
    # and 'out' for write_netcdf's path, before)
    ds = sweep.run_sweep(spec, tmp_path / "r.nc")
    for write in (sweep.write_netcdf, sweep.write_csv):
        for bad in (5, "w\x00.nc"):
            with pytest.raises(OutputError) as info:
                write(ds, bad)
            assert info.value.param == "path", str(info.value)
