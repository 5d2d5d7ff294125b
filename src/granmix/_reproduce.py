"""Reproduce Barrat and Trizac (2002) from one call: every figure, every quoted number.

:func:`reproduce` writes, into one folder, for each of the paper's six figures
a PNG, a PDF and a CSV of every curve and point behind it
(``fig1_elastic_bath.*`` ... ``fig6_unequal_alpha_size.*``), a CSV of the
numbers quoted in the paper's text (``quoted_numbers.csv``) and ``report.md``:
the quoted numbers against granmix's values, the experiments, the DSMC
points against the theory, the settings and the timings.

DSMC points are tasks of the run layer (:mod:`granmix.runs`, through
:mod:`granmix.figures._points`), stored on disk as they finish: a second run
reads them back; an interrupted one keeps every finished point.
"""

from __future__ import annotations

import csv
import io
import os
import sys
import time
from dataclasses import dataclass, field
from decimal import ROUND_DOWN, ROUND_HALF_EVEN, Decimal
from pathlib import Path

import numpy as np

from granmix import __version__
from granmix._atomic import atomic_write_text
from granmix.figures._draw import save as save_figure
from granmix.figures._model import DSMCValue
from granmix.figures import Case, theory_gamma
from granmix.figures._points import PointResult, compute_points
from granmix.figures._specs import FEITOSA_MENON, WILDMAN_PARKER
from granmix.figures import build_figures
from granmix.figures._table import write_csv
from granmix.figures._validity import (A2_THRESHOLD, A2_TOLERANCE, CLOSURES_DRAWN, a2_agreement,
                                      closure_stats, departures, figure7, figure8)
from granmix.mixture import ParameterError
from granmix.runs import RunSize, default_workers, run_task

__all__ = ["reproduce", "Reproduction", "QUOTED", "Quoted", "agreement", "QUICK_DSMC",
           "FULL_DSMC", "DEFAULT_CACHE", "DEFAULT_OUT", "default_cache_dir"]

DEFAULT_OUT = "reproduce-out"
DEFAULT_CACHE = ".granmix-cache"

#: DSMC run length per point: ``collisions`` per particle after the burn-in.
QUICK_DSMC = RunSize(particles=2000, collisions=30, burn_in=10)
FULL_DSMC = RunSize(particles=50000, collisions=200)


def default_cache_dir() -> Path:
    """``$GRANMIX_CACHE`` (where set and not empty) or ``.granmix-cache`` in the working
    folder; points go in ``dsmc/``.  An empty variable is unset: it names no folder
    (not the working folder itself)."""
    return Path(os.environ.get("GRANMIX_CACHE", "") or DEFAULT_CACHE)


# ------------------------------------------------------------------ quoted numbers
@dataclass(frozen=True)
class Quoted:
    """A number quoted in the paper's text, as text ("0.66", "~0.9")."""

    description: str
    case: Case
    quoted: str
    where: str


def _wn(mass, size=1.0, alpha=0.9, density=1.0):
    return Case("white-noise", mass, size, density, alpha, alpha, alpha)


def _fc(mass, size=1.0, alpha=0.9, density=1.0):
    return Case("free-cooling", mass, size, density, alpha, alpha, alpha)


GLASS = 1.25  # Wildman and Parker's size ratio, same material: m2/m1 = 1.25^3

