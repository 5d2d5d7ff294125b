"""EDMD records in memory independent of the run length: the replica's arrays
and checkpoints do not grow with ``collisions``, the online blocks give the
plain means of the steps and honest error bars, resume stays bit for bit
across block merges and series thinning, old-format checkpoints are refused,
and huge runs are accepted or refused in one line."""

import io
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.signal import lfilter

from granmix import FreeCooling, Mixture, ParameterError, WhiteNoise
from granmix.dsmc import _estimators as E
from granmix.md import Config, Replica, simulate
from granmix.md import _kernels as K
from granmix.md._engine import FORMAT_VERSION, enskog_pair_rates
from granmix.md._run import _combine, _summary, memory_estimate

MIX = Mixture.binary(2.0, 0.8, 1.0, 0.8, dim=3, packing=0.25)


def _config(**changes):
    base = dict(mixture=MIX, heating=WhiteNoise(), particles=400, collisions=12.0, burn_in=2.0,
                step=0.5, samples=1.0, seed=3, replica=0)
    base.update(changes)
    return Config(**base)


def _nbytes(rep):
    """Bytes of every array a replica holds (state, buffers and set-up)."""
    return sum(v.nbytes for v in vars(rep).values() if isinstance(v, np.ndarray)) + sum(
        a.nbytes for a in rep._rec)


def test_replica_memory_does_not_depend_on_collisions():
    short = Replica(_config(collisions=10.0))
    long = Replica(_config(collisions=1e15, burn_in=1e12))
    assert long.n_steps > 2e15
    assert _nbytes(short) == _nbytes(long)
    for rep in (short, long):
        rep.advance(30)
    assert _nbytes(short) == _nbytes(long)
    assert len(short.to_bytes()) == pytest.approx(len(long.to_bytes()), abs=64)
    # the estimate that refuses too large runs does not count the run length either
    a = memory_estimate(MIX, 400, 10.0, 2.0, 0.5)[0]
    b = memory_estimate(MIX, 400, 1e15, 1e12, 0.5)[0]
    assert a == b and a >= _nbytes(short)


class _Capture:
    """Wraps the kernel: keeps a copy of every step's records."""

    def __init__(self, kernel):
        self.kernel = kernel
        self.parts = []

    def __call__(self, *args):
        self.kernel(*args)
        k0 = args[-9]
        self.parts.append((k0, [np.array(a) for a in args[-8:]]))

    def records(self):
        self.parts.sort(key=lambda p: p[0])
        return [np.concatenate([p[1][i] for p in self.parts]) for i in range(8)]


@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling()])
def test_online_blocks_give_the_plain_means_of_the_steps(monkeypatch, heating):
    """The estimates from the blocks against the whole record of the run
    (captured from the kernel): the same means, and error bars close to the
    previous estimator's (20 equal batches of the stored records)."""
    cap = _Capture(K.run_steps)
    monkeypatch.setattr(K, "run_steps", cap)
    mix = MIX if isinstance(heating, WhiteNoise) else Mixture.binary(2.0, 1.0, 1.0, 0.7,
                                                                     dim=3, packing=0.05)
    res = simulate(mix, heating, particles=500, collisions=150, burn_in=5, seed=4)
    t, T, q, vir, T0, flow, dens, cum = cap.records()
    rep = Replica(_config(mixture=mix, heating=heating, particles=500, collisions=150.0,
                          burn_in=5.0, step=1.0, seed=4))
    nb, n_per = rep.n_burn, rep.counts_per_species
    assert len(t) == rep.n_steps
    n, d = n_per.sum(), 3
    dt = np.diff(np.concatenate([[0.0], t]))[nb:]
    tmix = T[nb:] @ n_per / n
    scale = (heating.temperature / tmix if isinstance(heating, FreeCooling)
             else np.ones_like(tmix))
    Tp = T[nb:] * scale[:, None]
    assert np.allclose(res.temperatures, Tp.mean(axis=0), rtol=1e-12)
    assert np.allclose(res.a2, E.kurtosis_from_q(q[nb:].mean(axis=0), d), rtol=1e-10)
    tbar = 0.5 * (T0[nb:] + tmix)
    z = 1 + vir[nb:] / (d * n * tbar * dt)
    assert res.compressibility == pytest.approx(z.mean(), rel=1e-12)
    pc = np.diff(cum[nb - 1:], axis=0)[:, 0, 1]
    ex = enskog_pair_rates(n_per, rep.volume, rep.mass, rep.diameter,
                           T[nb:] * (tbar / tmix)[:, None], d)[:, 0, 1] * dt
    assert res.chi_measured[0, 1] == pytest.approx(pc.sum() / ex.sum(), rel=1e-12)
    half = len(dt) // 2
    assert res.structure.flow_index == pytest.approx(flow[nb:][half:].mean(), rel=1e-12)
    assert res.structure.density_index == pytest.approx(dens[nb:][half:].mean(), rel=1e-12)
    # the indices are computed only over the steps they are averaged over
    assert not flow[:nb + half].any() and not dens[:nb + half].any()
    assert np.all(flow[nb + half:] > 0) and np.all(dens[nb + half:] > 0)
    assert res.temperature_ratio == pytest.approx(Tp[:, 0].sum() / Tp[:, 1].sum(), rel=1e-12)
    # error bars: the previous estimator on the same steps
    old_T, old_err = E.mean_and_error(E.batch_values(Tp))
    ratio = np.asarray(res.temperatures_err) / old_err
    assert np.all((ratio > 0.6) & (ratio < 1.6)), ratio
    b = E.batch_values(Tp)
    _, old_ratio_err = E.ratio_and_error(b[:, 0], b[:, 1])
    assert 0.6 < res.temperature_ratio_err / old_ratio_err < 1.6
    if isinstance(heating, FreeCooling):
        zeta = 2 * (np.sqrt(T0[nb:] / tmix) - 1) * np.sqrt(heating.temperature / T0[nb:])
        assert res.cooling_rate == pytest.approx(zeta.sum() / dt.sum(), rel=1e-12)
    # the series: every step of replica 0 (samples = step), the kernel's time and T
    assert np.array_equal(res.series.time, t) and np.array_equal(res.series.temperatures, T)


