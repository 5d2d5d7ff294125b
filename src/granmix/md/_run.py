"""The EDMD driver: replicas, checkpoints and progress through the DSMC run
loop, and the result object with the DSMC result's keys plus the
finite-density measurements."""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from granmix.dsmc import _estimators as E
from granmix.dsmc._engine import HIST_BINS, RECORD_STEPS
from granmix.dsmc import DSMCResult, RunInfo
from granmix.dsmc._run import (PROCESS_BYTES, _check_memory, _check_number, _checkpoint_locks,
                               _no_steady_state,
                               check_speed_range, check_step,
                               _run_parallel, _run_replica, check_run_arguments,
                               progress_reporter, replica_checkpoint_path, run_fields,
                               stationarity)
from granmix._atomic import check_writable
from granmix.errors import NoSteadyStateError
from granmix.heating import WhiteNoise
from granmix.md import _kernels as K
from granmix.md._engine import (FORMAT, FORMAT_VERSION, GR_BINS, GR_WIDTH, Config, Replica,
                                PUSH_HISTORY, check_config, list_capacity, uses_lists,
                                checkpoint_header, old_format_message,
                                record_columns)
from granmix.mixture import Mixture, ParameterError, real_array, sphere_volume

__all__ = ["simulate", "MDResult", "DEFAULT_BURN_IN", "DEFAULT_STEP", "HOMOGENEITY_LIMIT",
           "KICKS_PER_LOSS", "default_kicks", "memory_estimate"]

#: collisions per particle discarded first when ``burn_in=None`` (the lattice melts)
DEFAULT_BURN_IN = 50.0
#: collisions per particle between two records
DEFAULT_STEP = 1.0
#: white noise: default Poisson kicks per collision of a particle,
#: KICKS_PER_LOSS (1 - alpha^2) for the smallest alpha, within [1, 8]: the
#: a2 bias of finite-rate kicks goes as (1 - alpha^2)/kicks (docs/md.md)
KICKS_PER_LOSS = 8.0
#: the most white-noise kicks per collision a run may ask for (the a2 bias is already
#: about 1e-4 (1 - alpha^2) at this rate; more only costs time)
MAX_KICKS = 1000.0
#: fewest white-noise kicks per particle per collision of a particle
MIN_KICKS = 0.01


def default_kicks(mixture: Mixture) -> float:
    """The ``kicks`` that :func:`simulate` takes when none is given."""
    loss = float(np.max(1.0 - np.asarray(mixture.restitution, dtype=float) ** 2))
    return min(8.0, max(1.0, KICKS_PER_LOSS * loss))
#: a homogeneity index (coarse-grained flow energy, or the variance of the
#: cells' solid volumes, each over its value for independent particles) above
#: this over the last half of the production marks the state inhomogeneous
HOMOGENEITY_LIMIT = 3.0

#: a run in which the TC rule made more than this fraction of the collisions
#: elastic is not the inelastic mixture asked for: ``success`` False
TC_LIMIT = 1e-3


@dataclass(frozen=True, eq=False, kw_only=True)
class MDRunInfo(RunInfo):
    """:class:`~granmix.dsmc._run.RunInfo` (``candidates`` counts the events popped,
    ``acceptance`` the fraction that were collisions) and the EDMD counts.

    Attributes
    ----------
    tc_collisions : int
        Collisions made elastic by the TC rule.
    kicks : int
        White noise kicks.
    """

    tc_collisions: int
    kicks: int


@dataclass(frozen=True, eq=False)
class Structure:
    """The finite-density structure of an EDMD run (``MDResult.structure``).

    Attributes
    ----------
    packing : float
        Packing fraction phi.
    chi_enskog : numpy.ndarray
        (N, N) the closure's chi_ij (BMCSL in 3D, Jenkins-Mancini in 2D) at this
        packing.
    contact_values : numpy.ndarray
        (N, N) g_ij(sigma_ij^+) from the pair distances (linear fit over
        r/sigma_ij - 1 in [0, 0.05)).
    edges, gr : numpy.ndarray
        (B+1,) bin edges and (N, N, B) g_ij(r) against r/sigma_ij - 1.
    flow_index, density_index : float
        The homogeneity indices (1 for an equilibrium fluid in the flow index, below 1
        in the density index at finite density).
    min_gap : float
        Smallest (r - sigma_ij)/sigma_ij seen at the samples (>= -1e-9: no overlaps).
    """

    packing: float
    chi_enskog: np.ndarray
    contact_values: np.ndarray
    edges: np.ndarray
    gr: np.ndarray
    flow_index: float
    density_index: float
    min_gap: float


