"""A route: the cell path a robot follows and its floor-node sequence, what is left of one,
and the ``Leg`` protocol of what planners and the ETA model read of either."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
import numpy.typing as npt

from .gridmap import SQRT2
from .types import CellIndex, NodeId


class Leg(Protocol):
    """What the planner and the ETA model read of a route (a :class:`Route`, or what is left
    of one): its floor nodes and the cell lengths travelled in each."""

    @property
    def nodes(self) -> Sequence[int]: ...

    @property
    def node_cost(self) -> Sequence[float]: ...


LegArrays = tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]


def leg_length(leg: Leg) -> float:
    """A leg's cell lengths added up (as ``sum`` adds them), kept like :func:`leg_arrays`."""
    kept: float | None = getattr(leg, "length", None)
    return kept if kept is not None else sum(leg.node_cost)


def leg_arrays(leg: Leg) -> LegArrays:
    """A leg's floor nodes and cell lengths as arrays: those a :class:`Route` (or what is
    left of one) keeps, made once for the dispatches that read it again; made here for any
    other leg."""
    kept: LegArrays | None = getattr(leg, "arrays", None)
    if kept is not None:
        return kept
    return np.asarray(leg.nodes, dtype=np.int64), np.asarray(leg.node_cost, dtype=np.float64)


class KeepsArrays:
    """Mixed into the frozen route records: :func:`leg_arrays` and :func:`leg_length`, kept
    (the planner reads every robot's at every dispatch)."""

    nodes: tuple[NodeId, ...]
    node_cost: tuple[float, ...]

    @cached_property
    def length(self) -> float:
        return sum(self.node_cost)

    @cached_property
    def arrays(self) -> LegArrays:
        return (np.asarray(self.nodes, dtype=np.int64),
                np.asarray(self.node_cost, dtype=np.float64))


@dataclass(frozen=True)
class Route(KeepsArrays):
    """A cell path and its floor-node sequence.

    ``nodes[i]`` is entered by the steps ``cells[ends[i-1]+1 .. ends[i]]`` (the first node holds
    the start cell); traversing it takes ``node_cost[i]`` cell lengths in ``node_steps[i]``
    moves. A node may appear more than once if the path leaves a tile and comes back.
    """

    cells: tuple[CellIndex, ...]
    nodes: tuple[NodeId, ...]
    ends: tuple[int, ...]
    node_cost: tuple[float, ...]
    node_steps: tuple[int, ...]
    straight: int
    diagonal: int
    waits: int = 0  # planned waits (a joint plan's), each one step, in ``node_cost`` too

    @cached_property
    def done(self) -> tuple[float, ...]:
        """``done[i]``: the cell lengths travelled once the robot stands in ``nodes[i]``
        (those of the nodes before it and of its own stretch in it)."""
        out, total = [], 0.0
        for c in self.node_cost:
            total += c
            out.append(total)
        return tuple(out)

    @property
    def cost(self) -> float:
        """Path length in cells (1 per straight move, √2 per diagonal move)."""
        return self.straight + self.diagonal * SQRT2

    @property
    def planned(self) -> float:
        """The route's time at full speed, in cell lengths: its length and planned waits."""
        return self.cost + self.waits

    @property
    def moves(self) -> int:
        return self.straight + self.diagonal


@dataclass(frozen=True)
class Remaining(KeepsArrays):
    """What is left of a route: the node a robot stands in (its remaining cell lengths in
    it) and the nodes after it (what the state database gives the planner)."""

    nodes: tuple[NodeId, ...]
    node_cost: tuple[float, ...]


__all__ = ["KeepsArrays", "Leg", "LegArrays", "Remaining", "Route", "leg_arrays",
           "leg_length"]
