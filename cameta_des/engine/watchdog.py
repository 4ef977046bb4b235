"""The watchdog: a run always ends. It stops a run that cannot finish (a gridlock, a
livelock) with a report naming the hot nodes, looks for jams too large for the local planner
and plans the whole fleet through them, and reports the fleet's figures every so often."""

from __future__ import annotations

import math
from collections.abc import Generator, Sequence
from typing import TYPE_CHECKING, Any

from .. import records as R
from ..types import ARRIVED, IDLE, MOVING, STATE_NAMES, WAITING
from .congestion import JAM_FLOW, plan_fleet, replan_jam

if TYPE_CHECKING:
    from .robot import Robot
    from .world import World

ARRIVAL_WEIGHT = 1e9  # cells an arrival counts for in the watchdog's measure of progress


def watch(world: World) -> Generator[Any, Any, None]:
    """End the run (exit 3, with a report) when it cannot finish: robots wait and nothing
    has moved for ``run.watchdog_s`` (a gridlock), or the fleet has made no progress for
    ``run.stall_s`` though robots still move (a livelock). Progress is a new low of the
    unfinished robots' summed remaining route length (:func:`left`), or an arrival. After
    a plan of the whole fleet, no arrival for ``run.stall_s`` is a livelock too (moving
    along a plan's detours shortens the remaining routes without getting anywhere)."""
    period = world.scenario.run.watchdog_s
    stall = world.scenario.run.stall_s
    last = -1
    best, since = math.inf, 0.0
    arrivals, arrived_at, plans = 0, 0.0, 0  # fleet plans since the last arrival
    while True:
        yield world.env.timeout(period)
        if world.lifelong_done():
            world.stop("done")
            return
        c = world.count
        remains = left(world)
        if c.arrivals != arrivals:
            arrivals, arrived_at, plans = c.arrivals, world.env.now, world.fleet_plans
        if remains < best - 1e-9:
            best, since = remains, world.env.now
            world.trouble.clear()
            world.involved.clear()
        if world.fleet_plans != plans and world.env.now - arrived_at >= stall + world.hold_max:
            # fleet plans and no arrival for so long: moving along them is no progress
            gridlock(world, f"robots move but make no progress: planned jointly, none has "
                     f"arrived since t={arrived_at:.1f} s ({stall:g} s, run.stall_s; "
                     "a livelock)")
            return
        progress = c.transitions + c.arrivals + c.reroutes
        # a robot held without moving (a forced wait, a service) moves on when it ends: no
        # gridlock while one is under way, and the livelock clock allows for the longest
        if progress == last and world.env.now >= world.hold_end and any(
                r.state == WAITING for r in world.robots):
            gridlock(world, f"no move for {period:g} s")
            return
        if world.env.now - since >= stall + world.hold_max and any(
                r.state in (MOVING, WAITING) for r in world.robots):
            if world.one_shot and world.stay and best <= 0 and world.plan_credit <= 0:
                # (no route left at the best: every robot reached its goal, and robots
                # parked in the way go aside and back)
                off = [r.id for r in world.robots if r.id not in world.on_goal]
                what = (f"every robot has reached its goal, but {len(off)} went aside from "
                        f"theirs to let others by and not all are back (robots {_ids(off)})")
            elif world.one_shot:
                what = f"the remaining route length has not fallen below {best:,.0f} cells"
            else:
                what = ("no task leg done and the remaining route length has not fallen "
                        f"below {best + ARRIVAL_WEIGHT * c.arrivals:,.0f} cells")
            gridlock(world, f"robots move but make no progress: {what} since "
                     f"t={since:.1f} s ({stall:g} s, run.stall_s; a livelock)")
            return
        last = progress


