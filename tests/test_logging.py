"""MCAP logs: what is written is what is read, Foxglove-valid, crash-safe, inspectable."""

from __future__ import annotations

import base64
import dataclasses
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
import yaml
from helpers import ROOT, SCHEMAS, instance
from mcap.reader import make_reader

from cameta_des import foxglove as fx
from cameta_des import records as R
from cameta_des.logformat import EPOCH_NS, foxglove_schema, log_time
from cameta_des.logreader import LogError, LogReader
from cameta_des.mcaplog import McapSink
from cameta_des.runner import prepare, simulate
from cameta_des.scenario import Scenario, load_scenario, scenario_from_dict
from cameta_des.sinks import ListSink
from cameta_des.types import LATE

pytestmark = pytest.mark.pure_python  # (also run with nothing compiled)

EXE = [sys.executable, "-m", "cameta_des.cli.main"]


def logged_run(scenario: Scenario, path: Path, chunk_bytes: int = 1 << 14,
               stream: list[R.Record] | None = None) -> tuple[list[R.Record], dict[str, Any]]:
    """Run with the log (small chunks: many of them) and a list of every record, one by one
    (and the stream as the engine made it, batches and all, into ``stream``); the log
    finished with the summary."""
    prep = prepare(scenario)
    made = ListSink(R.STREAM_TYPES)
    log = McapSink(path, scenario, prep.grid, prep.tiles, chunk_bytes=chunk_bytes)
    result = simulate(scenario, [made, log], prepared=prep)
    log.finish(result.summary)
    if stream is not None:
        stream.extend(made.records)
    return list(R.expand(made.records)), result.summary


def read_all(path: Path) -> tuple[list[R.Record], list[str]]:
    """The log's records one by one, and its problems."""
    with LogReader(path) as log:
        return list(log.singles()), list(log.problems)


def read_stream(path: Path) -> list[R.Record]:
    with LogReader(path) as log:
        return list(log.records())


# scenarios that between them emit every record kind
CASES = {
    "demo": ("scenarios/demo.yaml", ["fleet.lookahead=2", "noise.forced_wait_prob=0.01"]),
    "lifelong": ("scenarios/lifelong.yaml", []),
    "warehouse-250": ("scenarios/warehouse-250.yaml", []),
    "movingai": ("scenarios/movingai-warehouse.yaml", ["tasks.agents=120"]),
    "cameta": ("scenarios/demo.yaml", ["planner.kind=cameta"]),  # its predictions
    "late": ("scenarios/demo.yaml", ["tasks.deadline_slack=1", "noise.forced_wait_prob=0.02"]),
    # robots joining and leaving the fleet, parked on their goals
    "changes": ("scenarios/demo.yaml", ["tasks.deadline_slack=1", "fleet.at_goal=stay",
                                        "changes=[{at_s: 10.0, robots: 70}, "
                                        "{at_s: 25.5, robots: 50}]"]),
}


Logs = dict[str, tuple[Path, list[R.Record], list[R.Record]]]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Logs:
    """Each case's log, its records one by one and the stream as the engine made it."""
    folder = tmp_path_factory.mktemp("logs")
    out = {}
    for name, (path, sets) in CASES.items():
        scn = load_scenario(ROOT / path, sets)
        stream: list[R.Record] = []
        recs, _ = logged_run(scn, folder / f"{name}.mcap", stream=stream)
        out[name] = (folder / f"{name}.mcap", recs, stream)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_records_read_back_equal_records_written(logs: Logs, name: str) -> None:
    path, written, stream = logs[name]
    read, problems = read_all(path)
    assert problems == []
    assert len(read) == len(written) and read == written
    # the stream as the engine made it: its batches, where they stood
    assert read_stream(path) == stream
    assert list(R.expand(stream)) == written


def _timeless(recs: list[R.Record]) -> list[R.Record]:
    """``recs`` with each decision's wall-clock latency zeroed (the one field two runs of
    the same scenario differ in)."""
    return [dataclasses.replace(r, latency_ms=0.0) if isinstance(r, R.Decision) else r
            for r in recs]


def test_a_sink_of_single_records_gets_the_batches_rows_as_they_happen() -> None:
    scn = load_scenario(ROOT / "scenarios/demo.yaml", ["noise.forced_wait_prob=0.01"])
    one, made = ListSink(), ListSink(R.STREAM_TYPES)
    simulate(scn, [one], prepared=prepare(scn))
    simulate(scn, [made], prepared=prepare(scn))

    assert _timeless(one.records) == _timeless(list(R.expand(made.records)))
    assert {R.Enter, R.Leave, R.Conflict, R.Wait} <= {type(r) for r in one.records}
    # beside a sink of batches, the rows come at each batch's end, in the same order
    one, both = ListSink([R.Enter, R.Arrive]), ListSink([R.Moves, R.Enter, R.Arrive])
    simulate(scn, [one, both], prepared=prepare(scn))
    assert one.records == [r for r in R.expand(both.records) if type(r) in (R.Enter, R.Arrive)]
    batches = [b for b in both.records if isinstance(b, R.Moves)]
    assert len(batches) < sum(map(len, batches)) / 3