@dataclass(frozen=True, repr=False, kw_only=True)
class MDResult(DSMCResult):
    """Result of :func:`simulate`: the attributes of :class:`~granmix.dsmc.DSMCResult`
    (same names and meaning; ``run`` is an :class:`MDRunInfo`) and the finite-density
    measurements.  The flat names (``result.gr``, ``result.packing``, ...) read with a
    DeprecationWarning for one release; :meth:`to_dict` keeps them.

    Attributes
    ----------
    pressure, pressure_err : float
        P from the collisional virial,
        ``P = n T + sum_coll sigma_ij mu_ij (1 + alpha_ij) |g.n| / (d V t)``
        [energy/length^d] (free cooling: scaled to the reported temperature).
    compressibility, compressibility_err : float
        Z = P / (n T).
    chi_measured, chi_measured_err : numpy.ndarray
        (N, N) measured pair collision counts over the Enskog counts with chi = 1 at
        the measured temperatures (the effective chi_ij).
    homogeneous : bool
        Whether both homogeneity indices stayed below HOMOGENEITY_LIMIT over the last
        half of the production.
    structure : Structure
        Packing, chi_enskog, contact values, g_ij(r), the homogeneity indices and the
        smallest gap.
    """

    pressure: float
    pressure_err: float
    compressibility: float
    compressibility_err: float
    chi_measured: np.ndarray
    chi_measured_err: np.ndarray
    homogeneous: bool
    structure: Structure

    _GROUPS = {**DSMCResult._GROUPS, "run": MDRunInfo, "structure": Structure}
    _FLAT = {**DSMCResult._FLAT, "packing": ("structure", "packing"),
             **{n: (None, n) for n in ("pressure", "pressure_err", "compressibility",
                                       "compressibility_err", "chi_measured",
                                       "chi_measured_err")},
             "chi_enskog": ("structure", "chi_enskog"),
             "contact_values": ("structure", "contact_values"),
             "gr_edges": ("structure", "edges"), "gr": ("structure", "gr"),
             "homogeneous": (None, "homogeneous"),
             "flow_index": ("structure", "flow_index"),
             "density_index": ("structure", "density_index"),
             "tc_collisions": ("run", "tc_collisions"), "kicks": ("run", "kicks"),
             "min_gap": ("structure", "min_gap")}


def _summary(rep: Replica) -> dict:
    """What the parent needs from a finished replica (picklable arrays, bounded)."""
    keys = ("blocks", "block_part", "block_meta", "series", "series_meta", "counts",
            "counts_burn", "tally", "hist", "ghist")
    out = {k: getattr(rep, k) for k in keys}
    out.update(wall=float(rep.wall[0]), cpu=float(rep.wall[1]), n_burn=rep.n_burn,
               n_steps=rep.n_steps, n_late=rep.n_steps - rep.late_from,
               n_per_species=rep.counts_per_species, mode=rep.mode, volume=rep.volume,
               gap=float(rep.gap[0]), chi_enskog=rep.chi_enskog, gr_every=rep.gr_every)
    return out


#: bytes per particle of a replica: its arrays (particle rows, calendar, cell
#: lists, counters: 213-223 B measured, docs/md.md) and the temporaries of the
#: lattice start and of the spatial sorts
BYTES_PER_PARTICLE = 512


