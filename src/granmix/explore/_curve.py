"""The plotted curve: the theory along one axis through the current point.

:func:`compute_curve` varies one parameter of the current point (alpha, one
pair's alpha_ij, m2/m1, sigma2/sigma1, the number fraction x1 or the packing
fraction), builds one batch :class:`~granmix.mixture.Mixture` of all the
points and solves it in a single call of :func:`granmix.theory.steady_state`,
the same solver as ``granmix ratio``.  The current point itself is solved
alone, exactly as ``granmix ratio`` solves it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from granmix.explore._state import AXES, PAIR_AXIS, FieldError, Point
from granmix.mixture import Mixture, close_packing, sphere_volume
from granmix.theory import steady_state

__all__ = ["Curve", "compute_curve", "along_axis", "DEFAULT_POINTS", "axis_value", "axis_label"]

#: points of a curve
DEFAULT_POINTS = 201


@dataclass(frozen=True)
class Curve:
    """A curve and its current point (plain lists, ready for JSON; NaN where no steady state).

    Attributes
    ----------
    x : (P,) abscissae.
    series : names of the plotted quantities ("T1/T2", or "T1/T", "T2/T", ...).
    y : (S, P) values, one row per series.
    point_x : abscissa of the current point.
    point_y : (S,) the series at the current point.
    temperature_ratio : gamma = T1/T2 at the current point [dimensionless].
    temperatures : (N,) T_i at the current point [energy].
    success, message : whether the current point has a unique steady state, and why not.
    curve_failures : points of the curve without a steady state.
    log_x : whether the axis is logarithmic.
    xlabel, ylabel : axis labels.
    solve_seconds : wall time of the theory: the batch built and both solves [s].
    """

    x: list
    series: list
    y: list
    point_x: float
    point_y: list
    temperature_ratio: float
    temperatures: list
    success: bool
    message: str
    curve_failures: int
    log_x: bool
    xlabel: str
    ylabel: str
    solve_seconds: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def axis_label(axis: str) -> str:
    match = PAIR_AXIS.match(axis)
    return f"restitution alpha_{match.group(1)}{match.group(2)}" if match else AXES[axis]


def axis_value(point: Point) -> float:
    """The current point's value of the plotted parameter."""
    mix = point.mixture
    axis = point.axis
    match = PAIR_AXIS.match(axis)
    if match:
        return float(mix.restitution[int(match.group(1)) - 1, int(match.group(2)) - 1])
    if axis == "alpha":
        return float(mix.restitution[0, 0])
    if axis == "mass-ratio":
        return float(mix.mass[1] / mix.mass[0])
    if axis == "diameter-ratio":
        return float(mix.diameter[1] / mix.diameter[0])
    if axis == "number-fraction":
        return float(mix.number_fraction[0])
    return float(mix.packing)


def _domain(point: Point):
    """(lowest, highest, open at the low end, open at the high end, log) of the axis."""
    axis = point.axis
    if axis == "alpha" or PAIR_AXIS.match(axis):
        return 0.0, 1.0, False, False, False
    if axis in ("mass-ratio", "diameter-ratio"):
        return 0.0, np.inf, True, True, True
    if axis == "number-fraction":
        return 0.0, 1.0, False, False, False
    top = close_packing(point.mixture.dim) if point.mixture.correlation != "boltzmann" else np.inf
    return 0.0, top, True, True, False


def _range(point: Point, x0: float):
    low, high, open_low, open_high, log = _domain(point)
    axis = point.axis
    if axis in ("mass-ratio", "diameter-ratio"):
        default = (min(0.1, x0 / 2), max(10.0, 2 * x0))
    elif axis == "number-fraction":
        default = (min(0.005, x0), max(0.995, x0))
    elif axis == "packing":
        cp = close_packing(point.mixture.dim)
        default = (min(0.005 * cp, x0), max(0.9 * cp, x0) if high == np.inf else 0.95 * high)
    else:
        default = (0.0, 1.0)
    if not (low < x0 < high or (x0 == low and not open_low) or (x0 == high and not open_high)):
        # the point itself (a mass ratio 1e-308/1e308 underflows to 0): no default range
        field = {"mass-ratio": "mass", "diameter-ratio": "diameter"}.get(axis, "x")
        raise FieldError(field, f"{field}: the point's {axis} {x0:g} leaves the axis' range; "
                                "choose values whose ratio a float holds")
    given = point.xrange
    lo = default[0] if given[0] is None else given[0]
    hi = default[1] if given[1] is None else given[1]
    for name, value in (("xmin", lo), ("xmax", hi)):
        below = value < low or (open_low and value <= low)
        above = value > high or (open_high and value >= high)
        if below or above:
            span = f"{'(' if open_low else '['}{low:g}, {high:.4g}{')' if open_high else ']'}"
            raise FieldError(name, f"{name}: {value:g} is outside the axis' range {span}")
    if not lo < hi:
        raise FieldError("xmax", f"xmax: must be larger than xmin ({lo:g}), got {hi:g}")
    return lo, hi, log


