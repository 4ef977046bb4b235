"""The dashboard, driven by Textual's pilot: every control, on a live run and on a replay.

The app's clock is driven by hand (``wall_clock=False`` and ``app.tick(dt)``), so each test
knows what simulated time the screen shows.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers import ROOT

from cameta_des import records as R
from cameta_des.dashboard import DashState, LogSource, make_dashboard
from cameta_des.dashboard.app import SPEEDS
from cameta_des.dashboard.mapview import MapView
from cameta_des.dashboard.screens import AskScreen, HelpScreen, QuitScreen, ResultsScreen
from cameta_des.dashboard.source import Source
from cameta_des.fleet import FleetState
from cameta_des.live import LiveSource
from cameta_des.mcaplog import McapSink
from cameta_des.runner import prepare, simulate
from cameta_des.scenario import Scenario, load_scenario

SIZE = (120, 40)


def demo(*sets: str) -> Scenario:
    return load_scenario(ROOT / "scenarios/demo.yaml", list(sets))


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("dash") / "demo.mcap"
    scn = demo()
    prep = prepare(scn)
    log = McapSink(path, scn, prep.grid, prep.tiles)
    result = simulate(scn, [log], prepared=prep)
    log.finish(result.summary)
    return path


def live(scn: Scenario | None = None) -> LiveSource:
    scn = scn or demo()
    return LiveSource(scn, prepare(scn))


def source(kind: str, demo_log: Path) -> Source:
    """The demo run, live or from its log."""
    return live() if kind == "live" else LogSource(demo_log)


# -- the clock -------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["live", "log"])
async def test_space_pauses_and_speed_keys_scale_the_clock(demo_log: Path, kind: str) -> None:
    src = source(kind, demo_log)
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        _settle(app, src)
        app.tick(2.0)
        assert app.clock == pytest.approx(2.0)
        await pilot.press("space")
        assert app.paused
        app.tick(5.0)
        assert app.clock == pytest.approx(2.0)
        await pilot.press("space", "plus", "plus")
        assert app.speed == 4.0
        app.tick(1.0)
        assert app.clock == pytest.approx(6.0)
        await pilot.press("minus", "minus", "minus", "minus", "minus")
        assert app.speed == SPEEDS[0] == 0.25
        for _ in range(len(SPEEDS)):
            await pilot.press("plus")
        assert app.speed == float("inf")
        src.stop()


def _settle(app: Any, src: Source, t: float = 10.0) -> None:
    """A live source runs ahead in its thread; wait until it has records for ``t``."""
    import time

    deadline = time.monotonic() + 120
    while src.available() < t and not src.finished():
        assert time.monotonic() < deadline, f"the live run had no records for t = {t:g} s " \
            "after 120 s"
        src.playhead(t)
        time.sleep(0.01)


def _folded(scn: Scenario) -> tuple[dict[str, Any], list[R.Record], DashState]:
    """A run's summary, its records, and the dashboard's state folded from them."""
    from cameta_des.sinks import ListSink

    sink = ListSink()
    summary = simulate(scn, [sink]).summary
    start = sink.records[0]
    assert isinstance(start, R.RunStart)
    state = DashState.from_start(start)
    state.apply(sink.records)
    return summary, sink.records, state


@pytest.mark.parametrize("kind", ["live", "log"])
async def test_step_moves_one_second_only_while_paused(demo_log: Path, kind: str) -> None:
    src = source(kind, demo_log)
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        _settle(app, src)
        await pilot.press("full_stop")
        assert app.clock == 0.0  # playing: no step
        await pilot.press("space", "full_stop", "full_stop")
        assert app.clock == pytest.approx(2.0)
        assert app.state.t == pytest.approx(2.0)
        assert app.state.records > 0
        src.stop()


# -- the map ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["live", "log"])
async def test_heat_goals_zoom_pan_and_follow(demo_log: Path, kind: str) -> None:
    src = source(kind, demo_log)
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        _settle(app, src)
        app.tick(10.0)
        mapw = app.query_one(MapView)
        plain = [s.text for s in mapw.lines()]
        plain_styles = [[seg.style for seg in s] for s in mapw.lines()]
        await pilot.press("h")
        assert app.view.heat
        heat_styles = [[seg.style for seg in s] for s in mapw.lines()]
        assert heat_styles != plain_styles
        await pilot.press("h", "o")
        assert not app.view.heat and app.view.goals
        await pilot.press("o", "z")
        assert app.view.zoom == 1.0
        await pilot.press("z", "z")
        assert app.view.zoom == 4.0
        x0 = app.view.x0
        await pilot.press("d")
        assert app.view.x0 > x0
        await pilot.press("a", "s", "w")
        await pilot.press("z")
        assert app.view.zoom == "fit"
        assert [s.text for s in mapw.lines()] == plain
        # follow needs a selection; then the view centres on the robot
        await pilot.press("f")
        assert app.view.follow is None
        await pilot.press("right_square_bracket", "f")
        assert app.view.selected == 0 and app.view.follow == 0
        assert app.view.zoom == 2.0
        cell = app.state.fleet.cell[0]
        assert cell is not None
        app.tick(0.0)
        z = 2.0
        centre_x = app.view.x0 + mapw.size.width / z / 2
        assert abs(centre_x - (cell[0] + 0.5)) <= mapw.size.width / z / 2
        await pilot.press("left_square_bracket")
        assert app.view.selected == src.scene.robots - 1 and app.view.follow == app.view.selected
        await pilot.press("f")
        assert app.view.follow is None
        src.stop()


async def test_zoom_is_named_as_the_help_names_it_and_follow_zooms_in(demo_log: Path) -> None:
    src = LogSource(demo_log)
    app = make_dashboard(src, wall_clock=False, paused=True)
    async with app.run_test(size=(200, 60)) as pilot:  # the map fits at more than ×2
        top = app.query_one("#top")
        assert "zoom fit" in str(top.render())
        await pilot.press("z")
        assert "zoom 1:1" in str(top.render()) and "zoom ×1" not in str(top.render())
        await pilot.press("z")
        assert "zoom ×2" in str(top.render())
        await pilot.press("z", "z")  # ×4, then fit again
        mapw = app.query_one(MapView)
        fit = app.painter.scale(app.view, mapw.size.width, mapw.size.height)
        await pilot.press("right_square_bracket", "f")
        # from fit, following zooms in to the next level beyond the fit, not to a fixed one
        zoom = app.view.zoom
        assert "zoom ×4" in str(top.render())
        assert fit > 2.0 and zoom == 4.0


async def test_a_robot_without_a_task_shows_no_nan() -> None:
    src = live(load_scenario(ROOT / "scenarios/lifelong.yaml"))
    app = make_dashboard(src, wall_clock=False, paused=True)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("r", "3", "9", "enter")
        text = str(app.query_one("#robot").render())
        assert text.startswith("#39 ") and "no task yet" in text
        assert "nan" not in text and "arrived -" not in text
        src.stop()


def test_lifelong_state_figures_match_the_summary() -> None:
    """The live on-time rate and throughput are the summary's (unfinished late tasks count;
    the drain after the releases stop does not)."""

    summary, _, state = _folded(load_scenario(ROOT / "scenarios/lifelong.yaml",
                                              ["tasks.duration_s=200", "tasks.deadline_s=30"]))
    assert state.t > 200.0  # the run drained after the releases stopped
    f = state.figures()
    assert f["on_time_rate"] is not None and round(f["on_time_rate"], 4) == \
        summary["on_time_rate"]
    assert round(f["throughput_per_h"], 3) == summary["throughput_per_h"]
    assert f["deadline_misses"] == summary["deadline_misses"]


async def test_a_replay_can_start_at_a_time(demo_log: Path) -> None:
    src = LogSource(demo_log)
    app = make_dashboard(src, wall_clock=False, paused=True, start_s=30.0)
    async with app.run_test(size=SIZE):
        assert app.clock == pytest.approx(30.0) and app.state.t == pytest.approx(30.0)
        assert "t = 30.0 s" in str(app.query_one("#top").render())


@pytest.mark.parametrize("kind", ["live", "log"])
async def test_pick_a_robot_by_id_and_inspect_it(demo_log: Path, kind: str) -> None:
    src = source(kind, demo_log)
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        _settle(app, src)
        app.tick(5.0)
        await pilot.press("r")
        assert isinstance(app.screen, AskScreen)
        await pilot.press("1", "7", "enter")
        assert app.view.selected == 17
        text = str(app.query_one("#robot").render())
        assert text.startswith("#17 ") and "route" in text and "waits" in text
        await pilot.press("r", "9", "9", "9", "enter")
        assert app.view.selected == 17  # no robot 999: a warning, nothing changes
        src.stop()


async def test_a_click_on_the_map_selects_the_robot_there(demo_log: Path) -> None:
    src = LogSource(demo_log)
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        app.tick(20.0)
        await pilot.pause()
        view = app.query_one(MapView)
        w, h = view.size.width, view.size.height
        at = {view.painter.cell_at(view.view, w, h, x, y): (x, y)
              for y in range(h) for x in range(w)}  # (at fit, a pixel shows one of its cells)
        robot, cell = next((r, c) for r, c in enumerate(app.state.fleet.cell)
                           if c is not None and r > 0 and c in at)
        x, y = at[cell]
        await pilot.click(MapView, offset=(x, y))
        chosen = app.state.fleet.cell[app.view.selected]
        assert chosen == cell, (robot, app.view.selected)


@pytest.mark.parametrize("kind", ["live", "log"])
async def test_filter_the_event_log(demo_log: Path, kind: str) -> None:
    src = source(kind, demo_log)
    app = make_dashboard(src, wall_clock=False, speed=float("inf"))
    async with app.run_test(size=SIZE) as pilot:
        _settle(app, src, 1e9)
        for _ in range(50):
            app.tick(0.1)
            if app.results_shown:
                break
        if isinstance(app.screen, ResultsScreen):
            await pilot.press("escape")
        log = app.query_one("#events")
        assert len(log.lines) > 10  # type: ignore[attr-defined]
        await pilot.press("slash")
        assert isinstance(app.screen, AskScreen)
        for ch in "arrive":
            await pilot.press(ch)
        await pilot.press("enter")
        assert app.filter_text == "arrive"
        lines = [str(line.text) for line in log.lines]  # type: ignore[attr-defined]
        assert lines and all(" arrive " in line for line in lines)
        await pilot.press("slash", *["backspace"] * 6, "3", "enter")
        lines = [str(line.text) for line in log.lines]  # type: ignore[attr-defined]
        assert lines and all(any(w.strip(",…") == "3" for w in line.split()[2].split(","))
                             for line in lines)
        src.stop()


# -- help, quit, results ---------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["live", "log"])
async def test_help_opens_and_closes(demo_log: Path, kind: str) -> None:
    src = source(kind, demo_log)
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("question_mark")
        assert isinstance(app.screen, HelpScreen)
        await pilot.press("escape")
        assert not isinstance(app.screen, HelpScreen)
        src.stop()


async def test_quit_a_replay_exits_at_once(demo_log: Path) -> None:
    app = make_dashboard(LogSource(demo_log), wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("q")
    assert app.return_value == "quit"


async def test_quit_a_live_run_asks_and_stops_it() -> None:
    src = live(demo("fleet.robots=200"))
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("q")
        assert isinstance(app.screen, QuitScreen)
        await pilot.press("escape")
        assert not isinstance(app.screen, QuitScreen)
        await pilot.press("q", "s")
    assert app.return_value == "stopped"
    assert src.wait(30)
    summary = src.summary()
    assert summary is not None and summary["end_reason"] == "stopped"


async def test_ctrl_c_stops_a_live_run_and_closes_a_replay(demo_log: Path) -> None:
    src = live(demo("fleet.robots=200"))
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("ctrl+c")
    assert app.return_value == "stopped"
    assert src.wait(30)
    summary = src.summary()
    assert summary is not None and summary["end_reason"] == "stopped"
    app = make_dashboard(LogSource(demo_log), wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("ctrl+c")
    assert app.return_value == "quit"


async def test_a_live_run_can_go_on_headless() -> None:
    src = live(demo("fleet.robots=200"))
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("q", "c")
    assert app.return_value == "headless"
    src.free_run()
    assert src.wait(60)
    summary = src.summary()
    assert summary is not None and summary["end_reason"] == "done"
    app = make_dashboard(live(), wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("x")
    assert app.return_value == "headless"
    app.source.stop()


@pytest.mark.parametrize("kind", ["live", "log"])
async def test_end_of_run_shows_the_summary(demo_log: Path, kind: str) -> None:
    src = source(kind, demo_log)
    app = make_dashboard(src, wall_clock=False, speed=float("inf"))
    async with app.run_test(size=SIZE) as pilot:
        for _ in range(400):
            app.tick(0.05)
            await pilot.pause()
            if app.results_shown:
                break
        assert isinstance(app.screen, ResultsScreen)
        summary = src.summary()
        assert summary is not None and summary["arrived"] == 60
        f = app.state.figures()
        assert f["arrived"] == 60 and f["makespan_s"] == summary["makespan_s"]
        assert f["sum_of_costs_s"] == pytest.approx(summary["sum_of_costs_s"])
        await pilot.press("q")
    assert app.return_value == "done"


# -- replay: seeking -------------------------------------------------------------------------------
async def test_seek_keys_and_go_to(demo_log: Path) -> None:
    src = LogSource(demo_log)
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("right", "right", "shift+right")
        assert app.clock == pytest.approx(12.0)
        await pilot.press("left")
        assert app.clock == pytest.approx(11.0)
        assert app.state.fingerprint() == src.seek(11.0).fingerprint()
        await pilot.press("end")
        assert app.clock == src.end_time()
        await pilot.press("home")
        assert app.clock == 0.0 and app.state.figures()["arrived"] == 0
        await pilot.press("g")
        for ch in "30.5":
            await pilot.press(ch)
        await pilot.press("enter")
        assert app.clock == 30.5
        assert app.state.fingerprint() == src.seek(30.5).fingerprint()


@pytest.fixture(scope="module")
def dense_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 40 s of the MovingAI warehouse at cell level, deadlines of 30 s: reroutes,
    deadlocks and late arrivals to mark."""
    path = tmp_path_factory.mktemp("marks") / "cell.mcap"
    scn = load_scenario(ROOT / "scenarios/movingai-warehouse-cell.yaml",
                        ["run.until_s=40", "tasks.deadline_s=30"])
    prep = prepare(scn)
    log = McapSink(path, scn, prep.grid, prep.tiles)
    log.finish(simulate(scn, [log], prepared=prep).summary)
    return path


