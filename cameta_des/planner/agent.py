"""The planners a scenario names (``planner.kind``), called by the engine at every dispatch.

A planner turns (robot, start, goal, deadline) into the route the robot is dispatched on and
emits a :class:`~cameta_des.records.Decision` saying what it weighed:

- ``astar``: the shortest path; conflicts are left to the local planner (the paper's naive
  method). One candidate, its naive ETA; the fleet is not consulted.
- ``cameta``: ``planner.candidates`` diverse routes, the ETA model's prediction of every
  robot's arrival under each (from the state database), the paper's deadline-aware cost
  (or, ``planner.cost: sum``, the summed arrivals).
- ``congestion``: A* where a cell costs more the more robots the state database expects in
  its floor node while this robot is on its way (no learning).
- ``oracle``: as ``cameta``, with arrivals from simulating each candidate forward (slow; the
  upper bound for any ETA model).
- ``pibt``, ``cbs``: the MAPF baselines (:mod:`.mapf`), one joint plan at cell level, each
  robot dispatched on its timed path.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager, nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .. import records as R
from ..engine.ports import FleetView, Planner, RobotView, Trip, TwinFactory
from ..errors import UserError
from ..route import Route, leg_length
from ..routing import Avoid
from ..scenario import MAPF_PLANNERS
from ..types import CellIndex
from .candidates import AVOIDED, candidate_routes
from .lookahead import Lookahead
from .selection import Choice, Rule, choose
from .statedb import Snapshot, StateDB

if TYPE_CHECKING:
    from ..eta.predict import EtaPredictor
    from ..scenario import PlannerConfig, Scenario


def _shortest(world: FleetView, start: CellIndex, goal: CellIndex) -> Route:
    path = world.router.path(start, goal)
    assert path is not None, "goals are checked reachable before the run"
    return world.router.route(path, world.tiles)


def _decide(world: FleetView, robot: RobotView, planner: str, fleet: int, routes: list[Route],
            eta: npt.NDArray[np.float64], choice: Choice, t0: float) -> None:
    """Emit the Decision record (``eta``: (k, fleet + 1), the robot itself last)."""
    if world.wants(R.Decision):
        world.emit(R.Decision(
            world.now(), robot.id, robot.task, robot.leg, planner, fleet,
            tuple(r.nodes for r in routes), tuple(r.cost for r in routes),
            tuple(float(x) for x in eta[:, -1]), tuple(float(x) for x in eta.max(axis=1)),
            choice.cost, choice.late, choice.lateness_s, choice.valid, choice.index,
            (time.perf_counter() - t0) * 1000.0))


def _decide_one(world: FleetView, robot: RobotView, planner: str, fleet: int, route: Route,
                cells: float, deadline: float, after_s: float, t0: float) -> None:
    """The Decision of a planner with one route, arriving after ``cells`` cell lengths."""
    eta = np.array([[world.now() + cells * world.inv_speed]])
    _decide(world, robot, planner, fleet, [route], eta,
            choose(eta, np.array([deadline - after_s])), t0)


class _NothingAhead:
    """A planner that prepares nothing for the trips ahead."""

    def ahead(self, world: FleetView, trips: Sequence[Trip]) -> AbstractContextManager[object]:
        return nullcontext()


class AstarPlanner(_NothingAhead):
    """The shortest path (``astar``)."""

    kind = "astar"

    def route(self, world: FleetView, robot: RobotView, start: CellIndex, goal: CellIndex,
              deadline: float, after_s: float, shortest: Route | None = None,
              avoid: Avoid | None = None) -> Route:
        t0 = time.perf_counter()
        route = shortest if shortest is not None else _shortest(world, start, goal)
        _decide_one(world, robot, self.kind, 0, route, route.cost, deadline, after_s, t0)
        return route


class CandidatePlanner(_NothingAhead):
    """Candidates → every robot's predicted arrival under each → the cheapest valid one.
    Subclasses say how arrivals are predicted (:meth:`arrivals`)."""

    kind = "candidates"

    def __init__(self, k: int, penalty: float, rule: Rule,
                 crowd_weight: float | None = None) -> None:
        self.k = k
        self.penalty = penalty
        self.rule = rule
        self.crowd_weight = crowd_weight  # None: no congestion route among the candidates
        self._ahead: Lookahead | None = None  # the candidates searched ahead, if any

    def route(self, world: FleetView, robot: RobotView, start: CellIndex, goal: CellIndex,
              deadline: float, after_s: float, shortest: Route | None = None,
              avoid: Avoid | None = None) -> Route:
        t0 = time.perf_counter()
        snap = StateDB(world).snapshot(exclude=robot.id)
        routes, prefer = self.weighed(world, snap, start, goal, shortest, avoid)
        tc = np.append(snap.deadlines, deadline - after_s)
        eta = self.arrivals(world, robot, routes, snap, deadline)
        choice = choose(eta, tc, self.rule, prefer)
        self.chosen(choice.index)
        _decide(world, robot, self.kind, len(snap), routes, eta, choice, t0)
        if world.wants(R.EtaPrediction):
            world.emit(R.EtaPrediction(world.now(), robot.id,
                                       (*snap.robots.tolist(), robot.id),
                                       tuple(eta[choice.index].tolist())))
        return routes[choice.index]

    def weighed(self, world: FleetView, snap: Snapshot, start: CellIndex, goal: CellIndex,
                shortest: Route | None = None,
                avoid: Avoid | None = None) -> tuple[list[Route], int]:
        """The candidates, and (``planner.congestion_route``) the congestion planner's route
        among them where it is another; and the index of the default route (the congestion
        route, else the first candidate)."""
        routes = self.candidates(world, start, goal, shortest, avoid)
        if self.crowd_weight is None:
            return routes, 0
        crowded = crowded_route(world, snap, start, goal, routes[0], self.crowd_weight, avoid)
        same = [i for i, r in enumerate(routes) if r.nodes == crowded.nodes]
        if same:
            return routes, same[0]
        return [*routes, crowded], len(routes)

    def candidates(self, world: FleetView, start: CellIndex, goal: CellIndex,
                   shortest: Route | None = None, avoid: Avoid | None = None) -> list[Route]:
        """The routes it weighs: diverse ones (searched ahead, if they were), or the local
        planner's detour and detours of it that keep to ``avoid``."""
        if avoid is None:
            ready = self._ahead.take(start, goal) if self._ahead is not None else None
            return ready if ready is not None else candidate_routes(
                world.router, world.tiles, start, goal, self.k, self.penalty)
        return [r for r in candidate_routes(world.router, world.tiles, start, goal, self.k,
                                            self.penalty, avoid.cells, shortest)
                if r is shortest or avoid.allows(r)]

    def arrivals(self, world: FleetView, robot: RobotView, routes: list[Route], snap: Snapshot,
                 deadline: float) -> npt.NDArray[np.float64]:
        """(k, len(snap) + 1): arrival times (absolute) of the snapshot's robots, then of
        ``robot``, under each candidate."""
        raise NotImplementedError

    def chosen(self, index: int) -> None:
        """Candidate ``index`` is dispatched."""


