"""``granmix md``: event-driven molecular dynamics of the mixture.

The options are those of ``granmix dsmc`` (the same click objects, so they
cannot drift apart) except its white-noise ``--kick`` and its ``--step``,
plus the EDMD ones; ``--packing`` (shared by all mixture commands) sets the
box.
"""

from __future__ import annotations

import sys

import click
import numpy as np

from granmix.cli._dsmc import dsmc as _dsmc
from granmix.cli._options import dump_json, heating_from_options, mixture_from_options

_SKIP = ("kick", "step", "plot")


def _run(dim, mass, diameter, number_density, alpha, chi, packing, heating, noise, temperature, bath,
         tracer, particles, collisions, burn_in, seed, workers, samples, checkpoint,
         checkpoint_interval, resume, force, quiet, as_json, series, step, kicks, tc,
         recenter):
    """Event-driven molecular dynamics of the inelastic mixture in a periodic box.

    The real hard-sphere dynamics at the packing fraction of --packing:
    species temperatures and their ratio with batch-means error bars, a2,
    velocity distributions, pair collision counts and the effective chi_ij,
    the pressure from the collisional virial, g_ij(r) near contact and a
    homogeneity check.  Example:

    \b
      granmix md --dim 3 --mass 1 2 --alpha 0.9 --packing 0.2 \\
          --heating white-noise --particles 4000 --collisions 200 --json
    """
    from granmix.md import simulate
    from granmix.md._engine import check_dim
    from granmix.mixture import ParameterError

    check_dim(dim)  # before the mixture, whose densities --packing sets in d dimensions
    if packing is None and not number_density:
        raise ParameterError("packing", "granmix md needs --packing (the box's packing fraction)")
    mixture = mixture_from_options(dim, mass, diameter, number_density, alpha, chi, packing)
    heat = heating_from_options(heating, noise, temperature, bath, tracer, mixture.n_species)
    if resume and checkpoint is None:
        raise ParameterError("resume", "--resume needs --checkpoint FILE")
    result = simulate(mixture, heat, particles=particles, collisions=collisions,
                      burn_in=burn_in, seed=seed, workers=workers, checkpoint=checkpoint,
                      checkpoint_interval=checkpoint_interval, resume=resume,
                      progress=not quiet, samples=samples, step=step, kicks=kicks, tc=tc,
                      recenter=recenter, force=force)
    if not quiet:
        for msg in result.messages:
            click.echo(msg, err=True)
    elif not result.success:
        click.echo(result.message, err=True)
    if as_json:
        payload = result.to_dict()
        if not series:
            for key in ("time", "temperature_series", "histogram_edges", "histograms",
                        "gaussian", "gr_edges", "gr"):
                payload.pop(key)
        payload["inputs"] = {"heating": heating, "noise": noise, "temperature": temperature,
                             **mixture.to_dict()}
        click.echo(dump_json(payload))
    else:
        click.echo(_readable(mixture, heating, result))
    sys.stdout.flush()
    if not result.success:  # still drifting at the end: no steady-state value
        sys.exit(1)


_extra = [
    click.Option(["--step"], type=float, default=None,
                 help="Collisions per particle between two records (default 1; at most "
                      "10 and a quarter of a replica's collisions)."),
    click.Option(["--kicks"], type=float, default=None,
                 help="White noise: Poisson kicks per particle per collision of a particle "
                      "(default 8(1-alpha^2), alpha the smallest, within [1, 8])."),
    click.Option(["--tc"], type=float, default=1e-5, show_default=True,
                 help="TC rule: a particle colliding again within tc mean free times "
                      "collides elastically."),
    click.Option(["--recenter"], type=float, default=10.0, show_default=True,
                 help="White noise: collisions per particle between removals of the "
                      "centre-of-mass velocity."),
]

md = click.Command("md", callback=_run, help=_run.__doc__,
                   params=[p for p in _dsmc.params if p.name not in _SKIP] + _extra)


def _readable(mixture, heating_name, res) -> str:
    run, structure = res.run, res.structure
    lines = [f"granmix md: d = {mixture.dim}, packing {structure.packing:.4g}, heating "
             f"{heating_name}, {run.particles} particles x {run.replicas} replica(s), "
             f"seed {run.seed}"]
    lines.append(f"{'species':>7} {'mass':>10} {'T_i':>12} {'err':>10} {'a2':>10} {'err':>9}")
    for i in range(mixture.n_species):
        lines.append(f"{i + 1:>7} {mixture.mass[i]:>10.5g} {res.temperatures[i]:>12.6g} "
                     f"{res.temperatures_err[i]:>10.2g} {res.a2[i]:>10.4f} "
                     f"{res.a2_err[i]:>9.1g}")
    if mixture.n_species >= 2:
        lines.append(f"temperature ratio T1/T2 = {res.temperature_ratio:.6f} "
                     f"+- {res.temperature_ratio_err:.2g}")
    if np.isfinite(res.cooling_rate):
        lines.append(f"cooling rate zeta = {res.cooling_rate:.6g} +- {res.cooling_rate_err:.2g}")
    lines.append(f"pressure P = {res.pressure:.6g} +- {res.pressure_err:.2g}, "
                 f"Z = P/(nT) = {res.compressibility:.5f} +- {res.compressibility_err:.2g}")
    ns = mixture.n_species
    for i in range(ns):
        for j in range(i, ns):
            lines.append(f"chi_{i + 1}{j + 1}: measured {res.chi_measured[i, j]:.4f} "
                         f"+- {res.chi_measured_err[i, j]:.2g}, closure "
                         f"{structure.chi_enskog[i, j]:.4f}, g(contact) "
                         f"{structure.contact_values[i, j]:.4f}")
    lines.append(f"homogeneous: {'yes' if res.homogeneous else 'NO'} (flow index "
                 f"{structure.flow_index:.2f}, density index {structure.density_index:.2f})")
    lines.append(f"collisions {run.collisions_total} ({run.collisions_per_particle:.1f} per "
                 f"particle after burn-in), TC rule {run.tc_collisions}, kicks {run.kicks}")
    lines.append(f"wall {run.wall_seconds:.2f} s, {run.collisions_per_second / 1e6:.3f} "
                 "million collisions/s")
    return "\n".join(lines)
