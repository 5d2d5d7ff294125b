"""Derive the exact Sonine collision moments and write
``src/granmix/theory/_sonine_moments.py``, the one table both Sonine closures read.

Run ``python tools/derive_sonine.py`` (needs sympy: ``pip install -e ".[derive]"``;
a few minutes).  ``--check`` compares the result with the committed module instead
of writing it.

The ansatz, species i with thermal speed^2 theta_i = 2 T_i/m_i, x = v^2/theta_i:

    f_i(v) = n_i (pi theta_i)^(-d/2) exp(-x) [1 + a2_i S2(x) + a3_i S3(x)],
    S2(x) = x^2/2 - (d+2) x/2 + d(d+2)/8,
    S3(x) = -x^3/6 + (d+4) x^2/4 - (d+2)(d+4) x/8 + d(d+2)(d+4)/48,

the Laguerre polynomials L_p^(d/2 - 1), so that <x^2> fixes a2 and <x^3> then fixes a3:
<x^3>/<x^3>_Maxwell = 1 + 3 a2 - a3.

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
   degree k in the velocities, k = 3 for psi = v^2, 5 for v^4, 7 for v^6),
   V = r U with r^2 = lam (1 - lam) and U of variance 1/2 per component.
3. Coordinates: e1 along g, e2 along the part of sigma normal to g, so
   sigma = cos(t) e1 + sin(t) e2;  U = U1 e1 + U2 e2 + (rest, |rest|^2 = R2).
   The Gaussian moments <U1^(2k)> = (2k-1)!!/2^k, <R2^k> = prod_{m<k} (d - 2 + 2m)/2
   are polynomials in d (odd moments vanish).
4. Angular integral over the hemisphere sigma.g > 0:
   int dsigma cos(t)^n = pi^((d-1)/2) Gamma((n+1)/2) / Gamma((n+d)/2),
   after sin(t)^2 = 1 - cos(t)^2.  Radial moment of |g| = G:
   <G^k> = Gamma((d+k)/2)/Gamma(d/2).

The result is J_ij[psi] = chi_ij sigma_ij^(d-1) n_i n_j B_d theta_ij^(k/2) P_psi(lam, b; d),
B_d = pi^((d-1)/2)/Gamma(d/2), P_psi = sum_t A_t P_psi,t over the terms
A = (1, a2_i, a2_j, a2_i a2_j, a3_i, a3_j), each P_psi,t a polynomial in lam and b whose
coefficients are rational in d.  The first-Sonine closures read psi = v^2, v^4 and the
first four terms (``"sonine-full"`` the product a2_i a2_j too); ``"sonine-a3"`` reads
psi = v^2, v^4, v^6 and the terms linear in the coefficients.

The integrand is expanded as a sympy Poly over the rationals, with d, lam and b among its
generators, and its monomials grouped by (power of cos, power of |g|) before the one
angular-radial integral per group, which is what keeps the derivation fast.  Groups
with an even power of cos would carry a factor sqrt(pi): the script checks that their
coefficients vanish, so the result is rational in d.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from collections import defaultdict

import sympy as sp

ROOT = pathlib.Path(__file__).resolve().parents[1]
TARGET = ROOT / "src" / "granmix" / "theory" / "_sonine_moments.py"

d, lam, b = sp.symbols("d lam b")
U1, U2, R2, G, c, st, r = sp.symbols("U1 U2 R2 G c st r")
GENS = (U1, U2, R2, G, c, st, r, lam, b, d)
#: the terms of P: (factor of species i, factor of species j) by Sonine order, and
#: their names in the generated module
TERMS = ((0, 0), (2, 0), (0, 2), (2, 2), (3, 0), (0, 3))
TERM_NAMES = ("1", "a2_i", "a2_j", "a2_i a2_j", "a3_i", "a3_j")
PSI_ORDERS = (2, 4, 6)


def sonine(p, x):
    """S_p(x) = L_p^(d/2 - 1)(x), p = 0, 2, 3."""
    if p == 0:
        return sp.Integer(1)
    if p == 2:
        return x**2 / 2 - (d + 2) * x / 2 + d * (d + 2) / 8
    return (-x**3 / 6 + (d + 4) * x**2 / 4 - (d + 2) * (d + 4) * x / 8
            + d * (d + 2) * (d + 4) / 48)


def _poly(expr):
    return sp.Poly(expr, *GENS, domain="QQ")


def gauss_u(p):
    """<U1^p> for variance 1/2."""
    if p % 2:
        return sp.Integer(0)
    return sp.factorial2(p - 1) / sp.Integer(2) ** (p // 2) if p else sp.Integer(1)


def gauss_rest(k):
    """<R2^k>, R2 the squared norm of d - 2 components of variance 1/2 (a polynomial in d)."""
    out = sp.Integer(1)
    for m in range(k):
        out *= (d - 2 + 2 * m) / sp.Integer(2)
    return out


def angular_radial(n, k):
    """int_{hemisphere} cos^n dsigma <|g|^k> / B_d for n odd, n - k even: rational in d."""
    ratio = sp.Integer(1)  # Gamma((d+k)/2)/Gamma((d+n)/2)
    if k >= n:
        for m in range((k - n) // 2):
            ratio *= (d + n) / 2 + m
    else:
        for m in range((n - k) // 2):
            ratio /= (d + k) / 2 + m
    return sp.factorial((n - 1) // 2) * ratio


def moment(psi_order, term):
    """P_psi,t(lam, b; d) for psi = v^psi_order and one term t = (p_i, p_j) of TERMS."""
    usq = U1**2 + U2**2 + R2
    v1e1 = r * U1 + lam * G
    v1sq = r**2 * usq + 2 * r * lam * G * U1 + lam**2 * G**2
    x1 = (1 - lam) * usq + 2 * r * G * U1 + lam * G**2
    x2 = lam * usq - 2 * r * G * U1 + (1 - lam) * G**2
    s = G * c
    delta = _poly(-2 * b * s * (c * v1e1 + st * r * U2) + b**2 * s**2)
    w = _poly(v1sq)
    k = psi_order // 2
    # (w + delta)^k - w^k = delta * sum_{m<k} C(k, m+1) w^(k-1-m) delta^m
    dpsi = _poly(0)
    for m in range(k):
        dpsi += sp.binomial(k, m + 1) * w ** (k - 1 - m) * delta ** m
    dpsi *= delta
    integrand = _poly(s) * dpsi * _poly(sonine(term[0], x1)) * _poly(sonine(term[1], x2))
    groups = defaultdict(lambda: sp.Integer(0))
    weights = {}
    for (p1, p2, kk, g, n, m, e, pl, pb, pd), coeff in integrand.terms():
        if p1 % 2 or p2 % 2 or m % 2 or e % 2:
            continue
        key = (p1, p2, kk, e)
        if key not in weights:
            weights[key] = (gauss_u(p1) * gauss_u(p2) * gauss_rest(kk)
                            * (lam * (1 - lam)) ** (e // 2))
        mono = coeff * lam**pl * b**pb * d**pd * weights[key]
        for j in range(m // 2 + 1):  # st^m = (1 - c^2)^(m/2)
            groups[(n + 2 * j, g)] += sp.binomial(m // 2, j) * (-1) ** j * mono
    total = sp.Integer(0)
    for (n, g), coeff in groups.items():
        coeff = sp.expand(coeff)
        if n % 2 == 0 or (n - g) % 2:
            if coeff != 0:
                raise RuntimeError("a term with a factor sqrt(pi) survived")
            continue
        total += coeff * angular_radial(n, g)
    return sp.Poly(sp.together(sp.expand(total)), lam, b)


def tables():
    """{(moment index, term index, lam power, b power): coefficient rational in d}."""
    out = {}
    for which, psi in enumerate(PSI_ORDERS):
        for t, term in enumerate(TERMS):
            num, den = sp.fraction(sp.together(moment(psi, term).as_expr()))
            poly = sp.Poly(sp.expand(num), lam, b)
            for (pl, pb), coeff in poly.terms():
                out[(which, t, pl, pb)] = sp.factor(coeff / den)
    return out


def render(tabs) -> str:
    deg_l = max(k[2] for k in tabs)
    deg_b = max(k[3] for k in tabs)
    names = ", ".join(f'"{n}"' for n in TERM_NAMES)
    lines = [
        '"""Sonine collision moments (generated by tools/derive_sonine.py: do not edit).',
        "",
        "J_ij[psi] = chi_ij sigma_ij^(d-1) n_i n_j B_d theta_ij^(k/2) P_psi(lam, b; d),",
        "B_d = pi^((d-1)/2)/Gamma(d/2), theta_ij = 2 T_i/m_i + 2 T_j/m_j, lam = (2 T_i/m_i)/theta_ij,",
        "b = mu_ji (1 + alpha_ij); k = 3, 5, 7 for psi = v^2, v^4, v^6.",
        "P_psi = sum_{t,p,q} C[psi, t, p, q] A_t lam^p b^q over the terms A_t of TERMS.",
        '"""',
        "",
        "import numpy as np",
        "",
        '__all__ = ["coefficients", "table", "MOMENTS", "TERMS", "LAM_DEGREE", "B_DEGREE"]',
        "",
        "#: psi = v^k for these k",
        f"MOMENTS = {PSI_ORDERS!r}",
        "#: the terms A_t of P_psi",
        f"TERMS = ({names})",
        f"LAM_DEGREE = {deg_l}",
        f"B_DEGREE = {deg_b}",
        "",
        "",
        "def coefficients(d):",
        '    """C of shape (len(MOMENTS), len(TERMS), LAM_DEGREE + 1, B_DEGREE + 1)."""',
        "    d = float(d)",
        f"    C = np.zeros(({len(PSI_ORDERS)}, {len(TERMS)}, {deg_l + 1}, {deg_b + 1}))",
    ]
    for key, coeff in sorted(tabs.items()):
        if coeff != 0:
            lines.append(f"    C[{key[0]}, {key[1]}, {key[2]}, {key[3]}] = {sp.pycode(coeff)}")
    lines += [
        "    return C",
        "",
        "",
        "def table(d, moments, terms):",
        '    """The coefficients of the moments psi = v^k, k in ``moments``, and of the',
        "    terms named in ``terms``, cut to the highest powers of lam and b they use:",
        '    a C-contiguous array of shape (len(moments), len(terms), p, q)."""',
        "    c = coefficients(d)[[MOMENTS.index(k) for k in moments]]",
        "    c = c[:, [TERMS.index(t) for t in terms]]",
        "    used = np.nonzero(c)",
        "    return np.ascontiguousarray(c[:, :, :used[2].max() + 1, :used[3].max() + 1])",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the committed module")
    args = parser.parse_args(argv)
    text = render(tables())
    if args.check:
        same = TARGET.exists() and TARGET.read_text() == text
        print("up to date" if same else f"{TARGET} differs from the derivation")
        return 0 if same else 1
    TARGET.write_text(text)
    print(f"wrote {TARGET}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
