"""DSMC physics against exact results and the Gaussian theory (short runs).

Tolerances: 3 standard errors plus, where the theory is the Gaussian
approximation, its own accuracy at alpha = 0.9 (TOL_GAUSS, relative): the
velocity distributions carry a2 ~ 0.01 and the measured ratios differ from
the Gaussian theory by up to ~0.4 % in 3D and ~1 % for 2D free cooling
(docs/dsmc.md).
"""

import json
import math

import numpy as np
import pytest

from granmix import ElasticBath, FreeCooling, GaussianThermostat, Mixture, ParameterError, WhiteNoise
from granmix.dsmc import DSMCResult, default_step, simulate
from granmix.theory import collision_frequency, steady_state

TOL_GAUSS = 0.006


def _close(value, err, target, rel_sys=0.0):
    return abs(value - target) <= 3 * err + rel_sys * abs(target)


def test_elastic_mixture_relaxes_to_equipartition_and_maxwellian():
    mix = Mixture.binary(3.0, 1.5, 1.0, 1.0, dim=3)
    res = simulate(mix, None, particles=10000, collisions=200, burn_in=30, seed=4,
                   initial_temperatures=[0.4, 1.6])
    # energy is conserved: mixture temperature stays at the initial (0.4 + 1.6)/2
    series = res.series.temperatures
    assert np.allclose(series.mean(axis=1), 1.0, rtol=1e-9)
    assert series[0, 0] < 0.85 and series[0, 1] > 1.15        # started out of equipartition
    assert _close(res.temperature_ratio, res.temperature_ratio_err, 1.0)
    assert res.temperature_ratio_err < 0.01
    assert np.all(np.abs(res.a2) <= 3 * res.a2_err + 0.002)
    # histogram of c = v_x/v0 matches the Gaussian exp(-c^2)/sqrt(pi)
    assert np.max(np.abs(res.distribution.histograms - res.distribution.gaussian)) < 0.015
    assert isinstance(res, DSMCResult)


def test_elastic_2d_energy_and_momentum_conserved():
    mix = Mixture.binary(2.0, 1.0, 1.0, 1.0, dim=2)
    res = simulate(mix, None, particles=4000, collisions=50, burn_in=0, seed=2,
                   initial_temperatures=[2.0, 0.5])
    assert np.allclose(res.series.temperatures.mean(axis=1), 1.25, rtol=1e-9)
    assert _close(res.temperature_ratio, res.temperature_ratio_err, 1.0)


@pytest.mark.parametrize("step", [2.0, 10.0])
def test_collision_counts_match_gaussian_rates(step):
    """Accepted collisions per unit time match nu_i (absolute time units).

    Between two sweeps particles leave their class's bound and become hot; a
    third of the collisions at step 10 (a ninth at step 2) involve them, whose
    excess bounds only the overflow stream proposes: without that stream both
    cases fail."""
    mix = Mixture.binary(2.0, 1.3, 2.0, 1.0, dim=3)
    res = simulate(mix, None, particles=6000, collisions=40, burn_in=0, seed=8, step=step)
    c = res.run.collision_counts
    n = np.array([2000, 4000])
    t_total = res.series.time[-1]
    nu = collision_frequency(mix, np.ones(2))
    # per particle of species i: c_ii*2 + c_ij collisions
    per_particle = np.array([2 * c[0, 0] + c[0, 1], 2 * c[1, 1] + c[0, 1]]) / n
    assert np.allclose(per_particle / t_total, nu, rtol=0.02)
    # and the pair split: i-j collisions N_i nu_ij, i-i collisions N_i nu_ii / 2
    chi_sig = mix.pair_correlation * mix.pair_diameter**2 * math.pi  # beta_1 = pi in 3D
    mean_g = np.sqrt(2 / mix.mass[:, None] + 2 / mix.mass[None, :]) * 2 / math.sqrt(math.pi)
    nu_ij = chi_sig * mean_g * mix.number_density[None, :]
    expected = np.array([[n[0] * nu_ij[0, 0] / 2, n[0] * nu_ij[0, 1]],
                         [n[0] * nu_ij[0, 1], n[1] * nu_ij[1, 1] / 2]]) * t_total
    assert np.allclose(c, expected, rtol=0.03)


