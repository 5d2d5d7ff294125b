"""Hostile inputs, round 2: what the first module did not try.

Runs sized before anything is made (worker processes, EDMD's records of every step,
mixtures of very many species, tables naming a species far beyond the others), and
table cells that read as NaN, which are values to refuse, not empty cells to default.
Memory limits are set with ``GRANMIX_MEMORY_LIMIT`` so that the cases do not depend on
the machine.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from granmix import Mixture, WhiteNoise
from granmix.errors import ParameterError
from test_hostile import cli, one_line

DSMC = ["dsmc", "--mass", "1", "2", "--alpha", "0.9", "--particles", "200", "--collisions",
        "4", "--quiet"]
MD = ["md", "--mass", "1", "2", "--alpha", "0.9", "--packing", "0.1", "--particles", "200",
      "--collisions", "4", "--quiet"]

#: (arguments, memory limit in bytes or None, exit status, text of the one error line)
SIZED = [
    (MD + ["--collisions", "1e308"], None, 2, "collisions: 1e+308 steps"),
    (MD + ["--burn-in", "1e308"], None, 2, "burn_in: 1e+308 steps"),
    (MD + ["--collisions", "99999999999999999999999999"], None, 2, "collisions"),
    # EDMD's records do not grow with the run: only its particles and workers are sized
    (MD + ["--particles", "10000000"], 10**8, 2, "particles: the run needs"),
    (MD + ["--kicks", "1e308"], None, 2, "kicks: at most 1000"),
    (DSMC + ["--workers", "1000"], 10**10, 2, "workers: the run needs"),
    (DSMC + ["--workers", "99999999999999999999999999"], None, 2, "workers: the run needs"),
    (DSMC + ["--particles", "10000000"], 10**8, 2, "particles: the run needs"),
]


@pytest.mark.parametrize("args,limit,status,text", SIZED,
                         ids=[" ".join(a[-2:]) for a, _, _, _ in SIZED])
def test_runs_are_sized_before_they_start(capsys, monkeypatch, args, limit, status, text):
    if limit is not None:
        monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", str(limit))
    code, _, err = cli(capsys, *args)
    assert code == status, err
    assert text in one_line(err)
    assert "{" not in err and "}" not in err, err  # every placeholder filled in
    if "the run needs" in text and limit is not None:
        from granmix.dsmc._run import _size
        assert f"more than the {_size(limit)} available" in one_line(err)


@pytest.mark.parametrize("value", ["abc", "nan", "-5", "12 GB"])
def test_a_memory_limit_that_is_no_number_is_refused_by_name(capsys, monkeypatch, value):
    """GRANMIX_MEMORY_LIMIT=inf raised OverflowError (a traceback); a limit that is
    no number was silently ignored."""
    monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", value)
    code, _, err = cli(capsys, *DSMC)
    assert code == 2 and one_line(err).startswith("Error: GRANMIX_MEMORY_LIMIT: must be a number")


def test_an_infinite_memory_limit_is_none_and_an_empty_one_is_unset(monkeypatch):
    from granmix._procs import available_memory

    monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", "1e6")
    assert available_memory() == 10**6
    for value in ("inf", "1e400"):  # no limit: nothing is refused for its size
        monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", value)
        assert available_memory() is None
    monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", "")
    monkeypatch.delenv("GRANMIX_MEMORY_LIMIT")
    unset = available_memory()
    monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", " ")
    assert (available_memory() is None) == (unset is None)


def test_an_empty_cache_variable_is_unset(monkeypatch):
    """GRANMIX_CACHE='' put the reproduction's cache in the working folder itself."""
    from pathlib import Path

    from granmix._reproduce import DEFAULT_CACHE, default_cache_dir

    monkeypatch.setenv("GRANMIX_CACHE", "")
    assert default_cache_dir() == Path(DEFAULT_CACHE)
    monkeypatch.setenv("GRANMIX_CACHE", "elsewhere")
    assert default_cache_dir() == Path("elsewhere")


def test_worker_processes_count_in_the_estimate():
    from granmix.dsmc._run import PROCESS_BYTES, memory_estimate

    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9)
    one, _ = memory_estimate(mix, 200, 4, 1, 1.0)
    four, _ = memory_estimate(mix, 200, 4, 1, 1.0, workers=4)
    assert four == pytest.approx(4 * (one + PROCESS_BYTES))
    # neither engine's records grow with the run length
    short, _ = memory_estimate(mix, 200, 10, 0, 1.0)
    long, _ = memory_estimate(mix, 200, 1e15, 0, 1.0)
    assert long == short
    from granmix.md._run import memory_estimate as md_estimate
    one, _ = md_estimate(mix, 200, 4, 1, 1.0)
    four, _ = md_estimate(mix, 200, 4, 1, 1.0, workers=4)
    assert four == pytest.approx(4 * (one + PROCESS_BYTES))
    assert md_estimate(mix, 200, 1e15, 0, 1.0)[0] == md_estimate(mix, 200, 10, 0, 1.0)[0]


