"""The page's state: URL query parameters <-> library objects.

The query uses the names of the command line and of ``granmix ratio
--table``: ``dim``, ``mass=1,3.6``, ``diameter``, ``number_density``, ``alpha=0.85``
or ``alpha11=0.7&alpha22=0.9&alpha12=0.8``, ``chi``, ``packing``,
``heating`` with ``noise``, ``temperature``, ``bath``, ``tracer`` (1-based
species numbers, as on the command line), ``closure``, and for the plot
``x`` (the axis), ``xmin``, ``xmax``, ``y`` and ``ratio``.

:func:`parse_state` reads a query into a :class:`State`; :func:`build_point`
turns a state into the mixture and heating of the current point through the
command line's own parsers (:mod:`granmix.cli._options`), so the page and
``granmix ratio`` read the same text the same way.  Every problem is a
:class:`FieldError` that names the control it belongs to.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import granmix.theory
from granmix.cli._options import (CHI_CHOICES, HEATING_CHOICES, heating_from_options,
                                 mixture_from_options, parse_floats)
from granmix._labels import renamed_key, warn_renamed
from granmix.mixture import Mixture, ParameterError

__all__ = ["State", "Point", "FieldError", "AXES", "PAIR_AXIS", "QUANTITIES", "FIELDS",
           "closures", "parse_state", "build_point", "to_query", "field_of", "parse_integer",
           "parse_number"]

#: plotted axes: name -> label (``alphaIJ`` axes are added for the pairs of the mixture)
AXES = {
    "alpha": "restitution alpha (all pairs)",
    "mass-ratio": "mass ratio m2/m1",
    "diameter-ratio": "diameter ratio sigma2/sigma1",
    "number-fraction": "number fraction x1 = n1/sum n",
    "packing": "packing fraction phi",
}
#: plotted quantities: ``ratio`` is T_i/T_j for the pair ``ratio=ij``; ``each`` is every T_i/T
QUANTITIES = ("ratio", "each")
#: the controls an error message can be attached to
FIELDS = ("dim", "species", "mass", "diameter", "number_density", "alpha", "chi", "packing", "heating",
          "noise", "temperature", "bath", "tracer", "power", "closure", "x", "xmin", "xmax", "y",
          "ratio", "particles", "collisions", "seed", "dsmc")
PAIR_AXIS = re.compile(r"^alpha([1-9])([1-9])$")


def closures() -> tuple[str, ...]:
    """Closures of the theory by name (``granmix.theory.CLOSURES`` where it exists)."""
    return tuple(getattr(granmix.theory, "CLOSURES", ("gaussian",)))


class FieldError(ParameterError):
    """A bad value of one control: ``field`` names it, the message says what is wrong."""

    def __init__(self, field_name: str, message: str):
        super().__init__(message)
        self.field = field_name


class FieldErrors(FieldError):
    """Bad values of several controls: ``errors`` maps each control to its message;
    ``field`` and the message are the first one's."""

    def __init__(self, errors: Mapping):
        first = next(iter(errors))
        super().__init__(first, errors[first])
        self.errors = dict(errors)


def field_of(exc: Exception) -> str:
    """The control a :class:`ParameterError` of the library belongs to.

    The library's messages start with the parameter's name (``"mass: ..."``,
    ``"alpha 12: ..."``, ``"mass, diameter, number_density: ..."``).
    """
    if isinstance(exc, FieldError):
        return exc.field
    head = str(exc).split(":", 1)[0].strip()
    name = re.split(r"[ ,]", head, maxsplit=1)[0]
    aliases = {"method": "closure"}
    name = aliases.get(name, name)
    return name if name in FIELDS else "species"