class CametaPlanner(CandidatePlanner):
    """The paper's planner agent (``cameta``): arrivals from the ETA model."""

    kind = "cameta"

    def __init__(self, predictor: EtaPredictor, k: int, penalty: float, rule: Rule,
                 eta_model: str = "", crowd_weight: float | None = None) -> None:
        super().__init__(k, penalty, rule, crowd_weight)
        self.predictor = predictor
        self.eta_model = eta_model  # the checkpoint's file name (the summary's eta_model)

    @contextmanager
    def ahead(self, world: FleetView, trips: Sequence[Trip]) -> Iterator[object]:
        """The trips' candidates searched ahead by a worker process (:mod:`.lookahead`) on a
        core the prediction leaves idle: where PyTorch may use more than one (a sweep's runs
        have one CPU each, and no idle core)."""
        import torch

        if torch.get_num_threads() < 2:
            yield None
            return
        with Lookahead(world.router, world.tiles, self.k, self.penalty, trips) as look:
            self._ahead = look
            try:
                yield look
            finally:
                self._ahead = None

    def arrivals(self, world: FleetView, robot: RobotView, routes: list[Route], snap: Snapshot,
                 deadline: float) -> npt.NDArray[np.float64]:
        inv = world.inv_speed
        # the model's robot feature: minus the naive time to go (the priority the training
        # runs had; with one deadline for all, the engine's order)
        prio = -snap.lengths * inv
        own = [-leg_length(r) * inv for r in routes]
        pred = self.predictor.predict(snap.legs, prio, routes, own, fleet=len(world.robots),
                                      ids=snap.robots, robot_id=robot.id)
        return world.now() + pred.arrival

    def chosen(self, index: int) -> None:
        self.predictor.commit(index)


