"""Tiles: the floor nodes (components of free cells per tile) and their association edges.

The grid is cut into ``size`` × ``size`` tiles. Each 4-connected component of free cells inside
one tile is a *floor node* (a wall splitting a tile gives stacked nodes). *Association* edges
join nodes between which a legal move exists (under the map's connectivity), plus a self-loop on
every node. Pure numpy/scipy: no simulation here.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .gridmap import GridMap
from .types import CellIndex, NodeId

FEATURE_NAMES: tuple[str, ...] = (
    "free_fraction",   # component cells / tile cells
    "tile_free_fraction",  # all free cells of the tile / tile cells
    "open_n", "open_e", "open_s", "open_w",  # border cells with a move out, / size
    "degree",          # association neighbours (no self-loop) / 8
    "stacked",         # components in this tile (1 = plain tile)
    "x", "y",          # centroid, normalised to [0, 1] by the map size
)


@dataclass(frozen=True, eq=False)
class TileGraph:
    """Floor nodes of a map at one tile size.

    Attributes:
        size: tile side in cells.
        cell_node: ``(n_free,)`` node id of every free cell (compact cell index).
        node_tile: ``(n_nodes, 2)`` tile ``(tx, ty)`` of every node.
        node_size: ``(n_nodes,)`` free cells in each node.
        capacity: ``(n_nodes,)`` robots a node admits at once.
        edges: ``(n_edges, 2)`` association edges, both directions, self-loops included,
            sorted.
        features: ``(n_nodes, len(FEATURE_NAMES))`` static node features.
    """

    size: int
    connectivity: int
    cell_node: npt.NDArray[np.int64]
    node_tile: npt.NDArray[np.int64]
    node_size: npt.NDArray[np.int64]
    capacity: npt.NDArray[np.int64]
    edges: npt.NDArray[np.int64]
    features: npt.NDArray[np.float64]
    neighbours: tuple[tuple[NodeId, ...], ...]
    @property
    def n_nodes(self) -> int:
        return len(self.node_size)

    @cached_property
    def cells_of(self) -> list[list[CellIndex]]:
        """Every node's cells (compact indices), as Python lists (built once per map)."""
        order = np.argsort(self.cell_node, kind="stable")
        bounds = np.searchsorted(self.cell_node[order], np.arange(self.n_nodes + 1)).tolist()
        flat = order.tolist()
        return [flat[a:b] for a, b in itertools.pairwise(bounds)]

    def node_cells(self, node: NodeId) -> npt.NDArray[np.int64]:
        """Compact indices of the cells of ``node``."""
        return np.flatnonzero(self.cell_node == node)


def capacities(node_size: npt.NDArray[np.int64], fixed: int | None,
               cells_per_robot: float | None) -> npt.NDArray[np.int64]:
    """Capacity per node: a fixed number, or one robot per ``cells_per_robot`` free cells."""
    if fixed is not None:
        return np.full(len(node_size), fixed, dtype=np.int64)
    assert cells_per_robot is not None
    return np.maximum(1, np.floor(node_size / cells_per_robot)).astype(np.int64)


NARROW_CAPACITY = 2  # a node admitting at most this many robots is a narrow spot ...
NARROW_AGAINST = 4  # ... on a floor whose nodes admit at least this many


def narrow_cells(tiles: TileGraph) -> npt.NDArray[np.bool_]:
    """The cells of narrow spots (compact cell index): nodes that admit one or two robots
    where others admit four or more, such as the corner of a tile that a diagonal wall cuts
    off. Two-way traffic through one jams; routes keep off them where a way round costs
    little. None at cell level, nor where every node admits the same."""
    cap = tiles.capacity
    if len(cap) == 0 or int(cap.max()) < NARROW_AGAINST:
        return np.zeros(len(tiles.cell_node), dtype=np.bool_)
    return (cap <= NARROW_CAPACITY)[tiles.cell_node]


def admits(tiles: TileGraph, rule: str) -> str:
    """What the floor nodes admit, in words: the scenario's ``rule`` and the range it gives."""
    lo, hi, total = int(tiles.capacity.min()), int(tiles.capacity.max()), int(tiles.capacity.sum())
    each = f"{lo}" if lo == hi else f"{lo}-{hi}"
    return f"{rule}: {each} a node, {total:,} in all"


