"""``cameta-des``: parse arguments, call the library, print. Nothing else lives here."""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import signal
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, NoReturn, overload

import typer
from typer.core import TyperCommand, TyperGroup, TyperOption
from typer.models import CommandFunctionType

from cameta_des.outputs import FULL
from cameta_des.types import PlannerKind

# help placeholders in words, not Python types (<bool>, <list[str]>): a flag takes none
_PLACEHOLDERS = {"int": "INTEGER", "float": "NUMBER", "str": "TEXT", "path": "PATH"}


def _placeholders(params: list[Any], ctx: Any) -> list[Any]:
    """Options' placeholders INTEGER, NUMBER, TEXT, PATH (or the option's own ``metavar``);
    flags have none, choices are listed."""
    for p in params:
        if isinstance(p, TyperOption) and p.metavar is None:
            if p.is_flag:
                p.metavar = ""
                if p.default is False:  # off unless given: no --no-X to list
                    p.secondary_opts, p.show_default = [], False
            elif not p.type_descriptor.is_choice:
                label = p.display_type(ctx).strip("<>").removesuffix(" range")
                label = label.removeprefix("list[").removesuffix("]")
                p.metavar = _PLACEHOLDERS.get(label, label.upper())
    return params


class _Command(TyperCommand):
    def get_params(self, ctx: Any) -> list[Any]:
        return _placeholders(super().get_params(ctx), ctx)


class _Group(TyperGroup):
    def get_params(self, ctx: Any) -> list[Any]:
        return _placeholders(super().get_params(ctx), ctx)


class _Typer(typer.Typer):
    """Help placeholders in words on every command; ``-h`` as well as ``--help``."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault("context_settings", {"help_option_names": ["-h", "--help"]})
        super().__init__(cls=_Group, **kwargs)

    def command(self, *args: Any, **kwargs: Any
                ) -> Callable[[CommandFunctionType], CommandFunctionType]:
        kwargs.setdefault("cls", _Command)
        return super().command(*args, **kwargs)


app = _Typer(add_completion=False, no_args_is_help=True,
             help="Discrete-event simulation of warehouse robot fleets (CAMETA).")
bench_app = _Typer(no_args_is_help=True, help="Measure speed and cost.")
app.add_typer(bench_app, name="bench")


def _version(value: bool) -> None:
    if value:
        from cameta_des import __version__

        typer.echo(f"cameta-des {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[bool, typer.Option(
        "--version", is_eager=True, callback=_version,
        help="Print the version and exit.")] = False,
) -> None:
    """Discrete-event simulation of warehouse robot fleets (CAMETA)."""

EXIT_USER, EXIT_GRIDLOCK, EXIT_INTERNAL = 2, 3, 1
MAX_DATASET_MAPS = 100_000
MAX_MAP_SIDE = 4096  # (as gridmap.MAX_SIDE)
MAX_SEED = 2**32 - 1  # (as scenario.MAX_SEED: the CLI imports the library late)


# the floor that dataset and eval simulate on (eta.data.Resolution)
TileSize = Annotated[int, typer.Option(
    "--tile-size", min=1, max=64, help="Tile side in cells (1: cell level).")]
Capacity = Annotated[int | None, typer.Option(
    min=1, help="Robots a floor node admits (default: one a free cell).")]
Connectivity = Annotated[int, typer.Option(help="4 or 8 (diagonal moves).")]


def _resolution(tile_size: int, capacity: int | None, connectivity: int) -> Any:
    from cameta_des.eta.data import Resolution

    if connectivity not in (4, 8):
        _fail(f"--connectivity: expected 4 or 8, got {connectivity}")
    return Resolution(tile_size, capacity, connectivity)


def _fail(message: str, code: int = EXIT_USER) -> NoReturn:
    typer.echo(f"cameta-des: {message}", err=True)
    raise typer.Exit(code)


def _overrides(seed: int | None, planner: str | None, robots: int | None, noise: float | None,
               tile_size: int | None, connectivity: int | None, sets: list[str],
               scen_mode: bool, capacity: str | None = None,
               until: float | None = None) -> list[str]:
    out: list[str] = []
    for flag, key, value in (
            ("--until", "run.until_s", until), ("--seed", "seed", seed),
            ("--planner", "planner.kind", planner),
            ("--robots", "tasks.agents" if scen_mode else "fleet.robots", robots),
            ("--noise", "noise.forced_wait_prob", noise), ("--tile-size", "tiles.size", tile_size),
            ("--connectivity", "map.connectivity", connectivity),
            ("--capacity", "tiles.capacity", None if capacity is None else _capacity(capacity))):
        if value is not None:
            out.append(_FlagItem(f"{key}={value}", flag))
    return out + list(sets)


class _FlagItem(str):
    """An override a flag made (``--robots 5``: ``fleet.robots=5``): errors name the flag."""

    flag: str

    def __new__(cls, item: str, flag: str) -> _FlagItem:
        self = super().__new__(cls, item)
        self.flag = flag
        return self


def _blamed(exc: Any, sets: list[str]) -> Any:
    """A scenario error in a key the command line set, said of the flag or --set that set it
    (not of the scenario file, which holds another value or none)."""
    from cameta_des.errors import COMMAND_LINE, ScenarioError

    for item in reversed(sets):
        key = item.partition("=")[0].strip()
        if exc.path == key or exc.path.startswith((key + ".", key + "[")):
            where = f"{item.flag} ({exc.path})" if isinstance(item, _FlagItem) \
                else f"--set {exc.path}"
            return ScenarioError(COMMAND_LINE, where, exc.expected, exc.found, exc.hint)
    return exc


CAPACITY_HELP = "tiles.capacity: N robots a node, or cells:N (one robot per N free cells)"


def _capacity(text: str) -> str:
    """``--capacity``'s value as the YAML of ``tiles.capacity``."""
    head, sep, per = text.strip().partition(":")
    try:
        if sep and head.strip() == "cells":
            return f"{{cells_per_robot: {float(per)!r}}}"
        if not sep:
            return str(int(head))
    except ValueError:
        pass
    _fail(f"--capacity: expected a number N (robots a node) or cells:N (one robot per N free "
          f"cells), got {text!r}")


