"""Event-driven molecular dynamics (EDMD) of an inelastic hard-sphere mixture.

One replica is a :class:`Replica`: the set-up (species, box, cells, heating
constants) and the full dynamic state (particle rows, event calendar, RNG
state, clock, counters, records), everything a checkpoint needs; the event
loop is :func:`granmix.md._kernels.run_steps`.  :func:`granmix.md.simulate`
drives one or more replicas through the DSMC engine's run loop (same
checkpoints, replicas and progress bar) and combines them.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from granmix import _correlation as C
from granmix.dsmc import _estimators as E
from granmix.dsmc import _kernels as DK
from granmix.dsmc._engine import (HIST_BINS, HIST_WIDTH, RECORD_STEPS, ReplicaConfig,
                                  check_initial_temperatures, split_particles,
                                  start_temperatures)
from granmix.dsmc._engine import Replica as _DSMCReplica
from granmix.heating import FreeCooling, Heating, WhiteNoise, md_heatings, not_a_heating
from granmix.md import _kernels as K
from granmix.mixture import Mixture, ParameterError, close_packing, sphere_volume

__all__ = ["Config", "Replica", "check_config", "MD_HEATINGS", "heating_mode", "enskog_pair_rates",
           "enskog_chi", "lattice", "GR_BINS", "GR_WIDTH", "MAX_PACKING", "record_columns"]

FORMAT = "granmix-md-checkpoint"
#: 5: the event tree (a 4-ary tournament tree instead of a binary heap); 4: int32
#: indices and event counters, neighbour lists, and the records as online
#: blocks and a thinned series (bounded memory); 4, 3 and 2 are refused
FORMAT_VERSION = 5
#: names of the heatings the engine simulates (besides None)
MD_HEATINGS = md_heatings()
#: kernel mode of each heating the engine simulates
_MODES = {WhiteNoise.name: K.MODE_WHITE_NOISE, FreeCooling.name: K.MODE_FREE_COOLING}
#: g_ij(r) histogram: r/sigma_ij - 1 in [0, GR_WIDTH), GR_BINS bins
GR_WIDTH = 0.1
GR_BINS = 20
#: largest packing fraction accepted (the lattice start must fit)
MAX_PACKING = {2: 0.70, 3: 0.50}
#: collisions per particle between two g(r) samples (and overlap checks)
GR_EVERY = 5.0
#: cells are at least the largest diameter wide and hold at least this many
#: particles on average (fewer cell crossings in dilute systems; docs/md.md, Speed)
CELL_OCCUPANCY = 0.125
#: neighbour lists (instead of cell scans) in 3D from this packing fraction up,
#: under white noise from the second (kicks rescan a particle: cheaper from a
#: list); faster there, slower below (docs/md.md, Speed); not measured in 2D
LIST_PACKING = 0.35
LIST_PACKING_NOISE = 0.25
#: neighbour shells: the default skin is such that the largest particle's
#: shell would hold this many other centres in an ideal gas
SHELL_NEIGHBOURS = 8.0
#: from this number of particles on, the event loop prefetches the data of the
#: next event's particle, the partner's row and the cell-list heads around the
#: two particles of a collision (docs/md.md, Speed: paired A/B 1.10-1.21 at
#: 1.08e5 and 1e6 particles, 0.88-0.96 at 10,976, where the state is cached)
FETCH_PARTICLES = 50_000
#: and from this packing fraction on (cell scans) also the rows of the first
#: particle in each of the 3^d cells around the event's particle (paired A/B
#: at 108,000 particles: 1.11 and 1.18 at packing 0.3, 0.97 and 0.98 at 0.1)
FETCH_ROWS_PACKING = 0.2
#: at those packings the prefetches start from this number of particles on,
#: where the state leaves the part of the shared cache the machine gives a
#: process (docs/md.md, Speed: paired 1.21 and 1.01 at 30,000 particles and
#: packing 0.3, 1.23 at 40,000, 0.95 at 25,000; 1.08 at 30,000 and 0.45; at
#: packing 0.1 0.87 at 30,000 and 0.83 at 40,000, hence FETCH_PARTICLES there)
FETCH_PARTICLES_DENSE = 30_000
#: and from this number on also each first particle's link to the next in its
#: cell, so that the walk of a cell list need not wait for it (paired 1.11 and
#: 1.09 at 10^6 particles and packing 0.3, 1.04 at 108,000, 0.92 at 40,000)
FETCH_LINKS_PARTICLES = 200_000
#: from this number of particles on, the arrays the event loop reads are laid out
#: in one block of memory on huge pages (``one_block``): fewer misses of the
#: address translation cache (docs/md.md, Speed: paired 0.99-1.18 at 108,000
#: particles, 1.03-1.04 at 1e6, 0.97-0.99 at 10,976, where they fit anyway)
HUGE_PARTICLES = 50_000
#: the arrays laid out so (state and derived; the records and blocks stay apart)
HOT = ("pv", "ctr", "nbr", "nn", "species", "cnt", "ev_p", "ev_cnt", "cand_t", "cand_p",
       "cand_cnt", "kick_t", "tlast", "cell", "cc", "head", "occ", "nxt", "prv", "tk", "tw")
#: huge-page size and the smallest block numpy asks the kernel to back by them
#: (numpy's rule on Linux: an allocation of 4 MiB or more is madvised MADV_HUGEPAGE)
HUGE_PAGE = 1 << 21
HUGE_BLOCK = 1 << 22
#: margin of the neighbour criterion, in largest diameters (rounding)
SHELL_EPS = 1e-9
#: collisions per particle between two spatial sorts (particles renumbered in
#: cell order so that neighbours stay near in memory; docs/md.md, Speed)
SORT_EVERY = 50.0


def heating_mode(heating) -> int:
    """Kernel mode of the heating; ParameterError('heating: ...') otherwise."""
    if heating is None:
        return K.MODE_NONE
    if isinstance(heating, Heating) and heating.name in MD_HEATINGS:
        return _MODES[heating.name]
    raise not_a_heating(heating, "EDMD", MD_HEATINGS)


def enskog_chi(mixture: Mixture) -> np.ndarray:
    """chi_ij of the dimension's standard closure: BMCSL (3D), Jenkins-Mancini (2D)."""
    model = C.bmcsl if mixture.dim == 3 else C.jenkins_mancini
    return model(mixture)


