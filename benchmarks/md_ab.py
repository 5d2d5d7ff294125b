"""Paired A/B timing of two versions of the EDMD kernel in one process.

Loads a previous ``_kernels.py`` (OLD, a file of another checkout, e.g. made by
``git archive HEAD src | tar -x -C /tmp/md-old``) beside the installed one,
melts one state with the installed engine, gives each kernel its own copy of
it and alternates them step by step (order swapped every round), so that a
change of the machine's load hits both alike.  Each kernel takes the replica's
arrays named by its own ``_steps`` parameters (so a new derived array may be
added).  Meant for changes that keep the trajectory (the two copies must end
bitwise equal: checked), or, with ``--new-trajectory``, for a change that
keeps the dynamics but not the order of its floating-point operations (the
copies then drift apart like two runs of one state, and are not compared).
Prints the ratio of the CPU times summed over the rounds (new speed over old),
the median and range of the per-round ratios and the two rates:

    python benchmarks/md_ab.py /tmp/md-old/src/granmix/md/_kernels.py 10976 0.1 \\
        [--coll 2] [--melt 30] [--rounds 30] [--ratio 1] [--alpha 1] [--white-noise]
        [--new-trajectory]
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import sys
import time

import numpy as np

from granmix import Mixture, WhiteNoise
from granmix.dsmc import _kernels as DK
from granmix.md import _kernels as K
from granmix.md import default_kicks
from granmix.md._engine import Config, Replica


def state_args(kernels) -> list[str]:
    """The names of the run_steps arguments of a kernel module that are taken
    from the replica: those of its ``_steps`` after ``lists_t`` and before the
    tables (then come n_steps, k0 and the records)."""
    names = list(inspect.signature(kernels._steps.py_func).parameters)
    return names[1:names.index("zx")]


def kernel_state(rep, kernels) -> list:
    """Copies of the replica's arrays that a kernel module's run_steps takes,
    the event calendar made afresh from the particles' event times by the
    kernel's own code (its 4-ary tree, or the binary tree or binary heap of
    earlier kernels: the calendar then holds the same events)."""
    names = state_args(kernels)
    have = {k: getattr(rep, k).copy() for k in names if hasattr(rep, k)}
    n = rep.pv.shape[0]
    leaf0 = K.first_leaf(rep.tk.shape[0])  # the installed kernel's 4-ary tree
    times = rep.tk[leaf0:leaf0 + n].copy()
    if "hk" in names:  # a binary heap (checkpoint format 4)
        have["hk"], have["hi"] = np.empty(n), np.empty(n, dtype=np.int32)
        have["hpos"] = np.empty(n, dtype=np.int32)
        kernels.heapify(have["hk"], have["hi"], have["hpos"], times)
    else:
        size = kernels.tree_size(n) if hasattr(kernels, "tree_size") else 2 * n  # binary
        have["tk"], have["tw"] = np.empty(size), np.empty(size, dtype=np.int32)
        kernels.tree_fill(have["tk"], have["tw"], times)
    return [have[k] for k in names]


def add_run_arguments(ap, coll: float, melt: float, rounds: int) -> None:
    """The run's options, shared by the paired benchmarks (``melted_replica`` reads them)."""
    ap.add_argument("particles", type=int)
    ap.add_argument("packing", type=float)
    ap.add_argument("--coll", type=float, default=coll, help="collisions per particle a round")
    ap.add_argument("--melt", type=float, default=melt, help="collisions per particle first")
    ap.add_argument("--rounds", type=int, default=rounds)
    ap.add_argument("--ratio", type=float, default=1.0, help="diameter ratio (binary)")
    ap.add_argument("--alpha", type=float, default=None,
                    help="restitution coefficient (default 1, 0.9 with --white-noise)")
    ap.add_argument("--white-noise", action="store_true", help="white-noise heating")


