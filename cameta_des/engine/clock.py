"""SimPy's event queue, used directly: the one module of the engine that reaches past SimPy's
public API.

The hot loop schedules an event for every node a robot crosses; SimPy's ``env.timeout`` and
``Event.succeed`` cost an allocation and two Python calls each. Here a reusable event is
re-armed and pushed on the queue as ``Environment.schedule`` does (SimPy 4: a heap of
``(time, priority, id, event)``; an event's state in ``_ok`` and ``_value``), which is all
this module relies on; ``tests/test_engine.py`` holds it to SimPy's own ordering.
"""

from __future__ import annotations

import heapq
from typing import Any

import simpy
from simpy.events import NORMAL, PENDING, EventPriority

LATE = EventPriority(NORMAL + 1)  # after everything else at an instant


class Clock:
    """The environment's time and queue, for events the engine re-arms."""

    def __init__(self, env: simpy.Environment) -> None:
        self.env = env
        self._queue: Any = env._queue
        self._eid: Any = env._eid

    def now(self) -> float:
        t: float = self.env._now
        return t

    def step_event(self) -> Any:
        """An event that :meth:`after` re-arms, again and again (a Timeout without the
        allocation)."""
        ev = self.env.event()
        ev._ok, ev._value = True, None
        return ev

    def after(self, ev: Any, delay: float) -> None:
        """``ev`` (a :meth:`step_event`) triggers ``delay`` from now."""
        ev.callbacks = []
        heapq.heappush(self._queue, (self.env._now + delay, NORMAL,
                                     next(self._eid), ev))

    def rearm(self, ev: Any) -> None:
        """``ev``, triggered before, waits to be triggered again (one wait event a robot)."""
        ev.callbacks, ev._value = [], PENDING

    def succeed(self, ev: Any, value: Any) -> None:
        """``ev.succeed(value)``, written out (two Python calls less per granted wait)."""
        if ev._value is not PENDING:
            raise RuntimeError(f"{ev} has already been triggered")
        ev._ok, ev._value = True, value
        heapq.heappush(self._queue, (self.env._now, NORMAL,
                                     next(self._eid), ev))

    def at_instant_end(self, callback: Any) -> None:
        """``callback(event)`` once everything else at this simulated instant has happened."""
        ev = self.env.event()
        ev._ok, ev._value = True, None
        ev.callbacks.append(callback)
        heapq.heappush(self._queue, (self.env._now, LATE,
                                     next(self._eid), ev))


__all__ = ["LATE", "Clock"]
