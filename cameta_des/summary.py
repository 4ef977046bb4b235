"""The run summary, computed by a sink from the record stream."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from . import records as R
from .delays import Delays
from .etaerror import EtaErrors
from .scenario import MAPF_PLANNERS

WALL_CLOCK = ("wall_s", "dispatch_ms")  # the summary's figures that are not reproducible
MAX_TASK_ROWS = 10_000  # a lifelong summary lists its tasks up to this many (the log: all)
ROUNDING = {"throughput_per_h": 3, "on_time_rate": 4}  # decimals (others: 6)


def _num(x: float | None, nd: int = 6) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return round(x, nd)


class SummarySink:
    """Collects what the summary needs; :meth:`summary` returns the JSON-ready dict."""


    def __init__(self, detail: bool = False) -> None:
        # (set here, not as a class attribute's default: mypyc compiles this class)
        self.kinds: frozenset[type[R.Record]] | None = frozenset({
            R.RunStart, R.Dispatch, R.Arrive, R.Wait, R.Conflict, R.Reroute, R.ForcedWait,
            R.Deadlock, R.Gridlock, R.RunEnd, R.TaskCreated, R.Decision, R.JointPlan,
            R.PlanFallback, R.EtaPrediction, R.Closure, R.Join, R.Withdraw})
        self.reads_batches = True  # (the waits and conflicts in them, where there are any)
        self.start: R.RunStart | None = None
        self.end: R.RunEnd | None = None
        self.gridlock: R.Gridlock | None = None
        self.fallback: R.PlanFallback | None = None
        self.joint: R.JointPlan | None = None
        self.closures: list[R.Closure] = []
        self.total = 0  # robots in the run: those it started with, and those that joined
        self.robots: dict[int, dict[str, Any]] = {}
        self.tasks: dict[int, dict[str, Any]] = {}
        self.deadlocks = 0
        self.conflicts = 0
        # so far, for the dashboard's history (figures() counts the same from the records)
        self.arrived = 0  # robots on their goals (one-shot)
        self.done = 0  # tasks done (lifelong)
        self._waits: list[int] = []
        self._wait_s: list[float] = []
        self._conflicts: list[int] = []
        self._latency_ms: list[float] = []
        self.delays = Delays(detail)  # who delayed whom (``detail``: every delay kept)
        self.eta = EtaErrors()  # the predictions held against the arrivals
        # one small method per kind, looked up by the record's class
        self._handlers: dict[type[R.Record], Callable[[Any], None]] = {
            R.RunStart: self._start, R.Dispatch: self._dispatch, R.Arrive: self._arrive,
            R.Wait: self._wait, R.Conflict: self._conflict, R.Reroute: self._reroute,
            R.ForcedWait: self._forced, R.Deadlock: self._deadlock,
            R.Gridlock: self._gridlock, R.RunEnd: self._end, R.TaskCreated: self._task,
            R.Decision: self._decision, R.JointPlan: self._joint,
            R.PlanFallback: self._fallback, R.EtaPrediction: self._predicted,
            R.Closure: self.closures.append, R.Join: self._join, R.Withdraw: self._withdraw,
            R.Moves: self._moves,
        }

    def _robot(self, rid: int) -> dict[str, Any]:
        r = self.robots.get(rid)
        if r is None:
            r = self.robots[rid] = {
                "id": rid, "start": None, "goal": None, "path_cells": 0, "path_cost": 0.0,
                "naive_eta_s": 0.0, "arrival_s": None, "deadline_s": None, "waits": 0,
                "wait_s": 0.0, "conflicts": 0, "reroutes": 0, "forced_waits": 0,
                "tasks_done": 0,
            }
        return r

    def emit(self, rec: R.Record) -> None:
        self._handlers[type(rec)](rec)

    def handler(self, cls: type[R.Record]) -> Callable[[R.Record], None]:
        """This sink's ``emit`` for records of ``cls`` only (see :meth:`Stream.emitter`)."""
        return self._handlers[cls]

    def _dispatch(self, rec: R.Dispatch) -> None:
        self.eta.dispatched(rec)
        r = self._robot(rec.robot)
        if r["start"] is None:  # the route first planned at dispatch
            r.update(start=list(rec.start), goal=list(rec.goal), path_cells=len(rec.path),
                     path_cost=rec.path_cost, naive_eta_s=rec.naive_eta_s,
                     deadline_s=rec.deadline_s)
        if rec.task in self.tasks and rec.leg == "pickup":
            self.tasks[rec.task].update(robot=rec.robot, assigned_s=rec.t)

    def _predicted(self, rec: R.EtaPrediction) -> None:
        self.eta.predicted(rec)

    def _decision(self, rec: R.Decision) -> None:
        self._latency_ms.append(rec.latency_ms)

    def _wait(self, rec: R.Wait) -> None:
        self._wait_row(rec.robot, rec.node, rec.since, rec.duration_s)

    def _conflict(self, rec: R.Conflict) -> None:
        self._conflict_row(rec.t, rec.robot, rec.node, rec.blockers)

    def _moves(self, rec: R.Moves) -> None:
        ops = rec.ops
        if R.OP_CONFLICT not in ops and R.OP_WAIT not in ops:
            return
        times, robot, node = rec.times, rec.robot, rec.node
        blockers, since, duration = rec.blockers, rec.since, rec.duration_s
        c = w = 0
        for i, op in enumerate(ops):
            if op == R.OP_CONFLICT:
                self._conflict_row(times[i], robot[i], node[i], blockers[c])
                c += 1
            elif op == R.OP_WAIT:
                self._wait_row(robot[i], node[i], since[w], duration[w])
                w += 1

    def _wait_row(self, robot: int, node: int, since: float, duration_s: float) -> None:
        self._waits[robot] += 1
        self._wait_s[robot] += duration_s
        self.delays.wait(robot, node, since, duration_s)

    def _conflict_row(self, t: float, robot: int, node: int, blockers: tuple[int, ...]) -> None:
        self.conflicts += 1
        self.delays.conflict(t, robot, node, blockers)
        counts = self._conflicts
        counts[robot] += 1
        for r in blockers:
            counts[r] += 1

    def _reroute(self, rec: R.Reroute) -> None:
        r = self._robot(rec.robot)
        r["reroutes"] += 1
        if r["arrival_s"] is not None and self.start is not None \
                and self.start.at_goal == "stay":
            r["arrival_s"] = None  # parked, it steps aside: its arrival is the next one
            self.arrived -= 1

    def _forced(self, rec: R.ForcedWait) -> None:
        self._robot(rec.robot)["forced_waits"] += rec.count
        self.delays.forced(rec)

    def _task(self, rec: R.TaskCreated) -> None:
        self.tasks[rec.task] = {"id": rec.task, "pickup": list(rec.pickup),
                                "drop": list(rec.drop), "released_s": rec.t,
                                "deadline_s": rec.deadline_s, "robot": None,
                                "assigned_s": None, "picked_s": None, "done_s": None,
                                "late": None}

    def _deadlock(self, rec: R.Deadlock) -> None:
        self.deadlocks += rec.counted
        self.delays.deadlock(rec)

    def _start(self, rec: R.RunStart) -> None:
        self.start = rec
        # the hot per-robot counters are plain lists (one Conflict record names many robots)
        self._waits = [0] * rec.robots
        self._wait_s = [0.0] * rec.robots
        self._conflicts = [0] * rec.robots
        self.total = rec.robots

    def _join(self, rec: R.Join) -> None:
        self.total += 1
        self._waits.append(0)
        self._wait_s.append(0.0)
        self._conflicts.append(0)
        self._robot(rec.robot)["joined_s"] = rec.t

    def _withdraw(self, rec: R.Withdraw) -> None:
        self._robot(rec.robot)["withdrawn_s"] = rec.t

    def _end(self, rec: R.RunEnd) -> None:
        self.end = rec

    def _gridlock(self, rec: R.Gridlock) -> None:
        self.gridlock = rec

    def _joint(self, rec: R.JointPlan) -> None:
        self.joint = rec

    def _fallback(self, rec: R.PlanFallback) -> None:
        self.fallback = rec

    def _arrive(self, rec: R.Arrive) -> None:
        self.eta.arrived(rec)
        r = self._robot(rec.robot)
        if rec.leg == "goal":
            if r["arrival_s"] is None:
                self.arrived += 1
            r["arrival_s"] = rec.t
        elif rec.leg == "pickup" and rec.task in self.tasks:
            self.tasks[rec.task]["picked_s"] = rec.t
        elif rec.leg == "drop" and rec.task in self.tasks:
            self.done += 1
            r["tasks_done"] += 1
            self.tasks[rec.task].update(done_s=rec.t, late=rec.late)

    def close(self) -> None:
        pass

    def figures(self, now: float) -> dict[str, Any]:
        """The headline figures as of simulated time ``now``: the summary's at the run's end,
        the dashboard's while it runs (one definition for both). One-shot: the robots
        arrived, the makespan and sum of costs of their arrivals, the deadline misses (late
        arrivals, and robots not arrived whose deadline has passed); lifelong: the same of
        the tasks done, the tasks created and done, throughput and on-time rate."""
        out: dict[str, Any] = {"conflicts": self.conflicts, "deadlocks": self.deadlocks,
                               "arrived": 0, "makespan_s": 0.0, "sum_of_costs_s": 0.0,
                               "deadline_misses": 0, "tasks_created": 0, "tasks_done": 0,
                               "throughput_per_h": 0.0, "on_time_rate": None}
        start = self.start
        if start is None:
            return out
        if start.task_kind == "lifelong":
            tasks = [self.tasks[k] for k in sorted(self.tasks)]
            done = [t for t in tasks if t["done_s"] is not None]
            # a task not done yet is a miss once its deadline has passed
            overdue = sum(1 for t in tasks if t["done_s"] is None and t["deadline_s"] < now)
            on_time = sum(1 for t in done if not t["late"])
            decided = len(done) + overdue  # tasks whose lateness is known
            out.update(
                makespan_s=max((t["done_s"] for t in done), default=0.0),
                sum_of_costs_s=sum(t["done_s"] - t["released_s"] for t in done),
                deadline_misses=len(done) - on_time + overdue, tasks_created=len(tasks),
                tasks_done=len(done),
                throughput_per_h=throughput_per_h([t["done_s"] for t in done],
                                                  start.tasks_until_s, now),
                on_time_rate=on_time / decided if decided else None)
            return out
        robots = [self._robot(i) for i in range(self.total)]
        arrived = [r["arrival_s"] for r in robots if r["arrival_s"] is not None]
        out.update(
            arrived=len(arrived), makespan_s=max(arrived, default=0.0),
            # (a robot that joined the run costs from when it joined)
            sum_of_costs_s=sum(r["arrival_s"] - r.get("joined_s", 0.0) for r in robots
                               if r["arrival_s"] is not None),
            # a robot not arrived yet is a miss once its deadline has passed, not before (nor
            # one taken off the floor before it)
            deadline_misses=sum(
                1 for r in robots if r["deadline_s"] is not None and math.isfinite(
                    r["deadline_s"]) and (now if r["arrival_s"] is None else r["arrival_s"])
                > r["deadline_s"] + 1e-9 and (r["arrival_s"] is not None or min(
                    r.get("withdrawn_s", math.inf), now) > r["deadline_s"] + 1e-9)))
        return out

    def copy(self) -> SummarySink:
        """An independent copy of what it has folded (the dashboard keeps some, to seek)."""
        out = SummarySink(self.delays.detail)
        out.start, out.end, out.gridlock = self.start, self.end, self.gridlock
        out.fallback, out.joint = self.fallback, self.joint
        out.closures, out.total = list(self.closures), self.total
        out.robots = {k: dict(v) for k, v in self.robots.items()}
        out.tasks = {k: dict(v) for k, v in self.tasks.items()}
        out.deadlocks, out.conflicts = self.deadlocks, self.conflicts
        out.arrived, out.done = self.arrived, self.done
        out._waits, out._wait_s = list(self._waits), list(self._wait_s)
        out._conflicts, out._latency_ms = list(self._conflicts), list(self._latency_ms)
        out.delays = self.delays.copy()
        out.eta = self.eta.copy()
        return out

    def summary(self, version: str, wall_s: float) -> dict[str, Any]:
        """The summary dict (same scenario and seed ⇒ same dict apart from the wall-clock
        figures, :data:`WALL_CLOCK`)."""
        start, end = self.start, self.end
        if start is None or end is None:
            raise RuntimeError("the run did not start and end")
        robots = [self._robot(i) for i in range(self.total)]
        for r in robots:
            i = r["id"]
            r.update(waits=self._waits[i], wait_s=self._wait_s[i], conflicts=self._conflicts[i],
                     delayed_by=[{"robot": h, "wait_s": _num(s)}
                                 for h, s in self.delays.delayers(i)])
        lifelong = start.task_kind == "lifelong"
        out: dict[str, Any] = {
            "scenario": start.scenario,
            "seed": start.seed,
            "planner": start.planner,
            **({"eta_model": start.eta_model} if start.eta_model else {}),
            "version": version,
            "tasks_kind": start.task_kind,
            "robots_total": self.total,
            "capacity": start.capacity,
            "end_reason": end.reason,
            "end_s": _num(end.t),
        }
        f = self.figures(end.t)
        for key in (("makespan_s", "sum_of_costs_s", "deadline_misses", "tasks_created",
                     "tasks_done", "throughput_per_h", "on_time_rate") if lifelong else
                    ("arrived", "makespan_s", "sum_of_costs_s", "deadline_misses")):
            value = f[key]
            out[key] = _num(value, ROUNDING.get(key, 6)) if isinstance(value, float) else value
        out.update({
            "conflicts": self.conflicts,
            "deadlocks": self.deadlocks,
            "hot_nodes": [{"node": n, "wait_s": _num(s), "waits": k, "robots": rs}
                          for n, s, k, rs in self.delays.hot_nodes()],
            "gridlock": self.gridlock is not None,
            "gridlock_report": self.gridlock.message if self.gridlock else None,
            "transitions": end.transitions,
            "events": end.events,
            "wall_s": round(wall_s, 3),
            "dispatch_ms": latency_figures(self._latency_ms),
        })
        if self.closures:  # the floor nodes closed during the run
            out["closures"] = [{"t_s": _num(c.t), "nodes": list(c.nodes),
                                "cells": [list(x) for x in c.cells]} for c in self.closures]
        if self.eta.predictions:  # a predicting planner's ETAs against the arrivals
            out["eta_error"] = self.eta.figures()
        if start.task_kind == "one_shot":
            out["at_goal"] = start.at_goal
        if start.planner in MAPF_PLANNERS:  # the plan's own figures; robots it left over
            jp = self.joint
            out["plan_makespan_s"] = None if jp is None else _num(jp.makespan_s)
            out["plan_sum_of_costs_s"] = None if jp is None else _num(jp.sum_of_costs_s)
            fb = self.fallback
            out["plan_fallback"] = None if fb is None else {
                "step": fb.step, "robots": len(fb.robots), "message": fb.message}
        out["robots"] = [_robot_out(r, lifelong) for r in robots]
        if lifelong:  # (past MAX_TASK_ROWS: null; the log's task records hold every one)
            out["tasks"] = [{k: (_num(v) if isinstance(v, float) else v) for k, v in t.items()}
                            for _, t in sorted(self.tasks.items())] \
                if len(self.tasks) <= MAX_TASK_ROWS else None
        return out


