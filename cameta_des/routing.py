"""Shortest paths on the cell grid and the route → floor-node sequence.

Paths come from shared goal-rooted shortest-path trees computed at C level by scipy
(breadth-first search for 4-connectivity, Dijkstra for octile 8-connectivity without corner
cutting): one tree per distinct goal serves every robot heading there. Where tiles leave narrow
spots (nodes admitting one or two robots among nodes admitting four or more), entering one of
their cells costs ``NARROW_COST`` cells more: routes keep off them where a way round costs
little, and two-way traffic does not jam in them. Detours around blocked
cells (the local planner's reroutes) use a bounded A* in C (gridsearch.c) whose heuristic is
the distance on an empty floor.
"""

from __future__ import annotations

import heapq
from collections import OrderedDict
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from .gridmap import SQRT2, GridMap
from .route import Route
from .tiles import TileGraph
from .types import CellIndex

_NO_PRED = -9999  # scipy's marker for "no predecessor"
NARROW_COST = 3  # cells a route pays on top of the length for entering a narrow cell

avoiding_in_c: Callable[..., int] | None
try:  # the detour search in C (setup.py builds gridsearch.c); the same search in Python else
    from .gridsearch import avoiding as _avoiding

    avoiding_in_c = _avoiding
except ImportError:  # a build without a C compiler
    avoiding_in_c = None


@dataclass(frozen=True)
class Avoid:
    """What a robot's new route must keep to when the local planner reroutes it around a
    deadlock and the planner agent chooses it (``planner.replan``): the cells it must not
    cross (the deadlocked nodes', per cell) and a test of the whole route (its next node free
    now)."""

    cells: npt.NDArray[np.bool_]
    usable: Callable[[Route], bool]

    def allows(self, route: Route) -> bool:
        return not bool(self.cells[list(route.cells)].any()) and self.usable(route)


@dataclass(frozen=True)
class Priced:
    """A penalty field per cell and the move graph's costs under it."""

    extra: npt.NDArray[np.float64]
    costs: npt.NDArray[np.float64]


