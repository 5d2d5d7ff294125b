"""The full ``granmix reproduce`` (slow: a few minutes on 2 cores; run with -m slow).

Checks the DSMC points of the full run: error bars far smaller than the
symbols, agreement with the Gaussian theory where the paper finds it, and the
time budget of the issue (10 minutes on 2 cores).
"""

from __future__ import annotations

import pytest

from granmix.figures import Case
from granmix.figures._table import read_csv
from granmix._reproduce import reproduce

pytestmark = pytest.mark.slow

#: largest |DSMC - theory| accepted per figure: the elastic bath departs most at low alpha
#: (non-Gaussian species 1, as the paper notes); free cooling carries a Sonine correction.
TOLERANCE = {1: 0.04, 2: 0.006, 3: 0.006, 4: 0.01, 5: 0.008, 6: 0.008}


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    root = tmp_path_factory.mktemp("full")
    return reproduce(root / "out", cache_dir=root / "cache")


def test_full_run_within_budget(full):
    assert full.timings["total_s"] < 600
    assert all(r["agrees"] for r in full.quoted)
    assert len(full.points) > 100


def test_full_dsmc_points(full):
    # figures 1-6 (figures 7 and 8 are tables of DSMC - theory and of a2, without "kind")
    for path in sorted(full.out.glob("fig[1-6]_*.csv")):
        rows = read_csv(path)
        points = [r for r in rows if r["kind"] == "dsmc"]
        assert points, path
        for r in points:
            fig = int(r["figure"])
            err = float(r["gamma_err"])
            assert 0 < err < 0.003, r  # symbols are about 0.02 tall
            gamma = float(r["gamma"])
            case = Case(r["heating"], *(float(r[k]) for k in (
                "mass_ratio", "diameter_ratio", "number_density_ratio", "alpha11", "alpha22", "alpha12")))
            assert abs(gamma - case.theory()) < TOLERANCE[fig], r
