"""Estimators of the DSMC engine: batch means, kurtosis, histograms.

The steady-state averages use batch means: the production part of each
replica's time series is cut into ``BATCHES`` consecutive batches whose means
are treated as independent; the standard error of a mean is the standard
deviation of the batch means over sqrt(number of batches), pooled over all
replicas (so the replicas' spread enters the error bar).

The DSMC engine records online, in memory independent of the run length:
per-step values are summed into at most ``BLOCKS`` consecutive blocks whose
length doubles (neighbours merged) when all are full, so that a replica ends
with between ``BATCHES`` and ``BLOCKS - 1`` full blocks of equal length and a
partial one; means use every step, errors the spread of the full blocks
(:func:`pooled_mean_and_error`).  The time series is thinned the same way
(:func:`add_to_series`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["BATCHES", "batch_values", "mean_and_error", "ratio_and_error", "kurtosis_from_q",
           "BLOCKS", "SERIES_POINTS", "add_to_blocks", "add_to_series", "block_summary",
           "pooled_mean_and_error", "pooled_ratio_and_error", "pool_blocks", "ERROR_LEVELS",
           "MIN_LEVEL_BLOCKS", "block_levels", "blocked_mean_and_error", "blocked_error",
           "ar1_factor", "AR1_MAX", "blocked_ratio_and_error"]

#: batches per replica for the batch-means error estimate
BATCHES = 20


def batch_values(series: np.ndarray, batches: int = BATCHES) -> np.ndarray:
    """Means of ``batches`` consecutive equal batches along axis 0 (the last
    ``len % batches`` samples go to the leading batches)."""
    series = np.asarray(series, dtype=float)
    n = series.shape[0]
    batches = max(1, min(batches, n))
    edges = np.linspace(0, n, batches + 1).round().astype(int)
    return np.stack([series[a:b].mean(axis=0) for a, b in zip(edges[:-1], edges[1:])])


def mean_and_error(batch_means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over batches and its standard error (NaN with a single batch)."""
    b = np.asarray(batch_means, dtype=float)
    mean = b.mean(axis=0)
    if b.shape[0] < 2:
        return mean, np.full_like(mean, np.nan)
    return mean, b.std(axis=0, ddof=1) / np.sqrt(b.shape[0])


