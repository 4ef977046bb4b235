"""Experiments at scale: ``sweep`` (a grid of runs, resumable) and its ``report``."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from cameta_des.paths import reached

from .common import _fail, _stderr_console, app, stop_signals


@app.command()
def sweep(
    spec: Annotated[Path, typer.Argument(help="A sweep spec (YAML with a base:), or a scenario.")],
    grid: Annotated[list[str] | None, typer.Option(
        metavar="KEY.PATH=V1,V2,...", help="One more grid axis (repeatable).")] = None,
    seeds: Annotated[int | None, typer.Option(help="Seeds per grid cell.")] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="KEY.PATH=VALUE", help="Override a scenario key in every run "
                                               "(repeatable).")] = None,
    out: Annotated[Path | None, typer.Option(help="Results folder (default: results/<name>).")
                   ] = None,
    executor: Annotated[Literal["local", "ray"], typer.Option(
        help="Where the runs go: local processes or a Ray cluster.")] = "local",
    address: Annotated[str | None, typer.Option(
        help="Ray: an existing cluster's address ('auto': this machine's).")] = None,
    jobs: Annotated[int | None, typer.Option(help="Runs at once (default: cores).")] = None,
    retry_failed: Annotated[bool, typer.Option(help="Run failed runs again.")] = False,
    report: Annotated[bool, typer.Option(help="Write the report when done.")] = True,
) -> None:
    """Run a grid of scenario overrides x seeds; rerun to go on where it stopped."""
    from cameta_des.outputs import file_name
    from cameta_des.sweep import is_sweep_file, load_sweep, run_sweep, sweep_of_scenario

    if address is not None and executor != "ray":
        _fail("--address goes with --executor ray")
    load = load_sweep if is_sweep_file(spec) else sweep_of_scenario
    swp = load(spec, grid or [], seeds, set_ or [])
    folder = reached(out) if out is not None else Path("results") / file_name(swp.name)
    bar = _SweepProgress(swp.name)
    got: list[int] = []

    def stop(signum: int, frame: Any) -> None:  # all as SIGINT; the exit code says which
        got.append(signum)
        raise KeyboardInterrupt

    for sig in stop_signals():
        signal.signal(sig, stop)

    ran: list[Any] = []  # the sweep's outcome, once every run is made
    reporting: list[bool] = []

    def done(outcome: Any) -> None:  # (still holding the folder: the report is the sweep's)
        bar.stop()
        ran.append(outcome)
        if report:  # (from before the line that says the runs are done: a signal after it
            reporting.append(True)  # is one in the report)
        typer.echo(f"{folder}: {outcome.total} runs ({outcome.skipped} already there, "
                   f"{outcome.ran} run now, {outcome.failed} failed)", err=True)
        if report:
            _report(folder, None, None, plots=True)
            reporting.clear()

    try:
        outcome = run_sweep(swp, folder, executor=executor, jobs=jobs, address=address,
                            retry_failed=retry_failed, on_start=bar.start, on_row=bar.row,
                            then=done)
    except KeyboardInterrupt:
        bar.stop()
        if ran:
            failed = f" ({ran[0].failed} of them failed)" if ran[0].failed else ""
            during = " while writing the report" if reporting else ""
            typer.echo(f"cameta-des: interrupted{during}; every run is in {folder}{failed}; "
                       f"`cameta-des report {folder}` writes the report", err=True)
        else:
            typer.echo(f"cameta-des: interrupted; the finished runs are in {folder}; the same "
                       "command goes on from there", err=True)
        raise typer.Exit(128 + (got[0] if got else signal.SIGINT)) from None
    if outcome.failed:  # (a script must not take a table of errors for results)
        _fail(f"{outcome.failed} of the {outcome.ran} runs made now failed; their errors are "
              f"in {folder / 'results.csv'} (--retry-failed runs them again)")


class _SweepProgress:
    def __init__(self, name: str) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.name = name
        self.failed = 0
        self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                            MofNCompleteColumn(), TextColumn("{task.fields[failed]} failed"),
                            TimeElapsedColumn(), TimeRemainingColumn(), transient=False,
                            console=_stderr_console())
        self.task: Any = None

    def start(self, todo: int, total: int) -> None:
        self.bar.start()
        self.task = self.bar.add_task(self.name, total=todo, failed=0)

    def row(self, row: dict[str, str]) -> None:
        if row["status"] != "ok":
            self.failed += 1
            self.bar.console.print(f"[yellow]run {row['run_id']} failed:[/] {row['error']}")
        self.bar.update(self.task, advance=1, failed=self.failed)

    def stop(self) -> None:
        self.bar.stop()


@app.command("report")
def report_(
    folder: Annotated[Path, typer.Argument(help="A sweep's results folder.")],
    x: Annotated[str | None, typer.Option(
        help="Grid axis along the plots' x axis (default: the noise, else the first).")] = None,
    lines: Annotated[str | None, typer.Option(
        help="Grid axis drawn as one line each (default: the planner, else the second).")
                     ] = None,
    plots: Annotated[bool, typer.Option(help="Write the PNG plots.")] = True,
) -> None:
    """Tables and plots again from a sweep's stored results."""
    _report(folder, x, lines, plots)


def _report(folder: Path, x: str | None, lines: str | None, plots: bool) -> None:
    from rich.console import Console

    from cameta_des.sweep.report import build_report

    rep = build_report(folder, x, lines, plots=plots)
    console = Console()
    for renderable in rep.terminal():
        console.print(renderable)
    typer.echo(f"report: {rep.markdown_path}", err=True)
