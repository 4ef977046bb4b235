"""Datasets for the ETA model, made by the simulator (Lab work: it runs the engine, which the
model package may not).

A sample is one floor (a generated warehouse or a map file) with a fleet on random one-shot
tasks, simulated; its labelled graph is stored as ``cameta_des.eta.data`` reads it. The split is
by map: every fleet size of one map goes to the same split.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import records as R
from ..errors import UserError
from ..eta.data import SPLITS, TILES_OF_4, Resolution, load_graph, save_graph
from ..eta.graph import TILE_SIDE, EtaGraph, StaticLayer, build_graph
from ..movingai import load_map
from ..outputs import lock_folder, write_atomic
from ..paths import real
from ..runner import prepare, simulate
from ..scenario import Scenario, scenario_from_dict
from ..sinks import ListSink

FLEETS = (250, 500, 1000)
MAX_SIDE = 100  # cells: the generated maps' largest side ("up to 100 x 100")


@dataclass(frozen=True)
class SampleSpec:
    """What to simulate for one sample (reproducible from these fields alone): a generated
    warehouse, or the map file ``map_file`` (then the layout fields are unused)."""

    map_id: int
    map_seed: int
    robots: int
    seed: int
    width: int
    height: int
    shelf_length: int
    aisle_width: int
    bottlenecks: int
    open_areas: int
    noise: float = 0.0
    tile_size: int = TILE_SIDE
    capacity: int | None = None
    connectivity: int = 4
    map_file: str | None = None

    @property
    def name(self) -> str:
        return f"map{self.map_id:05d}-r{self.robots}" + (
            f"-s{self.seed}" if self.map_file is not None else "")

    @property
    def resolution(self) -> Resolution:
        return Resolution(self.tile_size, self.capacity, self.connectivity)

    def scenario(self) -> Scenario:
        floor: dict[str, Any] = (
            {"file": self.map_file} if self.map_file is not None else
            {"generator": "warehouse", "width": self.width, "height": self.height,
             "shelf_length": self.shelf_length, "aisle_width": self.aisle_width,
             "cross_aisle_width": self.aisle_width, "bottlenecks": self.bottlenecks,
             "open_areas": self.open_areas, "seed": self.map_seed})
        return scenario_from_dict({
            "name": self.name, "seed": self.seed,
            "map": {**floor, "connectivity": self.connectivity},
            "tiles": self.resolution.tiles(),
            "fleet": {"robots": self.robots},
            "tasks": {"kind": "one_shot"},
            "noise": {"forced_wait_prob": self.noise},
            "run": {"until_s": 20_000.0},
        })


def plan_specs(maps: int, fleets: Sequence[int], seed: int, noise: float = 0.0,
               max_size: int = MAX_SIDE, resolution: Resolution = TILES_OF_4,
               map_files: Sequence[Path] = (), map_runs: int = 8) -> list[SampleSpec]:
    """``maps`` varied warehouse layouts, each with every fleet size that fits it (a fleet
    needs room: the map's side grows with the fleet, up to ``max_size``); then ``map_runs``
    random task sets of every fleet size on each of ``map_files`` (each a map of its own
    for the split), where the fleet fits."""
    rng = np.random.default_rng([seed, 0xE7A])
    out = []
    res = asdict(resolution)  # (a SampleSpec's fields of the same names)
    for m in range(maps):
        map_seed = int(rng.integers(0, 2**31 - 1))
        big = max(fleets)
        low = int(min(max_size, 40 + 60 * math.sqrt(big / 1000)))
        side = int(rng.integers(low, max_size + 1))
        width = side
        height = int(np.clip(side * rng.uniform(0.7, 1.0), 40, max_size))
        shape: dict[str, Any] = dict(
            width=width, height=height, shelf_length=min(int(rng.integers(6, 14)), width - 8),
            aisle_width=int(rng.integers(1, 3)), bottlenecks=int(rng.integers(0, 4)),
            open_areas=int(rng.integers(0, 3)))
        for robots in fleets:
            cells = width * height * 0.5  # about half the floor is free
            if robots > 0.3 * cells:
                continue
            out.append(SampleSpec(map_id=m, map_seed=map_seed, robots=robots,
                                  seed=int(rng.integers(0, 2**31 - 1)), noise=noise,
                                  **shape, **res))
    for i, path in enumerate(map_files):
        free = int(load_map(path).free.sum())
        for robots in fleets:
            if robots > 0.3 * free:
                continue
            for _ in range(map_runs):
                out.append(SampleSpec(map_id=maps + i, map_seed=0, robots=robots,
                                      seed=int(rng.integers(0, 2**31 - 1)), width=0, height=0,
                                      shelf_length=0, aisle_width=0, bottlenecks=0,
                                      open_areas=0, noise=noise, **res,
                                      map_file=str(real(path))))
    return out


def split_of(map_id: int, seed: int) -> str:
    """train / val / test by map (stable for a given seed)."""
    u = np.random.default_rng([seed, 0x5B1, map_id]).random()
    acc = 0.0
    for name, frac in SPLITS.items():
        acc += frac
        if u < acc:
            return name
    return "test"


def simulate_sample(spec: SampleSpec) -> EtaGraph:
    """Run ``spec`` and return its labelled graph."""
    return simulate_scenario(spec.scenario())


def simulate_scenario(scenario: Scenario) -> EtaGraph:
    """Run a one-shot scenario and return the labelled graph of its naive routes."""
    prep = prepare(scenario)
    sink = ListSink([R.Dispatch, R.Enter, R.Arrive])
    simulate(scenario, [sink], prepared=prep)
    prio = np.zeros(len(prep.routes), dtype=np.float32)
    arrive = np.full(len(prep.routes), np.nan)
    entered: list[list[tuple[float, int]]] = [[] for _ in prep.routes]
    for rec in sink.records:
        if isinstance(rec, R.Dispatch):
            prio[rec.robot] = rec.priority
        elif isinstance(rec, R.Enter) and rec.prev >= 0:
            entered[rec.robot].append((rec.t, rec.node))
        elif isinstance(rec, R.Arrive):
            arrive[rec.robot] = rec.t
    graph = build_graph(StaticLayer.of(prep.tiles), prep.routes, prio.tolist(),
                        1.0 / scenario.fleet.speed_cells_s)
    label = np.full(len(graph.eta_robot), np.nan, dtype=np.float32)
    start = 0
    for r, route in enumerate(prep.routes):
        k = len(route.nodes)
        # leaving planned node j = entering planned node j + 1, while the robot keeps to plan
        j = 0
        for t, node in entered[r]:
            if j + 1 < k and node == route.nodes[j + 1]:
                label[start + j] = t
                j += 1
            else:
                break  # rerouted or backed off: the rest of the plan is unknown
        label[start + k - 1] = arrive[r]
        start += k
    graph.eta_label = label
    graph.eta_mask = np.isfinite(label) & (label > 0)
    return graph


def is_sample_file(name: str) -> bool:
    """A name :func:`generate` writes a sample under (``SampleSpec.name`` + ``.npz``)."""
    return re.fullmatch(r"map\d{5,}-r\d+(-s\d+)?\.npz", name) is not None


def _make(args: tuple[SampleSpec, str]) -> dict[str, Any]:
    spec, folder = args
    path = Path(folder) / f"{spec.name}.npz"
    graph = None
    if path.exists():  # resumable: samples already on disk are kept, unless damaged
        try:
            graph = load_graph(path)
        except UserError:
            graph = None
    if graph is None:
        graph = simulate_sample(spec)
        save_graph(graph, path)  # (whole or not at all)
    return {"file": path.name, "edges": len(graph.eta_robot), "robots_n": len(graph.robot_prio)}


def generate(folder: Path, specs: Sequence[SampleSpec], seed: int, jobs: int | None = None,
             progress: Any = None, settings: dict[str, Any] | None = None) -> dict[str, Any]:
    """Simulate ``specs`` (:func:`plan_specs` of ``seed``) into ``folder`` (in parallel;
    resumable: samples already there are kept) and write the manifest, which records
    ``settings`` too; one writer of a folder at a time (a second is refused while the first
    holds it)."""
    with lock_folder(folder, "--out", "dataset"):
        if not (folder / "manifest.json").exists():  # (a resumed run is checked against it)
            write_atomic(folder / "manifest.json", json.dumps(
                {"seed": seed, **(settings or {}), "complete": False, "samples": []},
                indent=1), "--out")
        rows: list[dict[str, Any]] = []
        with multiprocessing.get_context("spawn").Pool(jobs or os.cpu_count() or 1) as pool:
            for spec, info in zip(specs, pool.imap(_make, [(s, str(folder)) for s in specs]),
                                  strict=True):
                rows.append({**asdict(spec), **info, "split": split_of(spec.map_id, seed)})
                if progress is not None:
                    progress()
        manifest = {"seed": seed, **(settings or {}), "samples": rows}
        write_atomic(folder / "manifest.json", json.dumps(manifest, indent=1), "--out")
        return manifest


__all__ = ["FLEETS", "MAX_SIDE", "SampleSpec", "generate", "is_sample_file", "plan_specs",
           "simulate_sample", "simulate_scenario", "split_of"]
