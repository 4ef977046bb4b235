"""The engine on tiny hand-made maps whose answers can be worked out by hand.

Every run goes through the run checker (capacity, adjacency, hold-before-leave, accounting).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from helpers import instance, run_checked

from cameta_des import records as R
from cameta_des.types import WAITING

pytestmark = pytest.mark.pure_python  # (also run with nothing compiled)


def test_single_robot_arrives_after_its_path_length(tmp_path: Path) -> None:
    scn = instance(tmp_path, ["......"], [((0, 0), (5, 0))])
    result, records, report = run_checked(scn)
    robot = result.summary["robots"][0]
    assert robot["arrival_s"] == 5.0 and robot["naive_eta_s"] == 5.0
    assert robot["path_cells"] == 6 and robot["waits"] == 0
    assert [r.node for r in records if isinstance(r, R.Enter)] == [0, 1, 2, 3, 4, 5]
    assert report.transitions == 5


def test_speed_scales_travel_time(tmp_path: Path) -> None:
    scn = instance(tmp_path, ["......"], [((0, 0), (5, 0))], fleet={"speed_cells_s": 2.0})
    result, _, _ = run_checked(scn)
    assert result.summary["makespan_s"] == 2.5


def test_forced_wait_on_every_step_doubles_the_time(tmp_path: Path) -> None:
    scn = instance(tmp_path, ["......"], [((0, 0), (5, 0))],
                   noise={"forced_wait_prob": 1.0, "wait_s": 1.0})
    result, records, _ = run_checked(scn)
    assert result.summary["makespan_s"] == 10.0
    assert result.summary["robots"][0]["forced_waits"] == 5
    assert sum(r.count for r in records if isinstance(r, R.ForcedWait)) == 5


def test_diagonal_moves_cost_sqrt2(tmp_path: Path) -> None:
    scn = instance(tmp_path, ["...", "...", "..."], [((0, 0), (2, 2))],
                   map={"connectivity": 8})
    result, _, _ = run_checked(scn)
    assert result.summary["robots"][0]["path_cost"] == pytest.approx(2 * 2 ** 0.5)


def test_following_robots_queue_without_conflict_when_spaced(tmp_path: Path) -> None:
    # two robots one cell apart going the same way never wait at cell level
    scn = instance(tmp_path, ["......."], [((1, 0), (6, 0)), ((0, 0), (5, 0))])
    result, _, _ = run_checked(scn)
    assert result.summary["conflicts"] == 0
    assert [r["arrival_s"] for r in result.summary["robots"]] == [5.0, 5.0]


def test_rotation_cycle_moves_everyone_at_once(tmp_path: Path) -> None:
    # four robots in a 2x2 room, each heading for the next one's cell (clockwise)
    pairs = [((0, 0), (1, 0)), ((1, 0), (1, 1)), ((1, 1), (0, 1)), ((0, 1), (0, 0))]
    result, records, _ = run_checked(instance(tmp_path, ["..", ".."], pairs))
    deadlocks = [r for r in records if isinstance(r, R.Deadlock)]
    assert [d.action for d in deadlocks] == ["rotate"]
    assert [r["arrival_s"] for r in result.summary["robots"]] == [1.0] * 4


def test_head_on_in_a_corridor_resolves_through_the_side_pocket(tmp_path: Path) -> None:
    rows = ["@@@.@@@", "......."]
    result, records, _ = run_checked(instance(tmp_path, rows, [((0, 1), (6, 1)),
                                                               ((6, 1), (0, 1))]))
    s = result.summary
    assert s["arrived"] == 2 and not s["gridlock"]
    assert s["deadlocks"] >= 1
    assert sum(r["reroutes"] for r in s["robots"]) >= 1
    actions = {r.action for r in records if isinstance(r, R.Deadlock)}
    assert actions <= {"reroute", "backoff"}  # no swap through each other at cell level


def test_swap_at_cell_level_without_room_is_a_gridlock(tmp_path: Path) -> None:
    result, records, _ = run_checked(instance(tmp_path, [".."], [((0, 0), (1, 0)),
                                                              ((1, 0), (0, 0))]))
    s = result.summary
    assert s["gridlock"] and s["arrived"] == 0 and s["end_reason"] == "gridlock"
    report = next(r for r in records if isinstance(r, R.Gridlock))
    assert report.waiting == (0, 1)
    assert "gridlock" in s["gridlock_report"]


def test_full_tiles_swap_when_both_admit_two(tmp_path: Path) -> None:
    pairs = [((0, 0), (2, 0)), ((1, 0), (3, 0)), ((2, 0), (0, 0)), ((3, 0), (1, 0))]
    scn = instance(tmp_path, ["...."], pairs, tiles={"size": 2, "capacity": 2})
    result, records, _ = run_checked(scn)
    assert result.summary["arrived"] == 4
    assert "swap" in {r.action for r in records if isinstance(r, R.Deadlock)}


def test_capacity_two_tile_lets_robots_pass(tmp_path: Path) -> None:
    pairs = [((0, 0), (3, 0)), ((3, 0), (0, 0))]
    scn = instance(tmp_path, ["...."], pairs, tiles={"size": 2, "capacity": 2})
    result, _, report = run_checked(scn)
    assert result.summary["conflicts"] == 0 and result.summary["arrived"] == 2
    assert max(report.max_load.values()) == 2


def test_deadline_misses_are_counted(tmp_path: Path) -> None:
    scn = instance(tmp_path, ["......"], [((0, 0), (5, 0))], tasks__deadline_s=4.0)
    result, records, _ = run_checked(scn)
    assert result.summary["deadline_misses"] == 1
    assert next(r for r in records if isinstance(r, R.Arrive)).late


def test_grants_go_to_the_highest_priority_waiter(tmp_path: Path) -> None:
    # a plus-shaped junction; robot 0 stands in the centre and leaves last
    rows = ["@.@", "...", "@.@"]
    scn = instance(tmp_path, rows, [((1, 1), (1, 0)), ((0, 1), (2, 1)), ((1, 2), (1, 0))])
    from cameta_des.engine import World
    from cameta_des.runner import prepare
    from cameta_des.sinks import ListSink, Stream

    prep = prepare(scn)
    sink = ListSink()
    world = World(scn, prep.grid, prep.tiles, prep.router, prep.starts, prep.goals,
                  Stream([sink]))
    world.place()
    world.dispatch_one_shot(prep.routes, prep.deadlines)  # all three moving
    centre = int(prep.tiles.cell_node[prep.grid.index_of((1, 1))])
    a, b = world.robots[1], world.robots[2]
    a.key, b.key = (50.0, 1), (10.0, 2)  # b has the smaller buffer: it goes first
    world.block(a, centre)
    world.block(b, centre)
    assert a.state == WAITING and b.state == WAITING
    world.release(world.robots[0], centre)
    assert b.waiting_for == -1
    assert b.id in world.holders[centre] and a.id not in world.holders[centre]
    assert a.waiting_for == centre


def test_lookahead_reserves_nodes_ahead(tmp_path: Path) -> None:
    scn = instance(tmp_path, ["......"], [((0, 0), (5, 0))], fleet={"lookahead": 3})
    result, records, report = run_checked(scn)
    assert any(isinstance(r, R.Reserve) for r in records)
    assert result.summary["makespan_s"] == 5.0
    assert max(report.max_load.values()) == 1


def test_idle_robots_parked_in_a_station_node_make_way() -> None:
    # a busy lifelong run: robots idle where they dropped, in the way of later tasks
    from helpers import ROOT

    from cameta_des.scenario import load_scenario

    scn = load_scenario(ROOT / "scenarios" / "lifelong.yaml",
                        ["tasks.rate_per_s=1.0", "fleet.robots=80"])
    result, records, _ = run_checked(scn)
    s = result.summary
    assert s["end_reason"] == "done" and s["tasks_done"] == s["tasks_created"] > 500
    assert any(isinstance(r, R.Reroute) and r.reason == "backoff" for r in records)


def test_head_on_lines_in_a_one_wide_corridor_push_back(tmp_path: Path) -> None:
    # three robots nose to nose with three others in a corridor one cell wide: nobody has a
    # free neighbour, so the eastbound line has to back out into the room together
    rows = ["...@@@@@@", ".........", "...@@@@@@"]
    pairs = [((5, 1), (8, 1)), ((4, 1), (7, 1)), ((3, 1), (6, 1)),
             ((6, 1), (0, 0)), ((7, 1), (0, 1)), ((8, 1), (0, 2))]
    result, records, _ = run_checked(instance(tmp_path, rows, pairs))
    s = result.summary
    assert s["end_reason"] == "done" and s["arrived"] == 6
    actions = [r.action for r in records if isinstance(r, R.Deadlock)]
    assert "push" in actions and "swap" not in actions


def test_a_robot_held_by_long_forced_waits_is_slow_not_stuck(tmp_path: Path) -> None:
    # a forced wait of 100 s on every step, the watchdog's clocks 10 and 50 s: the robot
    # holds its node longer than they last, but moves on each time; it was called a livelock
    scn = instance(tmp_path, ["......"], [((0, 0), (5, 0))],
                   noise={"forced_wait_prob": 1.0, "wait_s": 100.0},
                   run={"watchdog_s": 10, "stall_s": 50})
    result, records, _ = run_checked(scn)
    assert result.reason == "done" and not any(isinstance(r, R.Gridlock) for r in records)
    (arrive,) = [r for r in records if isinstance(r, R.Arrive)]
    assert arrive.t == 5 * 101.0  # five moves, each one step and a forced wait


def test_progress_keeps_a_slow_fleet_running(tmp_path: Path) -> None:
    # the same robot with waits of 20 s: its remaining route falls every 21 s, under stall_s
    scn = instance(tmp_path, ["......"], [((0, 0), (5, 0))],
                   noise={"forced_wait_prob": 1.0, "wait_s": 20.0},
                   run={"watchdog_s": 10, "stall_s": 50})
    result, _, _ = run_checked(scn)
    assert result.reason == "done" and result.summary["makespan_s"] == 105.0


def test_the_gridlock_report_names_the_hot_nodes_and_robots(tmp_path: Path) -> None:
    _, records, _ = run_checked(instance(tmp_path, [".."], [((0, 0), (1, 0)),
                                                              ((1, 0), (0, 0))]))
    (report,) = [r for r in records if isinstance(r, R.Gridlock)]
    assert set(report.nodes) == {0, 1} and set(report.waiting) == {0, 1}
    assert "node 0 at (0, 0), robots 1 wait for it, held by 0 (0 waits for node 1)" \
        in report.message


def test_the_clock_schedules_as_simpy_does() -> None:
    """The engine's shortcuts past SimPy's API (engine/clock.py) order events exactly as
    SimPy's own timeouts and succeed do: by time, then the order made; the end-of-instant
    event after everything else at its time; a re-armed event fires again."""
    import simpy

    from cameta_des.engine.clock import Clock

    env = simpy.Environment()
    clock = Clock(env)
    seen: list[tuple[float, str]] = []

    def ours(name: str, delays: list[float]) -> Any:  # a re-armed step event, as a robot's
        step = clock.step_event()
        for d in delays:
            clock.after(step, d)
            yield step
            seen.append((clock.now(), name))

    def simpys(name: str, delays: list[float]) -> Any:
        for d in delays:
            yield env.timeout(d)
            seen.append((env.now, name))

    wake = env.event()

    def waiter() -> Any:
        for _ in range(2):
            value = yield wake
            seen.append((env.now, f"woken {value}"))
            clock.rearm(wake)

    def waker() -> Any:
        for value in ("x", "y"):
            yield env.timeout(1.0)
            clock.at_instant_end(lambda _: seen.append((env.now, "instant end")))
            clock.succeed(wake, value)
            with pytest.raises(RuntimeError, match="already been triggered"):
                clock.succeed(wake, value)

    env.process(ours("a", [1.0, 0.5, 2.0]))
    env.process(simpys("b", [1.0, 0.5, 2.0]))
    env.process(ours("c", [1.5, 2.0]))
    env.process(waiter())
    env.process(waker())
    env.run()
    assert seen == sorted(seen, key=lambda x: x[0])  # never back in time
    assert [n for t, n in seen if t == 1.0] == ["a", "b", "woken x", "instant end"]
    # (c's event was made at 0, a's and b's at 1: the order made)
    assert [n for t, n in seen if t == 1.5] == ["c", "a", "b"]
    assert [n for t, n in seen if t == 2.0] == ["woken y", "instant end"]
    assert [n for t, n in seen if t == 3.5] == ["c", "a", "b"]


@pytest.mark.parametrize("sets", [
    ["noise.forced_wait_prob=0.6", "noise.wait_s=100", "run.watchdog_s=201",
     "run.stall_s=201"],  # many forced waits on one node: holds far past the clocks
    ["tasks.kind=lifelong", "tasks.service_s=300", "tasks.duration_s=400",
     "tasks.rate_per_s=0.05"],  # a service longer than run.watchdog_s
])
def test_a_long_hold_without_a_move_is_no_gridlock(sets: list[str]) -> None:
    """A robot in a long forced wait or service holds its node and moves no one: the run
    was called a gridlock or livelock (exit 3); the watchdog allows for the hold."""
    from helpers import run_checked

    from cameta_des.scenario import scenario_from_dict

    base = {"name": "hold", "seed": 2, "map": {"generator": "warehouse", "width": 30,
                                               "height": 20}, "fleet": {"robots": 8}}
    result, _, _ = run_checked(scenario_from_dict(base, overrides=sets))
    assert result.reason == "done" and not result.summary["gridlock"]


def test_a_fleet_that_moves_without_progress_is_a_livelock(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    """The watchdog alone, on a fleet that keeps moving (transitions rise) while its remaining
    route length never falls: a livelock once run.stall_s (and the longest hold, 7 s) have
    passed since the last new low, not before. With robots parked on their goals (stay) and
    every robot having reached its own, the report names those off theirs."""
    from types import SimpleNamespace

    import simpy

    from cameta_des.engine import watchdog
    from cameta_des.types import MOVING

    def stalled(stay: bool) -> list[tuple[float, str]]:
        env = simpy.Environment()
        count = SimpleNamespace(transitions=0, arrivals=0, reroutes=0)
        world = SimpleNamespace(
            env=env, count=count, robots=[SimpleNamespace(id=i, state=MOVING) for i in range(3)],
            one_shot=True, stay=stay, on_goal={1}, plan_credit=0.0, fleet_plans=0, trouble={},
            involved={}, hold_max=7.0, hold_end=0.0,
            scenario=SimpleNamespace(run=SimpleNamespace(watchdog_s=10.0, stall_s=50.0)),
            lifelong_done=lambda: False, remaining=lambda: 0.0 if stay else 100.0)
        said: list[tuple[float, str]] = []
        monkeypatch.setattr(watchdog, "gridlock", lambda w, msg: said.append((env.now, msg)))

        def moving() -> Any:
            while True:
                yield env.timeout(1.0)
                count.transitions += 1

        env.process(moving())
        env.process(watchdog.watch(world))  # type: ignore[arg-type]
        env.run(until=200)
        return said

    for stay in (False, True):  # (with stay: every robot had reached its goal, two are off)
        (at, message), = stalled(stay)
        assert at == 70.0  # the first check 57 s or more after the new low at t = 10
        assert "robots move but make no progress" in message and "run.stall_s" in message
        assert ("every robot has reached its goal, but 2 went aside" in message
                and "(robots 0, 2)" in message) == stay
