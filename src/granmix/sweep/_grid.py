"""The grid of a sweep: coordinates, mixtures and heatings of its points.

Points are numbered by their flat index in C order over the axes, in the
order the spec lists them.  :func:`point_inputs` turns a point's parameters
into plain data (lists and numbers) from which :func:`build_point` makes the
:class:`Mixture` and heating, in the parent process or on a remote worker.
Theory points are grouped by the parameters that cannot be batched (dim,
chi, the heating and its options, whether a packing fraction is given) and
each group is solved in one vectorised :func:`steady_state` call.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass

import numpy as np

from granmix.errors import ParameterError
from granmix.heating import HEATINGS, dsmc_heatings, heating_from_name, option_names
from granmix.mixture import Mixture

__all__ = ["Grid", "GridPoint", "point_inputs", "build_point", "same_value",
           "theory_shape_check", "SPECIES_KEY", "PAIR_KEY"]

#: parameters that split the theory into separately solved groups
_GROUP_KEYS = (("dim", "chi", "heating") + tuple(opt for opt in option_names() if opt != "power")
               + ("closure",))

#: per-species keys of a spec (``mass2``) and pair keys (``alpha12``), species from 1
SPECIES_KEY = re.compile(r"^(mass|diameter|number_density)([1-9][0-9]*)$")
PAIR_KEY = re.compile(r"^alpha([1-9])([1-9])$")


def point_inputs(params: dict, n_species: int) -> dict:
    """Plain description of one point from its spec parameters.

    Returns {"mass", "diameter", "number_density": lists, "alpha": N x N nested list,
    "dim", "chi", "packing" (or None), "heating": {"name", "options"}}, with
    the heating options named as in the spec (species numbered from 1), as
    :func:`granmix.heating.heating_from_name` takes them.
    """
    p = params
    arrays = _species_arrays(lambda key: np.array([p[key]]), list(p), p.get, 1, n_species)
    mass, diameter, density = (arrays[k][0].tolist() for k in ("mass", "diameter", "number_density"))
    alpha = arrays["alpha"][0]
    dim = int(p.get("dim", 3))
    name = p.get("heating", "white-noise")
    options = {}
    for opt in HEATINGS[name].options:  # those left out take the heating's defaults
        if opt == "power":
            options["power"] = [float(x) for x in p["power"]]
        elif opt in p:
            options[opt] = int(p[opt]) if opt == HEATINGS[name].species_option else float(p[opt])
    packing = p.get("packing")
    return {"mass": mass, "diameter": diameter, "number_density": density,
            "alpha": alpha.tolist(),
            "dim": dim, "chi": p.get("chi", "boltzmann"),
            "packing": None if packing is None else float(packing),
            "heating": {"name": name, "options": options}}


def _species_arrays(value, keys, lists, size: int, n: int) -> dict:
    """The species arrays of ``size`` points from their spec parameters: the one builder
    of :func:`point_inputs` (one point) and :meth:`Grid.arrays` (the whole grid).

    value(key) : the (size,) values of the scalar parameter ``key``; keys : the
    parameters given; lists(name) : the per-species list ``mass``, ``diameter`` or
    ``number_density`` (None: all 1).  Returns {"mass", "diameter", "number_density": (size, N),
    "alpha": (size, N, N), "packing": (size,) or None}.
    """
    def species(key):
        base = lists(key)
        base = np.asarray([1.0] * n if base is None else base, dtype=float)
        return np.array(np.broadcast_to(base, (size, n)))

    mass, diameter = species("mass"), species("diameter")
    density = species("number_density")
    dim = value("dim") if "dim" in keys else np.full(size, 3)
    if "diameter_ratio" in keys:
        diameter[:, 1] = diameter[:, 0] * value("diameter_ratio")
    if "number_density_ratio" in keys:
        density[:, 1] = density[:, 0] * value("number_density_ratio")
    if "mass_ratio" in keys:
        mass[:, 1] = mass[:, 0] * value("mass_ratio")
    alpha = np.empty((size, n, n))
    alpha[...] = (value("alpha") if "alpha" in keys else np.ones(size))[:, None, None]
    for key in keys:
        m = SPECIES_KEY.match(key)
        if m:
            {"mass": mass, "diameter": diameter, "number_density": density}[m.group(1)][
                :, int(m.group(2)) - 1] = value(key)
        m = PAIR_KEY.match(key)
        if m:
            i, j = int(m.group(1)) - 1, int(m.group(2)) - 1
            alpha[:, i, j] = alpha[:, j, i] = value(key)
    if "material_density_ratio" in keys:
        mass[:, 1] = (mass[:, 0] * value("material_density_ratio")
                      * (diameter[:, 1] / diameter[:, 0]) ** dim.astype(float))
    packing = value("packing").astype(float) if "packing" in keys else None
    return {"mass": mass, "diameter": diameter, "number_density": density, "alpha": alpha,
            "packing": packing}


def build_point(inputs: dict):
    """(Mixture, heating) of one point described by :func:`point_inputs`."""
    # "density": the key of records stored before the rename to number_density
    density = inputs["number_density"] if "number_density" in inputs else inputs["density"]
    mixture = Mixture.create(inputs["mass"], inputs["diameter"], density,
                             np.asarray(inputs["alpha"], dtype=float), dim=inputs["dim"],
                             correlation=inputs["chi"], packing=inputs["packing"])
    heating = inputs["heating"]
    return mixture, heating_from_name(heating["name"], **heating["options"])


@dataclass(frozen=True, eq=False)
class GridPoint:
    """A grid point as the run layer's tasks take it: its :func:`point_inputs`."""

    inputs: dict

    def mixture(self):
        return build_point(self.inputs)[0]

    def heating_object(self):
        heating = self.inputs["heating"]
        return heating_from_name(heating["name"], **heating["options"])

    def as_dict(self) -> dict:
        return {"sweep": self.inputs}


