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

from .common import _HUP, _fail, _print_table, app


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

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, *_HUP)}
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
        _print_records(log, kind or [], jsonl)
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
    elif info["foreign"]:
        console.print("[yellow]a foreign MCAP file: no cameta-des run in it[/]")
    else:
        console.print("[yellow]no summary: the run did not finish (records up to "
                      f"t={info['end_s']} s were recovered)[/]")