def ratio_and_error(num: np.ndarray, den: np.ndarray) -> tuple[float, float]:
    """Ratio of the overall means, error from the spread of the batch ratios."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    ratio = float(num.mean() / den.mean())
    if num.shape[0] < 2:
        return ratio, float("nan")
    r = num / den
    return ratio, float(r.std(ddof=1) / np.sqrt(r.shape[0]))


def kurtosis_from_q(q, dim: int):
    """``a2 = d/(d+2) <c^4>/<c^2>^2 - 1`` from ``q = <|v|^4>/<|v|^2>^2``."""
    return dim / (dim + 2.0) * np.asarray(q) - 1.0


# ------------------------------------------------- online (bounded) recording
#: full blocks kept per replica: between BLOCKS/2 and BLOCKS - 1 once the
#: production has BLOCKS/2 steps (pairs merged, block length doubled, when full)
BLOCKS = 2 * BATCHES
#: points of the returned time series at most (every second one dropped and
#: the interval doubled when full)
SERIES_POINTS = 4096


@njit(cache=True)
def add_to_blocks(blocks, part, meta, values):
    """Add the per-step ``values`` (steps x m) in order to the online blocks.

    ``blocks`` (BLOCKS x m) holds the sums of the full blocks, ``part`` (m) the
    sum of the block being filled, ``meta`` = [block length L (steps), full
    blocks, steps in ``part``].  When all BLOCKS blocks are full, neighbours
    are merged (BLOCKS/2 blocks of 2 L steps).  The sums depend only on the
    sequence of values, not on how it is cut into calls (resume bit for bit).
    """
    nb, m = blocks.shape
    for r in range(values.shape[0]):
        for c in range(m):
            part[c] += values[r, c]
        meta[2] += 1
        if meta[2] == meta[0]:
            n = meta[1]
            for c in range(m):
                blocks[n, c] = part[c]
                part[c] = 0.0
            meta[1] = n + 1
            meta[2] = 0
            if meta[1] == nb:
                for i in range(nb // 2):
                    for c in range(m):
                        blocks[i, c] = blocks[2 * i, c] + blocks[2 * i + 1, c]
                for i in range(nb // 2, nb):
                    for c in range(m):
                        blocks[i, c] = 0.0
                meta[1] = nb // 2
                meta[0] *= 2


@njit(cache=True)
def add_to_series(series, meta, step0, rows):
    """Keep the rows (steps x m) of the steps that are multiples of the interval.

    ``meta`` = [points kept, interval (steps)]; row r is step ``step0 + r``.
    When ``series`` is full every second point is dropped and the interval
    doubles, so at most len(series) points span the whole run."""
    cap, m = series.shape
    for r in range(rows.shape[0]):
        k = step0 + r
        if k % meta[1] != 0:
            continue
        if meta[0] == cap:
            for j in range(cap // 2):
                for c in range(m):
                    series[j, c] = series[2 * j, c]
            meta[0] = cap // 2
            meta[1] *= 2
            if k % meta[1] != 0:
                continue
        for c in range(m):
            series[meta[0], c] = rows[r, c]
        meta[0] += 1


def block_summary(blocks, part, meta):
    """(block means (B x m) of the full blocks, block length, steps, sums (m))."""
    length, full, rest = int(meta[0]), int(meta[1]), int(meta[2])
    sums = blocks[:full].sum(axis=0) + part
    return blocks[:full] / length, length, full * length + rest, sums


def pooled_mean_and_error(block_means, length, steps, sums):
    """Mean over all ``steps`` (``sums``/``steps``) and its batch-means error
    from the spread of the full blocks of ``length`` steps (several replicas:
    their blocks and steps pooled): std(block means) sqrt(length/steps)."""
    b = np.asarray(block_means, dtype=float)
    mean = np.asarray(sums, dtype=float) / steps
    if b.shape[0] < 2:
        return mean, np.full_like(mean, np.nan)
    return mean, b.std(axis=0, ddof=1) * np.sqrt(length / steps)


def pooled_ratio_and_error(num_blocks, den_blocks, length, steps, num_sum, den_sum):
    """Ratio of the overall means, error from the spread of the block ratios."""
    ratio = float(num_sum / den_sum)
    if np.shape(num_blocks)[0] < 2:
        return ratio, float("nan")
    r = np.asarray(num_blocks, dtype=float) / np.asarray(den_blocks, dtype=float)
    return ratio, float(r.std(ddof=1) * np.sqrt(length / steps))


#: block lengths L, 2L, 4L whose batch-means errors are compared
ERROR_LEVELS = 3
#: fewest blocks (all replicas together) a merged level needs to be compared
MIN_LEVEL_BLOCKS = 5


def block_levels(per_replica, levels: int = ERROR_LEVELS):
    """[(factor f, pooled block means of f L steps)] for f = 1, 2, 4 ...: each
    replica's consecutive full blocks averaged in pairs (an odd last one left
    out), a merged level kept while all replicas together have at least
    ``MIN_LEVEL_BLOCKS`` of its blocks."""
    cur = [np.asarray(b, dtype=float) for b in per_replica]
    out = []
    for k in range(levels):
        pooled = np.concatenate(cur)
        if k and pooled.shape[0] < MIN_LEVEL_BLOCKS:
            break
        out.append((2**k, pooled))
        cur = [0.5 * (b[0:len(b) // 2 * 2:2] + b[1:len(b) // 2 * 2:2]) for b in cur]
    return out


#: largest lag-1 autocorrelation of the block means the AR(1) bound takes
AR1_MAX = 0.99


def ar1_factor(per_replica) -> np.ndarray:
    """sqrt of the factor by which the lag-1 autocorrelation r of the block means
    (within each replica, about the pooled mean, clipped to [0, AR1_MAX]) inflates
    the variance of the mean of n AR(1) terms over that of n independent ones:
    (1 + r)/(1 - r) - 2 r (1 - r^n) / (n (1 - r)^2), n the blocks per replica.
    1 where r is within two standard errors of 0 (r < 2/sqrt(blocks)): blocks long
    enough for the blocking, whose own levels then hold the correlation, are left to
    it, rather than raised by the noise of r (a 16 % high error bar otherwise)."""
    blocks = [np.asarray(b, dtype=float) for b in per_replica]
    pooled = np.concatenate(blocks)
    if pooled.shape[0] < 3:
        return np.ones(pooled.shape[1:])
    dev = [b - pooled.mean(axis=0) for b in blocks]
    c0 = sum((d * d).sum(axis=0) for d in dev)
    c1 = sum((d[1:] * d[:-1]).sum(axis=0) for d in dev)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.clip(np.where(c0 > 0, c1 / c0, 0.0), 0.0, AR1_MAX)
    r = np.where(r < 2.0 / np.sqrt(pooled.shape[0]), 0.0, r)
    n = pooled.shape[0] / len(blocks)
    f = (1 + r) / (1 - r) - 2 * r * (1 - r**n) / (n * (1 - r) ** 2)
    return np.sqrt(np.maximum(f, 1.0))


def blocked_mean_and_error(per_replica, length, steps, sums):
    """:func:`pooled_mean_and_error` with the error the largest over the block
    lengths of :func:`block_levels` (Flyvbjerg and Petersen's blocking: the
    batch-means error grows with the block length until the blocks are longer
    than the correlation time; a short run of a slowly relaxing species, e.g.
    m2/m1 = 50, has blocks shorter than that) and of the full blocks' error
    times :func:`ar1_factor` (the blocks' lag-1 correlation taken as that of an
    AR(1) series: where even 4L is short against the correlation time, blocking
    alone gives 0.5-0.8 of the true error, this 0.75-1.0).  ``per_replica``:
    each replica's full-block means."""
    mean = np.asarray(sums, dtype=float) / steps
    errs = [pooled_mean_and_error(b, length * f, steps, sums)[1]
            for f, b in block_levels(per_replica)]
    errs.append(errs[0] * ar1_factor(per_replica))
    return mean, np.max(errs, axis=0)


