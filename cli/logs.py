"""Run logs: ``replay`` in the dashboard and ``inspect`` as text or JSON."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from .common import _fail, _print_table, app, stop_signals


@app.command()
def replay(
    log: Annotated[Path, typer.Argument(help="A run log (.mcap).")],
    speed: Annotated[float, typer.Option(help="Playback speed (simulated s per s).")] = 1.0,
    paused: Annotated[bool, typer.Option(help="Start paused.")] = False,
    start: Annotated[float, typer.Option(
        metavar="SECONDS", help="Start at this simulated time (>= 0).")] = 0.0,
) -> None:
    """Replay a run log in the dashboard (seek with the arrow keys, g to go to a time)."""
    from cameta_des.dashboard import LogSource, make_dashboard

    if not (math.isfinite(speed) and speed > 0):
        _fail(f"--speed: expected a number of simulated seconds per second > 0, got {speed:g}")
    if not (math.isfinite(start) and start >= 0):
        _fail(f"--start: expected a simulated time in seconds >= 0, got {start:g}")
    source = LogSource(log)
    for problem in source.problems:
        typer.echo(f"cameta-des: warning: {problem}", err=True)
    if start > source.end_time():
        _fail(f"--start {start:g}: the log ends at t={source.end_time():g} s")
    if not (sys.stdout.isatty() and sys.stdin.isatty()):
        _fail("replay needs a terminal (use `cameta-des inspect` for a text report)")
    import asyncio

    app = make_dashboard(source, speed=speed, paused=paused, start_s=start)
    stopped: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:  # the terminal is given back first
        stopped.append(signum)
        with contextlib.suppress(RuntimeError):
            asyncio.get_event_loop().call_soon_threadsafe(app.exit)

    old = {s: signal.signal(s, on_signal) for s in stop_signals() if s != signal.SIGINT}
    try:
        app.run()
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    if stopped:
        raise typer.Exit(128 + stopped[0])


@app.command()
def inspect(
    log: Annotated[Path, typer.Argument(help="A run log (.mcap).")],
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    records: Annotated[bool, typer.Option(
        "--records", help="Print the log's records instead, one a line, in the order the "
                          "engine emitted them.")] = False,
    kind: Annotated[list[str] | None, typer.Option(
        metavar="KIND", help="With --records: only this record kind (repeatable), e.g. "
                             "arrive, dispatch, deadlock.")] = None,
    jsonl: Annotated[bool, typer.Option(
        "--jsonl", help="The records as JSON lines (implies --records).")] = False,
) -> None:
    """What a log holds (scenario, seed, planner, channels, summary), or its records."""
    from cameta_des.inspect import describe

    if records or jsonl or kind:
        _print_records(log, kind or [], jsonl or json_out)  # (--records --json: JSON lines)
        return
    info = describe(log)
    if json_out:
        sys.stdout.write(json.dumps(info, indent=2) + "\n")
    else:
        _print_inspect(info)
    for problem in info["problems"]:
        typer.echo(f"cameta-des: warning: {problem}", err=True)


def _print_records(log: Path, kinds: list[str], jsonl: bool) -> None:
    from cameta_des.inspect import record_lines

    lines, problems = record_lines(log, kinds, jsonl)
    if jsonl and (sys.stdout.encoding or "").lower().replace("-", "") != "utf8":
        lines = (json.dumps(json.loads(line)) for line in lines)  # (JSON's own escapes)
    write = sys.stdout.write
    try:
        for line in lines:
            write(line + "\n")
    except BrokenPipeError:  # piped into head: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return
    for problem in problems:
        typer.echo(f"cameta-des: warning: {problem}", err=True)


def _print_inspect(info: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    head = {k: info[k] for k in ("file", "size_mb", "complete", "scenario", "seed", "planner",
                                 "version", "started_utc", "start_s", "end_s")}
    _print_table("log", head)
    table = Table(title="channels")
    for col in ("topic", "schema", "messages", "records"):
        table.add_column(col, justify="right" if col in ("messages", "records") else "left")
    for ch in info["channels"]:
        table.add_row(ch["topic"], ch["schema"], str(ch["messages"]),
                      "" if ch["records"] is None else str(ch["records"]))
    console.print(table)
    if info["attachments"]:
        _print_table("attachments", {a["name"]: f"{a['size']} bytes, {a['media_type']}"
                                     for a in info["attachments"]})
    if info["summary"] is not None:
        _print_table("summary", info["summary"])
    elif info["writing"]:
        console.print(f"[yellow]no summary yet: a run is still writing this log (records up to "
                      f"t={info['end_s']} s so far)[/]")
    elif info["foreign"]:
        console.print("[yellow]a foreign MCAP file: no cameta-des run in it[/]")
    elif info["headerless"]:
        console.print("[yellow]nothing to read: the file was cut off inside its header[/]")
    else:
        console.print("[yellow]no summary: the run did not finish, or the file was cut "
                      f"short (records up to t={info['end_s']} s were recovered)[/]")


@app.command()
def why(
    log: Annotated[Path, typer.Argument(help="A run log (.mcap).")],
    robot: Annotated[list[int] | None, typer.Option(
        help="The robot whose delays to explain.")] = None,
    late: Annotated[bool, typer.Option(
        "--late", help="Every late robot, latest first, with its main causes.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Why a robot was late: its waits, who held what it asked for, and the chains behind
    them down to their root causes (from the log alone)."""
    from cameta_des.explain import fold, late_report, robot_report

    if (not robot) == (not late):
        _fail("why: give --robot N or --late (one of them)")
    if robot and len(robot) > 1:
        _fail(f"--robot: given {len(robot)} times ({', '.join(map(str, robot))}); give one "
              "robot (or --late for every late one)")
    sink, problems = fold(log)
    report = late_report(sink) if late else robot_report(sink, robot[0] if robot else 0)
    if json_out:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
    elif late:
        _print_late(report)
    else:
        _print_why(report)
    for problem in problems:
        typer.echo(f"cameta-des: warning: {problem}", err=True)