def _extra_bytes(mixture, white_noise: bool) -> float:
    """Bytes per particle beyond BYTES_PER_PARTICLE for a mixture of very different
    sizes: the longer neighbour lists (where the run uses lists, ``uses_lists``;
    twice, for the spatial sort's copy) and the L-BFGS history of a start pushed
    apart (``push_apart``, where the diameters differ)."""
    dia = np.asarray(mixture.diameter, dtype=float)
    extra = (8.0 * (list_capacity(dia) - K.CAP) if uses_lists(mixture, white_noise)
             else 0.0)
    if dia.max() > dia.min():
        extra += 8.0 * mixture.dim * (2 * PUSH_HISTORY + 6)
    return extra


def memory_estimate(mixture, particles, collisions, burn_in, step, samples=1.0,
                    workers=1, white_noise: bool = True) -> tuple[float, float]:
    """(bytes, steps): memory of an EDMD run of ``workers`` replicas, and steps per replica
    (``white_noise``: whether the heating is white noise, which uses neighbour lists from
    a lower packing; True, the larger estimate, where not known).

    Per replica: ``BYTES_PER_PARTICLE`` per particle and the records, whose
    size does not depend on the run length: the online blocks, the thinned
    time series (at most ``estimators.SERIES_POINTS`` points), the pair
    histograms and one kernel call's per-step buffers (``RECORD_STEPS``).
    Several workers are as many processes, each ``PROCESS_BYTES`` before its arrays.
    """
    ns = mixture.n_species
    width = record_columns(ns)["width"]
    records = 8.0 * (E.BLOCKS * width + E.SERIES_POINTS * (ns + 1) + ns * ns * GR_BINS
                     + RECORD_STEPS * (width + 2 * ns + 1 + 6 + 2 * ns + ns * ns))
    with np.errstate(over="ignore"):
        steps = (float(burn_in) + float(collisions)) / float(step) + 2.0
        per = float(particles) * (BYTES_PER_PARTICLE + _extra_bytes(mixture, white_noise)) \
            + records
        per += PROCESS_BYTES if workers > 1 else 0.0
    return per * workers, steps


