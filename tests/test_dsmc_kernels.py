"""DSMC building blocks: random numbers, collision rule, pair bookkeeping."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from granmix import Mixture
from granmix.dsmc import _kernels as K
from granmix.dsmc._engine import pair_constants, split_particles


def _rng(seed=1):
    return K.seed_state(np.random.SeedSequence(seed).generate_state(4, np.uint64))


def test_rng_is_reproducible_and_state_owned():
    a, b = _rng(5), _rng(5)
    x = K.uniforms(a, 1000)
    y = K.uniforms(b, 1000)
    assert np.array_equal(x, y)
    assert np.array_equal(a, b)
    # the state advanced: the next draws differ from the first ones
    assert not np.array_equal(K.uniforms(a, 1000), x)
    u = K.uniforms(_rng(6), 200_000)
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.005
    assert abs(u.var() - 1 / 12) < 0.001


def test_ziggurat_normals():
    z = K.normals(_rng(2), 2_000_000, K.ZIG_X, K.ZIG_R)
    se = 1 / math.sqrt(z.size)
    assert abs(z.mean()) < 5 * se
    assert abs(z.var() - 1) < 5 * math.sqrt(2) * se
    assert abs((z**4).mean() - 3) < 5 * math.sqrt(96) * se
    assert abs((z**3).mean()) < 5 * math.sqrt(15) * se
    # tails beyond the base layer (x > 3.44) are drawn by the tail method
    frac = np.mean(np.abs(z) > 3.5)
    expected = math.erfc(3.5 / math.sqrt(2))
    assert abs(frac - expected) < 5 * math.sqrt(expected / z.size)
    # a finer check of the layers: the CDF at a few points
    for x in (-2.0, -0.7, 0.0, 0.3, 1.1, 2.5):
        cdf = 0.5 * math.erfc(-x / math.sqrt(2))
        assert abs(np.mean(z < x) - cdf) < 5 * math.sqrt(cdf * (1 - cdf) / z.size)


@pytest.mark.parametrize("dim", [2, 3, 4, 5])
def test_sigma_hat_distribution(dim):
    """sigma.ghat has density proportional to u (1 - u^2)^((d-3)/2) on [0, 1]."""
    g = np.linspace(0.3, 1.1, dim)
    u = K.sample_normal_direction(g, 200_000, _rng(dim), K.ZIG_X, K.ZIG_R)
    grid = np.linspace(0, 1, 200_001)[1:-1]
    dens = grid * (1 - grid**2) ** ((dim - 3) / 2)
    mean = np.sum(grid * dens) / np.sum(dens)
    mean2 = np.sum(grid**2 * dens) / np.sum(dens)
    assert 0 <= u.min() and u.max() <= 1 + 1e-12
    assert abs(u.mean() - mean) < 0.003
    assert abs((u**2).mean() - mean2) < 0.003


@settings(max_examples=60, deadline=None)
@given(dim=st.integers(2, 5), mp=st.floats(0.1, 10), mq=st.floats(0.1, 10),
       alpha=st.floats(0.0, 1.0), seed=st.integers(0, 2**32 - 1))
def test_collision_conserves_momentum_and_dissipates(dim, mp, mq, alpha, seed):
    rs = np.random.default_rng(seed)
    vp = rs.normal(size=dim)
    vq = rs.normal(size=dim)
    ap = mq / (mp + mq) * (1 + alpha)
    aq = mp / (mp + mq) * (1 + alpha)
    vp2, vq2, delta = K.collide_once(vp, vq, ap, aq, _rng(seed + 1), K.ZIG_X, K.ZIG_R)
    # delta = (sigma.g) sigma with a unit sigma and sigma.g >= 0
    g = vp - vq
    sg = math.sqrt(max(delta @ g, 0.0))
    assert np.isclose(delta @ delta, delta @ g, rtol=1e-9, atol=1e-12)
    assert np.allclose(mp * vp2 + mq * vq2, mp * vp + mq * vq, rtol=0, atol=1e-12)
    mu = mp * mq / (mp + mq)
    e0 = 0.5 * mp * vp @ vp + 0.5 * mq * vq @ vq
    e1 = 0.5 * mp * vp2 @ vp2 + 0.5 * mq * vq2 @ vq2
    assert np.isclose(e0 - e1, (1 - alpha**2) * 0.5 * mu * sg**2, rtol=1e-8, atol=1e-12)
    # the normal relative velocity is reversed and scaled by alpha
    if sg > 1e-8:
        sigma = delta / sg
        assert np.isclose((vp2 - vq2) @ sigma, -alpha * (g @ sigma), rtol=1e-8, atol=1e-10)


def test_pair_counting_same_species():
    """One particle meets its own species at the Boltzmann rate n_i (not a factor 2 off)."""
    mix = Mixture.binary(2.0, 1.5, 3.0, 0.9, dim=3)
    counts = split_particles(mix.number_fraction, 4000)
    assert counts.tolist() == [1000, 3000]
    pi, pj, pk, ap, aq, volume = pair_constants(mix, counts, -1)
    beta1 = math.pi / math.gamma(2.0)
    chi, sig = mix.pair_correlation, mix.pair_diameter
    for k in range(pi.size):
        i, j = pi[k], pj[k]
        # rate at which one given particle of species i meets species j, per unit |g|
        partners = counts[j] - 1 if i == j else counts[j]
        per_particle = partners * pk[k]
        assert np.isclose(per_particle, mix.number_density[j] * chi[i, j] * sig[i, j] ** 2 * beta1)
    # momentum weights: m_i ap = m_j aq
    m = mix.mass
    assert np.allclose(m[pi] * ap, m[pj] * aq)


@njit
def _three_point_counts():
    counts = np.zeros(3, dtype=np.int64)
    for h in range(1 << 21):
        counts[int(K.three_point(np.uint64(h))) + 1] += 1
    return counts


def test_three_point_kick_has_the_gaussian_moments():
    # every 21-bit field: exactly 349525 give -1 and as many +1 (symmetric, so all
    # odd moments vanish), the rest 0
    n_minus, n_zero, n_plus = _three_point_counts()
    assert n_minus == n_plus == int(K._KICK_LO)
    assert n_minus + n_zero + n_plus == 1 << 21
    p = n_plus / 2**21
    assert abs(p - 1 / 6) < 1e-6
    # scaled by KICK_UNIT: variance 1 (to rounding), fourth moment 3 (to 2e-6):
    # the Gaussian's moments up to the fourth, so the splitting stays second order
    assert abs(2 * p * K.KICK_UNIT**2 - 1) < 1e-15
    assert abs(2 * p * K.KICK_UNIT**4 / 3 - 1) < 2e-6


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.just(0.0), st.floats(1e-6, 1e3)), min_size=1, max_size=24)
       .filter(lambda w: sum(w) > 0))
def test_alias_table_reproduces_the_weights(weights):
    """Walker's alias table of the main-stream entries: each entry's probability,
    summed over the slots, equals its weight's share; zero weights never drawn."""
    w = np.asarray(weights)
    n = w.size
    cum = np.concatenate([[0.0], np.cumsum(w)])
    slot_e, slot_a, slot_t = (np.empty(n, dtype=np.uint64) for _ in range(3))
    work = [np.empty(n, dtype=np.int64) for _ in range(2)]
    k = K._alias_table(cum, n, slot_e, slot_a, slot_t, *work)
    assert k == np.count_nonzero(np.diff(cum) > 0)
    prob = np.zeros(n)
    for s in range(k):
        keep = int(slot_t[s]) / 2**32
        prob[int(slot_e[s])] += keep / k
        prob[int(slot_a[s])] += (1 - keep) / k
    share = np.diff(cum) / cum[-1]
    assert np.allclose(prob, share, rtol=0, atol=1e-9)
    assert np.all(prob[share == 0] == 0)


