"""First-Sonine kinetic theory: each result checked by an independent route."""

import math
import warnings

import numpy as np
import pytest

from granmix import (ElasticBath, EnergyInput, FreeCooling, GaussianThermostat, Mixture,
                     ParameterError, Tracer, WhiteNoise)
from granmix.theory import CLOSURES, collisional_loss, steady_state
from granmix.theory._sonine import collision_moments

SONINE = ("sonine-linear", "sonine-full")


def van_noije_ernst(alpha, dim, heating):
    """a2 of one species, first Sonine approximation linearised (van Noije and Ernst 1998)."""
    num = 16 * (1 - alpha) * (1 - 2 * alpha**2)
    if heating == "white-noise":
        return num / (73 + 56 * dim - 3 * alpha * (35 + 8 * dim) + 30 * alpha**2 * (1 - alpha))
    return num / (9 + 24 * dim - alpha * (41 - 8 * dim) + 30 * alpha**2 * (1 - alpha))


def sonine2(x, dim):
    return x * x / 2 - (dim + 2) * x / 2 + dim * (dim + 2) / 8


def monte_carlo_terms(rng, dim, m, T, alpha, n_samples):
    """The four terms (1, a_i, a_j, a_i a_j) of <v^2> and <v^4> gained per unit time by
    species 0 from collisions with species 1 (unit density, diameter, chi), by sampling:
    Maxwellian velocities, the Sonine factors S2 as weights, collision vectors uniform on
    the whole sphere.  Returns (estimates, standard errors, mean |integrand|), each of
    shape (2, 4)."""
    th = 2.0 * np.asarray(T) / np.asarray(m)
    v1 = rng.normal(size=(n_samples, dim)) * math.sqrt(th[0] / 2)
    v2 = rng.normal(size=(n_samples, dim)) * math.sqrt(th[1] / 2)
    s = rng.normal(size=(n_samples, dim))
    s /= np.linalg.norm(s, axis=1)[:, None]
    sg = np.einsum("ka,ka->k", s, v1 - v2)
    s1 = sonine2(np.sum(v1**2, 1) / th[0], dim)
    s2 = sonine2(np.sum(v2**2, 1) / th[1], dim)
    v1p = v1 - (m[1] / (m[0] + m[1])) * (1 + alpha) * sg[:, None] * s
    area = 2 * math.pi ** (dim / 2) / math.gamma(dim / 2)
    est = np.empty((2, 4))
    err = np.empty((2, 4))
    size = np.empty((2, 4))
    for k, power in enumerate((1, 2)):
        base = area * (sg > 0) * sg * (np.sum(v1p**2, 1) ** power - np.sum(v1**2, 1) ** power)
        for t, w in enumerate((1.0, s1, s2, s1 * s2)):
            val = base * w
            est[k, t] = val.mean()
            err[k, t] = val.std() / math.sqrt(n_samples)
            size[k, t] = np.abs(val).mean()
    return est, err, size


@pytest.mark.parametrize("dim", [2, 3, 4])
def test_exact_moments_equal_their_monte_carlo_integrals(dim):
    rng = np.random.default_rng(2024 + dim)
    for m, T, alpha in [((1.0, 4.0), (1.7, 0.3), 0.7), ((3.0, 0.5), (0.5, 1.0), 0.2)]:
        mix = Mixture.create(list(m), number_density=[1.0, 1.0], restitution=alpha, dim=dim)
        est, err, size = monte_carlo_terms(rng, dim, m, T, alpha, 300_000)
        # each term from collision_moments: a unit a2 on one species at a time
        exact = np.empty((2, 4))
        for t, (ai, aj) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            # only the 0 <- 1 pair: partner densities (0, 1)
            m2, m4 = collision_moments(mix, T, [ai, aj], number_density=[0.0, 1.0])
            exact[:, t] = m2[0], m4[0]
        exact[:, 3] -= exact[:, 1] + exact[:, 2] - exact[:, 0]
        exact[:, 1:3] -= exact[:, :1]
        assert np.all(np.abs(exact - est) < 5 * err), (exact, est, err)
        # the check has teeth: a term wrong by half its integrand's mean size shows
        assert np.all(5 * err < 0.5 * size), err / size