def enskog_pair_rates(counts, volume: float, mass, diameter, temps, dim: int,
                      chi=None) -> np.ndarray:
    """Expected collisions per unit time of each species pair (i <= j, upper
    triangle of an (N, N) array) for Maxwellian velocities at ``temps``:
    R_ij = N_i n_j chi_ij sigma_ij^(d-1) pi^((d-1)/2) sqrt(2 (T_i/m_i + T_j/m_j)) / Gamma(d/2),
    with n_j -> (N_i - 1)/V and a factor 1/2 for i = j  [1/time].
    ``temps`` may have leading axes (..., N), the result then (..., N, N)
    (the same operations per element).
    """
    counts = np.asarray(counts, dtype=float)
    mass = np.asarray(mass, dtype=float)
    temps = np.asarray(temps, dtype=float)
    sig = 0.5 * (np.asarray(diameter)[:, None] + np.asarray(diameter)[None, :])
    ns = counts.shape[0]
    chi = np.ones((ns, ns)) if chi is None else np.asarray(chi, dtype=float)
    geo = math.pi ** ((dim - 1) / 2) / math.gamma(dim / 2)
    out = np.zeros(temps.shape[:-1] + (ns, ns))
    for i in range(ns):
        for j in range(i, ns):
            g = np.sqrt(2.0 * (temps[..., i] / mass[i] + temps[..., j] / mass[j]))
            pairs = counts[i] * (counts[i] - 1) / 2 if i == j else counts[i] * counts[j]
            out[..., i, j] = pairs / volume * chi[i, j] * sig[i, j] ** (dim - 1) * geo * g
    return out


def lattice(counts, diameter, box: float, dim: int, seed_seq) -> np.ndarray:
    """Overlap-free start: (N, 3) positions (z = 0 in 2D), species given in
    order of ``counts``.

    Tried in turn: the simple cubic (square) lattice of ceil(N^(1/d)) sites a
    side; the same with an even side, the larger particles on the sites of
    even parity (a rock-salt arrangement, so that unlike neighbours meet at
    the lattice spacing and like ones at sqrt(2) times it); in 3D the fcc
    lattice; where no lattice fits (a mixture of very different sizes: one
    spacing cannot suit both), random positions pushed apart
    (:func:`push_apart`).  Sites and positions are drawn at random
    (``seed_seq``).  ParameterError if none of these gives a start without
    overlaps.
    """
    counts = np.asarray(counts, dtype=np.int64)
    key = (counts.tobytes(), np.asarray(diameter, dtype=float).tobytes(), float(box), dim,
           repr(seed_seq.entropy), tuple(seed_seq.spawn_key))
    if _LAST_START.get("key") == key:  # the validation's start, made again by the replica
        return _LAST_START["pos"].copy()
    pos, pushed = _start(counts, diameter, box, dim, seed_seq)
    if pushed:
        _LAST_START.clear()
        _LAST_START.update(key=key, pos=pos.copy())
    return pos


#: the last start made by pushing particles apart (check_config makes the start
#: to validate it and the replica then needs the same one; this takes seconds,
#: a lattice milliseconds)
_LAST_START: dict = {}


def _start(counts, diameter, box: float, dim: int, seed_seq):
    """(positions, whether they were pushed apart): see :func:`lattice`."""
    n = int(counts.sum())
    sp = np.repeat(np.arange(len(counts)), counts)
    rad = 0.5 * np.asarray(diameter, dtype=float)[sp]
    order = np.argsort(-rad, kind="stable")  # largest first
    rng = np.random.default_rng(seed_seq)
    side = int(math.ceil(n ** (1.0 / dim) - 1e-9))
    trials = [("cubic", side), ("rock-salt", side + side % 2)]
    if dim == 3:
        trials.append(("fcc", int(math.ceil((n / 4.0) ** (1.0 / 3.0) - 1e-9))))
    for kind, m in trials:
        h = box / m
        grid = np.stack(np.meshgrid(*([np.arange(m)] * dim), indexing="ij"), -1).reshape(-1, dim)
        if kind == "fcc":
            basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
            sites = (grid[:, None, :] + basis[None]).reshape(-1, 3)
            sites = sites[rng.permutation(len(sites))]
        elif kind == "rock-salt":
            par = grid.sum(axis=1) % 2
            even = grid[par == 0][rng.permutation(int(np.sum(par == 0)))]
            odd = grid[par == 1][rng.permutation(int(np.sum(par == 1)))]
            sites = np.concatenate([even, odd])
        else:
            sites = grid[rng.permutation(len(grid))]
        if len(sites) < n:
            continue
        pos = np.zeros((n, 3))
        pos[order, :dim] = (sites[:n] + 0.25) * h
        if _min_gap(pos, rad, box, dim) > 1e-9:
            return pos, False
    pos = np.zeros((n, 3))
    pushed = push_apart(rad, box, dim, rng)
    if pushed is not None:
        pos[:, :dim] = pushed
        if _min_gap(pos, rad, box, dim) > 1e-9:
            return pos, True
    raise ParameterError(
        f"packing: no start without overlaps was found for these {n} particles (no "
        f"lattice fits, and random positions pushed apart in {PUSH_EVALUATIONS} energy "
        "evaluations still overlap); try a lower packing fraction or another particle number")


