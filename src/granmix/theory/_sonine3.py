"""Kinetic theory to the second Sonine order: temperatures, a2_i and a3_i of every species.

Each species is taken as f_i = f_i,Maxwell(T_i) [1 + a2_i S2(x_i) + a3_i S3(x_i)],
x_i = m_i v^2/(2 T_i), S2, S3 the Laguerre polynomials L_2^(d/2-1), L_3^(d/2-1), so that

    a2_i = (d/(d+2)) <v^4>_i/<v^2>_i^2 - 1,
    <v^6>_i/<v^6>_i,Maxwell = 1 + 3 a2_i - a3_i.

The unknowns T_i, a2_i, a3_i of the species the heating does not hold solve the
second-, fourth- and sixth-moment balances

    M2_i + h2_i = 0,    M4_i + h4_i = 0,    M6_i + h6_i = 0,

M2_i, M4_i, M6_i the collisional rates of change of <v^2>_i, <v^4>_i, <v^6>_i
(:func:`collision_moments3`: the tables of :mod:`granmix.theory._sonine_moments`, derived
by ``tools/derive_sonine.py``, exact for the ansatz to first order in the coefficients),
h2_i, h4_i, h6_i the heating's inputs (``fourth_moment_input`` and ``sixth_moment_input``
of :mod:`granmix.heating`, with h2_i = -M2_i, the second-moment balance).

Every balance is linearised in (a2, a3): the collision moments are derived to first order,
and the heating inputs of the scaling solution (free cooling, Gaussian thermostat), which
multiply (1 + a2_i) or (1 + 3 a2_i - a3_i) by M2_i, keep only the Gaussian part of M2_i in
that product, as the linear first-Sonine closure does (``"sonine-linear"``).  With a3 = 0 and
the sixth-moment rows dropped the equations are those of ``"sonine-linear"``.

Units: theta_i = 2 T_i/m_i [velocity^2]; M_k [velocity^k/time].
"""

from __future__ import annotations

import functools
import math

import numpy as np

from granmix.theory import _sonine_moments
from granmix.theory._sonine import (_finish, _pair_arrays, damped_newton, flat_inputs,
                                    reduced_forcing, reduced_temperature_row, reduced_units)

__all__ = ["collision_moments3", "solve_sonine3", "A3_LIMIT"]

#: the terms of the moment tables this closure reads: linear in (a2, a3)
TERMS = ("1", "a2_i", "a2_j", "a3_i", "a3_j")
#: largest |a3| accepted as a physical second-Sonine-order state
A3_LIMIT = 0.6


@functools.lru_cache(maxsize=8)
def _tables(dim: int):
    c = _sonine_moments.table(dim, (2, 4, 6), TERMS)
    return c, math.pi ** ((dim - 1) / 2) / math.gamma(dim / 2)


def _pair_terms(theta, weight, b, dim):
    """Per pair (..., N, N, 3, 5): W_ij B_d theta_ij^(k/2) P_psi,t, k = 3, 5, 7."""
    c, b_d = _tables(dim)
    ti = theta[..., :, None]
    tij = ti + theta[..., None, :]
    lam = ti / tij
    lp = lam[..., None] ** np.arange(c.shape[2])
    bp = b[..., None] ** np.arange(c.shape[3])
    p = np.einsum("mtpq,...p,...q->...mt", c, lp, bp)
    scale = weight * b_d * np.sqrt(tij) * tij
    for k in range(3):
        p[..., k, :] *= (scale * tij ** k)[..., None]
    return p


def _moments(theta, a2, a3, weight, b, dim):
    """(M2, M4, M6, M2 Gaussian part) per species, each (..., N)."""
    k = _pair_terms(theta, weight, b, dim)
    coef = np.stack([np.ones_like(a2[..., :, None] * a2[..., None, :]),
                     np.broadcast_to(a2[..., :, None], k.shape[:-2]),
                     np.broadcast_to(a2[..., None, :], k.shape[:-2]),
                     np.broadcast_to(a3[..., :, None], k.shape[:-2]),
                     np.broadcast_to(a3[..., None, :], k.shape[:-2])], axis=-1)
    m = np.einsum("...jmt,...jt->...m", k, coef)
    return m[..., 0], m[..., 1], m[..., 2], k[..., 0, 0].sum(axis=-1)


def _broadcast(theta, a2, a3, w, b):
    shape = np.broadcast_shapes(theta.shape, a2.shape, a3.shape, w.shape[:-1], b.shape[:-1])
    n = shape[-1]
    return tuple(np.broadcast_to(x, shape) for x in (theta, a2, a3)) + (
        np.broadcast_to(w, shape + (n,)), np.broadcast_to(b, shape + (n,)))


def collision_moments3(mixture, temperatures, a2, a3, *, number_density=None):
    """Collisional rates of change of <v^2>_i, <v^4>_i and <v^6>_i per particle of
    species i, to first order in the Sonine coefficients.

    Parameters
    ----------
    mixture : :class:`~granmix.mixture.Mixture` (batch axes broadcast).
    temperatures : (..., N) T_i [energy].
    a2, a3 : (..., N) Sonine coefficients.
    number_density : partner number densities overriding the mixture's [length^-d].

    Returns
    -------
    (M2, M4, M6) : arrays (..., N) [velocity^2/time], [velocity^4/time], [velocity^6/time].
    """
    theta = 2.0 * np.asarray(temperatures, dtype=float) / mixture.mass
    w, b = _pair_arrays(mixture, number_density)
    theta, a2, a3, w, b = _broadcast(theta, np.asarray(a2, float), np.asarray(a3, float), w, b)
    m2, m4, m6, _ = _moments(theta, a2, a3, w, b, mixture.dim)
    return m2, m4, m6


