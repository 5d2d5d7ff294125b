"""The DSMC run loop, checkpoints, replicas and the result object."""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import logging
import math
import multiprocessing as mp
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granmix._atomic import atomic_write_bytes, check_writable
from granmix.errors import NoSteadyStateError, OutputError, StoreError
from granmix._procs import available_cores, available_memory
from granmix._procs import format_bytes as _size
from granmix.dsmc import _estimators as E
from granmix.dsmc import _kernels as K
from granmix.dsmc._engine import (HIST_BINS, HIST_WIDTH, RECORD_STEPS, Config, Replica,
                                  check_config, theory_temperatures, with_bath)
from granmix.heating import Heating
from granmix.errors import _short
from granmix.mixture import Mixture, ParameterError, real_array

__all__ = ["simulate", "DSMCResult", "RunInfo", "Series", "Distribution", "DEFAULT_BURN_IN", "DEFAULT_STEP",
           "WHITE_NOISE_LOSS_PER_STEP", "default_step",
           "replica_checkpoint_path"]

log = logging.getLogger("granmix.dsmc")

#: burn-in (collisions per particle) when ``burn_in=None``
DEFAULT_BURN_IN = 50.0
#: collisions per particle between two sweeps (heating, classes, record) when
#: ``step=None``, for the heatings without splitting error; also the largest
#: default white-noise step
DEFAULT_STEP = 2.0
#: white noise (an O(step^2) splitting error, docs/dsmc.md): the default step
#: is WHITE_NOISE_LOSS_PER_STEP / (1 - alpha^2), alpha the smallest
#: restitution: the bias follows the fraction of the energy that one step
#: dissipates and the noise puts back
WHITE_NOISE_LOSS_PER_STEP = 0.2
#: wall seconds a kernel call aims at (progress and checkpoint granularity)
_CHUNK_SECONDS = 0.25


def default_step(mixture: Mixture, heating) -> float:
    """The ``step`` that :func:`simulate` takes when none is given.

    White noise: WHITE_NOISE_LOSS_PER_STEP / (1 - alpha^2) = 0.2 / (1 - alpha^2),
    alpha the smallest restitution of the mixture (1.05 at alpha = 0.9, 0.27 at
    alpha = 0.5), at most DEFAULT_STEP = 2; otherwise DEFAULT_STEP.
    """
    if getattr(heating, "input_per_mass", None) is None:  # no white-noise kicks
        return DEFAULT_STEP
    loss = float(np.max(1.0 - np.asarray(mixture.restitution, dtype=float) ** 2))
    return DEFAULT_STEP if loss <= 0.0 else min(DEFAULT_STEP, WHITE_NOISE_LOSS_PER_STEP / loss)


@dataclass(frozen=True, eq=False)
class RunInfo:
    """How a run was made and what it counted (``DSMCResult.run``).

    Attributes
    ----------
    heating : str
        The heating's name (``"none"`` for no forcing).
    dim : int
        The dimension d.
    seed, particles, workers, replicas : int
        The seed, the particles per replica, the worker processes and the replicas.
    burn_in, step : float
        Burn-in and sweep interval, in collisions per particle.
    collisions : float
        The run length asked for: collisions per particle after burn-in, all replicas
        together (the ``collisions`` argument).
    collision_counts : numpy.ndarray
        (N, N) accepted collisions per species pair over the whole run (burn-in
        included; symmetric, an i-j count appears at [i, j] and [j, i]).
    collisions_total : int
        Accepted collisions in all (each pair once, burn-in included).
    collisions_per_particle : float
        Measured production collisions per particle (per replica, averaged over
        replicas).
    candidates : int
        Candidate pairs tested.
    acceptance : float
        Accepted collisions over candidates.
    wall_seconds, collisions_per_second : float
        Compute wall time (summed over the sessions of a resumed run, max over
        parallel workers) and accepted collisions per second of it (all workers
        together).
    cpu_seconds, collisions_per_cpu_second : float
        CPU time of the kernels (summed over workers) and accepted collisions per CPU
        second, the per-core throughput even on a loaded machine.
    resumed : bool
        Whether the run went on from a checkpoint.
    """

    heating: str
    dim: int
    seed: int
    particles: int
    workers: int
    replicas: int
    burn_in: float
    step: float
    collisions: float
    collision_counts: np.ndarray
    collisions_total: int
    collisions_per_particle: float
    candidates: int
    acceptance: float
    wall_seconds: float
    collisions_per_second: float
    cpu_seconds: float
    collisions_per_cpu_second: float
    resumed: bool = False


@dataclass(frozen=True, eq=False)
class Series:
    """The time series of replica 0 (``DSMCResult.series``).

    Attributes
    ----------
    time : numpy.ndarray
        (n,) times, burn-in included, every ``samples`` collisions per particle (that
        interval doubled as needed for at most 4096 points).
    temperatures : numpy.ndarray
        (n, N) species temperatures at those times; under white noise each value is
        the average over its step, placed at the step's midpoint.
    """

    time: np.ndarray
    temperatures: np.ndarray


@dataclass(frozen=True, eq=False)
class Distribution:
    """The velocity distributions after burn-in (``DSMCResult.distribution``).

    Attributes
    ----------
    edges : numpy.ndarray
        (B+1,) bin edges of c = v_x/v0_s (all Cartesian components,
        v0_s = sqrt(2 T_s/m_s)).
    histograms : numpy.ndarray
        (N, B) density of c per species.
    gaussian : numpy.ndarray
        (B,) the Gaussian exp(-c^2)/sqrt(pi) at the bin centres.
    """

    edges: np.ndarray
    histograms: np.ndarray
    gaussian: np.ndarray


