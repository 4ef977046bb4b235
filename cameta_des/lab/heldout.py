"""Held-out samples for ``cameta-des eval``, simulated now: fresh generated maps (a seed the
training data did not use) or random tasks on a given map file."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

from ..eta.data import TILES_OF_4, Resolution
from ..eta.graph import EtaGraph
from ..paths import real
from ..scenario import Scenario, scenario_from_dict
from .dataset import MAX_SIDE, plan_specs, simulate_sample, simulate_scenario


def map_scenario(map_file: Path, robots: int, seed: int,
                 resolution: Resolution = TILES_OF_4) -> Scenario:
    return scenario_from_dict({
        "name": f"{map_file.stem}-r{robots}", "seed": seed,
        "map": {"file": str(real(map_file)), "connectivity": resolution.connectivity},
        "tiles": resolution.tiles(),
        "fleet": {"robots": robots}, "tasks": {"kind": "one_shot"},
        "run": {"until_s": 20_000.0},
    })


def held_out(maps: int, fleets: Sequence[int], seed: int, max_size: int = MAX_SIDE,
             resolution: Resolution = TILES_OF_4) -> Iterable[tuple[int, EtaGraph]]:
    """Fresh generated maps (a seed the training data did not use), simulated now; sides up
    to ``max_size`` cells (smaller maps make the same fleet denser)."""
    for spec in plan_specs(maps, fleets, seed, max_size=max_size, resolution=resolution):
        yield spec.robots, simulate_sample(spec)


def on_map(map_file: Path, fleets: Sequence[int], seed: int, runs: int = 3,
           resolution: Resolution = TILES_OF_4) -> Iterable[tuple[int, EtaGraph]]:
    """Random one-shot tasks on a given map file, ``runs`` seeds per fleet size."""
    for robots in fleets:
        for k in range(runs):
            yield robots, simulate_scenario(map_scenario(map_file, robots, seed * 1000 + k,
                                                         resolution))


__all__ = ["held_out", "map_scenario", "on_map"]
