"""Where the dashboard's records come from: the interface every source offers (a live run,
``cameta_des.live.LiveSource``, or a log, :class:`LogSource` here); the app never asks which.
"""

from __future__ import annotations

import bisect
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import yaml

from .. import records as R
from ..floor import make_tiles
from ..gridmap import GridMap, load_image
from ..inspect import not_a_run
from ..logreader import LogError, LogReader
from ..movingai import load_map
from ..scenario import Scenario, scenario_from_dict
from ..tiles import TileGraph
from .marks import Marks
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
    marks: Marks  # the bookmarks: a log's all, a live run's so far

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


# -- replay ----------------------------------------------------------------------------------------
SNAPSHOT_EVERY = 10_000  # records between kept states (seeking folds at most this many)


def _scene_from_log(log: LogReader, path: Path) -> tuple[Scenario, GridMap]:
    run = log.metadata.get("run")
    if run is None or "scenario_yaml" not in run:
        raise LogError(f"{path}: {not_a_run(log)}")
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
            self.records = list(log.singles())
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
        self.marks = Marks(self.records)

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


__all__ = ["LogSource", "Scene", "Source"]