def test_gaussian_part_of_the_moments_is_eq_T1T2():
    mix = Mixture.create([1.0, 3.0, 0.4], [1.0, 1.5, 0.7], [1.0, 0.5, 2.0],
                         {"11": 0.6, "22": 0.8, "33": 0.9, "12": 0.7, "13": 0.5, "23": 0.95},
                         dim=3, correlation="bmcsl", packing=0.2)
    T = np.array([0.7, 1.3, 2.1])
    m2, _ = collision_moments(mix, T, np.zeros(3))
    assert np.allclose(-mix.mass * m2 / 3, collisional_loss(mix, T), rtol=1e-13)


def test_one_species_second_moment_is_brilliantov_poschel():
    # mu_2 = sqrt(2 pi)(1 - alpha^2)(1 + 3 a2/16 + 9 a2^2/1024), 3D (Brilliantov and Poschel,
    # Kinetic Theory of Granular Gases, 2004): the full form keeps the a2^2 term
    mix = Mixture.create([1.0], restitution=0.7)
    for a2 in (-0.2, 0.1, 0.4):
        full = collision_moments(mix, [1.0], [a2])[0][0]
        lin = collision_moments(mix, [1.0], [a2], form="linear")[0][0]
        base = collision_moments(mix, [1.0], [0.0])[0][0]
        assert full / base == pytest.approx(1 + 3 * a2 / 16 + 9 * a2**2 / 1024, rel=1e-13)
        assert lin / base == pytest.approx(1 + 3 * a2 / 16, rel=1e-13)


# d = 48 and 100: the residuals were scaled without B_d (2e-11 at d = 48), so the
# iteration stopped at its start, a2 = 0 exactly
@pytest.mark.parametrize("dim", [2, 3, 10, 48, 100])
@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling(), GaussianThermostat()])
def test_linear_form_reproduces_van_noije_ernst(dim, heating):
    kind = "white-noise" if isinstance(heating, WhiteNoise) else "free-cooling"
    for alpha in (0.2, 0.5, 0.8, 0.95):
        one = steady_state(Mixture.create([1.0], restitution=alpha, dim=dim), heating,
                           closure="sonine-linear")
        assert one.success
        assert one.a2[0] == pytest.approx(van_noije_ernst(alpha, dim, kind), rel=1e-10, abs=1e-13)
        # mechanically equivalent species of a binary: the same a2, equal temperatures
        two = steady_state(Mixture.binary(1.0, 1.0, 0.3, alpha, dim=dim), heating,
                           closure="sonine-linear")
        assert two.temperature_ratio == pytest.approx(1.0, abs=1e-12)
        assert np.allclose(two.a2, one.a2[0], rtol=1e-9, atol=1e-13)
        # the full form departs from the linear one only at second order in a2
        full = steady_state(Mixture.create([1.0], restitution=alpha, dim=dim), heating,
                            closure="sonine-full")
        assert abs(full.a2[0] - one.a2[0]) < 0.5 * one.a2[0] ** 2 + 1e-12


@pytest.mark.parametrize("closure", SONINE)
def test_elastic_limit_has_no_kurtosis(closure):
    # an elastic species in an elastic bath is exactly Maxwellian at the bath temperature
    mix = Mixture.binary(4.0, 1.5, 0.7, {"11": 1.0, "22": 1.0, "12": 1.0})
    res = steady_state(mix, ElasticBath(temperature=2.0), closure=closure)
    assert res.success and abs(res.temperature_ratio - 1) < 1e-12
    assert np.all(np.abs(res.a2) < 1e-12)
    # and a2 vanishes linearly as alpha -> 1 (white noise, one species)
    a2 = [steady_state(Mixture.create([1.0], restitution=1 - e), WhiteNoise(),
                       closure=closure).a2[0] for e in (1e-3, 1e-4)]
    assert abs(a2[1]) < 1e-4 and a2[0] / a2[1] == pytest.approx(10.0, rel=1e-2)