#: every number the paper's text quotes for granmix's theory (literature.md section 2)
QUOTED = (
    Quoted("same material, alpha = 0.9, n1 = n2, sigma2/sigma1 = 2 (m2/m1 = 8)",
           _wn(8.0, 2.0), "0.66", "sec. 3.1, fig. 3"),
    Quoted("same material, alpha = 0.9, n1 = n2, sigma2/sigma1 = 3 (m2/m1 = 27)",
           _wn(27.0, 3.0), "0.38", "sec. 3.1, fig. 3"),
    Quoted("sigma1 = sigma2, alpha = 0.9, n1 = n2, m2/m1 = 8", _wn(8.0), "0.59", "sec. 3.1"),
    Quoted("sigma1 = sigma2, alpha = 0.9, n1 = n2, m2/m1 = 27", _wn(27.0), "0.29", "sec. 3.1"),
    Quoted("alpha = 0.85, sigma1 = sigma2, n1 = n2, m2/m1 = 1.09 (glass/aluminium)",
           _wn(1.09, alpha=0.85), "0.98", "sec. 3.2, fig. 4"),
    Quoted("same, free cooling", _fc(1.09, alpha=0.85), "0.99", "sec. 3.2, fig. 4"),
    Quoted("alpha = 0.85, sigma1 = sigma2, n1 = n2, m2/m1 = 3.6 (glass/brass)",
           _wn(3.6, alpha=0.85), "0.7", "sec. 3.2, fig. 4"),
    Quoted("same, free cooling", _fc(3.6, alpha=0.85), "0.82", "sec. 3.2, fig. 4"),
    Quoted("glass, sigma2/sigma1 = 1.25, m2/m1 = 1.25^3, alpha = 0.9, n1 = n2 "
           "(Wildman and Parker setting)", _wn(GLASS**3, GLASS), "~0.9", "sec. 3.2"),
    Quoted("same, free cooling (homogeneous cooling state)", _fc(GLASS**3, GLASS), "~0.96",
           "sec. 3.2"),
)

APPROX_TOLERANCE = 0.015


def agreement(value: float, quoted: str) -> tuple[bool, str]:
    """Whether ``value`` agrees with the quoted text, and how.

    "0.66": the value rounded, or truncated, to the quoted decimals gives
    0.66 (the paper does both: 0.9799 -> 0.98, 0.2981 -> 0.29);
    "~0.9": within 0.015 of 0.9.
    """
    text = quoted.strip()
    if text.startswith("~"):
        target = float(text[1:])
        ok = abs(value - target) < APPROX_TOLERANCE
        return ok, f"within {APPROX_TOLERANCE}" if ok else f"off by more than {APPROX_TOLERANCE}"
    target = Decimal(text)
    exponent = Decimal(1).scaleb(target.as_tuple().exponent)
    v = Decimal(repr(float(value)))
    if v.quantize(exponent, rounding=ROUND_HALF_EVEN) == target:
        return True, "rounds to it"
    if v.quantize(exponent, rounding=ROUND_DOWN) == target:
        return True, "truncates to it"
    return False, "no"


# ------------------------------------------------------------------ the run
@dataclass
class Reproduction:
    """What :func:`reproduce` did."""

    out: Path
    quick: bool
    files: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    points: dict = field(default_factory=dict)  # Case -> PointResult
    quoted: list = field(default_factory=list)  # dicts, one per QUOTED row
    settings: RunSize | None = None
    workers: int = 1
    departures: list = field(default_factory=list)  # one row per DSMC point, both closures

    @property
    def n_cached(self) -> int:
        return sum(1 for p in self.points.values() if p.cached)

    @property
    def report(self) -> Path:
        return self.out / "report.md"


def _quoted_cases(quick: bool) -> list[Case]:
    return [] if quick else [q.case for q in QUOTED]


#: the first line of report.md: a folder whose report.md starts so is a reproduction's
REPORT_TITLE = "# granmix reproduction of Barrat and Trizac (2002)"
#: the first columns of the CSV tables a reproduction writes (figures 1-6, quoted
#: numbers, figures 7-8)
_TABLE_HEADS = (b"figure,panel,", b"description,heating,quoted,",
                b"heating,mass_ratio,diameter_ratio,")


def output_names(specs) -> list[str]:
    """The files a reproduction writes into its folder, by name."""
    from granmix.figures._validity import FIG7_STEM, FIG8_STEM

    stems = [spec.stem for spec in specs] + [FIG7_STEM, FIG8_STEM]
    return ([f"{stem}.{ext}" for stem in stems for ext in ("png", "pdf", "csv")]
            + ["quoted_numbers.csv", "report.md"])


