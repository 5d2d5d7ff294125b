"""``granmix reproduce``: files, CSV data against the theory, report.md, cache, CLI errors.

One ``granmix reproduce --quick`` run per test session (real DSMC engine, tiny
runs); the cache and interruption logic is tested with a fake point function.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granmix import ElasticBath, FreeCooling, Mixture, WhiteNoise
from granmix.errors import RecordWarning
from granmix.figures import Case
from granmix.figures._points import compute_points, point_key, point_seed
from granmix.runs import RunSize as DSMCSettings
from granmix.figures._table import read_csv
from granmix._reproduce import QUOTED, agreement
from granmix.theory import steady_state
from granmix.theory._closed_forms import biben_ratio

STEMS = ("fig1_elastic_bath", "fig2_equal_alpha", "fig3_same_material", "fig4_alpha085",
         "fig5_unequal_alpha_mass", "fig6_unequal_alpha_size")

#: the numbers as the paper's text writes them (literature.md section 2), in QUOTED's order
PAPER_TEXT = ("0.66", "0.38", "0.59", "0.29", "0.98", "0.99", "0.7", "0.82", "~0.9", "~0.96")

HEATINGS = {"white-noise": WhiteNoise(), "free-cooling": FreeCooling(),
            "elastic-bath": ElasticBath(bath=1)}


def _granmix(*args, cwd=None, env=None):
    """Run ``python -m granmix ARGS``; return (completed process, wall seconds)."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "granmix", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)
    return proc, time.perf_counter() - start


@pytest.fixture(scope="session")
def quick(tmp_path_factory):
    """One ``granmix reproduce --quick`` run: (out folder, cache folder, process, seconds)."""
    root = tmp_path_factory.mktemp("reproduce")
    out, cache = root / "out", root / "cache"
    proc, wall = _granmix("reproduce", "--quick", "--out", str(out), "--cache", str(cache),
                          "--no-progress")
    assert proc.returncode == 0, proc.stderr
    return out, cache, proc, wall


def _theory_rows(path):
    return [r for r in read_csv(path) if r["kind"] == "theory"]


def _mixture(row):
    f = {k: float(row[k]) for k in ("mass_ratio", "diameter_ratio", "number_density_ratio",
                                      "alpha11", "alpha22", "alpha12")}
    alpha = {"11": f["alpha11"], "22": f["alpha22"], "12": f["alpha12"]}
    return Mixture.binary(f["mass_ratio"], f["diameter_ratio"], f["number_density_ratio"], alpha)


# ---------------------------------------------------------------- the quick run
def test_quick_run_writes_every_file(quick):
    out, _, proc, wall = quick
    for stem in STEMS:
        png, pdf, csv = (out / f"{stem}.{ext}" for ext in ("png", "pdf", "csv"))
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        assert pdf.read_bytes()[:5] == b"%PDF-", pdf
        assert len(read_csv(csv)) > 100, csv
    assert (out / "report.md").is_file()
    assert (out / "quoted_numbers.csv").is_file()
    assert "10/10 agree" in proc.stdout
    assert wall < 60, f"--quick took {wall:.1f} s"


def test_every_written_file_is_recognised_as_granmix_s(quick):
    """The quick run's folder passes its own ownership test file by file (each
    image carries the mark, each table and the report their headers), so that a
    second run may replace them; and output_names lists exactly the files written."""
    from granmix._atomic import is_our_figure
    from granmix._reproduce import check_output_folder, output_names
    from granmix.figures import build_figures

    out = quick[0]
    names = output_names(build_figures(True))
    assert sorted(names) == sorted(p.name for p in out.iterdir())
    report = out / "report.md"
    kept = report.read_bytes()
    try:
        report.unlink()  # not a reproduction's folder now: each file must be ours
        check_output_folder(out, names)
    finally:
        report.write_bytes(kept)
    assert all(is_our_figure(out / n) for n in names if n.endswith((".png", ".pdf")))