#: ParameterError prefix -> spec keys that may have set it (first present wins)
_BLAME = {
    "mass": ("mass_ratio", "material_density_ratio", "mass"),
    "diameter": ("diameter_ratio", "diameter"),
    "number_density": ("number_density_ratio", "number_density", "packing"),
    "packing": ("packing", "chi", "dim"),
    "alpha": ("alpha",),
    "chi": ("chi", "dim", "packing"),
    "dim": ("dim",),
    "heating": ("heating",),
    "bath": ("bath", "heating"),
    "tracer": ("tracer", "heating"),
    "power": ("power", "heating"),
    "noise": ("noise",),
    "temperature": ("temperature",),
    "method": ("method",),
}


class Grid:
    """The points of a :class:`SweepSpec`."""

    def __init__(self, spec):  # a SweepSpec (whose module imports this one)
        self.spec = spec
        self.n_species = spec.n_species

    @property
    def shape(self):
        return self.spec.shape

    def coords(self, index: int) -> dict:
        """{axis: value} of point ``index``."""
        where = np.unravel_index(int(index), self.shape) if self.shape else ()
        return {a.name: a.values[int(i)] for a, i in zip(self.spec.axes, where)}

    def params(self, index: int) -> dict:
        p = dict(self.spec.fixed)
        p.update(self.coords(index))
        return p

    def inputs(self, index: int) -> dict:
        return point_inputs(self.params(index), self.n_species)

    def point(self, index: int):
        """(Mixture, heating) of point ``index``."""
        return build_point(self.inputs(index))

    def dsmc_point(self, index: int) -> GridPoint:
        """Point ``index`` as a DSMC task takes it (the closure, theory only, left out)."""
        return GridPoint(self.inputs(index))

    def physical_indices(self, indices) -> np.ndarray:
        """``indices`` with the closure axis (if any) at its first value: the points whose
        DSMC run serves every closure."""
        indices = np.asarray(indices, dtype=np.int64)
        names = self.spec.dims
        if "closure" not in names or not len(indices):
            return indices
        where = list(np.unravel_index(indices, self.shape))
        where[names.index("closure")] = np.zeros_like(indices)
        return np.ravel_multi_index(where, self.shape).astype(np.int64)

    # -------------------------------------------------------------- theory
    def arrays(self, indices=None) -> dict:
        """The species arrays of the points ``indices`` (default: every point) at once.

        {"mass", "diameter", "number_density": (P, N), "alpha": (P, N, N), "packing":
        (P,) or None}, computed as :func:`point_inputs` does point by point.
        """
        spec, n = self.spec, self.n_species
        indices = np.arange(spec.n_points) if indices is None else np.asarray(indices)
        size = len(indices)
        where = np.unravel_index(indices, self.shape) if self.shape else ()
        pos = {a.name: i for i, a in enumerate(spec.axes)}

        def value(key):
            if key in pos:
                ax = spec.axes[pos[key]]
                return np.asarray(ax.values)[where[pos[key]]]
            return np.full(size, spec.fixed[key])

        keys = list(spec.fixed) + [a.name for a in spec.axes]
        return _species_arrays(value, keys, spec.fixed.get, size, n)

    def chunks(self, size: int | None = None):
        """The flat indices of the grid in consecutive chunks of at most ``size`` points
        (default :data:`CHUNK`)."""
        size = CHUNK if size is None else int(size)
        for start in range(0, self.spec.n_points, size):
            yield np.arange(start, min(start + size, self.spec.n_points), dtype=np.int64)

    def groups(self, chunk=None):
        """[(inputs of the group's first point, flat indices, batched Mixture, heating)]
        over the points ``chunk`` (flat indices; default: every point).

        Points are grouped by the values of the axes that cannot be batched
        (dim, chi, the heating and its options, the closure); one Mixture holds each
        group.
        """
        spec = self.spec
        chunk = np.arange(spec.n_points, dtype=np.int64) if chunk is None else chunk
        size = len(chunk)
        where = np.unravel_index(chunk, self.shape) if self.shape else ()
        cats = [i for i, a in enumerate(spec.axes) if a.name in _GROUP_KEYS]
        if cats:
            gid = np.ravel_multi_index([where[i] for i in cats],
                                       [len(spec.axes[i]) for i in cats])
        else:
            gid = np.zeros(size, dtype=np.int64)
        arrays = self.arrays(chunk)
        out = []
        for g in np.unique(gid):
            local = np.flatnonzero(gid == g)
            indices = chunk[local]
            first = self.inputs(int(indices[0]))
            try:
                packing = None if arrays["packing"] is None else arrays["packing"][local]
                mixture = Mixture.create(arrays["mass"][local], arrays["diameter"][local],
                                         arrays["number_density"][local], arrays["alpha"][local],
                                         dim=first["dim"], correlation=first["chi"],
                                         packing=packing)
                heating = heating_from_name(first["heating"]["name"],
                                            **first["heating"]["options"])
            except ParameterError as exc:
                raise self.blame(exc) from None
            out.append((first, indices, mixture, heating))
        return out

    def blame(self, exc: ParameterError):
        """Turn a ParameterError of the library into a spec error at the right line."""
        param, rest = exc.param, exc.reason
        if not param:
            return self.spec.error("spec", rest)
        candidates = list(_BLAME.get(param, ()))
        keys = list(self.spec.origins)
        if param in ("mass", "diameter", "number_density"):
            candidates += [k for k in keys if k.startswith(param)]
        if param == "alpha":
            candidates += [k for k in keys if PAIR_KEY.match(k)]
        for key in candidates:
            if key in self.spec.origins:
                return self.spec.error(key, f"{param}: {rest}" if key != param else rest)
        return self.spec.error(param, rest, path=("mixture",))

    def validate(self) -> None:
        """Build every point's mixture and heating (raises a located SpecError)."""
        from granmix.theory._steady import check_heating

        for chunk in self.chunks():
            for first, _, mixture, heating in self.groups(chunk):
                try:
                    check_heating(mixture, heating)
                except ParameterError as exc:
                    raise self.blame(exc) from None
        seen = set()
        for index in self._representatives(self.dsmc_indices(), ("heating", "dim")):
            inp = self.inputs(int(index))
            key = (inp["heating"]["name"], inp["dim"])
            if key in seen:
                continue
            seen.add(key)
            if not HEATINGS[key[0]].dsmc:
                raise self.spec.error(
                    "heating", f"DSMC runs the {', '.join(dsmc_heatings())} heatings, not "
                               f"{key[0]!r}: leave those points to the theory (compute.dsmc.points)")
            if key[1] < 2:
                raise self.spec.error("dim", "DSMC needs dim >= 2")

    def _representatives(self, indices, names) -> np.ndarray:
        """One of ``indices`` for each combination of the values of the axes ``names``
        among them (all of them: a grid of 10^8 DSMC points is not looped over)."""
        cols = [i for i, a in enumerate(self.spec.axes) if a.name in names]
        if not len(indices) or not cols:
            return indices[:1]
        where = np.unravel_index(indices, self.shape)
        combo = np.ravel_multi_index([where[i] for i in cols],
                                     [len(self.spec.axes[i]) for i in cols])
        return indices[np.unique(combo, return_index=True)[1]]

    def theory(self) -> dict:
        """Solve the theory at every point, for each closure of the spec: arrays over the
        grid (flat, then reshaped); closures after the first carry their name as a prefix
        and add the first-Sonine kurtoses ``<name>_a2``.  With a ``closure`` axis each
        point is solved with its own closure, and ``a2`` is kept (0 for gaussian)."""
        parts = [self.theory_chunk(chunk) for chunk in self.chunks()]
        shape = self.shape
        out = {}
        for key in parts[0]:
            flat = np.concatenate([part[key] for part in parts])
            out[key] = flat.reshape(shape + flat.shape[1:])
        return out

    def theory_chunk(self, chunk) -> dict:
        """The theory at the points ``chunk`` (sorted flat indices, at most a chunk of
        them: the solver's work stays bounded): the arrays of :meth:`theory`, flat over
        the chunk ((P,) or (P, N))."""
        if "closure" in self.spec.dims:
            return self._theory(None, chunk)
        out = {}
        for k, closure in enumerate(self.spec.closures):
            arrays = self._theory(closure, chunk)
            if k == 0:
                out.update({key: v for key, v in arrays.items() if key != "a2"})
                if closure != "gaussian":
                    out["a2"] = arrays["a2"]
            else:
                prefix = closure.replace("-", "_") + "_"
                out.update({prefix + key: v for key, v in arrays.items()})
        return out

    def _theory(self, closure: str, chunk) -> dict:
        from granmix.theory import steady_state

        chunk = np.asarray(chunk, dtype=np.int64)
        size, n = len(chunk), self.n_species
        ratio = np.full(size, np.nan)
        temps = np.full((size, n), np.nan)
        zeta = np.full((size, n), np.nan)
        a2 = np.full((size, n), np.nan)
        ok = np.zeros(size, dtype=bool)
        for _, indices, mixture, heating in self.groups(chunk):
            which = closure or self.coords(int(indices[0]))["closure"]
            try:
                res = steady_state(mixture, heating, method=self.spec.method, closure=which)
            except ParameterError as exc:
                raise self.blame(exc) from None
            local = np.searchsorted(chunk, indices)
            ratio[local] = np.asarray(res.temperature_ratio).reshape(-1)
            temps[local] = np.asarray(res.temperatures).reshape(-1, n)
            zeta[local] = np.asarray(res.cooling_rates).reshape(-1, n)
            a2[local] = np.asarray(res.a2).reshape(-1, n)
            ok[local] = np.asarray(res.success).reshape(-1)
        return {"temperature_ratio": ratio, "temperatures": temps, "cooling_rates": zeta,
                "theory_success": ok, "a2": a2}

    # ---------------------------------------------------------------- DSMC
    def dsmc_indices(self) -> np.ndarray:
        """Flat indices of the points DSMC runs at (sorted)."""
        dsmc = self.spec.dsmc
        if dsmc is None:
            return np.zeros(0, dtype=np.int64)
        axes = self.spec.axes
        if dsmc.every is None and not dsmc.points:
            return np.arange(self.spec.n_points, dtype=np.int64)
        mask = np.zeros(self.shape, dtype=bool)
        if dsmc.every is not None:
            mask[np.ix_(*[np.arange(0, len(a), dsmc.every.get(a.name, 1)) for a in axes])] = True
        for chosen in dsmc.points:
            sel = []
            for a in axes:
                if a.name in chosen:
                    v = chosen[a.name]
                    sel.append(np.array([i for i, w in enumerate(a.values)
                                         if same_value(v, w)]))
                else:
                    sel.append(np.arange(len(a)))
            mask[np.ix_(*sel)] = True
        return np.flatnonzero(mask).astype(np.int64)


