"""Compiled per-point Newton iteration of the two-species first-Sonine balances.

Called by :func:`granmix.theory._sonine._solve_binary` with the coefficient tables of
:mod:`granmix.theory._sonine_moments` (C[moment, term, lam power, b power]).  Per point
the tables are evaluated in b once: the like pairs at lam = 1/2 (constants), the unlike
pair as a polynomial in lam = theta_i/theta_ij.  Unknowns: u = ln(T1/T2) (T2 = 1) and
the a2 of the free species.  The heating enters through ``mode`` (0: forced, the ratio
of the two energy balances at the given inputs h2; 1: equal cooling rates; 2: one free
species in a held bath) and its fourth-moment input h4_i = theta_i (g0 + g1 a2_i) h2_i
with h2_i = -M2_i (g0, g1 read off the heating's ``fourth_moment_input``, which is
linear in theta_i h2_i and affine in a2_i).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["solve_points"]


@njit(cache=True, error_model="numpy")
def _prepare(C, b, like, cross):
    """like[sp, mom, t] at lam = 1/2 and cross[sp, mom, t, p] with b_ij inserted."""
    npow, nq = C.shape[2], C.shape[3]
    for sp in range(2):
        bl = b[sp, sp]
        bc = b[sp, 1 - sp]
        for mom in range(2):
            for t in range(4):
                acc_like = 0.0
                half = 1.0
                for p in range(npow):
                    vl = 0.0
                    vc = 0.0
                    for q in range(nq - 1, -1, -1):
                        vl = vl * bl + C[mom, t, p, q]
                        vc = vc * bc + C[mom, t, p, q]
                    acc_like += vl * half
                    half *= 0.5
                    cross[sp, mom, t, p] = vc
                like[sp, mom, t] = acc_like


@njit(cache=True, error_model="numpy")
def _terms(u, like, cross, wl, wc, nu_w, mass, kl, kc, geo):
    """At u: the scaled pair terms kl[sp, mom, t] (like pair), kc[sp, mom, t] (unlike
    pair) and geo = (theta_0, theta_1, nu_0, nu_1)."""
    th0 = 2.0 * math.exp(u) / mass[0]
    th1 = 2.0 / mass[1]
    t01 = th0 + th1
    s01 = math.sqrt(t01)
    npow = cross.shape[3]
    for sp in range(2):
        th = th0 if sp == 0 else th1
        lam = th / t01
        tii = 2.0 * th
        f_like = wl[sp] * math.sqrt(tii) * tii
        f_cross = wc[sp] * s01 * t01
        for mom in range(2):
            for t in range(4):
                acc = cross[sp, mom, t, npow - 1]
                for p in range(npow - 2, -1, -1):
                    acc = acc * lam + cross[sp, mom, t, p]
                kc[sp, mom, t] = acc * f_cross
                kl[sp, mom, t] = like[sp, mom, t] * f_like
            f_like *= tii
            f_cross *= t01
    geo[0] = th0
    geo[1] = th1
    geo[2] = nu_w[0, 0] * math.sqrt(2.0 * th0) + nu_w[0, 1] * s01
    geo[3] = nu_w[1, 0] * s01 + nu_w[1, 1] * math.sqrt(2.0 * th1)


@njit(cache=True, error_model="numpy")
def _balances(a0, a1, kl, kc, geo, h2, mode, free, g0, g1, linear, m, out):
    """Residuals into ``out`` (energy balance, then the free species' fourth moments) and
    the moments into m[sp, 0: M2 | 1: M4 | 2: M2 Gaussian part]."""
    for sp in range(2):
        ai = a0 if sp == 0 else a1
        aj = a1 if sp == 0 else a0
        for mom in range(2):
            m[sp, mom] = (kl[sp, mom, 0] + ai * (kl[sp, mom, 1] + kl[sp, mom, 2])
                          + ai * ai * kl[sp, mom, 3]
                          + kc[sp, mom, 0] + ai * kc[sp, mom, 1] + aj * kc[sp, mom, 2]
                          + ai * aj * kc[sp, mom, 3])
        m[sp, 2] = kl[sp, 0, 0] + kc[sp, 0, 0]
    th0, th1 = geo[0], geo[1]
    if mode == 0:
        x0 = m[0, 0] * h2[1]
        x1 = m[1, 0] * h2[0]
        out[0] = (x0 - x1) / (abs(x0) + abs(x1))
    elif mode == 1:
        z0 = m[0, 0] / th0
        z1 = m[1, 0] / th1
        out[0] = (z0 - z1) / (abs(z0) + abs(z1))
    else:
        f = free[0]
        out[0] = m[f, 0] / (geo[2 + f] * geo[f])
    for j in range(free.shape[0]):
        sp = free[j]
        th = geo[sp]
        asp = a0 if sp == 0 else a1
        if linear:
            h4 = -th * ((g0 + g1 * asp) * m[sp, 2] + g0 * (m[sp, 0] - m[sp, 2]))
        else:
            h4 = -th * (g0 + g1 * asp) * m[sp, 0]
        out[1 + j] = (m[sp, 1] + h4) / (geo[2 + sp] * th * th)


@njit(cache=True, error_model="numpy")
def solve_points(u0, C, b, wl, wc, nu_w, mass, h2, mode, free, g0, g1, linear, max_iter, tol):
    """Newton from (u0, a2 = 0) at every point; returns (u, a2, M2, converged, iterations)."""
    size = u0.shape[0]
    nf = free.shape[0]
    k = 1 + nf
    u_out = np.empty(size)
    a_out = np.zeros((size, 2))
    m2_out = np.full((size, 2), np.nan)
    ok = np.zeros(size, dtype=np.bool_)
    nit = np.zeros(size, dtype=np.int64)
    r = np.empty(k)
    rh = np.empty(k)
    jac = np.empty((k, k))
    work = np.empty((k, k))
    step = np.empty(k)
    m = np.empty((2, 3))
    kl = np.empty((2, 2, 4))
    kc = np.empty((2, 2, 4))
    klh = np.empty((2, 2, 4))
    kch = np.empty((2, 2, 4))
    geo = np.empty(4)
    geoh = np.empty(4)
    like = np.empty((2, 2, 4))
    cross = np.empty((2, 2, 4, C.shape[2]))
    h = 1e-7
    for s in range(size):
        u = u0[s]
        a = np.zeros(2)
        u_out[s] = u
        if not math.isfinite(u):
            continue
        _prepare(C, b[s], like, cross)
        wl_s, wc_s, nu_s, mass_s, h2_s = wl[s], wc[s], nu_w[s], mass[s], h2[s]
        for it in range(max_iter):
            _terms(u, like, cross, wl_s, wc_s, nu_s, mass_s, kl, kc, geo)
            _balances(a[0], a[1], kl, kc, geo, h2_s, mode, free, g0, g1, linear, m, r)
            big = 0.0
            for i in range(k):
                big = max(big, abs(r[i]))
            if not math.isfinite(big):
                break
            if big < tol:
                ok[s] = True
                m2_out[s, 0] = m[0, 0]
                m2_out[s, 1] = m[1, 0]
                break
            nit[s] = it + 1
            _terms(u + h, like, cross, wl_s, wc_s, nu_s, mass_s, klh, kch, geoh)
            _balances(a[0], a[1], klh, kch, geoh, h2_s, mode, free, g0, g1, linear, m, rh)
            for i in range(k):
                jac[i, 0] = (rh[i] - r[i]) / h
            for j in range(nf):
                sp = free[j]
                a[sp] += h
                _balances(a[0], a[1], kl, kc, geo, h2_s, mode, free, g0, g1, linear, m, rh)
                a[sp] -= h
                for i in range(k):
                    jac[i, 1 + j] = (rh[i] - r[i]) / h
            if not _solve_small(jac, r, work, step):
                break
            scale = abs(step[0]) / 0.5
            for j in range(nf):
                scale = max(scale, abs(step[1 + j]) / 0.1)
            if scale > 1.0:
                for i in range(k):
                    step[i] /= scale
            u -= step[0]
            for j in range(nf):
                a[free[j]] -= step[1 + j]
        u_out[s] = u
        a_out[s, 0] = a[0]
        a_out[s, 1] = a[1]
    return u_out, a_out, m2_out, ok, nit


@njit(cache=True, error_model="numpy")
def _solve_small(jac, r, A, x):
    """x = jac^-1 r by Gaussian elimination with partial pivoting (k <= 3); False if
    singular or not finite."""
    k = r.shape[0]
    for i in range(k):
        x[i] = r[i]
        for j in range(k):
            A[i, j] = jac[i, j]
    for c in range(k):
        piv = c
        for i in range(c + 1, k):
            if abs(A[i, c]) > abs(A[piv, c]):
                piv = i
        if not A[piv, c] != 0.0:
            return False
        if piv != c:
            for j in range(k):
                A[c, j], A[piv, j] = A[piv, j], A[c, j]
            x[c], x[piv] = x[piv], x[c]
        for i in range(c + 1, k):
            f = A[i, c] / A[c, c]
            for j in range(c, k):
                A[i, j] -= f * A[c, j]
            x[i] -= f * x[c]
    for c in range(k - 1, -1, -1):
        acc = x[c]
        for j in range(c + 1, k):
            acc -= A[c, j] * x[j]
        x[c] = acc / A[c, c]
        if not math.isfinite(x[c]):
            return False
    return True
