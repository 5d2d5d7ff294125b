"""DSMC against the Gaussian kinetic theory: the theory's values and z-scores."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TheoryComparison", "compare_with_theory"]


@dataclass(frozen=True)
class TheoryComparison:
    """The theory's steady state next to a DSMC result.

    Attributes
    ----------
    temperature_ratio, temperatures : the theory's T1/T2 and T_i [energy].
    cooling_rate : the theory's mean cooling rate zeta [1/time] (free cooling: the
        common zeta of the homogeneous cooling state at the mixture temperature).
    z_ratio, z_temperatures, z_cooling_rate : (DSMC - theory) / DSMC standard error;
        NaN where DSMC has no error bar (a cooling rate outside free cooling) or
        the theory failed.
    success, message : whether the theory found its steady state, and why not.
    """

    temperature_ratio: float
    temperatures: np.ndarray
    z_ratio: float
    z_temperatures: np.ndarray
    cooling_rate: float
    z_cooling_rate: float
    success: bool
    message: str

    def to_dict(self) -> dict:
        """JSON-ready dictionary."""
        return {"temperature_ratio": float(self.temperature_ratio),
                "temperatures": [float(t) for t in self.temperatures],
                "z_temperature_ratio": float(self.z_ratio),
                "z_temperatures": [float(z) for z in self.z_temperatures],
                "cooling_rate": float(self.cooling_rate),
                "z_cooling_rate": float(self.z_cooling_rate),
                "success": bool(self.success), "message": self.message}


def _z(value, reference, error):
    value, reference, error = (np.asarray(x, dtype=float) for x in (value, reference, error))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(error > 0, (value - reference) / error, np.nan)


def compare_with_theory(mixture, heating, result) -> TheoryComparison:
    """The Gaussian theory's steady state of ``mixture`` under ``heating`` and the
    z-scores of the DSMC ``result`` (:class:`~granmix.dsmc.DSMCResult`) against it.

    A ``|z|`` of a few is expected where the theory is accurate; the Gaussian
    approximation itself is off by up to a few 1e-2 at strong inelasticity
    (docs/dsmc.md), which long runs resolve as large z.
    """
    from granmix.dsmc._run import DSMCResult
    from granmix.errors import ParameterError
    from granmix.theory import steady_state

    if not isinstance(result, DSMCResult):  # granmix.md's MDResult is one
        raise ParameterError("result", "give the result of granmix.dsmc.simulate (or "
                                       f"granmix.md.simulate), got {type(result).__name__}")
    theory = steady_state(mixture, heating)
    if np.shape(result.temperatures) != (mixture.n_species,):
        raise ParameterError("result", f"has {np.size(result.temperatures)} species, the "
                                       f"mixture {mixture.n_species}")
    ok = bool(theory.success)
    temps = np.asarray(theory.temperatures, dtype=float)
    ratio = float(theory.temperature_ratio) if mixture.n_species >= 2 else float("nan")
    nan_if_failed = (lambda z: z) if ok else (lambda z: np.full(np.shape(z), np.nan))
    return TheoryComparison(
        temperature_ratio=ratio, temperatures=temps,
        z_ratio=float(nan_if_failed(_z(result.temperature_ratio, ratio,
                                       result.temperature_ratio_err))),
        z_temperatures=nan_if_failed(_z(result.temperatures, temps, result.temperatures_err)),
        cooling_rate=float(theory.cooling_rate),
        z_cooling_rate=float(nan_if_failed(_z(result.cooling_rate, theory.cooling_rate,
                                              result.cooling_rate_err))),
        success=ok, message=str(theory.message))
