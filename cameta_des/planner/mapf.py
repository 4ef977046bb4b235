"""The MAPF baselines at cell level: PIBT (priority inheritance with backtracking, Okumura et
al., 2019/2022) and CBS (conflict-based search, Sharon et al., 2015), planning every robot of a
one-shot run at once on the cell grid (4-connected, unit moves, one robot per cell).

A plan is a list of cells per robot, one per time step, waits included. The engine executes it
as routes whose planned waits lengthen the time spent in a cell (:func:`timed_route`), under
the same noise and local planner as every other planner.
"""

from __future__ import annotations

import heapq
import itertools
import random
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..errors import UserError
from ..routing import Route, Router
from ..tiles import TileGraph
from ..types import CellIndex

Plan = list[list[CellIndex]]  # per robot: its cell at t = 0, 1, 2, ...


def neighbours(router: Router) -> list[list[CellIndex]]:
    """The cells one move from each cell (the grid's moves, both ways)."""
    return [[nb for nb, _ in row] for row in router.adjacency()]


def pibt(router: Router, starts: Sequence[CellIndex], goals: Sequence[CellIndex],
         seed: int = 0, max_steps: int | None = None) -> tuple[Plan, bool]:
    """PIBT for one-shot MAPF: each step, robots in priority order (how long since each last
    reached its goal, ties by a seeded random draw) take the free neighbour closest to their
    goal, pushing lower-priority robots out of the way by inheritance, and backtracking when a
    pushed robot cannot move. Returns the plan and whether every robot ended on its goal.

    One-shot PIBT is complete only on graphs where every edge lies on a cycle; in dead ends
    robots can push each other off their goals for ever. So it stops when no more robots are
    on their goals than ``stall`` steps before (default: the longest distance, at least 50),
    or after ``max_steps`` (default 4 × the longest distance + 200); the caller finishes the
    robots left over on shortest paths."""
    return _Pibt(router, starts, goals, seed).run(max_steps)


class _Pibt:
    def __init__(self, router: Router, starts: Sequence[CellIndex],
                 goals: Sequence[CellIndex], seed: int) -> None:
        self.rng = random.Random(seed)
        self.nbrs = neighbours(router)
        self.goals = list(goals)
        self.dist = [router.distances(g) for g in goals]
        self.eps = [self.rng.random() for _ in starts]
        self.prio = list(self.eps)
        self.cur = list(starts)
        self.occupied_now: dict[CellIndex, int] = {}
        self.occupied_next: dict[CellIndex, int] = {}
        self.nxt: list[CellIndex | None] = []

    def run(self, max_steps: int | None) -> tuple[Plan, bool]:
        n = len(self.cur)
        plan: Plan = [[s] for s in self.cur]
        longest = max((float(d[s]) for d, s in zip(self.dist, self.cur, strict=True)),
                      default=0.0)
        limit = max_steps if max_steps is not None else int(4 * longest) + 200
        stall = max(50, int(longest))
        at_goal = [0]  # robots on their goal after each step
        steps = 0
        while self.cur != self.goals and steps < limit:
            if len(at_goal) > stall and at_goal[-1] <= at_goal[-1 - stall]:
                break
            steps += 1
            self.occupied_now = {c: i for i, c in enumerate(self.cur)}
            self.occupied_next = {}
            self.nxt = [None] * n
            for i in sorted(range(n), key=lambda a: -self.prio[a]):
                if self.nxt[i] is None:
                    self.push(i, None)
            for i, v in enumerate(self.nxt):
                assert v is not None
                self.cur[i] = v
                plan[i].append(v)
                self.prio[i] = self.eps[i] if v == self.goals[i] else self.prio[i] + 1.0
            at_goal.append(sum(c == g for c, g in zip(self.cur, self.goals, strict=True)))
        return plan, self.cur == self.goals

    def push(self, i: int, parent: int | None) -> bool:
        """Robot i picks its next cell; a robot standing there (not yet moved) inherits i's
        priority and must move first, or i tries its next option."""
        here, d = self.cur[i], self.dist[i]
        options = [*self.nbrs[here], here]
        self.rng.shuffle(options)  # random ties, then by distance to the goal
        options.sort(key=lambda v: d[v])
        for v in options:
            if v in self.occupied_next:
                continue
            if parent is not None and v == self.cur[parent]:
                continue  # no swapping with the robot that pushed
            self.occupied_next[v] = i
            self.nxt[i] = v
            k = self.occupied_now.get(v)
            if k is not None and k != i and self.nxt[k] is None and not self.push(k, i):
                continue
            return True
        self.occupied_next[here] = i
        self.nxt[i] = here
        return False


