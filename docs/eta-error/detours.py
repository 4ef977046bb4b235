"""At cell level, how much of the arrival error is the way the robots went: the paths the
local planner sent them along, against their naive routes.

For each run (one-shot, noise 0): the robots' naive routes and the cells they really entered
(the Enter records). Arrivals are predicted five ways and scored against the simulated ones
(MAPE %): naive; the floor replayed by the engine's rules on the naive routes (the features
``dms-cell.pt`` reads, ``queueing.replay_leave``, 2 s patience); that replay with the engine's
corridor rule (one way at a time, ``engine/corridors.py``) and its detours round a corridor
it is kept out of (``localplanner.around``) and round a deadlock (a victim of the lowest
priority routed round it); and, as bounds no prediction has, the naive time along the path
each robot really took and the replay of those paths. Also the steps taken against the
routes' steps, and the time not moving.

Run from the repository root (a minute or two)::

    python docs/eta-error/detours.py scenarios/maps/warehouse-10-20-10-2-1.map 300,600
    python docs/eta-error/detours.py 8 300,600     # 8 held-out generated floors (seed 99)
"""

from __future__ import annotations

import heapq
import sys
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import cameta_des.eta.graph as G
import cameta_des.eta.queues as Q
from cameta_des import records as R
from cameta_des.engine.corridors import NONE, Corridors
from cameta_des.eta.data import Resolution
from cameta_des.eta.graph import StaticLayer, build_graph
from cameta_des.eta.queueing import replay_leave
from cameta_des.lab.dataset import plan_specs
from cameta_des.lab.heldout import map_scenario
from cameta_des.runner import prepare, simulate
from cameta_des.scenario import Scenario
from cameta_des.sinks import ListSink

PATIENCE = 2.0  # s, as dms-cell.pt's replay


def path_avoiding(nb: Sequence[Sequence[int]], src: int, goal: int, forbidden: set[int],
                  limit: int) -> list[int] | None:
    """A shortest path (unit steps) src -> goal off ``forbidden``, of at most ``limit``."""
    if goal in forbidden:
        return None
    prev, depth, queue = {src: -1}, {src: 0}, deque([src])
    while queue:
        x = queue.popleft()
        if x == goal:
            path = [x]
            while prev[path[-1]] != -1:
                path.append(prev[path[-1]])
            return path[::-1]
        if depth[x] >= limit:
            continue
        for y in nb[x]:
            if y not in prev and y not in forbidden:
                prev[y], depth[y] = x, depth[x] + 1
                queue.append(y)
    return None


