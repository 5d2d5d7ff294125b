"""Numba kernels of the DSMC engine (compiled code cached on disk).

Everything random comes from one xoshiro256** generator whose 256-bit state
lives in a ``uint64[4]`` array owned by the simulation state: the kernels load
it into registers, advance it, and store it back, so that a run is a pure
function of its state arrays (the basis of bit-for-bit checkpoint/resume).

Layout: velocities ``v[(N, d)]`` sorted by species, species ``s`` occupying
rows ``start[s]:start[s+1]``, within a species by speed class (class starts
in ``layout``, part of the state); no per-particle species label.

Modes (``RunParams.mode``): MODE_NONE (no heating), MODE_WHITE_NOISE,
MODE_FREE_COOLING (rescaling to a fixed mixture temperature), MODE_BATH
(elastic bath).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.core.extending import intrinsic

__all__ = ["RunParams", "Workspace", "make_workspace", "seed_state", "ZIG_X", "ZIG_R", "normals", "uniforms", "run_steps",
           "collide_once", "sample_normal_direction", "three_point", "KICK_UNIT", "MODE_NONE",
           "MODE_WHITE_NOISE", "MODE_FREE_COOLING", "MODE_BATH", "KICK_THREE_POINT",
           "KICK_GAUSSIAN"]

MODE_NONE, MODE_WHITE_NOISE, MODE_FREE_COOLING, MODE_BATH = 0, 1, 2, 3
KICK_THREE_POINT, KICK_GAUSSIAN = 0, 1


class RunParams(NamedTuple):
    """The constant parameters of a replica's run (one numba type for every run:
    build it with Python floats and ints)."""

    step: float        #: collisions per particle per step
    noise: float         #: white-noise strength xi0^2
    t_target: float    #: free cooling: the mixture temperature rescaled to
    t_bath: float      #: elastic bath: the bath's temperature
    hist_width: float  #: histogram half-width, in units of v0
    mode: int          #: MODE_NONE, MODE_WHITE_NOISE, MODE_FREE_COOLING or MODE_BATH
    bath: int          #: the bath species (-1: none)
    hist_every: int    #: steps between histogram snapshots
    hist_from: int     #: the first step (global) of the histograms (the burn-in's end)
    kick: int          #: white-noise kicks: KICK_THREE_POINT or KICK_GAUSSIAN

_U0 = np.uint64(0)
_U16 = np.uint64(16)
_M16 = np.uint64(0xFFFF)
_U1 = np.uint64(1)
_U7 = np.uint64(7)
_U9 = np.uint64(9)
_U5 = np.uint64(5)
_U11 = np.uint64(11)
_U17 = np.uint64(17)
_U45 = np.uint64(45)
_U57 = np.uint64(57)
_U19 = np.uint64(19)
_U127 = np.uint64(127)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53
_U32 = np.uint64(32)
_M32 = np.uint64(0xFFFFFFFF)
_TO_UNIT32 = 1.0 / 4294967296.0  # 2^-32
_TO_UNIT25 = 2.0 / 33554432.0  # 2 x 2^-25
_U39 = np.uint64(39)
_TO_UNIT31 = 2.0 / 4294967296.0  # 2 x 2^-32
#: three-point kicks: -1, 0, +1 (times sqrt(3) sigma) with probabilities
#: 1/6, 2/3, 1/6, from a 21-bit field h of a draw (three per 64-bit draw):
#: h < _KICK_LO gives -1, h >= _KICK_HI gives +1
_M21 = np.uint64((1 << 21) - 1)
_U21 = np.uint64(21)
_KICK_LO = np.uint64(349525)  # round(2^21 / 6): P(-1) = P(+1) = 349525 / 2^21
_KICK_HI = np.uint64((1 << 21) - 349525)
#: the kick's unit: variance exactly sigma^2, fourth moment 3 sigma^4 (1 + 1.9e-6)
KICK_UNIT = math.sqrt(float(1 << 21) / (2.0 * 349525))


@njit(cache=True, inline="always")
def three_point(h):
    """-1.0, 0.0 or +1.0 from the 21-bit field ``h`` (branch-free)."""
    return float(np.int64(h >= _KICK_HI) - np.int64(h < _KICK_LO))


#: main-stream candidates are drawn in halves of a ring of 2 HALF (a power of 2)
HALF = 32
_UHALF = np.uint64(HALF)
_UHALF1 = np.uint64(HALF - 1)
_URING = np.uint64(2 * HALF)
_URING1 = np.uint64(2 * HALF - 1)


def _prefetch_codegen(context, builder, signature, args):
    """Code of a prefetch of ``arr[inds...]`` (args: the array, then one index per axis)."""
    aty = signature.args[0]
    ary = context.make_array(aty)(context, builder, args[0])
    inds = [context.cast(builder, a, t, types.intp)
            for a, t in zip(args[1:], signature.args[1:])]
    ptr = cgutils.get_item_pointer2(
        context, builder, data=ary.data, shape=cgutils.unpack_tuple(builder, ary.shape),
        strides=cgutils.unpack_tuple(builder, ary.strides), layout=aty.layout, inds=inds,
        wraparound=False, boundscheck=False)
    i8p = ir.IntType(8).as_pointer()
    i32 = ir.IntType(32)
    fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
    fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
    builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3),
                      ir.Constant(i32, 1)])
    return context.get_dummy_value()


@intrinsic
def _prefetch(typingctx, arr, row, col):
    """Hint the CPU to fetch ``arr[row, col]`` into the cache (no fault, no effect
    on results; an index out of range is harmless)."""
    return types.void(arr, row, col), _prefetch_codegen


@intrinsic
def _prefetch1(typingctx, arr, i):
    """The same for ``arr[i]`` of a one-dimensional array."""
    return types.void(arr, i), _prefetch_codegen


# ----------------------------------------------------------------- RNG
@njit(cache=True, inline="always")
def _next(s0, s1, s2, s3):
    """xoshiro256**: returns (output, new state)."""
    x = s1 * _U5
    r = ((x << _U7) | (x >> _U57)) * _U9
    t = s1 << _U17
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << _U45) | (s3 >> _U19)
    return r, s0, s1, s2, s3


@njit(cache=True, inline="always")
def _unit(r):
    """Uniform double in [0, 1) from the top 53 bits."""
    return float(r >> _U11) * _TO_UNIT


def seed_state(seed_words) -> np.ndarray:
    """RNG state from 4 nonzero 64-bit words (e.g. SeedSequence.generate_state(4, uint64))."""
    st = np.asarray(seed_words, dtype=np.uint64).copy()
    if st.shape != (4,) or not np.any(st):
        raise ValueError("rng state needs 4 words, not all zero")
    return st


def _zig_tables(n=128, r=3.442619855899, v=9.91256303526217e-3):
    x = np.zeros(n + 1)
    f = math.exp(-0.5 * r * r)
    x[0] = v / f
    x[1] = r
    for i in range(2, n):
        x[i] = math.sqrt(-2.0 * math.log(v / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    x[n] = 0.0
    ratio = x[1:] / x[:-1]
    return x, ratio


#: ziggurat tables (128 layers) for standard normal variates
ZIG_X, ZIG_R = _zig_tables()
_ZIG_RIGHT = 3.442619855899


@njit(cache=True)
def _normal_slow(r, s0, s1, s2, s3, zx, zr):
    """Ziggurat rejection branches (about 1.2 % of draws), from draw ``r``."""
    while True:
        u = 2.0 * _unit(r) - 1.0
        i = np.int64(r & _U127)
        if abs(u) < zr[i]:
            return u * zx[i], s0, s1, s2, s3
        if i == 0:
            # tail beyond x_1 = R (Marsaglia's exponential method)
            while True:
                r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                a = math.log(1.0 - _unit(r)) / _ZIG_RIGHT
                r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                b = math.log(1.0 - _unit(r))
                if -2.0 * b >= a * a:
                    break
            if u < 0.0:
                return a - _ZIG_RIGHT, s0, s1, s2, s3
            return _ZIG_RIGHT - a, s0, s1, s2, s3
        x = u * zx[i]
        f0 = math.exp(-0.5 * (zx[i] * zx[i] - x * x))
        f1 = math.exp(-0.5 * (zx[i + 1] * zx[i + 1] - x * x))
        r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
        if f1 + _unit(r) * (f0 - f1) < 1.0:
            return x, s0, s1, s2, s3
        r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)


@njit(cache=True, inline="always")
def _ziggurat(u, li, r, s0, s1, s2, s3, zx, zr):
    """The ziggurat's one fast path: u zx[li] when |u| < zr[li] (u in (-1, 1) the
    abscissa, li the layer); else the slow branches from the 64-bit word ``r``
    that carries the same layer (low 7 bits) and abscissa (top bits).  Inlined:
    written out in the loops, a call would cost ~10x the draw."""
    if abs(u) < zr[li]:
        return u * zx[li], s0, s1, s2, s3
    return _normal_slow(r, s0, s1, s2, s3, zx, zr)


@njit(cache=True, inline="always")
def _normal(s0, s1, s2, s3, zx, zr):
    """Standard normal by the ziggurat method (Marsaglia-Tsang layers, Doornik's
    form): one 64-bit draw gives the layer (low 7 bits) and the abscissa (top 53)."""
    r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
    return _ziggurat(2.0 * _unit(r) - 1.0, np.int64(r & _U127), r, s0, s1, s2, s3, zx, zr)


@njit(cache=True)
def normals(rng, n, zx, zr):
    """n standard normals (advances ``rng``); used for tests and initial states."""
    s0, s1, s2, s3 = rng[0], rng[1], rng[2], rng[3]
    out = np.empty(n)
    for k in range(n):
        z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zr)
        out[k] = z
    rng[0], rng[1], rng[2], rng[3] = s0, s1, s2, s3
    return out


@njit(cache=True)
def uniforms(rng, n):
    """n uniforms in [0, 1) (advances ``rng``)."""
    s0, s1, s2, s3 = rng[0], rng[1], rng[2], rng[3]
    out = np.empty(n)
    for k in range(n):
        r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
        out[k] = _unit(r)
    rng[0], rng[1], rng[2], rng[3] = s0, s1, s2, s3
    return out


# ------------------------------------------------------- collision rule
@njit(cache=True, inline="always")
def _delta(g, g2, dim, buf, s0, s1, s2, s3, zx, zr):
    """Write (sigma.g) sigma into ``buf`` for sigma drawn with density
    proportional to (sigma.g) on the hemisphere sigma.g > 0.

    d = 2: sin(theta) is uniform in (-1, 1), so with s = sin(theta),
      (sigma.g) sigma = (1 - s^2) g + s sqrt(1 - s^2) g_perp.
    d = 3: the elastic post-collision relative velocity |g| n is isotropic,
      and (sigma.g) sigma = (g - |g| n)/2 with n uniform on the sphere
      (Marsaglia's disc method, no trigonometry).
    d >= 4: u = sigma.ghat has 1 - u^2 ~ U^(2/(d-1)); the transverse part is a
      projected Gaussian vector.
    """
    if dim == 2:
        r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
        s = 2.0 * _unit(r) - 1.0
        c2 = 1.0 - s * s
        cs = s * math.sqrt(c2)
        buf[0] = c2 * g[0] - cs * g[1]
        buf[1] = c2 * g[1] + cs * g[0]
        return s0, s1, s2, s3
    if dim == 3:
        while True:
            # one draw, a 32-bit half per coordinate of the disc point
            r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
            a = float(r >> _U32) * _TO_UNIT31 - 1.0
            b = float(r & _M32) * _TO_UNIT31 - 1.0
            q = a * a + b * b
            if q < 1.0:
                break
        h = 2.0 * math.sqrt(1.0 - q)
        gn = math.sqrt(g2)
        buf[0] = 0.5 * (g[0] - gn * a * h)
        buf[1] = 0.5 * (g[1] - gn * b * h)
        buf[2] = 0.5 * (g[2] - gn * (1.0 - 2.0 * q))
        return s0, s1, s2, s3
    gn = math.sqrt(g2)
    r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
    w = (1.0 - _unit(r)) ** (2.0 / (dim - 1))
    u = math.sqrt(1.0 - w)
    while True:
        dot = 0.0
        for k in range(dim):
            z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zr)
            buf[k] = z
            dot += z * g[k]
        dot /= gn
        norm2 = 0.0
        for k in range(dim):
            buf[k] -= dot * g[k] / gn
            norm2 += buf[k] * buf[k]
        if norm2 > 1e-300:
            break
    tn = math.sqrt(w / norm2)
    for k in range(dim):
        sig = u * g[k] / gn + tn * buf[k]
        buf[k] = u * gn * sig
    return s0, s1, s2, s3


@njit(cache=True)
def collide_once(vp, vq, ap, aq, rng, zx, zr):
    """One collision of two velocities (test helper): returns (vp', vq', delta)
    with delta = (sigma.g) sigma, vp' = vp - ap delta, vq' = vq + aq delta."""
    dim = vp.shape[0]
    g = vp - vq
    g2 = 0.0
    for k in range(dim):
        g2 += g[k] * g[k]
    buf = np.empty(dim)
    s0, s1, s2, s3 = rng[0], rng[1], rng[2], rng[3]
    s0, s1, s2, s3 = _delta(g, g2, dim, buf, s0, s1, s2, s3, zx, zr)
    rng[0], rng[1], rng[2], rng[3] = s0, s1, s2, s3
    return vp - ap * buf, vq + aq * buf, buf


@njit(cache=True)
def sample_normal_direction(g, n, rng, zx, zr):
    """n draws of sigma.ghat for relative velocity g (test helper)."""
    dim = g.shape[0]
    g2 = 0.0
    for k in range(dim):
        g2 += g[k] * g[k]
    gn = math.sqrt(g2)
    buf = np.empty(dim)
    out = np.empty(n)
    s0, s1, s2, s3 = rng[0], rng[1], rng[2], rng[3]
    for m in range(n):
        s0, s1, s2, s3 = _delta(g, g2, dim, buf, s0, s1, s2, s3, zx, zr)
        # delta = (sigma.g) sigma  =>  delta.g = (sigma.g)^2
        dg = 0.0
        for k in range(dim):
            dg += buf[k] * g[k]
        out[m] = math.sqrt(max(dg, 0.0)) / gn
    rng[0], rng[1], rng[2], rng[3] = s0, s1, s2, s3
    return out


# --------------------------------------------------------- the run loop
class Workspace(NamedTuple):
    """The run loop's work arrays, allocated once per replica (make_workspace);
    none carries state from one call to the next (the hot marks are all 0 at
    every step boundary, ``ent_cum[0]`` stays 0, the rest is written before it
    is read)."""

    edge2: np.ndarray
    cls_b: np.ndarray
    cls_start: np.ndarray
    cls_n: np.ndarray
    cfill: np.ndarray
    cls_of: np.ndarray
    g: np.ndarray
    buf: np.ndarray
    com: np.ndarray
    mom: np.ndarray
    e2: np.ndarray
    e4: np.ndarray
    e2b: np.ndarray
    e4b: np.ndarray
    e2k: np.ndarray
    xsum: np.ndarray
    hscale: np.ndarray
    e2i: np.ndarray
    ncount: np.ndarray
    inv_n: np.ndarray
    inv_n1: np.ndarray
    ent_cum: np.ndarray
    ent_lo: np.ndarray
    ent_n: np.ndarray
    ent_u0: np.ndarray
    ent_nu: np.ndarray
    ent_same: np.ndarray
    ent_k: np.ndarray
    ent_m: np.ndarray
    ent_first: np.ndarray
    ent_bw: np.ndarray
    ent_us: np.ndarray
    ent_ub: np.ndarray
    slot_e: np.ndarray
    slot_a: np.ndarray
    slot_t: np.ndarray
    al_small: np.ndarray
    al_large: np.ndarray
    ring_p: np.ndarray
    ring_q: np.ndarray
    ring_b: np.ndarray
    ring_kmm: np.ndarray
    hot: np.ndarray
    hot_list: np.ndarray
    hot_n: np.ndarray
    hot_b: np.ndarray
    hot_cum: np.ndarray
    xs: np.ndarray
    tcum1: np.ndarray


def make_workspace(n_rows: int, ns: int, npair: int, nk: int, dim: int) -> Workspace:
    """The work arrays of ``run_steps`` for ``n_rows`` particles of ``ns`` species,
    ``npair`` pair types, ``nk`` speed classes in dimension ``dim``."""
    n_max = 2 * npair * nk
    edge2 = np.empty((ns, max(nk - 1, 1)))
    cls_b = np.empty((ns, nk))
    cls_start = np.empty((ns, nk + 1), dtype=np.int64)
    cls_n = np.empty((ns, nk), dtype=np.int64)
    cfill = np.empty(nk, dtype=np.int64)
    cls_of = np.empty(n_rows, dtype=np.int8)
    g = np.empty(dim)
    buf = np.empty(dim)
    com = np.zeros(dim)
    mom = np.zeros(dim)
    e2 = np.empty(ns)
    e4 = np.empty(ns)
    e2b = np.empty(ns)
    e4b = np.empty(ns)
    e2k = np.empty(ns)
    xsum = np.empty((ns, dim))
    hscale = np.zeros(ns)
    e2i = np.empty(ns)
    ncount = np.empty(ns)
    inv_n = np.empty(ns)
    inv_n1 = np.empty(ns)
    ent_cum = np.zeros(n_max + 1)
    ent_lo = np.empty(n_max, dtype=np.uint64)
    ent_n = np.empty(n_max, dtype=np.uint64)
    ent_u0 = np.empty(n_max, dtype=np.uint64)
    ent_nu = np.empty(n_max, dtype=np.uint64)
    ent_same = np.empty(n_max, dtype=np.uint64)
    ent_k = np.empty(n_max, dtype=np.uint64)
    ent_m = np.empty(n_max, dtype=np.uint64)
    ent_first = np.empty(n_max, dtype=np.uint64)
    ent_bw = np.empty(n_max)
    ent_us = np.empty(n_max, dtype=np.uint64)
    ent_ub = np.empty((n_max, max(nk - 1, 1)), dtype=np.uint64)
    slot_e = np.empty(n_max, dtype=np.uint64)
    slot_a = np.empty(n_max, dtype=np.uint64)
    slot_t = np.empty(n_max, dtype=np.uint64)
    al_small = np.empty(n_max, dtype=np.int64)
    al_large = np.empty(n_max, dtype=np.int64)
    ring_p = np.empty(2 * HALF, dtype=np.uint64)
    ring_q = np.empty(2 * HALF, dtype=np.uint64)
    ring_b = np.empty(2 * HALF)
    ring_kmm = np.empty(2 * HALF, dtype=np.uint64)
    hot = np.zeros(n_rows, dtype=np.uint8)
    hot_list = np.empty(n_rows, dtype=np.uint32)
    hot_n = np.zeros((ns, nk), dtype=np.int64)
    hot_b = np.zeros((ns, nk))
    hot_cum = np.zeros((ns, nk))
    xs = np.zeros(ns)
    tcum1 = np.zeros(npair + 1)
    return Workspace(**{name: value for name, value in locals().items()
                        if name in Workspace._fields})


@njit(cache=True)
def _type_rates(pi, pj, pk, ncount, weight, tcum):
    """Cumulative rates of the pair types, R_k = pk W_k with
    W_k = N_j B_i + N_i B_j (i != j) or (N_i - 1) B_i, B_s = weight[s] the
    species' summed bound weights (the overflow stream: its hot excesses), in
    tcum[1:] (tcum[0] = 0); returns the total."""
    tot = 0.0
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        if i == j:
            w = (ncount[i] - 1.0) * weight[i]
        else:
            w = ncount[j] * weight[i] + ncount[i] * weight[j]
        tot += pk[k] * w
        tcum[k + 1] = tot
    return tot


@njit(cache=True)
def _alias_table(cum, n, slot_e, slot_a, slot_t, small, large):
    """Walker's alias table (Vose's construction) of the entries e < n with
    weights cum[e + 1] - cum[e] > 0: slot k of the returned count K is drawn
    uniformly, then entry slot_e[k] if a uniform 32-bit integer is below
    slot_t[k], else slot_a[k].  Entries of zero weight are left out."""
    kk = 0
    tot = cum[n]
    for e in range(n):
        if cum[e + 1] > cum[e]:
            slot_e[kk] = e
            kk += 1
    if kk == 0:
        return 0
    scale = kk / tot
    ns_ = 0
    nl_ = 0
    work = np.empty(kk)
    for k in range(kk):
        e = slot_e[k]
        work[k] = (cum[e + 1] - cum[e]) * scale
        slot_a[k] = e
        if work[k] < 1.0:
            small[ns_] = k
            ns_ += 1
        else:
            large[nl_] = k
            nl_ += 1
    prob = np.ones(kk)
    while ns_ > 0 and nl_ > 0:
        ns_ -= 1
        s = small[ns_]
        g = large[nl_ - 1]
        prob[s] = work[s]
        slot_a[s] = slot_e[g]
        work[g] = (work[g] + work[s]) - 1.0
        if work[g] < 1.0:
            nl_ -= 1
            small[ns_] = g
            ns_ += 1
    # the rest (within rounding of 1) keep their own entry
    for k in range(kk):
        slot_t[k] = np.uint64(min(prob[k], 1.0) * 4294967296.0) if prob[k] < 1.0 \
            else np.uint64(4294967296)
    return kk


@njit(cache=True)
def _class_edges(s, mass, tref, cedges, edge2):
    """Squared speed-class edges of species s: cedges * v0, v0 = sqrt(2 tref/m)."""
    v02 = 2.0 * tref[s] / mass[s]
    for m in range(cedges.shape[0]):
        edge2[s, m] = cedges[m] * cedges[m] * v02


@njit(cache=True, inline="always")
def _speed_class(w, edge2, s, nk):
    """The speed class of squared speed w in species s: how many of its nk - 1
    squared class edges lie below w."""
    m = 0
    for mm in range(nk - 1):
        m += w > edge2[s, mm]
    return m


@njit(cache=True)
def _classify(src, start, mass, com, scale, tref, cedges, edge2, cls_n, cls_of, e2, dtag):
    """Speed class of every row of x = (src - com) * scale (edges cedges * v0,
    v0 from ``tref``) in cls_of, class sizes per species in cls_n, sum |x|^2
    per species in e2."""
    dim = len(dtag)
    nk = cls_n.shape[1]
    for s in range(start.shape[0] - 1):
        _class_edges(s, mass, tref, cedges, edge2)
        for m in range(nk):
            cls_n[s, m] = 0
        a2 = 0.0
        for p in range(np.uint64(start[s]), np.uint64(start[s + 1])):
            w = 0.0
            for c in range(dim):
                x = (src[p, c] - com[c]) * scale
                w += x * x
            a2 += w
            m = _speed_class(w, edge2, s, nk)
            cls_n[s, m] += 1
            cls_of[p] = m
        e2[s] = a2


@njit(cache=True, inline="always")
def _scatter_rows(src, dst, s, p0, p1, com, scale, cls_of, cls_b, cfill, f0, f1, f2, hist, hs,
                  half, nbins, binned, dtag):
    """The counting sort of rows p0:p1 (species s) for _scatter, from the fill
    pointers f0, f1, f2 of the first three classes (cfill for the others):
    returns sum |x|^2, sum |x|^4 and the first three classes' maxima of |x|^2
    (cls_b for the others).  ``binned`` is a constant at each call (inlined)."""
    dim = len(dtag)
    a2 = 0.0
    a4 = 0.0
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    for p in range(p0, p1):
        m = cls_of[p]
        if m == 0:
            q = f0
            f0 += _U1
        elif m == 1:
            q = f1
            f1 += _U1
        elif m == 2:
            q = f2
            f2 += _U1
        else:
            q = np.uint64(cfill[m])
            cfill[m] = q + _U1
        w = 0.0
        for c in range(dim):
            x = (src[p, c] - com[c]) * scale
            dst[q, c] = x
            w += x * x
            if binned:
                # (math.floor gives an int already: no int() call per component)
                bi = math.floor(x * hs) + half
                if 0 <= bi < nbins:
                    hist[s, bi] += 1.0
        a2 += w
        a4 += w * w
        # (comparisons, not max(): numba calls its max() out of line)
        if m == 0:
            if w > b0:
                b0 = w
        elif m == 1:
            if w > b1:
                b1 = w
        elif m == 2:
            if w > b2:
                b2 = w
        elif w > cls_b[s, m]:
            cls_b[s, m] = w
    return a2, a4, b0, b1, b2


@njit(cache=True)
def _scatter(src, dst, start, com, scale, cls_n, cls_of, cls_start, cls_b, cfill, e2, e4,
             hist, hscale, binned, dtag):
    """Write x = (src - com) * scale to ``dst`` sorted by class within each species
    (stable counting sort on cls_of), with the class starts, the exact class
    bounds (max |x| of the members) and the moments sum |x|^2, sum |x|^4.
    If ``binned``, every component x of species s also counts in
    hist[s, floor(x hscale[s]) + B/2] (B bins; those outside are dropped)."""
    nk = cls_n.shape[1]
    nbins = hist.shape[1]
    half = nbins // 2
    for s in range(start.shape[0] - 1):
        hs = hscale[s]
        pos = start[s]
        for m in range(nk):
            cls_start[s, m] = pos
            cfill[m] = pos
            pos += cls_n[s, m]
            cls_b[s, m] = 0.0
        cls_start[s, nk] = pos
        # fill pointers and maxima of the first three classes in registers (the
        # rows come in runs of one class: the branches are well predicted)
        f0 = np.uint64(cfill[0])
        f1 = np.uint64(cfill[1]) if nk > 1 else _U0
        f2 = np.uint64(cfill[2]) if nk > 2 else _U0
        # one loop with the histogram and one without (a constant argument)
        if binned:
            a2, a4, b0, b1, b2 = _scatter_rows(
                src, dst, s, np.uint64(start[s]), np.uint64(start[s + 1]), com, scale, cls_of,
                cls_b, cfill, f0, f1, f2, hist, hs, half, nbins, True, dtag)
        else:
            a2, a4, b0, b1, b2 = _scatter_rows(
                src, dst, s, np.uint64(start[s]), np.uint64(start[s + 1]), com, scale, cls_of,
                cls_b, cfill, f0, f1, f2, hist, hs, half, nbins, False, dtag)
        e2[s] = a2
        e4[s] = a4
        for m in range(min(nk, 3)):
            cls_b[s, m] = b0 if m == 0 else (b1 if m == 1 else b2)
        for m in range(nk):
            cls_b[s, m] = math.sqrt(cls_b[s, m])


@njit(cache=True)
def _layout_bounds(v, start, layout, cls_start, cls_b, dtag):
    """Class starts from a saved ``layout`` and their exact bounds from the rows."""
    dim = len(dtag)
    nk = cls_b.shape[1]
    for s in range(start.shape[0] - 1):
        for m in range(nk + 1):
            cls_start[s, m] = layout[s, m]
        for m in range(nk):
            b = 0.0
            for p in range(np.uint64(cls_start[s, m]), np.uint64(cls_start[s, m + 1])):
                w = 0.0
                for c in range(dim):
                    w += v[p, c] * v[p, c]
                if w > b:
                    b = w
            cls_b[s, m] = math.sqrt(b)


@njit(cache=True)
def _overflow_candidate(x, start, pi, pj, ipk, ncount, inv_n, inv_n1, cls_b, cls_start, tcum1,
                        xs, hot_cum, hot_n, hot_list, s0, s1, s2, s3):
    """The overflow stream's candidate at x in [0, rate1): the pair type from
    the type rates tcum1, the hot side's species and class from its hot excess
    (hot_cum), a hot row of that class and a uniform partner (one draw); returns
    (found, p, q, packed type and classes, bound b_p + b_q of the classes, RNG
    state); not found (no draw) only when rounding lands on an empty class.
    Not inlined: docs/dsmc.md, "The run loop in phases"."""
    npair = pi.shape[0]
    nk = cls_b.shape[1]
    k = _U0
    for kk in range(1, npair):
        k += np.uint64(x >= tcum1[np.uint64(kk)])
    i = np.uint64(pi[k])
    j = np.uint64(pj[k])
    x = (x - tcum1[k]) * ipk[k]
    same = i == j
    bij = ncount[j] * xs[i]
    first = same | (x < bij)
    ws = i if first else j
    us = j if first else i
    y = (x if first else x - bij) * (inv_n1[i] if same else inv_n[us])
    m = _U0
    for mm in range(nk - 1):
        m += np.uint64(y >= hot_cum[ws, np.uint64(mm)])
    n_h = np.uint64(hot_n[ws, m])
    if n_h == _U0:
        return False, _U0, _U0, _U0, 0.0, s0, s1, s2, s3
    wo, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
    pw = np.uint64(hot_list[np.uint64(cls_start[ws, m]) + (((wo >> _U32) * n_h) >> _U32)])
    sm = np.uint64(same)
    u0 = np.uint64(start[us])
    pu = u0 + (((wo & _M32) * (np.uint64(start[us + _U1]) - u0 - sm)) >> _U32)
    pu += sm & np.uint64(pu >= pw)
    mu = _U0
    for mm in range(1, nk):
        mu += np.uint64(pu >= np.uint64(cls_start[us, np.uint64(mm)]))
    mp = m if first else mu
    mq = mu if first else m
    kmm = (k << _U32) | (mp << _U16) | mq
    return (True, pw if first else pu, pu if first else pw, kmm, cls_b[i, mp] + cls_b[j, mq],
            s0, s1, s2, s3)


@njit(cache=True)
def _mark_hot(sp, pos, w, kf, hp, cls_b, cls_start, hot, hot_list, hot_n, hot_b, hot_cum, xs):
    """Row ``pos`` of species ``sp``, class ``kf`` (hot already: hp), now at
    |v|^2 = w above its bound: it becomes hot (or raises its hot group's bound
    hot_b) and the species' hot excesses (hot_cum, xs) follow.  Called only
    for a row above its bound (the test stays in the loop); not inlined:
    docs/dsmc.md, "The run loop in phases"."""
    if not hp:
        hot[pos] = 1
        hot_list[np.uint64(cls_start[sp, kf]) + np.uint64(hot_n[sp, kf])] = pos
        hot_n[sp, kf] += 1
    if w > hot_b[sp, kf] * hot_b[sp, kf]:
        hot_b[sp, kf] = math.sqrt(w)
    tot = 0.0
    for mm in range(cls_b.shape[1]):
        um = np.uint64(mm)
        tot += hot_n[sp, um] * (hot_b[sp, um] - cls_b[sp, um])
        hot_cum[sp, um] = tot
    xs[sp] = tot


@njit(cache=True, inline="always")
def _collision_phase(cur, start, pi, pj, pk, ipk, ap, aq, counts, work, t, t_end, t_sweep,
                     ncand, rate0, n_slot, average, s0, s1, s2, s3, zx, zr, dtag):
    """Candidates from t to t_end: the main stream from the step's fixed tables
    (drawn in half-rings, rows prefetched), the overflow stream of the hot
    particles, the accepted collisions (counts; white noise: the step integral
    e2i); returns (t, candidates, RNG state)."""
    dim = len(dtag)
    ns = start.shape[0] - 1
    npair = pi.shape[0]
    cls_b, cls_start, g, buf, e2i = work.cls_b, work.cls_start, work.g, work.buf, work.e2i
    nk = cls_b.shape[1]
    ncount, inv_n, inv_n1 = work.ncount, work.inv_n, work.inv_n1
    ent_lo, ent_n, ent_u0, ent_nu = work.ent_lo, work.ent_n, work.ent_u0, work.ent_nu
    ent_same, ent_k, ent_m, ent_first = work.ent_same, work.ent_k, work.ent_m, work.ent_first
    ent_bw, ent_us, ent_ub = work.ent_bw, work.ent_us, work.ent_ub
    slot_e, slot_a, slot_t = work.slot_e, work.slot_a, work.slot_t
    ring_p, ring_q, ring_b, ring_kmm = work.ring_p, work.ring_q, work.ring_b, work.ring_kmm
    hot, hot_list, hot_n, hot_b = work.hot, work.hot_list, work.hot_n, work.hot_b
    hot_cum, xs, tcum1 = work.hot_cum, work.xs, work.tcum1
    for sp in range(ns):
        xs[sp] = 0.0
        for mm in range(nk):
            hot_n[sp, mm] = 0
            hot_b[sp, mm] = cls_b[sp, mm]
            hot_cum[sp, mm] = 0.0
    rate1 = 0.0
    for kk in range(npair + 1):
        tcum1[kk] = 0.0
    rate = rate0
    # white noise: the time integral over the step of sum |v|^2 per
    # species, as (value at the end) dt - sum over the collisions of
    # (change) (time since the sweep); the end value comes from the kick
    # pass, which reads the rows in the same order however the run is cut
    for sp in range(ns):
        e2i[sp] = 0.0
    if rate > 0.0:
        inv = 1.0 / rate
        # ring positions unsigned (no negative-index code on the ring arrays)
        slot = _U0
        fill_from = _U0
        fill_n = _URING
        while True:
            for sl in range(fill_from, fill_from + fill_n):
                # a main-stream candidate from the step's fixed tables: the
                # entry (pair type, side, class) from wc by the alias table,
                # the two rows from wb
                wb, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                wc, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                k_ = ((wc >> _U32) * n_slot) >> _U32
                keep = _U0 - np.uint64((wc & _M32) < slot_t[k_])
                e_ = (slot_e[k_] & keep) | (slot_a[k_] & ~keep)
                # (entries of empty classes have weight 0: never drawn)
                pw_ = ent_lo[e_] + (((wb >> _U32) * ent_n[e_]) >> _U32)
                pu_ = ent_u0[e_] + (((wb & _M32) * ent_nu[e_]) >> _U32)
                pu_ += ent_same[e_] & np.uint64(pu_ >= pw_)
                mu_ = _U0
                for mm in range(nk - 1):
                    mu_ += np.uint64(pu_ >= ent_ub[e_, np.uint64(mm)])
                first_ = ent_first[e_] != _U0
                ring_p[sl] = pw_ if first_ else pu_
                ring_q[sl] = pu_ if first_ else pw_
                # the pair's bound from the fixed tables; type and classes packed
                ring_b[sl] = ent_bw[e_] + cls_b[ent_us[e_], mu_]
                ring_kmm[sl] = (ent_k[e_] << _U32) | ((ent_m[e_] if first_ else mu_) << _U16) \
                    | (mu_ if first_ else ent_m[e_])
                _prefetch(cur, pw_, 0)
                _prefetch(cur, pw_, dim - 1)
                _prefetch(cur, pu_, 0)
                _prefetch(cur, pu_, dim - 1)
            fill_n = _U0
            if t + inv > t_end:
                break
            t += inv
            ncand += 1
            wa, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
            x = float(wa >> _U32) * _TO_UNIT32 * rate
            if x < rate0:
                # main stream (probability rate0 / rate): the ring's next
                p = ring_p[slot]
                q = ring_q[slot]
                bnd = ring_b[slot]
                kmm = ring_kmm[slot]
                slot = (slot + _U1) & _URING1
                if slot & _UHALF1 == _U0:
                    # a half of the ring used up: refilled before the next
                    # candidate, in one go (no branch to mispredict; the rows
                    # are prefetched half a ring ahead)
                    fill_from = (slot + _UHALF) & _URING1
                    fill_n = _UHALF
            else:
                # overflow stream: a hot particle chosen by its excess bound
                ok, p, q, kmm, bnd, s0, s1, s2, s3 = _overflow_candidate(
                    x - rate0, start, pi, pj, ipk, ncount, inv_n, inv_n1, cls_b, cls_start,
                    tcum1, xs, hot_cum, hot_n, hot_list, s0, s1, s2, s3)
                if not ok:
                    continue  # only through rounding
            g2 = 0.0
            for c in range(dim):
                g[c] = cur[p, c] - cur[q, c]
                g2 += g[c] * g[c]
            hp = hot[p] != 0
            hq = hot[q] != 0
            if hp | hq:
                k = kmm >> _U32
                mp = (kmm >> _U16) & _M16
                mq = kmm & _M16
                i = np.uint64(pi[k])
                j = np.uint64(pj[k])
                bnd = (hot_b[i, mp] if hp else cls_b[i, mp]) + (hot_b[j, mq] if hq else cls_b[j, mq])
            y = float(wa & _M32) * _TO_UNIT32 * bnd
            if y * y >= g2:
                continue
            # accepted
            k = kmm >> _U32
            mp = (kmm >> _U16) & _M16
            mq = kmm & _M16
            i = np.uint64(pi[k])
            j = np.uint64(pj[k])
            s0, s1, s2, s3 = _delta(g, g2, dim, buf, s0, s1, s2, s3, zx, zr)
            a = ap[k]
            b = aq[k]
            wp = 0.0
            wq = 0.0
            wpo = 0.0
            wqo = 0.0
            # (the test of b outside the loop over components: its sums then
            # stay in registers)
            if b != 0.0:
                for c in range(dim):
                    x0 = cur[p, c]
                    wpo += x0 * x0
                    x1 = x0 - a * buf[c]
                    cur[p, c] = x1
                    wp += x1 * x1
                    x0 = cur[q, c]
                    wqo += x0 * x0
                    x2 = x0 + b * buf[c]
                    cur[q, c] = x2
                    wq += x2 * x2
            else:
                for c in range(dim):
                    x0 = cur[p, c]
                    wpo += x0 * x0
                    x1 = x0 - a * buf[c]
                    cur[p, c] = x1
                    wp += x1 * x1
            counts[i, j] += 1
            if average:
                since = t - t_sweep
                e2i[i] += (wp - wpo) * since
                e2i[j] += (wq - wqo) * since
            # a particle faster than its bound becomes hot (or raises its
            # hot group's bound); the overflow stream's rates follow
            any_change = False
            for side in range(2):
                if side == 0:
                    sp = i
                    pos = p
                    w = wp
                    kf = mp
                else:
                    if b == 0.0:
                        break
                    sp = j
                    pos = q
                    w = wq
                    kf = mq
                hp = hot[pos] != 0
                cb = hot_b[sp, kf] if hp else cls_b[sp, kf]
                if w > cb * cb:
                    _mark_hot(sp, pos, w, kf, hp, cls_b, cls_start, hot, hot_list, hot_n, hot_b,
                              hot_cum, xs)
                    any_change = True
            if any_change:
                rate1 = _type_rates(pi, pj, pk, ncount, xs, tcum1)
                rate = rate0 + rate1
                inv = 1.0 / rate
        # the hot marks are of this step's rows: cleared before the sweep sorts
        for sp in range(ns):
            for mm in range(nk):
                base = np.uint64(cls_start[sp, mm])
                for hh in range(hot_n[sp, mm]):
                    hot[np.uint64(hot_list[base + np.uint64(hh)])] = 0
    return t, ncand, s0, s1, s2, s3


@njit(cache=True, inline="always")
def _step_length(temps, mass, nu_w, ncount, bath, step):
    """dt = ``step`` collisions per particle at the Gaussian collision frequency of
    the current temperatures (the bath's particles not counted)."""
    ns = temps.shape[0]
    nu = 0.0
    ntot = 0.0
    for s in range(ns):
        if s == bath:
            continue
        fs = 0.0
        for s2_ in range(ns):
            fs += nu_w[s, s2_] * math.sqrt(2.0 * temps[s] / mass[s]
                                           + 2.0 * temps[s2_] / mass[s2_])
        nu += ncount[s] * fs
        ntot += ncount[s]
    dt = step * ntot / nu
    return dt


@njit(cache=True, inline="always")
def _main_table(pi, pj, pk, start, work, nk):
    """The main stream's table for one step: one entry per (pair type, side,
    class) with weight pk N_u n_m b_m (N_u: the uniform side's candidates), and
    its alias table; returns (total rate, alias slots)."""
    npair = pi.shape[0]
    cls_start, cls_b, ent_cum = work.cls_start, work.cls_b, work.ent_cum
    rate0 = 0.0
    n_entry = 0
    for kk in range(npair):
        ti = pi[kk]
        tj = pj[kk]
        for side in range(1 if ti == tj else 2):
            wsp = ti if side == 0 else tj
            usp = tj if side == 0 else ti
            nsm = 1 if ti == tj else 0
            nu_ = start[usp + 1] - start[usp] - nsm
            for mm in range(nk):
                n_m = cls_start[wsp, mm + 1] - cls_start[wsp, mm]
                rate0 += pk[kk] * nu_ * (n_m * cls_b[wsp, mm])
                ent_cum[n_entry + 1] = rate0
                work.ent_lo[n_entry] = cls_start[wsp, mm]
                work.ent_n[n_entry] = n_m
                work.ent_u0[n_entry] = start[usp]
                work.ent_nu[n_entry] = nu_
                work.ent_same[n_entry] = nsm
                work.ent_k[n_entry] = kk
                work.ent_m[n_entry] = mm
                work.ent_first[n_entry] = 1 if side == 0 else 0
                work.ent_bw[n_entry] = cls_b[wsp, mm]
                work.ent_us[n_entry] = usp
                for m2 in range(nk - 1):
                    work.ent_ub[n_entry, m2] = cls_start[usp, m2 + 1]
                n_entry += 1
    n_slot = np.uint64(_alias_table(ent_cum, n_entry, work.slot_e, work.slot_a, work.slot_t,
                                    work.al_small, work.al_large))
    return rate0, n_slot


@njit(cache=True, inline="always")
def _record(r, rec_T, rec_q, temps, mass, work, dt, average, dtag):
    """The step's records (row r) and the new temperatures (about the centre of
    mass, after the sweep)."""
    dim = len(dtag)
    ns = temps.shape[0]
    e2, e4, e2b, e4b, e2i, ncount = work.e2, work.e4, work.e2b, work.e4b, work.e2i, work.ncount
    for s in range(ns):
        tn = mass[s] * e2[s] / (dim * ncount[s])
        if average:
            # white noise: T averaged over the step (e2b: the sum at its
            # end, before the kick); q just before and just after the kick,
            # averaged (a ratio of time averages would mix in the
            # temperature's own variation over the step)
            rec_T[r, s] = mass[s] * (e2b[s] - e2i[s] / dt) / (dim * ncount[s])
            qb = ncount[s] * e4b[s] / (e2b[s] * e2b[s])
            rec_q[r, s] = 0.5 * (ncount[s] * e4[s] / (e2[s] * e2[s]) + qb)
        else:
            rec_T[r, s] = tn
            rec_q[r, s] = ncount[s] * e4[s] / (e2[s] * e2[s])
        temps[s] = tn


@njit(cache=True, inline="always")
def _kick_rows(cur, s, p0, p1, amp, amp3, gaussian, edge2, nk, cls_n, cls_of, xsum, spare,
               have, r3, s0, s1, s2, s3, zx, zr, dtag):
    """The white-noise kick of rows p0:p1 (species s): returns the sums |v|^2 and
    |v|^4 before the kick, |v|^2 after it, the first three momentum components,
    the Gaussian kicks' spare half-word, the three-point kicks' word, the RNG
    state; classes in cls_n (counts added), cls_of.  ``gaussian`` is a constant
    at each call (inlined)."""
    dim = len(dtag)
    a2 = 0.0
    a4 = 0.0
    ak = 0.0
    mo0 = 0.0
    mo1 = 0.0
    mo2 = 0.0
    n0 = 0
    for p in range(p0, p1):
        w = 0.0
        wk = 0.0
        for c in range(dim):
            x = cur[p, c]
            w += x * x
            if gaussian:
                if have:
                    h = spare
                else:
                    rr, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                    h = rr >> _U32
                    spare = rr & _M32
                have = not have
                z, s0, s1, s2, s3 = _ziggurat(
                    float(h >> _U7) * _TO_UNIT25 - 1.0, np.int64(h & _U127),
                    ((h >> _U7) << _U39) | (h & _U127), s0, s1, s2, s3, zx, zr)
                x += amp * z
            else:
                if c % 3 == 0:
                    r3, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
                x += amp3 * three_point(r3 & _M21)
                r3 >>= _U21
            cur[p, c] = x
            wk += x * x
            # momentum in registers for the first three components
            if c == 0:
                mo0 += x
            elif c == 1:
                mo1 += x
            elif c == 2:
                mo2 += x
            else:
                xsum[s, c] += x
        a2 += w
        a4 += w * w
        ak += wk
        m = _speed_class(wk, edge2, s, nk)
        # the first class counted in a register
        if m == 0:
            n0 += 1
        else:
            cls_n[s, m] += 1
        cls_of[p] = m
    cls_n[s, 0] += n0
    return a2, a4, ak, mo0, mo1, mo2, spare, have, r3, s0, s1, s2, s3


@njit(cache=True, inline="always")
def _sweep_white_noise(cur, start, mass, tref, cedges, work, dt, noise, gaussian, mtot,
                       s0, s1, s2, s3, zx, zr, dtag):
    """White-noise sweep: one kick per component, the moments before it (e2b, e4b),
    sum |v|^2 after it (e2k), the momenta (xsum) and centre of mass (com), each
    particle's speed class (cls_n, cls_of); returns the RNG state."""
    dim = len(dtag)
    ns = start.shape[0] - 1
    nk = cedges.shape[0] + 1
    edge2, cls_n, cls_of, xsum = work.edge2, work.cls_n, work.cls_of, work.xsum
    e2b, e4b, e2k, mom, com = work.e2b, work.e4b, work.e2k, work.mom, work.com
    # one pass: moments before the kick, the kick, the momentum after it,
    # the speed class after it (about the frame before the kick, whose
    # centre-of-mass velocity is zero: the exact bounds come after the
    # centre of mass is removed, in the scatter)
    amp = math.sqrt(noise * dt)
    amp3 = amp * KICK_UNIT
    # three-point kicks: three 21-bit fields per 64-bit draw (a particle's
    # d kicks start a new draw); Gaussian kicks: a 32-bit half each, the
    # ziggurat layer (low 7 bits) and a 25-bit abscissa; the rare slow
    # branch gets the half as a 64-bit word with the same layer and abscissa
    spare = _U0
    have = False
    r3 = _U0
    for s in range(ns):
        _class_edges(s, mass, tref, cedges, edge2)
        for m in range(nk):
            cls_n[s, m] = 0
        for c in range(dim):
            xsum[s, c] = 0.0
        # one loop per kind of kick (a constant argument: no test of the kind,
        # and no call of the ziggurat's slow branch, in the three-point loop,
        # whose sums then stay in registers)
        if gaussian:
            a2, a4, ak, mo0, mo1, mo2, spare, have, r3, s0, s1, s2, s3 = _kick_rows(
                cur, s, np.uint64(start[s]), np.uint64(start[s + 1]), amp, amp3, True, edge2,
                nk, cls_n, cls_of, xsum, spare, have, r3, s0, s1, s2, s3, zx, zr, dtag)
        else:
            a2, a4, ak, mo0, mo1, mo2, spare, have, r3, s0, s1, s2, s3 = _kick_rows(
                cur, s, np.uint64(start[s]), np.uint64(start[s + 1]), amp, amp3, False, edge2,
                nk, cls_n, cls_of, xsum, spare, have, r3, s0, s1, s2, s3, zx, zr, dtag)
        e2b[s] = a2
        e4b[s] = a4
        e2k[s] = ak
        for c in range(min(dim, 3)):
            xsum[s, c] = mo0 if c == 0 else (mo1 if c == 1 else mo2)
        for c in range(dim):
            mom[c] += mass[s] * xsum[s, c]
    for c in range(dim):
        com[c] = mom[c] / mtot
    return s0, s1, s2, s3


@njit(cache=True, inline="always")
def _sweep_free_cooling(cur, start, mass, work, mtot, t_target, dtag):
    """Free-cooling sweep: the centre of mass (com) and the factor that rescales the
    mixture temperature to ``t_target``; returns (scale, scale - 1)."""
    dim = len(dtag)
    ns = start.shape[0] - 1
    mom, com = work.mom, work.com
    emix = 0.0
    for s in range(ns):
        a2 = 0.0
        for p in range(np.uint64(start[s]), np.uint64(start[s + 1])):
            for c in range(dim):
                x = cur[p, c]
                a2 += x * x
                mom[c] += mass[s] * x
        emix += mass[s] * a2
    c2 = 0.0
    for c in range(dim):
        com[c] = mom[c] / mtot
        c2 += com[c] * com[c]
    tmix = (emix - mtot * c2) / (dim * cur.shape[0])
    scale = math.sqrt(t_target / tmix)
    lns = scale - 1.0
    return scale, lns


@njit(cache=True, inline="always")
def _sweep_bath(cur, start, mass, bath, t_bath, s0, s1, s2, s3, zx, zr, dtag):
    """Elastic-bath sweep: the bath species redrawn from its Maxwellian; returns
    the RNG state."""
    dim = len(dtag)
    sd = math.sqrt(t_bath / mass[bath])
    for p in range(np.uint64(start[bath]), np.uint64(start[bath + 1])):
        for c in range(dim):
            z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zr)
            cur[p, c] = sd * z
    return s0, s1, s2, s3


