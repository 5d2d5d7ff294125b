"""First-Sonine kinetic theory: the temperatures and kurtoses a2_i of every species.

Each species is taken as f_i = f_i,Maxwell(T_i) [1 + a2_i S2(x_i)], x_i = m_i v^2/(2 T_i),
S2(x) = x^2/2 - (d+2) x/2 + d(d+2)/8, so that
a2_i = (d/(d+2)) <v^4>_i/<v^2>_i^2 - 1.  The unknowns T_i, a2_i of the species the
heating does not hold solve the second- and fourth-moment balances

    M2_i + h2_i = 0,    M4_i + h4_i = 0,

with M2_i, M4_i the collisional rates of change of <v^2>_i and <v^4>_i
(:func:`collision_moments`, exact for the ansatz: the coefficient tables of
:mod:`granmix.theory._sonine_moments`, derived by ``tools/derive_sonine.py``),
h2_i = d FT_i/m_i the heating's input to <v^2>_i and h4_i its input to <v^4>_i,
given by each heating's ``fourth_moment_input``.  For free cooling and the
Gaussian thermostat (the scaling solution) h2_i = zeta d theta_i/2 with one common
zeta: the balances become equal cooling rates and M4_i = (d+2) theta_i (1 + a2_i) M2_i.

Two forms (:data:`FORMS`):

``"full"``
    the moments exact for the ansatz, products a2_i a2_j kept;
``"linear"``
    every balance linearised in the a2 (the products a2_i a2_j of the collision
    moments and the product a2_i M2_i of the scaling solution dropped), the form of
    van Noije and Ernst (1998) for one species and of Garzo and Dufty (1999) for
    free-cooling mixtures.

Units: theta_i = 2 T_i/m_i [velocity^2]; M2 [velocity^2/time]; M4 [velocity^4/time].
"""

from __future__ import annotations

import functools
import math

import numpy as np

from granmix._labels import renamed_keywords
from granmix.theory import _sonine_moments
from granmix.theory._balance import log_pair_weights

__all__ = ["collision_moments", "sonine_residuals", "FORMS", "CLOSURE_FORMS", "A2_LIMIT",
           "solve_sonine"]

FORMS = ("full", "linear")
#: the closures of the moment hierarchy by name, with the Sonine form each solves (None:
#: the Gaussian, eq:T1T2); :data:`granmix.theory.CLOSURES` and ``relax`` derive from it
CLOSURE_FORMS = {"gaussian": None, "sonine": "linear", "sonine-full": "full",
                 "sonine-linear": "linear"}

#: the terms of the moment tables the first-Sonine closures read (the product for "full")
TERMS = ("1", "a2_i", "a2_j", "a2_i a2_j")
#: largest |a2| accepted as a physical first-Sonine state
A2_LIMIT = 0.6
#: largest |ln(gamma_sonine/gamma_gaussian)| accepted as the branch of the Gaussian state
BRANCH_LIMIT = 0.5


@functools.lru_cache(maxsize=8)
def _tables(dim: int):
    """Coefficient matrix (LAM_DEGREE + 1, 2*4*(B_DEGREE + 1)) and B_d."""
    c = _sonine_moments.table(dim, (2, 4), TERMS)
    nl = c.shape[2]
    flat = np.ascontiguousarray(c.transpose(2, 0, 1, 3).reshape(nl, -1))
    b_d = math.pi ** ((dim - 1) / 2) / math.gamma(dim / 2)
    return flat, c.shape, b_d


def pair_polynomials(lam, b, dim):
    """P_t(lam, b) of the moment tables, shape (..., 2, 4): [moment v^2 | v^4, term
    1 | a_i | a_j | a_i a_j].  ``lam`` and ``b`` broadcast; dimensionless."""
    flat, shape, _ = _tables(dim)
    lam, b = np.broadcast_arrays(np.asarray(lam, float), np.asarray(b, float))
    out_shape = lam.shape
    lam = lam.reshape(-1)
    b = b.reshape(-1)
    lp = lam[:, None] ** np.arange(shape[2])
    bp = b[:, None] ** np.arange(shape[3])
    y = (lp @ flat).reshape(-1, shape[0], shape[1], shape[3])
    return np.einsum("kmtq,kq->kmt", y, bp).reshape(out_shape + (2, 4))


