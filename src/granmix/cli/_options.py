"""Options shared by the commands that take a mixture and a heating.

``species_options`` adds --dim, --mass, --diameter, --number-density, --alpha,
--chi, --packing, --heating, --noise, --temperature, --bath, --tracer, --power;
``mixture_from_options`` and ``heating_from_options`` turn their values into
library objects (raising :class:`ParameterError` on bad input).
"""

from __future__ import annotations

import json
import math
import os

import click

from granmix._atomic import not_regular
from granmix.errors import ParameterError
from granmix.heating import HEATINGS, heating_from_name
from granmix.mixture import Mixture

#: every heating of the library, by its name
HEATING_CHOICES = tuple(HEATINGS)
#: where ``--power`` leaves its values (it is read by :func:`heating_from_options`, so the
#: commands' signatures need no parameter for it)
_POWER_KEY = "granmix.power"
CHI_CHOICES = ("boltzmann", "bmcsl", "jenkins-mancini")


class PathParam(click.Path):
    """A file or folder argument (``click.Path``) that refuses the empty string, which
    would otherwise name the current folder (a write there, or a folder where a file
    is meant): "give a path, got ''"."""

    def convert(self, value, param, ctx):
        if isinstance(value, str) and not value:
            self.fail("give a path, got ''", param, ctx)
        # click refuses only a regular file where a folder is meant: a device, a FIFO
        # or a socket (--cache /dev/null) passed and failed at the first write
        if not self.file_okay and isinstance(value, (str, os.PathLike)) \
                and os.path.exists(value) and not os.path.isdir(value):
            what = not_regular(value) or "a regular file"
            self.fail(f"{os.fspath(value)} exists and is {what}, not a folder", param, ctx)
        return super().convert(value, param, ctx)


def parse_floats(name: str, text) -> list[float]:
    """Split '1 3.6' or '1,3.6' into floats; a bad token names the option."""
    if text is None:
        return None
    tokens = text.replace(",", " ").split() if isinstance(text, str) else list(text)
    values = []
    for tok in tokens:
        try:
            val = float(tok)
        except ValueError:
            raise ParameterError(f"{name}: {tok!r} is not a number") from None
        if not math.isfinite(val):
            raise ParameterError(f"{name}: {tok!r} is not a finite number")
        values.append(val)
    if not values:
        raise ParameterError(f"{name}: give at least one value")
    return values


def parse_alpha(tokens, n_species: int):
    """--alpha: one value for all pairs, pairs '11=0.7 22=0.9 12=0.8' (every pair), or one
    value followed by the pairs that differ from it ('0.9 12=0.8')."""
    if isinstance(tokens, str):
        tokens = tokens.replace(",", " ").split()
    tokens = list(tokens)
    if not tokens:
        raise ParameterError("alpha", "give a value, e.g. --alpha 0.9")
    if len(tokens) == 1 and "=" not in tokens[0]:
        return parse_floats("alpha", tokens)[0]
    pairs = {}
    for number, tok in enumerate(tokens):
        if "=" not in tok:
            if number == 0:
                pairs["*"] = parse_floats("alpha", [tok])[0]
                continue
            raise ParameterError(
                "alpha", f"{tok!r}: give one value for all pairs, or pairs like 11=0.7 12=0.8 "
                         "(a value for the other pairs goes first: 0.9 12=0.8)")
        key, _, val = tok.partition("=")
        key = key.strip()
        value = parse_floats(f"alpha {key}", [val])[0]
        if key in pairs and pairs[key] != value:
            raise ParameterError("alpha", f"pair {key} is given twice ({pairs[key]:g} and "
                                          f"{value:g})")
        pairs[key] = value
    return pairs


def single_option(name: str, values):
    """The one value of a per-species option; refuses the option given twice."""
    if values and len(values) > 1:
        raise ParameterError(name.lstrip("-"), f"{name} is given {len(values)} times; give all "
                             f"its values once (e.g. {name} 1 2)")
    return values


def _multi(name, help_text):
    return click.option(name, multiple=True, help=help_text, metavar="VALUES")


