"""The floor replayed by the engine's rules, alone, as a predictor of the arrivals (issue 5):
how close :func:`cameta_des.eta.queueing.replay_leave` (blocking, the engine's priority order,
rotated wait-for cycles, a push after ``patience`` seconds on a knot) comes to the simulated
arrival times, beside naive and the network of queues at 1.5 times the free cells; MAPE %.

With a dataset folder, on its validation maps (the first 20 of each fleet size; where the
patience was chosen: ``--patience 15,22,30,45,60,90`` gives each); without, on the 20
held-out maps of ``cameta-des eval --maps 20 --robots 250,500,1000 --seed 99`` (simulated
first: about two minutes).

Run from the repository root::

    python docs/eta-error/replay_alone.py [data/eta2700] [--patience 30]
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from network_alone import Errors, add, arrivals, print_table  # (this folder's)

import cameta_des.eta.graph as G
import cameta_des.eta.queues as Q
from cameta_des.eta.data import load_graph
from cameta_des.eta.queueing import REPLAY_PATIENCE, replay_leave


def validation(folder: Path, per_fleet: int = 20) -> Iterator[tuple[int, G.EtaGraph]]:
    """The first ``per_fleet`` validation samples of each fleet size of a dataset."""
    rows = [r for r in json.loads((folder / "manifest.json").read_text())["samples"]
            if r["split"] == "val"]
    for robots in sorted({r["robots"] for r in rows}):
        for r in [r for r in rows if r["robots"] == robots][:per_fleet]:
            yield robots, load_graph(folder / r["file"])


def replayed(g: G.EtaGraph, patience: float) -> np.ndarray:
    """Every stay's leave time in the replay (NaN: never left)."""
    node, starts, dur, first = Q._fleet_stays(g)
    servers = np.maximum(1, np.floor(G._cells(g))).astype(np.int64)
    leave, _ = replay_leave(node.tolist(), starts.tolist(), dur.tolist(), first.tolist(),
                            servers.tolist(), g.robot_prio.astype(np.float64).tolist(), patience)
    return np.asarray(leave)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", type=Path)
    ap.add_argument("--patience", default=str(REPLAY_PATIENCE))
    args = ap.parse_args()
    patiences = [float(p) for p in args.patience.split(",")]
    samples = (validation(args.data) if args.data else
               ((robots, g) for robots, g, *_ in arrivals()))
    err: Errors = {}
    for robots, g in samples:
        goal = g.goal_edges()
        assert g.eta_label is not None
        y = g.eta_label[goal].astype(np.float64)
        ok = np.isfinite(y) & (y > 0)
        goal, y = goal[ok], y[ok]
        naive = g.eta_naive[goal].astype(np.float64)
        net = np.expm1(5.0 * Q.eta_network(g)[goal, 1].astype(np.float64))  # (1.5 x)
        preds = {"naive": naive, "network, 1.5 x the cells": naive + net}
        for p in patiences:
            left = replayed(g, p)[goal]
            preds[f"replay, patience {p:g} s"] = np.where(np.isnan(left), naive, left)
        add(err, robots, preds, y)
    print_table(err)


if __name__ == "__main__":
    main()