class Router:
    """Shortest paths on one map under one connectivity, with cached goal trees."""

    def __init__(self, grid: GridMap, connectivity: int = 4, cache_size: int | None = None,
                 narrow: npt.NDArray[np.bool_] | None = None) -> None:
        self.grid = grid
        self.connectivity = connectivity
        n = grid.n_free
        # routes keep off narrow spots where a way round costs little: entering a cell of
        # ``narrow`` (compact cell index) costs NARROW_COST cells more than its length
        self.narrow = narrow if narrow is not None and narrow.any() else None
        self._moves = grid.move_edges(connectivity)
        self.closed = np.zeros(n, dtype=bool)  # cells no path enters (:meth:`close`)
        self._xy = grid.free_cells()
        # goal trees and distance fields (arrays, 12 bytes a cell) kept for reuse within about
        # 64 MB; the detour A* keeps a few distance fields as Python lists besides
        self._cache_size = cache_size or max(64, min(4096, 64_000_000 // (12 * max(n, 1))))
        self._trees: OrderedDict[int, npt.NDArray[np.int32]] = OrderedDict()
        self._dists: OrderedDict[int, npt.NDArray[np.float64]] = OrderedDict()
        self._build()
        # the detour search's work arrays (a generation stamp per cell: never cleared)
        self._blocked = np.zeros(n, dtype=np.uint8)
        self._work = (np.zeros(n, dtype=np.float64), np.zeros(n, dtype=np.int32),
                      np.zeros(n, dtype=np.int32), np.zeros(max(n, 1), dtype=np.int32))
        self._gen = 0
        self._xy_list: list[list[int]] | None = None

    def _build(self) -> None:
        """The move graphs, without the moves into closed cells; the trees and fields cached
        on the old ones forgotten."""
        src, dst, length = self._moves
        keep = ~self.closed[dst]
        src, dst, length = src[keep], dst[keep], length[keep]
        n = self.grid.n_free
        extra = (NARROW_COST * self.narrow[dst]) if self.narrow is not None else 0.0
        self._graph = csr_matrix((length + extra, (src, dst)), shape=(n, n))
        self._lengths = (csr_matrix((length, (src, dst)), shape=(n, n))
                         if self.narrow is not None else self._graph)
        # goal trees and fields search the moves reversed (the penalty is paid on entering a
        # cell; a closed cell is left, not entered); moves both ways are their own reverse
        symmetric = not self.closed.any()
        if self.narrow is not None and self.connectivity == 4:
            self._tree_graph = _chained_reversed(src, dst, self.narrow)
        else:
            self._tree_graph = self._graph if self.narrow is None and symmetric \
                else self._graph.transpose().tocsr()
        self._field_graph = self._lengths if symmetric else self._lengths.transpose().tocsr()
        self._csr = (np.ascontiguousarray(self._graph.indptr, dtype=np.int32),
                     np.ascontiguousarray(self._graph.indices, dtype=np.int32),
                     np.ascontiguousarray(self._graph.data, dtype=np.float64),
                     np.ascontiguousarray(self._xy, dtype=np.int64))
        self._trees.clear()
        self._dists.clear()
        self._adj: list[list[tuple[int, float]]] | None = None
        self._weighted: csr_matrix | None = None

    def close(self, cells: Collection[CellIndex]) -> None:
        """No path enters ``cells`` from now on (one may still leave them)."""
        self.closed[np.fromiter(cells, dtype=np.int64, count=len(cells))] = True
        self._build()

    # -- goal-rooted trees -------------------------------------------------------------
    def tree(self, goal: CellIndex) -> npt.NDArray[np.int32]:
        """``tree[c]``: the next cell from ``c`` on a shortest path to ``goal`` (-9999: none)."""
        hit = self._trees.get(goal)
        if hit is not None:
            self._trees.move_to_end(goal)
            return hit
        n = self.grid.n_free
        if self.connectivity == 4:
            _, pred = breadth_first_order(self._tree_graph, goal, directed=True,
                                          return_predecessors=True)
        else:
            _, pred = dijkstra(self._tree_graph, indices=goal, return_predecessors=True)
        tree = np.asarray(pred, dtype=np.int32)
        if len(tree) > n:  # a step into a narrow cell runs through its chain of stand-ins
            hop = np.flatnonzero(tree[:n] >= n)
            for _ in range(NARROW_COST):
                tree[hop] = tree[tree[hop]]
            tree = tree[:n]
        _remember(self._trees, goal, tree, self._cache_size)
        return tree

    def distances(self, goal: CellIndex) -> npt.NDArray[np.float64]:
        """Shortest-path length from every cell to ``goal`` (inf where unreachable), in cells:
        no penalty for narrow spots."""
        hit = self._dists.get(goal)
        if hit is not None:
            self._dists.move_to_end(goal)
            return hit
        dist = np.asarray(dijkstra(self._field_graph, indices=goal), dtype=np.float64)
        _remember(self._dists, goal, dist, self._cache_size)
        return dist

    def reachable(self, start: CellIndex, goal: CellIndex) -> bool:
        return start == goal or int(self.tree(goal)[start]) != _NO_PRED

    def path(self, start: CellIndex, goal: CellIndex) -> list[CellIndex] | None:
        """A shortest cell path from ``start`` to ``goal`` (both included), None if none."""
        return self.paths([(start, goal)])[0]

    def paths(self, pairs: Sequence[tuple[CellIndex, CellIndex]]) -> list[list[CellIndex] | None]:
        """Shortest paths for many (start, goal) pairs, one tree per distinct goal."""
        out: list[list[CellIndex] | None] = [None] * len(pairs)
        by_goal: dict[int, list[int]] = {}
        for i, (_, g) in enumerate(pairs):
            by_goal.setdefault(g, []).append(i)
        for g, members in by_goal.items():
            arr = self.tree(g)
            # many paths to one goal: one conversion; a few: walk the array itself
            tree: Any = arr.tolist() if len(members) > 4 else arr
            for i in members:
                s = pairs[i][0]
                if s != g and tree[s] == _NO_PRED:
                    continue
                p = [s]
                c = s
                while c != g:
                    c = int(tree[c])
                    p.append(c)
                out[i] = p
        return out

    # -- detours -------------------------------------------------------------------------
    def path_avoiding(self, start: CellIndex, goal: CellIndex, forbidden: Collection[CellIndex],
                      max_expanded: int = 2048) -> list[CellIndex] | None:
        """A shortest path that enters no cell of ``forbidden`` (``start`` itself is allowed);
        None if there is none, or none within ``max_expanded`` expansions. A* with the
        unobstructed distance as heuristic (no field per goal), in C where gridsearch.c is
        built, else the same search in Python (the same paths)."""
        if goal in forbidden:
            return None
        if start == goal:
            return [start]
        blocked = self._blocked
        cells = np.fromiter(forbidden, dtype=np.int64, count=len(forbidden))
        blocked[cells] = 1
        blocked[start] = 0
        try:
            if avoiding_in_c is not None:
                return self._avoiding_c(start, goal, max_expanded)
            return self._avoiding_py(start, goal, max_expanded)
        finally:
            blocked[cells] = 0

    def priced(self, extra: npt.NDArray[np.float64]) -> Priced:
        """A penalty field (as :meth:`path_weighted` takes) with the moves' costs under it,
        for many searches by :meth:`path_priced`."""
        g = self._graph
        return Priced(extra, np.ascontiguousarray(g.data * (1.0 + extra[g.indices])))

    def path_priced(self, start: CellIndex, goal: CellIndex,
                    field: Priced) -> list[CellIndex] | None:
        """A cheapest path under ``field``: :meth:`path_weighted`'s cost, found by the detour
        A* in C, unbounded (ties may fall otherwise); :meth:`path_weighted` itself without
        the C search."""
        if start == goal:
            return [start]
        if avoiding_in_c is None:
            return self.path_weighted(start, goal, field.extra)
        return self._avoiding_c(start, goal, self.grid.n_free + 1, field.costs)

    def _avoiding_c(self, start: int, goal: int, max_expanded: int,
                    costs: npt.NDArray[np.float64] | None = None) -> list[CellIndex] | None:
        (indptr, indices, weights, xy), w = self._csr, self._work
        if costs is not None:
            weights = costs
        self._gen += 1
        assert avoiding_in_c is not None
        n = avoiding_in_c(indptr.ctypes.data, indices.ctypes.data, weights.ctypes.data,
                             xy.ctypes.data, int(self.connectivity == 8),
                             self._blocked.ctypes.data, w[0].ctypes.data, w[1].ctypes.data,
                             w[2].ctypes.data, self._gen, start, goal, max_expanded,
                             w[3].ctypes.data)
        if n == 0:
            return None
        out: list[CellIndex] = w[3][:n][::-1].tolist()
        return out

    def _avoiding_py(self, start: int, goal: int, max_expanded: int) -> list[CellIndex] | None:
        """gridsearch.c's search, step for step."""
        adj = self.adjacency()
        blocked = self._blocked
        xy = self._xy.tolist() if self._xy_list is None else self._xy_list
        self._xy_list = xy
        gx, gy = xy[goal]
        octile = self.connectivity == 8

        def h(c: int) -> float:
            dx, dy = float(abs(xy[c][0] - gx)), float(abs(xy[c][1] - gy))
            return (dx + dy) + (SQRT2 - 2.0) * min(dx, dy) if octile else dx + dy

        g_best = {start: 0.0}
        came: dict[int, int] = {start: start}
        heap = [(h(start), -0.0, start)]
        while heap and max_expanded > 0:
            max_expanded -= 1
            _, ng_neg, c = heapq.heappop(heap)
            g = -ng_neg
            if c == goal:
                path = [c]
                while c != start:
                    c = came[c]
                    path.append(c)
                return path[::-1]
            if g > g_best[c]:
                continue
            for nb, w in adj[c]:
                if blocked[nb]:
                    continue
                ng = g + w
                old = g_best.get(nb)
                if old is None or ng < old - 1e-12:
                    g_best[nb] = ng
                    came[nb] = c
                    heapq.heappush(heap, (ng + h(nb), -ng, nb))
        return None

    def path_weighted(self, start: CellIndex, goal: CellIndex,
                      extra: npt.NDArray[np.float64]) -> list[CellIndex] | None:
        """A cheapest path when entering cell ``c`` costs ``extra[c]`` times the move's length
        on top of it (a penalty field: the planners' detours and congestion costs); None if
        ``goal`` cannot be reached. Dijkstra at C level, out to the cost of the shortest path
        under the penalty."""
        shortest = self.path(start, goal)
        if shortest is None:
            return None
        g = self._graph
        if self._weighted is None:  # the move graph's copy whose weights each call sets
            self._weighted = g.copy()
        weighted = self._weighted
        np.multiply(g.data, 1.0 + extra[g.indices], out=weighted.data)
        # a cheapest path costs no more than the shortest one does under the penalty: the
        # search need not go beyond that (what it finds within is what it would find anyway)
        moves = _move_lengths(self._xy[shortest])
        if self.narrow is not None:
            moves = moves + NARROW_COST * self.narrow[shortest[1:]]
        bound = float(np.sum(moves * (1.0 + extra[shortest[1:]])))
        _, pred = dijkstra(weighted, indices=start, return_predecessors=True,
                           limit=bound * (1.0 + 1e-6) + 1e-6)
        if start != goal and pred[goal] == _NO_PRED:
            return None
        path = [goal]
        c = goal
        while c != start:
            c = int(pred[c])
            path.append(c)
        return path[::-1]

    def nearest(self, start: CellIndex, enter: Callable[[CellIndex], bool],
                done: Callable[[CellIndex], bool], max_cells: int = 4096
                ) -> list[CellIndex] | None:
        """Breadth-first: the path (in moves) from ``start`` to the nearest cell with
        ``done``, entering only cells with ``enter``; None if none within ``max_cells``."""
        adj = self.adjacency()
        prev = {start: start}
        frontier = [start]
        while frontier and len(prev) < max_cells:
            nxt: list[int] = []
            for c in frontier:
                for nb, _ in adj[c]:
                    if nb in prev or not enter(nb):
                        continue
                    prev[nb] = c
                    if done(nb):
                        path = [nb]
                        while path[-1] != start:
                            path.append(prev[path[-1]])
                        return path[::-1]
                    nxt.append(nb)
            frontier = nxt
        return None

    def adjacency(self) -> list[list[tuple[int, float]]]:
        if self._adj is None:
            g = self._graph
            indptr, indices, data = g.indptr.tolist(), g.indices.tolist(), g.data.tolist()
            self._adj = [list(zip(indices[indptr[i]:indptr[i + 1]],
                                  data[indptr[i]:indptr[i + 1]], strict=True))
                         for i in range(g.shape[0])]
        return self._adj

    # -- routes ----------------------------------------------------------------------------
    def route(self, path: Sequence[CellIndex], tiles: TileGraph) -> Route:
        """The floor-node sequence of a cell path, with the cost and moves inside each node."""
        p = np.asarray(path, dtype=np.int64)
        nodes = tiles.cell_node[p]
        moves = _move_lengths(self._xy[p])
        step_cost = np.r_[0.0, moves]  # the first cell is where the robot stands
        steps = np.ones(len(p), dtype=np.int64)
        steps[0] = 0
        starts = np.concatenate([[0], np.flatnonzero(nodes[1:] != nodes[:-1]) + 1])
        ends = np.concatenate([starts[1:] - 1, [len(p) - 1]])
        n_diag = int(np.count_nonzero(moves > 1.0))
        return Route(
            cells=tuple(p.tolist()),
            nodes=tuple(nodes[starts].tolist()),
            ends=tuple(ends.tolist()),
            node_cost=tuple(np.add.reduceat(step_cost, starts).tolist()),
            node_steps=tuple(np.add.reduceat(steps, starts).tolist()),
            straight=len(p) - 1 - n_diag,
            diagonal=n_diag,
        )

    def routes(self, paths: Iterable[Sequence[CellIndex]], tiles: TileGraph) -> list[Route]:
        return [self.route(p, tiles) for p in paths]


def _chained_reversed(src: npt.NDArray[np.int64], dst: npt.NDArray[np.int64],
                      narrow: npt.NDArray[np.bool_]) -> csr_matrix:
    """The 4-connected moves reversed, unweighted, with a chain of NARROW_COST stand-in cells
    before each narrow cell: a breadth-first search from the goal then measures entering one
    as costing NARROW_COST moves more."""
    n = len(narrow)
    k = np.flatnonzero(narrow)
    chain = n + np.arange(len(k) * NARROW_COST).reshape(len(k), NARROW_COST)
    first = np.full(n, -1, dtype=np.int64)
    first[k] = chain[:, 0]
    to = np.where(narrow[dst], first[dst], dst)  # a move into a narrow cell enters its chain
    then = np.concatenate([chain[:, 1:], k[:, None]], axis=1)  # a stand-in's next cell
    frm = np.concatenate([src, chain.ravel()])
    into = np.concatenate([to, then.ravel()])
    size = n + chain.size
    return csr_matrix((np.ones(len(frm)), (into, frm)), shape=(size, size))


def _move_lengths(xy: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """The length of each move along the cells ``xy`` (one per move): diagonal (both
    coordinates change) sqrt(2), else 1."""
    out: npt.NDArray[np.float64] = np.where((xy[1:] != xy[:-1]).all(1), SQRT2, 1.0)
    return out


def _remember(cache: OrderedDict[int, Any], key: int, value: Any, size: int) -> None:
    cache[key] = value
    if len(cache) > size:
        cache.popitem(last=False)


__all__ = ["Avoid", "Priced", "Router"]
