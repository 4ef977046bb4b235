"""Where the shipped DMS model's arrival error is: by how much each robot was delayed.

Run from the repository root: ``python docs/eta-error/where.py [MAPS]`` (default 20: the
held-out generated maps of ``cameta-des eval --maps 20 --robots 250,500,1000 --seed 99``).
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from cameta_des.eta.checkpoint import load_model, shipped_models
from cameta_des.eta.evaluate import predict_goals
from cameta_des.lab.heldout import held_out

SCALES = (0.8, 1.0, 1.2, 1.5, 2.0)
BANDS = ((-1.0, 0.02), (0.02, 0.1), (0.1, 0.3), (0.3, 100.0))  # delay / actual arrival


def main(maps: int) -> None:
    model = load_model(shipped_models()[0]).eval()
    by_fleet: dict[int, list[np.ndarray]] = {}
    for robots, graph in held_out(maps, [250, 500, 1000], 99):  # the runs eval scores
        last = graph.goal_edges()
        assert graph.eta_label is not None
        actual = graph.eta_label[last].astype(np.float64)
        ok = np.isfinite(actual) & (actual > 0)
        rows = np.stack([actual, graph.eta_naive[last], predict_goals(model, graph)], axis=1)
        by_fleet.setdefault(robots, []).append(rows[ok])
    print("| robots | delay / arrival | robots | naive MAPE % | DMS MAPE % | DMS bias % "
          "| share of DMS error |")
    print("|---|---|---|---|---|---|---|")
    for fleet, parts in sorted(by_fleet.items()):
        act, naive, dms = np.concatenate(parts).T
        e_naive, e_dms = np.abs(naive - act) / act, np.abs(dms - act) / act
        delay = (act - naive) / act
        print(f"| {fleet} | all | {len(act)} | {100 * e_naive.mean():.2f} | "
              f"{100 * e_dms.mean():.2f} | {100 * ((dms - act) / act).mean():+.2f} | 100 % |")
        for lo, hi in BANDS:
            sel = (delay >= lo) & (delay < hi)
            if not sel.any():
                continue
            band = f"{max(lo, 0):g}-{hi:g}" if hi < 100 else f">= {lo:g}"
            print(f"| {fleet} | {band} | {100 * sel.mean():.1f} % | "
                  f"{100 * e_naive[sel].mean():.2f} | {100 * e_dms[sel].mean():.2f} | "
                  f"{100 * ((dms - act) / act)[sel].mean():+.2f} | "
                  f"{100 * e_dms[sel].sum() / e_dms.sum():.1f} % |")
    act, naive, dms = np.concatenate(by_fleet[max(by_fleet)]).T
    for c in SCALES:  # every predicted delay scaled: would a calibration do?
        scaled = naive + c * (dms - naive)
        print(f"{max(by_fleet)} robots, predicted delays x {c:g}: DMS MAPE "
              f"{100 * (np.abs(scaled - act) / act).mean():.2f} %")


if __name__ == "__main__":
    torch.set_num_threads(2)
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