@dataclass(frozen=True)
class State:
    """Everything the page shows, as the text of the URL (strings, unparsed numbers).

    Species lists are comma-separated (``mass="1,3.6"``); ``alpha`` is one
    value, or empty when ``alpha_pairs`` gives the pairs (``{"12": "0.8"}``).
    """

    dim: str = "3"
    mass: str = "1,1"
    diameter: str = ""
    number_density: str = ""
    alpha: str = "0.9"
    alpha_pairs: Mapping = field(default_factory=dict)
    chi: str = "boltzmann"
    packing: str = ""
    heating: str = "white-noise"
    noise: str = "1"
    temperature: str = "1"
    bath: str = "2"
    tracer: str = "1"
    power: str = ""  # energy input: FT_i per species, comma-separated
    closure: str = "gaussian"
    x: str = ""  # empty: alpha, or alpha12 (alpha11 for one species) with alpha per pair
    xmin: str = ""
    xmax: str = ""
    y: str = "ratio"
    ratio: str = ""  # empty: 12 (11 for one species)


_SIMPLE = tuple(f.name for f in fields(State) if f.name != "alpha_pairs")


def parse_state(query: Mapping) -> State:
    """Read a URL query (a mapping of names to strings) into a :class:`State`.

    Unknown names are refused (a misspelt parameter must not be silently
    dropped); the values are only checked later, by :func:`build_point`.
    """
    values = {}
    pairs = {}
    for key, raw in query.items():
        text = str(raw).strip()
        key = renamed_key(key, ("density",), "query parameter")
        match = PAIR_AXIS.match(key)
        if match:
            pairs[match.group(1) + match.group(2)] = text
        elif key in _SIMPLE:
            values[key] = text
        elif key not in ("particles", "collisions", "seed", "page"):
            raise FieldError("species", f"{key}: unknown parameter; known: "
                             + ", ".join(_SIMPLE + ("alphaIJ",)))
    if pairs:
        if values.get("alpha"):
            raise FieldError("alpha", "alpha: give one value for all pairs (alpha=) or pairs "
                             "(alpha11=, alpha12=, ...), not both")
        values["alpha"] = ""
    return State(alpha_pairs=dict(sorted(pairs.items())), **values)


def to_query(state: State) -> dict:
    """The query of a state, without the empty and the default values (the shortest URL)."""
    default = State()
    out = {}
    for name in _SIMPLE:
        value = getattr(state, name)
        if value != "" and (value != getattr(default, name) or name in ("dim", "mass",
                                                                          "heating")):
            out[name] = value
    if state.alpha_pairs:
        out.pop("alpha", None)
        for key, value in state.alpha_pairs.items():
            out[f"alpha{key}"] = value
    return out


def parse_integer(name: str, text: str) -> int:
    """An integer control's value; FieldError naming it otherwise."""
    try:
        return int(text)
    except ValueError:
        raise FieldError(name, f"{name}: {text!r} is not an integer") from None


def parse_number(name: str, text: str) -> float:
    """A finite number (the command line's parser); ParameterError naming it otherwise."""
    return parse_floats(name, [text])[0]


def _tokens(text: str) -> tuple:
    return (text,) if text else ()


@dataclass(frozen=True)
class Point:
    """The parsed current point: the mixture, the heating and the plot's settings."""

    state: State
    mixture: Mixture
    heating: object
    closure: str
    axis: str
    quantity: str
    pair: tuple  # 0-based (i, j) of the plotted ratio T_i/T_j
    xrange: tuple  # (xmin or None, xmax or None) as given

    @property
    def solver_options(self) -> dict:
        """Keyword arguments of :func:`granmix.theory.steady_state` for the closure."""
        return {} if self.closure == "gaussian" else {"closure": self.closure}


class _Collect:
    """The errors of :func:`build_point`, one per control, in the order checked."""

    def __init__(self):
        self.errors: dict[str, str] = {}

    def __call__(self, fn, *args):
        """``fn(*args)``, or None with its error filed under its control."""
        try:
            return fn(*args)
        except ParameterError as exc:
            self.errors.setdefault(field_of(exc), str(exc))
            return None

    def refuse(self, field_name: str, message: str):
        self.errors.setdefault(field_name, message)


def _choice(field_name: str, value: str, choices, what: str):
    if value not in choices:
        raise FieldError(field_name, f"{field_name}: unknown {what} {value!r}; choose one of "
                                     f"{', '.join(choices)}")
    return value