def simulate(mixture: Mixture, heating, *, particles: int = 4000, collisions: float = 100.0,
             burn_in: float | None = None, seed: int = 1, workers: int = 1,
             checkpoint=None, checkpoint_interval: float = 10.0, resume: bool = False,
             progress: bool = False, samples: float = 1.0, step: float | None = None,
             initial_temperatures=None, kicks: float | None = None, tc: float = 1e-5,
             recenter: float = 10.0, force: bool = False) -> MDResult:
    """Event-driven molecular dynamics of ``mixture`` (its packing fraction, in
    a cubic periodic box) under ``heating``.

    Parameters
    ----------
    mixture : a single-point :class:`~granmix.mixture.Mixture`, d = 2 or 3,
        packing fraction up to 0.5 (3D) or 0.7 (2D) (its ``correlation`` is
        not used: the dynamics has its own).
    heating : WhiteNoise, FreeCooling or None (no forcing: elastic
        equilibrium when all alpha_ij = 1).  White noise where every pair
        that collides is elastic has no steady state: NoSteadyStateError, as
        in DSMC, unless ``initial_temperatures`` are given (then the run is a
        transient, with ``success`` False).
    particles, collisions, burn_in, seed, workers, checkpoint, checkpoint_interval, \
resume, progress, samples, initial_temperatures :
        as in :func:`granmix.dsmc.simulate` (collisions, burn_in, samples in
        collisions per particle; burn_in default ``DEFAULT_BURN_IN`` = 50).
    step : collisions per particle between two records (default 1); a step
        given is at most 10 (a run checkpoints and answers signals between
        steps) and at most a quarter of a replica's production (the
        stationarity test needs 4 batch means).
    kicks : white noise: Poisson kicks per particle per collision of a
        particle (rate kicks x nu_E, nu_E the Enskog collision frequency at
        the starting temperatures); each kick adds a Gaussian of variance
        xi0^2 / rate per component, so FT_i = m_i xi0^2 exactly.  None:
        ``default_kicks``, 8 (1 - alpha_min^2) within [1, 8]; at least
        ``MIN_KICKS`` = 0.01 and at most ``MAX_KICKS`` = 1000 (finite-rate
        kicks raise a2 by about 0.1 (1 - alpha^2)/kicks; gamma is insensitive).
    tc : TC rule (Luding-McNamara): a collision of a particle that collided
        less than tc / nu_E ago is elastic (counted in ``tc_collisions``).  A
        run in which it acted on more than ``TC_LIMIT`` = 0.1 % of the
        collisions has ``success`` False (the rule changed the physics).
    recenter : white noise: collisions per particle between two removals of
        the centre-of-mass velocity (temperatures are always measured about it).
    """
    check_run_arguments(mixture, particles, collisions, burn_in, seed, workers,
                        checkpoint_interval, samples)
    if step is None:
        step = DEFAULT_STEP
    else:
        check_step(step, collisions, workers)
    if kicks is None:
        kicks = default_kicks(mixture)
    for name, val in (("kicks", kicks), ("tc", tc), ("recenter", recenter)):
        _check_number(name, val, 0, allow_equal=False)
    if kicks < MIN_KICKS:  # each kick's variance is xi0^2 / rate: 1e-320 overflows
        raise ParameterError("kicks", f"at least {MIN_KICKS:g} kicks per collision of a "
                                      f"particle (rarer kicks, each far larger than the "
                                      f"thermal speed, are no white noise), got {kicks:g}")
    if kicks > MAX_KICKS:  # each kick is an event: 1e308 of them never end
        raise ParameterError("kicks", f"at most {MAX_KICKS:g} kicks per collision of a "
                                      f"particle, got {kicks:g}")
    particles, seed, workers = int(particles), int(seed), int(workers)
    burn = DEFAULT_BURN_IN if burn_in is None else float(burn_in)
    init = None if initial_temperatures is None else tuple(
        float(x) for x in real_array("initial_temperatures", initial_temperatures).ravel())
    check_speed_range(mixture, heating, init)  # before the sizing, which reads the sizes
    # memory independent of the run length: refused only for its particles and
    # workers, or for more steps or collisions than can be counted; before the
    # replicas' configurations are made (1e20 workers would never be)
    _check_memory(mixture, particles, float(collisions) / workers, burn, float(step),
                  float(samples), workers,
                  estimate=functools.partial(memory_estimate,
                                             white_noise=isinstance(heating, WhiteNoise)))
    cfgs = [Config(mixture=mixture, heating=heating, particles=particles,
                   collisions=float(collisions) / workers, burn_in=burn, step=float(step),
                   samples=float(samples), seed=seed, replica=k, initial_temperatures=init,
                   kicks=float(kicks), tc=float(tc), recenter=float(recenter))
            for k in range(workers)]
    with np.errstate(over="ignore"):
        events = (burn + float(collisions) / workers) * particles / 2.0
    if not events < 2.0**62:
        raise ParameterError("collisions", f"{events:.3g} collisions per replica cannot be "
                                           "counted (at most 2^62); use a shorter run")
    check_config(cfgs[0], start=True)  # everything, before any process starts
    # as DSMC: no steady state to measure where nothing dissipates (white noise with
    # every colliding pair elastic); from given temperatures it is a transient
    no_steady = _no_steady_state(mixture, heating)
    if no_steady and initial_temperatures is None:
        raise NoSteadyStateError("alpha", no_steady)
    paths = [None if checkpoint is None else replica_checkpoint_path(checkpoint, k, workers)
             for k in range(workers)]
    for path in paths:
        if path is None:
            continue
        check_writable(path, param="checkpoint", regular=True)  # before reading it
        header = checkpoint_header(path) if path.is_file() else None
        if header is not None and header.get("format") == FORMAT and not force \
                and header.get("version") != FORMAT_VERSION:
            raise ParameterError("checkpoint", old_format_message(path, header))
    # checked writable, not another run's or a foreign file (unless force), locked
    locks = _checkpoint_locks(paths, cfgs, resume, force, FORMAT, "EDMD")
    bar, report_for = progress_reporter(progress, workers, "md")

    try:
        if workers == 1:
            rep, messages, resumed = _run_replica(cfgs[0], paths[0], checkpoint_interval,
                                                  resume, report_for(0), Replica)
            summaries = [_summary(rep)]
        else:
            summaries, messages, resumed = _run_parallel(
                cfgs, paths, checkpoint_interval, resume, report_for, Replica, _summary)
    finally:
        if bar is not None:
            bar.close()
        for lock in locks:
            lock.close()
    result = _combine(mixture, heating, summaries, cfgs[0], seed, particles, workers,
                      list(messages), resumed)
    if no_steady:  # a transient from the given temperatures, never a steady state
        result = dataclasses.replace(result, success=False, message=no_steady,
                                     messages=result.messages + (no_steady,))
    return result