@dataclass(frozen=True, repr=False)
class DSMCResult:
    """Result of :func:`simulate` (all arrays over species s = 0..N-1).

    The estimates are top-level attributes; how the run was made, its time series and
    its velocity distributions are the groups ``run``, ``series`` and
    ``distribution``.  The flat names of granmix 0.2 (``result.collisions_total``,
    ``result.histograms``, ...) still read, with a DeprecationWarning, for one release;
    :meth:`to_dict` (and the JSON of ``granmix dsmc --json``) keeps them.

    Attributes
    ----------
    temperature_ratio, temperature_ratio_err : float
        T1/T2 (species 0 over species 1) and its standard error (batch means pooled
        over replicas); NaN for one species.
    temperatures, temperatures_err : numpy.ndarray
        (N,) steady temperatures [energy]; for free cooling scaled to the mixture
        temperature of the heating.
    a2, a2_err : numpy.ndarray
        (N,) kurtosis a2 = d/(d+2) <c^4>/<c^2>^2 - 1 and its error.
    cooling_rate, cooling_rate_err : float
        Free cooling only, zeta at the reported mixture temperature [1/time]; NaN
        otherwise.
    run : RunInfo
        Heating, dimension, seed, particles, workers, replicas, burn-in, step, the
        collision counts, candidates, acceptance and the timings.
    series : Series
        ``time`` and ``temperatures``: the time series of replica 0.
    distribution : Distribution
        ``edges``, ``histograms`` and ``gaussian``: the velocity distributions.
    messages : tuple of str
        Notes of the run (a resumed checkpoint, ...).
    success, message : bool, str
        Whether the run measured a stationary state: False where the temperatures
        still drift at the end (the first and second halves of the production differ
        by more than 5 standard errors), and why.  A result with ``success`` False is
        no steady-state value.
    """

    temperature_ratio: float
    temperature_ratio_err: float
    temperatures: np.ndarray
    temperatures_err: np.ndarray
    a2: np.ndarray
    a2_err: np.ndarray
    cooling_rate: float
    cooling_rate_err: float
    run: RunInfo
    series: Series
    distribution: Distribution
    messages: tuple = field(default=())
    success: bool = True
    message: str = "stationary: the two halves of the production agree"

    #: the classes of the groups
    _GROUPS = {"run": RunInfo, "series": Series, "distribution": Distribution}
    #: flat name (granmix 0.2, the keys of to_dict) -> (group or None, attribute), in
    #: the order of to_dict
    _FLAT = {**{n: (None, n) for n in ("temperature_ratio", "temperature_ratio_err",
                                       "temperatures", "temperatures_err", "a2", "a2_err")},
             **{n: ("run", n) for n in (
                 "collisions", "collision_counts", "collisions_total",
                 "collisions_per_particle", "candidates", "acceptance", "wall_seconds",
                 "collisions_per_second", "cpu_seconds", "collisions_per_cpu_second", "seed",
                 "particles", "workers", "replicas", "burn_in", "step", "heating", "dim")},
             "cooling_rate": (None, "cooling_rate"),
             "cooling_rate_err": (None, "cooling_rate_err"),
             "time": ("series", "time"), "temperature_series": ("series", "temperatures"),
             "histogram_edges": ("distribution", "edges"),
             "histograms": ("distribution", "histograms"),
             "gaussian": ("distribution", "gaussian"),
             "resumed": ("run", "resumed"),
             **{n: (None, n) for n in ("messages", "success", "message")}}

    @classmethod
    def from_flat(cls, **fields):
        """The result from its flat fields (the keys of :meth:`to_dict`), grouped.

        Parameters
        ----------
        **fields
            Every flat field, e.g. ``collisions_total=...`` (into ``run``) or
            ``histogram_edges=...`` (into ``distribution.edges``).
        """
        top, groups = {}, {g: {} for g in cls._GROUPS}
        for name, value in fields.items():
            try:
                group, attr = cls._FLAT[name]
            except KeyError:
                raise TypeError(f"{cls.__name__}: unexpected field {name!r}") from None
            (top if group is None else groups[group])[attr] = value
        return cls(**top, **{g: kind(**groups[g]) for g, kind in cls._GROUPS.items()})

    def __getattr__(self, name):
        # called only where the normal lookup fails: the flat names of granmix 0.2
        where = type(self)._FLAT.get(name)
        if where is None or where[0] is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        group, attr = where
        warnings.warn(f"{type(self).__name__}.{name} is deprecated and goes in the next "
                      f"release: use .{group}.{attr}", DeprecationWarning, stacklevel=2)
        return getattr(object.__getattribute__(self, group), attr)

    def flat(self, name: str):
        """The value of the flat field ``name`` (a key of :meth:`to_dict`), no warning.

        Parameters
        ----------
        name : str
            A flat field name, e.g. ``"collisions_total"``.
        """
        group, attr = type(self)._FLAT[name]
        return getattr(self if group is None else getattr(self, group), attr)

    def to_dict(self) -> dict:
        """JSON-ready dictionary of the flat fields (arrays as lists)."""
        out = {}
        for name in type(self)._FLAT:
            val = self.flat(name)
            if isinstance(val, np.ndarray):
                val = val.tolist()
            elif isinstance(val, tuple):
                val = list(val)
            elif isinstance(val, (np.floating, np.integer)):
                val = val.item()
            out[name] = val
        return out

    def __repr__(self) -> str:
        run = self.run
        temps = ", ".join(f"{t:.6g}" for t in self.temperatures)
        ratio = (f"T1/T2 = {self.temperature_ratio:.6f} +- {self.temperature_ratio_err:.2g}, "
                 if np.isfinite(self.temperature_ratio) else "")
        return (f"DSMCResult({ratio}T = [{temps}], d = {run.dim}, {run.heating}, "
                f"{run.particles} particles x {run.replicas} replica(s), "
                f"{run.collisions_per_particle:.0f} collisions/particle, seed {run.seed})")

    def to_xarray(self):
        """The result as an :class:`xarray.Dataset`.

        Dimensions ``species`` and ``partner`` (1..N), ``time`` (the time series of
        replica 0, in the time unit of the mixture's own units) and
        ``velocity`` (histogram bin centres of c = v_x/v0_s).  Scalars (ratio,
        cooling rate) are 0-d variables; run sizes and statistics are attributes.
        """
        import xarray as xr

        from granmix._labels import species_coords

        sp, one = ("species",), "1"
        run, dist = self.run, self.distribution
        centres = 0.5 * (dist.edges[1:] + dist.edges[:-1])
        coords = species_coords(len(self.temperatures))
        coords["time"] = ("time", self.series.time,
                          {"long_name": "time [time, the mixture's units]"})
        coords["velocity"] = ("velocity", centres,
                              {"long_name": "scaled velocity component c = v_x/v0_i",
                               "units": one})
        data = {
            "temperature_ratio": ((), self.temperature_ratio,
                                  {"long_name": "temperature ratio T1/T2", "units": one}),
            "temperature_ratio_err": ((), self.temperature_ratio_err,
                                      {"long_name": "standard error of T1/T2", "units": one}),
            "temperatures": (sp, self.temperatures, {"long_name": "species temperature T_i"}),
            "temperatures_err": (sp, self.temperatures_err,
                                 {"long_name": "standard error of T_i"}),
            "a2": (sp, self.a2, {"long_name": "kurtosis coefficient a2", "units": one}),
            "a2_err": (sp, self.a2_err, {"long_name": "standard error of a2", "units": one}),
            "collision_counts": (("species", "partner"), run.collision_counts,
                                 {"long_name": "accepted collisions per species pair",
                                  "units": one}),
            "cooling_rate": ((), self.cooling_rate, {"long_name": "cooling rate zeta"}),
            "cooling_rate_err": ((), self.cooling_rate_err,
                                 {"long_name": "standard error of zeta"}),
            "temperature_series": (("time", "species"), self.series.temperatures,
                                   {"long_name": "species temperature T_i (replica 0)"}),
            "histograms": (("velocity", "species"), dist.histograms.T,
                           {"long_name": "velocity distribution of c", "units": one}),
            "gaussian": (("velocity",), dist.gaussian,
                         {"long_name": "Gaussian exp(-c^2)/sqrt(pi)", "units": one}),
        }
        attrs = {name: getattr(run, name) for name in (
            "heating", "dim", "seed", "particles", "workers", "replicas", "burn_in", "step",
            "collisions", "collisions_total", "collisions_per_particle", "candidates", "acceptance", "wall_seconds",
            "collisions_per_second", "cpu_seconds", "collisions_per_cpu_second")}
        attrs.update(resumed=int(run.resumed), messages="\n".join(self.messages),
                     batch_dims="")
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def to_dataframe(self):
        """A :class:`pandas.DataFrame` with one row per species: T_i, a2 and their
        errors, T1/T2, and the collision counts with each partner
        (``collision_counts_j``)."""
        from granmix._labels import tidy_table

        return tidy_table(self.to_xarray())

    def _repr_html_(self) -> str:
        from granmix._labels import html_summary

        run = self.run
        facts = [("run", f"d = {run.dim}, {run.heating}, {run.particles} particles x "
                         f"{run.replicas} replica(s), seed {run.seed}"),
                 ("collisions per particle", f"{run.collisions_per_particle:.1f}")]
        if np.isfinite(self.temperature_ratio):
            facts.insert(0, ("T1/T2", f"{self.temperature_ratio:.6f} +- "
                                      f"{self.temperature_ratio_err:.2g}"))
        if np.isfinite(self.cooling_rate):
            facts.append(("cooling rate", f"{self.cooling_rate:.6g} +- "
                                          f"{self.cooling_rate_err:.2g}"))
        facts.extend(("message", m) for m in self.messages)
        rows = [(i + 1, f"{t:.6g}", f"{e:.2g}", f"{a:.4f}", f"{ae:.1g}")
                for i, (t, e, a, ae) in enumerate(zip(self.temperatures, self.temperatures_err,
                                                       self.a2, self.a2_err))]
        return html_summary("DSMCResult", facts, ("species", "T_i", "err", "a2", "err"), rows)

    def physics(self) -> dict:
        """The fields a rerun with the same seed reproduces bit for bit."""
        d = self.to_dict()
        for name in ("wall_seconds", "collisions_per_second", "cpu_seconds",
                     "collisions_per_cpu_second", "resumed", "messages"):
            d.pop(name)
        return d


