"""Compiled per-point steady state of the two-species Gaussian energy balance.

Called by :func:`granmix.theory._steady._solve_bracket` (method ``"bracket"``); the
vectorised numpy/scipy route of the same module (method ``"vectorised"``) is its
independent reference.  Per point, in the scaled units of ``_solve_bracket`` (masses in
units of the heavier, pair weights in units of the largest, given as logarithms): the
loss coefficients A_ij, B_ij of :func:`granmix.theory._balance.loss_coefficients`, the
residual in u = ln(T1/T2) of :func:`granmix.theory._steady._binary_residual` on the same
scan of ln(gamma) and the same count of sign changes (one bracket and a unique root, or
the reason there is none), Brent's method (inverse quadratic interpolation safeguarded
by bisection) inside the bracket, then the temperatures from homogeneity and the cooling
rates from the balances.  The residual's ``kind``: 0 forced (the ratio of the two energy
balances at the inputs f1, f2), 1 equal cooling rates, 2 one free species (``solved``)
in a held bath.  The outcome is a code of :data:`CODES`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["solve_binary", "KINDS", "CODES"]

#: the residual kinds of :func:`granmix.theory._steady._binary_equation`, by number
KINDS = {"forced": 0, "cooling": 1, "bath": 2}

#: outcome codes (the solver's messages are chosen by them)
CODES = ("found", "no root", "several roots", "not converged", "weights", "nothing dissipates",
         "out of range")
FOUND, NO_ROOT, SEVERAL, NOT_CONVERGED, WEIGHTS, NOTHING, OUT_OF_RANGE = range(7)

_EPS = np.finfo(float).eps


@njit(cache=True, error_model="numpy")
def _losses(gamma, a11, a12, a21, a22, b12, b21, inv_m1, inv_m2):
    """(L_1, L_2) at T1 = gamma, T2 = 1 (scaled units)."""
    g11 = 4.0 * gamma * inv_m1
    g12 = 2.0 * gamma * inv_m1 + 2.0 * inv_m2
    g22 = 4.0 * inv_m2
    s12 = math.sqrt(g12)
    cross = gamma - 1.0
    loss1 = a11 * g11 * math.sqrt(g11) + (a12 * g12 + b12 * cross) * s12
    loss2 = a22 * g22 * math.sqrt(g22) + (a21 * g12 - b21 * cross) * s12
    return loss1, loss2


@njit(cache=True, error_model="numpy")
def _residual(u, co, f1, f2, kind, solved, gamma=-1.0):
    if gamma < 0.0:
        gamma = math.exp(u)
    loss1, loss2 = _losses(gamma, co[0], co[1], co[2], co[3], co[4], co[5], co[6], co[7])
    # scale out the growth ~ (1 + gamma)^(3/2) so values stay O(1)
    scale = (1.0 + gamma) * math.sqrt(1.0 + gamma)
    if kind == 0:
        res = loss1 * f2 - loss2 * f1
    elif kind == 1:
        res = loss1 - gamma * loss2
        scale = scale * (1.0 + gamma)
    elif solved == 0:
        res = loss1
    else:
        res = -loss2
    return res / scale


@njit(cache=True, error_model="numpy")
def _sign(x):
    if x > 0.0:
        return 1
    if x < 0.0:
        return -1
    if x == 0.0:
        return 0
    return 2  # NaN: neither a sign change nor a zero


@njit(cache=True, error_model="numpy")
def _root(scan, scan_gamma, vals, signs, co, f1, f2, kind, solved, xtol, max_iter):
    """(u, number of roots, converged, evaluations, iterations) for one point."""
    ns = scan.shape[0]
    for k in range(ns):
        vals[k] = _residual(scan[k], co, f1, f2, kind, solved, scan_gamma[k])
        signs[k] = _sign(vals[k])
    roots = 0
    first_change = -1
    first_zero = -1
    for k in range(ns):
        if signs[k] == 0:
            roots += 1
            if first_zero < 0:
                first_zero = k
        if k + 1 < ns and signs[k] != 2 and signs[k + 1] != 2 and signs[k] * signs[k + 1] < 0:
            roots += 1
            if first_change < 0:
                first_change = k
    if first_zero >= 0:
        return scan[first_zero], roots, True, ns, 0
    if roots != 1:
        return np.nan, roots, False, ns, 0
    a = scan[first_change]
    b = scan[first_change + 1]
    fa = vals[first_change]
    fb = vals[first_change + 1]
    c = a
    fc = fa
    d = b - a
    e = d
    it = 0
    while it < max_iter:
        if (fb > 0.0 and fc > 0.0) or (fb < 0.0 and fc < 0.0):
            c = a
            fc = fa
            d = b - a
            e = d
        if abs(fc) < abs(fb):
            a = b
            b = c
            c = a
            fa = fb
            fb = fc
            fc = fa
        tol = 2.0 * _EPS * abs(b) + 0.5 * xtol
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b, roots, True, ns + it, it
        if abs(e) >= tol and abs(fa) > abs(fb):
            q0 = fb / fa
            if a == c:
                p = 2.0 * m * q0
                q = 1.0 - q0
            else:
                q = fa / fc
                r = fb / fc
                p = q0 * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (q0 - 1.0)
            if p > 0.0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e = d
                d = p / q
            else:
                d = m
                e = m
        else:
            d = m
            e = m
        a = b
        fa = fb
        if abs(d) > tol:
            b += d
        elif m > 0.0:
            b += tol
        else:
            b -= tol
        fb = _residual(b, co, f1, f2, kind, solved)
        it += 1
        if not math.isfinite(fb):
            break
    return b, roots, False, ns + it, it


#: points per block of the parallel loop (each block has its own scratch arrays)
BLOCK = 4096


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def solve_binary(scan, mass, log_w, alpha, power, log_p, x, log_t, kind, solved, tracer, xtol,
                 max_iter):
    """Every point: (gamma, T (size, 2), zeta (size, 2), code, nfev, nit).

    mass (size, 2); log_w (size, 2, 2) ln of the pair weights; alpha (size, 2, 2);
    power (size, 2) the inputs FT_i in units of exp(log_p) (forced); x (size, 2) the
    number fractions; log_t (size) ln of the imposed temperature (the mixture's for
    equal cooling rates, the bath's otherwise)."""
    size = mass.shape[0]
    ns = scan.shape[0]
    gamma_out = np.full(size, np.nan)
    T = np.full((size, 2), np.nan)
    zeta = np.full((size, 2), np.nan)
    code = np.zeros(size, dtype=np.int64)
    nfev = np.full(size, ns, dtype=np.int64)
    nit = np.zeros(size, dtype=np.int64)
    scan_gamma = np.exp(scan)
    # blocks of points on the threads; each point is computed as alone (bit for bit the
    # same result whatever the number of threads)
    for block in prange((size + BLOCK - 1) // BLOCK):
        _block(block * BLOCK, min(size, (block + 1) * BLOCK), scan, scan_gamma, mass, log_w,
               alpha, power, log_p, x, log_t, kind, solved, tracer, xtol, max_iter,
               gamma_out, T, zeta, code, nfev, nit)
    return gamma_out, T, zeta, code, nfev, nit


@njit(cache=True, error_model="numpy")
def _block(start, stop, scan, scan_gamma, mass, log_w, alpha, power, log_p, x, log_t, kind,
           solved, tracer, xtol, max_iter, gamma_out, T, zeta, code, nfev, nit):
    """The points start..stop-1 of :func:`solve_binary`, written into its outputs."""
    ns = scan.shape[0]
    vals = np.empty(ns)
    signs = np.empty(ns, dtype=np.int64)
    co = np.empty(8)
    mn = np.empty(2)
    w = np.empty((2, 2))
    a = np.empty((2, 2))
    t1 = np.empty(2)
    for s in range(start, stop):
        top = max(mass[s, 0], mass[s, 1])
        log_c = math.log(top)
        mn[0] = mass[s, 0] / top
        mn[1] = mass[s, 1] / top
        log_k = max(max(log_w[s, 0, 0], log_w[s, 0, 1]), max(log_w[s, 1, 0], log_w[s, 1, 1]))
        if not math.isfinite(log_k):
            code[s] = WEIGHTS
            nfev[s] = 0
            continue
        inelastic = False
        for i in range(2):
            for j in range(2):
                w[i, j] = math.exp(log_w[s, i, j] - log_k)
                mu_ji = mn[j] / (mn[i] + mn[j])
                a[i, j] = mn[i] * w[i, j] * mu_ji ** 2 * (1.0 - alpha[s, i, j] ** 2)
                if (1.0 - alpha[s, i, j] ** 2) * w[i, j] > 0.0:
                    inelastic = True
        co[0], co[1], co[2], co[3] = a[0, 0], a[0, 1], a[1, 0], a[1, 1]
        co[4] = 4.0 * mn[0] * w[0, 1] * (mn[1] / (mn[0] + mn[1])) * (1.0 + alpha[s, 0, 1]) \
            / (mn[0] + mn[1])
        co[5] = 4.0 * mn[1] * w[1, 0] * (mn[0] / (mn[1] + mn[0])) * (1.0 + alpha[s, 1, 0]) \
            / (mn[1] + mn[0])
        co[6] = 1.0 / mn[0]
        co[7] = 1.0 / mn[1]
        f1 = power[s, 0]
        f2 = power[s, 1]
        u, roots, conv, nf, ni = _root(scan, scan_gamma, vals, signs, co, f1, f2, kind, solved,
                                       xtol, max_iter)
        nfev[s] = nf
        nit[s] = ni
        ok = roots == 1 and conv
        if roots == 0:
            code[s] = NO_ROOT
        elif roots > 1:
            code[s] = SEVERAL
        elif not conv:
            code[s] = NOT_CONVERGED
        gamma = math.exp(u)
        gamma_out[s] = gamma
        t1[0] = gamma
        t1[1] = 1.0
        loss1, loss2 = _losses(gamma, co[0], co[1], co[2], co[3], co[4], co[5], co[6], co[7])
        if kind == 0:
            log_s = (2.0 / 3.0) * (log_p[s] + math.log(f1 + f2) - log_c - log_k
                                   - math.log(loss1 + loss2)) if loss1 + loss2 > 0.0 \
                else math.inf
            dissipates = math.isfinite(log_s) and inelastic
            if ok and not dissipates:
                code[s] = NOTHING
                ok = False
            if not dissipates:
                log_s = math.inf
            log_scale = log_c + log_s
        elif kind == 1:
            log_scale = log_t[s] - math.log(x[s, 0] * gamma + x[s, 1])
        else:
            log_scale = log_t[s] - math.log(t1[1 - solved])
        factor = math.exp(log_k + 0.5 * (log_scale - log_c))
        if ok:
            # the cooling rates from the balances (steady._steady_cooling_rates)
            if kind == 0:
                z0 = f1 * ((loss1 + loss2) / (f1 + f2)) / t1[0]
                z1 = f2 * ((loss1 + loss2) / (f1 + f2)) / t1[1]
            else:
                d1, d2 = _losses(gamma, co[0], co[1], co[2], co[3], 0.0, 0.0, co[6], co[7])
                dissipation = x[s, 0] * d1 + x[s, 1] * d2
                if kind == 1:
                    z0 = dissipation / (x[s, 0] * gamma + x[s, 1])
                    z1 = z0
                else:
                    held = 1 - solved
                    zh = (loss2 if held == 1 else loss1) / t1[held]
                    if not tracer:
                        zh = dissipation / (x[s, held] * t1[held])
                    z0 = 0.0 if solved == 0 else zh
                    z1 = 0.0 if solved == 1 else zh
        else:
            z0 = loss1 / t1[0]
            z1 = loss2 / t1[1]
        scale = math.exp(log_scale)
        T[s, 0] = t1[0] * scale
        T[s, 1] = t1[1] * scale
        zeta[s, 0] = z0 * factor
        zeta[s, 1] = z1 * factor
        if ok and not (math.isfinite(T[s, 0]) and math.isfinite(T[s, 1])
                       and math.isfinite(zeta[s, 0]) and math.isfinite(zeta[s, 1])
                       and T[s, 0] > 0.0 and T[s, 1] > 0.0):
            code[s] = OUT_OF_RANGE
