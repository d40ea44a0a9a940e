"""The bond table of solid particles (Solenthaler 2007 §Elastic Bodies, "body
neighbours"), in one place so that fracture and phase change edit it the same way.

CSR over the particles' output index (pid) with room to grow: particle p owns the slots
offsets[p]:offsets[p+1]; a slot is a bond while ``active``. Slots are made at the start
for the bonds within h of the same body key, plus ``slack`` free slots per particle for
bonds that phase change adds later (solidification bonds a particle to every solid
particle within h). Removing a bond (fracture, melting) clears ``active`` on both of its
slots, which become free; adding one takes a free slot at each end. No table is ever
rebuilt during a run, so the reference vectors x_ij of existing bonds (the bodies' rest
shape) are kept.
"""

import numpy as np
from numba import njit

from ..registry import PID, TABLE

# particles closer than this fraction of h are not bonded: a bond's reference vector
# x_ij divides the kernel gradient (elastic.py), and at |x_ij| = 0 it is 0/0
COINCIDENT = 1e-6


@njit(cache=True)
def _bond_pairs(x, key, order, off, end, nbr, h, fill, counts, offsets, bnbr, x0):
    """The bonds of each point i (pid order): its pair-list neighbours j (rows of
    neighbour_list.points_list: row k is point order[k]) of the same key, not
    coincident. Counts them into ``counts``, or, with ``fill``, writes them from
    offsets[i] on in the row's order (neighbour pid, x_ij)."""
    h2 = h * h
    eps2 = (COINCIDENT * h) ** 2
    for k in range(order.shape[0]):
        i = order[k]
        if key[i] < 0:
            continue
        b = offsets[i]
        for e in range(off[k], end[k]):
            j = order[nbr[e]]
            if key[j] != key[i]:
                continue
            d0 = x[0, i] - x[0, j]
            d1 = x[1, i] - x[1, j]
            d2 = x[2, i] - x[2, j]
            if eps2 < d0 * d0 + d1 * d1 + d2 * d2 < h2:
                if fill:
                    bnbr[b] = j
                    x0[0, b] = d0
                    x0[1, b] = d1
                    x0[2, b] = d2
                    b += 1
                else:
                    counts[i] += 1


@njit(cache=True)
def _reverse(offsets, nbr, active, rev):
    """rev[b] = index of the bond j -> i for bond b = i -> j (bonds are symmetric)."""
    n = offsets.shape[0] - 1
    for i in range(n):
        for b in range(offsets[i], offsets[i + 1]):
            if not active[b]:
                continue
            j = nbr[b]
            for c in range(offsets[j], offsets[j + 1]):
                if active[c] and nbr[c] == i:
                    rev[b] = c
                    break


class Bonds:
    """The bond table, CSR over pid (all arrays contiguous).

    offsets : (N+1,) int64; the slots of particle p are offsets[p]:offsets[p+1].
    nbr : (B,) int64, pid of the neighbour (-1 in a slot never used).
    rev : (B,) int64, index of the reverse bond.
    x0 : (3, B) float64, reference vector x_ij = r_i - r_j (m).
    active : (B,) bool, False for free slots (never used, broken, melted).
    vol : (N,) float64, body volume (m^3), 0 for particles without bonds.
    d : (3, B) float64, v_j K_i grad W(x_ij) (1/m).
    vd, vd_rev : (3, B) float64, v_i d_ij and v_j d_ji (m^2): the force's two factors of
        bond b laid out along b, so that the force loop reads them in sequence.
    """

    # per-particle arrays (sim/registry.py); the rest are per bond slot
    PARTICLE_ARRAYS = {"vol": (PID, TABLE)}

    def __init__(self, offsets, nbr, x0, active=None):
        self.offsets = offsets
        self.nbr = nbr
        self.x0 = x0
        self.active = np.ones(len(nbr), dtype=np.bool_) if active is None else active
        self.rev = np.full(len(nbr), -1, dtype=np.int64)
        _reverse(offsets, nbr, self.active, self.rev)
        n = len(offsets) - 1
        self.vol = np.zeros(n)
        self.d = np.zeros_like(x0)
        self.vd = np.zeros_like(x0)
        self.vd_rev = np.zeros_like(x0)

    @property
    def count(self):
        return int(self.active.sum())


