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

from ..engine.lacam import Plan, neighbours
from ..errors import UserError
from ..route import Route
from ..routing import Router
from ..tiles import TileGraph
from ..types import CellIndex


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


@dataclass(frozen=True)
class _Conflict:
    a: int
    b: int
    cell: CellIndex
    prev: CellIndex  # >= 0: a swap, a moves prev -> cell while b moves cell -> prev
    t: int


def cbs(router: Router, starts: Sequence[CellIndex], goals: Sequence[CellIndex],
        time_limit_s: float = 30.0) -> Plan:
    """CBS: optimal (sum of costs) conflict-free paths, a space-time A* per robot under the
    constraints of each node of a conflict tree, vertex and edge (swap) conflicts, with the
    standard improvements (ICBS, Boyarski et al., 2015): cardinal conflicts split first
    (found from each robot's MDD, every optimal path under its constraints), a child of the
    same cost and fewer conflicts taken in place of its parent (bypassing), and a low level
    that breaks ties by fewer conflicts with the other robots' paths (a conflict-avoidance
    table). Raises a :class:`UserError` past ``time_limit_s`` (CBS is for small
    instances)."""
    t0 = time.perf_counter()
    search = _Cbs(neighbours(router), [router.distances(g) for g in goals], starts, goals)
    n = len(starts)
    root: Plan = []
    for i in range(n):
        path = search.low_level(i, (), root)
        if path is None:
            raise UserError("cbs: a goal cannot be reached")
        root.append(path)
    tie = itertools.count()
    found = _conflicts(root)
    heap: list[tuple[int, int, int, Plan, tuple[_Constraint, ...], list[_Conflict]]] = [
        (_soc(root, goals), len(found), next(tie), root, (), found)]
    while heap:
        if time.perf_counter() - t0 > time_limit_s:
            raise UserError(f"cbs: no solution within planner.time_limit_s = {time_limit_s:g} s "
                            f"for {n} robots (CBS is for small instances; try lacam)")
        cost, _, _, plan, cons, found = heapq.heappop(heap)
        if not found:
            return plan
        c = search.choose(plan, cons, found)
        children = []
        for robot, con in ((c.a, _Constraint(c.a, c.cell, c.t, c.prev)),
                           (c.b, _Constraint(c.b, c.prev if c.prev >= 0 else c.cell, c.t,
                                             c.cell if c.prev >= 0 else -1))):
            new = (*cons, con)
            path = search.low_level(robot, tuple(x for x in new if x.robot == robot), plan)
            if path is None:
                continue
            child = list(plan)
            child[robot] = path
            child_found = _conflicts(child)
            child_cost = _soc(child, goals)
            if child_cost == cost and len(child_found) < len(found):  # bypass
                children = [(cost, len(child_found), next(tie), child, cons, child_found)]
                break
            children.append((child_cost, len(child_found), next(tie), child, new, child_found))
        for child_node in children:
            heapq.heappush(heap, child_node)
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


def _conflicts(plan: Plan) -> list[_Conflict]:
    """Every vertex conflict (both in ``cell`` at t) and swap of a plan, in time order
    (robots stay on their goals after their paths end)."""
    out = []
    for t in range(max(len(p) for p in plan)):
        seen: dict[CellIndex, int] = {}
        for i, p in enumerate(plan):
            c = _at(p, t)
            j = seen.get(c)
            if j is not None:
                out.append(_Conflict(j, i, c, -1, t))
            else:
                seen[c] = i
        if t == 0:
            continue
        moves = {(_at(p, t - 1), _at(p, t)): i for i, p in enumerate(plan)
                 if _at(p, t - 1) != _at(p, t)}
        for (u, v), i in moves.items():
            j = moves.get((v, u))
            if j is not None and i < j:
                out.append(_Conflict(i, j, v, u, t))
    return out


