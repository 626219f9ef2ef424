"""Undirected communication graphs (paper ``graph``, Assumption 1): edge layout and checks.

Drones are indexed 0..N-1 here; mapping to sysids is the caller's business. A graph is kept
edge-wise (never as a dense N x N matrix): each undirected edge (i, j) becomes two directed
entries, "i uses j" and "j uses i", sorted by the user, so per-drone sums and minima are one
``bincount`` or ``reduceat`` over the entries.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from scipy.sparse import coo_array
from scipy.sparse.csgraph import connected_components


class EdgeLayout:
    """Directed neighbour entries of an undirected graph on ``n`` drones."""

    def __init__(self, n: int, edges: Iterable[tuple[int, int]]) -> None:
        e = np.asarray(list(edges), dtype=np.int64).reshape(-1, 2)
        self.n = n
        self.edges = e
        owner = np.concatenate([e[:, 0], e[:, 1]])
        other = np.concatenate([e[:, 1], e[:, 0]])
        order = np.argsort(owner, kind="stable")
        self.owner = owner[order]  # drone that uses the entry
        self.other = other[order]  # neighbour whose value it is
        self.degree = np.bincount(self.owner, minlength=n)
        has = self.degree > 0
        self.with_neighbours = np.flatnonzero(has)
        self.starts = np.concatenate([[0], np.cumsum(self.degree)[:-1]])[has]

    @classmethod
    def single(cls, k: int) -> EdgeLayout:
        """One drone (an airborne agent) with ``k`` neighbour entries, values in its order."""
        lay = cls(1, [])
        lay.owner = np.zeros(k, np.int64)
        lay.other = np.arange(k, dtype=np.int64)  # index into the agent's neighbour list
        lay.degree = np.array([k])
        lay.with_neighbours = np.array([0]) if k else np.array([], np.int64)
        lay.starts = np.array([0]) if k else np.array([], np.int64)
        return lay

    def neighbour_sum(self, values: np.ndarray) -> np.ndarray:
        """Per drone, the sum of ``values`` (one per entry) over its entries."""
        return np.bincount(self.owner, weights=values, minlength=self.n)

    def neighbour_min(self, values: np.ndarray, fill: float = np.inf) -> np.ndarray:
        """Per drone, the minimum of ``values`` (one per entry) over its entries (``fill``
        with none)."""
        out = owner_min(values, self.owner, self.starts, self.with_neighbours, self.n)
        if fill != np.inf and self.with_neighbours.size < self.n:
            out[self.degree == 0] = fill
        return out

    def neighbour_argmin(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per drone, the minimum of ``values`` over its entries (inf with none) and the entry
        holding it (the last of equal ones; 0 with none): ``owner_argmin``."""
        return owner_argmin(values, self.owner, self.starts, self.with_neighbours, self.n)

    @property
    def other_ext(self) -> np.ndarray:
        """``other`` with -1 appended, so entry index -1 (a drone's own value) maps to -1;
        made once (it is asked every tick)."""
        if "_other_ext" not in self.__dict__:
            self._other_ext = np.append(self.other, -1)
        return self._other_ext

    def entry_other(self, entries: np.ndarray) -> np.ndarray:
        """The neighbour ``other`` of each entry index, -1 for index -1 (a drone's own)."""
        return self.other_ext[entries]


def owner_argmin(values, owner, starts, drones_with, n: int):
    """``EdgeLayout.neighbour_argmin`` as a function of the layout's arrays (``owner`` of
    each entry, sorted; ``starts`` of each drone's entries; ``drones_with`` entries): per
    drone the minimum of ``values`` (inf with none) and the entry holding it (the last of
    equal ones; 0 with none). For kernels (``guidance.kernels``), which take arrays, not a
    layout; compiled, its loop twin ``argmin_by_owner`` runs in its place."""
    best = owner_min(values, owner, starts, drones_with, n)
    pick = np.zeros(n, np.int64)
    if owner.size:
        hit = np.flatnonzero(values == best[owner])
        pick[owner[hit]] = hit  # the last hit of a drone is written last
    return best, pick


def owner_min(values, owner, starts, drones_with, n: int):
    """``EdgeLayout.neighbour_min`` on the layout's arrays (``owner_argmin``), inf for a
    drone with none; compiled, ``min_by_owner`` runs in its place."""
    if not owner.size:
        return np.full(n, np.inf)
    if drones_with.size == n:  # connected: every drone has an entry
        return np.minimum.reduceat(values, starts)
    out = np.full(n, np.inf)
    out[drones_with] = np.minimum.reduceat(values, starts)
    return out


def argmin_by_owner(values, owner, starts, drones_with, n: int):
    """``EdgeLayout.neighbour_argmin`` as one pass over the entries (``owner``: the drone
    each entry belongs to): per drone the minimum of ``values`` (inf with none) and the entry
    holding it (the last of equal ones; 0 with none). The loop a compiled kernel runs in place
    of ``owner_argmin``: numba has no ``ufunc.reduceat`` (``guidance.kernels``; a test holds
    the two equal). ``starts`` and ``drones_with`` are not needed here."""
    best, pick = np.full(n, np.inf), np.zeros(n, np.int64)
    for k in range(values.shape[0]):
        o = owner[k]
        if values[k] <= best[o]:
            best[o] = values[k]
            pick[o] = k
    return best, pick


def min_by_owner(values, owner, starts, drones_with, n: int):
    """``owner_min`` as one pass over the entries (inf for a drone with none): compiled in
    its place."""
    best = np.full(n, np.inf)
    for k in range(values.shape[0]):
        o = owner[k]
        if values[k] < best[o]:
            best[o] = values[k]
    return best


def components(n: int, edges: Iterable[tuple[int, int]]) -> np.ndarray:
    """Connected-component label of each drone (0..N-1)."""
    e = np.asarray(list(edges), dtype=np.int64).reshape(-1, 2)
    adj = coo_array((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(adj, directed=False)[1]


def is_connected(n: int, edges: Iterable[tuple[int, int]]) -> bool:
    return n <= 1 or len(set(components(n, edges).tolist())) == 1


def has_cycle(n: int, edges: Iterable[tuple[int, int]]) -> bool:
    """True if the graph is not a forest (more edges than a spanning forest has)."""
    e = list(edges)
    n_comp = len(set(components(n, e).tolist())) if n else 0
    return len(e) > n - n_comp


def laplacian(n: int, edges: Iterable[tuple[int, int]]):
    """Sparse Laplacian L = B B^T (paper, Graph Theory), for analysis and tests."""
    e = np.asarray(list(edges), dtype=np.int64).reshape(-1, 2)
    i = np.concatenate([e[:, 0], e[:, 1], e[:, 0], e[:, 1]])
    j = np.concatenate([e[:, 1], e[:, 0], e[:, 0], e[:, 1]])
    val = np.concatenate([-np.ones(2 * len(e)), np.ones(2 * len(e))])
    return coo_array((val, (i, j)), shape=(n, n)).tocsr()
