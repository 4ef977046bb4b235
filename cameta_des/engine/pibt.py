"""PIBT on the floor nodes: a joint plan that moves a whole jammed fleet at once.

Priority inheritance with backtracking (Okumura et al., 2019/2022), on the floor-node graph
with capacities, for robots that leave the floor at their goal (or, ``stay``, stay on it:
pushed off it, a robot comes back). Each step every robot, most
urgent first, takes the neighbouring node nearest to its goal (in hops) that has room, or
stays; a robot standing where a more urgent one wants to go inherits its priority and must
move first, or the more urgent one tries its next option. A robot that has waited gains
priority each step, so every robot is eventually the most urgent and gets through.

The plan is for execution in continuous time, where robots move at different moments. So a
step's moves must not depend on each other in a circle: a robot enters a full node only in
place of a robot that has already decided to leave it that step, or that it pushes out
itself, and never in place of one of the robots that pushed it there (so no swap or
rotation needs its robots to move at once). The moves are listed step by step, in the order
the robots decided them within a step: each depends only on moves before it. Executed with
every node entered in that order and no node over its capacity, the plan cannot deadlock,
whatever the delays.

Pure: node ids in, each robot's node sequence out.
"""

from __future__ import annotations

import contextlib
import random
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

FAR = np.iinfo(np.int32).max  # hops to an unreachable goal
_CHUNK = 64  # goals per call of the breadth-first search


def hops(neighbours: Sequence[Sequence[int]], goals: Sequence[int]) -> npt.NDArray[np.int32]:
    """Hops from every node to each goal node (``FAR`` where unreachable): one row per goal,
    by breadth-first search over the node graph."""
    n = len(neighbours)
    lengths = np.fromiter((len(row) for row in neighbours), dtype=np.int64, count=n)
    indptr = np.concatenate(([0], np.cumsum(lengths)))
    indices = np.fromiter((m for row in neighbours for m in row), dtype=np.int64,
                          count=int(indptr[-1]))
    graph = csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))
    out = np.empty((len(goals), n), dtype=np.int32)
    for k in range(0, len(goals), _CHUNK):
        # the graph is symmetric: hops from the goal are hops to it
        d = shortest_path(graph, unweighted=True, indices=list(goals[k:k + _CHUNK]))
        d[~np.isfinite(d)] = FAR
        out[k:k + _CHUNK] = d.astype(np.int32)
    return out


@dataclass(frozen=True)
class Plan:
    """``paths[j]``: robot j's nodes, one per step from its start (waits repeat a node),
    until it reaches its goal node (and leaves the floor) or the plan stops. ``moves``:
    every move ``(step, robot, node)``, in the order to enter the nodes."""

    paths: list[list[int]]
    moves: list[tuple[int, int, int]]


def plan(starts: Sequence[int], goals: Sequence[int], neighbours: Sequence[Sequence[int]],
         capacity: Sequence[int], seed: int = 0, max_steps: int | None = None,
         stay: bool = False) -> Plan:
    """The plan for robots listed most urgent first (their starts within the capacities).
    It stops when every robot is on its goal, when none has reached its goal for as many
    steps as the longest distance (at least 50), or after ``max_steps`` (default: 4 times
    the longest distance, plus 200). ``stay``: robots stay on their goals (the least urgent
    there, so any other may push them off)."""
    with deep_pushes(len(starts)):
        return _Pibt(starts, goals, neighbours, capacity, seed, stay).run(max_steps)


@contextlib.contextmanager
def deep_pushes(robots: int) -> Iterator[None]:
    """Room for PIBT's recursion: a push recurses once per robot pushed, and a line of all
    the robots may be pushed at once (Python-to-Python calls only, which take no C stack)."""
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 3 * robots + 1000))
    try:
        yield
    finally:
        sys.setrecursionlimit(limit)