def test_mark_hot_keeps_the_hot_excesses():
    # one species, three classes of four rows; bounds 1, 2, 3
    cls_b = np.array([[1.0, 2.0, 3.0]])
    cls_start = np.array([[0, 4, 8, 12]], dtype=np.int64)
    hot = np.zeros(12, dtype=np.uint8)
    hot_list = np.zeros(12, dtype=np.uint32)
    hot_n = np.zeros((1, 3), dtype=np.int64)
    hot_b = cls_b.copy()
    hot_cum = np.zeros((1, 3))
    xs = np.zeros(1)
    u = np.uint64
    marks = [(5, 1, 6.25), (6, 1, 5.0), (5, 1, 9.0), (9, 2, 16.0)]  # (row, class, |v|^2)
    for row, m, w in marks:
        K._mark_hot(u(0), u(row), w, u(m), hot[row] != 0, cls_b, cls_start, hot, hot_list,
                    hot_n, hot_b, hot_cum, xs)
    assert hot.nonzero()[0].tolist() == [5, 6, 9]
    assert hot_n.tolist() == [[0, 2, 1]]
    assert hot_list[4:6].tolist() == [5, 6] and hot_list[8] == 9
    # a group's bound is the largest speed marked in it
    assert np.allclose(hot_b, [[1.0, 3.0, 4.0]])
    # the excesses, by the direct sum: n_m (b_hot - b_m), cumulated over the classes
    excess = np.cumsum(hot_n * (hot_b - cls_b), axis=1)
    assert np.allclose(hot_cum, excess) and np.isclose(xs[0], excess[0, -1])


