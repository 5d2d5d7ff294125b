"""Sweeps with both closures: compute.closures stores the first-Sonine theory next to
the Gaussian one."""

import textwrap

import numpy as np
import pytest

from granmix import FreeCooling, Mixture
from granmix.sweep import Grid, load_spec, parse_spec
from granmix.sweep.assemble import assemble
from granmix.sweep.spec import SpecError
from granmix.theory import steady_state

SPEC = textwrap.dedent("""
    [mixture]
    dim = 3
    [heating]
    name = "free-cooling"
    [axes]
    mass_ratio = [2.0, 8.0]
    alpha = [0.6, 0.9]
    [compute]
    closures = ["gaussian", "sonine"]
""")


def test_both_closures_in_one_spec():
    spec = parse_spec(SPEC)
    assert spec.closures == ("gaussian", "sonine")
    theory = Grid(spec).theory()
    ds = assemble(spec, theory, {})
    for i, mr in enumerate((2.0, 8.0)):
        for j, a in enumerate((0.6, 0.9)):
            mix = Mixture.binary(mr, 1.0, 1.0, a)
            g = steady_state(mix, FreeCooling())
            s = steady_state(mix, FreeCooling(), closure="sonine")
            assert ds.temperature_ratio.values[i, j] == pytest.approx(g.temperature_ratio, rel=1e-12)
            assert ds.sonine_temperature_ratio.values[i, j] == pytest.approx(
                s.temperature_ratio, rel=1e-12)
            assert np.allclose(ds.sonine_a2.values[i, j], s.a2, rtol=1e-10)
    assert "a2" not in ds  # the first closure is the Gaussian one
    # a spec without closures keeps its hash
    plain = parse_spec(SPEC.replace('closures = ["gaussian", "sonine"]\n', ""))
    assert plain.closures == ("gaussian",) and plain.hash != spec.hash


def test_bad_closures_name_the_parameter():
    with pytest.raises(SpecError, match="closures"):
        parse_spec(SPEC.replace('"sonine"]', '"sonnine"]'))


def test_validity_map_example_parses():
    from pathlib import Path

    spec = load_spec(Path(__file__).resolve().parent.parent / "examples" / "validity-map.toml")
    assert spec.closures == ("gaussian", "sonine") and spec.dsmc is not None
