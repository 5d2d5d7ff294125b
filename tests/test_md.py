"""EDMD engine: no overlaps, conservation laws, equation of state and
contact values against closed forms, equipartition, DSMC in the dilute limit."""

import math

import numpy as np
import pytest
from numba import njit as njit_kernel

from granmix import FreeCooling, Mixture, WhiteNoise
from granmix._correlation import bmcsl, carnahan_starling, henderson
from granmix.md import Config, Replica, simulate
from granmix.md import _kernels as K
from granmix.mixture import ParameterError


def _replica(mix, heating=None, particles=400, collisions=10.0, step=0.5, seed=1, **kw):
    cfg = Config(mixture=mix, heating=heating, particles=particles, collisions=collisions,
                 burn_in=0.0, step=step, samples=1.0, seed=seed, replica=0, **kw)
    return Replica(cfg)


def _energy_momentum(rep):
    m = rep.mass[rep.species][:, None]
    v = rep.pv[:, 3:6]
    return 0.5 * float(np.sum(m * v * v)), np.sum(m * v, axis=0)


@pytest.mark.parametrize("dim,phi,heating,alpha", [
    (3, 0.45, None, 1.0), (2, 0.65, None, 1.0), (3, 0.3, WhiteNoise(), 0.7),
    (2, 0.4, FreeCooling(), 0.5)])
def test_no_overlap_at_any_step(dim, phi, heating, alpha):
    mix = Mixture.create([1.0, 2.0], [1.0, 0.6], [1.0, 1.0], alpha, dim=dim, packing=phi)
    rep = _replica(mix, heating, particles=400 if dim == 3 else 300)
    assert rep.min_gap() > 0  # the lattice start
    while not rep.done:
        rep.advance(1)
        assert rep.min_gap() > -1e-9
    assert int(rep.tally[0]) == round(rep.n_steps * 0.5 * 0.5 * rep.pv.shape[0])


@pytest.mark.parametrize("dim,phi,mass,diameter", [
    (3, 0.45, [1.0], [1.0]), (3, 0.50, [1.0], [1.0]), (2, 0.65, [1.0], [1.0]),
    (2, 0.70, [1.0], [1.0]), (3, 0.45, [1.0, 0.216], [1.0, 0.6]),
    (2, 0.65, [1.0, 0.36], [1.0, 0.6]), (3, 0.45, [1.0, 8.0], [1.0, 2.0])])
def test_lattice_start_reaches_high_packing_without_overlap(dim, phi, mass, diameter):
    """The start route (docs/md.md, Start) up to the largest packing accepted:
    every pair at least its contact distance apart, at the exact packing."""
    mix = Mixture.create(mass, diameter, [1.0] * len(mass), 1.0, dim=dim, packing=phi)
    rep = _replica(mix, particles=1000 if dim == 3 else 600)
    assert rep.min_gap() > 1e-9
    vol = float(np.sum(math.pi ** (dim / 2) / math.gamma(dim / 2 + 1)
                       * rep.pv[:, 7] ** dim))
    assert vol / rep.volume == pytest.approx(phi, rel=1e-12)


#: mixtures of very different sizes that no lattice fits (one spacing cannot suit
#: both sizes): (dim, packing, diameters, number densities)
UNLATTICED = [(3, 0.3, [1.0, 0.2], [1.0, 20.0]), (3, 0.45, [1.0, 0.5], [1.0, 8.0]),
              (2, 0.6, [1.0, 0.2], [1.0, 10.0]), (3, 0.3, [1.0, 0.3, 0.1], [1.0, 4.0, 30.0])]


def _all_pairs_gap(pos, rad, box, dim):
    """Smallest (r_ij - sigma_ij) / sigma_ij over every pair, periodic images by
    the nearest-image rule (the box is at least 3 diameters wide): brute force."""
    d = pos[:, None, :dim] - pos[None, :, :dim]
    d -= box * np.round(d / box)
    r = np.sqrt(np.sum(d * d, axis=2))
    sig = rad[:, None] + rad[None, :]
    gap = r / sig - 1.0
    np.fill_diagonal(gap, np.inf)
    return float(gap.min())