class OraclePlanner(CandidatePlanner):
    """``oracle``: arrivals by simulating the world forward under each candidate with the
    same noise streams (:mod:`.oracle`) — slow; the upper bound for any ETA model."""

    kind = "oracle"

    def __init__(self, k: int, penalty: float, rule: Rule, twin_of: TwinFactory,
                 crowd_weight: float | None = None) -> None:
        super().__init__(k, penalty, rule, crowd_weight)
        self.twin_of = twin_of

    def arrivals(self, world: FleetView, robot: RobotView, routes: list[Route], snap: Snapshot,
                 deadline: float) -> npt.NDArray[np.float64]:
        from .oracle import forward_arrivals

        return np.array([forward_arrivals(world, robot, r, deadline, snap.robots, self.twin_of)
                         for r in routes])


class CongestionPlanner(_NothingAhead):
    """A* with a penalty on the floor nodes the fleet is expected to crowd (``congestion``):
    a node's expected occupancy over the time this robot needs, per robot it admits."""

    kind = "congestion"

    def __init__(self, weight: float) -> None:
        self.weight = weight

    def route(self, world: FleetView, robot: RobotView, start: CellIndex, goal: CellIndex,
              deadline: float, after_s: float, shortest: Route | None = None,
              avoid: Avoid | None = None) -> Route:
        t0 = time.perf_counter()
        first = shortest if shortest is not None else _shortest(world, start, goal)
        snap = StateDB(world).snapshot(exclude=robot.id)
        route = crowded_route(world, snap, start, goal, first, self.weight, avoid)
        _decide_one(world, robot, self.kind, len(snap), route, route.cost, deadline, after_s,
                    t0)
        return route


