"""Derive the exact first-Sonine collision moments and write
``src/granmix/theory/_sonine_moments.py``.

Run ``python tools/derive_sonine.py`` (needs sympy: ``pip install -e ".[derive]"``).
``--check`` compares the result with the committed module instead of writing it.

The ansatz, species i with thermal speed^2 theta_i = 2 T_i/m_i:

    f_i(v) = n_i (pi theta_i)^(-d/2) exp(-v^2/theta_i) [1 + a_i S2(v^2/theta_i)],
    S2(x) = x^2/2 - (d+2) x/2 + d(d+2)/8.

The moment of psi(v_1) gained per unit time by species i from collisions
with species j (Enskog-Boltzmann, inelastic hard spheres, restitution alpha):

    J_ij[psi] = chi_ij sigma_ij^(d-1) int dv1 dv2 f_i(v1) f_j(v2)
                int_{sigma.g > 0} dsigma (sigma.g) [psi(v1') - psi(v1)],
    v1' = v1 - b (sigma.g) sigma,   b = mu_ji (1 + alpha_ij),  g = v1 - v2.

Route (all exact):

1. Centre-of-mass-like variables that separate the two Gaussians:
   V = (theta_j v1 + theta_i v2)/theta_ij, g = v1 - v2, theta_ij = theta_i + theta_j,
   so that v1 = V + lam g, v2 = V - (1 - lam) g with lam = theta_i/theta_ij, and
   v1^2/theta_i + v2^2/theta_j = V^2/(lam (1 - lam) theta_ij) + g^2/theta_ij
   (Jacobian 1).  V and g are independent isotropic Gaussians.
2. Homogeneity: with theta_ij = 1 (restored as theta_ij^(k/2) for a moment of
   degree k in the velocities, k = 3 for psi = v^2, 5 for psi = v^4),
   V = r U with r^2 = lam (1 - lam) and U of variance 1/2 per component.
3. Coordinates: e1 along g, e2 along the part of sigma normal to g, so
   sigma = cos(t) e1 + sin(t) e2;  U = U1 e1 + U2 e2 + (rest, |rest|^2 = R2).
   The Gaussian moments <U1^(2k)> = (2k-1)!!/2^k, <R2^k> = prod_{m<k} (d - 2 + 2m)/2
   are polynomials in d (odd moments vanish).
4. Angular integral over the hemisphere sigma.g > 0:
   int dsigma cos(t)^n = pi^((d-1)/2) Gamma((n+1)/2) / Gamma((n+d)/2),
   after sin(t)^2 = 1 - cos(t)^2.  Radial moment of |g| = G:
   <G^k> = Gamma((d+k)/2)/Gamma(d/2).

The result is J_ij[psi] = chi_ij sigma_ij^(d-1) n_i n_j B_d theta_ij^(k/2) P(lam, b, a_i, a_j; d)
with B_d = pi^((d-1)/2)/Gamma(d/2) and P a polynomial in lam and b, bilinear in
(a_i, a_j), whose coefficients are rational in d.  The generated module stores
P as coefficient tables.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import sympy as sp

ROOT = pathlib.Path(__file__).resolve().parents[1]
TARGET = ROOT / "src" / "granmix" / "theory" / "_sonine_moments.py"

d, lam, b, ai, aj = sp.symbols("d lam b a_i a_j")
U1, U2, R2, G, c, st, r = sp.symbols("U1 U2 R2 G c st r")


def sonine2(x):
    return x**2 / 2 - (d + 2) * x / 2 + d * (d + 2) / 8


def gauss_u(p):
    """<U1^p> for variance 1/2."""
    if p % 2:
        return sp.Integer(0)
    return sp.factorial2(p - 1) / sp.Integer(2) ** (p // 2) if p else sp.Integer(1)


def gauss_rest(k):
    """<R2^k>, R2 the squared norm of d - 2 components of variance 1/2."""
    out = sp.Integer(1)
    for m in range(k):
        out *= (d - 2 + 2 * m) / sp.Integer(2)
    return out


def angular_radial(n, k):
    """int_{hemisphere} cos^n dsigma * <G^k>, divided by B_d = pi^((d-1)/2)/Gamma(d/2)."""
    if (n - k) % 2:
        return sp.gamma(sp.Rational(n + 1, 2)) * sp.gamma((d + k) / 2) / sp.gamma((n + d) / 2)
    ratio = sp.Integer(1)  # Gamma((d+k)/2)/Gamma((d+n)/2), rational in d
    if k >= n:
        for m in range((k - n) // 2):
            ratio *= (d + n) / 2 + m
    else:
        for m in range((n - k) // 2):
            ratio /= (d + k) / 2 + m
    return sp.gamma(sp.Rational(n + 1, 2)) * ratio


def moment(psi_order):
    """P for psi = v^2 (psi_order 2) or v^4 (psi_order 4)."""
    usq = U1**2 + U2**2 + R2
    v1 = (r * U1 + lam * G, r * U2)          # components along e1, e2 (rest: r^2 R2)
    v1sq = r**2 * usq + 2 * r * lam * G * U1 + lam**2 * G**2
    x1 = (1 - lam) * usq + 2 * r * G * U1 + lam * G**2
    x2 = lam * usq - 2 * r * G * U1 + (1 - lam) * G**2
    s = G * c
    sigma_v1 = c * v1[0] + st * v1[1]
    delta = -2 * b * s * sigma_v1 + b**2 * s**2
    if psi_order == 2:
        dpsi = delta
    else:
        dpsi = delta * (2 * v1sq + delta)
    integrand = s * dpsi * (1 + ai * sonine2(x1)) * (1 + aj * sonine2(x2))
    poly = sp.Poly(sp.expand(integrand), U1, U2, R2, G, c, st, r)
    total = sp.Integer(0)
    for (p1, p2, k, g, n, m, e), coeff in poly.terms():
        if p1 % 2 or p2 % 2 or m % 2 or e % 2:
            assert p1 % 2 or p2 % 2 or e % 2 == 0, "odd power of r with even U moments"
            continue
        weight = gauss_u(p1) * gauss_u(p2) * gauss_rest(k) * (lam * (1 - lam)) ** (e // 2)
        cos_poly = sp.Poly(sp.expand(c**n * (1 - c**2) ** (m // 2)), c)
        ang = sum(cc * angular_radial(nn, g) for (nn,), cc in cos_poly.terms())
        total += coeff * weight * ang
    total = sp.expand(sp.gammasimp(total))
    if total.has(sp.gamma) or total.has(sp.pi):
        raise RuntimeError("a term of mixed parity survived: the moment is not rational in d")
    return total


def tables(expr):
    """{(a-term, lam power, b power): coefficient rational in d}."""
    out = {}
    poly = sp.Poly(expr, ai, aj, lam, b)
    for (pi_, pj, pl, pb), coeff in poly.terms():
        if pi_ > 1 or pj > 1:
            raise RuntimeError("the moments must be bilinear in (a_i, a_j)")
        term = {(0, 0): 0, (1, 0): 1, (0, 1): 2, (1, 1): 3}[(pi_, pj)]
        out[(term, pl, pb)] = sp.factor(sp.together(coeff))
    return out


def render(tabs) -> str:
    lines = [
        '"""First-Sonine collision moments (generated by tools/derive_sonine.py: do not edit).',
        "",
        "J_ij[psi] = chi_ij sigma_ij^(d-1) n_i n_j B_d theta_ij^(k/2) P_psi(lam, b, a_i, a_j; d),",
        "B_d = pi^((d-1)/2)/Gamma(d/2), theta_ij = 2 T_i/m_i + 2 T_j/m_j, lam = (2 T_i/m_i)/theta_ij,",
        "b = mu_ji (1 + alpha_ij); k = 3 for psi = v^2, k = 5 for psi = v^4.",
        "P_psi = sum_{t,p,q} C_psi[t, p, q] A_t lam^p b^q with A = (1, a_i, a_j, a_i a_j).",
        '"""',
        "",
        "import numpy as np",
        "",
        "__all__ = [\"coefficients\", \"LAM_DEGREE\", \"B_DEGREE\"]",
        "",
    ]
    deg_l = max(k[1] for t in tabs.values() for k in t)
    deg_b = max(k[2] for t in tabs.values() for k in t)
    lines += [f"LAM_DEGREE = {deg_l}", f"B_DEGREE = {deg_b}", "", "",
              "def coefficients(d):",
              '    """C of shape (2, 4, LAM_DEGREE + 1, B_DEGREE + 1): [0] psi = v^2, [1] psi = v^4."""',
              "    d = float(d)",
              f"    C = np.zeros((2, 4, {deg_l + 1}, {deg_b + 1}))"]
    for which, key in enumerate((2, 4)):
        for (t, p, q), coeff in sorted(tabs[key].items()):
            lines.append(f"    C[{which}, {t}, {p}, {q}] = {sp.pycode(coeff)}")
    lines += ["    return C", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the committed module")
    args = parser.parse_args(argv)
    tabs = {k: tables(moment(k)) for k in (2, 4)}
    text = render(tabs)
    if args.check:
        same = TARGET.exists() and TARGET.read_text() == text
        print("up to date" if same else f"{TARGET} differs from the derivation")
        return 0 if same else 1
    TARGET.write_text(text)
    print(f"wrote {TARGET}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