def species_options(func):
    """Decorator: the mixture and heating options of ``granmix ratio`` and ``granmix dsmc``."""
    opts = [
        click.option("--dim", type=int, default=3, show_default=True,
                     help="Space dimension d (>= 1)."),
        _multi("--mass", "Masses m_i, one per species (default: 1 1)."),
        _multi("--diameter", "Diameters sigma_i, one per species (default: all 1)."),
        _multi("--number-density",
               "Number densities n_i (with --packing: the composition only)."),
        _multi("--alpha", "Restitution coefficients alpha_ij (required; no default, 1 "
                          "would be elastic): one value for all pairs, every pair "
                          "11=0.7 22=0.9 12=0.8, or a value for all and the pairs that "
                          "differ: 0.9 12=0.8."),
        click.option("--chi", type=click.Choice(CHI_CHOICES), default="boltzmann",
                     show_default=True, help="Pair correlation at contact chi_ij."),
        click.option("--packing", type=float, default=None,
                     help="Packing fraction phi (sets the absolute densities)."),
        click.option("--heating", type=click.Choice(HEATING_CHOICES), default="white-noise",
                     show_default=True, help="Heating mechanism."),
        click.option("--noise", type=float, default=1.0, show_default=True,
                     help="White-noise strength xi0^2 [velocity^2/time]."),
        click.option("--temperature", type=float, default=1.0, show_default=True,
                     help="Bath temperature (elastic-bath, tracer) or mixture temperature "
                          "(free-cooling: at which temperatures are reported; "
                          "gaussian-thermostat: the one it holds)."),
        click.option("--bath", type=int, default=2, show_default=True,
                     help="Bath species (1-based) for --heating elastic-bath."),
        click.option("--tracer", type=int, default=1, show_default=True,
                     help="Tracer species (1-based) for --heating tracer."),
        click.option("--power", multiple=True, metavar="VALUES", expose_value=False,
                     callback=_keep_power,
                     help="Energy input FT_i per species [energy/time] for "
                          "--heating energy-input."),
    ]
    for opt in reversed(opts):
        func = opt(func)
    return func


def expand_multi(argv_values) -> list[str]:
    return [tok for v in argv_values for tok in str(v).replace(",", " ").split()]


def mixture_from_options(dim, mass, diameter, number_density, alpha, chi, packing) -> Mixture:
    """Build the mixture from the raw option values (tuples of strings)."""
    mass, diameter, density, alpha = (single_option(name, values) for name, values in
                                      (("--mass", mass), ("--diameter", diameter),
                                       ("--number-density", number_density),
                                       ("--alpha", alpha)))
    masses = parse_floats("mass", expand_multi(mass)) if mass else [1.0, 1.0]
    n = len(masses)
    diameters = parse_floats("diameter", expand_multi(diameter)) if diameter else [1.0] * n
    densities = (parse_floats("number_density", expand_multi(density)) if density
                 else [1.0] * n)
    for name, vals in (("diameter", diameters), ("number_density", densities)):
        if len(vals) != n:
            raise ParameterError(f"{name}: expected {n} values (one per species, as --mass), "
                                 f"got {len(vals)}")
    restitution = parse_alpha(expand_multi(alpha), n) if alpha else 0.5
    mixture = Mixture.create(masses, diameters, densities, restitution, dim=dim,
                             correlation=chi, packing=packing)
    if not alpha:  # after the other checks, so that their errors come first
        raise ParameterError("alpha", ALPHA_REQUIRED)
    return mixture


#: the one line for a missing --alpha
ALPHA_REQUIRED = ("--alpha is required (the restitution coefficient(s), e.g. --alpha 0.9; "
                  "there is no default: 1 is elastic and has no steady state under most "
                  "heatings)")


def _keep_power(ctx, param, value):
    ctx.meta[_POWER_KEY] = value


def heating_from_options(heating, noise, temperature, bath, tracer, n_species, power=None,
                         refuse_unused=True):
    """Build the heating object; species numbers on the command line are 1-based.

    ``power`` (the raw ``--power`` values) defaults to those of the running command.
    ``refuse_unused``: an option typed on the command line that this heating does
    not read is an error (not where the heating comes from a table's row).
    """
    if power is None:
        ctx = click.get_current_context(silent=True)
        power = ctx.meta.get(_POWER_KEY, ()) if ctx is not None else ()
    if heating != "energy-input" and power:
        raise ParameterError("power", f"--power goes with --heating energy-input, not {heating}")
    given = {"noise": noise, "temperature": temperature, "bath": bath, "tracer": tracer}
    if heating == "energy-input":
        if not power:
            raise ParameterError("power", "--heating energy-input needs --power, one energy "
                                          "input per species")
        values = parse_floats("power", expand_multi(power))
        if len(values) != n_species:
            raise ParameterError("power", f"expected {n_species} values (one per species, as "
                                          f"--mass), got {len(values)}")
        given["power"] = values
    cls = HEATINGS.get(heating)
    if cls is not None and refuse_unused:
        _refuse_unused(cls, given)
    options = {} if cls is None else {k: given[k] for k in cls.options}
    return heating_from_name(heating, **options)


def _refuse_unused(cls, given):
    """An option typed on the command line that the heating does not read is
    refused (it would be ignored: a run the user did not ask for)."""
    ctx = click.get_current_context(silent=True)
    if ctx is None:
        return
    for key in given:
        if key in cls.options or key == "power":
            continue
        if ctx.get_parameter_source(key) == click.core.ParameterSource.COMMANDLINE:
            users = [name for name, c in HEATINGS.items() if key in c.options]
            raise ParameterError(key, f"--{key} is not read by --heating {cls.name}; it "
                                      f"goes with {', '.join(users)}")


def dump_json(obj) -> str:
    """JSON text with non-finite numbers written as null."""
    return json.dumps(_finite(obj), indent=2)


def _finite(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj
