"""Where the dashboard's records come from: a live run (the engine in a worker thread) or a
log (through the MCAP reader). Both offer the same small interface; the app never asks which.
"""

from __future__ import annotations

import bisect
import tempfile
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import yaml

from .. import records as R
from ..engine.world import World
from ..errors import UserError
from ..gridmap import GridMap, load_image
from ..logreader import LogError, LogReader
from ..movingai import load_map
from ..planner.agent import Planner
from ..runner import Prepared, RunResult, StopSwitch, make_tiles, simulate
from ..scenario import Scenario, scenario_from_dict
from ..sinks import Sink
from ..tiles import TileGraph
from .state import DashState


@dataclass(frozen=True)
class Scene:
    """What does not change during a run: the map, its tiles, the fleet size."""

    name: str
    label: str  # what the header says: "live: <scenario>" or "replay: <file>"
    grid: GridMap
    tiles: TileGraph
    robots: int
    lifelong: bool
    log_path: Path | None


class Source(Protocol):
    """A stream of the engine's records, consumed up to a simulated time."""

    scene: Scene
    seekable: bool

    def available(self) -> float:
        """Records up to this simulated time can be taken now."""

    def finished(self) -> bool:
        """No record will come after what :meth:`available` covers."""

    def end_time(self) -> float:
        """The time of the last record (infinite while a live run goes on)."""

    def take(self, until: float) -> list[R.Record]:
        """The next records with ``t <= until``, in stream order."""

    def seek(self, t: float) -> DashState:
        """(Seekable sources) the state after every record with ``t' <= t``; taking goes on
        from there."""

    def playhead(self, t: float) -> None:
        """The screen shows time ``t`` (a live run keeps at most a little ahead of it)."""

    def summary(self) -> dict[str, Any] | None:
        """The run's summary once it is known."""

    def stop(self) -> None:
        """Stop producing (a live run ends ``stopped``; its log is finished)."""

    def error(self) -> str | None:
        """What went wrong producing records, if anything."""


# -- live ------------------------------------------------------------------------------------------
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
        if rec.t > self.limit and not self.free_run:
            with self.cond:
                while rec.t > self.limit and not self.free_run and not self.switch.requested:
                    self.cond.wait(0.25)
        self.queue.append(rec)
        self.last_t = rec.t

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


# -- replay ----------------------------------------------------------------------------------------
SNAPSHOT_EVERY = 10_000  # records between kept states (seeking folds at most this many)


def _scene_from_log(log: LogReader, path: Path) -> tuple[Scenario, GridMap]:
    run = log.metadata.get("run")
    if run is None or "scenario_yaml" not in run:
        raise LogError(f"{path}: no run metadata: not a log written by `cameta-des run`")
    scenario = scenario_from_dict(yaml.safe_load(run["scenario_yaml"]),
                                  source=path.with_suffix(".yaml"))
    cfg = scenario.map
    maps = [a for a in log.attachments if a.name not in ("scenario.yaml",)]
    if not maps:
        raise LogError(f"{path}: the map attachment is missing")
    suffix = Path(maps[0].name).suffix or ".map"
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / f"map{suffix}"
        f.write_bytes(maps[0].data)
        grid = (load_image(f, cfg.threshold, cfg.negate) if cfg.image is not None
                else load_map(f))
    return scenario, grid


class LogSource:
    """Plays a log back. Records are decoded once; states are kept every
    :data:`SNAPSHOT_EVERY` records so that a seek folds at most that many."""

    seekable = True

    def __init__(self, path: Path) -> None:
        with LogReader(path) as log:
            scenario, grid = _scene_from_log(log, path)
            self.records = list(log.records())
            self.problems = list(log.problems)
            self._summary = log.summary
        if not self.records:
            damaged = f" ({self.problems[0]})" if self.problems else ""
            raise LogError(f"{path}: the log holds no run: none of its records could be "
                           f"read{damaged}")
        if not isinstance(self.records[0], R.RunStart):  # its first chunk is damaged
            why = self.problems[0] if self.problems else "it is missing"
            raise LogError(
                f"{path}: the run's start cannot be read ({why}); replay starts from it, so "
                f"it cannot show this log. {len(self.records):,} later records from "
                f"t={self.records[0].t:g} s are readable: `cameta-des inspect {path} "
                "--records` lists them")
        start = self.records[0]
        assert isinstance(start, R.RunStart)
        self.start = start
        self.times = [r.t for r in self.records]
        tiles = make_tiles(scenario, grid)
        self.scene = Scene(scenario.name, f"replay: {path.name}", grid, tiles, start.robots,
                           start.task_kind == "lifelong", path)
        self._next = 0
        self._snapshots: list[tuple[int, DashState]] = []  # (records folded, state)

    def available(self) -> float:
        return float("inf")

    def finished(self) -> bool:
        return True

    def end_time(self) -> float:
        return self.times[-1]

    def take(self, until: float) -> list[R.Record]:
        j = bisect.bisect_right(self.times, until, lo=self._next)
        out = self.records[self._next:j]
        self._next = j
        return out

    def seek(self, t: float) -> DashState:
        j = bisect.bisect_right(self.times, t)
        k = bisect.bisect_right([n for n, _ in self._snapshots], j) - 1
        if k >= 0:
            done, kept = self._snapshots[k]
            state = kept.copy()
        else:
            done, state = 0, DashState.from_start(self.start)
        while done < j:  # fold, keeping a state at every multiple of SNAPSHOT_EVERY
            stop = min(j, (done // SNAPSHOT_EVERY + 1) * SNAPSHOT_EVERY)
            state.apply(self.records[done:stop])
            done = stop
            if done % SNAPSHOT_EVERY == 0 and all(n != done for n, _ in self._snapshots):
                self._snapshots.append((done, state.copy()))
                self._snapshots.sort(key=lambda s: s[0])
        state.advance(t)
        self._next = j
        return state

    def playhead(self, t: float) -> None:
        pass

    def summary(self) -> dict[str, Any] | None:
        return self._summary

    def stop(self) -> None:
        pass

    def error(self) -> str | None:
        return None


__all__ = ["LiveSource", "LogSource", "Scene", "Source"]