#: the most energy evaluations of push_apart, and the margin it keeps between
#: particles (a fraction of the contact distance)
PUSH_EVALUATIONS = 20000
PUSH_MARGIN = 0.02
#: the pairs of vectors L-BFGS keeps (its memory: 2 x PUSH_HISTORY x N x d numbers)
PUSH_HISTORY = 20


def push_apart(rad, box: float, dim: int, rng, evaluations: int | None = None,
               margin: float = PUSH_MARGIN):
    """(N, dim) positions in the periodic box [0, box)^dim where no two particles
    of radii ``rad`` overlap, or None if none was found in ``evaluations``
    (default PUSH_EVALUATIONS) evaluations of the energy.

    Uniform random positions (``rng``), then the harmonic overlap energy
    sum (1 - r_ij / s_ij)^2 over the pairs closer than s_ij = (1 + margin)
    (r_i + r_j) minimized by L-BFGS (:func:`scipy.optimize.minimize`) down to
    zero: the soft-sphere route to an overlap-free packing used in jamming
    studies (O'Hern et al. 2003), which converges below random close packing;
    the margin leaves every pair a gap of about ``margin`` times its contact
    distance.  The pairs of each two radii are found by periodic k-d trees
    (:class:`scipy.spatial.cKDTree`) at their own contact distance (not the
    largest one: a mixture of very different sizes has many small particles
    within the large ones' reach), in sorted order: the result is a function
    of the seed."""
    from scipy.optimize import minimize
    from scipy.spatial import cKDTree

    evaluations = PUSH_EVALUATIONS if evaluations is None else evaluations
    if evaluations < 1:
        return None
    rad = np.asarray(rad, dtype=float)
    n = rad.shape[0]
    sizes = np.unique(rad)
    groups = [np.flatnonzero(rad == a) for a in sizes]

    def wrapped(x):
        y = x.reshape(n, dim) % box
        y[y >= box] = 0.0  # a value that rounds to box
        return y

    def close_pairs(y):
        trees = [cKDTree(y[g], boxsize=box) for g in groups]
        found = []
        for a in range(len(groups)):
            for b in range(a, len(groups)):
                cut = (sizes[a] + sizes[b]) * (1.0 + margin)
                if a == b:
                    p = trees[a].query_pairs(cut, output_type="ndarray")
                    if len(p):
                        found.append(groups[a][p])
                else:
                    m = trees[a].sparse_distance_matrix(trees[b], cut, output_type="ndarray")
                    if len(m):
                        found.append(np.stack([groups[a][m["i"]], groups[b][m["j"]]], axis=1))
        if not found:
            return np.zeros((0, 2), dtype=np.int64)
        pairs = np.sort(np.concatenate(found), axis=1)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]

    def energy(x):
        y = wrapped(x)
        pairs = close_pairs(y)
        grad = np.zeros((n, dim))
        i, j = pairs[:, 0], pairs[:, 1]
        d = y[j] - y[i]
        d -= box * np.round(d / box)
        r = np.sqrt(np.sum(d * d, axis=1))
        sig = (rad[i] + rad[j]) * (1.0 + margin)
        close = (r < sig) & (r > 0.0)
        i, j, d, r, sig = i[close], j[close], d[close], r[close], sig[close]
        over = 1.0 - r / sig
        # dE/dx_j = -2 (1 - r/s) / s * d / r, and the opposite for x_i
        f = (-2.0 * over / (sig * r))[:, None] * d
        np.add.at(grad, j, f)
        np.add.at(grad, i, -f)
        return float(np.sum(over * over)), grad.ravel()

    x0 = (rng.random((n, dim)) * box).ravel()
    res = minimize(energy, x0, jac=True, method="L-BFGS-B",
                   options={"maxfun": evaluations, "maxiter": evaluations, "ftol": 0.0,
                            "gtol": 0.0, "maxcor": PUSH_HISTORY})
    y = wrapped(res.x)
    return y if energy(y.ravel())[0] == 0.0 else None