@app.command()
def run(
    scenario: Annotated[Path | None, typer.Argument(help="Scenario YAML file.")] = None,
    map_file: Annotated[Path | None, typer.Option("--map", help="A MovingAI .map file.")] = None,
    scen: Annotated[Path | None, typer.Option(help="A MovingAI .scen file (with --map).")] = None,
    agents: Annotated[int | None, typer.Option(
        help="First N pairs of --scen (default 100).")] = None,
    robots: Annotated[int | None, typer.Option(help="Fleet size (random one-shot tasks).")] = None,
    seed: Annotated[int | None, typer.Option(help="Random seed.")] = None,
    planner: Annotated[PlannerKind | None, typer.Option(help="planner.kind")] = None,
    noise: Annotated[float | None, typer.Option(help="noise.forced_wait_prob")] = None,
    until: Annotated[float | None, typer.Option(
        metavar="SECONDS", help="run.until_s: stop the run at this simulated time.")] = None,
    tile_size: Annotated[int | None, typer.Option(help="tiles.size")] = None,
    connectivity: Annotated[int | None, typer.Option(help="map.connectivity: 4 or 8")] = None,
    capacity: Annotated[str | None, typer.Option(help=CAPACITY_HELP)] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="KEY.PATH=VALUE", help="Override a scenario key (repeatable).")] = None,
    headless: Annotated[bool, typer.Option(help="No dashboard: print the summary.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    summary: Annotated[str | None, typer.Option(
        metavar="PATH", help="Write the summary JSON here (missing folders are made).")] = None,
    out: Annotated[str | None, typer.Option(
        metavar="PATH", help="Write the log here (default: logs/<scenario>-<UTC time>.mcap; "
                             "a folder, or a path ending in /, gets that name in it; missing "
                             "folders are made).")] = None,
    no_log: Annotated[bool, typer.Option("--no-log", help="Write no log.")] = False,
) -> None:
    """Run a scenario (or a MovingAI instance with --map) and report the summary."""
    from cameta_des.scenario import load_scenario

    if map_file is None and (scen is not None or agents is not None):
        _fail("--scen and --agents go with --map FILE (the map the .scen file's start/goal "
              "pairs are on)")
    _one_source(scenario, map_file)
    if scen is None and agents is not None:
        _fail("--agents needs --scen")
    # --robots picks the first N pairs when the tasks come from a .scen file
    scen_mode = scen is not None or (scenario is not None and robots is not None
                                     and load_scenario(scenario).tasks.scen is not None)
    sets = _overrides(seed, planner, robots if agents is None else agents, noise, tile_size,
                      connectivity, set_ or [], scen_mode=scen_mode, capacity=capacity,
                      until=until)
    scn = _scenario(scenario, map_file, sets, scen, default_agents=agents is None
                    and robots is None)
    if no_log and out is not None:
        _fail("--out and --no-log do not go together")
    log = None
    if out is not None:
        from cameta_des.mcaplog import default_log_path

        log = (default_log_path(scn, Path(out)) if out and (out.endswith(("/", os.sep))
               or os.path.isdir(out)) else _file_out("--out", out))
    dashboard = not headless and not json_out and sys.stdout.isatty() and sys.stdin.isatty()
    _run_and_report(scn, log, no_log, _file_out("--summary", summary), json_out, dashboard,
                    scenario)


@overload
def _file_out(flag: str, given: str) -> Path:
    ...


@overload
def _file_out(flag: str, given: str | None) -> Path | None:
    ...


def _file_out(flag: str, given: str | None) -> Path | None:
    """A file output given on the command line; one ending in a separator (a folder) is
    refused (``Path`` would drop the separator and write a file of the folder's name)."""
    if given is None:
        return None
    if not given:
        _fail(f"{flag}: expected a file name, got ''")
    if given.endswith(("/", os.sep)) or not Path(given).name:
        _fail(f"{flag} {given}: expected a file name, got a folder")
    return Path(given)


def _one_source(scenario: Path | None, map_file: Path | None) -> None:
    """A scenario file or a map, one of the two."""
    if scenario is None and map_file is None:
        _fail("give a scenario file or --map FILE")
    if scenario is not None and map_file is not None:
        _fail("give a scenario file or --map FILE, not both")


def _scenario(scenario: Path | None, map_file: Path | None, sets: list[str],
              scen: Path | None = None, default_agents: bool = True) -> Any:
    """The scenario file with ``sets``, or a MovingAI map (and .scen) with defaults."""
    from cameta_des.errors import ScenarioError

    try:
        return _load(scenario, map_file, sets, scen, default_agents)
    except ScenarioError as exc:
        raise _blamed(exc, sets) from None


def _load(scenario: Path | None, map_file: Path | None, sets: list[str], scen: Path | None,
          default_agents: bool) -> Any:
    from cameta_des.errors import COMMAND_LINE
    from cameta_des.scenario import load_scenario, scenario_from_dict

    if scenario is not None:
        return load_scenario(scenario, sets)
    assert map_file is not None
    base: dict[str, Any] = {"name": map_file.stem, "map": {"file": str(map_file.resolve())}}
    if scen is not None:
        base["tasks"] = {"scen": str(scen.resolve())}
        if default_agents:
            base["tasks"]["agents"] = 100
    return scenario_from_dict(base, source=Path(COMMAND_LINE), overrides=sets)


