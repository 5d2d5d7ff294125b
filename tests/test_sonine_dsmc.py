"""The first-Sonine theory against granmix's own DSMC (independent: DSMC assumes no
velocity distribution).  Short runs in CI; more points behind the slow marker."""

import numpy as np
import pytest

from granmix import ElasticBath, FreeCooling, Mixture, WhiteNoise
from granmix.dsmc import simulate
from granmix.theory import steady_state


def _compare(mixture, heating, particles, collisions, seed):
    run = simulate(mixture, heating, particles=particles, collisions=collisions, seed=seed)
    gauss = steady_state(mixture, heating)
    son = steady_state(mixture, heating, closure="sonine")
    assert son.success
    return run, gauss, son


@pytest.mark.parametrize("case", [
    # the hardest case of the reproduction: a heavy elastic bath, alpha11 = 0 (DSMC a2 = 0.30)
    (Mixture.binary(8.0, 1.0, 1.0, {"11": 0.0, "22": 1.0, "12": 1.0}), ElasticBath(bath=1), 101),
    # one material, two sizes, free cooling (DSMC 0.7386, Gaussian 0.7235)
    (Mixture.binary(8.0, 2.0, 1.0, 0.8), FreeCooling(), 102),
])
def test_sonine_beats_gaussian_against_short_dsmc(case):
    mixture, heating, seed = case
    run, gauss, son = _compare(mixture, heating, 6000, 60, seed)
    err = run.temperature_ratio_err
    d_son = abs(run.temperature_ratio - son.temperature_ratio)
    d_gauss = abs(run.temperature_ratio - gauss.temperature_ratio)
    assert d_son < 4 * err + 0.005, (d_son, err)
    assert d_gauss > 2 * d_son
    # the kurtosis of the species with the largest one
    k = int(np.argmax(np.abs(son.a2)))
    assert abs(son.a2[k] - run.a2[k]) < 0.4 * abs(run.a2[k])


SLOW_CASES = [
    # one material, free cooling (the target: within 0.006 of DSMC)
    *[(Mixture.binary(s**3, s, 1.0, a), FreeCooling(), 0.006)
      for s in (1.5, 2.0) for a in (0.6, 0.8, 0.9)],
    (Mixture.binary(2.0, 1.0, 1.0, {"11": 0.25, "22": 1.0, "12": 1.0}), ElasticBath(bath=1), 0.002),
    (Mixture.binary(5.0, 1.2, 0.2, 0.5), WhiteNoise(), 0.002),
    (Mixture.binary(4.0, 2.0, 0.5, 0.6, dim=2), WhiteNoise(), 0.003),
    (Mixture.binary(4.0, 2.0, 1.0, 0.7, dim=2), FreeCooling(), 0.006),
]


@pytest.mark.slow
@pytest.mark.parametrize("k", range(len(SLOW_CASES)))
def test_sonine_against_dsmc_slow(k):
    mixture, heating, tol = SLOW_CASES[k]
    run, gauss, son = _compare(mixture, heating, 30000, 300, 500 + k)
    err = run.temperature_ratio_err
    assert abs(run.temperature_ratio - son.temperature_ratio) < tol + 3 * err
    for i in range(2):
        if abs(run.a2[i]) > 0.01:
            assert abs(son.a2[i] - run.a2[i]) < 0.4 * abs(run.a2[i]) + 3 * run.a2_err[i]
