"""Transients of the Gaussian-level temperature equations (eq:cooling with Gaussians).

    dT_i/dt = FT_i(T) - L_i(T)

for any initial temperatures, integrated with :func:`scipy.integrate.solve_ivp`
in ln T_i (so temperatures stay positive).  The heating sets FT_i:
white noise m_i xi0^2; free cooling 0 (Haff's law
T(t) = T(0)/(1 + zeta(0) t/2)^2 for one species); Gaussian thermostat
zeta(t) T_i with zeta(t) = sum_j n_j L_j / sum_j n_j T_j, which keeps the
mixture temperature fixed; elastic bath and tracer hold the bath species at
their temperature.  Time in the units of the mixture ([length], [mass],
[energy] give [length sqrt(mass/energy)]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from granmix.errors import ParameterError
from granmix.heating import Heating, not_a_heating
from granmix.mixture import Mixture, _short, real_array, real_number
from granmix.theory._balance import collision_frequency, collisional_loss, temperature_array
from granmix.theory._sonine import CLOSURE_FORMS

__all__ = ["Transient", "relax", "relax_to_steady", "temperature_rates", "sonine_rates"]

#: the methods of :func:`scipy.integrate.solve_ivp`
_ODE_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
#: the smallest relative tolerance solve_ivp honours (100 machine epsilons)
MIN_RTOL = 100 * np.finfo(float).eps


@dataclass(frozen=True)
class Transient:
    """Result of :func:`relax`.

    time : (K,) output times.
    temperatures : (K, N) T_i(t).
    temperature_ratio : (K,) T1/T2.
    success, message, nfev : from the ODE solver.
    a2 : (K, N) first Sonine coefficients a2_i(t) (zeros for the Gaussian closure).
    closure : the closure integrated.
    """

    time: np.ndarray
    temperatures: np.ndarray
    temperature_ratio: np.ndarray
    success: bool
    message: str
    nfev: int
    mixture: Mixture = field(repr=False)
    heating: object = field(repr=False)
    a2: np.ndarray = None
    closure: str = "gaussian"


def sonine_rates(mixture: Mixture, heating, temperatures, a2, form: str = "linear"):
    """(dT_i/dt, da2_i/dt) of the first-Sonine moment equations (single point).

    With theta_i = 2 T_i/m_i, <v^2>_i = d theta_i/2 and <v^4>_i = d(d+2) theta_i^2 (1 + a2_i)/4:
    d theta_i/dt = (2/d)(M2_i + h2_i) and
    da2_i/dt = [4 (M4_i + h4_i)/(d(d+2)) - 2 theta_i (1 + a2_i) d theta_i/dt] / theta_i^2,
    M2, M4 the collision moments (:func:`granmix.theory._sonine.collision_moments`,
    ``form`` "linear" or "full"), h2_i = d FT_i/m_i the heating's input (zero in free
    cooling, zeta d theta_i/2 for the Gaussian thermostat) and h4_i its
    ``fourth_moment_input``.  Held species do not move.
    """
    from granmix.theory._sonine import collision_moments

    T = np.asarray(temperatures, dtype=float)
    a = np.asarray(a2, dtype=float)
    d = mixture.dim
    theta = 2.0 * T / mixture.mass
    m2, m4 = collision_moments(mixture, T, a, number_density=heating.partner_density(mixture),
                               form=form)
    h2 = d * heating.energy_input(mixture, T, loss=-mixture.mass * m2 / d) / mixture.mass
    h4 = heating.fourth_moment_input(d, theta, a, h2)
    dtheta = (2.0 / d) * (m2 + h2)
    da = (4.0 * (m4 + h4) / (d * (d + 2)) - 2.0 * theta * (1.0 + a) * dtheta) / theta**2
    dT = 0.5 * mixture.mass * dtheta
    held = heating.held_species(mixture.n_species)
    dT[held] = 0.0
    da[held] = 0.0
    return dT, da


def temperature_rates(mixture: Mixture, heating, temperatures) -> np.ndarray:
    """dT_i/dt = FT_i - L_i at ``temperatures`` (single point) [energy/time];
    beyond the floating-point range +-inf or NaN, without a warning."""
    if not isinstance(mixture, Mixture):
        raise ParameterError("mixture", f"give a granmix.Mixture, got {type(mixture).__name__}")
    if mixture.batch_shape != ():
        raise ParameterError("mixture", "temperature_rates takes a single parameter point")
    if not isinstance(heating, Heating):
        raise not_a_heating(heating)
    heating.check(mixture)
    T = temperature_array(mixture, temperatures)
    loss = collisional_loss(mixture, T, number_density=heating.partner_density(mixture))
    with np.errstate(over="ignore", invalid="ignore"):
        rate = heating.energy_input(mixture, T, loss=loss) - loss
    rate[heating.held_species(mixture.n_species)] = 0.0
    return rate


def relax(mixture: Mixture, heating, initial_temperatures, *, times=None, duration=None,
          method: str = "LSODA", rtol: float = 1e-10, atol: float = 1e-12,
          closure: str = "gaussian", initial_a2=None) -> Transient:
    """Integrate the temperature equations from ``initial_temperatures``.

    Parameters
    ----------
    closure : ``"gaussian"`` (the temperatures alone, eq:T1T2's transients) or a
        first-Sonine closure (``"sonine"`` = ``"sonine-linear"``, ``"sonine-full"``):
        temperatures and a2_i together (:func:`sonine_rates`), from ``initial_a2``
        (default 0; held species stay Maxwellian).  The linear form linearises the
        collision moments only, so its free-cooling transient settles O(a2^2) away from
        the linearised scaling state of ``steady_state``; the full form's settles on it.
    times : output times (the integration runs from 0 to their maximum), or
    duration : total time; None gives 200 mean collision times at the start
        (long enough to reach a steady state from any reasonable start).
    method : a :func:`scipy.integrate.solve_ivp` method name.

    Notes
    -----
    Held species (elastic bath, tracer bath) start at, and stay at, the bath
    temperature.
    """
    if not isinstance(mixture, Mixture):
        raise ParameterError("mixture", f"give a granmix.Mixture, got {type(mixture).__name__}")
    if mixture.batch_shape != ():
        raise ParameterError("mixture", "relax takes a single parameter point")
    T0 = np.array(real_array("initial_temperatures", initial_temperatures))
    n = mixture.n_species
    if T0.shape != (n,) or np.any(~np.isfinite(T0)) or np.any(T0 <= 0):
        raise ParameterError("initial_temperatures", f"give {n} finite values > 0")
    if not isinstance(heating, Heating):
        raise not_a_heating(heating)
    heating.check(mixture)
    held = heating.held_species(n)
    if held:
        T0[held] = heating.temperature
    tolerances = []
    for name, value in (("rtol", rtol), ("atol", atol)):
        value = float(real_number(name, value))  # solve_ivp reads an int past 2^63 as an object
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(name, f"must be a finite number > 0, got {value!r}")
        if name == "rtol" and value < MIN_RTOL:  # solve_ivp would raise it, with a warning
            raise ParameterError("rtol", f"at least {MIN_RTOL:.3g} (100 machine epsilons, "
                                         f"solve_ivp's smallest), got {value!r}")
        tolerances.append(value)
    rtol, atol = tolerances
    if not isinstance(method, type) and (not isinstance(method, str)
                                         or method not in _ODE_METHODS):
        raise ParameterError("method", f"{method!r} is not a solve_ivp method; choose one "
                                       f"of {', '.join(_ODE_METHODS)}")
    if duration is not None:
        duration = real_number("duration", duration)
        if not (math.isfinite(duration) and duration > 0):
            raise ParameterError("duration", f"must be a finite time > 0, got {duration!r}")
    with np.errstate(all="ignore"):  # past the floats: refused below (RATE_RANGE)
        nu = collision_frequency(mixture, T0)
        # the rates are computed in the units given: the largest collision frequency
        # times temperature (the energy rates' scale) outside RATE_RANGE underflows to
        # a standstill (at T = 1e-250 every rate was 0 and the "transient" stayed at
        # its start, with success) or overflows
        scale = float(np.max(nu * T0))
    low, high = RATE_RANGE
    in_range = low <= scale <= high
    if times is None and duration is None and not in_range:
        times = np.zeros(1)  # no default duration (200 / nu is beyond the floats); not run
    if times is None:
        if duration is None:
            duration = 200.0 / float(np.min(nu[mixture.number_density > 0])
                                     if np.any(mixture.number_density > 0) else np.min(nu))
        times = np.linspace(0.0, duration, 201)
    times = real_array("times", times)
    if times.ndim != 1 or times.size == 0 or not np.all(np.isfinite(times)) \
            or np.any(np.diff(times) < 0) or times[0] < 0:
        raise ParameterError("times", "must be an increasing 1-D array of times >= 0")

    if not isinstance(closure, str):
        raise ParameterError("closure", f"give a closure's name, got {_short(closure)}")
    if closure == "sonine-a3":
        raise ParameterError("closure", "relax does not integrate the a3 closure; "
                                        f"choose one of {', '.join(CLOSURE_FORMS)}")
    if closure not in CLOSURE_FORMS:
        raise ParameterError("closure", f"unknown closure {closure!r}; "
                                        f"choose one of {', '.join(CLOSURE_FORMS)}")
    if closure == "gaussian":
        def rhs(_t, u):
            T = np.exp(u)
            return temperature_rates(mixture, heating, T) / T

        y0 = np.log(T0)
    else:
        form = CLOSURE_FORMS[closure]
        a0 = np.zeros(n) if initial_a2 is None else np.array(real_array("initial_a2",
                                                                          initial_a2))
        if a0.shape != (n,) or np.any(~np.isfinite(a0)):
            raise ParameterError("initial_a2", f"give {n} finite values")
        a0[held] = 0.0

        def rhs(_t, y):
            T = np.exp(y[:n])
            dT, da = sonine_rates(mixture, heating, T, y[n:], form)
            return np.concatenate([dT / T, da])

        y0 = np.concatenate([np.log(T0), a0])
    from scipy.integrate import solve_ivp  # here: scipy.integrate imports slowly

    def not_integrated(why, nfev):
        none = np.empty((0, n))
        return Transient(time=np.empty(0), temperatures=none, temperature_ratio=np.empty(0),
                         success=False, nfev=nfev, mixture=mixture, heating=heating, a2=none,
                         closure=closure, message=f"not integrated: {why}")

    if not in_range:
        return not_integrated(f"the energy rates' scale max nu_i T_i at the start, "
                              f"{scale:.3g}, leaves {low:g} to {high:g}, where the rates "
                              "are computed in the units given; rescale the temperatures "
                              "or the units", 0)
    count = [0]

    def bounded(t, y):
        count[0] += 1
        if count[0] > MAX_EVALUATIONS:
            raise _TooLong
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return rhs(t, y)

    try:
        sol = solve_ivp(bounded, (0.0, float(times[-1])), y0, t_eval=times, method=method,
                        rtol=rtol, atol=atol)
    except _TooLong:
        return not_integrated(f"more than {MAX_EVALUATIONS} evaluations of the rates "
                              "(initial temperatures too far from the steady state for "
                              "double precision, or a duration too long)", count[0] - 1)
    with np.errstate(over="ignore", invalid="ignore"):
        T = np.exp(sol.y[:n].T) if sol.y.size else np.empty((0, n))
        ratio = T[:, 0] / T[:, 1] if n > 1 else np.ones(len(T))
    a2 = sol.y[n:].T if closure != "gaussian" and sol.y.size else np.zeros_like(T)
    success, message = bool(sol.success), str(sol.message)
    if success and not (np.all(np.isfinite(T)) and np.all(T > 0)):
        success = False
        message = ("the temperatures left the floating-point range (a duration or initial "
                   "temperatures too large for double precision); the values past it are "
                   "not a result")
    return Transient(time=sol.t, temperatures=T, temperature_ratio=ratio,
                     success=success, message=message, nfev=int(sol.nfev),
                     mixture=mixture, heating=heating, a2=a2, closure=closure)


#: the energy rates' scale nu_i T_i [energy/time] at the start that :func:`relax`
#: integrates: beyond it the rates, computed in the units given, leave the floats
RATE_RANGE = (1e-250, 1e250)

#: evaluations of the rates after which :func:`relax` gives up (a failed Transient): an
#: integration from temperatures 1e300 apart would otherwise step for ever
MAX_EVALUATIONS = 10**5


class _TooLong(Exception):
    """The integration passed MAX_EVALUATIONS."""


def relax_to_steady(mixture: Mixture, heating, initial_temperatures, *, tol: float = 1e-9,
                    max_collision_times: float = 1e9):
    """Integrate the transient equations until the temperatures stop changing.

    Free cooling is integrated as the Gaussian thermostat (same steady ratios,
    fixed mixture temperature).  Time grows by factors of 10, from 10 mean
    collision times up to ``max_collision_times``, until
    ``max_i |d ln T_i/dt| / nu_min < tol``.  Returns (temperatures, nfev, converged).
    """
    heating = heating.scaled()
    T = np.array(initial_temperatures, dtype=float)
    nfev = 0
    span = 10.0
    while span <= max_collision_times:
        nu = collision_frequency(mixture, T)
        nu_min = float(np.min(nu[nu > 0])) if np.any(nu > 0) else 1.0
        traj = relax(mixture, heating, T, times=np.array([0.0, span / nu_min]), method="BDF",
                     rtol=1e-10, atol=1e-12)
        nfev += traj.nfev
        if not traj.success or not np.all(np.isfinite(traj.temperatures[-1])):
            return T, nfev, False
        T = traj.temperatures[-1]
        rate = temperature_rates(mixture, heating, T) / T
        if np.max(np.abs(rate)) / nu_min < tol:
            return T, nfev, True
        span *= 10.0
    return T, nfev, False
