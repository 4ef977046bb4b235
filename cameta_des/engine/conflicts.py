"""Conflicts and waits as records: a request for a full node that still waits at the end of
its instant (one granted at the same instant, its node being left, is none), a diagonal move
across a square that another robot crosses on its other diagonal, a wait's length, a forced
wait (execution noise)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .. import records as R
from ..gridmap import SQRT2
from ..types import WAITING

if TYPE_CHECKING:
    from .robot import Robot
    from .world import World


def asked(world: World, robot: Robot, node: int) -> None:
    """``robot`` asks for full ``node``: a conflict if it still waits at the instant's end
    (:func:`_counted`, once everything else at this instant has happened)."""
    blockers = tuple(sorted(world.holders[node])) if world._on_conflict is not None else ()
    world._asked.append((robot.id, node, blockers))
    if len(world._asked) == 1:
        world.clock.at_instant_end(lambda _: _counted(world))


def _counted(world: World) -> None:
    """The requests for full nodes made at this instant that still wait at its end are
    conflicts; one granted at the same instant (its node was being left) is not."""
    now = world.clock.now()
    robots = world.robots
    on_conflict = world._on_conflict
    counted: set[int] = set()
    for rid, node, blockers in world._asked:
        r = robots[rid]
        if r.state == WAITING and r.waiting_for == node and r.wait_since == now \
                and rid not in counted:
            counted.add(rid)
            world.count.conflicts += 1
            if on_conflict is not None:
                on_conflict(now, rid, node, blockers)
    world._asked.clear()


def cross(world: World, robot: Robot, a: int, b: int, node: int) -> float:
    """``robot`` is to move from cell ``a`` into ``b`` (floor ``node``): 0 if it may go
    now (a diagonal move is then recorded), else the seconds until a robot crossing the
    same 2 x 2 square on its other diagonal is through (a conflict: it waits)."""
    (xa, ya), (xb, yb) = world.xy[a], world.xy[b]
    if xa == xb or ya == yb:
        return 0.0
    index = world.grid.index_grid
    s1, s2 = int(index[yb, xa]), int(index[ya, xb])  # (free: no corner cutting)
    now = world.clock.now()
    for c, d in ((s1, s2), (s2, s1)):
        got = world._diagonals.get(d)
        if got is not None and got[0] == c and got[1] > now + 1e-9:
            world.count.conflicts += 1
            robot.wait_node, robot.wait_since = node, now
            if world._on_conflict is not None:
                world._on_conflict(now, robot.id, node, (got[2],))
            return got[1] - now
    world._diagonals[b] = (a, now + SQRT2 * world.inv_speed, robot.id)
    return 0.0


def end_wait(world: World, robot: Robot) -> None:
    now = world.env.now
    if world._on_wait is not None and now > robot.wait_since:  # (0 s: no wait)
        world._on_wait(now, robot.id, robot.wait_node, robot.wait_since,
                       now - robot.wait_since)


def forced(world: World, robot: Robot, node: int, n: int) -> None:
    """``robot`` draws ``n`` forced waits crossing ``node``: a hold the watchdog allows for."""
    world.held(n * world.wait_s)
    if world._on_forced is not None:
        world._on_forced(R.ForcedWait(world.env.now, robot.id, node, n, n * world.wait_s))


__all__ = ["asked", "cross", "end_wait", "forced"]
