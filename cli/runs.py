"""Running a scenario: ``run`` (headless or with the dashboard), with the flags and ``--set``
overrides that become scenario keys."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import typer

from cameta_des.types import PlannerKind

from .common import (
    EXIT_GRIDLOCK,
    _fail,
    _file_out,
    _print_table,
    _warn_caveats,
    app,
    stop_signals,
)


def _overrides(seed: int | None, planner: str | None, robots: int | None, noise: float | None,
               tile_size: int | None, connectivity: int | None, sets: list[str],
               scen_mode: bool, capacity: str | None = None,
               until: float | None = None, robots_flag: str = "--robots") -> list[str]:
    out: list[_FlagItem] = []
    for flag, key, value in (
            ("--until", "run.until_s", until), ("--seed", "seed", seed),
            ("--planner", "planner.kind", planner),
            (robots_flag, "tasks.agents" if scen_mode else "fleet.robots", robots),
            ("--noise", "noise.forced_wait_prob", noise), ("--tile-size", "tiles.size", tile_size),
            ("--connectivity", "map.connectivity", connectivity),
            ("--capacity", "tiles.capacity", None if capacity is None else _capacity(capacity))):
        if value is not None:
            out.append(_FlagItem(f"{key}={value}", flag))
    for item in out:  # (the --set would win without a word)
        key = item.partition("=")[0]
        if any(s.partition("=")[0].strip() == key for s in sets):
            _fail(f"{item.flag} and --set {key} both set {key}: give one of them")
    return [*out, *sets]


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
        # the key itself or inside it; or a key above it that the set key runs into (an
        # unknown key, a value that is no mapping), or no key at all
        if (exc.path == key or exc.path.startswith((key + ".", key + "["))
                or key.startswith(exc.path + ".") or (not key and exc.path == "<root>")):
            where = f"{item.flag} ({exc.path})" if isinstance(item, _FlagItem) \
                else f"--set {exc.path if key else item}"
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
    robots: Annotated[int | None, typer.Option(
        help="Fleet size (random one-shot tasks); with --from: the fleet's size from --at.")
        ] = None,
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
    from_log: Annotated[Path | None, typer.Option(
        "--from", metavar="LOG", help="Branch a logged run at --at: rebuilt from the log to "
                                      "then, on from there with --planner, --noise, --until, "
                                      "--close, --robots or --set planner.*.")] = None,
    at: Annotated[float | None, typer.Option(
        metavar="SECONDS", help="With --from: the simulated time to branch at.")] = None,
    close: Annotated[list[str] | None, typer.Option(
        metavar="X,Y", help="With --from: close the floor node at cell X,Y at --at "
                            "(repeatable).")] = None,
) -> None:
    """Run a scenario (or a MovingAI instance with --map) and report the summary."""
    from cameta_des.scenario import load_scenario

    if from_log is not None or at is not None or close:
        from .branching import branch_run

        branch_run(from_log, at, scenario, planner, noise, until, set_ or [], close or [],
                   {"--map": map_file, "--scen": scen, "--agents": agents, "--robots": robots,
                    "--seed": seed, "--tile-size": tile_size, "--connectivity": connectivity,
                    "--capacity": capacity},
                   headless, json_out, summary, out, no_log)
        return

    if map_file is None and (scen is not None or agents is not None):
        _fail("--scen and --agents go with --map FILE (the map the .scen file's start/goal "
              "pairs are on)")
    _one_source(scenario, map_file)
    if scen is None and agents is not None:
        _fail("--agents needs --scen")
    if agents is not None and robots is not None:
        _fail("--agents and --robots both pick how many robots of --scen run: give one")
    # --robots picks the first N pairs when the tasks come from a .scen file
    scen_mode = scen is not None or (scenario is not None and robots is not None
                                     and load_scenario(scenario).tasks.scen is not None)
    sets = _overrides(seed, planner, robots if agents is None else agents, noise, tile_size,
                      connectivity, set_ or [], scen_mode=scen_mode, capacity=capacity,
                      until=until, robots_flag="--robots" if agents is None else "--agents")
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
    except ScenarioError as exc:  # (the keys --map and --scen set: said of those flags)
        given = [_FlagItem(f"{key}=", flag) for key, flag, value in
                 (("map.file", "--map", map_file), ("tasks.scen", "--scen", scen))
                 if value is not None and scenario is None]
        raise _blamed(exc, [*given, *sets]) from None


def _load(scenario: Path | None, map_file: Path | None, sets: list[str], scen: Path | None,
          default_agents: bool) -> Any:
    from cameta_des.errors import COMMAND_LINE
    from cameta_des.paths import real
    from cameta_des.scenario import load_scenario, scenario_from_dict

    if scenario is not None:
        return load_scenario(scenario, sets)
    assert map_file is not None
    base: dict[str, Any] = {"name": map_file.stem, "map": {"file": str(real(map_file))}}
    if scen is not None:
        base["tasks"] = {"scen": str(real(scen))}
        if default_agents:
            base["tasks"]["agents"] = 100
    return scenario_from_dict(base, source=Path(COMMAND_LINE), overrides=sets)


def _run_and_report(scn: Any, out: Path | None, no_log: bool, summary: Path | None,
                    json_out: bool, dashboard: bool = False,
                    scenario_file: Path | None = None, branch: Any = None) -> None:
    """Run, log, report. Every output is checked before anything is opened; SIGINT, SIGTERM
    and SIGHUP stop the run (at once before the clock starts) and still finish the log and
    the summary (exit 128 + the signal's number)."""
    from cameta_des.errors import KeyedTaskError
    from cameta_des.logformat import MAGIC
    from cameta_des.mcaplog import McapSink, default_log_path
    from cameta_des.outputs import (
        check_outputs,
        check_replaceable,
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
    flag = "--out" if out is not None else _default_flag()  # (how the log's path was given)
    check_outputs({flag: path, "the summary beside the log": beside, "--summary": given},
                  [scenario_file, scn.map.file, scn.map.image, scn.tasks.scen,
                   scn.planner.checkpoint, branch.log if branch is not None else None])
    if out is not None and path is not None and path.suffix.lower() != ".mcap":
        _fail(f"--out {path}: expected a log's name ending in .mcap (or a folder: one that "
              f"exists, or a name ending in /), got {path.suffix or 'none'}")
    if out is not None:
        check_replaceable("--out", path, MAGIC, "a run log (.mcap)")
        if beside is not None and not beside.is_symlink():  # (a link there is replaced)
            check_replaceable("--out (the summary beside it)", beside, b"{",
                              "a summary (JSON)")
    for name in (given, summary):  # (never over a scenario or a map)
        if name is not None and name.suffix != ".json":
            _fail(f"--summary {name}: expected a file name ending in .json, got "
                  f"{name.suffix or 'none'}")
        check_replaceable("--summary", name, b"{", "a summary (JSON)")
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

    handled = stop_signals()
    old = {s: signal.signal(s, on_signal) for s in handled}
    log: McapSink | None = None
    held = contextlib.ExitStack()
    try:
        with held:  # (its contexts see what the run raises: a full disk is named)
            # one run at a time writes a summary (it is written at the end), beside a log too
            if summary is not None:
                held.enter_context(locked_target(summary, "--summary"))
            if path is not None and beside is not None:
                path, beside = _hold_beside(held, path, beside, out is None, scn)
            try:
                with _prompt_stop():
                    if branch is None:
                        prep = prepare(scn)
                        planner = scenario_planner(scn, prep)
                        world = build_world(scn, prep, planner)
                    else:  # the logged world, its choices taken from the log to the branch
                        prep = prepare(branch.base)
                        world = build_world(branch.base, prep, branch.planner(prep))
                        world.env.process(branch.at_branch(world))
            except KeyedTaskError as exc:  # named by its keys: the file they are in, too
                source = scenario_file if scenario_file is not None else scn.map.file
                _fail(f"{source}: {exc}" if source is not None else str(exc))
            except KeyboardInterrupt:
                _fail(_BEFORE, 128 + (stopped[0] if stopped else signal.SIGINT))
            if path is not None:  # checks done: the log is opened (and locked) only now
                held.enter_context(writing(path, flag))  # (a full disk: named)
                log = McapSink(path, scn, prep.grid, prep.tiles)
            extra = [] if branch is None else [branch.check, branch.since]
            ran = scn if branch is None else branch.base
            if dashboard:
                result = _run_with_dashboard(ran, prep, log, switch, world, on_stop, extra)
            else:
                progress = _progress_sink() if not json_out and sys.stderr.isatty() else None
                sinks = [s for s in (log, progress, *extra) if s is not None]
                result = simulate(ran, sinks, prepared=prep, switch=switch, world=world)
                if progress is not None:
                    progress.stop()
            if branch is not None:
                result.summary = branch.finish(result.summary)
            text = to_json(result.summary)
            if log is not None:  # beside the log while its lock is held
                write_atomic(log.path.with_suffix(".json"), text, flag)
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
_BEFORE = "stopped by a signal before it began; nothing was written"


def _default_flag() -> str:
    """What gave the default log's path, for messages: the logs folder, or the variable."""
    return ("the default log (CAMETA_DES_LOGS)" if os.environ.get("CAMETA_DES_LOGS")
            else "the default log (logs/)")


def _hold_beside(held: contextlib.ExitStack, path: Path, beside: Path, default: bool,
                 scn: Any) -> tuple[Path, Path]:
    """Lock the summary beside the log; a default name another run took meanwhile (runs of
    one scenario started in the same second) gives way to the next one."""
    from cameta_des.errors import UserError
    from cameta_des.mcaplog import default_log_path
    from cameta_des.outputs import locked_target, make_folder

    flag = _default_flag() if default else "--out"
    if default:  # (the logs folder made first: a lock needs its folder to be there)
        make_folder(beside.parent, flag, beside)
    for _ in range(100):
        try:
            held.enter_context(locked_target(beside, f"{flag} (the summary beside it)"))
            return path, beside
        except UserError as exc:
            if not default or "another run is writing" not in str(exc):
                raise
            path = default_log_path(scn)
            beside = path.with_suffix(".json")
    raise UserError(f"{path.parent}: no free log name in it for this second; give --out")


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
    quickexit.arm(f"cameta-des: {_BEFORE}\n".encode(), stop_signals())
    try:
        yield
    finally:
        quickexit.disarm()


def _run_with_dashboard(scn: Any, prep: Any, log: Any, switch: Any, world: Any,
                        on_stop: list[Any], extra: list[Any]) -> Any:
    """The live dashboard; the run goes on headless if the user closes it so. A signal
    closes the dashboard and stops the run."""
    import asyncio

    from cameta_des.dashboard import make_dashboard
    from cameta_des.live import LiveSource

    source = LiveSource(scn, prep, [*([log] if log is not None else []), *extra],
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
            with contextlib.suppress(OSError):  # (the terminal gone: the run still finishes)
                self.bar.stop()

    return ProgressSink()


def _print_summary(s: dict[str, Any]) -> None:
    keys = ["scenario", "seed", "planner", "end_reason", "arrived", "tasks_done",
            "makespan_s", "sum_of_costs_s", "deadline_misses", "conflicts", "deadlocks",
            "gridlock", "throughput_per_h", "on_time_rate", "transitions", "events", "wall_s"]
    _print_table(f"summary: {s['scenario']}", {k: s[k] for k in keys if k in s})
    if s.get("branch") is not None:
        from .branching import print_branch

        print_branch(s["branch"])
