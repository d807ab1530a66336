"""A case-based memory: stored (state, action) points with a value and an eligibility each.

The function approximator of SARSA-CABA (``agents.sarsa_caba``), after the case-based memory of
Santamaría, Sutton & Ram (1998), *Experiments with reinforcement learning in problems with
continuous state and action spaces*, Adaptive Behavior 6(2) (as summarised by Gomez et al. 2008,
benchmark.md section 4). A **case** i is a point (s_i, u_i) of state–action space (s_i: the
agent's input vector, u_i: its action input, force / action_scale) with a value q_i and an
eligibility e_i. This module keeps the cases and answers the geometric questions; the kernel and
the learning rule live with the agent, except :func:`kernel_estimate`, the reference estimate the
tests hold the agent's compiled one to.

Storage: preallocated arrays, doubled when full (inside compiled code, so a whole episode can stay
in numba), up to a hard ``max_cases`` beyond which :meth:`CaseMemory.add` refuses (and counts the
refusal) rather than exhaust memory.

Spatial index: a uniform grid over the **state** dimensions with cells of side ``cell_side``,
kept in an open-addressing hash table of occupied cells (extended incrementally as cases are
added). Each cell keeps its cases in a contiguous block of a shared pool, a copy of their states
beside their indices, so that a query reads one run of memory per cell rather than chasing
cases scattered over the whole memory; a full block moves to the pool's end at twice its
capacity, and a full pool is rebuilt, compacted, at twice the live size. :meth:`CaseMemory.query`
returns every case with ‖s_i − s‖ ≤ r for any r ≤ cell_side by visiting the 3^n cells around s
(skipping those whose nearest point is farther than r) and checking exact distances: the answer
is exact, not approximate. Its order is deterministic (cells in a fixed offset order, each
cell's cases newest first; the sums an agent forms over the answer depend on it to the last
bit). The action is not gridded: an agent with a discrete action set queries the state once per
step and scores every candidate action against the same candidates.

Eligibility bookkeeping: only cases with non-zero eligibility are visited by the trace updates;
their indices are kept in an *active list* (a case is in it exactly when e_i ≠ 0).

No randomness: the memory is a deterministic function of the sequence of calls.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.experimental import jitclass

__all__ = ["CaseMemory", "kernel_estimate", "new_memory"]

_EMPTY = -1
#: Multipliers of the cell hash (odd 63-bit constants; int64 arithmetic wraps).
_H1 = 0x100000001B3
_H2 = 0x7FB5D329728EA185

_spec = [
    ("n_dims", numba.int64),
    ("size", numba.int64),
    ("max_cases", numba.int64),
    ("refused", numba.int64),
    ("keys", numba.float64[:, :]),
    ("act", numba.float64[:]),
    ("tag", numba.int64[:]),
    ("q", numba.float64[:]),
    ("e", numba.float64[:]),
    ("cell_side", numba.float64),
    ("n_cells", numba.int64),
    ("cell_coord", numba.int64[:, :]),
    ("cell_start", numba.int64[:]),
    ("cell_len", numba.int64[:]),
    ("cell_cap", numba.int64[:]),
    ("pool_keys", numba.float64[:, :]),
    ("pool_idx", numba.int64[:]),
    ("pool_used", numba.int64),
    ("table", numba.int64[:]),
    ("offsets", numba.int64[:, :]),
    ("active", numba.int64[:]),
    ("n_active", numba.int64),
    ("found", numba.int64[:]),
    ("found_d2", numba.float64[:]),
    ("found_w", numba.float64[:]),
    ("n_found", numba.int64),
    ("_base", numba.int64[:]),
    ("_coord", numba.int64[:]),
    ("_lo", numba.float64[:]),
    ("_hi", numba.float64[:]),
]


@jitclass(_spec)
class CaseMemory:  # pragma: no cover - compiled
    """The cases and their grid index (module docstring). Fields, by name:

    ``keys[i]`` s_i, ``act[i]`` u_i, ``tag[i]`` a caller's label (the agent: its action index),
    ``q[i]``, ``e[i]``; ``size`` cases stored; ``active[:n_active]`` the cases with e ≠ 0;
    ``found[:n_found]`` (with ``found_d2``, squared state distances) the last query's answer and
    ``found_w`` a scratch array of the same length the caller may fill.
    """

    def __init__(self, n_dims, cell_side, capacity, max_cases):
        self.n_dims = n_dims
        self.size = 0
        self.max_cases = max_cases
        self.refused = 0
        cap = max(capacity, 16)
        self.keys = np.zeros((cap, n_dims))
        self.act = np.zeros(cap)
        self.tag = np.zeros(cap, dtype=np.int64)
        self.q = np.zeros(cap)
        self.e = np.zeros(cap)
        self.cell_side = cell_side
        self.n_cells = 0
        self.cell_coord = np.zeros((cap, n_dims), dtype=np.int64)
        self.cell_start = np.zeros(cap, dtype=np.int64)
        self.cell_len = np.zeros(cap, dtype=np.int64)
        self.cell_cap = np.zeros(cap, dtype=np.int64)
        self.pool_keys = np.zeros((4 * cap, n_dims))
        self.pool_idx = np.zeros(4 * cap, dtype=np.int64)
        self.pool_used = 0
        self.table = np.zeros(4 * cap, dtype=np.int64)  # cell id + 1; 0 = empty slot
        n_off = 3**n_dims
        self.offsets = np.zeros((n_off, n_dims), dtype=np.int64)
        for o in range(n_off):
            rest = o
            for j in range(n_dims):
                self.offsets[o, j] = rest % 3 - 1
                rest //= 3
        self.active = np.zeros(64, dtype=np.int64)
        self.n_active = 0
        self.found = np.zeros(256, dtype=np.int64)
        self.found_d2 = np.zeros(256)
        self.found_w = np.zeros(256)
        self.n_found = 0
        self._base = np.zeros(n_dims, dtype=np.int64)
        self._coord = np.zeros(n_dims, dtype=np.int64)
        self._lo = np.zeros(n_dims)
        self._hi = np.zeros(n_dims)

    # ------------------------------------------------------------------------ storage

    def capacity(self):
        return self.keys.shape[0]

    def _grow_cases(self):
        cap = self.keys.shape[0]
        new = 2 * cap
        keys = np.zeros((new, self.n_dims))
        keys[:cap] = self.keys
        self.keys = keys
        self.act = _grow_f(self.act, new, 0.0)
        self.q = _grow_f(self.q, new, 0.0)
        self.e = _grow_f(self.e, new, 0.0)
        self.tag = _grow_i(self.tag, new, 0)

    def _grow_cells(self):
        cap = self.cell_coord.shape[0]
        new = 2 * cap
        cc = np.zeros((new, self.n_dims), dtype=np.int64)
        cc[:cap] = self.cell_coord
        self.cell_coord = cc
        self.cell_start = _grow_i(self.cell_start, new, 0)
        self.cell_len = _grow_i(self.cell_len, new, 0)
        self.cell_cap = _grow_i(self.cell_cap, new, 0)
        # rebuild the hash table at 4× the cell capacity (load ≤ 1/4)
        self.table = np.zeros(4 * new, dtype=np.int64)
        for c in range(self.n_cells):
            slot = self._slot_of(self.cell_coord[c])
            while self.table[slot] != 0:
                slot = (slot + 1) & (self.table.shape[0] - 1)
            self.table[slot] = c + 1

    # ------------------------------------------------------------------------ grid

    def _slot_of(self, coord):
        h = 0
        for j in range(coord.shape[0]):
            h = (h ^ coord[j]) * _H1
        h ^= h >> 29
        h *= _H2
        h ^= h >> 32
        return h & (self.table.shape[0] - 1)

    def _cell(self, coord):
        """The cell id of grid coordinates ``coord``, or −1 if no case lies in that cell."""
        mask = self.table.shape[0] - 1
        slot = self._slot_of(coord)
        while True:
            c = self.table[slot] - 1
            if c < 0:
                return _EMPTY
            same = True
            for j in range(self.n_dims):
                if self.cell_coord[c, j] != coord[j]:
                    same = False
                    break
            if same:
                return c
            slot = (slot + 1) & mask

    def _coords(self, s, out):
        for j in range(self.n_dims):
            out[j] = int(math.floor(s[j] / self.cell_side))

    def add(self, s, u, tag, q0):
        """Store the case (s, u) with value ``q0``, eligibility 0. Returns its index, or −1 (and
        counts a refusal) once ``max_cases`` are stored."""
        if self.size >= self.max_cases:
            self.refused += 1
            return _EMPTY
        if self.size == self.keys.shape[0]:
            self._grow_cases()
        i = self.size
        for j in range(self.n_dims):
            self.keys[i, j] = s[j]
        self.act[i] = u
        self.tag[i] = tag
        self.q[i] = q0
        self.e[i] = 0.0
        coord = self._coord
        self._coords(s, coord)
        c = self._cell(coord)
        if c < 0:
            if self.n_cells == self.cell_coord.shape[0]:
                self._grow_cells()
            c = self.n_cells
            self.n_cells += 1
            for j in range(self.n_dims):
                self.cell_coord[c, j] = coord[j]
            slot = self._slot_of(coord)
            while self.table[slot] != 0:
                slot = (slot + 1) & (self.table.shape[0] - 1)
            self.table[slot] = c + 1
        if self.cell_len[c] == self.cell_cap[c]:
            self._move_block(c)
        p = self.cell_start[c] + self.cell_len[c]
        for j in range(self.n_dims):
            self.pool_keys[p, j] = s[j]
        self.pool_idx[p] = i
        self.cell_len[c] += 1
        self.size += 1
        return i

    def _move_block(self, c):
        """Give cell c's full block twice its capacity (4 for a new cell) at the pool's end; a
        pool without room is first rebuilt, compacted, at twice its live size."""
        cap = max(4, 2 * self.cell_cap[c])
        if self.pool_used + cap > self.pool_idx.shape[0]:
            live = cap
            for b in range(self.n_cells):
                live += self.cell_cap[b]
            keys = np.zeros((2 * live, self.n_dims))
            idx = np.zeros(2 * live, dtype=np.int64)
            used = 0
            for b in range(self.n_cells):
                start, m = self.cell_start[b], self.cell_len[b]
                keys[used : used + m] = self.pool_keys[start : start + m]
                idx[used : used + m] = self.pool_idx[start : start + m]
                self.cell_start[b] = used
                used += self.cell_cap[b]
            self.pool_keys = keys
            self.pool_idx = idx
            self.pool_used = used
        start, m = self.cell_start[c], self.cell_len[c]
        new = self.pool_used
        self.pool_keys[new : new + m] = self.pool_keys[start : start + m]
        self.pool_idx[new : new + m] = self.pool_idx[start : start + m]
        self.cell_start[c] = new
        self.cell_cap[c] = cap
        self.pool_used += cap

    def query(self, s, r):
        """Every case with ‖s_i − s‖ ≤ r (state dimensions only; r ≤ cell_side): their indices
        into ``found[:n]``, squared distances into ``found_d2[:n]``. Returns n. Exact."""
        r2 = r * r
        h = self.cell_side
        base, coord, lo, hi = self._base, self._coord, self._lo, self._hi
        for j in range(self.n_dims):
            b = int(math.floor(s[j] / h))
            base[j] = b
            lo[j] = s[j] - b * h  # distance to the cell's lower face
            hi[j] = (b + 1) * h - s[j]
            lo[j] *= lo[j]
            hi[j] *= hi[j]
        n = 0
        for o in range(self.offsets.shape[0]):
            gap = 0.0
            for j in range(self.n_dims):
                off = self.offsets[o, j]
                coord[j] = base[j] + off
                if off < 0:
                    gap += lo[j]
                elif off > 0:
                    gap += hi[j]
            if gap > r2:
                continue  # no point of that cell is within r
            c = self._cell(coord)
            if c < 0:
                continue
            start = self.cell_start[c]
            for p in range(start + self.cell_len[c] - 1, start - 1, -1):  # newest first
                d2 = 0.0
                for j in range(self.n_dims):
                    d = self.pool_keys[p, j] - s[j]
                    d2 += d * d
                if d2 <= r2:
                    if n == self.found.shape[0]:
                        self._grow_found()
                    self.found[n] = self.pool_idx[p]
                    self.found_d2[n] = d2
                    n += 1
        self.n_found = n
        return n

    def append_found(self, i, d2):
        """Append case ``i`` (at squared state distance ``d2``) to the last query's answer."""
        if self.n_found == self.found.shape[0]:
            self._grow_found()
        self.found[self.n_found] = i
        self.found_d2[self.n_found] = d2
        self.n_found += 1

    def _grow_found(self):
        new = 2 * self.found.shape[0]
        self.found = _grow_i(self.found, new, 0)
        self.found_d2 = _grow_f(self.found_d2, new, 0.0)
        self.found_w = _grow_f(self.found_w, new, 0.0)

    # ------------------------------------------------------------------------ eligibility

    def clear_traces(self):
        """e ← 0 (an episode start)."""
        for k in range(self.n_active):
            self.e[self.active[k]] = 0.0
        self.n_active = 0

    def decay_traces(self, factor, threshold):
        """e ← factor·e on every active case; cases whose |e| falls below ``threshold`` get
        e = 0 exactly and leave the active list (keeps the per-step cost bounded)."""
        m = 0
        for k in range(self.n_active):
            i = self.active[k]
            v = self.e[i] * factor
            if abs(v) < threshold:
                self.e[i] = 0.0
            else:
                self.e[i] = v
                self.active[m] = i
                m += 1
        self.n_active = m

    def add_trace(self, i, w):
        """e_i ← e_i + w (accumulating trace); case i joins the active list if it was not in it."""
        if self.e[i] == 0.0 and w != 0.0:
            if self.n_active == self.active.shape[0]:
                self.active = _grow_i(self.active, 2 * self.active.shape[0], 0)
            self.active[self.n_active] = i
            self.n_active += 1
        self.e[i] += w
        if self.e[i] == 0.0:  # cancelled exactly: keep "active ⇔ e ≠ 0"
            self._drop(i)

    def _drop(self, i):
        for k in range(self.n_active):
            if self.active[k] == i:
                self.active[k] = self.active[self.n_active - 1]
                self.n_active -= 1
                return

    def apply_traces(self, step):
        """q_i ← q_i + step·e_i on every active case (step = α δ)."""
        for k in range(self.n_active):
            i = self.active[k]
            self.q[i] += step * self.e[i]