@pytest.mark.parametrize("dim,phi,diameter,density", UNLATTICED)
def test_a_mixture_no_lattice_fits_starts_pushed_apart(dim, phi, diameter, density):
    """The start where every lattice overlaps: random positions pushed apart
    (docs/md.md, Start), checked by brute force over all pairs: no overlap (the
    margin kept), the exact packing, positions in the box, the same start from
    the same seed and another from another seed."""
    from granmix.md import _engine as EN

    mass = [x ** dim for x in diameter]
    mix = Mixture.create(mass, diameter, density, 0.9, dim=dim, packing=phi)
    n = 1200 if dim == 3 else 800
    rep = _replica(mix, particles=n)
    counts, rad = rep.counts_per_species, 0.5 * np.asarray(diameter)
    seq = EN._start_seeds(rep.config)[1]
    pos, pushed = EN._start(counts, rep.diameter, rep.box, dim, seq)
    assert pushed  # no lattice fitted
    rads = np.repeat(rad, counts)
    assert _all_pairs_gap(pos, rads, rep.box, dim) > 0.9 * EN.PUSH_MARGIN
    assert np.all((pos[:, :dim] >= 0) & (pos[:, :dim] < rep.box)) and np.all(pos[:, dim:] == 0)
    start = rep.pv[:, :3] + rep.pv[:, 3:6] * (rep.clock[0] - rep.pv[:, 6:7])
    assert _all_pairs_gap(start, rep.pv[:, 7], rep.box, dim) > 0.9 * EN.PUSH_MARGIN
    vol = float(np.sum(math.pi ** (dim / 2) / math.gamma(dim / 2 + 1) * rep.pv[:, 7] ** dim))
    assert vol / rep.volume == pytest.approx(phi, rel=1e-12)
    again, _ = EN._start(counts, rep.diameter, rep.box, dim, EN._start_seeds(rep.config)[1])
    assert np.array_equal(again, pos)
    other = _replica(mix, particles=n, seed=2)
    assert not np.array_equal(np.sort(other.pv[:, 0]), np.sort(rep.pv[:, 0]))
    # and the dynamics from there: no overlap at any step
    while not rep.done:
        rep.advance(4)
        assert rep.min_gap() > -1e-9


def test_push_apart_gives_up_where_no_packing_exists():
    from granmix.md._engine import push_apart

    rng = np.random.default_rng(1)
    rad = np.full(200, 0.5)
    box = (200 * math.pi / 6 / 0.9) ** (1 / 3)  # packing 0.9, beyond close packing
    assert push_apart(rad, box, 3, rng, evaluations=300) is None
    assert push_apart(rad, box, 3, rng, evaluations=0) is None
    # and below it, a start without overlap (the margin kept)
    box = (200 * math.pi / 6 / 0.3) ** (1 / 3)
    pos = push_apart(rad, box, 3, rng, margin=0.05)
    assert _all_pairs_gap(pos, rad, box, 3) >= 0.05 - 1e-9


@pytest.mark.parametrize("dim,phi,mass,diameter,particles", [
    (3, 0.45, [1.0, 0.216], [1.0, 0.6], 400), (3, 0.05, [1.0], [1.0], 400),
    (2, 0.6, [1.0, 4.0], [1.0, 2.0], 400), (3, 0.45, [1.0], [1.0], 40),
    (3, 0.3, [1.0], [1.0], 60)])
def test_pair_sampling_against_all_pairs(dim, phi, mass, diameter, particles):
    """The g(r) histogram and the smallest gap of the cell-ordered pair sweep
    (``_near_pairs``) against every pair by brute force, with the periodic
    images, on a melted state: the same counts bin by bin, the same gap (also
    in boxes of 3 sampling cells along each axis, where a column's forward
    cells wrap at both z faces, and in 2D, one cell along z)."""
    mix = Mixture.create(mass, diameter, [1.0] * len(mass), 1.0, dim=dim, packing=phi)
    rep = _replica(mix, particles=particles, collisions=3.0, step=1.0)
    rep.advance(3)
    width, nbins, ns = 0.1, 20, len(mass)
    hist = np.zeros((ns, ns, nbins))
    rc = float(rep.diameter.max()) * (1 + width)
    gap = K._near_pairs(rep.pv, rep.species, rep.clock[0], rep.g, rc, ns, width, nbins, hist)
    t = rep.clock[0]
    pos = rep.pv[:, :3] + rep.pv[:, 3:6] * (t - rep.pv[:, 6:7])
    box = rep.g[:3]
    d = pos[:, None, :] - pos[None, :, :]
    d -= box * np.round(d / box)
    r = np.sqrt(np.sum(d * d, axis=2))
    sig = rep.pv[:, 7][:, None] + rep.pv[:, 7][None, :]
    iu, ju = np.triu_indices(len(pos), 1)
    x = r[iu, ju] / sig[iu, ju] - 1.0
    want = np.zeros_like(hist)
    a = np.minimum(rep.species[iu], rep.species[ju])
    b = np.maximum(rep.species[iu], rep.species[ju])
    inside = (x >= 0) & (x < width)
    np.add.at(want, (a[inside], b[inside], (x[inside] / width * nbins).astype(int)), 1.0)
    assert hist.sum() > 20
    np.testing.assert_array_equal(hist, want)
    assert gap == pytest.approx(x.min(), abs=1e-12)