def replica_checkpoint_path(checkpoint, replica: int, workers: int) -> Path:
    """FILE for a single replica; FILE.rK for replica K of several (``checkpoint``
    a path: ParameterError otherwise; both engines take their paths from here)."""
    if not isinstance(checkpoint, (str, os.PathLike)) or not str(checkpoint):
        raise ParameterError("checkpoint", f"give a file path, got {checkpoint!r}"
                             if isinstance(checkpoint, str) else
                             f"give a file path, got {type(checkpoint).__name__}")
    path = Path(checkpoint)
    return path if workers == 1 else path.with_name(f"{path.name}.r{replica}")


def in_notebook() -> bool:
    """Whether this process is a Jupyter kernel (where stderr is no terminal but a
    progress bar is still wanted)."""
    shell = sys.modules.get("IPython")
    if shell is None or "ipykernel" not in sys.modules:
        return False
    ip = shell.get_ipython()
    return ip is not None and type(ip).__name__ == "ZMQInteractiveShell"


def _check_number(name, value, minimum, integer=False, allow_equal=True):
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok and isinstance(value, (int, np.integer)) and abs(int(value)) > sys.float_info.max:
        # math.isfinite and every later float() of it would raise OverflowError
        raise ParameterError(name, f"an integer beyond the floating-point range, got "
                                   f"{_short(value)}")
    if ok:
        ok = math.isfinite(value) and (value >= minimum if allow_equal else value > minimum)
        if integer:
            ok = ok and float(value).is_integer()
    if not ok:
        kind = "an integer" if integer else "a number"
        rel = ">=" if allow_equal else ">"
        raise ParameterError(f"{name}: must be {kind} {rel} {minimum}, got {_short(value)}")


# ------------------------------------------------------------- one replica
def check_run_arguments(mixture, particles, collisions, burn_in, seed, workers,
                        checkpoint_interval, samples) -> None:
    """The run-size arguments every engine's ``simulate`` takes: one line naming the
    parameter (ParameterError) for a bad one."""
    if not isinstance(mixture, Mixture):
        raise ParameterError("mixture: expected a granmix Mixture")
    if mixture.batch_shape != ():  # before any check that reads one point's sizes
        raise ParameterError("mixture", "a simulation needs a single parameter point (no "
                                        f"batch axes), got batch shape {mixture.batch_shape}")
    _check_number("particles", particles, 2, integer=True)
    _check_number("collisions", collisions, 0, allow_equal=False)
    if burn_in is not None:
        _check_number("burn_in", burn_in, 0)
    _check_number("seed", seed, 0, integer=True)
    _check_number("workers", workers, 1, integer=True)
    _check_number("checkpoint_interval", checkpoint_interval, 0, allow_equal=False)
    _check_number("samples", samples, 0, allow_equal=False)