@pytest.mark.parametrize("closure", SONINE)
@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling()])
def test_relabelling_symmetry(closure, heating):
    alpha = {"11": 0.6, "22": 0.85, "12": 0.75}
    swapped = {"11": 0.85, "22": 0.6, "12": 0.75}
    a = steady_state(Mixture.create([1.0, 3.0], [1.0, 1.4], [1.0, 0.5], alpha), heating,
                     closure=closure)
    b = steady_state(Mixture.create([3.0, 1.0], [1.4, 1.0], [0.5, 1.0], swapped), heating,
                     closure=closure)
    assert a.success and b.success
    assert a.temperature_ratio * b.temperature_ratio == pytest.approx(1.0, rel=1e-11)
    assert np.allclose(a.a2, b.a2[::-1], atol=1e-12)


@pytest.mark.parametrize("closure", SONINE)
@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling(), ElasticBath(bath=0)])
def test_three_species_with_two_identical_reduce_to_binary(closure, heating):
    alpha3 = np.array([[0.7, 0.8, 0.8], [0.8, 0.9, 0.9], [0.8, 0.9, 0.9]])
    three = Mixture.create([1.0, 5.0, 5.0], [1.0, 2.0, 2.0], [1.0, 0.3, 0.7], alpha3)
    two = Mixture.create([1.0, 5.0], [1.0, 2.0], [1.0, 1.0], [[0.7, 0.8], [0.8, 0.9]])
    r3 = steady_state(three, heating, closure=closure)
    r2 = steady_state(two, heating, closure=closure)
    assert r3.success and r2.success
    assert np.allclose(r3.temperatures, r2.temperatures[[0, 1, 1]], rtol=1e-9)
    assert np.allclose(r3.a2, r2.a2[[0, 1, 1]], atol=1e-10)


@pytest.mark.parametrize("closure", SONINE)
def test_fourth_moment_balance_holds_at_the_solution(closure):
    # independent check of the solver: <v^4> input of the kicks (Ito) against the
    # collisional <v^4> loss of each species, from collision_moments directly
    mix = Mixture.binary(3.0, 1.2, 0.8, {"11": 0.5, "22": 0.8, "12": 0.7}, dim=2)
    res = steady_state(mix, WhiteNoise(noise=2.0), closure=closure)
    form = closure.split("-")[1]
    m2, m4 = collision_moments(mix, res.temperatures, res.a2, form=form)
    v2 = 2 * res.temperatures / mix.mass  # <v^2> = d T/m, d = 2
    assert np.allclose(m2, -2 * 2.0, rtol=1e-10)
    assert np.allclose(m4, -2 * (2 + 2) * 2.0 * v2, rtol=1e-10)


def test_sonine_closure_vectorises_and_matches_points():
    alphas = np.array([0.3, 0.6, 0.9])
    mr = np.array([[0.5], [4.0]])
    batch = steady_state(Mixture.binary(mr, 1.5, 1.0, alphas), FreeCooling(), closure="sonine")
    assert batch.a2.shape == (2, 3, 2) and batch.success.all()
    for i, j in np.ndindex(2, 3):
        one = steady_state(Mixture.binary(mr[i, 0], 1.5, 1.0, alphas[j]), FreeCooling(),
                           closure="sonine")
        assert one.temperature_ratio == pytest.approx(batch.temperature_ratio[i, j], rel=1e-10)
        assert np.allclose(one.a2, batch.a2[i, j], atol=1e-11)


def test_hybrid_and_bracket_start_agree():
    mix = Mixture.binary(2.0, 1.3, 0.6, 0.7)
    a = steady_state(mix, WhiteNoise(), closure="sonine", method="bracket")
    b = steady_state(mix, WhiteNoise(), closure="sonine", method="hybrid")
    assert a.temperature_ratio == pytest.approx(b.temperature_ratio, rel=1e-10)


def test_gaussian_closure_is_unchanged_with_zero_a2():
    mix = Mixture.binary(3.6, 1.0, 1.0, 0.85)
    a = steady_state(mix, WhiteNoise())
    b = steady_state(mix, WhiteNoise(), closure="gaussian")
    assert a.temperature_ratio == b.temperature_ratio and np.all(b.a2 == 0)
    assert set(CLOSURES) >= {"gaussian", "sonine", "sonine-linear", "sonine-full"}


