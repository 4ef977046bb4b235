"""From a scenario to a finished run: map, tiles, tasks, routes, world, summary."""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import __version__
from . import records as R
from .engine import World, closures
from .engine.ports import FleetView, Planner, TwinFactory
from .errors import KeyedTaskError, TaskError
from .floor import load_grid, make_tiles
from .gridmap import GridMap
from .movingai import load_scen
from .planner.agent import make_planner
from .route import Route
from .routing import Router
from .scenario import Scenario
from .sinks import Sink, Stream
from .summary import SummarySink
from .tasks import (
    TaskStream,
    check_cells,
    components,
    random_one_shot,
    random_starts,
    scen_one_shot,
)
from .tiles import TileGraph, admits, narrow_cells
from .types import CellIndex


@dataclass
class Prepared:
    """Everything a run needs before the clock starts."""

    scenario: Scenario
    grid: GridMap
    tiles: TileGraph
    router: Router
    starts: list[CellIndex]
    goals: list[CellIndex] | None
    routes: list[Route]
    deadlines: list[float]
    stations: list[CellIndex]
    plan_s: float


def task_seed(scenario: Scenario) -> int:
    """The seed the tasks are drawn from: ``tasks.seed``, or the scenario's seed."""
    return scenario.tasks.seed if scenario.tasks.seed is not None else scenario.seed


def prepare(scenario: Scenario) -> Prepared:
    """Load the map, cut tiles, draw or read tasks and plan the first routes."""
    grid = load_grid(scenario.map, scenario.seed)
    tiles = make_tiles(scenario, grid)
    # the engine's tables of the map, built here (a signal ends preparing at once; inside the
    # World's compiled construction it would wait for the end)
    _tables = grid.cell_xy, tiles.cells_of
    conn = scenario.map.connectivity
    router = Router(grid, conn, narrow=narrow_cells(tiles))
    cfg = scenario.tasks
    rng = np.random.default_rng([task_seed(scenario), 0x7A5])
    if cfg.kind == "lifelong":
        labels = components(grid, conn)
        main = labels == np.bincount(labels).argmax()
        starts = random_starts(tiles, scenario.fleet.robots, rng, allowed=main)
        stations = _stations(scenario, grid, main)
        closures.check(scenario.changes, grid, tiles, None, stations,
                       cfg.stations == "random")
        return Prepared(scenario, grid, tiles, router, starts, None, [], [], stations, 0.0)
    if cfg.scen is not None:
        entries = load_scen(cfg.scen, grid)
        placement = scen_one_shot(grid, tiles, conn, entries, scenario.robots, str(cfg.scen))
    else:
        placement = random_one_shot(grid, tiles, conn, scenario.fleet.robots, rng)
    if scenario.at_goal == "stay":  # parked on its goal, a robot keeps every other off it
        first: dict[CellIndex, int] = {}
        for i, goal in enumerate(placement.goals):
            j = first.setdefault(goal, i)
            if j != i:
                raise KeyedTaskError(
                    f"tasks: robots {j} and {i} share the goal {list(grid.cell_of(goal))}, and "
                    f"fleet.at_goal is stay ({scenario.planner.kind}): expected a goal of "
                    "its own for each robot (or fleet.at_goal: leave)")
    closures.check(scenario.changes, grid, tiles, placement.goals, [], False)
    t0 = time.perf_counter()
    paths = router.paths(list(zip(placement.starts, placement.goals, strict=True)))
    routes: list[Route] = []
    for i, p in enumerate(paths):
        if p is None:
            s, g = grid.cell_of(placement.starts[i]), grid.cell_of(placement.goals[i])
            raise TaskError(f"robot {i}: goal {list(g)} cannot be reached from {list(s)}")
        routes.append(router.route(p, tiles))
    plan_s = time.perf_counter() - t0
    inv = 1.0 / scenario.fleet.speed_cells_s
    if cfg.deadline_s is not None:
        deadlines = [cfg.deadline_s] * len(routes)
    elif cfg.deadline_slack is not None:
        deadlines = [cfg.deadline_slack * r.cost * inv for r in routes]
    else:
        deadlines = [math.inf] * len(routes)
    return Prepared(scenario, grid, tiles, router, list(placement.starts),
                    list(placement.goals), routes, deadlines, [], plan_s)