def check_output_folder(out: Path, names, force: bool = False) -> None:
    """Refuse (OutputError naming ``out``) to write into a folder where a file of one
    of ``names`` exists that granmix did not write, unless ``force``.  A folder whose
    report.md is a reproduction's is granmix's (its figures may predate the figures'
    mark); otherwise each such file must be empty or carry granmix's mark (images) or
    header (tables, report)."""
    from granmix._atomic import is_our_figure, is_ours_prefix
    from granmix.errors import OutputError

    if force:
        return
    report_ours = is_ours_prefix(REPORT_TITLE.encode())
    if (out / "report.md").is_file() and report_ours(out / "report.md"):
        return
    tables = is_ours_prefix(*_TABLE_HEADS)
    for name in names:
        path = out / name
        if not path.exists():
            continue
        ours = (report_ours if name == "report.md" else
                tables if name.endswith(".csv") else is_our_figure)
        if not path.is_file() or not ours(path):
            raise OutputError("out", f"{path} exists and was not written by granmix; use "
                                     "--force to replace it, or choose another folder")


def reproduce(out=DEFAULT_OUT, *, quick: bool = False, cache_dir=None, use_cache: bool = True,
              fresh: bool = False, workers: int | None = None, seed: int = 2002,
              dsmc: bool = True, settings: RunSize | None = None,
              point_function=run_task, progress: bool = False,
              log=None, force: bool = False) -> Reproduction:
    """Write the six figures (PNG, PDF, CSV), ``quoted_numbers.csv`` and ``report.md``.

    Parameters
    ----------
    quick : theory everywhere, DSMC for three points with tiny runs.
    cache_dir : root of the DSMC cache (default :func:`default_cache_dir`);
        ``use_cache=False`` runs without one; ``fresh`` recomputes and overwrites.
    workers : processes for the DSMC points (default: the available cores), started
        with ``spawn``: a script that calls this must put its work under
        ``if __name__ == "__main__":``.
    seed : base seed; each point's seed derives from it and the point's parameters.
    dsmc : False draws theory only.
    settings : DSMC run length per point (default QUICK_DSMC or FULL_DSMC).
    log : callable(str) for one-line progress messages (default: none).
    force : replace files of the reproduction's names in ``out`` that granmix did
        not write (by default refused before any work, see :func:`check_output_folder`).
    """
    t_start = time.perf_counter()
    if workers is not None and workers < 1:
        raise ParameterError(f"workers: must be >= 1, got {workers}")
    from granmix._atomic import check_writable
    from granmix._procs import checked_workers

    for name, value in (("out", out), ("cache", cache_dir)):
        if value is not None and not os.fspath(value):  # not the current folder
            raise ParameterError(name, "give a folder path, got ''")
    out = Path(out)
    # before any work: a read-only or full output or cache is one line, not a lost run
    check_writable(out / "report.md", param="out")
    say = log or (lambda msg: None)
    workers = default_workers() if workers is None else checked_workers(int(workers))
    settings = settings or (QUICK_DSMC if quick else FULL_DSMC)
    cache_root = (Path(cache_dir) if cache_dir is not None else default_cache_dir()) / "dsmc" \
        if use_cache else None
    if cache_root is not None:
        check_writable(cache_root / "probe", param="cache")
    run = Reproduction(out=out, quick=quick, settings=settings if dsmc else None,
                       workers=workers)

    t0 = time.perf_counter()
    specs = build_figures(quick)
    run.timings["theory_s"] = time.perf_counter() - t0
    check_output_folder(out, output_names(specs), force)  # before the DSMC points

    cases = [c for spec in specs for c in spec.cases()] + _quoted_cases(quick)
    if dsmc and cases:
        unique = list(dict.fromkeys(cases))
        say(f"DSMC: {len(unique)} points, {settings.particles} particles, "
            f"{settings.collisions} collisions per particle, {workers} worker(s)")
        bar = _progress_bar(len(unique)) if progress else None

        def tick(result: PointResult):
            if bar is not None:
                bar.update(1)

        t0 = time.perf_counter()
        try:
            run.points = compute_points(unique, settings, base_seed=seed, cache_dir=cache_root,
                                        workers=workers, fresh=fresh,
                                        point_function=point_function, progress=tick)
        finally:
            if bar is not None:
                bar.close()
        run.timings["dsmc_s"] = time.perf_counter() - t0
    else:
        run.timings["dsmc_s"] = 0.0

    for spec in specs:
        for _, curve in spec.curves():
            curve.dsmc = [DSMCValue(x, case, run.points[case].gamma, run.points[case].gamma_err,
                                    run.points[case].record)
                          for x, case in zip(curve.dsmc_x, curve.cases()) if case in run.points]

    t0 = time.perf_counter()
    for spec in specs:
        run.files.append(write_csv(spec, out))
        run.files.extend(save_figure(spec, out))
        say(f"wrote {spec.stem}.png/.pdf/.csv")
    run.departures = departures(run.points) if run.points else []
    if run.departures:
        run.files.extend(figure7(run.departures, out))
        run.files.extend(figure8(run.departures, out))
        say("wrote fig7_dsmc_minus_theory and fig8_kurtosis .png/.pdf/.csv")
    run.timings["drawing_s"] = time.perf_counter() - t0

    run.quoted = _quoted_rows(run.points)
    run.files.append(_write_quoted_csv(run.quoted, out))
    run.timings["total_s"] = time.perf_counter() - t_start
    atomic_write_text(run.report, _report(run, specs))
    run.files.append(run.report)
    say(f"wrote {run.report}")
    return run


