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

    def _row(self, t: float, robot: int, node: int) -> None:
        """The columns every row has (a new batch first, at a new second); the row's kind,
        appended last, makes it whole (see :meth:`flush`)."""
        if t >= self.end:
            if self.ops:
                self.flush()
            self.end = R.batch_end(t)
        self.times.append(t)
        self.robot.append(robot)
        self.node.append(node)

    def enter(self, t: float, robot: int, node: int, prev: int, cell: Cell) -> None:
        self._row(t, robot, node)
        self.prev.append(prev)
        self.cell.append(cell)
        self.ops.append(R.OP_ENTER)

    def leave(self, t: float, robot: int, node: int) -> None:
        self._row(t, robot, node)
        self.ops.append(R.OP_LEAVE)

    def reserve(self, t: float, robot: int, node: int) -> None:
        self._row(t, robot, node)
        self.ops.append(R.OP_RESERVE)

    def conflict(self, t: float, robot: int, node: int, blockers: tuple[int, ...]) -> None:
        self._row(t, robot, node)
        self.blockers.append(blockers)
        self.ops.append(R.OP_CONFLICT)

    def wait(self, t: float, robot: int, node: int, since: float, duration_s: float) -> None:
        self._row(t, robot, node)
        self.since.append(since)
        self.duration_s.append(duration_s)
        self.ops.append(R.OP_WAIT)

    def add(self, rec: R.Record) -> None:
        """A hot record as a row (one emitted whole, not by the engine's calls)."""
        if isinstance(rec, R.Enter):
            self.enter(rec.t, rec.robot, rec.node, rec.prev, rec.cell)
        elif isinstance(rec, R.Leave):
            self.leave(rec.t, rec.robot, rec.node)
        elif isinstance(rec, R.Reserve):
            self.reserve(rec.t, rec.robot, rec.node)
        elif isinstance(rec, R.Conflict):
            self.conflict(rec.t, rec.robot, rec.node, rec.blockers)
        elif isinstance(rec, R.Wait):
            self.wait(rec.t, rec.robot, rec.node, rec.since, rec.duration_s)
        else:
            raise TypeError(f"not a hot record: {rec.kind}")

    def flush(self) -> None:
        """Hand the rows so far on as one batch (nothing if there are none). A row cut short
        (an interrupt between its appends, run as Python) is dropped: ``ops`` says which
        rows are whole."""
        self.end = -math.inf
        if len(self.times) != len(self.ops):  # (a row's other columns come before its kind)
            self._trim()
        if not self.ops:
            return
        batch = R.Moves(self.times[0], self.ops, self.times, self.robot, self.node, self.prev,
                        self.cell, self.blockers, self.since, self.duration_s)
        self.ops, self.times, self.robot, self.node = [], [], [], []
        self.prev, self.cell, self.blockers, self.since, self.duration_s = [], [], [], [], []
        self._deliver(batch)

    def _trim(self) -> None:
        """Every column cut back to the rows ``ops`` holds (a row's kind comes last)."""
        n = len(self.ops)
        del self.times[n:], self.robot[n:], self.node[n:]
        e, c, w = R.kind_rows(self.ops)
        del self.prev[e:], self.cell[e:], self.blockers[c:], self.since[w:]
        del self.duration_s[w:]


class SingleMoves:
    """The same calls as :class:`MovesBuffer`'s, each making its record and handing it on
    at once (where nobody reads batches) to the stream's ``emitter`` of its kind (None: a
    kind nobody wants, whose call the engine never makes)."""

    def __init__(self, enter: Callable[[R.Record], None] | None,
                 leave: Callable[[R.Record], None] | None,
                 reserve: Callable[[R.Record], None] | None,
                 conflict: Callable[[R.Record], None] | None,
                 wait: Callable[[R.Record], None] | None) -> None:
        self._enter = enter or _nobody
        self._leave = leave or _nobody
        self._reserve = reserve or _nobody
        self._conflict = conflict or _nobody
        self._wait = wait or _nobody

    def enter(self, t: float, robot: int, node: int, prev: int, cell: Cell) -> None:
        self._enter(R.Enter(t, robot, node, prev, cell))

    def leave(self, t: float, robot: int, node: int) -> None:
        self._leave(R.Leave(t, robot, node))

    def reserve(self, t: float, robot: int, node: int) -> None:
        self._reserve(R.Reserve(t, robot, node))

    def conflict(self, t: float, robot: int, node: int, blockers: tuple[int, ...]) -> None:
        self._conflict(R.Conflict(t, robot, node, blockers))

    def wait(self, t: float, robot: int, node: int, since: float, duration_s: float) -> None:
        self._wait(R.Wait(t, robot, node, since, duration_s))


def _nobody(rec: R.Record) -> None:
    pass


__all__ = ["MovesBuffer", "SingleMoves"]