@pytest.mark.parametrize("dim,phi", [(3, 0.45), (2, 0.6)])
def test_elastic_energy_and_momentum_are_conserved(dim, phi):
    mix = Mixture.create([1.0, 3.0], [1.0, 0.8], [1.0, 1.0], 1.0, dim=dim, packing=phi)
    rep = _replica(mix, particles=500, collisions=20.0, step=2.0)
    rep.ipar[6] = 500  # a spatial sort every 2 collisions per particle
    e0, p0 = _energy_momentum(rep)
    rep.advance(rep.n_steps)
    e1, p1 = _energy_momentum(rep)
    assert abs(e1 - e0) < 1e-11 * e0
    assert np.all(np.abs(p1 - p0) < 1e-11 * math.sqrt(e0))
    assert rep.tally[0] > 0 and rep.tally[K.T_SORT] == 10  # spatial sorts ran


def test_3d_equation_of_state_and_collision_rate_carnahan_starling():
    phi = 0.3
    mix = Mixture.create([1.0], [1.0], [1.0], 1.0, dim=3, packing=phi)
    res = simulate(mix, None, particles=2000, collisions=100, burn_in=20, seed=3)
    z_cs = (1 + phi + phi**2 - phi**3) / (1 - phi) ** 3
    assert abs(res.compressibility - z_cs) < max(3 * res.compressibility_err, 0.005 * z_cs)
    chi = float(carnahan_starling(phi))
    # collision rate / Enskog rate with chi = 1 is the contact value
    assert abs(res.chi_measured[0, 0] - chi) < max(3 * res.chi_measured_err[0, 0], 0.01 * chi)
    # virial route: Z = 1 + 4 phi chi for elastic spheres in 3D
    assert res.compressibility - 1 == pytest.approx(4 * phi * res.chi_measured[0, 0], rel=0.02)
    assert res.structure.contact_values[0, 0] == pytest.approx(chi, rel=0.05)
    assert res.homogeneous and res.structure.min_gap > -1e-9 and res.run.tc_collisions == 0


def test_2d_equation_of_state_henderson():
    phi = 0.5
    mix = Mixture.create([1.0], [1.0], [1.0], 1.0, dim=2, packing=phi)
    res = simulate(mix, None, particles=1500, collisions=100, burn_in=20, seed=4)
    chi = float(henderson(phi))
    z_h = 1 + 2 * phi * chi
    assert abs(res.compressibility - z_h) < max(3 * res.compressibility_err, 0.01 * z_h)
    assert abs(res.chi_measured[0, 0] - chi) < max(3 * res.chi_measured_err[0, 0], 0.015 * chi)


def test_elastic_binary_equipartition_maxwellian_and_bmcsl_contact_values():
    mix = Mixture.create([1.0, 3.0], [1.0, 0.6], [1.0, 1.0], 1.0, dim=3, packing=0.3)
    res = simulate(mix, None, particles=2000, collisions=100, burn_in=20, seed=5)
    assert abs(res.temperature_ratio - 1) < max(4 * res.temperature_ratio_err, 0.005)
    assert np.all(np.abs(res.a2) < 4 * res.a2_err + 0.005)
    dist = res.distribution
    assert np.max(np.abs(dist.histograms - dist.gaussian)) < 0.03  # peak 0.56
    chi = bmcsl(mix)
    err = np.maximum(3 * res.chi_measured_err, 0.02 * chi)
    assert np.all(np.abs(res.chi_measured - chi) < err), (res.chi_measured, chi)


def test_white_noise_energy_input_is_m_xi0_squared():
    # elastic particles under white noise: the mixture heats up at
    # d(sum_i N_i T_i)/dt = sum_i N_i FT_i = sum_i N_i m_i xi0^2
    mix = Mixture.create([1.0, 4.0], [1.0, 1.0], [1.0, 1.0], 1.0, dim=3, packing=0.1)
    rep = _replica(mix, WhiteNoise(noise=0.5), particles=1000, collisions=20.0, step=1.0)
    rep.advance(rep.n_steps)
    series = rep.series[:rep.series_meta[0]]  # (t, T_1, T_2) at every step
    assert len(series) == rep.n_steps
    slope = np.polyfit(series[:, 0], series[:, 1:].mean(axis=1), 1)[0]
    assert slope == pytest.approx(0.5 * (1.0 + 4.0) / 2, rel=0.05)
    assert rep.tally[4] > 0  # kicks