def test_error_bars_are_honest_on_synthetic_correlated_series():
    """AR(1) temperatures with a correlation time of 19 steps fed through the
    replica's recording and the driver's estimator: the reported error bar
    matches the spread of the means over independent series."""
    rep = Replica(_config(collisions=3000.0, burn_in=0.0, step=1.0))
    ns, phi, sd = 2, 0.9, 0.05
    rng = np.random.default_rng(11)
    means, errs, ratio_errs, ratios = [], [], [], []
    zeros, c = np.zeros(1024), np.zeros((1024, ns, ns), dtype=np.int64)
    for _ in range(150):
        for name in ("blocks", "block_part", "series"):
            getattr(rep, name)[:] = 0
        rep.block_meta[:] = (1, 0, 0)
        rep.series_meta[:] = (0, rep.record_every)
        noise = rng.normal(0.0, sd, (rep.n_steps, ns))
        x0 = rng.normal(0.0, sd / np.sqrt(1 - phi**2), ns)  # stationary start
        T = 1.0 + lfilter([1.0], [1.0, -phi], noise, axis=0, zi=phi * x0[None, :])[0]
        for k0 in range(0, rep.n_steps, 1024):
            k = min(1024, rep.n_steps - k0)
            t = np.arange(k0 + 1, k0 + k + 1, dtype=float)
            rep._record(k0, float(k0), rep.counts, t, T[k0:k0 + k], T[k0:k0 + k],
                        zeros[:k], np.ones(k), zeros[:k], zeros[:k], c[:k])
        res = _combine(MIX, WhiteNoise(), [_summary(rep)], rep.config, 1, 400, 1, [], False)
        means.append(res.temperatures[0])
        errs.append(res.temperatures_err[0])
        ratios.append(res.temperature_ratio)
        ratio_errs.append(res.temperature_ratio_err)
    true = sd / (1 - phi) / np.sqrt(rep.n_steps)  # the AR(1) mean's error, long series
    assert np.std(means) == pytest.approx(true, rel=0.15)
    # batch means with 20-39 blocks of 75-150 steps: a few per cent low at most
    assert np.sqrt(np.mean(np.square(errs))) == pytest.approx(np.std(means), rel=0.15)
    assert np.sqrt(np.mean(np.square(ratio_errs))) == pytest.approx(np.std(ratios), rel=0.15)


