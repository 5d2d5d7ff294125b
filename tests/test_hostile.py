"""Hostile inputs and injected faults: one clear line and exit 2 for bad input, exit 1
with the reason where there is no steady state, nothing silently wrong, nothing lost.

Every case is a parameter of a few tests, so that the module counts what it tries:
``HOSTILE_CLI`` (command lines), ``HOSTILE_TABLES`` (``ratio --table`` files),
``HOSTILE_LIBRARY`` (API calls), and the faults below (symlinks, FIFOs, devices, a
path under a regular file, injected read-only and full file systems, tampered,
truncated and wrong-shape records, locks held by another run, kill -9 of parents).
"""

from __future__ import annotations

import errno
import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from types import SimpleNamespace

import numpy as np
import pytest

from granmix import ElasticBath, FreeCooling, Mixture, Tracer, WhiteNoise
from granmix._atomic import atomic_write_text, check_writable
from granmix.cli import main
from granmix.errors import OutputError, ParameterError, RecordWarning
from granmix.theory import steady_state


def cli(capsys, *args):
    """Run ``granmix ARGS`` in this process: (exit status, stdout, stderr)."""
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out = capsys.readouterr()
    return info.value.code, out.out, out.err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ------------------------------------------------------------ command lines
#: (arguments, exit status, text the one error line must contain; None: exit 0/1 checks)
HOSTILE_CLI = [
    (["ratio", "--mass", "1", "2", "--mass", "3", "4", "--alpha", "0.9"], 2, "mass"),
    (["ratio", "--mass", "1", "2", "3", "--alpha", "11=0.8", "22=0.8"], 2, "12, 13, 23, 33"),
    (["ratio", "--mass", "1", "2", "--alpha", "12=0.8", "21=0.7", "11=1", "22=1"], 2, "alpha"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--alpha", "0.8"], 2, "alpha"),
    (["ratio", "--mass", "1", "2"], 2, "--alpha is required"),
    (["ratio", "--mass", "1", "nan", "--alpha", "0.9"], 2, "mass"),
    (["ratio", "--mass", "1", "1e309", "--alpha", "0.9"], 2, "mass"),
    (["ratio", "--mass", "1", "2", "--alpha", "-0.1"], 2, "alpha"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "12="], 2, "alpha"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--number-density", "0", "0"], 2, "number_density"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--chi", "bmcsl", "--packing", "0.8"], 2,
     "packing"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--dim", "0"], 2, "dim"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--noise", "inf"], 2, "noise"),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--out", "x.csv"], 2, "out"),
    (["ratio", "--mass", "1", "2", "--alpha", "1", "--json"], 1, None),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--dim", "342", "--json"], 0, None),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--dim", "100000", "--json"], 1, None),
    # T_i grows as m_i: gamma = 1.144 m1/m2, found by the scan around m1/m2
    (["ratio", "--mass", "1", "1e308", "--alpha", "0.9", "--json"], 0, None),
    (["ratio", "--mass", "1", "2", "--alpha", "0.9", "--noise", "1e308", "--json"], 0, None),
    (["ratio", "--mass", "1e-300", "2e-300", "--alpha", "0.9", "--json"], 0, None),
    (["ratio", "--alpha", "0.9", "--heating", "free-cooling", "--temperature", "1e300",
      "--json"], 0, None),
    (["ratio", "--alpha", "0.9", "--heating", "free-cooling", "--temperature", "1e-300",
      "--json"], 0, None),
    (["ratio", "--alpha", "0.9", "--heating", "free-cooling", "--temperature", "1.7e308",
      "--json"], 0, None),
    (["dsmc", "--mass", "1", "2", "--alpha", "1", "--particles", "2000", "--collisions", "20",
      "--quiet"], 1, "no steady state"),
    (["dsmc", "--alpha", "0.9", "--particles", "10000000000", "--quiet"], 2, "particles"),
    (["dsmc", "--alpha", "0.9", "--collisions", "1e30", "--quiet"], 2, "collisions"),
    (["dsmc", "--alpha", "0.9", "--burn-in", "1e30", "--quiet"], 2, "collisions"),
    (["dsmc", "--alpha", "0.9", "--step", "1e-300", "--quiet"], 2, "step"),
    (["dsmc", "--alpha", "0.9", "--workers", "0", "--quiet"], 2, "workers"),
    (["dsmc", "--alpha", "0.9", "--resume", "--quiet"], 2, "resume"),
    (["sweep", "missing.toml"], 2, "spec"),
]