#: (table, extra arguments, memory limit, exit status, text in the error or the output)
TABLES = [
    (b"mass2,alpha12\nnan,0.8\n", [], None, 2, "line 2: mass2: NaN is not a value"),
    (b"mass2,alpha12\n2,0.8\n3,NaN\n", [], None, 2, "line 3: alpha12: NaN"),
    (b"mass2,alpha12\n2, nan \n", [], None, 2, "line 2: alpha12: NaN"),
    (b"mass2,dim\n2,nan\n", [], None, 2, "line 2: dim: NaN"),
    (b"mass2,heating,bath\n2,elastic-bath,nan\n", [], None, 2, "line 2: bath: NaN"),
    (b"mass2,alpha12\n2,\n", [], None, 0, "steady state found"),  # empty: the option
    (b"mass2", [], None, 0, "temperature_ratio"),  # a header with no line end, no rows
    # a heating's own check names the first line of the rows that share it
    (b"mass2,alpha12,heating,bath\n2,0.8,white-noise,1\n3,0.8,elastic-bath,5\n",
     ["--temperature", "1"], None, 2, "line 3: bath: species 5"),
]


@pytest.mark.parametrize("data,extra,limit,status,text", TABLES,
                         ids=[repr(d[:24]) for d, _, _, _, _ in TABLES])
def test_hostile_tables_round_two(capsys, tmp_path, monkeypatch, data, extra, limit, status,
                                  text):
    if limit is not None:
        monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", str(limit))
    table = tmp_path / "t.csv"
    table.write_bytes(data)
    code, out, err = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.9", *extra)
    assert code == status, err
    assert text in (out if status == 0 else one_line(err))


def test_nan_cell_is_not_the_default(capsys, tmp_path):
    # an empty cell takes --mass; a NaN one must not quietly become the same row
    table = tmp_path / "t.csv"
    table.write_bytes(b"mass2,alpha12\n,0.8\n")
    code, out, _ = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.9", "--mass",
                       "1", "3")
    assert code == 0
    header, row = out.strip().splitlines()
    ratio = float(dict(zip(header.split(","), row.split(",")))["temperature_ratio"])
    expect = steady_state_ratio(3.0, 0.8)
    assert ratio == pytest.approx(expect, rel=1e-12)


def steady_state_ratio(mass2, alpha):
    from granmix.theory import steady_state

    mix = Mixture.create([1.0, mass2], restitution={"*": 0.9, "12": alpha})
    return float(steady_state(mix, WhiteNoise()).temperature_ratio)


#: (table, memory limit in bytes or None, text of the one error line)
HUGE_TABLES = [
    (b"mass99999\n2\n", None, "99999 species"),
    (b"mass40\n2\n", 10**5, "40 species"),
]


@pytest.mark.parametrize("data,limit,text", HUGE_TABLES, ids=[repr(d) for d, _, _ in HUGE_TABLES])
def test_tables_of_very_many_species_are_sized_first(capsys, tmp_path, monkeypatch, data,
                                                     limit, text):
    if limit is not None:
        monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", str(limit))
    table = tmp_path / "t.csv"
    table.write_bytes(data)
    code, _, err = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.9")
    assert code == 2 and text in one_line(err)


#: (parameter named, call)
LIBRARY = [
    ("mass", lambda: Mixture.create(np.ones(99999), restitution=0.9)),
    ("mass", lambda: Mixture.create(np.ones((10**6, 300)), restitution=0.9)),
]


@pytest.mark.parametrize("param,call", LIBRARY)
def test_huge_mixtures_are_refused_before_allocating(monkeypatch, param, call):
    monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", str(10**9))
    with pytest.raises(ParameterError) as info:
        call()
    assert info.value.param == param and "memory" in info.value.reason


def test_many_species_check_their_symmetry_quickly():
    import time

    start = time.perf_counter()
    mix = Mixture.create(np.linspace(1, 2, 1500), restitution=0.9)
    assert mix.n_species == 1500 and time.perf_counter() - start < 5
    bad = np.full((4, 4), 0.9)
    bad[3, 1] = 0.8
    with pytest.raises(ParameterError, match="symmetric"):
        Mixture.create(np.ones(4), restitution=bad)