def _pair_terms(theta, weight, b, dim):
    """Per pair (..., N, N, 2, 4): W_ij B_d theta_ij^(k/2) P_t, k = 3, 5."""
    ti = theta[..., :, None]
    tj = theta[..., None, :]
    tij = ti + tj
    p = pair_polynomials(ti / tij, b, dim)
    _, _, b_d = _tables(dim)
    scale = weight * b_d * np.sqrt(tij)
    p[..., 0, :] *= (scale * tij)[..., None]
    p[..., 1, :] *= (scale * tij * tij)[..., None]
    return p


def _moments(theta, a2, weight, b, dim, form):
    """(M2, M4, M2 Gaussian part) per species, each (..., N)."""
    return _moments_of_terms(_pair_terms(theta, weight, b, dim), a2, form)


def _moments_of_terms(k, a2, form):
    """(M2, M4, M2 Gaussian part) per species from the pair terms of :func:`_pair_terms`."""
    ai = a2[..., :, None]
    aj = a2[..., None, :]
    total = k[..., 0] + ai[..., None] * k[..., 1] + aj[..., None] * k[..., 2]
    if form == "full":
        total = total + (ai * aj)[..., None] * k[..., 3]
    m = total.sum(axis=-2)
    return m[..., 0], m[..., 1], k[..., 0, 0].sum(axis=-1)


def damped_newton(residual, y, active, nf, tol, max_iter):
    """Damped Newton iteration of ``residual(y[active], active)`` towards zero, in place on
    ``y`` (size, k), for the points ``active``; the first ``nf`` unknowns are ln theta_i
    (steps of at most 0.5), the others Sonine coefficients (at most 0.1).  A point whose
    residual or Jacobian is not finite, or whose Jacobian is singular, stops there,
    unconverged.  Returns (converged (size,), iterations (size,))."""
    size, k = y.shape
    ok = np.zeros(size, dtype=bool)
    nit = np.zeros(size, dtype=int)
    eye = np.eye(k)
    with np.errstate(all="ignore"):
        for _ in range(max_iter):
            if active.size == 0:
                break
            ya = y[active]
            r = residual(ya, active)
            finite = np.all(np.isfinite(r), axis=-1)
            done = finite & (np.max(np.abs(r), axis=-1) < tol)
            ok[active[done]] = True
            keep = finite & ~done
            active, ya, r = active[keep], ya[keep], r[keep]
            if active.size == 0:
                break
            h = 1e-7
            jac = np.stack([(residual(ya + h * eye[col], active) - r) / h for col in range(k)],
                           axis=-1)
            bad = ~np.all(np.isfinite(jac), axis=(-2, -1)) | (np.abs(np.linalg.det(jac)) == 0)
            jac[bad] = eye
            step = -np.linalg.solve(jac, r[..., None])[..., 0]
            step[bad] = np.nan
            big = np.maximum(np.max(np.abs(step[:, :nf]), axis=-1) / 0.5,
                             np.max(np.abs(step[:, nf:]), axis=-1) / 0.1)
            step /= np.maximum(big, 1.0)[:, None]
            y[active] = ya + step
            nit[active] += 1
            active = active[np.all(np.isfinite(step), axis=-1)]
    return ok, nit


def flat_inputs(mixture, heating, gaussian):
    """The N-species solvers' inputs, flat over the batch: (shape, size, N, d, W (size, N, N),
    b (size, N, N), masses (size, N), number fractions (size, N), the Gaussian
    temperatures (size, N) and success (size,))."""
    shape = mixture.batch_shape
    size = int(np.prod(shape))
    n = mixture.n_species
    w, b = _pair_arrays(mixture, heating.partner_density(mixture))
    w = np.broadcast_to(w, shape + (n, n)).reshape(size, n, n)
    b = np.broadcast_to(b, shape + (n, n)).reshape(size, n, n)
    mass = np.broadcast_to(mixture.mass, shape + (n,)).reshape(size, n)
    x = np.broadcast_to(mixture.number_fraction, shape + (n,)).reshape(size, n)
    T0 = np.asarray(gaussian.temperatures, dtype=float).reshape(size, n)
    ok0 = np.asarray(gaussian.success).reshape(size)
    return shape, size, n, mixture.dim, w, b, mass, x, T0, ok0


