"""A run branched from a logged instant: ``cameta-des run --from LOG --at T``.

The world at ``T`` is rebuilt from the log: the logged scenario is run again to ``T`` with
the same seed (every robot's forced waits are drawn from its own seeded stream, the same
draws), its planner's choices taken from the log's decision records instead of being made
again (a ``cameta`` run's candidates are rebuilt and checked against the logged ones; its
model is not asked). Every record up to ``T`` is checked against the log's: a log the engine
does not rebuild (another version, an edited file) is refused. From ``T`` on the changes
given apply (the planner, the noise's probability, the end time, floor nodes closed, the
fleet's size) and the run goes on; with none it goes on exactly as the logged run did. The
summary says where the run branched and compares the two from ``T`` on.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from collections import deque
from collections.abc import Generator, Sequence
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

import yaml

from . import records as R
from .engine.closures import node_at
from .engine.ports import FleetView, Planner, RobotView, Trip
from .errors import UserError
from .floor import load_grid, make_tiles
from .inspect import not_a_run
from .logreader import LogReader
from .planner.agent import CandidatePlanner, crowd_weight, rule_of
from .planner.statedb import StateDB
from .route import Route
from .routing import Avoid
from .runner import Prepared, scenario_planner
from .scenario import MAPF_PLANNERS, Scenario, scenario_from_dict
from .summary import _num
from .types import CellIndex

# what a branch may change (changes: those from T on)
CHANGEABLE = ("planner", "noise.forced_wait_prob", "run.until_s", "changes")


class Branch:
    """A log, the instant to branch at, and the scenario from then on."""

    def __init__(self, log: Path, at_s: float, overrides: Sequence[str],
                 close: Sequence[tuple[int, int]] = (), robots: int | None = None) -> None:
        with LogReader(log) as reader:
            run = reader.metadata.get("run")
            if run is None or "scenario_yaml" not in run:
                raise UserError(f"--from {log}: {not_a_run(reader)}")
            self.records = list(reader.singles())
            problems = list(reader.problems)
            attachments = {a.name: a.data for a in reader.attachments}
        if problems or not self.records or not isinstance(self.records[-1], R.RunEnd):
            why = problems[0] if problems else "its run did not finish"
            raise UserError(f"--from {log}: a log to branch from must be whole ({why})")
        end = self.records[-1].t
        if not (math.isfinite(at_s) and 0 <= at_s < end):
            raise UserError(f"--at: expected a time within the logged run, from 0 to before "
                            f"{end:g} s (its end), got {at_s:g}")
        self.log, self.at_s = log, at_s
        data = yaml.safe_load(run["scenario_yaml"])
        self._tmp = _map_from_log(data, attachments)
        self.original = scenario_from_dict(data, source=log.with_suffix(".yaml"))
        branched = data
        if close or robots is not None:  # at T: one more change, in time order
            change: dict[str, Any] = {"at_s": at_s}
            if close:
                change["close"] = [list(c) for c in close]
            if robots is not None:
                change["robots"] = robots
            changes = [*(data.get("changes") or []), change]
            branched = {**data, "changes": sorted(changes, key=lambda c: c.get("at_s", 0))}
        self.scenario = scenario_from_dict(branched, source=log.with_suffix(".yaml"),
                                           overrides=overrides)
        self.changed = _changed(self.original, self.scenario)
        for kind in {self.original.planner.kind, self.scenario.planner.kind} & set(
                MAPF_PLANNERS):
            raise UserError(f"--from {log}: a {kind} run is one joint plan made at the start; "
                            "a branch goes on with a planner of routes (astar, congestion, "
                            "cameta, oracle)")
        if self.scenario.run.until_s <= at_s:
            raise UserError(f"--until: expected a time after --at {at_s:g}, got "
                            f"{self.scenario.run.until_s:g}")
        if close:  # (a cell of no floor node is said of the flag)
            grid = load_grid(self.scenario.map, self.scenario.seed)
            tiles = make_tiles(self.scenario, grid)
            for x, y in close:
                node_at(grid, tiles, (x, y), f"--close {x},{y}")
        before = [c for c in self.original.changes if c.at_s < at_s]
        if [c for c in self.scenario.changes if c.at_s < at_s] != before:
            raise UserError(f"changes: a branch keeps the logged run's changes before --at "
                            f"{at_s:g} s and adds changes from then on")
        # the world is the logged one, run to the branch's end time, with its changes from T
        self.base = self.original.model_copy(update={"run": self.scenario.run,
                                                     "changes": self.scenario.changes})
        self.check = Check(self.records, at_s)
        self.since = FromT(at_s)

    def planner(self, prep: Prepared) -> LoggedPlanner:
        """The logged run's choices up to ``T``, then the branch's planner."""
        after = scenario_planner(self.scenario, prep)
        logged = scenario_planner(self.original, prep) \
            if self.original.planner.kind in ("astar", "congestion") else None
        cfg = self.original.planner
        return LoggedPlanner(self.records, self.at_s, after, logged,
                             CandidatePlanner(cfg.candidates, cfg.detour_penalty,
                                              rule_of(cfg), crowd_weight(cfg)),
                             _eta_model(self.records))

    def at_branch(self, world: Any) -> Generator[Any, Any, None]:
        """A process of the world: at ``T``, the rebuilt run checked against the log, then
        the noise changed."""
        yield world.env.timeout(self.at_s)
        world.stream.flush()  # (the moves before T, checked too)
        if self.check.differs() is not None:
            world.stop("stopped")
            return
        p = self.scenario.noise.forced_wait_prob
        if p != self.original.noise.forced_wait_prob:
            world.forced_p = p
            for robot in world.robots:
                robot.forced.reprobe(p)

    def finish(self, summary: dict[str, Any]) -> dict[str, Any]:
        """The branch's summary: its planner, where it branched, the two compared from ``T``
        on (``T`` itself counts, being later than the check)."""
        differs = self.check.differs()
        if differs is not None:
            raise UserError(f"--from {self.log}: the engine does not rebuild this log "
                            f"(written by another version, or edited): {differs}")
        original = FromT(self.at_s)
        for rec in self.records:
            original.emit(rec)
        kind = self.scenario.planner.kind
        out = {**summary, "planner": kind}
        out["branch"] = {
            "from": str(self.log), "at_s": self.at_s, "changed": self.changed,
            "logged": original.figures(), "branch": self.since.figures()}
        return out

    def close(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()


class LoggedPlanner:
    """Up to ``T``, the logged run's choices: an ``astar`` or ``congestion`` run's planner
    (it decides as it did), a ``cameta`` or ``oracle`` run's logged choice among its
    candidates, rebuilt and checked; from ``T``, the branch's planner."""

    def __init__(self, records: list[R.Record], at_s: float, after: Planner,
                 logged: Planner | None, candidates: CandidatePlanner, eta_model: str) -> None:
        self.at_s, self.after, self.logged, self.cand = at_s, after, logged, candidates
        self.kind = after.kind
        self.eta_model = eta_model  # (the logged run's: its run_start record says it)
        self._decisions: dict[int, deque[tuple[R.Decision, R.EtaPrediction | None]]] = {}
        for i, rec in enumerate(records):
            if isinstance(rec, R.Decision) and rec.t < at_s:
                nxt = records[i + 1] if i + 1 < len(records) else None
                pred = nxt if isinstance(nxt, R.EtaPrediction) and nxt.robot == rec.robot \
                    else None
                self._decisions.setdefault(rec.robot, deque()).append((rec, pred))

    def ahead(self, world: FleetView, trips: Sequence[Trip]) -> AbstractContextManager[object]:
        if self.at_s <= 0:
            return self.after.ahead(world, trips)
        return nullcontext() if self.logged is None else self.logged.ahead(world, trips)

    def route(self, world: FleetView, robot: RobotView, start: CellIndex, goal: CellIndex,
              deadline: float, after_s: float, shortest: Route | None = None,
              avoid: Avoid | None = None) -> Route:
        if world.now() >= self.at_s:
            return self.after.route(world, robot, start, goal, deadline, after_s, shortest,
                                    avoid)
        if self.logged is not None:
            return self.logged.route(world, robot, start, goal, deadline, after_s, shortest,
                                     avoid)
        kept = self._decisions.get(robot.id)
        if not kept:
            raise UserError(f"the log has no decision for robot {robot.id} at "
                            f"t={world.now():g} s: it does not rebuild")
        dec, pred = kept.popleft()
        snap = StateDB(world).snapshot(exclude=robot.id)
        routes, _ = self.cand.weighed(world, snap, start, goal, shortest, avoid)
        if tuple(r.nodes for r in routes) != dec.routes:
            raise UserError(f"robot {robot.id}'s candidates at t={world.now():g} s are not "
                            "the logged ones: the log does not rebuild")
        world.emit(dec)
        if pred is not None and world.wants(R.EtaPrediction):
            world.emit(pred)
        return routes[dec.chosen]


