"""The cell-level pay-off plot: mean makespan and sum of costs per planner variant over the
seeds, with 95 % intervals of the mean, one row of panels per map.
``python docs/payoff-cell/plot.py docs/payoff-cell/runs.jsonl OUT.png`` (each line a run's
figures: its ``variant``, its ``map`` (none: warehouse-10-20-10-2-1) and the summary's)."""

from __future__ import annotations

import json
import math
import statistics as st
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

MAPS = {  # map -> its title
    "warehouse-10-20-10-2-1": "MovingAI warehouse-10-20-10-2-1 (in the training data)",
    "warehouse-10-20-10-2-2": "warehouse-10-20-10-2-2, drawn by the rule (held out)",
    "warehouse-20-40-10-2-1": "warehouse-20-40-10-2-1, drawn by the rule (held out)",
}
VARIANTS = {  # variant -> label
    "astar": "astar",
    "congestion": "congestion",
    "congestion-replan": "congestion\n+ replan",
    "cell-k4-replan": "cameta\n+ replan",
    "cell-k4-cr": "cameta\n+ cong. route",
    "cell-k4-cr-replan": "cameta\n+ cong. route\n+ replan",
    "ways-k4-cr-replan": "cameta, model\nwith ways round\n+ cong. route\n+ replan",
    "ways-k4-cr-replan-sum05": "the same,\ncost: sum\n(0.5 s)",
    "ways-k4-cr-replan-sum": "the same,\ncost: sum\n(0.1 s)",
    "ways-k4-cr-replan-sum-mx50": "the same,\n+ makespan\nweight 50",
}


def main(runs: Path, out: Path) -> None:
    values: dict[tuple[str, str], list[dict[str, float]]] = defaultdict(list)
    for line in runs.read_text().splitlines():
        run = json.loads(line)
        values[run.get("map", "warehouse-10-20-10-2-1"), run["variant"]].append(run)
    maps = [m for m in MAPS if any(k[0] == m for k in values)]
    fig, axes = plt.subplots(len(maps), 2, figsize=(13, 4.2 * len(maps)), squeeze=False)
    for row, m in zip(axes, maps, strict=True):
        for ax, key, title in ((row[0], "makespan_s", "makespan (s)"),
                               (row[1], "sum_of_costs_s", "sum of costs (s)")):
            labels, means, cis = [], [], []
            for variant, label in VARIANTS.items():
                xs = [r[key] for r in values.get((m, variant), [])]
                if len(xs) < 2:
                    continue
                labels.append(f"{label}\n(n={len(xs)})")
                means.append(st.mean(xs))
                cis.append(1.96 * st.stdev(xs) / math.sqrt(len(xs)))
            ax.errorbar(range(len(labels)), means, yerr=cis, fmt="o", capsize=4)
            ax.set_xticks(range(len(labels)), labels, fontsize=7)
            ax.set_title(f"{MAPS[m]}: {title}", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Cell level, 400 robots, noise 1e-3 (mean, 95 % CI)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