def bond_table(x, key, h, capacity=None):
    """Bonds between particles with equal ``key`` >= 0 closer than ``h``.

    x : (3, N) positions in pid order (m); key : (N,) int, the body a particle may bond
    within (its object id for elastic particles, -1 for the rest).
    capacity : (N,) int or None, slots per particle (at least its bonds; the rest are
        free for bonds added later); None: exactly its bonds.
    """
    from ..neighbours.pair_list import points_list

    x = np.ascontiguousarray(x, dtype=np.float64)
    n = x.shape[1]
    key = np.ascontiguousarray(key, dtype=np.int64)
    if n == 0 or (not np.any(key >= 0) and capacity is None):
        return Bonds(np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64),
                     np.zeros((3, 0)))
    nl, order = points_list(x, h, x.min(axis=1) - h, x.max(axis=1) + h)
    counts = np.zeros(n, dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int64)
    none = np.zeros(0, dtype=np.int64)
    _bond_pairs(x, key, order, nl.off, nl.end, nl.nbr, h, False, counts, offsets, none,
                np.zeros((3, 0)))
    slots = counts if capacity is None else np.maximum(counts, capacity)
    np.cumsum(slots, out=offsets[1:])
    nbr = np.full(offsets[-1], -1, dtype=np.int64)
    x0 = np.zeros((3, offsets[-1]))
    _bond_pairs(x, key, order, nl.off, nl.end, nl.nbr, h, True, counts, offsets, nbr, x0)
    return Bonds(offsets, nbr, x0, nbr >= 0)


@njit(cache=True)
def _free_slot(offsets, active, p):
    for b in range(offsets[p], offsets[p + 1]):
        if not active[b]:
            return b
    return -1


@njit(cache=True)
def add_bonds(offsets, nbr, rev, x0, active, pi, pj, dx):
    """Add the bonds pi[k] <-> pj[k] with reference vector x_ij = dx[:, k] (m), each in a
    free slot at both ends; pairs already bonded are skipped. Returns the number added
    and the number that found no free slot (left out)."""
    added = 0
    full = 0
    for k in range(pi.shape[0]):
        i, j = pi[k], pj[k]
        dup = False
        for b in range(offsets[i], offsets[i + 1]):
            if active[b] and nbr[b] == j:
                dup = True
                break
        if dup:
            continue
        a = _free_slot(offsets, active, i)
        c = _free_slot(offsets, active, j)
        if a < 0 or c < 0:
            full += 1
            continue
        nbr[a], nbr[c] = j, i
        rev[a], rev[c] = c, a
        for q in range(3):
            x0[q, a] = dx[q, k]
            x0[q, c] = -dx[q, k]
        active[a] = True
        active[c] = True
        added += 1
    return added, full


@njit(cache=True)
def remove_bonds_of(offsets, rev, active, pids):
    """Remove every bond of the particles ``pids`` (both slots); returns how many."""
    removed = 0
    for k in range(pids.shape[0]):
        p = pids[k]
        for b in range(offsets[p], offsets[p + 1]):
            if active[b]:
                active[b] = False
                active[rev[b]] = False
                removed += 1
    return removed


@njit(cache=True)
def partners(offsets, nbr, active, pids):
    """The pids ``pids`` and the pids bonded to them (active bonds), with repeats."""
    k = pids.shape[0]
    for a in range(pids.shape[0]):
        p = pids[a]
        for b in range(offsets[p], offsets[p + 1]):
            if active[b]:
                k += 1
    out = np.empty(k, dtype=np.int64)
    k = 0
    for a in range(pids.shape[0]):
        p = pids[a]
        out[k] = p
        k += 1
        for b in range(offsets[p], offsets[p + 1]):
            if active[b]:
                out[k] = nbr[b]
                k += 1
    return out


@njit(cache=True)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@njit(cache=True)
def _components(offsets, nbr, active, members, out):
    """Union-find over the active bonds between members; the smaller pid becomes the
    root, so numbering roots in pid order numbers components by their smallest pid."""
    n = offsets.shape[0] - 1
    parent = np.arange(n)
    for i in range(n):
        if not members[i]:
            continue
        for b in range(offsets[i], offsets[i + 1]):
            if active[b]:
                j = nbr[b]
                if members[j]:
                    ri, rj = _find(parent, i), _find(parent, j)
                    if ri < rj:
                        parent[rj] = ri
                    elif rj < ri:
                        parent[ri] = rj
    count = 0
    for i in range(n):
        if members[i]:
            r = _find(parent, i)
            if r == i:
                out[i] = count
                count += 1
            else:
                out[i] = out[r]  # r < i: already numbered
        else:
            out[i] = -1
    return count


def components(bonds, members):
    """Connected components of the active bond graph among ``members`` (N,) bool (bonds
    with an end outside are ignored): an id per pid (-1 outside), numbered 0.. in order
    of the smallest pid."""
    n = len(bonds.offsets) - 1
    out = np.empty(n, dtype=np.int32)
    _components(bonds.offsets, bonds.nbr, bonds.active,
                np.ascontiguousarray(members, dtype=np.bool_), out)
    return out