class Check:
    """A sink: every record before ``T`` the same as the log's, in order (a decision's
    wall-clock latency aside), a batch's row by row."""

    kinds: frozenset[type[R.Record]] | None = None

    def __init__(self, records: list[R.Record], at_s: float) -> None:
        self.at_s = at_s
        self.expected = [r for r in records if r.t < at_s]
        self.seen = 0
        self.first: str | None = None

    def emit(self, rec: R.Record) -> None:
        if isinstance(rec, R.Moves):
            for row in rec.records():
                self.emit(row)
            return
        if self.first is not None or self.seen >= len(self.expected) or rec.t >= self.at_s:
            return
        want = self.expected[self.seen]
        if _same(rec, want):
            self.seen += 1
        else:
            self.first = (f"record {self.seen} (t={want.t:g} s): logged {_brief(want)}, "
                          f"rebuilt {_brief(rec)}")

    def differs(self) -> str | None:
        if self.first is None and self.seen < len(self.expected):
            want = self.expected[self.seen]
            return f"record {self.seen} (t={want.t:g} s): logged {_brief(want)}, not rebuilt"
        return self.first

    def close(self) -> None:
        pass


class FromT:
    """A sink: the run's figures from ``T`` on (a fold of the records with ``t >= T``)."""

    kinds: frozenset[type[R.Record]] | None = frozenset(
        {R.RunStart, R.Arrive, R.Conflict, R.Deadlock, R.RunEnd})
    reads_batches = True

    def __init__(self, at_s: float) -> None:
        self.at_s = at_s
        self.lifelong = False
        self.arrivals, self.late, self.conflicts, self.deadlocks = 0, 0, 0, 0
        self.last, self.sum_s, self.end = 0.0, 0.0, at_s

    def emit(self, rec: R.Record) -> None:
        if isinstance(rec, R.RunStart):
            self.lifelong = rec.task_kind == "lifelong"
        if isinstance(rec, R.Moves):  # (its rows from T on)
            self.conflicts += sum(op == R.OP_CONFLICT and t >= self.at_s
                                  for op, t in zip(rec.ops, rec.times, strict=True))
            return
        if rec.t < self.at_s:
            return
        if isinstance(rec, R.Arrive) and rec.leg in ("goal", "drop"):
            self.arrivals += 1
            self.late += rec.late
            self.last = max(self.last, rec.t)
            self.sum_s += rec.t
        elif isinstance(rec, R.Conflict):
            self.conflicts += 1
        elif isinstance(rec, R.Deadlock):
            self.deadlocks += rec.counted
        elif isinstance(rec, R.RunEnd):
            self.end = rec.t

    def figures(self) -> dict[str, Any]:
        done = "tasks_done" if self.lifelong else "arrived"
        out: dict[str, Any] = {done: self.arrivals, "late": self.late,
                               "last_s": _num(self.last) if self.arrivals else None,
                               "end_s": _num(self.end), "conflicts": self.conflicts,
                               "deadlocks": self.deadlocks}
        if self.lifelong:
            span = self.end - self.at_s
            out["throughput_per_h"] = _num(self.arrivals * 3600.0 / span, 3) if span > 0 \
                else None
        else:
            out["sum_of_costs_s"] = _num(self.sum_s)
        return out

    def close(self) -> None:
        pass