@njit(cache=True)
def run_steps(v, layout, start, mass, rng, temps, tref, clock, counts, tally, hist,
              pi, pj, pk, ap, aq, nu_w, prm, work, cedges, scratch, zx, zr,
              n_steps, step0, rec_t, rec_T, rec_q, rec_lns, dtag):
    """Advance ``n_steps`` steps; each step is a collision phase of duration
    dt = step / nu(T) followed by a sweep (heating, centre of mass removed,
    measurement, speed classes rebuilt with exact bounds).

    prm : RunParams (mode, heating constants, histogram, kick).
    work : Workspace (make_workspace), the work arrays, reused from call to call.
    layout = the class starts of the rows of ``v`` (species x classes + 1), as
    the last sweep left them; layout[0, 0] < 0 for a fresh state (sorted first).
    clock = [t (candidate clock), t_sweep (time of the last sweep)]
    tally = [candidates, steps done]
    tref = temperatures that set the speed-class edges of the current order.
    Records (per step r): rec_t[r] time (the step's end), rec_T[r, s]
    temperatures (white noise: averaged over the step; otherwise at its end),
    rec_q[r, s] = <|v|^4>/<|v|^2>^2 (white noise: the mean of its values just
    before and just after the kick), rec_lns[r] = f - 1 with f the free-cooling
    velocity rescaling factor (Haff's law over the step, exact for a kernel
    homogeneous in the speeds: zeta(T_target) = 2 (f - 1)/dt).
    dtag : a tuple of d zeros; its length, part of the type, makes d a
    compile-time constant (one specialisation per dimension, loops unrolled).
    """
    dim = len(dtag)
    ns = start.shape[0] - 1
    mode = prm.mode
    bath = prm.bath
    hist_every = prm.hist_every
    hist_from = prm.hist_from
    step = prm.step
    noise = prm.noise
    t_target = prm.t_target
    t_bath = prm.t_bath
    hwidth = prm.hist_width
    nbins = hist.shape[1]
    nk = cedges.shape[0] + 1
    ipk = 1.0 / pk
    gaussian = prm.kick == KICK_GAUSSIAN
    average = mode == MODE_WHITE_NOISE
    # the work arrays (allocated once per replica: make_workspace)
    edge2 = work.edge2
    cls_b = work.cls_b
    cls_start = work.cls_start
    cls_n = work.cls_n
    cfill = work.cfill
    cls_of = work.cls_of
    com = work.com
    mom = work.mom
    e2 = work.e2
    e4 = work.e4
    e2k = work.e2k
    xsum = work.xsum
    hscale = work.hscale
    ncount = work.ncount
    inv_n = work.inv_n
    inv_n1 = work.inv_n1
    mtot = 0.0
    for s in range(ns):
        ncount[s] = start[s + 1] - start[s]
        inv_n[s] = 1.0 / ncount[s]
        inv_n1[s] = 1.0 / (ncount[s] - 1.0)
        if s != bath:
            mtot += mass[s] * ncount[s]
    s0, s1, s2, s3 = rng[0], rng[1], rng[2], rng[3]
    t = clock[0]
    t_sweep = clock[1]
    ncand = tally[0]
    if layout[0, 0] >= 0:
        # the classes of the saved order, as the last sweep left them
        for s in range(ns):
            _class_edges(s, mass, tref, cedges, edge2)
        _layout_bounds(v, start, layout, cls_start, cls_b, dtag)
        cur = v
        alt = scratch
        in_scratch = False
    else:
        # a fresh state: sort into classes first
        _classify(v, start, mass, com, 1.0, tref, cedges, edge2, cls_n, cls_of, e2, dtag)
        _scatter(v, scratch, start, com, 1.0, cls_n, cls_of, cls_start, cls_b, cfill, e2, e4,
                 hist, hscale, False, dtag)
        cur = scratch
        alt = v
        in_scratch = True
    for r in range(n_steps):
        # ---- step length from the Gaussian collision frequency at the current T
        dt = _step_length(temps, mass, nu_w, ncount, bath, step)
        t_end = t_sweep + dt
        # ---- collision phase
        # Selection tables fixed for the whole step: the classes and bounds of
        # the sweep.  A particle whose speed after a collision exceeds its
        # class's bound becomes "hot": its bound is then that of its class's
        # hot group, hot_b (raised as needed), and the excess
        # hot_b - cls_b is proposed by a second, overflow stream (the superposed
        # streams give every pair the majorant b_p + b_q; exact thinning).
        # The main stream's candidates are thus independent of the state: drawn
        # in batches ahead, their pairs chosen once and their rows prefetched.
        # the main stream's table: one entry per (pair type, side, class), with
        # weight pk N_u n_m b_m (N_u: the uniform side's candidates)
        rate0, n_slot = _main_table(pi, pj, pk, start, work, nk)
        t, ncand, s0, s1, s2, s3 = _collision_phase(
            cur, start, pi, pj, pk, ipk, ap, aq, counts, work, t, t_end, t_sweep, ncand,
            rate0, n_slot, average, s0, s1, s2, s3, zx, zr, dtag)
        # ---- sweep at t_end
        lns = 0.0
        scale = 1.0
        for c in range(dim):
            com[c] = 0.0
            mom[c] = 0.0
        for s in range(ns):
            tref[s] = temps[s]
        if mode == MODE_WHITE_NOISE:
            s0, s1, s2, s3 = _sweep_white_noise(cur, start, mass, tref, cedges, work, dt, noise,
                                                gaussian, mtot, s0, s1, s2, s3, zx, zr, dtag)
        elif mode == MODE_FREE_COOLING:
            scale, lns = _sweep_free_cooling(cur, start, mass, work, mtot, t_target, dtag)
        elif mode == MODE_BATH:
            s0, s1, s2, s3 = _sweep_bath(cur, start, mass, bath, t_bath, s0, s1, s2, s3, zx,
                                         zr, dtag)
        if mode != MODE_WHITE_NOISE:
            _classify(cur, start, mass, com, scale, tref, cedges, edge2, cls_n, cls_of, e2,
                      dtag)
        else:
            # sum |x - com|^2 after the kick, from the kick pass's sums
            for s in range(ns):
                c2 = 0.0
                for c in range(dim):
                    c2 += com[c] * (ncount[s] * com[c] - 2.0 * xsum[s, c])
                e2[s] = e2k[s] + c2
        # the velocity histogram, every hist_every steps after the burn-in,
        # binned by the scatter in units of v0 from these sums
        gstep = step0 + r
        binned = gstep >= hist_from and (gstep - hist_from) % hist_every == 0
        if binned:
            for s in range(ns):
                hscale[s] = nbins / (2.0 * hwidth * math.sqrt(2.0 * e2[s] / (dim * ncount[s])))
        _scatter(cur, alt, start, com, scale, cls_n, cls_of, cls_start, cls_b, cfill, e2, e4,
                 hist, hscale, binned, dtag)
        tmp_arr = cur
        cur = alt
        alt = tmp_arr
        in_scratch = not in_scratch
        for c in range(dim):
            com[c] = 0.0
        _record(r, rec_T, rec_q, temps, mass, work, dt, average, dtag)
        t_sweep = t_end
        rec_t[r] = t_end
        rec_lns[r] = lns
    if in_scratch:
        v[:, :] = scratch
    for s in range(ns):
        for m in range(nk + 1):
            layout[s, m] = cls_start[s, m]
    rng[0], rng[1], rng[2], rng[3] = s0, s1, s2, s3
    clock[0] = t
    clock[1] = t_sweep
    tally[0] = ncand
    tally[1] += n_steps
