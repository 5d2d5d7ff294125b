"""Numba kernels of the event-driven engine (no Python in the event loop).

Layout (struct of rows, one cache line per particle): ``pv[i]`` holds
x, y, z, vx, vy, vz, t_i, radius -- the position at the particle's own time
t_i (positions are advanced lazily, only when the particle takes part in an
event).  In 2D the z components are 0 and the box has one cell along z, so
one piece of code serves d = 2 and 3.

Events (one per particle, in a tournament tree keyed by time, see below):

* ``ev_p[i] >= 0``: collision with particle ev_p[i], valid while that
  particle's event counter still equals ``ev_cnt[i]`` (lazy invalidation:
  a stale event is detected when it is popped and the particle rescheduled);
* ``ev_p[i] == KICK``: a white-noise kick (per-particle Poisson process);
* ``ev_p[i] <= CROSS`` (cell scans): the particle leaves its cell along axis
  k = (CROSS - ev_p) // 2, upwards if (CROSS - ev_p) % 2 == 1;
* ``ev_p[i] == SHELL`` (neighbour lists, ``ipar[7] != 0``): the particle
  leaves its neighbour shell (see the neighbour-list section below).

With cell scans a collision is searched in the 3^d cells around the
particle, with neighbour lists in its list.  With cell scans each particle
also keeps its best collision candidate (time, partner, partner counter):
after a cell crossing only the new layer of neighbour
cells is scanned (9 cells in 3D, 3 in 2D) while the candidate stays valid or
while there is none.
Finite precision (Bannerman et al. 2014): an approaching pair found
overlapping collides at once; a popped collision whose pair is receding is
skipped and both particles are rescheduled.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
from numba import njit
from numba.cpython.unsafe.numbers import trailing_zeros

from granmix.dsmc._kernels import _next, _normal, _prefetch, _prefetch1, _unit

#: floating-point licences of the kernels: fused multiply-adds, reciprocals,
#: no signed zeros (never "no infinities": INF marks "no event")
FAST = {"contract", "arcp", "nsz"}

KICK = -1
CROSS = -2
NONE = -9
SHELL = -20
#: neighbour-list capacity per particle of a mixture of comparable sizes (the
#: width of ``nbr``, larger for very different sizes: ``list_capacity``); a list
#: does not grow past the capacity less 2 (the skin shrinks instead; the margin
#: absorbs rounding)
CAP = 28
INF = np.inf
#: levels of the event tree fetched from the leaf up before a particle's rescheduling
PATH = 4
#: levels of the event tree searched for the next event's particle (prefetch)
LOOK = 5

# modes
MODE_NONE = 0
MODE_WHITE_NOISE = 1
MODE_FREE_COOLING = 2

# tally slots
T_COLL = 0        # collisions
T_EVENTS = 1      # events popped
T_INVALID = 2     # stale collision events
T_CROSS = 3       # cell crossings
T_KICKS = 4       # white-noise kicks
T_TC = 5          # collisions made elastic by the TC rule
T_RECEDE = 6      # popped collisions found receding (skipped)
T_REBUILD = 7     # full rebuilds (recentering, rescaling)
T_SORT = 8        # spatial sorts (particles renumbered in cell order)
T_OVERFLOW = 9    # neighbour lists found full (the run stops: a defect)
T_SHRUNK = 10     # shells given a smaller skin than the default
N_TALLY = 11

# geometry array g: L(3), cw(3), skin, EPS (neighbour lists); ig: nc(3), zlo, zhi
# fpar: 0 step (collisions per particle), 1 xi0^2, 2 kick rate, 3 T target,
#       4 tc, 5 hist width, 6 volume
# ipar: 0 mode, 1 dim, 2 n_burn, 3 recenter every, 4 hist on, 5 coarse m,
#       6 collisions between two spatial sorts (0: never), 7 neighbour lists (0: cells),
#       8 prefetching (0: none, 1: see _steps, 2: also the rows of the cells' first
#       particles, 3: and their links to the next), 9 first step of the
#       homogeneity indices (0 before it)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _into_box(x, L):
    """A coordinate at most one box length L outside [0, L) brought into it."""
    if x >= L:
        return x - L
    if x < 0.0:
        return x + L
    return x


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _wrap(dx, L):
    # written as selects: compiled to blends, no branch (the pair test's
    # branches are what cost, docs/md.md)
    h = 0.5 * L
    dx = dx - L if dx > h else dx
    return dx + L if dx < -h else dx


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _pair_dt(pv, i, j, t, L0, L1, L2, best):
    """Time from t to contact of i (at time t) and j; INF if none or if the
    contact cannot come before ``best`` (then no square root is taken: the
    contact time c/(-b + sqrt(b^2 - u^2 c)) is at least c/(-2b) for c > 0)."""
    j = np.uint64(j)  # indices >= 0: no wrap-around code for negative ones
    i = np.uint64(i)
    tj = pv[j, 6] - t
    dx = _wrap(pv[j, 0] - pv[j, 3] * tj - pv[i, 0], L0)
    dy = _wrap(pv[j, 1] - pv[j, 4] * tj - pv[i, 1], L1)
    dz = _wrap(pv[j, 2] - pv[j, 5] * tj - pv[i, 2], L2)
    ux = pv[j, 3] - pv[i, 3]
    uy = pv[j, 4] - pv[i, 4]
    uz = pv[j, 5] - pv[i, 5]
    b = dx * ux + dy * uy + dz * uz
    s = pv[i, 7] + pv[j, 7]
    c = dx * dx + dy * dy + dz * dz - s * s
    # one branch for "receding (b >= 0) or too late": r is a select (a blend),
    # and the branch on c > r is mostly taken, so it is mostly predicted
    # (two branches, the first on b's sign at random, cost 20 % more)
    r = -2.0 * b * best if b < 0.0 else -INF
    if c > r:
        return INF
    u2 = ux * ux + uy * uy + uz * uz
    disc = b * b - u2 * c
    if disc < 0.0:
        return INF
    dt = c / (-b + math.sqrt(disc))
    if dt < 0.0:
        return 0.0  # overlapping and approaching: collide now
    return dt


# --------------------------------------------------------- event tree
# A 4-ary tournament (winner) tree over the particles' next events, in arrays
# of tree_size(n) slots: the root at slot ROOT = 3, the four children of an
# inner slot s at slots 4 (s - 2) to 4 (s - 2) + 3 (aligned groups of four,
# 32 bytes of times), so the parent of slot c is c // 4 + 2; m inner slots
# (3 to m + 2) hold the earliest of their children (the first one on a tie):
# its time tk and particle tw; particle i is the leaf m + 3 + i, and up to two
# leaves after the last particle's have time INF.  Changing one time walks its
# leaf's path to the root, at every level the same selects without a branch
# (a binary heap's sift chose a child by a branch that the machine mispredicts
# half the time; a binary tree has twice the levels, docs/md.md, Speed).  The
# tree is a function of the leaves' times alone.
ROOT = 3


def tree_size(n: int) -> int:
    """Slots of the event tree of n >= 1 particles (about 4n/3)."""
    m = (n + (1 - n) % 3 - 1) // 3  # inner slots: 3 m + 1 leaves, n of them particles'
    return 4 * m + 4


@njit(cache=True, inline="always")
def first_leaf(size):
    """The slot of particle 0's leaf in an event tree of ``size`` slots (m + 3)."""
    return (size >> 2) + 2


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _tree_pick(tk, b):
    """The earliest of the four slots b to b + 3 (the first on a tie): time, offset."""
    b = np.uint64(b)
    a0 = tk[b]
    a1 = tk[b + np.uint64(1)]
    a2 = tk[b + np.uint64(2)]
    a3 = tk[b + np.uint64(3)]
    r1 = a1 < a0
    m01 = a1 if r1 else a0
    i01 = 1 if r1 else 0
    r3 = a3 < a2
    m23 = a3 if r3 else a2
    i23 = 3 if r3 else 2
    r = m23 < m01
    return (m23 if r else m01), (i23 if r else i01)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _tree_set(tk, tw, i, key, top):
    """Particle i's next event at time ``key``.  ``top``: i is the root's
    particle, the winner of every slot on its path, which all change (no test
    for an unchanged slot; otherwise the walk stops at the first one)."""
    c = np.uint64(first_leaf(tw.shape[0]) + i)  # i's leaf (>= 0: no wrap-around code)
    tk[c] = key
    while c > np.uint64(ROOT):
        b = c & ~np.uint64(3)  # the first of c and its siblings
        c = (c >> np.uint64(2)) + np.uint64(2)  # the parent
        a, q = _tree_pick(tk, b)
        w = tw[b + np.uint64(q)]
        if not top and a == tk[c] and w == tw[c]:
            return  # the slot is unchanged, and so are those above it
        tk[c] = a
        tw[c] = w


