"""Tasks: who starts where and goes where (one-shot), and the lifelong task stream.

Random draws always respect the start nodes' capacities and give every robot a goal it can
reach (maps need not be connected). Pure numpy: no simulation here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .errors import KeyedTaskError, PlacementError, TaskError
from .gridmap import GridMap
from .movingai import ScenEntry
from .tiles import TileGraph
from .types import Cell, CellIndex


@dataclass(frozen=True)
class Placement:
    """Starts (and, for one-shot runs, goals) as compact cell indices."""

    starts: tuple[CellIndex, ...]
    goals: tuple[CellIndex, ...] = ()


def components(grid: GridMap, connectivity: int) -> npt.NDArray[np.int64]:
    """Connected-component label of every free cell under ``connectivity``."""
    src, dst, _ = grid.move_edges(connectivity)
    n = grid.n_free
    g = coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    return np.asarray(labels, dtype=np.int64)


def random_starts(tiles: TileGraph, n: int, rng: np.random.Generator,
                  allowed: npt.NDArray[np.bool_] | None = None) -> list[CellIndex]:
    """``n`` distinct free cells, never more robots in a node than its capacity."""
    load = np.zeros(tiles.n_nodes, dtype=np.int64)
    out: list[CellIndex] = []
    for c in rng.permutation(len(tiles.cell_node)).tolist():
        if allowed is not None and not allowed[c]:
            continue
        node = tiles.cell_node[c]
        if load[node] < tiles.capacity[node]:
            load[node] += 1
            out.append(c)
            if len(out) == n:
                return out
    cells = len(tiles.cell_node) if allowed is None else int(np.count_nonzero(allowed))
    if cells == 0:
        raise PlacementError(f"cannot place {n} robots: no free cell of this floor lets a "
                             "robot move (each is cut off from the others); give a map with "
                             "room")
    if len(out) == cells:  # the cells, not the nodes' capacity, are what run out
        raise PlacementError(f"cannot place {n} robots: each starts on a free cell of its own "
                             f"and this floor has {cells:,} (where a robot can move); lower "
                             f"fleet.robots (--robots) to {cells} or fewer, or use a larger map")
    raise PlacementError(f"cannot place {n} robots: {len(out):,} fit on this floor at once (its "
                    f"{tiles.n_nodes:,} floor nodes admit {_admit_range(tiles)} each at "
                    f"tiles.size {tiles.size}); lower fleet.robots (--robots) to {len(out)} "
                    "or fewer, or let each node admit more with tiles.capacity (--capacity N "
                    "robots a node, or --capacity cells:N for one robot per N free cells)")


def _admit_range(tiles: TileGraph) -> str:
    lo, hi = int(tiles.capacity.min()), int(tiles.capacity.max())
    return ("1 robot" if hi == 1 else f"{lo}-{hi} robots") if lo != hi or hi == 1 \
        else f"{hi} robots"


def random_one_shot(grid: GridMap, tiles: TileGraph, connectivity: int, n: int,
                    rng: np.random.Generator) -> Placement:
    """Random distinct starts and distinct goals, each goal reachable from its start."""
    labels = components(grid, connectivity)
    size = np.bincount(labels)
    starts = random_starts(tiles, n, rng, allowed=size[labels] >= 2)
    pools: dict[int, list[int]] = {}
    for c in rng.permutation(len(labels)).tolist():
        pools.setdefault(int(labels[c]), []).append(c)
    goals: list[CellIndex] = []
    for s in starts:
        pool = pools[int(labels[s])]
        k = next((j for j in range(len(pool) - 1, -1, -1) if pool[j] != s), None)
        if k is None:
            raise TaskError(f"cannot give {n} robots distinct reachable goals on this map "
                            "(too many robots for its connected areas)")
        goals.append(pool.pop(k))
    return Placement(tuple(starts), tuple(goals))


def scen_one_shot(grid: GridMap, tiles: TileGraph, connectivity: int,
                  entries: Sequence[ScenEntry], agents: int, source: str) -> Placement:
    """The first ``agents`` start/goal pairs of a ``.scen`` file, checked."""
    if agents > len(entries):
        raise TaskError(f"{source}: tasks.agents (--agents) is {agents}, but the file lists "
                        f"only {len(entries)} start/goal pairs; give --agents "
                        f"{len(entries)} or fewer")
    chosen = entries[:agents]
    labels = components(grid, connectivity)
    seen: dict[Cell, int] = {}
    load = np.zeros(tiles.n_nodes, dtype=np.int64)
    starts: list[int] = []
    goals: list[int] = []
    for e in chosen:
        if e.start in seen:
            raise TaskError(f"{source}:{e.line}: start {list(e.start)} is also the start of "
                            f"line {seen[e.start]} (duplicate starts)")
        seen[e.start] = e.line
        s, g = grid.index_of(e.start), grid.index_of(e.goal)
        if labels[s] != labels[g]:
            raise TaskError(f"{source}:{e.line}: goal {list(e.goal)} cannot be reached from "
                            f"start {list(e.start)}")
        node = tiles.cell_node[s]
        load[node] += 1
        if load[node] > tiles.capacity[node]:
            tx, ty = tiles.node_tile[node].tolist()
            raise TaskError(f"{source}:{e.line}: more robots start in tile ({tx}, {ty}) than "
                            f"it admits ({int(tiles.capacity[node])}: tiles.capacity); use "
                            "tiles.size 1, or a higher tiles.capacity (--capacity N robots a "
                            "node, or --capacity cells:N for one robot per N free cells)")
        starts.append(s)
        goals.append(g)
    return Placement(tuple(starts), tuple(goals))


def check_cells(grid: GridMap, cells: Sequence[Cell], what: str) -> list[CellIndex]:
    """Compact indices of user-given cells, rejecting walls and out-of-map cells."""
    out = []
    for i, cell in enumerate(cells):
        if not grid.in_bounds(cell):
            raise KeyedTaskError(f"{what}[{i}] {list(cell)} is outside the "
                                 f"{grid.width}x{grid.height} map")
        if not grid.is_free(cell):
            raise KeyedTaskError(f"{what}[{i}] {list(cell)} is on an obstacle")
        out.append(grid.index_of(cell))
    return out


@dataclass
class TaskStream:
    """A Poisson stream of (pickup, drop) tasks between stations; seeded."""

    stations: list[CellIndex]
    rate_per_s: float
    rng: np.random.Generator

    def next_gap(self) -> float:
        return float(self.rng.exponential(1.0 / self.rate_per_s))

    def next_pair(self) -> tuple[CellIndex, CellIndex]:
        i, j = self.rng.choice(len(self.stations), size=2, replace=False).tolist()
        return self.stations[i], self.stations[j]


__all__ = [
    "Placement",
    "TaskStream",
    "check_cells",
    "components",
    "random_one_shot",
    "random_starts",
    "scen_one_shot",
]