def test_batches_at_their_edges() -> None:
    from cameta_des.batches import MovesBuffer
    from cameta_des.logformat import decode_moves, encode_moves
    from cameta_des.sinks import Stream

    # listing Moves is listing every hot kind; a hot record emitted whole becomes a row
    made = ListSink([R.Moves, R.Arrive])
    stream = Stream([made])
    assert stream.moves is not None and all(stream.wants(k) for k in R.HOT)
    stream.emit(R.Enter(0.5, 1, 2, -1, (3, 4)))
    stream.emit(R.Wait(0.7, 1, 5, 0.5, 0.2))
    stream.emit(R.Arrive(0.9, 1, 0, "goal", (3, 4), math.inf, False))
    batch, arrive = made.records
    assert isinstance(batch, R.Moves) and list(batch.records()) == [
        R.Enter(0.5, 1, 2, -1, (3, 4)), R.Wait(0.7, 1, 5, 0.5, 0.2)]
    assert isinstance(arrive, R.Arrive)
    # a row cut short (an interrupt between its appends) is left out of its batch
    got: list[R.Moves] = []
    buf = MovesBuffer(got.append)
    buf.leave(1.0, 7, 8)
    buf.times.append(1.5)  # (an enter stopped after its time)
    buf.robot.append(9)
    buf.flush()
    assert [list(b.records()) for b in got] == [[R.Leave(1.0, 7, 8)]]
    # a message whose columns do not fit its rows is refused whole
    cols: dict[str, list[Any]] = {"ops": [R.OP_ENTER, R.OP_LEAVE], "times": [0.0, 0.5],
                                  "robot": [1, 2], "node": [3, 4], "prev": [-1],
                                  "cell": [(0, 0)], "blockers": [], "since": [],
                                  "duration_s": []}
    assert len(decode_moves(encode_moves(0.0, [0], [2], cols))[0][1]) == 2
    with pytest.raises(ValueError, match="prev"):
        decode_moves(encode_moves(0.0, [0], [2], {**cols, "prev": []}))
    with pytest.raises(ValueError, match="whole simulated seconds"):
        McapSink(Path("unused.mcap"), load_scenario(ROOT / "scenarios/demo.yaml"),
                 *_floor(), frame_s=0.5)


def _floor() -> tuple[Any, Any]:
    prep = prepare(load_scenario(ROOT / "scenarios/demo.yaml"))
    return prep.grid, prep.tiles


def test_a_log_from_before_the_batches_reads_as_the_same_run() -> None:
    """Logs written before the moves were batched hold each hot kind on its own topic."""
    old = ROOT / "tests/data/demo-hot-kinds-on-their-topics.mcap"
    scn = load_scenario(ROOT / "scenarios/demo.yaml", ["fleet.lookahead=2",
                                                       "noise.forced_wait_prob=0.01",
                                                       "run.until_s=25"])
    made = ListSink(R.STREAM_TYPES)
    simulate(scn, [made], prepared=prepare(scn))
    with LogReader(old) as log:
        assert "/cameta/enter" in {c.topic for c in log.channels.values()}
        read, problems = list(log.singles()), list(log.problems)
    assert problems == [] and len(read) > 1000

    assert _timeless(read) == _timeless(list(R.expand(made.records)))
    assert {R.Enter, R.Leave, R.Reserve, R.Conflict, R.Wait} <= {type(r) for r in read}


def test_batches_hold_the_hot_kinds_of_one_second_between_other_records(logs: Logs) -> None:
    _, written, stream = logs["warehouse-250"]
    batches = [r for r in stream if isinstance(r, R.Moves)]
    hot = set(R.HOT)
    assert sum(map(len, batches)) == sum(type(r) in hot for r in written) > 10_000
    assert not any(type(r) in hot for r in stream)  # every hot record is in a batch
    for b in batches:
        assert b.t == b.times[0] and b.times == sorted(b.times)
        assert R.batch_end(b.times[0]) > b.times[-1]  # within one simulated second
        assert len(b.prev) == len(b.cell) == b.ops.count(R.OP_ENTER)
        assert len(b.blockers) == b.ops.count(R.OP_CONFLICT)
        assert len(b.since) == len(b.duration_s) == b.ops.count(R.OP_WAIT)
    # two batches in a row only across a second's end (else a record of another kind
    # stands between them)
    for a, b in itertools.pairwise(stream):
        if isinstance(a, R.Moves) and isinstance(b, R.Moves):
            assert b.times[0] >= R.batch_end(a.times[0])
    assert len(batches) < len(written) / 10