def reduced_units(T0, mass):
    """theta_i = 2 T_i / m_i of the Gaussian state in units of its largest value per
    point, that unit (size, 1) and the unit of a rate, sqrt(unit).  The Sonine balances
    are homogeneous in theta (M_k ~ theta^(k/2 + 1/2), the heatings' inputs alike), so
    they are solved in these units: their moments then stay within the floats for any
    temperature scale the floats hold (in the units given, M6 overflowed at noise 1e200,
    M4 near temperatures 1e250)."""
    with np.errstate(all="ignore"):
        theta = 2.0 * T0 / mass
        unit = np.max(theta, axis=-1, keepdims=True)
    unit = np.where(np.isfinite(unit) & (unit > 0), unit, 1.0)
    return theta / unit, unit, np.sqrt(unit)


def reduced_forcing(mixture, heating, T0, mass, unit, rate):
    """The forcing's d<v^2>_i/dt in the units of :func:`reduced_units`, as a function
    ``h2(theta, idx)`` of the reduced theta of the flat points ``idx`` (None for a
    cooling heating): d FT_i / m_i over unit^(3/2), the input of a forcing that
    depends on the temperatures evaluated at them."""
    shape, n, dim = mixture.batch_shape, mixture.n_species, mixture.dim
    if heating.cooling:
        return lambda theta, idx: None
    if heating.depends_on_temperatures:
        def h2(theta, idx):
            T = 0.5 * theta * unit[idx] * mass[idx]
            return np.stack([dim * heating.energy_input(mixture, T[r]) / mass[k]
                             for r, k in enumerate(idx)]) / unit[idx] / rate[idx]
        return h2
    with np.errstate(over="ignore"):  # an input beyond the floats: no state found
        h2_const = (dim * np.broadcast_to(heating.energy_input(mixture, T0.reshape(
            shape + (n,))), shape + (n,)).reshape(-1, n) / mass / unit / rate)
    return lambda theta, idx: h2_const[idx]


def reduced_temperature_row(x, theta, mass, unit, temperature):
    """The cooling heatings' normalisation row: ln(sum_i x_i T_i / temperature), with
    T_i = theta_i m_i unit / 2 from the reduced theta (the logarithm of unit added, so
    that no temperature is formed)."""
    return (np.log(np.sum(x * 0.5 * theta * mass, axis=-1)) + np.log(unit[:, 0])
            - np.log(temperature))


def _pair_arrays(mixture, number_density=None):
    """W_ij = n_j chi_ij sigma_ij^(d-1) (partner density) and b_ij = mu_ji (1 + alpha_ij)."""
    n = (mixture.number_density if number_density is None
         else np.asarray(number_density, dtype=float))
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):  # _weights_outside
        w = (mixture.pair_correlation * mixture.pair_diameter ** (mixture.dim - 1)
             * n[..., None, :])
    m = mixture.mass
    mu_ji = m[..., None, :] / (m[..., :, None] + m[..., None, :])
    return w, mu_ji * (1.0 + mixture.restitution)


@renamed_keywords(density="number_density")
def collision_moments(mixture, temperatures, a2, *, number_density=None, form: str = "full"):
    """Collisional rates of change of <v^2>_i and <v^4>_i per particle of species i.

    Parameters
    ----------
    mixture : :class:`~granmix.mixture.Mixture` (batch axes broadcast).
    temperatures : (..., N) T_i [energy].
    a2 : (..., N) first Sonine coefficients a2_i.
    number_density : partner number densities overriding the mixture's [length^-d].
    form : "full" (exact for the ansatz) or "linear" (products a2_i a2_j dropped).

    Returns
    -------
    (M2, M4) : arrays (..., N) [velocity^2/time], [velocity^4/time].  The rate of
        change of T_i by collisions is m_i M2_i/d.
    """
    if form not in FORMS:
        raise ValueError(f"form: choose one of {FORMS}")
    T = np.asarray(temperatures, dtype=float)
    theta = 2.0 * T / mixture.mass
    w, b = _pair_arrays(mixture, number_density)
    theta, a, w, b = _broadcast(theta, np.asarray(a2, dtype=float), w, b)
    m2, m4, _ = _moments(theta, a, w, b, mixture.dim, form)
    return m2, m4


