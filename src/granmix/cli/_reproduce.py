"""``granmix reproduce``: every figure of the paper and every quoted number, in one folder."""

from __future__ import annotations

import sys

import click

from granmix.cli._options import PathParam
from granmix.errors import ParameterError


@click.command()
@click.option("--out", "out", default="reproduce-out", show_default=True,
              type=PathParam(file_okay=False), help="Folder for the figures and report.md.")
@click.option("--quick", is_flag=True,
              help="Theory everywhere, DSMC for three tiny points only (under a minute).")
@click.option("--cache", "cache", default=None, type=PathParam(file_okay=False),
              help="DSMC cache folder [default: $GRANMIX_CACHE or .granmix-cache].")
@click.option("--no-cache", is_flag=True, help="Run the DSMC points without the cache.")
@click.option("--fresh", is_flag=True, help="Recompute the DSMC points and overwrite the cache.")
@click.option("--workers", type=int, default=None,
              help="Processes for the DSMC points [default: the available cores].")
@click.option("--seed", type=int, default=2002, show_default=True,
              help="Base seed; each point's seed derives from it and its parameters.")
@click.option("--no-dsmc", is_flag=True, help="Theory only: draw no DSMC symbols.")
@click.option("--progress/--no-progress", default=None,
              help="Progress bar of the DSMC points [default: on a terminal].")
@click.option("--force", is_flag=True,
              help="Replace files of the reproduction's names in --out that granmix did not "
                   "write.")
def reproduce(out, quick, cache, no_cache, fresh, workers, seed, no_dsmc, progress, force):
    """Reproduce Barrat and Trizac (2002): six figures (PNG, PDF, CSV) and report.md.

    report.md compares every number quoted in the paper's text with granmix's
    value; the DSMC points are cached, so a second run is instant.
    """
    from granmix._reproduce import reproduce as run_reproduction

    if workers is not None and workers < 1:
        raise ParameterError("workers", f"must be >= 1, got {workers}")
    if progress is None:
        progress = sys.stderr.isatty()
    run = run_reproduction(out, quick=quick, cache_dir=cache, use_cache=not no_cache,
                           fresh=fresh, workers=workers, seed=seed, dsmc=not no_dsmc,
                           progress=progress, log=lambda msg: click.echo(msg, err=True),
                           force=force)
    ok = sum(r["agrees"] for r in run.quoted)
    t = run.timings
    click.echo(f"{len(run.files)} files in {run.out}; quoted numbers: {ok}/{len(run.quoted)} "
               f"agree; DSMC points: {len(run.points)} ({run.n_cached} cached); "
               f"{t['total_s']:.1f} s")