@pytest.mark.parametrize("args,status,text", HOSTILE_CLI,
                         ids=[" ".join(a)[:60] for a, _, _ in HOSTILE_CLI])
def test_hostile_command_lines(capsys, tmp_path, monkeypatch, args, status, text):
    monkeypatch.chdir(tmp_path)
    code, out, err = cli(capsys, *args)
    assert code == status, err
    if text is not None:
        assert text in one_line(err)
        return
    data = json.loads(out)
    if status == 0:
        assert data["success"] is True
        assert all(np.isfinite(data["temperatures"])) and np.isfinite(data["cooling_rate"])
        assert all(t > 0 for t in data["temperatures"]) and data["cooling_rate"] > 0
    else:  # no steady state: no number, a reason
        assert data["success"] is False and data["temperature_ratio"] is None
        assert data["message"]


def test_scaled_units_are_exact():
    # T_i scale with the masses and as noise^(2/3); zeta as sqrt(T): an independent route
    mix = Mixture.binary(3.0, 1.0, 1.0, 0.8)
    base = steady_state(mix, WhiteNoise(1.0))
    big = steady_state(mix.replace(mass=mix.mass * 1e300), WhiteNoise(1.0))
    assert big.success and big.temperature_ratio == pytest.approx(base.temperature_ratio,
                                                                  rel=1e-12)
    np.testing.assert_allclose(big.temperatures, base.temperatures * 1e300, rtol=1e-12)
    loud = steady_state(mix, WhiteNoise(1e300))
    np.testing.assert_allclose(loud.temperatures, base.temperatures * 1e200, rtol=1e-12)
    np.testing.assert_allclose(loud.cooling_rates, base.cooling_rates * 1e100, rtol=1e-12)


# ------------------------------------------------------------------ tables
#: (file contents as bytes, extra arguments, exit status, text in the error or output)
HOSTILE_TABLES = [
    (b"\xef\xbb\xbfmass2,alpha12\n2,0.8\n", [], 0, "temperature_ratio"),
    (b"mass2,alpha12\n2,0.8\n3\n", [], 2, "line 3"),
    (b"mass2,alpha12\n2,0.8\n3,0.8,9\n", [], 2, "line 3"),
    (b"mass2,mass2\n2,3\n", [], 2, "appears twice"),
    (b"mass2,alpha12,alpha21\n2,0.8,0.8\n", [], 2, "same pair"),
    (b"mass2,sigma_2\n2,1\n", [], 2, "sigma_2"),
    (b"mass2,alpha12\n2,0.8\nx,0.8\n", [], 2, "line 3"),
    (b"mass2,alpha12\n2,0.8\n3,1.5\n", [], 2, "line 3"),
    (b"mass2,alpha12\n2,0.8\n-1,0.8\n", [], 2, "line 3"),
    (b"", [], 2, "empty"),
    (b"mass2,alpha12\n\xff\xfe,1\n", [], 2, "UTF-8"),
    (b"mass2\n2\n", ["--alpha", ""], 2, "alpha"),
    (b"mass2,alpha12\n2,0.8\n", ["--alpha", "12=0.8"], 2, "alpha"),
    (b"mass2,dim\n2,2.5\n", [], 2, "integer"),
    (b"mass2,heating\n2,sunshine\n", [], 2, "heating"),
]


@pytest.mark.parametrize("data,extra,status,text", HOSTILE_TABLES,
                         ids=[repr(d[:24]) for d, _, _, _ in HOSTILE_TABLES])
def test_hostile_tables(capsys, tmp_path, data, extra, status, text):
    table = tmp_path / "t.csv"
    table.write_bytes(data)
    extra = extra or ["--alpha", "0.9"]
    code, out, err = cli(capsys, "ratio", "--table", str(table), *[e for e in extra if e])
    assert code == status, err
    assert text in (out if status == 0 else one_line(err))


