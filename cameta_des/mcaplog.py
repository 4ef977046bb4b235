"""The MCAP sink: every record of a run, plus pictures for Foxglove, in one crash-safe file.

Records are gathered per *frame* of simulated time (``frame_s``) and written when the stream
passes the frame's end: one batch message per record kind (see :mod:`.logformat`), the tile
occupancy as a ``foxglove.Grid`` (every few frames on a floor of over 2^18 tiles), the robots
and goals that changed as a ``foxglove.SceneUpdate`` (all of them every ``keyframe_s``, so a
viewer that seeks finds everyone), and readable lines as ``foxglove.Log``. The map is a
``foxglove.Grid`` at time 0.

A chunk is closed at the first frame end after ``chunk_bytes`` of messages or ``flush_s`` of
wall time and handed to the file's writer thread (:mod:`.mcapfile`), which writes it and
flushes it to the operating system, so a run killed at any moment leaves a file readable up
to the chunks still queued (a few at most). :meth:`finish` writes the summary as the last
metadata record and the MCAP summary section (the index a reader seeks with).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from . import foxglove as fx
from . import records as R
from .errors import UserError
from .fleet import FleetState
from .gridmap import GridMap
from .logformat import (
    EPOCH_ISO,
    GOALS_TOPIC,
    LOG_TOPIC,
    MAP_TOPIC,
    MOVES_TOPIC,
    OCCUPANCY_TOPIC,
    PROFILE,
    ROBOTS_TOPIC,
    encode_batch,
    encode_moves,
    foxglove_schema,
    log_time,
    moves_schema,
    record_schema,
    schema_name,
    sealed,
    topic,
)
from .mcapfile import McapFile
from .movingai import map_text
from .outputs import LOCK, file_name, open_locked
from .scenario import Scenario
from .tiles import TileGraph
from .types import LATE, STATE_NAMES

# the most tiles the occupancy picture has before it is written less often than every frame
OCCUPANCY_PIXELS = 1 << 18


def default_log_path(scenario: Scenario, logs: Path | None = None) -> Path:
    """``logs/<scenario>-<UTC time>.mcap`` (the folder: ``$CAMETA_DES_LOGS`` if set and not
    empty); a second run within the same second gets ``-2``, ``-3``, ... The scenario's name
    is made a safe file name (it never leads out of the folder)."""
    folder = logs if logs is not None else Path(os.environ.get("CAMETA_DES_LOGS") or "logs")
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    name = file_name(scenario.name)
    path = folder / f"{name}-{stamp}.mcap"
    n = 2
    while any(p.exists() for p in (path, path.with_suffix(".json"),
                                   folder / f".{path.stem}.json{LOCK}")):  # (one a run holds)
        path = folder / f"{name}-{stamp}-{n}.mcap"
        n += 1
    return path


class McapSink:
    """Writes the run to ``path``. Build it before the run, :meth:`finish` it after."""

    kinds: frozenset[type[R.Record]] | None = None  # everything, the hot kinds as batches

    def __init__(self, path: Path, scenario: Scenario, grid: GridMap, tiles: TileGraph, *,
                 frame_s: float = 1.0, keyframe_s: float = 30.0, chunk_bytes: int = 1 << 20,
                 flush_s: float = 1.0, occupancy_pixels: int = OCCUPANCY_PIXELS) -> None:
        self.path = path
        if not (frame_s >= R.BATCH_S and float(frame_s / R.BATCH_S).is_integer()):
            raise ValueError(f"frame_s: expected whole simulated seconds (a batch of moves lies "
                             f"within one), got {frame_s!r}")
        self.frame_s = frame_s
        self.keyframe_s = keyframe_s
        self.chunk_bytes = chunk_bytes
        self.flush_s = flush_s
        self.grid = grid
        self.tiles = tiles
        self.cell_m = scenario.map.cell_size_m
        try:
            self._file = open_locked(path, "--out")  # closed in finish()
        except OSError as exc:
            raise UserError(f"{path}: cannot write the log there ({exc.strerror or exc}); "
                            "give another --out, or --no-log") from None
        self._w = McapFile(self._file, PROFILE, f"cameta-des {__version__}")
        self._channels: dict[type[R.Record], int] = {}
        for cls in R.RECORD_TYPES:
            if cls in R.HOT:  # (in the batches)
                continue
            sid = self._w.register_schema(schema_name(cls), "jsonschema", record_schema(cls))
            self._channels[cls] = self._w.register_channel(topic(cls), "json", sid)
        sid = self._w.register_schema("cameta.Moves", "jsonschema", moves_schema())
        self._moves_ch = self._w.register_channel(MOVES_TOPIC, "json", sid)
        fox = {n: self._w.register_schema(f"foxglove.{n}", "jsonschema", foxglove_schema(n))
               for n in ("Grid", "SceneUpdate", "Log")}
        self._map_ch = self._w.register_channel(MAP_TOPIC, "json", fox["Grid"])
        self._occ_ch = self._w.register_channel(OCCUPANCY_TOPIC, "json", fox["Grid"])
        self._scene_ch = self._w.register_channel(ROBOTS_TOPIC, "json", fox["SceneUpdate"])
        self._goal_ch = self._w.register_channel(GOALS_TOPIC, "json", fox["SceneUpdate"])
        self._log_ch = self._w.register_channel(LOG_TOPIC, "json", fox["Log"])
        self._w.add_metadata("run", sealed({
            "scenario": scenario.name, "seed": str(scenario.seed),
            "planner": scenario.planner.kind, "version": __version__,
            "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "log_time_epoch": EPOCH_ISO, "frame_s": repr(frame_s),
            "scenario_yaml": scenario.to_yaml(),
        }))
        now = time.time_ns()
        self._w.add_attachment(now, log_time(0.0), "scenario.yaml", "application/yaml",
                               scenario.to_yaml().encode())
        src = scenario.map.file or scenario.map.image
        if src is not None:
            self._w.add_attachment(now, log_time(0.0), Path(src).name,
                                   "application/octet-stream", Path(src).read_bytes())
        else:
            self._w.add_attachment(now, log_time(0.0), f"{scenario.name}.map", "text/plain",
                                   map_text(grid).encode())
        walls = np.where(grid.free, 0, 100).astype(np.uint8)
        self._w.add_message(self._map_ch, log_time(0.0), fx.grid(log_time(0.0), walls,
                                                                   self.cell_m))
        # tile occupancy: node -> tile pixel; capacity per tile; the picture kept up to date
        # at the nodes whose occupancy changed (a floor of a million tiles is not recounted
        # every frame), and written every frame, or every few on floors of over 2^18 tiles
        size = tiles.size
        self._tile_shape = (-(-grid.height // size), -(-grid.width // size))
        tx, ty = tiles.node_tile[:, 0], tiles.node_tile[:, 1]
        node_pixel = ty * self._tile_shape[1] + tx
        n_pix = self._tile_shape[0] * self._tile_shape[1]
        self._node_pixel: list[int] = node_pixel.tolist()
        self._tile_cap: list[float] = np.bincount(node_pixel, weights=tiles.capacity,
                                                  minlength=n_pix).tolist()
        self._tile_occ = [0] * n_pix
        self._node_occ = [0] * tiles.n_nodes  # as the picture shows it
        self._pct = np.zeros(self._tile_shape, dtype=np.uint8)
        self._occ_every = max(1, -(-n_pix // occupancy_pixels))
        self._occ_frames = 0
        self._scene = fx.Scene(grid.height, self.cell_m)
        self.fleet: FleetState | None = None
        # what the last scene showed, per robot: its cell and state (-1: not shown), its goal
        # (None: none) and whether it was late; and per state, the robots shown in it (robot
        # -> its segment's points, in the order they took that state: the picture is made
        # of these without a look at every robot)
        self._shown_cell: list[Any] = []
        self._shown_state: list[int] = []
        self._shown_goal: list[Any] = []
        self._shown_late: list[bool] = []
        self._by_state: list[dict[int, str]] = [{} for _ in STATE_NAMES]
        self._pending: list[R.Record] = []
        self._seq = 0
        self._frame_t0 = 0.0
        self._next = frame_s
        self._next_key = 0.0
        self._bytes = 0
        self._last_flush = time.monotonic()
        self.messages = 0
        self.finished = False
        self.flush()  # schemas, channels and the map are on disk before the first record

    # -- the record stream -------------------------------------------------------------------
    def emit(self, rec: R.Record) -> None:
        if rec.t >= self._next:
            self._frames_until(rec.t)
        self._pending.append(rec)

    def close(self) -> None:
        """Called by the stream at the end of the run: write what is pending (the file is
        completed by :meth:`finish`)."""
        if not self.finished and self._pending:
            self._occ_frames = 0  # (the last picture is always written)
            last = self._pending[-1]
            self._write_frame(last.times[-1] if isinstance(last, R.Moves) else last.t)

    # -- frames ----------------------------------------------------------------------------------
    def _frames_until(self, t: float) -> None:
        while t >= self._next:
            self._write_frame(self._next)
            self._frame_t0 = self._next
            self._next += self.frame_s

    def _write_frame(self, end: float) -> None:
        pending, self._pending = self._pending, []
        t0_ns = log_time(self._frame_t0)
        add = self._w.add_message
        if pending:
            groups: dict[type[R.Record], tuple[list[int], list[R.Record]]] = {}
            moves = _FrameMoves()
            seq = self._seq
            for rec in pending:
                if isinstance(rec, R.Moves):
                    moves.add(rec, seq)
                    seq += len(rec.ops)
                    continue
                g = groups.get(type(rec))
                if g is None:
                    g = groups[type(rec)] = ([], [])
                g[0].append(seq)
                g[1].append(rec)
                seq += 1
            self._seq = seq
            if moves.seq:
                data = encode_moves(self._frame_t0, moves.seq, moves.rows, moves.cols)
                add(self._moves_ch, t0_ns, data)
                self._bytes += len(data)
                self.messages += 1
            for cls, (seqs, recs) in groups.items():
                data = encode_batch(cls, self._frame_t0, seqs, recs)
                add(self._channels[cls], t0_ns, data)
                self._bytes += len(data)
                self.messages += 1
                if cls in _LOG_LINES:
                    self._log_lines(recs)
            start = groups.get(R.RunStart)
            if start is not None and self.fleet is None:
                rs = start[1][0]
                assert isinstance(rs, R.RunStart)
                self.fleet = FleetState.from_start(rs)
                self._shown_cell, self._shown_goal = [None] * rs.robots, [None] * rs.robots
                self._shown_state, self._shown_late = [-1] * rs.robots, [False] * rs.robots
        if self.fleet is not None:
            self.fleet.apply(pending)
            self.fleet.advance(end)
            self._pictures(end)
        if (self._bytes >= self.chunk_bytes
                or time.monotonic() - self._last_flush >= self.flush_s):
            self.flush()

    def _pictures(self, end: float) -> None:
        fleet = self.fleet
        assert fleet is not None
        t_ns = log_time(end)
        self._update_occupancy(fleet)
        if self._occ_frames % self._occ_every == 0:
            data = fx.grid(t_ns, self._pct, self.cell_m * self.tiles.size)
            self._w.add_message(self._occ_ch, t_ns, data)
            self._bytes += len(data)
        self._occ_frames += 1
        key = end >= self._next_key
        if key:
            self._next_key = end + self.keyframe_s
        moved = False
        goals: list[tuple[int, Any, bool]] = []
        gone: list[int] = []
        shown_cell, shown_state = self._shown_cell, self._shown_state
        shown_goal, shown_late = self._shown_goal, self._shown_late
        by_state, scene = self._by_state, self._scene
        for _ in range(len(fleet.cell) - len(shown_cell)):  # robots that joined the fleet
            shown_cell.append(None)
            shown_goal.append(None)
            shown_state.append(-1)
            shown_late.append(False)
        for r in fleet.dirty:
            cell, state = fleet.cell[r], fleet.state(r)
            was = shown_state[r]
            if was != state or shown_cell[r] != cell:  # -1 (not shown) is no state
                moved = True
                if was >= 0 and (was != state or cell is None):
                    del by_state[was][r]
                if cell is None:  # (off the floor; one parked on its goal is drawn)
                    shown_cell[r], shown_state[r] = None, -1
                else:
                    shown_cell[r], shown_state[r] = cell, state
                    by_state[state][r] = scene.points(cell)
            goal = fleet.goal[r]
            if goal is None:
                if shown_goal[r] is not None:
                    shown_goal[r] = None
                    gone.append(r)
            else:
                late = state == LATE
                if shown_goal[r] != goal or shown_late[r] != late:
                    shown_goal[r], shown_late[r] = goal, late
                    goals.append((r, goal, late))
        fleet.dirty.clear()
        if moved or key:
            data = scene.robots(t_ns, by_state)
            self._w.add_message(self._scene_ch, t_ns, data)
            self._bytes += len(data)
        goals.sort()
        gone.sort()
        if key:
            goals = [(r, g, shown_late[r]) for r, g in enumerate(shown_goal) if g is not None]
            gone = []
        if goals or gone or key:
            data = self._scene.goals(t_ns, goals, gone, clear=key)
            self._w.add_message(self._goal_ch, t_ns, data)
            self._bytes += len(data)

    def _update_occupancy(self, fleet: FleetState) -> None:
        """The picture's pixels (percent of the tile's capacity held) where nodes changed."""
        occupancy, shown, pixel = fleet.occupancy, self._node_occ, self._node_pixel
        tile_occ, cap, pct = self._tile_occ, self._tile_cap, self._pct.reshape(-1)
        for node in fleet.touched:
            d = occupancy[node] - shown[node]
            if d:
                shown[node] += d
                p = pixel[node]
                tile_occ[p] += d
                c = cap[p]
                pct[p] = min(round(100.0 * tile_occ[p] / c), 100) if c > 0 else 0
        fleet.touched.clear()

    def _log_lines(self, recs: list[R.Record]) -> None:
        for rec in recs:
            line = _LOG_LINES[type(rec)](rec)
            if line is None:
                continue
            t_ns = log_time(rec.t)
            self._w.add_message(self._log_ch, t_ns, fx.log(t_ns, *line))

    # -- the file --------------------------------------------------------------------------------
    def flush(self) -> None:
        """Close the chunk in progress; the writer thread hands it to the operating system."""
        self._w.flush()
        self._bytes = 0
        self._last_flush = time.monotonic()

    def finish(self, summary: dict[str, Any] | None = None) -> None:
        """Write what is pending, the number of records (metadata ``records``: a reader
        knows how many it lost, past the last it read too), the summary (metadata
        ``summary``) and the index."""
        if self.finished:
            return
        self.close()
        self.finished = True
        try:
            self._w.add_metadata("records", sealed({"count": str(self._seq)}))
            if summary is not None:
                self._w.add_metadata("summary", sealed({"json": json.dumps(summary,
                                                                           sort_keys=True)}))
        finally:  # (the writer thread ends and the file is closed, whatever failed)
            try:
                self._w.finish()
            finally:
                self._file.close()


class _FrameMoves:
    """A frame's batches, their columns joined (one ``/cameta/moves`` message)."""

    def __init__(self) -> None:
        self.seq: list[int] = []
        self.rows: list[int] = []
        self.cols: dict[str, list[Any]] = {k: [] for k in (
            "ops", "times", "robot", "node", "prev", "cell", "blockers", "since", "duration_s")}

    def add(self, b: R.Moves, seq: int) -> None:
        self.seq.append(seq)
        self.rows.append(len(b.ops))
        c = self.cols
        c["ops"].extend(b.ops)
        c["times"].extend(b.times)
        c["robot"].extend(b.robot)
        c["node"].extend(b.node)
        if b.prev:
            c["prev"].extend(b.prev)
            c["cell"].extend(b.cell)
        if b.blockers:
            c["blockers"].extend(b.blockers)
        if b.since:
            c["since"].extend(b.since)
            c["duration_s"].extend(b.duration_s)