@pytest.mark.parametrize("heating", [WhiteNoise(), FreeCooling()])
def test_dilute_inelastic_limit_agrees_with_dsmc_short(heating):
    from granmix.dsmc import simulate as dsmc
    mix = Mixture.binary(2.0, 1.0, 1.0, 0.7, dim=3, packing=0.005)
    md = simulate(mix, heating, particles=500, collisions=100, burn_in=20, seed=7)
    ref = dsmc(mix, heating, particles=5000, collisions=100, seed=6)
    err = math.hypot(md.temperature_ratio_err, ref.temperature_ratio_err)
    assert abs(md.temperature_ratio - ref.temperature_ratio) < 4 * err
    if isinstance(heating, FreeCooling):
        err = math.hypot(md.cooling_rate_err, ref.cooling_rate_err)
        assert abs(md.cooling_rate - ref.cooling_rate) < 4 * err
    assert md.homogeneous


def test_tc_rule_keeps_a_dense_very_inelastic_run_going():
    mix = Mixture.create([1.0], [1.0], [1.0], 0.05, dim=2, packing=0.6)
    rep = _replica(mix, FreeCooling(), particles=300, collisions=30.0, step=1.0, tc=1e-3)
    rep.advance(rep.n_steps)
    assert rep.done and rep.tally[5] > 0
    assert rep.min_gap() > -1e-9


def test_a_run_the_tc_rule_changed_is_no_answer():
    """The TC rule acting on more than TC_LIMIT of the collisions (a tc of 0.05
    mean free times: about 8 %) makes the result a failure that says why; the
    default tc in a dilute gas never acts."""
    from granmix.md import TC_LIMIT

    mix = Mixture.binary(2.0, restitution=0.9, packing=0.1)
    kw = dict(particles=300, collisions=8, burn_in=2, seed=1)
    res = simulate(mix, WhiteNoise(), tc=0.05, **kw)
    share = res.run.tc_collisions / res.run.collisions_total
    assert share > TC_LIMIT and not res.success
    assert res.message.startswith("the TC rule made") and "lower tc" in res.message
    ok = simulate(mix, WhiteNoise(), **kw)
    assert ok.run.tc_collisions == 0 and ok.success
    assert not any("TC rule" in m for m in ok.messages)


def test_an_overlap_is_no_answer(monkeypatch):
    """An overlap seen at a sample of the pairs fails the run (success False,
    the first reason), never a result with only a message."""
    import granmix.md._engine as EN

    real = EN.Replica._sample_pairs

    def overlapping(self):
        real(self)
        self.gap[0] = min(self.gap[0], -0.01)

    monkeypatch.setattr(EN.Replica, "_sample_pairs", overlapping)
    mix = Mixture.binary(2.0, restitution=0.9, packing=0.1)
    res = simulate(mix, WhiteNoise(), particles=300, collisions=8, burn_in=2, seed=1)
    assert not res.success and res.message.startswith("overlap found")
    assert res.structure.min_gap < -1e-9


@pytest.mark.parametrize("kwargs,name", [
    (dict(packing=0.6), "packing"), (dict(packing=0.2, dim=4), "dim")])
def test_bad_input_names_the_parameter(kwargs, name):
    dim = kwargs.pop("dim", 3)
    mix = Mixture.create([1.0], [1.0], [1.0], 1.0, dim=dim, **kwargs)
    with pytest.raises(ParameterError, match=f"^{name}:"):
        simulate(mix, None, particles=100)


def test_simulate_validates_without_building_a_replica(monkeypatch):
    """simulate checks everything a replica would (the lattice start included)
    with check_config alone, before any replica or process exists."""
    import granmix.md._run as run

    def no_replica(*args, **kwargs):
        raise AssertionError("a replica was built to validate")

    monkeypatch.setattr(run, "Replica", no_replica)
    import granmix.md._engine as EN

    monkeypatch.setattr(EN, "PUSH_EVALUATIONS", 0)  # the start's last route fails
    mix = Mixture.create([1.0, 8.0], [1.0, 0.5], [1.0, 3.0], 1.0, dim=2, packing=0.7)
    with pytest.raises(ParameterError, match="^packing: no start without overlaps"):
        simulate(mix, None, particles=500)
    with pytest.raises(ParameterError, match="^initial_temperatures:"):
        simulate(Mixture.binary(2.0, restitution=0.9, packing=0.1), None, particles=400,
                 initial_temperatures=[1.0, -1.0])
    with pytest.raises(AssertionError, match="a replica was built"):  # a valid run gets there
        simulate(Mixture.binary(2.0, restitution=0.9, packing=0.1), None, particles=400,
                 collisions=1.0)


