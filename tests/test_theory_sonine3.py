"""The second-Sonine-order closure ("sonine-a3"): each result checked by an independent route."""

import math

import numpy as np
import pytest

from granmix import (ElasticBath, EnergyInput, FreeCooling, GaussianThermostat, Mixture,
                     Tracer, WhiteNoise)
from granmix.heating import HEATINGS
from granmix.theory import CLOSURES, steady_state
from granmix.theory._sonine import collision_moments, sonine_residuals
from granmix.theory._sonine3 import _pair_arrays, collision_moments3, sonine3_residuals


def sonine(p, x, dim):
    if p == 2:
        return x * x / 2 - (dim + 2) * x / 2 + dim * (dim + 2) / 8
    return (-x**3 / 6 + (dim + 4) * x**2 / 4 - (dim + 2) * (dim + 4) * x / 8
            + dim * (dim + 2) * (dim + 4) / 48)


def monte_carlo_terms(rng, dim, m, T, alpha, n_samples):
    """The five terms (1, a2_i, a2_j, a3_i, a3_j) of <v^2>, <v^4>, <v^6> gained per unit
    time by species 0 from collisions with species 1 (unit density, diameter, chi), by
    sampling velocities with the Maxwellians and Sonine polynomials as weights and collision
    vectors uniform on the whole sphere.  Returns (estimates, standard errors, mean
    |integrand|), each (3, 5)."""
    th = 2.0 * np.asarray(T) / np.asarray(m)
    # importance sampling: velocities from Gaussians twice as wide, reweighted to the
    # Maxwellians (the v^6 S3 integrands have heavy tails)
    wide = 2.0
    v1 = rng.normal(size=(n_samples, dim)) * math.sqrt(wide * th[0] / 2)
    v2 = rng.normal(size=(n_samples, dim)) * math.sqrt(wide * th[1] / 2)
    s = rng.normal(size=(n_samples, dim))
    s /= np.linalg.norm(s, axis=1)[:, None]
    sg = np.einsum("ka,ka->k", s, v1 - v2)
    x1 = np.sum(v1**2, 1) / th[0]
    x2 = np.sum(v2**2, 1) / th[1]
    importance = wide ** dim * np.exp(-(x1 + x2) * (1 - 1 / wide))
    v1p = v1 - (m[1] / (m[0] + m[1])) * (1 + alpha) * sg[:, None] * s
    area = 2 * math.pi ** (dim / 2) / math.gamma(dim / 2)
    weights = (1.0, sonine(2, x1, dim), sonine(2, x2, dim), sonine(3, x1, dim),
               sonine(3, x2, dim))
    est, err, size = np.empty((3, 5)), np.empty((3, 5)), np.empty((3, 5))
    for k, power in enumerate((1, 2, 3)):
        base = (area * importance * (sg > 0) * sg
                * (np.sum(v1p**2, 1) ** power - np.sum(v1**2, 1) ** power))
        for t, w in enumerate(weights):
            val = base * w
            est[k, t] = val.mean()
            err[k, t] = val.std() / math.sqrt(n_samples)
            size[k, t] = np.abs(val).mean()
    return est, err, size


def exact_terms(mix, T):
    """The same five terms from collision_moments3 (the 0 <- 1 pair only)."""
    out = np.empty((3, 5))
    units = [((0, 0), (0, 0)), ((1, 0), (0, 0)), ((0, 1), (0, 0)), ((0, 0), (1, 0)),
             ((0, 0), (0, 1))]
    for t, (a2, a3) in enumerate(units):
        out[:, t] = [m[0] for m in collision_moments3(mix, T, a2, a3, number_density=[0.0, 1.0])]
    out[:, 1:] -= out[:, :1]
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_moments_equal_their_monte_carlo_integrals(dim):
    rng = np.random.default_rng(77 + dim)
    for m, T, alpha in [((1.0, 4.0), (1.7, 0.3), 0.7), ((2.0, 1.0), (1.0, 0.8), 0.2)]:
        mix = Mixture.create(list(m), number_density=[1.0, 1.0], restitution=alpha, dim=dim)
        est, err, size = monte_carlo_terms(rng, dim, m, T, alpha, 400_000)
        exact = exact_terms(mix, T)
        assert np.all(np.abs(exact - est) < 5 * err), (exact, est, err)
        # the check has teeth: a term wrong by its integrand's mean size shows
        assert np.all(5 * err < size), err / size


