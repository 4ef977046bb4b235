"""Refining a MAPF solution by replanning one robot at a time (MAPF-LNS with neighbourhoods of
one robot, Li et al., IJCAI 2021): each robot in turn, most delayed first, takes the fastest
path to its goal that keeps clear of every other robot's path (space-time A*, vertex and swap
conflicts, robots staying on their goals), if that path arrives earlier than its own. The sum
of costs never rises; passes repeat while they gain. Deterministic: the same plan in, the
same plan out (wall time only caps it). The search runs in C where spacetime.c is built, else
the same search in Python (the same plans).
"""

from __future__ import annotations

import heapq
import time
from array import array
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from ..types import CellIndex

MAX_EXPANDED = 20_000  # space-time states one robot's search may expand
MIN_GAIN = 0.005  # a pass that gains less than this share of the sum of costs is the last
MAX_TABLE = 32_000_000  # (step, cell) entries of its tables (three of int32): past, no refining

earliest_in_c: Callable[..., int] | None
try:  # the search in C (setup.py builds spacetime.c); the same search in Python else
    from .spacetime import earliest as _earliest

    earliest_in_c = _earliest
except ImportError:  # a build without a C compiler
    earliest_in_c = None


def refine(paths: list[list[CellIndex]], goals: Sequence[CellIndex],
           nbrs: Sequence[Sequence[CellIndex]], dist: npt.NDArray[np.int32],
           deadline: float, max_passes: int = 8, in_c: bool = True) -> list[list[CellIndex]]:
    """``paths`` (each ending on its goal, where the robot then stays) made shorter in sum
    (``dist``: hops to each robot's goal, a row a robot); stops after ``max_passes``, a pass
    that gains little, or at ``deadline`` (``time.perf_counter()``). ``in_c``: the C search
    where it is built. Plans too long on maps too large for its tables (``MAX_TABLE``) are
    left as they are."""
    if max((len(p) for p in paths), default=1) * len(nbrs) > MAX_TABLE:
        return [list(p) for p in paths]
    return _Refiner(paths, goals, nbrs, dist, in_c and earliest_in_c is not None).run(
        deadline, max_passes)


