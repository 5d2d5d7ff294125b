"""Plots of sweep results: gamma against one axis, one curve per value of another.

Theory values are lines, DSMC values symbols with error bars in the same
colour.  Axes other than ``x`` and ``hue`` are held at one value each:
given with ``select`` or, by default, their first value (named in the title).
Drawn on an Agg canvas without pyplot, so it works on headless machines.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from granmix.mixture import ParameterError

__all__ = ["plot_sweep", "plot_departure_map", "save_sweep_plot", "select_values",
           "write_figure", "figure_suffix", "LABELS", "CONTINUOUS_HUE"]

#: a numeric hue axis with more values than this is drawn with a colour map and a
#: colour bar instead of one legend entry per value
CONTINUOUS_HUE = 6

#: axis labels of the spec keys
LABELS = {
    "mass_ratio": "$m_2/m_1$", "diameter_ratio": r"$\sigma_2/\sigma_1$",
    "number_density_ratio": "$n_2/n_1$", "material_density_ratio": r"$\rho_2/\rho_1$",
    "alpha": r"$\alpha$", "alpha11": r"$\alpha_{11}$", "alpha22": r"$\alpha_{22}$",
    "alpha12": r"$\alpha_{12}$", "packing": r"$\phi$", "dim": "$d$", "noise": r"$\xi_0^2$",
    "temperature": "$T$", "heating": "heating", "chi": r"$\chi$ model",
}


def _axes_of(ds) -> list[str]:
    names = [d for d in ds.attrs.get("axes", "").split() if d]
    return names or [d for d in ds.dims if d not in ("species", "partner")]


def _match(ds, name, value):
    """The coordinate value of axis ``name`` equal to ``value`` (a string from the CLI or a value)."""
    coord = ds[name].values
    if coord.dtype.kind in "OUS":
        hits = [v for v in coord if str(v) == str(value)]
    else:
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ParameterError("sel", f"{name} = {value!r} is not a number") from None
        hits = [v for v in coord if np.isclose(v, number, rtol=1e-9, atol=1e-12)]
    if not hits:
        shown = ", ".join(f"{v:g}" if coord.dtype.kind == "f" else str(v) for v in coord)
        raise ParameterError("sel", f"{name} = {value} is not a value of the axis ({shown})")
    return hits[0]


def select_values(ds, x, hue=None, select=None):
    """Check the axes and pick one value of every other axis.

    Returns (sub-dataset with dims x [and hue], {axis: value held fixed}).
    """
    axes = _axes_of(ds)
    if not axes:
        raise ParameterError("x", "this sweep has no axes to plot against")
    select = dict(select or {})
    if x not in axes:
        raise ParameterError("x",
                             f"{x!r} is not an axis of this sweep (axes: {', '.join(axes)})")
    if hue is not None:
        if hue not in axes:
            raise ParameterError(
                "hue", f"{hue!r} is not an axis of this sweep (axes: {', '.join(axes)})")
        if hue == x:
            raise ParameterError("hue", "must be another axis than x")
    for name in select:
        if name not in axes:
            raise ParameterError("sel", f"{name!r} is not an axis of this sweep "
                                        f"(axes: {', '.join(axes)})")
        if name in (x, hue):
            raise ParameterError("sel", f"{name!r} is already plotted as x or hue")
    fixed = {}
    for name in axes:
        if name in (x, hue):
            continue
        fixed[name] = _match(ds, name, select[name]) if name in select else ds[name].values[0]
    sub = ds.sel(fixed) if fixed else ds
    return sub, fixed


def _set_title(ax, ds, fixed, title):
    """The spec's title (or ``title``) and the values of the axes held fixed."""
    parts = [f"{LABELS.get(k, k)} = {_fmt(v)}" for k, v in fixed.items()]
    if title is None:
        title = ds.attrs.get("title", "")
    text = "\n".join(t for t in (title, ", ".join(parts)) if t)
    if text:
        ax.set_title(text, fontsize=9)


def _fmt(value) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.4g}"
    return str(value)


