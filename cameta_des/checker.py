"""The run checker: the invariants every run must keep, verified from its record stream.

Used as the oracle of every engine test (and available to users as ``validate_run``):
capacity never exceeded, a robot holds a node before it enters it and moves only between
adjacent nodes, none enters a closed node, planned paths are legal cell moves, every robot is
accounted for at the end.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import pairwise

from . import records as R
from .errors import CametaError
from .gridmap import SQRT2, GridMap
from .tiles import TileGraph
from .types import Cell


class RunInvalid(CametaError):
    """A run broke an invariant; ``problems`` lists what and when."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        more = f" (and {len(problems) - 10} more)" if len(problems) > 10 else ""
        super().__init__("invalid run:\n  " + "\n  ".join(problems[:10]) + more)


@dataclass
class CheckReport:
    robots: int = 0
    arrived: int = 0
    transitions: int = 0
    max_load: dict[int, int] = field(default_factory=dict)
    reason: str = ""


def validate_run(records: Iterable[R.Record], grid: GridMap, tiles: TileGraph) -> CheckReport:
    """Check a run's records (all kinds, in emitted order; batches row by row); raises
    :class:`RunInvalid`."""
    problems: list[str] = []
    held: dict[int, set[int]] = {}  # node -> robots holding it
    where: dict[int, int] = {}      # robot -> node it stands in
    goal: dict[int, Cell] = {}
    done: set[int] = set()
    adjacent = {(int(a), int(b)) for a, b in tiles.edges.tolist()}
    cap = tiles.capacity
    rep = CheckReport()
    last_t = 0.0
    start: R.RunStart | None = None
    end: R.RunEnd | None = None
    gridlock: R.Gridlock | None = None

    def bad(t: float, msg: str) -> None:
        problems.append(f"t={t:.3f}: {msg}")

    closed: dict[int, set[int]] = {}  # closed node -> robots holding it since it closed
    joined: set[int] = set()  # robots that joined during the run
    gone: set[int] = set()  # robots taken off the floor

    def take(t: float, rid: int, node: int) -> None:
        if node in closed and rid not in closed[node]:
            bad(t, f"robot {rid} takes node {node}, closed")
        holders = held.setdefault(node, set())
        holders.add(rid)
        rep.max_load[node] = max(rep.max_load.get(node, 0), len(holders))
        if len(holders) > cap[node]:
            bad(t, f"node {node} holds {len(holders)} robots {sorted(holders)}, "
                   f"capacity {int(cap[node])}")

    handover: dict[int, tuple[int, int]] = {}  # robot -> (node it leaves, node it enters)
    # one robot a cell (MAPF's floor): every move (from, to) -> when it ends and whose it is,
    # for MAPF's swap and crossing conflicts; robot -> the cell it stands on
    moves: dict[tuple[Cell, Cell], tuple[float, int]] = {}
    at: dict[int, Cell] = {}
    cell_level = tiles.size == 1 and bool((cap == 1).all())
    stay = False

    def move(t: float, rid: int, a: Cell, b: Cell) -> None:
        """Robot ``rid`` moves from cell ``a`` into ``b`` at ``t``: no robot moves the other
        way at the same time (a swap), nor across the same 2 x 2 square's other diagonal."""
        other = moves.get((b, a))
        if other is not None and other[0] > t + 1e-9:
            bad(t, f"robots {other[1]} and {rid} swap cells {list(a)} and {list(b)}")
        diagonal = a[0] != b[0] and a[1] != b[1]
        if diagonal:
            s1, s2 = (a[0], b[1]), (b[0], a[1])
            for crossing in ((s1, s2), (s2, s1)):
                other = moves.get(crossing)
                if other is not None and other[0] > t + 1e-9:
                    bad(t, f"robots {other[1]} and {rid} cross on the diagonals of the square "
                           f"{list(a)}-{list(b)}")
        speed = start.speed_cells_s if start is not None else 1.0
        moves[(a, b)] = (t + (SQRT2 if diagonal else 1.0) / speed, rid)

    for rec in R.expand(records):
        if rec.t < last_t - 1e-9:
            bad(rec.t, f"{rec.kind} goes back in time (after t={last_t:.3f})")
        last_t = max(last_t, rec.t)
        if isinstance(rec, R.RunStart):
            start = rec
            stay = rec.at_goal == "stay"  # robots stay on their goals: they may arrive again
        elif isinstance(rec, R.Enter):
            rid, node = rec.robot, rec.node
            if cell_level:
                if rec.prev >= 0 and rid in at:
                    move(rec.t, rid, at[rid], rec.cell)
                at[rid] = rec.cell
            if stay:
                done.discard(rid)  # (parked on its goal, it leaves it)
            if rec.prev < 0:
                if rid in where or rid in gone:
                    bad(rec.t, f"robot {rid} placed twice")
                if rec.t > 0 and rid not in joined:
                    bad(rec.t, f"robot {rid} placed during the run without joining it")
            else:
                if where.get(rid) != rec.prev:
                    bad(rec.t, f"robot {rid} enters {node} from {rec.prev}, but it stands in "
                               f"{where.get(rid)}")
                if (rec.prev, node) not in adjacent:
                    bad(rec.t, f"robot {rid} jumps from node {rec.prev} to non-adjacent {node}")
                if rid not in held.get(node, set()) and rid not in held.get(rec.prev, set()):
                    bad(rec.t, f"robot {rid} left node {rec.prev} before holding it")
            if not grid.is_free(rec.cell) or tiles.cell_node[grid.index_of(rec.cell)] != node:
                bad(rec.t, f"robot {rid} enters node {node} at cell {list(rec.cell)}, "
                           "which is not in it")
            if rid in handover:
                if handover[rid][1] != node:
                    bad(rec.t, f"robot {rid} rotates into {node}, not {handover[rid][1]}")
            elif rid not in held.get(node, set()):
                take(rec.t, rid, node)
            where[rid] = node
            if rec.prev >= 0:
                rep.transitions += 1
        elif isinstance(rec, R.Reserve):
            take(rec.t, rec.robot, rec.node)
        elif isinstance(rec, R.Leave):
            if rec.robot in handover:
                if handover.pop(rec.robot)[0] != rec.node:
                    bad(rec.t, f"robot {rec.robot} leaves {rec.node} in a rotation it was not "
                               "part of")
                continue
            holders = held.get(rec.node, set())
            if rec.robot not in holders:
                bad(rec.t, f"robot {rec.robot} leaves node {rec.node} it does not hold")
            holders.discard(rec.robot)
            if rec.node in closed:
                closed[rec.node].discard(rec.robot)
        elif isinstance(rec, R.Join):
            joined.add(rec.robot)
            if rec.robot in where or rec.robot in gone:
                bad(rec.t, f"robot {rec.robot} joins, but it is in the run already")
        elif isinstance(rec, R.Withdraw):
            rid = rec.robot
            still = sorted(v for v, hs in held.items() if rid in hs)
            if still:
                bad(rec.t, f"robot {rid} is taken off the floor holding nodes {still}")
            if rid not in where or rid in gone:
                bad(rec.t, f"robot {rid} is taken off the floor, but it is not on it")
            gone.add(rid)
            where.pop(rid, None)
            at.pop(rid, None)
            handover.pop(rid, None)
        elif isinstance(rec, R.Closure):
            for node in rec.nodes:
                closed.setdefault(node, set(held.get(node, set())))
        elif isinstance(rec, (R.Dispatch, R.Reroute)):
            _check_path(rec, grid, tiles, where, bad)
            if stay:
                done.discard(rec.robot)  # (parked on its goal, it is sent off it)
            if isinstance(rec, R.Dispatch):
                goal[rec.robot] = rec.goal
            elif rec.path:  # a reroute keeps the goal (an idle robot stepping aside has none)
                goal.setdefault(rec.robot, rec.path[-1])
        elif isinstance(rec, R.Arrive):
            if rec.robot in goal and rec.cell != goal[rec.robot]:
                bad(rec.t, f"robot {rec.robot} arrives at {list(rec.cell)}, its goal is "
                           f"{list(goal[rec.robot])}")
            node = tiles.cell_node[grid.index_of(rec.cell)]
            if where.get(rec.robot) != node:
                bad(rec.t, f"robot {rec.robot} arrives in node {node} but stands in "
                           f"{where.get(rec.robot)}")
            if rec.leg == "goal":
                if rec.robot in done:
                    bad(rec.t, f"robot {rec.robot} arrives twice")
                done.add(rec.robot)
        elif isinstance(rec, R.Deadlock) and rec.action in ("rotate", "swap", "planned"):
            k = len(rec.robots)
            for j, rid in enumerate(rec.robots):
                here, there = rec.nodes[j], rec.nodes[(j + 1) % k]
                if where.get(rid) != here or (here, there) not in adjacent:
                    bad(rec.t, f"robot {rid} in a {rec.action} from {here} to {there}, but it "
                               f"stands in {where.get(rid)}")
                handover[rid] = (here, there)
            for j, rid in enumerate(rec.robots):  # the slots change hands at once
                held.setdefault(rec.nodes[j], set()).discard(rid)
                there = rec.nodes[(j + 1) % k]
                if there in closed and rid not in closed[there]:
                    bad(rec.t, f"robot {rid} rotates into node {there}, closed")
                held.setdefault(there, set()).add(rid)
        elif isinstance(rec, R.Deadlock) and rec.action == "push":
            for j in range(len(rec.robots) - 1, -1, -1):  # the last one moves first
                rid, here, there = rec.robots[j], rec.nodes[j], rec.nodes[j + 1]
                if where.get(rid) != here or (here, there) not in adjacent:
                    bad(rec.t, f"robot {rid} pushed from {here} to {there}, but it stands in "
                               f"{where.get(rid)}")
                handover[rid] = (here, there)
                held.setdefault(here, set()).discard(rid)
                take(rec.t, rid, there)
        elif isinstance(rec, R.Gridlock):
            gridlock = rec
        elif isinstance(rec, R.RunEnd):
            end = rec
    if start is None or end is None:
        problems.append("the run has no run_start or no run_end record")
        raise RunInvalid(problems)
    total = start.robots + len(joined)
    rep.robots, rep.arrived, rep.reason = total, len(done), end.reason
    if len(where) + len(gone) != total:
        problems.append(f"{total} robots in the run, {len(where)} on the floor and "
                        f"{len(gone)} taken off it")
    if end.transitions != rep.transitions:
        problems.append(f"the engine counted {end.transitions} transitions, the records show "
                        f"{rep.transitions}")
    if start.task_kind == "one_shot" and end.reason == "done" and \
            len(done) + len(gone - done) != total:
        problems.append(f"run ended 'done' with {len(done)} of {total} arrived "
                        f"({len(gone - done)} taken off the floor)")
    if end.reason == "gridlock" and gridlock is None:
        problems.append("run ended in gridlock without a gridlock report")
    for rid, node in where.items():
        if rid in done:
            continue
        if rid in handover:  # the run ended between a rotation or push and this robot's move
            node = handover[rid][1]
        if rid not in held.get(node, set()):
            problems.append(f"robot {rid} stands in node {node} without holding it")
    if problems:
        raise RunInvalid(problems)
    return rep


def _check_path(rec: R.Dispatch | R.Reroute, grid: GridMap, tiles: TileGraph,
                where: dict[int, int], bad: object) -> None:
    report = bad  # callable(t, msg)
    path = rec.path
    for a, b in pairwise(path):
        dx, dy = b[0] - a[0], b[1] - a[1]
        ok = grid.is_free(b) and max(abs(dx), abs(dy)) == 1
        if ok and dx and dy:
            ok = tiles.connectivity == 8 and grid.is_free((a[0] + dx, a[1])) and \
                grid.is_free((a[0], a[1] + dy))
        if not ok:
            report(rec.t, f"robot {rec.robot}: illegal move {list(a)} -> {list(b)}")  # type: ignore[operator]
            return
    if path:
        node = int(tiles.cell_node[grid.index_of(path[0])])
        if where.get(rec.robot) not in (None, node):
            report(rec.t, f"robot {rec.robot}: route starts in node {node}, robot stands in "  # type: ignore[operator]
                          f"{where.get(rec.robot)}")


__all__ = ["CheckReport", "RunInvalid", "validate_run"]