@pytest.mark.parametrize("collisions", ["1e-320", "0.5"])
def test_run_too_short_to_test_is_no_steady_state(capsys, collisions):
    import json

    code, out, err = cli(capsys, *DSMC[:-1], "--burn-in", "1", "--json", "--no-series",
                         "--collisions", collisions)
    data = json.loads(out)
    assert code == 1, err
    assert data["success"] is False and "too short to test stationarity" in data["message"]


def test_stationarity_needs_two_halves():
    from granmix.dsmc._run import stationarity

    rng = np.random.default_rng(5)
    for n in (0, 1, 2, 3):
        ok, message = stationarity([rng.normal(1.0, 0.01, (n, 2))])
        assert not ok and "too short" in message
    assert stationarity([rng.normal(1.0, 0.01, (4, 2))])[0]


# ------------------------------------------------------------ sweep specs
#: (spec text, memory limit, text of the one error line)
SPECS = [
    ("a = " + "[" * 5000 + "]" * 5000 + "\n", None, "nested too deeply"),
    ("[axes]\nmass_ratio = {log = [1, 10, 100000000000]}\n", None, "mass_ratio: the 100000000000"),
    ("[axes]\nalpha = {linear = [0.5, 0.9, 1000000]}\n", 10**6, "alpha: the 1000000 values"),
    ("[axes]\nalpha = [0.9]\n[compute]\ndsmc = {particles = 100, collisions = 4, "
     "seed = 9223372036854775808}\n", None, "seed: must be an integer >= 0 and < 2^63"),
]


@pytest.mark.parametrize("text,limit,words", SPECS, ids=[w for _, _, w in SPECS])
def test_hostile_specs_round_two(capsys, tmp_path, monkeypatch, text, limit, words):
    if limit is not None:
        monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", str(limit))
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    code, _, err = cli(capsys, "sweep", str(spec), "--out", str(tmp_path / "r.nc"), "-q")
    assert code == 2 and words in one_line(err)
    assert not (tmp_path / "r.nc").exists()


# ----------------------------------------------------- tampered records
SPOIL = [
    (lambda t: "[" * 100000 + "]" * 100000, "RecursionError"),  # nested too deep to parse
    (lambda t: '{"granmix_record": ' + "9" * 5000 + "}", "ValueError"),  # int too long
]


@pytest.mark.parametrize("spoil,words", SPOIL, ids=[w for _, w in SPOIL])
def test_records_that_json_cannot_hold_are_recomputed(tmp_path, spoil, words):
    from granmix.errors import RecordWarning
    from granmix.sweep import parse_spec, run_sweep, store_path
    from test_hostile import SWEEP

    spec = parse_spec(SWEEP, source="h.toml")
    out = tmp_path / "r.nc"
    run_sweep(spec, out, workers=1, engine="test_hostile:fake_simulate")
    point = sorted(store_path(out).glob("dsmc-*.json"))[0]
    point.write_text(spoil(point.read_text()))
    with pytest.warns(RecordWarning, match=words):
        again = run_sweep(spec, out, workers=1, engine="test_hostile:fake_simulate")
    assert list(again["dsmc_temperature_ratio"].values) == [0.75, 0.75]


def test_a_record_that_is_a_fifo_or_a_device_is_not_read(tmp_path):
    """A stored record replaced by a FIFO blocked the run at its read, by a link to
    /dev/zero read zeros until memory ran out: each is now a RecordWarning and no
    record; writing the point again then refuses the FIFO (one OutputError line)."""
    import os

    from granmix._records import read_record, write_record
    from granmix.errors import OutputError, RecordWarning

    fifo, link = tmp_path / "p.json", tmp_path / "q.json"
    os.mkfifo(fifo)
    link.symlink_to("/dev/zero")
    for path in (fifo, link):
        with pytest.warns(RecordWarning, match="not a regular file"):
            assert read_record(path) is None
    with pytest.raises(OutputError, match="nothing reads from this FIFO"):
        write_record(fifo, {"a": 1})


# ------------------------------------- files that are read back: no streams
@pytest.mark.parametrize("target", ["/dev/full", "/dev/zero", "/dev/null", "fifo"])
@pytest.mark.parametrize("command", ["dsmc", "md", "sweep"])
def test_read_back_outputs_refuse_devices_and_fifos(capsys, tmp_path, monkeypatch, target,
                                                    command):
    import os

    monkeypatch.chdir(tmp_path)
    if target == "fifo":
        os.mkfifo(tmp_path / "fifo")
        target = str(tmp_path / "fifo")
    if command == "sweep":
        (tmp_path / "s.toml").write_text("[axes]\nalpha = [0.8, 0.9]\n")
        args = ["sweep", "s.toml", "-q", "--out", target]
    else:
        args = [*(DSMC if command == "dsmc" else MD), "--checkpoint", target]
    # /dev/full and /dev/zero read without end, a FIFO blocks: refused before reading
    code, _, err = cli(capsys, *args)
    assert code == 2 and "is a device or a FIFO" in one_line(err)


