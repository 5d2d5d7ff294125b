"""``granmix plot``: gamma against one sweep axis, one curve per value of another."""

from __future__ import annotations

from pathlib import Path

import click

from granmix.cli._options import PathParam
from granmix.mixture import ParameterError


@click.command()
@click.argument("results", type=PathParam(dir_okay=False))
@click.option("--x", "x", required=True, help="Axis along the abscissa.")
@click.option("--hue", default=None, help="Axis with one curve per value.")
@click.option("--sel", "sel", multiple=True, metavar="AXIS=VALUE",
              help="Value of another axis to plot at (repeatable; default: its first value).")
@click.option("--out", "out", type=PathParam(dir_okay=False), default=None,
              help="Image file, .png, .pdf or .svg (default: RESULTS with suffix .png).")
@click.option("--force", is_flag=True,
              help="Replace an existing --out image that granmix did not write.")
@click.option("--logx/--linx", default=None,
              help="Logarithmic or linear x axis (default: as the axis was spaced).")
@click.option("--title", default=None, help="Title (default: the spec's title).")
@click.option("--departure", "departure", default=None, metavar="CLOSURE",
              help="Instead: a heat map of DSMC - theory (gaussian, sonine, ... as the sweep "
                   "computed it) over --x and --hue.")
def plot(results, x, hue, sel, out, force, logx, title, departure):
    """Plot gamma = T1/T2 of a sweep: theory lines, DSMC points with error bars.

      granmix plot results.nc --x mass_ratio --hue alpha --out gamma.pdf
    """
    from granmix.figures._sweep_plot import save_sweep_plot
    from granmix.sweep import open_results

    select = {}
    for item in sel:
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise ParameterError("sel", f"{item!r}: write AXIS=VALUE, e.g. --sel dim=3")
        select[name.strip()] = value.strip()
    path = Path(results)
    if not path.exists():
        raise ParameterError("results", f"{path} does not exist")
    try:
        ds = open_results(path)
    except ParameterError as exc:  # the file named by the argument
        raise ParameterError("results", exc.reason) from None
    except (OSError, ValueError) as exc:
        raise ParameterError("results", f"cannot read {path} as netCDF: {exc}") from None
    out = Path(out) if out is not None else path.with_suffix(".png")
    save_sweep_plot(ds, out, x, hue, select=select, logx=logx, title=title, departure=departure,
                    force=force)
    click.echo(f"wrote {out}", err=True)
