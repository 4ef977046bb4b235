"""How much of the shipped DMS model's arrival error is in robots the local planner took off
their route (a reroute or a back-off when a deadlock was broken), whose naive route, the one
the model is given, is not the way they went.

Run from the repository root: ``python docs/eta-error/rerouted.py [MAPS]`` (default 20: the
held-out generated maps of ``cameta-des eval --maps 20 --robots 250,500,1000 --seed 99``).
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from cameta_des import records as R
from cameta_des.eta.checkpoint import load_model, shipped_models
from cameta_des.eta.evaluate import predict_goals
from cameta_des.lab.dataset import plan_specs, simulate_scenario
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


def main(maps: int) -> None:
    model = load_model(shipped_models()[0]).eval()
    rows: dict[int, list[np.ndarray]] = {}
    for spec in plan_specs(maps, [250, 500, 1000], 99):  # the runs eval scores
        scenario = spec.scenario()
        graph = simulate_scenario(scenario)
        last = graph.goal_edges()
        assert graph.eta_label is not None
        actual = graph.eta_label[last].astype(np.float64)
        ok = np.isfinite(actual) & (actual > 0)
        cols: list[np.ndarray] = [actual, graph.eta_naive[last], predict_goals(model, graph),
                                  reroutes(scenario, spec.robots)]
        rows.setdefault(spec.robots, []).append(np.stack(cols, axis=1)[ok])
    print("| fleet | arrivals | rerouted | of those delayed by >= 0.3 | share of DMS error "
          "| naive / DMS MAPE %, rerouted | not rerouted |")
    print("|---|---|---|---|---|---|---|")
    for fleet, parts in sorted(rows.items()):
        act, naive, dms, rer = np.concatenate(parts).T
        e_naive, e_dms = np.abs(naive - act) / act, np.abs(dms - act) / act
        off = rer > 0
        heavy = (act - naive) / act >= 0.3
        rerouted = (f"{100 * e_naive[off].mean():.2f} / {100 * e_dms[off].mean():.2f}"
                    if off.any() else "-")
        print(f"| {fleet} | {len(act)} | {100 * off.mean():.1f} % | "
              f"{100 * off[heavy].mean() if heavy.any() else 0.0:.1f} % | "
              f"{100 * e_dms[off].sum() / e_dms.sum():.1f} % | {rerouted} | "
              f"{100 * e_naive[~off].mean():.2f} / {100 * e_dms[~off].mean():.2f} |")


if __name__ == "__main__":
    torch.set_num_threads(1)
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