def _run_and_report(scn: Any, out: Path | None, no_log: bool, summary: Path | None,
                    json_out: bool, dashboard: bool = False,
                    scenario_file: Path | None = None) -> None:
    """Run, log, report. Every output is checked before anything is opened; SIGINT, SIGTERM
    and SIGHUP stop the run (at once before the clock starts) and still finish the log and
    the summary (exit 128 + the signal's number)."""
    from cameta_des.errors import KeyedTaskError
    from cameta_des.mcaplog import McapSink, default_log_path
    from cameta_des.outputs import (
        check_outputs,
        followed,
        locked_target,
        same_file,
        write_atomic,
        writing,
    )

    given = summary  # (named so in messages; its links followed by the checks' stat)
    if summary is not None:  # (the user's link: written through; none of the tool's is)
        summary = followed(summary)
    from cameta_des.runner import StopSwitch, build_world, prepare, scenario_planner, simulate
    from cameta_des.summary import to_json

    _warn_caveats(scn)
    path = None if no_log else out if out is not None else default_log_path(scn)
    beside = None if path is None else path.with_suffix(".json")
    if out is not None and beside is not None and out.suffix == ".json":
        _fail(f"--out {out}: the log's summary is written beside it as {beside}, the same "
              "file; give the log another suffix (.mcap)")
    if summary is not None and beside is not None and same_file(summary, beside):
        summary = given = None  # the same text to the same file: written once
    check_outputs({"--out": path, "the summary beside the log": beside, "--summary": given},
                  [scenario_file, scn.map.file, scn.map.image, scn.tasks.scen,
                   scn.planner.checkpoint])
    for name in (given, summary):  # (never over a scenario or a map)
        if name is not None and name.suffix != ".json":
            _fail(f"--summary {name}: expected a file name ending in .json, got "
                  f"{name.suffix or 'none'}")
    stopped: list[int] = []
    switch = StopSwitch()
    on_stop: list[Any] = []  # what else a signal stops (the dashboard)

    def on_signal(signum: int, frame: Any) -> None:
        if stopped:  # already stopping: the log and summary are still finished
            typer.echo("cameta-des: stopping; finishing the log and summary …", err=True)
            return
        stopped.append(signum)
        switch.request()
        for stop in on_stop:
            stop()
        if not switch.running and not switch.building and not dashboard:
            raise KeyboardInterrupt  # preparing or dispatching: stop where it is

    handled = (signal.SIGINT, signal.SIGTERM, *_HUP)
    old = {s: signal.signal(s, on_signal) for s in handled}
    log: McapSink | None = None
    held = contextlib.ExitStack()
    try:
        with held:  # (its contexts see what the run raises: a full disk is named)
            # one run at a time writes a summary (it is written at the end), beside a log too
            if summary is not None:
                held.enter_context(locked_target(summary, "--summary"))
            if beside is not None:
                held.enter_context(locked_target(beside, "--out (the summary beside it)"))
            try:
                with _prompt_stop():
                    prep = prepare(scn)
                    planner = scenario_planner(scn, prep)
                    world = build_world(scn, prep, planner)
            except KeyedTaskError as exc:  # named by its keys: the file they are in, too
                source = scenario_file if scenario_file is not None else scn.map.file
                _fail(f"{source}: {exc}" if source is not None else str(exc))
            except KeyboardInterrupt:
                _fail(_BEFORE, 128 + (stopped[0] if stopped else signal.SIGINT))
            if path is not None:  # checks done: the log is opened (and locked) only now
                held.enter_context(writing(path, "--out"))  # (a full disk: named)
                log = McapSink(path, scn, prep.grid, prep.tiles)
            if dashboard:
                result = _run_with_dashboard(scn, prep, log, switch, world, on_stop)
            else:
                progress = _progress_sink() if not json_out and sys.stderr.isatty() else None
                sinks = [s for s in (log, progress) if s is not None]
                result = simulate(scn, sinks, prepared=prep, switch=switch, world=world)
                if progress is not None:
                    progress.stop()
            text = to_json(result.summary)
            if log is not None:  # beside the log while its lock is held
                write_atomic(log.path.with_suffix(".json"), text, "--out")
                log.finish(result.summary)
            if summary is not None:
                write_atomic(summary, text, "--summary")
    finally:
        if log is not None:  # after an error: what was recorded stays readable
            with contextlib.suppress(OSError):  # (a full disk: as far as it would go)
                log.finish()
        for s, handler in old.items():  # stopped: the process ends; a late repeat is ignored
            signal.signal(s, signal.SIG_IGN if stopped else handler)
    if json_out:
        sys.stdout.write(text)
    else:
        _print_summary(result.summary)
    if log is not None:
        typer.echo(f"log: {log.path}", err=True)
    if result.summary.get("plan_fallback"):
        typer.echo(f"cameta-des: note: {result.summary['plan_fallback']['message']}", err=True)
    if stopped:
        typer.echo("cameta-des: stopped by a signal; the log and summary are complete",
                   err=True)
        raise typer.Exit(128 + stopped[0])
    if result.summary["gridlock"]:
        typer.echo(f"cameta-des: {result.summary['gridlock_report']}", err=True)
        raise typer.Exit(EXIT_GRIDLOCK)


