"""Sweep specifications: a small TOML file read, checked and hashed.

A spec has four tables (see ``docs/sweep.md``)::

    [mixture]            # fixed parameters of every point
    dim = 3
    diameter_ratio = 1.0
    alpha = 0.9

    [heating]            # the heating mechanism and its options
    name = "white-noise"
    noise = 1.0

    [axes]               # one grid dimension per key, in this order
    mass_ratio = {log = [1, 10, 9]}
    alpha = [0.7, 0.8, 0.9]

    [compute]
    theory = true
    dsmc = {particles = 2000, collisions = 50, seed = 1, every = 2}

Every error is a :class:`SpecError` (a :class:`ParameterError`) whose message
starts with the file, the line of the offending key and the parameter name,
``spec.toml:7: alpha: restitution coefficients must lie in [0, 1]``.
"""

from __future__ import annotations

import hashlib
import os
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granmix import _correlation
from granmix._atomic import not_regular
from granmix.errors import ParameterError, SpecError
from granmix.heating import HEATINGS, option_names
from granmix._labels import RENAMED, renamed_key
from granmix._procs import check_fits
from granmix.sweep._grid import PAIR_KEY as _PAIR_KEY
from granmix.sweep._grid import SPECIES_KEY as _SPECIES_KEY
from granmix.sweep._grid import Grid, check_grid_memory, same_value

__all__ = ["SpecError", "SweepSpec", "Axis", "DSMCSettings", "load_spec", "parse_spec",
           "MIXTURE_KEYS", "HEATING_KEYS", "AXIS_KEYS"]


# ------------------------------------------------------------------ keys
#: fixed [mixture] parameters that are plain scalars (may also be axes)
_SCALAR_MIXTURE = ("dim", "mass_ratio", "diameter_ratio", "number_density_ratio",
                   "material_density_ratio", "alpha", "chi", "packing")
#: fixed [mixture] parameters that are per-species lists (never axes)
_LIST_MIXTURE = ("mass", "diameter", "number_density")
#: former names of [mixture] and [axes] keys, read for one more release
_FORMER = tuple(old for old, new in RENAMED.items() if new in _SCALAR_MIXTURE + _LIST_MIXTURE)
#: [heating] options (``name`` picks the mechanism)
_HEATING_SCALARS = tuple(opt for opt in option_names() if opt != "power")
HEATING_KEYS = ("name",) + _HEATING_SCALARS + ("power",)
MIXTURE_KEYS = _SCALAR_MIXTURE + _LIST_MIXTURE + tuple(k + "K" for k in _LIST_MIXTURE) \
    + ("alphaIJ",)
#: keys an axis may take
AXIS_KEYS = _SCALAR_MIXTURE + tuple(k + "K" for k in _LIST_MIXTURE) + ("alphaIJ", "heating") \
    + _HEATING_SCALARS + ("closure",)
_DSMC_KEYS = ("particles", "collisions", "seed", "burn_in", "every", "points")
_COMPUTE_KEYS = ("theory", "method", "dsmc", "closures")
_TOP_KEYS = ("title", "description", "mixture", "heating", "axes", "compute")

#: which mechanism takes which option (from the heating registry)
HEATING_OPTIONS = {name: cls.options for name, cls in HEATINGS.items()}


def is_mixture_key(name: str) -> bool:
    return (name in _SCALAR_MIXTURE or name in _LIST_MIXTURE
            or bool(_SPECIES_KEY.match(name)) or bool(_PAIR_KEY.match(name)))


def _axis_key_ok(name: str) -> bool:
    return (name in _SCALAR_MIXTURE or name in ("heating", "closure") or name in _HEATING_SCALARS
            or bool(_SPECIES_KEY.match(name)) or bool(_PAIR_KEY.match(name)))


# ------------------------------------------------------------ line finder
def _strip_comment(line: str) -> str:
    out, quote = [], None
    for ch in line:
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            break
        out.append(ch)
    return "".join(out)


def _split_key(text: str) -> tuple[str, ...]:
    return tuple(part.strip().strip("\"'") for part in text.split("."))


