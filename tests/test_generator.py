"""The warehouse generator: seeded, connected, with stations, at any size up to 512."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from cameta_des.generator import WarehouseParams, generate_warehouse


@pytest.mark.parametrize("size", [16, 60, 100, 512])
def test_connected_with_walls_and_stations(size: int) -> None:
    grid = generate_warehouse(WarehouseParams(width=size, height=size), seed=3)
    _, n = ndimage.label(grid.free)
    assert n == 1
    assert not grid.free[0].any() and not grid.free[:, 0].any()  # outer wall
    assert 0.3 < grid.free.mean() < 0.95
    assert grid.stations and all(grid.is_free(s) for s in grid.stations)


def test_seeded() -> None:
    p = WarehouseParams(width=80, height=60, bottlenecks=2, open_areas=2)
    a, b, c = (generate_warehouse(p, s).free for s in (1, 1, 2))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_bottleneck_walls_leave_narrow_doors() -> None:
    open_ = generate_warehouse(WarehouseParams(width=80, height=60, bottlenecks=0,
                                               open_areas=0), 1).free
    walled = generate_warehouse(WarehouseParams(width=80, height=60, bottlenecks=1,
                                                open_areas=0, doors=2, door_width=1), 1).free
    cols = np.flatnonzero((open_ != walled).any(axis=0))
    assert len(cols) == 1
    assert walled[1:-1, cols[0]].sum() == 2  # two one-cell doors in the wall
