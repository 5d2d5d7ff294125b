"""Pair correlations at contact: one-component limits and symmetry."""

import numpy as np
import pytest

from granmix import Mixture, ParameterError
from granmix._correlation import carnahan_starling, henderson


@pytest.mark.parametrize("phi", [1e-9, 0.1, 0.3, 0.5, 0.7])
def test_bmcsl_reduces_to_carnahan_starling(phi):
    m = Mixture.binary(2.0, 1.0, 0.5, 0.9, correlation="bmcsl", packing=phi)
    assert np.allclose(m.pair_correlation, carnahan_starling(phi), rtol=1e-14)
    assert m.packing == pytest.approx(phi)


@pytest.mark.parametrize("phi", [1e-9, 0.2, 0.5, 0.8])
def test_jenkins_mancini_reduces_to_henderson(phi):
    m = Mixture.binary(2.0, 1.0, 3.0, 0.9, dim=2, correlation="jenkins-mancini", packing=phi)
    assert np.allclose(m.pair_correlation, henderson(phi), rtol=1e-14)


def test_bmcsl_mixture_values_by_hand():
    # sigma = (1, 2), n = (0.1, 0.02): compute the three contact values by hand
    m = Mixture.create([1, 8], [1, 2], [0.1, 0.02], 1.0, correlation="bmcsl")
    phi = np.pi / 6 * (0.1 * 1 + 0.02 * 8)
    xi2 = np.pi / 6 * (0.1 * 1 + 0.02 * 4)
    for (i, j), q in {(0, 0): 1.0, (1, 1): 2.0, (0, 1): 2 / 1.5}.items():
        expect = 1 / (1 - phi) + 1.5 * xi2 * q / (1 - phi) ** 2 + 0.5 * (xi2 * q) ** 2 / (1 - phi) ** 3
        assert m.pair_correlation[i, j] == pytest.approx(expect, rel=1e-14)
    assert m.pair_correlation[0, 1] == m.pair_correlation[1, 0]
    # the larger spheres are more correlated at contact
    assert m.pair_correlation[1, 1] > m.pair_correlation[0, 1] > m.pair_correlation[0, 0]


def test_packing_fraction_geometry():
    m = Mixture.create([1, 1], [1, 2], [0.3, 0.1], dim=2)
    assert m.packing == pytest.approx(np.pi / 4 * (0.3 + 0.4))
    m = Mixture.create([1, 1], [1, 1], [1, 1], dim=1)
    assert m.packing == pytest.approx(2.0)


def test_dense_models_check_dimension_and_close_packing():
    with pytest.raises(ParameterError, match="^chi: 'bmcsl' is for 3D"):
        Mixture.binary(1, 1, 1, 0.9, dim=2, correlation="bmcsl", packing=0.2)
    with pytest.raises(ParameterError, match="^chi: 'jenkins-mancini' is for 2D"):
        Mixture.binary(1, 1, 1, 0.9, dim=3, correlation="jenkins-mancini", packing=0.2)
    with pytest.raises(ParameterError, match="^packing: .*close packing 0.74048 in 3D"):
        Mixture.binary(1, 1, 1, 0.9, correlation="bmcsl", packing=0.75)
    with pytest.raises(ParameterError, match="^packing: .*close packing 0.9069"):
        Mixture.binary(1, 1, 1, 0.9, dim=2, correlation="jenkins-mancini", packing=0.95)
    with pytest.raises(ParameterError, match="^chi: unknown model"):
        Mixture.binary(1, 1, 1, 0.9, correlation="percus")
    # at close packing itself the two numbers read alike (0.61685 "past" 0.6169 before)
    from granmix.mixture import close_packing
    with pytest.raises(ParameterError, match=r"^packing: 0\.61685 is at or past close "
                                             r"packing 0\.61685 in 4D"):
        Mixture.binary(1, 1, 1, 0.9, dim=4, correlation="bmcsl", packing=close_packing(4))
