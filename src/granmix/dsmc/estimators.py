"""Estimators of the DSMC engine: batch means, kurtosis, histograms.

The steady-state averages use batch means: the production part of each
replica's time series is cut into ``BATCHES`` consecutive batches whose means
are treated as independent; the standard error of a mean is the standard
deviation of the batch means over sqrt(number of batches), pooled over all
replicas (so the replicas' spread enters the error bar).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BATCHES", "batch_values", "mean_and_error", "ratio_and_error", "kurtosis_from_q"]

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