@njit(cache=True, fastmath=FAST, error_model="numpy")
def tree_fill(tk, tw, keys):
    """The event tree of the times ``keys`` (one per particle)."""
    n = keys.shape[0]
    leaf0 = first_leaf(tw.shape[0])
    tk[:] = INF
    tw[:] = 0
    for i in range(n):
        tk[leaf0 + i] = keys[i]
        tw[leaf0 + i] = i
    for s in range(leaf0 - 1, ROOT - 1, -1):
        b = (s - 2) << 2
        a, q = _tree_pick(tk, b)
        tk[s] = a
        tw[s] = tw[b + q]


# ------------------------------------------------------------- scanning
@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _scan_cell(pv, head, nxt, cnt, fetch, i, skip, c2, t, L0, L1, L2, best, bp):
    j = head[np.uint64(c2)]
    while j >= 0:
        if j != i and j != skip:
            dt = _pair_dt(pv, i, j, t, L0, L1, L2, best)
            if dt < best:
                best = dt
                bp = j
                if fetch:  # its counter, read when the scan ends
                    _prefetch1(cnt, np.uint64(j))
        j = nxt[np.uint64(j)]
    return best, bp


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _off_faces(cx, cy, cz, ig):
    """Whether cell (cx, cy, cz) has all its 3^d neighbours without a periodic
    wrap of their coordinates (one cell along z in 2D: no z neighbours)."""
    return (0 < cx < ig[0] - 1 and 0 < cy < ig[1] - 1
            and (ig[3] == 0 or 0 < cz < ig[2] - 1))


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _wrapc(c, n):
    if c < 0:
        return c + n
    if c >= n:
        return c - n
    return c


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _occ_bits(occ, b):
    """The 64 bits of the occupancy bitset from bit b >= 0 on (occ has a last
    word of padding)."""
    bu = np.uint64(b)
    w = bu >> np.uint64(6)
    sh = bu & np.uint64(63)
    # the second word shifted in two steps: a shift by 64 is undefined
    return (occ[w] >> sh) | ((occ[w + np.uint64(1)] << np.uint64(1)) << (np.uint64(63) - sh))


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _occ_set(occ, c, on):
    """Mark cell c as occupied (on) or empty."""
    cu = np.uint64(c)
    w = cu >> np.uint64(6)
    bit = np.uint64(1) << (cu & np.uint64(63))
    if on:
        occ[w] |= bit
    else:
        occ[w] &= ~bit


@njit(cache=True, fastmath=FAST, error_model="numpy")
def fill_occupancy(head, occ):
    """The occupancy bits remade from the cell lists: bit c set where cell c's
    list is not empty (after a rebuild, and when a checkpoint is loaded)."""
    occ[:] = 0
    for c in range(head.shape[0]):
        if head[c] >= 0:
            _occ_set(occ, c, True)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _scan_block(pv, cc, head, occ, nxt, cnt, fetch, i, skip, t, g, ig, x0, x1, y0, y1, z0, z1,
                best, bp):
    """Best (dt, partner) over the cells at offsets [x0, x1] x [y0, y1] x [z0, z1]
    from i's cell (i at time t) among the contacts earlier than ``best``, the
    particle ``skip`` left out (see _rescan; -1: none).  From a
    cell away from the box faces (most cells) the neighbours are at fixed offsets
    of the cell index, and only the occupied ones (bits of ``occ``) are walked;
    only on the faces is each one's coordinate wrapped (a third of the
    instructions of the cell walk at packing 0.1, docs/md.md).  ``fetch``: start
    fetching the counter of each new best candidate (a prefetch: no effect on
    results)."""
    L0, L1, L2 = g[0], g[1], g[2]
    n1, n2 = ig[1], ig[2]
    u = np.uint64(i)  # >= 0: no wrap-around code
    cx, cy, cz = cc[u, 0], cc[u, 1], cc[u, 2]
    if _off_faces(cx, cy, cz, ig):
        # the column's cells z0..z1 are consecutive bits of occ (1: not empty)
        c0 = (cx * n1 + cy) * n2 + cz + z0
        m = np.uint64((1 << (z1 - z0 + 1)) - 1)
        for ox in range(x0, x1 + 1):
            for oy in range(y0, y1 + 1):
                b = c0 + ox * (n1 * n2) + oy * n2
                bits = _occ_bits(occ, b) & m
                while bits != 0:
                    q = np.int64(trailing_zeros(bits))
                    bits &= bits - np.uint64(1)
                    best, bp = _scan_cell(pv, head, nxt, cnt, fetch, i, skip, b + q, t, L0, L1,
                                          L2, best, bp)
        return best, bp
    n0 = ig[0]
    for ox in range(x0, x1 + 1):
        x2 = cx + ox
        x2 = x2 + n0 if x2 < 0 else (x2 - n0 if x2 >= n0 else x2)
        for oy in range(y0, y1 + 1):
            y2 = cy + oy
            y2 = y2 + n1 if y2 < 0 else (y2 - n1 if y2 >= n1 else y2)
            base = (x2 * n1 + y2) * n2
            for oz in range(z0, z1 + 1):
                z2 = cz + oz
                z2 = z2 + n2 if z2 < 0 else (z2 - n2 if z2 >= n2 else z2)
                best, bp = _scan_cell(pv, head, nxt, cnt, fetch, i, skip, base + z2, t, L0, L1,
                                      L2, best, bp)
    return best, bp


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _full_scan(pv, cc, head, occ, nxt, cnt, fetch, i, skip, t, g, ig):
    """Best (dt, partner) over the 3^d neighbour cells of i (i at time t), the
    particle ``skip`` left out (-1: none)."""
    return _scan_block(pv, cc, head, occ, nxt, cnt, fetch, i, skip, t, g, ig, -1, 1, -1, 1, ig[3],
                       ig[4], INF, -1)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _layer_scan(pv, cc, head, occ, nxt, cnt, fetch, i, t, g, ig, axis, up, best, bp):
    """Scan the layer of cells that became neighbours after a crossing."""
    s = 1 if up else -1
    x0, x1 = (s, s) if axis == 0 else (-1, 1)
    y0, y1 = (s, s) if axis == 1 else (-1, 1)
    z0, z1 = (s, s) if axis == 2 else (ig[3], ig[4])
    return _scan_block(pv, cc, head, occ, nxt, cnt, fetch, i, -1, t, g, ig, x0, x1, y0, y1, z0, z1,
                       best, bp)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _cross_dt(pv, i, cc, g):
    """Time to leave the cell and the event code."""
    best = INF
    code = NONE
    i = np.uint64(i)  # >= 0: no wrap-around code
    for k in range(3):
        # without branches on the sign of v (at random: mispredicted half the time)
        v = pv[i, 3 + k]
        up = 1 if v > 0.0 else 0
        dt = ((cc[i, k] + up) * g[3 + k] - pv[i, k]) / v
        dt = dt if v != 0.0 else INF
        if dt < best:
            best = dt
            code = CROSS - (2 * k + up)
    if best < 0.0:
        best = 0.0
    return best, code


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _finish(i, t, pv, cc, g, ig, cnt, ev_p, ev_cnt, cand_t, cand_p, kick_t, tk, tw,
            dtc, pc, top=False):
    """Store the collision candidate and schedule i's earliest event."""
    u = np.uint64(i)  # indices >= 0: no wrap-around code
    cand_t[u] = t + dtc
    cand_p[u] = pc
    dtx, code = _cross_dt(pv, i, cc, g)
    tev = t + dtx
    p = code
    if t + dtc <= tev:
        tev = t + dtc
        p = pc
    if kick_t[u] < tev:
        tev = kick_t[u]
        p = KICK
    ev_p[u] = p
    if p >= 0:
        ev_cnt[u] = cnt[np.uint64(p)]
    _tree_set(tk, tw, i, tev, top)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _advance(pv, i, t):
    i = np.uint64(i)  # >= 0: no wrap-around code
    dt = t - pv[i, 6]
    pv[i, 0] += pv[i, 3] * dt
    pv[i, 1] += pv[i, 4] * dt
    pv[i, 2] += pv[i, 5] * dt
    pv[i, 6] = t


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _cell_of(pv, i, g, ig, c):
    for k in range(3):
        x = pv[i, k]
        ck = int(math.floor(x / g[3 + k]))
        if ck < 0:
            ck = 0
        if ck >= ig[k]:
            ck = ig[k] - 1
        c[k] = ck
    return (c[0] * ig[1] + c[1]) * ig[2] + c[2]


