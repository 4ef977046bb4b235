"""Where the local planner's extra walking at cell level goes: the steps the robots took
against their routes' steps, how many of those steps came straight back (A-B-A) or into a
node the robot had already been in, and the reroutes by reason (one-shot, noise 0).

Run from the repository root (a minute or two)::

    python docs/eta-error/walking.py scenarios/maps/warehouse-10-20-10-2-1.map 300,600
    python docs/eta-error/walking.py 8 300,600      # 8 held-out generated floors (seed 99)
"""

from __future__ import annotations

import sys
from collections import Counter

from detours import cell_runs  # (beside this script)

from cameta_des import records as R
from cameta_des.runner import prepare, simulate
from cameta_des.sinks import ListSink


def main(where: str, fleets: list[int]) -> None:
    runs = cell_runs(where, fleets)
    print("| fleet | extra steps (of the routes') | A-B-A steps (of the extra) | steps into a node "
          "visited before (of the extra) | reroutes by reason |")
    print("|---|---|---|---|---|")
    for fleet in fleets:
        steps: Counter[str] = Counter()
        reasons: Counter[str] = Counter()
        for _, scn in (x for x in runs if x[0] == fleet):
            prep = prepare(scn)
            sink = ListSink([R.Enter, R.Reroute])
            simulate(scn, [sink], prepared=prep)
            walked = [[int(r.nodes[0])] for r in prep.routes]
            for rec in sink.records:
                if isinstance(rec, R.Enter) and rec.prev >= 0:
                    walked[rec.robot].append(rec.node)
                elif isinstance(rec, R.Reroute):
                    reasons[rec.reason] += 1
            steps["route"] += sum(len(r.nodes) - 1 for r in prep.routes)
            steps["taken"] += sum(len(w) - 1 for w in walked)
            # a step back where it came from, and the step that took it there, are both extra
            steps["back"] += 2 * sum(sum(1 for i in range(2, len(w)) if w[i] == w[i - 2])
                                     for w in walked)
            steps["again"] += sum(len(w) - len(set(w)) for w in walked)
        extra = steps["taken"] - steps["route"]
        print(f"| {fleet} | {extra} ({100 * extra / steps['route']:.0f} %) | {steps['back']} "
              f"({100 * steps['back'] / extra:.0f} %) | {steps['again']} "
              f"({100 * steps['again'] / extra:.0f} %) | "
              f"{', '.join(f'{k} {v}' for k, v in reasons.most_common())} |")


if __name__ == "__main__":
    main(sys.argv[1], [int(x) for x in sys.argv[2].split(",")])
