"""The mixture: species, their mechanical properties and the pair correlations.

Units are the user's own, consistently: masses m_i [mass], diameters sigma_i
[length], number densities n_i [length^-d], temperatures in energy units
(k_B = 1).  Every array field has the species on its last axis (the
restitution matrix on its last two) and may carry leading *batch* axes, so
that one :class:`Mixture` can describe many parameter points at once; the
theory solvers broadcast over them.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from decimal import Decimal
from dataclasses import dataclass, field

import numpy as np

from granmix import _correlation
from granmix.errors import ParameterError, _short
from granmix._labels import renamed_keywords, warn_renamed

__all__ = ["Mixture", "ParameterError", "restitution_matrix", "sphere_volume",
           "close_packing", "real_array", "real_number"]


def _refuse_leaf(name: str, leaf) -> None:
    """Refuse a value that numpy would turn into a float by a guess: a bool (True
    read as 1), text ("2", b"2"), a complex number (its imaginary part dropped) or
    an object that is no number."""
    if isinstance(leaf, (bool, np.bool_)):
        raise ParameterError(name, f"{leaf!r} is a truth value, not a number")
    if isinstance(leaf, (str, bytes)):
        raise ParameterError(name, f"{leaf!r} is text, not a number; convert it first")
    if isinstance(leaf, np.ndarray):
        _refuse_dtype(name, leaf)
        if leaf.dtype.kind == "O":
            for item in leaf.ravel():
                _refuse_leaf(name, item)
        return
    if leaf is None or isinstance(leaf, (numbers.Real, Decimal)):
        return  # None reads as NaN, which the range checks refuse by name
    if isinstance(leaf, numbers.Complex):
        raise ParameterError(name, f"{leaf!r} is complex; give a real number")
    raise ParameterError(name, f"{type(leaf).__name__} {_short(leaf)} is not a number")


def _refuse_dtype(name: str, arr: np.ndarray) -> None:
    kind = arr.dtype.kind
    if kind == "b":
        raise ParameterError(name, "truth values (True/False) are not numbers")
    if kind == "c":
        raise ParameterError(name, "complex values; give real numbers")
    if kind in "USV":
        raise ParameterError(name, "text, not numbers; convert it first")
    if kind in "mM":
        raise ParameterError(name, "dates or times, not numbers")
    if isinstance(arr, np.ma.MaskedArray) and np.ma.is_masked(arr):
        raise ParameterError(name, "a masked array with masked values; fill them first")


def real_array(name: str, value) -> np.ndarray:
    """``value`` as an array of floats, or :class:`ParameterError` for ``name``.

    The one conversion of every number a mixture or a heating takes: Python and
    numpy numbers, 0-d arrays, :class:`~fractions.Fraction`, :class:`~decimal.Decimal`
    and nested lists of them are read as floats; bools, text, complex numbers,
    masked values, ragged lists, objects that are no numbers and integers beyond
    the float range are refused by name (numpy would read True as 1, "2" as 2
    and drop an imaginary part).  None reads as NaN, for the range checks to refuse.
    """
    if isinstance(value, np.ndarray):
        _refuse_dtype(name, value)
        if value.dtype.kind != "O":
            return np.asarray(value, dtype=float)
    stack = [value]
    while stack:  # every leaf of nested lists and tuples, without recursion
        item = stack.pop()
        if isinstance(item, (list, tuple)):
            stack.extend(item)
        else:
            _refuse_leaf(name, item)
    try:
        return np.asarray(value, dtype=float)
    except OverflowError:
        raise ParameterError(name, "an integer beyond the floating-point range") from None
    except (TypeError, ValueError) as exc:
        text = str(exc).split(".")[0].split("\n")[0]
        raise ParameterError(name, f"not an array of numbers ({text})") from None


def real_number(name: str, value):
    """One real number (see :func:`real_array`); a Python float, or an int that a float
    holds exactly, is returned as given, any other number as a float."""
    if isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool)
                                    and abs(value) <= 2**53):
        return value
    arr = real_array(name, value)
    if arr.ndim != 0:
        raise ParameterError(name, f"give one number, got an array of shape {arr.shape}")
    return float(arr)


#: the largest space dimension a mixture may have: beyond it d is no longer a
#: float of its own (d/2 + 1 in the Gamma functions), and far before it a
#: ball's volume and the steady temperatures leave the float range
MAX_DIM = 10**6


def _check_dim(dim) -> None:
    """``dim``: an integer from 1 to :data:`MAX_DIM` (one ParameterError line)."""
    if not isinstance(dim, (int, np.integer)) or isinstance(dim, bool) or dim < 1:
        raise ParameterError("dim", f"must be an integer >= 1, got {_short(dim)}")
    if dim > MAX_DIM:
        raise ParameterError("dim", f"at most {MAX_DIM} (the space dimension), got "
                                    f"{_short(dim)}")


def sphere_volume(dim: int) -> float:
    """Volume of the unit-diameter ball in ``dim`` dimensions, pi^(d/2)/Gamma(d/2+1)/2^d."""
    # through logarithms: Gamma(d/2 + 1) overflows a float beyond d = 340
    return math.exp(0.5 * dim * math.log(math.pi) - math.lgamma(dim / 2 + 1)
                    - dim * math.log(2.0))


def close_packing(dim: int) -> float:
    """Densest packing fraction of equal balls in ``dim`` dimensions.

    1 in 1D, pi/(2 sqrt 3) (hexagonal) in 2D, pi/(3 sqrt 2) (fcc) in 3D; above
    3D the lattice bound of the checkerboard D_d lattice is used.  A packing
    fraction at or above this value is refused.
    """
    if dim == 1:
        return 1.0
    if dim == 2:
        return math.pi / (2.0 * math.sqrt(3.0))
    if dim == 3:
        return math.pi / (3.0 * math.sqrt(2.0))
    # D_d lattice: packing radius 1/sqrt(2), covolume 2
    return math.exp(0.5 * dim * math.log(math.pi) - math.lgamma(dim / 2 + 1)
                    - 0.5 * dim * math.log(2.0) - math.log(2.0))


def restitution_matrix(value, n_species: int) -> np.ndarray:
    """Build the symmetric restitution matrix alpha_ij.

    ``value`` may be a scalar (all pairs), an array of scalars (one per batch
    point, any shape whose last axis is not ``n_species``), an (..., N, N)
    array, or a mapping of 1-based pair labels to values covering every pair,
    e.g. ``{"11": 0.7, "22": 0.9, "12": 0.8}`` ("21" is the same pair as "12";
    giving both with different values is refused).  A mapping may give
    ``"*"``: the value of every pair it does not name.  A pair left without a
    value, a square matrix of another size and a malformed label are refused
    (:class:`ParameterError` for ``alpha``).
    """
    if isinstance(value, Mapping):
        default = value.get("*")
        mat = np.full((n_species, n_species),
                      np.nan if default is None else real_number("alpha", default))
        seen: dict[tuple, tuple] = {}
        for key, val in value.items():
            label = str(key).strip()
            if label == "*":
                continue
            if len(label) != 2 or not label.isdigit():
                raise ParameterError(
                    "alpha", f"pair label {label!r} must be two species digits like '12'")
            i, j = int(label[0]) - 1, int(label[1]) - 1
            if not (0 <= i < n_species and 0 <= j < n_species):
                raise ParameterError(
                    "alpha", f"pair {label!r} names a species outside 1..{n_species}")
            pair = (min(i, j), max(i, j))
            val = real_number("alpha", val)
            if np.isnan(val):
                raise ParameterError("alpha", f"pair {label!r}: NaN is not a value")
            if pair in seen and seen[pair][1] != float(val):
                raise ParameterError(
                    "alpha", f"pair {seen[pair][0]!r} = {seen[pair][1]:g} and {label!r} = "
                             f"{float(val):g} give the same pair two values")
            seen[pair] = (label, float(val))
            mat[i, j] = mat[j, i] = float(val)
        missing = [f"{i + 1}{j + 1}" for i in range(n_species) for j in range(i, n_species)
                   if np.isnan(mat[i, j])]
        if missing:
            raise ParameterError(
                "alpha", f"no value for the pair(s) {', '.join(missing)} of {n_species} "
                         "species; give every pair, or one value for all pairs first "
                         "(e.g. 0.9 12=0.8)")
        return mat
    arr = real_array("alpha", value)
    if arr.ndim >= 2 and arr.shape[-2:] == (n_species, n_species):
        return arr
    if arr.ndim >= 2 and arr.shape[-2:] == (1, 1):
        return np.broadcast_to(arr, arr.shape[:-2] + (n_species, n_species)).copy()
    if arr.ndim >= 2 and arr.shape[-1] == arr.shape[-2]:
        raise ParameterError(
            "alpha", f"a {arr.shape[-2]}x{arr.shape[-1]} matrix for {n_species} species; "
                     f"give an {n_species}x{n_species} matrix (for a batch of one value per "
                     "point, give shape (..., 1, 1))")
    if arr.ndim == 0 or arr.shape[-1] != n_species:
        return np.broadcast_to(arr[..., None, None], arr.shape + (n_species, n_species)).copy()
    raise ParameterError(
        "alpha", f"expected a scalar or an {n_species}x{n_species} matrix, got shape {arr.shape}")


def _pair_matrix(alpha11, alpha22, alpha12) -> np.ndarray:
    """(..., 2, 2) restitution matrix of a binary mixture from its three (broadcastable)
    coefficients."""
    try:
        a11, a22, a12 = np.broadcast_arrays(*(real_array(name, a) for name, a in
                                              (("alpha11", alpha11), ("alpha22", alpha22),
                                               ("alpha12", alpha12))))
    except ParameterError:
        raise
    except (TypeError, ValueError) as exc:
        raise ParameterError("alpha", f"alpha11, alpha22, alpha12: {exc}") from None
    return np.stack([np.stack([a11, a12], axis=-1), np.stack([a12, a22], axis=-1)], axis=-2)


def _species_array(name: str, value, n_species: int | None = None) -> np.ndarray:
    arr = real_array(name, value)
    if arr.ndim == 0:
        raise ParameterError(name, "give one value per species")
    if arr.shape[-1] == 0:
        raise ParameterError(name, "give at least one species")
    if n_species is not None and arr.shape[-1] != n_species:
        raise ParameterError(
            name, f"expected {n_species} values (one per species), got {arr.shape[-1]}")
    return arr


@dataclass(frozen=True)
class Mixture:
    """A homogeneous mixture of N species of smooth inelastic hard spheres.

    Use :meth:`create` (any input forms, packing fraction) rather than the raw
    constructor.  The packing fraction is
    phi = sum_i n_i v_d sigma_i^d with v_d the unit-diameter ball volume.

    Parameters
    ----------
    mass : (..., N) masses m_i > 0.
    diameter : (..., N) diameters sigma_i > 0.
    number_density : (..., N) number densities n_i >= 0 (absolute, [length^-d]).
        A zero number density is allowed (a tracer species) as long as one species
        has a positive one.
    restitution : (..., N, N) symmetric restitution coefficients alpha_ij in [0, 1].
    dim : space dimension, 1 <= d <= ``MAX_DIM`` = 10^6.
    correlation : pair correlation at contact chi_ij: ``"boltzmann"`` (all 1,
        the dilute limit), ``"bmcsl"`` (3D), ``"jenkins-mancini"`` (2D), or an
        explicit (..., N, N) symmetric matrix.
    """

    mass: np.ndarray
    diameter: np.ndarray
    number_density: np.ndarray
    restitution: np.ndarray
    dim: int = 3
    correlation: str | np.ndarray = "boltzmann"
    _chi: np.ndarray = field(default=None, repr=False, compare=False)
    #: names and coordinates of the batch axes where the inputs were xarray
    #: DataArrays (:func:`granmix._labels.align_inputs`), else None
    labels: tuple | None = field(default=None, repr=False, compare=False)

    # ------------------------------------------------------------------ build
    @classmethod
    @renamed_keywords(density="number_density")
    def create(cls, mass, diameter=None, number_density=None, restitution=1.0, *, dim=3,
               correlation="boltzmann", packing=None) -> Mixture:
        """Build and validate a mixture.

        ``diameter`` and ``number_density`` default to 1 for every species.  With
        ``packing`` given, ``number_density`` only fixes the composition (number
        fractions) and the absolute densities follow from the packing fraction.
        Inputs may be :class:`xarray.DataArray` (per-species ones with a
        ``species`` dimension, the restitution matrix with ``species`` and
        ``partner``): they are broadcast by dimension name and the results'
        ``to_xarray()`` keep their dimensions and coordinates.
        """
        from granmix._labels import _is_labelled, align_inputs

        if not _is_labelled(mass):
            mass = real_array("mass", mass)
        if "species" in getattr(mass, "dims", ()):
            n = mass.sizes["species"]
        else:
            n = np.shape(mass)[-1] if np.ndim(mass) else 1
        given, labels = align_inputs({"mass": mass, "diameter": diameter,
                                      "number_density": number_density,
                                      "restitution": restitution, "packing": packing}, n)
        mass, diameter = given["mass"], given["diameter"]
        density = given["number_density"]
        restitution, packing = given["restitution"], given["packing"]
        mass = _species_array("mass", mass)
        n = mass.shape[-1]
        diameter = _species_array("diameter", np.ones(n) if diameter is None else diameter, n)
        density = _species_array("number_density",
                                 np.ones(n) if density is None else density, n)
        _check_dim(dim)
        dim = int(dim)
        _check_pair_memory(n, mass, diameter, density)
        alpha = restitution_matrix(restitution, n)
        _check_batch_shapes(mass=mass.shape[:-1], diameter=diameter.shape[:-1],
                            number_density=density.shape[:-1], alpha=alpha.shape[:-2])
        if packing is not None:
            packing = real_array("packing", packing)
            _check_batch_shapes(mass=mass.shape[:-1], diameter=diameter.shape[:-1],
                                number_density=density.shape[:-1], alpha=alpha.shape[:-2],
                                packing=packing.shape)
            if np.any(~np.isfinite(packing)) or np.any(packing <= 0):
                raise ParameterError("packing",
                                     f"must be a finite number > 0, got {_show(packing)}")
            if np.any(density < 0) or np.any(np.max(density, axis=-1) <= 0):
                raise ParameterError("number_density",
                                     "number fractions must be >= 0 with a positive sum")
            with np.errstate(all="ignore"):
                unit = np.sum(density * sphere_volume(dim) * diameter**dim, axis=-1)
                scaled = density * (packing / unit)[..., None]
            # in many dimensions the ball's volume (or sigma^d) leaves the float range
            if np.any(~np.isfinite(scaled)) or np.any((scaled == 0) & (density > 0)):
                raise ParameterError(
                    "packing", f"sets number densities out of floating-point range in "
                               f"d = {dim} (a unit ball's volume there is "
                               f"{sphere_volume(dim):.3g}); give the number densities")
            density = scaled
        return cls(mass=mass, diameter=diameter, number_density=density, restitution=alpha,
                   dim=dim, correlation=correlation, labels=labels)

    @classmethod
    @renamed_keywords(size_ratio="diameter_ratio", density_ratio="number_density_ratio")
    def binary(cls, mass_ratio=1.0, diameter_ratio=1.0, number_density_ratio=1.0,
               restitution=1.0, *, alpha11=None, alpha22=None, alpha12=None, dim=3,
               correlation="boltzmann", packing=None) -> Mixture:
        """Binary mixture with m1 = sigma1 = n1 = 1 and m2/m1, sigma2/sigma1, n2/n1 given.

        Ratios may be arrays (they broadcast into batch axes) or
        :class:`xarray.DataArray`, broadcast by dimension name, whose
        dimensions and coordinates the results' ``to_xarray()`` keep.
        ``restitution`` is a scalar or an array of them (every pair), an (..., 2, 2)
        matrix or a mapping of pair labels (:func:`restitution_matrix`); or give the
        three coefficients ``alpha11``, ``alpha22``, ``alpha12`` (scalars or arrays,
        broadcast into batch axes), each of them left out then taking ``restitution``.
        """
        from granmix._labels import align_inputs

        if alpha11 is not None or alpha22 is not None or alpha12 is not None:
            restitution = _pair_matrix(*(restitution if a is None else a
                                         for a in (alpha11, alpha22, alpha12)))

        given, labels = align_inputs({"mass_ratio": mass_ratio,
                                      "diameter_ratio": diameter_ratio,
                                      "number_density_ratio": number_density_ratio,
                                      "restitution": restitution, "packing": packing}, 2)
        mass_ratio, diameter_ratio = given["mass_ratio"], given["diameter_ratio"]
        density_ratio, restitution = given["number_density_ratio"], given["restitution"]
        packing = given["packing"]
        ratios = {"mass_ratio": mass_ratio, "diameter_ratio": diameter_ratio,
                  "number_density_ratio": density_ratio}
        try:
            mr, sr, dr = np.broadcast_arrays(*(real_array(k, x) for k, x in ratios.items()))
        except ValueError as exc:
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError("mass_ratio", "mass_ratio, diameter_ratio and "
                                 "number_density_ratio do not broadcast together") from None
        one = np.ones_like(mr)
        mass = np.stack([one, mr], axis=-1)
        diameter = np.stack([one, sr], axis=-1)
        density = np.stack([one, dr], axis=-1)
        alpha = restitution_matrix(restitution, 2)
        mixture = cls.create(mass, diameter, density, alpha, dim=dim,
                             correlation=correlation, packing=packing)
        return mixture if labels is None else dataclasses.replace(mixture, labels=labels)

    def __post_init__(self):
        for name, param in (("mass", "mass"), ("diameter", "diameter"),
                            ("number_density", "number_density"), ("restitution", "alpha")):
            arr = real_array(param, getattr(self, name))
            if arr.ndim < (2 if name == "restitution" else 1):
                raise ParameterError(param, "give one value per species" if param != "alpha"
                                     else "give an NxN matrix")
            object.__setattr__(self, name, arr)
        n = self.mass.shape[-1]
        if n == 0:
            raise ParameterError("mass", "give at least one species")
        for name in ("diameter", "number_density"):
            if getattr(self, name).shape[-1] != n:
                raise ParameterError(name, f"expected {n} values (one per species), got "
                                           f"{getattr(self, name).shape[-1]}")
        if self.restitution.shape[-2:] != (n, n):
            raise ParameterError("alpha", f"must be an {n}x{n} matrix")
        _check_batch_shapes(mass=self.mass.shape[:-1], diameter=self.diameter.shape[:-1],
                            number_density=self.number_density.shape[:-1],
                            alpha=self.restitution.shape[:-2])
        _check_dim(self.dim)
        if not _within(self.mass, 0, np.inf, low_open=True):
            raise ParameterError("mass", f"must be > 0 and finite, got {_show(self.mass)}")
        if not _within(self.diameter, 0, np.inf, low_open=True):
            raise ParameterError("diameter", f"must be > 0 and finite, got {_show(self.diameter)}")
        if not _within(self.number_density, 0, np.inf):
            raise ParameterError("number_density", f"must be >= 0 and finite, got "
                                                   f"{_show(self.number_density)}")
        if np.any(np.max(self.number_density, axis=-1) <= 0):
            raise ParameterError("number_density", "at least one species needs a positive one")
        a = self.restitution
        if not _within(a, 0, 1, high_open=False):
            raise ParameterError("alpha", "restitution coefficients must lie in [0, 1], "
                                          f"got {_show(a)}")
        if not all(np.all(np.abs(a[..., i, i + 1:] - a[..., i + 1:, i]) <= 1e-14)
                   for i in range(n - 1)):
            raise ParameterError("alpha", "the restitution matrix must be symmetric "
                                          "(alpha_ij = alpha_ji)")
        limit = close_packing(self.dim)
        model = self.correlation
        if isinstance(model, str):
            if model not in _correlation.MODELS:
                raise ParameterError(
                    "chi", f"unknown model {model!r}; choose one of "
                           f"{', '.join(_correlation.MODELS)}")
            if model != "boltzmann" and np.any((phi := self.packing) >= limit):
                raise ParameterError(
                    "packing", f"{_show(phi)} is at or past close packing {_show(limit)} in "
                               f"{self.dim}D (the densities and diameters set it unless a "
                               "packing fraction is given)")
            chi = _correlation.MODELS[model](self)
        else:
            chi = real_array("chi", model)
            if chi.shape[-2:] != (n, n):
                raise ParameterError("chi", f"an explicit matrix must be {n}x{n}")
            if np.any(~np.isfinite(chi)) or np.any(chi <= 0):
                raise ParameterError("chi", "pair correlations must be > 0 and finite")
            if not np.allclose(chi, np.swapaxes(chi, -1, -2), rtol=1e-12, atol=0):
                raise ParameterError("chi", "the matrix must be symmetric")
            _check_batch_shapes(mass=self.mass.shape[:-1], alpha=a.shape[:-2],
                                chi=chi.shape[:-2])
            object.__setattr__(self, "correlation", chi)
        object.__setattr__(self, "_chi", np.asarray(chi, dtype=float))

    # ------------------------------------------------------------- properties
    @property
    def n_species(self) -> int:
        return self.mass.shape[-1]

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Shape of the leading parameter axes (``()`` for a single point)."""
        return np.broadcast_shapes(self.mass.shape[:-1], self.diameter.shape[:-1],
                                   self.number_density.shape[:-1], self.restitution.shape[:-2],
                                   self._chi.shape[:-2])

    @property
    def density(self) -> np.ndarray:
        """Deprecated: :attr:`number_density` (the former name, kept for one release)."""
        warn_renamed("Mixture.density", "Mixture.number_density", stacklevel=3)
        return self.number_density

    @property
    def packing(self) -> np.ndarray:
        """Packing (volume or area) fraction phi = sum_i n_i v_d sigma_i^d (inf where it
        overflows: far past close packing)."""
        with np.errstate(over="ignore"):
            return np.sum(self.number_density * sphere_volume(self.dim) * self.diameter**self.dim,
                          axis=-1)

    @property
    def number_fraction(self) -> np.ndarray:
        """x_i = n_i / sum_j n_j."""
        n = self.number_density
        with np.errstate(over="ignore"):
            total = np.sum(n, axis=-1, keepdims=True)
        if not np.all(np.isfinite(total)):
            # densities near the float maximum sum past it: over the largest one first
            n = n / np.max(n, axis=-1, keepdims=True)
            total = np.sum(n, axis=-1, keepdims=True)
        return n / total

    @property
    def pair_diameter(self) -> np.ndarray:
        """sigma_ij = (sigma_i + sigma_j)/2, shape (..., N, N)."""
        # halves first: the sum of two diameters near the float maximum overflows
        return 0.5 * self.diameter[..., :, None] + 0.5 * self.diameter[..., None, :]

    @property
    def pair_correlation(self) -> np.ndarray:
        """chi_ij, the pair correlation at contact, shape (..., N, N)."""
        return self._chi

    def replace(self, **changes) -> Mixture:
        """A copy with some fields changed (validated again)."""
        fields = [f.name for f in dataclasses.fields(self) if not f.name.startswith("_")]
        for key in changes:
            if key not in fields:
                raise ParameterError(key, f"not a field of Mixture ({', '.join(fields)})")
        if "correlation" not in changes and not isinstance(self.correlation, str):
            changes["correlation"] = self.correlation
        return dataclasses.replace(self, _chi=None, **changes)

    def point(self, index) -> Mixture:
        """The single-point mixture at batch ``index``."""
        shape = self.batch_shape
        n = self.n_species
        try:
            picked = np.broadcast_to(np.empty(()), shape)[index]
        except (IndexError, TypeError, ValueError):
            raise ParameterError("index", f"{_short(index)} is no point of the batch of shape "
                                          f"{shape}") from None
        if np.shape(picked) != ():
            raise ParameterError("index", f"{_short(index)} names {np.size(picked)} points of "
                                          f"the batch of shape {shape}, not one")

        def take(arr, extra):
            return np.broadcast_to(arr, shape + arr.shape[arr.ndim - extra:])[index]

        chi = self.correlation if isinstance(self.correlation, str) else take(self._chi, 2)
        return Mixture(mass=take(self.mass, 1), diameter=take(self.diameter, 1),
                       number_density=take(self.number_density, 1),
                       restitution=take(self.restitution, 2).reshape(n, n), dim=self.dim,
                       correlation=chi)

    def to_dict(self) -> dict:
        """Plain JSON-ready description (single point or nested lists)."""
        out = {
            "dim": self.dim,
            "mass": self.mass.tolist(),
            "diameter": self.diameter.tolist(),
            "number_density": self.number_density.tolist(),
            "alpha": self.restitution.tolist(),
            "chi_model": self.correlation if isinstance(self.correlation, str) else "explicit",
            "chi": self._chi.tolist(),
            "packing": self.packing.tolist(),
        }
        return out