# --------------------------------------------------------------- SIGTERM
def test_sigterm_is_a_message_and_keeps_the_checkpoint(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    ckpt = tmp_path / "run.ckpt"
    proc = subprocess.Popen([sys.executable, "-m", "granmix", "dsmc", "--alpha", "0.9",
                             "--particles", "2000", "--collisions", "1e6", "--quiet",
                             "--checkpoint", str(ckpt), "--checkpoint-interval", "0.2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not ckpt.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert ckpt.exists(), "no checkpoint was written"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM
    assert err.decode().strip().splitlines()[-1] == "Terminated (SIGTERM)."
    assert "Traceback" not in err.decode()
    assert ckpt.stat().st_size > 0
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_unwritable_event_log_warns_and_the_sweep_goes_on(tmp_path):
    from granmix.sweep import parse_spec, run_sweep, store_path
    from test_hostile import SWEEP

    spec = parse_spec(SWEEP, source="h.toml")
    out = tmp_path / "r.nc"
    run_sweep(spec, out, workers=1, engine="test_hostile:fake_simulate")
    log = store_path(out) / "events.log"
    log.unlink()
    log.mkdir()  # cannot be appended to, as on a full disk
    with pytest.warns(RuntimeWarning, match="events.log.*the run goes on"):
        again = run_sweep(spec, out, workers=1, engine="test_hostile:fake_simulate")
    assert list(again["dsmc_temperature_ratio"].values) == [0.75, 0.75]


@pytest.mark.parametrize("heating", ["white-noise", "free-cooling", "gaussian-thermostat"])
@pytest.mark.parametrize("ratio", [1e20, 1e60, 1e100])
def test_very_unequal_masses_have_their_steady_state(heating, ratio):
    # T_i grows as m_i when the mass ratio grows: gamma (m2/m1) tends to a constant
    # (reached to 1e-7 by m2/m1 = 1e10, inside the first scan), and exchanging the
    # species inverts gamma; before, m2/m1 >= 1e14 or so said "no steady state"
    from granmix import heating_from_name
    from granmix.theory import steady_state

    h = heating_from_name(heating)
    near = steady_state(Mixture.create([1.0, 1e10], restitution=0.9), h)
    far = steady_state(Mixture.create([1.0, ratio], restitution=0.9), h)
    swapped = steady_state(Mixture.create([ratio, 1.0], restitution=0.9), h)
    assert near.success and far.success and swapped.success, str(far.message)
    assert far.temperature_ratio * ratio == pytest.approx(near.temperature_ratio * 1e10,
                                                          rel=1e-6)
    assert swapped.temperature_ratio * far.temperature_ratio == pytest.approx(1.0, rel=1e-9)


def test_three_species_cooling_beyond_resolvable_mass_ratio_says_so():
    # the N-species balance of equal cooling rates loses digits as the mass ratio
    # grows (at 1e20 it found a spurious root, T2/T1 4e10 instead of 1.1e19): beyond
    # HYBRID_COOLING_MASS_RATIO it is no answer with the reason, never a wrong number
    from granmix import FreeCooling
    from granmix.theory import steady_state
    from granmix.theory._steady import HYBRID_COOLING_MASS_RATIO

    def ratio(m):
        res = steady_state(Mixture.create([1.0, m, 1.0001], restitution=0.9), FreeCooling())
        return res, res.temperatures[1] / res.temperatures[0] / m
    near, a = ratio(1e10)
    edge, b = ratio(HYBRID_COOLING_MASS_RATIO)
    assert near.success and edge.success and b == pytest.approx(a, rel=1e-6)
    far, c = ratio(1e20)
    assert not far.success and np.isnan(c) and "mass ratio of 1e+20" in str(far.message)


def test_unresolvable_mass_ratio_says_so_not_no_steady_state():
    # heavy species first beyond about 1e150 (free cooling): the balance is not
    # resolved in double precision; that is the reason given, not "no root"
    from granmix import FreeCooling
    from granmix.theory import steady_state

    res = steady_state(Mixture.create([1e250, 1.0], restitution=0.9), FreeCooling())
    assert not res.success and np.isnan(res.temperature_ratio)
    assert "not resolved in double precision" in str(res.message)


#: an option that the chosen heating does not read, typed on the command line:
#: refused (ignoring it would run what the user did not ask for)
UNUSED = [
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--temperature", "-1"], "temperature"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--heating", "tracer", "--bath", "1"],
     "bath"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--heating", "elastic-bath",
      "--tracer", "2"], "tracer"),
    (DSMC + ["--heating", "free-cooling", "--noise", "2"], "noise"),
    (MD + ["--heating", "white-noise", "--temperature", "2"], "temperature"),
]


