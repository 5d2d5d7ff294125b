"""Heating mechanisms: how energy enters each species.

Each mechanism is a frozen dataclass used both by the kinetic theory
(:mod:`granmix.theory`) and by DSMC (:mod:`granmix.dsmc`).  All follow the
:class:`Heating` protocol: the callers ask the heating (its name, options,
energy input, held species, partner density, validation, fourth-moment input,
which engines simulate it) and never test its class, so a new heating is one
class here plus its entry in :data:`HEATINGS`, from which every list of names
is derived.  The energy input
FT_i is the rate of change of the species temperature T_i caused by the
forcing alone (energy per time, k_B = 1), as in eq:T1T2 of Barrat and Trizac
(2002).  Species indices are 0-based in Python (species "1" of the paper is
index 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from granmix.errors import ParameterError
from granmix._labels import warn_renamed
from granmix.mixture import _short, real_array, real_number

__all__ = ["Heating", "WhiteNoise", "FreeCooling", "GaussianThermostat", "ElasticBath",
           "Tracer", "EnergyInput", "HEATINGS", "heating_from_name", "option_names",
           "dsmc_heatings", "md_heatings"]


def _positive(name: str, value):
    """``value`` as a number (:func:`granmix.mixture.real_number`) if it is finite and
    > 0, else :class:`ParameterError` for ``name``."""
    number = real_number(name, value)
    if not (math.isfinite(number) and number > 0):
        raise ParameterError(name, f"must be a finite number > 0, got {number!r}")
    return number


def _set_positive(heating, *names) -> None:
    """Check the positive fields ``names`` of a frozen heating, keeping their numbers."""
    for name in names:
        object.__setattr__(heating, name, _positive(name, getattr(heating, name)))


def _species_index(name: str, value) -> None:
    if (not isinstance(value, (int, np.integer)) or isinstance(value, bool)
            or value < 0):
        raise ParameterError(name, f"must be a species index >= 0, got {value!r}")


class Heating:
    """The protocol every heating follows, with the defaults of an unforced mechanism
    that holds no species.

    The theory, the transients and the engines ask a heating these questions and never
    test its class; a new heating is a subclass (a frozen dataclass of its parameters)
    and its entry in :data:`HEATINGS`.

    Attributes
    ----------
    name : str
        The mechanism's name on the command line, in sweep specs and in results.
    options : tuple of str
        Its options as the command line and the sweep specs name them (``noise``,
        ``temperature``, ``bath``, ``tracer``, ``power``); species numbered from 1 there.
    cooling : bool
        True where the steady state is a scaled state with one common cooling rate and
        the mixture temperature ``temperature`` (free cooling, the Gaussian thermostat).
    dsmc : bool
        Whether the DSMC engine simulates it.
    md : bool
        Whether the EDMD engine simulates it.
    depends_on_temperatures : bool
        Whether FT_i is a function of the temperatures.
    input_per_mass : float or None
        xi0^2 where FT_i = m_i xi0^2 (a white noise: velocity kicks), else None.
    species_option : str or None
        The field (and option) that names one species, ``bath`` or ``tracer``: a 0-based
        index in the class, a species number from 1 in the options.
    """

    name: ClassVar[str] = ""
    options: ClassVar[tuple[str, ...]] = ()
    cooling: ClassVar[bool] = False
    dsmc: ClassVar[bool] = False
    md: ClassVar[bool] = False
    depends_on_temperatures: ClassVar[bool] = False
    input_per_mass: ClassVar[float | None] = None
    species_option: ClassVar[str | None] = None

    @classmethod
    def from_options(cls, **options) -> "Heating":
        """The heating from its options as the command line and the sweep specs name
        them (species numbered from 1); an option it does not take is refused."""
        for key in options:
            if key not in cls.options:
                raise ParameterError(key, f"not an option of {cls.name} (options: "
                                          f"{', '.join(cls.options) or 'none'})")
        return cls(**cls._fields(options))

    @classmethod
    def _fields(cls, options: dict) -> dict:
        """The class's fields from the options (a species number made a 0-based index)."""
        return _one_based(options, cls.species_option)

    def energy_input(self, mixture, temperatures=None, loss=None):
        """FT_i [energy/time], shape (..., N): zero for every unforced species.

        ``loss`` (the collisional losses L_i at ``temperatures``) is needed only by a
        heating whose input the losses fix (the Gaussian thermostat).
        """
        shape = (np.shape(temperatures) if temperatures is not None
                 else mixture.batch_shape + (mixture.n_species,))
        return np.zeros(shape)

    def held_species(self, n_species: int) -> list[int]:
        """0-based species whose temperature the heating holds at ``temperature``."""
        return []

    def partner_density(self, mixture):
        """The densities n_j a species collides with (zero for a tracer species)."""
        return mixture.number_density

    def scaled(self) -> "Heating":
        """The heating whose steady state has the same temperature ratios and a fixed
        mixture temperature (itself, except free cooling: the Gaussian thermostat)."""
        return self

    def check(self, mixture) -> None:
        """Raise :class:`ParameterError` where the heating cannot act on ``mixture``
        (species indices, numbers of values): the one check of every engine."""
        param = self.species_option
        if param is None:
            return
        n, index = mixture.n_species, getattr(self, param)
        if n < 2:
            raise ParameterError("heating", f"{self.name} needs at least two species")
        if index >= n:
            raise ParameterError(param, f"species {index + 1} (0-based index {index}) is "
                                        f"outside the mixture's species 1..{n}")

    def fourth_moment_input(self, dim, theta, a2, h2):
        """Rate of change of <v^4>_i caused by the heating [velocity^4/time]."""
        raise NotImplementedError

    def sixth_moment_input(self, dim, theta, a2, a3, h2):
        """Rate of change of <v^6>_i caused by the heating [velocity^6/time]."""
        raise NotImplementedError