@njit(cache=True, fastmath=FAST, error_model="numpy")
def rebuild(pv, cell, cc, head, occ, nxt, prv, cnt, ev_p, ev_cnt, cand_t, cand_p, cand_cnt, kick_t,
            tk, tw, clock, g, ig):
    """Bring every particle to the clock's time, wrap positions into the box,
    rebuild the cell lists and schedule every particle afresh."""
    n = pv.shape[0]
    t = clock[0]
    for c in range(head.shape[0]):
        head[c] = -1
    for i in range(n):
        _advance(pv, i, t)
        for k in range(3):
            pv[i, k] = _into_box(pv[i, k], g[k])
        c = _cell_of(pv, i, g, ig, cc[i])
        cell[i] = c
        prv[i] = -1
        nxt[i] = head[c]
        if head[c] >= 0:
            prv[head[c]] = i
        head[c] = i
    fill_occupancy(head, occ)
    tree_fill(tk, tw, np.full(n, INF))
    for i in range(n):
        dtc, pc = _full_scan(pv, cc, head, occ, nxt, cnt, False, i, -1, t, g, ig)
        if pc >= 0:
            cand_cnt[i] = cnt[pc]
        _finish(i, t, pv, cc, g, ig, cnt, ev_p, ev_cnt, cand_t, cand_p, kick_t, tk, tw, dtc, pc)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _move_cell(cell, head, nxt, prv, i, c2):
    u = np.uint64(i)  # indices >= 0 where used: no wrap-around code
    v = np.uint64(c2)
    c = cell[u]
    a = prv[u]
    b = nxt[u]
    if a >= 0:
        nxt[np.uint64(a)] = b
    else:
        head[np.uint64(c)] = b
    if b >= 0:
        prv[np.uint64(b)] = a
    cell[u] = c2
    prv[u] = -1
    h = head[v]
    nxt[u] = h
    if h >= 0:
        prv[np.uint64(h)] = i
    head[v] = i


# ---------------------------------------------------- neighbour lists (3D dense)
# Verlet lists with a skin (docs/md.md, Algorithm): particle i stays within its
# skin s_i of its shell centre ctr[i, :3]; ctr[i, 3] is its reach r_i + s_i; i and
# j are neighbours when |c_i - c_j| < sigma_ij + s_i + s_j (+ EPS), so a pair not in
# the lists cannot touch before one of the two leaves its shell (a SHELL event: the
# shell moves to the particle, which leaves its old neighbours' lists and joins its
# new ones, found in the 3^d cells of shell centres around it).  A list holds at
# most CAP entries; one that would grow past SOFT gets a smaller skin, and so does a
# shell that would reach a particle whose list is full.
@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _scan_list(pv, nbr, nn, i, skip, t, L0, L1, L2, best):
    """Best (dt, partner) over i's neighbour list (i at time t) among the
    contacts earlier than ``best``, the particle ``skip`` left out (-1: none);
    partner -1 if none."""
    bp = -1
    u = np.uint64(i)  # >= 0: no wrap-around code
    for q in range(nn[u]):
        j = nbr[u, q]
        if j != skip:
            dt = _pair_dt(pv, i, j, t, L0, L1, L2, best)
            if dt < best:
                best = dt
                bp = j
    return best, bp


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _shell_dt(pv, ctr, i):
    """Time for i (at its own time) to reach the surface of its shell."""
    i = np.uint64(i)  # >= 0: no wrap-around code
    dx = pv[i, 0] - ctr[i, 0]
    dy = pv[i, 1] - ctr[i, 1]
    dz = pv[i, 2] - ctr[i, 2]
    vx, vy, vz = pv[i, 3], pv[i, 4], pv[i, 5]
    v2 = vx * vx + vy * vy + vz * vz
    if v2 == 0.0:
        return INF
    b = dx * vx + dy * vy + dz * vz
    s = ctr[i, 3] - pv[i, 7]
    c = dx * dx + dy * dy + dz * dz - s * s  # <= 0 inside
    disc = b * b - v2 * c
    if disc < 0.0:
        disc = 0.0
    if b > 0.0:
        dt = -c / (b + math.sqrt(disc))  # no cancellation
    else:
        dt = (math.sqrt(disc) - b) / v2
    if dt < 0.0:
        return 0.0
    return dt


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _schedule(i, skip, t, pv, ctr, nbr, nn, cnt, ev_p, ev_cnt, kick_t, tk, tw, g):
    """Schedule i's earliest event (i at time t): a collision with a
    neighbour (``skip`` left out, -1: none), the shell exit or the next kick."""
    dts = _shell_dt(pv, ctr, i)
    dtc, pc = _scan_list(pv, nbr, nn, i, skip, t, g[0], g[1], g[2], dts)
    tev = t + dtc
    p = SHELL if pc < 0 else pc
    if kick_t[i] < tev:
        tev = kick_t[i]
        p = KICK
    ev_p[i] = p
    if p >= 0:
        ev_cnt[i] = cnt[p]
    _tree_set(tk, tw, i, tev, False)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _cell_xyz(x, g, ig, k):
    ck = int(math.floor(x / g[3 + k]))
    if ck < 0:
        ck = 0
    if ck >= ig[k]:
        ck = ig[k] - 1
    return ck


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _reshell(i, pv, ctr, nbr, nn, cell, head, nxt, prv, g, ig, sj, sd, tally):
    """Move i's shell to its position (i at its own time): wrap i into the
    box, take it out of its old neighbours' lists, file the centre in its
    cell, choose the skin and enter i and its new neighbours in each
    other's lists.  ``sj``, ``sd``: scratch (candidates and their margins)."""
    L0, L1, L2 = g[0], g[1], g[2]
    s0 = g[6]
    eps = g[7]
    cap = nbr.shape[1]
    soft = cap - 2
    for k in range(3):
        x = _into_box(pv[i, k], g[k])
        pv[i, k] = x
        ctr[i, k] = x
    for q in range(nn[i]):
        j = np.uint64(nbr[i, q])
        m = nn[j] - 1
        # i's place in j's list: a search over the whole row without a branch
        # (the entries past the list's end left out), which the compiler
        # vectorizes; a loop that stops at i mispredicts its exit
        at = -1
        for r in range(cap):
            at = max(at, r if (nbr[j, r] == i) & (r <= m) else -1)
        if at >= 0:  # always (the lists are symmetric)
            nbr[j, np.uint64(at)] = nbr[j, np.uint64(m)]
        nn[j] = m
    nn[i] = 0
    cx = _cell_xyz(ctr[i, 0], g, ig, 0)
    cy = _cell_xyz(ctr[i, 1], g, ig, 1)
    cz = _cell_xyz(ctr[i, 2], g, ig, 2)
    c = (cx * ig[1] + cy) * ig[2] + cz
    if c != cell[i]:
        _move_cell(cell, head, nxt, prv, i, c)
    # candidates: margin d = |c_i - c_j| - sigma_ij - s_j (neighbours: d < s_i + eps);
    # ctr[j, 3] is j's reach r_j + s_j
    s = s0
    nc = 0
    ri = pv[i, 7]
    lim0 = ri + s0 + eps
    xi, yi, zi = ctr[i, 0], ctr[i, 1], ctr[i, 2]
    # a neighbour cell farther from i's centre than a cell width (at least the
    # longest neighbour range) holds no candidate: skipped (about a quarter of
    # the 27 cells on average; the same lists, fewer centres looked at)
    w = min(g[3], g[4], g[5])
    w2 = w * w
    lx, hx = max(xi - cx * g[3], 0.0), max((cx + 1) * g[3] - xi, 0.0)
    ly, hy = max(yi - cy * g[4], 0.0), max((cy + 1) * g[4] - yi, 0.0)
    lz, hz = max(zi - cz * g[5], 0.0), max((cz + 1) * g[5] - zi, 0.0)
    for ox in range(-1, 2):
        x2 = _wrapc(cx + ox, ig[0])
        ex = lx if ox < 0 else hx if ox > 0 else 0.0
        for oy in range(-1, 2):
            y2 = _wrapc(cy + oy, ig[1])
            ey = ly if oy < 0 else hy if oy > 0 else 0.0
            base = (x2 * ig[1] + y2) * ig[2]
            for oz in range(ig[3], ig[4] + 1):
                ez = lz if oz < 0 else hz if oz > 0 else 0.0
                if ex * ex + ey * ey + ez * ez >= w2:
                    continue
                j = head[base + _wrapc(cz + oz, ig[2])]
                while j >= 0:
                    if j != i:
                        dx = _wrap(ctr[j, 0] - xi, L0)
                        dy = _wrap(ctr[j, 1] - yi, L1)
                        dz = _wrap(ctr[j, 2] - zi, L2)
                        lim = lim0 + ctr[j, 3]
                        d2 = dx * dx + dy * dy + dz * dz
                        if d2 < lim * lim:
                            d = math.sqrt(d2) - ri - ctr[j, 3]
                            if nn[j] >= soft and d >= 2.0 * eps and d - eps < s:
                                s = d - eps  # j's list is full: keep clear of it
                            sj[nc] = j
                            sd[nc] = d
                            nc += 1
                    j = nxt[j]
    while True:  # at most soft neighbours (the skin shrinks otherwise)
        m = 0
        for q in range(nc):
            if sd[q] < s + eps:
                m += 1
        if m <= soft or s <= eps:
            break
        s *= 0.8
    if s < s0:
        tally[T_SHRUNK] += 1
    ctr[i, 3] = ri + s
    for q in range(nc):
        if sd[q] < s + eps:
            j = sj[q]
            if nn[i] >= cap or nn[j] >= cap:
                tally[T_OVERFLOW] += 1
                continue
            nbr[i, nn[i]] = j
            nn[i] += 1
            nbr[j, nn[j]] = i
            nn[j] += 1