#: the longest step a run may take, collisions per particle: a step is one call of the
#: compiled kernel, and a run checkpoints and answers a signal between two calls
MAX_STEP = 10.0


def check_step(step, collisions, workers) -> None:
    """A step (collisions per particle between two records) that a user chose:
    positive, at most :data:`MAX_STEP`, and at most a quarter of a replica's
    production, since the stationarity test compares two halves of at least two
    batch means each (a longer step would run past the production asked for, only
    to report that the run is too short)."""
    _check_number("step", step, 0, allow_equal=False)
    if step > MAX_STEP:
        raise ParameterError("step", f"at most {MAX_STEP:g} collisions per particle (a run "
                                     f"checkpoints and answers signals between steps), got "
                                     f"{step:g}")
    most = float(collisions) / int(workers) / 4.0
    if step > most:
        raise ParameterError("step", f"at most a quarter of a replica's production, "
                                     f"collisions / workers / 4 = {most:g} collisions per "
                                     f"particle (the stationarity test needs 4 batch means), "
                                     f"got {step:g}")


def _run_replica(cfg: Config, checkpoint, checkpoint_interval, resume, report=None,
                 factory=Replica):
    """Run one replica (``factory(cfg)``, any engine's replica with the same
    advance/checkpoint interface) to the end; returns (replica, messages, resumed)."""
    rep = factory(cfg)
    messages = []
    resumed = False
    if checkpoint is not None:
        path = Path(checkpoint)
        if resume:
            if path.exists():
                try:
                    data = path.read_bytes()
                except OSError as exc:
                    raise ParameterError(f"checkpoint: cannot read {path}: {exc}") from None
                rep.load_bytes(data, where=str(path))
                resumed = True
                messages.append(f"resuming from {path} at step {rep.steps_done}/{rep.n_steps}")
            else:
                messages.append(f"checkpoint {path} does not exist yet: starting afresh")
        elif path.exists() and not path.is_file():
            raise ParameterError(f"checkpoint: {path} is not a file")
    for m in messages:
        log.info(m)
    if report is not None:
        report(rep.steps_done, rep.n_steps)
    last_write = time.monotonic()
    chunk = 1
    while not rep.done:
        t0 = time.perf_counter()
        c0 = time.process_time()
        ran = rep.advance(chunk)
        dt = time.perf_counter() - t0
        rep.wall[0] += dt
        rep.wall[1] += time.process_time() - c0
        if dt < _CHUNK_SECONDS / 2:
            chunk = min(chunk * 2, 1 << 20)
        elif dt > _CHUNK_SECONDS * 2 and chunk > 1:
            chunk //= 2
        if report is not None:
            report(rep.steps_done, rep.n_steps)
        if checkpoint is not None and (time.monotonic() - last_write >= checkpoint_interval
                                       or rep.done):
            _write_checkpoint(checkpoint, rep, messages)
            last_write = time.monotonic()
        if ran == 0:
            break
    if checkpoint is not None and rep.done and not Path(checkpoint).exists():
        _write_checkpoint(checkpoint, rep, messages)
    return rep, messages, resumed


def _write_checkpoint(path, rep, messages):
    """Write a checkpoint; a failure (disk full, read-only) is a warning, the run goes on."""
    try:
        atomic_write_bytes(path, rep.to_bytes(), param="checkpoint")
    except OutputError as exc:
        text = f"{exc} (the run goes on without this checkpoint)"
        if not messages or messages[-1] != text:
            messages.append(text)
            log.warning(text)


def _summary(rep: Replica) -> dict:
    """What the parent needs from a finished replica (picklable arrays)."""
    return {
        "blocks": rep.blocks, "block_part": rep.block_part, "block_meta": rep.block_meta,
        "series": rep.series, "series_meta": rep.series_meta,
        "counts": rep.counts, "counts_burn": rep.counts_burn, "tally": rep.tally,
        "hist": rep.hist, "wall": float(rep.wall[0]), "cpu": float(rep.wall[1]),
        "n_burn": rep.n_burn,
        "record_every": rep.record_every, "n_per_species": rep.counts_per_species,
        "bath": rep.bath, "mode": rep.mode,
    }


#: the queue a replica's worker process reports its progress to (set as it starts)
_PROGRESS = None


def _set_progress_queue(queue):
    global _PROGRESS
    _PROGRESS = queue


def _replica_task(task):
    """Run one replica in a worker process of the run layer: (replica, summary, messages,
    resumed); its progress goes to the queue of :func:`_set_progress_queue`."""
    cfg, checkpoint, interval, resume, factory, summary = task

    def report(done, total):
        _PROGRESS.put((cfg.replica, done, total))
    rep, messages, resumed = _run_replica(cfg, checkpoint, interval, resume, report, factory)
    return cfg.replica, summary(rep), messages, resumed


