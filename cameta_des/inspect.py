"""``cameta-des inspect``: what a run log holds, as one JSON-ready dict; its records, one a
line."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import orjson
from mcap.records import Message

from . import records as R
from .errors import UserError, did_you_mean
from .logformat import MOVES_TOPIC, PROFILE
from .logreader import LogReader
from .outputs import being_written

SUMMARY_FIGURES = (
    "end_reason", "robots_total", "arrived", "tasks_done", "makespan_s", "sum_of_costs_s",
    "deadline_misses", "on_time_rate", "throughput_per_h", "conflicts", "deadlocks",
    "gridlock", "transitions", "events",
)


def describe(path: Path) -> dict[str, Any]:
    """Scenario, seed, planner, time span, channels (messages, records), attachments, the
    summary figures, and the problems met reading it (a truncated or damaged file)."""
    with LogReader(path) as log:
        run = log.metadata.get("run", {})
        records: Counter[str] = Counter()
        last_t = 0.0
        last_seq = -1  # records are numbered 0, 1, ... in the order emitted: a gap was lost
        for ref in log.chunks:  # count records per batch topic (their "seq" columns)
            for rec in log.chunk_records(ref):
                if isinstance(rec, Message):
                    ch = log.channels.get(rec.channel_id)
                    if ch is not None and ch.topic.startswith("/cameta/"):
                        try:
                            batch = json.loads(rec.data)
                            if ch.topic == MOVES_TOPIC:  # batches: first rows and rows
                                records[ch.topic] += sum(batch["rows"])
                                last_seq = max([last_seq, *(s + n - 1 for s, n in zip(
                                    batch["seq"], batch["rows"], strict=True))])
                                times = batch["times"]
                            else:
                                records[ch.topic] += len(batch["seq"])
                                last_seq = max(last_seq, max(batch["seq"], default=-1))
                                times = batch["t"]
                            if times:
                                last_t = max(last_t, max(times))
                        except (ValueError, KeyError, TypeError):
                            log.problems.append(f"bad message on {ch.topic} skipped")
        counts = log.channel_counts()
        schemas = {ch.topic: log.schemas[ch.schema_id].name if ch.schema_id in log.schemas
                   else "" for ch in log.channels.values()}
        summary = log.summary
        start, _ = log.time_range()
        total = log.recorded
        lost = (last_seq + 1 if total is None else max(total, last_seq + 1)) \
            - sum(records.values())
        if lost > 0:
            log.problems.append(_lost(lost, total))
        writing = not log.complete and being_written(path)
        if writing:  # (its end is not written yet: nothing is wrong with it)
            log.problems[:] = [WRITING]
        elif "run" not in log.metadata and "run" not in log.damaged:  # (said already)
            log.problems.append(not_a_run(log))
        return {
            "file": str(path),
            "size_mb": round(log.size / 1e6, 3),
            "complete": log.complete,
            "scenario": run.get("scenario"),
            "seed": int(run["seed"]) if str(run.get("seed", "")).isdigit() else None,
            "planner": run.get("planner"),
            "version": run.get("version"),
            "started_utc": run.get("started_utc"),
            "log_time_epoch": run.get("log_time_epoch"),
            "start_s": round(start, 6),
            "end_s": round(summary["end_s"] if summary and summary.get("end_s") is not None
                           else last_t, 6),
            "channels": [{"topic": t, "schema": schemas.get(t, ""), "messages": n,
                          "records": records.get(t) if t.startswith("/cameta/") else None}
                         for t, n in counts.items()],
            "records": sum(records.values()),
            "records_lost": max(lost, 0),
            "attachments": [{"name": a.name, "media_type": a.media_type, "size": a.size}
                            for a in log.attachments],
            "summary": ({k: summary[k] for k in SUMMARY_FIGURES if k in summary}
                        if summary is not None else None),
            "problems": list(log.problems),
            "headerless": log.profile is None,
            "foreign": ("run" not in log.metadata and log.profile not in (PROFILE, None)
                        and not writing),
            "writing": writing,
        }


def _lost(lost: int, total: int | None) -> str:
    """The problem of ``lost`` records (of ``total``, when the log's end says it)."""
    return f"{lost:,} records lost" + (
        " (their numbers are missing between those read; more may be lost after the last one "
        "read)" if total is None else f" of the {total:,} the run wrote")


FOREIGN = "a foreign MCAP file: no run metadata, not a log written by cameta-des"
WRITING = "a run is still writing this log: what it holds so far is read"
CUT = ("a cameta-des log cut off before its run metadata (the run was stopped as it began, "
       "or the file was truncated)")


def not_a_run(log: LogReader) -> str:
    """What a log without run metadata is: ours with it damaged or cut off early, cut off
    before its header says whose it is, or another program's."""
    if "run" in log.damaged:
        return ("its run metadata is damaged (its checksum does not match): which scenario, "
                "seed and planner made the log is not known")
    if log.profile is None:
        return (f"an MCAP file cut off inside its header ({log.size} bytes): nothing in it can "
                "be read, nor whose log it is")
    return CUT if log.profile == PROFILE else FOREIGN


def record_lines(path: Path, kinds: Sequence[str] = (), jsonl: bool = False
                 ) -> tuple[Iterator[str], list[str]]:
    """The log's records in the order the engine emitted them, one a line: a JSON object each
    with ``jsonl`` (``kind`` first, then the record's fields; non-finite floats ``null``), else
    ``t kind field=value ...``; only those of ``kinds`` when given. The list returned gets the
    problems met reading (a damaged chunk skipped) once the lines have been read.

    Raises:
        UserError: a kind that is not a record kind.
    """
    for k in kinds:
        if k not in R.BY_KIND:
            hint = did_you_mean(k, R.BY_KIND)
            raise UserError(f"record kind {k!r}: expected one of {', '.join(R.BY_KIND)}"
                            + (f"; {hint}" if hint else ""))
    wanted = {R.BY_KIND[k] for k in kinds}
    problems: list[str] = []

    def lines() -> Iterator[str]:
        with LogReader(path) as log:
            try:
                for rec in log.singles():
                    if not wanted or type(rec) in wanted:
                        yield _jsonl(rec) if jsonl else _text(rec)
            finally:
                problems.extend(log.problems)
                if "run" not in log.metadata:
                    problems.append(not_a_run(log))
                if log.lost:
                    problems.append(_lost(log.lost, log.recorded))

    return lines(), problems


def _jsonl(rec: R.Record) -> str:
    return orjson.dumps({"kind": rec.kind, **rec.to_dict()}).decode()


def _text(rec: R.Record) -> str:
    fields = rec.to_dict()
    t = fields.pop("t")
    return f"{t:10.3f}  {rec.kind:<13} " + " ".join(f"{k}={v}" for k, v in fields.items())


__all__ = ["SUMMARY_FIGURES", "describe", "not_a_run", "record_lines"]