def test_first_sonine_part_equals_the_first_sonine_tables():
    mix = Mixture.create([1.0, 3.0, 0.4], [1.0, 1.5, 0.7], [1.0, 0.5, 2.0],
                         {"11": 0.6, "22": 0.8, "33": 0.9, "12": 0.7, "13": 0.5, "23": 0.95},
                         dim=3, correlation="bmcsl", packing=0.2)
    T = np.array([0.7, 1.3, 2.1])
    a2 = np.array([0.05, -0.03, 0.1])
    m2, m4, _ = collision_moments3(mix, T, a2, np.zeros(3))
    r2, r4 = collision_moments(mix, T, a2, form="linear")
    assert np.allclose(m2, r2, rtol=1e-12) and np.allclose(m4, r4, rtol=1e-12)


def test_a3_zero_gives_the_first_sonine_equations():
    # the second- and fourth-moment rows of the residuals at a3 = 0 are sonine-linear's
    for heating in (WhiteNoise(), FreeCooling(), ElasticBath(bath=1)):
        mix = Mixture.binary(5.0, 1.7, 0.6, {"11": 0.5, "22": 0.8, "12": 0.7})
        w, b = _pair_arrays(mix)
        theta = np.array([[0.8, 0.3]])
        a2 = np.array([[0.04, -0.02]])
        h2 = np.array([[1.0, 2.0]])
        mine = sonine3_residuals(theta, a2, np.zeros((1, 2)), w[None], b[None], 3, heating, h2)
        ref = sonine_residuals(theta, a2, w[None], b[None], 3, heating, h2, None, "linear")
        assert np.allclose(mine[:, :4], ref, rtol=1e-12, atol=1e-15)


def test_one_species_structure():
    # one species: the cooling rate gains the factor (1 + 3 a2/16 + a3/64) in every d
    # (independently resolved by the Monte Carlo test), and the v^6 moment of the
    # elastic gas vanishes for a Maxwellian
    for dim in (2, 3, 4):
        mix = Mixture.create([1.0], restitution=0.6, dim=dim)
        base = collision_moments3(mix, [1.0], [0.0], [0.0])
        for a2, a3 in ((0.1, 0.0), (0.0, 0.2), (-0.05, 0.07)):
            m2 = collision_moments3(mix, [1.0], [a2], [a3])[0]
            assert m2[0] / base[0][0] == pytest.approx(1 + 3 * a2 / 16 + a3 / 64, rel=1e-12)
        elastic = collision_moments3(Mixture.create([1.0], restitution=1.0, dim=dim), [1.0],
                                     [0.0], [0.0])
        assert all(abs(m[0]) < 1e-13 for m in elastic)


def test_sixth_moment_inputs_against_simulation():
    # white noise: Ito's rule checked by kicking a Sonine-weighted sample; the thermostat
    # by the rescaling of a sample.  <v^6>/<v^6>_M = 1 + 3 a2 - a3 by quadrature.
    rng = np.random.default_rng(5)
    dim, theta, dt = 3, 1.3, 1e-3
    v = rng.normal(size=(2_000_000, dim)) * math.sqrt(theta / 2)
    x = np.sum(v**2, 1) / theta
    a2, a3 = 0.15, -0.2
    w = 1 + a2 * sonine(2, x, dim) + a3 * sonine(3, x, dim)
    v6 = np.mean(w * np.sum(v**2, 1) ** 3)
    exact_v6 = dim * (dim + 2) * (dim + 4) * theta**3 / 8 * (1 + 3 * a2 - a3)
    assert v6 == pytest.approx(exact_v6, rel=0.02)
    # white noise: one kick of variance xi0^2 dt, antithetic (+kick and -kick) so that the
    # terms odd in the kick, of zero mean, do not swamp the O(dt) change
    xi2 = 0.7
    kick = rng.normal(size=v.shape) * math.sqrt(xi2 * dt)
    p6 = 0.5 * (np.sum((v + kick) ** 2, 1) ** 3 + np.sum((v - kick) ** 2, 1) ** 3)
    rate = np.mean(w * (p6 - np.sum(v**2, 1) ** 3)) / dt
    h2 = dim * xi2
    pred = WhiteNoise(xi2).sixth_moment_input(dim, np.array([theta]), np.array([a2]),
                                              np.array([a3]), np.array([h2]))[0]
    assert rate == pytest.approx(pred, rel=0.05)
    # thermostat: d<v^6>/dt = 3 zeta <v^6> with h2 = zeta <v^2>
    zeta = 0.4
    pred = GaussianThermostat().sixth_moment_input(dim, np.array([theta]), np.array([a2]),
                                                   np.array([a3]),
                                                   np.array([zeta * dim * theta / 2]))[0]
    assert pred == pytest.approx(3 * zeta * exact_v6, rel=1e-12)
    assert FreeCooling().sixth_moment_input(dim, theta, a2, a3, 1.0) == pytest.approx(
        GaussianThermostat().sixth_moment_input(dim, theta, a2, a3, 1.0))
    for cls in HEATINGS.values():
        assert hasattr(cls, "sixth_moment_input"), cls


