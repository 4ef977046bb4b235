"""The floor a scenario describes: its occupancy grid (a generated warehouse, a MovingAI map
or an image) and the tile graph the robots move on."""

from __future__ import annotations

from .generator import WarehouseParams, generate_warehouse
from .gridmap import GridMap, load_image
from .movingai import load_map
from .scenario import MapConfig, Scenario
from .tiles import TileGraph, build_tiles


def load_grid(cfg: MapConfig, seed: int) -> GridMap:
    """The occupancy grid a scenario's ``map`` block names."""
    if cfg.file is not None:
        return load_map(cfg.file)
    if cfg.image is not None:
        return load_image(cfg.image, cfg.threshold, cfg.negate)
    params = WarehouseParams(**{k: getattr(cfg, k) for k in WarehouseParams.__dataclass_fields__})
    return generate_warehouse(params, cfg.seed if cfg.seed is not None else seed)


def make_tiles(scenario: Scenario, grid: GridMap) -> TileGraph:
    cap = scenario.tiles.capacity
    fixed = cap if isinstance(cap, int) else None
    per = None if isinstance(cap, int) else cap.cells_per_robot
    return build_tiles(grid, scenario.tiles.size, scenario.map.connectivity, fixed, per)


__all__ = ["load_grid", "make_tiles"]