def _broadcast(theta, a2, w, b):
    shape = np.broadcast_shapes(theta.shape, a2.shape, w.shape[:-1], b.shape[:-1])
    n = shape[-1]
    return (np.broadcast_to(theta, shape), np.broadcast_to(a2, shape),
            np.broadcast_to(w, shape + (n,)), np.broadcast_to(b, shape + (n,)))


# --------------------------------------------------------------- the balances
def sonine_residuals(theta, a2, weight, b, dim, heating, h2_forced, x, form):
    """Scaled residuals (..., 2N) of the balances at theta, a2 (flat batch).

    First N: the second-moment balance of each species (free cooling / thermostat:
    cooling-rate differences, the last entry left for the normalisation); last N:
    the fourth-moment balance.  Held species' rows are left for the caller to drop.
    """
    m2, m4, m2_gauss = _moments(theta, a2, weight, b, dim, form)
    # the collision-frequency scale of the moments, B_d included: without it the
    # residuals of d = 48 (B_d = 2e-11) fell below the tolerance at a2 = 0
    _, _, b_d = _tables(dim)
    nu = b_d * np.sum(weight * np.sqrt(theta[..., :, None] + theta[..., None, :]), axis=-1)
    cooling = heating.cooling
    if cooling:
        zeta = -m2 / theta
        res2 = (zeta - zeta[..., -1:]) / nu
    else:
        res2 = (m2 + h2_forced) / (nu * theta)
    res4 = (m4 + _h4(heating, dim, theta, a2, m2, m2_gauss, form)) / (nu * theta * theta)
    return np.concatenate([res2, res4], axis=-1)


def _h4(heating, dim, theta, a2, m2, m2_gauss, form):
    """The heating's fourth-moment input with h2_i = -M2_i (the second-moment balance,
    true at the steady state); linearised in a2 for the linear form."""
    if form == "linear":
        return (heating.fourth_moment_input(dim, theta, a2, -m2_gauss)
                + heating.fourth_moment_input(dim, theta, np.zeros_like(a2), m2_gauss - m2))
    return heating.fourth_moment_input(dim, theta, a2, -m2)


def _heating_factors(heating, dim):
    """(g0, g1) with the heating's fourth-moment input h4 = theta (g0 + g1 a2) h2."""
    one = np.ones(1)
    g0 = float(heating.fourth_moment_input(dim, one, np.zeros(1), one)[0])
    g1 = float(heating.fourth_moment_input(dim, one, one, one)[0]) - g0
    return g0, g1