def test_heating_not_supported_is_refused():
    from granmix.heating import ElasticBath
    mix = Mixture.binary(2.0, restitution=0.9, packing=0.1)
    with pytest.raises(ParameterError, match="^heating:"):
        simulate(mix, ElasticBath(), particles=400)


def test_event_counters_wrap_around_int32_safely():
    """The int32 event counters are compared for equality only: a run through
    their wrap-around stays exact (elastic: energy conserved, no overlap)."""
    mix = Mixture.create([1.0], [1.0], [1.0], 1.0, dim=3, packing=0.3)
    rep = _replica(mix, particles=400, collisions=4.0, step=1.0)
    assert rep.cnt.dtype == np.int32
    rep.cnt[:] = np.iinfo(np.int32).max  # every stored event now stale; wraps at once
    e0, _ = _energy_momentum(rep)
    rep.advance(rep.n_steps)
    e1, _ = _energy_momentum(rep)
    assert np.mean(rep.cnt < 0) > 0.9  # the counters went through the wrap
    assert abs(e1 - e0) < 1e-11 * e0
    assert rep.min_gap() > -1e-9
    assert int(rep.tally[K.T_COLL]) == round(rep.n_steps * 0.5 * 400)


@pytest.mark.parametrize("phi,heating,alpha", [(0.3, None, 1.0), (0.3, WhiteNoise(), 0.8),
                                               (0.1, None, 1.0), (0.1, WhiteNoise(), 0.8)])