def plot_sweep(ds, x: str, hue: str | None = None, *, select=None, logx: bool | None = None,
               title: str | None = None, theory: bool = True, dsmc: bool = True) -> Figure:
    """gamma = T1/T2 against axis ``x``, one curve per value of axis ``hue``.

    Parameters
    ----------
    ds : a sweep Dataset (:func:`granmix.sweep.run_sweep` / :func:`open_results`).
    x, hue : axis names of the sweep.
    select : {axis: value} for the other axes (default: their first value).
    logx : logarithmic x axis (default: when the axis was a ``log`` range).
    theory, dsmc : draw the theory lines / the DSMC symbols, where present.
    """
    sub, fixed = select_values(ds, x, hue, select)
    fig = Figure(figsize=(5.2, 3.9), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    xs = sub[x].values
    categorical = xs.dtype.kind in "OUS"
    pos = np.arange(len(xs)) if categorical else xs.astype(float)
    hues = list(sub[hue].values) if hue is not None else [None]
    colors = [f"C{i % 10}" for i in range(len(hues))]
    colorbar = None
    if hue is not None and sub[hue].dtype.kind in "iuf" and len(hues) > CONTINUOUS_HUE:
        colorbar, colors = _hue_colours(sub[hue], logx)
    has_theory = theory and "temperature_ratio" in sub
    has_dsmc = dsmc and "dsmc_temperature_ratio" in sub
    if not (has_theory or has_dsmc):
        raise ParameterError("results",
                             "the file holds neither theory nor DSMC temperature ratios")
    for value, color in zip(hues, colors):
        point = sub.sel({hue: value}) if hue is not None else sub
        label = (f"{LABELS.get(hue, hue)} = {_fmt(value)}"
                 if hue is not None and colorbar is None else None)
        if has_theory:
            y = point["temperature_ratio"].values.astype(float)
            if "theory_success" in point:
                y = np.where(point["theory_success"].values.astype(bool), y, np.nan)
            ax.plot(pos, y, color=color, linewidth=1.4, label=label,
                    marker="." if categorical or len(pos) == 1 else None)
            label = None
        if has_dsmc:
            done = point["dsmc_done"].values.astype(bool)
            if "dsmc_success" in point:  # not stationary / no steady state: not a value
                done = done & point["dsmc_success"].values.astype(bool)
            if done.any():
                ax.errorbar(pos[done], point["dsmc_temperature_ratio"].values[done],
                            yerr=point["dsmc_temperature_ratio_err"].values[done],
                            color=color, linestyle="none", marker="o", markersize=4.5,
                            markerfacecolor="none", capsize=2.5, elinewidth=0.9, label=label)
    if categorical:
        ax.set_xticks(pos, [str(v) for v in xs])
    if logx is None:
        logx = (not categorical and sub[x].attrs.get("scale") == "log")
    if logx:
        if categorical or np.any(pos <= 0):
            raise ParameterError("logx", f"the values of {x} are not all > 0")
        ax.set_xscale("log")
    ax.set_xlabel(LABELS.get(x, x))
    ax.set_ylabel(r"$\gamma = T_1/T_2$")
    _set_title(ax, ds, fixed, title)
    ax.grid(True, color="0.88", linewidth=0.6)
    if colorbar is not None:
        fig.colorbar(colorbar, ax=ax, label=LABELS.get(hue, hue))
    if hue is not None or (has_theory and has_dsmc):
        handles, labels = ax.get_legend_handles_labels()
        note = []
        if has_theory and has_dsmc and sub["dsmc_done"].values.any():
            from matplotlib.lines import Line2D

            note = [(Line2D([], [], linestyle="none"), "lines: theory, symbols: DSMC")]
        if handles or note:
            ax.legend([h for h, _ in note] + handles, [t for _, t in note] + labels,
                      fontsize=8, frameon=False)
    return fig


def _theory_variable(ds, closure: str) -> str:
    """The Dataset variable of the theory with ``closure`` (the first closure of the spec
    is stored as ``temperature_ratio``, the others with their name as a prefix)."""
    prefixed = closure.replace("-", "_") + "_temperature_ratio"
    if prefixed in ds:
        return prefixed
    first = "gaussian"
    try:
        import json

        spec = json.loads(ds.attrs.get("spec_json", "{}"))
        first = spec.get("compute", {}).get("closures", ["gaussian"])[0]
    except (ValueError, TypeError, AttributeError, IndexError):
        pass
    if closure == first and "temperature_ratio" in ds:
        return "temperature_ratio"
    raise ParameterError("departure", f"the file holds no theory with closure {closure!r} "
                                      "(sweep with compute.closures)")


def plot_departure_map(ds, x: str, y: str, closure: str = "gaussian", *, select=None,
                       title: str | None = None) -> Figure:
    """Heat map of DSMC - theory (``closure``) over the axes ``x`` and ``y``, the value
    written in each cell; cells without DSMC are left blank."""
    if y is None:
        raise ParameterError("hue", "a departure map needs a second axis (--hue)")
    sub, fixed = select_values(ds, x, y, select)
    if "dsmc_temperature_ratio" not in sub:
        raise ParameterError("results", "the file holds no DSMC temperature ratios")
    name = _theory_variable(sub, closure)
    diff = (sub["dsmc_temperature_ratio"] - sub[name]).transpose(y, x)
    done = sub["dsmc_done"].transpose(y, x).values.astype(bool)
    values = np.where(done, diff.values.astype(float), np.nan)
    fig = Figure(figsize=(5.2, 3.9), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    finite = values[np.isfinite(values)]
    span = float(np.max(np.abs(finite))) if finite.size else 1.0
    image = ax.imshow(values, origin="lower", aspect="auto", cmap="RdBu_r",
                      vmin=-span, vmax=span)
    for (i, j), v in np.ndenumerate(values):
        if np.isfinite(v):
            ax.text(j, i, f"{v:+.4f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(np.arange(values.shape[1]), [_fmt(v) for v in sub[x].values])
    ax.set_yticks(np.arange(values.shape[0]), [_fmt(v) for v in sub[y].values])
    ax.set_xlabel(LABELS.get(x, x))
    ax.set_ylabel(LABELS.get(y, y))
    fig.colorbar(image, ax=ax, label=f"DSMC - theory ({closure})")
    _set_title(ax, ds, fixed, title)
    return fig


def save_sweep_plot(ds, out, x: str, hue: str | None = None, *, departure: str | None = None,
                    force: bool = False, **kwargs) -> Path:
    """Draw with :func:`plot_sweep` (or, with ``departure`` = a closure name,
    :func:`plot_departure_map` over ``x`` and ``hue``) and write ``out`` (.png at
    150 dpi, .pdf or .svg).  An existing ``out`` that granmix did not write (an
    image without its mark) is refused before drawing, unless ``force``."""
    from granmix._atomic import check_writable, is_our_figure

    figure_suffix(out)  # refuse a bad name or an unwritable target before drawing
    check_writable(out, param="out", overwrite=is_our_figure, force=force)
    if departure is not None:
        kwargs.pop("logx", None)
        fig = plot_departure_map(ds, x, hue, departure, **kwargs)
    else:
        fig = plot_sweep(ds, x, hue, **kwargs)
    return write_figure(fig, out, force=force)


def figure_suffix(out, option: str = "out") -> str:
    """The image format of file name ``out`` (png, pdf or svg); ParameterError otherwise."""
    if not os.fspath(out):
        raise ParameterError(f"{option}: give a file path, got ''")
    suffix = Path(out).suffix.lower()
    if suffix not in (".png", ".pdf", ".svg"):
        raise ParameterError(f"{option}: {Path(out).name}: give a .png, .pdf or .svg file name")
    return suffix


def write_figure(fig, out, option: str = "out", force: bool = False) -> Path:
    """Write ``fig`` to ``out`` atomically (:func:`granmix._atomic.save_figure`): .png at
    150 dpi, .pdf or .svg, without creation dates (the same figure gives the same bytes).
    An existing file that granmix did not write is refused (OutputError) unless ``force``."""
    from granmix._atomic import is_our_figure, save_figure

    out = Path(out)
    figure_suffix(out, option)
    save_figure(fig, out, param=option, overwrite=is_our_figure, force=force)
    return out


def _hue_colours(coord, logx):
    """(ScalarMappable for the colour bar, one colour per hue value): viridis over the
    values, on a log scale where the axis was log-spaced and positive."""
    from matplotlib import cm, colors

    values = coord.values.astype(float)
    log = coord.attrs.get("scale") == "log" and np.all(values > 0)
    lo, hi = float(values.min()), float(values.max())
    if hi == lo:
        hi = lo + 1.0
    norm = colors.LogNorm(lo, hi) if log else colors.Normalize(lo, hi)
    mappable = cm.ScalarMappable(norm=norm, cmap="viridis")
    return mappable, [mappable.to_rgba(v) for v in values]
