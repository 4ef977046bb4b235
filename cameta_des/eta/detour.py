"""The floor replayed at one robot a cell with the local planner's ways round: the replay of
:func:`~cameta_des.eta.queueing.replay_leave` (a waiting robot holds its node, the waiting go
in by priority, a robot stuck on a knot is pushed through after ``patience``), and also the
engine's one-way rule for one-robot corridors (:mod:`cameta_des.corridors`), its detour round
a corridor a robot is kept out of (``localplanner.around``: no longer than the wait it saves)
and its way out of a deadlock (a robot of the lowest priority that can step off the knot's
nodes goes round them, ``localplanner``'s reroute). At one robot a cell most robots meet
others head-on, and where they go round decides their arrival (``docs/eta-error/``).

Routes are node ids; every step of a way round takes ``step_s``.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from ..corridors import NONE, Corridors

KNOT_ROBOTS = 16  # robots a knot's search follows before it gives up (no deadlock then)
KNOT_TRIES = 8  # robots of a knot tried for a way round, lowest priority first
ADAPT_PER_INSTANT = 2  # ways round a robot takes at one instant at most (as the engine)
DEPTH = 2  # ways round taken in a row for one request
EVENTS_PER_STAY = 64  # events a replay makes at most, per stay (and one more): robots that
# would go round for ever stop there, never arrived


def path_avoiding(nb: Sequence[Sequence[int]], src: int, goal: int, forbidden: set[int],
                  limit: int) -> list[int] | None:
    """A shortest path (unit steps) ``src`` to ``goal`` off ``forbidden``, of at most
    ``limit`` steps (breadth-first)."""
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
    """One replay of a fleet; :meth:`run` it once."""

    def __init__(self, nb: Sequence[Sequence[int]], servers: Sequence[int],
                 routes: list[list[int]], durs: list[list[float]], key: Sequence[float],
                 step_s: float, patience: float) -> None:
        self.nb, self.key, self.step_s, self.patience = nb, key, step_s, patience
        self.corr = Corridors(nb, np.asarray(servers, dtype=np.int64))
        self.route, self.dur = [list(r) for r in routes], [list(d) for d in durs]
        n = len(routes)
        self.pos, self.goal = [0] * n, [r[-1] for r in routes]
        self.free = list(servers)
        self.occ: list[set[int]] = [set() for _ in servers]
        self.want, self.done = [-1] * n, [False] * n
        self.asked = [0.0] * n
        # each robot's way as replayed: (node, wait to enter it, time it left it)
        self.way: list[list[list[float]]] = [[[r[0], 0.0, math.nan]] for r in routes]
        self.queued: list[list[tuple[float, int]]] = [[] for _ in servers]
        self.ruled: list[set[int]] = [set() for _ in self.corr.chains]
        self.adapted: dict[int, tuple[float, int]] = {}
        self.events: list[tuple[float, int, int, int]] = []  # (time, order made, kind, robot)
        self.made = 0
        self.most = EVENTS_PER_STAY * (sum(len(r) for r in routes) + 1)
        for r in range(n):
            self.occ[routes[r][0]].add(r)
            self.free[routes[r][0]] -= 1
            self.corr.start(r, routes[r])
            self._at(durs[r][0], 0, r)

    def _at(self, t: float, kind: int, r: int) -> None:
        heapq.heappush(self.events, (t, self.made, kind, r))
        self.made += 1

    def run(self) -> list[list[list[float]]]:
        """Replays the fleet; returns each robot's way (node, wait to enter it, time left;
        NaN: never left)."""
        while self.events and self.made <= self.most:
            t, _, kind, r = heapq.heappop(self.events)
            if self.done[r]:
                continue
            if kind == 0:  # its stay is over: on to the next node
                self.asked[r] = t
                self._go(r, t)
                continue
            v = self.want[r]  # patience over: a deadlock, or pushed through the full node
            c = self.corr.of[v] if v >= 0 else NONE
            if v < 0 or (c != NONE and r in self.ruled[c]) or self.free[v] > 0:
                continue
            if not self._resolve(r, t, 0):
                self.corr.enter(r, self.route[r][self.pos[r]], v)
                self._move(r, t)
        return self.way

    def _go(self, r: int, t: float, depth: int = 0) -> None:
        route, corr = self.route[r], self.corr
        u = route[self.pos[r]]
        if self.pos[r] == len(route) - 1:  # arrived: off the floor
            self.done[r] = True
            self.way[r][-1][2] = t
            self.occ[u].discard(r)
            c = corr.leave(r)
            self._release(u, t)
            if c != NONE:
                self._wake(c, t)
            return
        v = route[self.pos[r] + 1]
        if corr.entry_blocked(r, u, v):
            chain = corr.chains[corr.of[v]]
            if depth < DEPTH and self._detour(r, t, set(chain), len(chain)):
                self._go(r, t, depth + 1)
                return
            self.want[r] = v
            self.ruled[corr.of[v]].add(r)
            corr.wait(r, u, v)
            return
        if self.free[v] > 0:
            corr.enter(r, u, v)
            self._move(r, t)
            return
        self.want[r] = v
        heapq.heappush(self.queued[v], (self.key[r], r))
        if not self._resolve(r, t, depth):
            self._at(t + self.patience, 1, r)

    def _move(self, r: int, t: float) -> None:
        u, v = self.route[r][self.pos[r]], self.route[r][self.pos[r] + 1]
        self.free[v] -= 1
        self.occ[v].add(r)
        self.occ[u].discard(r)
        left = self.corr.moved(r, u, v)
        self.pos[r] += 1
        self.want[r] = -1
        self.way[r][-1][2] = t
        self.way[r].append([v, t - self.asked[r], math.nan])
        self._at(t + self.dur[r][self.pos[r]], 0, r)
        self._release(u, t)
        if left != NONE:
            self._wake(left, t)

    def _release(self, u: int, t: float) -> None:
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
            self._move(x, t)
            return

    def _wake(self, c: int, t: float) -> None:
        """Corridor ``c`` let a robot out: those kept out of it try again."""
        for x in sorted(self.ruled[c]):
            v = self.want[x]
            here = self.route[x][self.pos[x]]
            if v >= 0 and self.corr.of[v] == c and not self.corr.entry_blocked(x, here, v):
                self.ruled[c].discard(x)
                self.corr.unwait(x, here, v)
                self.want[x] = -1
                self._go(x, t)

    def _may_adapt(self, r: int, t: float) -> bool:
        k = self.adapted.get(r)
        if k is not None and k[0] == t and k[1] >= ADAPT_PER_INSTANT:
            return False
        self.adapted[r] = (t, k[1] + 1 if k is not None and k[0] == t else 1)
        return True

    def _take(self, r: int, path: list[int]) -> None:
        self.route[r], self.pos[r] = path, 0
        self.dur[r] = [0.0] + [self.step_s] * (len(path) - 1)

    def _detour(self, r: int, t: float, avoid: set[int], wait: int) -> bool:
        """A way round ``avoid`` no longer than the route left plus the wait it saves."""
        u = self.route[r][self.pos[r]]
        left = len(self.route[r]) - 1 - self.pos[r]
        path = path_avoiding(self.nb, u, self.goal[r], avoid - {u}, left + wait)
        if path is None or len(path) < 2 or not self._may_adapt(r, t):
            return False
        self._take(r, path)
        return True

    def _resolve(self, r: int, t: float, depth: int) -> bool:
        """A deadlock from ``r`` (everyone it waits on waits too): the robot of the lowest
        priority that can step off the knot's nodes goes round them."""
        knot = self._knot(r)
        if knot is None or depth >= DEPTH:
            return False
        nodes = {self.route[x][self.pos[x]] for x in knot}
        for x in sorted(knot, key=lambda x: -self.key[x])[:KNOT_TRIES]:
            u = self.route[x][self.pos[x]]
            forbidden = (nodes - {u}) | {self.want[x]}
            if not any(self.free[m] > 0 and m not in forbidden for m in self.nb[u]):
                continue
            path = path_avoiding(self.nb, u, self.goal[x], forbidden, 1 << 30)
            if path is None or len(path) < 2 or self.free[path[1]] <= 0:
                continue
            if not self._may_adapt(x, t):
                continue
            self.want[x] = -1
            self._take(x, path)
            self._go(x, t, depth + 1)
            return True
        return False

    def _knot(self, r: int) -> list[int] | None:
        seen, stack = {r}, [r]
        while stack:
            if len(seen) > KNOT_ROBOTS:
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