@dataclass(frozen=True, init=False)
class WhiteNoise(Heating):
    """Stochastic thermostat: independent Gaussian kicks on every particle.

    <xi_a(t) xi_b(t')> = xi0^2 delta_ab delta(t - t') per Cartesian component,
    whatever the mass, so FT_i = m_i xi0^2 (section 3 of the paper, eq:gamma).

    Parameters
    ----------
    noise : float
        xi0^2 [velocity^2 / time] (``--noise`` on the command line, ``noise`` in
        a spec).  The former keyword ``strength`` is still accepted, with a
        DeprecationWarning.
    """

    noise: float = 1.0
    name: ClassVar[str] = "white-noise"
    options: ClassVar[tuple[str, ...]] = ("noise",)
    dsmc: ClassVar[bool] = True
    md: ClassVar[bool] = True

    def __init__(self, noise: float = 1.0, *, strength: float | None = None):
        if strength is not None:
            warn_renamed("strength", "noise", "WhiteNoise():")
            noise = strength
        object.__setattr__(self, "noise", noise)
        _set_positive(self, "noise")

    @property
    def strength(self) -> float:
        """Deprecated: :attr:`noise` (the former name, kept for one release)."""
        warn_renamed("WhiteNoise.strength", "WhiteNoise.noise")
        return self.noise

    @classmethod
    def _fields(cls, options):
        return {"noise": options["noise"]} if "noise" in options else {}

    @property
    def input_per_mass(self) -> float:
        return self.noise

    def energy_input(self, mixture, temperatures=None, loss=None):
        """FT_i = m_i xi0^2, shape (..., N)."""
        return mixture.mass * self.noise

    def fourth_moment_input(self, dim, theta, a2, h2):
        """Rate of change of <v^4>_i caused by the kicks [velocity^4/time].

        By Ito's rule d<v^4>/dt = 2 (d+2) xi0^2 <v^2> for independent Gaussian kicks of
        variance xi0^2 dt per component; with h2_i = d xi0^2 (the kicks' d<v^2>/dt) and
        <v^2>_i = d theta_i/2 that is (d+2) theta_i h2_i, whatever a2_i.

        dim : d; theta : (..., N) 2 T_i/m_i [velocity^2]; a2 : (..., N) Sonine
        coefficients (unused); h2 : (..., N) d<v^2>_i/dt of the forcing [velocity^2/time].
        """
        return (dim + 2.0) * np.asarray(theta) * np.asarray(h2)

    def sixth_moment_input(self, dim, theta, a2, a3, h2):
        """Rate of change of <v^6>_i caused by the kicks [velocity^6/time].

        Ito's rule (generator (xi0^2/2) Laplacian, Laplacian v^6 = 6 (d+4) v^4) gives
        d<v^6>/dt = 3 (d+4) xi0^2 <v^4>; with h2_i = d xi0^2 and
        <v^4>_i = d (d+2) theta_i^2 (1 + a2_i)/4 that is
        (3/4) (d+2) (d+4) theta_i^2 (1 + a2_i) h2_i, whatever a3_i.

        a3 : (..., N) third Sonine coefficients (unused); the other arguments as in
        :meth:`fourth_moment_input`.
        """
        return (0.75 * (dim + 2.0) * (dim + 4.0) * np.asarray(theta) ** 2
                * (1.0 + np.asarray(a2)) * np.asarray(h2))