def one_block(specs: list) -> list:
    """Empty arrays of the ``(shape, dtype)`` pairs ``specs``, one after another,
    each at a 64-byte boundary, in one block of memory that starts at a huge-page
    boundary and is at least HUGE_BLOCK long, so that numpy asks Linux for
    transparent huge pages for it (where the system grants them; elsewhere an
    ordinary block).  One address translation then covers 2 MiB of the state
    instead of 4 kiB.  The block's pages are taken as the arrays are written."""
    specs = [(tuple(shape), np.dtype(dtype)) for shape, dtype in specs]
    sizes = [math.prod(shape) * dt.itemsize for shape, dt in specs]
    total = sum((size + 63) // 64 * 64 for size in sizes)
    buf = np.empty(max(total + HUGE_PAGE, HUGE_BLOCK), dtype=np.uint8)
    off = (-buf.ctypes.data) % HUGE_PAGE
    out = []
    for (shape, dt), size in zip(specs, sizes):
        out.append(buf[off:off + size].view(dt).reshape(shape))
        off += (size + 63) // 64 * 64
    return out


def list_capacity(diameter) -> int:
    """Places of each neighbour list (3D): K.CAP where that holds every
    neighbour a particle can have, otherwise about as many as the smallest
    spheres that fit side by side around the largest one.

    A list does not grow by the skin alone: a small particle next to a large one
    whose list is full must join it once it has come within the large one's
    reach.  The centres of the small spheres (radius r) touching or nearly
    touching a large one (radius R) lie on the sphere of radius R + r; at most
    about 0.9069 x 4 pi (R + r)^2 / (pi r^2) fit there (the densest packing of
    discs, pi / sqrt(12), on that surface; 12.9 for equal spheres against the
    kissing number 12, 26 for diameters 1 and 0.6, 90 for 1 and 0.25), and the
    skins are thin against r (the default skin holds about 8 neighbours).
    Measured with 28 places (6,000 particles, equal volumes of the two sizes):
    no overflow for diameters 1 and 0.33 at packing 0.45 (lists of at most
    28), an overflow for 1 and 0.25 or less."""
    dia = np.asarray(diameter, dtype=float)
    big, small = 0.5 * float(dia.max()), 0.5 * float(dia.min())
    q = min((big + small) / small, 1e4)  # finite for any diameters (the run is sized later)
    around = math.pi / math.sqrt(12.0) * 4.0 * q * q
    if around <= K.CAP - 2:
        return K.CAP
    return 4 * int(math.ceil((around + 8.0) / 4.0))  # and a margin, in groups of 4


def default_skin(counts, diameter, volume: float, dim: int, neighbours: float) -> float:
    """Skin s such that, in an ideal gas of these number densities, the
    largest particle's neighbour range sigma_1j + 2 s holds ``neighbours``
    other centres beyond contact on average (bisection)."""
    rho = np.asarray(counts, dtype=float) / volume
    dia = np.asarray(diameter, dtype=float)
    sig = 0.5 * (dia.max() + dia)
    vd = sphere_volume(dim)

    def held(s):
        return float(np.sum(rho * vd * ((2.0 * (sig + 2.0 * s)) ** dim - (2.0 * sig) ** dim)))

    lo, hi = 0.0, float(dia.max())
    while held(hi) < neighbours:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if held(mid) < neighbours else (lo, mid)
    return 0.5 * (lo + hi)


def _min_gap(pos, rad, box, dim):
    pv = np.zeros((pos.shape[0], 8))
    pv[:, :3] = pos
    pv[:, 7] = rad
    g = np.array([box, box, box if dim == 3 else 1.0])
    return K._near_pairs(pv, np.zeros(len(rad), dtype=np.int64), 0.0, g, 2 * rad.max(), 1,
                         0.0, 0, np.zeros((1, 1, 1)))


def record_columns(ns: int) -> dict:
    """Slices of the per-step values in a replica's online blocks, for ``ns``
    species: T (ns), q (ns), z, zeta, dt, pairs (ns x ns collisions of each
    pair i <= j, row-major), expected (their Enskog chi = 1 counts), flow and
    density (the homogeneity indices, last half of the production only);
    ``width`` the number of columns."""
    sizes = (("T", ns), ("q", ns), ("z", 1), ("zeta", 1), ("dt", 1), ("pairs", ns * ns),
             ("expected", ns * ns), ("flow", 1), ("density", 1))
    out, at = {}, 0
    for name, size in sizes:
        out[name] = at if name in ("z", "zeta", "dt", "flow", "density") else slice(at, at + size)
        at += size
    out["width"] = at
    return out


def checkpoint_header(source) -> dict | None:
    """The header of a checkpoint (a path or a binary file object), read alone;
    None if it is no readable granmix checkpoint."""
    try:
        with np.load(source, allow_pickle=False) as npz:
            header = json.loads(str(npz["header"][()]))
    except Exception:  # noqa: BLE001 - any read failure: not a checkpoint
        return None
    return header if isinstance(header, dict) else None


def old_format_message(where, header: dict) -> str:
    """Why an EDMD checkpoint of another format version is not resumed."""
    return (f"{where} is an EDMD checkpoint of format version {header.get('version')!r}, "
            f"this granmix reads version {FORMAT_VERSION} (an event tree); it cannot be "
            "resumed: start the run afresh (--force replaces the file)")


@dataclass
class Config(ReplicaConfig):
    """Everything that defines one EDMD replica's run (hashed into checkpoints).

    kicks : white-noise kicks per particle per
    collision of one particle (the Poisson kick rate over the Enskog
    collision frequency at the starting temperatures).  tc : the TC model's
    time in mean free times.  recenter : collisions per particle between two
    removals of the centre-of-mass velocity under white noise.
    """

    ENGINE_VERSION: ClassVar[int] = FORMAT_VERSION

    kicks: float = 1.0
    tc: float = 1e-5
    recenter: float = 10.0


class Setup(NamedTuple):
    """What :func:`check_config` derives from a valid configuration."""

    mode: int            #: kernel mode of the heating
    counts: np.ndarray   #: particles per species
    volume: float        #: box volume giving the exact packing fraction
    box: float           #: box side


def uses_lists(mixture: Mixture, white_noise: bool) -> bool:
    """Whether EDMD runs neighbour lists (3D, from packing LIST_PACKING up, from
    LIST_PACKING_NOISE under white noise) rather than cell scans."""
    return mixture.dim == 3 and float(mixture.packing) >= (
        LIST_PACKING_NOISE if white_noise else LIST_PACKING)


def check_dim(d) -> None:
    """EDMD runs in d = 2 (disks) and 3 (spheres)."""
    if d not in (2, 3):
        raise ParameterError(f"dim: EDMD needs d = 2 or 3, got {d}")


def check_config(config: Config, start: bool = False) -> Setup:
    """The one check of an EDMD replica's configuration, made by :class:`Replica`
    and by :func:`granmix.md.simulate` before any process starts (without
    building a replica): a ParameterError naming the parameter for a bad one.

    With ``start``, also that the lattice start fits without overlaps (what
    building a fresh replica would find).
    """
    cfg = config
    mix = cfg.mixture
    if mix.batch_shape != ():
        raise ParameterError("mixture: EDMD needs a single parameter point (no batch axes)")
    d = mix.dim
    check_dim(d)
    mode = heating_mode(cfg.heating)
    phi = float(mix.packing)
    if not 0 < phi <= MAX_PACKING[d]:
        raise ParameterError(
            f"packing: EDMD needs a packing fraction in (0, {MAX_PACKING[d]}] in {d}D, "
            f"got {phi:.6g} (give --packing)")
    for name, val in (("kicks", cfg.kicks), ("tc", cfg.tc), ("recenter", cfg.recenter)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise ParameterError(f"{name}: must be a finite number > 0, got {val!r}")
    counts = split_particles(mix.number_fraction, cfg.particles)
    if np.any(counts < 2):
        raise ParameterError(
            f"particles: {cfg.particles} particles leave fewer than 2 in some species "
            f"(per species: {counts.tolist()}); use more particles")
    diameter = np.asarray(mix.diameter, dtype=float)
    volume = float(np.sum(counts * sphere_volume(d) * diameter ** d)) / phi
    box = volume ** (1.0 / d)
    if box < 3.0 * float(diameter.max()) * (1.0 + 1e-9):
        raise ParameterError(
            f"particles: {cfg.particles} particles make a box of {box:.4g} < 3 largest "
            "diameters; use more particles")
    check_initial_temperatures(cfg.initial_temperatures, mix.n_species)
    if start:
        lattice(counts, diameter, box, d, _start_seeds(cfg)[1])
    return Setup(mode, counts, volume, box)


def _start_seeds(cfg: Config):
    """(RNG words, lattice placement) seed sequences of a fresh replica."""
    return np.random.SeedSequence(cfg.seed, spawn_key=(cfg.replica,)).spawn(2)


class Replica:
    """One EDMD system: set-up and full dynamic state (see the module notes)."""

    FORMAT, FORMAT_VERSION, ENGINE = FORMAT, FORMAT_VERSION, "EDMD"
    #: names of the dynamic arrays saved in a checkpoint
    STATE = ("pv", "ctr", "nbr", "nn", "species", "cnt", "ev_p", "ev_cnt",
             "cand_t", "cand_p", "cand_cnt",
             "kick_t", "tlast", "cell", "cc", "head", "nxt", "prv", "tk", "tw", "rng",
             "clock", "counts", "tally", "hist", "vir", "blocks", "block_part", "block_meta",
             "series", "series_meta", "ghist", "gap", "counts_burn", "progress", "wall")
    # the DSMC engine's checkpoint code (format, digest, checks) serves both
    to_bytes = _DSMCReplica.to_bytes
    state_arrays = _DSMCReplica.state_arrays
    steps_done = _DSMCReplica.steps_done
    done = _DSMCReplica.done

    def __init__(self, config: Config):
        self.config = cfg = config
        mix = cfg.mixture
        d = mix.dim
        setup = check_config(cfg)
        self.mode, self.counts_per_species = setup.mode, setup.counts
        counts = setup.counts
        n = int(counts.sum())
        phi = float(mix.packing)
        self.mass = np.asarray(mix.mass, dtype=float)
        self.diameter = np.asarray(mix.diameter, dtype=float)
        self.volume, self.box = setup.volume, setup.box
        box = setup.box
        smax = float(self.diameter.max())
        self.lists = uses_lists(mix, self.mode == K.MODE_WHITE_NOISE)
        skin = eps = 0.0
        if self.lists:
            # cells of shell centres, at least as wide as the longest neighbour range
            eps = SHELL_EPS * smax
            skin = default_skin(counts, self.diameter, self.volume, d, SHELL_NEIGHBOURS)
            nc = max(3, int(box // ((smax + 2.0 * skin + 2.0 * eps) * (1.0 + 1e-12))))
            skin = min(skin, 0.5 * (box / nc / (1.0 + 1e-12) - smax) - eps)
        else:
            width = max(smax * (1.0 + 1e-9), (CELL_OCCUPANCY * self.volume / n) ** (1.0 / d))
            nc = int(box // width)
        self.skin = skin
        self.g = np.array([box, box, box if d == 3 else 1.0, box / nc, box / nc,
                           box / nc if d == 3 else 1.0, skin, eps])
        ncz = nc if d == 3 else 1
        self.ig = np.array([nc, nc, ncz, -1 if d == 3 else 0, 1 if d == 3 else 0],
                           dtype=np.int64)
        self.ncells = nc * nc * ncz
        self.chi_enskog = enskog_chi(mix) if phi < close_packing(d) else None
        t0 = self.initial_temperatures()
        self.t_start = t0
        rates = enskog_pair_rates(counts, self.volume, self.mass, self.diameter, t0, d,
                                  self.chi_enskog)
        # mean collisions per particle per unit time (each collision involves two)
        self.nu0 = 2.0 * float(rates.sum()) / n
        noise = cfg.heating.noise if self.mode == K.MODE_WHITE_NOISE else 0.0
        t_target = cfg.heating.temperature if self.mode == K.MODE_FREE_COOLING else 1.0
        self.kick_rate = cfg.kicks * self.nu0
        self.fpar = np.array([cfg.step, noise, self.kick_rate, t_target, cfg.tc / self.nu0,
                              HIST_WIDTH, self.volume])
        self.n_burn = int(math.ceil(cfg.burn_in / cfg.step - 1e-9))
        self.n_prod = max(1, int(math.ceil(cfg.collisions / cfg.step - 1e-9)))
        self.n_steps = self.n_burn + self.n_prod
        self.record_every = min(max(1, int(round(cfg.samples / cfg.step))), 2**62)
        self.gr_every = max(1, int(round(GR_EVERY / cfg.step)))
        recenter = min(max(1, int(round(cfg.recenter / cfg.step))), 2**62)
        m = int(max(2, min(8, math.floor((n / 20.0) ** (1.0 / d)))))
        sort_every = max(1, int(round(SORT_EVERY * n / 2)))
        if phi >= FETCH_ROWS_PACKING:
            fetch = 0 if n < FETCH_PARTICLES_DENSE else 2 if n < FETCH_LINKS_PARTICLES else 3
        else:
            fetch = 1 if n >= FETCH_PARTICLES else 0
        # the homogeneity indices are averaged over the steps from here on (and
        # computed only there)
        self.late_from = self.n_burn + self.n_prod // 2
        self.ipar = np.array([self.mode, d, self.n_burn, recenter, 1, m, sort_every,
                              int(self.lists), fetch, self.late_from], dtype=np.int64)
        ns = len(self.mass)
        self.columns = record_columns(ns)
        # one kernel call's per-step records (at most RECORD_STEPS steps) and
        # the values passed on to the blocks and the series
        self._rec = [np.empty((RECORD_STEPS,) + shape, dtype=dtype) for shape, dtype in (
            ((), float), ((ns,), float), ((ns,), float), ((), float), ((), float), ((), float),
            ((), float), ((ns, ns), np.int64))]
        self._values = np.empty((RECORD_STEPS, self.columns["width"]))
        self._rows = np.empty((RECORD_STEPS, ns + 1))
        self.digest = cfg.digest()
        self._fresh_state()

    # ---------------------------------------------------------- state
    def initial_temperatures(self) -> np.ndarray:
        cfg = self.config
        mix = cfg.mixture
        if self.chi_enskog is not None:  # the theory with the chi the run measures against
            mix = mix.replace(correlation=self.chi_enskog)
        return start_temperatures(cfg, mix)

    def _fresh_state(self):
        cfg = self.config
        d = cfg.mixture.dim
        counts = self.counts_per_species
        ns = len(counts)
        n = int(counts.sum())
        words_seq, place_seq = _start_seeds(cfg)
        self.rng = DK.seed_state(words_seq.generate_state(4, np.uint64))
        pos = lattice(counts, self.diameter, self.box, d, place_seq)
        species = np.repeat(np.arange(ns), counts).astype(np.int32)
        # particles numbered in cell order (memory locality of the scans)
        cw = self.g[3:6]
        key = np.floor(pos / cw).astype(np.int64)
        perm = np.lexsort((key[:, 2], key[:, 1], key[:, 0]))
        pos = pos[perm]
        species = species[perm]
        v = DK.normals(self.rng, n * d, DK.ZIG_X, DK.ZIG_R).reshape(n, d)
        t0 = self.t_start
        for s in range(ns):
            sel = species == s
            blk = v[sel] - v[sel].mean(axis=0)
            blk *= math.sqrt(t0[s] * d * blk.shape[0] / (self.mass[s] * np.sum(blk * blk)))
            v[sel] = blk
        pv = np.zeros((n, 8))
        pv[:, :3] = pos
        pv[:, 3:3 + d] = v
        pv[:, 7] = 0.5 * self.diameter[species]
        self.pv = pv
        self.species = species
        # int32 indices and event counters (counters are compared for equality
        # only, so they may wrap around): a smaller state, fewer cache misses
        self.cnt = np.zeros(n, dtype=np.int32)
        self.ev_p = np.zeros(n, dtype=np.int32)
        self.ev_cnt = np.zeros(n, dtype=np.int32)
        # the arrays of the scheme not used are empty
        nl, ncl = (n, 0) if self.lists else (0, n)
        self.ctr = np.zeros((nl, 4))  # shell centre and reach (radius + skin)
        self.nbr = np.zeros((nl, list_capacity(self.diameter)), dtype=np.int32)
        self.nn = np.zeros(nl, dtype=np.int32)
        self.cand_t = np.zeros(ncl)
        self.cand_p = np.zeros(ncl, dtype=np.int32)
        self.cand_cnt = np.zeros(ncl, dtype=np.int32)
        if self.mode == K.MODE_WHITE_NOISE:
            u = DK.uniforms(self.rng, n)
            self.kick_t = -np.log1p(-u) / self.kick_rate
        else:
            self.kick_t = np.full(n, np.inf)
        self.tlast = np.full(n, -np.inf)
        self.cell = np.zeros(n, dtype=np.int32)
        self.cc = np.zeros((ncl, 3), dtype=np.int32)  # cell coordinates
        self.head = np.zeros(self.ncells, dtype=np.int32)
        # cell scans: one bit per cell, set where the cell is not empty (derived from
        # head: not saved; a last word of padding)
        self.occ = np.zeros(0 if self.lists else self.ncells // 64 + 2, dtype=np.uint64)
        self.nxt = np.zeros(n, dtype=np.int32)
        self.prv = np.zeros(n, dtype=np.int32)
        # the event tree (a 4-ary tournament tree): each slot's time and particle
        self.tk = np.zeros(K.tree_size(n))
        self.tw = np.zeros(K.tree_size(n), dtype=np.int32)
        tmix = float(np.sum(counts * t0) / n)
        self.clock = np.array([0.0, tmix])
        self.tally = np.zeros(K.N_TALLY, dtype=np.int64)
        if self.lists:
            K.rebuild_lists(self.pv, self.ctr, self.nbr, self.nn, self.cell, self.head,
                            self.nxt, self.prv, self.cnt, self.ev_p, self.ev_cnt, self.kick_t,
                            self.tk, self.tw, self.clock, self.g, self.ig,
                            self.tally)
            self._check_lists()
        else:
            K.rebuild(self.pv, self.cell, self.cc, self.head, self.occ, self.nxt, self.prv,
                      self.cnt, self.ev_p, self.ev_cnt, self.cand_t, self.cand_p, self.cand_cnt,
                      self.kick_t, self.tk, self.tw, self.clock, self.g, self.ig)
        self.counts = np.zeros((ns, ns), dtype=np.int64)
        self.hist = np.zeros((ns, HIST_BINS))
        self.vir = np.zeros(1)
        # production: online blocks of the per-step values (record_columns)
        self.blocks = np.zeros((E.BLOCKS, self.columns["width"]))
        self.block_part = np.zeros(self.columns["width"])
        self.block_meta = np.array([1, 0, 0], dtype=np.int64)
        # the whole run: (t, T_s) at the ends of the steps, every series_meta[1] steps
        self.series = np.zeros((E.SERIES_POINTS, ns + 1))
        self.series_meta = np.array([0, self.record_every], dtype=np.int64)
        self.ghist = np.zeros((ns, ns, GR_BINS))
        self.gap = np.array([self.min_gap()])
        self.counts_burn = np.zeros((ns, ns), dtype=np.int64)
        self.progress = np.zeros(1, dtype=np.int64)  # steps done
        self.wall = np.zeros(2)  # wall and CPU seconds spent (not part of the physics)
        self._lay_out()

    def _lay_out(self):
        """A large state's hot arrays into one block on huge pages (``one_block``)."""
        if self.pv.shape[0] >= HUGE_PARTICLES:
            views = one_block([(getattr(self, k).shape, getattr(self, k).dtype) for k in HOT])
            for name, view in zip(HOT, views):  # one at a time: about one state in memory
                view[...] = getattr(self, name)
                setattr(self, name, view)

    def _check_lists(self):
        if self.tally[K.T_OVERFLOW] > 0:
            raise RuntimeError(
                f"EDMD: a neighbour list outgrew its {self.nbr.shape[1]} places (a defect of the engine; "
                "the run stopped)")

    def min_gap(self) -> float:
        """Smallest (r_ij - sigma_ij)/sigma_ij over all pairs now (< 0: overlap)."""
        return float(K._near_pairs(self.pv, self.species, self.clock[0], self.g,
                                   float(self.diameter.max()), len(self.mass), 0.0, 0,
                                   self.ghist))

    def _sample_pairs(self):
        gap = K._near_pairs(self.pv, self.species, self.clock[0], self.g,
                            float(self.diameter.max()) * (1.0 + GR_WIDTH), len(self.mass),
                            GR_WIDTH, GR_BINS, self.ghist)
        self.gap[0] = min(self.gap[0], gap)

    def advance(self, n_steps: int) -> int:
        """Run up to ``n_steps`` more steps; returns how many ran.  Pair
        distances (g(r), overlap check) are sampled every ``gr_every`` steps
        after the burn-in, at the same steps however the run is cut."""
        ran = 0
        while ran < n_steps and not self.done:
            k0 = self.steps_done
            nxt = (k0 // self.gr_every + 1) * self.gr_every
            if k0 < self.n_burn:
                nxt = min(nxt, self.n_burn)
            k = min(n_steps - ran, nxt - k0, self.n_steps - k0, RECORD_STEPS)
            t_prev = float(self.clock[0])  # the end of the previous step
            counts_prev = self.counts.copy()
            rec = [a[:k] for a in self._rec]
            K.run_steps(self.pv, self.ctr, self.nbr, self.nn, self.species, self.cnt,
                        self.ev_p, self.ev_cnt, self.cand_t, self.cand_p, self.cand_cnt,
                        self.kick_t, self.tlast, self.cell, self.cc, self.head, self.occ, self.nxt,
                        self.prv, self.tk, self.tw, self.rng,
                        self.clock, self.counts, self.tally, self.hist, self.vir, self.mass,
                        self.alpha, self.g, self.ig, self.fpar, self.ipar, DK.ZIG_X, DK.ZIG_R,
                        k, k0, *rec)
            self._check_lists()
            self._record(k0, t_prev, counts_prev, *rec)
            self.progress[0] = k0 + k
            ran += k
            kd = self.steps_done
            if kd == self.n_burn:
                self.counts_burn[:] = self.counts
            if kd > self.n_burn and kd % self.gr_every == 0:
                self._sample_pairs()
        return ran

    def _record(self, k0, t_prev, counts_prev, rec_t, rec_T, rec_q, rec_vir, rec_T0, rec_flow,
                rec_dens, rec_c):
        """Add the records of steps k0 .. k0 + k - 1 (all burn-in or all production)
        to the thinned series and, in the production, to the online blocks.

        Per production step (columns of :func:`record_columns`): the species
        temperatures (free cooling: scaled to the target mixture temperature),
        q, Z = 1 + virial / (d N T dt) (T the mean of the mixture temperatures
        at the step's start and end), the cooling-rate numerator
        2 (sqrt(T0/T1) - 1) sqrt(T_target/T0) and the step length dt, the pair
        collisions and their Enskog (chi = 1) expectations, and the homogeneity
        indices of the steps in the last half of the production (0 before).
        Only operations element by element over the steps and the sums of
        ``estimators.add_to_blocks`` in step order: the blocks do not depend
        on how the run is cut into calls (resume bit for bit).
        """
        k = rec_t.shape[0]
        ns = len(self.mass)
        rows = self._rows[:k]
        rows[:, 0] = rec_t
        rows[:, 1:] = rec_T
        E.add_to_series(self.series, self.series_meta, k0, rows)
        if k0 < self.n_burn:
            return
        col = self.columns
        n_per = self.counts_per_species
        n = float(n_per.sum())
        d = self.config.mixture.dim
        t_target = float(self.fpar[3])
        dt = np.empty(k)
        dt[0] = rec_t[0] - t_prev
        dt[1:] = rec_t[1:] - rec_t[:-1]
        tmix_end = np.zeros(k)
        for s in range(ns):
            tmix_end += rec_T[:, s] * float(n_per[s])
        tmix_end /= n
        tmix_beg = rec_T0
        tbar = 0.5 * (tmix_beg + tmix_end)
        v = self._values[:k]
        if self.mode == K.MODE_FREE_COOLING:
            v[:, col["T"]] = rec_T * (t_target / tmix_end)[:, None]
        else:
            v[:, col["T"]] = rec_T
        v[:, col["q"]] = rec_q
        v[:, col["z"]] = 1.0 + rec_vir / (d * n * tbar * dt)
        v[:, col["zeta"]] = 2.0 * (np.sqrt(tmix_beg / tmix_end) - 1.0) * np.sqrt(
            t_target / tmix_beg)
        v[:, col["dt"]] = dt
        v[:, col["pairs"]] = np.diff(rec_c, axis=0, prepend=counts_prev[None]).reshape(k, -1)
        temps = rec_T * tbar[:, None] / tmix_end[:, None]
        v[:, col["expected"]] = (enskog_pair_rates(n_per, self.volume, self.mass, self.diameter,
                                                   temps, d) * dt[:, None, None]).reshape(k, -1)
        late = np.arange(k0, k0 + k) >= self.late_from
        v[:, col["flow"]] = np.where(late, rec_flow, 0.0)
        v[:, col["density"]] = np.where(late, rec_dens, 0.0)
        E.add_to_blocks(self.blocks, self.block_part, self.block_meta, v)

    def load_bytes(self, data: bytes, where: str = "checkpoint"):
        """The DSMC engine's reader, after refusing in one line an EDMD checkpoint of
        another format version (version 2 kept every step's records)."""
        header = checkpoint_header(io.BytesIO(data))
        if header is not None and header.get("format") == FORMAT \
                and header.get("version") != FORMAT_VERSION:
            raise ParameterError("checkpoint", old_format_message(where, header))
        _DSMCReplica.load_bytes(self, data, where)
        if not self.lists:
            K.fill_occupancy(self.head, self.occ)
        self._lay_out()

    @property
    def alpha(self) -> np.ndarray:
        return np.ascontiguousarray(self.config.mixture.restitution, dtype=float)