def _stations(scenario: Scenario, grid: GridMap, main: np.ndarray) -> list[CellIndex]:
    st = scenario.tasks.stations
    if st == "random":
        return np.flatnonzero(main).tolist()
    if st == "map":
        if not grid.stations:
            raise KeyedTaskError(f"tasks.stations is 'map', but map {grid.name} has no stations "
                                 "(use tasks.stations: random, or a list of [x, y] cells)")
        cells = check_cells(grid, list(grid.stations), "map stations")
    else:
        cells = check_cells(grid, [tuple(c) for c in st], "tasks.stations")  # type: ignore[misc]
    if len(set(cells)) < 2:
        raise KeyedTaskError("tasks.stations: a lifelong run needs at least two distinct "
                             "stations")
    off = [grid.cell_of(c) for c in cells if not main[c]]
    if off:
        raise TaskError(f"tasks.stations: station {list(off[0])} cannot be reached from the "
                        "main floor area")
    return cells


@dataclass
class RunResult:
    summary: dict[str, Any]
    reason: str
    world: World
    plan_s: float
    sim_cpu_s: float
    wall_s: float


class StopSwitch:
    """Stops a running simulation cleanly from a signal handler: the run ends ``stopped`` at
    the current simulated time, with its records, summary and log complete. Before the clock
    runs (preparing, dispatching) the caller's handler raises ``KeyboardInterrupt`` instead,
    and a planner asked for a route while a stop is requested raises it too (a run in a
    worker thread, which no signal reaches): a dispatch stopped so ends the run at time 0."""

    def __init__(self) -> None:
        self.world: World | None = None
        self.requested = False
        # while the World is built (compiled code: a handler runs only after it) a request
        # waits for it to be built, and the run then ends stopped at time 0
        self.building = False

    @property
    def running(self) -> bool:
        """Whether the clock runs (a request then stops the world where it is)."""
        return self.world is not None

    def request(self) -> None:
        self.requested = True
        if self.world is not None:
            self.world.stop("stopped")


class _Stoppable:
    """A planner that stops the dispatch when a stop is requested."""

    def __init__(self, planner: Planner, switch: StopSwitch) -> None:
        self.planner = planner
        self.switch = switch
        self.kind = planner.kind

    def route(self, world: FleetView, robot: Any, start: CellIndex, goal: CellIndex,
              deadline: float, after_s: float, shortest: Route | None = None,
              avoid: Any = None) -> Route:
        if self.switch.requested and not self.switch.running:
            raise KeyboardInterrupt
        return self.planner.route(world, robot, start, goal, deadline, after_s, shortest,
                                  avoid)

    def ahead(self, world: FleetView, trips: Any) -> Any:
        return self.planner.ahead(world, trips)


@contextlib.contextmanager
def _frozen_heap() -> Iterator[None]:
    """What exists on entry (map, tiles, routes, the modules) lives through the run: the
    collector leaves it out of its full passes, which would otherwise cost 40-140 ms each (the
    dispatch alone allocates enough to set one off when its records are built for a log)."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


@contextlib.contextmanager
def _uncollected() -> Iterator[None]:
    """No collection while the World is built: its millions of small containers (one set and
    list per node) would set off full passes over the map's tables (2-7 x the time on a
    4096 x 4096 map)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def twin_factory(prep: Prepared) -> TwinFactory:
    """New Worlds on ``prep``'s floor (what a planner that simulates ahead is handed)."""
    def twin(scenario: Scenario, starts: list[CellIndex], stream: Stream) -> World:
        return World(scenario, prep.grid, prep.tiles, prep.router, starts, None, stream)
    return twin


