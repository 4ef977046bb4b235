"""The state database: every robot's committed route, position and progress.

The engine keeps it as it runs: a robot's committed route is the one it was last dispatched
or rerouted on, its position the node of that route it stands in, its progress the time it
entered that node. This module reads it the way the planner agent needs it at a dispatch: what
is left of every other robot's route, from now. (Compiled with mypyc: the planner reads every
robot at every dispatch, a million robot reads to plan the 1000-robot one-shot start.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ..route import Leg, Remaining
from ..types import ARRIVED

if TYPE_CHECKING:
    from ..engine.ports import FleetView


@dataclass(frozen=True)
class Snapshot:
    """The fleet at one moment, without the robot being dispatched."""

    now: float
    robots: npt.NDArray[np.int64]  # ids of the robots on a route
    legs: tuple[Leg, ...]  # a committed route itself where nothing of it is behind
    deadlines: npt.NDArray[np.float64]  # absolute time each must reach its current goal by
    lengths: npt.NDArray[np.float64]  # each leg's cell lengths added up (its leg_length)

    def __len__(self) -> int:
        return len(self.legs)


class StateDB:
    """The planner's view of the world's committed routes."""

    def __init__(self, world: FleetView) -> None:
        self.world = world

    def snapshot(self, exclude: int = -1) -> Snapshot:
        """Every robot on a route but ``exclude``: what is left of it, from now. One-shot
        robots still waiting for their dispatch at the start (they set off at the same
        moment) count on their shortest routes."""
        w = self.world
        now, speed = w.now(), 1.0 / w.inv_speed
        ids: list[int] = []
        legs: list[Leg] = []
        tc: list[float] = []
        lengths: list[float] = []
        for r in w.robots:
            if r.id == exclude:
                continue
            pending = w.pending.get(r.id)
            if pending is not None:
                planned, deadline = pending
                legs.append(planned)
                lengths.append(planned.length)
                ids.append(r.id)
                tc.append(deadline)
                continue
            route = r.route
            if route is None or r.leg == "aside" or r.state == ARRIVED:
                continue
            i = r.i
            spent = (now - r.entered) * speed  # cell lengths of the current node behind it
            if i == 0 and spent <= 0.0:
                legs.append(route)
                lengths.append(route.length)
            else:
                first = max(0.0, route.node_cost[i] - spent)
                rest = Remaining(route.nodes[i:], (first, *route.node_cost[i + 1:]))
                legs.append(rest)
                lengths.append(rest.length)
            ids.append(r.id)
            tc.append(r.deadline - r.after_s)  # the current leg's share of the deadline
        return Snapshot(now, np.asarray(ids, dtype=np.int64), tuple(legs),
                        np.asarray(tc, dtype=np.float64), np.asarray(lengths, dtype=np.float64))


__all__ = ["Snapshot", "StateDB"]