# ----------------------------------------------------------------- driver
def simulate(mixture: Mixture, heating, *, particles: int = 20000, collisions: float = 500.0,
             burn_in: float | None = None, seed: int = 1, workers: int = 1,
             checkpoint=None, checkpoint_interval: float = 10.0, resume: bool = False,
             progress: bool = False, samples: float = 1.0, step: float | None = None,
             initial_temperatures=None, kick: str = "three-point",
             force: bool = False) -> DSMCResult:
    """DSMC of the homogeneous Boltzmann-Enskog equation of ``mixture`` under ``heating``.

    Parameters
    ----------
    mixture : a single-point :class:`~granmix.mixture.Mixture` (d >= 2).
    heating : WhiteNoise, FreeCooling, ElasticBath or None (no heating).
    particles : particles per replica, split among species by number fraction.
    collisions : mean collisions per particle after burn-in, all replicas
        together (each of the ``workers`` replicas runs collisions/workers).
    burn_in : collisions per particle discarded first, in every replica
        (None: ``DEFAULT_BURN_IN`` = 50; the run starts from Gaussians at
        the theory's steady temperatures, so it is mostly far more than needed).
    seed : integer seed; replica k draws from SeedSequence(seed, spawn_key=(k,)).
    workers : independent replicas, run in parallel processes.  They are started
        with ``spawn``, which imports the calling script again: a script that
        asks for several workers must put its work under
        ``if __name__ == "__main__":`` (notebooks and the command line need nothing).
    checkpoint : file for the full state (replica k of several: FILE.rK),
        written atomically every ``checkpoint_interval`` wall seconds and at the end.
    resume : continue from ``checkpoint`` if it exists (else start afresh,
        saying so in ``messages``).  A resumed run gives the uninterrupted
        run's result bit for bit.
    progress : show a progress bar after 2 s: on stderr on a terminal, a widget in
        a Jupyter notebook (``tqdm.auto``); nothing when stderr is a file or a pipe.
        Or a callable, called with the fraction done (0 to 1) after every kernel
        call (an exception it raises stops the run and propagates).
    samples : interval of the returned time series, collisions per particle
        (doubled as often as needed to keep at most
        ``estimators.SERIES_POINTS`` = 4096 points: memory does not grow with
        the run length).
    step : collisions per particle between two sweeps (heating applied,
        speed classes rebuilt, temperatures recorded); None: ``default_step``,
        for white noise 0.2 / (1 - alpha_min^2) (its splitting error is
        O(step^2), about 1e-4 in the temperatures there, docs/dsmc.md), 2
        otherwise.  A step given is at most 10 and at most a quarter of a
        replica's production (the stationarity test needs 4 batch means).
    initial_temperatures : (N,) starting temperatures (default: the theory's
        steady state; all 1 without heating).
    kick : white-noise kicks, one per velocity component and step, of variance
        xi0^2 dt: "three-point" (-1, 0, +1 times sqrt(3 xi0^2 dt) with
        probabilities 1/6, 2/3, 1/6: the first four moments of the Gaussian, so
        the splitting stays second order; the default, cheaper) or "gaussian".
    force : replace an existing ``checkpoint`` that is not a checkpoint of this
        run (by default such a file is refused, and so is a checkpoint another
        running process holds: each is locked for the run).

    Raises
    ------
    ParameterError
        Bad input, a run that cannot fit in the available memory, a checkpoint
        that cannot or may not be written (checked before computing).
    NoSteadyStateError
        The theory proves there is no steady state (nothing dissipates) and no
        ``initial_temperatures`` are given.  With them the run is a transient:
        it runs, with ``success`` False and the reason in ``message``.

    A checkpoint write that fails during the run (disk full) is a message, not
    an error: the run goes on and its result is returned.
    """
    check_run_arguments(mixture, particles, collisions, burn_in, seed, workers,
                        checkpoint_interval, samples)
    if isinstance(heating, Heating):
        heating.check(mixture)  # the heating's species indices and values
    if step is None:
        step = default_step(mixture, heating)
    else:
        check_step(step, collisions, workers)
    particles, seed, workers = int(particles), int(seed), int(workers)
    burn = DEFAULT_BURN_IN if burn_in is None else float(burn_in)
    # sized before anything (replica configurations, processes) is made
    _check_memory(mixture, particles, float(collisions) / workers, burn, float(step),
                  float(samples), workers)
    init = None if initial_temperatures is None else tuple(
        float(x) for x in real_array("initial_temperatures", initial_temperatures).ravel())
    cfgs = [Config(mixture=mixture, heating=heating, particles=particles,
                   collisions=float(collisions) / workers, burn_in=burn, step=float(step),
                   samples=float(samples), seed=seed, replica=k, initial_temperatures=init,
                   kick=kick)
            for k in range(workers)]
    no_steady = _no_steady_state(mixture, heating)
    if no_steady and initial_temperatures is None:
        raise NoSteadyStateError("alpha", no_steady)
    _check_memory(mixture, particles, float(collisions) / workers, burn, float(step),
                  float(samples), workers)
    check_config(cfgs[0])  # validate everything here, before any process starts
    check_speed_range(mixture, heating, init)
    paths = [None if checkpoint is None else replica_checkpoint_path(checkpoint, k, workers)
             for k in range(workers)]
    locks = _checkpoint_locks(paths, cfgs, resume, force)
    bar, report_for = progress_reporter(progress, workers, "dsmc")
    t_start = time.perf_counter()
    extra = []
    if workers > available_cores():
        extra.append(f"workers: {workers} replicas on {available_cores()} cores run "
                     "concurrently and slower (the result does not depend on it)")
    try:
        if workers == 1:
            rep, messages, resumed = _run_replica(cfgs[0], paths[0], checkpoint_interval,
                                                  resume, report_for(0))
            summaries = [_summary(rep)]
            all_messages = list(messages)
            any_resumed = resumed
        else:
            summaries, all_messages, any_resumed = _run_parallel(
                cfgs, paths, checkpoint_interval, resume, report_for)
    finally:
        if bar is not None:
            bar.close()
        for lock in locks:
            lock.close()
    elapsed = time.perf_counter() - t_start
    result = _combine(mixture, heating, summaries, cfgs[0], seed, particles, workers,
                      extra + list(all_messages), any_resumed, elapsed)
    if no_steady:  # a transient from the given temperatures, never a steady state
        result = dataclasses.replace(result, success=False, message=no_steady,
                                     messages=result.messages + (no_steady,))
    return result


#: squared thermal speeds T_i/m_i an engine run holds: the engines compute in the units
#: given, and their fourth moments (v^4 summed over up to 1e9 particles) must stay finite
SPEED2_RANGE = (1e-100, 1e100)