@dataclass(frozen=True)
class FreeCooling(Heating):
    """Homogeneous cooling state: no forcing, all cooling rates equal.

    The steady temperature *ratios* are those of the Gaussian thermostat
    (the paper, end of section 2).  ``temperature`` is the mixture temperature
    T = sum_i n_i T_i / sum_i n_i at which the species temperatures and the
    common cooling rate zeta are reported [energy].
    """

    temperature: float = 1.0
    name: ClassVar[str] = "free-cooling"
    options: ClassVar[tuple[str, ...]] = ("temperature",)
    cooling: ClassVar[bool] = True
    dsmc: ClassVar[bool] = True
    md: ClassVar[bool] = True

    def __post_init__(self):
        _set_positive(self, "temperature")

    def scaled(self) -> "GaussianThermostat":
        return GaussianThermostat(temperature=self.temperature)

    def fourth_moment_input(self, dim, theta, a2, h2):
        """The scaling solution: in units of the thermal speed, free cooling is the
        Gaussian thermostat with zeta the common cooling rate, so the scaled fourth
        moment gains (d+2) theta_i (1 + a2_i) h2_i with h2_i = zeta <v^2>_i
        (see :meth:`GaussianThermostat.fourth_moment_input`) [velocity^4/time]."""
        return GaussianThermostat.fourth_moment_input(self, dim, theta, a2, h2)

    def sixth_moment_input(self, dim, theta, a2, a3, h2):
        """The scaling solution, as for the fourth moment: the Gaussian thermostat's
        (3/4) (d+2) (d+4) theta_i^2 (1 + 3 a2_i - a3_i) h2_i
        (see :meth:`GaussianThermostat.sixth_moment_input`) [velocity^6/time]."""
        return GaussianThermostat.sixth_moment_input(self, dim, theta, a2, a3, h2)


@dataclass(frozen=True)
class GaussianThermostat(Heating):
    """Deterministic force zeta(t) v on every particle, zeta chosen so that the
    mixture temperature stays at ``temperature``: FT_i = zeta T_i.

    Its steady state is the homogeneous cooling state in scaled form.
    """

    temperature: float = 1.0
    name: ClassVar[str] = "gaussian-thermostat"
    options: ClassVar[tuple[str, ...]] = ("temperature",)
    cooling: ClassVar[bool] = True

    def __post_init__(self):
        _set_positive(self, "temperature")

    def energy_input(self, mixture, temperatures=None, loss=None):
        """FT_i = zeta T_i with zeta = sum_j n_j L_j / sum_j n_j T_j (single point):
        the mixture temperature stays fixed.  Without ``loss`` (the input is then
        set by the balance it solves) zero."""
        if loss is None:
            return super().energy_input(mixture, temperatures)
        T = np.asarray(temperatures, dtype=float)
        n = mixture.number_density
        return T * np.sum(n * loss) / np.sum(n * T)

    def fourth_moment_input(self, dim, theta, a2, h2):
        """Rate of change of <v^4>_i caused by the force zeta v [velocity^4/time].

        The force rescales velocities: d<v^2>/dt = zeta <v^2> = h2_i and
        d<v^4>/dt = 2 zeta <v^4>, with <v^4>_i = d(d+2) theta_i^2 (1 + a2_i)/4, so
        the input is (d+2) theta_i (1 + a2_i) h2_i.

        dim : d; theta : (..., N) 2 T_i/m_i [velocity^2]; a2 : (..., N) Sonine
        coefficients; h2 : (..., N) d<v^2>_i/dt of the force [velocity^2/time].
        """
        return (dim + 2.0) * np.asarray(theta) * (1.0 + np.asarray(a2)) * np.asarray(h2)

    def sixth_moment_input(self, dim, theta, a2, a3, h2):
        """Rate of change of <v^6>_i caused by the force zeta v [velocity^6/time].

        d<v^6>/dt = 3 zeta <v^6>, with <v^6>_i = d (d+2) (d+4) theta_i^3
        (1 + 3 a2_i - a3_i)/8 for f_M [1 + a2 S2 + a3 S3] and zeta = 2 h2_i/(d theta_i):
        (3/4) (d+2) (d+4) theta_i^2 (1 + 3 a2_i - a3_i) h2_i.

        a3 : (..., N) third Sonine coefficients; the other arguments as in
        :meth:`fourth_moment_input`.
        """
        return (0.75 * (dim + 2.0) * (dim + 4.0) * np.asarray(theta) ** 2
                * (1.0 + 3.0 * np.asarray(a2) - np.asarray(a3)) * np.asarray(h2))


