"""A robot's legs: a new route in the middle of one (the local planner's and the jam
planner's), and the end of one: a one-shot robot leaves the floor or parks on its goal, a
lifelong one goes on to its drop or its next task, one that stepped aside idles (or, parked,
comes back to its goal later)."""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import TYPE_CHECKING, Any

from .. import records as R
from ..route import Route
from ..types import ARRIVED, IDLE, MOVING
from . import lifelong
from .robot import GRANTED, REROUTED

if TYPE_CHECKING:
    from .robot import Robot
    from .world import World

def replace_route(world: World, robot: Robot, route: Route, goal: int, reason: str,
                  handed_over: bool = False, ask: bool = False) -> None:
    """A new route for a robot (from the node it stands in): its next node is taken
    now (free), or was ``handed_over`` to it by the robot standing there, or (``ask``) it
    asks for it as for any node. A robot moving through its node (and holding none ahead)
    takes the new route when it gets to the end of its stretch (``robot.cell``)."""
    world.cancel_wait(robot)
    world.unplan(robot.id)
    world.on_goal.discard(robot.id)
    robot.route = route
    robot.goal = goal
    robot.i = 0
    robot.ahead = 0
    if len(route.nodes) > 1 and not ask:
        if handed_over:
            world.holders[route.nodes[1]].add(robot.id)
        else:
            ok = world.try_take(robot, route.nodes[1])
            assert ok, "the local planner must pick a free next node"
        robot.ahead = 1
    # (its corridor's waiting robots go in after this instant's other route changes: a
    # grant now could reach a robot that is getting a new route in the same step)
    world._emptied(world.corridors.start(robot.id, route.nodes), later=True)
    if len(route.nodes) > 1 and not ask:
        world.corridors.enter(robot.id, route.nodes[0], route.nodes[1])
    world.count.reroutes += 1
    now = world.env.now
    t, n = robot.adapted
    robot.adapted = (now, n + 1 if t == now else 1)
    robot.state = MOVING
    if world.wants(R.Reroute):
        world.emit(R.Reroute(world.env.now, robot.id, reason, world.path_xy(route.cells),
                            route.nodes))
    ev = robot.event
    if ev is not None and not ev.triggered:
        world.trigger(ev, REROUTED)


def arrive(world: World, robot: Robot) -> Generator[Any, Any, None]:
    now = world.env.now
    node = robot.route.nodes[robot.i] if robot.route is not None else -1
    leg = robot.leg
    if leg == "aside" and world.stay:  # a parked robot stepped out of the way
        robot.route = None
        robot.state = IDLE
        world.idle_in(node)
        n = world._asides.get(robot.id, 0)
        world._asides[robot.id] = n + 1
        world.env.process(_back_later(world, robot, world.inv_speed * 2 ** min(n + 1, 6)))
        return
    if leg == "aside":  # an idle robot stepped out of the way
        robot.route = None
        robot.state = IDLE
        world.idle_in(node)
        return
    late = now > robot.deadline + 1e-9
    world.count.arrivals += 1
    if world._want[R.Arrive]:
        world.emit(R.Arrive(now, robot.id, robot.task, leg, world.xy[robot.goal],
                           robot.deadline, late))
    if world.stay:
        _park(world, robot, node)
        return
    if world.one_shot:
        robot.state = ARRIVED
        world.unplan(robot.id)
        world._emptied(world.corridors.leave(robot.id))
        world.release(robot, node)
        if world.fleet_done():
            world.stop("done")
        return
    task = world.tasks[robot.task]
    if leg == "pickup":
        task.picked_s = now
        service = world.scenario.tasks.service_s
        if service > 0:
            world.held(service)
            yield world.env.timeout(service)
            world.events += 1
        lifelong.dispatch_leg(world, robot, task, "drop")
        return
    task.done_s = world.env.now
    world.count.tasks_done += 1
    if world.lifelong_done():
        world.stop("done")
    world.unplan(robot.id)
    robot.route = None
    robot.task = -1
    robot.state = IDLE
    robot.key = (math.inf, robot.id)
    if world.queue:
        lifelong.assign(world, robot, world.tasks[world.queue.popleft()])
    else:
        world.idle_in(node)


def _park(world: World, robot: Robot, node: int) -> None:
    """A robot parks on its goal: it holds the node, idle, the lowest priority (the local
    planner moves idle robots first), outside any corridor's count."""
    world.unplan(robot.id)
    world._emptied(world.corridors.leave(robot.id))
    robot.route = None
    robot.state = IDLE
    robot.key = (math.inf, robot.id)
    world.on_goal.add(robot.id)
    if world.fleet_done():
        world.stop("done")
    else:
        world.idle_in(node)


def _back_later(world: World, robot: Robot, after_s: float) -> Generator[Any, Any, None]:
    """A parked robot that stepped aside goes back to its goal (shortest path) once it
    has let the others by: after 2, 4, ... 64 step times, longer each time it is made to
    step aside (going back at once, it would stand in their way again)."""
    yield world.env.timeout(after_s)
    world.events += 1
    if (robot.state != IDLE or robot.route is not None or robot.id in world.on_goal
            or world._stop.triggered):
        return  # (moved on meanwhile, or back already: it comes back at the end of that)
    goal = world.goals[robot.id]
    path = world.router.path(robot.cell, goal)
    assert path is not None, "the robot came from its goal"
    world.dispatch(robot, world.router.route(path, world.tiles), goal, robot.id, "goal",
                  robot.deadline)
    ev = robot.event
    if ev is not None and not ev.triggered:
        world.trigger(ev, GRANTED)


__all__ = ["arrive", "replace_route"]
