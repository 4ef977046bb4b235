"""Arrival-time accuracy of the naive ETA and of trained models on labelled samples, in the
paper's table layout (RMSE / MAPE % / MAE per fleet size, and their average); the held-out
samples ``cameta-des eval`` scores are simulated by ``cameta_des.lab.heldout``."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import torch

from .graph import EtaGraph
from .model import EtaModel
from .tensors import to_tensors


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


__all__ = ["predict_goals", "table"]
