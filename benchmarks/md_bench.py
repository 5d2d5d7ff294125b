"""EDMD throughput benchmark: collisions per second of CPU time, one core.

Configurations (those of the issue and of FSmallenburg/EDMD's paper): 3D
elastic one-species spheres at 10,976 and 108,000 particles, packing 0.1, 0.3,
0.45; a binary mixture (diameter ratio 0.6, half and half) at 0.3 and 0.45
(10,976 particles); the same binary mixture inelastic (alpha 0.9) under white
noise (the default kick rate, 1.5 kicks per collision at alpha = 0.9), printed
as a ratio to its elastic run (steps of the two alternated, at least 3 of
each); the cost per collision from 1e4 to 1e6 particles (packing 0.3, the
sizes timed in turn, interleaved; with a peer, the peer's too, at the nearest
sizes 4 m^3 of its fcc start), beside each size the machine's latency of a
load that waits on the one before, at random places of a block as large as
that size's state, and a fit of the cost to it; the bytes of state per
particle. Each run starts from the lattice, melts for 30 collisions per
particle (not timed; 5 for the cost-per-collision points), then times a fixed
number of collisions (at least 10^6 at each configuration, as many as the
peer's run; 0.5-2x10^6 at each scaling size) as a run does them: in steps
of the default length (``DEFAULT_STEP``, 1 collision per particle: records
at every step's end, g(r) and the overlap check every ``GR_EVERY`` = 5), CPU
time of this process, so that other load on the machine counts less; wall
time printed beside it.

A peer code is measured in the same run when GRANMIX_PEER_EDMD holds a
command line with the placeholders {particles}, {packing}, {ratio}
(diameter ratio, 1 for one species) and {collisions}; its last output line
must end with its collisions per second of CPU time (benchmarks/peer_edmd.py
prints that).  Ratios granmix/peer are printed, of CPU-time rates measured
back to back in this run (on a loaded machine the wall-time rates depend on
what else runs; the CPU time much less).

    python benchmarks/md_bench.py [--quick] [--scaling 1e4 1e5 1e6] [--scaling-only]
        [--repeat K] [--points N:PACKING[:RATIO] ...] [--bare]

With ``--repeat K`` each point is timed K times (granmix and the peer
alternating) and the fastest of each is kept; with a peer, the median and
range of the K ratios of a granmix step to the peer run after it are
printed below the table.  ``--points`` times only the configurations named
(for example ``--points 10976:0.1 10976:0.45``), then stops.  ``--bare``
times every replica without the measurements that a peer's timing has no
counterpart of (g(r) and the overlap checks, the velocity histograms, the
homogeneity indices): the event loop and the step records alone, beside the
default, a run as a user's run makes it.
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import time

import numba
import numpy as np

from granmix import Mixture, WhiteNoise
from granmix.md import DEFAULT_STEP, default_kicks
from granmix.md._engine import Config, Replica

#: collisions per particle before timing: the fcc start at packing 0.45 is
#: still a crystal after 5 (no cell crossings at all), a fluid after 30
MELT = 30.0
#: the same for the cost-per-collision points (packing 0.3 melts sooner)
MELT_SCALING = 5.0


def build(particles, packing, ratio=1.0, alpha=1.0, heating=None, seed=1, collisions=10.0,
          melt=MELT, steps=1, bare=False):
    """A melted replica for ``steps`` timings of ``collisions`` per particle
    each, run in steps of ``DEFAULT_STEP`` (or of ``collisions`` if fewer);
    with ``bare``, its measurements off (``measurements_off``)."""
    if ratio == 1.0:
        mix = Mixture.create([1.0], [1.0], [1.0], alpha, dim=3, packing=packing)
    else:
        mix = Mixture.create([1.0, ratio ** 3], [1.0, ratio], [1.0, 1.0], alpha, dim=3,
                             packing=packing)
    step = min(DEFAULT_STEP, collisions)
    cfg = Config(mixture=mix, heating=heating, particles=particles,
                 collisions=collisions * steps, burn_in=melt, step=step,
                 samples=collisions * steps, seed=seed, replica=0, kicks=default_kicks(mix))
    rep = Replica(cfg)
    rep.advance(rep.n_burn)  # melt the lattice
    rep.bench_steps = int(round(collisions / step))  # steps per timing
    if bare:
        measurements_off(rep)
    return rep


def measurements_off(rep):
    """Stop the measurements of a replica that a peer's timing has no
    counterpart of: the g(r) samples (and overlap checks), the velocity
    histograms and the homogeneity indices (the species temperatures, the
    virial and the pair counts of each step are still recorded)."""
    rep.gr_every = 2**62
    rep.ipar[4] = 0
    rep.ipar[9] = 2**62


def parse_point(ap, text):
    """(particles, packing, diameter ratio) of a ``--points`` entry N:PACKING[:RATIO]."""
    parts = text.split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        n, phi = int(parts[0]), float(parts[1])
        ratio = float(parts[2]) if len(parts) == 3 else 1.0
    except ValueError:
        ap.error(f"--points: N:PACKING[:RATIO] expected, got {text!r}")
    if n < 2 or not 0.0 < phi < 0.5 or not 0.0 < ratio <= 1.0:
        ap.error(f"--points: N >= 2, 0 < PACKING < 0.5 and 0 < RATIO <= 1, got {text!r}")
    return n, phi, ratio


def timed(rep, repeat=1, between=None, steps=None):
    """(collisions per CPU second, per wall second, events per collision): the
    fastest of ``repeat`` steps (``between()`` called after each, e.g. the peer's
    run, so that the two alternate); each step's figures appended to ``steps``
    if given."""
    best = None
    for _ in range(repeat):
        r = _timed_step(rep)
        if steps is not None:
            steps.append(r)
        best = r if best is None or r[0] > best[0] else best
        if between is not None:
            between()
    return best


def _timed_step(rep):
    c0, e0 = int(rep.tally[0]), int(rep.tally[1])
    w0, p0 = time.perf_counter(), time.process_time()
    rep.advance(rep.bench_steps)
    wall, cpu = time.perf_counter() - w0, time.process_time() - p0
    dc, de = int(rep.tally[0]) - c0, int(rep.tally[1]) - e0
    return dc / cpu, dc / wall, de / dc


def state_bytes(rep):
    """Bytes per particle of the replica's arrays: the saved state and the
    derived cell-occupancy bits (not the records and tables of fixed size,
    about 160 kB whatever the number of particles)."""
    arrays = [np.asarray(getattr(rep, k)) for k in rep.STATE] + [rep.occ]
    return sum(a.nbytes for a in arrays) / rep.pv.shape[0]


@numba.njit(cache=False)
def _chase(nxt, loads):
    i = 0
    for _ in range(loads):
        i = nxt[i]
    return i


def chain(nbytes, seed=0):
    """A random cycle through every 64-byte line of a block of ``nbytes`` (Sattolo's
    shuffle), as an int64 array whose first entry of each line names the next line:
    following it is one load that waits on the one before, at a random place of the
    block, the pattern of an event's loads in a state of that size."""
    lines = max(2, int(nbytes) // 64)
    rng = np.random.default_rng(seed)
    order = rng.permutation(lines)
    nxt = np.zeros(lines * 8, dtype=np.int64)
    nxt[order * 8] = np.roll(order, -1) * 8  # one cycle through all lines
    return nxt


def load_latency(nxt, loads=4_000_000):
    """Nanoseconds of CPU time per load along ``chain``'s cycle."""
    _chase(nxt, 1000)
    p0 = time.process_time()
    _chase(nxt, loads)
    return 1e9 * (time.process_time() - p0) / loads


def fcc_size(n):
    """The number of particles 4 m^3 of an fcc lattice nearest to n."""
    m = max(1, round((n / 4) ** (1 / 3)))
    return 4 * m ** 3


def peer(particles, packing, ratio, collisions):
    cmd = os.environ.get("GRANMIX_PEER_EDMD")
    if not cmd:
        return None
    line = cmd.format(particles=particles, packing=packing, ratio=ratio,
                      collisions=int(collisions))
    out = subprocess.run(shlex.split(line), capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1].split()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer collisions (smoke run)")
    ap.add_argument("--scaling", nargs="*", type=float, default=[1e4, 1e5, 1e6])
    ap.add_argument("--scaling-only", action="store_true",
                    help="only the cost per collision against the number of particles")
    ap.add_argument("--repeat", type=int, default=1,
                    help="time each point this many times, alternating with the peer, and "
                         "keep the fastest of each (single runs scatter by 0.05-0.3)")
    ap.add_argument("--bare", action="store_true",
                    help="time the replicas without g(r), velocity histograms and "
                         "homogeneity indices (the event loop and the step records alone)")
    ap.add_argument("--points", nargs="+", default=None, metavar="N:PACKING[:RATIO]",
                    help="only these configurations of the table (no binary under white "
                         "noise, no scaling)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat: at least 1")
    chosen = None if args.points is None else [parse_point(ap, p) for p in args.points]
    k = args.repeat
    per = 4.0 if args.quick else 20.0
    build(500, 0.3, collisions=2.0, melt=2.0)  # compile
    print(f"{'configuration':<38} {'M coll/s cpu':>12} {'(wall)':>8} {'events/coll':>11} "
          f"{'B/particle':>10} {'peer M/s':>9} {'ratio':>6}")
    points = [(10976, 0.1, 1.0), (10976, 0.3, 1.0), (10976, 0.45, 1.0),
              (108000, 0.1, 1.0), (108000, 0.3, 1.0), (108000, 0.45, 1.0),
              (10976, 0.3, 0.6), (10976, 0.45, 0.6)]
    if chosen is not None:
        points = chosen
    paired = []
    for n, phi, ratio in points if not args.scaling_only else []:
        # at least 10^6 collisions a timing, as many as the peer's run (>= 1 s: its
        # CPU clock ticks), so that both see the machine over as long a time
        coll = max(per if n < 50000 else per / 4, 2e6 / n)
        rep = build(n, phi, ratio, collisions=coll, steps=k, bare=args.bare)
        rates = []
        steps = []
        cps, wps, epc = timed(rep, k, lambda: rates.append(
            peer(n, phi, ratio, coll * n / 2)), steps)
        p = None if rates[0] is None else max(rates)
        name = f"{n} one species phi={phi}" if ratio == 1 else f"{n} binary {ratio} phi={phi}"
        if p is not None and p == p:
            paired.append((name, [g[0] / q for g, q in zip(steps, rates)]))
        print(f"{name:<38} {cps / 1e6:>12.3f} {wps / 1e6:>8.3f} {epc:>11.2f} "
              f"{state_bytes(rep):>10.0f} "
              f"{'-' if p is None or p != p else f'{p / 1e6:.3f}':>9} "
              f"{'-' if p is None or p != p else f'{cps / p:.2f}':>6}")
    for name, r in paired:
        print(f"{name}: granmix/peer of the {len(r)} alternated pairs: median "
              f"{np.median(r):.2f}, {min(r):.2f} to {max(r):.2f}")
    if chosen is not None:
        return
    for phi in (0.3,) if not args.scaling_only else ():
        # its steps alternate with those of the elastic binary, so that the ratio
        # compares the two at the same moments of the run
        k2 = max(k, 3)
        per_w = max(per, 2e6 / 10976)  # at least 10^6 collisions a step, as above
        rep = build(10976, phi, 0.6, alpha=0.9, heating=WhiteNoise(), collisions=per_w,
                    steps=k2, bare=args.bare)
        elastic = build(10976, phi, 0.6, collisions=per_w, steps=k2, bare=args.bare)
        pairs = [(_timed_step(rep), _timed_step(elastic)) for _ in range(k2)]
        cps, wps, epc = max((w for w, _ in pairs), key=lambda r: r[0])
        best_elastic = max(e[0] for _, e in pairs)
        print(f"{f'10976 binary 0.6 phi={phi} a=0.9 white':<38} {cps / 1e6:>12.3f} "
              f"{wps / 1e6:>8.3f} {epc:>11.2f} {state_bytes(rep):>10.0f}   "
              f"vs elastic binary: {cps / best_elastic:.2f} (median of {k2} alternated "
              f"steps {np.median([w[0] / e[0] for w, e in pairs]):.2f})")
    if args.scaling:
        scaling(args.scaling, per, k, args.bare)


def scaling(sizes, per, k, bare=False):
    """The cost per collision at each of ``sizes`` particles (packing 0.3), the
    sizes interleaved: round r times one step of each (the order rotated every
    round; the peer, if any, after each), so that a drift of the machine's speed
    over the minutes of the run falls on every size alike.  Prints the fastest
    step of each size and the median over rounds of its ratio to the first size
    timed in the same round.

    Beside each step it times the machine's latency of a load that waits on the
    one before, at random places of a block as large as that size's state
    (``load_latency``), and fits cost = C + M x latency over the sizes: C the part
    of a collision that does not depend on where its data lies, M the number of
    such waits per collision that the growth implies."""
    print("\ncost per collision, one species, phi = 0.3 (sizes interleaved)")
    sizes = [int(n) for n in sizes]
    # 0.5-2e6 collisions a timing at every size (seconds, not milliseconds: a
    # short step of a small system is mostly its records and the clock's grain)
    colls = [max(1.0, min(25 * per, 4e6 / n)) for n in sizes]
    reps = [build(n, 0.3, collisions=c, melt=MELT_SCALING, steps=k, bare=bare)
            for n, c in zip(sizes, colls)]
    chains = [chain(state_bytes(r) * n) for r, n in zip(reps, sizes)]
    ns = [[] for _ in sizes]
    lat = [[] for _ in sizes]
    peer_ns = [[] for _ in sizes]
    for r in range(k):
        for j in np.roll(np.arange(len(sizes)), -r):
            ns[j].append(1e9 / _timed_step(reps[j])[0])
            lat[j].append(load_latency(chains[j]))
            n4 = fcc_size(sizes[j])  # the peer's fcc start: 4 m^3 particles
            rate = peer(n4, 0.3, 1.0, max(colls[j] * n4 / 2, 1e6))
            if rate is not None:
                peer_ns[j].append(1e9 / rate)
    for j, n in enumerate(sizes):
        best = min(ns[j])
        line = (f"  N = {n:>8}: {best:8.0f} ns per collision (x{best / min(ns[0]):.2f}; "
                f"median of rounds x{np.median(np.divide(ns[j], ns[0])):.2f}), "
                f"{state_bytes(reps[j]):.0f} B/particle; load latency in "
                f"{state_bytes(reps[j]) * n / 2**20:.1f} MiB {min(lat[j]):.1f} ns "
                f"(x{min(lat[j]) / min(lat[0]):.2f})")
        if peer_ns[j]:
            pb = min(peer_ns[j])
            line += (f"; peer at N = {fcc_size(n)}: {pb:.0f} ns "
                     f"(x{pb / min(peer_ns[0]):.2f})")
        print(line)
    if len(sizes) > 2:
        x = np.array([min(v) for v in lat])
        y = np.array([min(v) for v in ns])
        (m, c), *_ = np.linalg.lstsq(np.c_[x, np.ones_like(x)], y, rcond=None)
        fit = c + m * x
        line = (f"  fit: {c:.0f} ns + {m:.1f} waiting loads x latency per collision "
                f"(largest misfit {np.max(np.abs(fit / y - 1)):.1%})")
        if x[-1] > 2 * x[0]:  # cost(last) <= 2 cost(first): m (x_last - 2 x_first) <= c
            line += (f"; flat within 2x from N = {sizes[0]} to {sizes[-1]} would need "
                     f"at most {max(c, 0) / (x[-1] - 2 * x[0]):.1f} such loads with this C")
        print(line)

if __name__ == "__main__":
    main()
