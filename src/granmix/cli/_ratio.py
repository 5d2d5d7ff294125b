"""``granmix ratio``: steady species temperatures and gamma = T1/T2 from the theory."""

from __future__ import annotations

import sys

import click

from granmix.cli._options import (PathParam, dump_json, heating_from_options, mixture_from_options,
                                 species_options)
from granmix.errors import ParameterError
from granmix.theory import CLOSURES, steady_state

@click.command()
@species_options
@click.option("--table", "table", type=PathParam(dir_okay=False), default=None,
              help="CSV of parameter points, one per row (columns: mass<i>, diameter<i>, "
                   "number_density<i>, alpha, alpha<ij>, dim, heating, chi, packing, noise, "
                   "temperature, bath, tracer); "
                   "missing columns take this command's other options.  Exit 1 if a row has "
                   "no steady state (all rows are written, with success and message).")
@click.option("--out", "out", type=PathParam(dir_okay=False), default=None,
              help="With --table: write the results here (default: standard output).")
@click.option("--force", is_flag=True,
              help="With --out: replace a file that is not a granmix results table.")
@click.option("--json", "as_json", is_flag=True, help="JSON output (JSON lines with --table).")
@click.option("--closure", "closure", type=click.Choice(list(CLOSURES)), default="gaussian",
              show_default=True,
              help="Moment closure: the paper's Gaussian theory, the first Sonine "
                   "approximation (prints each species' kurtosis a2) or sonine-a3 "
                   "(prints a2 and a3).")
def ratio(dim, mass, diameter, number_density, alpha, chi, packing, heating, noise,
          temperature, bath,
          tracer, table, out, force, as_json, closure):
    """Steady temperatures of each species and their ratio gamma = T1/T2.

    Solves the Gaussian energy balance eq:T1T2 of Barrat and Trizac (2002)
    for the chosen heating.  Example:

      granmix ratio --dim 3 --mass 1 3.6 --alpha 0.85 --heating white-noise --json
    """
    if table is not None:
        defaults = dict(dim=dim, mass=mass, diameter=diameter, number_density=number_density,
                        alpha=alpha,
                        chi=chi, packing=packing, heating=heating, noise=noise,
                        temperature=temperature, bath=bath, tracer=tracer, closure=closure)
        from granmix.cli._ratio_table import run_table

        if not run_table(table, out, as_json, defaults, force=force):
            sys.exit(1)
        return
    if out is not None:
        raise ParameterError("out", "--out goes with --table")
    mixture = mixture_from_options(dim, mass, diameter, number_density, alpha, chi, packing)
    heat = heating_from_options(heating, noise, temperature, bath, tracer, mixture.n_species)
    result = steady_state(mixture, heat, closure=closure)
    if as_json:
        payload = result.to_dict()
        payload["inputs"] = {"heating": heating, "noise": noise, "temperature": temperature,
                             **mixture.to_dict()}
        if heating == "elastic-bath":
            payload["inputs"]["bath"] = bath
        if heating == "tracer":
            payload["inputs"]["tracer"] = tracer
        click.echo(dump_json(payload))
    else:
        click.echo(_readable(mixture, heating, heat, result))
    if not result.success:
        sys.exit(1)


def _readable(mixture, heating_name, heating, result) -> str:
    lines = [f"granmix ratio: d = {mixture.dim}, heating {heating_name}, "
             f"chi {mixture.correlation if isinstance(mixture.correlation, str) else 'explicit'}, "
             f"packing fraction {float(mixture.packing):.6g}"]
    sonine = result.closure != "gaussian"
    third = result.closure == "sonine-a3"
    if sonine:
        lines[0] += f", closure {result.closure}"
    lines.append(f"{'species':>7} {'mass':>10} {'diameter':>10} {'number_density':>14} "
                 f"{'T_i':>14} {'zeta_i':>14}" + (f" {'a2_i':>12}" if sonine else "")
                 + (f" {'a3_i':>12}" if third else ""))
    for i in range(mixture.n_species):
        lines.append(f"{i + 1:>7} {mixture.mass[i]:>10.5g} {mixture.diameter[i]:>10.5g} "
                     f"{mixture.number_density[i]:>14.5g} {result.temperatures[i]:>14.8g} "
                     f"{result.cooling_rates[i]:>14.8g}"
                     + (f" {result.a2[i]:>12.6g}" if sonine else "")
                     + (f" {result.a3[i]:>12.6g}" if third else ""))
    lines.append(f"temperature ratio T1/T2 = {result.temperature_ratio:.10g}")
    if heating_name == "free-cooling":
        lines.append(f"common cooling rate zeta = {float(result.cooling_rate):.10g} "
                     f"at mixture temperature {heating.temperature:g}")
    if not result.success:
        lines.append(f"warning: {result.message}")
    return "\n".join(lines)


__all__ = ["ratio"]