def build_tiles(grid: GridMap, size: int, connectivity: int = 4, capacity: int | None = 1,
                cells_per_robot: float | None = None) -> TileGraph:
    """Cut ``grid`` into tiles of ``size`` cells and build the floor-node graph."""
    cells = grid.free_cells()  # (n, 2) x, y
    n = len(cells)
    tx, ty = cells[:, 0] // size, cells[:, 1] // size
    tiles_x = -(-grid.width // size)
    tile_id = ty * tiles_x + tx
    # 4-neighbour links inside a tile -> components
    src, dst, _ = grid.move_edges(4)
    same = tile_id[src] == tile_id[dst]
    link = coo_matrix((np.ones(int(same.sum())), (src[same], dst[same])), shape=(n, n))
    _, comp = connected_components(link, directed=False)
    # order nodes by tile (row-major), then by their first cell: stable and readable
    first = np.full(comp.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, comp, np.arange(n))
    order = np.lexsort((first, tile_id[first]))
    relabel = np.empty_like(order)
    relabel[order] = np.arange(len(order))
    cell_node = relabel[comp].astype(np.int64)
    n_nodes = len(order)
    node_size = np.bincount(cell_node, minlength=n_nodes).astype(np.int64)
    node_first = first[order]
    node_tile = np.stack([tx[node_first], ty[node_first]], axis=1).astype(np.int64)

    msrc, mdst, _ = grid.move_edges(connectivity)
    a, b = cell_node[msrc], cell_node[mdst]
    cross = a != b
    # node pairs as one integer each (u * n + v: sorted as the rows): a 1-D sort is far
    # faster than unique rows, and a 4096 x 4096 map is cut in seconds
    key = _sorted_unique(a[cross] * n_nodes + b[cross])
    pairs = np.stack([key // n_nodes, key % n_nodes], axis=1)
    ekey = _sorted_unique(np.concatenate([key, np.arange(n_nodes, dtype=np.int64)
                                          * (n_nodes + 1)]))  # + self-loops
    edges = np.stack([ekey // n_nodes, ekey % n_nodes], axis=1).astype(np.int64)
    # each node's neighbours, sorted: a slice of the sorted pairs
    bounds = np.searchsorted(pairs[:, 0], np.arange(n_nodes + 1)).tolist()
    ends = pairs[:, 1].tolist()
    neighbours = [ends[bounds[u]:bounds[u + 1]] for u in range(n_nodes)]

    features = _features(grid, size, cells, cell_node, node_size, node_tile, msrc, mdst,
                         neighbours, tile_id, node_first)
    return TileGraph(
        size=size,
        connectivity=connectivity,
        cell_node=cell_node,
        node_tile=node_tile,
        node_size=node_size,
        capacity=capacities(node_size, capacity, cells_per_robot),
        edges=edges,
        features=features,
        neighbours=tuple(tuple(nb) for nb in neighbours),
    )


def _sorted_unique(values: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """``np.unique`` by a plain sort (numpy's hashing unique is several times slower on
    millions of values)."""
    v = np.sort(values)
    return v[np.concatenate([[True], v[1:] != v[:-1]])] if len(v) else v


def _features(grid: GridMap, size: int, cells: npt.NDArray[np.int64],
              cell_node: npt.NDArray[np.int64], node_size: npt.NDArray[np.int64],
              node_tile: npt.NDArray[np.int64], msrc: npt.NDArray[np.int64],
              mdst: npt.NDArray[np.int64], neighbours: list[list[int]],
              tile_id: npt.NDArray[np.int64], node_first: npt.NDArray[np.int64]
              ) -> npt.NDArray[np.float64]:
    n_nodes = len(node_size)
    area = float(size * size)
    feats = np.zeros((n_nodes, len(FEATURE_NAMES)), dtype=np.float64)
    feats[:, 0] = node_size / area
    tile_free = np.bincount(tile_id, minlength=int(tile_id.max()) + 1)
    node_tile_id = tile_id[node_first]
    feats[:, 1] = tile_free[node_tile_id] / area
    # openings: distinct border cells of a node with an orthogonal move into another tile
    dx = cells[mdst, 0] - cells[msrc, 0]
    dy = cells[mdst, 1] - cells[msrc, 1]
    out = (tile_id[msrc] != tile_id[mdst]) & ((dx == 0) | (dy == 0))
    for col, (ddx, ddy) in zip((2, 3, 4, 5), ((0, -1), (1, 0), (0, 1), (-1, 0)), strict=True):
        sel = out & (dx == ddx) & (dy == ddy)
        border = np.zeros(len(cells), dtype=np.bool_)  # each cell once (no sort needed)
        border[msrc[sel]] = True
        feats[:, col] = np.bincount(cell_node[border], minlength=n_nodes) / size
    feats[:, 6] = np.array([len(nb) for nb in neighbours], dtype=np.float64) / 8.0
    stacked = np.bincount(node_tile_id, minlength=int(tile_id.max()) + 1)
    feats[:, 7] = stacked[node_tile_id]
    sx = np.bincount(cell_node, weights=cells[:, 0], minlength=n_nodes) / node_size
    sy = np.bincount(cell_node, weights=cells[:, 1], minlength=n_nodes) / node_size
    feats[:, 8] = (sx + 0.5) / grid.width
    feats[:, 9] = (sy + 0.5) / grid.height
    return feats


__all__ = ["FEATURE_NAMES", "TileGraph", "admits", "build_tiles", "capacities"]