def _batch(point: Point, x: np.ndarray) -> tuple[Mixture, np.ndarray]:
    """The batch mixture along ``x`` and the mask of its valid points."""
    mix = point.mixture
    p, n = x.size, mix.n_species
    mass = np.broadcast_to(mix.mass, (p, n)).copy()
    diameter = np.broadcast_to(mix.diameter, (p, n)).copy()
    density = np.broadcast_to(mix.number_density, (p, n)).copy()
    alpha = np.broadcast_to(mix.restitution, (p, n, n)).copy()
    packing = float(mix.packing) if point.state.packing else None
    axis = point.axis
    match = PAIR_AXIS.match(axis)
    if match:
        i, j = int(match.group(1)) - 1, int(match.group(2)) - 1
        alpha[:, i, j] = alpha[:, j, i] = x
    elif axis == "alpha":
        alpha[:] = x[:, None, None]
    elif axis == "mass-ratio":
        mass[:, 1] = x * mix.mass[0]
    elif axis == "diameter-ratio":
        diameter[:, 1] = x * mix.diameter[0]
    elif axis == "number-fraction":
        total = float(np.sum(mix.number_density))
        others = np.array(mix.number_density[1:], dtype=float)
        share = others / others.sum() if others.sum() > 0 else np.full(n - 1, 1.0 / (n - 1))
        density[:, 0] = x * total
        density[:, 1:] = (1.0 - x)[:, None] * total * share
    else:
        packing = x
    valid = np.ones(p, dtype=bool)
    if mix.correlation != "boltzmann":
        if packing is None:
            phi = np.sum(density * sphere_volume(mix.dim) * diameter**mix.dim, axis=-1)
        else:
            phi = np.broadcast_to(packing, (p,))
        valid = phi < close_packing(mix.dim)
        if not valid.all():  # leave those points out of the solve: the base point stands in
            mass[~valid], diameter[~valid], alpha[~valid] = mix.mass, mix.diameter, mix.restitution
            density[~valid] = mix.number_density
            if packing is not None:
                packing = np.where(valid, phi, float(mix.packing))
    batch = Mixture.create(mass, diameter, density, alpha, dim=mix.dim,
                           correlation=mix.correlation, packing=packing)
    return batch, valid


def _quantities(point: Point, temperatures, mixture_temperature, ratio):
    """(names, values with the series on the first axis) of the plotted quantity."""
    T = np.asarray(temperatures, dtype=float)
    if point.quantity == "each":
        with np.errstate(invalid="ignore", divide="ignore"):
            values = T / np.asarray(mixture_temperature)[..., None]
        names = [f"T{i + 1}/T" for i in range(T.shape[-1])]
        return names, np.moveaxis(values, -1, 0)
    i, j = point.pair
    if (i, j) == (0, 1):
        values = np.asarray(ratio, dtype=float)
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            values = T[..., i] / T[..., j]
    return [f"T{i + 1}/T{j + 1}"], values[None]


def along_axis(point: Point, points: int = DEFAULT_POINTS):
    """The curve's abscissae and batch mixture: ``(x, mixture, valid, log)``.

    ``valid`` marks the points that the mixture describes (the others, past
    close packing, hold the current point's values); ``log`` whether the
    axis is logarithmic.
    """
    lo, hi, log = _range(point, axis_value(point))
    x = np.geomspace(lo, hi, points) if log else np.linspace(lo, hi, points)
    batch, valid = _batch(point, x)
    return x, batch, valid, log


def compute_curve(point: Point, points: int = DEFAULT_POINTS) -> Curve:
    """The theory along the point's axis (``points`` values) and at the point itself."""
    x0 = axis_value(point)
    start = time.perf_counter()
    here = steady_state(point.mixture, point.heating, **point.solver_options)
    x, batch, valid, log = along_axis(point, points)
    along = steady_state(batch, point.heating, **point.solver_options)
    elapsed = time.perf_counter() - start
    names, y = _quantities(point, along.temperatures, along.mixture_temperature,
                           along.temperature_ratio)
    ok = np.asarray(along.success, dtype=bool) & valid
    y = np.where(ok[None], y, np.nan)
    _, y0 = _quantities(point, here.temperatures, here.mixture_temperature,
                        here.temperature_ratio)
    y0 = np.where(here.success, y0, np.nan)
    ylabel = names[0] if len(names) == 1 else "T_i/T"
    return Curve(x=x.tolist(), series=names, y=y.tolist(), point_x=x0,
                 point_y=np.ravel(y0).tolist(),
                 temperature_ratio=float(here.temperature_ratio) if here.success else np.nan,
                 temperatures=np.asarray(here.temperatures, dtype=float).tolist(),
                 success=bool(here.success), message=str(here.message),
                 curve_failures=int(np.sum(~ok)), log_x=log, xlabel=axis_label(point.axis),
                 ylabel=ylabel, solve_seconds=elapsed)