@pytest.mark.parametrize("alpha", [0.5, 0.8])
def test_monodisperse_white_noise_a2_van_noije_ernst(alpha):
    d = 3
    mix = Mixture.create([1.0], [1.0], [1.0], alpha, dim=d)
    res = simulate(mix, WhiteNoise(), particles=20000, collisions=200, burn_in=20, seed=5)
    a2_vne = 16 * (1 - alpha) * (1 - 2 * alpha**2) / (
        73 + 56 * d - 3 * alpha * (35 + 8 * d) + 30 * alpha**2 * (1 - alpha))
    # first-Sonine accuracy: about 10 % of a2 near alpha = 0.5, plus the error bar
    assert abs(res.a2[0] - a2_vne) <= 3 * res.a2_err[0] + 0.15 * abs(a2_vne) + 0.001
    # and the absolute temperature matches the Gaussian balance m xi0^2 = L
    th = steady_state(mix, WhiteNoise())
    assert _close(res.temperatures[0], res.temperatures_err[0], th.temperatures[0],
                  rel_sys=0.02)
    assert math.isnan(res.temperature_ratio)


@pytest.mark.parametrize("dim", [2, 3, 4])
def test_white_noise_binary_matches_theory(dim):
    # d = 4: the general collision rule, and kicks spanning two draws per particle
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=dim)
    res = simulate(mix, WhiteNoise(), particles=20000, collisions=200, burn_in=20, seed=11)
    th = steady_state(mix, WhiteNoise())
    assert _close(res.temperature_ratio, res.temperature_ratio_err, th.temperature_ratio,
                  TOL_GAUSS)
    for i in range(2):  # absolute temperatures: the Boltzmann equation's time units
        assert _close(res.temperatures[i], res.temperatures_err[i], th.temperatures[i],
                      TOL_GAUSS)
    assert 0.5 < res.run.collisions_per_particle / 200 < 1.5


def test_three_point_and_gaussian_kicks_agree():
    # both kicks have the Gaussian's moments up to the fourth: the same steady
    # state, to the splitting's O(step^2), even at a large step
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
    runs = [simulate(mix, WhiteNoise(), particles=20000, collisions=300, burn_in=20, seed=13,
                     step=1.0, kick=kick) for kick in ("three-point", "gaussian")]
    a, b = runs
    assert abs(a.temperature_ratio - b.temperature_ratio) <= 3 * math.hypot(
        a.temperature_ratio_err, b.temperature_ratio_err) + 2e-4
    for i in range(2):
        assert abs(a.temperatures[i] - b.temperatures[i]) <= 3 * math.hypot(
            a.temperatures_err[i], b.temperatures_err[i]) + 2e-4
        assert abs(a.a2[i] - b.a2[i]) <= 3 * math.hypot(a.a2_err[i], b.a2_err[i]) + 1e-3


@pytest.mark.parametrize("dim", [2, 3])
def test_free_cooling_binary_matches_theory(dim):
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=dim)
    res = simulate(mix, FreeCooling(), particles=20000, collisions=200, burn_in=20, seed=12)
    th = steady_state(mix, FreeCooling())
    tol = TOL_GAUSS if dim == 3 else 2.5 * TOL_GAUSS
    assert _close(res.temperature_ratio, res.temperature_ratio_err, th.temperature_ratio, tol)
    # scaled to mixture temperature 1
    x = mix.number_fraction
    assert np.isclose(np.sum(x * res.temperatures), 1.0, rtol=1e-9)
    # the cooling rate, with the first Sonine correction (1 + 3 a2/16) at most ~1 %
    assert _close(res.cooling_rate, res.cooling_rate_err, th.cooling_rates[0], 0.012)