class MapfPlanner:
    """The MAPF baselines (``pibt``, ``cbs``, ``lacam``): as the world is built (or at the
    first dispatch), one joint plan of every robot on the cell grid; each robot is then
    dispatched on its timed path (planned waits included), and the world keeps the plan's
    order of robots through every cell (so at noise 0 the run is the plan; under noise each
    robot keeps its turn). The first decision's latency is the whole plan's."""

    def __init__(self, kind: str, time_limit_s: float, seed: int) -> None:
        self.kind = kind
        self.time_limit_s = time_limit_s
        self.seed = seed
        self.world: FleetView | None = None
        self.routes: list[Route] = []
        self.entries: list[tuple[int, int]] = []  # (robot, node) in the plan's order
        self._told: list[R.Record] = []  # the plan's records, given at the first dispatch
        self.planned_s = 0.0  # the plan's wall-clock seconds (its run counts them)

    @contextmanager
    def ahead(self, world: FleetView, trips: Sequence[Trip]) -> Iterator[None]:
        """Every robot dispatched on its path, the world is given the plan's order of
        robots through every node (a dispatch drops what a robot had of a plan before)."""
        yield
        if self.world is world:
            world.plan_fleet(self.entries)

    def route(self, world: FleetView, robot: RobotView, start: CellIndex, goal: CellIndex,
              deadline: float, after_s: float, shortest: Route | None = None,
              avoid: Avoid | None = None) -> Route:
        if self.world is not world:
            self.plan_ahead(world)
        # the first decision (the plan's records not given yet) takes the plan's time too
        t0 = time.perf_counter() - (self.planned_s if self._told else 0.0)
        for rec in self._told:
            if world.wants(type(rec)):
                world.emit(rec)
        self._told = []
        route = self.routes[robot.id]  # its planned waits count
        _decide_one(world, robot, self.kind, 0, route, sum(route.node_cost), deadline, after_s,
                    t0)
        return route

    def plan_ahead(self, world: FleetView) -> None:
        """Solve the joint plan of ``world``'s fleet now: called as the world is built, before
        the run's outputs are opened, an instance with no solution leaves them as they were.
        Its records are given at the first dispatch."""
        from ..engine.lacam import lacam
        from .mapf import cbs, entries, pibt, timed_route, trim

        t0 = time.perf_counter()
        router, tiles = world.router, world.tiles
        starts = [r.start for r in world.robots]
        goals = world.goals
        if self.kind == "pibt":
            plan, _ = pibt(router, starts, goals, self.seed)  # unfinished robots: below
        elif self.kind == "lacam":
            plan = lacam(router, starts, goals, self.seed, self.time_limit_s)
        else:
            plan = cbs(router, starts, goals, self.time_limit_s)
        routes, left = [], []
        trimmed = [trim(path, g) for path, g in zip(plan, goals, strict=True)]
        node = tiles.cell_node
        self.entries = [(i, int(node[c])) for i, c in entries(trimmed)]
        inv = world.inv_speed
        self._told = [R.JointPlan(world.now(), self.kind,
                                  max((len(p) - 1 for p in trimmed), default=0) * inv,
                                  sum(len(p) - 1 for p in trimmed) * inv)]
        for i, (cells, g) in enumerate(zip(trimmed, goals, strict=True)):
            if cells[-1] != g:  # PIBT ran out of steps: the rest on the shortest path
                rest = router.path(cells[-1], g)
                assert rest is not None
                cells = cells + rest[1:]
                left.append(i)
            routes.append(timed_route(router, tiles, cells))
        self.routes = routes
        self.world = world
        self.planned_s = time.perf_counter() - t0
        if left:
            step = max((len(p) - 1 for p in plan), default=0)
            self._told.append(R.PlanFallback(
                world.now(), self.kind, step, tuple(left),
                f"{self.kind} stalled after {step} steps with {len(left)} of {len(plan)} "
                "robots off their goals (in dead ends they push each other off for ever); "
                "those finish on shortest paths, their conflicts left to the local planner"))


def crowded_route(world: FleetView, snap: Snapshot, start: CellIndex, goal: CellIndex,
                  first: Route, weight: float, avoid: Avoid | None) -> Route:
    """The congestion planner's route: A* where a cell costs ``weight`` times more per robot
    its node is expected to hold, per robot it admits, while this one is on its way
    (``first``, the shortest route, where there is no other)."""
    horizon = max(first.cost * world.inv_speed, 1.0)
    occ = occupancy(snap, world.tiles.n_nodes, world.inv_speed, horizon)
    crowd = weight * occ / np.maximum(world.tiles.capacity, 1)
    extra = crowd[world.tiles.cell_node]
    if avoid is not None:
        extra = extra + AVOIDED * avoid.cells
    path = world.router.path_weighted(start, goal, extra)
    route = world.router.route(path, world.tiles) if path is not None else first
    if avoid is not None and route is not first and not avoid.allows(route):
        route = first
    return route


