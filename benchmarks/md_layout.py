"""Paired timing of the EDMD event loop on two layouts of one state in memory.

Melts one state, gives the installed kernel two copies of its arrays, one as
numpy allocates them (each its own block; numpy asks Linux for transparent
huge pages only for blocks of 4 MiB and more) and one laid out by the engine's
``one_block`` (all hot arrays in one block on huge pages, what a replica of
``HUGE_PARTICLES`` or more uses), and alternates them step by step (order
swapped every round).  Prints the ratio of the summed CPU times (one block over
separate arrays), the per-round median and range, the huge pages the process
holds, and checks that the two copies end bitwise equal:

    python benchmarks/md_layout.py 108000 0.3 [--coll 1] [--melt 20] [--rounds 16]
        [--ratio 0.6] [--white-noise]
"""

from __future__ import annotations

import argparse

import numpy as np

from granmix.md import _engine as E
from granmix.md import _kernels as K

from md_ab import add_run_arguments, kernel_state, melted_replica, paired_rounds, state_args


def huge_pages_kib() -> int:
    """The anonymous huge pages this process holds (kiB; 0 where not reported)."""
    try:
        with open("/proc/self/smaps_rollup") as fh:
            for line in fh:
                if line.startswith("AnonHugePages:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(ap, coll=1.0, melt=20.0, rounds=16)
    a = ap.parse_args(argv)
    E.HUGE_PARTICLES = 10**18  # the replica itself in separate arrays
    rep = melted_replica(a)
    rec = [r[:1].copy() for r in rep._rec]
    plain = kernel_state(rep, K)
    names = state_args(K)
    hot = [k for k, arr in zip(names, plain) if k in E.HOT]
    arrays = {k: arr for k, arr in zip(names, plain) if k in E.HOT}
    laid = dict(zip(hot, E.one_block([(arrays[k].shape, arrays[k].dtype) for k in hot])))
    for k in hot:
        laid[k][...] = arrays[k]
    block = [laid[k] if k in laid else arr.copy() for k, arr in zip(names, plain)]
    run = {"separate": K.run_steps, "block": K.run_steps}
    cpu, ratios = paired_rounds(run, {"separate": plain, "block": block}, rec,
                                int(round(a.melt / a.coll)), a.rounds)
    same = all(np.array_equal(x, y) for x, y in zip(plain, block))
    assert same, "the two layouts' trajectories differ"
    coll = a.coll * a.particles / 2 * a.rounds
    print(f"N = {a.particles}, packing {a.packing}: speed one block/separate "
          f"{cpu['separate'] / cpu['block']:.3f} (rounds: median {np.median(ratios):.3f}, "
          f"{min(ratios):.2f} to {max(ratios):.2f}); separate "
          f"{coll / cpu['separate'] / 1e6:.3f}, one block {coll / cpu['block'] / 1e6:.3f} M coll/s "
          f"CPU; huge pages held {huge_pages_kib() / 1024:.0f} MiB; trajectories bitwise equal")


if __name__ == "__main__":
    main()
