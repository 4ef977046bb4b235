"""A robot: its task, route, forced-wait stream and the SimPy process that drives it."""

from __future__ import annotations

import math
import random
from collections.abc import Generator
from typing import TYPE_CHECKING, Any

import simpy

from ..route import Route
from ..types import ARRIVED, IDLE
from . import conflicts, rules

if TYPE_CHECKING:
    from .world import World


GRANTED = "granted"
REROUTED = "rerouted"
ASSIGNED = "assigned"


class ForcedWaits:
    """Bernoulli forced waits per step, sampled as geometric gaps (one draw per wait)."""

    __slots__ = ("_log1mp", "_rng", "gap")

    def __init__(self, p: float, seed: int) -> None:
        self._rng = random.Random(seed)
        self._log1mp = math.log1p(-p) if 0.0 < p < 1.0 else (0.0 if p == 0.0 else -math.inf)
        self.gap = self._draw()

    def _draw(self) -> float:
        if self._log1mp == 0.0:
            return math.inf
        if self._log1mp == -math.inf:
            return 1.0
        return float(int(math.log(1.0 - self._rng.random()) / self._log1mp) + 1)

    def reprobe(self, p: float) -> None:
        """Another probability from here on, the same stream: the wait to the next forced
        wait is drawn again (a geometric one has no memory of the old)."""
        self._log1mp = math.log1p(-p) if 0.0 < p < 1.0 else (0.0 if p == 0.0 else -math.inf)
        self.gap = self._draw()

    def copy(self) -> ForcedWaits:
        """An independent copy: the same draws from here on."""
        out = ForcedWaits(0.0, 0)
        out._log1mp, out.gap = self._log1mp, self.gap
        out._rng.setstate(self._rng.getstate())
        return out

    def count(self, steps: int) -> int:
        """Forced waits while making ``steps`` moves (advances the stream)."""
        if self.gap > steps:
            self.gap -= steps
            return 0
        n = 0
        rem = float(steps)
        while self.gap <= rem:
            n += 1
            rem -= self.gap
            self.gap = self._draw()
        self.gap -= rem
        return n