def test_table_failures_are_visible_and_every_row_is_written(capsys, tmp_path):
    table = tmp_path / "t.csv"
    table.write_text("mass2,alpha11,alpha22,alpha12\n2,0.8,0.8,0.8\n2,1,1,1\n3,0.9,0.9,0.9\n")
    code, out, err = cli(capsys, "ratio", "--table", str(table), "--out", str(tmp_path / "o.csv"))
    assert code == 1
    import pandas as pd

    got = pd.read_csv(tmp_path / "o.csv")
    assert list(got["success"]) == [True, False, True]
    assert np.isnan(got["temperature_ratio"][1]) and "no steady state" in got["message"][1]
    assert got["temperature_ratio"][0] == steady_state(
        Mixture.binary(2.0, 1, 1, 0.8), WhiteNoise()).temperature_ratio


def test_table_of_three_species_has_every_ratio(capsys, tmp_path):
    table = tmp_path / "t.csv"
    table.write_text("mass1,mass2,mass3,alpha13\n1,2,4,0.7\n")
    code, out, err = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.9")
    assert code == 0, err
    header, row = out.strip().splitlines()
    values = dict(zip(header.split(","), row.split(",")))
    expect = steady_state(Mixture.create([1, 2, 4], restitution={"*": 0.9, "13": 0.7}),
                          WhiteNoise())
    T = [float(values[f"T{i}"]) for i in (1, 2, 3)]
    np.testing.assert_allclose(T, expect.temperatures, rtol=1e-10)
    assert float(values["ratio23"]) == pytest.approx(T[1] / T[2], rel=1e-15)
    assert float(values["ratio13"]) == pytest.approx(T[0] / T[2], rel=1e-15)


# ----------------------------------------------------------------- library
def _raises(param, fn):
    with pytest.raises(ParameterError) as info:
        fn()
    assert info.value.param == param, str(info.value)


HOSTILE_LIBRARY = [
    ("alpha", lambda: Mixture.create([1, 2], restitution=np.full((3, 3), 0.9))),
    ("diameter", lambda: Mixture.create(np.ones((3, 2)), np.ones((4, 2)))),
    ("alpha", lambda: Mixture.create(np.ones((3, 2)), restitution=np.full(4, 0.9))),
    ("packing", lambda: Mixture.create(np.ones((3, 2)), packing=np.full(4, 0.1),
                                       correlation="bmcsl")),
    ("alpha", lambda: Mixture.create([1, 2, 3], restitution={"11": 0.8, "22": 0.8})),
    ("alpha", lambda: Mixture.create([1, 2], restitution={"12": 0.8, "21": 0.7, "11": 1,
                                                          "22": 1})),
    ("alpha", lambda: Mixture.create([1, 2], restitution={"1x": 0.8})),
]


@pytest.mark.parametrize("param,call", HOSTILE_LIBRARY)
def test_hostile_library_calls(param, call):
    _raises(param, call)


def test_parameter_error_carries_its_parameter():
    import pickle

    import granmix.mixture

    assert granmix.mixture.ParameterError is ParameterError
    exc = ParameterError("noise", "must be > 0")
    assert (exc.param, exc.reason, str(exc)) == ("noise", "must be > 0", "noise: must be > 0")
    again = pickle.loads(pickle.dumps(exc))
    assert (again.param, str(again)) == ("noise", "noise: must be > 0")
    assert ParameterError("mass: give one value per species").param == "mass"


# --------------------------------------------------------- files: the writer
def test_writer_follows_symlinks(tmp_path):
    target = tmp_path / "real.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    atomic_write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "sub" / "made.csv")
    atomic_write_text(dangling, "x")
    assert dangling.is_symlink() and (tmp_path / "sub" / "made.csv").read_text() == "x"


def test_writer_keeps_umask_and_mode(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "new.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.txt").stat().st_mode) == 0o640
    kept = tmp_path / "kept.txt"
    kept.write_text("x")
    kept.chmod(0o604)
    atomic_write_text(kept, "y")
    assert stat.S_IMODE(kept.stat().st_mode) == 0o604


def test_writer_writes_devices_and_fifos_directly(tmp_path):
    atomic_write_text("/dev/null", "x")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="nothing reads"):
        atomic_write_text(fifo, "x")
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        atomic_write_text(fifo, "hello")
        assert os.read(reader, 100) == b"hello"
    finally:
        os.close(reader)
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_full_device_is_one_line(capsys, tmp_path):
    table = tmp_path / "t.csv"
    table.write_text("mass2\n2\n")
    code, _, err = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.9", "--out",
                       "/dev/full")
    assert code == 2 and "no space left" in one_line(err)
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


