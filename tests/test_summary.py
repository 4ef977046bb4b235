"""The summary's figures, from hand-made record streams whose answers can be checked by hand,
and from runs cut short."""

from __future__ import annotations

import pytest
from helpers import ROOT

from cameta_des import records as R
from cameta_des.runner import simulate
from cameta_des.scenario import load_scenario
from cameta_des.summary import SummarySink, throughput_per_h

pytestmark = pytest.mark.pure_python  # (also run with nothing compiled)


def _start(kind: str, robots: int, tasks_until_s: float = 0.0) -> R.RunStart:
    return R.RunStart(0.0, "hand", 0, "astar", robots, 4, 1, 1, 4, kind, "1 robot a node",
                      tasks_until_s)


def _summary(records: list[R.Record]) -> dict[str, object]:
    sink = SummarySink()
    for rec in records:
        sink.emit(rec)
    return sink.summary("test", 0.0)


def _dispatch(t: float, robot: int, deadline_s: float, task: int = -1,
              leg: str = "goal") -> R.Dispatch:
    return R.Dispatch(t, robot, task, leg, (0, 0), (3, 0), ((0, 0), (3, 0)), (0, 3), 3.0, 3.0,
                      deadline_s, 0.0)


def test_a_one_shot_run_cut_short_misses_only_the_deadlines_already_passed() -> None:
    # robot 0 arrives on time, 1 late; 2 and 3 are on their way when the run stops at t=50:
    # 2's deadline (40) has passed, 3's (400) not
    deadlines = [30.0, 30.0, 40.0, 400.0]
    recs: list[R.Record] = [_start("one_shot", 4)]
    recs += [_dispatch(0.0, i, d) for i, d in enumerate(deadlines)]
    recs += [R.Arrive(20.0, 0, -1, "goal", (3, 0), 30.0, False),
             R.Arrive(35.0, 1, -1, "goal", (3, 0), 30.0, True),
             R.RunEnd(50.0, "until", 0, 0)]
    s = _summary(recs)
    assert s["arrived"] == 2 and s["deadline_misses"] == 2  # robots 1 and 2


def test_a_demo_run_stopped_before_the_deadlines_misses_none() -> None:
    scn = load_scenario(ROOT / "scenarios/demo.yaml",
                        ["run.until_s=10", "tasks.deadline_s=400", "tasks.deadline_slack=null"])
    s = simulate(scn).summary
    assert s["end_reason"] == "until" and s["arrived"] < s["robots_total"]
    assert s["deadline_misses"] == 0
    late = load_scenario(ROOT / "scenarios/demo.yaml",
                         ["run.until_s=10", "tasks.deadline_s=5", "tasks.deadline_slack=null"])
    s = simulate(late).summary
    robots = s["robots"]
    assert isinstance(robots, list)
    in_time = sum(1 for r in robots if r["arrival_s"] is not None and r["arrival_s"] <= 5.0)
    assert s["deadline_misses"] == s["robots_total"] - in_time > 50


def _task(t: float, task: int, deadline_s: float) -> R.TaskCreated:
    return R.TaskCreated(t, task, (0, 0), (3, 0), deadline_s)


def test_lifelong_on_time_rate_and_throughput_by_their_definitions() -> None:
    """Tasks are released until t=100 and the run ends at t=200 (the drain): task 0 done on
    time at 50, task 1 late at 90, task 2 on time at 150 (after the releases stopped), task 3
    not done and late (deadline 180), task 4 not done and not late yet (deadline 300)."""
    recs: list[R.Record] = [_start("lifelong", 1, tasks_until_s=100.0)]
    recs += [_task(0.0, 0, 60.0), _task(10.0, 1, 80.0), _task(20.0, 2, 160.0),
             _task(30.0, 3, 180.0), _task(90.0, 4, 300.0)]
    recs += [R.Arrive(50.0, 0, 0, "drop", (3, 0), 60.0, False),
             R.Arrive(90.0, 0, 1, "drop", (3, 0), 80.0, True),
             R.Arrive(150.0, 0, 2, "drop", (3, 0), 160.0, False),
             R.RunEnd(200.0, "until", 0, 0)]
    s = _summary(recs)
    assert s["tasks_created"] == 5 and s["tasks_done"] == 3
    assert s["deadline_misses"] == 2  # task 1 (late), task 3 (late, not done)
    assert s["on_time_rate"] == round(2 / 4, 4)  # tasks 0 and 2 of 0, 1, 2, 3
    assert s["throughput_per_h"] == round(2 * 3600 / 100, 3)  # tasks 0 and 1 in 100 s


def test_throughput_window_is_the_release_time_or_the_end_if_sooner() -> None:
    assert throughput_per_h([10.0, 20.0, 30.0], 600.0, 60.0) == 3 * 60.0  # stopped at 60 s
    assert throughput_per_h([10.0, 700.0], 600.0, 800.0) == 6.0
    assert throughput_per_h([], 600.0, 0.0) == 0.0


def test_lifelong_run_counts_unfinished_late_tasks() -> None:
    scn = load_scenario(ROOT / "scenarios/lifelong.yaml",
                        ["run.until_s=300", "tasks.deadline_s=20"])
    s = simulate(scn).summary
    tasks = s["tasks"]
    assert isinstance(tasks, list)
    overdue = sum(1 for t in tasks if t["done_s"] is None and t["deadline_s"] < 300.0)
    done = [t for t in tasks if t["done_s"] is not None]
    on_time = sum(1 for t in done if not t["late"])
    assert overdue > 0 and s["deadline_misses"] == len(done) - on_time + overdue
    assert s["on_time_rate"] == round(on_time / (len(done) + overdue), 4)


def test_a_lifelong_summary_lists_its_tasks_up_to_a_limit() -> None:
    """Past MAX_TASK_ROWS the per-task rows are left to the log (600,000 tasks made a 112 MB
    summary, written three times after a stop); the figures still count every task."""
    from cameta_des.summary import MAX_TASK_ROWS

    scn = load_scenario(ROOT / "scenarios/lifelong.yaml",
                        ["tasks.rate_per_s=100", "tasks.duration_s=120", "run.until_s=120"])
    s = simulate(scn).summary
    assert s["tasks_created"] > MAX_TASK_ROWS and s["tasks"] is None
    assert 0 < s["tasks_done"] < s["tasks_created"] and s["throughput_per_h"] > 0

