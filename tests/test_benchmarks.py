"""The benchmark scripts' own options: a bad value is one argparse error line
naming the option, exit status 2, before anything is built or timed."""

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _md_bench():
    spec = importlib.util.spec_from_file_location("md_bench_under_test", BENCH / "md_bench.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("bad", ["10976", "10976:x", "x:0.3", "10976:0.3:0.6:1", "1:0.3",
                                 "10976:0", "10976:0.5", "10976:nan", "10976:0.3:0",
                                 "10976:0.3:1.5", "10976:0.3:inf", ""])
def test_md_bench_refuses_a_bad_point(bad, capsys):
    mod = _md_bench()
    with pytest.raises(SystemExit) as exc:
        mod.main(["--points", "10976:0.1", bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "error: --points:" in err[-1] and repr(bad) in err[-1]


def test_md_bench_reads_its_points():
    mod = _md_bench()
    import argparse

    ap = argparse.ArgumentParser()
    assert mod.parse_point(ap, "10976:0.45") == (10976, 0.45, 1.0)
    assert mod.parse_point(ap, "4000:0.3:0.6") == (4000, 0.3, 0.6)


def test_md_bench_bare_switches_the_measurements_off():
    """``--bare``: no g(r) sample, histogram or homogeneity index is ever due."""
    mod = _md_bench()

    class Rep:
        gr_every = 5
        ipar = [0] * 11

    r = Rep()
    r.ipar[4], r.ipar[9] = 1, 100
    mod.measurements_off(r)
    assert r.gr_every >= 2**62 and r.ipar[4] == 0 and r.ipar[9] >= 2**62
