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

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from granmix.heating import ElasticBath, EnergyInput, FreeCooling, GaussianThermostat, Tracer
from granmix.mixture import Mixture, ParameterError
from granmix.theory.balance import collision_frequency, collisional_loss

__all__ = ["Transient", "relax", "temperature_rates"]


@dataclass(frozen=True)
class Transient:
    """Result of :func:`relax`.

    time : (K,) output times.
    temperatures : (K, N) T_i(t).
    temperature_ratio : (K,) T1/T2.
    success, message, nfev : from the ODE solver.
    """

    time: np.ndarray
    temperatures: np.ndarray
    temperature_ratio: np.ndarray
    success: bool
    message: str
    nfev: int
    mixture: Mixture = field(repr=False)
    heating: object = field(repr=False)


def _held(heating, n):
    if isinstance(heating, ElasticBath):
        return [heating.bath]
    if isinstance(heating, Tracer):
        return [i for i in range(n) if i != heating.tracer]
    return []


def temperature_rates(mixture: Mixture, heating, temperatures) -> np.ndarray:
    """dT_i/dt = FT_i - L_i at ``temperatures`` (single point) [energy/time]."""
    from granmix.theory.steady import _partner_density, energy_input

    T = np.asarray(temperatures, dtype=float)
    loss = collisional_loss(mixture, T, density=_partner_density(mixture, heating))
    if isinstance(heating, GaussianThermostat):
        n = mixture.density
        source = T * np.sum(n * loss) / np.sum(n * T)
    elif isinstance(heating, FreeCooling):
        source = np.zeros_like(T)
    else:
        source = energy_input(heating, mixture, T)
    rate = source - loss
    rate[_held(heating, mixture.n_species)] = 0.0
    return rate


def relax(mixture: Mixture, heating, initial_temperatures, *, times=None, duration=None,
          method: str = "LSODA", rtol: float = 1e-10, atol: float = 1e-12) -> Transient:
    """Integrate the temperature equations from ``initial_temperatures``.

    times : output times (the integration runs from 0 to their maximum), or
    duration : total time; None gives 200 mean collision times at the start
        (long enough to reach a steady state from any reasonable start).
    method : a :func:`scipy.integrate.solve_ivp` method name.
    Held species (elastic bath, tracer bath) start at, and stay at, the bath
    temperature.
    """
    if mixture.batch_shape != ():
        raise ParameterError("mixture: relax takes a single parameter point")
    T0 = np.array(initial_temperatures, dtype=float)
    n = mixture.n_species
    if T0.shape != (n,) or np.any(~np.isfinite(T0)) or np.any(T0 <= 0):
        raise ParameterError(f"initial_temperatures: give {n} finite values > 0")
    held = _held(heating, n)
    if held:
        T0[held] = heating.temperature
    if isinstance(heating, EnergyInput) and heating.is_constant and len(heating.power) != n:
        raise ParameterError(f"power: expected {n} values, got {len(heating.power)}")
    if times is None:
        if duration is None:
            nu = collision_frequency(mixture, T0)
            duration = 200.0 / float(np.min(nu[mixture.density > 0])
                                     if np.any(mixture.density > 0) else np.min(nu))
        times = np.linspace(0.0, duration, 201)
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or np.any(np.diff(times) < 0) or times[0] < 0:
        raise ParameterError("times: must be an increasing 1-D array of times >= 0")

    def rhs(_t, u):
        T = np.exp(u)
        return temperature_rates(mixture, heating, T) / T

    sol = solve_ivp(rhs, (0.0, float(times[-1])), np.log(T0), t_eval=times, method=method,
                    rtol=rtol, atol=atol)
    T = np.exp(sol.y.T) if sol.y.size else np.empty((0, n))
    return Transient(time=sol.t, temperatures=T, temperature_ratio=T[:, 0] / T[:, 1],
                     success=bool(sol.success), message=str(sol.message), nfev=int(sol.nfev),
                     mixture=mixture, heating=heating)