def detour_leave(node: list[int], start: list[float], dur: list[float], first: list[int],
                 servers: list[int], key: list[float], neighbours: Sequence[Sequence[int]],
                 step_s: float, patience: float) -> tuple[list[float], list[float]]:
    """Every stay's leave time and its wait to enter its node, as
    :func:`~cameta_des.eta.queueing.replay_leave` returns them (its stays: robot r's are
    ``first[r]`` to ``first[r + 1]``), on the floor replayed with the ways round
    (:class:`DetourReplay`). A stay of a robot that went round its node (never in it on its
    way) leaves when the robot next leaves a node of its route; NaN: never left."""
    n = len(node)
    leave, wait = [math.nan] * n, [0.0] * n
    robots = [r for r in range(len(first) - 1) if first[r + 1] > first[r]]
    routes = [node[first[r]:first[r + 1]] for r in robots]
    durs = [dur[first[r]:first[r + 1]] for r in robots]
    for j, r in enumerate(robots):
        durs[j][0] += start[r]
    ways = DetourReplay(neighbours, servers, routes, durs, [key[r] for r in robots], step_s,
                        patience).run()
    for j, r in enumerate(robots):
        a, b = first[r], first[r + 1]
        way, i = ways[j], 0
        for e in range(a, b):  # each stay at the next visit of its node (in order)
            k = i
            while k < len(way) and way[k][0] != node[e]:
                k += 1
            if k < len(way):
                wait[e], leave[e] = way[k][1], way[k][2]
                i = k + 1
        later = math.nan
        for e in range(b - 1, a - 1, -1):  # a stay gone round: when the next one is left
            if math.isnan(leave[e]):
                leave[e] = later
            else:
                later = leave[e]
    return leave, wait


__all__ = ["DetourReplay", "detour_leave", "path_avoiding"]