def _progress_bar(total):
    from tqdm import tqdm

    return tqdm(total=total, desc="DSMC points", unit="pt", file=sys.stderr, leave=False)


def _quoted_rows(points) -> list[dict]:
    rows = []
    for q in QUOTED:
        value = q.case.theory()
        ok, how = agreement(value, q.quoted)
        target = float(q.quoted.lstrip("~"))
        point = points.get(q.case)
        rows.append({"description": q.description, "heating": q.case.heating,
                     "quoted": q.quoted, "granmix": value, "difference": value - target,
                     "agrees": ok, "how": how, "where": q.where,
                     "dsmc": None if point is None else point.gamma,
                     "dsmc_err": None if point is None else point.gamma_err})
    return rows


def _write_quoted_csv(rows, out) -> Path:
    buf = io.StringIO()
    names = ("description", "heating", "quoted", "granmix", "difference", "agrees", "how",
             "where", "dsmc", "dsmc_err")
    writer = csv.DictWriter(buf, fieldnames=names, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row[k] is None else
                             repr(row[k]) if isinstance(row[k], float) else row[k])
                         for k in names})
    path = Path(out) / "quoted_numbers.csv"
    atomic_write_text(path, buf.getvalue())
    return path


# ------------------------------------------------------------------ report.md
def _fmt(x, digits=4):
    return "" if x is None else f"{x:.{digits}f}"