#: (N, N) arrays per point that building a mixture and solving its theory hold at once
#: (alpha, chi, sigma_ij and the solver's pair terms), for the memory check
PAIR_ARRAYS = 16


def _check_pair_memory(n, *species_arrays) -> None:
    """Refuse, before allocating them, pair matrices that cannot fit in memory (a
    mixture of very many species, or a batch of very many points)."""
    from granmix._procs import check_fits

    points = max(int(np.prod(np.shape(a)[:-1], dtype=float)) for a in species_arrays)
    check_fits(8.0 * PAIR_ARRAYS * n * n * points, "mass",
               f"{n} species ({n}x{n} pair matrices) at {points} point(s)")


def _check_batch_shapes(**shapes) -> None:
    """Refuse batch axes that do not broadcast together, naming the parameter."""
    common = ()
    first = None
    for name, shape in shapes.items():
        try:
            common = np.broadcast_shapes(common, shape)
        except ValueError:
            raise ParameterError(
                name, f"batch shape {shape} does not broadcast with {first[0]}'s "
                      f"{first[1]} (batch axes of every parameter must match or be 1)") from None
        if first is None or len(shape) > len(first[1]):
            first = (name, shape)


def _within(x, low, high, *, low_open=False, high_open=True) -> bool:
    """Whether every value of ``x`` lies between ``low`` and ``high`` (NaN never does), by
    its minimum and maximum: no temporaries of its size."""
    if x.size == 0:
        return True
    lo, hi = np.min(x), np.max(x)
    return bool((lo > low if low_open else lo >= low) and (hi < high if high_open else hi <= high))


def _show(arr) -> str:
    arr = np.asarray(arr)
    if arr.size == 1:
        return f"{arr.item():.6g}"
    if arr.size <= 6:
        return np.array2string(arr.ravel(), precision=6, separator=", ")
    return f"array of shape {arr.shape} (min {arr.min():.6g}, max {arr.max():.6g})"
