"""DSMC checked by routes independent of the kinetic theory's closures: symmetries
of the mixture (relabelled and identical species), the tracer limit, and the
homogeneous cooling state's link between cooling rate and kurtosis.

Each run is short (2e4-4e4 particles, a few hundred collisions per particle);
the tolerances are 4 standard errors of the runs themselves.
"""

import math

import numpy as np
import pytest

from granmix import ElasticBath, FreeCooling, Mixture, WhiteNoise
from granmix.dsmc import simulate
from granmix.theory import steady_state

Z = 4.0


def _within(a, a_err, b, b_err=0.0):
    return abs(a - b) <= Z * math.hypot(a_err, b_err)


def test_relabelled_species_give_the_inverse_ratio():
    """Swapping the order of the species (masses 1 and 50, unequal diameters,
    fractions and restitutions, 2D white noise) gives 1/gamma and the same
    species temperatures and a2, although the Gaussian theory is 7 % off here."""
    alpha = np.array([[0.5, 0.7], [0.7, 0.9]])
    a = Mixture.create([1.0, 50.0], [1.0, 2.0], [0.8, 0.2], alpha, dim=2)
    b = Mixture.create([50.0, 1.0], [2.0, 1.0], [0.2, 0.8], alpha[::-1, ::-1].copy(), dim=2)
    ra = simulate(a, WhiteNoise(), particles=20000, collisions=400, seed=3)
    rb = simulate(b, WhiteNoise(), particles=20000, collisions=400, seed=4)
    assert ra.success and rb.success
    inv, inv_err = 1.0 / rb.temperature_ratio, rb.temperature_ratio_err / rb.temperature_ratio**2
    assert _within(ra.temperature_ratio, ra.temperature_ratio_err, inv, inv_err)
    for s in (0, 1):
        assert _within(ra.temperatures[s], ra.temperatures_err[s],
                       rb.temperatures[1 - s], rb.temperatures_err[1 - s])
        assert _within(ra.a2[s], ra.a2_err[s], rb.a2[1 - s], rb.a2_err[1 - s])
    # the light species is strongly non-Gaussian: the check is not trivial
    assert ra.a2[0] > 0.2
    gauss = float(steady_state(a, WhiteNoise()).temperature_ratio)
    assert abs(ra.temperature_ratio - gauss) > 20 * ra.temperature_ratio_err


@pytest.mark.parametrize("dim", [2, 3])
def test_two_identical_species_stay_equal(dim):
    """Two copies of one species (fractions 0.7/0.3, alpha = 0.3, free cooling):
    gamma = 1 and equal a2, and a2 that of the one-species gas."""
    mix = Mixture.create([1.0, 1.0], [1.0, 1.0], [0.7, 0.3], 0.3, dim=dim)
    one = Mixture.create([1.0], [1.0], [1.0], 0.3, dim=dim)
    r = simulate(mix, FreeCooling(), particles=20000, collisions=400, seed=5)
    r1 = simulate(one, FreeCooling(), particles=20000, collisions=400, seed=6)
    assert r.success and r1.success
    assert _within(r.temperature_ratio, r.temperature_ratio_err, 1.0)
    assert _within(r.a2[0], r.a2_err[0], r.a2[1], r.a2_err[1])
    assert _within(r.a2[0], r.a2_err[0], r1.a2[0], r1.a2_err[0])
    assert _within(r.cooling_rate, r.cooling_rate_err, r1.cooling_rate, r1.cooling_rate_err)
    assert r1.a2[0] > 0.05


@pytest.mark.parametrize("alpha", [0.5, 0.9])
def test_cooling_rate_carries_the_measured_kurtosis(alpha):
    """Homogeneous cooling state of one species (3D): the measured cooling rate is
    the Gaussian one times (1 + 3 a2/16) with the *measured* a2 (van Noije and
    Ernst's first-Sonine cooling rate), and a2 lies between the first-Sonine value
    (their formula) and the next order's."""
    mix = Mixture.create([1.0], [1.0], [1.0], alpha, dim=3)
    r = simulate(mix, FreeCooling(), particles=40000, collisions=300, seed=7)
    assert r.success
    zeta0 = float(np.asarray(steady_state(mix, FreeCooling()).cooling_rates)[0])
    a2, a2_err = float(r.a2[0]), float(r.a2_err[0])
    assert _within(r.cooling_rate, r.cooling_rate_err,
                   zeta0 * (1 + 3 * a2 / 16), zeta0 * 3 * a2_err / 16)
    d = 3
    a2_vne = 16 * (1 - alpha) * (1 - 2 * alpha**2) / (
        9 + 24 * d - alpha * (41 - 8 * d) + 30 * alpha**2 * (1 - alpha))
    first = float(np.asarray(steady_state(mix, FreeCooling(), closure="sonine").a2)[0])
    second = float(np.asarray(steady_state(mix, FreeCooling(), closure="sonine-a3").a2)[0])
    assert first == pytest.approx(a2_vne, rel=1e-6)
    # the measured a2 lies between the first- and second-order Sonine values
    assert min(first, second) - Z * a2_err <= a2 <= max(first, second) + Z * a2_err
    # the Sonine factor itself is resolved at alpha = 0.5
    if alpha == 0.5:
        assert r.cooling_rate - zeta0 > 5 * r.cooling_rate_err


