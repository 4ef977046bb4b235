"""Shortest paths: octile costs equal the MovingAI optimal lengths; route → floor nodes."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from helpers import MAP_DIR, write_map
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from test_movingai import MAPS

from cameta_des.gridmap import GridMap
from cameta_des.movingai import load_map, load_scen
from cameta_des.routing import NARROW_COST, Router
from cameta_des.tiles import build_tiles, narrow_cells


@pytest.mark.parametrize("name", MAPS)
def test_octile_costs_equal_scen_optimal_lengths(name: str) -> None:
    grid = load_map(MAP_DIR / f"{name}.map")
    entries = load_scen(MAP_DIR / f"{name}-random-1.scen", grid)
    router = Router(grid, 8)
    tiles = build_tiles(grid, 1, 8)
    pairs = [(grid.index_of(e.start), grid.index_of(e.goal)) for e in entries]
    for e, path in zip(entries, router.paths(pairs), strict=True):
        assert path is not None
        # the files print 8 decimals of a float sum: equal to that precision
        assert abs(router.route(path, tiles).cost - e.optimal_length) < 1e-7, e


def test_no_corner_cutting(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["..", "@."]))
    router = Router(grid, 8)
    path = router.path(grid.index_of((0, 0)), grid.index_of((1, 1)))
    assert path is not None and len(path) == 3  # around the corner, not through it


def test_four_connected_paths_are_manhattan_on_open_maps(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["....."] * 4))
    router = Router(grid, 4)
    route = router.route(router.path(grid.index_of((0, 0)), grid.index_of((4, 3))) or [],
                         build_tiles(grid, 2, 4))
    assert route.cost == 7 and route.diagonal == 0


def test_route_nodes_and_costs_inside_tiles(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["......"]))
    tiles = build_tiles(grid, 2, 4)
    router = Router(grid, 4)
    route = router.route(router.path(0, 5) or [], tiles)
    assert route.nodes == (0, 1, 2)
    assert route.node_cost == (1.0, 2.0, 2.0)  # the start cell costs nothing
    assert route.node_steps == (1, 2, 2)
    assert route.ends == (1, 3, 5)


def test_unreachable_goal_has_no_path(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, [".@."]))
    router = Router(grid, 8)
    assert router.path(0, 1) is None and not router.reachable(0, 1)


def test_detour_avoids_forbidden_cells_and_stays_shortest(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["....", "....", "...."]))
    router = Router(grid, 4)
    a, b = grid.index_of((0, 1)), grid.index_of((3, 1))
    blocked = {grid.index_of((1, 1)), grid.index_of((2, 1))}
    path = router.path_avoiding(a, b, blocked)
    assert path is not None and not blocked & set(path)
    assert len(path) - 1 == 5
    assert router.path_avoiding(a, b, {grid.index_of((1, y)) for y in range(3)}) is None


@pytest.mark.parametrize("connectivity", [4, 8])
def test_weighted_path_is_the_cheapest_under_the_penalty(connectivity: int) -> None:
    """The penalised search stops at the cost of the shortest path under the penalty; the
    path it returns is a full Dijkstra's, and no path costs less."""
    grid = load_map(MAP_DIR / "warehouse-10-20-10-2-1.map")
    router = Router(grid, connectivity)
    graph = router._graph
    rng = np.random.default_rng(0)
    free = grid.n_free
    for _ in range(20):
        start, goal = (int(c) for c in rng.integers(free, size=2))
        extra = rng.random(free) * rng.choice([0.5, 5.0])
        got = router.path_weighted(start, goal, extra)
        weighted = csr_matrix((graph.data * (1.0 + extra[graph.indices]), graph.indices,
                               graph.indptr), shape=graph.shape)
        dist, pred = dijkstra(weighted, indices=start, return_predecessors=True)
        full = [goal]
        while full[-1] != start:
            full.append(int(pred[full[-1]]))
        assert got == full[::-1]
        cost = sum(weighted[a, b] for a, b in itertools.pairwise(got))
        assert cost == pytest.approx(dist[goal])


def _narrow(grid: GridMap, size: int, connectivity: int) -> npt.NDArray[np.bool_]:
    return narrow_cells(build_tiles(grid, size, connectivity, None, 1.0))