def _same(a: R.Record, b: R.Record) -> bool:
    if isinstance(a, R.Decision) and isinstance(b, R.Decision):
        return dataclasses.replace(a, latency_ms=0.0) == dataclasses.replace(b, latency_ms=0.0)
    return a == b


def _brief(rec: R.Record) -> str:
    return repr(rec)[:160]


def _eta_model(records: list[R.Record]) -> str:
    start = records[0]
    return start.eta_model if isinstance(start, R.RunStart) else ""


def _changed(original: Scenario, branch: Scenario) -> list[str]:
    """The keys the branch changes (``key: old -> new``); any but :data:`CHANGEABLE` refused:
    the world at ``T`` is the logged one."""
    out = []
    for key, old, new in _diff(original.model_dump(mode="json", exclude_none=True),
                               branch.model_dump(mode="json", exclude_none=True)):
        if not any(key == c or key.startswith(c + ".") for c in CHANGEABLE):
            raise UserError(f"{key}: a branch keeps the logged run's {key} ({old!r}); it "
                            f"may change {', '.join(CHANGEABLE)} (found {new!r})")
        out.append(f"{key}: {old} -> {new}")
    return out


def _diff(a: Any, b: Any, at: str = "") -> list[tuple[str, Any, Any]]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b))
                for d in _diff(a.get(k), b.get(k), f"{at}.{k}" if at else k)]
    return [] if a == b else [(at, a, b)]


def _map_from_log(data: dict[str, Any], attachments: dict[str, bytes]
                  ) -> tempfile.TemporaryDirectory[str] | None:
    """The logged map where its file is gone or has changed since: the log's own copy, in a
    folder kept for the run (``data`` is pointed at it)."""
    cfg = data.get("map") or {}
    key = "file" if cfg.get("file") else "image" if cfg.get("image") else None
    if key is None:
        return None
    name = Path(cfg[key]).name
    kept = attachments.get(name)
    if Path(cfg[key]).is_file() and (kept is None or Path(cfg[key]).read_bytes() == kept):
        return None
    if kept is None:
        raise UserError(f"map.{key}: the logged run's map {cfg[key]} is gone and the log "
                        "holds no copy")
    tmp = tempfile.TemporaryDirectory(prefix="cameta-des-branch-")
    path = Path(tmp.name) / name
    path.write_bytes(kept)
    cfg[key] = str(path)
    return tmp


__all__ = ["CHANGEABLE", "Branch", "FromT", "LoggedPlanner"]
