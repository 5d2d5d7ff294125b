"""``granmix sweep``: run a parameter sweep described by a TOML spec."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import click

from granmix.cli._options import PathParam
from granmix.mixture import ParameterError
from granmix._procs import Terminated


@click.command()
@click.argument("spec", type=PathParam(dir_okay=False))
@click.option("--out", "out", type=PathParam(dir_okay=False), default=None,
              help="netCDF file to write (default: SPEC's name with suffix .nc, in the current "
                   "folder). Finished points "
                   "are kept in OUT.points/ so that a rerun resumes.")
@click.option("--csv", "csv", is_flag=True, help="Also write a flat table, OUT with suffix .csv.")
@click.option("--workers", type=int, default=None,
              help="Local processes for DSMC points (default: all cores).")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Run DSMC points on this Dask distributed scheduler instead.")
@click.option("--scheduler-file", "scheduler_file", type=PathParam(dir_okay=False),
              default=None, help="Run DSMC points on the Dask cluster of this scheduler file.")
@click.option("--connect-timeout", "connect_timeout", type=float, default=30.0, show_default=True,
              help="Seconds to wait for the Dask scheduler.")
@click.option("--force", is_flag=True,
              help="If OUT holds the results of another spec, discard them and start afresh; "
                   "replace an OUT (or its --csv table) that granmix did not write.")
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Progress bar on stderr (points done, left, time left).")
@click.option("--quiet", "-q", is_flag=True, help="No status lines.")
@click.option("--engine", default=None, hidden=True,
              help="DSMC function as module:function (testing hook).")
def sweep(spec, out, csv, workers, scheduler, scheduler_file, connect_timeout, force, progress,
          quiet, engine):
    """Run the sweep of SPEC (a TOML file) and write an xarray netCDF file.

    The theory is solved over the whole grid in vectorised calls; DSMC points
    run in parallel on local processes, or on an existing Dask cluster with
    --scheduler / --scheduler-file.  A grid of more than 131072 points is
    streamed: solved, written to OUT (and the CSV) and freed chunk by chunk, so
    its memory does not grow with it; output the free disk cannot hold is
    refused before anything runs.  Rerunning the same command after an
    interruption computes only the missing points and chunks.  Example:

      granmix sweep examples/sweep-mass-alpha.toml --out results.nc --csv
    """
    from granmix.sweep import load_spec, run_sweep
    from granmix.sweep import DEFAULT_ENGINE

    if workers is not None and (scheduler is not None or scheduler_file is not None):
        raise ParameterError("workers", "--workers is for local runs; the cluster's workers "
                                        "run the points with --scheduler")
    if workers is not None and workers < 1:
        raise ParameterError("workers", f"must be >= 1, got {workers}")
    if not connect_timeout > 0 or connect_timeout == float("inf"):
        raise ParameterError("connect-timeout", f"must be a number of seconds > 0, got "
                                                f"{connect_timeout:g}")
    parsed = load_spec(spec, validate=False)  # run_sweep validates, after the disk check
    out = Path(out) if out is not None else Path(Path(spec).stem + ".nc")

    def say(line):
        if not quiet:
            click.echo(line, err=True)

    say(f"sweep {parsed.source}: {parsed.n_points} points on axes "
        f"{' x '.join(f'{a.name}[{len(a)}]' for a in parsed.axes) or '(none)'}")
    try:
        ds = run_sweep(parsed, out, workers=workers, scheduler=scheduler,
                       scheduler_file=scheduler_file, connect_timeout=connect_timeout,
                       force=force,
                       progress=progress and not quiet, csv=csv,
                       engine=engine or DEFAULT_ENGINE, log=say)
    except KeyboardInterrupt as exc:
        how = "Terminated (SIGTERM)" if isinstance(exc, Terminated) else "Interrupted"
        click.echo(f"{how}: finished points are kept; run the same command again to "
                   "resume.", err=True)
        sys.exit(128 + signal.SIGTERM if isinstance(exc, Terminated) else 130)
    n_dsmc = int(ds["dsmc_done"].sum()) if "dsmc_done" in ds else 0
    if "dsmc_success" in ds:
        failed = int((ds["dsmc_done"] & ~ds["dsmc_success"]).sum())
        if failed:
            click.echo(f"warning: {failed} DSMC point(s) not stationary or without a steady "
                       "state: stored with dsmc_success = false (see dsmc_message), left out "
                       "of granmix plot", err=True)
    ds.close()  # a streamed grid's Dataset is read lazily from the file
    say(f"wrote {out} ({parsed.n_points} points, {n_dsmc} with DSMC)"
        + (f" and {out.with_suffix('.csv')}" if csv else ""))
