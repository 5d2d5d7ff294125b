"""Steady states of the Gaussian energy balance, eq:T1T2, for every heating.

The steady state of species i is FT_i = L_i(T) (:mod:`granmix.theory._balance`),
with FT_i the energy input of the heating:

* white noise: FT_i = m_i xi0^2 (eq:gamma for two species);
* free cooling: FT_i = 0 and all cooling rates zeta_i = L_i/T_i equal (the
  Gaussian thermostat FT_i = zeta T_i gives the same equations);
* elastic bath: the bath species' temperature is imposed, FT_i = 0 for the
  others (eq:biben in 3D for two species);
* tracer: the tracer's density is zero, its FT = 0, every other species is
  held at the bath temperature;
* energy input: FT_i given (constants or a function of the temperatures).

Three methods, chosen by name from :data:`METHODS`:

``"bracket"``
    Two species: the ratio gamma = T1/T2 is the root of one function of
    ln(gamma), bracketed by a scan over 1e-13 < gamma < 1e13 (which also
    detects several roots) and refined by Brent's method, one point at a time
    in a compiled loop (:mod:`granmix.theory._steady_kernel`).  Because L_i is
    homogeneous of degree 3/2 in the temperatures, the absolute temperatures
    follow in closed form from gamma.
``"vectorised"``
    The same scan and root, vectorised over the batch with numpy and refined by
    Chandrupatla's method (:func:`scipy.optimize.elementwise.find_root`): the
    independent reference of ``"bracket"`` (same answers to 1e-12, slower).
``"hybrid"``
    Any number of species, one point at a time: Powell's hybrid method on
    ln T_i (:func:`scipy.optimize.root`), started from equal temperatures and,
    where that fails, from the end of a relaxation of the transient equations.

The default, ``method=None``, takes ``"bracket"`` where it applies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from granmix.heating import Heating, not_a_heating
from granmix.mixture import Mixture, ParameterError, real_number
from granmix.theory._balance import (binary_loss, collisional_loss, energy_loss,
                                     log_pair_weights, loss_coefficients)
from granmix.theory._sonine import CLOSURE_FORMS

__all__ = ["SteadyState", "steady_state", "METHODS", "CLOSURES", "energy_input", "check_heating"]

#: ln(gamma) range searched by the bracketing method
LOG_RATIO_RANGE = 30.0
_SCAN = np.linspace(-LOG_RATIO_RANGE, LOG_RATIO_RANGE, 13) + 0.0123456789


@dataclass(frozen=True)
class SteadyState:
    """Result of :func:`steady_state`.

    Attributes
    ----------
    temperatures : (..., N) species temperatures T_i [energy].  For free
        cooling, at the mixture temperature of the heating; infinite where no
        steady state exists (nothing dissipates the injected energy).
    temperature_ratio : (...) gamma = T1/T2 (first two species; 1 for a single species);
        NaN where ``success`` is False (``message`` says why).
    cooling_rates : (..., N) collisional cooling rates zeta_i = L_i/T_i [1/time]
        at those temperatures (all equal in free cooling: the common zeta).
    success : (...) bool array, whether a unique physical steady state was found.
    message : (...) object array of str, why not where it failed.

    Every field is a numpy array of the mixture's batch shape, a 0-d array for a
    single point (never a Python scalar for one shape and an array for another):
    ``float(res.temperature_ratio)``, ``bool(res.success)`` and ``str(res.message)``
    give the scalars; :meth:`to_dict` gives plain Python values.
    nfev, nit : function evaluations and iterations (per point for "bracket" and
        "vectorised").
    method : the method used.
    a2 : (..., N) first Sonine coefficients a2_i = (d/(d+2)) <v^4>/<v^2>^2 - 1
        (zeros for the Gaussian closure).
    a3 : (..., N) third Sonine coefficients, <v^6>/<v^6>_Maxwell = 1 + 3 a2 - a3
        (zeros except for the ``"sonine-a3"`` closure).
    closure : the closure used (a name of :data:`CLOSURES`).
    """

    temperatures: np.ndarray
    temperature_ratio: np.ndarray
    cooling_rates: np.ndarray
    success: np.ndarray
    message: np.ndarray
    nfev: np.ndarray
    nit: np.ndarray
    method: str
    mixture: Mixture = dataclasses.field(repr=False)
    heating: object = dataclasses.field(repr=False)
    a2: np.ndarray = None
    closure: str = "gaussian"
    a3: np.ndarray = None

    def __post_init__(self):
        if self.a2 is None:
            object.__setattr__(self, "a2", np.zeros(np.shape(self.temperatures)))
        if self.a3 is None:
            object.__setattr__(self, "a3", np.zeros(np.shape(self.temperatures)))

    @property
    def cooling_rate(self):
        """Energy-weighted mean cooling rate sum_i n_i L_i / sum_i n_i T_i [1/time]:
        the common zeta of the homogeneous cooling state."""
        n = self.mixture.number_density
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            # temperatures relative to the largest, so that no product overflows
            T = self.temperatures / np.max(self.temperatures, axis=-1, keepdims=True)
            return (np.sum(n * self.cooling_rates * T, axis=-1)
                    / np.sum(n * T, axis=-1))

    @property
    def mixture_temperature(self):
        """T = sum_i n_i T_i / sum_i n_i [energy]."""
        n = self.mixture.number_density
        with np.errstate(over="ignore", invalid="ignore"):
            plain = np.sum(n * self.temperatures, axis=-1) / np.sum(n, axis=-1)
            if np.all(np.isfinite(plain) | np.isnan(plain)):
                return plain
            # near the float maximum: in units of the largest density and temperature
            top = np.max(self.temperatures, axis=-1, keepdims=True)
            x = n / np.max(n, axis=-1, keepdims=True)
            return np.where(np.isfinite(plain), plain,
                            top[..., 0] * (np.sum(x * (self.temperatures / top), axis=-1)
                                           / np.sum(x, axis=-1)))

    def to_dict(self) -> dict:
        """JSON-ready summary (single point)."""
        return {
            "temperature_ratio": _plain(self.temperature_ratio),
            "temperatures": _plain(self.temperatures),
            "cooling_rates": _plain(self.cooling_rates),
            "cooling_rate": _plain(self.cooling_rate),
            "success": _plain(self.success),
            "message": _plain(self.message),
            "nfev": _plain(self.nfev),
            "method": self.method,
            "closure": self.closure,
            "a2": _plain(self.a2),
            "a3": _plain(self.a3),
        }

    def to_xarray(self):
        """The result as an :class:`xarray.Dataset`.

        Dimensions: the batch axes of the mixture (named and with the coordinates
        of the DataArray it was built from, else ``batch_0``, ...), ``species``
        and ``partner`` (1..N).  Variables: ``temperature_ratio``,
        ``temperatures`` [energy], ``cooling_rates`` [1/time], ``cooling_rate``,
        ``mixture_temperature``, ``success``, ``message`` and the mixture's
        ``mass``, ``diameter``, ``density``, ``restitution``, ``chi``, ``packing``.
        """
        from granmix._labels import dataset

        m = self.mixture
        sp, pair, one = ("species",), ("species", "partner"), "1"
        return dataset(m, {
            "temperature_ratio": ((), self.temperature_ratio,
                                  {"long_name": "temperature ratio T1/T2", "units": one}),
            "temperatures": (sp, self.temperatures,
                             {"long_name": "species temperature T_i [energy, k_B = 1]"}),
            "cooling_rates": (sp, self.cooling_rates,
                              {"long_name": "collisional cooling rate zeta_i [1/time]"}),
            "cooling_rate": ((), self.cooling_rate,
                             {"long_name": "mean cooling rate zeta [1/time]"}),
            "mixture_temperature": ((), self.mixture_temperature,
                                    {"long_name": "mixture temperature T [energy]"}),
            "success": ((), self.success, {"long_name": "steady state found"}),
            "message": ((), np.asarray(self.message).astype(str), {"long_name": "solver message"}),
            "mass": (sp, m.mass, {"long_name": "mass m_i [mass]"}),
            "diameter": (sp, m.diameter, {"long_name": "diameter sigma_i [length]"}),
            "number_density": (sp, m.number_density, {"long_name": "number density n_i",
                                                   "units": "length^-d"}),
            "restitution": (pair, m.restitution,
                            {"long_name": "restitution coefficient alpha_ij", "units": one}),
            "chi": (pair, m.pair_correlation,
                    {"long_name": "pair correlation at contact chi_ij", "units": one}),
            "packing": ((), m.packing, {"long_name": "packing fraction phi", "units": one}),
        }, {"method": self.method, "heating": _heating_name(self.heating), "dim": m.dim,
            "chi_model": m.correlation if isinstance(m.correlation, str) else "explicit"})

    def to_dataframe(self):
        """A :class:`pandas.DataFrame` with one row per batch point and species
        (index: the batch dimensions and ``species``; pair matrices as columns
        ``restitution_1``, ... of the partner species)."""
        from granmix._labels import tidy_table

        return tidy_table(self.to_xarray())

    def _repr_html_(self) -> str:
        from granmix._labels import html_summary

        heating = _heating_name(self.heating)
        shape = self.mixture.batch_shape
        if shape:
            ok = np.asarray(self.success)
            ratio = np.asarray(self.temperature_ratio)[ok]
            facts = [("points", f"{ok.size} ({' x '.join(map(str, shape))})"),
                     ("steady state found", f"{int(ok.sum())} of {ok.size}"),
                     ("T1/T2", f"{ratio.min():.6g} .. {ratio.max():.6g}" if ratio.size
                      else "none")]
            return html_summary(f"SteadyState ({self.method}, {heating}, "
                                f"d = {self.mixture.dim})", facts)
        m = self.mixture
        facts = [("T1/T2", f"{self.temperature_ratio:.10g}"), ("message", str(self.message))]
        rows = [(i + 1, f"{m.mass[i]:.6g}", f"{m.diameter[i]:.6g}", f"{m.number_density[i]:.6g}",
                 f"{self.temperatures[i]:.8g}", f"{self.cooling_rates[i]:.8g}")
                for i in range(m.n_species)]
        return html_summary(f"SteadyState ({self.method}, {heating}, d = {m.dim})", facts,
                            ("species", "m_i", "sigma_i", "n_i", "T_i", "zeta_i"), rows)


def _heating_name(heating) -> str:
    return getattr(heating, "name", type(heating).__name__)


def _plain(x):
    arr = np.asarray(x)
    return arr.item() if arr.ndim == 0 else arr.tolist()


# ---------------------------------------------------------------- helpers
def energy_input(heating, mixture, temperatures):
    """FT_i of ``heating`` at ``temperatures`` (zero for unforced species)."""
    return heating.energy_input(mixture, temperatures)


def check_heating(mixture: Mixture, heating) -> None:
    """Raise ParameterError where ``heating`` cannot act on ``mixture`` (species indices,
    numbers of values); the checks :func:`steady_state` makes before solving."""
    if not isinstance(heating, Heating):
        raise not_a_heating(heating)
    heating.check(mixture)


def steady_state(mixture: Mixture, heating, *, method: str | None = None,
                 xtol: float = 1e-14, closure: str = "gaussian") -> SteadyState:
    """Steady species temperatures of ``mixture`` under ``heating`` (eq:T1T2).

    Parameters
    ----------
    mixture : :class:`Mixture`, possibly with batch axes (all broadcast).
    heating : one of the mechanisms of :mod:`granmix.heating`.
    method : ``"bracket"`` (two species, compiled), ``"vectorised"`` (two species,
        numpy and scipy), ``"hybrid"`` (N species) or None (choose).
    xtol : absolute tolerance on ln(gamma) for ``"bracket"`` and ``"vectorised"``.
    closure : a name of :data:`CLOSURES`: ``"gaussian"`` (eq:T1T2, the default),
        ``"sonine"`` (= ``"sonine-linear"``), ``"sonine-full"``
        (:mod:`granmix.theory._sonine`) or ``"sonine-a3"`` (the next Sonine order,
        :mod:`granmix.theory._sonine3`); ``method`` then solves the Gaussian
        state the Sonine iteration starts from.

    Returns
    -------
    SteadyState
        Never raises on non-convergence: ``success`` and ``message`` say why.
    """
    if not isinstance(mixture, Mixture):
        raise ParameterError("mixture", f"give a granmix.Mixture, got {type(mixture).__name__}")
    check_heating(mixture, heating)
    if not isinstance(closure, str) or closure not in CLOSURES:
        raise ParameterError(f"closure: unknown closure {closure!r}; "
                             f"choose one of {', '.join(CLOSURES)}")
    if method is None:
        method = "bracket" if _bracket_applies(mixture, heating) else "hybrid"
    if not isinstance(method, str) or method not in METHODS:
        raise ParameterError(f"method: unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if method in ("bracket", "vectorised") and not _bracket_applies(mixture, heating):
        raise ParameterError(f"method: {method!r} needs two species and a heating that does not "
                             "depend on the temperatures")
    xtol = real_number("xtol", xtol)
    if not (math.isfinite(xtol) and xtol >= 0):
        raise ParameterError("xtol", f"must be a finite number >= 0, got {xtol!r}")
    gaussian = METHODS[method](mixture, heating, xtol=float(xtol))
    return CLOSURES[closure](gaussian, closure)


def _gaussian_closure(gaussian, name):
    return gaussian


def _elastic_exact(gaussian, T, zeta, ok, messages, *coefficients):
    """Where every alpha_ij = 1 the Maxwellian is exact: at the points where the Gaussian
    state exists (the elastic scaling state of free cooling or the thermostat), the Sonine
    closures give it with zero coefficients rather than iterating on a degenerate system."""
    mixture = gaussian.mixture
    elastic = np.all(np.asarray(mixture.restitution) == 1.0, axis=(-1, -2))
    mask = np.broadcast_to(elastic, mixture.batch_shape) & np.asarray(gaussian.success,
                                                                      dtype=bool)
    if not np.any(mask):
        return T, zeta, ok, messages, coefficients
    per_species = mask[..., None]
    T = np.where(per_species, gaussian.temperatures, T)
    zeta = np.where(per_species, gaussian.cooling_rates, zeta)
    ok = np.where(mask, True, ok)
    messages = np.where(mask, gaussian.message, np.asarray(messages, dtype=object))
    coefficients = tuple(np.where(per_species, 0.0, c) for c in coefficients)
    return T, zeta, ok, messages, coefficients


def _sonine_closure(form):
    def solve(gaussian, name):
        from granmix.theory._sonine import solve_sonine

        T, a2, zeta, ok, messages, nit = solve_sonine(gaussian.mixture, gaussian.heating,
                                                      gaussian, form)
        T, zeta, ok, messages, (a2,) = _elastic_exact(gaussian, T, zeta, ok, messages, a2)
        shape = gaussian.mixture.batch_shape
        res = _result(gaussian.mixture, gaussian.heating, gaussian.method, shape, T, zeta, ok,
                      messages, gaussian.nfev, nit)
        if shape == ():
            a2 = np.asarray(a2)
        return dataclasses.replace(res, a2=a2, closure=name)
    return solve


def _sonine3_closure(gaussian, name):
    from granmix.theory._sonine3 import solve_sonine3

    T, a2, a3, zeta, ok, messages, nit = solve_sonine3(gaussian.mixture, gaussian.heating,
                                                       gaussian)
    T, zeta, ok, messages, (a2, a3) = _elastic_exact(gaussian, T, zeta, ok, messages, a2, a3)
    shape = gaussian.mixture.batch_shape
    res = _result(gaussian.mixture, gaussian.heating, gaussian.method, shape, T, zeta, ok,
                  messages, gaussian.nfev, nit)
    return dataclasses.replace(res, a2=np.asarray(a2), a3=np.asarray(a3), closure=name)


def _bracket_applies(mixture, heating) -> bool:
    return mixture.n_species == 2 and not heating.depends_on_temperatures


# ------------------------------------------------------ "bracket" method
def _is_tracer(heating) -> bool:
    """Whether the solved species is a tracer (it does not collide with itself)."""
    return heating.species_option == "tracer"


def _binary_equation(heating):
    """Return (species whose balance is solved, weights kind)."""
    if heating.cooling:
        return "cooling"
    return "bath" if heating.held_species(2) else "forced"


def _binary_residual(u, a11, a12, a21, a22, b12, b21, inv_m1, inv_m2, f1, f2, kind, solved):
    """Residual in u = ln(T1/T2) with T2 = 1, elementwise over flat arrays."""
    gamma = np.exp(u)
    loss1, loss2 = binary_loss(gamma, a11, a12, a21, a22, b12, b21, inv_m1, inv_m2)
    # scale out the growth ~ (1 + gamma)^(3/2) so values stay O(1)
    scale = (1.0 + gamma) ** 1.5
    if kind == "forced":
        res = loss1 * f2 - loss2 * f1
    elif kind == "cooling":
        res = loss1 - gamma * loss2
        scale = scale * (1.0 + gamma)
    else:
        res = loss1 if solved == 0 else -loss2
    return res / scale


#: the solver's message for each outcome of the two-species methods
_MESSAGES = {
    "found": "steady state found",
    "unresolved mass ratio": ("no steady state computable: at this mass ratio the balance "
                              "is not resolved in double precision near T1/T2 = m1/m2 or 1"),
    "no root": ("no steady state: the balance has no root for "
                f"{np.exp(-LOG_RATIO_RANGE):.0e} < T1/T2 < {np.exp(LOG_RATIO_RANGE):.0e}"),
    "several roots": "several steady states: the balance has more than one root",
    "not converged": "root refinement did not converge",
    "weights": ("no steady state computable: the collision rates (K_d chi_ij "
                "sigma_ij^(d-1) n_j) overflow or vanish in floating point"),
    "nothing dissipates": ("no steady state: nothing dissipates the injected "
                           "energy (temperatures grow without bound)"),
    "out of range": ("steady state out of floating-point range: the temperatures or "
                     "cooling rates overflow or underflow in the units given, so no value "
                     "is given (T1/T2 neither); rescale the units"),
}


def _binary_inputs(mixture, heating):
    """The two-species inputs, flat over the batch: (size, kind, solved, mass, alpha,
    log_w, power_n, log_p).

    Scaled units, so that every representable input stays representable: masses in
    units of the heaviest (c), pair weights in units of the largest (k, from ln w);
    gamma does not change, and L_i(T; m, w) = c k L'_i(T/c; m/c, w/k).  The inputs
    FT_i of a forcing are given in units of exp(log_p)."""
    shape = mixture.batch_shape
    size = int(np.prod(shape))
    kind = _binary_equation(heating)
    mass = np.broadcast_to(mixture.mass, shape + (2,)).reshape(size, 2)
    alpha = np.broadcast_to(mixture.restitution, shape + (2, 2)).reshape(size, 2, 2)
    log_w = log_pair_weights(mixture, heating, size)
    if kind == "forced":
        power_n, log_p = _scaled_power(heating, mixture, mass, shape, size)
    else:
        power_n, log_p = np.zeros((size, 2)), np.zeros(size)
    held = heating.held_species(2)
    solved = 1 - held[0] if held else 0
    return size, kind, solved, mass, alpha, log_w, power_n, log_p


def _solve_bracket(mixture: Mixture, heating, *, xtol=1e-14) -> SteadyState:
    """Two species, one compiled loop over the points (:mod:`._steady_kernel`)."""
    from granmix.theory._steady_kernel import CODES, KINDS, solve_binary

    shape = mixture.batch_shape
    size, kind, solved, mass, alpha, log_w, power_n, log_p = _binary_inputs(mixture, heating)
    x = np.broadcast_to(mixture.number_fraction, shape + (2,)).reshape(size, 2)
    log_t = np.full(size, np.log(heating.temperature) if kind != "forced" else 0.0)
    flat = [np.ascontiguousarray(v, dtype=float) for v in (mass, log_w, alpha, power_n,
                                                            log_p, x, log_t)]
    with np.errstate(all="ignore"):
        gamma, T, zeta, code, nfev, nit = solve_binary(
            _SCAN, *flat, KINDS[kind], solved, _is_tracer(heating), xtol, 200)
        unresolved = _rescan_far(flat, code, (gamma, T, zeta, code, nfev, nit),
                                 (KINDS[kind], solved, _is_tracer(heating), xtol, 200))
    messages = np.array([_MESSAGES[c] for c in CODES], dtype=object)[code]
    if unresolved is not None:
        messages[unresolved] = _MESSAGES["unresolved mass ratio"]
    return _result(mixture, heating, "bracket", shape, T.reshape(shape + (2,)),
                   zeta.reshape(shape + (2,)), (code == 0).reshape(shape),
                   messages.reshape(shape), nfev.reshape(shape), nit.reshape(shape),
                   ratio=gamma.reshape(shape))


def _rescan_far(flat, code, outputs, options):
    """Points of very unequal masses whose scan around gamma = 1 found no single root:
    scanned again around gamma = m1/m2, the scale the temperature ratio takes when
    the mass ratio grows (T_i proportional to m_i), in place in ``outputs``.  Returns
    the mask of the points that still find no single root (None if none was far)."""
    from granmix.theory._steady_kernel import CODES, solve_binary

    mass = flat[0]
    with np.errstate(all="ignore"):
        center = np.log(mass[:, 0]) - np.log(mass[:, 1])
    failed = np.isin(code, [CODES.index("no root"), CODES.index("several roots")])
    far = failed & np.isfinite(center) & (np.abs(center) > LOG_RATIO_RANGE - 5.0)
    if not np.any(far):
        return None
    # one scan per group of similar centres (rounded to 5 in ln gamma)
    groups = np.round(center[far] / 5.0) * 5.0
    index = np.flatnonzero(far)
    for c in np.unique(groups):
        pts = index[groups == c]
        sub = [np.ascontiguousarray(v[pts]) for v in flat]
        result = solve_binary(_SCAN + c, *sub, *options)
        good = result[3] == CODES.index("found")
        for out, new in zip(outputs, result):
            out[pts[good]] = new[good]
        outputs[4][pts] += result[4] * ~good  # the work of both scans is counted
    # still no single root so far from gamma = 1: the balance is not resolved in double
    # precision there, which is not a proof that no steady state exists
    return far & (code != CODES.index("found"))


def _solve_vectorised(mixture: Mixture, heating, *, xtol=1e-14) -> SteadyState:
    """Two species, vectorised over the batch with numpy and scipy: the reference of
    :func:`_solve_bracket`."""
    shape = mixture.batch_shape
    size, kind, solved, mass, alpha, log_w, power_n, log_p = _binary_inputs(mixture, heating)
    log_c = np.log(mass.max(axis=-1))
    mass_n = mass / mass.max(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore"):
        log_k = log_w.max(axis=(-1, -2))
        weight_ok = np.isfinite(log_k)
        log_k = np.where(weight_ok, log_k, np.nan)
        weight_n = np.exp(log_w - np.where(weight_ok, log_k, 0.0)[:, None, None])
    a, b = loss_coefficients(mass_n, weight_n, alpha)
    args = (a[:, 0, 0], a[:, 0, 1], a[:, 1, 0], a[:, 1, 1], b[:, 0, 1], b[:, 1, 0],
            1.0 / mass_n[:, 0], 1.0 / mass_n[:, 1], power_n[:, 0], power_n[:, 1])

    u, n_roots, converged, nfev, nit = _vectorised_roots(args, kind, solved, weight_ok,
                                                         xtol)
    ok = (n_roots == 1) & weight_ok & converged
    gamma = np.exp(u)
    messages = np.full(size, _MESSAGES["found"], dtype=object)
    messages[n_roots == 0] = _MESSAGES["no root"]
    messages[n_roots > 1] = _MESSAGES["several roots"]
    messages[(n_roots == 1) & ~ok] = _MESSAGES["not converged"]
    messages[~weight_ok] = _MESSAGES["weights"]

    T1 = np.stack([gamma, np.ones_like(gamma)], axis=-1)  # T2 = 1, scaled units
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        loss_n = energy_loss(mass_n, T1, weight_n, alpha)
        if kind == "forced":
            # L is homogeneous of degree 3/2: c s^(3/2) k L'(gamma, 1) = FT, summed over the
            # species (at the root each L_i has the sign of FT_i >= 0: no cancellation, so
            # the scale is as well conditioned as gamma)
            log_s = (2.0 / 3.0) * (log_p + np.log(power_n.sum(axis=-1)) - log_c - log_k
                                   - np.log(loss_n.sum(axis=-1)))
            # with every populated pair elastic nothing dissipates: no steady state
            inelastic = np.any((1.0 - alpha**2) * weight_n > 0, axis=(-1, -2))
            dissipates = np.isfinite(log_s) & inelastic
            messages[ok & ~dissipates] = _MESSAGES["nothing dissipates"]
            ok &= dissipates
            log_s = np.where(dissipates, log_s, np.inf)
            log_scale = log_c + log_s
        elif kind == "cooling":
            x = np.broadcast_to(mixture.number_fraction, shape + (2,)).reshape(size, 2)
            log_scale = np.log(heating.temperature) - np.log(x[:, 0] * gamma + x[:, 1])
        else:
            bath = heating.held_species(2)[0]
            log_scale = np.log(heating.temperature) - np.log(T1[:, bath])
        T = T1 * np.exp(log_scale)[:, None]
        # zeta_i = L_i/T_i is homogeneous of degree 1/2: k sqrt(T/c) L'(gamma, 1)/(gamma, 1)
        zeta = np.where(ok[:, None], _steady_cooling_rates(
            kind, solved, _is_tracer(heating), mixture, a, mass_n, T1, loss_n, power_n,
            shape, size), loss_n / T1) * np.exp(log_k + 0.5 * (log_scale - log_c))[:, None]
    overflow = ok & ~(np.all(np.isfinite(T), axis=-1) & np.all(np.isfinite(zeta), axis=-1)
                      & np.all(T > 0, axis=-1))
    if np.any(overflow):
        messages[overflow] = _MESSAGES["out of range"]
        ok &= ~overflow
    return _result(mixture, heating, "vectorised", shape, T.reshape(shape + (2,)),
                   zeta.reshape(shape + (2,)), ok.reshape(shape), messages.reshape(shape),
                   nfev.reshape(shape), nit.reshape(shape), ratio=gamma.reshape(shape))


def _steady_cooling_rates(kind, solved, tracer, mixture, a, mass, T, loss, power, shape, size):
    """zeta_i = L_i/T_i at a steady state (scaled units), from the balances rather than
    from L_i itself: L_i is a difference (dissipation minus the energy gained from the
    other species) that loses digits where the two nearly cancel, while the sum
    sum_i n_i L_i holds the dissipation A_ij g_ij^3 alone (the exchange cancels
    analytically).  Equal cooling rates: every zeta_i is that sum over sum_i n_i T_i;
    a free species without forcing: zeta = 0, and the elastic bath loses the rest;
    forced: L_i is proportional to FT_i (exactly 0 where FT_i = 0)."""
    if kind == "forced":
        return power * (loss.sum(axis=-1) / power.sum(axis=-1))[:, None] / T
    g2 = 2.0 * (T / mass)[:, :, None] + 2.0 * (T / mass)[:, None, :]
    x = np.broadcast_to(mixture.number_fraction, shape + (2,)).reshape(size, 2)
    dissipation = np.sum(x * np.sum(a * g2 * np.sqrt(g2), axis=-1), axis=-1)
    if kind == "cooling":
        return (dissipation / np.sum(x * T, axis=-1))[:, None] * np.ones(2)
    # one free species (solved) heated by a held one: the free species' L is 0; the
    # elastic bath dissipates everything (a tracer, with no weight in its partners'
    # balances, leaves the bath's L_i/T_i as it is)
    held = 1 - solved
    zeta = np.array(loss, copy=True) / T
    zeta[:, solved] = 0.0
    if not tracer:
        zeta[:, held] = dissipation / (x[:, held] * T[:, held])
    return zeta


def _vectorised_roots(args, kind, solved, active, xtol):
    """The same root by a vectorised scan and Chandrupatla's method
    (:func:`scipy.optimize.elementwise.find_root`): the reference of the compiled one."""
    size = len(args[0])
    # scan for sign changes: brackets, and a check that the root is unique
    with np.errstate(over="ignore", invalid="ignore"):
        scan = _binary_residual(_SCAN[:, None], *args, kind, solved)  # (n_scan, size)
    sign = np.sign(scan)
    change = sign[:-1] * sign[1:] < 0
    zero = sign == 0
    n_roots = np.where(active, change.sum(axis=0) + zero.sum(axis=0), 0)
    first = np.argmax(change, axis=0)
    lo = _SCAN[first]
    hi = _SCAN[first + 1]
    exact = zero.any(axis=0) & active
    lo = np.where(exact, _SCAN[np.argmax(zero, axis=0)], lo)
    u = np.where(exact, lo, np.nan)
    converged = exact.copy()
    nfev = np.full(size, len(_SCAN))
    nit = np.zeros(size, dtype=int)
    todo = (n_roots == 1) & ~exact
    if np.any(todo):
        sub = tuple(a[todo] for a in args)
        from scipy.optimize import elementwise  # only here: scipy.optimize imports slowly

        res = elementwise.find_root(
            lambda x, *a: _binary_residual(x, *a, kind, solved),
            (lo[todo], hi[todo]), args=sub,
            tolerances=dict(xatol=xtol, xrtol=4 * np.finfo(float).eps, fatol=0.0, frtol=0.0))
        u[todo] = res.x
        nfev[todo] += res.nfev
        nit[todo] = res.nit
        converged[todo] = res.success
    return u, n_roots, converged, nfev, nit


def _scaled_power(heating, mixture, mass, shape, size):
    """FT_i as (FT_i / FT_scale, ln FT_scale), without overflow for a white noise."""
    if heating.input_per_mass is not None:
        top = mass.max(axis=-1)
        return mass / top[:, None], np.log(top) + np.log(heating.input_per_mass)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        n = mixture.n_species
        power = np.broadcast_to(heating.energy_input(mixture), shape + (n,)).reshape(size, n)
        top = power.max(axis=-1)
        good = np.isfinite(top) & (top > 0)
        return power / np.where(good, top, 1.0)[:, None], np.where(good, np.log(top), np.nan)


def _result(mixture, heating, method, shape, T, zeta, ok, messages, nfev, nit, ratio=None):
    if ratio is None:
        with np.errstate(invalid="ignore"):
            # one species: gamma = 1 by definition
            ratio = T[..., 0] / T[..., 1] if T.shape[-1] > 1 else np.ones(shape)
    # a root whose temperatures leave the float range (masses 1e308 and 1e-308): no answer
    with np.errstate(invalid="ignore"):
        finite = (np.all(np.isfinite(T) & (T > 0), axis=-1) & np.isfinite(ratio)
                  & np.all(np.isfinite(zeta), axis=-1))
        # cooling rates that underflowed (diameters of 1e-200 in 3D: 1e-400 read as 0):
        # subnormal ones, or a zero one where a mixture with dissipation cools
        tiny = np.finfo(float).tiny
        finite &= ~np.any((zeta != 0) & (np.abs(zeta) < tiny), axis=-1)
        if heating.cooling:
            dissipates = ~np.all(np.asarray(mixture.restitution) == 1.0, axis=(-1, -2))
            finite &= ~(dissipates & np.any(zeta == 0, axis=-1))
    lost = np.asarray(ok, dtype=bool) & ~finite
    if np.any(lost):
        ok = np.asarray(ok, dtype=bool) & finite
        messages = np.where(lost, _MESSAGES["out of range"], np.asarray(messages, dtype=object))
    # no steady state: no ratio (NaN, with the reason in ``message``), never a number
    # (temperatures that grow without bound, as under white noise without
    # dissipation, stay infinite: that is the answer)
    ratio = np.where(ok, ratio, np.nan)
    # nor temperatures or cooling rates beside a failure ("out of range" found a ratio,
    # kept none, and gave the temperatures it had; an unresolved mass ratio gave T2 =
    # inf), except the infinite temperatures of a heating that nothing dissipates
    failed = ~np.asarray(ok, dtype=bool)
    unbounded = np.asarray(messages, dtype=object) == _MESSAGES["nothing dissipates"]
    T = np.where((failed & ~unbounded)[..., None] | (failed[..., None] & np.isfinite(T)),
                 np.nan, T)
    zeta = np.where(failed[..., None], np.nan, zeta)
    # one rule whatever the batch shape: every field is a numpy array of the batch
    # shape, 0-d for a single point (float(), bool(), str() and formatting work on it)
    ok = np.asarray(ok, dtype=bool)
    messages = np.asarray(messages, dtype=object)
    ratio = np.asarray(ratio, dtype=float)
    nfev, nit = np.asarray(nfev, dtype=int), np.asarray(nit, dtype=int)
    return SteadyState(temperatures=T, temperature_ratio=ratio, cooling_rates=zeta, success=ok,
                       message=messages, nfev=nfev, nit=nit, method=method, mixture=mixture,
                       heating=heating)


# ------------------------------------------------------- "hybrid" method
def _solve_hybrid(mixture: Mixture, heating, *, xtol=1e-14) -> SteadyState:
    shape = mixture.batch_shape
    n = mixture.n_species
    T = np.empty(shape + (n,))
    zeta = np.empty(shape + (n,))
    ok = np.empty(shape, dtype=bool)
    messages = np.empty(shape, dtype=object)
    nfev = np.zeros(shape, dtype=int)
    nit = np.zeros(shape, dtype=int)
    for index in np.ndindex(*shape):
        point = mixture.point(index) if shape else mixture
        t, z, s, msg, nf = _hybrid_point(point, heating, xtol)
        T[index], zeta[index], ok[index], messages[index], nfev[index] = t, z, s, msg, nf
    return _result(mixture, heating, "hybrid", shape, T, zeta, ok, messages, nfev, nit)


#: largest mass ratio at which the N-species solver resolves a common cooling rate
#: (free cooling, the thermostat): the heavy species' balance loses digits as the ratio
#: grows (gamma m2/m1 off by 1e-7 relative at 1e14, 2e-5 at 1e15, wholly wrong at 1e20)
HYBRID_COOLING_MASS_RATIO = 1e14


def _hybrid_point(mixture, heating, xtol):
    """One point, N species: returns (T, zeta, success, message, nfev)."""
    mass = np.asarray(mixture.mass, dtype=float)
    with np.errstate(over="ignore"):
        ratio = float(mass.max() / mass.min())
    if heating.cooling and not ratio <= HYBRID_COOLING_MASS_RATIO:
        n = mixture.n_species
        return (np.full(n, np.nan), np.full(n, np.nan), False,
                f"no steady state computable: a mass ratio of {ratio:.3g} is beyond the "
                f"{HYBRID_COOLING_MASS_RATIO:.0e} at which the {n}-species balance of equal "
                "cooling rates is resolved in double precision", 0)
    with np.errstate(all="ignore"):
        return _hybrid_point_unguarded(mixture, heating, xtol)


def _hybrid_point_unguarded(mixture, heating, xtol):
    from scipy import optimize  # only here: scipy.optimize imports slowly

    from granmix.theory._transient import relax_to_steady

    n = mixture.n_species
    x = mixture.number_fraction
    held = heating.held_species(n)
    free = np.array([i for i in range(n) if i not in held])
    cooling = heating.cooling
    forced = not cooling and not held
    alpha = mixture.restitution
    # scaled units, as for two species (_binary_inputs): masses in units of the geometric
    # mean of the lightest and the heaviest (c), pair weights in units of the largest (k),
    # temperatures in units of exp(log_t) (the imposed temperature, or the scale where
    # injection balances loss), so that every representable input stays representable
    # where it can: L_i(T) = c k s^(3/2) L'_i(T'') with T = c s T''
    log_c = 0.5 * (math.log(np.max(mixture.mass)) + math.log(np.min(mixture.mass)))
    mass = np.exp(np.log(mixture.mass) - log_c)
    log_w = log_pair_weights(mixture, heating, 1)[0]
    log_k = np.max(log_w)
    span = (f"no steady state computable: with masses from {np.min(mixture.mass):.3g} to "
            f"{np.max(mixture.mass):.3g} the collision rates overflow in floating point")
    if not np.isfinite(log_k):
        return np.full(n, np.nan), np.full(n, np.nan), False, _MESSAGES["weights"], 0
    if not np.all((mass > 0) & np.isfinite(1.0 / mass)):
        return np.full(n, np.nan), np.full(n, np.nan), False, span, 0
    weight = np.exp(log_w - log_k)
    if forced and not heating.depends_on_temperatures:
        power, log_p = _scaled_power(heating, mixture, mixture.mass[None, :], (), 1)
        power, log_t = power[0], log_c + (2.0 / 3.0) * (log_p[0] - log_c - log_k)

        def source(T):
            return power
    elif forced:  # FT_i a function of the temperatures: in units of c k, T in units of c
        log_t = log_c

        def source(T):
            return (energy_input(heating, mixture, np.exp(log_t) * T)
                    * math.exp(-log_c - log_k))
    else:
        log_t = math.log(heating.temperature)

        def source(T):
            return np.zeros(n)

    def loss(T):
        return energy_loss(mass, T, weight, alpha)

    def full(u):
        T = np.ones(n)  # held species at the imposed temperature
        T[free] = np.exp(u)
        return T

    def residual(u):
        T = full(u)
        lost = loss(T)
        g2 = 2.0 * T[:, None] / mass[:, None] + 2.0 * T[None, :] / mass[None, :]
        scale = T * np.sum(weight * np.sqrt(g2), axis=-1)
        if cooling:
            res = (lost / T - np.sum(x * lost) / np.sum(x * T)) * T / scale
            res[-1] = np.log(np.sum(x * T))
            return res
        return ((source(T) - lost) / scale)[free]

    def converged(u):
        r = residual(u)
        return bool(np.all(np.isfinite(u)) and np.all(np.isfinite(r))
                    and np.max(np.abs(r)) < 1e-10)

    # initial guess: equal temperatures at the scale where injection balances loss
    if forced:
        ones = np.ones(n)
        total_loss = np.sum(loss(ones))
        total_input = np.sum(source(ones))
        if not np.isfinite(total_loss):
            return np.full(n, np.nan), np.full(n, np.nan), False, span, 1
        if not total_loss > 0:
            return (np.full(n, np.inf), np.full(n, np.nan), False,
                    _MESSAGES["nothing dissipates"], 1)
        guess = np.full(n, np.log(total_input / total_loss) * (2.0 / 3.0))
    else:
        guess = np.zeros(len(free))
    if not np.all(np.isfinite(residual(guess))):
        return np.full(n, np.nan), np.full(n, np.nan), False, span, 1
    sol = optimize.root(residual, guess, method="hybr", options={"xtol": 1e-13})
    nfev = sol.nfev
    u = sol.x
    good = converged(u)
    if not good:
        # relax the transient equations (in the user's units) onto the stable steady
        # state, then polish
        T, nf, settled = np.exp(log_t) * full(guess), 0, False
        if np.all(np.isfinite(collisional_loss(mixture, T, number_density=heating.partner_density(
                mixture)))):  # else the user's units overflow: no relaxation
            try:
                T, nf, settled = relax_to_steady(mixture, heating, T)
            except (ValueError, ArithmeticError):
                pass
        nfev += nf
        start = np.log(T[free]) - log_t
        sol = optimize.root(residual, start, method="hybr", options={"xtol": 1e-13})
        nfev += sol.nfev
        u = sol.x if converged(sol.x) else start
        good = converged(u) or (settled and bool(np.all(np.isfinite(start))))
    T = full(u)
    # zeta_i = L_i/T_i is homogeneous of degree 1/2: k sqrt(T/c) L'_i(T'')/T''_i
    zeta = loss(T) / T * np.exp(log_k + 0.5 * (log_t - log_c))  # inf past the floats
    T = np.exp(log_t + np.log(T))
    message = "steady state found" if good else f"no converged steady state: {sol.message}"
    if good and not (np.all(np.isfinite(T)) and np.all(T > 0) and np.all(np.isfinite(zeta))):
        good = False
        message = ("steady state out of floating-point range: the temperatures or cooling "
                   "rates overflow or underflow; rescale the units")
    if not good:  # no plausible numbers where no steady state was found
        T, zeta = np.full(n, np.nan), np.full(n, np.nan)
    return T, zeta, bool(good), message, nfev


#: root-finding methods of steady_state by name: "bracket" (compiled, two species),
#: "vectorised" (numpy/scipy, two species: the reference of "bracket") and "hybrid"
#: (scipy.optimize.root, any number of species)
METHODS = {"bracket": _solve_bracket, "vectorised": _solve_vectorised, "hybrid": _solve_hybrid}

#: closures of the moment hierarchy, by name: the Gaussian (eq:T1T2) and the first
#: Sonine approximation, linearised in the a2 ("sonine", the closer of the two forms to
#: DSMC over the reproduction's points, docs/sonine.md) or full; "sonine-a3" adds the next
#: Sonine coefficient a3 (linear in a2, a3)
CLOSURES = {name: _gaussian_closure if form is None else _sonine_closure(form)
            for name, form in CLOSURE_FORMS.items()}
CLOSURES["sonine-a3"] = _sonine3_closure