def test_every_record_kind_round_trips(logs: Logs,
                                       tmp_path: Path) -> None:
    # a gridlock (two robots swapping at cell level) adds the one kind the examples lack
    jam = instance(tmp_path, [".."], [((0, 0), (1, 0)), ((1, 0), (0, 0))])
    stream: list[R.Record] = []
    written, _ = logged_run(jam, tmp_path / "jam.mcap", stream=stream)
    read, _ = read_all(tmp_path / "jam.mcap")
    assert read == written and read_stream(tmp_path / "jam.mcap") == stream
    # and a PIBT plan that stalls in a dead end, the plan_fallback record
    (tmp_path / "pibt").mkdir()
    stall = instance(tmp_path / "pibt", ["......", "@@.@@@"],
                     [((5, 0), (0, 0)), ((3, 0), (3, 0)), ((1, 0), (2, 1))],
                     planner={"kind": "pibt"})
    written, _ = logged_run(stall, tmp_path / "stall.mcap")
    fallback, _ = read_all(tmp_path / "stall.mcap")
    assert fallback == written
    lines = [json.loads(data) for topic, _, _, data, _ in _messages(tmp_path / "stall.mcap")
             if topic == "/log"]
    assert any(m["level"] == 3 and "stalled" in m["message"] for m in lines)  # a warning
    # and a floor node closing, a robot joining and one taken off the floor
    (tmp_path / "loop").mkdir()
    loop = instance(tmp_path / "loop", ["@@@@@", "@...@", "@.@.@", "....."],
                    [((0, 3), (4, 3))], changes=[{"at_s": 1.0, "close": [[2, 3]]},
                                                 {"at_s": 1.5, "robots": 2},
                                                 {"at_s": 2.0, "robots": 1}])
    stream = []
    written, _ = logged_run(loop, tmp_path / "loop.mcap", stream=stream)
    closed, _ = read_all(tmp_path / "loop.mcap")
    assert closed == written and read_stream(tmp_path / "loop.mcap") == stream
    assert {R.Closure, R.Join, R.Withdraw} <= {type(r) for r in closed}
    kinds = ({type(r) for _, recs, _ in logs.values() for r in recs} | {type(r) for r in read}
             | {type(r) for r in fallback} | {type(r) for r in closed})
    assert kinds == set(R.RECORD_TYPES)


def _messages(path: Path) -> Iterator[tuple[str, str, bytes, bytes, int]]:
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema is not None
            yield channel.topic, schema.name, schema.data, message.data, message.log_time


def test_foxglove_messages_validate_against_the_published_schemas(
        logs: Logs) -> None:
    published = {f"foxglove.{n}": json.loads((SCHEMAS / f"{n}.json")
                                             .read_text()) for n in ("Grid", "SceneUpdate", "Log")}
    for name, schema in published.items():  # the package ships the published files unchanged
        assert json.loads(foxglove_schema(name.split(".")[1])) == schema
    validators = {name: jsonschema.validators.validator_for(schema)(schema)
                  for name, schema in published.items()}
    seen: dict[str, int] = {}
    for name, (path, _, _) in logs.items():
        for topic, schema_name, schema_data, data, _ in _messages(path):
            if not schema_name.startswith("foxglove."):
                continue
            assert json.loads(schema_data) == published[schema_name]
            seen[topic] = seen.get(topic, 0) + 1
            # every message of the small runs; of the large ones, the first 40 per topic
            if name in ("demo", "lifelong") or seen[topic] <= 40:
                validators[schema_name].validate(json.loads(data))
    assert set(seen) == {"/map", "/tiles/occupancy", "/robots", "/goals", "/log"}


def test_cameta_batches_validate_against_their_own_schemas(
        logs: Logs) -> None:
    validators: dict[str, jsonschema.Draft202012Validator] = {}
    kinds = set()
    for path, _, _ in logs.values():
        for topic, schema_name, schema_data, data, stamp in _messages(path):
            if not schema_name.startswith("cameta."):
                continue
            v = validators.setdefault(schema_name,
                                      jsonschema.Draft202012Validator(json.loads(schema_data)))
            batch = json.loads(data)
            v.validate(batch)
            times = batch["times" if topic == "/cameta/moves" else "t"]
            assert stamp == log_time(batch["t0"]) and all(t >= batch["t0"] for t in times)
            kinds.add(topic)
    # the hot kinds in one topic; all but gridlock, the joint plan's two, a closure and the
    # fleet's changes
    assert "/cameta/moves" in kinds and "/cameta/enter" not in kinds
    assert len(kinds) >= len(R.RECORD_TYPES) - len(R.HOT) + 1 - 6