#: injected OS failures: (function of the writer to break, errno, words of the message)
FAULTS = [("replace", errno.EROFS, "read-only"), ("replace", errno.ENOSPC, "no space"),
          ("fsync", errno.ENOSPC, "no space"), ("replace", errno.EACCES, "permission"),
          ("mkstemp", errno.EROFS, "read-only")]


@pytest.mark.parametrize("where,code,words", FAULTS)
def test_injected_write_failures_leave_the_target(capsys, tmp_path, monkeypatch, where, code,
                                                  words):
    import tempfile

    out = tmp_path / "o.csv"
    out.write_text("mass2,T1,success,message\nold\n")
    table = tmp_path / "t.csv"
    table.write_text("mass2\n2\n")

    def fail(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    module = {"mkstemp": tempfile}.get(where, os)
    monkeypatch.setattr(module, where, fail)
    status, _, err = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.9", "--out",
                         str(out))
    assert status == 2 and words in one_line(err)
    assert out.read_text() == "mass2,T1,success,message\nold\n"
    monkeypatch.undo()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_path_under_a_regular_file(capsys, tmp_path):
    (tmp_path / "file").write_text("x")
    table = tmp_path / "t.csv"
    table.write_text("mass2\n2\n")
    for args in (["ratio", "--table", str(table), "--alpha", "0.9", "--out",
                  str(tmp_path / "file" / "o.csv")],
                 ["dsmc", "--alpha", "0.9", "--checkpoint", str(tmp_path / "file" / "c"),
                  "--quiet"],
                 ["reproduce", "--quick", "--no-dsmc", "--out", str(tmp_path / "file" / "r")]):
        code, _, err = cli(capsys, *args)
        assert code == 2 and "file, not a folder" in one_line(err), args


def test_no_overwrite_of_foreign_files(capsys, tmp_path):
    precious = tmp_path / "precious.txt"
    precious.write_text("my thesis")
    table = tmp_path / "t.csv"
    table.write_text("mass2\n2\n")
    code, _, err = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.9", "--out",
                       str(precious))
    assert code == 2 and "--force" in one_line(err) and precious.read_text() == "my thesis"
    code, _, err = cli(capsys, "dsmc", "--alpha", "0.9", "--checkpoint", str(precious),
                       "--quiet")
    assert code == 2 and "--force" in one_line(err) and precious.read_text() == "my thesis"
    code, _, _ = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.9", "--out",
                     str(precious), "--force")
    assert code == 0 and "temperature_ratio" in precious.read_text()
    # granmix's own output is replaced without --force
    code, _, _ = cli(capsys, "ratio", "--table", str(table), "--alpha", "0.8", "--out",
                     str(precious))
    assert code == 0 and "0.8" in precious.read_text()


def test_checkpoint_locked_by_another_run(capsys, tmp_path):
    import fcntl

    ckpt = tmp_path / "run.ckpt"
    with open(tmp_path / ".run.ckpt.lock", "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        code, _, err = cli(capsys, "dsmc", "--alpha", "0.9", "--checkpoint", str(ckpt),
                           "--quiet")
    assert code == 2 and "another granmix run" in one_line(err)


def test_failing_later_checkpoint_write_warns_and_goes_on(tmp_path, monkeypatch):
    from granmix.dsmc import _run as run_module
    from granmix.dsmc import simulate

    calls = []

    def full(path, data, **options):
        calls.append(path)
        raise OutputError("checkpoint", f"cannot write {path}: no space left on the device")

    monkeypatch.setattr(run_module, "atomic_write_bytes", full)
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9)
    res = simulate(mix, WhiteNoise(), particles=200, collisions=4, burn_in=1, seed=3,
                   checkpoint=tmp_path / "c.ckpt", checkpoint_interval=1e-9)
    assert calls and np.isfinite(res.temperature_ratio)
    assert any("no space left" in m and "goes on" in m for m in res.messages)


# ------------------------------------------------------ stored records
def _fake_result(n=2, gamma=0.75):
    return SimpleNamespace(temperature_ratio=gamma, temperature_ratio_err=0.01,
                           temperatures=[gamma, 1.0][:n], temperatures_err=[0.01] * n,
                           a2=[0.0] * n, a2_err=[0.001] * n,
                           collision_counts=np.ones((n, n), dtype=np.int64), wall_seconds=0.1,
                           collisions_per_second=1e6, seed=1, particles=100, success=True,
                           message="stationary")


