"""At cell level, how much of the arrival error is the way the robots went: the paths the
local planner sent them along, against their naive routes.

For each run (one-shot, noise 0): the robots' naive routes and the cells they really entered
(the Enter records). Arrivals are predicted five ways and scored against the simulated ones
(MAPE %): naive; the floor replayed by the engine's rules on the naive routes (the features
``dms-cell.pt`` reads, ``queueing.replay_leave``, 2 s patience); that replay with the engine's
corridor rule (one way at a time, ``corridors.py``) and its detours round a corridor
it is kept out of (``localplanner.around``) and round a deadlock (a victim of the lowest
priority routed round it: ``cameta_des/eta/detour.py``, what ``dms-cell.pt`` reads now);
and, as bounds no prediction has, the naive time along the path
each robot really took and the replay of those paths. Also the steps taken against the
routes' steps, and the time not moving.

Run from the repository root (a minute or two)::

    python docs/eta-error/detours.py scenarios/maps/warehouse-10-20-10-2-1.map 300,600
    python docs/eta-error/detours.py 8 300,600     # 8 held-out generated floors (seed 99)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import cameta_des.eta.graph as G
import cameta_des.eta.queues as Q
from cameta_des import records as R
from cameta_des.eta.data import Resolution
from cameta_des.eta.detour import DetourReplay
from cameta_des.eta.graph import StaticLayer, build_graph
from cameta_des.eta.queueing import replay_leave
from cameta_des.lab.dataset import plan_specs
from cameta_des.lab.heldout import map_scenario
from cameta_des.runner import prepare, simulate
from cameta_des.scenario import Scenario
from cameta_des.sinks import ListSink

PATIENCE = 2.0  # s, as dms-cell.pt's replay


def cell_runs(where: str, fleets: list[int]) -> list[tuple[int, Scenario]]:
    """The runs at one robot a cell: three task sets a fleet on the map file ``where``
    (eval --map's), or ``where`` held-out generated floors (seed 99)."""
    res = Resolution(1, None, 4)
    if where.endswith(".map"):
        return [(n, map_scenario(Path(where), n, 1000 + k, res)) for n in fleets for k in range(3)]
    return [(s.robots, s.scenario()) for s in plan_specs(int(where), fleets, 99, resolution=res)]


def main(where: str, fleets: list[int]) -> None:
    runs = cell_runs(where, fleets)
    print(f"{where}: MAPE % of the arrivals; steps and seconds per robot")
    print("| fleet | naive | replay | replay, corridors and detours | naive along the paths "
          "taken | replay of the paths taken | steps: route / taken / replayed | not moving, "
          "s: simulated / replayed |")
    print("|---|---|---|---|---|---|---|---|")
    for fleet in fleets:
        cols: list[np.ndarray] = []
        for _, scn in (x for x in runs if x[0] == fleet):
            prep = prepare(scn)
            sink = ListSink([R.Dispatch, R.Arrive, R.Enter])
            simulate(scn, [sink], prepared=prep)
            prio, actual = np.zeros(fleet), np.full(fleet, np.nan)
            paths = [[int(r.cells[0])] for r in prep.routes]
            for rec in sink.records:
                if isinstance(rec, R.Dispatch):
                    prio[rec.robot] = rec.priority
                elif isinstance(rec, R.Arrive):
                    actual[rec.robot] = rec.t
                elif isinstance(rec, R.Enter) and rec.prev >= 0:
                    paths[rec.robot].append(prep.grid.index_of(rec.cell))
            inv = 1.0 / scn.fleet.speed_cells_s
            static = StaticLayer.of(prep.tiles)
            graphs = [build_graph(static, routes, prio.tolist(), inv) for routes in
                      (prep.routes, [prep.router.route(p, prep.tiles) for p in paths])]
            replays = [np.asarray(replay_leave(*[x.tolist() for x in Q._fleet_stays(g)],
                                               np.maximum(1, np.floor(G._cells(g))).astype(
                                                   np.int64).tolist(),
                                               g.robot_prio.astype(np.float64).tolist(),
                                               PATIENCE)[0])[g.goal_edges()] for g in graphs]
            node, starts, dur, first = Q._fleet_stays(graphs[0])
            routes = [node[first[r]:first[r + 1]].tolist() for r in range(fleet)]
            durs = [dur[first[r]:first[r + 1]].tolist() for r in range(fleet)]
            for r in range(fleet):
                durs[r][0] += starts[r]
            ways = DetourReplay([list(x) for x in prep.tiles.neighbours],
                                prep.tiles.capacity.tolist(), routes, durs,
                                graphs[0].robot_prio.astype(np.float64).tolist(), inv,
                                PATIENCE).run()
            detoured = np.array([w[-1][2] for w in ways])
            cols.append(np.stack([
                actual, graphs[0].eta_naive[graphs[0].goal_edges()], replays[0], detoured,
                graphs[1].eta_naive[graphs[1].goal_edges()], replays[1],
                [len(r) - 1 for r in routes], [len(p) - 1 for p in paths],
                [len(w) - 1 for w in ways]], 1))
        a = np.concatenate(cols)
        a = a[np.isfinite(a[:, 0]) & (a[:, 0] > 0)]
        act = a[:, 0]
        mape = [f"{100 * np.nanmean(np.abs(a[:, c] - act) / act):.2f}" for c in range(1, 6)]
        still = act - a[:, 7], a[:, 3] - a[:, 8]
        print(f"| {fleet} | {' | '.join(mape)} | {a[:, 6].mean():.1f} / {a[:, 7].mean():.1f} / "
              f"{a[:, 8].mean():.1f} | {still[0].mean():.1f} / {np.nanmean(still[1]):.1f} |")


if __name__ == "__main__":
    main(sys.argv[1], [int(x) for x in sys.argv[2].split(",")])
