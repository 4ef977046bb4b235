"""Space utilisation optimisation (SUO; Han and Yu, ICRA 2022), as LaCAM3 uses it: each
robot's path to its goal, chosen among the paths at most ``margin`` steps longer than its
shortest so as to meet the other robots' paths as seldom as possible. PIBT then prefers the
next cell of its robot's path, so robots spread over parallel aisles instead of all queueing
in the one that is shortest for each.

Paths are planned one robot at a time, in a random order, against the others' (the robot
counted at its goal for good once its path ends there); rounds repeat while they lower the
count of meetings (at most ``ROUNDS``; the deadline only cuts them short). Pure: cells in,
for each robot its path as "next cell after this one". In C where spacetime.c is built, else
the same search in Python (the same paths).
"""

from __future__ import annotations

import heapq
import itertools
import random
import time
from array import array
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from ..types import CellIndex

MARGIN = 20  # steps a path may be longer than the shortest (longer paths are not considered)
ROUNDS = 10  # at most (they stop when one does not lower the meetings)

scatter_in_c: Callable[..., int] | None
try:  # the search in C (setup.py builds spacetime.c); the same search in Python else
    from .spacetime import scatter as _scatter

    scatter_in_c = _scatter
except ImportError:  # a build without a C compiler
    scatter_in_c = None


def scatter(nbrs: Sequence[Sequence[CellIndex]], starts: Sequence[CellIndex],
            goals: Sequence[CellIndex], dist: npt.NDArray[np.int32], seed: int,
            deadline: float, margin: int = MARGIN,
            in_c: bool = True) -> list[dict[CellIndex, CellIndex]]:
    """For each robot, its path's next cell after each cell of it (``dist``: hops to each
    robot's goal, a row a robot); empty for a robot not planned by ``deadline``
    (``time.perf_counter()``). ``in_c``: the C search where it is built."""
    rng = random.Random(seed)
    orders = []
    for _ in range(ROUNDS):
        order = list(range(len(starts)))
        rng.shuffle(order)
        orders.append(order)
    if not (in_c and scatter_in_c is not None) or not starts:
        return _Scatter(nbrs, starts, goals, dist, margin).run(orders, deadline)
    indptr = array("i", [0])
    for row in nbrs:
        indptr.append(indptr[-1] + len(row))
    longest = int(max(int(dist[i, s]) for i, s in enumerate(starts))) + margin + 1
    out = np.zeros((len(starts), longest), dtype=np.int32)
    lengths = np.zeros(len(starts), dtype=np.int32)
    scatter_in_c(indptr, array("i", [c for row in nbrs for c in row]),
                 np.ascontiguousarray(dist, dtype=np.int32), array("i", starts),
                 array("i", goals), array("i", [i for order in orders for i in order]),
                 margin, max(0.0, deadline - time.perf_counter()), out, lengths)
    return _guide([row[:k].tolist() for row, k in zip(out, lengths.tolist(), strict=True)])


def _guide(paths: list[list[CellIndex]]) -> list[dict[CellIndex, CellIndex]]:
    return [dict(itertools.pairwise(p)) for p in paths]


class _Scatter:
    def __init__(self, nbrs: Sequence[Sequence[CellIndex]], starts: Sequence[CellIndex],
                 goals: Sequence[CellIndex], dist: npt.NDArray[np.int32], margin: int) -> None:
        self.nbrs: list[list[int]] = [list(row) for row in nbrs]
        self.starts: list[int] = list(starts)
        self.goals: list[int] = list(goals)
        self.dist: list[list[int]] = dist.tolist()
        self.margin = margin
        self.n_cells = len(nbrs)
        self.body: dict[int, list[int]] = {}  # t * n_cells + cell -> robots there at t
        self.ended: list[int] = [-1] * len(nbrs)  # per cell: the step a path ends in it
        self.paths: list[list[CellIndex]] = [[] for _ in starts]

    def run(self, orders: list[list[int]], deadline: float) -> list[dict[CellIndex, CellIndex]]:
        best = [list(p) for p in self.paths]
        before = None
        for order in orders:
            for i in order:
                if time.perf_counter() > deadline:
                    return _guide(self.paths)  # (each path is whole)
                self._clear(i)
                path = self._search(i)
                if path is not None:
                    self.paths[i] = path
                self._enroll(i)
            meetings = self._meetings()
            if before is not None and meetings >= before:
                break  # (the round before was as good: keep it)
            best = [list(p) for p in self.paths]
            if meetings == 0:
                break
            before = meetings
        return _guide(best)

    def _cost(self, v: CellIndex, u: CellIndex, t: int) -> int:
        """Meetings of a move from v to u at step t: a robot in u then, one coming the other
        way, robots whose paths ended in u before."""
        n, body = self.n_cells, self.body
        c = 0
        there = body.get((t + 1) * n + u)
        if there:
            c += len(there)
        coming = body.get(t * n + u)
        if coming:
            leaving = body.get((t + 1) * n + v)
            if leaving:
                c += sum(1 for j in coming if j in leaving)
        ended = self.ended[u]
        if 0 <= ended <= t:
            c += 1
        return c

    def _meetings(self) -> int:
        """Every path's meetings with the others (a path meets itself once a step)."""
        cost = self._cost
        return sum(cost(p[t], p[t + 1], t) - 1 for p in self.paths for t in range(len(p) - 1))

    def _enroll(self, i: int) -> None:
        path = self.paths[i]
        if not path:
            return
        n, body = self.n_cells, self.body
        for t, c in enumerate(path):
            body.setdefault(t * n + c, []).append(i)
        self.ended[path[-1]] = len(path) - 1  # (goals are distinct)

    def _clear(self, i: int) -> None:
        path = self.paths[i]
        if not path:
            return
        n, body = self.n_cells, self.body
        for t, c in enumerate(path):
            body[t * n + c].remove(i)
        self.ended[path[-1]] = -1

    def _search(self, i: int) -> list[CellIndex] | None:
        """Fewest meetings first, then the shortest, among paths within the margin (A* over
        cells, each cell reached once, its step the path's length to it)."""
        s, g = self.starts[i], self.goals[i]
        d: list[int] = self.dist[i]
        nbrs, n, cost = self.nbrs, self.n_cells, self._cost
        bound = d[s] + self.margin
        parent: dict[int, int] = {}
        # one int a node: (meetings, f, cell, parent cell), in that order (its step: f - d)
        fs = bound + 1
        heap: list[int] = [(d[s] * n + s) * n + s]
        while heap:
            item: int = heapq.heappop(heap)
            key, p = divmod(item, n)
            cf, v = divmod(key, n)
            c, f = divmod(cf, fs)
            if v in parent:
                continue
            parent[v] = p
            if v == g:
                path = [v]
                while v != s:
                    v = parent[v]
                    path.append(v)
                return path[::-1]
            t = f - d[v]
            t1 = t + 1
            for u in nbrs[v]:
                f1 = d[u] + t1
                if u == s or f1 > bound or u in parent:
                    continue
                m = c + cost(v, u, t)
                heapq.heappush(heap, ((m * fs + f1) * n + u) * n + v)
        return None


__all__ = ["MARGIN", "scatter"]
