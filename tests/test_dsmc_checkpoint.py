"""Checkpoints: atomic, refused when bad, and a killed-and-resumed run is bit for bit."""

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
from granmix.dsmc import simulate
from granmix.dsmc._engine import Config, Replica

MIX = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
RUN = dict(particles=20000, collisions=300, burn_in=10, seed=7)


def _json(res):
    return json.dumps(res.physics())


def _config(**changes):
    base = dict(mixture=MIX, heating=WhiteNoise(), particles=2000, collisions=20.0, burn_in=4.0,
                step=0.5, samples=1.0, seed=3, replica=0)
    base.update(changes)
    return Config(**base)


def test_state_roundtrip_continues_identically():
    a = Replica(_config())
    while not a.done:
        a.advance(a.n_steps)
    b = Replica(_config())
    b.advance(7)
    blob = b.to_bytes()
    c = Replica(_config())
    c.load_bytes(blob)
    c.advance(3)
    while not c.done:
        c.advance(5)
    assert a.steps_done == c.steps_done == a.n_steps
    for name in Replica.STATE:
        if name != "wall":
            assert np.array_equal(getattr(a, name), getattr(c, name)), name


def test_kill_9_and_resume_is_bit_for_bit(tmp_path):
    reference = simulate(MIX, WhiteNoise(), **RUN)
    ckpt = tmp_path / "run.ckpt"
    script = textwrap.dedent(f"""
        from granmix import Mixture, WhiteNoise
        from granmix.dsmc import simulate
        mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
        simulate(mix, WhiteNoise(), checkpoint={str(ckpt)!r}, checkpoint_interval=0.01,
                 resume=True, **{RUN!r})
    """)
    killed = 0
    for delay in (0.02, 0.25):
        proc = subprocess.Popen([sys.executable, "-c", script])
        t0 = time.monotonic()
        mtime = ckpt.stat().st_mtime_ns if ckpt.exists() else None
        # wait for a (new) checkpoint, then kill at an arbitrary moment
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
    # no temporary files left behind by the atomic writer of the finished run
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == \
        ["run.ckpt"]


def test_resume_without_file_starts_afresh(tmp_path):
    ckpt = tmp_path / "new.ckpt"
    res = simulate(MIX, WhiteNoise(), particles=2000, collisions=10, burn_in=2, seed=1,
                   checkpoint=ckpt, resume=True)
    assert not res.run.resumed
    assert any("starting afresh" in m for m in res.messages)
    assert ckpt.exists()
    plain = simulate(MIX, WhiteNoise(), particles=2000, collisions=10, burn_in=2, seed=1)
    assert _json(plain) == _json(res)
    again = simulate(MIX, WhiteNoise(), particles=2000, collisions=10, burn_in=2, seed=1,
                     checkpoint=ckpt, resume=True)
    assert again.run.resumed and _json(again) == _json(plain)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "flip", "empty"])
def test_corrupt_checkpoint_is_refused_and_left_untouched(tmp_path, damage):
    ckpt = tmp_path / "c.ckpt"
    simulate(MIX, WhiteNoise(), particles=2000, collisions=10, burn_in=2, seed=1,
             checkpoint=ckpt)
    data = ckpt.read_bytes()
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "garbage":
        data = b"not a checkpoint at all" * 10
    elif damage == "flip":
        # change one velocity bit deep inside the file: the checksum catches it
        arr = bytearray(data)
        arr[len(arr) // 3] ^= 0x10
        data = bytes(arr)
    else:
        data = b""
    ckpt.write_bytes(data)
    with pytest.raises(ParameterError, match="^checkpoint:"):
        simulate(MIX, WhiteNoise(), particles=2000, collisions=10, burn_in=2, seed=1,
                 checkpoint=ckpt, resume=True)
    assert ckpt.read_bytes() == data


def test_mismatched_checkpoint_is_refused(tmp_path):
    ckpt = tmp_path / "m.ckpt"
    simulate(MIX, WhiteNoise(), particles=2000, collisions=10, burn_in=2, seed=1,
             checkpoint=ckpt)
    data = ckpt.read_bytes()
    with pytest.raises(ParameterError, match="^checkpoint:.*other parameters"):
        simulate(MIX, WhiteNoise(), particles=2000, collisions=10, burn_in=2, seed=2,
                 checkpoint=ckpt, resume=True)
    with pytest.raises(ParameterError, match="^checkpoint:.*other parameters"):
        simulate(MIX.replace(mass=np.array([1.0, 3.0])), WhiteNoise(), particles=2000,
                 collisions=10, burn_in=2, seed=1, checkpoint=ckpt, resume=True)
    assert ckpt.read_bytes() == data


def test_workers_write_one_checkpoint_per_replica(tmp_path):
    ckpt = tmp_path / "w.ckpt"
    a = simulate(MIX, WhiteNoise(), particles=2000, collisions=20, burn_in=2, seed=1,
                 workers=2, checkpoint=ckpt)
    assert (tmp_path / "w.ckpt.r0").exists() and (tmp_path / "w.ckpt.r1").exists()
    b = simulate(MIX, WhiteNoise(), particles=2000, collisions=20, burn_in=2, seed=1,
                 workers=2, checkpoint=ckpt, resume=True)
    assert b.run.resumed and _json(a) == _json(b)


def _workers_of(pid):
    """The pids of the spawned worker processes of process ``pid`` (from /proc)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmd = fh.read()
        except OSError:
            continue
        if ppid == pid and b"spawn_main" in cmd:
            found.append(int(entry))
    return found


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
def test_a_worker_killed_mid_run_is_one_line_and_exit_1(tmp_path):
    """A worker killed (as the kernel does for memory) raised BrokenProcessPool with a
    traceback; it is now one line naming the workers and saying why, exit status 1."""
    proc = subprocess.Popen([sys.executable, "-m", "granmix", "dsmc", "--mass", "1", "2",
                             "--alpha", "0.9", "--particles", "20000", "--collisions", "4000",
                             "--workers", "2", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    t0 = time.monotonic()
    workers = []
    while time.monotonic() - t0 < 120 and proc.poll() is None and len(workers) < 2:
        workers = _workers_of(proc.pid)
        time.sleep(0.05)
    assert workers, "no worker started"
    time.sleep(0.5)
    os.kill(workers[0], signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: workers: a worker process stopped"), err
    assert "Traceback" not in err


def test_a_script_without_a_main_guard_is_told_so(tmp_path):
    """A script of the user's that runs several workers at its top level: the spawned
    workers import it again and fail; the run says what to do."""
    script = tmp_path / "run.py"
    script.write_text("from granmix import Mixture, WhiteNoise\n"
                      "from granmix.dsmc import simulate\n"
                      "simulate(Mixture.binary(2.0, restitution=0.9), WhiteNoise(), "
                      "particles=2000, collisions=10, workers=2)\n")
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert res.returncode != 0
    assert res.stderr.strip().splitlines()[-1].startswith("granmix.errors.WorkerError: ")
    assert 'if __name__ == "__main__":' in res.stderr.strip().splitlines()[-1]
