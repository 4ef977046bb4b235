"""A floor as a layout engineer looks at it (``cameta-des map``): its figures, and a picture of
its cells, tiles and stations.

The figures say what the simulation will see: free cells and how they hang together, the floor
nodes the tiles cut them into (stacked where a wall splits a tile), how many robots the floor
admits at once, and the narrow places: nodes that admit one robot, and *cut nodes*, whose
removal splits the floor (every robot crossing between the two sides must pass them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .gridmap import GridMap
from .outputs import save_atomic
from .tasks import components
from .tiles import TileGraph, admits

# picture colours (r, g, b)
WALL, FLOOR, NARROW, CUT, STATION, TILE_LINE = ((40, 40, 48), (236, 236, 230), (250, 205, 120),
                                                (230, 90, 70), (60, 120, 230), (200, 200, 192))


def figures(grid: GridMap, tiles: TileGraph, robots: int | None = None,
            rule: str | None = None) -> dict[str, Any]:
    """What the floor holds, as plain values (the ``--json`` of ``cameta-des map``)."""
    labels = components(grid, tiles.connectivity)
    sizes = np.bincount(labels)
    per_tile = np.bincount(_tile_of(tiles))
    cut = cut_nodes(tiles)
    out: dict[str, Any] = {
        "map": grid.name,
        "source": grid.source,
        "width": grid.width,
        "height": grid.height,
        "free_cells": grid.n_free,
        "obstacle_fraction": round(1.0 - grid.n_free / (grid.width * grid.height), 4),
        "connectivity": tiles.connectivity,
        "components": len(sizes),
        "largest_component_fraction": round(float(sizes.max()) / grid.n_free, 4),
        "tile_size": tiles.size,
        "tiles": int((per_tile > 0).sum()),
        "nodes": tiles.n_nodes,
        "stacked_nodes": int(per_tile[per_tile > 1].sum()),
        "capacity": int(tiles.capacity.sum()),
        "node_capacity": admits(tiles, rule) if rule is not None else None,
        "narrow_nodes": int((tiles.capacity == 1).sum()),
        "cut_nodes": len(cut),
        "mean_degree": round(float(np.mean([len(n) for n in tiles.neighbours])), 3),
        "stations": [list(c) for c in grid.stations],
    }
    if robots is not None:
        out["robots"] = robots
        out["floor_use"] = round(robots / max(1, out["capacity"]), 4)
    return out


def _tile_of(tiles: TileGraph) -> npt.NDArray[np.int64]:
    """A tile id per node (nodes of one tile share it)."""
    tx, ty = tiles.node_tile[:, 0], tiles.node_tile[:, 1]
    return (ty * (int(tx.max()) + 1) + tx).astype(np.int64)


def cut_nodes(tiles: TileGraph) -> list[int]:
    """Articulation points of the floor-node graph (Tarjan's low-link, iteratively)."""
    n = tiles.n_nodes
    adj = tiles.neighbours
    disc = [-1] * n
    low = [0] * n
    cut: set[int] = set()
    clock = 0
    for root in range(n):
        if disc[root] >= 0:
            continue
        disc[root] = low[root] = clock
        clock += 1
        children = 0
        stack = [(root, -1, iter(adj[root]))]
        while stack:
            v, parent, it = stack[-1]
            for w in it:
                if disc[w] < 0:
                    disc[w] = low[w] = clock
                    clock += 1
                    if v == root:
                        children += 1
                    stack.append((w, v, iter(adj[w])))
                    break
                if w != parent:
                    low[v] = min(low[v], disc[w])
            else:
                stack.pop()
                if parent >= 0:
                    low[parent] = min(low[parent], low[v])
                    if parent != root and low[v] >= disc[parent]:
                        cut.add(parent)
        if children > 1:
            cut.add(root)
    return sorted(cut)


def splits(tiles: TileGraph, node: int) -> int:
    """Pieces ``node``'s part of the floor falls into without it (a check of
    :func:`cut_nodes`: a cut node's part falls into two or more)."""
    def labels(keep: npt.NDArray[np.bool_]) -> npt.NDArray[np.int32]:
        e = tiles.edges[keep[tiles.edges[:, 0]] & keep[tiles.edges[:, 1]]]
        g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(tiles.n_nodes,) * 2)
        return np.asarray(connected_components(g, directed=False)[1], dtype=np.int32)

    keep = np.ones(tiles.n_nodes, dtype=bool)
    whole = labels(keep)
    part = whole == whole[node]
    keep[node] = False
    return len(np.unique(labels(keep)[part & keep]))


def picture(grid: GridMap, tiles: TileGraph, path: Path, scale: int = 0,
            flag: str | None = None) -> tuple[int, int]:
    """A PNG of the floor: walls dark, tile borders thin lines, nodes that admit one robot
    amber, cut nodes red, stations blue. ``scale``: pixels per cell (default: about 800
    pixels across). Returns the image size."""
    from PIL import Image

    s = scale if scale > 0 else max(2, min(12, 800 // max(grid.width, grid.height)))
    node = np.full(grid.free.shape, -1, dtype=np.int64)
    cells = grid.free_cells()
    node[cells[:, 1], cells[:, 0]] = tiles.cell_node
    rgb = np.empty((*grid.free.shape, 3), dtype=np.uint8)
    rgb[:] = WALL
    rgb[grid.free] = FLOOR
    narrow = np.zeros(tiles.n_nodes + 1, dtype=bool)
    narrow[:-1] = tiles.capacity == 1
    cut = np.zeros(tiles.n_nodes + 1, dtype=bool)
    cut[cut_nodes(tiles)] = True
    if tiles.size > 1:  # at cell level every cell is a node: colouring it says nothing
        rgb[narrow[node] & grid.free] = NARROW
    rgb[cut[node] & grid.free] = CUT
    for x, y in grid.stations:
        rgb[y, x] = STATION
    img = np.repeat(np.repeat(rgb, s, axis=0), s, axis=1)
    if tiles.size > 1 and s >= 3:  # tile borders on free cells
        step = tiles.size * s
        for k in range(step, img.shape[1], step):
            col = img[:, k]
            col[(col == FLOOR).all(axis=1)] = TILE_LINE
        for k in range(step, img.shape[0], step):
            row = img[k]
            row[(row == FLOOR).all(axis=1)] = TILE_LINE
    save_atomic(path, lambda tmp: Image.fromarray(img, "RGB").save(tmp, format="PNG"), flag)
    return int(img.shape[1]), int(img.shape[0])


__all__ = ["cut_nodes", "figures", "picture", "splits"]
