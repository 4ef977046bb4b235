"""How far the arrivals move when the run is disturbed a little: the same sample with
execution noise (``noise.forced_wait_prob`` P, same seed) against the noise-free run the labels
come from. If a few random waits moved the arrivals as much as congestion does, no model could
predict them from the plan; they do not.

Run from the repository root: ``python docs/eta-error/perturb.py [MAPS]`` (default 20).
"""

from __future__ import annotations

import sys

import numpy as np

from cameta_des.eta.graph import EtaGraph
from cameta_des.lab.dataset import plan_specs, simulate_scenario


def arrivals(graph: EtaGraph) -> tuple[np.ndarray, np.ndarray]:
    last = graph.goal_edges()
    assert graph.eta_label is not None
    return graph.eta_label[last].astype(np.float64), graph.eta_naive[last].astype(np.float64)


def main(maps: int, probs: tuple[float, ...] = (1e-4, 1e-3)) -> None:
    naive_err: dict[int, list[np.ndarray]] = {}
    moved: dict[tuple[int, float], list[np.ndarray]] = {}
    for spec in plan_specs(maps, [250, 500, 1000], 99):
        base = spec.scenario()
        act, naive = arrivals(simulate_scenario(base))
        ok = np.isfinite(act) & (act > 0)
        naive_err.setdefault(spec.robots, []).append(np.abs(naive - act)[ok] / act[ok])
        for p in probs:
            noisy = base.model_copy(update={"noise": base.noise.model_copy(
                update={"forced_wait_prob": p})})
            other, _ = arrivals(simulate_scenario(noisy))
            both = ok & np.isfinite(other)
            moved.setdefault((spec.robots, p), []).append(
                np.abs(other - act)[both] / act[both])
    head = " | ".join(f"noise {p:g} against none, MAPE %" for p in probs)
    print(f"| robots | naive MAPE % | {head} |")
    print("|---|---|" + "---|" * len(probs))
    for fleet, parts in sorted(naive_err.items()):
        cells = " | ".join(f"{100 * np.concatenate(moved[(fleet, p)]).mean():.2f}"
                           for p in probs)
        print(f"| {fleet} | {100 * np.concatenate(parts).mean():.2f} | {cells} |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
