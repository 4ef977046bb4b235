"""The path layer: ``k`` diverse candidate routes for one robot, without regard to the others.

The first candidate is the shortest path. Each next one is the cheapest path when every cell
of a floor node that earlier candidates cross costs ``1 + penalty × (how many of them cross
it)`` times its length (the start and goal nodes excepted): detours that leave the earlier
routes where a detour is cheap. Candidates with the same floor-node sequence count once.
"""

from __future__ import annotations

import numpy as np

from ..routing import Route, Router
from ..tiles import TileGraph
from ..types import CellIndex


def candidate_routes(router: Router, tiles: TileGraph, start: CellIndex, goal: CellIndex,
                     k: int, penalty: float = 1.0) -> list[Route]:
    """Up to ``k`` distinct routes from ``start`` to ``goal``, shortest first."""
    first = router.path(start, goal)
    if first is None:
        return []
    routes = [router.route(first, tiles)]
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
        path = router.path_weighted(start, goal, penalty * crossed[tiles.cell_node])
        if path is None:
            break
        route = router.route(path, tiles)
        if route.nodes not in seen:
            seen.add(route.nodes)
            routes.append(route)
    return routes


__all__ = ["candidate_routes"]