@dataclass(frozen=True)
class ElasticBath(Heating):
    """Biben, Martin and Piasecki: species ``bath`` is held at a Gaussian of
    fixed ``temperature``; the other species receive no forcing (FT = 0) and
    are heated only by collisions with it (eq:biben for two species in 3D,
    where alpha_22 = alpha_12 = 1 and alpha_11 < 1).

    bath : 0-based index of the bath species (default 1, the paper's species 2).
    temperature : bath temperature [energy].
    """

    bath: int = 1
    temperature: float = 1.0
    name: ClassVar[str] = "elastic-bath"
    options: ClassVar[tuple[str, ...]] = ("bath", "temperature")
    species_option: ClassVar[str] = "bath"
    dsmc: ClassVar[bool] = True

    def __post_init__(self):
        _set_positive(self, "temperature")
        _species_index("bath", self.bath)

    def held_species(self, n_species):
        return [self.bath]

    def fourth_moment_input(self, dim, theta, a2, h2):
        """No forcing on the heated species (zero); the bath species is held at a
        Maxwellian (a2 = 0), so it has no fourth-moment equation [velocity^4/time]."""
        return np.zeros(np.shape(h2))

    def sixth_moment_input(self, dim, theta, a2, a3, h2):
        """No forcing on the heated species (zero); the bath species is held at a
        Maxwellian (a2 = a3 = 0) [velocity^6/time]."""
        return np.zeros(np.shape(h2))


@dataclass(frozen=True)
class Tracer(Heating):
    """Tracer limit (Martin and Piasecki): species ``tracer`` at vanishing
    density, no forcing, in a bath of all the other species held at
    ``temperature``.  For two species gamma = (1 + alpha12)/(2 + (m2/m1)(1 - alpha12)).
    """

    tracer: int = 0
    temperature: float = 1.0
    name: ClassVar[str] = "tracer"
    options: ClassVar[tuple[str, ...]] = ("tracer", "temperature")
    species_option: ClassVar[str] = "tracer"

    def __post_init__(self):
        _set_positive(self, "temperature")
        _species_index("tracer", self.tracer)

    def held_species(self, n_species):
        return [i for i in range(n_species) if i != self.tracer]

    def partner_density(self, mixture):
        n = np.array(mixture.number_density, copy=True)
        n[..., self.tracer] = 0.0
        return n

    def fourth_moment_input(self, dim, theta, a2, h2):
        """No forcing on the tracer (zero).  The bath species are taken Maxwellian
        (a2 = 0) at ``temperature``: the tracer's a2 then comes from its collisions
        with a Gaussian bath alone [velocity^4/time]."""
        return np.zeros(np.shape(h2))

    def sixth_moment_input(self, dim, theta, a2, a3, h2):
        """No forcing on the tracer (zero); the bath species Maxwellian (a2 = a3 = 0)
        [velocity^6/time]."""
        return np.zeros(np.shape(h2))