def test_neighbour_lists_and_cell_scans_follow_the_same_trajectory(monkeypatch, phi, heating,
                                                                   alpha):
    """The two schemes (neighbour lists from LIST_PACKING up, cell scans below)
    predict the same collisions: from the same start, after 1.5 collisions per
    particle, the same clock and the same particle velocities (as a sorted set:
    the spatial sorts renumber them differently) up to rounding.  At packing
    0.1 most cell crossings find the particle without a collision candidate
    and scan only the new layer of cells (docs/md.md, Algorithm): a collision
    that this missed would part the trajectories."""
    from granmix.md import _engine as E

    mix = Mixture.create([1.0, 0.5], [1.0, 0.7], [1.0, 1.0], alpha, dim=3, packing=phi)
    out = []
    start = None
    for threshold in (1.0, 0.0):
        monkeypatch.setattr(E, "LIST_PACKING", threshold)
        monkeypatch.setattr(E, "LIST_PACKING_NOISE", threshold)
        rep = _replica(mix, heating, particles=500, collisions=1.5, step=0.5)
        assert rep.lists == (threshold == 0.0)
        if start is None:
            start = rep.pv.copy(), rep.species.copy(), rep.kick_t.copy()
        else:  # the cell run's start (the two number the lattice sites differently)
            rep.pv[:], rep.species[:], rep.kick_t[:] = start
            K.rebuild_lists(rep.pv, rep.ctr, rep.nbr, rep.nn, rep.cell, rep.head, rep.nxt,
                            rep.prv, rep.cnt, rep.ev_p, rep.ev_cnt, rep.kick_t, rep.tk, rep.tw,
                            rep.clock, rep.g, rep.ig, rep.tally)
        rep.advance(rep.n_steps)
        v2 = np.sum(rep.pv[:, 3:6] ** 2, axis=1) * rep.mass[rep.species]
        out.append((rep.clock[0], np.sort(v2), int(rep.tally[K.T_COLL])))
    (t0, v0, c0), (t1, v1, c1) = out
    assert c0 == c1
    assert t0 == pytest.approx(t1, rel=1e-9)
    assert np.allclose(v0, v1, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("phi,heating,alpha", [(0.1, None, 1.0), (0.3, None, 0.8),
                                               (0.1, WhiteNoise(), 0.8),
                                               (0.3, WhiteNoise(), 0.8), (0.4, None, 0.9)])
def test_prefetching_changes_nothing(monkeypatch, phi, heating, alpha):
    """The prefetches of large systems (FETCH_PARTICLES; from packing 0.2,
    FETCH_PARTICLES_DENSE, with cell scans also the cells' first rows, and
    from FETCH_LINKS_PARTICLES their links) are hints to the cache only: with
    them forced on, a small run (cell scans at 0.1 and 0.3, elastic, inelastic
    and under white noise, and neighbour lists under white noise at 0.3 and
    at 0.4) ends in the same state bit for bit as without."""
    from granmix.md import _engine as E

    mix = Mixture.create([1.0, 0.5], [1.0, 0.7], [1.0, 1.0], alpha, dim=3, packing=phi)
    states = []
    for on in (False, True):
        monkeypatch.setattr(E, "FETCH_PARTICLES", 0 if on else 10**9)
        monkeypatch.setattr(E, "FETCH_PARTICLES_DENSE", 0 if on else 10**9)
        monkeypatch.setattr(E, "FETCH_LINKS_PARTICLES", 0 if on else 10**9)
        rep = _replica(mix, heating, particles=500, collisions=3.0, step=0.5)
        assert rep.ipar[8] == ((3 if phi >= E.FETCH_ROWS_PACKING else 1) if on else 0)
        assert rep.lists == (phi > 0.35 or (heating is not None and phi >= 0.25))
        rep.advance(rep.n_steps)
        states.append([np.asarray(getattr(rep, k)).tobytes() for k in rep.STATE])
    assert states[0] == states[1]
    assert int(rep.tally[K.T_COLL]) == round(rep.n_steps * 0.5 * 500 / 2)


def test_prefetching_starts_sooner_at_higher_packing(monkeypatch):
    """From packing FETCH_ROWS_PACKING on the prefetches (with the cells'
    first rows) start at FETCH_PARTICLES_DENSE particles, below it at
    FETCH_PARTICLES: a run between the two thresholds prefetches at 0.3, not
    at 0.1; from FETCH_LINKS_PARTICLES on (level 3) also the first rows' links."""
    from granmix.md import _engine as E

    def level(phi):
        mix = Mixture.create([1.0], [1.0], [1.0], 1.0, dim=3, packing=phi)
        return _replica(mix, None, particles=500, collisions=1.0, step=0.5).ipar[8]

    assert E.FETCH_PARTICLES_DENSE < E.FETCH_PARTICLES < E.FETCH_LINKS_PARTICLES
    monkeypatch.setattr(E, "FETCH_PARTICLES", 501)
    monkeypatch.setattr(E, "FETCH_PARTICLES_DENSE", 499)
    monkeypatch.setattr(E, "FETCH_LINKS_PARTICLES", 501)
    assert (level(0.1), level(0.3)) == (0, 2)
    monkeypatch.setattr(E, "FETCH_PARTICLES", 500)
    monkeypatch.setattr(E, "FETCH_LINKS_PARTICLES", 500)
    assert (level(0.1), level(0.3)) == (1, 3)


def _one_buffer(rep, names) -> bool:
    """Whether the arrays ``names`` of a replica are all views of one buffer."""
    roots = set()
    for k in names:
        a = getattr(rep, k)
        while isinstance(a.base, np.ndarray):
            a = a.base
        roots.add(id(a) if a is not getattr(rep, k) else None)
    return len(roots) == 1 and None not in roots


@pytest.mark.parametrize("phi,heating", [(0.3, None), (0.4, WhiteNoise())])
def test_one_block_layout_changes_nothing(monkeypatch, phi, heating):
    """A large state's hot arrays live in one block that starts at a huge-page
    boundary (HUGE_PARTICLES, ``one_block``), also after a checkpoint is loaded:
    a small run forced into that layout (cell scans, and neighbour lists) has
    every hot array inside one buffer, at a 64-byte boundary, the block's first
    at a 2 MiB boundary, and ends in the same state bit for bit as the ordinary
    layout, straight through and resumed from a checkpoint of its first half."""
    from granmix.md import _engine as E

    mix = Mixture.create([1.0, 0.5], [1.0, 0.7], [1.0, 1.0], 0.9, dim=3, packing=phi)
    states = []
    for on in (False, True):
        monkeypatch.setattr(E, "HUGE_PARTICLES", 0 if on else 10**9)
        rep = _replica(mix, heating, particles=400, collisions=3.0, step=0.5)
        assert _one_buffer(rep, E.HOT) == on
        addr = [getattr(rep, k).ctypes.data for k in E.HOT if getattr(rep, k).size]
        if on:  # (the empty arrays of the scheme not used have no place)
            assert addr[0] % E.HUGE_PAGE == 0 and all(a % 64 == 0 for a in addr)
            assert np.all(np.diff(addr) >= 0)  # one after another, no overlap
        rep.advance(rep.n_steps // 2)
        blob = rep.to_bytes()
        rep.advance(rep.n_steps)
        states.append([np.asarray(getattr(rep, k)).tobytes() for k in rep.STATE])
        again = _replica(mix, heating, particles=400, collisions=3.0, step=0.5)
        again.load_bytes(blob)
        assert _one_buffer(again, E.HOT) == on
        again.advance(again.n_steps)
        assert [np.asarray(getattr(again, k)).tobytes() for k in rep.STATE] == states[-1]
    assert states[0] == states[1]


@pytest.mark.parametrize("dim,phi,heating", [(3, 0.1, WhiteNoise()), (2, 0.3, None)])
def test_cell_occupancy_bits_follow_the_cell_lists(dim, phi, heating):
    """The cell scans skip empty cells by a bitset (``Replica.occ``, one bit per
    cell) kept beside the cell lists: after every step (cell crossings, spatial
    sorts, the rebuilds of white noise) it says which cells are not empty, read
    from the lists by numpy; a replica loaded from a checkpoint remakes it."""
    from granmix.md._engine import SORT_EVERY

    mix = Mixture.create([1.0, 0.5], [1.0, 0.7], [1.0, 1.0], 0.8, dim=dim, packing=phi)
    rep = _replica(mix, heating, particles=400, collisions=SORT_EVERY + 5.0, step=5.0)
    assert not rep.lists
    while not rep.done:
        rep.advance(1)
        bits = np.unpackbits(rep.occ.view(np.uint8), bitorder="little")
        assert np.array_equal(bits[:rep.ncells], rep.head >= 0)
        assert not bits[rep.ncells:].any()
    assert rep.tally[K.T_SORT] >= 1 and rep.tally[K.T_CROSS] > 0
    if heating is not None:
        assert rep.tally[K.T_REBUILD] >= 1
    again = _replica(mix, heating, particles=400, collisions=SORT_EVERY + 5.0, step=5.0)
    assert not np.array_equal(again.occ, rep.occ)
    again.load_bytes(rep.to_bytes())
    assert np.array_equal(again.occ, rep.occ)


@njit_kernel
def _tree_change(tk, tw, who, new):
    for q in range(who.shape[0]):
        K._tree_set(tk, tw, who[q], new[q], False)


@njit_kernel
def _tree_drain(tk, tw, out, who):
    for q in range(out.shape[0]):
        out[q] = tk[K.ROOT]
        who[q] = tw[K.ROOT]
        K._tree_set(tk, tw, tw[K.ROOT], np.inf, True)  # the root's particle


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 100, 1001])
@pytest.mark.parametrize("ties", [False, True])
def test_event_tree_against_sorting(n, ties):
    """The 4-ary tournament tree of the event calendar: after random changes
    of the particles' times (``_tree_set``, which stops where a slot is
    unchanged; draining, it walks the root's particle's whole path) every
    inner slot holds the earliest of its four children (the first on a tie,
    numpy's argmin), the leaves after the particles' are empty, the tree is
    the one made afresh from the final times (so it depends on them alone: a
    resumed run takes the same events in the same order), and taking the root
    and raising its time to infinity yields the finite times in sorted order
    (numpy's sort), each of their particles once.  With ties: times drawn
    from four values and infinity."""
    rng = np.random.default_rng(n)

    def draw(m):
        if ties:
            return np.array([0.1, 0.2, 0.3, 0.4, np.inf])[rng.integers(0, 5, m)]
        return rng.random(m)

    keys = draw(n)
    size = K.tree_size(n)
    m = size // 4 - 1  # inner slots
    assert 3 * m + 1 >= n > 3 * m - 2 and size <= 4 * (n + 1) / 3 + 4  # at most two empty leaves
    tk = np.empty(size)
    tw = np.empty(size, dtype=np.int32)
    K.tree_fill(tk, tw, keys.copy())
    who = rng.integers(0, n, 5 * n)
    new = draw(5 * n)
    _tree_change(tk, tw, who, new)
    for w, v in zip(who, new):
        keys[w] = v
    leaf0 = K.first_leaf(size)
    assert leaf0 == m + 3  # the inner slots 3 to m + 2 come first
    np.testing.assert_array_equal(tk[leaf0:leaf0 + n], keys)
    np.testing.assert_array_equal(tw[leaf0:leaf0 + n], np.arange(n))
    assert np.all(tk[leaf0 + n:] == np.inf)
    inner = np.arange(K.ROOT, leaf0)
    kids = 4 * (inner - 2)[:, None] + np.arange(4)
    first = np.argmin(tk[kids], axis=1)
    np.testing.assert_array_equal(tk[inner], tk[kids].min(axis=1))
    np.testing.assert_array_equal(tw[inner], tw[kids[np.arange(m), first]])
    fresh_k, fresh_w = np.empty(size), np.empty(size, dtype=np.int32)
    K.tree_fill(fresh_k, fresh_w, keys.copy())
    np.testing.assert_array_equal(tk[K.ROOT:], fresh_k[K.ROOT:])
    np.testing.assert_array_equal(tw[K.ROOT:], fresh_w[K.ROOT:])
    finite = int(np.isfinite(keys).sum())
    out = np.empty(finite)
    order = np.empty(finite, dtype=np.int32)
    _tree_drain(tk, tw, out, order)
    np.testing.assert_array_equal(out, np.sort(keys)[:finite])
    np.testing.assert_array_equal(np.sort(order), np.flatnonzero(np.isfinite(keys)))
    np.testing.assert_array_equal(keys[order], out)
    assert tk[K.ROOT] == np.inf  # then no event is left