# the terminal closed (not on Windows): stopped as SIGTERM
_HUP = (signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ()
_BEFORE = "stopped by a signal before it began; nothing was written"


@contextlib.contextmanager
def _prompt_stop() -> Iterator[None]:
    """While nothing is written yet, a handled signal ends the process at once (128 + the
    signal), even in the middle of one long call into compiled code (building the World of a
    huge map), where Python runs its handlers only after the call: quickexit.c's handler
    does it. Without that module (not compiled), Python's handlers do it between bytecodes."""
    try:
        from cameta_des import quickexit
    except ImportError:
        yield
        return
    quickexit.arm(f"cameta-des: {_BEFORE}\n".encode(), (signal.SIGINT, signal.SIGTERM, *_HUP))
    try:
        yield
    finally:
        quickexit.disarm()


def _run_with_dashboard(scn: Any, prep: Any, log: Any, switch: Any, world: Any,
                        on_stop: list[Any]) -> Any:
    """The live dashboard; the run goes on headless if the user closes it so. A signal
    closes the dashboard and stops the run."""
    import asyncio

    from cameta_des.dashboard import make_dashboard
    from cameta_des.live import LiveSource

    source = LiveSource(scn, prep, [log] if log is not None else [],
                        log.path if log is not None else None, switch=switch,
                        world=world)
    # Ctrl-C in the dashboard is a key; raised as SIGINT it stops the run as it does headless.
    app = make_dashboard(source, on_interrupt=lambda: signal.raise_signal(signal.SIGINT))

    def close() -> None:  # (in a signal handler, on the app's own loop: wake it safely)
        with contextlib.suppress(RuntimeError):
            asyncio.get_event_loop().call_soon_threadsafe(app.exit)

    on_stop.append(close)
    outcome = app.run()
    if outcome == "headless" and not switch.requested:
        typer.echo("cameta-des: the run goes on without the dashboard …", err=True)
        source.free_run()
    elif outcome not in ("done",):
        source.stop()
    source.wait()
    if source.result is None:
        raise RuntimeError(source.error() or "the run did not finish")
    return source.result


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
def dataset(
    out: Annotated[Path, typer.Option(help="Folder for the samples and manifest.json.")],
    maps: Annotated[int, typer.Option(min=1, max=MAX_DATASET_MAPS,
                                      help="Generated warehouse maps.")] = 200,
    robots: Annotated[str, typer.Option(help="Fleet sizes, comma-separated.")] = "250,500,1000",
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED,
                                      help="Seed of the whole dataset.")] = 1,
    noise: Annotated[float, typer.Option(help="noise.forced_wait_prob of the runs.")] = 0.0,
    tile_size: TileSize = 4,
    capacity: Capacity = None,
    connectivity: Connectivity = 4,
    max_size: Annotated[int, typer.Option(
        min=20, max=MAX_MAP_SIDE, help="The generated maps' largest side in cells.")] = 100,
    map_file: Annotated[list[Path] | None, typer.Option(
        "--map", help="A map file to add samples on (repeatable; random tasks).")] = None,
    map_runs: Annotated[int, typer.Option(
        min=1, max=10_000, help="Task sets of each fleet size on each --map.")] = 8,
    jobs: Annotated[int | None, typer.Option(
        min=1, max=256, help="Worker processes (default: cores).")] = None,
) -> None:
    """Simulate training data for the ETA model (resumable: existing samples are kept)."""
    from dataclasses import asdict

    from rich.progress import Progress

    from cameta_des.lab.dataset import generate, plan_specs
    from cameta_des.movingai import load_map

    if not 0.0 <= noise <= 1.0:  # (nan too)
        _fail(f"--noise: expected a probability from 0 to 1, got {noise}")
    fleets = _int_list(robots, "--robots")
    res = _resolution(tile_size, capacity, connectivity)
    files = [p.resolve() for p in map_file or []]
    for p in files:
        load_map(p)  # a clear error before any simulation
    settings = {"maps": maps, "fleets": list(fleets), "noise": noise,
                "resolution": asdict(res), "max_size": max_size,
                "map_files": [str(p) for p in files], "map_runs": map_runs if files else 0}
    _check_dataset_out(out, {"seed": seed, **{k: v for k, v in settings.items() if k != "maps"}})
    specs = plan_specs(maps, fleets, seed, noise, max_size, res, files, map_runs)
    _check_room(specs, fleets, max_size, "lower --robots or raise --max-size")
    with Progress() as bar:
        task = bar.add_task("simulating samples", total=len(specs))
        manifest = generate(out, specs, seed, jobs, progress=lambda: bar.advance(task),
                            settings=settings)
    splits = {s: sum(1 for r in manifest["samples"] if r["split"] == s)
              for s in ("train", "val", "test")}
    typer.echo(f"{len(manifest['samples'])} samples in {out} ({res.describe()}; {splits})")


def _check_dataset_out(out: Path, settings: dict[str, Any]) -> None:
    """A new folder, or one a dataset of the same ``settings`` (seed, fleets, noise: what its
    samples depend on) was written into (resumed): never a file, a device or a folder whose
    manifest.json is something else's."""
    from cameta_des.outputs import check_folder, check_outputs

    check_folder("--out", out)
    manifest = out / "manifest.json"
    check_outputs({"--out (its manifest.json)": manifest}, [])
    if out.is_dir() and not manifest.exists():
        from cameta_des.lab.dataset import is_sample_file

        others = sorted(p.name for p in out.iterdir()
                        if not (is_sample_file(p.name) or p.name.startswith(".")))
        if others:
            _fail(f"--out {out}: expected a new or empty folder or a dataset's, found "
                  f"{len(others)} other file{'s' if len(others) > 1 else ''} in it (such as "
                  f"{others[0]!r}): the samples would be mixed in with them; give another --out")
    if manifest.is_file():
        try:
            data = json.loads(manifest.read_text("utf-8"))
        except (ValueError, UnicodeDecodeError):
            data = None
        if not (isinstance(data, dict) and isinstance(data.get("samples"), list)):
            _fail(f"--out {out}: expected a new folder or a dataset's, found a manifest.json "
                  "that is not a dataset's (it would be overwritten); give another --out")
        flags = {"seed": "--seed", "fleets": "--robots", "noise": "--noise",
                 "resolution": "--tile-size, --capacity and --connectivity",
                 "max_size": "--max-size", "map_files": "--map", "map_runs": "--map-runs"}
        for key, value in settings.items():
            if data.get(key) != value:
                _fail(f"--out {out}: a dataset made with {key} {data.get(key)}, not {value}: "
                      f"its samples would not be this dataset's; give another --out, or the "
                      f"same {flags[key]}")


def _check_room(specs: Sequence[Any], fleets: Sequence[int], side: int, fix: str) -> None:
    """Fail for the fleets the generated maps (sides up to ``side``) have no room for."""
    room = [f for f in fleets if f not in {s.robots for s in specs}]
    if room:
        _fail(f"--robots {','.join(map(str, room))}: no generated map of at most {side} x {side} "
              f"cells has room for that fleet (robots may take 30 % of the free cells); {fix}")