async def test_n_and_shift_n_jump_between_the_marks_the_filter_lets_through(
        dense_log: Path) -> None:
    """The bookmarks are the log's counted deadlocks, reroutes, late arrivals and gridlock,
    in order; n goes to the next one (its robot selected), N back, and only to those the
    event filter lets through; the timeline under the header marks them."""
    src = LogSource(dense_log)
    notable = [r for r in src.records if (isinstance(r, R.Deadlock) and r.counted)
               or isinstance(r, R.Reroute | R.Gridlock) or (isinstance(r, R.Arrive) and r.late)]
    assert [m.t for m in src.marks.marks] == [r.t for r in notable]
    kinds = {m.kind for m in src.marks.marks}
    assert {"deadlock", "reroute", "late"} <= kinds
    times = sorted({m.t for m in src.marks.marks if m.t > 0})
    app = make_dashboard(src, wall_clock=False, paused=True)
    async with app.run_test(size=(160, 45)) as pilot:
        await pilot.press("n")
        assert app.clock == times[0]
        first = next(m for m in src.marks.marks if m.t == times[0])
        assert app.view.selected == first.robots[0]
        await pilot.press("n", "n")
        assert app.clock == times[2]
        await pilot.press("N")
        assert app.clock == times[1]
        assert app.state.fingerprint() == src.seek(times[1]).fingerprint()
        app.filter_text = "late"
        await pilot.press("home", "n")
        late = [m.t for m in src.marks.marks if m.kind == "late"]
        assert app.clock == late[0] > times[0]
        timeline = str(app.query_one("#timeline").render())
        assert len(timeline) == 160 and "┃" in timeline and "▮" in timeline
        app.filter_text = "gridlock"  # none: the clock stays
        await pilot.press("n")
        assert app.clock == late[0]