def test_list_capacity_bounds_the_spheres_around_the_largest():
    """list_capacity: K.CAP where the discs-on-a-sphere bound fits (the bound is
    12.9 for equal spheres, at least the kissing number 12), growing as the
    square of (R + r) / r for a small r (a closed form of its own)."""
    from granmix.md._engine import list_capacity

    assert list_capacity([1.0]) == list_capacity([1.0, 0.6]) == K.CAP
    caps = [list_capacity([1.0, r]) for r in (0.5, 0.33, 0.25, 0.1)]
    assert caps == sorted(caps) and caps[0] > K.CAP and all(c % 4 == 0 for c in caps)
    for r in (0.25, 0.1):
        bound = math.pi / math.sqrt(12) * 4 * ((0.5 + 0.5 * r) / (0.5 * r)) ** 2
        assert bound + 8 <= list_capacity([1.0, r]) < bound + 12
    assert math.pi / math.sqrt(12) * 4 * 2 ** 2 >= 12  # equal spheres: the kissing number


def test_dense_mixture_of_very_different_sizes_keeps_its_lists(monkeypatch):
    """Diameters 1 and 0.25, equal volumes, packing 0.45 (neighbour lists): no list
    overflows and no pair overlaps with the capacity of list_capacity; with the
    28 places of a mixture of comparable sizes a list overflowed (the run stops)."""
    import granmix.md._engine as EN

    mix = Mixture.create([1.0, 0.25 ** 3], [1.0, 0.25], [1.0, 20.0], 1.0, packing=0.45)
    rep = _replica(mix, particles=2500, collisions=4.0, step=0.5)
    assert rep.lists and rep.nbr.shape[1] == EN.list_capacity([1.0, 0.25])
    while not rep.done:
        rep.advance(2)
        assert rep.min_gap() > -1e-9
    assert int(rep.tally[K.T_OVERFLOW]) == 0 and int(rep.nn.max()) > K.CAP - 2
    monkeypatch.setattr(EN, "list_capacity", lambda diameter: K.CAP)
    rep = _replica(mix, particles=2500, collisions=4.0, step=0.5)
    with pytest.raises(RuntimeError, match="neighbour list outgrew its 28 places"):
        while not rep.done:
            rep.advance(2)