def _inputs(heating, dim, theta, a2, a3, m2, m2_gauss):
    """(h4, h6) with h2 = -M2, linearised: the coefficient-dependent parts of the inputs
    multiply the Gaussian part of M2 only."""
    zero = np.zeros_like(a2)
    h4 = (heating.fourth_moment_input(dim, theta, a2, -m2_gauss)
          + heating.fourth_moment_input(dim, theta, zero, m2_gauss - m2))
    h6 = (heating.sixth_moment_input(dim, theta, a2, a3, -m2_gauss)
          + heating.sixth_moment_input(dim, theta, zero, zero, m2_gauss - m2))
    return h4, h6


def sonine3_residuals(theta, a2, a3, weight, b, dim, heating, h2_forced):
    """Scaled residuals (..., 3N) of the balances (flat batch): second-moment rows (cooling
    heatings: cooling-rate differences, the last row left for the normalisation), then the
    fourth- and sixth-moment rows.  Held species' rows are for the caller to drop."""
    m2, m4, m6, m2g = _moments(theta, a2, a3, weight, b, dim)
    # the collision-frequency scale of the moments, B_d included (as in _sonine)
    nu = _tables(dim)[1] * np.sum(weight * np.sqrt(theta[..., :, None] + theta[..., None, :]),
                                  axis=-1)
    if heating.cooling:
        zeta = -m2 / theta
        res2 = (zeta - zeta[..., -1:]) / nu
    else:
        res2 = (m2 + h2_forced) / (nu * theta)
    h4, h6 = _inputs(heating, dim, theta, a2, a3, m2, m2g)
    nt = nu * theta
    return np.concatenate([res2, (m4 + h4) / (nt * theta), (m6 + h6) / (nt * theta * theta)],
                          axis=-1)


def solve_sonine3(mixture, heating, gaussian, *, tol=1e-12, max_iter=80):
    """Damped Newton iteration from the Gaussian steady state ``gaussian`` onto the
    second-Sonine-order state, vectorised over the batch (any N, d, chi, heating).

    Returns (T (..., N), a2 (..., N), a3 (..., N), zeta (..., N), success (...),
    message (...), nit (...)).  The checks of :func:`granmix.theory._sonine.solve_sonine`
    apply (|a2_i| <= A2_LIMIT, the branch of the Gaussian state), and |a3_i| <= A3_LIMIT.
    """
    shape, size, n, dim, w, b, mass, x, T0, ok0 = flat_inputs(mixture, heating, gaussian)
    free = [i for i in range(n) if i not in heating.held_species(n)]
    nf = len(free)
    cooling = heating.cooling
    theta_fixed, unit, rate = reduced_units(T0, mass)  # solved in these units
    h2_of = reduced_forcing(mixture, heating, T0, mass, unit, rate)

    def unpack(y, idx):
        theta = theta_fixed[idx].copy()
        a2 = np.zeros((len(idx), n))
        a3 = np.zeros((len(idx), n))
        theta[:, free] = np.exp(y[:, :nf])
        a2[:, free] = y[:, nf:2 * nf]
        a3[:, free] = y[:, 2 * nf:]
        return theta, a2, a3

    def residual(y, idx):
        theta, a2, a3 = unpack(y, idx)
        r = sonine3_residuals(theta, a2, a3, w[idx], b[idx], dim, heating, h2_of(theta, idx))
        rows = [r[:, k * n:(k + 1) * n][:, free] for k in range(3)]
        if cooling:
            rows[0][:, -1] = reduced_temperature_row(x[idx], theta, mass[idx], unit[idx],
                                                     heating.temperature)
        return np.concatenate(rows, axis=-1)

    y = np.concatenate([np.log(theta_fixed[:, free]), np.zeros((size, 2 * nf))], axis=-1)
    active = np.flatnonzero(ok0 & np.all(np.isfinite(y), axis=-1))
    ok, nit = damped_newton(residual, y, active, nf, tol, max_iter)

    theta, a2, a3 = unpack(y, np.arange(size))
    with np.errstate(all="ignore"):
        m2 = _moments(theta, a2, a3, w, b, dim)[0]
        zeta = -2.0 * m2 / (dim * theta) * rate
        T = 0.5 * theta * unit * mass
    wild3 = ok & ~(np.max(np.abs(a3), axis=-1) <= A3_LIMIT)
    T, a2, zeta, ok, messages, nit = _finish(mixture, heating, gaussian, T, a2, w, b,
                                             ok & ~wild3, nit, "linear", zeta=zeta,
                                             state="second-Sonine-order")
    messages = np.asarray(messages, dtype=object).reshape(size)
    messages[wild3 & ok0] = (f"no physical second-Sonine-order state: |a3| > {A3_LIMIT} "
                             "(the expansion does not hold here)")
    a3 = np.where(np.asarray(ok).reshape(size)[:, None], a3, np.nan).reshape(shape + (n,))
    return T, a2, a3, zeta, ok, messages.reshape(shape), nit