def occupancy(snap: Snapshot, n_nodes: int, inv_speed: float, horizon: float
              ) -> npt.NDArray[np.float64]:
    """Robots each node is expected to hold on average over the next ``horizon`` seconds,
    from the committed routes at their naive speed."""
    out = np.zeros(n_nodes)
    for leg in snap.legs:
        ends = np.cumsum(leg.node_cost) * inv_speed
        starts = ends - np.asarray(leg.node_cost) * inv_speed
        stay = np.clip(np.minimum(ends, horizon) - starts, 0.0, None)
        np.add.at(out, np.asarray(leg.nodes), stay)
    return out / horizon


def checkpoint_of(scenario: Scenario) -> Path | None:
    """The ETA model a ``cameta`` planner predicts with (None for other planners):
    ``planner.checkpoint``, else the shipped DMS trained at the scenario's tile size, else
    the first shipped (``dms.pt``)."""
    cfg = scenario.planner
    if cfg.kind != "cameta":
        return None
    if cfg.checkpoint is not None:
        return Path(cfg.checkpoint)
    from ..eta.checkpoint import shipped_models, trained_tile_size

    shipped = shipped_models()
    if not shipped:
        raise UserError("planner.kind is cameta, but no ETA model ships with this "
                        "installation: name one with planner.checkpoint")
    return next((p for p in shipped if trained_tile_size(p) == scenario.tiles.size), shipped[0])


def caveats(scenario: Scenario) -> list[str]:
    """What a user should know before trusting the planner on this scenario (the CLI prints
    these as warnings)."""
    path = checkpoint_of(scenario)
    if path is None:
        return []
    from ..eta.checkpoint import trained_tile_size

    trained, size = trained_tile_size(path), scenario.tiles.size
    if size == trained:
        return []
    return [f"planner cameta: its ETA model ({path.name}) was trained on runs at tiles of "
            f"{trained} x {trained} cells; at tiles.size {size} its inputs, and so its ETAs, "
            "are outside what it was trained and evaluated on"]


def rule_of(cfg: PlannerConfig) -> Rule:
    """How a candidate planner costs and compares its candidates."""
    return Rule(cfg.lateness_tolerance_s, cfg.cost, cfg.sum_tolerance_s, cfg.makespan_weight)


def crowd_weight(cfg: PlannerConfig) -> float | None:
    """The congestion route's weight among a candidate planner's routes (None: not there)."""
    return cfg.congestion_weight if cfg.congestion_route else None


def make_planner(scenario: Scenario, inv_speed: float, tiles: Any,
                 twin_of: TwinFactory | None = None) -> Planner:
    """The planner ``scenario.planner`` names (the ETA model is loaded here, once; the oracle
    simulates ahead in worlds ``twin_of`` makes)."""
    cfg = scenario.planner
    path = checkpoint_of(scenario)
    if path is not None:
        from ..eta.checkpoint import load_model
        from ..eta.graph import StaticLayer
        from ..eta.predict import EtaPredictor

        predictor = EtaPredictor(load_model(path), StaticLayer.of(tiles), inv_speed)
        return CametaPlanner(predictor, cfg.candidates, cfg.detour_penalty,
                             rule_of(cfg), path.name, crowd_weight(cfg))
    if cfg.kind == "congestion":
        return CongestionPlanner(cfg.congestion_weight)
    if cfg.kind == "oracle":
        if twin_of is None:
            raise ValueError("the oracle planner simulates ahead: hand it a world factory")
        return OraclePlanner(cfg.candidates, cfg.detour_penalty, rule_of(cfg), twin_of,
                             crowd_weight(cfg))
    if cfg.kind in MAPF_PLANNERS:  # the scenario checked the cell level, one-shot tasks
        return MapfPlanner(cfg.kind, cfg.time_limit_s, scenario.seed)
    return AstarPlanner()


__all__ = ["AstarPlanner", "CametaPlanner", "CandidatePlanner", "CongestionPlanner",
           "MapfPlanner", "OraclePlanner", "caveats", "checkpoint_of", "make_planner",
           "occupancy", "rule_of"]