def test_energy_input_equal_to_white_noise():
    mix = Mixture.binary(2.5, 1.0, 1.0, 0.7)
    a = steady_state(mix, WhiteNoise(noise=1.5), closure="sonine")
    b = steady_state(mix, EnergyInput(power=tuple(1.5 * mix.mass)), closure="sonine")
    c = steady_state(mix, EnergyInput(power=lambda T: 1.5 * mix.mass), closure="sonine")
    for r in (b, c):
        assert np.allclose(r.temperatures, a.temperatures, rtol=1e-10)
        assert np.allclose(r.a2, a.a2, atol=1e-12)


def test_tracer_in_a_maxwellian_bath():
    # tracer equations alone: its density does not matter and the bath keeps a2 = 0
    for dr in (0.5, 3.0):
        r = steady_state(Mixture.binary(2.0, 1.0, dr, {"11": 0.3, "22": 0.9, "12": 0.6}),
                         Tracer(), closure="sonine")
        assert r.success and r.a2[1] == 0.0
        ref = steady_state(Mixture.binary(2.0, 1.0, 1.0, {"11": 0.3, "22": 0.9, "12": 0.6}),
                           Tracer(), closure="sonine")
        assert r.temperature_ratio == pytest.approx(ref.temperature_ratio, rel=1e-12)
        assert r.a2[0] == pytest.approx(ref.a2[0], abs=1e-13)


def test_free_cooling_one_material_against_dsmc():
    # 3D, sigma2/sigma1 = 2, m2/m1 = 8, n1 = n2, alpha = 0.8: granmix DSMC 0.7386 +- 0.0005,
    # small grains a2 = -0.036 (reference notes); the Gaussian theory gives 0.7235
    mix = Mixture.binary(8.0, 2.0, 1.0, 0.8)
    g = steady_state(mix, FreeCooling())
    s = steady_state(mix, FreeCooling(), closure="sonine")
    assert abs(s.temperature_ratio - 0.7386) < 0.006 < abs(g.temperature_ratio - 0.7386) - 0.008
    assert s.a2[0] == pytest.approx(-0.036, rel=0.4)


def test_unknown_closure_is_a_parameter_error():
    with pytest.raises(ParameterError, match="closure"):
        steady_state(Mixture.binary(2.0), WhiteNoise(), closure="sonnine")


def test_no_plausible_number_where_the_expansion_fails():
    # a few heavy, small grains among light, strongly inelastic ones under white
    # noise: the heavy species' a2 goes beyond the limit
    from granmix.theory._sonine import A2_LIMIT

    mix = Mixture.binary(np.array([2.0, 32.54]), np.array([1.0, 0.3959]),
                         np.array([1.0, 0.4532]),
                         np.array([[[0.9, 0.9], [0.9, 0.9]], [[0.3237, 0.9307], [0.9307, 0.8686]]]))
    res = steady_state(mix, WhiteNoise(), closure="sonine")
    gauss = steady_state(mix, WhiteNoise())
    assert gauss.success.all()
    assert res.success[0] and not res.success[1]
    assert "a2" in res.message[1] and str(A2_LIMIT) in res.message[1]
    assert np.isnan(res.temperature_ratio[1]) and np.all(np.isnan(res.a2[1]))


def test_free_cooling_transient_reaches_the_scaling_solution():
    # an independent route to the free-cooling fourth-moment balance: the unforced moment
    # equations, integrated while the mixture cools (Haff), settle on the scaled state
    from granmix.theory import relax

    mix = Mixture.binary(3.0, 1.5, 0.7, 0.6)
    traj = relax(mix, FreeCooling(), [1.0, 2.0], closure="sonine-full", duration=60)
    ref = steady_state(mix, FreeCooling(), closure="sonine-full")
    assert traj.success and traj.temperatures[-1, 0] < 1e-3  # it has cooled by 10^3
    assert traj.temperature_ratio[-1] == pytest.approx(ref.temperature_ratio, rel=1e-7)
    assert np.allclose(traj.a2[-1], ref.a2, atol=1e-7)