def _report(run: Reproduction, specs) -> str:
    lines = [
        REPORT_TITLE,
        "",
        f"granmix {__version__}; mode: {'quick' if run.quick else 'full'}; "
        "3D, Boltzmann limit (chi_ij = 1), Gaussian kinetic theory (eq:T1T2) solved by "
        "`granmix.theory.steady_state`.",
        "",
        "## Numbers quoted in the paper's text",
        "",
        "A plain value agrees when granmix's value, rounded or truncated to the quoted "
        "decimals, gives it (the paper does both); a value quoted with ~ agrees within "
        f"{APPROX_TOLERANCE}. Difference = granmix - quoted.",
        "",
        "| case | heating | quoted | granmix | difference | agrees | DSMC |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in run.quoted:
        dsmc = "not run" if row["dsmc"] is None else \
            f"{row['dsmc']:.4f} ± {row['dsmc_err']:.4f}"
        lines.append(f"| {row['description']} | {row['heating']} | {row['quoted']} | "
                     f"{row['granmix']:.4f} | {row['difference']:+.4f} | "
                     f"{'yes' if row['agrees'] else 'NO'} ({row['how']}) | {dsmc} |")
    n_ok = sum(r["agrees"] for r in run.quoted)
    lines += ["", f"{n_ok} of {len(run.quoted)} quoted numbers agree.", ""]
    lines += _statements_section()
    lines += _experiments_section()
    lines += _dsmc_section(run, specs)
    lines += _files_section(run, specs)
    return "\n".join(lines) + "\n"


def _statements_section() -> list[str]:
    """Qualitative statements of the paper's text, checked on the theory curves."""
    alpha = np.linspace(0.05, 0.95, 19)
    fig2 = {(m, n2): theory_gamma("white-noise", m, 1.0, n2, alpha, alpha, alpha)[0]
            for m in (2.0, 3.0, 5.0) for n2 in (1 / 3, 1.0, 3.0)}
    decreasing = all(np.all(fig2[(2.0, n2)] > fig2[(3.0, n2)]) and
                     np.all(fig2[(3.0, n2)] > fig2[(5.0, n2)]) for n2 in (1 / 3, 1.0, 3.0))
    rising = all(np.all(fig2[(m, 1 / 3)] < fig2[(m, 1.0)]) and
                 np.all(fig2[(m, 1.0)] < fig2[(m, 3.0)]) for m in (2.0, 3.0, 5.0))
    spread2 = max(float(np.max(fig2[(m, 3.0)] - fig2[(m, 1 / 3)])) for m in (2.0, 3.0, 5.0))
    same = [theory_gamma("white-noise", s**3, s, 1.0, 0.9, 0.9, 0.9)[0] for s in (2.0, 3.0)]
    equal = [theory_gamma("white-noise", s**3, 1.0, 1.0, 0.9, 0.9, 0.9)[0] for s in (2.0, 3.0)]
    mass = np.linspace(1.0, 3.0, 201)
    fig5b = np.array([theory_gamma("white-noise", mass, 1.0, n2, 0.9, 0.7, 0.8)[0]
                      for n2 in (1 / 3, 1.0, 3.0)])
    spread5 = float(np.max(fig5b.max(axis=0) - fig5b.min(axis=0)))
    above = mass[(fig5b[1] > 1.0) & (mass > 1.0)]
    rows = [
        ("gamma decreases with m2/m1 (fig. 2)", "m2/m1 = 2 > 3 > 5 at every alpha and n2/n1",
         decreasing),
        ("gamma slightly increases with n2/n1 (fig. 2)",
         f"n2/n1 = 1/3 < 1 < 3 at every alpha; largest spread {spread2:.3f}", rising),
        ("at sigma1 = sigma2 the same mass ratio gives a lower gamma (sec. 3.1)",
         f"sigma2/sigma1 = 2, 3: {float(same[0]):.3f}, {float(same[1]):.3f}; equal sizes: "
         f"{float(equal[0]):.3f}, {float(equal[1]):.3f}",
         bool(same[0] > equal[0] and same[1] > equal[1])),
        ("reversed alpha set: gamma roughly unaffected by n1/n2 from 1/3 to 3 for "
         "m2/m1 <= 3 (fig. 5b)", f"largest spread {spread5:.3f}", spread5 < 0.03),
        ("gamma can exceed 1 with m2 > m1 (fig. 5b)",
         f"gamma > 1 at n1 = n2 up to m2/m1 = {float(above.max()):.2f}" if above.size else
         "never", bool(above.size)),
    ]
    lines = ["## Statements of the paper's text, checked on the theory", "",
             "| statement | granmix | holds |", "| --- | --- | --- |"]
    lines += [f"| {a} | {b} | {'yes' if ok else 'NO'} |" for a, b, ok in rows]
    return lines + [""]


def _experiments_section() -> list[str]:
    al = theory_gamma("white-noise", 1.09, 1.0, 1.0, 0.85, 0.85, 0.85)[0]
    br = theory_gamma("white-noise", 3.6, 1.0, 1.0, 0.85, 0.85, 0.85)[0]
    glass = [theory_gamma("white-noise", GLASS**3, GLASS, n2, 0.9, 0.9, 0.9)[0]
             for n2 in (1 / 3, 1.0, 3.0)]
    return [
        "## Experiments quoted in the paper",
        "",
        "Values read from the paper's text (no data files); the theory is a zeroth-order "
        "comparison only (schematic restitution coefficients, homogeneous 3D theory against "
        "vibrated 2D and 3D beds).",
        "",
        "| experiment | measured (as quoted) | granmix theory |",
        "| --- | --- | --- |",
        f"| Feitosa and Menon, 2D, glass/aluminium, m2/m1 = 1.09 | very close to 1 | "
        f"{float(al):.3f} (alpha_ij = 0.85) |",
        f"| Feitosa and Menon, 2D, glass/brass, m2/m1 ~ 3.6 | ~0.7 | {float(br):.3f} "
        "(alpha_ij = 0.85) |",
        f"| Wildman and Parker, 3D glass, sigma2/sigma1 = 1.25 | 0.75-0.8, weak dependence on "
        f"n2/n1 | {float(glass[1]):.3f} at n1 = n2; {float(glass[0]):.3f} / "
        f"{float(glass[2]):.3f} at n2/n1 = 1/3 / 3 (alpha = 0.9) |",
        "",
        f"Figures 4 and 5(b) show the Feitosa and Menon points ({FEITOSA_MENON.note}); "
        f"figure 3 shows the Wildman and Parker range as a bar ({WILDMAN_PARKER.note}). "
        "As the paper notes, the theory's weak dependence on n2/n1 in the glass case goes the "
        "opposite way to the measurement: gamma increases with the proportion of large grains "
        f"({float(glass[0]):.4f} < {float(glass[1]):.4f} < {float(glass[2]):.4f}).",
        "",
    ]


def _dsmc_section(run: Reproduction, specs) -> list[str]:
    lines = ["## DSMC points against the theory", ""]
    if not run.points:
        return lines + ["No DSMC points were run.", ""]
    s = run.settings
    lines += [
        f"{len(run.points)} distinct points ({run.n_cached} read from the cache), "
        f"{s.particles} particles, {s.collisions} collisions per particle after the burn-in, "
        f"on {run.workers} worker process(es); error bars are one standard error from the "
        "engine. z = (DSMC - theory) / error.",
        "",
        "| figure | points | largest error bar | largest abs(DSMC - theory) | largest abs(z) |",
        "| --- | --- | --- | --- | --- |",
    ]

    def stats(pairs):
        errs = [p.gamma_err for _, p in pairs]
        diffs = [abs(p.gamma - c.theory()) for c, p in pairs]
        zs = [d / e if e > 0 else float("inf") for d, e in zip(diffs, errs)]
        return len(pairs), max(errs), max(diffs), max(zs)

    worst = []
    for spec in specs:
        pairs = list({d.case: run.points[d.case] for _, c in spec.curves()
                      for d in c.dsmc}.items())
        if pairs:
            n, e, d, z = stats(pairs)
            lines.append(f"| {spec.number} | {n} | {e:.4f} | {d:.4f} | {z:.1f} |")
            case, point = max(pairs, key=lambda cp: abs(cp[1].gamma - cp[0].theory()))
            worst.append((f"figure {spec.number}", case, point))
    pairs = [(q.case, run.points[q.case]) for q in QUOTED if q.case in run.points]
    if pairs:
        n, e, d, z = stats(pairs)
        lines.append(f"| quoted cases | {n} | {e:.4f} | {d:.4f} | {z:.1f} |")
    lines += _closure_section(run, specs)
    if worst:
        lines += ["", "Largest departure in each figure, with the DSMC kurtosis a2 of each "
                  "species (0 for a Gaussian):", ""]
        for where, case, point in worst:
            a2 = point.record.get("a2") or []
            a2_text = ", ".join(f"{a:.3f}" for a in a2 if a is not None)
            lines.append(f"- {where}: {_describe(case)}: DSMC {point.gamma:.4f} ± "
                         f"{point.gamma_err:.4f}, theory {case.theory():.4f}; a2 = {a2_text}")
    rates = [p.record.get("collisions_per_second") for p in run.points.values()
             if p.record.get("collisions_per_second")]
    if rates:
        lines += ["", f"Engine speed: {np.median(rates) / 1e6:.2f} million collisions per "
                  "second per process (median over points, as recorded when each point ran)."]
    lines += ["", "DSMC solves the Boltzmann equation without assuming Gaussian velocities; "
              "departures larger than the error bars measure the Gaussian approximation of the "
              "theory (they grow with a2, largest at low alpha in the elastic-bath model, as the "
              "paper notes for m1 = m2, and larger still for a heavy bath) and, much less, the "
              "finite particle number.", ""]
    return lines


def _closure_section(run: Reproduction, specs) -> list[str]:
    """Per figure, the largest and median |DSMC - theory| and |z| of each closure."""
    rows = {r["case"]: r for r in run.departures}
    if not rows:
        return []
    lines = ["", "Both theories against DSMC (gaussian: eq:T1T2 as in the paper; sonine: the "
             "first Sonine approximation, `closure=\"sonine\"`, docs/sonine.md); "
             "figures 7 and 8 draw these departures and the kurtoses:", "",
             "| figure | points | closure | largest abs(DSMC - theory) | median | "
             "largest abs(z) | median abs(z) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    groups = [(str(spec.number), [rows[d.case] for _, c in spec.curves() for d in c.dsmc
                                  if d.case in rows]) for spec in specs]
    groups.append(("quoted cases", [rows[q.case] for q in QUOTED if q.case in rows]))
    groups.append(("all points", list(rows.values())))
    for name, sub in groups:
        sub = list({id(r): r for r in sub}.values())
        if not sub:
            continue
        for closure in CLOSURES_DRAWN:
            st = closure_stats(sub, closure)
            lines.append(f"| {name} | {st['n']} | {closure} | {st['max_diff']:.4f} | "
                         f"{st['median_diff']:.4f} | {st['max_z']:.1f} | {st['median_z']:.1f} |")
    n, good, worst = a2_agreement(rows.values())
    lines += ["", f"Kurtosis: of the {n} species-points with abs(a2_DSMC) > {A2_THRESHOLD}, "
              f"{good} have the first-Sonine a2 within {A2_TOLERANCE:.0%} of DSMC (largest "
              f"relative departure {worst:.0%}).", ""]
    return lines