SHOWN = 15  # delays (the longest) and late robots a text report shows; --json has all


def _print_why(rep: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    if "tasks_done" in rep:  # lifelong: its tasks, and how late the late ones were in all
        arrival, deadline = f"{rep['tasks_done']} tasks done, {rep['late_tasks']} late", ""
        late = f" ({rep['lateness_s']:g} s past their deadlines)" if rep["lateness_s"] else ""
    else:
        arrival = (f"not arrived (the run ended: {rep['run_ended']})"
                   if rep["arrival_s"] is None else f"arrived {rep['arrival_s']:g} s")
        deadline = "" if rep["deadline_s"] is None else f", deadline {rep['deadline_s']:g} s"
        late = f", {rep['lateness_s']:g} s late" if rep["lateness_s"] else ""
    console.print(f"[bold]robot {rep['robot']}[/]: {arrival}{deadline}{late}; waited "
                  f"{rep['wait_s']:g} s, forced waits {rep['forced_s']:g} s")
    if rep.get("moving_extra_s"):
        console.print(f"moved {rep['moving_extra_s']:,g} s beyond its first route's "
                      f"{rep['naive_s']:,g} s (detours, reroutes, back and forth)")
    table = Table(title="root causes (seconds of its delays that end there)")
    for col in ("robot", "how", "seconds"):
        table.add_column(col, justify="right" if col != "how" else "left")
    for c in rep["root_causes"]:
        table.add_row(str(c["robot"]), c["how"], f"{c['seconds']:,.1f}")
    console.print(table)
    longest = sorted(rep["delays"], key=lambda d: -d["seconds"])[:SHOWN]
    table = Table(title=f"its longest delays ({len(longest)} of {len(rep['delays'])}; "
                        "--json for all)")
    for col in ("t", "node", "seconds", "cause", "holders", "roots"):
        table.add_column(col, justify="right" if col in ("t", "node", "seconds") else "left")
    for d in sorted(longest, key=lambda d: d["t"]):
        table.add_row(f"{d['t']:.1f}", str(d["node"]), f"{d['seconds']:.1f}", d["cause"],
                      ", ".join(map(str, d["holders"])) or "-",
                      ", ".join(f"{c['robot']} {c['how']}" for c in d["roots"][:3]))
    console.print(table)


def _print_late(rep: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    rows = rep["late"]
    table = Table(title=f"late robots: {len(rows)} of {rep['robots']} (latest first"
                        + (f"; {SHOWN} shown, --json for all)" if len(rows) > SHOWN else ")"))
    moving = any("moving_extra_s" in r for r in rows)  # (one-shot runs)
    for col in ("robot", "late s", "waited s", "forced s", *(("detours s",) if moving else ()),
                "main causes"):
        table.add_column(col, justify="left" if col == "main causes" else "right")
    for r in rows[:SHOWN]:
        table.add_row(str(r["robot"]), f"{r['lateness_s']:,.1f}", f"{r['wait_s']:,.1f}",
                      f"{r['forced_s']:,.1f}",
                      *((f"{r.get('moving_extra_s', 0.0):,.1f}",) if moving else ()),
                      ", ".join(f"{c['robot']} {c['how']} {c['seconds']:.0f} s"
                                for c in r["main_causes"]))
    Console().print(table)
