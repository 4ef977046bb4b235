"""Deadlocks looked for again: at the end of an instant, from robots whose blockers changed
without their asking (a corridor side emptied, a plan dropped), and, for the ones the local
planner could not break, when a slot frees in or next to their nodes and every
``RETRY_EVERY`` step times."""

from __future__ import annotations

from collections.abc import Generator
from typing import TYPE_CHECKING, Any

from ..types import WAITING
from . import localplanner

if TYPE_CHECKING:
    from .world import World

RETRY_EVERY = 8  # step times between tries of every unresolved deadlock

def recheck(world: World) -> Generator[Any, Any, None]:
    """Look for deadlocks again, at this instant but after what is happening now, from
    robots whose blockers changed without their asking again."""
    yield world.env.timeout(0)
    while world._admits or world._rechecks:
        _settle(world, )
    world._rechecking = False


def _settle(world: World) -> None:
    while world._admits:
        node = min(world._admits)
        world._admits.discard(node)
        if world.waiters[node]:
            world.admit(node)
    while world._rechecks:
        rid = min(world._rechecks)
        world._rechecks.discard(rid)
        robot = world.robots[rid]
        if robot.state == WAITING:
            localplanner.on_stuck(world, robot)


def retry(world: World) -> Generator[Any, Any, None]:
    tick = 0
    while world.stalled:
        yield world.env.timeout(world.inv_speed)
        tick += 1
        if tick % RETRY_EVERY == 0:
            world.stuck.update(world.stalled)
        stuck, world.stuck = world.stuck, set()
        tried: set[int] = set()  # one attempt per deadlock per step
        for rid in sorted(stuck):
            if rid in tried:
                continue
            robot = world.robots[rid]
            if robot.state != WAITING or rid in world.fleet_plan:  # (a plan's: its turn)
                world.stalled.discard(rid)
                continue
            knot = localplanner.on_block(world, robot, retry=True)
            if knot is not None:
                tried.update(r.id for r in knot)
            else:
                world.stalled.discard(rid)
    world._retrying = False


__all__ = ["RETRY_EVERY", "recheck", "retry"]