def test_overflow_candidate_draws_hot_rows_by_their_excess():
    # one species of 10 rows in two classes, rows 2 and 7 hot with excesses 1 and 3:
    # the hot side is row 7 with probability 3/4, the partner any other row
    pi, pj, pk = np.array([0]), np.array([0]), np.array([1.0])
    start = np.array([0, 10], dtype=np.int64)
    ncount, inv_n, inv_n1 = np.array([10.0]), np.array([0.1]), np.array([1 / 9])
    cls_b = np.array([[1.0, 2.0]])
    cls_start = np.array([[0, 5, 10]], dtype=np.int64)
    hot_n = np.array([[1, 1]], dtype=np.int64)
    hot_list = np.zeros(10, dtype=np.uint32)
    hot_list[0], hot_list[5] = 2, 7
    hot_cum = np.array([[1.0, 4.0]])
    xs = np.array([4.0])
    tcum1 = np.zeros(2)
    rate1 = K._type_rates(pi, pj, pk, ncount, xs, tcum1)
    assert rate1 == pytest.approx(9 * 4.0)
    s = _rng(5)
    s0, s1, s2, s3 = s[0], s[1], s[2], s[3]
    xr = np.random.default_rng(5).uniform(0.0, rate1, 4000)
    hot_side, partners = [], []
    for x in xr:
        ok, p, q, kmm, bnd, s0, s1, s2, s3 = K._overflow_candidate(
            x, start, pi, pj, 1.0 / pk, ncount, inv_n, inv_n1, cls_b, cls_start, tcum1, xs,
            hot_cum, hot_n, hot_list, s0, s1, s2, s3)
        s0, s1, s2, s3 = (np.uint64(w) for w in (s0, s1, s2, s3))
        assert ok and p != q and 0 <= q < 10
        mp, mq = int(p) // 5, int(q) // 5
        assert int(kmm) == (mp << 16) | mq and bnd == cls_b[0, mp] + cls_b[0, mq]
        hot_side.append(int(p))
        partners.append(int(q))
    hot_side = np.array(hot_side)
    assert set(hot_side.tolist()) == {2, 7}
    assert abs(np.mean(hot_side == 7) - 0.75) < 5 * math.sqrt(0.75 * 0.25 / len(xr))
    # the partner: uniform over the 9 other rows
    counts = np.bincount(np.array(partners)[hot_side == 7], minlength=10)
    assert counts[7] == 0 and counts.sum() == (hot_side == 7).sum()
    expected = counts.sum() / 9
    assert np.all(np.abs(np.delete(counts, 7) - expected) < 6 * math.sqrt(expected))


@pytest.mark.parametrize("binned", [False, True])
def test_class_sort_against_numpy(binned):
    """_scatter (the sweep's counting sort, with and without the histogram)
    against numpy: rows (shifted, scaled) in stable class order per species,
    class starts, exact bounds, moments and histogram counts."""
    gen = np.random.default_rng(3)
    dim, nk, nbins = 3, 4, 40
    start = np.array([0, 700, 1000], dtype=np.int64)
    src = gen.normal(size=(1000, dim))
    cls_of = gen.choice(nk, size=1000, p=[0.7, 0.15, 0.1, 0.05]).astype(np.int8)
    cls_n = np.array([[np.sum(cls_of[a:b] == m) for m in range(nk)]
                      for a, b in zip(start[:-1], start[1:])], dtype=np.int64)
    com, scale = np.array([0.1, -0.2, 0.05]), 1.3
    hscale = np.array([8.0, 6.0])
    dst = np.full_like(src, np.nan)
    cls_start = np.zeros((2, nk + 1), dtype=np.int64)
    cls_b, e2, e4 = np.zeros((2, nk)), np.zeros(2), np.zeros(2)
    hist = np.zeros((2, nbins))
    K._scatter(src, dst, start, com, scale, cls_n, cls_of, cls_start, cls_b,
               np.zeros(nk, dtype=np.int64), e2, e4, hist, hscale, binned, (0,) * dim)
    for s in range(2):
        a, b = start[s], start[s + 1]
        x = (src[a:b] - com) * scale
        order = np.argsort(cls_of[a:b], kind="stable")
        assert np.array_equal(dst[a:b], x[order])
        assert cls_start[s].tolist() == (a + np.concatenate([[0], np.cumsum(cls_n[s])])).tolist()
        w = np.sum(x * x, axis=1)
        for m in range(nk):
            assert cls_b[s, m] == np.sqrt(w[cls_of[a:b] == m].max())
        assert np.isclose(e2[s], w.sum()) and np.isclose(e4[s], np.sum(w * w))
        bins = (np.floor(x * hscale[s]) + nbins // 2).astype(int).ravel()
        inside = bins[(bins >= 0) & (bins < nbins)]
        assert 0 < inside.size < bins.size  # some components fall outside the bins
        expected = np.bincount(inside, minlength=nbins) if binned else np.zeros(nbins)
        assert np.array_equal(hist[s], expected)