class _Pibt:
    def __init__(self, starts: Sequence[int], goals: Sequence[int],
                 neighbours: Sequence[Sequence[int]], capacity: Sequence[int],
                 seed: int, stay: bool = False) -> None:
        self.rng = random.Random(seed)
        self.stay = stay
        self.nbrs = [list(row) for row in neighbours]
        self.cap = list(capacity)
        self.goals = list(goals)
        unique = sorted(set(goals))
        table = hops(neighbours, unique)
        row = {g: table[k].tolist() for k, g in enumerate(unique)}
        self.dist = [row[g] for g in goals]
        n = len(starts)
        # most urgent first, then by how long a robot has gone without moving on
        self.base = [1.0 - k / max(n, 1) for k in range(n)]
        self.prio = [p - 1.0 if stay and s == g else p
                     for p, s, g in zip(self.base, starts, goals, strict=True)]
        self.cur = list(starts)
        self.alive = [stay or s != g for s, g in zip(starts, goals, strict=True)]
        # one step's state
        self.nxt: list[int] = []
        self.slots: dict[int, int] = {}
        self.leavers: dict[int, list[int]] = {}
        self.at: dict[int, list[int]] = {}
        self.chain: list[int] = []  # the nodes of the robots pushing the one deciding
        self.decided: list[int] = []  # the robots that move this step, in decision order

    def run(self, max_steps: int | None) -> Plan:
        n = len(self.cur)
        paths = [[s] for s in self.cur]
        moves: list[tuple[int, int, int]] = []
        longest = max((self.dist[i][self.cur[i]] for i in range(n) if self.alive[i]
                       and self.dist[i][self.cur[i]] < FAR), default=0)
        limit = max_steps if max_steps is not None else 4 * longest + 200
        stall = max(50, longest)
        last_arrival = 0
        step = 0
        while self._going() and step < limit and step - last_arrival <= stall:
            step += 1
            live = [i for i in range(n) if self.alive[i]]
            self.at = {}
            for i in live:
                self.at.setdefault(self.cur[i], []).append(i)
            self.slots = {}  # (per node touched: its capacity less the robots in it)
            self.leavers = {}
            self.nxt = [-1] * n
            self.decided = []
            for i in sorted(live, key=lambda a: -self.prio[a]):
                if self.nxt[i] < 0:
                    self.chain = []
                    self.decide(i, pushed=False)
            moves += [(step, i, self.nxt[i]) for i in self.decided]
            for i in live:
                v = self.nxt[i]
                paths[i].append(v)
                if v == self.goals[i]:
                    if v != self.cur[i]:
                        last_arrival = step
                    if self.stay:  # on its goal, it gives way to every robot off theirs
                        self.prio[i] = self.base[i] - 1.0
                    else:
                        self.alive[i] = False
                elif v == self.cur[i]:
                    self.prio[i] += 1.0
                self.cur[i] = v
        return Plan(paths, moves)

    def _going(self) -> bool:
        """Whether a robot is still to reach its goal."""
        if self.stay:
            return self.cur != self.goals
        return any(self.alive)

    def decide(self, i: int, pushed: bool) -> bool:
        """Robot i picks its next node; True if it moves (or, not ``pushed``, stays)."""
        here, d = self.cur[i], self.dist[i]
        # by distance to the goal, ties in a random order (one draw: a scrambled node order)
        salt = self.rng.getrandbits(16)
        options = sorted((*self.nbrs[here], here),
                         key=lambda v: (d[v] << 16) | (((v * 40503) ^ salt) & 0xFFFF))
        self.chain.append(here)
        slots, leavers = self.slots, self.leavers
        for v in options:
            if v == here:
                if pushed:
                    continue
                break
            if d[v] >= FAR:
                continue
            room = slots.get(v)
            if room is None:
                room = slots[v] = self.cap[v] - len(self.at.get(v, ()))
            if room > 0:  # room that nobody has to leave for
                slots[v] = room - 1
            elif leavers.get(v) and v not in self.chain:
                leavers[v].pop()  # in place of a robot that leaves it this step
            elif v not in self.chain and self._push_out(v, i):
                leavers[v].pop()
            else:
                continue
            self.nxt[i] = v
            self.decided.append(i)
            leavers.setdefault(here, []).append(i)
            self.chain.pop()
            return True
        self.nxt[i] = here
        self.chain.pop()
        return not pushed

    def _push_out(self, v: int, by: int) -> bool:
        """Push one of the robots standing in ``v`` that has not moved yet (the least urgent
        first) out of it; True if one leaves."""
        waiting = [k for k in self.at.get(v, ()) if self.nxt[k] < 0 and k != by]
        for k in sorted(waiting, key=lambda a: self.prio[a]):  # noqa: SIM110 (see plan)
            if self.decide(k, pushed=True):  # (it decides now: it inherits by's turn)
                return True
        return False


__all__ = ["FAR", "Plan", "deep_pushes", "hops", "plan"]
