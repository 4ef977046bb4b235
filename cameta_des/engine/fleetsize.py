"""The fleet's size changing during a run (the scenario's ``changes``, :mod:`.changes`).

A smaller fleet: the highest-numbered robots still on their way (one-shot) or on the floor
(lifelong) are taken off it at once: they leave every node they hold (the robots waiting for
those nodes get them), their wait, corridor and plan are dropped and their process ends; a
lifelong robot's unfinished task goes back to the queue, to the nearest idle robot if there is
one. A larger fleet: new robots (the next numbers) join at random free cells of the part of
the floor the tasks use, drawn from a stream of their own; a one-shot robot gets a random
reachable goal and the scenario's deadline counted from when it joins, a lifelong one waits
for tasks. Every robot keeps its own forced-wait stream.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .. import records as R
from ..errors import UserError
from ..types import ARRIVED, WAITING
from . import lifelong
from .robot import ForcedWaits, Robot

if TYPE_CHECKING:
    from .world import World

TRIES = 10_000  # random cells tried for a robot joining before the floor is called full


def resize(world: World, n: int, index: int) -> None:
    """The fleet (the robots not taken off the floor) becomes ``n`` robots."""
    size = len(world.robots) - len(world.gone)
    if n < size:
        leaving = [r for r in reversed(world.robots) if _on_its_way(world, r)][:size - n]
        if len(leaving) < size - n:
            raise UserError(
                f"changes[{index}].robots: a fleet of {n} at t={world.now():g} s takes "
                f"{size - n} robots off the floor, but only {len(leaving)} are still on their "
                "way (the others have arrived)")
        for robot in leaving:
            withdraw(world, robot)
    if n > size:
        rng = np.random.default_rng([world.scenario.seed, 0xF1EE7, index])
        for _ in range(n - size):
            join(world, rng, index)


def _on_its_way(world: World, robot: Robot) -> bool:
    if robot.id in world.gone:
        return False
    if world.one_shot:  # (parked on its goal, it has arrived)
        return robot.state != ARRIVED and robot.id not in world.on_goal
    return True


def withdraw(world: World, robot: Robot) -> None:
    """Take ``robot`` off the floor now."""
    rid = robot.id
    if robot.state == WAITING:
        world.cancel_wait(robot)
    world.unplan(rid)
    world._emptied(world.corridors.leave(rid), later=True)
    world.on_goal.discard(rid)
    world.stalled.discard(rid)
    world.stuck.discard(rid)
    cell = world.xy[robot.cell]
    robot.route = None
    robot.state = ARRIVED  # (to the engine: off the floor, as a robot that has left it)
    world.gone.add(rid)
    if robot.proc is not None and robot.proc.is_alive:
        robot.proc.interrupt("withdrawn")
    for node in [v for v, held in enumerate(world.holders) if rid in held]:
        world.release(robot, node)  # (a slot it handed over in a rotation is not freed)
    robot.handed = -1
    if world.wants(R.Withdraw):
        world.emit(R.Withdraw(world.now(), rid, cell))
    task = world.tasks[robot.task] if not world.one_shot and robot.task >= 0 else None
    robot.task = -1
    if task is not None and task.done_s is None:  # back to the queue, picked up or not
        task.robot, task.picked_s = -1, None
        idle = lifelong.nearest_idle(world, task.pickup)
        if idle is not None:
            lifelong.assign(world, idle, task)
        else:
            world.queue.appendleft(task.id)
    done_yet(world)


def done_yet(world: World) -> None:
    """A one-shot run whose robots left have all arrived is done."""
    if world.one_shot and world.fleet_done():
        world.stop("done")


def join(world: World, rng: np.random.Generator, index: int) -> Robot:
    """A new robot on a free cell (its node with a free slot and nobody waiting for it)."""
    rid = len(world.robots)
    start = _free_cell(world, rng, index)
    goal = _goal(world, rng, start, index) if world.one_shot else -1
    robot = Robot(world, rid, start, ForcedWaits(world.forced_p,
                                                 world.scenario.seed * 1_000_003 + rid + 1))
    world.robots.append(robot)
    now = world.now()
    if world.wants(R.Join):
        world.emit(R.Join(now, rid, world.xy[start]))
    ok = world.try_take(robot, robot.node)
    assert ok, "a robot joins where a slot is free"
    if world.on_enter is not None:
        world.on_enter(now, rid, robot.node, -1, world.xy[start])
    if world.one_shot:
        world.goals.append(goal)
        _dispatch(world, robot, goal)
    robot.proc = world.env.process(robot.process())
    if not world.one_shot and world.queue:
        lifelong.assign(world, robot, world.tasks[world.queue.popleft()])
    return robot


def _free_cell(world: World, rng: np.random.Generator, index: int) -> int:
    free, closed, waiters, node_of = world.free, world.closed, world.waiters, \
        world.tiles.cell_node
    anchor = world.stations[0] if world.stations else None
    cells = len(node_of)
    for _ in range(TRIES):
        c = int(rng.integers(cells))
        v = int(node_of[c])
        if free[v] <= 0 or closed[v] or waiters[v] or any(
                r.cell == c for r in world.robots if r.node == v and r.id not in world.gone):
            continue
        if anchor is not None and not world.router.reachable(c, anchor):
            continue  # (one-shot: its goal is drawn reachable from it)
        return c
    raise UserError(f"changes[{index}].robots: no free cell for robot {len(world.robots)} "
                    f"to join at, t={world.now():g} s: the floor is full")


def _goal(world: World, rng: np.random.Generator, start: int, index: int) -> int:
    """A one-shot goal reachable from ``start``, off the nodes closed or closing later
    (parking robots: a goal of its own)."""
    taken = set(world.goals) if world.stay else set()
    node_of, closed, grid = world.tiles.cell_node, world.closed, world.grid
    later = {int(node_of[grid.index_of(c)]) for ch in world.scenario.changes  # (checked cells)
             if ch.at_s > world.now() for c in ch.close}
    cells = len(node_of)
    for _ in range(TRIES):
        g = int(rng.integers(cells))
        v = int(node_of[g])
        if g != start and g not in taken and not closed[v] and v not in later \
                and world.router.reachable(start, g):
            return g
    raise UserError(f"changes[{index}].robots: no goal reachable from robot "
                    f"{len(world.robots)}'s start")


def _dispatch(world: World, robot: Robot, goal: int) -> None:
    """A joining one-shot robot's route and deadline (the scenario's, counted from now)."""
    path = world.router.path(robot.start, goal)
    assert path is not None, "its goal was drawn reachable"
    route = world.router.route(path, world.tiles)
    cfg, now = world.scenario.tasks, world.now()
    deadline = now + cfg.deadline_s if cfg.deadline_s is not None else \
        now + cfg.deadline_slack * route.cost * world.inv_speed \
        if cfg.deadline_slack is not None else math.inf
    robot.task, robot.leg = robot.id, "goal"
    if world.planner is not None:
        route = world.planner.route(world, robot, robot.start, goal, deadline, 0.0, route)
    world.dispatch(robot, route, goal, robot.id, "goal", deadline)


__all__ = ["done_yet", "join", "resize", "withdraw"]