def _int_list(text: str, name: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        _fail(f"{name}: expected comma-separated integers, found {text!r}")
    if not values or any(v <= 0 for v in values):
        _fail(f"{name}: expected positive integers, found {text!r}")
    return values


@app.command()
def train(
    data: Annotated[Path, typer.Option(help="A dataset folder (cameta-des dataset).")],
    out_: Annotated[str, typer.Option("--out", metavar="PATH",
                                      help="The checkpoint to write.")] = "model.pt",
    method: Annotated[Literal["dms", "ims"], typer.Option(
        help="Direct (dms) or iterative (ims) multi-step decoding.")] = "dms",
    epochs: Annotated[int, typer.Option(min=1, max=100_000)] = 20,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED)] = 0,
    resume: Annotated[bool, typer.Option(help="Go on from the last saved epoch.")] = False,
    route_load: Annotated[bool, typer.Option(
        help="Give the model each robot's mean load along its route (without it, a candidate "
             "route changes fewer robots' predictions: faster planning).")] = True,
    arrival_weight: Annotated[float, typer.Option(
        min=0.0, max=1e6, help="Weight of the arrivals' MAPE added to the loss (every "
                                "leave time's) in the MAPE epochs.")] = 0.0,
    warmup: Annotated[int, typer.Option(
        min=0, help="Epochs of Huber loss on the delays before MAPE takes over (MAPE from "
                    "the start learns nothing; an IMS model, fed the actual delays, "
                    "collapses to the naive times under MAPE: give it --warmup >= --epochs)."
    )] = 3,
    hidden: Annotated[int, typer.Option(
        min=4, max=4096, help="Width of the model's layers (the shipped models: 64; the planner's "
                    "time grows with it).")] = 64,
    queue: Annotated[str, typer.Option(
        help="Queue features of the eta edges: none; local (each robot's wait to enter a "
             "node if the node were a first-come-first-served queue of its free cells); "
             "network (the floor a network of such queues: the delays travel along the "
             "routes); replay (the floor replayed by the engine's rules without its "
             "noise: blocking, priorities, rotated cycles); network-replay (both).")] = "none",
    queue_messages: Annotated[bool, typer.Option(
        help="Whether the queue features also travel in HEAT's messages (to the floor nodes "
             "and robots); without, only the decoder reads them, and a robot whose queue "
             "features a candidate route changes changes no other robot's prediction "
             "(faster planning).")] = True,
    average: Annotated[int, typer.Option(
        min=1, help="Save the mean of the last N epochs' weights (stochastic weight "
                    "averaging; 1: the last epoch's).")] = 1,
) -> None:
    """Train the ETA model (progress bar; resumable; curve and model card beside it)."""
    from rich.progress import Progress

    from cameta_des.eta.data import read_manifest
    from cameta_des.eta.graph import QUEUE_KINDS
    from cameta_des.eta.train import train as run_train

    if queue not in QUEUE_KINDS:
        _fail(f"--queue: expected one of {', '.join(QUEUE_KINDS)}, found {queue!r}")
    from cameta_des.outputs import locked_target

    out = _file_out("--out", out_)
    read_manifest(data)  # (a missing dataset said before the progress bar starts)
    with locked_target(out, "--out"), Progress() as bar:  # (one training a checkpoint)
        task = bar.add_task("training", total=None)

        def step(label: str, done: int, total: int) -> None:
            bar.update(task, description=label, completed=done, total=total)

        card = run_train(data, out, method, epochs, seed, resume, route_load=route_load,
                         arrival_weight=arrival_weight, warmup=warmup, hidden=hidden,
                         queue=queue, queue_messages=queue_messages, average=average,
                         progress=step, log=bar.console.print)
    val = card["val_mape"]
    mean = card["averaged"]
    saved = f" (the mean of epochs {mean['epochs'][0]}-{mean['epochs'][1]})" if mean else ""
    measured = ("validation MAPE not measured (the dataset has no validation split)"
                if val is None or val != val else f"validation MAPE {100 * val:.2f} %")
    typer.echo(f"{out}: {len(card['history'])} epochs, {measured}{saved}; "
               f"card {out.with_suffix('.md')}")


