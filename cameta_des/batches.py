"""The engine's column buffers for the hot record kinds: rows appended as they happen, handed
on as a :class:`~cameta_des.records.Moves` batch when a record of another kind is emitted,
when a row of the next simulated second comes, or when the run ends (:meth:`flush`)."""

from __future__ import annotations

import math
from collections.abc import Callable

from . import records as R
from .types import Cell


class MovesBuffer:
    """Rows of the hot kinds, by column, until :meth:`flush` hands them to ``deliver``."""

    def __init__(self, deliver: Callable[[R.Moves], None], eager: bool = False) -> None:
        self._deliver = deliver
        self.eager = eager  # each row handed on at once (a sink takes them one by one)
        self.end = -math.inf  # the first row after a flush starts a batch (and its second)
        self.ops: list[int] = []
        self.times: list[float] = []
        self.robot: list[int] = []
        self.node: list[int] = []
        self.prev: list[int] = []
        self.cell: list[Cell] = []
        self.blockers: list[tuple[int, ...]] = []
        self.since: list[float] = []
        self.duration_s: list[float] = []

    def _start(self, t: float) -> None:
        if self.ops:
            self.flush()
        self.end = R.batch_end(t)

    def enter(self, t: float, robot: int, node: int, prev: int, cell: Cell) -> None:
        if t >= self.end:
            self._start(t)
        self.ops.append(R.OP_ENTER)
        self.times.append(t)
        self.robot.append(robot)
        self.node.append(node)
        self.prev.append(prev)
        self.cell.append(cell)
        if self.eager:
            self.flush()

    def leave(self, t: float, robot: int, node: int) -> None:
        if t >= self.end:
            self._start(t)
        self.ops.append(R.OP_LEAVE)
        self.times.append(t)
        self.robot.append(robot)
        self.node.append(node)
        if self.eager:
            self.flush()

    def reserve(self, t: float, robot: int, node: int) -> None:
        if t >= self.end:
            self._start(t)
        self.ops.append(R.OP_RESERVE)
        self.times.append(t)
        self.robot.append(robot)
        self.node.append(node)
        if self.eager:
            self.flush()

    def conflict(self, t: float, robot: int, node: int, blockers: tuple[int, ...]) -> None:
        if t >= self.end:
            self._start(t)
        self.ops.append(R.OP_CONFLICT)
        self.times.append(t)
        self.robot.append(robot)
        self.node.append(node)
        self.blockers.append(blockers)
        if self.eager:
            self.flush()

    def wait(self, t: float, robot: int, node: int, since: float, duration_s: float) -> None:
        if t >= self.end:
            self._start(t)
        self.ops.append(R.OP_WAIT)
        self.times.append(t)
        self.robot.append(robot)
        self.node.append(node)
        self.since.append(since)
        self.duration_s.append(duration_s)
        if self.eager:
            self.flush()

    def flush(self) -> None:
        """Hand the rows so far on as one batch (nothing if there are none)."""
        self.end = -math.inf
        if not self.ops:
            return
        batch = R.Moves(self.times[0], self.ops, self.times, self.robot, self.node, self.prev,
                        self.cell, self.blockers, self.since, self.duration_s)
        self.ops, self.times, self.robot, self.node = [], [], [], []
        self.prev, self.cell, self.blockers, self.since, self.duration_s = [], [], [], [], []
        self._deliver(batch)


__all__ = ["MovesBuffer"]