class _Cbs:
    def __init__(self, nbrs: list[list[CellIndex]], dist: list[np.ndarray],
                 starts: Sequence[CellIndex], goals: Sequence[CellIndex]) -> None:
        self.nbrs = nbrs
        self.dist = dist
        self.starts = list(starts)
        self.goals = list(goals)

    def choose(self, plan: Plan, cons: tuple[_Constraint, ...],
               found: list[_Conflict]) -> _Conflict:
        """The conflict to split on: a cardinal one (both robots' costs must rise), else a
        semi-cardinal one, else the earliest (of the first 64)."""
        widths: dict[int, list[int]] = {}

        def forced(robot: int, t: int) -> bool:  # every optimal path of it is there then
            w = widths.get(robot)
            if w is None:
                mine = tuple(x for x in cons if x.robot == robot)
                w = widths[robot] = self.mdd_widths(robot, mine,
                                                    _arrival(plan[robot], self.goals[robot]))
            return t >= len(w) or w[t] == 1

        best, best_key = found[0], (0, found[0].t)
        for c in found[:64]:
            if c.prev >= 0:  # a swap: forced to move at t, from where it was at t - 1
                ka = forced(c.a, c.t) and forced(c.a, c.t - 1)
                kb = forced(c.b, c.t) and forced(c.b, c.t - 1)
            else:
                ka, kb = forced(c.a, c.t), forced(c.b, c.t)
            key = (-(ka + kb), c.t)
            if key < best_key:
                best, best_key = c, key
            if ka and kb:
                break
        return best

    def mdd_widths(self, robot: int, cons: tuple[_Constraint, ...], cost: int) -> list[int]:
        """How many cells the robot's MDD (every path of length ``cost`` to its goal under
        its constraints) has at each step 0..cost."""
        d = self.dist[robot]
        vertex = {(c.cell, c.t) for c in cons if c.prev < 0}
        edge = {(c.prev, c.cell, c.t) for c in cons if c.prev >= 0}
        layers = [{self.starts[robot]}]
        for t in range(1, cost + 1):
            layers.append({v for c in layers[-1] for v in (*self.nbrs[c], c)
                           if t + d[v] <= cost and (v, t) not in vertex
                           and (c, v, t) not in edge})
        keep: list[set[CellIndex]] = [set() for _ in layers]
        keep[cost] = {self.goals[robot]} & layers[cost]
        for t in range(cost, 0, -1):
            keep[t - 1] = {c for c in layers[t - 1]
                           if any(v in keep[t] and (c, v, t) not in edge
                                  for v in (*self.nbrs[c], c))}
        return [len(k) for k in keep]

    def low_level(self, robot: int, cons: tuple[_Constraint, ...], plan: Plan
                  ) -> list[CellIndex] | None:
        """Space-time A* (h = the exact distance to the goal) under one robot's constraints,
        ties broken by fewer conflicts with the other robots' paths in ``plan``, then the
        deeper state; the path ends once the robot can stay on its goal for good."""
        d, nbrs = self.dist[robot], self.nbrs
        start, goal = self.starts[robot], self.goals[robot]
        vertex = {(c.cell, c.t) for c in cons if c.prev < 0}
        edge = {(c.prev, c.cell, c.t) for c in cons if c.prev >= 0}
        last = max((c.t for c in cons if c.cell == goal and c.prev < 0), default=-1)
        if not np.isfinite(d[start]):
            return None
        at: dict[tuple[CellIndex, int], int] = {}  # the others: robots in a cell at t
        moving: set[tuple[CellIndex, CellIndex, int]] = set()
        parked: dict[CellIndex, int] = {}  # goal -> from when its robot stays there
        for j, p in enumerate(plan):
            if j == robot:
                continue
            for t, c in enumerate(p):
                at[(c, t)] = at.get((c, t), 0) + 1
                if t and p[t - 1] != c:
                    moving.add((p[t - 1], c, t))
            parked[p[-1]] = len(p) - 1

        def hits(c: CellIndex, v: CellIndex, t: int) -> int:
            k = at.get((v, t), 0)
            if not k and parked.get(v, t) < t:
                k = 1
            return k + ((v, c, t) in moving)

        horizon = int(d[start]) + len(cons) + len(nbrs) + 1
        tie = itertools.count()
        heap = [(float(d[start]), 0, 0, next(tie), start)]  # f, conflicts, -t, tie, cell
        came: dict[tuple[CellIndex, int], tuple[CellIndex, int]] = {}
        best = {(start, 0): 0}
        while heap:
            _, k, neg_t, _, c = heapq.heappop(heap)
            t = -neg_t
            if best[(c, t)] < k:
                continue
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
                if key in vertex or (c, v, t + 1) in edge:
                    continue
                nk = k + hits(c, v, t + 1)
                if nk >= best.get(key, nk + 1):
                    continue
                best[key] = nk
                came[key] = (c, t)
                heapq.heappush(heap, (t + 1 + float(d[v]), nk, -(t + 1), next(tie), v))
        return None


def _first_conflict(plan: Plan) -> tuple[int, int, CellIndex, CellIndex, int] | None:
    """(a, b, cell, prev, t) of the earliest conflict (see :func:`_conflicts`), or None."""
    found = _conflicts(plan)
    if not found:
        return None
    c = found[0]
    return c.a, c.b, c.cell, c.prev, c.t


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
    return replace(route, node_cost=cost, waits=sum(waits))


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