def _describe(case: Case) -> str:
    a = (case.alpha11, case.alpha22, case.alpha12)
    alpha = (f"alpha = {a[0]:g}" if a[0] == a[1] == a[2] else
             f"alpha11 = {a[0]:g}, alpha22 = {a[1]:g}, alpha12 = {a[2]:g}")
    return (f"{case.heating}, m2/m1 = {case.mass_ratio:.4g}, sigma2/sigma1 = "
            f"{case.diameter_ratio:.4g}, n2/n1 = {case.number_density_ratio:.4g}, {alpha}")


def _files_section(run: Reproduction, specs) -> list[str]:
    t = run.timings
    lines = ["## Figures", ""]
    for spec in specs:
        lines.append(f"- **Figure {spec.number}** (`{spec.stem}.png`, `.pdf`, `.csv`): "
                     f"{spec.title}. {spec.caption} Thin red lines: the first-Sonine theory.")
    if run.departures:
        lines += ["- **Figure 7** (`fig7_dsmc_minus_theory.png`, `.pdf`, `.csv`): DSMC minus "
                  "theory for the Gaussian (open circles) and first-Sonine (red squares) "
                  "theories, against alpha11 (top) and m2/m1 (bottom), one column per heating.",
                  "- **Figure 8** (`fig8_kurtosis.png`, `.pdf`, `.csv`): the first-Sonine a2 "
                  "of each species against the DSMC kurtosis (filled: species 1, open: "
                  f"species 2; grey band: within {A2_TOLERANCE:.0%})."]
    lines += ["", "## Timings", "",
              f"theory {t.get('theory_s', 0):.1f} s, DSMC {t.get('dsmc_s', 0):.1f} s, "
              f"drawing {t.get('drawing_s', 0):.1f} s, total {t.get('total_s', 0):.1f} s "
              f"({run.workers} worker(s)).", ""]
    return lines