@pytest.mark.parametrize("name", ["report.md", "fig1_elastic_bath.png", "fig2_equal_alpha.csv"])
def test_a_users_file_in_the_folder_is_never_replaced(tmp_path, name):
    """A file of one of the reproduction's names that granmix did not write stops the
    run before any work (one line naming out, exit 2), unless --force; a folder of an
    earlier reproduction (its report.md) is granmix's, figures without the mark too."""
    out = tmp_path / "paper"
    out.mkdir()
    mine = out / name
    mine.write_bytes(b"my own work")
    proc, _ = _granmix("reproduce", "--quick", "--no-dsmc", "--out", str(out), "--no-progress")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith(f"Error: out: {mine} exists and was not written by granmix")
    assert mine.read_bytes() == b"my own work" and sorted(out.iterdir()) == [mine]
    proc, _ = _granmix("reproduce", "--quick", "--no-dsmc", "--out", str(out), "--no-progress",
                       "--force")
    assert proc.returncode == 0 and mine.read_bytes() != b"my own work"
    # an earlier reproduction's folder: its unmarked figure is replaced without --force
    (out / "fig3_same_material.png").write_bytes(b"an old, unmarked figure")
    proc, _ = _granmix("reproduce", "--quick", "--no-dsmc", "--out", str(out), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert (out / "fig3_same_material.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("stem", STEMS)
def test_csv_theory_equals_steady_state(quick, stem):
    """Every 16th theory row of every figure CSV, against steady_state called directly."""
    rows = _theory_rows(quick[0] / f"{stem}.csv")
    series = {r["series"] for r in rows}
    assert len(series) >= 2
    sample = rows[::16]
    for row in sample:
        state = steady_state(_mixture(row), HEATINGS[row["heating"]])
        expected = float(state.temperature_ratio) if state.success else 1.0
        assert float(row["gamma"]) == pytest.approx(expected, rel=1e-10, abs=1e-12), row
        assert row["success"] == "True"
        assert float(row["x"]) == float(row[{"alpha": "alpha11", "alpha11": "alpha11",
                                              "mass_ratio": "mass_ratio",
                                              "diameter_ratio": "diameter_ratio"}[row["x_name"]]])


def test_csv_figure_parameters_follow_the_captions(quick):
    out = quick[0]
    fig3 = _theory_rows(out / "fig3_same_material.csv")
    for row in fig3[::25]:  # same material: m2/m1 = (sigma2/sigma1)^3
        assert float(row["mass_ratio"]) == pytest.approx(float(row["diameter_ratio"]) ** 3)
    fig2 = _theory_rows(out / "fig2_equal_alpha.csv")
    assert {float(r["mass_ratio"]) for r in fig2} == {2.0, 3.0, 5.0}
    assert {round(float(r["number_density_ratio"]), 6) for r in fig2} == {3.0, 1.0, round(1 / 3, 6)}
    fig5 = _theory_rows(out / "fig5_unequal_alpha_mass.csv")
    sets = {(r["panel"], r["alpha11"], r["alpha12"], r["alpha22"]) for r in fig5}
    assert sets == {("a", "0.7", "0.8", "0.9"), ("b", "0.9", "0.8", "0.7")}
    fig6 = _theory_rows(out / "fig6_unequal_alpha_size.csv")
    for row in fig6[::25]:
        assert float(row["number_density_ratio"]) == 1.0
    rhos = {round(float(r["mass_ratio"]) / float(r["diameter_ratio"]) ** 3, 9) for r in fig6}
    assert rhos == {0.5, 1.0, 2.0, 4.0}
    fig4 = read_csv(out / "fig4_alpha085.csv")
    assert {r["heating"] for r in fig4 if r["kind"] == "theory"} == {"white-noise",
                                                                     "free-cooling"}
    exp = [r for r in fig4 if r["kind"] == "experiment"]
    assert sorted(float(r["x"]) for r in exp) == [1.09, 3.6]


def test_csv_eq_biben_rows_match_the_closed_form(quick):
    """Figure 1: the cubic eq:biben (granmix.theory._closed_forms) and the full balance."""
    rows = read_csv(quick[0] / "fig1_elastic_bath.csv")
    theory = {(r["series"], r["x"]): float(r["gamma"]) for r in rows if r["kind"] == "theory"}
    cubic = [r for r in rows if r["kind"] == "eq:biben"]
    assert len(cubic) == len(theory)
    for row in cubic[::10]:
        mr, sr, dr = (float(row[k]) for k in ("mass_ratio", "diameter_ratio", "number_density_ratio"))
        eps = 4.0 / (dr * (1.0 + sr) ** 2)
        alpha = float(row["alpha11"])
        if alpha < 1.0:
            assert float(row["gamma"]) == pytest.approx(float(biben_ratio(mr, alpha, eps)),
                                                        abs=1e-9)
        assert theory[(row["series"], row["x"])] == pytest.approx(float(row["gamma"]),
                                                                  abs=1e-9)
    eps_values = {round(4.0 / (float(r["number_density_ratio"]) * (1 + float(r["diameter_ratio"])) ** 2), 9)
                  for r in cubic if r["panel"] == "a"}
    assert eps_values == {0.1, 0.5, 1.0}


def test_quick_dsmc_points_are_in_the_csvs(quick):
    out = quick[0]
    points = [r for stem in STEMS for r in read_csv(out / f"{stem}.csv") if r["kind"] == "dsmc"]
    assert 1 <= len(points) <= 5
    for row in points:
        gamma, err = float(row["gamma"]), float(row["gamma_err"])
        assert 0 < err < 0.05 and math.isfinite(gamma)
        state = steady_state(_mixture(row), HEATINGS[row["heating"]])
        # tiny runs: only a sanity check (the Gaussian theory is itself approximate)
        assert abs(gamma - float(state.temperature_ratio)) < 0.05 + 5 * err, row
        assert int(row["particles"]) == 2000


# ---------------------------------------------------------------- report.md
def _quoted_table(report: str):
    lines = report.split("## Numbers quoted in the paper's text")[1].split("\n## ")[0]
    rows = [ln for ln in lines.splitlines() if ln.startswith("| ") and "---" not in ln]
    header = [c.strip() for c in rows[0].strip("|").split("|")]
    return [dict(zip(header, (c.strip() for c in ln.strip("|").split("|")))) for ln in rows[1:]]


def _independent_agreement(value: float, quoted: str) -> bool:
    if quoted.startswith("~"):
        return abs(value - float(quoted[1:])) < 0.015
    decimals = len(quoted.split(".")[1])
    unit = 10.0**-decimals
    target = float(quoted)
    rounded = abs(value - target) <= unit / 2 + 1e-12
    truncated = target - 1e-12 <= value < target + unit
    return rounded or truncated


def test_report_quoted_numbers_all_agree(quick):
    report = (quick[0] / "report.md").read_text(encoding="utf-8")
    table = _quoted_table(report)
    assert [row["quoted"] for row in table] == list(PAPER_TEXT)
    for row, quoted in zip(table, QUOTED):
        value = float(row["granmix"])
        case = quoted.case
        state = steady_state(_mixture(case.as_dict()), HEATINGS[case.heating])
        assert value == pytest.approx(float(state.temperature_ratio), abs=5e-5)
        assert row["agrees"].startswith("yes"), row
        assert _independent_agreement(float(state.temperature_ratio), row["quoted"]), row
        diff = float(row["difference"])
        assert diff == pytest.approx(value - float(row["quoted"].lstrip("~")), abs=1.5e-4)
    assert "10 of 10 quoted numbers agree." in report


def test_report_names_experiments_and_settings(quick):
    report = (quick[0] / "report.md").read_text(encoding="utf-8")
    assert "Feitosa and Menon" in report and "Wildman and Parker" in report
    assert "0.75-0.8" in report
    assert "2000 particles, 30 collisions per particle" in report
    for stem in STEMS:
        assert f"`{stem}.png`" in report


def test_report_statements_hold(quick):
    report = (quick[0] / "report.md").read_text(encoding="utf-8")
    section = report.split("## Statements of the paper's text")[1].split("\n## ")[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert len(rows) == 5
    assert all(ln.rstrip().endswith("| yes |") for ln in rows), rows


def test_quoted_numbers_csv(quick):
    rows = read_csv(quick[0] / "quoted_numbers.csv")
    assert [r["quoted"] for r in rows] == list(PAPER_TEXT)
    assert all(r["agrees"] == "True" for r in rows)


# ---------------------------------------------------------------- the cache
def test_second_run_reads_the_cache(quick, tmp_path):
    out, cache, _, _ = quick
    again = tmp_path / "again"
    proc, wall = _granmix("reproduce", "--quick", "--out", str(again), "--cache", str(cache),
                          "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"DSMC points: (\d+) \(\1 cached\)", proc.stdout), proc.stdout
    report = (again / "report.md").read_text(encoding="utf-8")
    dsmc_seconds = float(re.search(r"DSMC ([0-9.]+) s", report).group(1))
    assert dsmc_seconds < 1.0
    for stem in STEMS:
        first = [r for r in read_csv(out / f"{stem}.csv") if r["kind"] == "dsmc"]
        second = [r for r in read_csv(again / f"{stem}.csv") if r["kind"] == "dsmc"]
        assert first == second
        assert (out / f"{stem}.csv").read_bytes() == (again / f"{stem}.csv").read_bytes()


def _fake_point(task):
    """Stands in for the engine: the theory value and a fixed error, instantly."""
    return {"temperature_ratio": task.point.theory(), "temperature_ratio_err": 0.001,
            "temperatures": [1.0, 1.0], "a2": [0.0, 0.0], "collisions": 1,
            "wall_seconds": 0.0, "collisions_per_second": 1.0}


CASES = [Case("white-noise", m, 1.0, 1.0, 0.9, 0.9, 0.9) for m in (1.5, 2.0, 3.0, 4.0)]
TINY = DSMCSettings(particles=100, collisions=5)


def _cache_files(root):
    return sorted(Path(root).rglob("*.json"))


def test_interrupted_run_keeps_finished_points(tmp_path):
    calls = []

    def interrupted(task):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(task.point)
        return _fake_point(task)

    with pytest.raises(KeyboardInterrupt):
        compute_points(CASES, TINY, cache_dir=tmp_path, workers=1, point_function=interrupted)
    assert len(_cache_files(tmp_path)) == 2
    assert not list(tmp_path.rglob("*.tmp"))
    done = []

    def counting(task):
        done.append(task.point)
        return _fake_point(task)

    results = compute_points(CASES, TINY, cache_dir=tmp_path, workers=1, point_function=counting)
    assert done == CASES[2:]
    assert [results[c].cached for c in CASES] == [True, True, False, False]
    assert len(_cache_files(tmp_path)) == 4


def test_parallel_points_match_serial(tmp_path):
    serial = compute_points(CASES, TINY, cache_dir=None, workers=1, point_function=_fake_point)
    parallel = compute_points(CASES, TINY, cache_dir=tmp_path, workers=2,
                              point_function=_fake_point)
    assert {c: r.gamma for c, r in serial.items()} == {c: r.gamma for c, r in parallel.items()}
    assert len(_cache_files(tmp_path)) == len(CASES)


def test_cache_entries_are_keyed_by_parameters_seed_and_version(tmp_path):
    case = CASES[0]
    seed = point_seed(case, 2002)
    key = point_key(case, TINY, seed)
    assert key != point_key(case, TINY, seed + 1)
    assert key != point_key(case, DSMCSettings(particles=101, collisions=5), seed)
    assert key != point_key(CASES[1], TINY, seed)
    assert key != point_key(case, TINY, seed, version="0.0.0")
    assert key != point_key(case, TINY, seed, engine="another engine")
    assert point_seed(case, 2002) != point_seed(case, 2003)
    assert point_seed(case, 2002) != point_seed(CASES[1], 2002)
    compute_points([case], TINY, cache_dir=tmp_path, point_function=_fake_point)
    (entry,) = _cache_files(tmp_path)
    data = json.loads(entry.read_text())["body"]  # a checksummed record
    assert data["key"] == key == entry.stem
    assert data["case"] == case.as_dict() and data["seed"] == seed


def test_corrupt_cache_entry_is_recomputed(tmp_path):
    compute_points(CASES[:1], TINY, cache_dir=tmp_path, point_function=_fake_point)
    (entry,) = _cache_files(tmp_path)
    entry.write_text("{not json")
    with pytest.warns(RecordWarning, match="not valid JSON"):
        results = compute_points(CASES[:1], TINY, cache_dir=tmp_path,
                                 point_function=_fake_point)
    assert not results[CASES[0]].cached
    assert (json.loads(entry.read_text())["body"]["result"]["temperature_ratio"]
            == CASES[0].theory())


# ---------------------------------------------------------------- agreement rule
@pytest.mark.parametrize("value,quoted,ok", [
    (0.6652, "0.66", True), (0.2981, "0.29", True), (0.9799, "0.98", True),
    (0.98996, "0.99", True), (0.7007, "0.7", True), (0.9116, "~0.9", True),
    (0.9697, "~0.96", True), (0.6752, "0.66", False), (0.6549, "0.66", False),
    (0.886, "~0.9", True), (0.88, "~0.9", False), (0.92, "~0.9", False), (0.71, "0.7", True),
    (0.6449, "0.7", False), (0.8, "0.7", False),
])
def test_agreement_rule(value, quoted, ok):
    assert agreement(value, quoted)[0] is ok
    assert _independent_agreement(value, quoted) is ok


# ---------------------------------------------------------------- CLI errors
@pytest.mark.parametrize("args,word", [(["--workers", "0"], "workers"),
                                       (["--bogus"], "bogus"),
                                       (["--seed", "x"], "seed")])
def test_cli_bad_option_is_one_line_exit_2(tmp_path, args, word):
    env = {**os.environ, "GRANMIX_CACHE": str(tmp_path / "cache")}
    proc, _ = _granmix("reproduce", "--out", str(tmp_path / "o"), *args, env=env)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0], proc.stderr
    assert not (tmp_path / "o").exists()


def test_theory_only_run(tmp_path):
    from granmix._reproduce import reproduce

    run = reproduce(tmp_path, quick=True, dsmc=False, use_cache=False)
    assert not run.points
    assert np.all([p.exists() for p in run.files])
    assert "No DSMC points were run." in run.report.read_text()
