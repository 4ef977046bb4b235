"""``cameta-des why``: a robot's delays from a run log, each followed to its root causes, and
the late robots ranked with their main causes (JSON-ready dicts)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from . import records as R
from .delays import roots
from .errors import UserError
from .inspect import CUT, not_a_run
from .logformat import PROFILE
from .logreader import LogReader
from .outputs import being_written
from .summary import SummarySink, _num

TOP_CAUSES = 5  # root causes a robot's report lists, most seconds first
MIN_DETOUR_S = 1.0  # moving beyond the first route that counts as a cause of lateness


def fold(path: Path) -> tuple[SummarySink, list[str]]:
    """The log's records folded into a summary's sink that keeps every delay, and the
    problems met reading it."""
    sink = SummarySink(detail=True)
    kinds = sink.kinds
    last = 0.0
    with LogReader(path) as log:
        if "run" not in log.metadata:
            raise UserError(f"{path}: {not_a_run(log)}")
        for rec in log.singles():
            last = rec.t
            if kinds is None or type(rec) in kinds:
                sink.emit(rec)
        problems = list(log.problems)
        if being_written(path):  # (its end is not written yet: nothing is wrong with it)
            problems = [f"a run is still writing this log: the delays up to t={last:g} s"]
        elif log.lost:
            problems.append(f"{log.lost} records were lost (a damaged log): delays may be "
                            "missing")
    if sink.start is None:
        damaged = next((p for p in problems if p.startswith("damaged chunk")), None)
        if damaged is not None:  # (the records it begins with were in it)
            raise UserError(f"{path}: its first records, which say what ran, are lost "
                            f"({damaged}): the delays cannot be told")
        raise UserError(f"{path}: {CUT}" if log.profile == PROFILE
                        else f"{path}: the log holds no run_start record")
    if sink.end is None:  # (cut off, or still written: lateness as of its last record)
        sink.end = R.RunEnd(last, "unfinished", 0, 0)
    return sink, problems


def robot_report(sink: SummarySink, robot: int) -> dict[str, Any]:
    """Robot ``robot``'s delays in time order, each with its holders, cause and roots; its
    root causes added up; its arrival against its deadline."""
    start = sink.start
    assert start is not None
    if not 0 <= robot < sink.total:
        raise UserError(f"--robot {robot}: expected a robot of this run, 0 to "
                        f"{sink.total - 1}, found {robot}")
    delays = sink.delays
    mine = delays.delays.get(robot, [])
    out_delays: list[dict[str, Any]] = []
    total: dict[tuple[int, str], float] = {}
    for d in mine:
        got = roots(delays, robot, d)
        for key, s in got.items():
            total[key] = total.get(key, 0.0) + s
        out_delays.append({"t": _num(d.t), "node": d.node, "seconds": _num(d.seconds),
                           "holders": list(d.holders), "cause": d.cause,
                           "roots": _causes(got)})
    r = sink._robot(robot)
    wait_s = sum(d.seconds for d in mine if d.cause != "forced")
    forced_s = delays.forced_s.get(robot, 0.0)
    lifelong = start.task_kind == "lifelong"
    tasks = [t for t in sink.tasks.values() if t["robot"] == robot and t["done_s"] is not None]
    one_shot = {"arrival_s": _num(r["arrival_s"]) if r["arrival_s"] is not None else None,
                "deadline_s": _num(r["deadline_s"]) if r["deadline_s"] is not None else None,
                **_moving(sink, robot, wait_s + forced_s)}
    return {
        "robot": robot,
        "wait_s": _num(wait_s),
        "forced_s": _num(forced_s),
        **({"tasks_done": len(tasks), "late_tasks": sum(1 for t in tasks if t["late"])}
           if lifelong else one_shot),
        "lateness_s": _num(_lateness(sink, robot)),
        "delayed_by": [{"robot": h, "wait_s": _num(s)} for h, s in delays.delayers(robot)],
        "root_causes": _causes(total)[:TOP_CAUSES],
        "delays": out_delays,
    }


def _moving(sink: SummarySink, robot: int, delayed_s: float) -> dict[str, Any]:
    """A one-shot robot's time beside its delays (``delayed_s``: its waits and forced
    waits): dispatched at the start, it spent its first route's naive time, its delays, and
    the rest moving beyond that route (detours, reroutes, back and forth); not arrived, how
    the run ended."""
    start, end = sink.start, sink.end
    assert start is not None
    r = sink._robot(robot)
    gone = r.get("withdrawn_s")  # (taken off the floor: its time ends there)
    until = r["arrival_s"] if r["arrival_s"] is not None else gone if gone is not None else (
        end.t if end else start.t)
    extra = until - r.get("joined_s", start.t) - r["naive_eta_s"] - delayed_s
    ended = "withdrawn" if gone is not None else end.reason if end else "unfinished"
    return {"naive_s": _num(r["naive_eta_s"]), "moving_extra_s": _num(max(0.0, extra)),
            **({"run_ended": ended} if r["arrival_s"] is None else {})}


def late_report(sink: SummarySink) -> dict[str, Any]:
    """The late robots, latest first: how late, what they waited, their main root causes."""
    start = sink.start
    assert start is not None
    rows = []
    for rid in range(sink.total):
        late = _lateness(sink, rid)
        if late > 0:
            rep = robot_report(sink, rid)
            causes = rep["root_causes"]
            if rep.get("moving_extra_s", 0.0) >= MIN_DETOUR_S:  # (its own moving, no wait)
                causes = sorted([*causes, {"robot": rid, "how": "detours",
                                           "seconds": rep["moving_extra_s"]}],
                                key=lambda c: -c["seconds"])
            rows.append({k: rep[k] for k in ("robot", "lateness_s", "arrival_s", "deadline_s",
                                              "run_ended", "tasks_done", "late_tasks",
                                              "wait_s", "forced_s", "moving_extra_s")
                         if k in rep} | {"main_causes": causes[:3]})
    rows.sort(key=lambda r: (-r["lateness_s"], r["robot"]))
    return {"robots": sink.total, "late": rows}


def _lateness(sink: SummarySink, robot: int) -> float:
    """Seconds past its deadline: one-shot, its arrival's (or, not arrived, the run's end's);
    lifelong, its late drops' added up."""
    start, end = sink.start, sink.end
    assert start is not None
    end_t = end.t if end is not None else 0.0
    if start.task_kind == "lifelong":
        return sum(t["done_s"] - t["deadline_s"] for t in sink.tasks.values()
                   if t["robot"] == robot and t["late"] and t["done_s"] is not None)
    r = sink._robot(robot)
    deadline = r["deadline_s"]
    if deadline is None or not math.isfinite(deadline):
        return 0.0
    at = r["arrival_s"] if r["arrival_s"] is not None else r.get("withdrawn_s", end_t)
    return max(0.0, at - deadline) if at > deadline + 1e-9 else 0.0


def _causes(got: dict[tuple[int, str], float]) -> list[dict[str, Any]]:
    return [{"robot": rid, "how": how, "seconds": _num(s)}
            for (rid, how), s in sorted(got.items(), key=lambda kv: (-kv[1], kv[0]))]


__all__ = ["fold", "late_report", "robot_report"]