def theory_shape_check(shape: tuple, n: int):
    """A check that stored theory arrays have the shapes of points ``shape`` of ``n``
    species (raises ValueError naming the first that has not)."""
    def check(arrays):
        for name, extra in (("temperature_ratio", ()), ("temperatures", (n,)),
                            ("cooling_rates", (n,)), ("theory_success", ())):
            if arrays[name].shape != tuple(shape) + extra:
                raise ValueError(f"{name} has shape {arrays[name].shape}, expected "
                                 f"{tuple(shape) + extra}")
        return True
    return check


def same_value(a, b) -> bool:
    """Whether two axis values are the same: equal strings, or numbers equal to 12 digits."""
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    if not all(isinstance(x, numbers.Real) and not isinstance(x, bool) for x in (a, b)):
        return False
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)


#: bytes of memory per grid point and per float of its inputs and results that the
#: vectorised theory needs at its peak (inputs, pair weights, the solver's work arrays)
_THEORY_BYTES_PER_VALUE = 8 * 12
#: grid points the theory solves (and validates) at a time: its work arrays stay bounded
CHUNK = 1 << 17


def _values_kept(spec) -> int:
    """Floats kept per grid point: the theory of each closure, and the DSMC variables."""
    n = spec.n_species
    closures = 1 if "closure" in spec.dims else len(spec.closures)
    kept = closures * (1 + 3 * n) + 1  # T1/T2, T_i, zeta_i, a2_i per closure; success
    if spec.dsmc is not None:
        kept += 4 + 6 * n + n * n  # the DSMC variables
    return kept


