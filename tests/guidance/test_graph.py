"""The edge-wise graph against dense closed forms: Laplacian, neighbour sums and minima,
components, cycles (paper ``graph``, Assumption 1)."""

import numpy as np

from guidance.graph import (
    EdgeLayout,
    argmin_by_owner,
    components,
    has_cycle,
    is_connected,
    laplacian,
    min_by_owner,
)

TREE = [(0, 1), (1, 2), (1, 3), (3, 4)]


def _adjacency(n, edges):
    a = np.zeros((n, n))
    for i, j in edges:
        a[i, j] = a[j, i] = 1.0
    return a


def test_the_laplacian_is_degree_minus_adjacency_and_sums_to_zero():
    a = _adjacency(5, TREE)
    lap = laplacian(5, TREE).toarray()
    assert np.array_equal(lap, np.diag(a.sum(1)) - a)
    assert np.allclose(lap @ np.ones(5), 0.0)
    assert np.sum(np.linalg.eigvalsh(lap) < 1e-9) == 1  # connected: one zero eigenvalue


def test_neighbour_sums_and_minima_match_the_dense_graph():
    lay = EdgeLayout(5, TREE)
    x = np.array([3.0, -1.0, 4.0, 1.5, 9.0])
    a = _adjacency(5, TREE)
    per_entry = x[lay.other]
    assert np.allclose(lay.neighbour_sum(per_entry), a @ x)
    expect = [min(x[j] for j in range(5) if a[i, j]) for i in range(5)]
    assert np.array_equal(lay.neighbour_min(per_entry), expect)
    assert np.array_equal(lay.degree, a.sum(1))


def test_a_drone_without_neighbours_gets_the_fill_value():
    lay = EdgeLayout(4, [(0, 1), (1, 2)])  # drone 3 alone
    out = lay.neighbour_min(np.array([5.0, 1.0, 2.0, 7.0])[lay.other], fill=-1.0)
    assert out.tolist() == [1.0, 2.0, 1.0, -1.0]


def test_components_connectivity_and_cycles():
    assert is_connected(5, TREE) and not has_cycle(5, TREE)
    assert has_cycle(5, [*TREE, (2, 4)])
    split = components(5, [(0, 1), (2, 3)])
    assert split[0] == split[1] and split[2] == split[3]
    assert len(set(split.tolist())) == 3 and not is_connected(5, [(0, 1), (2, 3)])
    assert is_connected(1, []) and not has_cycle(3, [])


def test_an_agents_single_layout_is_one_drone_with_k_entries():
    lay = EdgeLayout.single(3)
    assert lay.n == 1 and lay.degree.tolist() == [3]
    assert lay.neighbour_sum(np.array([1.0, 2.0, 4.0])).tolist() == [7.0]
    assert lay.neighbour_min(np.array([1.0, 2.0, 4.0])).tolist() == [1.0]


def _dense_argmin(n, lay, values):
    """Per drone: the least value over its entries (inf with none) and the LAST entry
    holding it (0 with none), by brute force."""
    best, pick = np.full(n, np.inf), np.zeros(n, np.int64)
    for k, (i, v) in enumerate(zip(lay.owner, values, strict=True)):
        if v <= best[i]:
            best[i], pick[i] = v, k
    return best, pick


def test_neighbour_argmin_and_its_loop_twin_match_brute_force():
    rng = np.random.default_rng(4)
    for trial in range(40):
        n = int(rng.integers(2, 300))
        m = int(rng.integers(0, 2 * n))
        edges = {tuple(sorted(e)) for e in rng.integers(0, n, (m, 2)) if e[0] != e[1]}
        lay = EdgeLayout(n, sorted(edges))
        if lay.degree.max(initial=0) == 0:
            continue
        # few distinct values (ties) and some infinities (stale or echoed entries)
        values = rng.integers(0, 4, lay.owner.size).astype(float)
        values[rng.random(lay.owner.size) < 0.2] = np.inf
        want = _dense_argmin(n, lay, values)
        arrays = (lay.owner, lay.starts, lay.with_neighbours, n)
        for best, pick in (lay.neighbour_argmin(values), argmin_by_owner(values, *arrays)):
            assert np.array_equal(best, want[0]) and np.array_equal(pick, want[1]), trial
        assert np.array_equal(min_by_owner(values, *arrays), want[0])


def test_entry_other_maps_an_entry_to_its_neighbour_and_minus_one_to_none():
    lay = EdgeLayout(5, TREE)
    entries = np.array([-1, 0, lay.owner.size - 1, -1])
    assert lay.entry_other(entries).tolist() == [-1, lay.other[0], lay.other[-1], -1]
