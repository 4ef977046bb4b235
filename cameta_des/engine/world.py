"""The world: SimPy environment, tile resources, robots, dispatch, tasks and the watchdog.

Tiles are light capacity resources: a free-slot counter, the set of holders and a priority
heap of waiters per floor node. A request that finds a free slot costs no event; a release
hands the slot straight to the highest-priority waiter the traffic rules let in
(:mod:`.rules`: the corridors' and a joint plan's order of entries). Deadlock checks run when
a request blocks, and again when what a waiting robot waits for changes without its asking
(a corridor side empties, a slot frees next to an unresolved deadlock; see
:mod:`.localplanner` and :mod:`.retries`). A jam too large for that is planned for the whole
fleet, or routed round (:mod:`.congestion`); the watchdog ends a run that cannot finish.
What ends a leg is in :mod:`.legs`; the conflict and wait records in :mod:`.conflicts`.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Callable, Generator, Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import simpy

from .. import records as R
from ..batches import MovesBuffer, SingleMoves
from ..corridors import NONE, Corridors
from ..gridmap import GridMap
from ..route import Route
from ..routing import Router
from ..scenario import MAPF_PLANNERS, Scenario
from ..sinks import Stream
from ..tasks import TaskStream
from ..tiles import TileGraph
from ..types import ARRIVED, MOVING, WAITING, Cell, CellIndex
from . import (
    changes,
    closures,
    conflicts,
    legs,
    lifelong,
    localplanner,
    retries,
    rules,
    watchdog,
)
from .clock import Clock
from .lifelong import Task
from .robot import GRANTED, ForcedWaits, Robot

if TYPE_CHECKING:
    from .ports import Planner


CLOSED_SLOTS = 1 << 30  # taken off a closed node's free slots: no robot finds one again


@dataclass
class Counters:
    transitions: int = 0
    conflicts: int = 0
    deadlocks: int = 0
    reroutes: int = 0
    arrivals: int = 0
    tasks_done: int = 0


class World:
    """One simulation run. Build it, call :meth:`run`, read the records from the sinks."""

    def __init__(self, scenario: Scenario, grid: GridMap, tiles: TileGraph, router: Router,
                 starts: Sequence[CellIndex], goals: Sequence[CellIndex] | None,
                 stream: Stream, planner: Planner | None = None) -> None:
        self.scenario = scenario
        self.grid = grid
        self.tiles = tiles
        self.router = router
        self.planner = planner  # None: dispatch on the routes given (shortest paths)
        self.env = simpy.Environment()
        self.clock = Clock(self.env)
        self.inv_speed = 1.0 / scenario.fleet.speed_cells_s
        self.wait_s = scenario.wait_s
        self.lookahead = scenario.fleet.lookahead
        self.xy: list[Cell] = grid.cell_xy
        n_nodes = tiles.n_nodes
        self.capacity: list[int] = tiles.capacity.tolist()
        self.free: list[int] = list(self.capacity)
        self.holders: list[set[int]] = [set() for _ in range(n_nodes)]
        self.waiters: list[list[tuple[tuple[float, int], int]]] = [[] for _ in range(n_nodes)]
        self.node_cells: list[list[int]] = tiles.cells_of
        # closed nodes (the scenario's changes): no robot is let in; the moves the plans of
        # several robots may make (the neighbours of each node, closed ones left out)
        self.closed: list[bool] = [False] * n_nodes
        self.open_neighbours: Sequence[Sequence[int]] = tiles.neighbours
        self.corridors = Corridors(tiles.neighbours, tiles.capacity,
                                   rules=scenario.planner.kind not in MAPF_PLANNERS)
        # nodes whose grants follow the traffic rules: corridors, gates, joint plans' nodes
        self.special = list(self.corridors.special)
        self.order: dict[int, deque[int]] = {}  # node -> robots to enter it, in a plan's order
        self.planned: dict[int, list[int]] = {}  # robot -> the plan's nodes it is to enter
        self.fleet_plan: set[int] = set()  # robots on a plan of the whole fleet (congestion)
        self.plan_credit = 0.0  # what fleet plans added to the remaining route length (cells)
        self.fleet_plans = 0  # plans of the whole fleet made (congestion.plan_fleet)
        self.events = 0
        self.count = Counters()
        self.reason = ""
        # unresolved deadlocks: the robots they were found from, those to try at the next step
        # and, per node, those that a free slot there wakes
        self.stalled: set[int] = set()
        self.stuck: set[int] = set()
        self.watch: dict[int, set[int]] = {}
        self._rechecks: set[int] = set()
        self._admits: set[int] = set()  # nodes whose free slots go to their waiters soon
        self._rechecking = False
        self.promised: dict[int, int] = {}  # node -> robot a yielding robot made way for
        # node -> deadlocks there since the fleet last made progress, and the robots in them
        self.trouble: dict[int, int] = {}
        self.involved: dict[int, set[int]] = {}
        self._retrying = False
        # holds of a node without a move (forced waits, a service): the longest yet, and when
        # the last under way ends (the watchdog allows for them)
        self.hold_max = 0.0
        self.hold_end = 0.0
        self._stop = self.env.event()
        self.connect(stream)
        # requests for full nodes at this instant: (robot, node, holders), judged at its end
        self._asked: list[tuple[int, int, tuple[int, ...]]] = []
        seed = scenario.seed
        p = scenario.noise.forced_wait_prob
        self.robots = [Robot(self, rid, s, ForcedWaits(p, seed * 1_000_003 + rid + 1))
                       for rid, s in enumerate(starts)]
        self.forced_p = p  # the forced waits' probability now (a robot joining draws at it)
        self.gone: set[int] = set()  # robots taken off the floor (a smaller fleet)
        # the fleet's size changes still to come: a one-shot run is not done before them
        self.resizes = sum(1 for c in scenario.changes if c.robots is not None)
        self.one_shot = goals is not None
        # one-shot, fleet.at_goal stay: a robot parks on its goal (holding it) and, made to
        # step aside, comes back; the run is done when every robot is on its goal at once
        self.stay = self.one_shot and scenario.at_goal == "stay"
        self.on_goal: set[int] = set()
        self._asides: dict[int, int] = {}  # robot -> times it stepped aside off its goal
        # one robot a cell, 8-connected: a diagonal move sweeps its square's two other cells, no
        # robot takes the square's other diagonal meanwhile (MAPF's crossing conflict); per
        # cell entered diagonally: the cell it came from, when the move ends, the robot
        self.crossing = tiles.size == 1 and tiles.connectivity == 8 and max(
            self.capacity, default=1) == 1
        self._diagonals: dict[int, tuple[int, float, int]] = {}
        self._goals = list(goals) if goals is not None else []
        self.tasks: list[Task] = []
        self.stations: list[CellIndex] = []  # lifelong: where tasks start and end
        self.queue: deque[int] = deque()
        # one-shot robots not dispatched yet (they start at once): their shortest routes
        self.pending: dict[int, tuple[Route, float]] = {}

    def connect(self, stream: Stream) -> None:
        """Send the records to ``stream`` (a World built before its run's sinks are opened,
        e.g. so that a signal can end the building of a huge map at once, is connected then)."""
        self.stream = stream
        self._want = {cls: stream.wants(cls) for cls in R.RECORD_TYPES}
        # the hot kinds go into the stream's column buffer, the other per-event kinds straight
        # to their subscriber (None: nobody wants them)
        moves: MovesBuffer | SingleMoves | None = stream.moves
        if moves is None:
            moves = SingleMoves(*(stream.emitter(cls) for cls in R.HOT))
        self.on_enter: Callable[[float, int, int, int, Cell], None] | None = (
            moves.enter if stream.wants(R.Enter) else None)
        self.on_leave: Callable[[float, int, int], None] | None = (
            moves.leave if stream.wants(R.Leave) else None)
        self._on_reserve: Callable[[float, int, int], None] | None = (
            moves.reserve if stream.wants(R.Reserve) else None)
        self._on_conflict: Callable[[float, int, int, tuple[int, ...]], None] | None = (
            moves.conflict if stream.wants(R.Conflict) else None)
        self._on_wait: Callable[[float, int, int, float, float], None] | None = (
            moves.wait if stream.wants(R.Wait) else None)
        self._on_forced = stream.emitter(R.ForcedWait)
        self.on_deadlock = stream.emitter(R.Deadlock)

    @property
    def goals(self) -> list[CellIndex]:
        """Every robot's goal (one-shot runs; empty for lifelong ones)."""
        return self._goals

    # -- records -----------------------------------------------------------------------------
    def now(self) -> float:
        """The simulated time."""
        return self.clock.now()

    def wants(self, cls: type[R.Record]) -> bool:
        return self._want[cls]

    def emit(self, record: R.Record) -> None:
        self.stream.emit(record)

    def path_xy(self, cells: Sequence[int]) -> tuple[Cell, ...]:
        xy = self.xy
        return tuple(xy[c] for c in cells)

    # -- resources -------------------------------------------------------------------------
    def try_take(self, robot: Robot, node: int) -> bool:
        if self.free[node] > 0:
            self.free[node] -= 1
            self.holders[node].add(robot.id)
            return True
        return False

    def release(self, robot: Robot, node: int) -> None:
        self.holders[node].discard(robot.id)
        if self.on_leave is not None:
            self.on_leave(self.env.now, robot.id, node)
        if robot.handed == node:  # its slot was handed over in a rotation
            robot.handed = -1
            return
        heap = self.waiters[node]
        if heap and not self.closed[node]:
            rid = self.promised.pop(node, -1)
            if rid >= 0 and self.robots[rid].waiting_for == node and (
                    not self.special[node] or rules.allows(self, self.robots[rid], node)):
                self._unqueue(self.robots[rid], node)
            elif not self.special[node]:
                _, rid = heapq.heappop(heap)
            else:
                rid = rules.first_allowed(self, node)
                if rid >= 0:
                    self._unqueue(self.robots[rid], node)
            if rid >= 0:
                self._grant(self.robots[rid], node)
                return
        self.free[node] += 1
        if node in self.watch:
            self.wake(node)
        if heap and self.special[node]:
            self.admit(node)

    def _grant(self, w: Robot, node: int) -> None:
        self.holders[node].add(w.id)
        self.corridors.unwait(w.id, w.node, node)
        self.corridors.enter(w.id, w.node, node)
        w.waiting_for = -1
        w.state = MOVING
        self.trigger(w.event, GRANTED)

    def admit(self, node: int) -> None:
        """Give ``node``'s free slots to the robots queued for it that may go in now."""
        while self.free[node] > 0 and self.waiters[node]:
            rid = rules.first_allowed(self, node)
            if rid < 0:
                return
            w = self.robots[rid]
            self._unqueue(w, node)
            self.free[node] -= 1
            self._grant(w, node)

    def crossed(self, robot: Robot, old: int, node: int) -> None:
        """``robot`` moved from ``old`` into ``node``, one of them a corridor node, a gate or
        a node of a joint plan."""
        order = self.order.get(node)
        if order and order[0] == robot.id:
            order.popleft()
            mine = self.planned[robot.id]
            mine.remove(node)
            if not mine:  # through its plan: the local planner's again
                del self.planned[robot.id]
                self.fleet_plan.discard(robot.id)
            if not order:
                del self.order[node]
                self.special[node] = self.corridors.special[node]
            if self.waiters[node]:
                self.admit(node)
        self._emptied(self.corridors.moved(robot.id, old, node))

    def plan(self, moves: Sequence[tuple[int, int]]) -> None:
        """A joint plan's moves ``(robot, node)``, in order: each node is entered in that order
        (others keep out of it until the plan has gone through)."""
        for rid, node in moves:
            self.order.setdefault(node, deque()).append(rid)
            self.planned.setdefault(rid, []).append(node)
            self.special[node] = True

    def plan_fleet(self, moves: Sequence[tuple[int, int]]) -> None:
        """A planner's joint plan (MAPF): :meth:`plan`, its robots kept to it."""
        self.plan(moves)
        self.fleet_plan.update({rid for rid, _ in moves})

    def unplan(self, rid: int) -> None:
        """Drop what is left of a robot's joint plan (it got another route, or arrived); the
        robots queued for its nodes may go in at this instant, after what happens now."""
        nodes = self.planned.pop(rid, None)
        self.fleet_plan.discard(rid)
        if not nodes:
            return
        for node in set(nodes):
            order = self.order[node]
            kept = deque([r for r in order if r != rid])
            if kept:
                self.order[node] = kept
            else:
                del self.order[node]
                self.special[node] = self.corridors.special[node]
            if self.waiters[node]:
                self._admits.add(node)
        if self._admits and not self._rechecking:
            self._rechecking = True
            self.env.process(retries.recheck(self))

    def _emptied(self, c: int, later: bool = False) -> None:
        """A robot is no longer counted in corridor ``c``: the robots waiting at its ends may
        go in now (``later``: at this instant, after what is happening now), or (those who
        waited for it) be stuck for another reason."""
        if c == NONE:
            return
        corr = self.corridors
        if later:
            self._admits.update(corr.ends(c))
        else:
            for end in corr.ends(c):
                if self.waiters[end]:
                    self.admit(end)
        for side in corr.waiting[c]:
            self._rechecks.update(side)
        if (self._rechecks or self._admits) and not self._rechecking:
            self._rechecking = True
            self.env.process(retries.recheck(self))

    def trigger(self, ev: Any, value: str) -> None:
        """``ev.succeed(value)`` for a robot's wait event."""
        self.clock.succeed(ev, value)

    def block(self, robot: Robot, node: int) -> Any:
        """``robot`` wants ``node`` (full): returns the event it waits on in the queue, or
        None if its request closed a wait-for cycle and it moves on at once."""
        if self.closed[node]:
            return closures.go_round(self, robot, node)
        now = self.clock.now()
        conflicts.asked(self, robot, node)
        robot.state = WAITING
        robot.waiting_for = robot.wait_node = node
        robot.wait_since = now
        robot.event = None  # not queued (yet)
        # a wait-for cycle through it needs a robot queued for its own node
        if self.waiters[robot.node] and localplanner.break_cycle(self, robot):
            return None
        ev = robot.event = robot.wait_event
        self.clock.rearm(ev)  # one wait event per robot
        heapq.heappush(self.waiters[node], (robot.key, robot.id))
        if robot.id in self.fleet_plan:
            return ev  # the plan cannot deadlock: it waits its turn
        if self.special[node]:
            self.corridors.wait(robot.id, robot.node, node)
            if rules.ruled_out(self, robot, node) and localplanner.around(self, robot, node):
                return ev  # (triggered: it goes along its detour)
        if self.capacity[node] == 1 and self.capacity[robot.node] >= 2 and all(
                self.robots[h].state == WAITING for h in self.holders[node]) \
                and localplanner.around(self, robot, node):
            return ev  # a narrow spot held by a waiting robot: round it, from an open node
        localplanner.on_stuck(self, robot)
        return ev

    def close(self, nodes: Sequence[int]) -> list[int]:
        """Let no robot into ``nodes`` from now on (those holding them leave as they would);
        returns those newly closed. Its free slots are never above 0 again, no route enters
        its cells."""
        new = sorted({v for v in nodes if not self.closed[v]})
        for v in new:
            self.closed[v] = True
            self.free[v] -= CLOSED_SLOTS
        if new:
            closed, routed = self.closed, self.router.closed
            cells = [c for v in new for c in self.node_cells[v] if not routed[c]]
            if cells:  # (a twin of this world shares its router)
                self.router.close(cells)
            self.open_neighbours = [[m for m in nb if not closed[m]]
                                    for nb in self.tiles.neighbours]
        return new

    def cancel_wait(self, robot: Robot) -> None:
        if robot.waiting_for >= 0:
            self._unqueue(robot, robot.waiting_for)
            self.corridors.unwait(robot.id, robot.node, robot.waiting_for)
        robot.waiting_for = -1

    def _unqueue(self, robot: Robot, node: int) -> None:
        heap = self.waiters[node]
        heap.remove((robot.key, robot.id))
        heapq.heapify(heap)


    # -- dispatch ----------------------------------------------------------------------------
    def dispatch(self, robot: Robot, route: Route, goal: int, task: int, leg: str,
                 deadline: float, eta_after_s: float = 0.0) -> None:
        """Give ``robot`` a new route (it is in ``route.nodes[0]``) and its priority."""
        now = self.env.now
        naive = route.planned * self.inv_speed  # (a joint plan's waits included)
        robot.route = route
        robot.i = 0
        robot.ahead = 0
        robot.goal = goal
        robot.task = task
        robot.leg = leg
        robot.deadline = deadline
        robot.after_s = eta_after_s
        eta = now + naive + eta_after_s
        buffer = (deadline - eta) if math.isfinite(deadline) else -eta
        robot.key = (buffer, robot.id)
        robot.state = MOVING
        self.unplan(robot.id)
        self._emptied(self.corridors.start(robot.id, route.nodes))
        if self._want[R.Dispatch]:
            self.emit(R.Dispatch(now, robot.id, task, leg, self.xy[route.cells[0]],
                                 self.xy[goal], self.path_xy(route.cells), route.nodes,
                                 route.cost, naive, deadline, buffer))

    def idle_in(self, node: int) -> None:
        """A robot now idles in ``node``: robots already queued there may be deadlocked on
        it (a holder that will not move), which their own request could not see."""
        heap = self.waiters[node]
        if heap:
            localplanner.on_block(self, self.robots[min(heap)[1]])

    def held(self, seconds: float) -> None:
        """A robot holds its node ``seconds`` without moving (a forced wait, a service)."""
        if seconds > self.hold_max:
            self.hold_max = seconds
        end = self.env.now + seconds
        if end > self.hold_end:
            self.hold_end = end

    def arrive(self, robot: Robot) -> Generator[Any, Any, None]:
        """The end of a robot's leg (:func:`.legs.arrive`)."""
        return legs.arrive(self, robot)

    # -- running -----------------------------------------------------------------------------
    def place(self, absent: frozenset[int] = frozenset()) -> None:
        """Put every robot on its start node (capacities were respected when drawing), but
        the robots ``absent`` (a copy of a one-shot run: those that have arrived and left)."""
        for robot in self.robots:
            if robot.id in absent:
                continue
            node = int(self.tiles.cell_node[robot.start])
            ok = self.try_take(robot, node)
            assert ok, "start placement exceeds a node's capacity"
            if self.on_enter is not None:
                self.on_enter(0.0, robot.id, node, -1, self.xy[robot.start])

    def dispatch_one_shot(self, routes: Sequence[Route], deadlines: Sequence[float]) -> None:
        """Dispatch every robot, in id order, on the planner's route (``routes``: the
        shortest paths, the planner's first candidates)."""
        planner = self.planner
        self.pending = {r.id: (route, deadline)
                        for r, route, deadline in zip(self.robots, routes, deadlines, strict=True)}
        trips = [(r.start, self._goals[r.id]) for r in self.robots]
        with nullcontext() if planner is None else planner.ahead(self, trips):
            for robot, route, deadline in zip(self.robots, routes, deadlines, strict=True):
                del self.pending[robot.id]
                goal = self._goals[robot.id]
                if planner is not None:
                    robot.task, robot.leg = robot.id, "goal"
                    route = planner.route(self, robot, robot.start, goal, deadline, 0.0, route)
                self.dispatch(robot, route, goal, robot.id, "goal", deadline)

    def run(self, task_stream: TaskStream | None = None) -> str:
        """Run to the end (all arrived, ``run.until_s``, or gridlock); returns the reason."""
        env = self.env
        for robot in self.robots:
            robot.proc = env.process(robot.process())
        if task_stream is not None:
            self.stations = list(task_stream.stations)
            env.process(lifelong.task_source(self, task_stream))
        env.process(watchdog.watch(self))
        if self.scenario.planner.kind not in MAPF_PLANNERS:  # (their plan orders every robot)
            env.process(watchdog.unjam(self))
        if self._want[R.Metrics]:
            env.process(watchdog.report_metrics(self))
        env.process(self._timer())
        if self.scenario.changes:
            env.process(changes.scheduled(self))
        if self.one_shot and self.fleet_done():  # (no robots)
            self._finish("done")
        env.run(until=self._stop)
        return self.reason

    def fleet_done(self) -> bool:
        """One-shot: every robot left on the floor has arrived (parking: is on its goal),
        and no change of the fleet's size is to come."""
        done = len(self.on_goal) if self.stay else self.count.arrivals
        return not self.resizes and done == len(self.robots) - len(self.gone)

    def stop(self, reason: str = "stopped") -> None:
        self._finish(reason)

    def _finish(self, reason: str) -> None:
        if not self._stop.triggered:
            self.reason = reason
            self._stop.succeed()

    def _timer(self) -> Generator[Any, Any, None]:
        yield self.env.timeout(self.scenario.run.until_s)
        self._finish("until")

    def lifelong_done(self) -> bool:
        return (not self.one_shot and self.env.now > self.scenario.tasks.duration_s
                and all(t.done_s is not None for t in self.tasks))

    def remaining(self) -> float:
        """The unfinished robots' remaining route lengths, added up (cells)."""
        total = 0.0
        for r in self.robots:
            route = r.route
            if r.state != ARRIVED and route is not None:
                total += route.length - route.done[r.i]
        return total

    def watch_knot(self, robot: Robot, knot: list[Robot]) -> None:
        """An unresolved deadlock is tried again when a slot frees in or next to its nodes
        (where a robot of it could step), and in any case every ``retries.RETRY_EVERY`` step
        times."""
        watch = self.watch
        neighbours = self.tiles.neighbours
        nodes = {r.node for r in knot}
        for node in list(nodes):
            nodes.update(neighbours[node])
        for node in nodes:
            watch.setdefault(node, set()).add(robot.id)
        self.stalled.add(robot.id)
        self.ensure_retry()

    def wake(self, node: int) -> None:
        """A slot of ``node`` is free: the deadlocks watching it are tried at the next step."""
        self.stuck.update(self.watch.pop(node))

    def ensure_retry(self) -> None:
        if not self._retrying:
            self._retrying = True
            self.env.process(retries.retry(self))


__all__ = ["Counters", "World"]
