"""Floor nodes closing during a run (the scenario's ``changes``, a branch's ``--close``): no
robot enters a node once it has closed, the routes through it go round, every robot still
arrives; closures that cannot be are refused before the run, or said when they cut a robot
off. Every run through the checker."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from helpers import ROOT, instance, run_checked
from test_branch import _cli, _logged, _records

from cameta_des import records as R
from cameta_des.branch import Branch
from cameta_des.checker import RunInvalid, validate_run
from cameta_des.errors import KeyedTaskError, UserError
from cameta_des.logreader import LogReader
from cameta_des.runner import prepare
from cameta_des.scenario import load_scenario, scenario_from_dict

# two ways from left to right: the bottom row (short) and round the top (4 moves longer)
LOOP = ["@@@@@@@@@@@@",
        "@..........@",
        "@.@@@@@@@@.@",
        "............",
        "@@@@@@@@@@@@"]
EAST = [((0, 3), (11, 3)), ((1, 3), (10, 3)), ((2, 3), (9, 3))]


def _entered_after(records: list[R.Record], node: int, t: float) -> list[R.Enter]:
    return [r for r in records if isinstance(r, R.Enter) and r.node == node and r.t >= t]


@pytest.mark.parametrize("planner", ["astar", "congestion", "cameta", "oracle"])
def test_a_closed_node_is_never_entered_and_the_routes_go_round(tmp_path: Path,
                                                                planner: str) -> None:
    """The bottom row closes at (6, 3) one second in: every robot goes round the top, none
    enters the node after it closed, and all arrive (4 moves later each)."""
    open_run = run_checked(instance(tmp_path, LOOP, EAST, planner={"kind": planner}))
    scn = instance(tmp_path, LOOP, EAST, planner={"kind": planner},
                   changes=[{"at_s": 1.0, "close": [[6, 3]]}])
    result, records, report = run_checked(scn)
    node = int(prepare(scn).tiles.cell_node[prepare(scn).grid.index_of((6, 3))])
    assert result.reason == "done" and report.arrived == 3
    [closure] = [r for r in records if isinstance(r, R.Closure)]
    assert (closure.t, closure.nodes, closure.cells) == (1.0, (node,), ((6, 3),))
    assert _entered_after(records, node, 1.0) == []
    rerouted = {r.robot for r in records if isinstance(r, R.Reroute) and r.reason == "closed"}
    assert rerouted == {0, 1, 2}
    before = {r["id"]: r["arrival_s"] for r in open_run[0].summary["robots"]}
    after = {r["id"]: r["arrival_s"] for r in result.summary["robots"]}
    assert all(after[i] >= before[i] + 4 for i in before)
    assert result.summary["closures"] == [{"t_s": 1.0, "nodes": [node], "cells": [[6, 3]]}]


def test_the_oracle_predicts_with_a_robot_inside_a_node_that_closes(tmp_path: Path) -> None:
    """Robot 2 stands in (6, 3) when it closes: the oracle's forward copies place every robot
    first, then close the node (the robot inside leaves it), and every robot arrives."""
    scn = instance(tmp_path, LOOP, EAST, planner={"kind": "oracle"},
                   changes=[{"at_s": 3.5, "close": [[6, 3]]}])
    result, records, report = run_checked(scn)
    node = int(prepare(scn).tiles.cell_node[prepare(scn).grid.index_of((6, 3))])
    inside = [r.robot for r in records if isinstance(r, R.Enter) and r.node == node
              and r.t <= 3.5]
    assert inside and result.reason == "done" and report.arrived == 3
    assert any(isinstance(r, R.Decision) and r.t == 3.5 for r in records)


@pytest.mark.parametrize(("tile_size", "robots", "lookahead"),
                         [(1, 300, 1), (1, 300, 3), (4, 400, 3)])
def test_closures_on_a_dense_real_floor_keep_every_invariant(tile_size: int, robots: int,
                                                             lookahead: int) -> None:
    """The MovingAI warehouse, dense, forced waits: the floor nodes that most routes cross
    (no goal in them) close 15 s in; robots waiting for them, moving towards them or
    inside them when they close all find their way, none enters one afterwards, all
    arrive (the checker holds every move). Holding nodes ahead (``fleet.lookahead``),
    robots go round when they reach a closed node, later."""
    base = load_scenario(ROOT / "scenarios" / "movingai-warehouse-cell.yaml", [
        f"tiles.size={tile_size}", f"tasks.agents={robots}", "noise.forced_wait_prob=0.01",
        "tiles.capacity=" + ("1" if tile_size == 1 else "{cells_per_robot: 1}"),
        f"fleet.lookahead={lookahead}"])
    prep = prepare(base)
    goals = {int(prep.tiles.cell_node[g]) for g in prep.goals or ()}
    crossed = Counter(v for route in prep.routes for v in route.nodes[1:-1])
    busiest: list[int] = []  # closing them cuts no part of the floor off the rest
    for v, _ in crossed.most_common():
        if v not in goals and _parts(prep.tiles, {*busiest, v}) == _parts(prep.tiles, set()):
            busiest.append(v)
        if len(busiest) == 6:
            break
    cells = [list(prep.grid.cell_of(prep.tiles.cells_of[v][0])) for v in busiest]
    data = base.to_data()
    data["changes"] = [{"at_s": 15.0, "close": cells}]
    scn = scenario_from_dict(data, source=ROOT / "scenarios" / "x.yaml")
    result, records, report = run_checked(scn)
    assert result.reason == "done" and report.arrived == robots
    for v in busiest:
        assert all(r.robot in _holding_at(records, v, 15.0) for r in
                   _entered_after(records, v, 15.0))
    rounds = [r.t for r in records if isinstance(r, R.Reroute) and r.reason == "closed"]
    assert len(rounds) > 10 and (lookahead == 1 or max(rounds) > 15.0)


def _parts(tiles: Any, closed: set[int]) -> int:
    """The floor's connected parts with the nodes ``closed`` taken out."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    edges = [(a, b) for a, b in tiles.edges.tolist() if a not in closed and b not in closed]
    a, b = zip(*edges, strict=True)
    graph = csr_matrix(([1] * len(a), (a, b)), shape=(tiles.n_nodes, tiles.n_nodes))
    return int(connected_components(graph, directed=False)[0]) - len(closed)