@njit(cache=True, fastmath=FAST, error_model="numpy")
def reschedule(pv, ctr, nbr, nn, cnt, ev_p, ev_cnt, kick_t, tk, tw, clock, g, tally):
    """Bring every particle to the clock's time and schedule each afresh
    (the shells and lists stay)."""
    n = pv.shape[0]
    t = clock[0]
    for i in range(n):
        _advance(pv, i, t)
    tree_fill(tk, tw, np.full(n, INF))
    for i in range(n):
        _schedule(i, -1, t, pv, ctr, nbr, nn, cnt, ev_p, ev_cnt, kick_t, tk, tw, g)


@njit(cache=True, fastmath=FAST, error_model="numpy")
def rebuild_lists(pv, ctr, nbr, nn, cell, head, nxt, prv, cnt, ev_p, ev_cnt, kick_t, tk, tw,
                  clock, g, ig, tally):
    """Bring every particle to the clock's time, give each a fresh shell at
    its position (cells and neighbour lists built from nothing) and schedule
    every particle afresh."""
    n = pv.shape[0]
    t = clock[0]
    for c in range(head.shape[0]):
        head[c] = -1
    for i in range(n):
        _advance(pv, i, t)
        for k in range(3):
            ctr[i, k] = pv[i, k]
        ctr[i, 3] = pv[i, 7]  # no shell yet: reach = radius
        nn[i] = 0
        c = 0
        for k in range(3):
            c = c * ig[k] + _cell_xyz(pv[i, k] - g[k] * math.floor(pv[i, k] / g[k]), g, ig, k)
        cell[i] = c
        prv[i] = -1
        nxt[i] = head[c]
        if head[c] >= 0:
            prv[head[c]] = i
        head[c] = i
    sj = np.empty(n, dtype=np.int32)
    sd = np.empty(n)
    for i in range(n):
        _reshell(i, pv, ctr, nbr, nn, cell, head, nxt, prv, g, ig, sj, sd, tally)
    reschedule(pv, ctr, nbr, nn, cnt, ev_p, ev_cnt, kick_t, tk, tw, clock, g, tally)


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _cell_order(cell, nc):
    """The particles in the order of their cells, stable (a counting sort on
    the cell index of each of ``nc`` cells): perm[new index] = old index."""
    n = cell.shape[0]
    start = np.zeros(nc + 1, dtype=np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(nc):
        start[c + 1] += start[c]
    perm = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell[i]
        perm[start[c]] = i
        start[c] += 1
    return perm


@njit(cache=True, fastmath=FAST, error_model="numpy")
def spatial_sort_lists(pv, ctr, nbr, nn, species, cnt, kick_t, tlast, cell, head, nxt, prv,
                       ev_p, ev_cnt, tk, tw, clock, g, tally):
    """Renumber the particles in the order of their cells (a counting sort on
    the cell index, so that neighbours in space are near in memory; shells
    and lists move with the particles), then reschedule every particle at
    the clock's time."""
    n = pv.shape[0]
    perm = _cell_order(cell, head.shape[0])
    inv = np.empty(n, dtype=np.int32)
    for k in range(n):
        inv[perm[k]] = k
    pv[:] = pv[perm]
    ctr[:] = ctr[perm]
    species[:] = species[perm]
    cnt[:] = cnt[perm]
    kick_t[:] = kick_t[perm]
    tlast[:] = tlast[perm]
    cell[:] = cell[perm]
    nn[:] = nn[perm]
    old = nbr[perm]
    for i in range(n):
        for q in range(nn[i]):
            nbr[i, q] = inv[old[i, q]]
    for c in range(head.shape[0]):
        head[c] = -1
    for i in range(n - 1, -1, -1):  # lists in increasing order
        c = cell[i]
        prv[i] = -1
        nxt[i] = head[c]
        if head[c] >= 0:
            prv[head[c]] = i
        head[c] = i
    reschedule(pv, ctr, nbr, nn, cnt, ev_p, ev_cnt, kick_t, tk, tw, clock, g, tally)


# ------------------------------------------------------------- sampling
@njit(cache=True, fastmath=FAST, error_model="numpy")
def _snapshot(pv, species, mass, ns, dim, out_T, out_q, ucom):
    """Species temperatures and q = <w^4>/<w^2>^2 about the centre-of-mass velocity."""
    n = pv.shape[0]
    mt = 0.0
    for k in range(3):
        ucom[k] = 0.0
    for i in range(n):
        m = mass[species[i]]
        mt += m
        for k in range(3):
            ucom[k] += m * pv[i, 3 + k]
    for k in range(3):
        ucom[k] /= mt
    s2 = np.zeros(ns)
    s4 = np.zeros(ns)
    cnt = np.zeros(ns)
    for i in range(n):
        s = species[i]
        w2 = 0.0
        for k in range(dim):
            w = pv[i, 3 + k] - ucom[k]
            w2 += w * w
        s2[s] += w2
        s4[s] += w2 * w2
        cnt[s] += 1.0
    for s in range(ns):
        out_T[s] = mass[s] * s2[s] / (dim * cnt[s])
        m2 = s2[s] / cnt[s]
        out_q[s] = (s4[s] / cnt[s]) / (m2 * m2)


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _coarse(pv, t, g, dim, m, mass, species, temp_mix):
    """Homogeneity indices on an m^d coarse grid at time t: the kinetic energy
    of the coarse-grained flow over its value for independent particles (1
    when homogeneous; ``temp_mix`` the mass-weighted mean temperature
    sum m_i T_i / sum m_i, as a cell's momentum has the variance d sum m_i T_i,
    whatever the species' temperatures), and the variance of the cells' solid
    volumes over its value for independent particles, sum v_i^2 / cells (the
    variance-to-mean ratio of the cell counts for one size; volumes, so that a
    large particle, which excludes many small ones, weighs as much as them)."""
    ncell = m ** dim
    cm = np.zeros(ncell)
    cn = np.zeros(ncell)
    cp = np.zeros((ncell, 3))
    inv = np.empty(3)  # coarse cells per unit length (no division per particle)
    for k in range(3):
        inv[k] = m / g[k]
    vsq = 0.0
    n = pv.shape[0]
    for i in range(n):
        idx = 0
        dt = t - pv[i, 6]
        for k in range(dim):
            # the coarse cell along k of the position at t, wrapped into the box
            ck = int(math.floor((pv[i, k] + pv[i, 3 + k] * dt) * inv[k]))
            if ck < 0 or ck >= m:  # rare: no integer division otherwise
                ck %= m
            idx = idx * m + ck
        mi = mass[species[i]]
        r = pv[i, 7]
        vi = r * r * r if dim == 3 else r * r  # the particle's volume, up to a constant
        cm[idx] += mi
        cn[idx] += vi
        vsq += vi * vi
        for k in range(dim):
            cp[idx, k] += mi * pv[i, 3 + k]
    ptot = np.zeros(3)
    mt = 0.0
    for c in range(ncell):
        mt += cm[c]
        for k in range(dim):
            ptot[k] += cp[c, k]
    eflow = 0.0
    filled = 0
    for c in range(ncell):
        if cm[c] > 0.0:
            filled += 1
            for k in range(dim):
                w = cp[c, k] - cm[c] * ptot[k] / mt
                eflow += w * w / (2.0 * cm[c])
    flow = eflow / (0.5 * dim * temp_mix * max(filled - 1, 1))
    mean = 0.0
    for c in range(ncell):
        mean += cn[c]
    mean /= ncell
    var = 0.0
    for c in range(ncell):
        var += (cn[c] - mean) ** 2
    return flow, var / vsq


@njit(cache=True, fastmath=FAST, error_model="numpy")
def spatial_sort(pv, species, cnt, kick_t, tlast, cell, cc, head, occ, nxt, prv, ev_p, ev_cnt,
                 cand_t, cand_p, cand_cnt, tk, tw, clock, g, ig):
    """Renumber the particles in the order of their cells (a counting sort on
    the cell index, so that neighbours in space are near in memory), then
    rebuild the cell lists and the calendar at the clock's time."""
    perm = _cell_order(cell, head.shape[0])
    pv[:] = pv[perm]
    species[:] = species[perm]
    cnt[:] = cnt[perm]
    kick_t[:] = kick_t[perm]
    tlast[:] = tlast[perm]
    rebuild(pv, cell, cc, head, occ, nxt, prv, cnt, ev_p, ev_cnt, cand_t, cand_p, cand_cnt,
            kick_t, tk, tw, clock, g, ig)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _rescan(lists, fetch, i, skip, t, pv, ctr, nbr, nn, cc, head, occ, nxt, cnt, ev_p, ev_cnt,
            cand_t, cand_p, cand_cnt, kick_t, tk, tw, g, ig, top=False):
    """Schedule i (at time t) afresh: from its neighbour list, or from its 3^d cells.
    ``skip``: the partner of the collision (or of the receding pair) that i has just
    had, or -1: the two recede, so their pair is not tested again (as in
    FSmallenburg/EDMD; the test would find no contact, unless the rounded normal
    velocity of a grazing collision still approaches: then the next full rescan of
    either finds the pair overlapping by rounding errors and collides it at once)."""
    if lists:
        _schedule(i, skip, t, pv, ctr, nbr, nn, cnt, ev_p, ev_cnt, kick_t, tk, tw, g)
        return
    dtc, pc = _full_scan(pv, cc, head, occ, nxt, cnt, fetch, i, skip, t, g, ig)
    if pc >= 0:
        cand_cnt[np.uint64(i)] = cnt[np.uint64(pc)]
    _finish(i, t, pv, cc, g, ig, cnt, ev_p, ev_cnt, cand_t, cand_p, kick_t, tk, tw, dtc, pc,
            top)


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _look_ahead(lists, pv, nbr, cc, cnt, ev_p, ev_cnt, cand_t, cand_p, cand_cnt, kick_t, tk,
                tw):
    """Start fetching the data of the particle of the next event into the cache
    while this one runs: the next event is most likely the earliest of the
    subtrees that the root's winner beat in the top LOOK levels of the event
    tree (the next event is there with probability 1 - 4^-LOOK; prefetches
    only: no effect on results).  Returns that particle (unsigned)."""
    leaf0 = first_leaf(tw.shape[0])
    w = tw[ROOT]
    sl = ROOT
    best = INF
    u = np.uint64(w)
    for _ in range(LOOK):
        if sl >= leaf0:
            break
        b = (sl - 2) << 2
        down = b
        for q in range(4):
            x = np.uint64(b + q)
            on = tw[x] == w  # the winner's side
            down = b + q if on else down
            kq = INF if on else tk[x]
            if kq < best:
                best = kq
                u = np.uint64(tw[x])
        sl = down
    _prefetch(pv, u, 0)
    _prefetch(pv, u, 7)
    _prefetch1(ev_p, u)
    _prefetch1(ev_cnt, u)
    _prefetch1(cnt, u)
    _prefetch1(tk, np.uint64(leaf0) + u)
    _prefetch1(kick_t, u)
    if lists:
        _prefetch(nbr, u, 0)
        _prefetch(nbr, u, nbr.shape[1] - 1)
    else:
        _prefetch(cc, u, 0)
        _prefetch1(cand_t, u)
        _prefetch1(cand_p, u)
        _prefetch1(cand_cnt, u)
    return u


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _fetch_cells(cc, head, i, ig):
    """Start fetching the cell-list heads of the 3^d cells around i (prefetches)."""
    u = np.uint64(i)
    cx, cy, cz = cc[u, 0], cc[u, 1], cc[u, 2]
    z2 = _wrapc(cz + ig[3], ig[2])
    for ox in range(-1, 2):
        x2 = _wrapc(cx + ox, ig[0])
        for oy in range(-1, 2):
            y2 = _wrapc(cy + oy, ig[1])
            _prefetch1(head, np.uint64((x2 * ig[1] + y2) * ig[2] + z2))


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _fetch_rows(pv, cc, head, nxt, i, ig, links):
    """Start fetching the row of the first particle in each of the 3^d cells
    around i, and with ``links`` its link to the next (prefetches; the heads
    should be in the cache already)."""
    u = np.uint64(i)
    cx, cy, cz = cc[u, 0], cc[u, 1], cc[u, 2]
    for ox in range(-1, 2):
        x2 = _wrapc(cx + ox, ig[0])
        for oy in range(-1, 2):
            y2 = _wrapc(cy + oy, ig[1])
            base = (x2 * ig[1] + y2) * ig[2]
            for oz in range(ig[3], ig[4] + 1):
                h = head[np.uint64(base + _wrapc(cz + oz, ig[2]))]
                if h >= 0:
                    _prefetch(pv, np.uint64(h), 0)
                    _prefetch(pv, np.uint64(h), 7)
                    if links:
                        _prefetch1(nxt, np.uint64(h))


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _fetch_path(tk, tw, i):
    """Start fetching the lowest PATH levels of particle i's path in the event
    tree (its leaf's group of four, their parent's, ...), which the rescheduling
    of i walks (prefetches)."""
    c = np.uint64(first_leaf(tw.shape[0]) + i)
    for _ in range(PATH):
        b = c & ~np.uint64(3)
        _prefetch1(tk, b)
        _prefetch1(tw, b)
        c = (c >> np.uint64(2)) + np.uint64(2)


# ------------------------------------------------------------- main loop
@njit(cache=True, fastmath=FAST, error_model="numpy", _nrt=False)
def _events(lists_t, pv, ctr, nbr, nn, species, cnt, ev_p, ev_cnt, cand_t, cand_p, cand_cnt,
            kick_t, tlast, cell, cc, head, occ, nxt, prv, tk, tw, rng, clock, counts, tally,
            vir, mass, alpha, g, ig, fpar, ipar, zx, zr, target, scr_j, scr_d):
    """The events of ``_steps`` until ``target`` collisions (or no event is left):
    0; or 1 when a spatial sort is due first (then ``_steps`` sorts and calls again).
    Compiled without numba's reference counting (``_nrt=False``; it allocates
    nothing and calls nothing that does): each array handed to an inlined helper
    would otherwise cost an atomic increment and decrement of its count, about 160
    calls per collision at packing 0.1 (callgrind; docs/md.md, Speed).  The RNG
    state is read from ``rng`` and written back.  ipar[8] != 0: each event
    starts fetching the data of the next event's particle (``_look_ahead``),
    the partner's row, the lowest levels of both particles' paths in the event
    tree (``_fetch_path``) and the cell-list heads around both particles
    (``_fetch_cells``) or the rows of its neighbours into the cache; with cell
    scans, before the rescans, the cell-list heads around the likely next
    event's particle, its species and time of last collision, and its
    partner's row, counter, cell coordinates, species, time of last collision
    and kick time; during each scan, the counter of every new best candidate
    (read when the scan ends); at its end the cell-list heads around the next
    event's particle or the neighbour list of its partner.  Some of these
    repeat a prefetch of the event before (the partner's row, path and cell
    coordinates, the next particle's heads): leaving the repeats out was
    slower (paired 0.969 at 10^6 particles, docs/md.md, *The side-data
    round*), a line asked for one event early being often evicted from this
    machine's small share of the cache.  ipar[8] == 2 (cell scans at higher packing):
    also the rows of the first particle in each of those cells
    (``_fetch_rows``), and between the rescans of a colliding pair those of
    the partner's cells; ipar[8] == 3: and their links to the next particle
    of the cell; prefetches only, no effect on results."""
    lists = len(lists_t) > 0  # a constant of the compiled variant
    fetch = ipar[8] != 0
    rows = ipar[8] > 1
    links = ipar[8] > 2
    mode = ipar[0]
    dim = ipar[1]
    L0, L1, L2 = g[0], g[1], g[2]
    kick_sd = math.sqrt(fpar[1] / fpar[2]) if mode == MODE_WHITE_NOISE else 0.0
    rate = fpar[2]
    tc = fpar[4]
    sort_every = ipar[6]
    s0, s1, s2, s3 = rng[0], rng[1], rng[2], rng[3]
    due = 0
    while tally[T_COLL] < target:
        i = tw[ROOT]
        iu = np.uint64(i)  # indices >= 0: no wrap-around code
        t = tk[ROOT]
        if t == INF:
            break
        tally[T_EVENTS] += 1
        u_next = iu
        if fetch:
            u_next = _look_ahead(lists, pv, nbr, cc, cnt, ev_p, ev_cnt, cand_t, cand_p,
                                 cand_cnt, kick_t, tk, tw)
            _fetch_path(tk, tw, i)
            if not lists:
                _fetch_cells(cc, head, i, ig)
                if rows:
                    _fetch_rows(pv, cc, head, nxt, i, ig, links)
            else:  # the rows of i's neighbours (its list is in the cache)
                for q in range(nn[iu]):
                    _prefetch(pv, np.uint64(nbr[iu, q]), 0)
        p = ev_p[iu]
        # the particles to schedule afresh after this event (-1: none), at one
        # call site of _rescan, so that numba inlines its code once: with four
        # sites a cold compile took 100 s (cells) and 85 s (lists), with one
        # 41 s and 27 s, at the same speed (docs/md.md, Speed)
        r0 = i
        r1 = -1
        if p >= 0:
            if fetch:
                _prefetch(pv, np.uint64(p), 0)
                _prefetch(pv, np.uint64(p), 7)
                _fetch_path(tk, tw, p)
                if not lists:  # cc has no rows with neighbour lists
                    _prefetch(cc, np.uint64(p), 0)
            _advance(pv, i, t)
            if cnt[np.uint64(p)] != ev_cnt[iu]:
                tally[T_INVALID] += 1  # stale: i is rescheduled
            else:
                j = p
                ju = np.uint64(j)
                if fetch and not lists:
                    _fetch_cells(cc, head, j, ig)
                _advance(pv, j, t)
                dx = _wrap(pv[ju, 0] - pv[iu, 0], L0)
                dy = _wrap(pv[ju, 1] - pv[iu, 1], L1)
                dz = _wrap(pv[ju, 2] - pv[iu, 2], L2)
                inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
                nx = dx * inv
                ny = dy * inv
                nz = dz * inv
                b = ((pv[ju, 3] - pv[iu, 3]) * nx + (pv[ju, 4] - pv[iu, 4]) * ny
                     + (pv[ju, 5] - pv[iu, 5]) * nz)
                if b < 0.0:
                    si = species[iu]
                    sj = species[ju]
                    a = alpha[si, sj]
                    if a < 1.0 and (t - tlast[iu] < tc or t - tlast[ju] < tc):
                        a = 1.0
                        tally[T_TC] += 1
                    tlast[iu] = t
                    tlast[ju] = t
                    mi = mass[si]
                    mj = mass[sj]
                    f = (1.0 + a) * b / (mi + mj)
                    fi = mj * f
                    fj = mi * f
                    pv[iu, 3] += fi * nx
                    pv[iu, 4] += fi * ny
                    pv[iu, 5] += fi * nz
                    pv[ju, 3] -= fj * nx
                    pv[ju, 4] -= fj * ny
                    pv[ju, 5] -= fj * nz
                    vir[0] -= (pv[iu, 7] + pv[ju, 7]) * mi * fi
                    cnt[iu] += 1
                    cnt[ju] += 1
                    if si <= sj:
                        counts[si, sj] += 1
                    else:
                        counts[sj, si] += 1
                    tally[T_COLL] += 1
                else:
                    tally[T_RECEDE] += 1
                r1 = j
        elif p == KICK:
            tally[T_KICKS] += 1
            _advance(pv, i, t)
            for k in range(dim):
                z, s0, s1, s2, s3 = _normal(s0, s1, s2, s3, zx, zr)
                pv[i, 3 + k] += kick_sd * z
            r, s0, s1, s2, s3 = _next(s0, s1, s2, s3)
            kick_t[i] = t - math.log(1.0 - _unit(r)) / rate
            cnt[i] += 1
        elif p == SHELL:
            # shell exit: new shell, new neighbours
            tally[T_CROSS] += 1
            _advance(pv, i, t)
            _reshell(i, pv, ctr, nbr, nn, cell, head, nxt, prv, g, ig, scr_j, scr_d, tally)
        else:
            # cell crossing
            tally[T_CROSS] += 1
            _advance(pv, i, t)
            code = CROSS - p
            ax = code // 2
            up = (code % 2) == 1
            c3 = cc[iu, ax]
            if up:
                c3 += 1
                if c3 >= ig[ax]:
                    c3 = 0
                    pv[iu, ax] -= g[ax]
            else:
                c3 -= 1
                if c3 < 0:
                    c3 = ig[ax] - 1
                    pv[iu, ax] += g[ax]
            cc[iu, ax] = c3
            c_old = cell[iu]
            c_new = (cc[iu, 0] * ig[1] + cc[iu, 1]) * ig[2] + cc[iu, 2]
            _move_cell(cell, head, nxt, prv, i, c_new)
            if head[np.uint64(c_old)] < 0:
                _occ_set(occ, c_old, False)
            _occ_set(occ, c_new, True)
            # only the new layer is scanned while i's candidate is valid or i has
            # none: every other pair of the old cells is then one that does not
            # collide, one later than the candidate, or one the other particle
            # found when its velocity last changed or it came near (its own
            # candidate, or behind an earlier one).  A stale candidate may hide
            # the second best: then all 3^d cells (docs/md.md, Algorithm).
            pc = cand_p[iu]
            if pc < 0 or (cnt[np.uint64(pc)] == cand_cnt[iu] and cand_t[iu] >= t):
                dtc = cand_t[iu] - t if pc >= 0 else INF
                dtc, pc = _layer_scan(pv, cc, head, occ, nxt, cnt, fetch, i, t, g, ig, ax, up, dtc,
                                      pc)
                if pc >= 0:
                    cand_cnt[iu] = cnt[np.uint64(pc)]
                _finish(i, t, pv, cc, g, ig, cnt, ev_p, ev_cnt, cand_t, cand_p, kick_t,
                        tk, tw, dtc, pc, True)
                r0 = -1
        if fetch and not lists and u_next != iu:
            # the likely next event's particle: its cell heads, its partner's data,
            # while the rescans run (its row and cc were asked for at the start)
            _fetch_cells(cc, head, u_next, ig)
            q = ev_p[u_next]
            if q >= 0:
                qu = np.uint64(q)
                _prefetch(pv, qu, 0)
                _prefetch(pv, qu, 7)
                _prefetch1(cnt, qu)
                _prefetch(cc, qu, 0)
                _prefetch1(species, qu)
                _prefetch1(tlast, qu)
                _prefetch1(kick_t, qu)
            _prefetch1(species, u_next)
            _prefetch1(tlast, u_next)
        rs = r1  # each of a colliding pair skips the other
        while r0 >= 0:
            _rescan(lists, fetch, r0, rs, t, pv, ctr, nbr, nn, cc, head, occ, nxt, cnt, ev_p,
                    ev_cnt, cand_t, cand_p, cand_cnt, kick_t, tk, tw, g, ig, r0 == i)
            rs = r0
            r0 = r1
            r1 = -1
            if rows and not lists and r0 >= 0:  # the partner's cells (heads asked for)
                _fetch_rows(pv, cc, head, nxt, r0, ig, links)
        clock[0] = t
        if fetch and not lists:
            # the next event's particle is the root now: its cell heads
            k_next = tw[ROOT]
            _fetch_cells(cc, head, k_next, ig)
            q = ev_p[np.uint64(k_next)]
            if q >= 0:
                _prefetch(cc, np.uint64(q), 0)
        elif fetch:
            # the next event's partner's neighbour list
            k_next = tw[ROOT]
            q = ev_p[np.uint64(k_next)]
            if q >= 0:
                _prefetch(nbr, np.uint64(q), 0)
                _prefetch(nbr, np.uint64(q), nbr.shape[1] - 1)
        if sort_every > 0 and tally[T_COLL] >= (tally[T_SORT] + 1) * sort_every:
            due = 1
            break
    rng[0], rng[1], rng[2], rng[3] = s0, s1, s2, s3
    return due


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _steps(lists_t, pv, ctr, nbr, nn, species, cnt, ev_p, ev_cnt, cand_t, cand_p, cand_cnt,
           kick_t, tlast, cell, cc, head, occ, nxt, prv, tk, tw, rng, clock, counts, tally,
           hist, vir, mass, alpha, g, ig, fpar, ipar, zx, zr, n_steps, k0, rec_t, rec_T, rec_q,
           rec_vir, rec_T0, rec_flow, rec_dens, rec_c):
    """Run ``n_steps`` steps of ``fpar[0]`` collisions per particle each.

    At each step's end: the species temperatures and q about the centre of
    mass, the collisional virial of the step and (from step ipar[9] on) the
    homogeneity indices are recorded; then the heating's global action (white
    noise: centre-of-mass velocity removed every ipar[3] steps; free cooling: velocities rescaled to
    the target temperature once the mixture temperature fell below a
    quarter of it) with a full rebuild of the event calendar.  ``lists_t`` is
    an empty or a one-element tuple: its length, a constant of the compiled
    type, makes ``lists`` a constant, so that each of the two variants is
    compiled with only its own code (``run_steps`` passes it from ipar[7]).
    lists: neighbour lists (ctr, nbr, nn; shell exits) instead of the cell
    scans (cc, cand_*; cell crossings).  Stops early if a neighbour list
    overflows (tally[T_OVERFLOW] > 0).  The events themselves are run by
    ``_events`` (no reference counting); this function makes the scratch
    arrays, does the spatial sorts it asks for and the step ends.
    """
    lists = len(lists_t) > 0  # a constant of the compiled variant
    n = pv.shape[0]
    ns = mass.shape[0]
    mode = ipar[0]
    dim = ipar[1]
    step = fpar[0]
    t_target = fpar[3]
    hw = fpar[5]
    nbins = hist.shape[1]
    half = nbins // 2
    hsc = np.empty(ns)
    outT = np.empty(ns)
    outq = np.empty(ns)
    ucom = np.empty(3)
    scr_j = np.empty(n if lists else 1, dtype=np.int32)  # scratch of _reshell
    scr_d = np.empty(n if lists else 1)
    for ks in range(n_steps):
        if tally[T_OVERFLOW] > 0:
            break
        kstep = k0 + ks
        target = np.int64(math.floor((kstep + 1) * step * n * 0.5 + 0.5))
        vir[0] = 0.0
        while _events(lists_t, pv, ctr, nbr, nn, species, cnt, ev_p, ev_cnt, cand_t, cand_p,
                      cand_cnt, kick_t, tlast, cell, cc, head, occ, nxt, prv, tk, tw, rng, clock,
                      counts, tally, vir, mass, alpha, g, ig, fpar, ipar, zx, zr, target, scr_j,
                      scr_d) == 1:
            tally[T_SORT] += 1
            if lists:
                spatial_sort_lists(pv, ctr, nbr, nn, species, cnt, kick_t, tlast, cell,
                                   head, nxt, prv, ev_p, ev_cnt, tk, tw, clock, g,
                                   tally)
            else:
                spatial_sort(pv, species, cnt, kick_t, tlast, cell, cc, head, occ, nxt, prv,
                             ev_p, ev_cnt, cand_t, cand_p, cand_cnt, tk, tw, clock,
                             g, ig)
        # ---- end of step: record
        t = clock[0]
        _snapshot(pv, species, mass, ns, dim, outT, outq, ucom)
        for s in range(ns):
            rec_T[ks, s] = outT[s]
            rec_q[ks, s] = outq[s]
        # mixture temperature (number weighted)
        tmix = 0.0
        for i in range(n):
            tmix += outT[species[i]]
        tmix /= n
        rec_t[ks] = t
        rec_vir[ks] = vir[0]
        for a in range(ns):
            for b in range(ns):
                rec_c[ks, a, b] = counts[a, b]
        rec_T0[ks] = clock[1]
        flow = dens = 0.0  # the indices are averaged over the late steps only
        if kstep >= ipar[9]:
            # the flow index's scale: the mass-weighted temperature (see _coarse)
            tflow = 0.0
            mtot = 0.0
            for i in range(n):
                tflow += mass[species[i]] * outT[species[i]]
                mtot += mass[species[i]]
            flow, dens = _coarse(pv, t, g, dim, ipar[5], mass, species, tflow / mtot)
        rec_flow[ks] = flow
        rec_dens[ks] = dens
        if ipar[4] != 0 and kstep >= ipar[2]:
            # bin floor(w hsc[s]) + nbins/2 of each velocity component w about
            # the centre of mass, bins of 2 hw / nbins thermal speeds
            # v0 = sqrt(2 T_s / m_s) (the DSMC engine's binning; one scale per
            # species, no division per particle)
            for s in range(ns):
                hsc[s] = nbins / (2.0 * hw * math.sqrt(2.0 * outT[s] / mass[s]))
            for i in range(n):
                s = species[i]
                sc = hsc[s]
                for k in range(dim):
                    b_ = int(math.floor((pv[i, 3 + k] - ucom[k]) * sc)) + half
                    if 0 <= b_ < nbins:
                        hist[s, b_] += 1.0
        again = False
        if mode == MODE_WHITE_NOISE and ipar[3] > 0 and (kstep + 1) % ipar[3] == 0:
            for i in range(n):
                _advance(pv, i, t)  # positions at t with the old velocities
                for k in range(dim):
                    pv[i, 3 + k] -= ucom[k]
            again = True
        elif mode == MODE_FREE_COOLING and tmix < 0.25 * t_target:
            f = math.sqrt(t_target / tmix)
            for i in range(n):
                _advance(pv, i, t)
                for k in range(dim):
                    pv[i, 3 + k] = (pv[i, 3 + k] - ucom[k]) * f
            tmix = t_target
            again = True
        clock[1] = tmix
        if again:
            tally[T_REBUILD] += 1
            if lists:  # the shells stay; only the events change
                reschedule(pv, ctr, nbr, nn, cnt, ev_p, ev_cnt, kick_t, tk, tw, clock, g,
                           tally)
            else:
                rebuild(pv, cell, cc, head, occ, nxt, prv, cnt, ev_p, ev_cnt, cand_t, cand_p,
                        cand_cnt, kick_t, tk, tw, clock, g, ig)


#: the event loop is compiled once per scheme (cell scans or neighbour lists),
#: each variant with only its own code: one loop holding both schemes ran
#: 10-17 % slower with neighbour lists, 2-6 % with cell scans (docs/md.md, Speed)
def run_steps(*args):
    """Run ``n_steps`` steps: ``_steps`` with the same arguments (all but its
    first), compiled for the scheme ``ipar[7]`` (neighbour lists or cell
    scans)."""
    return _steps((0,) if args[_IPAR][7] != 0 else (), *args)


#: position of ipar in run_steps' arguments
_IPAR = list(inspect.signature(_steps.py_func).parameters).index("ipar") - 1


# ------------------------------------------------------------ diagnostics
@njit(cache=True, fastmath=FAST, error_model="numpy")
def _positions(pv, t, g):
    n = pv.shape[0]
    pos = np.empty((n, 3))
    for i in range(n):
        for k in range(3):
            x = pv[i, k] + pv[i, 3 + k] * (t - pv[i, 6])
            pos[i, k] = x - g[k] * math.floor(x / g[k])
    return pos


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _grid(pos, g, rc):
    """Cells of width >= rc (one cell along an axis shorter than 3 rc):
    returns (nc, order, start) of a counting sort of the particles by cell."""
    n = pos.shape[0]
    nc = np.empty(3, dtype=np.int64)
    for k in range(3):
        m = int(g[k] // rc)
        nc[k] = m if m >= 3 else 1
    ncell = nc[0] * nc[1] * nc[2]
    cid = np.empty(n, dtype=np.int64)
    start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        for k in range(3):
            ck = int(pos[i, k] / g[k] * nc[k])
            if ck >= nc[k]:
                ck = nc[k] - 1
            c = c * nc[k] + ck
        cid[i] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return nc, order, start


@njit(cache=True, inline="always", fastmath=FAST, error_model="numpy")
def _near_range(sp, ss, q0, lo, hi, g, best, width, nbins, hist):
    """The pairs (q0, q) for q in [lo, hi) of the cell-ordered rows sp (x, y, z,
    radius) and species ss: the smallest gap ``best`` so far, updated, and the
    histogram of the gaps below ``width``; the square root only for a pair that
    can count: r < sigma (1 + max(best, width))."""
    x0, y0, z0, r0 = sp[q0, 0], sp[q0, 1], sp[q0, 2], sp[q0, 3]
    # the bound's factor at the range's start: best only decreases, so it
    # stays a bound (a pair it lets through is tested exactly below)
    f = (1.0 + max(best, width)) * (1.0 + 1e-9)
    L0, L1, L2 = g[0], g[1], g[2]
    for q in range(lo, hi):
        dx = _wrap(sp[q, 0] - x0, L0)
        dy = _wrap(sp[q, 1] - y0, L1)
        dz = _wrap(sp[q, 2] - z0, L2)
        lim = (r0 + sp[q, 3]) * f
        d2 = dx * dx + dy * dy + dz * dz
        if d2 >= lim * lim:
            continue
        s = r0 + sp[q, 3]
        x = math.sqrt(d2) / s - 1.0
        if x < best:
            best = x
        if nbins > 0 and 0.0 <= x < width:
            a = ss[q0]
            b = ss[q]
            if a > b:
                a, b = b, a
            hist[a, b, int(x / width * nbins)] += 1.0
    return best


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _near_pairs(pv, species, t, g, rc, ns, width, nbins, hist):
    """Smallest (r_ij - sigma_ij)/sigma_ij over the pairs closer than rc, and
    (if nbins > 0) the histogram of r/sigma_ij - 1 in [0, width) per species
    pair (upper triangle) added to ``hist`` (ns, ns, nbins)."""
    pos = _positions(pv, t, g)
    nc, order, start = _grid(pos, g, rc)
    n = pos.shape[0]
    # the particles' positions, radii and species in cell order (contiguous
    # loads); each pair of cells once: a cell with the half of its 3^d
    # neighbours after it, taken by columns along z (the cells of a column are
    # one range of rows): the own column's next cell, and the 3 cells around
    # the cell's z in each of the columns after its own in the order of the
    # offsets (ox, oy) (the offsets map to distinct cells as an axis has 1 or
    # at least 3 cells); the pairs within a cell as (q0, q) with q > q0 in
    # cell order.  A cell away from the z faces thus takes 1 + 4 ranges of
    # rows from 5 lookups (13 cells looked up and merged one by one made the
    # whole sample 1.7 times as slow at packing 0.1, where most cells are
    # empty; docs/md.md, *The measurements round*).
    sp = np.empty((n, 4))
    ss = np.empty(n, dtype=np.int64)
    for q in range(n):
        i = order[q]
        sp[q, 0], sp[q, 1], sp[q, 2], sp[q, 3] = pos[i, 0], pos[i, 1], pos[i, 2], pv[i, 7]
        ss[q] = species[i]
    n0, n1, n2 = nc[0], nc[1], nc[2]
    fwd = np.empty((4, 2), dtype=np.int64)  # the columns after (0, 0)
    nf = 0
    for ox in range(-1 if n0 > 1 else 0, 2 if n0 > 1 else 1):
        for oy in range(-1 if n1 > 1 else 0, 2 if n1 > 1 else 1):
            if ox > 0 or (ox == 0 and oy > 0):
                fwd[nf, 0], fwd[nf, 1] = ox, oy
                nf += 1
    rlo = np.empty(10, dtype=np.int64)  # ranges of rows of a cell's forward cells
    rhi = np.empty(10, dtype=np.int64)
    best = INF
    cx, cy, cz = 0, 0, -1  # the cell's coordinates, counted along (no divisions:
    for c in range(n0 * n1 * n2):  # they were 0.4 of 1.4 ms at 10,976, packing 0.1)
        cz += 1
        if cz == n2:
            cz = 0
            cy += 1
            if cy == n1:
                cy = 0
                cx += 1
        a, b = start[c], start[c + 1]
        if a == b:
            continue
        own = b  # the cell's own rows after q0 reach up to here
        nr = 0
        if n2 > 1:  # the next cell of the own column
            if cz + 1 < n2:
                own = start[c + 2]
            else:
                rlo[nr], rhi[nr] = start[c + 1 - n2], start[c + 2 - n2]
                nr += 1
        for k in range(nf):
            cb = (_wrapc(cx + fwd[k, 0], n0) * n1 + _wrapc(cy + fwd[k, 1], n1)) * n2
            if n2 == 1:
                rlo[nr], rhi[nr] = start[cb], start[cb + 1]
                nr += 1
            elif 0 < cz < n2 - 1:
                rlo[nr], rhi[nr] = start[cb + cz - 1], start[cb + cz + 2]
                nr += 1
            elif cz == 0:
                rlo[nr], rhi[nr] = start[cb], start[cb + 2]
                rlo[nr + 1], rhi[nr + 1] = start[cb + n2 - 1], start[cb + n2]
                nr += 2
            else:
                rlo[nr], rhi[nr] = start[cb + n2 - 2], start[cb + n2]
                rlo[nr + 1], rhi[nr + 1] = start[cb], start[cb + 1]
                nr += 2
        for q0 in range(a, b):
            best = _near_range(sp, ss, q0, q0 + 1, own, g, best, width, nbins, hist)
            for r in range(nr):
                best = _near_range(sp, ss, q0, rlo[r], rhi[r], g, best, width, nbins, hist)
    return best