def test_registered_and_reported():
    assert "sonine-a3" in CLOSURES
    res = steady_state(Mixture.binary(8.0, 2.0, 1.0, 0.8), FreeCooling(), closure="sonine-a3")
    assert res.success and res.closure == "sonine-a3"
    assert np.all(res.a3 < 0) and "a3" in res.to_dict()
    assert np.all(steady_state(Mixture.binary(8.0, 2.0, 1.0, 0.8), FreeCooling()).a3 == 0)


@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling()])
def test_elastic_limit(heating):
    mix = Mixture.binary(4.0, 1.5, 0.7, {"11": 1.0, "22": 1.0, "12": 1.0})
    res = steady_state(mix, ElasticBath(temperature=2.0), closure="sonine-a3")
    assert res.success and abs(res.temperature_ratio - 1) < 1e-12
    assert np.all(np.abs(res.a2) < 1e-12) and np.all(np.abs(res.a3) < 1e-12)
    # a2 and a3 vanish linearly as alpha -> 1
    vals = np.array([steady_state(Mixture.binary(3.0, 1.2, 1.0, 1 - e), heating,
                                  closure="sonine-a3").a3 for e in (1e-3, 1e-4)])
    assert np.all(np.abs(vals[1]) < 1e-4)
    assert np.allclose(vals[0] / vals[1], 10.0, rtol=2e-2)


@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling()])
def test_relabelling_symmetry(heating):
    alpha = {"11": 0.6, "22": 0.85, "12": 0.75}
    swapped = {"11": 0.85, "22": 0.6, "12": 0.75}
    a = steady_state(Mixture.create([1.0, 3.0], [1.0, 1.4], [1.0, 0.5], alpha), heating,
                     closure="sonine-a3")
    b = steady_state(Mixture.create([3.0, 1.0], [1.4, 1.0], [0.5, 1.0], swapped), heating,
                     closure="sonine-a3")
    assert a.success and b.success
    assert a.temperature_ratio * b.temperature_ratio == pytest.approx(1.0, rel=1e-10)
    assert np.allclose(a.a3, b.a3[::-1], rtol=1e-9, atol=1e-13)
    assert np.allclose(a.a2, b.a2[::-1], rtol=1e-9, atol=1e-13)


@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling()])
def test_three_species_with_two_identical_reduce_to_two(heating):
    two = steady_state(Mixture.create([1.0, 4.0], [1.0, 1.6], [0.4, 0.6], 0.7, dim=2), heating,
                       closure="sonine-a3")
    three = steady_state(Mixture.create([1.0, 4.0, 4.0], [1.0, 1.6, 1.6], [0.4, 0.2, 0.4], 0.7,
                                        dim=2), heating, closure="sonine-a3")
    assert two.success and three.success
    assert three.temperatures[1] / three.temperatures[0] == pytest.approx(
        two.temperatures[1] / two.temperatures[0], rel=1e-9)
    assert np.allclose(three.a3[[0, 1, 2]], two.a3[[0, 1, 1]], rtol=1e-8, atol=1e-13)