def unjam(world: World) -> Generator[Any, Any, None]:
    """Every tenth of ``run.stall_s``, a look for a jam too large for the local planner
    (``congestion``). One-shot: if the fleet has made no progress since the last look,
    or (no fleet plan running) it got on less than ``JAM_FLOW`` of what as many robots
    would free-flowing, every robot is planned jointly. Lifelong: if it has made no
    progress, the waiting robots are routed round the crowded nodes."""
    period = world.scenario.run.stall_s / 10
    free_flow = period * world.scenario.fleet.speed_cells_s  # cells a robot could go
    best = last = math.inf
    while True:
        yield world.env.timeout(period)
        remains = left(world)
        progress = remains < best - 1e-9
        if progress:
            best = remains
        if not world.one_shot:
            if not progress:
                replan_jam(world)
        elif any(r.state == WAITING for r in world.robots) and (
                not progress or (not world.fleet_plan and last - remains < JAM_FLOW * free_flow
                                 * sum(r.state != ARRIVED for r in world.robots))):
            plan_fleet(world)
        last = remains


def gridlock(world: World, why: str) -> None:
    """The report: the hot nodes (most robots waiting, most deadlocks since the fleet last
    made progress), the robots waiting there and who holds them."""
    robots = world.robots
    waiting = tuple(r.id for r in robots if r.state == WAITING)
    queued: dict[int, list[int]] = {}
    for r in robots:
        if r.state == WAITING and r.waiting_for >= 0:
            queued.setdefault(r.waiting_for, []).append(r.id)
    trouble = world.trouble
    hot = sorted(set(queued) | set(trouble),
                 key=lambda n: (-len(queued.get(n, ())), -trouble.get(n, 0), n))
    parts = []
    for node in hot[:5]:
        x, y = world.xy[world.node_cells[node][0]]
        held = sorted(world.holders[node])
        words = [f"node {node} at ({x}, {y})"]
        if node in queued:
            words.append(f"robots {_ids(queued[node])} wait for it")
        if held:
            words.append(f"held by {_ids(held)} ({_doing(robots, held)})")
        if trouble.get(node):
            words.append(f"{trouble[node]} deadlocks there (robots "
                         f"{_ids(sorted(world.involved[node]))})")
        parts.append(", ".join(words))
    stand = (f"{len(waiting)} robots waiting on {len(queued)} nodes" if waiting
             else "no robot waiting")
    msg = f"gridlock at t={world.env.now:.1f} s: {stand}, {why}"
    if parts:
        msg += "; hot nodes: " + "; ".join(parts)
    if world.wants(R.Gridlock):
        world.emit(R.Gridlock(world.env.now, waiting, tuple(hot[:20]), msg))
    world.stop("gridlock")


def report_metrics(world: World) -> Generator[Any, Any, None]:
    period = world.scenario.run.metrics_every_s
    while True:
        world.emit(metrics(world))
        yield world.env.timeout(period)


def metrics(world: World) -> R.Metrics:
    states = [0] * len(STATE_NAMES)
    for r in world.robots:
        states[r.state] += 1
    c = world.count
    return R.Metrics(world.env.now, states[MOVING], states[WAITING], states[IDLE],
                     states[ARRIVED], c.conflicts, c.deadlocks, c.transitions,
                     c.tasks_done, len(world.queue))


def _ids(ids: Sequence[int]) -> str:
    shown = ", ".join(str(i) for i in ids[:6])
    return shown + (f" and {len(ids) - 6} more" if len(ids) > 6 else "")


def _doing(robots: Sequence[Robot], ids: Sequence[int]) -> str:
    """What the holders of a node are doing, in words."""
    out = []
    for i in ids[:6]:
        r = robots[i]
        if r.state == WAITING:
            out.append(f"{i} waits for node {r.waiting_for}")
        else:
            out.append(f"{i} {STATE_NAMES[r.state]}")
    return "; ".join(out)


def left(world: World) -> float:
    """The fleet's measure of progress, falling as it makes any: the unfinished robots'
    remaining route lengths (cells); lifelong (new tasks add routes), less
    ``ARRIVAL_WEIGHT`` per leg done. One-shot, arrivals are in it (an arriving robot's
    route has run out), and detours taken count against it: a jam whose robots go round
    and round while a few get through is no progress. The routes of a plan of the whole
    fleet count as long as those they replaced (``plan_credit``): the fleet must get on
    along them."""
    if world.one_shot:
        return world.remaining() - world.plan_credit
    return world.remaining() - ARRIVAL_WEIGHT * world.count.arrivals


__all__ = ["gridlock", "metrics", "report_metrics", "unjam", "watch"]
