"""The fleet as the record stream tells it: where each robot is, what it is doing, which
nodes are held. The log's pictures and the dashboard are drawn from this, never from the
engine, so a live run and a replay look the same."""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Iterable
from typing import Any

from . import records as R
from .types import ARRIVED, FORCED, IDLE, LATE, MOVING, STATE_NAMES, WAITING, Cell


class FleetState:
    """Folds records, in stream order, into the current picture of the fleet.

    ``dirty`` collects the robots whose picture may have changed since the caller last
    cleared it; :meth:`advance` adds those whose state changes with time alone (a forced
    wait ends, a deadline passes).
    """

    def __init__(self, robots: int, nodes: int) -> None:
        self.t = 0.0
        self.cell: list[Cell | None] = [None] * robots  # None: not on the floor
        self.goal: list[Cell | None] = [None] * robots
        self.deadline = [math.inf] * robots
        self.waiting = [False] * robots
        self.forced_until = [-math.inf] * robots
        self.arrived = [False] * robots
        self.stay = False  # one-shot robots stay on their goals (fleet.at_goal)
        self.held: list[set[int]] = [set() for _ in range(robots)]
        self.gone: set[int] = set()  # robots taken off the floor (a smaller fleet)
        self.occupancy = [0] * nodes  # robots holding each node
        self.dirty: set[int] = set()  # robots that changed (cleared by whoever draws them)
        self.touched: set[int] = set()  # nodes whose occupancy changed (likewise)
        # (time, past, robot) when a robot's state changes with time alone: a forced wait
        # ends at its time (past 0), a deadline is missed only once past it (past 1)
        self._timers: list[tuple[float, int, int]] = []
        # one small method per kind, looked up by the record's class (this runs for every
        # record of a log)
        self._handlers: dict[type[R.Record], Callable[[Any], None]] = {
            **dict.fromkeys(R.RECORD_TYPES, self._other),
            R.Enter: self._enter, R.Leave: self._leave, R.Reserve: self._reserve,
            R.Conflict: self._conflict, R.Wait: self._wait, R.ForcedWait: self._forced,
            R.Dispatch: self._dispatch, R.Reroute: self._reroute, R.Arrive: self._arrive,
            R.Join: self._join, R.Withdraw: self._withdraw, R.Moves: self._moves,
        }

    def copy(self) -> FleetState:
        """An independent copy (cheap: lists and small sets)."""
        out = FleetState(0, 0)
        out.t, out.stay = self.t, self.stay
        out.cell, out.goal = list(self.cell), list(self.goal)
        out.deadline, out.waiting = list(self.deadline), list(self.waiting)
        out.forced_until, out.arrived = list(self.forced_until), list(self.arrived)
        out.held = [set(h) for h in self.held]
        out.gone = set(self.gone)
        out.occupancy = list(self.occupancy)
        out.dirty, out.touched = set(self.dirty), set(self.touched)
        out._timers = list(self._timers)
        return out

    @classmethod
    def from_start(cls, start: R.RunStart) -> FleetState:
        out = cls(start.robots, start.nodes)
        out.stay = start.at_goal == "stay"
        return out

    def fold(self, rec: R.Record) -> None:
        """Fold one record (and set the clock to its time: a batch's, its last row's)."""
        self._handlers[type(rec)](rec)
        self.t = rec.times[-1] if isinstance(rec, R.Moves) else rec.t

    def apply(self, records: Iterable[R.Record]) -> None:
        """Fold ``records`` (in the order they were emitted)."""
        for rec in records:
            self.fold(rec)

    def _moves(self, rec: R.Moves) -> None:
        # (_hold and _let_go written out, on locals: this runs for every move of a run)
        robot, node, cells = rec.robot, rec.node, rec.cell
        enter, leave, reserve, conflict = R.OP_ENTER, R.OP_LEAVE, R.OP_RESERVE, R.OP_CONFLICT
        held, occupancy, touched, dirty = self.held, self.occupancy, self.touched, self.dirty
        cell, waiting = self.cell, self.waiting
        e = 0
        for i, op in enumerate(rec.ops):
            r, n = robot[i], node[i]
            if op == leave:
                h = held[r]
                if n in h:
                    h.discard(n)
                    occupancy[n] -= 1
                    touched.add(n)
                continue
            if op in (enter, reserve):
                if op == enter:
                    cell[r] = cells[e]
                    dirty.add(r)
                    e += 1
                h = held[r]
                if n not in h:
                    h.add(n)
                    occupancy[n] += 1
                    touched.add(n)
            else:  # a conflict: it waits; a wait ended: it goes on
                waiting[r] = op == conflict
                dirty.add(r)

    def _hold(self, r: int, node: int, cell: Cell | None) -> None:
        """``r`` holds ``node`` (entering it at ``cell``; None: reserved ahead)."""
        if cell is not None:
            self.cell[r] = cell
            self.dirty.add(r)
        held = self.held[r]
        if node not in held:
            held.add(node)
            self.occupancy[node] += 1
            self.touched.add(node)

    def _let_go(self, r: int, node: int) -> None:
        held = self.held[r]
        if node in held:
            held.discard(node)
            self.occupancy[node] -= 1
            self.touched.add(node)

    def _enter(self, rec: R.Enter) -> None:
        self._hold(rec.robot, rec.node, rec.cell)

    def _leave(self, rec: R.Leave) -> None:
        self._let_go(rec.robot, rec.node)

    def _reserve(self, rec: R.Reserve) -> None:
        self._hold(rec.robot, rec.node, None)

    def _conflict(self, rec: R.Conflict) -> None:
        self.waiting[rec.robot] = True
        self.dirty.add(rec.robot)

    def _wait(self, rec: R.Wait) -> None:
        self.waiting[rec.robot] = False
        self.dirty.add(rec.robot)

    def _forced(self, rec: R.ForcedWait) -> None:
        self.forced_until[rec.robot] = end = rec.t + rec.duration_s
        heapq.heappush(self._timers, (end, 0, rec.robot))
        self.dirty.add(rec.robot)

    def _dispatch(self, rec: R.Dispatch) -> None:
        r = rec.robot
        self.goal[r] = rec.goal
        self.deadline[r] = rec.deadline_s
        self.arrived[r] = False
        if math.isfinite(rec.deadline_s):
            heapq.heappush(self._timers, (rec.deadline_s, 1, r))
        self.dirty.add(r)

    def _reroute(self, rec: R.Reroute) -> None:
        self.waiting[rec.robot] = False
        self.arrived[rec.robot] = False  # (parked: it steps aside)
        self.dirty.add(rec.robot)

    def _arrive(self, rec: R.Arrive) -> None:
        r = rec.robot
        self.waiting[r] = False
        if rec.leg == "goal":  # one-shot: the robot leaves the floor, or parks on its goal
            self.arrived[r] = True
            if not self.stay:
                self.cell[r] = None
                self.goal[r] = None
        elif rec.leg == "drop":  # lifelong: idle until the next task
            self.goal[r] = None
            self.deadline[r] = math.inf
        self.dirty.add(r)

    def _join(self, rec: R.Join) -> None:
        self.cell.append(None)
        self.goal.append(None)
        self.deadline.append(math.inf)
        self.waiting.append(False)
        self.forced_until.append(-math.inf)
        self.arrived.append(False)
        self.held.append(set())

    def _withdraw(self, rec: R.Withdraw) -> None:
        r = rec.robot
        self.gone.add(r)
        self.cell[r] = self.goal[r] = None
        self.waiting[r] = False
        self.dirty.add(r)

    def _other(self, rec: R.Record) -> None:
        pass

    def advance(self, t: float) -> None:
        """The clock moves on to ``t`` with no record: time-driven state changes."""
        self.t = max(self.t, t)
        timers = self._timers
        while timers and (timers[0][0] < t or (timers[0][0] == t and not timers[0][1])):
            self.dirty.add(heapq.heappop(timers)[2])

    def state(self, robot: int) -> int:
        """The robot's state at the time of the last record folded."""
        if self.arrived[robot]:
            return ARRIVED
        if self.goal[robot] is None:
            return IDLE
        if self.t > self.deadline[robot]:
            return LATE
        if self.waiting[robot]:
            return WAITING
        if self.t < self.forced_until[robot]:
            return FORCED
        return MOVING

    def counts(self) -> dict[str, int]:
        """Robots in each state."""
        out = dict.fromkeys(STATE_NAMES, 0)
        for r in range(len(self.cell)):
            if r not in self.gone:  # (off the floor: no longer of the fleet)
                out[STATE_NAMES[self.state(r)]] += 1
        return out


__all__ = ["FleetState"]