class _Refiner:
    # flat tables over (step, cell): key = t * n_cells + cell, steps up to the longest path
    # (int32 arrays: the C search reads them as they are)
    def __init__(self, paths: list[list[CellIndex]], goals: Sequence[CellIndex],
                 nbrs: Sequence[Sequence[CellIndex]], dist: npt.NDArray[np.int32],
                 in_c: bool) -> None:
        self.paths = [list(p) for p in paths]
        self.goals = list(goals)
        self.nbrs = [list(row) for row in nbrs]
        self.indptr = array("i", [0])
        for row in self.nbrs:
            self.indptr.append(self.indptr[-1] + len(row))
        self.indices = array("i", [c for row in self.nbrs for c in row])
        self.table = np.ascontiguousarray(dist, dtype=np.int32)
        self.rows: dict[int, list[int]] = {}  # the robots' distances, as searched (Python)
        self.in_c = in_c
        self.n_cells = n = len(nbrs)
        self.steps = max((len(p) for p in paths), default=1)  # no path grows
        span = self.steps * n
        self.occ = array("i", [-1]) * span  # the robot in the cell then, or -1
        self.parked = array("i", [-1]) * n  # per goal cell: the step its robot stays from
        self.seen = array("i", [0]) * span  # the search that reached the key last
        self.came = array("i", [0]) * span  # the key it was reached from
        self.out = array("i", [0]) * self.steps
        self.search_id = 0
        for i in range(len(self.paths)):
            self._add(i)

    def _add(self, i: int) -> None:
        n, occ = self.n_cells, self.occ
        path = self.paths[i]
        for t, c in enumerate(path):
            occ[t * n + c] = i
        self.parked[path[-1]] = len(path) - 1

    def _remove(self, i: int) -> None:
        n, occ = self.n_cells, self.occ
        path = self.paths[i]
        for t, c in enumerate(path):
            occ[t * n + c] = -1
        self.parked[path[-1]] = -1

    def run(self, deadline: float, max_passes: int) -> list[list[CellIndex]]:
        for _ in range(max_passes):
            before = sum(len(p) - 1 for p in self.paths)
            delay = [len(p) - 1 - int(self.table[i, p[0]]) for i, p in enumerate(self.paths)]
            for i in sorted(range(len(self.paths)), key=lambda k: (-delay[k], k)):
                if delay[i] <= 0:
                    break
                if time.perf_counter() > deadline:
                    return self.paths
                self._remove(i)
                search = self._search_c if self.in_c else self._search
                better = search(i, len(self.paths[i]) - 1)
                if better is not None:
                    self.paths[i] = better
                self._add(i)
            after = sum(len(p) - 1 for p in self.paths)
            if before - after < MIN_GAIN * before:
                break
        return self.paths

    def _free_after(self, t: int, g: CellIndex) -> bool:
        """Nobody else is in ``g`` from step ``t`` on."""
        n, occ = self.n_cells, self.occ
        return all(occ[s * n + g] < 0 for s in range(t, self.steps))

    def _row(self, i: int) -> list[int]:
        row = self.rows.get(i)
        if row is None:
            row = self.rows[i] = self.table[i].tolist()
        return row

    def _search_c(self, i: int, bound: int) -> list[CellIndex] | None:
        """:meth:`_search` in C (spacetime.c)."""
        assert earliest_in_c is not None
        self.search_id += 1
        length = earliest_in_c(self.indptr, self.indices, self.table[i], self.occ, self.parked,
                               self.seen, self.came, self.out, self.n_cells, self.steps,
                               self.paths[i][0], self.goals[i], bound, self.search_id,
                               MAX_EXPANDED)
        return self.out[:length].tolist() if length else None

    def _search(self, i: int, bound: int) -> list[CellIndex] | None:
        """The earliest path of robot i that arrives for good before step ``bound``, given
        every other robot's path; None if there is none (within the search's budget)."""
        start, goal = self.paths[i][0], self.goals[i]
        d = self._row(i)
        nbrs, n, steps = self.nbrs, self.n_cells, self.steps
        occ, parked, seen, came = self.occ, self.parked, self.seen, self.came
        self.search_id += 1
        sid = self.search_id
        # one int a state: f, then the later step first among equals, then the key
        span = steps * n
        heap: list[int] = [d[start] * span + (steps - 1) * n + start]
        seen[start] = sid
        expanded = 0
        while heap and expanded < MAX_EXPANDED:
            item: int = heapq.heappop(heap)
            f = item // span
            if f >= bound:
                return None
            rest = item - f * span
            t = steps - 1 - rest // n
            c = rest % n
            expanded += 1
            if c == goal and self._free_after(t, goal):
                path = [c]
                key = t * n + c
                for _ in range(t):
                    key = came[key]
                    path.append(key % n)
                return path[::-1]
            t1 = t + 1
            here = t * n + c
            # who stands in c next step (a swap: the one there then came from v)
            mover = occ[t1 * n + c]
            if parked[c] >= 0 and t1 >= parked[c]:
                mover = occ[parked[c] * n + c]
            row = nbrs[c]
            for k in range(len(row) + 1):
                v = row[k] if k < len(row) else c
                key = t1 * n + v
                if seen[key] == sid or t1 + d[v] >= bound:
                    continue
                since = parked[v]
                if occ[key] >= 0 or (0 <= since <= t1):
                    continue  # taken then
                if v != c and mover >= 0:
                    before = occ[since * n + v] if 0 <= since <= t else occ[here - c + v]
                    if before == mover:
                        continue  # a swap with the robot coming the other way
                seen[key] = sid
                came[key] = here
                heapq.heappush(heap, (t1 + d[v]) * span + (steps - 1 - t1) * n + v)
        return None


__all__ = ["refine"]
