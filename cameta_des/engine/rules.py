"""The traffic rules: which robot may take a slot of a node now. A joint plan's order of
entries into its nodes comes first (:mod:`.jointplan`), else the corridor rules and the gate
rule (:mod:`.corridors`); a full node's free slot goes to the highest-priority waiter they
let in."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .robot import Robot
    from .world import World

def allows(world: World, robot: Robot, node: int) -> bool:
    """The traffic rules: may ``robot`` take a slot of ``node``, the next node on its
    route, now?"""
    return admits(world, robot.id, robot.node, node, _then(robot))


def admits(world: World, rid: int, frm: int, node: int, then: int) -> bool:
    """The traffic rules for robot ``rid`` going from ``frm`` into ``node`` and then
    ``then`` (-1: none): a joint plan's order of entries into the node
    (:mod:`.jointplan`), else the corridor rules (:mod:`.corridors`)."""
    order = world.order.get(node)
    if order:  # a joint plan keeps the corridor rules by itself
        return order[0] == rid
    return not (world.corridors.entry_blocked(rid, frm, node)
                or gate_full(world, frm, node, then))


def ruled_out(world: World, robot: Robot, node: int) -> bool:
    """Whether only a corridor rule (not a full node, nor a joint plan) keeps ``robot``
    out of ``node``."""
    return world.free[node] > 0 and node not in world.order and not allows(world, robot, node)


def may_rotate(world: World, robot: Robot, node: int) -> bool:
    """Whether ``robot`` may move into full ``node`` in a rotation (the node's occupancy
    unchanged): the traffic rules, as for any entry."""
    return not world.special[node] or allows(world, robot, node)


def gate_full(world: World, frm: int, node: int, then: int) -> bool:
    """The gate rule (:mod:`.corridors`) for a robot entering ``node`` from ``frm`` before
    ``then``: at most all but one of a gate's robots go on into one-robot nodes; a robot
    coming out of a one-robot node is one the room is kept for."""
    corr = world.corridors
    if not corr.gate[node] or then < 0 or not corr.one[then] or corr.one[frm]:
        return False
    return _bound_in(world, node) >= world.capacity[node] - 1


def _bound_in(world: World, node: int) -> int:
    """How many of the robots holding ``node`` go from it into a one-robot node."""
    one = world.corridors.one
    robots = world.robots
    n = 0
    for h in world.holders[node]:
        r = robots[h]
        route = r.route
        if route is None:
            continue
        nodes = route.nodes
        # where node is on its route: where it stands, ahead, or granted (not moved yet)
        for j in range(r.i, min(r.ahead + 2, len(nodes) - 1)):
            if nodes[j] == node:
                if one[nodes[j + 1]]:
                    n += 1
                break
    return n


def first_allowed(world: World, node: int) -> int:
    """The highest-priority robot queued for ``node`` that the corridor rules let in."""
    robots = world.robots
    for _, rid in sorted(world.waiters[node]):
        if allows(world, robots[rid], node):
            return rid
    return -1


def hold_ahead(world: World, robot: Robot, nodes: tuple[int, ...], i: int) -> None:
    """Take the free nodes up to ``fleet.lookahead`` ahead of node ``i`` that the rules let
    ``robot`` into."""
    ahead = robot.ahead
    limit = min(i + world.lookahead - 1, len(nodes) - 1)
    while ahead < limit:
        k = ahead + 1
        node = nodes[k]
        if node not in nodes[i:ahead + 1]:
            then = nodes[k + 1] if k + 1 < len(nodes) else -1
            if world.special[node] and not admits(world, robot.id, nodes[k - 1], node, then):
                break
            if not world.try_take(robot, node):
                break
            if world.special[node]:
                world.corridors.enter(robot.id, nodes[k - 1], node)
            if world._on_reserve is not None:
                world._on_reserve(world.env.now, robot.id, node)
        elif node in world.order:
            break  # a plan's node entered again is asked for again, in its turn
        ahead = k
    robot.ahead = ahead


def _then(robot: Robot) -> int:
    """The node after the one a robot asks for on its route (-1: none)."""
    route = robot.route
    k = robot.i + 2
    return route.nodes[k] if route is not None and k < len(route.nodes) else -1


__all__ = ["admits", "allows", "first_allowed", "gate_full", "hold_ahead", "may_rotate",
           "ruled_out"]
