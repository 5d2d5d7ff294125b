"""Online (bounded-memory) estimators of the DSMC engine against the batch means
over the whole stored series, and the engine's memory against the run length."""

import numpy as np
import pytest

from granmix import Mixture, WhiteNoise
from granmix.dsmc import _estimators as E
from granmix.dsmc._run import memory_estimate, stationarity
from granmix.dsmc import simulate


def _online(x, cuts=()):
    """Feed ``x`` (steps x m) to the online blocks, cut into calls at ``cuts``."""
    blocks = np.zeros((E.BLOCKS, x.shape[1]))
    part = np.zeros(x.shape[1])
    meta = np.array([1, 0, 0], dtype=np.int64)
    edges = [0, *cuts, len(x)]
    for a, b in zip(edges[:-1], edges[1:]):
        E.add_to_blocks(blocks, part, meta, np.ascontiguousarray(x[a:b]))
    return E.block_summary(blocks, part, meta)


def _ar1(rng, n, reps, phi):
    """``reps`` AR(1) series of length n, unit stationary variance."""
    x = np.empty((n, reps))
    x[0] = rng.standard_normal(reps)
    noise = rng.standard_normal((n, reps)) * np.sqrt(1 - phi**2)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + noise[k]
    return x


@pytest.mark.parametrize("n", [1, 7, 39, 40, 41, 1000, 12345])
def test_blocks_hold_every_step_and_do_not_depend_on_the_calls(n):
    rng = np.random.default_rng(n)
    x = rng.standard_normal((n, 3))
    means, length, steps, sums = _online(x)
    assert steps == n and np.allclose(sums, x.sum(axis=0), rtol=1e-12, atol=1e-9)
    full = means.shape[0]
    assert full <= E.BLOCKS - 1 and (n < E.BATCHES or full >= E.BATCHES)
    assert np.allclose(means, x[:full * length].reshape(full, length, 3).mean(axis=1))
    cuts = sorted(rng.choice(np.arange(1, n), size=min(5, n - 1), replace=False)) if n > 1 else []
    again = _online(x, cuts)
    assert np.array_equal(again[0], means) and np.array_equal(again[3], sums)


def test_error_bar_agrees_with_the_stored_series_batch_means():
    """Correlated series (AR(1), correlation time ~10 steps): over 400 runs the
    online error bar and the old 20-batch error bar over the whole series both
    match the true standard deviation of the mean (within their noise, 5 %)."""
    rng = np.random.default_rng(11)
    n, reps, phi = 3000, 400, 0.9
    x = _ar1(rng, n, reps, phi)
    new, old, means = [], [], []
    for r in range(reps):
        blk, length, steps, sums = _online(x[:, r:r + 1])
        m, e = E.pooled_mean_and_error(blk, length, steps, sums)
        new.append(e[0])
        means.append(m[0])
        old.append(E.mean_and_error(E.batch_values(x[:, r]))[1])
    true = np.sqrt((1 + phi) / (1 - phi) / n)  # the mean's std for large n
    assert np.std(means) == pytest.approx(true, rel=0.1)
    assert np.sqrt(np.mean(np.square(new))) == pytest.approx(true, rel=0.05)
    assert np.sqrt(np.mean(np.square(old))) == pytest.approx(true, rel=0.05)
    assert np.mean(new) / np.mean(old) == pytest.approx(1.0, abs=0.04)


def test_ratio_error_from_the_blocks():
    rng = np.random.default_rng(3)
    num = 2.0 + 0.1 * rng.standard_normal(5000)
    den = 1.0 + 0.1 * rng.standard_normal(5000)
    blk, length, steps, sums = _online(np.column_stack([num, den]))
    ratio, err = E.pooled_ratio_and_error(blk[:, 0], blk[:, 1], length, steps, sums[0], sums[1])
    assert ratio == pytest.approx(num.sum() / den.sum(), rel=1e-12)
    # linearised: var(num - R den) / den^2 / n
    assert err == pytest.approx(np.sqrt((0.01 + 4 * 0.01) / 5000), rel=0.3)