@dataclass(frozen=True)
class EnergyInput(Heating):
    """Any user-given energy input per species.

    power : a sequence of N constants FT_i [energy/time], or a callable
        ``power(temperatures) -> FT`` taking and returning arrays of shape (N,).
    """

    power: tuple | Callable
    name: ClassVar[str] = "energy-input"
    options: ClassVar[tuple[str, ...]] = ("power",)

    def __post_init__(self):
        if not callable(self.power):
            arr = real_array("power", self.power)
            if arr.ndim != 1 or np.any(~np.isfinite(arr)) or np.any(arr < 0):
                raise ParameterError("power", "give one finite value >= 0 per species")
            if not np.any(arr > 0):
                raise ParameterError("power", "at least one species needs a positive energy "
                                              "input")
            object.__setattr__(self, "power", tuple(float(x) for x in arr))

    @property
    def is_constant(self) -> bool:
        return not callable(self.power)

    @property
    def depends_on_temperatures(self) -> bool:
        return callable(self.power)

    def check(self, mixture) -> None:
        n = mixture.n_species
        if self.is_constant and len(self.power) != n:
            raise ParameterError("power", f"expected {n} values, got {len(self.power)}")

    def energy_input(self, mixture, temperatures=None, loss=None):
        if self.is_constant:
            self.check(mixture)
            arr = np.asarray(self.power)
            return np.broadcast_to(arr, mixture.batch_shape + arr.shape)
        power = real_array("power", self.power(temperatures))
        if power.shape != np.shape(temperatures):
            raise ParameterError("power", f"the function returned shape {power.shape} for "
                                          f"temperatures of shape {np.shape(temperatures)}")
        return power

    def fourth_moment_input(self, dim, theta, a2, h2):
        """Assumed: the energy enters as independent Gaussian velocity kicks (a white
        noise of species-dependent strength), so the fourth moment gains
        (d+2) theta_i h2_i, as for :class:`WhiteNoise`.  A forcing that acts otherwise
        (a drag, a vibrating wall) feeds <v^4> differently; the Sonine closures are
        then an approximation of this assumption [velocity^4/time]."""
        return WhiteNoise.fourth_moment_input(self, dim, theta, a2, h2)

    def sixth_moment_input(self, dim, theta, a2, a3, h2):
        """The same assumption (independent Gaussian kicks): the white noise's
        (3/4) (d+2) (d+4) theta_i^2 (1 + a2_i) h2_i [velocity^6/time]."""
        return WhiteNoise.sixth_moment_input(self, dim, theta, a2, a3, h2)


def _one_based(options: dict, key: str) -> dict:
    """Options with the species number ``key`` (1-based, as the command line and the
    sweep specs give it) turned into the 0-based index the class takes."""
    out = dict(options)
    if key is not None and key in out:
        number = out[key]
        if (not isinstance(number, (int, np.integer)) or isinstance(number, bool)
                or number < 1):
            raise ParameterError(key, f"must be a species number >= 1, got {number!r}")
        out[key] = int(number) - 1
    return out


#: every heating of the library, by its name: the one registry every list derives from
HEATINGS: dict[str, type[Heating]] = {cls.name: cls for cls in (
    WhiteNoise, FreeCooling, GaussianThermostat, ElasticBath, Tracer, EnergyInput)}


def not_a_heating(value, engine: str | None = None, supported=()) -> ParameterError:
    """The one error for a ``heating`` argument that is not a heating object, or (with
    ``engine``) not one of the ``supported`` names of that engine: a heating's name
    given as text is told to give the object instead."""
    if isinstance(value, str) and value in HEATINGS:
        return ParameterError("heating", f"give a heating object, not its name: "
                                         f"{HEATINGS[value].__name__}(...) or "
                                         f"heating_from_name({value!r}, ...)")
    if engine is not None and isinstance(value, Heating):
        return ParameterError("heating", f"{engine} supports {', '.join(supported)} or None, "
                                         f"not {value.name!r}")
    return ParameterError("heating", f"give a heating object "
                                     f"({', '.join(c.__name__ for c in HEATINGS.values())}), "
                                     f"got {_short(value)}")


def heating_from_name(name: str, **options) -> Heating:
    """Build a heating from its name (``white-noise``, ...) and its options as the
    command line and the sweep specs name them (``noise``, ``temperature``, ``bath``,
    ``tracer``, ``power``; species numbered from 1).  The one builder from a name."""
    try:
        cls = HEATINGS[name]
    except (KeyError, TypeError):
        raise ParameterError(
            "heating", f"unknown mechanism {name!r}; choose one of {', '.join(HEATINGS)}"
        ) from None
    return cls.from_options(**options)


def option_names() -> tuple[str, ...]:
    """Every option of every heating, in the order of :data:`HEATINGS`."""
    return tuple(dict.fromkeys(opt for cls in HEATINGS.values() for opt in cls.options))


def dsmc_heatings() -> tuple[str, ...]:
    """Names of the heatings the DSMC engine simulates (besides None)."""
    return tuple(name for name, cls in HEATINGS.items() if cls.dsmc)


def md_heatings() -> tuple[str, ...]:
    """Names of the heatings the EDMD engine simulates (besides None)."""
    return tuple(name for name, cls in HEATINGS.items() if cls.md)