def test_elastic_bath_matches_biben_cubic():
    mix = Mixture.create([1.0, 2.0], [1.0, 1.0], [1.0, 1.0], {"11": 0.9, "22": 1.0, "12": 1.0})
    res = simulate(mix, ElasticBath(bath=1, temperature=1.5), particles=20000,
                   collisions=200, burn_in=20, seed=13)
    th = steady_state(mix, ElasticBath(bath=1, temperature=1.5))
    assert _close(res.temperature_ratio, res.temperature_ratio_err, th.temperature_ratio,
                  TOL_GAUSS)
    assert abs(res.temperatures[1] - 1.5) < 0.01
    # bath-bath pairs are not simulated (the bath is a fixed Maxwellian)
    assert res.run.collision_counts[1, 1] == 0 and res.run.collision_counts[0, 1] > 0


def test_bmcsl_finite_packing_matches_theory():
    mix = Mixture.binary(2.0, 1.5, 1.0, 0.9, dim=3, correlation="bmcsl", packing=0.2)
    assert mix.pair_correlation[0, 0] > 1.5
    res = simulate(mix, WhiteNoise(), particles=20000, collisions=200, burn_in=20, seed=14)
    th = steady_state(mix, WhiteNoise())
    assert _close(res.temperature_ratio, res.temperature_ratio_err, th.temperature_ratio,
                  TOL_GAUSS)
    for i in range(2):
        assert _close(res.temperatures[i], res.temperatures_err[i], th.temperatures[i],
                      TOL_GAUSS)


def test_same_seed_same_result_bit_for_bit():
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
    a = simulate(mix, WhiteNoise(), particles=3000, collisions=30, burn_in=5, seed=21)
    b = simulate(mix, WhiteNoise(), particles=3000, collisions=30, burn_in=5, seed=21)
    c = simulate(mix, WhiteNoise(), particles=3000, collisions=30, burn_in=5, seed=22)
    assert json.dumps(a.physics()) == json.dumps(b.physics())
    assert json.dumps(a.physics()) != json.dumps(c.physics())


def test_two_workers_combine_replicas():
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
    res = simulate(mix, WhiteNoise(), particles=5000, collisions=100, burn_in=10, seed=3,
                   workers=2)
    assert res.run.replicas == 2 and res.run.workers == 2
    th = steady_state(mix, WhiteNoise())
    assert _close(res.temperature_ratio, res.temperature_ratio_err, th.temperature_ratio,
                  TOL_GAUSS)
    # each replica ran collisions/workers per particle
    assert 40 < res.run.collisions_per_particle < 60
    assert np.isfinite(res.temperature_ratio_err) and res.temperature_ratio_err > 0


def test_to_dict_is_json_ready():
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=2)
    res = simulate(mix, WhiteNoise(), particles=2000, collisions=10, burn_in=2, seed=1)
    d = res.to_dict()
    text = json.dumps(d)
    for key in ("temperature_ratio", "temperature_ratio_err", "temperatures",
                "temperatures_err", "a2", "a2_err", "collisions", "wall_seconds",
                "collisions_per_second", "seed", "particles", "time", "temperature_series",
                "histograms", "gaussian", "histogram_edges"):
        assert key in d
    assert json.loads(text)["seed"] == 1


@pytest.mark.parametrize("kwargs, name", [
    ({"particles": 1}, "particles"),
    ({"particles": 2.5}, "particles"),
    ({"collisions": 0}, "collisions"),
    ({"burn_in": -1}, "burn_in"),
    ({"workers": 0}, "workers"),
    ({"seed": -3}, "seed"),
    ({"step": 0}, "step"),
    ({"samples": -1}, "samples"),
    ({"checkpoint_interval": 0}, "checkpoint_interval"),
    ({"kick": "uniform"}, "kick"),
])
def test_bad_parameters_name_themselves(kwargs, name):
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9)
    with pytest.raises(ParameterError, match=f"^{name}:"):
        simulate(mix, WhiteNoise(), **kwargs)