def test_stationarity_flags_a_drift_and_passes_white_noise():
    rng = np.random.default_rng(5)
    flat = rng.standard_normal((20000, 2))
    # a drift across the whole production inflates the second half's blocked error
    # too: 0.2 over the run is flagged in 34 of 50 seeds, 0.4 in 50 (white: 0 of 50)
    drift = flat + np.linspace(0, 0.4, 20000)[:, None]
    assert stationarity([_online(flat)[0]])[0]
    assert not stationarity([_online(drift)[0]])[0]


def test_stationarity_flags_a_transient_in_the_first_half():
    """A burn-in too short: the production starts with a relaxation (1.0 exp(-t/1000)
    on unit noise over 20000 steps).  Each half judged by its own error, the
    transient inflated the first half's and hid itself (flagged in 0 of 50 seeds);
    with the second half's blocked error it is flagged in 49 of 50."""
    flagged = 0
    for seed in range(10):
        x = np.random.default_rng(seed).standard_normal((20000, 2))
        x += 1.0 * np.exp(-np.arange(20000) / 1000.0)[:, None]
        flagged += not stationarity([_online(x)[0]])[0]
    assert flagged >= 9


def test_stationarity_accepts_a_temperature_conserved_to_rounding():
    # an elastic one-species gas conserves its temperature exactly: the halves
    # differ by rounding only, many times their (rounding-sized) error bars
    rng = np.random.default_rng(6)
    exact = 1.0 + 1e-15 * rng.standard_normal((4000, 1)) + np.linspace(0, 1e-14, 4000)[:, None]
    assert stationarity([_online(exact)[0]])[0]
    # a real drift of one part in 10^6 on the same tiny noise is still caught
    drifting = exact + np.linspace(0, 1e-6, 4000)[:, None]
    assert not stationarity([_online(drifting)[0]])[0]


def test_series_is_thinned_to_a_bounded_number_of_points():
    cap = 16
    series = np.zeros((cap, 2))
    meta = np.array([0, 3], dtype=np.int64)
    n = 1000
    rows = np.column_stack([np.arange(n), np.arange(n) * 2.0]).astype(float)
    for a in range(0, n, 37):
        E.add_to_series(series, meta, a, rows[a:a + 37])
    kept = series[:meta[0], 0].astype(int)
    stride = int(meta[1])
    assert cap // 2 < meta[0] <= cap and stride % 3 == 0
    # every multiple of the (doubled) interval over the whole run
    assert np.array_equal(kept, np.arange(0, n, stride))
    assert np.array_equal(series[:meta[0], 1], 2.0 * kept)


def test_memory_does_not_grow_with_the_run_length():
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
    short, _ = memory_estimate(mix, 20000, 100, 50, 1.05)
    long, steps = memory_estimate(mix, 20000, 1e15, 1e15, 1.05)
    assert long == short and steps > 1e15
    assert memory_estimate(mix, 40000, 100, 50, 1.05)[0] > short


def test_long_run_series_and_checkpoint_stay_bounded():
    """More steps than the series holds: the returned series is thinned, the
    state (checkpoint) has the same size as a short run's."""
    from granmix.dsmc._engine import Config, Replica

    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
    kw = dict(mixture=mix, heating=WhiteNoise(), particles=200, burn_in=0.0, step=0.5,
              samples=0.5, seed=2, replica=0)
    small = Replica(Config(collisions=5.0, **kw))
    big = Replica(Config(collisions=3000.0, **kw))
    assert len(small.to_bytes()) == len(big.to_bytes())
    res = simulate(mix, WhiteNoise(), particles=200, collisions=3000, burn_in=0, step=0.5,
                   samples=0.5, seed=2)
    assert E.SERIES_POINTS // 2 <= len(res.series.time) <= E.SERIES_POINTS
    assert np.all(np.diff(res.series.time) > 0)
    assert np.isfinite(res.temperature_ratio_err) and res.success


def test_stationarity_flags_an_elastic_white_noise_run():
    """alpha = 1 under white noise heats up without bound: the online blocks'
    halves differ (the check itself, besides the theory's no-steady-state)."""
    mix = Mixture.binary(2.0, 1.0, 1.0, 1.0, dim=3)
    res = simulate(mix, WhiteNoise(), particles=2000, collisions=60, burn_in=0, seed=1,
                   initial_temperatures=[1.0, 1.0])
    assert not res.success
    assert any("not stationary" in m for m in res.messages)