@dataclass(frozen=True)
class _Constraint:
    robot: int
    cell: CellIndex
    t: int
    prev: CellIndex = -1  # >= 0: an edge constraint, prev -> cell arriving at t


def cbs(router: Router, starts: Sequence[CellIndex], goals: Sequence[CellIndex],
        time_limit_s: float = 30.0) -> Plan:
    """CBS: optimal (sum of costs) conflict-free paths, a space-time A* per robot under the
    constraints of each node of a conflict tree, vertex and edge (swap) conflicts. Raises a
    :class:`UserError` past ``time_limit_s`` (CBS is for small instances)."""
    t0 = time.perf_counter()
    nbrs = neighbours(router)
    dist = [router.distances(g) for g in goals]
    n = len(starts)
    paths = [_low_level(nbrs, dist[i], starts[i], goals[i], ()) for i in range(n)]
    if any(p is None for p in paths):
        raise UserError("cbs: a goal cannot be reached")
    tie = itertools.count()
    root: Plan = [p for p in paths if p is not None]
    heap: list[tuple[int, int, int, Plan, tuple[_Constraint, ...]]] = [
        (_soc(root, goals), 0, next(tie), root, ())]
    while heap:
        if time.perf_counter() - t0 > time_limit_s:
            raise UserError(f"cbs: no solution within planner.time_limit_s = {time_limit_s:g} s "
                            f"for {n} robots (CBS is for small instances; try pibt)")
        _, _, _, plan, cons = heapq.heappop(heap)
        conflict = _first_conflict(plan)
        if conflict is None:
            return plan
        a, b, cell, prev_a, t = conflict
        for robot, c in ((a, _Constraint(a, cell, t, prev_a)),
                         (b, _Constraint(b, prev_a if prev_a >= 0 else cell, t,
                                         cell if prev_a >= 0 else -1))):
            new = (*cons, c)
            mine = tuple(x for x in new if x.robot == robot)
            path = _low_level(nbrs, dist[robot], starts[robot], goals[robot], mine)
            if path is None:
                continue
            child = list(plan)
            child[robot] = path
            heapq.heappush(heap, (_soc(child, goals), len(new), next(tie), child, new))
    raise UserError("cbs: the instance has no solution")


def _soc(plan: Plan, goals: Sequence[CellIndex]) -> int:
    return sum(_arrival(p, g) for p, g in zip(plan, goals, strict=True))


def _arrival(path: list[CellIndex], goal: CellIndex) -> int:
    """The step from which the path stays on its goal."""
    t = len(path) - 1
    while t > 0 and path[t - 1] == goal:
        t -= 1
    return t


def _at(path: list[CellIndex], t: int) -> CellIndex:
    return path[t] if t < len(path) else path[-1]


def _first_conflict(plan: Plan) -> tuple[int, int, CellIndex, CellIndex, int] | None:
    """(a, b, cell, prev, t): a vertex conflict (prev = -1: both in ``cell`` at t) or an edge
    conflict (a moves prev -> cell while b moves cell -> prev, arriving at t)."""
    horizon = max(len(p) for p in plan)
    for t in range(horizon):
        seen: dict[CellIndex, int] = {}
        for i, p in enumerate(plan):
            c = _at(p, t)
            if c in seen:
                return seen[c], i, c, -1, t
            seen[c] = i
        if t == 0:
            continue
        moves = {(_at(p, t - 1), _at(p, t)): i for i, p in enumerate(plan)
                 if _at(p, t - 1) != _at(p, t)}
        for (u, v), i in moves.items():
            j = moves.get((v, u))
            if j is not None and i < j:
                return i, j, v, u, t
    return None


