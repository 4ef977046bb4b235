"""A live run as a dashboard source: the engine runs in a worker thread and its records wait in
a buffer until the screen takes them (the dashboard sees records only, live or replayed)."""

from __future__ import annotations

import threading
from collections import deque
from pathlib import Path
from typing import Any

from . import records as R
from .dashboard import DashState, Scene
from .dashboard.marks import Marks
from .engine.ports import Planner
from .engine.world import World
from .errors import UserError
from .runner import Prepared, RunResult, StopSwitch, simulate
from .scenario import Scenario
from .sinks import Sink


class _Buffer:
    """The sink between the engine thread and the screen; holds the engine back when it gets
    more than ``ahead_s`` simulated seconds ahead of what is shown."""

    kinds: frozenset[type[R.Record]] | None = None

    def __init__(self, ahead_s: float, switch: StopSwitch) -> None:
        self.switch = switch
        self.queue: deque[R.Record] = deque()
        self.ahead_s = ahead_s
        self.limit = ahead_s
        self.last_t = 0.0
        self.cond = threading.Condition()
        self.free_run = False

    def emit(self, rec: R.Record) -> None:
        t = rec.times[-1] if isinstance(rec, R.Moves) else rec.t
        if t > self.limit and not self.free_run:
            with self.cond:
                while t > self.limit and not self.free_run and not self.switch.requested:
                    self.cond.wait(0.25)
        if isinstance(rec, R.Moves):  # the screen shows each move at its time
            self.queue.extend(rec.records())
        else:
            self.queue.append(rec)
        self.last_t = t

    def release(self, limit: float | None = None) -> None:
        with self.cond:
            if limit is None:
                self.free_run = True
            else:
                self.limit = limit
            self.cond.notify_all()

    def close(self) -> None:
        pass


class LiveSource:
    """Runs the scenario in a worker thread; records are buffered until the screen takes
    them. ``sinks`` (the MCAP log) get every record as usual."""

    seekable = False

    def __init__(self, scenario: Scenario, prepared: Prepared, sinks: list[Sink] | None = None,
                 log_path: Path | None = None, ahead_s: float = 30.0,
                 switch: StopSwitch | None = None, planner: Planner | None = None,
                 world: World | None = None) -> None:
        self.scenario = scenario
        self.planner = planner
        self.world = world  # (one built beforehand: see runner.build_world)
        self.prepared = prepared
        self.scene = Scene(scenario.name, f"live: {scenario.name}", prepared.grid,
                           prepared.tiles, len(prepared.starts),
                           scenario.tasks.kind == "lifelong", log_path)
        self.switch = switch if switch is not None else StopSwitch()
        self._buffer = _Buffer(ahead_s, self.switch)
        self.marks = Marks()  # the bookmarks of the records taken so far
        self._sinks = list(sinks or [])
        self.result: RunResult | None = None
        self._error: str | None = None
        self._done = threading.Event()
        self.thread = threading.Thread(target=self._run, name="cameta-engine", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.result = simulate(self.scenario, [self._buffer, *self._sinks],
                                   prepared=self.prepared, switch=self.switch,
                                   planner=self.planner, world=self.world)
        except Exception as exc:  # shown on screen; the CLI reports it too
            self._error = f"{type(exc).__name__}: {exc}"
        finally:
            self._done.set()

    def available(self) -> float:
        if self._done.is_set():
            return float("inf")
        return self._buffer.last_t

    def finished(self) -> bool:
        return self._done.is_set()

    def end_time(self) -> float:
        return self._buffer.last_t if self._done.is_set() else float("inf")

    def take(self, until: float) -> list[R.Record]:
        q = self._buffer.queue
        out = []
        while q and q[0].t <= until:
            out.append(q.popleft())
        self.marks.add(out)
        return out

    def seek(self, t: float) -> DashState:
        raise UserError("a live run cannot seek")

    def playhead(self, t: float) -> None:
        self._buffer.release(t + self._buffer.ahead_s)

    def free_run(self) -> None:
        """Let the engine run to the end without waiting for the screen."""
        self._buffer.release()

    def summary(self) -> dict[str, Any] | None:
        return self.result.summary if self.result is not None else None

    def stop(self) -> None:
        self.switch.request()
        self._buffer.release()

    def wait(self, timeout: float | None = None) -> bool:
        return self._done.wait(timeout)

    def error(self) -> str | None:
        return self._error


__all__ = ["LiveSource"]