def test_routes_keep_off_narrow_spots_where_a_way_round_costs_little(tmp_path: Path) -> None:
    # tiles of 2: the top row's tile at x 4-5 keeps two cells (a node admitting two robots
    # among nodes admitting four); straight along the top is 7 moves, round below 11
    rows = ["........", "....@@..", "........", "........"]
    grid = load_map(write_map(tmp_path, rows))
    narrow = _narrow(grid, 2, 4)
    assert {grid.cell_of(int(c)) for c in np.flatnonzero(narrow)} == {(4, 0), (5, 0)}
    a, b = grid.index_of((0, 0)), grid.index_of((7, 0))
    plain, kept = Router(grid, 4).path(a, b), Router(grid, 4, narrow=narrow).path(a, b)
    assert plain is not None and len(plain) - 1 == 7
    assert kept is not None and len(kept) - 1 == 11 and not narrow[kept].any()
    tiles = build_tiles(grid, 2, 4, None, 1.0)
    assert Router(grid, 4, narrow=narrow).route(kept, tiles).cost == 11.0  # lengths, no penalty
    # at cell level, or where every node admits the same, nothing is narrow
    assert not narrow_cells(build_tiles(grid, 1, 4, None, 1.0)).any()
    assert not narrow_cells(build_tiles(grid, 2, 4, 1, None)).any()


@pytest.mark.parametrize("connectivity", [4, 8])
def test_goal_trees_under_the_narrow_penalty_give_the_cheapest_paths(connectivity: int) -> None:
    """Entering a narrow cell costs NARROW_COST more (at 4-connectivity a breadth-first tree
    through stand-in cells measures it): every tree path costs what Dijkstra finds, and the
    distances stay plain lengths."""
    grid = load_map(MAP_DIR / "Boston_0_256.map")
    narrow = _narrow(grid, 4, connectivity)
    assert narrow.sum() > 100
    router = Router(grid, connectivity, narrow=narrow)
    src, dst, length = grid.move_edges(connectivity)
    n = grid.n_free
    priced = csr_matrix((length + NARROW_COST * narrow[dst], (src, dst)), shape=(n, n))
    plain = Router(grid, connectivity)
    rng = np.random.default_rng(3)
    detours = 0
    for _ in range(15):
        start, goal = (int(c) for c in rng.integers(n, size=2))
        path = router.path(start, goal)
        if path is None:
            continue
        cost = sum(priced[a, b] for a, b in itertools.pairwise(path))
        assert cost == pytest.approx(dijkstra(priced, indices=start)[goal])
        assert router.distances(goal)[start] == pytest.approx(plain.distances(goal)[start])
        before = plain.path(start, goal)
        assert before is not None
        detours += int(narrow[path[1:]].sum() < narrow[before[1:]].sum())
    assert detours >= 1  # the penalty kept some routes off narrow spots


@pytest.mark.parametrize("narrow", [False, True])
def test_the_detour_search_in_c_and_in_python_find_the_same_paths(narrow: bool) -> None:
    from cameta_des import routing

    if routing.avoiding_in_c is None:
        pytest.fail("gridsearch.c is not built: run `pip install -e .` again")
    for name, conn in (("Boston_0_256", 4), ("warehouse-10-20-10-2-1", 8)):
        grid = load_map(MAP_DIR / f"{name}.map")
        router = Router(grid, conn, narrow=_narrow(grid, 4, conn) if narrow else None)
        rng = np.random.default_rng(7)
        xy = grid.free_cells()
        found = 0
        for _ in range(60):
            s = int(rng.integers(grid.n_free))
            near = np.flatnonzero(np.abs(xy - xy[s]).sum(1) < 60)  # detours of bounded search
            t = int(rng.choice(near))
            forbidden = set(rng.integers(grid.n_free, size=1500).tolist()) - {s}
            got = router.path_avoiding(s, t, forbidden)
            cells = np.fromiter(forbidden, dtype=np.int64)
            router._blocked[cells] = 1
            try:
                twin = None if t in forbidden else router._avoiding_py(s, t, 2048)
            finally:
                router._blocked[cells] = 0
            assert got == twin
            if got is not None:
                found += 1
                assert not set(got[1:]) & forbidden and got[0] == s and got[-1] == t
        assert found >= 15  # the searches found detours, not only failures


@pytest.mark.parametrize("connectivity", [4, 8])
def test_a_priced_path_costs_what_the_weighted_search_finds(connectivity: int) -> None:
    """The A* over a priced field (the jam re-plans) finds paths as cheap as the penalised
    Dijkstra's, with the narrow-spot penalty in the moves' costs too."""
    grid = load_map(MAP_DIR / "Boston_0_256.map")
    router = Router(grid, connectivity, narrow=_narrow(grid, 4, connectivity))
    graph = router._graph
    rng = np.random.default_rng(11)
    n = grid.n_free
    extra = rng.random(n) * 4.0
    field = router.priced(extra)
    weighted = csr_matrix((field.costs, graph.indices, graph.indptr), shape=graph.shape)
    for _ in range(10):
        start, goal = (int(c) for c in rng.integers(n, size=2))
        got, want = router.path_priced(start, goal, field), router.path_weighted(start, goal, extra)
        assert (got is None) == (want is None)
        if got is None or want is None:
            continue
        assert got[0] == start and got[-1] == goal
        cost = sum(weighted[a, b] for a, b in itertools.pairwise(got))
        assert cost == pytest.approx(sum(weighted[a, b] for a, b in itertools.pairwise(want)))
