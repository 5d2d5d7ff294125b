"""DSMC of the homogeneous (Enskog-)Boltzmann equation of an inelastic mixture.

One replica is a :class:`Replica`: static set-up arrays (species layout,
pair-type constants) and the dynamic state (velocities, RNG state, clock,
counters, records), everything a checkpoint needs.  :func:`simulate` (in
:mod:`granmix.dsmc._run`) drives one or more replicas and combines them.

Algorithm (details and measured effects in docs/dsmc.md):

* no cells; species-sorted velocity rows, no per-particle label;
* rows of each species sorted into speed classes at each sweep, with bounds
  b the exact maxima of |v| (about the centre of mass) of their members;
  pair (p, q) has the majorant b_p + b_q >= |g|, sampled by picking one
  particle with probability proportional to its class bound and the other
  uniformly, from tables fixed for the whole step; a particle that a
  collision makes faster than its class's bound becomes "hot", with its
  class's hot bound (raised as needed), whose excess a second candidate
  stream proposes, so no candidate can exceed its majorant (exact thinning,
  no majorant-overflow bias);
* acceptance |g|/(B_p + B_q) (B the hot bound for hot particles); sigma
  drawn directly from the (sigma.g)-weighted hemisphere distribution;
* time advanced by 1/R per candidate, R the total majorant rate;
* the run is cut into steps of ``step`` collisions per particle (from the
  Gaussian collision frequency at the current temperatures); after each
  step a sweep applies the heating (white noise: one kick of variance
  xi0^2 dt per component, three-point or Gaussian, symmetric splitting; free
  cooling: rescaling to the target mixture temperature; elastic bath: the
  bath species redrawn from its Maxwellian), removes the centre-of-mass
  velocity, rebuilds the speed classes and records the temperatures.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from granmix.dsmc import _estimators as E
from granmix.dsmc import _kernels as K
from granmix.errors import _short
from granmix.heating import ElasticBath, FreeCooling, WhiteNoise, not_a_heating
from granmix.mixture import Mixture, ParameterError

__all__ = ["Replica", "FORMAT", "FORMAT_VERSION", "heating_mode", "split_particles",
           "pair_constants"]

FORMAT = "granmix-dsmc-checkpoint"
FORMAT_VERSION = 4
#: white-noise kicks per velocity component and step: three-point (weak
#: second order, the default) or Gaussian (docs/dsmc.md)
KICKS = {"three-point": K.KICK_THREE_POINT, "gaussian": K.KICK_GAUSSIAN}
#: histogram of c = v_x/v0 on [-HIST_WIDTH, HIST_WIDTH]
HIST_WIDTH = 4.0
HIST_BINS = 80
#: speed-class edges in units of v0 = sqrt(2T/m) (docs/dsmc.md: measured choice)
SPEED_CLASS_EDGES = (2.0,)
#: steps per kernel call at most (the per-step record buffers of a replica)
RECORD_STEPS = 1024


#: the heatings the engine simulates (besides None: MODE_NONE) and their
#: kernel modes: the one map from heating to kernel
HEATING_MODES = {WhiteNoise: K.MODE_WHITE_NOISE, FreeCooling: K.MODE_FREE_COOLING,
                 ElasticBath: K.MODE_BATH}
#: names of the heatings the engine simulates (besides None)
DSMC_HEATINGS = tuple(cls.name for cls in HEATING_MODES)


def heating_mode(heating, n_species: int) -> tuple[int, int]:
    """(kernel mode, bath species or -1); ParameterError('heating: ...') otherwise."""
    if heating is None:
        return K.MODE_NONE, -1
    mode = next((m for cls, m in HEATING_MODES.items() if isinstance(heating, cls)), None)
    if mode == K.MODE_BATH:
        if not 0 <= heating.bath < n_species:
            raise ParameterError(
                f"bath: species index {heating.bath} is outside 0..{n_species - 1}")
        if n_species < 2:
            raise ParameterError("heating: an elastic bath needs at least two species")
        return K.MODE_BATH, int(heating.bath)
    if mode is not None:
        return mode, -1
    raise not_a_heating(heating, "DSMC", DSMC_HEATINGS)


def split_particles(fractions: np.ndarray, particles: int) -> np.ndarray:
    """Particles per species by largest remainders (sum = particles)."""
    raw = np.asarray(fractions, dtype=float) * particles
    counts = np.floor(raw).astype(np.int64)
    rest = particles - int(counts.sum())
    order = np.argsort(-(raw - counts), kind="stable")
    counts[order[:rest]] += 1
    return counts


def pair_constants(mixture: Mixture, counts: np.ndarray, bath: int):
    """Pair types and their constants.

    Returns (pi, pj, pk, ap, aq, volume): pair type k collides species pi[k]
    with pj[k]; one pair collides at rate pk[k] |g| with pk = chi sigma^(d-1)
    beta_1 / V (same-species pairs, N_i (N_i - 1)/2 of them, at N_i/(N_i - 1)
    times that, so that one particle meets its own species at the Boltzmann
    rate n_i beta_1 chi sigma^(d-1) |g|); the velocity
    changes are v_p -= ap delta, v_q += aq delta with delta = (sigma.g) sigma,
    ap = mu_ji (1 + alpha), aq = mu_ij (1 + alpha) (0 for a bath partner).
    """
    d = mixture.dim
    beta1 = math.pi ** ((d - 1) / 2) / math.gamma((d + 1) / 2)
    n_tot = float(np.sum(mixture.number_density))
    volume = float(counts.sum()) / n_tot
    chi = mixture.pair_correlation
    sig = mixture.pair_diameter
    alpha = mixture.restitution
    m = mixture.mass
    pi, pj, pc, ap, aq = [], [], [], [], []
    ns = mixture.n_species
    for i in range(ns):
        for j in range(i, ns):
            if i == bath and j == bath:
                continue
            if i == j:
                if counts[i] < 2:
                    continue
                corr = counts[i] / (counts[i] - 1.0)
            else:
                if counts[i] < 1 or counts[j] < 1:
                    continue
                corr = 1.0
            a, b = i, j
            if a == bath:
                a, b = b, a
            c = corr * chi[i, j] * sig[i, j] ** (d - 1) * beta1 / volume
            pi.append(a)
            pj.append(b)
            pc.append(c)
            ap.append(m[b] / (m[a] + m[b]) * (1.0 + alpha[a, b]))
            aq.append(0.0 if b == bath else m[a] / (m[a] + m[b]) * (1.0 + alpha[a, b]))
    return (np.array(pi, dtype=np.int64), np.array(pj, dtype=np.int64), np.array(pc),
            np.array(ap), np.array(aq), volume)


def _digest(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


@dataclass
class ReplicaConfig:
    """What defines one replica's run in either engine (hashed into checkpoints);
    each engine's ``Config`` adds its own fields and its ``ENGINE_VERSION``.

    collisions, burn_in, step, samples : collisions per particle (production,
    discarded first, between two records, between two samples of the series).
    """

    ENGINE_VERSION: ClassVar[int]

    mixture: Mixture
    heating: object
    particles: int
    collisions: float
    burn_in: float
    step: float
    samples: float
    seed: int
    replica: int
    initial_temperatures: tuple | None = None

    def describe(self) -> dict:
        h = self.heating
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["mixture"] = self.mixture.to_dict()
        out["heating"] = None if h is None else {
            "name": h.name, **{k: getattr(h, k) for k in h.__dataclass_fields__}}
        out["engine"] = self.ENGINE_VERSION
        return out

    def digest(self) -> str:
        text = json.dumps(self.describe(), sort_keys=True, default=float)
        return hashlib.sha256(text.encode()).hexdigest()


@dataclass
class Config(ReplicaConfig):
    """Everything that defines one DSMC replica's run (hashed into checkpoints).

    kick : the white-noise kick distribution (one of ``KICKS``).
    """

    ENGINE_VERSION: ClassVar[int] = FORMAT_VERSION

    kick: str = "three-point"


def check_config(config: Config) -> tuple[int, int, np.ndarray]:
    """The one check of a replica's configuration, made by :class:`Replica` and by
    :func:`granmix.dsmc.simulate` before any process starts (without building a
    replica): a ParameterError naming the parameter for a bad one.

    Returns (kernel mode, bath species or -1, particles per species).
    """
    mix = config.mixture
    if mix.batch_shape != ():
        raise ParameterError("mixture: DSMC needs a single parameter point (no batch axes)")
    if mix.dim < 2:
        raise ParameterError(f"dim: DSMC needs d >= 2, got {mix.dim}")
    mode, bath = heating_mode(config.heating, mix.n_species)
    counts = split_particles(mix.number_fraction, config.particles)
    if np.any(counts < 2):
        raise ParameterError(
            f"particles: {config.particles} particles leave fewer than 2 in some species "
            f"(per species: {counts.tolist()}); use more particles")
    if not isinstance(config.kick, str) or config.kick not in KICKS:
        raise ParameterError(f"kick: unknown white-noise kick {_short(config.kick)}; "
                             f"choose from {', '.join(KICKS)}")
    check_initial_temperatures(config.initial_temperatures, mix.n_species)
    return mode, bath, counts


def theory_temperatures(mixture: Mixture, heating) -> np.ndarray | None:
    """The theory's steady temperatures of ``mixture`` under ``heating``, where it
    finds them (all finite and > 0); None otherwise (no heating, no steady state,
    not computable)."""
    if heating is None:
        return None
    try:
        from granmix.theory import steady_state
        res = steady_state(mixture, heating)
        tt = np.asarray(res.temperatures, dtype=float)
    except (ValueError, ArithmeticError):
        return None
    if bool(np.all(res.success)) and tt.shape == (mixture.n_species,) \
            and np.all(np.isfinite(tt)) and np.all(tt > 0):
        return tt
    return None


def start_temperatures(config: ReplicaConfig, mixture: Mixture) -> np.ndarray:
    """A replica's starting temperatures (either engine): ``initial_temperatures``
    (checked by :func:`check_initial_temperatures`), 1 without heating, else the
    theory's steady state of ``mixture`` where it is found (1 otherwise)."""
    if config.initial_temperatures is not None:
        return np.asarray(config.initial_temperatures, dtype=float)
    tt = theory_temperatures(mixture, config.heating)
    return np.ones(mixture.n_species) if tt is None else tt