def _chunk_work(spec, chunk: int) -> float:
    n = spec.n_species
    values = 4 * n + 3 * n * n + 4  # mass, diameter, density, T, zeta; alpha, chi, w; ...
    return float(min(spec.n_points, chunk)) * values * _THEORY_BYTES_PER_VALUE


def grid_memory(spec) -> float:
    """Bytes a sweep over the grid of ``spec`` needs at its peak when its results are held
    in memory (an estimate): the solver's work on one chunk, and the results over the
    whole grid (held twice: the arrays and the Dataset written from them)."""
    return _chunk_work(spec, CHUNK) + 2.0 * 8 * float(spec.n_points) * _values_kept(spec)


def stream_memory(spec, chunk: int | None = None) -> float:
    """Bytes a sweep over the grid of ``spec`` needs at its peak when it is streamed in
    chunks of ``chunk`` points (default :data:`CHUNK`; see :mod:`granmix.sweep._stream`):
    the solver's work and the results of one chunk, and for DSMC the indices of its
    points (a mask and a list over the grid).  It does not grow with the theory's grid."""
    chunk = CHUNK if chunk is None else int(chunk)
    rows = float(min(spec.n_points, chunk))
    need = _chunk_work(spec, chunk) + 3.0 * 8 * rows * _values_kept(spec)
    if spec.dsmc is not None:
        need += 9.0 * float(spec.n_points)
    return need


def check_grid_memory(spec, chunk: int | None = None) -> None:
    """Refuse (ParameterError for ``axes``) a grid whose sweep cannot fit in memory: grids
    larger than one chunk are streamed (:func:`stream_memory`), smaller ones are held
    (:func:`grid_memory`)."""
    from granmix._procs import available_memory

    chunk = CHUNK if chunk is None else int(chunk)
    need = grid_memory(spec) if spec.n_points <= chunk else stream_memory(spec, chunk)
    limit = available_memory()
    if limit is not None and need > limit:
        raise ParameterError("axes", f"a sweep over {spec.n_points} grid points needs about "
                                     f"{need / 2**30:.3g} GiB of memory, more than the "
                                     f"{limit / 2**30:.3g} GiB available (MemAvailable, or "
                                     "GRANMIX_MEMORY_LIMIT); split the sweep into smaller "
                                     "grids")