@app.command("eval")
def eval_(
    checkpoint: Annotated[list[Path] | None, typer.Option(
        help="A trained model (repeatable); default: the models that ship in the package.")
    ] = None,
    maps: Annotated[int, typer.Option(min=1, help="Held-out generated maps.")] = 20,
    robots: Annotated[str, typer.Option(help="Fleet sizes, comma-separated.")] = "250,500,1000",
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED,
                                      help="Seed of the held-out maps.")] = 99,
    max_size: Annotated[int, typer.Option(
        min=20, max=MAX_MAP_SIDE,
        help="The held-out maps' largest side in cells (smaller: denser fleets).")] = 100,
    map_file: Annotated[Path | None, typer.Option(
        "--map", help="Evaluate on this map file instead (random tasks, 3 runs a fleet).")] = None,
    data: Annotated[Path | None, typer.Option(
        help="Evaluate on a dataset's test split instead.")] = None,
    tile_size: TileSize = 4,
    capacity: Capacity = None,
    connectivity: Connectivity = 4,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Arrival-time RMSE, MAPE and MAE of the naive ETA and of the models (the paper's table),
    at the resolution given (a dataset's: its own)."""
    from rich.progress import Progress

    from cameta_des.eta.checkpoint import load_model, shipped_models
    from cameta_des.eta.data import samples
    from cameta_des.eta.evaluate import table
    from cameta_des.lab.heldout import held_out, on_map

    if data is not None and map_file is not None:
        _fail("--data and --map do not go together: evaluate on a dataset's test split or on "
              "a map's runs")
    paths = checkpoint or shipped_models()
    if not paths:
        _fail("no checkpoint given and none ships in the package")
    if len({p.resolve() for p in paths}) < len(paths):
        _fail("--checkpoint: a file given twice")
    models = {}
    for p in paths:  # labelled by method; two of a method by file name, then by path
        m = load_model(p)
        label = next((x for x in (m.method, f"{m.method}:{p.stem}", f"{m.method}:{p}")
                      if x not in models), None)
        if label is None:
            _fail(f"--checkpoint {p}: no label for it that another model does not have")
        models[label] = m
    fleets = _int_list(robots, "--robots")
    res = _resolution(tile_size, capacity, connectivity)
    if map_file is not None:
        from cameta_des.movingai import load_map

        load_map(map_file)  # a clear error before any simulation
        source = on_map(map_file, fleets, seed, resolution=res)
        total = 3 * len(fleets)
    elif data is not None:
        from cameta_des.eta.data import TILES_OF_4, Resolution, read_manifest

        manifest = read_manifest(data)
        if res != TILES_OF_4:
            _fail(f"--data {data}: its samples were simulated at their own resolution; give "
                  "--tile-size, --capacity and --connectivity only without --data")
        made = manifest.get("resolution")
        if isinstance(made, dict):
            with contextlib.suppress(TypeError):
                res = Resolution(**made)
        rows_ = [r for r in manifest["samples"] if r["split"] == "test"]
        if not rows_:
            _fail(f"--data {data}: the dataset has no test samples (its maps are split "
                  "train / val / test by map); give a larger dataset")
        source = ((row["robots"], g) for row, g in samples(data, "test"))
        total = len(rows_)
    else:
        from cameta_des.lab.dataset import plan_specs

        specs = plan_specs(maps, fleets, seed, max_size=max_size, resolution=res)
        _check_room(specs, fleets, max_size, "lower --robots or raise --max-size")
        source = held_out(maps, fleets, seed, max_size, res)
        total = len(specs)
    from cameta_des.errors import PlacementError

    try:
        with Progress(transient=True) as bar:
            task = bar.add_task("evaluating", total=total)
            rows = table(source, models, progress=lambda: bar.advance(task))
    except PlacementError as exc:
        where = f"--map {map_file}: " if map_file is not None else ""
        _fail(f"{where}{str(exc).split('; lower', 1)[0]}; lower --robots")
    if json_out:
        from dataclasses import asdict

        sys.stdout.write(json.dumps({"resolution": {**asdict(res), "describe": res.describe()},
                                     "rows": rows}, indent=2) + "\n")
        return
    _print_eta_table(rows, res.describe())


def _print_eta_table(rows: list[dict[str, Any]], resolution: str) -> None:
    from rich.console import Console
    from rich.table import Table

    fleets = list(dict.fromkeys(str(r["robots"]) for r in rows))
    table = Table(title=f"arrival time: RMSE / MAPE % / MAE (s); {resolution}")
    table.add_column("method", style="bold")
    for f in fleets:
        table.add_column(f if f == "average" else f"{f} robots", justify="right")
    for method in dict.fromkeys(r["method"] for r in rows):
        cells = []
        for f in fleets:
            r = next(x for x in rows if x["method"] == method and str(x["robots"]) == f)
            cells.append(f"{r['rmse']:.2f} / {r['mape']:.2f} / {r['mae']:.2f}")
        table.add_row(method, *cells)
    Console().print(table)


@app.command()
def validate(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file, or a sweep spec.")],
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="KEY.PATH=VALUE", help="Override a scenario key (repeatable).")] = None,
) -> None:
    """Check a scenario and print it resolved (a sweep spec: every run's scenario, and what
    the sweep runs). A scenario's map, tiles, robots and routes are made as a run makes them:
    what a run refuses, validate refuses."""
    import yaml

    from cameta_des.errors import KeyedTaskError
    from cameta_des.runner import prepare
    from cameta_des.scenario import load_scenario
    from cameta_des.sweep import is_sweep_file, load_sweep

    if is_sweep_file(scenario):
        swp = load_sweep(scenario, [], None, set_ or [])
        _prepare_runs(scenario, swp)
        sys.stdout.write(yaml.safe_dump(swp.outline(), sort_keys=False,
                                        default_flow_style=None, width=100))
        return
    scn = load_scenario(scenario, set_ or [])
    if scn.planner.checkpoint is not None:  # as run would read it
        from cameta_des.eta.checkpoint import load_model

        load_model(scn.planner.checkpoint)
    try:
        with _prompt_stop():
            prepare(scn)
    except KeyedTaskError as exc:  # named by its keys: the file they are in, too
        _fail(f"{scenario}: {exc}")
    sys.stdout.write(scn.to_yaml())
    _warn_caveats(scn)


def _prepare_runs(spec: Path, swp: Any) -> None:
    """Every run of a sweep prepared as it would be (its map, tiles, robots and routes):
    what a run would fail on, validate refuses, naming the run."""
    from rich.progress import Progress

    from cameta_des.errors import UserError
    from cameta_des.runner import prepare
    from cameta_des.scenario import Scenario

    with _prompt_stop(), Progress(console=_stderr_console(), transient=True) as bar:
        for run in bar.track(swp.runs, description="preparing the runs"):
            try:
                prepare(Scenario.model_validate(run.scenario))
            except UserError as exc:
                _fail(f"{spec}: the run {run.label()}: {exc}")