@pytest.mark.parametrize("closure", SONINE)
def test_white_noise_and_bath_transients_reach_the_steady_state(closure):
    from granmix.theory import relax

    mix = Mixture.binary(3.0, 1.5, 0.7, {"11": 0.6, "22": 0.8, "12": 0.7})
    for heating, start in ((WhiteNoise(), [1.0, 1.0]), (ElasticBath(bath=1), [3.0, 1.0])):
        traj = relax(mix, heating, start, closure=closure, duration=300)
        ref = steady_state(mix, heating, closure=closure)
        assert np.allclose(traj.temperatures[-1], ref.temperatures, rtol=1e-7)
        assert np.allclose(traj.a2[-1], ref.a2, atol=1e-8)
    assert traj.a2[-1, 1] == 0.0  # the bath stays Maxwellian


@pytest.mark.parametrize("closure", ["sonine", "sonine-full", "sonine-a3"])
@pytest.mark.parametrize("heating", [FreeCooling(), GaussianThermostat()])
def test_elastic_scaling_state_is_the_maxwellian_equilibrium(closure, heating):
    # alpha = 1: equilibrium statistical mechanics, equipartition and Maxwellians exactly;
    # the state is the limit of the inelastic ones (no failure, no jump at alpha -> 1)
    a = np.array([0.999, 1.0])
    mix = Mixture.binary(4.0, 2.0, 0.5, alpha11=a, alpha22=a, alpha12=a)
    res = steady_state(mix, heating, closure=closure)
    assert np.all(res.success), res.message
    np.testing.assert_allclose(res.temperature_ratio[1], 1.0, rtol=1e-12)
    assert np.all(res.a2[1] == 0.0)
    assert np.all(np.abs(res.a2[0]) < 1e-3)
    assert abs(res.temperature_ratio[0] - 1.0) < 1e-2


@pytest.mark.parametrize("dim", [48, 100])
def test_every_sonine_closure_finds_a2_in_many_dimensions(dim):
    # the closures stopped at a2 = 0 from d = 48 (sonine, sonine-full) and d = 100
    # (sonine-a3); a2 ~ 1/d there, and the three closures agree to a few per cent
    mix = Mixture.create([1.0, 2.0], restitution=0.9, dim=dim)
    a2 = {c: steady_state(mix, WhiteNoise(), closure=c).a2
          for c in ("sonine", "sonine-full", "sonine-a3")}
    for c, value in a2.items():
        assert np.all(value < 0), (c, value)
        np.testing.assert_allclose(value, a2["sonine"], rtol=0.03)


def test_a_failed_a3_closure_names_its_own_state():
    # the a3 closure's failures were reported as those of a "first-Sonine state"
    res = steady_state(Mixture.create([1.0, 2.0], restitution=0.9, dim=300), WhiteNoise(),
                       closure="sonine-a3")
    assert not res.success and np.all(np.isnan(res.a2))
    assert "second-Sonine-order state" in str(res.message) and "first" not in str(res.message)


# ------------------------------------------------------------ units
SCALE_MIXTURES = {
    "binary": Mixture.binary(2.0, restitution=0.9),
    "ternary": Mixture.create([1.0, 2.0, 3.0], restitution=0.9),
    "dense-ternary": Mixture.create([1.0, 2.0, 3.0], [1.0, 0.5, 2.0], restitution=0.8,
                                    packing=0.2, correlation="bmcsl"),
}