def _holding_at(records: list[R.Record], node: int, t: float) -> set[int]:
    """The robots holding ``node`` at ``t`` (the ones that may still go through it)."""
    held: set[int] = set()
    for r in records:
        if r.t > t:
            break
        if isinstance(r, (R.Enter, R.Reserve)) and r.node == node:
            held.add(r.robot)
        elif isinstance(r, R.Leave) and r.node == node:
            held.discard(r.robot)
    return held


def test_the_checker_catches_a_robot_entering_a_closed_node(tmp_path: Path) -> None:
    _, records, _ = run_checked(instance(tmp_path, LOOP, EAST))
    enter = next(r for r in records if isinstance(r, R.Enter) and r.prev >= 0 and r.t > 2)
    at = records.index(enter)
    forged = [*records[:at], R.Closure(enter.t, (enter.node,), ((0, 0),)), *records[at:]]
    prep = prepare(instance(tmp_path, LOOP, EAST))
    with pytest.raises(RunInvalid, match=rf"robot {enter.robot} takes node {enter.node}, "
                                         "closed"):
        validate_run(forged, prep.grid, prep.tiles)


def test_a_closure_that_cuts_a_robot_off_is_said(tmp_path: Path) -> None:
    rows = ["............"]  # one row: no way round
    scn = instance(tmp_path, rows, [((0, 0), (11, 0))],
                   changes=[{"at_s": 2.0, "close": [[6, 0]]}])
    with pytest.raises(UserError, match=r"changes\[0\].close: closing \[\[6, 0\]\] at t=2 s "
                                        r"cuts robot 0 \(at \[\d+, 0\]\) off its goal \[11, 0\]"):
        run_checked(scn)


@pytest.mark.parametrize(("change", "message"), [
    ({"at_s": 1, "close": [[10, 3]]},
     r"changes\[0\].close\[0\]: \[10, 3\] is in the floor node of robot 1's goal"),
    ({"at_s": 1, "close": [[3, 3], [0, 0]]},
     r"changes\[0\].close\[1\]: expected a free cell, got \[0, 0\], an obstacle"),
    ({"at_s": 1, "close": [[99, 3]]},
     r"changes\[0\].close\[0\]: expected a cell of the 12x5 map"),
])
def test_closures_that_cannot_be_are_refused_before_the_run(tmp_path: Path,
                                                            change: dict[str, Any],
                                                            message: str) -> None:
    with pytest.raises(KeyedTaskError, match=message):
        prepare(instance(tmp_path, LOOP, EAST, changes=[change]))


def test_changes_out_of_time_order_are_refused(tmp_path: Path) -> None:
    from cameta_des.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"changes\[1\]\.at_s: expected a time not "
                                            r"before changes\[0\]'s \(5 s\), got 1"):
        instance(tmp_path, LOOP, EAST, changes=[{"at_s": 5, "close": [[3, 3]]},
                                                {"at_s": 1, "close": [[4, 3]]}])


