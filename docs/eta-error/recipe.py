"""What the experiments here share: more eta-edge features for training and evaluation alike,
and the recipe of the width test in ``docs/eta-error/experiments.md`` (DMS, 6 epochs, 3 of
them the Huber warm-up, no route load, width 64) with its table on the 20 held-out maps."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

import cameta_des.eta.features as FE
import cameta_des.eta.graph as G
import cameta_des.eta.queues as Q
import cameta_des.eta.tensors as TN

_features = FE.features


def add_edge_features(extra: Callable[[G.EtaGraph], npt.NDArray[np.float32]],
                      width: int) -> None:
    """Every eta edge gets ``width`` more columns, ``extra(graph)`` (E, width)."""

    def features(graph: G.EtaGraph, queue: str = "none") -> tuple[Any, Any]:
        attr, robots = _features(graph)
        return np.concatenate([attr, extra(graph)], axis=1), robots

    TN.features = features  # what to_tensors reads: training and evaluation alike
    Q.EDGE_DIM += width  # the model's encoders read it (queues.edge_dim)


def train_and_report(data: Path, out: Path, resume: bool = False, epochs: int = 6
                     ) -> list[tuple[int, G.EtaGraph]]:
    """Train (unless ``out`` is there, or to ``resume``) and print the table; the held-out
    samples, for more figures. ``epochs``: 6 is the width test's recipe, 10 the shipped
    model's (3 of them the Huber warm-up either way)."""
    from cameta_des.eta.checkpoint import load_model
    from cameta_des.eta.evaluate import table
    from cameta_des.eta.train import train
    from cameta_des.lab.heldout import held_out

    if not out.exists() or resume:
        train(data, out, "dms", epochs=epochs, seed=0, warmup=3, route_load=False, resume=resume)
    samples = list(held_out(20, [250, 500, 1000], 99))
    rows = table(samples, {"dms": load_model(out)})
    naive = next(r["mape"] for r in rows if r["method"] == "naive" and r["robots"] == "average")
    for r in rows:
        under = (f"  {100 * (1 - r['mape'] / naive):.1f} % under naive"
                 if r["robots"] == "average" else "")
        print(f"{r['method']:6} {r['robots']!s:8} {r['rmse']:6.2f} / {r['mape']:5.2f} / "
              f"{r['mae']:5.2f}{under}")
    return samples