@pytest.mark.parametrize("args,param", UNUSED, ids=[" ".join(a[-2:]) for a, _ in UNUSED])
def test_options_the_heating_does_not_read_are_refused(capsys, args, param):
    code, _, err = cli(capsys, *args)
    assert code == 2, err
    line = one_line(err)
    assert line.startswith(f"Error: {param}: --{param} is not read by --heating"), line


def test_options_the_heating_reads_are_taken(capsys):
    base = ["ratio", "--mass", "1", "2", "--alpha", "0.9", "--json"]
    code, out, err = cli(capsys, *base, "--heating", "elastic-bath", "--temperature", "2",
                         "--bath", "2")
    assert code == 0, err
    hot = json.loads(out)["temperatures"]
    code, out, err = cli(capsys, *base, "--heating", "elastic-bath", "--bath", "2")
    assert code == 0, err
    # the bath's temperature scales every temperature (the collision rules are
    # invariant under a common velocity scale)
    assert np.allclose(hot, 2 * np.asarray(json.loads(out)["temperatures"]), rtol=1e-9)
    code, _, err = cli(capsys, *base, "--noise", "3")  # white noise (the default) reads it
    assert code == 0, err


def test_a_table_that_is_a_pipe_is_refused_not_waited_on(capsys, tmp_path):
    # read more than once (its header, its blocks): a pipe would lose its header to
    # the first read; refused before it is opened (opening a FIFO blocks)
    import os

    fifo = tmp_path / "t.csv"
    os.mkfifo(fifo)
    code, _, err = cli(capsys, "ratio", "--table", str(fifo), "--alpha", "0.9")
    assert code == 2, err
    assert "table:" in one_line(err) and "is a FIFO, not a regular file" in one_line(err)


@pytest.mark.skipif(not __import__("os").path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("args", [["ratio", "--mass", "1", "2", "--alpha", "0.9", "--json"],
                                  ["ratio", "--mass", "1", "2", "--alpha", "0.9"]])
def test_a_full_standard_output_is_one_line_naming_it(args):
    import subprocess
    import sys

    with open("/dev/full", "w") as full:
        out = subprocess.run([sys.executable, "-c", "from granmix.cli import main; main()",
                              *args], stdout=full, stderr=subprocess.PIPE, text=True,
                             timeout=120)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines() == [
        "Error: stdout: cannot write the standard output: No space left on device"]


def _entry_points():
    from granmix import dsmc, md
    from granmix.theory import relax, steady_state

    mix = Mixture.create([1.0, 2.0], [1.0, 1.0], [1.0, 1.0], 0.9, packing=0.1)
    return [lambda h: steady_state(mix, h), lambda h: relax(mix, h, [1.0, 1.0]),
            lambda h: dsmc.simulate(mix, h, particles=200, collisions=2),
            lambda h: md.simulate(mix, h, particles=200, collisions=2)]


@pytest.mark.parametrize("where", range(4), ids=["steady_state", "relax", "dsmc", "md"])
def test_a_heating_given_by_its_name_is_told_to_give_the_object(where):
    entry = _entry_points()[where]
    with pytest.raises(ParameterError, match=r"^heating: give a heating object, not its "
                                             r"name: WhiteNoise\(\.\.\.\) or heating_from_name"):
        entry("white-noise")
    with pytest.raises(ParameterError, match=r"^heating: give a heating object \(WhiteNoise, "
                                             r".*\), got 3$"):
        entry(3)


@pytest.mark.parametrize("where", [2, 3], ids=["dsmc", "md"])
@pytest.mark.parametrize("bad", [3, "", b"ck", ["ck"]], ids=["int", "empty", "bytes", "list"])
def test_a_checkpoint_that_is_no_path_is_refused_by_both_engines(where, bad):
    from granmix import dsmc, md

    mix = Mixture.create([1.0, 2.0], [1.0, 1.0], [1.0, 1.0], 0.9, packing=0.1)
    sim = (dsmc, md)[where - 2].simulate
    with pytest.raises(ParameterError, match="^checkpoint: give a file path, got "):
        sim(mix, WhiteNoise(), particles=200, collisions=2, checkpoint=bad)