def test_unsupported_heating_and_batched_mixture():
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9)
    with pytest.raises(ParameterError, match="^heating:"):
        simulate(mix, GaussianThermostat())
    with pytest.raises(ParameterError, match="^heating:"):
        simulate(mix, "white-noise")
    batch = Mixture.binary(np.array([2.0, 3.0]), 1.0, 1.0, 0.9)
    with pytest.raises(ParameterError, match="^mixture:"):
        simulate(batch, WhiteNoise())
    with pytest.raises(ParameterError, match="^particles:"):
        simulate(Mixture.binary(2.0, 1.0, 1e-4, 0.9), WhiteNoise(), particles=1000)


def test_three_species_white_noise_matches_theory():
    mix = Mixture.create([1.0, 2.0, 4.0], [1.0, 1.2, 1.5], [1.0, 0.5, 0.3], 0.85, dim=3)
    res = simulate(mix, WhiteNoise(), particles=15000, collisions=150, burn_in=20, seed=2)
    th = steady_state(mix, WhiteNoise())
    for i in range(3):
        assert _close(res.temperatures[i], res.temperatures_err[i], th.temperatures[i],
                      TOL_GAUSS)
    assert res.run.collision_counts.shape == (3, 3) and np.all(res.run.collision_counts > 0)
    assert np.array_equal(res.run.collision_counts, res.run.collision_counts.T)


def test_a_relaxation_at_the_start_of_the_production_is_no_steady_state():
    """From T = (3, 0.3) with no burn-in the production opens with the relaxation:
    its mean, gamma = 0.86 +- 0.11, is not the steady 0.739.  Each half judged by its
    own error bar (inflated by the relaxation) passed this in 20 of 20 seeds."""
    mix = Mixture.create([1.0, 3.0], [1.0, 1.4], number_density=[1.0, 1.0], restitution=0.8)
    for seed in (0, 1):
        res = simulate(mix, WhiteNoise(), particles=2000, collisions=40, seed=seed,
                       burn_in=0, initial_temperatures=[3.0, 0.3])
        assert not res.success and res.message.startswith("not stationary"), res.message


def test_drift_after_burn_in_is_reported():
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
    # a cold start heating up during a short production: at step 0.5 (20
    # records) the halves differ by z ~ 6.0-6.3 (seeds 1-6); with 30
    # collisions z ~ 4.9, at the threshold of 5
    cold = simulate(mix, WhiteNoise(), particles=4000, collisions=10, burn_in=0, seed=1,
                    initial_temperatures=[0.05, 0.05], step=0.5)
    assert any("increase burn_in" in m for m in cold.messages)
    # a drifting run is no steady-state value: success false, the reason in message
    assert not cold.success and "not stationary" in cold.message
    assert cold.to_dict()["success"] is False
    warm = simulate(mix, WhiteNoise(), particles=4000, collisions=30, burn_in=5, seed=1,
                    step=0.5)
    assert not any("increase burn_in" in m for m in warm.messages)
    assert warm.success


def test_white_noise_step_average_keeps_the_splitting_bias_small():
    """The white-noise temperatures are averages over each step of the split
    dynamics; at step 2 they agree with step 0.25 (measured: +2e-4 in gamma,
    docs/dsmc.md), where the values at the kicks were 6e-3 low."""
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9, dim=3)
    r = {st: simulate(mix, WhiteNoise(), particles=20000, collisions=600, burn_in=20, seed=5,
                      step=st) for st in (0.25, 2.0)}
    diff = r[2.0].temperature_ratio - r[0.25].temperature_ratio
    err = math.hypot(r[2.0].temperature_ratio_err, r[0.25].temperature_ratio_err)
    assert err < 0.0015
    assert abs(diff) < 3 * err + 5e-4
    # the series: step averages at the steps' midpoints
    t = r[2.0].series.time
    assert t[0] > 0 and np.all(np.diff(t) > 0)


