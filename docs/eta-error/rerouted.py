"""How much of a DMS model's arrival error is in robots the local planner took off their route
(a detour, a reroute round a deadlock or a jam, a back-off), whose naive route, the one the
model is given, is not the way they went; beside the floor replayed by the engine's rules
alone (``queueing.replay_leave``, at the model's patience), as a predictor.

Run from the repository root::

    python docs/eta-error/rerouted.py [MAPS]            # the 20 held-out generated maps of
                                                        # cameta-des eval --maps 20 --seed 99
    python docs/eta-error/rerouted.py --map scenarios/maps/warehouse-10-20-10-2-1.map \\
        --tile-size 1 --robots 300,600                  # eval --map's runs, at cell level
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

import cameta_des.eta.graph as G
import cameta_des.eta.queues as Q
from cameta_des import records as R
from cameta_des.eta.checkpoint import load_model, shipped_models
from cameta_des.eta.data import Resolution
from cameta_des.eta.evaluate import predict_goals
from cameta_des.eta.queueing import replay_leave
from cameta_des.lab.dataset import plan_specs, simulate_scenario
from cameta_des.lab.heldout import map_scenario
from cameta_des.runner import prepare, simulate
from cameta_des.scenario import Scenario
from cameta_des.sinks import ListSink


def reroutes(scenario: Scenario, robots: int) -> np.ndarray:
    """How often each robot was rerouted (or backed off) in the run."""
    sink = ListSink([R.Reroute])
    simulate(scenario, [sink], prepared=prepare(scenario))
    out = np.zeros(robots)
    for rec in sink.records:
        assert isinstance(rec, R.Reroute)
        out[rec.robot] += 1
    return out


def replayed(g: G.EtaGraph, patience: float) -> np.ndarray:
    """Every robot's arrival in the replay of the naive routes."""
    node, starts, dur, first = Q._fleet_stays(g)
    servers = np.maximum(1, np.floor(G._cells(g))).astype(np.int64)
    leave, _ = replay_leave(node.tolist(), starts.tolist(), dur.tolist(), first.tolist(),
                            servers.tolist(), g.robot_prio.astype(np.float64).tolist(), patience)
    return np.asarray(leave)[g.goal_edges()]


def scenarios(args: argparse.Namespace) -> Iterator[tuple[int, Scenario]]:
    fleets = [int(r) for r in args.robots.split(",")]
    res = Resolution(args.tile_size, None, 4)
    if args.map is None:  # the runs eval scores
        for spec in plan_specs(args.maps, fleets, 99, resolution=res):
            yield spec.robots, spec.scenario()
        return
    for robots in fleets:  # eval --map's runs
        for k in range(3):
            yield robots, map_scenario(args.map, robots, 1000 + k, res)


def _mape(e_naive: np.ndarray, e_dms: np.ndarray, mask: np.ndarray) -> str:
    return (f"{100 * e_naive[mask].mean():.2f} / {100 * e_dms[mask].mean():.2f}"
            if mask.any() else "-")


def main(args: argparse.Namespace) -> None:
    path = args.checkpoint or shipped_models()[0]
    model = load_model(path).eval()
    patience = Q.PATIENCE.get(str(model.queue), Q.PATIENCE["replay"])
    rows: dict[int, list[np.ndarray]] = {}
    for robots, scenario in scenarios(args):
        graph = simulate_scenario(scenario)
        last = graph.goal_edges()
        assert graph.eta_label is not None
        actual = graph.eta_label[last].astype(np.float64)
        ok = np.isfinite(actual) & (actual > 0)
        cols: list[np.ndarray] = [actual, graph.eta_naive[last], predict_goals(model, graph),
                                  replayed(graph, patience), reroutes(scenario, robots)]
        rows.setdefault(robots, []).append(np.stack(cols, axis=1)[ok])
    print(f"{path.name}; the replay's patience {patience:g} s")
    print("| fleet | arrivals | rerouted | of those delayed by >= 0.3 | share of naive / DMS error "
          "| naive / replay / DMS MAPE % | rerouted | not rerouted |")
    print("|---|---|---|---|---|---|---|---|")
    for fleet, parts in sorted(rows.items()):
        act, naive, dms, rep, rer = np.concatenate(parts).T
        e_naive, e_dms = np.abs(naive - act) / act, np.abs(dms - act) / act
        e_rep = np.abs(rep - act) / act
        off = rer > 0
        heavy = (act - naive) / act >= 0.3

        print(f"| {fleet} | {len(act)} | {100 * off.mean():.1f} % | "
              f"{100 * off[heavy].mean() if heavy.any() else 0.0:.1f} % | "
              f"{100 * e_naive[off].sum() / e_naive.sum():.1f} / "
              f"{100 * e_dms[off].sum() / e_dms.sum():.1f} % | "
              f"{100 * e_naive.mean():.2f} / {100 * e_rep.mean():.2f} / "
              f"{100 * e_dms.mean():.2f} | {_mape(e_naive, e_dms, off)} | "
              f"{_mape(e_naive, e_dms, ~off)} |")


if __name__ == "__main__":
    torch.set_num_threads(1)
    ap = argparse.ArgumentParser()
    ap.add_argument("maps", nargs="?", type=int, default=20)
    ap.add_argument("--map", type=Path)
    ap.add_argument("--tile-size", type=int, default=4)
    ap.add_argument("--robots", default="250,500,1000")
    ap.add_argument("--checkpoint", type=Path)
    main(ap.parse_args())