def test_every_heating_and_chi_model_solves_and_balances():
    mix = Mixture.binary(2.0, 1.3, 0.7, 0.75, correlation="bmcsl", packing=0.15)
    for heating in (WhiteNoise(), FreeCooling(), GaussianThermostat(), ElasticBath(bath=1),
                    Tracer(tracer=0), EnergyInput((1.0, 2.0)),
                    EnergyInput(lambda T: np.array([1.0, 0.5]) * np.sqrt(T))):
        res = steady_state(mix, heating, closure="sonine-a3")
        assert res.success, (heating, res.message)
        son = steady_state(mix, heating, closure="sonine-linear")
        # a3 is a correction: gamma moves by less than the Sonine correction itself + 0.01
        assert abs(res.temperature_ratio - son.temperature_ratio) < 0.01
        if isinstance(heating, (ElasticBath, Tracer)):
            held = 1
            assert res.a3[held] == 0 and res.a2[held] == 0


def test_batches_match_single_points():
    mix = Mixture.binary(np.array([2.0, 8.0, 27.0]), np.array([1.26, 2.0, 3.0]), 1.0,
                         np.array([0.9, 0.8, 0.7]))
    batch = steady_state(mix, FreeCooling(), closure="sonine-a3")
    for k, (m, s, a) in enumerate(((2.0, 1.26, 0.9), (8.0, 2.0, 0.8), (27.0, 3.0, 0.7))):
        one = steady_state(Mixture.binary(m, s, 1.0, a), FreeCooling(), closure="sonine-a3")
        assert batch.temperature_ratio[k] == pytest.approx(one.temperature_ratio, rel=1e-11)
        assert np.allclose(batch.a3[k], one.a3, rtol=1e-9, atol=1e-14)


def test_failure_is_nan_with_a_message():
    # a light species heated by a bath 1000 times heavier, alpha11 = 0: |a3| leaves the
    # expansion, so no number, a reason
    res = steady_state(Mixture.binary(1000.0, 1.0, 1.0, {"11": 0.0, "22": 1.0, "12": 1.0}),
                       ElasticBath(bath=1), closure="sonine-a3")
    assert not res.success
    assert math.isnan(res.temperature_ratio) and np.all(np.isnan(res.a3))
    assert "a3" in str(res.message)


# ------------------------------------------------------------------ against DSMC
def _dsmc_case(mixture, heating, particles, collisions, seed):
    from granmix.dsmc import simulate

    run = simulate(mixture, heating, particles=particles, collisions=collisions, seed=seed)
    return run, {c: steady_state(mixture, heating, closure=c)
                 for c in ("gaussian", "sonine", "sonine-a3")}


def test_a3_against_short_dsmc():
    # one material, two sizes, free cooling: sigma2/sigma1 = 2, alpha = 0.8 (DSMC 0.7374 with
    # 50000 particles, 400 collisions per particle; docs/sonine.md)
    run, th = _dsmc_case(Mixture.binary(8.0, 2.0, 1.0, 0.8), FreeCooling(), 10000, 100, 311)
    err = run.temperature_ratio_err
    assert th["sonine-a3"].success
    d_a3 = abs(run.temperature_ratio - th["sonine-a3"].temperature_ratio)
    assert d_a3 < 3 * err + 0.002
    # teeth: the Gaussian theory (0.014 off) fails the same check
    assert abs(run.temperature_ratio - th["gaussian"].temperature_ratio) > 3 * err + 0.002
    # the small grains' kurtosis: a3 moves a2_1 towards DSMC's
    assert abs(th["sonine-a3"].a2[0] - run.a2[0]) < 0.4 * abs(run.a2[0]) + 3 * run.a2_err[0]


SLOW_CASES = [(Mixture.binary(s**3, s, 1.0, a), FreeCooling())
              for s in (2.5, 3.0) for a in (0.8, 0.9)]


@pytest.mark.slow
@pytest.mark.parametrize("k", range(len(SLOW_CASES)))
def test_a3_one_material_free_cooling_against_dsmc_slow(k):
    # the two points the first Sonine order misses by more than 0.006, and their neighbours
    mixture, heating = SLOW_CASES[k]
    run, th = _dsmc_case(mixture, heating, 30000, 300, 700 + k)
    err = run.temperature_ratio_err
    assert abs(run.temperature_ratio - th["sonine-a3"].temperature_ratio) < 0.006 + 3 * err
    assert (abs(run.temperature_ratio - th["sonine-a3"].temperature_ratio)
            < abs(run.temperature_ratio - th["sonine"].temperature_ratio) + 2 * err)


