"""LaCAM (Okumura, AAAI 2023): one-shot MAPF at cell level, complete, robots staying on their
goals.

A search over configurations (every robot's cell at one step). Each high-level node is a
configuration with a lazily grown tree of constraints (robot j goes to cell c next); expanding
a node pops its next constraint, lets PIBT generate the next configuration under it, and
pushes the result (depth first; a configuration met before is pushed again, LaCAM's
re-insertion). A node's constraint tree ends with every robot's every move fixed, so every
successor of every configuration is tried in the end: on a solvable instance the search finds
a solution (complete), and in practice PIBT's configurations lead straight to the goals.

As in LaCAM3, PIBT prefers each robot's next cell on a path planned first to keep clear of
the others' (:mod:`.scatter`), and the solution found is then refined (:mod:`.refine`), both
within ``planner.time_limit_s``.
"""

from __future__ import annotations

import random
import time
from collections import deque
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field

from ..errors import UserError
from ..routing import Router
from ..types import CellIndex
from .pibt import FAR, deep_pushes, hops
from .refine import refine
from .scatter import scatter

Config = tuple[CellIndex, ...]
Plan = list[list[CellIndex]]  # per robot: its cell at t = 0, 1, 2, ...
NIL = -1


def neighbours(router: Router) -> list[list[CellIndex]]:
    """The cells one move from each cell (the grid's moves, both ways)."""
    return [[nb for nb, _ in row] for row in router.adjacency()]


@dataclass(eq=False)
class _Node:
    config: Config
    parent: _Node | None
    order: list[int]  # robots by priority, highest first
    priority: list[float]
    # constraints not yet tried: (robots fixed, their next cells), depth = len(robots)
    tree: deque[tuple[tuple[int, ...], tuple[CellIndex, ...]]] = field(
        default_factory=lambda: deque([((), ())]))


def lacam(router: Router, starts: Sequence[CellIndex], goals: Sequence[CellIndex],
          seed: int = 0, time_limit_s: float = 30.0,
          blocked: Collection[CellIndex] = ()) -> Plan:
    """Conflict-free paths (no two robots in a cell, no swaps) from ``starts`` to ``goals``,
    one cell per step, each path ending on its goal for good, entering no cell of
    ``blocked``. Raises a :class:`UserError` when the instance has no solution, or none is
    found within ``time_limit_s``."""
    with deep_pushes(len(starts)):
        return _Lacam(router, starts, goals, seed, blocked).solve(time_limit_s)