async def test_live_runs_ignore_seek_keys() -> None:
    src = live()
    app = make_dashboard(src, wall_clock=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("right", "end", "g")
        assert app.clock == 0.0 and not isinstance(app.screen, AskScreen)
        src.stop()


def test_replayed_state_equals_the_live_state(tmp_path: Path) -> None:
    scn = load_scenario(ROOT / "scenarios/warehouse-250.yaml")
    prep = prepare(scn)
    path = tmp_path / "w.mcap"
    log = McapSink(path, scn, prep.grid, prep.tiles)
    src = LiveSource(scn, prep, [log], path)
    src.free_run()
    assert src.wait(120)
    log.finish(src.summary())
    live_records = src.take(float("inf"))  # what the live screen takes, in order
    replay = LogSource(path)
    assert replay.records == live_records
    for t in (0.0, 17.0, 63.5, 120.0, replay.end_time()):
        live_state = DashState(scn.fleet.robots, prep.tiles.n_nodes, False)
        live_state.apply(r for r in live_records if r.t <= t)
        live_state.advance(t)
        assert replay.seek(t).fingerprint() == live_state.fingerprint()


# -- sizes and errors ------------------------------------------------------------------------------
async def test_too_small_a_terminal_says_so(demo_log: Path) -> None:
    app = make_dashboard(LogSource(demo_log), wall_clock=False)
    async with app.run_test(size=(60, 20)) as pilot:
        small = app.query_one("#small")
        assert small.display
        assert "too small" in str(small.render()) and "60 × 20" in str(small.render())
        await pilot.press("q")
    assert app.return_value == "quit"


def test_replay_of_a_bad_file_is_a_clear_error(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("not a log")
    env = dict(os.environ, CAMETA_DES_LOGS=str(tmp_path))
    for target in (junk, tmp_path / "missing.mcap"):
        p = subprocess.run([sys.executable, "-m", "cameta_des.cli.main", "replay", str(target)],
                           capture_output=True, text=True, env=env, cwd=ROOT, timeout=60)
        assert p.returncode == 2 and "Traceback" not in p.stderr
        assert str(target) in p.stderr


def test_robots_parked_on_their_goals_are_drawn() -> None:
    """With ``fleet.at_goal: stay`` an arrived robot holds its goal cell: the map paints it
    (in the parked colour, its glyph when zoomed in), so the floor shows what blocks the
    others; a one-shot robot that left the floor is not painted."""
    from cameta_des.dashboard.mapview import ROBOT0, MapPainter, View
    from cameta_des.dashboard.source import Scene
    from cameta_des.types import ARRIVED

    for stay in (True, False):
        sets = ["fleet.robots=20", "tasks.deadline_slack=null", "noise.forced_wait_prob=0",
                *(["fleet.at_goal=stay"] if stay else [])]
        scn = load_scenario(ROOT / "scenarios/demo.yaml", sets)
        _, _, state = _folded(scn)
        prep = prepare(scn)
        fleet = state.fleet
        parked = {c for r, c in enumerate(fleet.cell)
                  if c is not None and fleet.state(r) == ARRIVED}
        assert (len(parked) == 20) == stay and (not parked) == (not stay)
        painter = MapPainter(Scene("hand", "test", prep.grid, prep.tiles, 20, False, None))
        w, h = prep.grid.width, prep.grid.height
        px = painter.raster(state, View(zoom=1.0), w, h)
        painted = {(x, y) for y in range(h) for x in range(w)
                   if px[y, x] == ROBOT0 + ARRIVED}
        assert painted == parked


def test_a_run_cut_short_shows_the_summarys_misses_and_arrivals() -> None:
    """The dashboard counted only late arrivals as misses: a robot still on its way past its
    deadline when the run stopped was one in the summary only. And a parked robot that steps
    aside (at_goal stay) was counted as arrived twice."""

    for sets in (["run.until_s=25", "tasks.deadline_s=10", "tasks.deadline_slack=null"],
                 ["fleet.at_goal=stay", "tiles.size=1", "tiles.capacity=1", "fleet.robots=80",
                  "planner.kind=astar"]):
        summary, records, state = _folded(load_scenario(ROOT / "scenarios/demo.yaml", sets))
        f = state.figures()
        for key in ("arrived", "makespan_s", "sum_of_costs_s", "deadline_misses", "conflicts",
                    "deadlocks"):
            assert f[key] == pytest.approx(summary[key]), (sets, key)
        arrivals = [r for r in records if isinstance(r, R.Arrive) and r.leg == "goal"]
        # (what the old counts were: every goal arrival, and late ones as the misses)
        assert (len(arrivals), sum(r.late for r in arrivals)) != (
            summary["arrived"], summary["deadline_misses"])


def test_the_state_counts_match_the_summary(demo_log: Path) -> None:
    src = LogSource(demo_log)
    state = src.seek(src.end_time())
    summary = src.summary()
    assert summary is not None
    f = state.figures()
    assert (f["conflicts"], f["arrived"], f["deadline_misses"]) == (
        summary["conflicts"], summary["arrived"], summary["deadline_misses"])
    # a robot's conflicts: those it waited in and those it blocked, in both folds
    per_robot = [s.conflicts for s in state.stories]
    assert per_robot == [r["conflicts"] for r in summary["robots"]]
    assert any(c > 0 for c in per_robot)
    assert isinstance(src.records[-1], R.RunEnd)
    assert json.loads(json.dumps(summary)) == summary


def _fleet_fields(f: FleetState) -> dict[str, Any]:
    return {"t": f.t, "cell": f.cell, "goal": f.goal, "deadline": f.deadline,
            "waiting": f.waiting, "forced_until": f.forced_until, "arrived": f.arrived,
            "held": f.held, "occupancy": f.occupancy, "dirty": f.dirty,
            "states": [f.state(r) for r in range(len(f.cell))]}


def test_a_fleet_copy_is_whole_and_independent(demo_log: Path) -> None:
    """What replay keeps to seek with: a copy taken half-way equals the fleet folded to there,
    and each goes on from there alone to the same end."""
    records = LogSource(demo_log).records
    start, half = records[0], len(records) // 2
    assert isinstance(start, R.RunStart)
    fleet = FleetState.from_start(start)
    fleet.apply(records[:half])
    kept = fleet.copy()
    fleet.apply(records[half:])
    fleet.advance(records[-1].t + 1)
    again = FleetState.from_start(start)
    again.apply(records[:half])
    assert _fleet_fields(kept) == _fleet_fields(again) != _fleet_fields(fleet)
    kept.apply(records[half:])
    kept.advance(records[-1].t + 1)
    assert _fleet_fields(kept) == _fleet_fields(fleet)


# -- snapshots -------------------------------------------------------------------------------------
@pytest.mark.parametrize("size", [(120, 40), (200, 60)])
def test_snapshot_replay(snap_compare: Any, demo_log: Path, size: tuple[int, int]) -> None:
    app = make_dashboard(LogSource(demo_log), wall_clock=False, paused=True)

    async def at_30s(pilot: Any) -> None:
        app.view.selected = 5
        app.seek(30.0)
        await pilot.pause()

    assert snap_compare(app, terminal_size=size, run_before=at_30s)


def test_snapshot_heat_zoomed(snap_compare: Any, demo_log: Path) -> None:
    app = make_dashboard(LogSource(demo_log), wall_clock=False, paused=True)

    async def at_20s(pilot: Any) -> None:
        app.seek(20.0)
        await pilot.press("h", "z", "z")

    assert snap_compare(app, terminal_size=(120, 40), run_before=at_20s)
