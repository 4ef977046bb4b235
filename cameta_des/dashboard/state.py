"""What the dashboard shows, folded from the record stream: the fleet, the running figures,
their history, the latest dispatches and events, and each robot's story so far.

The same fold serves a live run and a replay, so both show the same thing at the same time.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from .. import records as R
from ..fleet import FleetState
from ..summary import SummarySink
from ..types import STATE_NAMES, Cell

HISTORY_S = 1.0  # one history sample per simulated second
EVENTS_KEPT = 2000
DISPATCHES_KEPT = 50


@dataclass
class RobotStory:
    """One robot as the records tell it."""

    task: int = -1
    start: Cell | None = None
    goal: Cell | None = None
    path: tuple[Cell, ...] = ()
    naive_eta_s: float = math.nan
    predicted_eta_s: float = math.nan  # the planner's, when it predicts (simulated time)
    dispatched_s: float = math.nan
    deadline_s: float = math.inf
    priority: float = math.nan
    arrival_s: float | None = None
    waits: int = 0
    wait_s: float = 0.0
    conflicts: int = 0
    reroutes: int = 0
    forced_waits: int = 0


@dataclass
class Event:
    t: float
    kind: str
    robots: tuple[int, ...]
    text: str


@dataclass
class DashState:
    """Everything on screen at simulated time ``t``."""

    robots: int
    nodes: int
    lifelong: bool
    fleet: FleetState = field(init=False)
    t: float = 0.0
    started: R.RunStart | None = None
    ended: R.RunEnd | None = None
    waiting: int = 0
    gridlock: str | None = None
    closed: frozenset[int] = frozenset()  # floor nodes closed (drawn as walls)
    # the summary's own fold: the figures on screen are the summary's as of the clock
    tally: SummarySink = field(default_factory=SummarySink)
    # (t, arrived (one-shot) or tasks done (lifelong), waiting)
    history: list[tuple[float, int, int]] = field(default_factory=list)
    events: deque[Event] = field(default_factory=lambda: deque(maxlen=EVENTS_KEPT))
    dispatches: deque[R.Dispatch] = field(default_factory=lambda: deque(maxlen=DISPATCHES_KEPT))
    decisions: deque[R.Decision] = field(default_factory=lambda: deque(maxlen=DISPATCHES_KEPT))
    stories: list[RobotStory] = field(default_factory=list)
    records: int = 0
    events_total: int = 0
    _next_sample: float = 0.0
    _figures: tuple[int, float, dict[str, Any]] | None = None  # (records, t, figures)

    def __post_init__(self) -> None:
        self.fleet = FleetState(self.robots, self.nodes)
        self.stories = [RobotStory() for _ in range(self.robots)]

    @classmethod
    def from_start(cls, start: R.RunStart) -> DashState:
        state = cls(start.robots, start.nodes, start.task_kind == "lifelong")
        state.fleet = FleetState.from_start(start)
        return state

    # -- folding ---------------------------------------------------------------------------------
    def apply(self, records: Iterable[R.Record]) -> None:
        """Fold records in stream order."""
        recs = list(records)
        if not recs:
            return
        handlers = self._handlers
        fold = self.fleet.fold
        tally, tallied = self.tally.emit, self.tally.kinds
        for rec in recs:
            if rec.t >= self._next_sample:
                self._sample(rec.t)
            fold(rec)
            if tallied is None or type(rec) in tallied:
                tally(rec)
            handler = handlers.get(type(rec))
            if handler is not None:
                handler(self, rec)
        self.records += len(recs)
        self.t = max(self.t, recs[-1].t)

    def advance(self, t: float) -> None:
        """The clock is at ``t`` (no record since the last): samples and time-driven states."""
        if t >= self._next_sample:
            self._sample(t)
        self.fleet.advance(t)
        self.t = max(self.t, t)
        self.fleet.t = self.t

    def _sample(self, t: float) -> None:
        done = self.tally.done if self.lifelong else self.tally.arrived
        while self._next_sample <= t:
            self.history.append((self._next_sample, done, self.waiting))
            self._next_sample += HISTORY_S

    def _event(self, rec: R.Record, robots: tuple[int, ...], text: str) -> None:
        self.events.append(Event(rec.t, rec.kind, robots, text))
        self.events_total += 1

    def _start(self, rec: R.RunStart) -> None:
        self.started = rec
        self._event(rec, (), f"run {rec.scenario}: {rec.robots} robots, planner {rec.planner}")

    def _end(self, rec: R.RunEnd) -> None:
        self.ended = rec
        self._event(rec, (), f"run ended: {rec.reason}")

    def _dispatch(self, rec: R.Dispatch) -> None:
        s = self.stories[rec.robot]
        s.task, s.goal, s.path = rec.task, rec.goal, rec.path
        if s.start is None:
            s.start = rec.start
        s.naive_eta_s, s.dispatched_s = rec.naive_eta_s, rec.t
        s.deadline_s, s.priority = rec.deadline_s, rec.priority
        self.dispatches.append(rec)
        self._event(rec, (rec.robot,), f"dispatch {rec.leg} -> {list(rec.goal)}, naive ETA "
                    f"{rec.t + rec.naive_eta_s:.1f} s")

    def _decision(self, rec: R.Decision) -> None:
        self.stories[rec.robot].predicted_eta_s = rec.eta_s[rec.chosen]
        if len(rec.routes) > 1:
            self.decisions.append(rec)
            c = rec.chosen
            self._event(rec, (rec.robot,), f"{rec.planner}: candidate {c + 1} of "
                        f"{len(rec.routes)}, predicted ETA {rec.eta_s[c]:.1f} s, "
                        f"{rec.late[c]} late")

    def _conflict(self, rec: R.Conflict) -> None:
        self.waiting += 1
        for r in rec.parties:
            self.stories[r].conflicts += 1
        self._event(rec, rec.parties,
                    f"waits for node {rec.node} (held by {', '.join(map(str, rec.blockers))})")

    def _wait(self, rec: R.Wait) -> None:
        self.waiting -= 1
        s = self.stories[rec.robot]
        s.waits += 1
        s.wait_s += rec.duration_s

    def _forced(self, rec: R.ForcedWait) -> None:
        self.stories[rec.robot].forced_waits += rec.count
        self._event(rec, (rec.robot,), f"forced wait x{rec.count} ({rec.duration_s:g} s)")

    def _deadlock(self, rec: R.Deadlock) -> None:
        by = f" by robot {rec.by}" if rec.by >= 0 else ""
        self._event(rec, rec.robots, f"deadlock {rec.action}{by}")

    def _reroute(self, rec: R.Reroute) -> None:
        s = self.stories[rec.robot]
        s.reroutes += 1
        s.path = rec.path
        self._event(rec, (rec.robot,), f"rerouted ({rec.reason})")

    def _arrive(self, rec: R.Arrive) -> None:
        if rec.leg == "goal":
            self.stories[rec.robot].arrival_s = rec.t
        self._event(rec, (rec.robot,), f"{rec.leg} reached{' LATE' if rec.late else ''}")

    def _gridlock(self, rec: R.Gridlock) -> None:
        self.gridlock = rec.message
        self._event(rec, rec.waiting, rec.message)

    def _fallback(self, rec: R.PlanFallback) -> None:
        self._event(rec, rec.robots, rec.message)

    def _join(self, rec: R.Join) -> None:
        self.robots += 1
        self.stories.append(RobotStory())
        self._event(rec, (rec.robot,), f"joined the fleet at {list(rec.cell)}")

    def _withdraw(self, rec: R.Withdraw) -> None:
        self._event(rec, (rec.robot,), "taken off the floor")

    def _closure(self, rec: R.Closure) -> None:
        self.closed = self.closed | set(rec.nodes)
        self._event(rec, (), f"closed: {', '.join(str(list(c)) for c in rec.cells)}")

    _handlers: ClassVar[dict[type, Callable[[DashState, Any], None]]] = {
        R.RunStart: _start, R.RunEnd: _end, R.Dispatch: _dispatch, R.Decision: _decision,
        R.Conflict: _conflict,
        R.Wait: _wait, R.ForcedWait: _forced, R.Deadlock: _deadlock, R.Reroute: _reroute,
        R.Arrive: _arrive, R.Gridlock: _gridlock,
        R.PlanFallback: _fallback, R.Closure: _closure, R.Join: _join, R.Withdraw: _withdraw,
    }

    # -- reading -----------------------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        return self.fleet.counts()

    def figures(self) -> dict[str, Any]:
        """The summary's headline figures as of the clock (``SummarySink.figures``): the
        robots arrived, makespan and sum of costs so far, deadline misses, conflicts,
        deadlocks; lifelong: tasks created and done, throughput and on-time rate."""
        key = (self.records, self.t)
        if self._figures is None or self._figures[:2] != key:
            self._figures = (*key, self.tally.figures(self.t))
        return self._figures[2]

    def copy(self) -> DashState:
        """An independent copy (replay keeps some, to seek quickly). Records and events are
        values, so the containers are copied and their items shared."""
        out = copy.copy(self)
        out.fleet = self.fleet.copy()
        out.history = list(self.history)
        out.events = deque(self.events, maxlen=EVENTS_KEPT)
        out.dispatches = deque(self.dispatches, maxlen=DISPATCHES_KEPT)
        out.decisions = deque(self.decisions, maxlen=DISPATCHES_KEPT)
        out.stories = [copy.copy(s) for s in self.stories]
        out.tally = self.tally.copy()
        return out

    def fingerprint(self) -> dict[str, Any]:
        """What is on screen, comparable between a live run and its replay."""
        f = self.fleet
        return {
            "t": self.t, "cells": list(f.cell), "states": [STATE_NAMES[f.state(r)]
                                                          for r in range(self.robots)],
            "occupancy": list(f.occupancy), "waiting": self.waiting, **self.figures(),
            "history": list(self.history),
            "events": [(e.t, e.kind, e.robots, e.text) for e in self.events],
            "stories": [vars(s) for s in self.stories],
        }


__all__ = ["DashState", "Event", "RobotStory"]