def _warn_caveats(scn: Any) -> None:
    from cameta_des.planner.agent import caveats

    for line in caveats(scn):
        typer.echo(f"cameta-des: warning: {line}", err=True)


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
    folder = out if out is not None else Path("results") / file_name(swp.name)
    bar = _SweepProgress(swp.name)
    got: list[int] = []

    def stop(signum: int, frame: Any) -> None:  # all as SIGINT; the exit code says which
        got.append(signum)
        raise KeyboardInterrupt

    for sig in (signal.SIGINT, signal.SIGTERM, *_HUP):
        if signal.getsignal(sig) is not signal.SIG_IGN:  # (a background job's SIGINT)
            signal.signal(sig, stop)

    ran: list[Any] = []

    def done(outcome: Any) -> None:  # (still holding the folder: the report is the sweep's)
        bar.stop()
        ran.append(outcome)
        typer.echo(f"{folder}: {outcome.total} runs ({outcome.skipped} already there, "
                   f"{outcome.ran} run now, {outcome.failed} failed)", err=True)
        if report:
            _report(folder, None, None, plots=True)

    try:
        outcome = run_sweep(swp, folder, executor=executor, jobs=jobs, address=address,
                            retry_failed=retry_failed, on_start=bar.start, on_row=bar.row,
                            then=done)
    except KeyboardInterrupt:
        bar.stop()
        typer.echo(f"cameta-des: interrupted while writing the report; every run is in "
                   f"{folder}; `cameta-des report {folder}` writes it" if ran else
                   f"cameta-des: interrupted; the finished runs are in {folder}; the same "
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


def _stderr_console() -> Any:
    from rich.console import Console

    return Console(stderr=True)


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


@app.command("map")
def map_(
    scenario: Annotated[Path | None, typer.Argument(help="Scenario YAML file.")] = None,
    map_file: Annotated[Path | None, typer.Option("--map", help="A MovingAI .map file.")] = None,
    tile_size: Annotated[int | None, typer.Option(help="tiles.size")] = None,
    connectivity: Annotated[int | None, typer.Option(help="map.connectivity: 4 or 8")] = None,
    capacity: Annotated[str | None, typer.Option(help=CAPACITY_HELP)] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="KEY.PATH=VALUE", help="Override a scenario key (repeatable).")] = None,
    out_: Annotated[str | None, typer.Option(
        "--out", metavar="PATH",
        help="Write the map as a MovingAI .map file (e.g. a generated one, to edit).")] = None,
    png_: Annotated[str | None, typer.Option(
        "--png", metavar="PATH", help="Draw the floor as a PNG.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the figures as JSON.")] = False,
) -> None:
    """A scenario's floor: cells, tiles, nodes, capacity, narrow places (--out, --png)."""
    from cameta_des.floor import load_grid, make_tiles
    from cameta_des.layout import figures, picture
    from cameta_des.movingai import map_text
    from cameta_des.outputs import check_outputs, write_atomic

    _one_source(scenario, map_file)
    sets = _overrides(None, None, None, None, tile_size, connectivity, set_ or [], False,
                      capacity)
    scn = _scenario(scenario, map_file, sets)
    out, png = _file_out("--out", out_), _file_out("--png", png_)
    if png is not None and png.suffix.lower() != ".png":
        _fail(f"--png {png}: expected a file name ending in .png, got {png.suffix or 'none'}")
    check_outputs({"--out": out, "--png": png}, [scenario, scn.map.file, scn.map.image])
    grid = load_grid(scn.map, scn.seed)
    tiles = make_tiles(scn, grid)
    # a fleet only a scenario file names
    info = figures(grid, tiles, scn.robots if scenario is not None else None,
                   scn.tiles.describe())
    if out is not None:
        write_atomic(out, map_text(grid), "--out")
        info["written"] = str(out)
    if png is not None:
        w, h = picture(grid, tiles, png)
        info["picture"] = f"{png} ({w} x {h} px)"
    if json_out:
        sys.stdout.write(json.dumps(info, indent=2) + "\n")
        return
    stations = info.pop("stations")
    info["stations"] = len(stations)
    _print_table(f"map: {info['map']}", {k: v for k, v in info.items() if v is not None})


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