@numba.njit(cache=True)
def _grow_f(a, n, fill):  # pragma: no cover - compiled
    out = np.full(n, fill)
    out[: a.shape[0]] = a
    return out


@numba.njit(cache=True)
def _grow_i(a, n, fill):  # pragma: no cover - compiled
    out = np.full(n, fill, dtype=np.int64)
    out[: a.shape[0]] = a
    return out


def new_memory(
    n_dims: int, cell_side: float, capacity: int = 4096, max_cases: int = 1_000_000
) -> CaseMemory:
    """A :class:`CaseMemory` over ``n_dims`` state dimensions (validated here, in Python)."""
    if not (isinstance(n_dims, int) and 1 <= n_dims <= 10):
        raise ValueError(f"n_dims must be an integer in 1..10, got {n_dims!r}")
    if not (cell_side > 0.0 and math.isfinite(cell_side)):
        raise ValueError(f"cell_side must be a finite number > 0, got {cell_side}")
    if capacity < 1 or max_cases < 1:
        raise ValueError(f"capacity and max_cases must be >= 1, got {capacity}, {max_cases}")
    cap = 1 << max(4, int(capacity - 1).bit_length())  # a power of 2: the hash masks by it
    return CaseMemory(n_dims, float(cell_side), cap, int(max_cases))


