"""The path layer: ``k`` diverse candidate routes for one robot, without regard to the others.

The first candidate is the shortest path. Each next one is the cheapest path when every cell
of a floor node that earlier candidates cross costs ``1 + penalty × (how many of them cross
it)`` times its length (the start and goal nodes excepted): detours that leave the earlier
routes where a detour is cheap. Candidates with the same floor-node sequence count once.
When the local planner reroutes a robot around a deadlock (``planner.replan``), no candidate
crosses the deadlocked nodes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..route import Route
from ..routing import Router
from ..tiles import TileGraph
from ..types import CellIndex

AVOIDED = 1e9  # the penalty on a cell the candidates must not cross: taken only if unavoidable


def candidate_routes(router: Router, tiles: TileGraph, start: CellIndex, goal: CellIndex,
                     k: int, penalty: float = 1.0, avoid: npt.NDArray[np.bool_] | None = None,
                     first: Route | None = None) -> list[Route]:
    """Up to ``k`` distinct routes from ``start`` to ``goal``, shortest first; with ``avoid``
    (per cell) none crosses those cells, and ``first`` (a route that does not) comes first in
    place of the shortest path."""
    if first is None:
        path = router.path(start, goal)
        if path is None:
            return []
        first = router.route(path, tiles)
    routes = [first]
    if k <= 1 or start == goal:
        return routes
    crossed = np.zeros(tiles.n_nodes, dtype=np.float64)
    seen = {routes[0].nodes}
    ends = {int(tiles.cell_node[start]), int(tiles.cell_node[goal])}
    for _ in range(2 * (k - 1)):  # a repeat costs one more try, within limits
        if len(routes) == k:
            break
        for n in set(routes[-1].nodes) - ends:
            crossed[n] += 1.0
        extra = penalty * crossed[tiles.cell_node]
        if avoid is not None:
            extra += AVOIDED * avoid
        path = router.path_weighted(start, goal, extra)
        if path is None or (avoid is not None and bool(avoid[path].any())):
            break
        route = router.route(path, tiles)
        if route.nodes not in seen:
            seen.add(route.nodes)
            routes.append(route)
    return routes


__all__ = ["AVOIDED", "candidate_routes"]