#: The summary's scalar figures a sweep can keep (``dispatch_ms.*`` from the nested latency;
#: ``tasks_*``, ``throughput_per_h`` and ``on_time_rate`` in lifelong runs only).
FIGURES = ("makespan_s", "sum_of_costs_s", "deadline_misses", "arrived", "tasks_created",
           "tasks_done", "throughput_per_h", "on_time_rate", "conflicts", "deadlocks",
           "gridlock", "end_reason", "end_s", "transitions", "events", "wall_s",
           "dispatch_ms.p50", "dispatch_ms.p95", "dispatch_ms.max", "dispatch_ms.n")


def figure(summary: dict[str, Any], name: str) -> Any:
    """One of :data:`FIGURES` from a summary (``None`` where the run has no such figure)."""
    head, _, tail = name.partition(".")
    value = summary.get(head)
    return value.get(tail) if tail and isinstance(value, dict) else value


def throughput_per_h(done_s: list[float], until_s: float, end_s: float) -> float:
    """Lifelong tasks done an hour while tasks are released: those done by ``until_s``
    (``tasks.duration_s``; the run's end if sooner) over that time (the drain after it, with
    no new tasks, left out)."""
    window = min(until_s, end_s) if until_s > 0 else end_s
    if window <= 0:
        return 0.0
    return sum(1 for t in done_s if t <= window + 1e-9) * 3600.0 / window


def latency_figures(ms: list[float]) -> dict[str, Any]:
    """The planner's time per dispatch (wall clock): median, 95th percentile, max, count."""
    if not ms:
        return {"p50": None, "p95": None, "max": None, "n": 0}
    a = np.asarray(ms)
    return {"p50": round(float(np.percentile(a, 50)), 3),
            "p95": round(float(np.percentile(a, 95)), 3), "max": round(float(a.max()), 3),
            "n": len(ms)}


def _robot_out(r: dict[str, Any], lifelong: bool) -> dict[str, Any]:
    out = {k: (_num(v) if isinstance(v, float) else v) for k, v in r.items()}
    if not lifelong:
        out.pop("tasks_done")
    return out


def to_json(summary: dict[str, Any]) -> str:
    return json.dumps(summary, indent=2, sort_keys=False) + "\n"



__all__ = ["FIGURES", "MAX_TASK_ROWS", "WALL_CLOCK", "SummarySink", "figure", "latency_figures",
           "throughput_per_h", "to_json"]