def with_bath(t0: np.ndarray, heating) -> np.ndarray:
    """Starting temperatures ``t0`` with an elastic bath's species at the bath
    temperature (a copy; ``t0`` itself where there is no bath to set)."""
    if isinstance(heating, ElasticBath) and 0 <= heating.bath < len(t0):
        t0 = np.array(t0, dtype=float)
        t0[heating.bath] = heating.temperature
    return t0


def check_initial_temperatures(value, ns: int) -> None:
    """``initial_temperatures`` of a replica (DSMC or EDMD): None, or ``ns`` finite
    values > 0 (ParameterError otherwise)."""
    if value is not None:
        t0 = np.asarray(value, dtype=float)
        if t0.shape != (ns,) or np.any(~np.isfinite(t0)) or np.any(t0 <= 0):
            raise ParameterError(
                f"initial_temperatures: give {ns} finite values > 0, got {t0.tolist()}")


class Replica:
    """One independent DSMC system: set-up and full dynamic state."""

    #: checkpoint format (name, version, engine named in messages)
    FORMAT, FORMAT_VERSION, ENGINE = FORMAT, FORMAT_VERSION, "DSMC"
    #: names of the dynamic arrays saved in a checkpoint
    #: (the records are bounded: online blocks of the production's per-step
    #: values and a thinned time series, estimators.add_to_blocks/add_to_series)
    STATE = ("v", "layout", "rng", "temps", "tref", "clock", "counts", "tally", "hist",
             "blocks", "block_part", "block_meta", "series", "series_meta", "counts_burn",
             "progress", "wall")

    def __init__(self, config: Config):
        self.config = cfg = config
        mix = cfg.mixture
        self.mode, self.bath, counts = check_config(cfg)
        self.counts_per_species = counts
        self.start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.mass = np.asarray(mix.mass, dtype=float)
        (self.pi, self.pj, self.pk, self.ap, self.aq,
         self.volume) = pair_constants(mix, counts, self.bath)
        if self.pi.size == 0:
            raise ParameterError("particles: no pair of particles can collide")
        d = mix.dim
        n_eff = counts / self.volume
        weight = (mix.pair_correlation * mix.pair_diameter ** (d - 1) * n_eff[None, :]
                  * math.pi ** ((d - 1) / 2) / math.gamma(d / 2))
        if self.bath >= 0:
            weight = weight.copy()
            weight[self.bath, self.bath] = 0.0
        self.nu_w = np.ascontiguousarray(weight)
        noise = cfg.heating.noise if self.mode == K.MODE_WHITE_NOISE else 0.0
        t_target = cfg.heating.temperature if self.mode == K.MODE_FREE_COOLING else 1.0
        t_bath = cfg.heating.temperature if self.mode == K.MODE_BATH else 1.0
        self.n_burn = int(math.ceil(cfg.burn_in / cfg.step - 1e-9))
        self.n_prod = max(1, int(math.ceil(cfg.collisions / cfg.step - 1e-9)))
        self.n_steps = self.n_burn + self.n_prod
        self.record_every = min(max(1, int(round(cfg.samples / cfg.step))), 2**62)
        hist_every = max(1, int(round(2.0 / cfg.step)))  # a snapshot every ~2 collisions
        self.params = K.RunParams(
            step=float(cfg.step), noise=float(noise), t_target=float(t_target),
            t_bath=float(t_bath), hist_width=float(HIST_WIDTH), mode=int(self.mode),
            bath=int(self.bath), hist_every=int(hist_every), hist_from=int(self.n_burn),
            kick=int(KICKS[cfg.kick]))
        self.cedges = np.asarray(SPEED_CLASS_EDGES, dtype=float)
        self._scratch = np.empty((int(self.start[-1]), d))
        self._work = K.make_workspace(int(self.start[-1]), mix.n_species, self.pi.size,
                                      len(SPEED_CLASS_EDGES) + 1, d)
        ns = mix.n_species
        # per-step records of one kernel call (time, T, q, f - 1, and the
        # values passed on to the blocks and the series)
        self._rec_t = np.empty(RECORD_STEPS)
        self._rec_T = np.empty((RECORD_STEPS, ns))
        self._rec_q = np.empty((RECORD_STEPS, ns))
        self._rec_lns = np.empty(RECORD_STEPS)
        self._rec_values = np.empty((RECORD_STEPS, 2 * ns + 2))
        self._rec_series = np.empty((RECORD_STEPS, ns + 1))
        self.digest = cfg.digest()
        self._fresh_state()

    # ---------------------------------------------------------- state
    def initial_temperatures(self) -> np.ndarray:
        cfg = self.config
        return with_bath(start_temperatures(cfg, cfg.mixture), cfg.heating)

    def _fresh_state(self):
        cfg = self.config
        ns = cfg.mixture.n_species
        d = cfg.mixture.dim
        n = int(self.start[-1])
        seq = np.random.SeedSequence(cfg.seed, spawn_key=(cfg.replica,))
        self.rng = K.seed_state(seq.generate_state(4, np.uint64))
        t0 = self.initial_temperatures()
        v = K.normals(self.rng, n * d, K.ZIG_X, K.ZIG_R).reshape(n, d)
        for s in range(ns):
            # each species at rest on average and exactly at its initial temperature
            blk = v[self.start[s]:self.start[s + 1]]
            blk -= blk.mean(axis=0)
            blk *= math.sqrt(t0[s] * d * blk.shape[0] / (self.mass[s] * np.sum(blk * blk)))
        self.v = np.ascontiguousarray(v)
        # class starts of the rows (set by the kernel's first sort; -1: unsorted)
        self.layout = np.full((ns, len(SPEED_CLASS_EDGES) + 2), -1, dtype=np.int64)
        self.temps = np.zeros(ns)
        for s in range(ns):
            blk = self.v[self.start[s]:self.start[s + 1]]
            w2 = np.einsum("ij,ij->i", blk, blk)
            self.temps[s] = self.mass[s] * w2.sum() / (d * blk.shape[0])
        self.tref = self.temps.copy()
        self.clock = np.zeros(2)
        self.counts = np.zeros((ns, ns), dtype=np.int64)
        self.tally = np.zeros(2, dtype=np.int64)
        self.hist = np.zeros((ns, HIST_BINS))
        # production: online blocks of (T_s, q_s, f - 1, dt) per step
        self.blocks = np.zeros((E.BLOCKS, 2 * ns + 2))
        self.block_part = np.zeros(2 * ns + 2)
        self.block_meta = np.array([1, 0, 0], dtype=np.int64)
        # the whole run: (t, T_s) every series_meta[1] steps
        self.series = np.zeros((E.SERIES_POINTS, ns + 1))
        self.series_meta = np.array([0, self.record_every], dtype=np.int64)
        self.counts_burn = np.zeros((ns, ns), dtype=np.int64)
        self.progress = np.zeros(1, dtype=np.int64)  # steps done
        self.wall = np.zeros(2)  # wall and CPU seconds spent (not part of the physics)

    @property
    def steps_done(self) -> int:
        return int(self.progress[0])

    @property
    def done(self) -> bool:
        return self.steps_done >= self.n_steps

    def advance(self, n_steps: int) -> int:
        """Run up to ``n_steps`` more steps; returns how many ran."""
        k0 = self.steps_done
        n_steps = min(n_steps, self.n_steps - k0)
        if n_steps <= 0:
            return 0
        if k0 < self.n_burn < k0 + n_steps:
            n_steps = self.n_burn - k0  # stop at the end of the burn-in
        done = 0
        while done < n_steps:
            self._run_chunk(k0 + done, min(n_steps - done, RECORD_STEPS))
            done = self.steps_done - k0
        if self.steps_done == self.n_burn:
            self.counts_burn[:] = self.counts
        return n_steps

    def _run_chunk(self, k0: int, n: int):
        """Run steps k0 .. k0 + n - 1 (all burn-in or all production) and record them."""
        ns = self.temps.shape[0]
        rec_t, rec_T = self._rec_t[:n], self._rec_T[:n]
        rec_q, rec_lns = self._rec_q[:n], self._rec_lns[:n]
        t_prev = self.clock[1]  # the end of the previous step
        K.run_steps(self.v, self.layout, self.start, self.mass, self.rng, self.temps, self.tref,
                    self.clock,
                    self.counts, self.tally, self.hist, self.pi, self.pj, self.pk, self.ap,
                    self.aq, self.nu_w, self.params, self._work, self.cedges, self._scratch,
                    K.ZIG_X, K.ZIG_R,
                    n, k0, rec_t, rec_T, rec_q, rec_lns, (0,) * self.v.shape[1])
        values = self._rec_values[:n]
        dts = values[:, 2 * ns + 1]
        dts[0] = rec_t[0] - t_prev
        dts[1:] = rec_t[1:] - rec_t[:-1]
        if k0 >= self.n_burn:
            values[:, :ns] = rec_T
            values[:, ns:2 * ns] = rec_q
            values[:, 2 * ns] = rec_lns
            E.add_to_blocks(self.blocks, self.block_part, self.block_meta, values)
        rows = self._rec_series[:n]
        # white noise: the records are averages over their steps, placed at the midpoints
        rows[:, 0] = rec_t - 0.5 * dts if self.mode == K.MODE_WHITE_NOISE else rec_t
        rows[:, 1:] = rec_T
        E.add_to_series(self.series, self.series_meta, k0, rows)
        self.progress[0] = k0 + n

    @property
    def accepted(self) -> int:
        return int(self.counts.sum())

    # ----------------------------------------------------- checkpoint
    def state_arrays(self) -> dict:
        return {name: getattr(self, name) for name in self.STATE}

    def to_bytes(self) -> bytes:
        arrays = self.state_arrays()
        physics = {k: a for k, a in arrays.items() if k != "wall"}
        header = {"format": self.FORMAT, "version": self.FORMAT_VERSION, "params": self.digest,
                  "checksum": _digest(arrays), "physics": _digest(physics)}
        buf = io.BytesIO()
        np.savez(buf, header=np.array(json.dumps(header)), **arrays)
        return buf.getvalue()

    def load_bytes(self, data: bytes, where: str = "checkpoint"):
        """Replace the state by a checkpoint's; ParameterError('checkpoint: ...') if it
        is corrupt, truncated, of another format or of another run."""
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                header = json.loads(str(npz["header"][()]))
                if not isinstance(header, dict) or header.get("format") != self.FORMAT:
                    raise ParameterError(
                        f"checkpoint: {where} is not a granmix {self.ENGINE} checkpoint")
                arrays = {name: npz[name] for name in self.STATE}
        except ParameterError:
            raise
        except Exception as exc:  # noqa: BLE001 - any read failure means a bad file
            raise ParameterError(
                f"checkpoint: {where} is corrupt or truncated ({type(exc).__name__}: {exc}); "
                "left untouched") from None
        if header.get("version") != self.FORMAT_VERSION:
            raise ParameterError(
                f"checkpoint: {where} has format version {header.get('version')!r}, "
                f"this granmix reads version {self.FORMAT_VERSION}")
        if header.get("params") != self.digest:
            raise ParameterError(
                f"checkpoint: {where} was written by a run with other parameters "
                "(mixture, heating, particles, collisions, burn-in, step, samples, seed or "
                "replica differ); left untouched")
        if header.get("checksum") != _digest(arrays):
            raise ParameterError(f"checkpoint: {where} fails its checksum (corrupt); "
                                 "left untouched")
        for name, arr in arrays.items():
            cur = getattr(self, name)
            if arr.shape != cur.shape or arr.dtype != cur.dtype:
                raise ParameterError(f"checkpoint: {where}: array {name!r} has shape "
                                     f"{arr.shape}, expected {cur.shape}; left untouched")
        for name, arr in arrays.items():
            setattr(self, name, np.ascontiguousarray(arr.copy()))
