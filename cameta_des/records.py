"""The typed record stream: what the engine emits, sinks consume, and logs store.

Each record is a slotted dataclass with a ``kind`` (its topic name). Records are values: a
sink must not change one. They are not frozen because a frozen dataclass costs about four
times as much to build (0.55 against 0.14 µs). Times are simulated seconds; robots, nodes and
tasks are ids; cells are ``(x, y)`` with y = row from the top. Adding a record kind means
adding one class here and listing it in :data:`RECORD_TYPES`.

The kinds the engine makes at every move (:data:`HOT`: enter, leave, reserve, conflict, wait)
travel as *batches* wherever a sink reads batches: a :class:`Moves` record holds, by column,
the hot records emitted since the last record of another kind, within one simulated second.
The stream stays in order: a batch stands where its rows were emitted. A sink that asks for a
hot kind but not for batches is handed that kind's records one by one, in the same order
(:func:`expand`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

from .types import Cell, NodeId, RobotId


@dataclass(slots=True)
class Record:
    """Base of every record: the simulated time ``t`` it happened at."""

    kind: ClassVar[str] = "record"
    t: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(slots=True)
class RunStart(Record):
    """The run begins: what is simulated."""

    kind: ClassVar[str] = "run_start"
    scenario: str
    seed: int
    planner: str
    robots: int
    width: int
    height: int
    tile_size: int
    nodes: int
    task_kind: str
    capacity: str  # what each floor node admits, in words
    tasks_until_s: float = 0.0  # lifelong: tasks are released until then (tasks.duration_s)
    at_goal: str = "leave"  # one-shot: a robot at its goal leaves the floor, or stays on it
    speed_cells_s: float = 1.0  # the fleet's speed (a move of one cell length takes 1 / it)
    eta_model: str = ""  # the ETA model a predicting planner uses (its file name; "": none)


@dataclass(slots=True)
class TaskCreated(Record):
    """A lifelong task is released into the queue."""

    kind: ClassVar[str] = "task_created"
    task: int
    pickup: Cell
    drop: Cell
    deadline_s: float


@dataclass(slots=True)
class Dispatch(Record):
    """A robot gets a route towards ``goal`` (its task's next leg)."""

    kind: ClassVar[str] = "dispatch"
    robot: RobotId
    task: int
    leg: str  # "goal" (one-shot), "pickup" or "drop" (lifelong)
    start: Cell
    goal: Cell
    path: tuple[Cell, ...]
    route: tuple[NodeId, ...]
    path_cost: float
    naive_eta_s: float
    deadline_s: float
    priority: float


@dataclass(slots=True)
class Decision(Record):
    """The planner agent's choice at a dispatch: its candidate routes, what it predicted under
    each (this robot's arrival, the fleet's last arrival, who would be late), the costs, their
    validity and the one chosen (the :class:`Dispatch` that follows carries its route)."""

    kind: ClassVar[str] = "decision"
    robot: RobotId
    task: int
    leg: str
    planner: str
    fleet: int  # other robots on a route that the prediction covered
    routes: tuple[tuple[NodeId, ...], ...]  # each candidate's floor nodes
    path_cost: tuple[float, ...]  # cell lengths
    eta_s: tuple[float, ...]  # this robot's predicted arrival (simulated time)
    makespan_s: tuple[float, ...]  # the fleet's predicted last arrival
    cost: tuple[float, ...]  # each candidate's cost (planner.cost: the paper's, or the sum)
    late: tuple[int, ...]  # robots predicted to miss their deadline
    lateness_s: tuple[float, ...]  # their total predicted lateness
    valid: tuple[bool, ...]  # nobody late
    chosen: int
    latency_ms: float  # wall-clock time the decision took


@dataclass(slots=True)
class EtaPrediction(Record):
    """What a predicting planner foresaw at a dispatch, under the route it chose: when each
    robot it predicted reaches the end of its current leg (simulated time; the robot being
    dispatched last). Held against the arrivals: the summary's ``eta_error``."""

    kind: ClassVar[str] = "eta_prediction"
    robot: RobotId
    robots: tuple[RobotId, ...]
    eta_s: tuple[float, ...]


@dataclass(slots=True)
class JointPlan(Record):
    """The joint plan of every robot (``pibt``, ``cbs``, ``lacam``), made at the first
    dispatch: its makespan and sum of costs as MAPF counts them (each robot's last arrival
    on its goal), in seconds at the fleet's speed. The engine keeps the plan's order of
    robots through every node; at noise 0 the run is the plan."""

    kind: ClassVar[str] = "joint_plan"
    planner: str
    makespan_s: float
    sum_of_costs_s: float


@dataclass(slots=True)
class PlanFallback(Record):
    """A joint plan (``pibt``) stopped short: ``robots`` were not on their goals when it gave
    up at ``step``, and finish on their shortest paths from where the plan left them."""

    kind: ClassVar[str] = "plan_fallback"
    planner: str
    step: int
    robots: tuple[RobotId, ...]
    message: str


@dataclass(slots=True)
class Reserve(Record):
    """A robot takes a node ahead of it (lookahead > 1) without entering it yet."""

    kind: ClassVar[str] = "reserve"
    robot: RobotId
    node: NodeId


@dataclass(slots=True)
class Enter(Record):
    """A robot enters ``node`` coming from ``prev`` (-1: placed on the floor)."""

    kind: ClassVar[str] = "enter"
    robot: RobotId
    node: NodeId
    prev: NodeId
    cell: Cell


@dataclass(slots=True)
class Leave(Record):
    """A robot gives ``node`` up (it moved on, or left the floor at its goal)."""

    kind: ClassVar[str] = "leave"
    robot: RobotId
    node: NodeId


@dataclass(slots=True)
class Conflict(Record):
    """A robot must wait for ``node`` because ``blockers`` hold it."""

    kind: ClassVar[str] = "conflict"
    robot: RobotId
    node: NodeId
    blockers: tuple[RobotId, ...]

    @property
    def parties(self) -> tuple[RobotId, ...]:
        """The robots the conflict counts for (a robot's ``conflicts`` everywhere): the one
        that waits and those that block it."""
        return (self.robot, *self.blockers)


@dataclass(slots=True)
class Wait(Record):
    """A wait ended at ``t``: granted the node, or rerouted."""

    kind: ClassVar[str] = "wait"
    robot: RobotId
    node: NodeId
    since: float
    duration_s: float


@dataclass(slots=True)
class ForcedWait(Record):
    """Execution noise: ``count`` extra waits while crossing ``node``."""

    kind: ClassVar[str] = "forced_wait"
    robot: RobotId
    node: NodeId
    count: int
    duration_s: float


@dataclass(slots=True)
class Deadlock(Record):
    """A wait-for cycle (a set of robots none of which can move) and how it was broken, or a
    rotation a joint plan asks for (``planned``: not a deadlock, not counted as one).

    Actions: ``rotate`` (three or more robots of a wait-for cycle move into the next one's
    node at once), ``swap`` (two robots pass each other, where both nodes admit two),
    ``planned`` (a rotation of robots on a joint plan, each entering its planned next node),
    ``plan`` (the robots, deadlocked again and again, are planned jointly on the nodes
    around them), ``reroute`` (``by`` takes a detour round the deadlocked nodes), ``backoff``
    (``by`` steps out of the others' way, or into any free neighbouring node, then goes on),
    ``push`` (``by`` and the line of robots queued behind it each move one node back, the
    last into a free node), ``unresolved`` (nothing works now: tried again when a slot frees
    nearby, and every few step times).

    For ``rotate``, ``swap`` and ``planned`` the robots and the nodes they stand in are in
    cycle order (robot j moves into node j + 1 at once); otherwise both are sorted.
    """

    kind: ClassVar[str] = "deadlock"
    robots: tuple[RobotId, ...]
    nodes: tuple[NodeId, ...]
    action: str  # see above
    by: RobotId  # the robot that adapted (-1 for rotate, swap, planned, unresolved)
    new: bool  # first time this deadlock was found (False: a retry of an unresolved one)

    @property
    def counted(self) -> bool:
        """Whether it counts as a deadlock: found for the first time, and not a rotation a
        joint plan asks for."""
        return self.new and self.action != "planned"


@dataclass(slots=True)
class Reroute(Record):
    """A robot's route changed (the local planner, or a plan of the whole fleet). The path
    starts where the robot is at the end of its stretch of the node it is in."""

    kind: ClassVar[str] = "reroute"
    robot: RobotId
    reason: str  # "deadlock", "backoff", "plan" (a joint plan), "detour" (round a narrow
    # spot), "jam" (a jam: one-shot, the fleet's joint plan; lifelong, round crowded nodes)
    # or "closed" (round a floor node that closed)
    path: tuple[Cell, ...]
    route: tuple[NodeId, ...]


@dataclass(slots=True)
class Arrive(Record):
    """A robot reached the goal of a leg (one-shot goal, lifelong pickup or drop)."""

    kind: ClassVar[str] = "arrive"
    robot: RobotId
    task: int
    leg: str
    cell: Cell
    deadline_s: float
    late: bool


@dataclass(slots=True)
class Metrics(Record):
    """Periodic fleet figures."""

    kind: ClassVar[str] = "metrics"
    moving: int
    waiting: int
    idle: int
    arrived: int
    conflicts: int
    deadlocks: int
    transitions: int
    tasks_done: int
    tasks_queued: int


@dataclass(slots=True)
class Gridlock(Record):
    """The watchdog found no progress: the run stops with this report."""

    kind: ClassVar[str] = "gridlock"
    waiting: tuple[RobotId, ...]
    nodes: tuple[NodeId, ...]
    message: str


@dataclass(slots=True)
class Closure(Record):
    """Floor nodes close (the scenario's ``changes``): no robot enters them from now on."""

    kind: ClassVar[str] = "closure"
    nodes: tuple[NodeId, ...]
    cells: tuple[Cell, ...]  # the cells the scenario named


@dataclass(slots=True)
class Join(Record):
    """A robot joins the fleet (the scenario's ``changes``: a larger fleet); its placement,
    an ``enter`` with no node before, follows."""

    kind: ClassVar[str] = "join"
    robot: RobotId
    cell: Cell


@dataclass(slots=True)
class Withdraw(Record):
    """A robot is taken off the floor (a smaller fleet), its nodes left (``leave`` records
    before this one); a lifelong robot's unfinished task goes back to the queue."""

    kind: ClassVar[str] = "withdraw"
    robot: RobotId
    cell: Cell


@dataclass(slots=True)
class RunEnd(Record):
    """The run is over; the engine's own counters."""

    kind: ClassVar[str] = "run_end"
    reason: str  # "done", "until", "gridlock", "stopped"
    transitions: int
    events: int


# the hot kinds, in the order of their codes in Moves.ops
HOT: tuple[type[Record], ...] = (Enter, Leave, Reserve, Conflict, Wait)
OP_ENTER, OP_LEAVE, OP_RESERVE, OP_CONFLICT, OP_WAIT = range(len(HOT))
BATCH_S = 1.0  # a batch's rows lie within one simulated second: floor(t / BATCH_S) alike


def batch_end(t: float) -> float:
    """The end of the simulated second of a batch whose first row is at ``t``."""
    return (math.floor(t / BATCH_S) + 1.0) * BATCH_S


@dataclass(slots=True)
class Moves(Record):
    """A batch of hot records (enter, leave, reserve, conflict, wait) by column, in emitted
    order; ``t`` is its first row's. ``ops`` gives each row's kind (its index in :data:`HOT`);
    ``times``, ``robot`` and ``node`` have a value for every row, the other columns one for
    every row of the kind they belong to, in order. A batch ends at the next record of
    another kind, before the first row of the next simulated second (:data:`BATCH_S`), or
    where the stream is flushed (a branch's instant, the run's end)."""

    kind: ClassVar[str] = "moves"
    ops: list[int]
    times: list[float]
    robot: list[RobotId]
    node: list[NodeId]
    prev: list[NodeId]  # enter rows
    cell: list[Cell]  # enter rows
    blockers: list[tuple[RobotId, ...]]  # conflict rows
    since: list[float]  # wait rows
    duration_s: list[float]  # wait rows

    def __len__(self) -> int:
        return len(self.ops)

    def records(self) -> Iterator[Record]:
        """The batch's rows as single records, in order."""
        prev, cell, blockers = iter(self.prev), iter(self.cell), iter(self.blockers)
        since, duration = iter(self.since), iter(self.duration_s)
        for op, t, robot, node in zip(self.ops, self.times, self.robot, self.node, strict=True):
            if op == OP_ENTER:
                yield Enter(t, robot, node, next(prev), next(cell))
            elif op == OP_LEAVE:
                yield Leave(t, robot, node)
            elif op == OP_RESERVE:
                yield Reserve(t, robot, node)
            elif op == OP_CONFLICT:
                yield Conflict(t, robot, node, next(blockers))
            else:
                yield Wait(t, robot, node, next(since), next(duration))

    def within(self, start: float | None, end: float | None) -> Moves | None:
        """The batch's rows with ``start <= t < end`` (None: none; itself: all)."""
        times = self.times
        lo = 0 if start is None else next((i for i, t in enumerate(times) if t >= start),
                                          len(times))
        hi = len(times) if end is None else next((i for i, t in enumerate(times) if t >= end),
                                                 len(times))
        if lo >= hi:
            return None
        if lo == 0 and hi == len(times):
            return self
        return self.rows(lo, hi, kind_rows(self.ops[:lo]))

    def rows(self, lo: int, hi: int, before: tuple[int, int, int]) -> Moves:
        """Rows ``lo`` to ``hi`` as a batch of their own; ``before``: the enter, conflict and
        wait rows before ``lo`` (:func:`kind_rows`), where the other columns start."""
        e0, c0, w0 = before
        part = self.ops[lo:hi]
        e, c, w = kind_rows(part)
        return Moves(self.times[lo], part, self.times[lo:hi], self.robot[lo:hi],
                     self.node[lo:hi], self.prev[e0:e0 + e], self.cell[e0:e0 + e],
                     self.blockers[c0:c0 + c], self.since[w0:w0 + w],
                     self.duration_s[w0:w0 + w])


def kind_rows(ops: list[int]) -> tuple[int, int, int]:
    """How many of the rows ``ops`` are enter, conflict and wait rows: how far each of the
    columns only some kinds have reaches."""
    return ops.count(OP_ENTER), ops.count(OP_CONFLICT), ops.count(OP_WAIT)


def expand(records: Iterable[Record]) -> Iterator[Record]:
    """The stream with every batch given as its single records, in order."""
    for r in records:
        if type(r) is Moves:
            assert isinstance(r, Moves)
            yield from r.records()
        else:
            yield r


RECORD_TYPES: tuple[type[Record], ...] = (
    RunStart, TaskCreated, Decision, EtaPrediction, JointPlan, PlanFallback, Dispatch, Reserve,
    Enter, Leave, Conflict, Wait, ForcedWait, Deadlock, Reroute, Arrive, Metrics, Gridlock,
    Closure, Join, Withdraw, RunEnd,
)
BY_KIND: dict[str, type[Record]] = {cls.kind: cls for cls in RECORD_TYPES}
# what the stream carries: every kind, and batches of the hot ones
STREAM_TYPES: tuple[type[Record], ...] = (*RECORD_TYPES, Moves)

__all__ = [
    "BATCH_S",
    "BY_KIND",
    "HOT",
    "OP_CONFLICT",
    "OP_ENTER",
    "OP_LEAVE",
    "OP_RESERVE",
    "OP_WAIT",
    "RECORD_TYPES",
    "STREAM_TYPES",
    "Arrive",
    "Closure",
    "Conflict",
    "Deadlock",
    "Decision",
    "Dispatch",
    "Enter",
    "EtaPrediction",
    "ForcedWait",
    "Gridlock",
    "Join",
    "JointPlan",
    "Leave",
    "Metrics",
    "Moves",
    "PlanFallback",
    "Record",
    "Reroute",
    "Reserve",
    "RunEnd",
    "RunStart",
    "TaskCreated",
    "Wait",
    "Withdraw",
    "batch_end",
    "expand",
    "kind_rows",
]