_HEADER = re.compile(r"^\[\[?\s*([^\[\]]+?)\s*\]\]?\s*$")
_ASSIGN = re.compile(r"^([A-Za-z0-9_\-.\"' ]+?)\s*=")


def find_line(text: str, path: tuple[str, ...]) -> int | None:
    """1-based line of the key ``path`` (e.g. ("axes", "alpha")) in TOML ``text``.

    Understands table headers, dotted keys and keys inside inline tables
    (searched on the line of the enclosing key and a few lines after it).
    Returns None if the key is not written in the text.
    """
    lines = text.splitlines()
    table: tuple[str, ...] = ()
    for number, raw in enumerate(lines, 1):
        line = _strip_comment(raw).strip()
        if not line:
            continue
        head = _HEADER.match(line)
        if head:
            table = _split_key(head.group(1))
            if table == path:
                return number
            continue
        assign = _ASSIGN.match(line)
        if not assign:
            continue
        key = table + _split_key(assign.group(1))
        if key == path:
            return number
        if len(key) < len(path) and path[:len(key)] == key:
            name = re.escape(path[-1])
            pattern = re.compile(r"(^|[{,\s])[\"']?" + name + r"[\"']?\s*=")
            first = line[assign.end():]
            if pattern.search(first):
                return number
            for later in range(number, min(len(lines), number + 40)):
                nxt = _strip_comment(lines[later])
                if _HEADER.match(nxt.strip()):
                    break
                if pattern.search(nxt):
                    return later + 1
            return number
    return None


# ------------------------------------------------------------ data classes
@dataclass(frozen=True)
class Axis:
    """One grid dimension: a spec key and its values (floats, ints or names)."""

    name: str
    values: tuple
    scale: str = "list"  # "list", "linear" or "log"

    def __len__(self):
        return len(self.values)

    @property
    def categorical(self) -> bool:
        return isinstance(self.values[0], str)