def test_the_memory_estimate_counts_the_longer_lists_and_the_push():
    from granmix.md._engine import PUSH_HISTORY, list_capacity
    from granmix.md._run import memory_estimate

    even = Mixture.create([1.0, 1.0], [1.0, 1.0], [1.0, 1.0], 1.0, packing=0.3)
    odd = Mixture.create([1.0, 0.001], [1.0, 0.1], [1.0, 1.0], 1.0, packing=0.3)
    n = 10_000
    extra = memory_estimate(odd, n, 10, 1, 1.0)[0] - memory_estimate(even, n, 10, 1, 1.0)[0]
    lists = 8 * (list_capacity([1.0, 0.1]) - K.CAP)
    assert extra == pytest.approx(n * (lists + 8 * 3 * (2 * PUSH_HISTORY + 6)))


def test_homogeneity_indices_of_a_mixture_far_from_equipartition():
    """White noise on diameters 1 and 0.2, masses 1 and 0.008 (20 small per large,
    packing 0.3): T1/T2 is about 14, a homogeneous state.  The flow index is
    scaled by the mass-weighted temperature sum m_i T_i / sum m_i (a cell's
    momentum variance), the density index by the variance of independent
    particles' volumes: both about 1 or less.  Scaled by the number-weighted
    temperature and the cell counts (the indices for one size) they read about
    8 and 2, and in larger boxes flagged such states as clusters."""
    mix = Mixture.create([1.0, 0.008], [1.0, 0.2], [1.0, 20.0], 0.9, packing=0.3)
    res = simulate(mix, WhiteNoise(), particles=2000, collisions=20, burn_in=10, seed=3)
    assert res.temperature_ratio > 10
    flow, dens = res.structure.flow_index, res.structure.density_index
    assert 0.5 < flow < 1.5 and 0.2 < dens < 1.5 and res.homogeneous
    t = np.asarray(res.temperatures)
    counts = np.array([2000 / 21, 2000 * 20 / 21])
    masses = np.array([1.0, 0.008])
    by_mass = np.sum(counts * masses * t) / np.sum(counts * masses)
    by_number = np.sum(counts * t) / np.sum(counts)
    assert flow * by_mass / by_number > 3  # what the number-weighted scale read