def _fmt_deadline(d: float) -> str:
    return "no deadline" if not math.isfinite(d) else f"deadline {d:g} s"


def _line_arrive(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.Arrive)
    late = r.late
    what = {"goal": "reached its goal", "pickup": "picked up", "drop": "dropped off"}[r.leg]
    return ("warning" if late else "info",
            f"robot {r.robot} {what} at {list(r.cell)} t={r.t:g} s "
            f"({'LATE, ' if late else ''}{_fmt_deadline(r.deadline_s)})")


def _line_decision(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.Decision)
    if len(r.routes) < 2:
        return None  # one candidate: the Dispatch says it all
    c = r.chosen
    if not r.valid[c]:
        why = "none valid, least lateness"
    elif r.cost[c] > min(x for x, v in zip(r.cost, r.valid, strict=True) if v):
        why = "valid, the default route, within the tolerance of the cheapest"
    else:
        why = "valid, cheapest"
    return "info", (f"robot {r.robot}: {r.planner} chose candidate {c + 1} of {len(r.routes)} "
                    f"({why}: cost {r.cost[c]:.6g}, ETA {r.eta_s[c]:.1f} s, fleet makespan "
                    f"{r.makespan_s[c]:.1f} s, {r.late[c]} late) in {r.latency_ms:.0f} ms")


