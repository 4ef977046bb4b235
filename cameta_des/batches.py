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

    def __init__(self, deliver: Callable[[R.Moves], None]) -> None:
        self._deliver = deliver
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

    def _row(self, op: int, t: float, robot: int, node: int) -> None:
        """A row's kind and the columns every row has (a new batch first, at a new second)."""
        if t >= self.end:
            if self.ops:
                self.flush()
            self.end = R.batch_end(t)
        self.ops.append(op)
        self.times.append(t)
        self.robot.append(robot)
        self.node.append(node)

    def enter(self, t: float, robot: int, node: int, prev: int, cell: Cell) -> None:
        self._row(R.OP_ENTER, t, robot, node)
        self.prev.append(prev)
        self.cell.append(cell)

    def leave(self, t: float, robot: int, node: int) -> None:
        self._row(R.OP_LEAVE, t, robot, node)

    def reserve(self, t: float, robot: int, node: int) -> None:
        self._row(R.OP_RESERVE, t, robot, node)

    def conflict(self, t: float, robot: int, node: int, blockers: tuple[int, ...]) -> None:
        self._row(R.OP_CONFLICT, t, robot, node)
        self.blockers.append(blockers)

    def wait(self, t: float, robot: int, node: int, since: float, duration_s: float) -> None:
        self._row(R.OP_WAIT, t, robot, node)
        self.since.append(since)
        self.duration_s.append(duration_s)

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


class SingleMoves:
    """The same calls as :class:`MovesBuffer`'s, each making its record and handing it on
    at once (where nobody reads batches): the handlers of the stream's ``emitter``."""

    def __init__(self, enter: Callable[[R.Record], None] | None,
                 leave: Callable[[R.Record], None] | None,
                 reserve: Callable[[R.Record], None] | None,
                 conflict: Callable[[R.Record], None] | None,
                 wait: Callable[[R.Record], None] | None) -> None:
        self._enter = enter
        self._leave = leave
        self._reserve = reserve
        self._conflict = conflict
        self._wait = wait

    def enter(self, t: float, robot: int, node: int, prev: int, cell: Cell) -> None:
        if self._enter is not None:
            self._enter(R.Enter(t, robot, node, prev, cell))

    def leave(self, t: float, robot: int, node: int) -> None:
        if self._leave is not None:
            self._leave(R.Leave(t, robot, node))

    def reserve(self, t: float, robot: int, node: int) -> None:
        if self._reserve is not None:
            self._reserve(R.Reserve(t, robot, node))

    def conflict(self, t: float, robot: int, node: int, blockers: tuple[int, ...]) -> None:
        if self._conflict is not None:
            self._conflict(R.Conflict(t, robot, node, blockers))

    def wait(self, t: float, robot: int, node: int, since: float, duration_s: float) -> None:
        if self._wait is not None:
            self._wait(R.Wait(t, robot, node, since, duration_s))


__all__ = ["MovesBuffer", "SingleMoves"]