def test_default_step_follows_the_dissipation():
    binary = Mixture.binary(2.0, 1.0, 1.0, 0.9)
    assert default_step(binary, WhiteNoise()) == pytest.approx(0.2 / (1 - 0.81))
    # the most inelastic pair sets it
    mixed = Mixture.binary(2.0, 1.0, 1.0, {"11": 0.5, "22": 0.95, "12": 0.9})
    assert default_step(mixed, WhiteNoise()) == pytest.approx(0.2 / 0.75)
    # nearly elastic: capped at the other heatings' step
    assert default_step(Mixture.binary(2.0, restitution=0.99), WhiteNoise()) == 2.0
    assert default_step(Mixture.binary(2.0, restitution=1.0), WhiteNoise()) == 2.0
    assert default_step(binary, FreeCooling()) == default_step(binary, None) == 2.0
    res = simulate(binary, WhiteNoise(), particles=2000, collisions=5, burn_in=0, seed=1)
    assert res.run.step == default_step(binary, WhiteNoise())


def test_white_noise_step_averages_follow_a_relaxation():
    """The white-noise records are averages over each step (the collisions'
    energy changes integrated in time): during the relaxation of an elastic
    mixture (negligible noise) the records of 2-collision steps equal the
    averages over the same intervals of a 0.05-collision-step run.  Measured:
    0.012 at most (the two runs' noise); with the integral's weights reversed
    0.070.  (alpha = 1 - 1e-6: an elastic mixture has no steady state, which
    DSMC refuses; this one relaxes as an elastic one over the run.)"""
    mix = Mixture.binary(3.0, 1.5, 1.0, 1 - 1e-6, dim=3)
    kw = dict(particles=20000, collisions=12, burn_in=0, seed=4,
              initial_temperatures=[0.4, 1.6])
    fine = simulate(mix, WhiteNoise(1e-9), step=0.05, samples=0.05, **kw)
    coarse = simulate(mix, WhiteNoise(1e-9), step=2.0, samples=2.0, **kw)
    # the coarse steps' ends from their midpoints (the first starts at t = 0)
    ends = [0.0]
    for mid in coarse.series.time:
        ends.append(2 * mid - ends[-1])
    for s in range(2):
        for k, (lo, hi) in enumerate(zip(ends[:-1], ends[1:])):
            t = np.linspace(lo, hi, 201)
            ref = np.interp(t, fine.series.time, fine.series.temperatures[:, s]).mean()
            if hi <= fine.series.time[-1]:
                assert abs(coarse.series.temperatures[k, s] - ref) < 0.03
    assert coarse.series.temperatures[0, 0] < 0.7  # the first step is mid-relaxation


def test_simulate_validates_without_building_a_replica(monkeypatch):
    """simulate checks its configuration with the replica's own check (check_config):
    one replica per worker is built, none only to validate, and a bad configuration
    fails with the replica's error before any replica exists."""
    from granmix.dsmc import _engine

    built = []
    init = _engine.Replica.__init__

    def counting(self, config):
        built.append(config.replica)
        init(self, config)

    monkeypatch.setattr(_engine.Replica, "__init__", counting)
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.9)
    res = simulate(mix, WhiteNoise(), particles=200, collisions=2, burn_in=1, seed=3)
    assert built == [0] and res.run.replicas == 1
    built.clear()
    with pytest.raises(ParameterError) as info:
        simulate(mix, WhiteNoise(), particles=3, collisions=2)  # 2 + 1 particles
    assert info.value.param == "particles" and built == []
    cfg = _engine.Config(mixture=mix, heating=WhiteNoise(), particles=3, collisions=2.0,
                         burn_in=1.0, step=1.0, samples=1.0, seed=1, replica=0,
                         initial_temperatures=None, kick="three-point")
    with pytest.raises(ParameterError) as direct:
        _engine.Replica(cfg)
    assert str(direct.value) == str(info.value)