def _line_deadlock(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.Deadlock)
    if r.action in ("swap", "planned"):
        return None  # routine: robots pass each other, or move as their plan says
    level = "error" if r.action == "unresolved" else "info"
    by = f" by robot {r.by}" if r.by >= 0 else ""
    return level, f"deadlock of robots {list(r.robots)}: {r.action}{by}"


def _line_reroute(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.Reroute)
    return "info", f"robot {r.robot} rerouted ({r.reason}), {len(r.path)} cells to go"


def _line_gridlock(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.Gridlock)
    return "error", r.message


def _line_fallback(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.PlanFallback)
    return "warning", r.message


def _line_closure(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.Closure)
    return "warning", (f"floor nodes {list(r.nodes)} closed (cells "
                       f"{[list(c) for c in r.cells]})")


def _line_start(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.RunStart)
    return "info", (f"run {r.scenario}: {r.robots} robots, seed {r.seed}, planner "
                    f"{r.planner}, {r.width}x{r.height} map, {r.nodes} nodes ({r.capacity})")


def _line_end(r: R.Record) -> tuple[str, str] | None:
    assert isinstance(r, R.RunEnd)
    return "info", f"run ended ({r.reason}) at t={r.t:g} s after {r.transitions} moves"


_LOG_LINES: dict[type[R.Record], Callable[[R.Record], tuple[str, str] | None]] = {
    R.Arrive: _line_arrive, R.Decision: _line_decision, R.Deadlock: _line_deadlock,
    R.Reroute: _line_reroute, R.Gridlock: _line_gridlock, R.RunStart: _line_start,
    R.RunEnd: _line_end, R.PlanFallback: _line_fallback, R.Closure: _line_closure,
}

__all__ = ["McapSink", "default_log_path"]
