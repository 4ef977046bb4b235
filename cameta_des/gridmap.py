"""The occupancy grid: free cells, neighbours under 4- or 8-connectivity, image loading."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import MapError
from .types import Cell

SQRT2 = math.sqrt(2.0)

# (dx, dy, cost) in a fixed order: the order is part of reproducibility.
MOVES_4: tuple[tuple[int, int], ...] = ((1, 0), (0, 1), (-1, 0), (0, -1))
MOVES_8: tuple[tuple[int, int], ...] = (*MOVES_4, (1, 1), (-1, 1), (-1, -1), (1, -1))


@dataclass(frozen=True, eq=False)
class GridMap:
    """A grid of square cells; ``free[y, x]`` is True where a robot may stand.

    Row 0 is the top row, as in MovingAI files and images.
    """

    free: npt.NDArray[np.bool_]
    name: str = "map"
    source: str | None = None
    stations: tuple[Cell, ...] = ()
    _index: npt.NDArray[np.int64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.free.ndim != 2 or self.free.size == 0:
            raise MapError(self.source or self.name, "a map needs at least one row and column")
        index = np.full(self.free.shape, -1, dtype=np.int64)
        ys, xs = np.nonzero(self.free)
        index[ys, xs] = np.arange(len(ys))
        object.__setattr__(self, "_index", index)

    @property
    def width(self) -> int:
        return int(self.free.shape[1])

    @property
    def height(self) -> int:
        return int(self.free.shape[0])

    @property
    def n_free(self) -> int:
        return int(self.free.sum())

    def in_bounds(self, cell: Cell) -> bool:
        x, y = cell
        return 0 <= x < self.width and 0 <= y < self.height

    def is_free(self, cell: Cell) -> bool:
        return self.in_bounds(cell) and bool(self.free[cell[1], cell[0]])

    def index_of(self, cell: Cell) -> int:
        """Compact index of a free cell (row-major order of free cells)."""
        return int(self._index[cell[1], cell[0]])

    def cell_of(self, index: int) -> Cell:
        ys, xs = np.nonzero(self.free)
        return int(xs[index]), int(ys[index])

    def free_cells(self) -> npt.NDArray[np.int64]:
        """All free cells as an ``(n_free, 2)`` array of ``(x, y)``, in compact-index order."""
        ys, xs = np.nonzero(self.free)
        return np.stack([xs, ys], axis=1).astype(np.int64)

    @cached_property
    def cell_xy(self) -> list[Cell]:
        """``(x, y)`` of every free cell as Python ints, in compact-index order (the engine's
        table for its records; built once per map, when the map is prepared)."""
        ys, xs = np.nonzero(self.free)
        return list(zip(xs.tolist(), ys.tolist(), strict=True))

    @property
    def index_grid(self) -> npt.NDArray[np.int64]:
        """``index_grid[y, x]``: compact index of the cell, -1 on obstacles."""
        return self._index

    def neighbours(self, cell: Cell, connectivity: int) -> list[tuple[Cell, float]]:
        """Legal moves from ``cell``; diagonals only without corner cutting."""
        x, y = cell
        out: list[tuple[Cell, float]] = []
        for dx, dy in MOVES_4 if connectivity == 4 else MOVES_8:
            nx, ny = x + dx, y + dy
            if not self.is_free((nx, ny)):
                continue
            if dx and dy:
                if not (self.is_free((nx, y)) and self.is_free((x, ny))):
                    continue
                out.append(((nx, ny), SQRT2))
            else:
                out.append(((nx, ny), 1.0))
        return out

    def move_edges(self, connectivity: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64],
                                                        npt.NDArray[np.float64]]:
        """Every legal move as arrays ``(src_index, dst_index, cost)``, vectorised."""
        free = self.free
        h, w = free.shape
        src: list[npt.NDArray[np.int64]] = []
        dst: list[npt.NDArray[np.int64]] = []
        cost: list[npt.NDArray[np.float64]] = []
        for dx, dy in MOVES_4 if connectivity == 4 else MOVES_8:
            # ok[y, x]: move from (x, y) to (x+dx, y+dy) is legal.
            ok = np.zeros_like(free)
            ys = slice(max(0, -dy), h - max(0, dy))
            xs = slice(max(0, -dx), w - max(0, dx))
            ys2 = slice(max(0, dy), h - max(0, -dy))
            xs2 = slice(max(0, dx), w - max(0, -dx))
            ok[ys, xs] = free[ys, xs] & free[ys2, xs2]
            if dx and dy:
                # Both orthogonal cells must be free: no corner cutting.
                ok[ys, xs] &= free[ys, xs2] & free[ys2, xs]
            yy, xx = np.nonzero(ok)
            src.append(self._index[yy, xx])
            dst.append(self._index[yy + dy, xx + dx])
            cost.append(np.full(len(yy), SQRT2 if dx and dy else 1.0))
        return np.concatenate(src), np.concatenate(dst), np.concatenate(cost)


MAX_SIDE = 4096  # cells of a map's side, as the generator's (map.width, map.height)


def _gray(img: Any) -> npt.NDArray[np.float64]:
    """Each pixel's lightness, 0 to 1 of the image's full scale (16-bit images by their own:
    Pillow's "L" clips them to 255)."""
    if img.mode in ("I;16", "I;16B", "I;16L", "I"):
        wide = np.asarray(img, dtype=np.float64)
        return wide / (65535.0 if img.mode != "I" or wide.max() > 255 else 255.0)
    return np.asarray(img.convert("L"), dtype=np.float64) / 255.0


def load_image(path: Path, threshold: float = 0.5, negate: bool = False) -> GridMap:
    """A PGM/PNG occupancy image: light pixels (>= threshold of full scale) are free.

    ``negate`` swaps the meaning (dark = free). Row 0 of the image is row 0 of the map.
    """
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        raise MapError(path, "no such image file")
    try:
        with warnings.catch_warnings():  # (PIL's bomb warning: the size is checked here)
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(path)  # reads the header: the size, before any pixel
        with img:
            w, h = img.size
            if w > MAX_SIDE or h > MAX_SIDE:  # (as a .map's sides, and the generator's)
                raise MapError(path, f"expected an image of at most {MAX_SIDE} x {MAX_SIDE} "
                               f"pixels, found {w} x {h}")
            gray = _gray(img)
    except Image.DecompressionBombError:  # (Pillow's own limit, past ours: too large)
        raise MapError(path, f"expected an image of at most {MAX_SIDE} x {MAX_SIDE} pixels, "
                       "found one far larger") from None
    except (UnidentifiedImageError, OSError, ValueError) as exc:  # (ValueError: bad pixels)
        raise MapError(path, f"not a readable PGM/PNG image ({exc})") from None
    free = gray >= threshold
    if negate:
        free = ~free
    if not free.any():
        raise MapError(path, f"no free pixel at threshold {threshold}")
    return GridMap(free=free, name=path.stem, source=str(path))


__all__ = ["MAX_SIDE", "MOVES_4", "MOVES_8", "SQRT2", "GridMap",
           "load_image"]