class DetourReplay:
    """The replay on a floor of one-robot nodes with the corridor rule and the detours."""

    def __init__(self, nb: list[list[int]], capacity: np.ndarray, routes: list[list[int]],
                 durs: list[list[float]], key: list[float], inv: float) -> None:
        self.nb, self.key, self.inv = nb, key, inv
        self.corr = Corridors(nb, capacity)
        self.route, self.dur = [list(r) for r in routes], [list(d) for d in durs]
        n = len(routes)
        self.pos, self.goal = [0] * n, [r[-1] for r in routes]
        self.free = [int(c) for c in capacity]
        self.occ: list[set[int]] = [set() for _ in capacity]
        self.arrive, self.steps = [float("nan")] * n, [0] * n
        self.want, self.done = [-1] * n, [False] * n
        self.queued: list[list[tuple[float, int]]] = [[] for _ in capacity]
        self.ruled: list[set[int]] = [set() for _ in self.corr.chains]
        self.adapted: dict[int, tuple[float, int]] = {}
        self.events: list[tuple[float, int, int, int]] = []
        self.seq = 0
        self.count = {"detour": 0, "deadlock": 0, "pushed": 0}
        for r in range(n):
            self.occ[routes[r][0]].add(r)
            self.free[routes[r][0]] -= 1
            self.corr.start(r, routes[r])
            self._at(durs[r][0], 0, r)

    def _at(self, t: float, kind: int, r: int) -> None:
        heapq.heappush(self.events, (t, self.seq, kind, r))
        self.seq += 1

    def run(self) -> np.ndarray:
        while self.events:
            t, _, kind, r = heapq.heappop(self.events)
            if self.done[r]:
                continue
            if kind == 0:  # its stay is over: on to the next node
                self.go(r, t)
                continue
            v = self.want[r]  # patience over: a deadlock, or pushed through the full node
            c = self.corr.of[v] if v >= 0 else NONE
            if v < 0 or (c != NONE and r in self.ruled[c]) or self.free[v] > 0:
                continue
            if not self.resolve(r, t, 0):
                self.count["pushed"] += 1
                self.corr.enter(r, self.route[r][self.pos[r]], v)
                self.move(r, t)
        return np.asarray(self.arrive)

    def go(self, r: int, t: float, depth: int = 0) -> None:
        route, corr = self.route[r], self.corr
        u = route[self.pos[r]]
        if self.pos[r] == len(route) - 1:  # arrived: off the floor
            self.arrive[r], self.done[r] = t, True
            self.occ[u].discard(r)
            c = corr.leave(r)
            self.release(u, t)
            if c != NONE:
                self.wake(c, t)
            return
        v = route[self.pos[r] + 1]
        if corr.entry_blocked(r, u, v):
            chain = corr.chains[corr.of[v]]
            if depth < 2 and self.detour(r, t, set(chain), len(chain)):
                self.go(r, t, depth + 1)
                return
            self.want[r] = v
            self.ruled[corr.of[v]].add(r)
            corr.wait(r, u, v)
            return
        if self.free[v] > 0:
            corr.enter(r, u, v)
            self.move(r, t)
            return
        self.want[r] = v
        heapq.heappush(self.queued[v], (self.key[r], r))
        if not self.resolve(r, t, depth):
            self._at(t + PATIENCE, 1, r)

    def move(self, r: int, t: float) -> None:
        u, v = self.route[r][self.pos[r]], self.route[r][self.pos[r] + 1]
        self.free[v] -= 1
        self.occ[v].add(r)
        self.occ[u].discard(r)
        left = self.corr.moved(r, u, v)
        self.pos[r] += 1
        self.steps[r] += 1
        self.want[r] = -1
        self._at(t + self.dur[r][self.pos[r]], 0, r)
        self.release(u, t)
        if left != NONE:
            self.wake(left, t)

    def release(self, u: int, t: float) -> None:
        self.free[u] += 1
        queue = self.queued[u]
        while queue and self.free[u] > 0:
            _, x = heapq.heappop(queue)
            if self.want[x] != u or self.done[x]:
                continue  # (a stale entry)
            here = self.route[x][self.pos[x]]
            if self.corr.entry_blocked(x, here, u):
                self.ruled[self.corr.of[u]].add(x)
                self.corr.wait(x, here, u)
                continue
            self.corr.enter(x, here, u)
            self.move(x, t)
            return

    def wake(self, c: int, t: float) -> None:
        """Corridor ``c`` let a robot out: those kept out of it try again."""
        for x in sorted(self.ruled[c]):
            v = self.want[x]
            here = self.route[x][self.pos[x]]
            if v >= 0 and self.corr.of[v] == c and not self.corr.entry_blocked(x, here, v):
                self.ruled[c].discard(x)
                self.corr.unwait(x, here, v)
                self.want[x] = -1
                self.go(x, t)

    def _may_adapt(self, r: int, t: float) -> bool:
        k = self.adapted.get(r)
        if k is not None and k[0] == t and k[1] >= 2:
            return False  # (twice an instant at most, as the engine)
        self.adapted[r] = (t, k[1] + 1 if k is not None and k[0] == t else 1)
        return True

    def _take(self, r: int, path: list[int], kind: str) -> None:
        self.route[r], self.pos[r] = path, 0
        self.dur[r] = [0.0] + [self.inv] * (len(path) - 1)
        self.count[kind] += 1

    def detour(self, r: int, t: float, avoid: set[int], wait: int) -> bool:
        """localplanner.around: a way round ``avoid`` no longer than the route left plus
        the wait it saves."""
        u = self.route[r][self.pos[r]]
        left = len(self.route[r]) - 1 - self.pos[r]
        path = path_avoiding(self.nb, u, self.goal[r], avoid - {u}, left + wait)
        if path is None or len(path) < 2 or not self._may_adapt(r, t):
            return False
        self._take(r, path, "detour")
        return True

    def resolve(self, r: int, t: float, depth: int) -> bool:
        """A deadlock from ``r`` (everyone it waits on waits too): the robot of the lowest
        priority that can step off the deadlocked nodes goes round them."""
        knot = self._knot(r)
        if knot is None or depth >= 2:
            return False
        nodes = {self.route[x][self.pos[x]] for x in knot}
        for x in sorted(knot, key=lambda x: -self.key[x])[:8]:
            u = self.route[x][self.pos[x]]
            forbidden = (nodes - {u}) | {self.want[x]}
            if not any(self.free[m] > 0 and m not in forbidden for m in self.nb[u]):
                continue
            path = path_avoiding(self.nb, u, self.goal[x], forbidden, 10 ** 9)
            if path is None or len(path) < 2 or self.free[path[1]] <= 0:
                continue
            if not self._may_adapt(x, t):
                continue
            self.want[x] = -1
            self._take(x, path, "deadlock")
            self.go(x, t, depth + 1)
            return True
        return False

    def _knot(self, r: int) -> list[int] | None:
        seen, stack = {r}, [r]
        while stack:
            if len(seen) > 16:
                return None
            x = stack.pop()
            v = self.want[x]
            if v < 0 or (self.corr.of[v] != NONE and x in self.ruled[self.corr.of[v]]):
                return None  # it moves, or waits on a corridor's turn: no deadlock
            for h in self.occ[v]:
                if h not in seen:
                    seen.add(h)
                    stack.append(h)
        return sorted(seen)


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
            replay = DetourReplay([list(x) for x in prep.tiles.neighbours], prep.tiles.capacity,
                                  routes, durs, graphs[0].robot_prio.astype(np.float64).tolist(),
                                  inv)
            detoured = replay.run()
            cols.append(np.stack([
                actual, graphs[0].eta_naive[graphs[0].goal_edges()], replays[0], detoured,
                graphs[1].eta_naive[graphs[1].goal_edges()], replays[1],
                [len(r) - 1 for r in routes], [len(p) - 1 for p in paths], replay.steps], 1))
        a = np.concatenate(cols)
        a = a[np.isfinite(a[:, 0]) & (a[:, 0] > 0)]
        act = a[:, 0]
        mape = [f"{100 * np.nanmean(np.abs(a[:, c] - act) / act):.2f}" for c in range(1, 6)]
        still = act - a[:, 7], a[:, 3] - a[:, 8]
        print(f"| {fleet} | {' | '.join(mape)} | {a[:, 6].mean():.1f} / {a[:, 7].mean():.1f} / "
              f"{a[:, 8].mean():.1f} | {still[0].mean():.1f} / {np.nanmean(still[1]):.1f} |")


if __name__ == "__main__":
    main(sys.argv[1], [int(x) for x in sys.argv[2].split(",")])
