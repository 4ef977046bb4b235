"""The warehouse map generator: shelf blocks, aisles, cross-aisles, corridors, bottlenecks.

The outermost ring is wall; inside it runs a free border corridor; the interior is a grid of
shelf blocks (``shelf_length`` × ``shelf_depth``) separated by aisles (rows) and cross-aisles
(columns). ``open_areas`` clears random rectangles of shelves; ``bottlenecks`` adds walls
across the whole floor along a cross-aisle, each with a few narrow doors. ``stations`` are
pick/drop cells spread along the left and right corridors. The result is seeded and always
4-connected (stray pockets are filled in).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .gridmap import GridMap
from .types import Cell


@dataclass(frozen=True)
class WarehouseParams:
    """Parameters of :func:`generate_warehouse` (the scenario's ``map`` block)."""

    width: int = 100
    height: int = 100
    shelf_length: int = 10
    shelf_depth: int = 2
    aisle_width: int = 2
    cross_aisle_width: int = 2
    border: int = 3
    bottlenecks: int = 2
    door_width: int = 2
    doors: int = 3
    open_areas: int = 1
    stations: int = 8


def generate_warehouse(p: WarehouseParams, seed: int) -> GridMap:
    """A seeded warehouse floor of ``p.width`` × ``p.height`` cells."""
    rng = np.random.default_rng([seed, 0x5EED])
    h, w = p.height, p.width
    free = np.zeros((h, w), dtype=bool)
    free[1:-1, 1:-1] = True  # outer wall ring
    x0, y0 = 1 + p.border, 1 + p.border
    x1, y1 = w - 1 - p.border, h - 1 - p.border
    pitch_x = p.shelf_length + p.cross_aisle_width
    pitch_y = p.shelf_depth + p.aisle_width
    nbx = max(0, (x1 - x0 + p.cross_aisle_width) // pitch_x)
    nby = max(0, (y1 - y0 + p.aisle_width) // pitch_y)
    # centre the block grid: the leftover widens the border corridor evenly
    x0 += (x1 - x0 - (nbx * pitch_x - p.cross_aisle_width)) // 2
    y0 += (y1 - y0 - (nby * pitch_y - p.aisle_width)) // 2
    cross_x: list[int] = []  # first column of each cross-aisle between shelf blocks
    for bx in range(x0, x0 + nbx * pitch_x, pitch_x):
        cross_x.append(bx + p.shelf_length)
        for by in range(y0, y0 + nby * pitch_y, pitch_y):
            free[by:by + p.shelf_depth, bx:bx + p.shelf_length] = False
    for _ in range(p.open_areas):
        aw = max(3, int(rng.integers(w // 8, w // 4 + 1)))
        ah = max(3, int(rng.integers(h // 8, h // 4 + 1)))
        ax = int(rng.integers(x0, max(x0 + 1, x1 - aw)))
        ay = int(rng.integers(y0, max(y0 + 1, y1 - ah)))
        free[ay:ay + ah, ax:ax + aw] = True
    inner_cross = cross_x[:-1]  # the gaps between two shelf blocks
    n_walls = min(p.bottlenecks, len(inner_cross))
    if n_walls:
        picks = rng.choice(len(inner_cross), size=n_walls, replace=False)
        for i in sorted(int(k) for k in picks):
            _door_wall(free, inner_cross[i], p, rng)
    free = _largest_component(free)
    stations = _stations(free, p.stations)
    return GridMap(free=free, name=f"warehouse-{w}x{h}-s{seed}", stations=stations)


def _door_wall(free: np.ndarray, x: int, p: WarehouseParams, rng: np.random.Generator) -> None:
    """A wall down the whole floor at column ``x`` with ``p.doors`` doors of ``p.door_width``."""
    h = free.shape[0]
    wall = np.ones(h, dtype=bool)
    wall[0] = wall[-1] = False
    span = max(1, (h - 2 - p.door_width) // max(1, p.doors))
    for d in range(p.doors):
        lo = 1 + d * span
        y = int(rng.integers(lo, max(lo + 1, lo + span - p.door_width)))
        wall[y:y + p.door_width] = False
    free[wall, x] = False


def _largest_component(free: np.ndarray) -> np.ndarray:
    labels, n = ndimage.label(free)  # 4-connected by default
    if n <= 1:
        return free
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return np.asarray(labels == int(sizes.argmax()), dtype=bool)


def _stations(free: np.ndarray, n: int) -> tuple[Cell, ...]:
    """``n`` free cells spread evenly down the left and right corridors."""
    if n <= 0:
        return ()
    h, w = free.shape
    out: list[Cell] = []
    for side, k in ((1, (n + 1) // 2), (w - 2, n // 2)):
        rows = [y for y in range(1, h - 1) if free[y, side]]
        if not rows or k == 0:
            continue
        for j in range(k):
            out.append((side, rows[(2 * j + 1) * len(rows) // (2 * k)]))
    return tuple(dict.fromkeys(out))


__all__ = ["WarehouseParams", "generate_warehouse"]