def melted_replica(a) -> Replica:
    """The replica of the options ``a`` (``add_run_arguments``), melted for ``a.melt``
    collisions per particle in one step, then set to steps of ``a.coll``."""
    alpha = a.alpha if a.alpha is not None else (0.9 if a.white_noise else 1.0)
    if a.ratio == 1.0:
        mix = Mixture.create([1.0], [1.0], [1.0], alpha, dim=3, packing=a.packing)
    else:
        mix = Mixture.create([1.0, a.ratio ** 3], [1.0, a.ratio], [1.0, 1.0], alpha, dim=3,
                             packing=a.packing)
    total = a.melt + a.coll * (a.rounds + 1)
    heating = WhiteNoise() if a.white_noise else None
    rep = Replica(Config(mixture=mix, heating=heating, particles=a.particles, collisions=total,
                         burn_in=a.melt, step=a.coll, samples=total, seed=1, replica=0,
                         kicks=default_kicks(mix)))
    rep.fpar[0] = a.melt  # one step of melting, then steps of --coll
    rep.advance(1)
    rep.fpar[0] = a.coll
    return rep


def paired_rounds(run: dict, state: dict, rec, k0: int, rounds: int):
    """Alternate one step of each of the two ``run[name](*state[name], ...)`` (the
    order swapped every round) after a warm-up step of each: (CPU seconds of each,
    the per-round ratios first/second)."""
    first, second = run
    step = {name: k0 for name in run}

    def one(name):
        p0 = time.process_time()
        run[name](*state[name], DK.ZIG_X, DK.ZIG_R, 1, step[name], *rec)
        step[name] += 1
        return time.process_time() - p0

    one(first), one(second)  # compile (or load) and warm up
    cpu = {first: 0.0, second: 0.0}
    ratios = []
    for r in range(rounds):
        order = (first, second) if r % 2 == 0 else (second, first)
        t = {name: one(name) for name in order}
        for name in t:
            cpu[name] += t[name]
        ratios.append(t[first] / t[second])
    return cpu, ratios


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", help="path of the previous _kernels.py")
    add_run_arguments(ap, coll=2.0, melt=30.0, rounds=30)
    ap.add_argument("--sort-every", type=float, default=None,
                    help="collisions per particle between two spatial sorts (both kernels)")
    ap.add_argument("--new-trajectory", action="store_true",
                    help="the change alters the trajectory: do not compare the end states")
    ap.add_argument("--fetch", type=int, choices=(0, 1, 2, 3), default=None,
                    help="the new copy's prefetch level (ipar[8]: 0 none, 1 rows and heads, "
                         "2 also the cells' first rows, 3 and their links), the old copy "
                         "keeping the replica's: with OLD the installed _kernels.py, a "
                         "paired test of a threshold")
    a = ap.parse_args(argv)
    spec = importlib.util.spec_from_file_location("md_ab_old_kernels", a.old)
    old = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = old  # importable by name: numba's cache reloads it so
    spec.loader.exec_module(old)
    rep = melted_replica(a)
    if a.sort_every is not None:  # sorts counted as if made at this rate from the start
        every = max(1, int(round(a.sort_every * a.particles / 2)))
        rep.ipar[6] = every
        rep.tally[K.T_SORT] = rep.tally[K.T_COLL] // every
    rec = [r[:1].copy() for r in rep._rec]
    # each kernel gets the arrays it takes (a derived array the old one lacks is
    # made by the replica; the two kernels must agree on all others)
    state = {name: kernel_state(rep, mod) for name, mod in (("old", old), ("new", K))}
    if a.fetch is not None:  # prefetches are hints: the trajectories stay equal
        names = state_args(K)
        state["new"][names.index("ipar")][8] = a.fetch
    run = {"old": old.run_steps, "new": K.run_steps}
    cpu, ratios = paired_rounds(run, state, rec, int(round(a.melt / a.coll)), a.rounds)
    same = np.array_equal(state["old"][0], state["new"][0])
    assert same or a.new_trajectory, "the trajectories differ"
    coll = a.coll * a.particles / 2 * a.rounds
    print(f"N = {a.particles}, packing {a.packing}: speed new/old {cpu['old'] / cpu['new']:.3f} "
          f"(rounds: median {np.median(ratios):.3f}, {min(ratios):.2f} to {max(ratios):.2f}); "
          f"old {coll / cpu['old'] / 1e6:.3f}, new {coll / cpu['new'] / 1e6:.3f} M coll/s CPU; "
          f"trajectories {'bitwise equal' if same else 'apart'}")


if __name__ == "__main__":
    main()