def _low_level(nbrs: list[list[CellIndex]], dist: np.ndarray, start: CellIndex,
               goal: CellIndex, cons: tuple[_Constraint, ...]) -> list[CellIndex] | None:
    """Space-time A* (h = the exact distance to the goal) under one robot's constraints; the
    path ends once the robot can stay on its goal for good."""
    vertex = {(c.cell, c.t) for c in cons if c.prev < 0}
    edge = {(c.prev, c.cell, c.t) for c in cons if c.prev >= 0}
    last = max((c.t for c in cons if c.cell == goal and c.prev < 0), default=-1)
    if not np.isfinite(dist[start]):
        return None
    horizon = int(dist[start]) + len(cons) + len(nbrs) + 1
    tie = itertools.count()
    heap = [(float(dist[start]), next(tie), 0, start)]
    came: dict[tuple[CellIndex, int], tuple[CellIndex, int]] = {}
    seen = {(start, 0)}
    while heap:
        _, _, t, c = heapq.heappop(heap)
        if c == goal and t > last:
            path = [c]
            key = (c, t)
            while key in came:
                key = came[key]
                path.append(key[0])
            return path[::-1]
        if t >= horizon:
            continue
        for v in (*nbrs[c], c):
            key = (v, t + 1)
            if key in seen or key in vertex or (c, v, t + 1) in edge:
                continue
            seen.add(key)
            came[key] = (c, t)
            heapq.heappush(heap, (t + 1 + float(dist[v]), next(tie), t + 1, v))
    return None


def check_plan(plan: Plan, router: Router, starts: Sequence[CellIndex],
               goals: Sequence[CellIndex]) -> list[str]:
    """A MAPF solution checker: what is wrong with ``plan`` (empty: nothing). Each path starts
    on its start, ends on its goal, moves one grid move or waits per step; no two robots share
    a cell at a step (robots stay on their goals after their paths end), and none swap."""
    problems = []
    nbrs = [set(row) for row in neighbours(router)]
    for i, (p, s, g) in enumerate(zip(plan, starts, goals, strict=True)):
        if not p or p[0] != s or p[-1] != g:
            problems.append(f"robot {i}: does not go from its start to its goal")
        for t, (a, b) in enumerate(itertools.pairwise(p), start=1):
            if a != b and b not in nbrs[a]:
                problems.append(f"robot {i}: jumps from cell {a} to {b} at step {t}")
    conflict = _first_conflict(plan)
    if conflict is not None:
        a, b, cell, prev, t = conflict
        what = f"swap over cells {prev}-{cell}" if prev >= 0 else f"both in cell {cell}"
        problems.append(f"robots {a} and {b}: {what} at step {t}")
    return problems


def timed_route(router: Router, tiles: TileGraph, cells: Sequence[CellIndex]) -> Route:
    """The route of a timed cell path (one cell per step): the moves, with each planned wait
    added to the time spent in its floor node (in cell lengths, i.e. steps)."""
    path = [cells[0]]
    waits = [0]
    for c in cells[1:]:
        if c == path[-1]:
            waits[-1] += 1
        else:
            path.append(c)
            waits.append(0)
    route = router.route(path, tiles)
    if not any(waits):
        return route
    node_of_position = np.searchsorted(np.asarray(route.ends), np.arange(len(path)))
    extra = np.bincount(node_of_position, weights=waits, minlength=len(route.nodes))
    cost = tuple(float(c + e) for c, e in zip(route.node_cost, extra, strict=True))
    return replace(route, node_cost=cost)


def entries(plan: Plan) -> list[tuple[int, CellIndex]]:
    """Every move of a plan as ``(robot, cell entered)``, step by step (robots in id order
    within a step): the order of robots through each cell."""
    out = []
    for t in range(1, max((len(p) for p in plan), default=0)):
        for i, p in enumerate(plan):
            if t < len(p) and p[t] != p[t - 1]:
                out.append((i, p[t]))
    return out


def trim(path: list[CellIndex], goal: CellIndex) -> list[CellIndex]:
    """The path up to its last arrival on the goal (the rest is standing there)."""
    return path[:_arrival(path, goal) + 1]


__all__ = ["Plan", "cbs", "check_plan", "entries", "neighbours", "pibt", "timed_route",
           "trim"]