def build_point(state: State) -> Point:
    """Parse and validate every value of ``state``.  Raises :class:`FieldErrors` with
    the error of every bad control that can be checked (those that depend on a bad one,
    such as the heating's species on the mixture, are checked once it is good); its
    ``field`` and message are the first one's."""
    check = _Collect()
    dim = check(parse_integer, "dim", state.dim or "3")
    check(_choice, "heating", state.heating, HEATING_CHOICES, "mechanism")
    check(_choice, "chi", state.chi, CHI_CHOICES, "model")
    check(_choice, "closure", state.closure, closures(), "closure")
    packing = check(parse_number, "packing", state.packing) if state.packing else None
    if state.alpha_pairs:
        alpha = (" ".join(f"{k}={v}" for k, v in state.alpha_pairs.items()),)
    else:
        alpha = _tokens(state.alpha)
    mixture = heating = None
    if not check.errors.keys() & {"dim", "chi", "packing"}:
        mixture = check(mixture_from_options, dim, _tokens(state.mass), _tokens(state.diameter),
                        _tokens(state.number_density), alpha, state.chi, packing)
    noise = check(parse_number, "noise", state.noise or "1")
    temperature = check(parse_number, "temperature", state.temperature or "1")
    bath = check(parse_integer, "bath", state.bath or "2")
    tracer = check(parse_integer, "tracer", state.tracer or "1")
    n = None if mixture is None else mixture.n_species
    if n is not None and not check.errors.keys() & {"heating", "noise", "temperature", "bath",
                                                    "tracer"}:
        heating = check(heating_from_options, state.heating, noise, temperature, bath, tracer,
                        n, _tokens(state.power), False)  # the page keeps every field
        if heating is not None:
            check(granmix.theory._steady.check_heating, mixture, heating)
    axis = state.x or (("alpha12" if n is None or n >= 2 else "alpha11")
                       if state.alpha_pairs else "alpha")
    if axis == "size-ratio":  # the former name, for one release
        warn_renamed("x=size-ratio", "x=diameter-ratio", stacklevel=2)
        axis = "diameter-ratio"
    match = PAIR_AXIS.match(axis)
    if match:
        i, j = int(match.group(1)), int(match.group(2))
        if n is not None and not (i <= n and j <= n):
            check.refuse("x", f"x: {axis} names a species outside 1..{n}")
    elif axis not in AXES:
        check.refuse("x", f"x: unknown axis {axis!r}; choose one of {', '.join(AXES)} "
                          "or alphaIJ")
    elif axis == "alpha" and state.alpha_pairs:
        check.refuse("x", "x: the alpha axis sets every pair; with alpha per pair choose "
                          "the axis of one pair (alpha11, alpha12, ...)")
    elif axis in ("mass-ratio", "diameter-ratio", "number-fraction") and n is not None \
            and n < 2:
        check.refuse("x", f"x: {axis} needs at least two species")
    check(_choice, "y", state.y, QUANTITIES, "quantity")
    pair = (0, 1)
    if state.y == "ratio":
        text = state.ratio or ("12" if n is None or n >= 2 else "11")
        if not (len(text) == 2 and text.isdigit()):
            check.refuse("ratio", f"ratio: {text!r} must be two species digits like '12'")
        else:
            pair = (int(text[0]) - 1, int(text[1]) - 1)
            if n is not None and not (0 <= pair[0] < n and 0 <= pair[1] < n):
                check.refuse("ratio", f"ratio: {text!r} names a species outside 1..{n}")
    xmin = check(parse_number, "xmin", state.xmin) if state.xmin else None
    xmax = check(parse_number, "xmax", state.xmax) if state.xmax else None
    if xmin is not None and xmax is not None and not xmin < xmax:
        check.refuse("xmax", f"xmax: must be larger than xmin ({xmin:g}), got {xmax:g}")
    if check.errors:
        raise FieldErrors(check.errors)
    return Point(state=state, mixture=mixture, heating=heating, closure=state.closure,
                 axis=axis, quantity=state.y, pair=pair, xrange=(xmin, xmax))