class _Lacam:
    def __init__(self, router: Router, starts: Sequence[CellIndex],
                 goals: Sequence[CellIndex], seed: int,
                 blocked: Collection[CellIndex] = ()) -> None:
        self.rng = random.Random(seed)
        self.nbrs = neighbours(router)
        if blocked:  # (no move leads into a blocked cell)
            out = set(blocked)
            self.nbrs = [[] if c in out else [u for u in row if u not in out]
                         for c, row in enumerate(self.nbrs)]
        self.starts = tuple(starts)
        self.goals = tuple(goals)
        n_cells = len(self.nbrs)
        self.table = hops(self.nbrs, self.goals)  # hops to each robot's goal, a row a robot
        self.dist: list[list[int]] = self.table.tolist()
        for i, s in enumerate(self.starts):
            if self.dist[i][s] >= FAR:
                raise UserError(f"lacam: robot {i}'s goal cannot be reached from its start")
        self.occ_now = [NIL] * n_cells
        self.occ_next = [NIL] * n_cells
        self.seed = seed
        self.guide: list[dict[CellIndex, CellIndex]] = [{} for _ in self.starts]

    def solve(self, time_limit_s: float) -> Plan:
        t0 = time.perf_counter()
        n = len(self.starts)
        deadline = t0 + time_limit_s
        self.guide = scatter(self.nbrs, self.starts, self.goals, self.table, self.seed,
                             t0 + time_limit_s / 2)
        prio = [self.dist[i][self.starts[i]] / max(1, len(self.nbrs)) for i in range(n)]
        root = _Node(self.starts, None, self._order(prio), prio)
        explored: dict[Config, _Node] = {root.config: root}
        stack = [root]
        while stack:
            if time.perf_counter() > deadline:
                raise UserError(f"lacam: no solution within planner.time_limit_s = "
                                f"{time_limit_s:g} s for {n} robots")
            node = stack[-1]
            if node.config == self.goals:
                paths = [_trim(p, g) for p, g in zip(self._paths(node), self.goals, strict=True)]
                return refine(paths, self.goals, self.nbrs, self.table, deadline)
            if not node.tree:
                stack.pop()
                continue
            who, where = node.tree.popleft()
            depth = len(who)
            if depth < n:  # the next robot's every move, as constraints below this one
                i = node.order[depth]
                v = node.config[i]
                moves = [*self.nbrs[v], v]
                self.rng.shuffle(moves)
                for u in moves:
                    node.tree.append(((*who, i), (*where, u)))
            nxt = self._generate(node, who, where)
            if nxt is None:
                continue
            known = explored.get(nxt)
            if known is not None:
                stack.append(known)  # re-inserted: searched from again
                continue
            new_prio = self._priorities(node.priority, nxt)
            child = _Node(nxt, node, self._order(new_prio), new_prio)
            explored[nxt] = child
            stack.append(child)
        raise UserError(f"lacam: the instance has no solution for {n} robots")

    def _order(self, prio: list[float]) -> list[int]:
        return sorted(range(len(prio)), key=lambda i: -prio[i])

    def _priorities(self, prio: list[float], config: Config) -> list[float]:
        """PIBT's priorities: a robot off its goal gains one a step; on it, back to its
        fraction (the initial tie-break)."""
        goals = self.goals
        return [p - int(p) if c == g else p + 1.0
                for p, c, g in zip(prio, config, goals, strict=True)]

    def _generate(self, node: _Node, who: tuple[int, ...], where: tuple[CellIndex, ...]
                  ) -> Config | None:
        """The next configuration from ``node`` under the constraints, by PIBT; None if
        the constraints conflict or PIBT cannot honour them."""
        q_from = node.config
        n = len(q_from)
        q_to = [NIL] * n
        occ_now, occ_next = self.occ_now, self.occ_next
        for i, c in enumerate(q_from):
            occ_now[c] = i
        ok = True
        try:
            for i, u in zip(who, where, strict=True):
                if occ_next[u] != NIL:
                    ok = False  # two robots into one cell
                    break
                j = occ_now[u]
                if j != NIL and q_to[j] == q_from[i]:
                    ok = False  # a swap
                    break
                q_to[i] = u
                occ_next[u] = i
            if ok:
                for i in node.order:
                    if q_to[i] == NIL and not self._pibt(i, q_from, q_to):
                        ok = False
                        break
        finally:
            for c in q_from:
                occ_now[c] = NIL
            for c in q_to:
                if c != NIL:
                    occ_next[c] = NIL
        if not ok or len(set(q_to)) < n:  # (a robot kept its cell promised to another)
            return None
        return tuple(q_to)

    def _pibt(self, i: int, q_from: Config, q_to: list[CellIndex]) -> bool:
        """Robot i takes the free cell nearest its goal; a robot standing there moves first
        (inheriting i's priority), or i tries its next cell; it stays if none will do. Two
        robots face to face in a corridor swap by LaCAM2's emulated swap: i goes the other
        way first and pulls the other robot after it into its cell."""
        v = q_from[i]
        d = self.dist[i]
        cands = [*self.nbrs[v], v]
        self.rng.shuffle(cands)  # ties at random, drawn afresh (fixed ties can cycle)
        occ_now, occ_next = self.occ_now, self.occ_next
        goals = self.goals
        # its scattered path's next cell first; then among cells as near, one that no
        # robot on its goal stands in
        guide = self.guide[i].get(v, NIL)
        cands.sort(key=lambda u: -1 if u == guide else
                   2 * d[u] + (occ_now[u] != NIL and u == goals[occ_now[u]] and occ_now[u] != i))
        puller = self._swap_partner(i, v, cands[0], q_to)
        if puller != NIL:
            cands.reverse()
        for k, u in enumerate(cands):
            if occ_next[u] != NIL:
                continue
            j = occ_now[u]
            if j != NIL and q_to[j] == v:
                continue  # no swap
            q_to[i] = u
            occ_next[u] = i
            if j != NIL and j != i and q_to[j] == NIL and not self._pibt(j, q_from, q_to):
                continue
            if k == 0 and puller != NIL and q_to[puller] == NIL and occ_next[v] == NIL:
                q_to[puller] = v  # pulled into i's cell
                occ_next[v] = puller
            return True
        q_to[i] = v  # it stays (the robot pushing it tries its next cell)
        occ_next[v] = i
        return False

    def _swap_partner(self, i: int, v: CellIndex, best: CellIndex,
                      q_to: list[CellIndex]) -> int:
        """The robot i must swap places with (LaCAM2: the one in its way, or one next to it
        that it keeps from its way), if a swap is both needed and possible; else NIL."""
        if best == v:
            return NIL
        occ_now = self.occ_now
        j = occ_now[best]
        if j != NIL and q_to[j] == NIL and self._swap_needed(i, j, v, best) \
                and self._swap_possible(best, v):
            return j
        for u in self.nbrs[v]:
            k = occ_now[u]
            if k == NIL or u == best:
                continue
            if self._swap_needed(k, i, v, best) and self._swap_possible(best, v):
                return k
        return NIL

    def _pull_options(self, pusher: CellIndex, puller: CellIndex) -> tuple[int, CellIndex]:
        """The cells the robot at ``puller`` could be pulled on to, away from ``pusher``
        (not into a dead end held by a robot on its goal): how many, and one of them."""
        n, other = 0, NIL
        occ_now, goals, nbrs = self.occ_now, self.goals, self.nbrs
        for u in nbrs[puller]:
            a = occ_now[u]
            if u == pusher or (len(nbrs[u]) == 1 and a != NIL and goals[a] == u):
                continue
            n += 1
            other = u
        return n, other

    def _swap_needed(self, pusher: int, puller: int, v_pusher: CellIndex,
                     v_puller: CellIndex) -> bool:
        d_push, d_pull = self.dist[pusher], self.dist[puller]
        a, b = v_pusher, v_puller
        while d_push[b] < d_push[a]:
            n, other = self._pull_options(a, b)
            if n >= 2:
                return False  # room to pass each other
            if n <= 0:
                break
            a, b = b, other
        return d_pull[a] < d_pull[b] and (d_push[a] == 0 or d_push[b] < d_push[a])

    def _swap_possible(self, v_pusher: CellIndex, v_puller: CellIndex) -> bool:
        a, b = v_pusher, v_puller
        while b != v_pusher:
            n, other = self._pull_options(a, b)
            if n >= 2:
                return True
            if n <= 0:
                return False
            a, b = b, other
        return False

    def _paths(self, node: _Node) -> Plan:
        configs: list[Config] = []
        at: _Node | None = node
        while at is not None:
            configs.append(at.config)
            at = at.parent
        configs.reverse()
        return [list(col) for col in zip(*configs, strict=True)]


def _trim(path: list[CellIndex], goal: CellIndex) -> list[CellIndex]:
    """The path up to its arrival on the goal for good."""
    end = len(path)
    while end > 1 and path[end - 2] == goal:
        end -= 1
    return path[:end]


__all__ = ["Plan", "lacam", "neighbours"]
