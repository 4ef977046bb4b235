"""The oracle's ETAs: simulate the fleet forward from the current state, once per candidate,
under the same noise streams (each robot's forced waits continue where they are).

The copy starts every robot on a route at the first cell of the floor node it stands in, on
the rest of its route, with that node's time counted in full (the engine does not track a
robot's cell inside a node); one-shot robots still waiting for their dispatch set off on their
shortest routes; robots not on a route stand still where they are, and those that arrived in a
one-shot run have left the floor (another may stand on their goal now). At a dispatch
at the start of a one-shot run this is the exact state. No record of the copies reaches the
run's sinks.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .. import records as R
from ..route import Route
from ..sinks import ListSink, Stream
from ..types import ARRIVED

if TYPE_CHECKING:
    from ..engine.ports import FleetView, RobotView, TwinFactory


def forward_arrivals(world: FleetView, robot: RobotView, candidate: Route, deadline: float,
                     others: npt.NDArray[np.int64], twin_of: TwinFactory
                     ) -> npt.NDArray[np.float64]:
    """Arrival times (simulated, absolute) of ``others`` (robot ids on routes) and then of
    ``robot`` on ``candidate`` (towards ``deadline``), simulating a copy of the world (made
    by ``twin_of``) from now to the end (priorities as in the world: by deadline buffer)."""
    now = world.now()
    starts, legs = [], {}
    moving = set(others.tolist())
    for r in world.robots:
        pending = world.pending.get(r.id)
        if r.id == robot.id:
            starts.append(candidate.cells[0])
            legs[r.id] = candidate
        elif pending is not None and r.id in moving:  # sets off now, on its shortest route
            starts.append(pending[0].cells[0])
            legs[r.id] = pending[0]
        elif r.route is not None and r.state != ARRIVED and r.id in moving:
            first = r.route.ends[r.i - 1] + 1 if r.i > 0 else 0
            cells = r.route.cells[first:]
            starts.append(cells[0])
            legs[r.id] = world.router.route(cells, world.tiles)
        else:
            starts.append(r.cell if r.route is not None else r.goal)
    sink = ListSink([R.Arrive])
    until = world.scenario.run.until_s - now
    scenario = world.scenario.model_copy(update={"run": world.scenario.run.model_copy(
        update={"until_s": max(until, 1.0)}), "changes": []})  # (the floor as it is now)
    twin = twin_of(scenario, starts, Stream([sink]))
    twin.one_shot = True  # ends when the robots on routes have arrived
    for r, t in zip(world.robots, twin.robots, strict=True):
        t.forced = r.forced.copy()
    twin.place(frozenset(r.id for r in world.robots if r.state == ARRIVED))
    twin.close([v for v, shut in enumerate(world.closed) if shut])  # (its robots placed)
    for rid, leg in legs.items():
        dl = (deadline if rid == robot.id else world.pending[rid][1] if rid in world.pending
              else world.robots[rid].deadline)
        twin.dispatch(twin.robots[rid], leg, leg.cells[-1], rid, "goal", dl - now)
    for t in twin.robots:
        if t.id not in legs:
            t.state = ARRIVED  # standing still, counted as done
            twin.count.arrivals += 1
    twin.run()
    arrival = {rec.robot: now + rec.t for rec in sink.records if isinstance(rec, R.Arrive)}
    order = [*others.tolist(), robot.id]
    return np.array([arrival.get(i, math.inf) for i in order])


__all__ = ["forward_arrivals"]
