"""``granmix dsmc``: DSMC of the homogeneous Boltzmann-Enskog equation of the mixture."""

from __future__ import annotations

import sys

import click
import numpy as np

from granmix.cli._options import (PathParam, dump_json, heating_from_options, mixture_from_options,
                                 species_options)


@click.command()
@species_options
@click.option("--particles", type=int, default=20000, show_default=True,
              help="Particles per replica (split among the species by number fraction).")
@click.option("--collisions", type=float, default=500.0, show_default=True,
              help="Mean collisions per particle after burn-in (all replicas together).")
@click.option("--burn-in", "burn_in", type=float, default=None,
              help="Collisions per particle discarded first (default 50).")
@click.option("--seed", type=int, default=1, show_default=True, help="Random seed.")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Independent replicas run in parallel processes, combined.")
@click.option("--step", type=float, default=None,
              help="Collisions per particle between heating sweeps (default: "
                   "0.2/(1-alpha^2) for white noise, alpha the smallest, at most 2; "
                   "2 otherwise; a step given: at most 10 and a quarter of a replica's "
                   "collisions).")
@click.option("--kick", type=click.Choice(["three-point", "gaussian"]), default="three-point",
              show_default=True,
              help="White-noise kicks: three-point (the Gaussian's first four moments, "
                   "cheaper) or Gaussian.")
@click.option("--samples", type=float, default=1.0, show_default=True,
              help="Interval of the reported time series, collisions per particle.")
@click.option("--checkpoint", type=PathParam(dir_okay=False), default=None,
              help="Write the full state here, atomically (replica K of several: FILE.rK).")
@click.option("--checkpoint-interval", "checkpoint_interval", type=float, default=10.0,
              show_default=True, help="Wall seconds between checkpoint writes.")
@click.option("--resume", is_flag=True,
              help="Continue from --checkpoint (starts afresh if the file does not exist).")
@click.option("--force", is_flag=True,
              help="Replace a --checkpoint file that is not a checkpoint of this run, or a "
                   "--plot image that granmix did not write.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar, no messages.")
@click.option("--json", "as_json", is_flag=True, help="JSON output.")
@click.option("--series/--no-series", default=True, show_default=True,
              help="Include time series and histograms in the JSON output.")
@click.option("--plot", "plot", type=PathParam(dir_okay=False), default=None,
              help="Draw the velocity distributions against the Gaussian into this "
                   ".png, .pdf or .svg file.")
def dsmc(dim, mass, diameter, number_density, alpha, chi, packing, heating, noise, temperature, bath,
         tracer, particles, collisions, burn_in, seed, workers, step, kick, samples, checkpoint,
         checkpoint_interval, resume, force, quiet, as_json, series, plot):
    """Direct Simulation Monte Carlo of the homogeneous inelastic mixture.

    Measures the species temperatures, their ratio T1/T2 with a batch-means
    error bar, the kurtosis a2 and the velocity distributions, next to the
    Gaussian theory's values and the z-scores (DSMC - theory)/error.  Example:

      granmix dsmc --dim 3 --mass 1 2 --alpha 0.9 --heating white-noise \\
          --particles 20000 --collisions 500 --seed 1 --json
    """
    from granmix.dsmc import simulate
    from granmix.dsmc import compare_with_theory
    from granmix.mixture import ParameterError

    mixture = mixture_from_options(dim, mass, diameter, number_density, alpha, chi, packing)
    heat = heating_from_options(heating, noise, temperature, bath, tracer, mixture.n_species)
    if resume and checkpoint is None:
        raise ParameterError("resume", "--resume needs --checkpoint FILE")
    if plot is not None:
        from granmix._atomic import check_writable, is_our_figure
        from granmix.figures._sweep_plot import figure_suffix

        figure_suffix(plot, "plot")  # before the run: a bad name, an unwritable or a user's file
        check_writable(plot, param="plot", overwrite=is_our_figure, force=force)
    kwargs = {}
    if step is not None:
        kwargs["step"] = step
    result = simulate(mixture, heat, particles=particles, collisions=collisions,
                      burn_in=burn_in, seed=seed, workers=workers, checkpoint=checkpoint,
                      checkpoint_interval=checkpoint_interval, resume=resume,
                      progress=not quiet, samples=samples, kick=kick, force=force, **kwargs)
    if not quiet:
        for msg in result.messages:
            click.echo(msg, err=True)
    elif not result.success:
        click.echo(result.message, err=True)
    theory = compare_with_theory(mixture, heat, result)
    if plot is not None:
        from granmix.figures._sweep_plot import write_figure
        from granmix.figures import plot_velocity_distributions

        write_figure(plot_velocity_distributions(result), plot, "plot", force=force)
        if not quiet:
            click.echo(f"wrote {plot}", err=True)
    if as_json:
        payload = result.to_dict()
        if not series:
            for key in ("time", "temperature_series", "histogram_edges", "histograms",
                        "gaussian"):
                payload.pop(key)
        payload["inputs"] = {"heating": heating, "noise": noise, "temperature": temperature,
                             **mixture.to_dict()}
        payload["theory"] = theory.to_dict()
        click.echo(dump_json(payload))
    else:
        click.echo(_readable(mixture, heating, result, theory))
    sys.stdout.flush()
    if not result.success:
        sys.exit(1)


def _readable(mixture, heating_name, res, theory) -> str:
    run = res.run
    lines = [f"granmix dsmc: d = {mixture.dim}, heating {heating_name}, "
             f"{run.particles} particles x {run.replicas} replica(s), seed {run.seed}"]
    lines.append(f"{'species':>7} {'mass':>10} {'T_i':>12} {'err':>10} {'theory':>12} "
                 f"{'z':>6} {'a2':>10} {'err':>9}")
    for i in range(mixture.n_species):
        lines.append(f"{i + 1:>7} {mixture.mass[i]:>10.5g} {res.temperatures[i]:>12.6g} "
                     f"{res.temperatures_err[i]:>10.2g} {theory.temperatures[i]:>12.6g} "
                     f"{_z(theory.z_temperatures[i]):>6} {res.a2[i]:>10.4f} "
                     f"{res.a2_err[i]:>9.1g}")
    if mixture.n_species >= 2:
        lines.append(f"temperature ratio T1/T2 = {res.temperature_ratio:.6f} "
                     f"+- {res.temperature_ratio_err:.2g}, theory {theory.temperature_ratio:.6f}, "
                     f"z = {_z(theory.z_ratio)}")
    if not theory.success:
        lines.append(f"theory: {theory.message}")
    if np.isfinite(res.cooling_rate):
        lines.append(f"cooling rate zeta = {res.cooling_rate:.6g} +- {res.cooling_rate_err:.2g}, "
                     f"theory {theory.cooling_rate:.6g}, z = {_z(theory.z_cooling_rate)}")
    lines.append(f"accepted collisions {run.collisions_total} ({run.collisions_per_particle:.1f}"
                 f" per particle after burn-in), acceptance {run.acceptance:.3f}")
    lines.append(f"wall {run.wall_seconds:.2f} s, {run.collisions_per_second / 1e6:.2f} "
                 "million collisions/s")
    if not res.success:
        lines.append(f"warning: {res.message}")
    return "\n".join(lines)


def _z(z) -> str:
    return f"{z:+.1f}" if np.isfinite(z) else "-"
