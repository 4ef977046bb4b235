"""``bench``: the standard measurements (the simulator, the log, the dashboard, the ETA
model, the planner)."""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

import typer

from cameta_des.types import PlannerKind

from .common import MAX_MAP_SIDE, MAX_SEED, _fail, _figures, bench_app

Robots = Annotated[int, typer.Option(min=1, max=100_000, help="Fleet size.")]


@contextlib.contextmanager
def _fleet_fits(robots: int, fix: str = "lower --robots or raise --size") -> Iterator[None]:
    """A fleet of ``--robots`` the bench's floor cannot hold is said of the bench's flags
    (the scenario's keys are the bench's own)."""
    from cameta_des.errors import PlacementError

    try:
        yield
    except PlacementError as exc:
        head = str(exc).split("; lower", 1)[0]
        if not head.startswith(f"cannot place {robots} robots"):
            raise
        _fail(f"--robots {robots}: {head}; {fix}")


@bench_app.command("sim")
def bench_sim(
    robots: Robots = 1000,
    size: Annotated[int, typer.Option(min=20, max=MAX_MAP_SIDE,
                                      help="Map side in cells.")] = 100,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED, help="Random seed.")] = 1,
    repeat: Annotated[int, typer.Option(min=1, help="Simulation runs (best is the figure).")] = 5,
    dense: Annotated[bool, typer.Option(
        help="Also the dense scenario (2,000 robots, 128 x 128, tiles of 4).")] = True,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """The simulation core on the standard scenario and a dense one (no logging)."""
    from cameta_des.bench import bench_sim as run_bench

    with _fleet_fits(robots):
        figures = run_bench(robots, size, seed, repeat, dense)
    _figures("bench sim", figures, json_out)


@bench_app.command("log")
def bench_log(
    robots: Robots = 1000,
    size: Annotated[int, typer.Option(min=20, max=MAX_MAP_SIDE,
                                      help="Map side in cells.")] = 100,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED, help="Random seed.")] = 1,
    repeat: Annotated[int, typer.Option(min=1, help="Runs of each (best is reported).")] = 3,
    scenario: Annotated[Path | None, typer.Option(
        help="Also log this scenario and report its log size.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """The cost of logging: the standard scenario with and without its MCAP log."""
    from cameta_des.bench import bench_log as run_bench

    with _fleet_fits(robots):
        figures = run_bench(robots, size, seed, repeat, _example(scenario))
    _figures("bench log", figures, json_out)


@bench_app.command("dashboard")
def bench_dashboard(
    robots: Robots = 1000,
    speed: Annotated[float, typer.Option(help="Playback speed while measuring.")] = 16.0,
    seconds: Annotated[float, typer.Option(help="How long to watch.")] = 5.0,
    scenario: Annotated[Path | None, typer.Option(
        help="Replay this scenario's log for the seek times.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """The dashboard's frame rate on a live 1000-robot run, and replay seek times."""
    from cameta_des.bench import bench_dashboard as run_bench

    for flag, value in (("--speed", speed), ("--seconds", seconds)):
        if not 0.0 < value < math.inf:  # (nan too)
            _fail(f"{flag}: expected a number above 0, got {value}")

    with _fleet_fits(robots, "lower --robots"):
        figures = run_bench(robots, speed=speed, seconds=seconds,
                            scenario_file=_example(scenario))
    _figures("bench dashboard", figures, json_out)


@bench_app.command("eta")
def bench_eta(
    robots: Robots = 1000,
    checkpoint: Annotated[Path | None, typer.Option(help="A model (default: shipped).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """ETA model inference time on a 1000-robot state (one and four candidate routes)."""
    from cameta_des.bench import bench_eta as run_bench

    with _fleet_fits(robots, "lower --robots"):
        figures = run_bench(robots, checkpoint=checkpoint)
    _figures("bench eta", figures, json_out)


@bench_app.command("planner")
def bench_planner(
    scenario: Annotated[list[Path] | None, typer.Option(
        help="One-shot scenarios to plan (default: the example warehouse-500 and -1000).")] = None,
    planner: Annotated[PlannerKind, typer.Option(help="planner.kind to measure.")] = "cameta",
    checkpoint: Annotated[Path | None, typer.Option(help="A model (default: shipped).")] = None,
    repeat: Annotated[int, typer.Option(min=1, help="Plans of each fleet (the median is the "
                                        "figure; every run is listed).")] = 3,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Planning time at the start of one-shot runs: every robot dispatched by the planner."""
    from rich.console import Console
    from rich.progress import Progress

    from cameta_des.bench import bench_planner as run_bench

    files = scenario or [p for p in (Path("scenarios/warehouse-500.yaml"),
                                     Path("scenarios/warehouse-1000.yaml")) if p.is_file()]
    # on stderr (stdout has the figures), redrawn twice a second: little work beside the timing
    with Progress(console=Console(stderr=True), transient=True, refresh_per_second=2,
                  disable=not sys.stderr.isatty()) as bar:
        task = bar.add_task("planning", total=None)

        def step(label: str, done: int, total: int) -> None:
            bar.update(task, description=label, completed=done, total=total)

        figures = run_bench(files, planner, checkpoint, repeat, step)
    _figures("bench planner", figures, json_out)


def _example(scenario: Path | None) -> Path | None:
    """The scenario given, else ``scenarios/warehouse-1000.yaml`` when run from the repo."""
    default = Path("scenarios/warehouse-1000.yaml")
    return scenario if scenario is not None else (default if default.is_file() else None)