@pytest.mark.parametrize("closure", ["sonine", "sonine-full", "sonine-a3"])
@pytest.mark.parametrize("heating", ["white-noise", "free-cooling", "elastic-bath"])
@pytest.mark.parametrize("mix", list(SCALE_MIXTURES))
def test_the_closures_do_not_depend_on_the_temperature_scale(closure, heating, mix):
    """A symmetry: gamma and the a_k are the same at every temperature scale (the
    balances are homogeneous in theta).  In the units given the a3 closure's M6 ~
    theta^(7/2) overflowed at noise 1e200, the N-species first-Sonine solve at 1e+-200,
    and the binary cooling rates at temperature 1e250 ("out of floating-point range")."""
    mixture = SCALE_MIXTURES[mix]

    def make(scale):
        return {"white-noise": WhiteNoise(scale), "free-cooling": FreeCooling(scale),
                "elastic-bath": ElasticBath(temperature=scale)}[heating]

    ref = steady_state(mixture, make(1.0), closure=closure)
    assert ref.success
    for scale in (1e-300, 1e-200, 1e200, 1e250, 1e300):
        res = steady_state(mixture, make(scale), closure=closure)
        assert res.success, (scale, res.message)
        assert res.temperature_ratio == pytest.approx(ref.temperature_ratio, rel=1e-12)
        np.testing.assert_allclose(res.a2, ref.a2, rtol=1e-9, atol=1e-14)
        if closure == "sonine-a3":
            np.testing.assert_allclose(res.a3, ref.a3, rtol=1e-9, atol=1e-14)
        # the temperatures carry the scale (white noise: T ~ (xi0^2)^(2/3), as the
        # losses go as T^(3/2) and the input as xi0^2)
        power = 2.0 / 3.0 if heating == "white-noise" else 1.0
        np.testing.assert_allclose(np.log(res.temperatures),
                                   np.log(ref.temperatures) + power * math.log(scale),
                                   rtol=1e-12)


@pytest.mark.parametrize("closure", ["sonine", "sonine-full", "sonine-a3"])
@pytest.mark.parametrize("heating", ["white-noise", "free-cooling", "tracer"])
@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("kind", ["mass", "number_density"])
def test_the_closures_do_not_depend_on_the_mass_or_density_unit(closure, heating, n, kind):
    """A symmetry: gamma is the same whatever unit of mass or of length^-d.  With
    masses of 1e200 (or 1e-200) the binary first-Sonine kernel, in the units given,
    returned gamma = 0.81667 with success where it is 0.81771 (its M4 underflowed)."""
    heat = {"white-noise": WhiteNoise(), "free-cooling": FreeCooling(),
            "tracer": Tracer()}[heating]
    base = {"mass": np.arange(1.0, n + 1), "number_density": np.array([1.0, 2.0, 0.5])[:n]}

    def solve(scale):
        values = dict(base)
        values[kind] = base[kind] * scale
        mix = Mixture.create(values["mass"], np.array([1.0, 0.7, 1.3])[:n],
                             number_density=values["number_density"], restitution=0.85)
        return steady_state(mix, heat, closure=closure)

    ref = solve(1.0)
    assert ref.success
    for scale in (1e-200, 1e-100, 1e100, 1e200):
        res = solve(scale)
        assert res.success, (scale, res.message)
        assert res.temperature_ratio == pytest.approx(ref.temperature_ratio, rel=1e-11)
        np.testing.assert_allclose(res.a2, ref.a2, rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize("closure", ["gaussian", "sonine", "sonine-full", "sonine-a3"])
@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling(), Tracer()],
                         ids=["white-noise", "free-cooling", "tracer"])
@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_collision_weights_beyond_the_floats_are_a_named_failure(closure, heating, scale):
    """Diameters of 1e200 at densities 1 in 3D: n sigma^2 = 1e400.  The Sonine closures
    raised OverflowError (three species), warned (overflow, 0 * inf for a tracer's zero
    density) or failed as "no state on the branch"; they now say why, with no warning.
    The Gaussian holds white noise there (it solves in logarithms); where it fails it
    gives no temperatures (it gave the tracer's 0.804 and 1 beside "out of range")."""
    for n in (2, 3):
        mix = Mixture.create(np.arange(1.0, n + 1), scale * np.array([1.0, 0.7, 1.3])[:n],
                             number_density=np.ones(n), restitution=0.85)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            res = steady_state(mix, heating, closure=closure)
        if closure == "gaussian" and (isinstance(heating, WhiteNoise)
                                      or (scale < 1 and isinstance(heating, Tracer))):
            # it solves in logarithms: n sigma^2 sqrt(T) is 1e266 under white noise (the
            # free-cooling rates at 1e-200, 1e-400, are out of range: they read as 0)
            assert res.success
            continue
        assert not res.success
        assert np.all(np.isnan(res.temperatures))
        assert "out of floating-point range" in str(res.message)
