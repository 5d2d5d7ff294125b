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
import time

import numpy as np

from granmix import Mixture, WhiteNoise
from granmix.dsmc import _kernels as DK
from granmix.md import _engine as E
from granmix.md import _kernels as K
from granmix.md import default_kicks

from md_ab import kernel_state, state_args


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
    ap.add_argument("particles", type=int)
    ap.add_argument("packing", type=float)
    ap.add_argument("--coll", type=float, default=1.0, help="collisions per particle a round")
    ap.add_argument("--melt", type=float, default=20.0, help="collisions per particle first")
    ap.add_argument("--rounds", type=int, default=16)
    ap.add_argument("--ratio", type=float, default=1.0, help="diameter ratio (binary)")
    ap.add_argument("--white-noise", action="store_true", help="white-noise heating, alpha 0.9")
    a = ap.parse_args(argv)
    alpha = 0.9 if a.white_noise else 1.0
    if a.ratio == 1.0:
        mix = Mixture.create([1.0], [1.0], [1.0], alpha, dim=3, packing=a.packing)
    else:
        mix = Mixture.create([1.0, a.ratio ** 3], [1.0, a.ratio], [1.0, 1.0], alpha, dim=3,
                             packing=a.packing)
    total = a.melt + a.coll * (a.rounds + 1)
    E.HUGE_PARTICLES = 10**18  # the replica itself in separate arrays
    rep = E.Replica(E.Config(mixture=mix, heating=WhiteNoise() if a.white_noise else None,
                             particles=a.particles, collisions=total, burn_in=a.melt,
                             step=a.coll, samples=total, seed=1, replica=0,
                             kicks=default_kicks(mix)))
    rep.fpar[0] = a.melt
    rep.advance(1)
    rep.fpar[0] = a.coll
    rec = [r[:1].copy() for r in rep._rec]
    plain = kernel_state(rep, K)
    names = state_args(K)
    hot = [k for k, arr in zip(names, plain) if k in E.HOT]
    arrays = {k: arr for k, arr in zip(names, plain) if k in E.HOT}
    laid = dict(zip(hot, E.one_block([(arrays[k].shape, arrays[k].dtype) for k in hot])))
    for k in hot:
        laid[k][...] = arrays[k]
    block = [laid[k] if k in laid else arr.copy() for k, arr in zip(names, plain)]
    state = {"separate": plain, "block": block}
    k0 = int(round(a.melt / a.coll))
    step = {"separate": k0, "block": k0}

    def one(name):
        p0 = time.process_time()
        K.run_steps(*state[name], DK.ZIG_X, DK.ZIG_R, 1, step[name], *rec)
        step[name] += 1
        return time.process_time() - p0

    one("separate"), one("block")  # warm up
    cpu = {"separate": 0.0, "block": 0.0}
    ratios = []
    for r in range(a.rounds):
        order = ("separate", "block") if r % 2 == 0 else ("block", "separate")
        t = {name: one(name) for name in order}
        for name in t:
            cpu[name] += t[name]
        ratios.append(t["separate"] / t["block"])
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