@dataclass(frozen=True)
class DSMCSettings:
    """DSMC at (some) grid points: size of each run, the root seed, the selection."""

    particles: int
    collisions: float
    seed: int
    burn_in: float | None = None
    every: dict | None = None  # axis name -> stride (every k-th value)
    points: tuple = ()  # partial coordinates {axis: value}

    @property
    def size(self):
        """The run size of every point, as the run layer's tasks take it."""
        from granmix.runs import RunSize

        return RunSize(particles=self.particles, collisions=self.collisions,
                       burn_in=self.burn_in)


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep spec.

    Attributes
    ----------
    source : name used in messages (the file path).
    text : the TOML text.
    data : the parsed TOML (plain dict).
    fixed : fixed parameters {key: value}, [mixture] and [heating] together
        (the mechanism under the key ``heating``).
    axes : the grid axes in spec order.
    theory, method : whether (and how) the kinetic theory is solved.
    closures : the theory's closures (names of :data:`granmix.theory.CLOSURES`), each
        solved at every point; the first is stored as ``temperature_ratio`` etc., any
        other with its name as a prefix (``sonine_temperature_ratio``, ``sonine_a2``).
        Alternatively ``closure`` is an axis (``closure = ["gaussian", "sonine"]``): each
        point is solved with its closure, and DSMC runs once for all of them.
    dsmc : :class:`DSMCSettings` or None.
    hash : hex digest of the canonical spec (comments, layout, title and
        description do not count).
    """

    source: str
    text: str
    data: dict
    fixed: dict
    axes: tuple
    theory: bool
    method: str | None
    dsmc: DSMCSettings | None
    hash: str
    origins: dict = field(repr=False, default_factory=dict)
    closures: tuple = ("gaussian",)
    #: whether every point's mixture and heating were built (``validate=False`` of
    #: :func:`parse_spec` leaves it to :func:`~granmix.sweep.run_sweep`, after its
    #: cheap checks of the output)
    validated: bool = field(default=True, compare=False)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def n_species(self) -> int:
        return len(self.fixed["mass"]) if "mass" in self.fixed else _n_species(self.fixed)

    def error(self, param: str, message: str, path: tuple | None = None) -> SpecError:
        """A :class:`SpecError` located at the key that set ``param``."""
        return _error(self.source, self.text, path or self.origins.get(param), param, message)

    def to_json(self) -> str:
        return _canonical(self.data)


def _n_species(fixed) -> int:
    for key in ("diameter", "number_density"):
        if key in fixed:
            return len(fixed[key])
    return 2


def _error(source, text, path, param, message) -> SpecError:
    line = find_line(text, tuple(path)) if path else None
    where = f"{source}:{line}" if line else f"{source}"
    return SpecError(param, message, where=where)


def _canonical(data) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)


# ----------------------------------------------------------------- loading
#: the largest spec file read (bytes): a list axis of a million values is about 10 MB
MAX_SPEC_BYTES = 64 * 2**20


def load_spec(path, *, validate: bool = True) -> SweepSpec:
    """Read and check the spec file at ``path`` (``validate``: as :func:`parse_spec`)."""
    if not isinstance(path, (str, os.PathLike)):
        raise SpecError("spec", f"give the path of a spec file, got {type(path).__name__}")
    path = Path(path)
    try:
        # a FIFO would block the open, a device (/dev/zero) be read without end
        what = not_regular(path)
        if what is not None:
            raise SpecError("spec", f"{what}, not a regular file; give the path of a TOML "
                                    "file", where=str(path))
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SPEC_BYTES + 1)
        if len(raw) > MAX_SPEC_BYTES:
            raise SpecError("spec", f"larger than {MAX_SPEC_BYTES // 2**20} MiB: no spec "
                                    "file is so long (give long axes as ranges)",
                            where=str(path))
        text = raw.decode("utf-8-sig")
    except OSError as exc:
        raise SpecError("spec", f"cannot read the file ({exc.strerror or exc})",
                        where=str(path)) from None
    except UnicodeDecodeError as exc:
        raise SpecError("spec", f"not UTF-8 text (byte {exc.start}: "
                        f"{exc.object[exc.start:exc.start + 1]!r}); save the file as UTF-8",
                        where=str(path)) from None
    return parse_spec(text, source=str(path), validate=validate)


def parse_spec(text: str, source: str = "<spec>", *, validate: bool = True) -> SweepSpec:
    """Parse and check a spec given as TOML text.

    ``validate``: also build every point's mixture and heating, which catches errors
    of combined values (a packing fraction beyond close packing, ...); for a grid of
    1e10 points that takes hours, so ``granmix sweep`` leaves it to
    :func:`~granmix.sweep.run_sweep`, which first refuses output the disk cannot hold.
    """
    if not isinstance(text, str):
        raise SpecError("spec", f"give the spec as TOML text (str), got {type(text).__name__}"
                        + ("; decode it first" if isinstance(text, bytes) else ""),
                        where=source)
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise SpecError("spec", "invalid TOML: arrays or tables nested too deeply",
                        where=source) from None
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column \d+\)", msg)
        where = f"{source}:{m.group(1)}" if m else source
        raise SpecError("spec", f"invalid TOML: {re.sub(r' ?[(]at line.*[)]', '', msg)}",
                        where=where) from None
    return _Checker(text, source, data).run(validate)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


class _Checker:
    def __init__(self, text, source, data):
        self.text, self.source, self.data = text, source, data
        self.origins: dict = {}

    def fail(self, path, param, message):
        raise _error(self.source, self.text, path, param, message)

    # ---------------------------------------------------------- value checks
    def check_value(self, name, value, path, n_species=None):
        """Check one scalar value of parameter ``name``; returns it normalised."""
        kind = _base_kind(name)
        if kind == "dim":
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                self.fail(path, name, f"must be an integer >= 1, got {value!r}")
            return int(value)
        if kind in ("heating",):
            if not isinstance(value, str) or value not in HEATINGS:
                self.fail(path, name, f"unknown mechanism {value!r}; choose one of "
                                      f"{', '.join(HEATINGS)}")
            return value
        if kind == "closure":
            from granmix.theory import CLOSURES

            if not isinstance(value, str) or value not in CLOSURES:
                self.fail(path, name, f"unknown closure {value!r}; choose from "
                                      f"{', '.join(CLOSURES)}")
            return value
        if kind == "chi":
            if not isinstance(value, str) or value not in _correlation.MODELS:
                self.fail(path, name, f"unknown model {value!r}; choose one of "
                                      f"{', '.join(_correlation.MODELS)}")
            return value
        if kind in ("bath", "tracer"):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                self.fail(path, name, f"must be a species number >= 1, got {value!r}")
            if n_species is not None and value > n_species:
                self.fail(path, name, f"must be a species number in 1..{n_species}, got {value}")
            return int(value)
        if not _is_number(value) or not math.isfinite(value):
            self.fail(path, name, f"must be a finite number, got {value!r}")
        value = float(value)
        if kind == "alpha" and not 0.0 <= value <= 1.0:
            self.fail(path, name, f"restitution coefficients must lie in [0, 1], got {value!r}")
        if kind in ("mass", "diameter", "mass_ratio", "diameter_ratio", "material_density_ratio",
                    "noise", "temperature") and not value > 0:
            self.fail(path, name, f"must be > 0, got {value!r}")
        if kind in ("number_density", "number_density_ratio", "packing") and not value >= 0:
            self.fail(path, name, f"must be >= 0, got {value!r}")
        return value

    def check_list(self, name, value, path):
        if not isinstance(value, list) or not value:
            self.fail(path, name, "give a list with one value per species, e.g. [1, 2]")
        kind = "power" if name == "power" else name
        out = []
        for v in value:
            if not _is_number(v) or not math.isfinite(v):
                self.fail(path, name, f"must hold finite numbers, got {v!r}")
            if kind in ("mass", "diameter") and not v > 0:
                self.fail(path, name, f"values must be > 0, got {v!r}")
            if kind in ("number_density", "power") and not v >= 0:
                self.fail(path, name, f"values must be >= 0, got {v!r}")
            out.append(float(v))
        return out

    # ------------------------------------------------------------- sections
    def run(self, validate: bool = True) -> SweepSpec:
        data = self.data
        for key in data:
            if key not in _TOP_KEYS:
                self.fail((key,), key, f"unknown section; use {', '.join(_TOP_KEYS[2:])}")
        for key in ("title", "description"):
            if key in data and not isinstance(data[key], str):
                self.fail((key,), key, "must be a string")
        for key in ("mixture", "heating", "axes", "compute"):
            if key in data and not isinstance(data[key], dict):
                self.fail((key,), key, f"must be a table: [{key}]")
        fixed = self.mixture(data.get("mixture", {}))
        fixed.update(self.heating(data.get("heating", {})))
        n = len(fixed["mass"]) if "mass" in fixed else _n_species(fixed)
        self.species_consistency(fixed, n)
        axes = self.axes(data.get("axes", {}), fixed, n)
        theory, method, dsmc = self.compute(data.get("compute", {}), axes)
        closures = self.closures(data.get("compute", {}))
        if any(a.name == "closure" for a in axes) and "closures" in data.get("compute", {}):
            self.fail(("compute", "closures"), "closures",
                      "closure is an axis of this spec: give the closures there, not also "
                      "under [compute]")
        self.mechanisms(fixed, axes, n)
        # the title and description do not change any number: not hashed
        hashed = {k: v for k, v in data.items() if k not in ("title", "description")}
        digest = hashlib.sha256(_canonical(hashed).encode()).hexdigest()[:16]
        spec = SweepSpec(source=self.source, text=self.text, data=data, fixed=fixed,
                         axes=tuple(axes), theory=theory, method=method, dsmc=dsmc, hash=digest,
                         origins=self.origins, closures=closures, validated=validate)
        # a grid too large for the memory is refused before anything is built
        try:
            check_grid_memory(spec)
        except ParameterError as exc:
            self.fail(("axes",), "axes", exc.reason)
        # build every point's mixture once: catches combined errors (close packing, ...)
        if validate:
            Grid(spec).validate()
        return spec

    def mixture(self, table):
        fixed = {}
        for key, value in table.items():
            path = ("mixture", key)
            key = renamed_key(key, _FORMER, "spec key")
            self.origins[key] = path
            if key in _LIST_MIXTURE:
                fixed[key] = self.check_list(key, value, path)
            elif is_mixture_key(key):
                if isinstance(value, (list, dict)):
                    self.fail(path, key, "a fixed parameter takes one value; "
                                         "put lists and ranges under [axes]")
                fixed[key] = self.check_value(key, value, path)
            else:
                self.fail(path, key, "unknown parameter in [mixture]; known: "
                                     + ", ".join(MIXTURE_KEYS))
        return fixed

    def heating(self, table):
        fixed = {}
        for key, value in table.items():
            path = ("heating", key)
            if key == "name":
                self.origins["heating"] = path
                fixed["heating"] = self.check_value("heating", value, path)
            elif key in _HEATING_SCALARS:
                self.origins[key] = path
                fixed[key] = self.check_value(key, value, path)
            elif key == "power":
                self.origins[key] = path
                fixed[key] = self.check_list(key, value, path)
            else:
                self.fail(path, key, "unknown parameter in [heating]; known: "
                                     + ", ".join(HEATING_KEYS))
        return fixed

    def species_consistency(self, fixed, n):
        for key in _LIST_MIXTURE:
            if key in fixed and len(fixed[key]) != n:
                self.fail(self.origins[key], key,
                          f"expected {n} values (one per species), got {len(fixed[key])}")
        if "power" in fixed and len(fixed["power"]) != n:
            self.fail(self.origins["power"], "power",
                      f"expected {n} values (one per species), got {len(fixed['power'])}")
        if n < 2:
            self.fail(self.origins.get("mass"), "mass", "a mixture needs at least two species")

    def check_key_species(self, key, path, n):
        m = _SPECIES_KEY.match(key)
        if m and int(m.group(2)) > n:
            self.fail(path, key, f"species {m.group(2)} outside 1..{n}")
        m = _PAIR_KEY.match(key)
        if m and max(int(m.group(1)), int(m.group(2))) > n:
            self.fail(path, key, f"pair {m.group(1)}{m.group(2)} names a species outside 1..{n}")

    def axes(self, table, fixed, n):
        axes = []
        for key in fixed:
            self.check_key_species(key, self.origins[key], n)
        for key, value in table.items():
            path = ("axes", key)
            key = renamed_key(key, _FORMER, "spec key")
            if not _axis_key_ok(key):
                hint = (" (per-species lists are fixed; sweep one species with e.g. mass2)"
                        if key in _LIST_MIXTURE else "")
                self.fail(path, key, "unknown parameter for an axis; known: "
                                     + ", ".join(AXIS_KEYS) + hint)
            self.check_key_species(key, path, n)
            if key in fixed:
                self.fail(path, key, f"given both as an axis and as a fixed parameter "
                                     f"(line {find_line(self.text, self.origins[key])})")
            self.origins[key] = path
            values, scale = self.axis_values(key, value, path, n)
            axes.append(Axis(key, tuple(values), scale))
        names = set(fixed) | {a.name for a in axes}
        for a, b in (("mass_ratio", "mass"), ("diameter_ratio", "diameter"),
                     ("number_density_ratio", "number_density"),
                     ("material_density_ratio", "mass"),
                     ("material_density_ratio", "mass_ratio"), ("mass_ratio", "mass2"),
                     ("diameter_ratio", "diameter2"), ("number_density_ratio", "number_density2"),
                     ("material_density_ratio", "mass2")):
            if a in names and b in names:
                self.fail(self.origins[a], a, f"give either {a} or {b}, not both")
        return axes

    def axis_values(self, key, value, path, n):
        if isinstance(value, dict):
            kinds = [k for k in value if k in ("linear", "log", "values")]
            unknown = [k for k in value if k not in ("linear", "log", "values")]
            if unknown or len(kinds) != 1:
                self.fail(path, key, "an axis table takes exactly one of linear = [start, stop, n],"
                                     " log = [start, stop, n] or values = [...]")
            scale = kinds[0]
            spec = value[scale]
            if scale == "values":
                return self.axis_values(key, spec, path, n)[0], "list"
            if (not isinstance(spec, list) or len(spec) != 3
                    or not all(_is_number(x) for x in spec)):
                self.fail(path, key, f"{scale} = [start, stop, n] with numbers, got {spec!r}")
            start, stop, count = spec
            if not isinstance(count, int) or count < 0:
                self.fail(path, key, f"the number of values n must be an integer, got {count!r}")
            if count == 0:
                self.fail(path, key, "the axis is empty (n = 0)")
            try:  # its values are made now: sized first (a float and its list entry each)
                check_fits(64.0 * count, key, f"the {count} values of the axis")
            except ParameterError as exc:
                self.fail(path, key, exc.reason)
            if _base_kind(key) in ("dim", "bath", "tracer", "heating", "chi", "closure"):
                self.fail(path, key, "takes a list of values, not a range")
            if not (math.isfinite(start) and math.isfinite(stop)
                    and math.isfinite(float(stop) - float(start))):
                self.fail(path, key, f"{scale} = [start, stop, n] needs finite start and stop "
                                     f"a finite distance apart, got {start}, {stop}")
            if scale == "log":
                if not (start > 0 and stop > 0):
                    self.fail(path, key, f"a log axis needs start, stop > 0, got {start}, {stop}")
                values = np.geomspace(start, stop, count).tolist()
            else:
                values = np.linspace(start, stop, count).tolist()
        elif isinstance(value, list):
            if not value:
                self.fail(path, key, "the axis is empty")
            values, scale = value, "list"
        else:
            self.fail(path, key, f"an axis needs a list of values or a range "
                                 f"{{linear = [a, b, n]}} / {{log = [a, b, n]}}, got {value!r}")
        out = [self.check_value(key, v, path, n) for v in values]
        seen = set()
        for v in out:
            if v in seen:
                self.fail(path, key, f"the value {v!r} appears twice")
            seen.add(v)
        return out, scale

    def compute(self, table, axes):
        for key in table:
            if key not in _COMPUTE_KEYS:
                self.fail(("compute", key), key,
                          f"unknown parameter in [compute]; known: {', '.join(_COMPUTE_KEYS)}")
        theory = table.get("theory", True)
        if not isinstance(theory, bool):
            self.fail(("compute", "theory"), "theory", "must be true or false")
        method = table.get("method")
        if method is not None:
            from granmix.theory import METHODS

            if method not in METHODS:
                self.fail(("compute", "method"), "method",
                          f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        raw = table.get("dsmc", False)
        dsmc = None
        if raw is True:
            self.fail(("compute", "dsmc"), "dsmc",
                      "give the runs: dsmc = {particles = ..., collisions = ..., seed = ...}")
        elif isinstance(raw, dict):
            dsmc = self.dsmc(raw, axes)
        elif raw is not False:
            self.fail(("compute", "dsmc"), "dsmc", "must be false or a table of settings")
        if not theory and dsmc is None:
            self.fail(("compute",), "compute", "nothing to compute: theory = false and no dsmc")
        return theory, method, dsmc

    def closures(self, table):
        from granmix.theory import CLOSURES

        raw = table.get("closures", ["gaussian"])
        path = ("compute", "closures")
        if (not isinstance(raw, list) or not raw
                or not all(isinstance(c, str) for c in raw)):
            self.fail(path, "closures", 'give a list of closure names, e.g. ["gaussian", "sonine"]')
        for c in raw:
            if c not in CLOSURES:
                self.fail(path, "closures",
                          f"unknown closure {c!r}; choose from {', '.join(CLOSURES)}")
        if len(set(raw)) != len(raw):
            self.fail(path, "closures", "a closure appears twice")
        if raw[0] != "gaussian" and "gaussian" in raw:
            self.fail(path, "closures", '"gaussian" must come first when given')
        return tuple(raw)

    def dsmc(self, raw, axes):
        def path(k):
            return ("compute", "dsmc", k)

        for key in raw:
            if key not in _DSMC_KEYS:
                self.fail(path(key), key, f"unknown DSMC setting; known: {', '.join(_DSMC_KEYS)}")
        for key in ("particles", "collisions", "seed"):
            if key not in raw:
                self.fail(("compute", "dsmc"), key, f"DSMC needs {key} = ...")
        particles = raw["particles"]
        if not isinstance(particles, int) or isinstance(particles, bool) or particles < 2:
            self.fail(path("particles"), "particles", f"must be an integer >= 2, got {particles!r}")
        collisions = raw["collisions"]
        if not _is_number(collisions) or not math.isfinite(collisions) or collisions <= 0:
            self.fail(path("collisions"), "collisions",
                      f"collisions per particle must be a number > 0, got {collisions!r}")
        seed = raw["seed"]
        if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**63:
            self.fail(path("seed"), "seed", "must be an integer >= 0 and < 2^63 (the results "
                                            f"file's 64-bit integers), got {seed!r}")
        burn_in = raw.get("burn_in")
        if burn_in is not None and (not _is_number(burn_in) or not math.isfinite(burn_in)
                                    or burn_in < 0):
            self.fail(path("burn_in"), "burn_in", f"must be a number >= 0, got {burn_in!r}")
        by_name = {a.name: a for a in axes}
        every = raw.get("every")
        if every is not None:
            if isinstance(every, int) and not isinstance(every, bool):
                every = {a.name: every for a in axes}
            if not isinstance(every, dict):
                self.fail(path("every"), "every", "must be an integer or {axis = stride, ...}")
            every = {renamed_key(k, _FORMER, "spec key"): v for k, v in every.items()}
            for name, stride in every.items():
                if name not in by_name:
                    self.fail(path("every"), "every", f"{name!r} is not an axis")
                if not isinstance(stride, int) or isinstance(stride, bool) or stride < 1:
                    self.fail(path("every"), "every", f"strides must be integers >= 1, got {stride!r}")
        points = raw.get("points", [])
        if not isinstance(points, list) or not all(isinstance(p, dict) for p in points):
            self.fail(path("points"), "points", "must be a list of tables {axis = value, ...}")
        points = [{renamed_key(k, _FORMER, "spec key"): v for k, v in p.items()} for p in points]
        for p in points:
            for name, value in p.items():
                if name not in by_name:
                    self.fail(path("points"), "points", f"{name!r} is not an axis")
                if not any(same_value(value, v) for v in by_name[name].values):
                    self.fail(path("points"), "points",
                              f"{name} = {value!r} is not a value of the axis")
        return DSMCSettings(particles=int(particles), collisions=float(collisions), seed=int(seed),
                            burn_in=None if burn_in is None else float(burn_in), every=every,
                            points=tuple(points))

    def mechanisms(self, fixed, axes, n):
        names = ([fixed.get("heating", "white-noise")] if not any(a.name == "heating" for a in axes)
                 else next(a.values for a in axes if a.name == "heating"))
        given = set(fixed) | {a.name for a in axes}
        for name in names:
            if name == "energy-input" and "power" not in given:
                self.fail(self.origins.get("heating"), "power",
                          "energy-input needs power = [...] under [heating]")
        used = {opt for name in names for opt in HEATING_OPTIONS[name]}
        for opt in _HEATING_SCALARS + ("power",):
            if opt in given and opt not in used:
                self.fail(self.origins[opt], opt,
                          f"not an option of {', '.join(names)} (options: "
                          f"{', '.join(sorted(used)) or 'none'})")


def _base_kind(name: str) -> str:
    m = _SPECIES_KEY.match(name)
    if m:
        return m.group(1)
    if _PAIR_KEY.match(name):
        return "alpha"
    return name