def _combine(mixture, heating, summaries, cfg, seed, particles, workers, messages,
             resumed) -> MDResult:
    d = mixture.dim
    ns = mixture.n_species
    s0 = summaries[0]
    col = record_columns(ns)
    means, length, steps, sums = E.pool_blocks(
        [(s["blocks"], s["block_part"], s["block_meta"]) for s in summaries])
    success, message = stationarity([b[:, col["T"]] for b in means])
    if not success:
        messages = list(messages) + [message]
    # errors as DSMC's: the largest batch-means error over block lengths L, 2L,
    # 4L, each replica's blocks merged on its own (E.blocked_mean_and_error)

    def mean(c):
        return E.blocked_mean_and_error([b[:, c] for b in means], length, steps, sums[c])

    temps, temps_err = mean(col["T"])
    q, q_err = mean(col["q"])
    a2, a2_err = E.kurtosis_from_q(q, d), d / (d + 2.0) * q_err
    zc, zc_err = mean(col["z"])
    zc, zc_err = float(zc), float(zc_err)

    def ratio(num, den):
        return E.blocked_ratio_and_error([b[:, num] for b in means],
                                         [b[:, den] for b in means], length, steps,
                                         sums[num], sums[den])
    if ns >= 2:
        ratio_, ratio_err = ratio(col["T"].start, col["T"].start + 1)
    else:
        ratio_, ratio_err = float("nan"), float("nan")
    cooling, cooling_err = float("nan"), float("nan")
    if s0["mode"] == K.MODE_FREE_COOLING:
        cooling, cooling_err = ratio(col["zeta"], col["dt"])
    n_per = s0["n_per_species"]
    n_tot = float(n_per.sum())
    tmix = float(temps @ n_per / n_tot)
    density = n_tot / s0["volume"]
    pressure, pressure_err = zc * density * tmix, zc_err * density * tmix
    chi = np.full((ns, ns), np.nan)
    chi_err = np.full((ns, ns), np.nan)
    for a in range(ns):
        for b in range(a, ns):
            k = a * ns + b
            if sums[col["expected"].start + k] > 0:
                r, e = ratio(col["pairs"].start + k, col["expected"].start + k)
                chi[a, b] = chi[b, a] = r
                chi_err[a, b] = chi_err[b, a] = e
    # homogeneity indices: per replica, the mean over the last half of the production
    flows, denss = [], []
    for s in summaries:
        tot = E.block_summary(s["blocks"], s["block_part"], s["block_meta"])[3]
        flows.append(float(tot[col["flow"]]) / s["n_late"])
        denss.append(float(tot[col["density"]]) / s["n_late"])
    total_counts = np.zeros((ns, ns), dtype=np.int64)
    prod = np.zeros((ns, ns), dtype=np.int64)
    hist = np.zeros((ns, HIST_BINS))
    ghist = np.zeros((ns, ns, GR_BINS))
    events = kicks = tcs = 0
    wall = cpu = 0.0
    gap = math.inf
    for s in summaries:
        total_counts += s["counts"]
        prod += s["counts"] - s["counts_burn"]
        hist += s["hist"]
        ghist += s["ghist"]
        events += int(s["tally"][K.T_EVENTS])
        kicks += int(s["tally"][K.T_KICKS])
        tcs += int(s["tally"][K.T_TC])
        wall = max(wall, s["wall"])
        cpu += s["cpu"]
        gap = min(gap, s["gap"])
    sym = total_counts + total_counts.T - np.diag(np.diag(total_counts))
    accepted = int(np.triu(total_counts).sum())
    cpp = 2.0 * float(np.triu(prod).sum()) / (n_tot * len(summaries))
    wall = max(wall, 1e-12)
    # g_ij(r): pair counts over the ideal-gas counts in each shell
    ge = s0["gr_every"]
    samples = max(1, s0["n_steps"] // ge - s0["n_burn"] // ge)
    edges = np.linspace(0.0, GR_WIDTH, GR_BINS + 1)
    sig = 0.5 * (np.asarray(mixture.diameter)[:, None] + np.asarray(mixture.diameter)[None])
    gr = np.full((ns, ns, GR_BINS), np.nan)
    contact = np.full((ns, ns), np.nan)
    unit = sphere_volume(d) * 2.0 ** d
    centres = 0.5 * (edges[1:] + edges[:-1])
    for a in range(ns):
        for b in range(a, ns):
            pairs = n_per[a] * (n_per[a] - 1) / 2 if a == b else n_per[a] * n_per[b]
            shell = unit * sig[a, b] ** d * ((1 + edges[1:]) ** d - (1 + edges[:-1]) ** d)
            ideal = pairs * shell / s0["volume"] * samples * len(summaries)
            gr[a, b] = gr[b, a] = ghist[a, b] / ideal
            near = centres < 0.05
            if np.all(ghist[a, b][near] > 0):
                fit = np.polyfit(centres[near], gr[a, b][near], 1)
                contact[a, b] = contact[b, a] = fit[1]
    flow, dens = max(flows), max(denss)
    homogeneous = bool(flow < HOMOGENEITY_LIMIT and dens < HOMOGENEITY_LIMIT)
    if not homogeneous:
        messages = list(messages) + [
            f"the state did not stay homogeneous (flow index {flow:.2f}, density index "
            f"{dens:.2f}, limit {HOMOGENEITY_LIMIT}): clusters or vortices; use a smaller box"]
    failures = []  # each makes the result no answer (success False), first named first
    if gap < -1e-9:
        failures.append(f"overlap found: min (r - sigma)/sigma = {gap:.3g}: the dynamics "
                        f"is not that of hard spheres")
    if tcs:
        share = tcs / max(accepted, 1)
        text = (f"the TC rule made {tcs} collision{'s' if tcs != 1 else ''} elastic "
                f"({100.0 * share:.2g} % of all)")
        if share > TC_LIMIT:
            failures.append(f"{text}, more than {100.0 * TC_LIMIT:g} %: the result is not "
                            f"that of the inelastic mixture; lower tc")
        else:
            messages = list(messages) + [text]
    if failures:
        messages = list(messages) + failures
        if success:
            success, message = False, failures[0]
    chi_e = s0["chi_enskog"]
    return MDResult.from_flat(
        temperature_ratio=float(ratio_), temperature_ratio_err=float(ratio_err),
        temperatures=temps, temperatures_err=temps_err, a2=a2, a2_err=a2_err,
        cooling_rate=float(cooling), cooling_rate_err=float(cooling_err),
        **run_fields(cfg, heating, d, seed, particles, workers, len(summaries), sym, cpp, events,
                     accepted, wall, cpu, s0, hist),
        packing=float(mixture.packing), pressure=float(pressure),
        pressure_err=float(pressure_err), compressibility=zc, compressibility_err=zc_err,
        chi_measured=chi, chi_measured_err=chi_err,
        chi_enskog=np.full((ns, ns), np.nan) if chi_e is None else np.asarray(chi_e),
        contact_values=contact, gr_edges=edges, gr=gr, homogeneous=homogeneous,
        flow_index=flow, density_index=dens, tc_collisions=tcs, kicks=kicks,
        min_gap=float(gap), resumed=bool(resumed), messages=tuple(messages), success=success,
        message=message)
