"""The cell-level pay-off plot: mean makespan and sum of costs per planner variant over the
seeds, with 95 % intervals of the mean. ``python docs/payoff-cell/plot.py RUNS_DIR OUT.png``
(RUNS_DIR: the summaries, ``<variant>-s<seed>.json``; the variants in VARIANTS)."""

from __future__ import annotations

import json
import math
import statistics as st
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

VARIANTS = {  # file prefix -> label
    "astar": "astar",
    "congestion": "congestion",
    "congestion-replan": "congestion\n+ replan",
    "cell-k4-replan": "cameta\n+ replan",
    "cell-k4-cr": "cameta\n+ cong. route",
    "cell-k4-cr-replan": "cameta\n+ cong. route\n+ replan",
    "ways-k4-cr-replan": "cameta, model\nwith ways round\n+ cong. route\n+ replan",
}


def main(runs: Path, out: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
    for ax, key, title in ((axes[0], "makespan_s", "makespan (s)"),
                           (axes[1], "sum_of_costs_s", "sum of costs (s)")):
        labels, means, cis = [], [], []
        for prefix, label in VARIANTS.items():
            values = [json.loads(f.read_text())[key] for f in sorted(runs.glob(f"{prefix}-s*.json"))
                      if f.name[len(prefix):].startswith("-s")]
            if len(values) < 2:
                continue
            labels.append(f"{label}\n(n={len(values)})")
            means.append(st.mean(values))
            cis.append(1.96 * st.stdev(values) / math.sqrt(len(values)))
        ax.errorbar(range(len(labels)), means, yerr=cis, fmt="o", capsize=4)
        ax.set_xticks(range(len(labels)), labels, fontsize=7)
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("MovingAI warehouse-10-20-10-2-1 at cell level, 400 agents, noise 1e-3 "
                 "(mean, 95 % CI)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
