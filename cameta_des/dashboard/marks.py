"""Bookmarks: the notable moments of a run (a deadlock, a reroute, a late arrival, a
gridlock, a closure) that ``n`` / ``N`` jump between (those the event filter lets through),
and the timeline that shows them under the header."""

from __future__ import annotations

import bisect
from collections.abc import Callable, Iterable

from rich.text import Text

from .. import records as R
from .state import Event

STYLES = {"deadlock": "red", "reroute": "yellow", "late": "magenta", "gridlock": "bold red",
          "closure": "cyan"}
# which a timeline cell shows of several
ORDER = ("gridlock", "closure", "late", "deadlock", "reroute")


def notable(rec: R.Record) -> Event | None:
    """The bookmark a record makes, if any (its kind one of :data:`STYLES`)."""
    if isinstance(rec, R.Deadlock) and rec.counted:
        return Event(rec.t, "deadlock", rec.robots, f"deadlock, {rec.action}")
    if isinstance(rec, R.Reroute):
        return Event(rec.t, "reroute", (rec.robot,), f"rerouted ({rec.reason})")
    if isinstance(rec, R.Arrive) and rec.late:
        return Event(rec.t, "late", (rec.robot,), f"{rec.leg} reached late")
    if isinstance(rec, R.Gridlock):
        return Event(rec.t, "gridlock", rec.waiting, "gridlock")
    if isinstance(rec, R.Closure):
        return Event(rec.t, "closure", (), f"{len(rec.nodes)} floor node(s) closed")
    return None


class Marks:
    """The bookmarks seen so far, in time order (records come in time order)."""

    def __init__(self, records: Iterable[R.Record] = ()) -> None:
        self.marks: list[Event] = []
        self.times: list[float] = []
        self.add(records)

    def add(self, records: Iterable[R.Record]) -> None:
        for rec in records:
            mark = notable(rec)
            if mark is not None:
                self.marks.append(mark)
                self.times.append(mark.t)

    def after(self, t: float, step: int, keep: Callable[[Event], bool]) -> Event | None:
        """The first kept mark after ``t`` (``step`` 1), or the last before it (-1)."""
        if step > 0:
            i = bisect.bisect_right(self.times, t + 1e-9)
            found = (m for m in self.marks[i:] if keep(m))
        else:
            i = bisect.bisect_left(self.times, t - 1e-9)
            found = (m for m in reversed(self.marks[:i]) if keep(m))
        return next(found, None)

    def timeline(self, now: float, end: float, width: int,
                 keep: Callable[[Event], bool]) -> Text:
        """One line ``width`` wide over the run's ``[0, end]``: the kept marks, by kind,
        and the playhead at ``now``."""
        width = max(width, 10)
        span = end if end > 0 else 1.0
        cells: list[str] = [""] * width
        for m in self.marks:
            if not keep(m):
                continue
            x = min(width - 1, int(m.t / span * width))
            if not cells[x] or ORDER.index(m.kind) < ORDER.index(cells[x]):
                cells[x] = m.kind
        head = min(width - 1, int(now / span * width))
        out = Text()
        for x, kind in enumerate(cells):
            if x == head:
                out.append("┃", "bold cyan")
            elif kind:
                out.append("▮", STYLES[kind])
            else:
                out.append("─", "dim")
        return out


__all__ = ["Marks", "notable"]