def test_foxglove_text_is_escaped_and_times_exact() -> None:
    """The Log and Grid messages are written from templates, not json.dumps: what they
    carry must still read back exactly."""
    t_ns = log_time(12.345678901)
    text = 'robot "7" said \\ and\nleft é'
    msg = json.loads(fx.log(t_ns, "warning", text))
    assert msg["message"] == text and msg["level"] == fx.LEVELS["warning"]
    assert msg["timestamp"] == {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}
    values = np.arange(6, dtype=np.uint8).reshape(2, 3)
    grid = json.loads(fx.grid(t_ns, values, 0.25))
    assert grid["cell_size"] == {"x": 0.25, "y": 0.25} and grid["row_stride"] == 3
    data = np.frombuffer(base64.b64decode(grid["data"]), dtype=np.uint8).reshape(2, 3)
    assert (data == values[::-1]).all()
    # a goal's cube: the text json.dumps would write, at a cell size that is no round number
    for late in (False, True):
        r, g, b = fx.COLOURS[LATE] if late else (0.25, 0.5, 1.0)
        m = 0.3
        cube = {"pose": {"position": {"x": 3.5 * m, "y": (10 - 4 - 0.5) * m, "z": 0.02 * m},
                         "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                "size": {"x": 0.6 * m, "y": 0.6 * m, "z": 0.04 * m},
                "color": {"r": r, "g": g, "b": b, "a": 0.6}}
        assert fx.Scene(10, m)._goal((3, 4), late) == json.dumps(cube, separators=(",", ":"))
    # a robot's square on a floor of 5 km (cells of 1.2 m): where its cell is, to the mm
    a, b = json.loads(f"[{fx.Scene(4096, 1.2).points((4095, 7))}]")
    assert (a["x"], b["x"], a["y"], b["y"]) == pytest.approx(
        (4095.1 * 1.2, 4095.9 * 1.2, 4088.5 * 1.2, 4088.5 * 1.2), abs=1e-3)


def test_map_grid_starts_at_the_bottom_left(tmp_path: Path) -> None:
    rows = ["..@@", "....", "@..."]  # MovingAI row 0 is the top row
    scn = instance(tmp_path, rows, [((0, 0), (3, 2))])
    logged_run(scn, tmp_path / "m.mcap")
    grid = next(json.loads(d) for t, _, _, d, _ in _messages(tmp_path / "m.mcap") if t == "/map")
    cells = np.frombuffer(base64.b64decode(grid["data"]), dtype=np.uint8)
    cells = cells.reshape(-1, grid["row_stride"])
    assert cells.shape == (3, 4) and grid["column_count"] == 4
    walls = np.array([[c == "@" for c in row] for row in rows])
    assert ((cells == 100) == walls[::-1]).all()  # data row 0 = the map's last row
    assert grid["pose"]["position"] == {"x": 0.0, "y": 0.0, "z": 0.0}


def test_the_occupancy_picture_is_the_tiles_occupancy_and_thinned_on_huge_floors(
        tmp_path: Path) -> None:
    """The picture is kept up to date where nodes changed; each one written equals the tiles'
    occupancy counted afresh from the records up to its time. A floor of more tiles than
    ``occupancy_pixels`` gets one every few frames (here every 3rd, and the last)."""
    from cameta_des.fleet import FleetState

    scn = load_scenario(ROOT / "scenarios/warehouse-250.yaml")
    prep = prepare(scn)
    path, records = tmp_path / "o.mcap", ListSink()
    shape = (-(-prep.grid.height // scn.tiles.size), -(-prep.grid.width // scn.tiles.size))
    n_pix = shape[0] * shape[1]
    log = McapSink(path, scn, prep.grid, prep.tiles, occupancy_pixels=-(-n_pix // 3))
    log.finish(simulate(scn, [records, log], prepared=prep).summary)
    pixel = prep.tiles.node_tile[:, 1] * shape[1] + prep.tiles.node_tile[:, 0]
    cap = np.bincount(pixel, weights=prep.tiles.capacity, minlength=n_pix)
    recs = records.records
    fleet, i = FleetState.from_start(recs[0]), 0
    times = []
    for topic, _, _, data, t_ns in _messages(path):
        if topic != "/tiles/occupancy":
            continue
        t = (t_ns - EPOCH_NS) / 1e9
        # (a frame holds the records before its end; the last one, all)
        while i < len(recs) and (recs[i].t < t or t == recs[-1].t):
            fleet.fold(recs[i])
            i += 1
        occ = np.bincount(pixel, weights=fleet.occupancy, minlength=n_pix)
        want = np.minimum(np.rint(np.where(cap > 0, 100 * occ / np.maximum(cap, 1), 0)), 100)
        got = np.frombuffer(base64.b64decode(json.loads(data)["data"]), dtype=np.uint8)
        assert (got.reshape(shape)[::-1] == want.reshape(shape)).all(), t
        times.append(t)
    makespan = recs[-1].t
    assert times[:3] == [1.0, 4.0, 7.0] and times[-1] == makespan
    assert len(times) == math.ceil(math.ceil(makespan) / 3) + (makespan % 3 != 1)


@pytest.mark.parametrize("name", ["late", "changes", "lifelong", "warehouse-250"])
def test_the_robots_and_goals_pictures_are_the_fleet_at_each_frame(logs: Logs,
                                                                    name: str) -> None:
    """At every frame's end the scene a viewer holds (the last ``/robots`` message, and the
    ``/goals`` updates applied in order) shows each robot on the floor (parked on its goal
    too) as a square at its cell in its state's colour, and each goal as a cube at its
    cell, red once late: the fleet folded from the records up to that time."""
    from cameta_des.fleet import FleetState
    from cameta_des.types import ARRIVED

    path, recs, _ = logs[name]
    start = recs[0]
    assert isinstance(start, R.RunStart)
    scn = load_scenario(ROOT / CASES[name][0], CASES[name][1])
    m, height = scn.map.cell_size_m, prepare(scn).grid.height
    colour = {tuple(c): s for s, c in fx.COLOURS.items()}

    def centre(cell: tuple[int, int]) -> tuple[str, str]:
        return f"{(cell[0] + 0.5) * m:.3f}", f"{(height - cell[1] - 0.5) * m:.3f}"

    fleet, i = FleetState.from_start(start), 0
    robots: list[tuple[int, tuple[str, str]]] = []
    goals: dict[str, tuple[tuple[str, str], bool]] = {}
    late = parked = 0  # (robot-frames shown late, and parked: the cases that have them)
    pictures = [(t_ns, topic, data) for topic, _, _, data, t_ns in _messages(path)
                if topic in ("/robots", "/goals", "/tiles/occupancy")]
    frames = 0
    for t_ns, group in itertools.groupby(pictures, key=lambda p: p[0]):
        for _, topic, data in group:
            if topic == "/robots":
                (entity,) = json.loads(data)["entities"]
                robots = []
                for line in entity["lines"]:
                    rgb = line["color"]
                    state = colour[(rgb["r"], rgb["g"], rgb["b"])]
                    pts = line["points"]
                    for a, b in zip(pts[::2], pts[1::2], strict=True):
                        assert a["y"] == b["y"]
                        assert b["x"] - a["x"] == pytest.approx(0.8 * m, 1e-3)
                        robots.append((state, (f"{(a['x'] + b['x']) / 2:.3f}",
                                               f"{a['y']:.3f}")))
            elif topic == "/goals":
                update = json.loads(data)
                for d in update["deletions"]:
                    if d["type"] == 1:
                        goals.clear()
                    else:
                        del goals[d["id"]]
                for e in update["entities"]:
                    (cube,) = e["cubes"]
                    p = cube["pose"]["position"]
                    goals[e["id"]] = ((f"{p['x']:.3f}", f"{p['y']:.3f}"),
                                      cube["color"]["r"] == fx.COLOURS[LATE][0])
        t = (t_ns - EPOCH_NS) / 1e9  # the frame's end: its records are those before it
        last = t_ns == log_time(recs[-1].t)  # (the last frame: every record)
        while i < len(recs) and (recs[i].t < t or last):
            fleet.fold(recs[i])
            i += 1
        fleet.advance(t)
        frames += 1
        states = [fleet.state(r) for r in range(len(fleet.cell))]
        want = sorted((s, centre(c)) for c, s in zip(fleet.cell, states, strict=True)
                      if c is not None)  # (parked on its goal too: it holds its cell)
        parked += sum(s == ARRIVED and c is not None
                      for c, s in zip(fleet.cell, states, strict=True))
        assert sorted(robots) == want, t
        assert goals == {f"goal/{r}": (centre(g), s == LATE)
                         for r, (g, s) in enumerate(zip(fleet.goal, states, strict=True))
                         if g is not None}, t
        late += sum(s == LATE for s in states)
    assert frames >= 30 and (late > 0) == (name in ("late", "changes"))
    assert (parked > 0) == (name == "changes")


def test_metadata_attachments_and_summary(logs: Logs,
                                          tmp_path: Path) -> None:
    scn = load_scenario(ROOT / "scenarios/movingai-warehouse.yaml", ["tasks.agents=30"])
    _, summary = logged_run(scn, tmp_path / "w.mcap")
    with LogReader(tmp_path / "w.mcap") as log:
        run = log.metadata["run"]
        assert run["scenario"] == scn.name and run["seed"] == str(scn.seed)
        assert run["planner"] == "astar" and run["log_time_epoch"] == "2000-01-01T00:00:00Z"
        again = scenario_from_dict(yaml.safe_load(run["scenario_yaml"]))
        assert again == scn
        files = {a.name: a.data for a in log.attachments}
        assert files[Path(str(scn.map.file)).name] == Path(str(scn.map.file)).read_bytes()
        assert yaml.safe_load(files["scenario.yaml"]) == yaml.safe_load(scn.to_yaml())
        assert log.summary == json.loads(json.dumps(summary))
        assert log.complete


def test_log_time_is_the_epoch_plus_simulated_time(
        logs: Logs) -> None:
    path, written, _ = logs["demo"]
    with open(path, "rb") as f:
        stats = make_reader(f).get_summary().statistics  # type: ignore[union-attr]
    assert stats.message_start_time == EPOCH_NS
    assert stats.message_end_time == log_time(written[-1].t)


def test_seeking_reads_only_the_chunks_it_needs(logs: Logs,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    path, written, _ = logs["lifelong"]
    with LogReader(path) as log:
        assert len(log.chunks) >= 2
        t = written[len(written) * 3 // 4].t
        reads = []
        real = log.chunk_records
        monkeypatch.setattr(log, "chunk_records", lambda ref: reads.append(ref) or real(ref))
        tail = list(log.singles(start=t))
        assert tail == [r for r in written if r.t >= t]
        assert len(reads) < len(log.chunks)
        window = list(log.singles(start=100.0, end=200.0))
        assert window == [r for r in written if 100.0 <= r.t < 200.0]


def test_truncated_log_reads_as_a_prefix(logs: Logs,
                                         tmp_path: Path) -> None:
    path, written, _ = logs["warehouse-250"]
    data = path.read_bytes()
    with LogReader(path) as log:
        n = len(log.chunks)
        cuts = [log.chunks[n // 4].offset + 20, log.chunks[n // 2].offset + 20,
                log.chunks[-1].offset + 20]
    got = []
    for at in cuts:  # inside a chunk: the ones before it are whole
        cut = tmp_path / f"cut{at}.mcap"
        cut.write_bytes(data[:at])
        read, problems = read_all(cut)
        assert read == written[:len(read)]
        assert any("cut off" in p for p in problems)
        got.append(len(read))
    assert 0 < got[0] < got[1] < got[2] < len(written)


def test_damaged_chunk_is_skipped_and_the_rest_read(
        logs: Logs, tmp_path: Path) -> None:
    path, written, _ = logs["lifelong"]
    with LogReader(path) as log:
        chunk = log.chunks[1]
        lo, hi = chunk.start_ns, chunk.end_ns
    data = bytearray(path.read_bytes())
    data[chunk.offset + 9 + 100] ^= 0xFF  # inside the chunk's compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    read, problems = read_all(bad)
    assert any("damaged chunk" in p for p in problems)
    assert 0 < len(read) < len(written)
    frame = 10**9  # a frame's batches are stamped with its start; its records are 1 s later
    lost = [r for r in written if lo <= log_time(r.t) < hi + frame]
    assert 0 < len(written) - len(read) <= len(lost)
    after = [r for r in written if log_time(r.t) >= hi + frame]
    assert after and read[-len(after):] == after  # everything after the damage is still there
    with LogReader(bad) as log:  # the records lost are counted (inspect --records says so)
        assert len(list(log.singles())) == len(read) and log.lost == len(written) - len(read)


def test_replay_of_a_log_whose_start_is_damaged_says_what_can_still_be_read(
        logs: Logs, tmp_path: Path) -> None:
    """The chunk with the run's start damaged: replay cannot begin (it folds the run from its
    start) and says so, with the records that inspect still reads (it said "holds no run")."""
    from cameta_des.dashboard import LogSource

    path, written, _ = logs["lifelong"]
    with LogReader(path) as log:
        chunks = list(log.chunks)
    for chunk in chunks:  # the first chunk whose damage takes the run's start with it
        data = bytearray(path.read_bytes())
        data[chunk.offset + 9 + 100] ^= 0xFF
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(bytes(data))
        read, _ = read_all(bad)
        if read and not isinstance(read[0], R.RunStart):
            break
    else:
        pytest.fail("no chunk holds the run's start")
    with pytest.raises(LogError) as err:
        LogSource(bad)
    message = str(err.value)
    assert "the run's start cannot be read" in message and "damaged chunk" in message
    assert f"{len(read):,} later records" in message and "inspect" in message
    assert 0 < len(read) < len(written)


def test_two_logs_joined_are_read_as_the_first_and_not_called_complete(
        logs: Logs, tmp_path: Path) -> None:
    """``cat a.mcap b.mcap``: the file ends as a whole log would, so the footer's index (the
    second log's, its offsets those of the first) made it look complete."""
    path, written, _ = logs["lifelong"]
    joined = tmp_path / "joined.mcap"
    joined.write_bytes(path.read_bytes() * 2)
    with LogReader(joined) as log:
        assert not log.complete
        assert any(f"past its log's end (at byte {path.stat().st_size})" in p
                   for p in log.problems)
        assert list(log.singles()) == written  # the first log, whole
    padded = tmp_path / "padded.mcap"  # (zeros after it: not "the run was cut off")
    padded.write_bytes(path.read_bytes() + bytes(1 << 16))
    with LogReader(padded) as log:
        assert not log.complete and log.problems == [
            f"the file goes on past its log's end (at byte {path.stat().st_size}): data "
            "appended, or two logs joined; read up to it"]
        assert list(log.singles()) == written
    with LogReader(path) as log:
        assert log.complete


def test_not_an_mcap_file_is_a_clear_error(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    with pytest.raises(LogError, match="not an MCAP file"):
        LogReader(junk)


def _cli(*args: str, logs: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, CAMETA_DES_LOGS=str(logs))
    return subprocess.run([*EXE, *args], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=300)


def test_run_logs_by_default_with_the_summary_beside(tmp_path: Path) -> None:
    p = _cli("run", "scenarios/demo.yaml", "--headless", "--json", logs=tmp_path / "logs")
    assert p.returncode == 0, p.stderr
    logs = sorted((tmp_path / "logs").glob("demo-*.mcap"))
    assert len(logs) == 1 and logs[0].name.endswith("Z.mcap")
    assert json.loads(logs[0].with_suffix(".json").read_text()) == json.loads(p.stdout)
    p = _cli("run", "scenarios/demo.yaml", "--headless", "--no-log", logs=tmp_path / "logs")
    assert p.returncode == 0 and len(list((tmp_path / "logs").glob("*.mcap"))) == 1
    here = tmp_path / "here"  # CAMETA_DES_LOGS set but empty: logs/, not the current folder
    here.mkdir()
    p = subprocess.run([*EXE, "run", str(ROOT / "scenarios/demo.yaml"), "--headless"],
                       capture_output=True, text=True, cwd=here, timeout=300,
                       env=dict(os.environ, CAMETA_DES_LOGS="", PYTHONPATH=str(ROOT)))
    assert p.returncode == 0, p.stderr
    assert len(list((here / "logs").glob("demo-*.mcap"))) == 1 and not list(here.glob("*.mcap"))
    out = tmp_path / "runs" / "a.mcap"
    p = _cli("run", "scenarios/demo.yaml", "--headless", "--out", str(out), logs=tmp_path)
    assert p.returncode == 0 and out.is_file() and out.with_suffix(".json").is_file()
    blocked = tmp_path / "a-file" / "b.mcap"  # its folder cannot be made: a file is there
    blocked.parent.write_text("")
    p = _cli("run", "scenarios/demo.yaml", "--headless", "--out", str(blocked), logs=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert f"{blocked}: {blocked.parent} is a file, not a folder" in p.stderr


def test_inspect_reports_and_warns_on_a_cut_file(
        logs: Logs, tmp_path: Path) -> None:
    path, written, _ = logs["demo"]
    p = _cli("inspect", str(path), "--json", logs=tmp_path)
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert info["complete"] and info["scenario"] == "demo" and info["seed"] == 7
    assert info["records"] == len(written) and info["problems"] == []
    counts = {c["topic"]: c["records"] for c in info["channels"]}
    assert counts["/cameta/moves"] == sum(type(r) in R.HOT for r in written) > 0
    assert counts["/cameta/arrive"] == sum(isinstance(r, R.Arrive) for r in written)
    assert info["summary"]["arrived"] == 60
    with LogReader(path) as log:
        middle = log.chunks[len(log.chunks) // 2].offset + 20
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:middle])
    p = _cli("inspect", str(cut), logs=tmp_path)
    assert p.returncode == 0 and "warning" in p.stderr and "did not finish" in p.stdout
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 100)
    p = _cli("inspect", str(junk), logs=tmp_path)
    assert p.returncode == 2 and "not an MCAP file" in p.stderr and "Traceback" not in p.stderr


LONG = ["scenarios/lifelong.yaml", "--headless", "--set", "tasks.duration_s=50000",
        "--set", "run.until_s=50000"]


def _start(out: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([*EXE, "run", *LONG, "--out", str(out)], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for_chunks(out: Path, proc: subprocess.Popen[str], size: int = 200_000) -> None:
    """Until the run (50,000 simulated seconds: it never ends first) has logged ``size``."""
    deadline = time.monotonic() + 180
    while not out.exists() or out.stat().st_size < size:
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, f"the run logged under {size:,} bytes in 180 s"
        time.sleep(0.05)


def test_killed_run_leaves_a_readable_prefix(tmp_path: Path) -> None:
    out = tmp_path / "killed.mcap"
    proc = _start(out)
    _wait_for_chunks(out, proc)
    proc.kill()
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    read, problems = read_all(out)
    assert len(read) > 1000 and any("cut off" in p for p in problems)
    # the same run to the same point, in-process: the log holds exactly its first records
    scn = load_scenario(ROOT / LONG[0], [LONG[3], f"run.until_s={read[-1].t + 1}"])
    full = ListSink()
    simulate(scn, [full])
    assert _no_clock(read) == _no_clock(full.records[:len(read)])


def _no_clock(records: list[R.Record]) -> list[R.Record]:
    """The records without the one wall-clock figure (a decision's latency)."""
    return [dataclasses.replace(r, latency_ms=0.0) if isinstance(r, R.Decision) else r
            for r in records]


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_terminated_run_finishes_its_log(tmp_path: Path, sig: int, code: int) -> None:
    out = tmp_path / "stopped.mcap"
    proc = _start(out)
    _wait_for_chunks(out, proc)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    assert proc.returncode == code, proc.stderr.read() if proc.stderr else ""
    with LogReader(out) as log:
        assert log.complete and log.problems == []
        summary = log.summary
        assert summary is not None and summary["end_reason"] == "stopped"
        records = list(log.records())
    assert isinstance(records[-1], R.RunEnd) and records[-1].reason == "stopped"
    assert json.loads(out.with_suffix(".json").read_text()) == summary


def test_a_zeroed_chunk_is_reported_with_the_records_lost_and_not_complete(
        logs: Logs, tmp_path: Path) -> None:
    from cameta_des.inspect import describe

    path, written, _ = logs["lifelong"]
    with LogReader(path) as log:
        chunk = log.chunks[1]
    data = bytearray(path.read_bytes())
    data[chunk.offset:chunk.offset + 9 + chunk.length] = bytes(9 + chunk.length)  # a disk's hole
    bad = tmp_path / "zeroed.mcap"
    bad.write_bytes(bytes(data))
    read, problems = read_all(bad)
    assert any("damaged chunk at byte" in p for p in problems) and len(read) < len(written)
    info = describe(bad)
    assert not info["complete"] and info["summary"] is not None
    assert info["records_lost"] == len(written) - len(read) > 0
    assert f"{info['records_lost']:,} records lost" in " ".join(info["problems"])
    assert describe(path)["complete"] and describe(path)["records_lost"] == 0
    # the last chunk lost: no gap shows it, the count at the log's end does
    with LogReader(path) as log:
        chunk = log.chunks[-1]
    data = bytearray(path.read_bytes())
    data[chunk.offset:chunk.offset + 9 + chunk.length] = bytes(9 + chunk.length)
    bad.write_bytes(bytes(data))
    read, problems = read_all(bad)
    info = describe(bad)
    assert info["records_lost"] == len(written) - len(read) > 0
    assert f"{info['records_lost']:,} records lost of the {len(written):,} the run wrote" \
        in " ".join(info["problems"])
    with LogReader(bad) as log:
        assert log.recorded == len(written)
        assert len(list(log.singles())) == len(read) and log.lost == len(written) - len(read)


def test_damaged_records_outside_the_chunks_are_problems_not_crashes(
        logs: Logs, tmp_path: Path) -> None:
    """Metadata, schemas and the summary carry no checksum: bytes flipped there (or anywhere)
    give exit 0 or 2 with a message, never an internal error."""
    import random

    path, _, _ = logs["demo"]
    data = path.read_bytes()
    rng = random.Random(2)
    for i in range(12):
        d = bytearray(data)
        for _ in range(20):
            d[rng.randrange(8, len(d))] = rng.randrange(256)
        bad = tmp_path / f"bad{i}.mcap"
        bad.write_bytes(bytes(d))
        p = subprocess.run([sys.executable, "-m", "cameta_des.cli.main", "inspect", str(bad),
                            "--json"], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert p.returncode in (0, 2) and "internal error" not in p.stderr, p.stderr
        if p.returncode == 0 and json.loads(p.stdout)["complete"]:  # (the damage missed
            assert "warning" not in p.stderr  # every record that is read): no problem met


def test_a_foreign_mcap_and_a_fifo_are_named_so(tmp_path: Path) -> None:
    from mcap.writer import Writer

    from cameta_des.inspect import describe

    foreign = tmp_path / "other.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start()
        channel = w.register_channel("/x", "json", w.register_schema("x", "jsonschema", b"{}"))
        w.add_message(channel, 1, b"{}", 1)
        w.finish()
    info = describe(foreign)
    assert info["foreign"] and not info["complete"]
    assert any("a foreign MCAP file" in p for p in info["problems"])
    p = subprocess.run([*EXE, "inspect", str(foreign), "--records"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0 and p.stdout == "" and "a foreign MCAP file" in p.stderr
    log = tmp_path / "demo.mcap"
    scn = load_scenario(ROOT / "scenarios" / "demo.yaml")
    logged_run(scn, log)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:300])
    info = describe(cut)
    assert not info["foreign"] and any("a cameta-des log cut off before its run metadata" in p
                                       for p in info["problems"]), info["problems"]
    odd = tmp_path / "odd.mcap"  # run metadata of another kind of file
    with open(odd, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("run", {"seed": "x", "scenario": "s"})
        w.finish()
    assert describe(odd)["seed"] is None
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)  # opening it to read would block for ever
    with pytest.raises(LogError, match=r"expected a log file \(\.mcap\), found a device, FIFO"):
        describe(fifo)


def test_a_log_cut_inside_its_header_or_with_its_run_metadata_damaged_is_named_so(
        tmp_path: Path) -> None:
    """Cut before its header ends, whose log it is cannot be told (not "foreign"); its run
    metadata damaged, it is said damaged (once), not foreign, by inspect, why and replay."""
    from cameta_des.inspect import describe

    log = tmp_path / "demo.mcap"
    logged_run(load_scenario(ROOT / "scenarios" / "demo.yaml"), log)
    data = log.read_bytes()
    for size in (8, 20):
        cut = tmp_path / f"cut{size}.mcap"
        cut.write_bytes(data[:size])
        info = describe(cut)
        assert not info["foreign"] and info["headerless"]
        assert any(f"cut off inside its header ({size} bytes)" in p for p in info["problems"])
        p = subprocess.run([*EXE, "replay", str(cut)], capture_output=True, text=True,
                           timeout=120, cwd=ROOT)
        assert p.returncode == 2 and "cut off inside its header" in p.stderr, p.stderr
    at = data.index(b"scenario_yaml")
    flipped = bytearray(data)
    flipped[data.index(b"demo", at)] ^= 1
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(flipped))
    info = describe(bad)
    assert not info["foreign"]
    assert [p for p in info["problems"] if "run" in p] == [
        "the run metadata is damaged (its checksum does not match): left out"]
    for args in (["why", str(bad), "--late"], ["replay", str(bad)]):
        p = subprocess.run([*EXE, *args], capture_output=True, text=True, timeout=120,
                           cwd=ROOT)
        assert p.returncode == 2 and "its run metadata is damaged" in p.stderr, p.stderr
        assert "foreign" not in p.stderr


def test_an_edited_summary_in_a_log_is_damage_not_a_complete_log(tmp_path: Path) -> None:
    """MCAP guards its chunks only: a changed digit in the summary metadata passed as a
    complete log with another makespan. Its checksum now says it is damaged."""
    from cameta_des.inspect import describe

    log = tmp_path / "demo.mcap"
    logged_run(load_scenario(ROOT / "scenarios" / "demo.yaml"), log)
    assert describe(log)["complete"]
    data = log.read_bytes()
    at = data.rindex(b'\\"makespan_s\\": ') if b'\\"makespan_s\\": ' in data else data.rindex(
        b'"makespan_s": ')
    digit = data.index(b"6", at)
    edited = tmp_path / "edited.mcap"
    edited.write_bytes(data[:digit] + b"9" + data[digit + 1:])
    info = describe(edited)
    assert not info["complete"] and info["summary"] is None
    assert any("the summary metadata is damaged" in p for p in info["problems"])


def test_a_log_a_run_is_still_writing_is_said_to_be_so(tmp_path: Path) -> None:
    """inspect on a live log: a run is writing it (it was called cut off, not finished)."""
    from test_signals import _long, _start

    from cameta_des.inspect import describe

    out = tmp_path / "live.mcap"
    proc = _start(["run", str(_long(tmp_path)), "--headless", "--out", str(out)], until=out)
    try:
        info = describe(out)
        assert info["writing"] and not info["complete"] and not info["foreign"]
        assert info["problems"] == ["a run is still writing this log: what it holds so far "
                                    "is read"]
    finally:
        proc.terminate()
        proc.communicate(timeout=60)
    assert not describe(out)["writing"] and describe(out)["complete"]