class Robot:
    """One robot. ``route.nodes[i]`` is the node it is in; it holds nodes ``i..ahead``."""

    # per-robot statistics live in the record stream (the summary sink), not here
    __slots__ = (
        "adapted", "after_s", "ahead", "deadline", "entered", "event", "forced", "goal",
        "handed", "i", "id", "key",
        "leg", "node", "proc", "route", "start", "state", "task", "tried_joint", "troubles",
        "wait_event", "wait_node", "wait_since", "waiting_for", "world",
    )

    def __init__(self, world: World, rid: int, start: int, forced: ForcedWaits) -> None:
        self.world = world
        self.id = rid
        self.start = start
        self.goal = start
        self.forced = forced
        self.route: Route | None = None
        self.node = int(world.tiles.cell_node[start])  # the node it stands in
        self.i = 0
        self.ahead = 0
        self.state = IDLE
        self.key: tuple[float, int] = (math.inf, rid)
        self.waiting_for = -1
        self.wait_since = 0.0
        self.wait_node = -1
        self.event: Any = None  # what it waits on: its wait event, or the idle one
        self.wait_event: Any = world.env.event()
        self.handed = -1
        self.adapted = (-1.0, 0)  # (time, count) of the local planner's last route changes
        self.troubles = 0  # deadlocks it has been in
        self.tried_joint = 0  # its troubles when a joint plan for it last failed
        self.task = -1
        self.leg = ""
        self.deadline = math.inf
        self.after_s = 0.0  # naive time its task needs after this leg (pickup: the drop)
        self.entered = 0.0  # when it entered the node it stands in
        self.proc: Any = None  # its SimPy process (interrupted: taken off the floor)

    @property
    def cell(self) -> int:
        """The cell it stands on at the end of its current node's stretch of path."""
        if self.route is None:
            return self.goal
        return self.route.cells[self.route.ends[self.i]]

    def process(self) -> Generator[Any, Any, None]:
        w = self.world
        env = w.env
        wait_s = w.wait_s
        inv_speed = w.inv_speed
        forced = self.forced
        # the tile resources: try_take, and release's common case, inlined
        free, holders, waiters, watch = w.free, w.holders, w.waiters, w.watch
        special = w.special  # corridor nodes and their gates: grants follow their rules
        count = w.count
        on_enter = w.on_enter
        plain_leave = w.on_leave is None  # no Leave record to emit
        lookahead = w.lookahead
        crossing = w.crossing  # cell level, 8-connected: diagonals of a square do not cross
        xy = w.xy
        rid = self.id
        clock = w.clock
        step = clock.step_event()  # one timeout re-armed for every node
        try:  # until it arrives, or is taken off the floor (interrupted)
            while True:
                route = self.route
                if route is None:
                    self.state = IDLE
                    self.event = env.event()
                    yield self.event
                    w.events += 1
                    continue
                # along this route until it arrives or the local planner gives it another
                nodes, node_steps, node_cost = route.nodes, route.node_steps, route.node_cost
                last = len(nodes) - 1
                while True:
                    i = self.i
                    steps = node_steps[i]
                    dur = node_cost[i] * inv_speed
                    if forced.gap <= steps:
                        n = forced.count(steps)
                        dur += n * wait_s
                        conflicts.forced(w, self, nodes[i], n)
                    else:
                        forced.gap -= steps
                    if dur > 0.0:
                        clock.after(step, dur)
                        yield step
                        w.events += 1
                        if self.route is not route:  # a new route while it moved (a fleet plan)
                            break
                    if i == last:
                        break
                    if self.ahead == i:
                        nxt = nodes[i + 1]
                        if free[nxt] > 0 and (not special[nxt] or rules.allows(w, self, nxt)):
                            free[nxt] -= 1
                            holders[nxt].add(rid)
                            if special[nxt]:
                                w.corridors.enter(rid, self.node, nxt)
                        else:
                            ev = w.block(self, nxt)
                            if ev is not None:
                                outcome = yield ev
                                w.events += 1
                                if outcome == REROUTED:
                                    conflicts.end_wait(w, self)
                                    break
                            conflicts.end_wait(w, self)
                        self.ahead = i + 1
                    if crossing:
                        a, b = route.cells[route.ends[i]], route.cells[route.ends[i] + 1]
                        late = conflicts.cross(w, self, a, b, nodes[i + 1])
                        if late > 0.0:  # a robot crosses the square the other way: after it
                            clock.after(step, late)
                            yield step
                            w.events += 1
                            conflicts.end_wait(w, self)
                            conflicts.cross(w, self, a, b, nodes[i + 1])
                    # into nodes[i + 1]; out of nodes[i] unless it holds it further on
                    old = nodes[i]
                    i += 1
                    self.node = nxt = nodes[i]
                    self.i = i
                    self.entered = now = clock.now()
                    count.transitions += 1
                    if on_enter is not None:
                        on_enter(now, rid, nxt, old, xy[route.cells[route.ends[i - 1] + 1]])
                    if special[nxt] or special[old]:
                        w.crossed(self, old, nxt)
                    ahead = self.ahead
                    if ahead == i or old not in nodes[i:ahead + 1]:
                        if plain_leave and self.handed != old and not waiters[old]:
                            holders[old].discard(rid)  # World.release's common case
                            free[old] += 1
                            if watch and old in watch:
                                w.wake(old)
                        else:
                            w.release(self, old)
                    if lookahead > 1:
                        rules.hold_ahead(w, self, nodes, i)
                if self.route is not route:  # rerouted while it waited: along the new route
                    continue
                yield from w.arrive(self)
                if self.state == ARRIVED:
                    return
        except simpy.Interrupt:
            return


__all__ = ["ForcedWaits", "Robot"]