def _solve_binary(mixture, heating, gaussian, form, *, max_iter=50):
    """Two species: a compiled damped Newton iteration per point on (ln gamma, a2 of the
    free species) from the Gaussian state (:mod:`granmix.theory._sonine_kernel`); then
    the scale from homogeneity."""
    from granmix.theory._sonine_kernel import solve_points
    shape = mixture.batch_shape
    size = int(np.prod(shape))
    dim = mixture.dim
    w, b = _pair_arrays(mixture, heating.partner_density(mixture))
    w = np.ascontiguousarray(np.broadcast_to(w, shape + (2, 2)).reshape(size, 2, 2))
    b = np.ascontiguousarray(np.broadcast_to(b, shape + (2, 2)).reshape(size, 2, 2))
    mass = np.ascontiguousarray(np.broadcast_to(mixture.mass, shape + (2,)).reshape(size, 2))
    held = heating.held_species(2)
    free = np.array([i for i in range(2) if i not in held], dtype=np.int64)
    cooling = heating.cooling
    forced = not cooling and not held
    T0 = np.asarray(gaussian.temperatures, dtype=float).reshape(size, 2)
    ok0 = np.asarray(gaussian.success).reshape(size)
    h2 = np.zeros((size, 2))
    if forced:
        with np.errstate(over="ignore"):  # an input beyond the floats: no state found
            h2 = dim * np.broadcast_to(heating.energy_input(mixture, T0.reshape(shape + (2,))),
                                       shape + (2,)).reshape(size, 2) / mass
    u0 = np.log(np.asarray(gaussian.temperature_ratio, dtype=float).reshape(size))
    # elastic points (every alpha_ij = 1) are left to the caller: the Maxwellian is exact
    # there and the Newton system degenerate (steady._elastic_exact)
    elastic = np.all(np.broadcast_to(mixture.restitution, shape + (2, 2)).reshape(
        size, 2, 2) == 1.0, axis=(-1, -2))
    u0 = np.where(ok0 & ~elastic, u0, np.nan)
    table = _sonine_moments.table(dim, (2, 4), TERMS)
    if form == "linear":
        table[:, 3] = 0.0
    _, _, b_d = _tables(dim)
    idx = np.arange(2)
    wl = np.ascontiguousarray(w[:, idx, idx] * b_d)
    wc = np.ascontiguousarray(w[:, idx, 1 - idx] * b_d)
    g0, g1 = _heating_factors(heating, dim)
    mode = 0 if forced else (1 if cooling else 2)
    # solved at T2 = 1 in units of m2 (theta_2 = 2), so that the moments stay within the
    # floats at any mass scale (at masses of 1e200 M4 underflowed to a wrong gamma)
    m_unit = mass[:, 1]
    mass_red = np.ascontiguousarray(mass / m_unit[:, None])
    with np.errstate(all="ignore"):
        # the forced balance reads the inputs' ratio only
        h2_top = np.max(h2, axis=-1, keepdims=True)
        h2_red = np.where(np.isfinite(h2_top) & (h2_top > 0), h2 / h2_top, h2)
        u, a_all, m2_all, ok, nit = solve_points(u0, table, b, wl, wc,
                                                 np.ascontiguousarray(w * b_d), mass_red,
                                                 np.ascontiguousarray(h2_red), mode, free, g0, g1,
                                                 form == "linear", max_iter, 1e-12)
        T = np.stack([np.exp(u), np.ones(size)], axis=-1)
        # M2 is homogeneous of degree 3/2 in theta = 2T/m: the temperatures' scale (in
        # units of m2's, root: the cooling rates' scale)
        if forced:
            ref = np.where(h2[:, 1] > 0, 1, 0)
            rows = np.arange(size)
            root = np.sqrt((h2[rows, ref] / -m2_all[rows, ref]) ** (2.0 / 3.0))
            scale = root * root * m_unit
        elif cooling:
            x = np.broadcast_to(mixture.number_fraction, shape + (2,)).reshape(size, 2)
            scale = heating.temperature / (x[:, 0] * T[:, 0] + x[:, 1])
            root = np.sqrt(scale) / np.sqrt(m_unit)
        else:
            scale = heating.temperature / T[:, held[0]]
            root = np.sqrt(scale) / np.sqrt(m_unit)
        zeta = -2.0 * m2_all / (dim * 2.0 * T / mass_red) * root[:, None]
        T = T * scale[:, None]
    return _finish(mixture, heating, gaussian, T, a_all, w, b, ok, nit, form, zeta=zeta)


#: the pair weights K_d n_j chi_ij sigma_ij^(d-1) [length^-1] the Sonine closures take:
#: their moments are these times powers of the (reduced) theta, so that weights beyond
#: them leave the floats (the Gaussian solve works in logarithms and holds more)
WEIGHT_RANGE = (1e-250, 1e250)


def _weights_outside(mixture, heating):
    """(size,) points whose pair weights of a partner of nonzero density leave
    :data:`WEIGHT_RANGE`, and the message that names them."""
    size = int(np.prod(mixture.batch_shape))
    log_w = log_pair_weights(mixture, heating, size).reshape(size, -1)
    low, high = np.log(WEIGHT_RANGE)
    real = np.isfinite(log_w)  # a partner of zero density: -inf, no collisions
    out = np.any(real & ((log_w < low) | (log_w > high)), axis=-1)
    return out, (f"steady state out of floating-point range: the pairs' collision weights "
                 f"K_d n_j chi_ij sigma_ij^(d-1) leave {WEIGHT_RANGE[0]:g} to "
                 f"{WEIGHT_RANGE[1]:g} in the units given; rescale the diameters or the "
                 "densities")


