"""``cameta-des eval``: arrival-time accuracy of the naive ETA and of trained models, in the
paper's table layout (RMSE / MAPE % / MAE per fleet size, and their average)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..scenario import Scenario, scenario_from_dict
from .data import MAX_SIDE, TILES_OF_4, Resolution, plan_specs, simulate_sample, simulate_scenario
from .graph import EtaGraph, to_tensors
from .model import EtaModel


def map_scenario(map_file: Path, robots: int, seed: int,
                 resolution: Resolution = TILES_OF_4) -> Scenario:
    return scenario_from_dict({
        "name": f"{map_file.stem}-r{robots}", "seed": seed,
        "map": {"file": str(map_file.resolve()), "connectivity": resolution.connectivity},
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


def predict_goals(model: EtaModel, graph: EtaGraph) -> np.ndarray:
    """Predicted arrival of every robot (DMS-style inference: predictions fed back)."""
    with torch.no_grad():
        pred: np.ndarray = model(to_tensors([graph], queue=model.queue), teacher=False).numpy()
    out: np.ndarray = pred[graph.goal_edges()]
    return out


def table(samples: Iterable[tuple[int, EtaGraph]], models: dict[str, EtaModel],
          progress: Callable[[], None] | None = None) -> list[dict[str, Any]]:
    """Rows ``{method, robots, rmse, mape, mae, n}`` per fleet size, then ``robots`` =
    "average" (the mean of the per-fleet figures, as the paper averages)."""
    errors: dict[tuple[str, int], list[np.ndarray]] = {}
    truth: dict[tuple[str, int], list[np.ndarray]] = {}
    for robots, g in samples:
        goal = g.goal_edges()
        assert g.eta_label is not None
        y = g.eta_label[goal].astype(np.float64)
        ok = np.isfinite(y) & (y > 0)
        preds = {"naive": g.eta_naive[goal].astype(np.float64)}
        for name, model in models.items():
            preds[name] = predict_goals(model, g)
        for name, p in preds.items():
            errors.setdefault((name, robots), []).append(p[ok] - y[ok])
            truth.setdefault((name, robots), []).append(y[ok])
        if progress is not None:
            progress()
    rows: list[dict[str, Any]] = []
    methods = ["naive", *models]
    fleets = sorted({r for _, r in errors})
    for name in methods:
        per = []
        for robots in fleets:
            e = np.concatenate(errors[(name, robots)])
            y = np.concatenate(truth[(name, robots)])
            row: dict[str, Any] = {
                "method": name, "robots": robots, "rmse": float(np.sqrt(np.mean(e ** 2))),
                "mape": float(100 * np.mean(np.abs(e) / y)), "mae": float(np.mean(np.abs(e))),
                "n": len(e)}
            per.append(row)
            rows.append(row)
        rows.append({"method": name, "robots": "average",
                     "rmse": float(np.mean([r["rmse"] for r in per])),
                     "mape": float(np.mean([r["mape"] for r in per])),
                     "mae": float(np.mean([r["mae"] for r in per])),
                     "n": int(sum(r["n"] for r in per))})
    return rows


__all__ = ["held_out", "map_scenario", "on_map", "predict_goals", "table"]
