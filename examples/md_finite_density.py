"""Finite density: EDMD against the Enskog theory and DSMC with the same chi_ij.

For a binary mixture (m2/m1 = 2, equal diameters and number densities,
alpha = 0.8) under white noise, at several packing fractions: the
temperature ratio gamma = T1/T2 of EDMD, of the Gaussian Enskog theory with
the BMCSL chi_ij, and of DSMC with the same chi_ij; and the EDMD's measured
chi_ij (collision counts over the Enskog counts with chi = 1) against BMCSL.

    python examples/md_finite_density.py [--particles 2000] [--collisions 200]
"""

import argparse

from granmix import Mixture, WhiteNoise
from granmix.dsmc import simulate as dsmc
from granmix.md import simulate as md
from granmix.theory import steady_state


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--collisions", type=float, default=200.0)
    ap.add_argument("--packing", type=float, nargs="+", default=[0.01, 0.1, 0.2, 0.3])
    ap.add_argument("--alpha", type=float, default=0.8)
    args = ap.parse_args(argv)
    heat = WhiteNoise()
    print(f"m2/m1 = 2, alpha = {args.alpha}, white noise, {args.particles} particles")
    print(f"{'phi':>5} {'gamma EDMD':>17} {'Enskog th.':>10} {'DSMC (BMCSL)':>17} "
          f"{'chi11 EDMD/BMCSL':>17} {'chi12':>7} {'chi22':>7} {'Z':>7}")
    for phi in args.packing:
        mix = Mixture.binary(2.0, 1.0, 1.0, args.alpha, dim=3, correlation="bmcsl",
                             packing=phi)
        r = md(mix, heat, particles=args.particles, collisions=args.collisions, burn_in=20,
               seed=1)
        th = steady_state(mix, heat)
        gamma_th = float(th.temperatures[0] / th.temperatures[1])
        d = dsmc(mix, heat, particles=20000, collisions=args.collisions, seed=1)
        rel = r.chi_measured / r.chi_enskog
        print(f"{phi:>5.2f} {r.temperature_ratio:>9.4f} +- {r.temperature_ratio_err:.4f} "
              f"{gamma_th:>10.4f} {d.temperature_ratio:>9.4f} +- {d.temperature_ratio_err:.4f} "
              f"{rel[0, 0]:>17.3f} {rel[0, 1]:>7.3f} {rel[1, 1]:>7.3f} "
              f"{r.compressibility:>7.3f}")


if __name__ == "__main__":
    main()
