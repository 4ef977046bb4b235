"""Lifelong operation: the task stream, nearest-idle-robot assignment, pick and drop legs."""

from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .. import records as R
from ..tasks import TaskStream
from ..types import IDLE, CellIndex
from .robot import ASSIGNED, Robot

if TYPE_CHECKING:
    from .world import World


@dataclass
class Task:
    """A lifelong task: pick up at one station, drop at another, by a deadline."""

    id: int
    pickup: CellIndex
    drop: CellIndex
    released_s: float
    deadline_s: float
    robot: int = -1
    picked_s: float | None = None
    done_s: float | None = None


def dispatch_leg(world: World, robot: Robot, task: Task, leg: str) -> None:
    """Route ``robot`` to the pick (``leg="pickup"``) or drop station of ``task``."""
    target = task.pickup if leg == "pickup" else task.drop
    after = 0.0
    if leg == "pickup":
        rest = world.router.distances(task.drop)[task.pickup] * world.inv_speed
        after = world.scenario.tasks.service_s + float(rest)
    if world.planner is not None:
        robot.task, robot.leg = task.id, leg
        route = world.planner.route(world, robot, robot.cell, target, task.deadline_s, after)
    else:
        path = world.router.path(robot.cell, target)
        assert path is not None
        route = world.router.route(path, world.tiles)
    world.dispatch(robot, route, target, task.id, leg, task.deadline_s, after)


def assign(world: World, robot: Robot, task: Task) -> None:
    """Give ``task`` to ``robot`` (idle) and wake it."""
    task.robot = robot.id
    dispatch_leg(world, robot, task, "pickup")
    ev = robot.event
    if ev is not None and not ev.triggered:
        ev.succeed(ASSIGNED)


def nearest_idle(world: World, pickup: CellIndex) -> Robot | None:
    """The idle robot nearest to ``pickup`` by path length (ties: the lowest id); None if
    none can get there."""
    idle = [r for r in world.robots if r.state == IDLE and r.route is None]
    dist = world.router.distances(pickup)
    best = min(idle, key=lambda r: (dist[r.cell], r.id), default=None)
    return best if best is not None and math.isfinite(dist[best.cell]) else None


def task_source(world: World, stream: TaskStream) -> Generator[Any, Any, None]:
    """The SimPy process releasing tasks, each to the nearest idle robot or the queue."""
    env = world.env
    cfg = world.scenario.tasks
    while True:
        yield env.timeout(stream.next_gap())
        world.events += 1
        if env.now > cfg.duration_s:
            return
        pickup, drop = stream.next_pair()
        best = nearest_idle(world, pickup)
        dist = world.router.distances(pickup)
        naive = 0.0
        if cfg.deadline_slack is not None:
            src = best.cell if best is not None else pickup
            naive = (
                float(dist[src]) + float(world.router.distances(drop)[pickup])
            ) * world.inv_speed + cfg.service_s
        deadline = (
            env.now + cfg.deadline_s
            if cfg.deadline_s is not None
            else env.now + cfg.deadline_slack * naive
            if cfg.deadline_slack is not None
            else math.inf
        )
        task = Task(len(world.tasks), pickup, drop, env.now, deadline)
        world.tasks.append(task)
        if world.wants(R.TaskCreated):
            world.emit(R.TaskCreated(env.now, task.id, world.xy[pickup], world.xy[drop], deadline))
        if best is not None:
            assign(world, best, task)
        else:
            world.queue.append(task.id)


__all__ = ["Task", "assign", "dispatch_leg", "nearest_idle", "task_source"]