def test_error_bar_of_a_run_short_against_its_correlation_time():
    """300 steps of an AR(1) series with a correlation time of 20 steps (40 steps
    integrated, longer than the 8-step blocks): the full blocks' error is 0.42
    of the true one, the largest over block lengths L, 2L, 4L 0.70; with the AR(1)
    bound (the full blocks' lag-1 correlation) 0.98.  It stays within +17 % where
    the blocks are long enough (1.10 without correlation, 1.15 blocking alone), and
    100 steps of the same series (blocks of 4) give 0.74 (blocking alone 0.52)."""
    for n, phi, low, high in ((300, np.exp(-1 / 20), 0.9, 1.1), (300, 0.0, 0.95, 1.2),
                              (3000, 0.9, 1.0, 1.25), (100, np.exp(-1 / 20), 0.65, 0.85)):
        rng = np.random.default_rng(5)
        x = _ar1(rng, n, 400, phi)
        new, means = [], []
        for r in range(x.shape[1]):
            blk, length, steps, sums = _online(x[:, r:r + 1])
            m, e = E.blocked_mean_and_error([blk], length, steps, sums)
            new.append(e[0])
            means.append(m[0])
            assert m[0] == E.pooled_mean_and_error(blk, length, steps, sums)[0][0]
        assert low < np.mean(new) / np.std(means) < high, (n, phi)


def test_the_ar1_factor_is_that_of_an_ar1_series():
    """The closed form against the variance of the mean of n AR(1) terms summed over
    the lags, 1 + 2 sum_k (1 - k/n) r^k (an independent route), at the lag-1
    correlation r of series made with 0.5 and 0.9, n = 10 and 40 (1 where r is
    below 2/sqrt(n), within the noise of an estimate from n blocks); and 1 for fewer
    than 3 blocks, a constant, and a negative correlation."""
    taken = 0
    for phi in (0.5, 0.9):
        for n in (10, 40):
            b = _ar1(np.random.default_rng(1), n, 1, phi)
            d = b - b.mean()
            r = float((d[1:] * d[:-1]).sum() / (d * d).sum())
            lags = np.arange(1, n)
            want = 1 + 2 * np.sum((1 - lags / n) * r**lags) if r >= 2 / np.sqrt(n) else 1.0
            taken += r >= 2 / np.sqrt(n)
            assert E.ar1_factor([b])[0] ** 2 == pytest.approx(want, rel=1e-12)
    assert taken >= 2  # the closed form itself is compared, not only the threshold
    assert E.ar1_factor([np.array([[1.0], [2.0]])])[0] == 1.0
    assert E.ar1_factor([np.ones((10, 1))])[0] == 1.0
    alternating = np.array([1.0, -1.0] * 10)[:, None]  # r < 0: clipped to 0
    assert E.ar1_factor([alternating])[0] == 1.0


def test_blocked_errors_merge_each_replica_on_its_own():
    """Two replicas: the merged levels pair blocks within a replica, never across."""
    a = np.arange(6.0)[:, None]
    b = 10 + np.arange(5.0)[:, None]
    levels = E.block_levels([a, b])
    assert [f for f, _ in levels] == [1, 2]  # 4L: 1 + 1 blocks < MIN_LEVEL_BLOCKS
    assert np.array_equal(levels[1][1][:, 0], [0.5, 2.5, 4.5, 10.5, 12.5])
    mean, err = E.blocked_mean_and_error([a, b], 1, 11, a.sum(0) + b.sum(0))
    blocking = max(E.pooled_mean_and_error(blk, f, 11, 0.0)[1][0] for f, blk in levels)
    full = E.pooled_mean_and_error(levels[0][1], 1, 11, 0.0)[1][0]
    # the ramps' lag-1 correlation (each about the pooled mean, within a replica)
    assert err[0] == max(blocking, full * E.ar1_factor([a, b])[0])
    ratio, rerr = E.blocked_ratio_and_error([a[:, 0] + 1, b[:, 0]], [a[:, 0] + 2, b[:, 0] + 1],
                                            1, 11, 1.0, 2.0)
    assert ratio == 0.5 and rerr > 0
