"""The fleet's size changing during a run (the scenario's ``changes``, a branch's
``--robots``): robots taken off the floor leave every node they hold, robots joining are
placed where a slot is free and get tasks of their own; every robot is accounted for. Every
run through the checker."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from helpers import ROOT, run_checked
from test_branch import _cli, _logged, _records

from cameta_des import records as R
from cameta_des.errors import UserError
from cameta_des.scenario import Scenario, load_scenario, scenario_from_dict

CELL = ROOT / "scenarios" / "movingai-warehouse-cell.yaml"


def _with(path: Path, sets: list[str], changes: list[dict[str, Any]]) -> Scenario:
    data = load_scenario(path, sets).to_data()
    data["changes"] = changes
    return scenario_from_dict(data, source=path)


def _kinds(records: list[R.Record], cls: type[R.Record]) -> list[Any]:
    return [r for r in records if isinstance(r, cls)]


@pytest.mark.parametrize("planner", ["astar", "cameta"])
def test_a_smaller_fleet_takes_the_highest_numbered_robots_off_the_floor(planner: str) -> None:
    """300 robots at cell level, 250 from t = 20 s: the 50 highest-numbered robots still on
    their way leave the floor (every node they held left first), the others all arrive."""
    scn = _with(CELL, ["tasks.agents=300", f"planner.kind={planner}"],
                [{"at_s": 20.0, "robots": 250}])
    result, records, report = run_checked(scn)
    gone = _kinds(records, R.Withdraw)
    assert len(gone) == 50 and {r.t for r in gone} == {20.0}
    arrived_before = {r.robot for r in _kinds(records, R.Arrive) if r.t <= 20.0}
    expected = [i for i in range(299, -1, -1) if i not in arrived_before][:50]
    assert sorted(r.robot for r in gone) == sorted(expected)
    assert result.reason == "done" and report.arrived == 250
    assert not {r.robot for r in _kinds(records, R.Arrive)} & {r.robot for r in gone}
    rows = {r["id"]: r for r in result.summary["robots"]}
    assert all(rows[r.robot]["withdrawn_s"] == 20.0 and rows[r.robot]["arrival_s"] is None
               for r in gone)
    assert result.summary["arrived"] == 250 and result.summary["robots_total"] == 300


@pytest.mark.parametrize("planner", ["astar", "congestion", "cameta"])
def test_a_larger_fleet_places_new_robots_with_goals_and_deadlines_of_their_own(
        planner: str) -> None:
    """300 robots, 350 from t = 20 s: robots 300-349 join where a slot is free (a join
    record, then their placement), get a reachable goal and the scenario's deadline counted
    from when they join, and arrive like the others."""
    scn = _with(CELL, ["tasks.agents=300", f"planner.kind={planner}"],
                [{"at_s": 20.0, "robots": 350}])
    result, records, report = run_checked(scn)
    joins = _kinds(records, R.Join)
    assert [r.robot for r in joins] == list(range(300, 350))
    for j in joins:
        i = records.index(j)
        placed = records[i + 1]
        assert isinstance(placed, R.Enter) and placed.prev == -1 and placed.robot == j.robot
        assert placed.cell == j.cell and placed.t == 20.0
    assert result.reason == "done" and report.arrived == 350 == report.robots
    rows = {r["id"]: r for r in result.summary["robots"]}
    assert all(rows[i]["joined_s"] == 20.0 and rows[i]["deadline_s"] == 620.0
               and rows[i]["arrival_s"] > 20.0 for i in range(300, 350))
    assert result.summary["robots_total"] == 350
    # a robot that joined costs from when it joined
    assert result.summary["sum_of_costs_s"] == pytest.approx(sum(
        r["arrival_s"] - r.get("joined_s", 0.0) for r in rows.values()))


def test_a_lifelong_fleet_shrinks_and_grows_and_its_tasks_go_on() -> None:
    """40 robots, 15 from t = 100 s, 50 from t = 200 s: a withdrawn robot's unfinished task
    goes to another robot; the 35 new robots take tasks; every invariant holds."""
    scn = _with(ROOT / "scenarios" / "lifelong.yaml", ["run.until_s=400"],
                [{"at_s": 100.0, "robots": 15}, {"at_s": 200.0, "robots": 50}])
    result, records, _ = run_checked(scn)
    gone = _kinds(records, R.Withdraw)
    joins = _kinds(records, R.Join)
    assert [r.robot for r in gone] == list(range(39, 14, -1))
    assert [r.robot for r in joins] == list(range(40, 75))
    # a task a withdrawn robot had not finished is dispatched again to another robot
    had = {}
    for r in records:
        if isinstance(r, R.Dispatch) and r.t <= 100.0:
            had[r.robot] = r.task
    undone = {had[g.robot] for g in gone if g.robot in had} - {
        a.task for a in _kinds(records, R.Arrive) if a.leg == "drop" and a.t <= 100.0}
    again = {r.task for r in _kinds(records, R.Dispatch) if r.t >= 100.0 and r.robot < 15}
    assert undone and undone <= again | {r.task for r in _kinds(records, R.Dispatch)
                                         if r.robot >= 40}
    assert any(r.robot >= 40 for r in _kinds(records, R.Arrive) if r.leg == "drop")
    assert result.summary["robots_total"] == 75 and result.summary["tasks_done"] > 0


def test_robots_parked_on_their_goals_are_not_taken_off(tmp_path: Path) -> None:
    """fleet.at_goal stay: the robots taken off are those not parked on their goals; the run
    is done when every robot left is on its goal."""
    scn = _with(CELL, ["tasks.agents=100", "fleet.at_goal=stay", "planner.kind=congestion"],
                [{"at_s": 40.0, "robots": 50}])
    result, records, _ = run_checked(scn)
    gone = {r.robot for r in _kinds(records, R.Withdraw)}
    parked: set[int] = set()  # on their goals at t = 40 s (arrived, not sent off since)
    for r in records:
        if r.t > 40.0 or isinstance(r, R.Withdraw):
            break
        if isinstance(r, R.Arrive):
            parked.add(r.robot)
        elif isinstance(r, (R.Reroute, R.Dispatch)):
            parked.discard(r.robot)
    assert len(gone) == 50 and not gone & parked and len(parked) > 0
    assert result.reason == "done"


def test_a_run_is_not_done_before_its_fleet_grows(tmp_path: Path) -> None:
    """Every robot has arrived by 20 s; the fleet grows at 60 s: the run goes on to it, and
    the new robots arrive too."""
    from helpers import instance

    scn = instance(tmp_path, ["............"], [((0, 0), (3, 0))],
                   changes=[{"at_s": 60.0, "robots": 3}])
    result, records, report = run_checked(scn)
    assert [r.t for r in _kinds(records, R.Join)] == [60.0, 60.0]
    assert result.reason == "done" and report.arrived == 3 and result.summary["end_s"] > 60


def test_a_fleet_smaller_than_the_robots_arrived_is_said() -> None:
    scn = _with(CELL, ["tasks.agents=50"], [{"at_s": 150.0, "robots": 0}])
    with pytest.raises(UserError, match=r"changes\[0\]\.robots: a fleet of 0 at t=150 s takes "
                                        r"50 robots off the floor, but only \d+ are still"):
        run_checked(scn)


def test_a_change_must_say_what_changes() -> None:
    from cameta_des.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"changes\[0\]: expected close \(cells\) or "
                                            r"robots \(a fleet size\), got neither"):
        _with(CELL, [], [{"at_s": 5.0}])


def test_a_branch_with_another_fleet_size(tmp_path: Path) -> None:
    """``run --from LOG --at T --robots N``: the logged run to T, then the fleet of N; the
    summary says so and compares the two."""
    log, summary = _logged(tmp_path, "run", str(CELL), "--set", "tasks.agents=250")
    out = tmp_path / "b.mcap"
    p = _cli("run", "--from", str(log), "--at", "30", "--robots", "300", "--headless",
             "--out", str(out))
    assert p.returncode == 0, p.stderr
    branched = json.loads(out.with_suffix(".json").read_text())
    assert branched["branch"]["changed"] == [
        "changes: [] -> [{'at_s': 30.0, 'close': [], 'robots': 300}]"]
    assert branched["robots_total"] == 300 and branched["arrived"] == 300
    assert branched["branch"]["branch"]["arrived"] > branched["branch"]["logged"]["arrived"]
    mine, theirs = _records(out), _records(log)
    before = sum(1 for line in theirs if float(line.split("t=", 1)[1].split(",", 1)[0]) < 30)
    assert mine[:before] == theirs[:before] and summary["robots_total"] == 250


def test_the_dashboard_counts_the_fleet_as_it_changes() -> None:
    from cameta_des.dashboard.state import DashState

    scn = _with(CELL, ["tasks.agents=100"], [{"at_s": 10.0, "robots": 80},
                                             {"at_s": 20.0, "robots": 120}])
    _, records, _ = run_checked(scn)
    state = DashState.from_start(records[0])  # type: ignore[arg-type]
    state.apply([r for r in records if r.t <= 15.0])
    assert sum(state.counts().values()) == 80 and state.robots == 100
    state.apply([r for r in records if 15.0 < r.t <= 20.0])
    assert sum(state.counts().values()) == 120 and state.robots == 140
    assert any(e.text == "taken off the floor" for e in state.events)