def check_speed_range(mixture, heating, initial_temperatures=None) -> None:
    """Refuse a run whose thermal speeds leave :data:`SPEED2_RANGE` (one line naming the
    parameter that sets them): the estimators' moments would overflow, or the time step
    underflow, in the units given."""
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        # the pairs' collision rates per unit speed, as the engines weigh them
        weight = (mixture.pair_correlation * mixture.pair_diameter ** (mixture.dim - 1)
                  * mixture.number_density[None, :])
    low, high = SPEED2_RANGE
    top, bottom = np.max(weight), np.min(weight[weight > 0], initial=np.inf)
    with np.errstate(over="ignore"):  # a subnormal bottom: the span is inf, refused
        span = top / bottom
    if not (np.isfinite(top) and span <= high and low <= top <= high):
        param = "diameter" if np.ptp(np.log(mixture.diameter)) > 1 else "number_density"
        raise ParameterError(param, f"the pairs' collision rates chi_ij sigma_ij^(d-1) n_j "
                                    f"span {bottom:.3g} to {top:.3g}: the engines compute in "
                                    f"the units given and hold {low:g} to {high:g}; rescale "
                                    "the diameters or the densities")
    if initial_temperatures is not None:
        t0, param = np.asarray(initial_temperatures, dtype=float), "initial_temperatures"
        if t0.shape != mixture.mass.shape or not np.all(np.isfinite(t0) & (t0 > 0)):
            return  # the engine's own check refuses these
    else:
        t0 = theory_temperatures(mixture, heating)
        if t0 is not None:
            param = next((name for name in ("noise", "temperature") if hasattr(heating, name)),
                         "mass")
        else:  # the engine starts at T_i = 1 (a bath's species at the bath's)
            t0, param = with_bath(np.ones(mixture.n_species), heating), "mass"
    with np.errstate(over="ignore", under="ignore", divide="ignore"):
        speed2 = t0 / mixture.mass
    if not (np.all(t0 >= low) and np.all(t0 <= high)):  # the series' variances overflow
        raise ParameterError(param, f"temperatures of {np.min(t0):.3g} to {np.max(t0):.3g}: "
                                    f"the engines compute in the units given and hold {low:g} "
                                    f"to {high:g}; rescale the masses or the heating")
    if not (np.all(speed2 >= low) and np.all(speed2 <= high)):
        raise ParameterError(param, f"thermal speeds^2 T_i/m_i of {np.min(speed2):.3g} to "
                                    f"{np.max(speed2):.3g}: the engines compute in the units "
                                    f"given and hold {low:g} to {high:g}; rescale the masses "
                                    "or the heating")


def _no_steady_state(mixture, heating) -> str:
    """Why the theory proves there is no steady state to measure ("" where there may be)."""
    if heating is None:
        return ""
    from granmix.theory import steady_state

    try:
        res = steady_state(mixture, heating)
    except (ValueError, ArithmeticError):
        return ""
    if not bool(np.all(res.success)) and "nothing dissipates" in str(res.message):
        return (f"{res.message}: every pair that collides is elastic, so the temperatures "
                "only grow; there is no steady state to measure")
    return ""


#: bytes per particle and per dimension of the engine's arrays (velocities, the
#: kernel's scratch copy and work arrays), and the fixed cost per particle
_BYTES_PER_PARTICLE_DIM = 3 * 8
_BYTES_PER_PARTICLE = 6 * 8
#: resident memory of one worker process before its replica's arrays (the
#: interpreter, numpy, numba and the compiled kernels: about 190 MB measured)
PROCESS_BYTES = 200 * 2**20


def memory_estimate(mixture, particles, collisions, burn_in, step, samples=1.0,
                    workers=1) -> tuple[float, float]:
    """(bytes, steps): memory of a run of ``workers`` replicas, and steps per replica.

    Per replica: the particle arrays (about 8 (3 d + 6) bytes per particle) and
    the records, whose size does not depend on the run length: the online
    blocks of the estimators, the thinned time series (at most
    ``estimators.SERIES_POINTS`` points) and one kernel call's per-step
    buffers, counted for all replicas at once.  Several workers are as many
    processes, each :data:`PROCESS_BYTES` before its arrays.
    """
    d, ns = mixture.dim, mixture.n_species
    records = 8.0 * (E.BLOCKS * (2 * ns + 2) + E.SERIES_POINTS * (ns + 1)
                     + RECORD_STEPS * (5 * ns + 5))
    with np.errstate(over="ignore"):
        steps = (float(burn_in) + float(collisions)) / float(step) + 2.0
        per = float(particles) * (d * _BYTES_PER_PARTICLE_DIM + _BYTES_PER_PARTICLE) + records
        per += PROCESS_BYTES if workers > 1 else 0.0
    return per * float(workers), steps


def _check_memory(mixture, particles, collisions, burn_in, step, samples, workers,
                  estimate=None):
    """Refuse a run that cannot fit or be counted (``estimate``: the engine's
    memory_estimate, default the DSMC one)."""
    need, steps = (estimate or memory_estimate)(mixture, particles, collisions, burn_in, step,
                                                samples, workers)
    if not math.isfinite(steps) or steps > 2**62:
        param = "step" if step < 1e-3 else ("burn_in" if burn_in > collisions else "collisions")
        raise ParameterError(param, f"{steps:.3g} steps of {step:g} collisions per particle "
                                    "cannot be counted; use a longer step or a shorter run")
    limit = available_memory()
    if limit is not None and need > limit:
        param = ("workers" if workers > 1 and PROCESS_BYTES * workers > need / 2
                 else "particles")
        raise ParameterError(param, f"the run needs about {_size(need)} of memory "
                                    f"({workers} replica(s) of {particles} particles; "
                                    f"the run length does not count), more than the {_size(limit)} "
                                    "available "
                                    "(MemAvailable, or GRANMIX_MEMORY_LIMIT); use fewer "
                                    "particles or workers, or a shorter run")


class _CheckpointLock:
    """An exclusive flock on ``.FILE.lock`` beside the checkpoint, held for the run."""

    def __init__(self, path: Path):
        lock = path.with_name(f".{path.name}.lock")
        self.path, self.made = lock, not os.path.lexists(lock)
        try:
            lock.parent.mkdir(parents=True, exist_ok=True)
            self.fh = open(lock, "a+")
        except OSError as exc:
            raise OutputError("checkpoint", f"cannot write {path}: {exc.strerror}") from None
        try:
            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.close()
            raise StoreError("checkpoint", f"another granmix run is using {path}; wait for "
                                           "it to finish or choose another file") from None

    def close(self, refused: bool = False):
        """Unlock.  ``refused``: the run did not start, and a lock file this run made
        is taken away again (nothing is left beside a file that was refused)."""
        if self.fh is not None:
            if refused and self.made:
                with contextlib.suppress(OSError):
                    os.unlink(self.path)  # still locked: no other run holds it
            with contextlib.suppress(OSError):
                fcntl.flock(self.fh.fileno(), fcntl.LOCK_UN)
            self.fh.close()
            self.fh = None