def test_a_lifelong_run_closes_nodes_off_its_stations() -> None:
    """A lifelong run with named stations: an aisle node closes, the tasks go on round it."""
    base = load_scenario(ROOT / "scenarios" / "lifelong.yaml", ["fleet.robots=20",
                                                                  "run.until_s=200"])
    prep = prepare(base)
    stations = {int(prep.tiles.cell_node[s]) for s in prep.stations}
    node = next(v for v in range(prep.tiles.n_nodes) if v not in stations
                and len(prep.tiles.neighbours[v]) >= 4)
    cell = list(prep.grid.cell_of(prep.tiles.cells_of[node][0]))
    data = base.to_data()
    data["changes"] = [{"at_s": 20.0, "close": [cell]}]
    result, records, _ = run_checked(scenario_from_dict(data, source=ROOT / "scenarios" /
                                                        "x.yaml"))
    assert result.summary["tasks_done"] > 0 and _entered_after(records, node, 20.0) == []


def test_a_branch_closes_a_node_at_its_instant(tmp_path: Path) -> None:
    """``run --from LOG --at T --close X,Y``: the logged run to T, record for record; from
    T no robot enters the node; the summary says what changed and compares the two."""
    log, summary = _logged(tmp_path, "run", "--map", str(ROOT / "scenarios" / "maps" /
                                                       "warehouse-10-20-10-2-1.map"),
                           "--robots", "200")
    prep = prepare(Branch(log, 20.0, []).original)
    goals = {int(prep.tiles.cell_node[g]) for g in prep.goals or ()}
    crossed = Counter(v for route in prep.routes for v in route.nodes[1:-1])
    node = next(v for v, _ in crossed.most_common() if v not in goals)
    x, y = prep.grid.cell_of(prep.tiles.cells_of[node][0])
    p = _cli("run", "--from", str(log), "--at", "20", "--close", "9999,0", "--no-log")
    assert p.returncode == 2 and p.stderr.startswith(
        "cameta-des: --close 9999,0: expected a cell of the "), p.stderr
    out = tmp_path / "b.mcap"
    p = _cli("run", "--from", str(log), "--at", "20", "--close", f"{x},{y}", "--headless",
             "--out", str(out))
    assert p.returncode == 0, p.stderr
    branched = json.loads(out.with_suffix(".json").read_text())
    [change] = branched["branch"]["changed"]
    assert change.startswith(f"changes: [] -> [{{'at_s': 20.0, 'close': [[{x}, {y}]]}}]")
    assert branched["closures"] == [{"t_s": 20.0, "nodes": [node], "cells": [[x, y]]}]
    mine, theirs = _records(out), _records(log)
    t_of = [float(line.split("t=", 1)[1].split(",", 1)[0]) for line in theirs]
    before = sum(1 for t in t_of if t < 20.0)
    assert mine[:before] == theirs[:before] and mine != theirs
    assert branched["arrived"] == summary["arrived"] == 200
    with LogReader(out) as reader:
        records = list(reader.singles())
    assert all(r.robot in _holding_at(records, node, 20.0)
               for r in _entered_after(records, node, 20.0))


def test_a_branch_refuses_a_close_flag_that_is_no_cell(tmp_path: Path) -> None:
    p = _cli("run", "--from", "x.mcap", "--at", "3", "--close", "7;10", "--headless")
    assert p.returncode == 2 and "--close: expected a cell X,Y" in p.stderr
    p = _cli("run", "scenarios/demo.yaml", "--close", "7,10", "--headless")
    assert p.returncode == 2 and "a scenario closes them with its changes key" in p.stderr



def test_the_dashboard_draws_a_closed_node_as_a_wall_and_marks_it(tmp_path: Path) -> None:
    """The dashboard's fold: from the closure on, the node is painted as a wall, the event
    log says it and the timeline has a closure mark (``n`` jumps to it)."""
    from cameta_des.dashboard.mapview import WALL, MapPainter, View
    from cameta_des.dashboard.marks import Marks
    from cameta_des.dashboard.source import Scene
    from cameta_des.dashboard.state import DashState

    scn = instance(tmp_path, LOOP, EAST, changes=[{"at_s": 1.0, "close": [[6, 3]]}])
    _, records, _ = run_checked(scn)
    prep = prepare(scn)
    painter = MapPainter(Scene("hand", "test", prep.grid, prep.tiles, 3, False, None))
    view = View(zoom=1.0)
    state = DashState.from_start(records[0])  # type: ignore[arg-type]
    before = [r for r in records if r.t < 1.0]
    state.apply(before)
    assert painter.raster(state, view, 12, 3)[3, 6] != WALL
    state.apply(records[len(before):])
    assert painter.raster(state, view, 12, 3)[3, 6] == WALL
    assert any(e.text == "closed: [6, 3]" for e in state.events)
    mark = Marks(records).after(0.0, 1, lambda m: m.kind == "closure")
    assert mark is not None and mark.t == 1.0
