"""EDMD checkpoints (the DSMC machinery): bit-for-bit resume after kill -9,
refusal of bad files, replicas; and the ``granmix md`` command."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from granmix import Mixture, ParameterError, WhiteNoise
from granmix.md import Config, Replica, default_kicks, simulate

MIX = Mixture.binary(2.0, 0.8, 1.0, 0.8, dim=3, packing=0.25)
RUN = dict(particles=1000, collisions=100, burn_in=5, seed=7)


def _json(res):
    return json.dumps(res.physics())


def _config(**changes):
    base = dict(mixture=MIX, heating=WhiteNoise(), particles=600, collisions=12.0, burn_in=2.0,
                step=0.5, samples=1.0, seed=3, replica=0)
    base.update(changes)
    return Config(**base)


def test_state_roundtrip_continues_identically():
    a = Replica(_config())
    while not a.done:
        a.advance(a.n_steps)
    b = Replica(_config())
    b.advance(7)
    c = Replica(_config())
    c.load_bytes(b.to_bytes())
    c.advance(3)
    while not c.done:
        c.advance(5)
    for name in Replica.STATE:
        if name != "wall":
            assert np.array_equal(getattr(a, name), getattr(c, name)), name
    assert a.tally[4] > 0 and a.tally[7] > 0  # kicks and recentering rebuilds ran


def test_kill_9_and_resume_is_bit_for_bit(tmp_path):
    reference = simulate(MIX, WhiteNoise(), **RUN)
    ckpt = tmp_path / "run.ckpt"
    script = textwrap.dedent(f"""
        from granmix import Mixture, WhiteNoise
        from granmix.md import simulate
        mix = Mixture.binary(2.0, 0.8, 1.0, 0.8, dim=3, packing=0.25)
        simulate(mix, WhiteNoise(), checkpoint={str(ckpt)!r}, checkpoint_interval=0.01,
                 resume=True, **{RUN!r})
    """)
    killed = 0
    for delay in (0.05,):
        proc = subprocess.Popen([sys.executable, "-c", script])
        t0 = time.monotonic()
        mtime = ckpt.stat().st_mtime_ns if ckpt.exists() else None
        while time.monotonic() - t0 < 60 and proc.poll() is None:
            if ckpt.exists() and ckpt.stat().st_mtime_ns != mtime:
                break
            time.sleep(0.01)
        time.sleep(delay)
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            killed += 1
        proc.wait()
    assert ckpt.exists()
    resumed = simulate(MIX, WhiteNoise(), checkpoint=ckpt, resume=True, **RUN)
    assert resumed.run.resumed
    assert _json(resumed) == _json(reference)
    assert killed >= 1


def test_bad_and_foreign_checkpoints_are_refused(tmp_path):
    ckpt = tmp_path / "c.ckpt"
    simulate(MIX, WhiteNoise(), particles=600, collisions=5, burn_in=1, seed=1, checkpoint=ckpt)
    data = ckpt.read_bytes()
    with pytest.raises(ParameterError, match="^checkpoint:.*other parameters"):
        simulate(MIX, WhiteNoise(), particles=600, collisions=5, burn_in=1, seed=2,
                 checkpoint=ckpt, resume=True)
    arr = bytearray(data)
    for k in (3, 2):  # bytes inside the arrays (one alone may hit a zip header's date)
        arr[len(arr) // k] ^= 0x10
    ckpt.write_bytes(bytes(arr))
    with pytest.raises(ParameterError, match="^checkpoint:"):
        simulate(MIX, WhiteNoise(), particles=600, collisions=5, burn_in=1, seed=1,
                 checkpoint=ckpt, resume=True)
    assert ckpt.read_bytes() == bytes(arr)
    # a DSMC checkpoint is not an EDMD one
    from granmix.dsmc import simulate as dsmc
    other = tmp_path / "d.ckpt"
    dsmc(MIX, WhiteNoise(), particles=2000, collisions=2, burn_in=1, checkpoint=other)
    with pytest.raises(ParameterError, match="^checkpoint:.*not a granmix EDMD checkpoint"):
        simulate(MIX, WhiteNoise(), particles=600, collisions=5, burn_in=1, seed=1,
                 checkpoint=other, resume=True)


def test_md_command_json_keys(capsys):
    from granmix.cli import main
    with pytest.raises(SystemExit) as exc:
        main(["md", "--mass", "1", "2", "--alpha", "0.9", "--packing", "0.2", "--particles",
              "800", "--collisions", "20", "--burn-in", "2", "--json", "--quiet",
              "--no-series"])
    assert exc.value.code == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("temperature_ratio", "temperature_ratio_err", "temperatures", "a2",
                "collisions", "collisions_per_second", "pressure", "chi_measured",
                "homogeneous", "packing", "tc_collisions", "success", "message"):
        assert key in out
    assert out["success"] is True
    assert out["homogeneous"] is True and "gr" not in out
    assert 0.8 < out["temperature_ratio"] < 1.0


def test_a_run_still_drifting_is_no_steady_state():
    """Started ten times too hot with no burn-in, the temperatures still fall during the
    production: the same stationarity check as DSMC marks the result."""
    from granmix.dsmc import DSMCResult

    res = simulate(MIX, WhiteNoise(), particles=600, collisions=12, burn_in=0, seed=2,
                   initial_temperatures=[15.0, 15.0])
    assert isinstance(res, DSMCResult)
    assert not res.success and res.message.startswith("not stationary")


def test_workers_write_one_checkpoint_per_replica(tmp_path):
    ckpt = tmp_path / "w.ckpt"
    kw = dict(particles=500, collisions=10, burn_in=1, seed=1, workers=2, checkpoint=ckpt)
    a = simulate(MIX, WhiteNoise(), **kw)
    assert a.run.replicas == 2
    assert (tmp_path / "w.ckpt.r0").exists() and (tmp_path / "w.ckpt.r1").exists()
    # replica 1 alone (its own seed stream) is the second half of the pair
    one = Replica(Config(mixture=MIX, heating=WhiteNoise(), particles=500, collisions=5.0,
                         burn_in=1.0, step=1.0, samples=1.0, seed=1, replica=1,
                         kicks=default_kicks(MIX)))
    blob = (tmp_path / "w.ckpt.r1").read_bytes()
    one.load_bytes(blob)
    assert one.done


@pytest.mark.parametrize("args, name", [
    (("--particles", "500"), "packing"),
    (("--packing", "0.6", "--particles", "500"), "packing"),
    (("--packing", "0.2", "--heating", "tracer"), "heating"),
    (("--packing", "0.2", "--kicks", "0"), "kicks"),
    (("--packing", "0.2", "--particles", "8"), "particles"),
])
def test_md_bad_input_exits_2_naming_the_parameter(args, name, capsys):
    from granmix.cli import main
    with pytest.raises(SystemExit) as exc:
        main(["md", "--quiet", "--alpha", "0.9", *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"Error: {name}:"), err
    assert len(err.strip().splitlines()) == 1


def test_checkpoint_of_an_older_format_is_refused_with_one_line():
    import io

    rep = Replica(_config())
    with np.load(io.BytesIO(rep.to_bytes()), allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(str(arrays.pop("header")[()]))
    header["version"] = Replica.FORMAT_VERSION - 1
    buf = io.BytesIO()
    np.savez(buf, header=np.array(json.dumps(header)), **arrays)
    fresh = Replica(_config())
    old, now = Replica.FORMAT_VERSION - 1, Replica.FORMAT_VERSION
    with pytest.raises(ParameterError, match=f"format version {old}, this granmix reads version "
                                             f"{now}"):
        fresh.load_bytes(buf.getvalue())


@pytest.mark.parametrize("engine", ["md", "dsmc"])
def test_an_unusable_checkpoint_name_is_one_checkpoint_error(engine, tmp_path, capsys):
    """A name longer than the file system allows (ENAMETOOLONG on its first stat)
    is refused as the checkpoint's error, the same for both engines, before any work."""
    from granmix.cli import main

    name = str(tmp_path / ("x" * 300))
    extra = ["--packing", "0.1"] if engine == "md" else []
    with pytest.raises(SystemExit) as info:
        main([engine, "--mass", "1", "2", "--alpha", "0.9", *extra, "--particles", "200",
              "--collisions", "4", "--burn-in", "1", "-q", "--checkpoint", name])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1
    assert err.startswith("Error: checkpoint: cannot write ") and "name too long" in err