def _is_checkpoint_of(path: Path, cfg, fmt: str | None = None) -> bool | None:
    """True: a granmix checkpoint (of format ``fmt``, default the DSMC engine's) of this
    run; False: of another run; None: not one."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf, zf.open("header.npy") as fh:
            header = json.loads(str(np.lib.format.read_array(fh, allow_pickle=False)[()]))
    except Exception:  # noqa: BLE001 - not a readable checkpoint
        return None
    from granmix.dsmc._engine import FORMAT

    if not isinstance(header, dict) or header.get("format") != (fmt or FORMAT):
        return None
    return header.get("params") == cfg.digest()


def _checkpoint_lock(path: Path, cfg, resume: bool, force: bool,
                     fmt: str | None = None, engine: str = "DSMC") -> _CheckpointLock:
    """Check that the checkpoint can be written (and may be), then lock it."""
    path = Path(path)
    check_writable(path, param="checkpoint", regular=True)
    lock = _CheckpointLock(path)
    try:
        if path.exists() and not force:
            mine = _is_checkpoint_of(path, cfg, fmt)
            if mine is None and path.stat().st_size > 0:
                raise OutputError("checkpoint", f"{path} exists and is not a granmix {engine} "
                                                "checkpoint; use --force to replace it, or "
                                                "choose another file")
            if mine is False:
                raise OutputError("checkpoint", f"{path} holds the checkpoint of a run with other "
                                                "parameters; use --force to replace it, or "
                                                "choose another file")
            if mine and not resume:
                log.info("checkpoint %s of the same run is replaced (no --resume)", path)
    except BaseException:
        lock.close(refused=True)
        raise
    return lock


def _checkpoint_locks(paths, cfgs, resume: bool, force: bool, fmt: str | None = None,
                      engine: str = "DSMC") -> list:
    """The locks of every replica's checkpoint (``_checkpoint_lock``; a path None has
    none), all or none: where one is refused, those taken are let go, their lock files
    taken away if this run made them."""
    locks = []
    try:
        for path, cfg in zip(paths, cfgs):
            if path is not None:
                locks.append(_checkpoint_lock(path, cfg, resume, force, fmt, engine))
    except BaseException:
        for lock in locks:
            lock.close(refused=True)
        raise
    return locks


def _run_parallel(cfgs, paths, interval, resume, report_for, factory=Replica,
                  summary=_summary):
    """The replicas ``cfgs``, one per process of the run layer's local executor (which
    stops them all when one fails or the parent is interrupted; they exit when the
    parent dies), their progress reported through a queue."""
    import queue as queue_module

    from granmix.runs import LocalExecutor

    progress = mp.get_context("spawn").Queue()
    reporters = [report_for(k) for k in range(len(cfgs))]

    def drain():
        while True:
            try:
                k, done, total = progress.get_nowait()
            except queue_module.Empty:
                return
            reporters[k](done, total)

    executor = LocalExecutor(len(cfgs), cap=False, initializer=_set_progress_queue,
                             initargs=(progress,))
    tasks = [(cfg, path, interval, resume, factory, summary) for cfg, path in zip(cfgs, paths)]
    results = {}
    for _, (k, summ, messages, resumed) in executor.run(_replica_task, tasks, poll=drain,
                                                        in_process=False):
        results[k] = (summ, messages, resumed)
    drain()
    progress.close()
    messages = [f"replica {k}: {m}" for k in sorted(results) for m in results[k][1]]
    resumed = any(results[k][2] for k in results)
    return [results[k][0] for k in range(len(cfgs))], messages, resumed


#: the halves of the production may differ by this many standard errors
STATIONARITY_Z = 5.0


def progress_reporter(progress, workers: int, desc: str):
    """(bar, report_for): the progress bar of a run of ``workers`` replicas (``progress``
    True: a tqdm.auto bar, a widget in Jupyter and text on a terminal, none elsewhere; a
    callable: called with the fraction done) and, per replica k, its ``report(done,
    total)``."""
    bar = None
    if progress is True and (sys.stderr.isatty() or in_notebook()):
        from tqdm.auto import tqdm
        try:
            cols = os.get_terminal_size(sys.stderr.fileno()).columns
        except (OSError, ValueError):
            cols = 0
        bar = tqdm(total=1.0, file=sys.stderr, delay=2.0, unit="run", ncols=cols or None,
                   desc=desc, bar_format="{l_bar}{bar}| {elapsed}<{remaining}")
    fractions = [0.0] * workers

    def report_for(k):
        def report(done, total):
            fractions[k] = done / total
            if bar is not None:
                bar.n = sum(fractions) / workers
                bar.refresh()
            if callable(progress):
                progress(sum(fractions) / workers)
        return report
    return bar, report_for


ROUNDING_DRIFT = 1e-12  # relative difference of the halves below which they agree


def stationarity(batches) -> tuple[bool, str]:
    """(success, message): whether every replica's production is stationary.

    ``batches`` holds, per replica, the batch means of the species temperatures
    (batches x N).  The first and second halves of each replica's batches must
    agree within :data:`STATIONARITY_Z` standard errors (the second half's, blocked
    as the results' are, :func:`estimators.blocked_error`); a run whose
    temperatures still drift at the end (burn-in too short, or no steady state)
    is no steady-state value, and so is one too short to have two halves of two
    batches each to compare.
    """
    for b in batches:
        h = b.shape[0] // 2
        if h < 2:  # nothing to compare: no claim of a steady state either
            return False, (f"too short to test stationarity: {b.shape[0]} batch mean(s) of "
                           "the production in a replica, at least 4 needed; increase "
                           "collisions")
        # The noise of a half's mean: that of the second half (a transient in the
        # first half does not inflate it), blocked as the results' errors are
        # (batches short against the temperatures' relaxation are correlated).
        # Measured, 20 seeds each: white noise, 40 collisions per particle, 2000
        # particles, in steady state: 5 runs flagged with each half's own unblocked
        # error, 3 now (at 100 collisions none either way); the same from a start at
        # T = (3, 0.3) with no burn-in (gamma 0.86 +- 0.11 against 0.739): 0 flagged
        # before, 20 now.  A drift across the whole production inflates the blocked
        # error too: a linear one of 0.2 over 20000 unit-variance steps reads z = 4.7
        # where the unblocked errors gave 7.
        m1, m2 = b[:h].mean(axis=0), b[h:2 * h].mean(axis=0)
        e1 = e2 = E.blocked_error(b[h:2 * h])
        diff = np.abs(m1 - m2)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = diff / np.hypot(e1, e2)
        # halves equal to rounding (an elastic one-species gas conserves its
        # temperature exactly) agree, whatever their tiny error bars say
        z = np.where(diff <= ROUNDING_DRIFT * np.maximum(np.abs(m1), np.abs(m2)), 0.0, z)
        if not np.all(np.isfinite(m1) & np.isfinite(m2)) or np.any(z > STATIONARITY_Z):
            zmax = float(np.nanmax(z)) if np.any(np.isfinite(z)) else float("inf")
            return False, ("not stationary: the temperatures still drift at the end (first "
                           f"and second half of the production differ by {zmax:.1f} "
                           "standard errors); increase burn_in, or there is no steady "
                           "state")
    return True, "stationary: the two halves of the production agree"


def _combine(mixture, heating, summaries, cfg, seed, particles, workers, messages,
             resumed, elapsed) -> DSMCResult:
    d = mixture.dim
    ns = mixture.n_species
    s0 = summaries[0]
    bT, bq, blns, bdt = [], [], [], []
    sums = 0.0
    steps = 0
    total_counts = np.zeros((ns, ns), dtype=np.int64)
    prod_counts = np.zeros((ns, ns), dtype=np.int64)
    hist = np.zeros((ns, HIST_BINS))
    candidates = 0
    wall = 0.0
    cpu = 0.0
    for s in summaries:
        # every replica has the same steps, so the same block length
        means, length, n, tot = E.block_summary(s["blocks"], s["block_part"], s["block_meta"])
        bT.append(means[:, :ns])
        bq.append(means[:, ns:2 * ns])
        blns.append(means[:, 2 * ns])
        bdt.append(means[:, 2 * ns + 1])
        sums = sums + tot
        steps += n
        total_counts += s["counts"]
        prod_counts += s["counts"] - s["counts_burn"]
        hist += s["hist"]
        candidates += int(s["tally"][0])
        wall = max(wall, s["wall"])
        cpu += s["cpu"]
    success, message = stationarity(bT)
    if not success:
        messages = list(messages) + [message]
    # errors: the largest batch-means error over block lengths L, 2L, 4L
    # (E.blocked_mean_and_error), each replica's blocks merged on its own
    temps, temps_err = E.blocked_mean_and_error(bT, length, steps, sums[:ns])
    q, q_err = E.blocked_mean_and_error(bq, length, steps, sums[ns:2 * ns])
    a2, a2_err = E.kurtosis_from_q(q, d), d / (d + 2.0) * q_err
    if ns >= 2:
        ratio, ratio_err = E.blocked_ratio_and_error([b[:, 0] for b in bT],
                                                     [b[:, 1] for b in bT], length, steps,
                                                     sums[0], sums[1])
    else:
        ratio, ratio_err = float("nan"), float("nan")
    cooling, cooling_err = float("nan"), float("nan")
    if s0["mode"] == K.MODE_FREE_COOLING:
        # velocities rescaled by f each step of length dt; with all rates
        # proportional to sqrt(T), T(t) = (1 + zeta t/2)^-2, so zeta = 2 (f - 1)/dt
        cooling, cooling_err = E.blocked_ratio_and_error(
            [2.0 * b for b in blns], bdt, length, steps, 2.0 * sums[2 * ns], sums[2 * ns + 1])
    n_per = s0["n_per_species"]
    active = np.ones(ns, dtype=bool)
    if s0["bath"] >= 0:
        active[s0["bath"]] = False
    # particle-collisions of the active particles, per active particle and replica
    involved = 0.0
    for i in range(ns):
        for j in range(ns):
            involved += prod_counts[i, j] * (int(active[i]) + int(active[j]))
    cpp = involved / (n_per[active].sum() * len(summaries))
    sym = total_counts + total_counts.T - np.diag(np.diag(total_counts))
    accepted = int(total_counts.sum())
    wall = max(wall, 1e-12)
    return DSMCResult.from_flat(
        temperature_ratio=float(ratio), temperature_ratio_err=float(ratio_err),
        temperatures=temps, temperatures_err=temps_err, a2=a2, a2_err=a2_err,
        cooling_rate=float(cooling), cooling_rate_err=float(cooling_err),
        **run_fields(cfg, heating, d, seed, particles, workers, len(summaries), sym, cpp,
                     candidates, accepted, wall, cpu, s0, hist),
        resumed=bool(resumed), messages=tuple(messages), success=success, message=message)


def run_fields(cfg, heating, dim, seed, particles, workers, replicas, counts, cpp, candidates,
               accepted, wall, cpu, s0, hist) -> dict:
    """The result fields both engines (DSMC, EDMD) fill the same way: the run's
    size, counts and speed, the series of replica 0 (summary ``s0``) and the
    velocity histograms ``hist`` normalised to densities, beside the Gaussian.
    ``counts``: the symmetric N x N collision counts; ``candidates``: the
    candidate pairs (DSMC) or events (EDMD) behind the ``accepted`` collisions."""
    series = s0["series"][:int(s0["series_meta"][0])]
    edges = np.linspace(-HIST_WIDTH, HIST_WIDTH, HIST_BINS + 1)
    width = edges[1] - edges[0]
    tot = hist.sum(axis=1, keepdims=True)
    dens = np.divide(hist, tot * width, out=np.zeros_like(hist), where=tot > 0)
    centres = 0.5 * (edges[1:] + edges[:-1])
    return dict(
        collisions=float(cfg.collisions) * workers, collision_counts=counts,
        collisions_total=int(np.triu(counts).sum()), collisions_per_particle=float(cpp),
        candidates=candidates, acceptance=accepted / max(candidates, 1),
        wall_seconds=float(wall), collisions_per_second=accepted / wall,
        cpu_seconds=float(cpu), collisions_per_cpu_second=accepted / max(cpu, 1e-12),
        seed=seed, particles=particles, workers=workers, replicas=replicas,
        burn_in=cfg.burn_in, step=cfg.step, heating="none" if heating is None else heating.name,
        dim=dim, time=series[:, 0].copy(), temperature_series=series[:, 1:].copy(),
        histogram_edges=edges, histograms=dens,
        gaussian=np.exp(-centres**2) / math.sqrt(math.pi))