@bench_app.command("sim")
def bench_sim(
    robots: Annotated[int, typer.Option(help="Fleet size.")] = 1000,
    size: Annotated[int, typer.Option(min=8, max=MAX_MAP_SIDE,
                                      help="Map side in cells.")] = 100,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 1,
    repeat: Annotated[int, typer.Option(min=1, help="Simulation runs (best is the figure).")] = 5,
    dense: Annotated[bool, typer.Option(
        help="Also the dense scenario (2,000 robots, 128 x 128, tiles of 4).")] = True,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """The simulation core on the standard scenario and a dense one (no logging)."""
    from cameta_des.bench import bench_sim as run_bench

    figures = run_bench(robots, size, seed, repeat, dense)
    _figures("bench sim", figures, json_out)


@bench_app.command("log")
def bench_log(
    robots: Annotated[int, typer.Option(help="Fleet size.")] = 1000,
    size: Annotated[int, typer.Option(min=8, max=MAX_MAP_SIDE,
                                      help="Map side in cells.")] = 100,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 1,
    repeat: Annotated[int, typer.Option(min=1, help="Runs of each (best is reported).")] = 3,
    scenario: Annotated[Path | None, typer.Option(
        help="Also log this scenario and report its log size.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """The cost of logging: the standard scenario with and without its MCAP log."""
    from cameta_des.bench import bench_log as run_bench

    figures = run_bench(robots, size, seed, repeat, _example(scenario))
    _figures("bench log", figures, json_out)


@bench_app.command("dashboard")
def bench_dashboard(
    robots: Annotated[int, typer.Option(help="Fleet size.")] = 1000,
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

    figures = run_bench(robots, speed=speed, seconds=seconds,
                        scenario_file=_example(scenario))
    _figures("bench dashboard", figures, json_out)


@bench_app.command("eta")
def bench_eta(
    robots: Annotated[int, typer.Option(help="Fleet size.")] = 1000,
    checkpoint: Annotated[Path | None, typer.Option(help="A model (default: shipped).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """ETA model inference time on a 1000-robot state (one and four candidate routes)."""
    from cameta_des.bench import bench_eta as run_bench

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


def _figures(title: str, figures: dict[str, Any], json_out: bool) -> None:
    if json_out:
        sys.stdout.write(json.dumps(figures, indent=2) + "\n")
    else:
        _print_table(title, figures)


def _progress_sink() -> Any:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from cameta_des import records as R

    class ProgressSink:
        """One-shot: robots arrived of the fleet; lifelong: tasks done of those released."""

        kinds = frozenset({R.RunStart, R.TaskCreated, R.Arrive, R.Metrics})

        def __init__(self) -> None:
            self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                TextColumn("{task.completed:.0f}/{task.total:.0f} "
                                           "{task.fields[what]}"),
                                TextColumn("t={task.fields[t]:.0f} s"), TimeElapsedColumn(),
                                transient=True)
            self.task: Any = None
            self.released = 0

        def emit(self, rec: R.Record) -> None:
            if isinstance(rec, R.RunStart):
                self.bar.start()
                lifelong = rec.task_kind == "lifelong"
                self.task = self.bar.add_task(
                    rec.scenario, total=0 if lifelong else rec.robots, t=0.0,
                    what="tasks done" if lifelong else "arrived")
            elif isinstance(rec, R.TaskCreated):
                self.released += 1
                self.bar.update(self.task, total=self.released, t=rec.t)
            elif isinstance(rec, R.Arrive) and rec.leg in ("goal", "drop"):
                self.bar.update(self.task, advance=1, t=rec.t)
            elif isinstance(rec, R.Metrics):
                self.bar.update(self.task, t=rec.t)

        def close(self) -> None:
            self.stop()

        def stop(self) -> None:
            self.bar.stop()

    return ProgressSink()


def _print_summary(s: dict[str, Any]) -> None:
    keys = ["scenario", "seed", "planner", "end_reason", "arrived", "tasks_done",
            "makespan_s", "sum_of_costs_s", "deadline_misses", "conflicts", "deadlocks",
            "gridlock", "throughput_per_h", "on_time_rate", "transitions", "events", "wall_s"]
    _print_table(f"summary: {s['scenario']}", {k: s[k] for k in keys if k in s})


def _print_table(title: str, figures: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title, show_header=False)
    table.add_column("figure", style="bold")
    table.add_column("value", justify="right")
    for k, v in figures.items():
        table.add_row(k, f"{v:,.3f}" if isinstance(v, float) else str(v))
    Console().print(table)


def _signalled(code: int) -> NoReturn:
    """Exit at once after a signal stopped a command (its log and summary are written): the
    exit handlers run, the interpreter's teardown does not (with PyTorch loaded it takes a
    second or more, and the signal is to take effect within one)."""
    import atexit

    sys.stdout.flush()
    sys.stderr.flush()
    atexit._run_exitfuncs()
    os._exit(code)


def main() -> None:
    """Entry point: user errors are one line and exit 2; nothing prints a traceback."""
    from rich.console import Console

    from cameta_des.errors import UserError

    Console.on_broken_pipe = _broken_pipe  # type: ignore[method-assign]
    interrupted: list[int] = []

    def on_interrupt(signum: int, frame: Any) -> None:  # as Python's own, but remembered
        interrupted.append(signum)
        raise KeyboardInterrupt

    # SIGTERM and a hang-up as Ctrl-C (their default ended a command without a word); the
    # commands that stop cleanly replace these, and ignored signals stay ignored
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, on_interrupt)
    for sig in (signal.SIGTERM, *_HUP):
        if signal.getsignal(sig) is signal.SIG_DFL:
            signal.signal(sig, on_interrupt)
    try:
        code = app(prog_name="cameta-des", standalone_mode=False)  # (typer.Exit codes returned)
        if interrupted and code == 130:  # (typer ends a KeyboardInterrupt so, silently)
            typer.echo("cameta-des: stopped by a signal", err=True)
            code = 128 + interrupted[0]
        if isinstance(code, int) and code > 128:
            _signalled(code)
        sys.exit(code if isinstance(code, int) else 0)
    except UserError as exc:
        typer.echo(f"cameta-des: {exc}", err=True)
        sys.exit(EXIT_USER)
    except typer.Exit as exc:
        if exc.exit_code > 128:
            _signalled(exc.exit_code)
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("cameta-des: aborted", err=True)
        sys.exit(130)
    except KeyboardInterrupt:
        sys.exit(128 + interrupted[0] if interrupted else 130)
    except typer.TyperException as exc:  # usage errors: one line (click's are four), exit 2
        ctx = getattr(exc, "ctx", None)
        where = ctx.command_path if ctx is not None else "cameta-des"
        see = f"; see {where} -h" if ctx is not None else ""
        typer.echo(f"{where}: {exc.format_message().rstrip('.')}{see}", err=True)
        sys.exit(exc.exit_code)
    except OSError as exc:  # a path given that cannot be read or written: bad input too
        if exc.errno in FULL and exc.filename is None:  # (a write to an open file)
            typer.echo(f"cameta-des: cannot write the output ({exc.strerror}); free some "
                       "space or write elsewhere", err=True)
            sys.exit(EXIT_USER)
        if exc.errno not in _PATH_ERRNOS or exc.filename is None:
            _internal(exc)
        typer.echo(f"cameta-des: {exc.filename}: cannot read or write there ({exc.strerror})",
                   err=True)
        sys.exit(EXIT_USER)
    except Exception as exc:
        _internal(exc)


def _broken_pipe(self: Any) -> None:
    """Piped into ``head`` (help too): the reader has what it wanted; exit 0 as ``cat`` would
    (rich exits 1)."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    raise SystemExit(0)


_PATH_ERRNOS = {errno.ENOENT, errno.EACCES, errno.EPERM, errno.EISDIR, errno.ENOTDIR,
                errno.EROFS, errno.EEXIST, errno.ENAMETOOLONG, errno.ELOOP, errno.ENXIO,
                *FULL}


def _internal(exc: Exception) -> NoReturn:
    typer.echo(f"cameta-des: internal error: {type(exc).__name__}: {exc}", err=True)
    if os.environ.get("CAMETA_DEBUG"):
        traceback.print_exc()  # (called while ``exc`` is being handled)
    else:
        typer.echo("(set CAMETA_DEBUG=1 for the traceback)", err=True)
    sys.exit(EXIT_INTERNAL)


if __name__ == "__main__":
    main()