def test_resume_is_bit_for_bit_across_block_merges_and_series_thinning():
    mix = Mixture.binary(2.0, 0.9, 1.0, 0.9, dim=3, packing=0.1)
    cfg = dict(mixture=mix, heating=WhiteNoise(), particles=200, collisions=250.0,
               burn_in=1.0, step=0.05, samples=0.05)
    a = Replica(_config(**cfg))
    a.advance(a.n_steps)
    assert a.series_meta[1] == 2 and a.series_meta[0] <= E.SERIES_POINTS  # thinned
    assert a.block_meta[0] >= 64  # blocks merged several times
    b = Replica(_config(**cfg))
    b.advance(777)
    c = Replica(_config(**cfg))
    c.load_bytes(b.to_bytes())
    for k in (1, 1000, 3, 2500):
        c.advance(k)
    while not c.done:
        c.advance(1500)
    for name in Replica.STATE:
        if name != "wall":
            assert np.array_equal(getattr(a, name), getattr(c, name)), name


def _rewrite_header(data: bytes, **changes) -> bytes:
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(str(arrays.pop("header")[()]))
    header.update(changes)
    buf = io.BytesIO()
    np.savez(buf, header=np.array(json.dumps(header)), **arrays)
    return buf.getvalue()


def test_old_format_checkpoint_is_refused_in_one_line(tmp_path, capsys):
    ckpt = tmp_path / "old.ckpt"
    kw = dict(particles=400, collisions=4, burn_in=1, seed=1)
    simulate(MIX, WhiteNoise(), checkpoint=ckpt, **kw)
    old = _rewrite_header(ckpt.read_bytes(), version=FORMAT_VERSION - 1)
    ckpt.write_bytes(old)
    with pytest.raises(ParameterError, match=f"^checkpoint: .*format version {FORMAT_VERSION - 1}, "
                                             f"this granmix reads version {FORMAT_VERSION}"):
        simulate(MIX, WhiteNoise(), checkpoint=ckpt, resume=True, **kw)
    with pytest.raises(ParameterError, match=f"^checkpoint: .*format version {FORMAT_VERSION - 1}"):
        Replica(_config(particles=400)).load_bytes(old)
    assert ckpt.read_bytes() == old  # left untouched
    from granmix.cli import main
    args = ["md", "--mass", "1", "2", "--alpha", "0.8", "--packing", "0.25", "--particles",
            "400", "--collisions", "4", "--burn-in", "1",
            "--seed", "1", "--quiet", "--json", "--checkpoint", str(ckpt)]
    with pytest.raises(SystemExit) as exc:
        main([*args, "--resume"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("Error: checkpoint:") and len(err.strip().splitlines()) == 1, err
    with pytest.raises(SystemExit) as exc:  # --force replaces it with a fresh run
        main([*args, "--force"])
    assert exc.value.code == 0
    assert json.loads(str(np.load(ckpt)["header"][()]))["version"] == FORMAT_VERSION


def _md(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "granmix", "md", "--mass", "1", "2",
                           "--alpha", "0.9", "--packing", "0.1", "--quiet", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, name", [
    (("--collisions", "1e15", "--step", "1e-5", "--particles", "500"), "step"),
    (("--collisions", "1e15", "--burn-in", "1e25", "--particles", "500"), "burn_in"),
    (("--collisions", "1e17", "--particles", "200000"), "collisions"),
    (("--collisions", "10", "--particles", "10000000000"), "particles"),
])
def test_runs_that_cannot_fit_or_be_counted_are_refused_in_one_line(args, name):
    out = _md(*args)
    assert out.returncode == 2, out.stderr
    assert out.stderr.startswith(f"Error: {name}:"), out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_a_run_of_1e15_collisions_is_accepted_with_a_small_checkpoint(tmp_path):
    """``granmix md --collisions 1e15 --particles 500`` starts (no allocation
    that grows with the run) and checkpoints a few hundred KiB; stopped here."""
    ckpt = tmp_path / "huge.ckpt"
    proc = subprocess.Popen([sys.executable, "-m", "granmix", "md", "--mass", "1", "2",
                             "--alpha", "0.9", "--packing", "0.1", "--quiet",
                             "--collisions", "1e15", "--particles", "500", "--checkpoint",
                             str(ckpt), "--checkpoint-interval", "0.1"],
                            stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()
        while not ckpt.exists() and proc.poll() is None and time.monotonic() - t0 < 120:
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read()
        assert ckpt.exists()
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    assert ckpt.stat().st_size < 512 * 1024


def test_elastic_one_species_run_is_stationary():
    # its temperature is conserved to rounding: the halves of the production
    # must agree, not be flagged as drifting by their rounding-sized errors
    mix = Mixture.create([1.0], restitution=1.0, dim=3, packing=0.3)
    res = simulate(mix, None, particles=500, collisions=40, seed=1)
    assert res.success, res.message
    assert res.temperatures[0] == pytest.approx(1.0, rel=1e-9)