def fake_simulate(mixture, heating, **kwargs):
    """A stand-in DSMC engine: gamma = 0.75 at every point."""
    return _fake_result(mixture.n_species)


SWEEP = textwrap.dedent("""\
    title = "hostile"
    [mixture]
    alpha = 0.9
    [axes]
    mass_ratio = [1.0, 2.0]
    [compute]
    theory = true
    dsmc = {particles = 100, collisions = 4, seed = 1}
    """)

#: (how a stored point file is spoiled, what the warning says)
TAMPER = [
    (lambda t: t.replace('"temperature_ratio": 0.75', '"temperature_ratio": 42'), "checksum"),
    (lambda t: t[: len(t) // 2], "not valid JSON"),
    (lambda t: "", "empty"),
    (lambda t: json.dumps({"result": {"temperature_ratio": 42}}), "no checksum"),
]


@pytest.mark.parametrize("spoil,words", TAMPER)
def test_tampered_sweep_points_are_recomputed(tmp_path, spoil, words):
    from granmix.sweep import parse_spec, run_sweep, store_path

    spec = parse_spec(SWEEP, source="h.toml")
    out = tmp_path / "r.nc"
    first = run_sweep(spec, out, workers=1, engine="test_hostile:fake_simulate")
    point = sorted(store_path(out).glob("dsmc-*.json"))[0]
    point.write_text(spoil(point.read_text()))
    with pytest.warns(RecordWarning, match=words):
        again = run_sweep(spec, out, workers=1, engine="test_hostile:fake_simulate")
    assert list(again["dsmc_temperature_ratio"].values) == [0.75, 0.75]
    assert list(first["dsmc_temperature_ratio"].values) == [0.75, 0.75]


def test_wrong_shape_and_truncated_theory_are_recomputed(tmp_path):
    from granmix._records import read_record, write_record
    from granmix.sweep import parse_spec, run_sweep, store_path
    from granmix.sweep._runner import point_check

    spec = parse_spec(SWEEP, source="h.toml")
    out = tmp_path / "r.nc"
    run_sweep(spec, out, workers=1, engine="test_hostile:fake_simulate")
    theory = next(store_path(out).glob("theory-*.npz"))
    theory.write_bytes(theory.read_bytes()[:100])
    point = sorted(store_path(out).glob("dsmc-*.json"))[0]
    body = read_record(point)
    body["result"]["temperatures"] = [1.0, 2.0, 3.0]
    write_record(point, body)  # a sound checksum, the wrong shape
    with pytest.warns(RecordWarning) as record:
        ds = run_sweep(spec, out, workers=1, engine="test_hostile:fake_simulate")
    text = " ".join(str(w.message) for w in record)
    assert "truncated or corrupt" in text and "wrong shape" in text
    assert bool(ds["theory_success"].all()) and ds["dsmc_temperatures"].shape == (2, 2)
    assert point_check(2)(read_record(point))


def test_tampered_reproduction_cache_is_recomputed(tmp_path):
    from granmix.figures import Case
    from granmix.figures._points import compute_points
    from granmix.runs import RunSize

    calls = []

    def engine(task):
        calls.append(task.point)
        return {"temperature_ratio": 0.5, "temperature_ratio_err": 0.01}

    case = Case(heating="white-noise", mass_ratio=2.0, alpha11=0.9, alpha22=0.9, alpha12=0.9)
    settings = RunSize(particles=100, collisions=4)
    compute_points([case], settings, cache_dir=tmp_path, workers=1, point_function=engine)
    entry = next(tmp_path.rglob("*.json"))
    entry.write_text(entry.read_text().replace('"temperature_ratio": 0.5',
                                               '"temperature_ratio": 42'))
    with pytest.warns(RecordWarning, match="checksum"):
        res = compute_points([case], settings, cache_dir=tmp_path, workers=1,
                             point_function=engine)
    assert res[case].gamma == 0.5 and len(calls) == 2
    res = compute_points([case], settings, cache_dir=tmp_path, workers=1,
                         point_function=engine)
    assert res[case].cached and len(calls) == 2


def test_sweep_output_refusals(capsys, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(SWEEP)
    code, _, err = cli(capsys, "sweep", str(spec), "--out", str(tmp_path / "x.csv"), "--csv",
                       "-q")
    assert code == 2 and "csv" in one_line(err)
    import h5netcdf

    foreign = tmp_path / "foreign.nc"
    with h5netcdf.File(foreign, "w") as fh:
        fh.attrs["title"] = "not granmix"
    before = foreign.read_bytes()
    code, _, err = cli(capsys, "sweep", str(spec), "--out", str(foreign), "-q")
    assert code == 2 and "--force" in one_line(err) and foreign.read_bytes() == before
    spec.write_bytes(b"title = \"caf\xe9\"\n")
    code, _, err = cli(capsys, "sweep", str(spec), "-q")
    assert code == 2 and "UTF-8" in one_line(err)


DASK = [
    (["--scheduler-file", "missing.json", "--connect-timeout", "3"], "does not exist"),
    (["--scheduler-file", "garbage.json"], "not a Dask scheduler file"),
    (["--scheduler-file", "noaddress.json"], "no scheduler address"),
    (["--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "-1"], "connect-timeout"),
]


@pytest.mark.parametrize("args,words", DASK)
def test_dask_connection_problems_are_one_line(capsys, tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(SWEEP)
    (tmp_path / "garbage.json").write_bytes(b"\x00{not json")
    (tmp_path / "noaddress.json").write_text('{"type": "Scheduler"}')
    start = time.monotonic()
    code, _, err = cli(capsys, "sweep", "s.toml", "-q", *args)
    assert code == 2 and words in one_line(err)
    assert time.monotonic() - start < 30


# --------------------------------------------------------------- kill -9
def _children(pid):
    import psutil

    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def test_workers_exit_when_the_parent_is_killed(tmp_path):
    import psutil

    proc = subprocess.Popen([sys.executable, "-m", "granmix", "dsmc", "--alpha", "0.9",
                             "--particles", "2000", "--collisions", "1e6", "--workers", "2",
                             "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        workers = []
        while time.monotonic() < deadline:
            workers = [c for c in _children(proc.pid) if "spawn_main" in " ".join(c.cmdline())]
            if len(workers) == 2:
                break
            time.sleep(0.2)
        assert len(workers) == 2, "the workers did not start"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        gone, alive = psutil.wait_procs(workers, timeout=20)
        assert not alive, f"orphaned workers still running: {alive}"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        for child in _children(proc.pid):
            child.kill()


def test_check_writable_refuses_a_folder(tmp_path):
    with pytest.raises(OutputError, match="is a folder"):
        check_writable(tmp_path, param="out")


def test_the_writability_check_leaves_no_folder_behind(tmp_path, capsys):
    """The check before a run made the folders of its target and left them: a
    reproduction refused for its cache left an empty --out folder."""
    check_writable(tmp_path / "a" / "b" / "file.nc", param="out")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "userfile").write_text("mine")
    code, _, err = cli(capsys, "reproduce", "--quick", "--no-dsmc", "--no-progress", "--out",
                       str(tmp_path / "new" / "out"), "--cache",
                       str(tmp_path / "userfile" / "c"))
    assert code == 2 and "cache" in one_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["userfile"]
    # a run that goes on makes its folders as it writes (the checkpoint's lock included)
    code, _, err = cli(capsys, "dsmc", "--mass", "1", "2", "--alpha", "0.9", "--particles",
                       "200", "--collisions", "4", "--quiet", "--checkpoint",
                       str(tmp_path / "c" / "d" / "ck"))
    assert code in (0, 1), err
    assert (tmp_path / "c" / "d" / "ck").is_file()


# ------------------------------------------------ N species in scaled units
_THREE = Mixture.create([1.0, 2.0, 4.0], [1.0, 1.2, 0.8], [1.0, 0.5, 0.3], 0.8)


@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling(), ElasticBath(bath=1),
                                     Tracer(tracer=0)], ids=lambda h: type(h).__name__)
@pytest.mark.parametrize("factor", [1e-300, 1e300])
def test_three_species_in_scaled_units(heating, factor):
    # T_i scale with the masses under a white noise, not otherwise: an independent route
    base = steady_state(_THREE, heating)
    big = steady_state(_THREE.replace(mass=_THREE.mass * factor), heating)
    assert base.success and big.success, big.message
    scale = factor if isinstance(heating, WhiteNoise) else 1.0
    np.testing.assert_allclose(big.temperatures, base.temperatures * scale, rtol=1e-11)


@pytest.mark.parametrize("temperature", [1e-300, 1e300])
@pytest.mark.parametrize("kind", [FreeCooling, ElasticBath, Tracer])
def test_three_species_extreme_temperatures(kind, temperature):
    base = steady_state(_THREE, kind(temperature=1.0))
    res = steady_state(_THREE, kind(temperature=temperature))
    assert res.success, res.message
    np.testing.assert_allclose(res.temperatures, base.temperatures * temperature, rtol=1e-11)
    # zeta grows as sqrt(T); a species without forcing in a bath has zeta = 0 up to rounding
    ref = base.cooling_rates * np.sqrt(temperature)
    np.testing.assert_allclose(res.cooling_rates, ref, rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(ref)))


def test_three_species_range_limits_give_reasons():
    loud = steady_state(_THREE, WhiteNoise(1e308))
    base = steady_state(_THREE, WhiteNoise(1.0))
    assert loud.success, loud.message
    np.testing.assert_allclose(loud.temperatures, base.temperatures * 1e308 ** (2 / 3),
                               rtol=1e-11)
    hot = steady_state(_THREE, FreeCooling(1.7e308))  # species 3 is hotter than the maximum
    assert not hot.success and "floating-point range" in str(hot.message)
    assert np.all(np.isnan(hot.temperatures))
    for dim in (100, 342, 500):  # K_d underflows beyond d = 342 unless in logarithms
        res = steady_state(_THREE.replace(dim=dim, diameter=np.ones(3)), WhiteNoise())
        assert res.success and np.all(np.isfinite(res.temperatures)), (dim, res.message)
    wide = steady_state(Mixture.create([1e-300, 2.0, 1e300], restitution=0.9), WhiteNoise())
    assert not wide.success and np.all(np.isnan(wide.temperatures)) and wide.message
    elastic = steady_state(_THREE.replace(restitution=np.ones((3, 3))), WhiteNoise())
    assert not elastic.success and "nothing dissipates" in str(elastic.message)


@pytest.mark.parametrize("args", [
    ["reproduce", "--out"], ["reproduce", "--cache"], ["sweep", "s.toml", "--out"],
    ["dsmc", "--checkpoint"], ["md", "--packing", "0.1", "--checkpoint"], ["dsmc", "--plot"],
    ["ratio", "--table"], ["explore", "--cache"], ["sweep"], ["plot"],
    ["plot", "r.nc", "--x", "alpha", "--out"]])
def test_an_empty_path_is_refused_not_taken_as_the_current_folder(capsys, tmp_path,
                                                                 monkeypatch, args):
    """'' names no file: it was the current folder (reproduce wrote its 26 files there)."""
    monkeypatch.chdir(tmp_path)
    code, _, err = cli(capsys, *args, "")
    assert code == 2 and "give a path, got ''" in one_line(err)
    assert list(tmp_path.iterdir()) == []

@pytest.mark.parametrize("args", [["reproduce", "--out"], ["reproduce", "--cache"],
                                  ["explore", "--no-browser", "--cache"]])
@pytest.mark.parametrize("target", ["/dev/null", "fifo"])
def test_a_folder_option_refuses_a_device_or_fifo(capsys, tmp_path, monkeypatch, args, target):
    """click refuses only a regular file where a folder is meant: explore --cache
    /dev/null started its server, and its first DSMC check failed to write."""
    monkeypatch.chdir(tmp_path)
    if target == "fifo":
        os.mkfifo(tmp_path / "fifo")
    code, _, err = cli(capsys, *args, target)
    what = "a character device" if target == "/dev/null" else "a FIFO"
    assert code == 2 and f"exists and is {what}, not a folder" in one_line(err)


def test_reproduce_in_python_refuses_an_empty_folder_name(tmp_path, monkeypatch):
    from granmix._reproduce import reproduce

    monkeypatch.chdir(tmp_path)
    for kwargs in ({"out": ""}, {"out": tmp_path / "o", "cache_dir": ""}):
        with pytest.raises(ParameterError, match="give a folder path, got ''"):
            reproduce(quick=True, dsmc=False, **kwargs)
    assert list(tmp_path.iterdir()) == []