@pytest.mark.parametrize("alpha", [0.2, 0.5, 0.8, 0.95])
def test_linear_free_cooling_a2_is_garzo_dufty(alpha):
    # Garzo and Dufty (Phys. Rev. E 60, 5706 (1999)), one species, 3D: f = f_M [1 + (c*/4)
    # (x^2 - 5 x + 15/4)], i.e. c* = 2 a2, with c* = 32 (1 - alpha)(1 - 2 alpha^2)/
    # (81 - 17 alpha + 30 alpha^2 (1 - alpha)) (literature notes); a mixture of mechanically
    # equivalent species of one material gives the same
    cstar = 32 * (1 - alpha) * (1 - 2 * alpha**2) / (81 - 17 * alpha + 30 * alpha**2 * (1 - alpha))
    one = steady_state(Mixture.create([1.0], restitution=alpha), FreeCooling(), closure="sonine")
    assert 2 * one.a2[0] == pytest.approx(cstar, rel=1e-10, abs=1e-13)
    two = steady_state(Mixture.binary(1.0, 1.0, 2.5, alpha), FreeCooling(), closure="sonine")
    assert np.allclose(2 * two.a2, cstar, rtol=1e-9, atol=1e-13)


def test_cli_ratio_prints_a3():
    import json

    from click.testing import CliRunner

    from granmix.cli import cli

    args = ["ratio", "--mass", "1", "8", "--diameter", "1", "2", "--alpha", "0.8",
            "--heating", "free-cooling", "--closure", "sonine-a3"]
    out = CliRunner().invoke(cli, args + ["--json"])
    assert out.exit_code == 0, out.output
    payload = json.loads(out.output)
    ref = steady_state(Mixture.binary(8.0, 2.0, 1.0, 0.8), FreeCooling(), closure="sonine-a3")
    assert np.allclose(payload["a3"], ref.a3, rtol=1e-12)
    text = CliRunner().invoke(cli, args)
    assert text.exit_code == 0 and "a3_i" in text.output


@pytest.mark.slow
def test_derivation_reproduces_the_committed_tables():
    pytest.importorskip("sympy")
    import pathlib
    import subprocess
    import sys

    script = pathlib.Path(__file__).resolve().parents[1] / "tools" / "derive_sonine.py"
    run = subprocess.run([sys.executable, str(script), "--check"], capture_output=True,
                         text=True, timeout=900)
    assert run.returncode == 0 and "up to date" in run.stdout, run.stdout + run.stderr


def test_relax_refuses_the_a3_closure():
    from granmix import ParameterError
    from granmix.theory import relax

    with pytest.raises(ParameterError, match="closure"):
        relax(Mixture.binary(2.0, 1.0, 1.0, 0.8), FreeCooling(), [1.0, 1.0], times=[0.0, 1.0],
              closure="sonine-a3")


def _a3_from_histogram(run, species):
    """a3 from DSMC's histogram of c = v_x/v0 (bins of width w, |c| <= 4): for an isotropic
    distribution <c^6>/(15 <c^2>^3) = 1 + 3 a2 - a3; Sheppard's corrections for the bins."""
    c = np.asarray(run.to_xarray()["velocity"].values)
    w = c[1] - c[0]
    p = np.asarray(run.distribution.histograms)[species]
    p = p / p.sum()
    m2, m4, m6 = (np.sum(p * c**k) for k in (2, 4, 6))
    big2 = m2 - w**2 / 12
    big4 = m4 - w**2 / 2 * m2 + 7 * w**4 / 240
    big6 = m6 - 5 * w**2 / 4 * m4 + 7 * w**4 / 16 * m2 - 31 * w**6 / 1344
    a2 = big4 / (3 * big2**2) - 1
    return 1 + 3 * a2 - big6 / (15 * big2**3)


@pytest.mark.slow
def test_a3_of_the_small_grains_against_dsmc_slow():
    # sigma2/sigma1 = 3, alpha = 0.9: DSMC's a3_1 (from the velocity histogram, about
    # -0.023 with 50000 particles, 400 collisions) against the closure's -0.018
    mixture = Mixture.binary(27.0, 3.0, 1.0, 0.9)
    from granmix.dsmc import simulate

    run = simulate(mixture, FreeCooling(), particles=50000, collisions=400, seed=4242)
    th = steady_state(mixture, FreeCooling(), closure="sonine-a3")
    a3 = _a3_from_histogram(run, 0)
    assert a3 < 0 and th.a3[0] < 0
    assert abs(th.a3[0] - a3) < 0.4 * abs(a3)
