"""``cameta-des bench``: the standard measurements, reported as plain figures."""

from __future__ import annotations

import resource
import sys
import time
from typing import Any

from .runner import prepare, simulate
from .scenario import scenario_from_dict


def standard_scenario(robots: int = 1000, size: int = 100, seed: int = 1) -> dict[str, Any]:
    """The standard bench scenario: generated warehouse, tiles of 4, one-shot A*, noise 1e-3."""
    return {
        "name": f"bench-{size}x{size}-{robots}",
        "seed": seed,
        "map": {"generator": "warehouse", "width": size, "height": size},
        "tiles": {"size": 4, "capacity": {"cells_per_robot": 1}},
        "fleet": {"robots": robots, "speed_cells_s": 1.0},
        "tasks": {"kind": "one_shot"},
        "noise": {"forced_wait_prob": 1e-3},
        "planner": {"kind": "astar"},
    }


def peak_rss_mb() -> float:
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024.0 if sys.platform != "darwin" else kb / 1024.0 / 1024.0


def bench_sim(robots: int = 1000, size: int = 100, seed: int = 1) -> dict[str, Any]:
    """Run the standard scenario once, with no sink but the summary; return the figures."""
    wall0 = time.perf_counter()
    scenario = scenario_from_dict(standard_scenario(robots, size, seed))
    prep = prepare(scenario)
    result = simulate(scenario, prepared=prep)
    wall = time.perf_counter() - wall0
    s = result.summary
    return {
        "scenario": scenario.name,
        "robots": robots,
        "map": f"{size}x{size}",
        "nodes": prep.tiles.n_nodes,
        "arrived": s["arrived"],
        "makespan_s": s["makespan_s"],
        "transitions": s["transitions"],
        "events": s["events"],
        "plan_s": round(prep.plan_s, 3),
        "sim_cpu_s": round(result.sim_cpu_s, 3),
        "transitions_per_s": round(s["transitions"] / max(result.sim_cpu_s, 1e-9)),
        "wall_s": round(wall, 3),
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }


__all__ = ["bench_sim", "peak_rss_mb", "standard_scenario"]