def test_tracer_like_fraction_meets_the_tracer_limit():
    """1 % of species 1 in an elastic bath of species 2 (alpha12 = 0.6,
    m2/m1 = 5, tracer-tracer collisions elastic): gamma is the tracer's closed
    form (1 + alpha12)/(2 + (m2/m1)(1 - alpha12)) = 0.4."""
    alpha = np.array([[1.0, 0.6], [0.6, 1.0]])
    mix = Mixture.create([1.0, 5.0], [1.0, 1.0], [0.01, 0.99], alpha, dim=3)
    r = simulate(mix, ElasticBath(bath=1), particles=40000, collisions=300, seed=8)
    assert r.success
    assert _within(r.temperature_ratio, r.temperature_ratio_err, (1 + 0.6) / (2 + 5 * 0.4))
    assert _within(r.temperatures[1], r.temperatures_err[1], 1.0)


@pytest.mark.slow
def test_error_bars_of_a_heavy_species_over_seeds():
    """Free cooling, m2/m1 = 50, 300 collisions per particle: the heavy grains'
    temperature relaxes over tens of collisions, longer than the 8-collision
    blocks.  The quoted error of gamma against the scatter of 20 seeds: 2.1-2.4
    times too small from the full blocks alone, 1.6 with the blocked error."""
    mix = Mixture.binary(50.0, 2.0, 0.25, 0.8, dim=3)
    runs = [simulate(mix, FreeCooling(), particles=20000, collisions=300, seed=s)
            for s in range(1, 21)]
    ratios = np.array([r.temperature_ratio for r in runs])
    quoted = np.mean([r.temperature_ratio_err for r in runs])
    assert np.std(ratios, ddof=1) / quoted < 1.8


@pytest.mark.parametrize("dim,correlation", [(3, "bmcsl"), (2, "jenkins-mancini"), (4, "boltzmann")])
def test_enskog_collision_counts_per_pair_of_three_species(dim, correlation):
    """Elastic, three species of unequal masses, diameters and fractions (packing
    0.3 where chi is not 1): the accepted collisions of every pair over the run
    are N_i t n_j chi_ij sigma_ij^(d-1) beta_1 <g_ij> (i-i pairs: half), with
    beta_1 = pi^((d-1)/2)/Gamma((d+1)/2) and <g_ij> = sqrt(2T/m_i + 2T/m_j)
    Gamma((d+1)/2)/Gamma(d/2) at the Maxwellian T = 1, written out here."""
    mix = Mixture.create([1.0, 4.0, 0.3], [1.0, 1.6, 0.6], [0.5, 0.2, 0.3], 1.0, dim=dim,
                         correlation=correlation, packing=0.3 if correlation != "boltzmann"
                         else None)
    res = simulate(mix, None, particles=9000, collisions=40, burn_in=0, seed=9)
    c = np.asarray(res.run.collision_counts, dtype=float)
    n = np.array([4500, 1800, 2700])
    chi = np.asarray(mix.pair_correlation)
    if correlation != "boltzmann":
        assert np.all(chi > 1.2)
    sig = (mix.diameter[:, None] + mix.diameter[None, :]) / 2
    mean_g = (np.sqrt(2 / mix.mass[:, None] + 2 / mix.mass[None, :])
              * math.gamma((dim + 1) / 2) / math.gamma(dim / 2))
    beta_1 = math.pi ** ((dim - 1) / 2) / math.gamma((dim + 1) / 2)
    nu_ij = chi * sig ** (dim - 1) * beta_1 * mean_g * mix.number_density[None, :]
    expected = n[:, None] * nu_ij * res.series.time[-1]
    expected[np.diag_indices(3)] /= 2
    # 4 Poisson standard deviations of each count (the smallest about 5000)
    assert np.all(np.abs(c - expected) < 4 * np.sqrt(expected))
    assert np.allclose(c, c.T)