def _finish(mixture, heating, gaussian, T, a, w, b, ok, nit, form, zeta=None,
            state="first-Sonine"):
    """Checks on the root found (bounded a2, the branch of the Gaussian state), messages
    (``state`` names the closure's state in them)."""
    shape = mixture.batch_shape
    size = T.shape[0]
    n = mixture.n_species
    dim = mixture.dim
    mass = np.broadcast_to(mixture.mass, shape + (n,)).reshape(size, n)
    T0 = np.asarray(gaussian.temperatures, dtype=float).reshape(size, n)
    ok0 = np.asarray(gaussian.success).reshape(size)
    ok = ok & ok0
    if zeta is None:
        with np.errstate(all="ignore"):
            theta = 2.0 * T / mass
            m2, _, _ = _moments(theta, a, w, b, dim, form)
            zeta = -2.0 * m2 / (dim * theta)
    messages = np.full(size, "steady state found", dtype=object)
    messages[~ok] = f"no converged {state} state: the iteration from the Gaussian state failed"
    messages[~ok0] = np.asarray(gaussian.message, dtype=object).reshape(size)[~ok0]
    wild = ok & ~(np.max(np.abs(a), axis=-1) <= A2_LIMIT)
    messages[wild] = (f"no physical {state} state: |a2| > {A2_LIMIT} "
                      "(the expansion does not hold here)")
    if n > 1:
        with np.errstate(all="ignore"):
            jump = np.abs(np.log(T[:, 0] / T[:, 1] * T0[:, 1] / T0[:, 0]))
        off = ok & ~wild & ~(jump <= BRANCH_LIMIT)
        messages[off] = f"no {state} state on the branch of the Gaussian state"
    else:
        off = np.zeros(size, dtype=bool)
    weights, why = _weights_outside(mixture, heating)
    messages[weights & ok0] = why
    ok &= ~wild & ~off & ~weights
    # no plausible number where no state was found: NaN (the Gaussian's own values where
    # the Gaussian state itself failed)
    T = np.where(ok[:, None], T, np.where(ok0[:, None], np.nan, T0))
    a = np.where(ok[:, None], a, np.nan)
    zeta = np.where(ok[:, None], zeta, np.nan)
    return (T.reshape(shape + (n,)), a.reshape(shape + (n,)), zeta.reshape(shape + (n,)),
            ok.reshape(shape), messages.reshape(shape), nit.reshape(shape))


def solve_sonine(mixture, heating, gaussian, form, *, tol=1e-12, max_iter=60):
    """Newton iteration from the Gaussian steady state ``gaussian`` onto the
    first-Sonine state, vectorised over the batch.

    Returns (T (..., N), a2 (..., N), zeta (..., N), success (...), message (...), nit (...)).
    The root must be the branch connected to the Gaussian state: damped Newton steps
    from a2 = 0, |a2_i| <= A2_LIMIT and |ln(gamma/gamma_gauss)| <= BRANCH_LIMIT,
    else success is False with the reason.
    """
    if mixture.n_species == 2 and not heating.depends_on_temperatures:
        return _solve_binary(mixture, heating, gaussian, form)
    shape, size, n, dim, w, b, mass, x, T0, ok0 = flat_inputs(mixture, heating, gaussian)
    held = heating.held_species(n)
    free = [i for i in range(n) if i not in held]
    cooling = heating.cooling
    nf = len(free)

    theta_fixed, unit, rate = reduced_units(T0, mass)
    forced = reduced_forcing(mixture, heating, T0, mass, unit, rate)

    def unpack(y, idx):
        theta = theta_fixed[idx].copy()
        a = np.zeros((len(idx), n))
        theta[:, free] = np.exp(y[:, :nf])
        a[:, free] = y[:, nf:]
        return theta, a

    def residual(y, idx):
        theta, a = unpack(y, idx)
        r = sonine_residuals(theta, a, w[idx], b[idx], dim, heating, forced(theta, idx),
                             x[idx], form)
        r2 = r[:, :n][:, free]
        if cooling:
            r2[:, -1] = reduced_temperature_row(x[idx], theta, mass[idx], unit[idx],
                                                heating.temperature)
        return np.concatenate([r2, r[:, n:][:, free]], axis=-1)

    y = np.concatenate([np.log(theta_fixed[:, free]), np.zeros((size, nf))], axis=-1)
    active = np.flatnonzero(ok0 & np.all(np.isfinite(y), axis=-1))
    ok, nit = damped_newton(residual, y, active, nf, tol, max_iter)

    theta, a = unpack(y, np.arange(size))
    with np.errstate(all="ignore"):
        m2, _, _ = _moments(theta, a, w, b, dim, form)
        zeta = -2.0 * m2 / (dim * theta) * rate
        T = 0.5 * theta * unit * mass
    return _finish(mixture, heating, gaussian, T, a, w, b, ok, nit, form, zeta=zeta)