def scenario_planner(scenario: Scenario, prep: Prepared) -> Planner:
    """The planner the scenario names, for a run on ``prep``."""
    return make_planner(scenario, 1.0 / scenario.fleet.speed_cells_s, prep.tiles,
                        twin_factory(prep))


def build_world(scenario: Scenario, prep: Prepared, planner: Planner | None = None) -> World:
    """The World of a prepared run, not yet connected to its records' sinks: built (it may
    take seconds on a huge map) before any output is opened, then handed to :func:`simulate`
    (``planner``: None makes the scenario's)."""
    if planner is None:
        planner = scenario_planner(scenario, prep)
    with _uncollected():
        world = World(scenario, prep.grid, prep.tiles, prep.router, prep.starts, prep.goals,
                      Stream(), planner)
    plan_ahead = getattr(planner, "plan_ahead", None)  # (a joint plan: solved before any
    if plan_ahead is not None:                         # output is opened)
        plan_ahead(world)
    return world


def simulate(scenario: Scenario, sinks: Iterable[Sink] = (),
             prepared: Prepared | None = None, switch: StopSwitch | None = None,
             planner: Planner | None = None, world: World | None = None) -> RunResult:
    """Run ``scenario`` to the end, feeding every record to ``sinks`` and the summary
    (``planner``: one :func:`scenario_planner` built beforehand, e.g. to check a checkpoint before
    any output is opened; ``world``: one :func:`build_world` built from ``prepared``)."""
    wall0 = time.perf_counter()
    prep = prepared if prepared is not None else prepare(scenario)
    summary = SummarySink()
    stream = Stream([summary, *sinks])
    # a world built beforehand: what its joint plan took counts as the run's, as it does
    # when the world is built here
    ahead = 0.0 if world is None else float(getattr(world.planner, "planned_s", 0.0))
    if world is None:
        if switch is not None:
            switch.building = True  # until the run's try below, which ends it cleanly
        world = build_world(scenario, prep, planner)
    wall0 -= ahead
    eta_model = str(getattr(world.planner, "eta_model", ""))  # (a predicting planner's model)
    if switch is not None and world.planner is not None:
        world.planner = _Stoppable(world.planner, switch)
    world.connect(stream)
    stream.emit(R.RunStart(0.0, scenario.name, scenario.seed, scenario.planner.kind,
                           len(prep.starts), prep.grid.width, prep.grid.height,
                           scenario.tiles.size, prep.tiles.n_nodes, scenario.tasks.kind,
                           admits(prep.tiles, scenario.tiles.describe()),
                           scenario.tasks.duration_s if prep.goals is None else 0.0,
                           scenario.at_goal, scenario.fleet.speed_cells_s, eta_model))
    cpu0 = time.process_time()
    with _frozen_heap():
        try:
            if switch is not None:
                switch.building = False  # a request made meanwhile stops the dispatch
            world.place()
            task_stream = None
            if prep.goals is not None:
                world.dispatch_one_shot(prep.routes, prep.deadlines)
            else:
                task_stream = TaskStream(prep.stations, scenario.tasks.rate_per_s,
                                         np.random.default_rng([task_seed(scenario), 0x7A5C]))
            if switch is not None:
                switch.world = world
                if switch.requested:
                    world.stop("stopped")
            cpu0 = time.process_time()
            reason = world.run(task_stream)
        except KeyboardInterrupt:  # stopped while dispatching (or by a signal's handler)
            world.reason = reason = "stopped"
        finally:
            sim_cpu = time.process_time() - cpu0
            stream.emit(R.RunEnd(world.env.now, world.reason or "stopped",
                                 world.count.transitions, world.events))
    wall = time.perf_counter() - wall0
    result = summary.summary(__version__, wall)
    stream.close()
    return RunResult(result, reason, world, prep.plan_s, sim_cpu, wall)


__all__ = [
    "Prepared",
    "RunResult",
    "StopSwitch",
    "build_world",
    "prepare",
    "scenario_planner",
    "simulate",
    "twin_factory",
]