def blocked_error(batch_means) -> np.ndarray:
    """Standard error of the mean of consecutive ``batch_means`` (batches x m): the
    largest over the block lengths of :func:`block_levels` of :func:`mean_and_error`'s
    (the blocking of :func:`blocked_mean_and_error`, for one stretch of one replica,
    without its AR(1) bound: a drift, which the stationarity check looks for, reads
    as a lag-1 correlation near 1 and would hide itself in it)."""
    return np.max([mean_and_error(b)[1] for _, b in block_levels([batch_means])], axis=0)


def blocked_ratio_and_error(num_blocks, den_blocks, length, steps, num_sum, den_sum):
    """:func:`pooled_ratio_and_error` with the error the largest over the block
    lengths of :func:`block_levels` and of the AR(1) bound of the block ratios
    (see :func:`blocked_mean_and_error`); ``num_blocks``, ``den_blocks``: each
    replica's full-block means."""
    ratio = float(num_sum / den_sum)
    errs = [pooled_ratio_and_error(n, d, length * f, steps, num_sum, den_sum)[1]
            for (f, n), (_, d) in zip(block_levels(num_blocks), block_levels(den_blocks))]
    with np.errstate(invalid="ignore", divide="ignore"):
        ratios = [np.asarray(n, dtype=float) / np.asarray(d, dtype=float)
                  for n, d in zip(num_blocks, den_blocks)]
    errs.append(errs[0] * float(ar1_factor(ratios)))
    return ratio, float(max(errs))


def pool_blocks(replicas):
    """The online blocks of several replicas of the same run length, pooled:
    (list of each replica's full-block means, block length, steps of all
    replicas, sums of all replicas), for :func:`pooled_mean_and_error` and
    :func:`pooled_ratio_and_error`.  ``replicas``: (blocks, part, meta) each."""
    means, length, steps, sums = [], None, 0, 0.0
    for blocks, part, meta in replicas:
        m, n_len, n, tot = block_summary(blocks, part, meta)
        if length is not None and n_len != length:
            raise ValueError("pool_blocks: replicas with different block lengths")
        means.append(m)
        length, steps, sums = n_len, steps + n, sums + tot
    return means, length, steps, sums