@numba.njit(cache=True)
def kernel_estimate(mem, s, u, tau_x, tau_u, cutoff, k_max, default, weights):  # pragma: no cover
    """The kernel-weighted average of the case values around (s, u), written plainly:

        D_i² = ‖s − s_i‖² / τx² + (u − u_i)² / τu²,   K_i = exp(−D_i²)
        Q(s, u) = Σ_i K_i q_i / Σ_i K_i   over the cases with D_i ≤ cutoff (and, if k_max > 0,
                                          only the k_max with the smallest D_i)

    ``default`` if no case qualifies. Writes the normalised weights K_i / Σ K into ``weights``
    (length ≥ mem.size; zero elsewhere) and returns Q. Overwrites the memory's last query.
    """
    weights[:] = 0.0
    n = mem.query(s, cutoff * tau_x)
    d = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    m = 0
    for c in range(n):
        i = mem.found[c]
        du = (u - mem.act[i]) / tau_u
        d2 = mem.found_d2[c] / (tau_x * tau_x) + du * du
        if d2 <= cutoff * cutoff:
            d[m] = d2
            idx[m] = i
            m += 1
    if k_max > 0 and m > k_max:
        order = np.argsort(d[:m], kind="mergesort")[:k_max]
        d = d[order]
        idx = idx[order]
        m = k_max
    den = 0.0
    num = 0.0
    for c in range(m):
        w = math.exp(-d[c])
        weights[idx[c]] = w
        den += w
        num += w * mem.q[idx[c]]
    if den <= 0.0:
        weights[:] = 0.0
        return default
    for c in range(m):
        weights[idx[c]] /= den
    return num / den
