"""The local planner's traffic rules and deadlock resolution, each on a hand-made map.

Every run goes through the run checker (capacity, adjacency, hold-before-leave, accounting).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import MAP_DIR, instance, run_checked

from cameta_des import records as R
from cameta_des.corridors import Corridors
from cameta_des.engine import jointplan
from cameta_des.runner import prepare
from cameta_des.scenario import scenario_from_dict

pytestmark = pytest.mark.pure_python  # (also run with nothing compiled)

# a one-wide corridor (row 1, x 3..7) between two 3 x 3 rooms
ROOMS = ["...@@@@@...", "...........", "...@@@@@..."]


def _in_corridor(records: list[R.Record]) -> dict[int, list[tuple[float, float]]]:
    """Per robot, the spans of time it spent in the corridor of ROOMS."""
    spans: dict[int, list[tuple[float, float]]] = {}
    inside: dict[int, float] = {}
    for r in records:
        if isinstance(r, R.Enter) and r.prev >= 0:
            now_in = 3 <= r.cell[0] <= 7 and r.cell[1] == 1
            if now_in and r.robot not in inside:
                inside[r.robot] = r.t
            elif not now_in and r.robot in inside:
                spans.setdefault(r.robot, []).append((inside.pop(r.robot), r.t))
    return spans


def test_corridors_are_chains_of_one_robot_nodes_with_their_gates(tmp_path: Path) -> None:
    prep = prepare(instance(tmp_path, ROOMS, [((0, 1), (10, 1))]))
    corr = Corridors(prep.tiles.neighbours, prep.tiles.capacity)
    node = prep.tiles.cell_node
    cells = [prep.grid.index_of((x, 1)) for x in range(3, 8)]
    (c,) = {corr.of[int(node[i])] for i in cells}
    assert c >= 0 and corr.chains[c] in ([int(node[i]) for i in cells],
                                         [int(node[i]) for i in cells[::-1]])
    mouths = {int(node[prep.grid.index_of((2, 1))]), int(node[prep.grid.index_of((8, 1))])}
    assert set(corr.sides[c][0] | corr.sides[c][1]) == mouths
    assert corr.of[int(node[prep.grid.index_of((0, 0))])] == -1  # the rooms are no corridor


def test_a_robot_does_not_enter_a_corridor_a_robot_is_coming_through(tmp_path: Path) -> None:
    # robot 0 goes right through the corridor; robot 1 reaches the far mouth while robot 0 is
    # inside: it waits (stepping aside in its room) instead of meeting robot 0 head-on
    result, records, _ = run_checked(instance(tmp_path, ROOMS, [((0, 1), (10, 1)),
                                                                ((10, 0), (0, 2))]))
    assert result.summary["arrived"] == 2
    spans = _in_corridor(records)
    (a,), (b,) = spans[0], spans[1]
    assert a[1] <= b[0]  # robot 1 entered the corridor after robot 0 had left it
    # nobody reversed inside the corridor: each went straight through
    assert b[1] - b[0] == a[1] - a[0] == 5.0


def test_a_gate_keeps_a_slot_for_robots_coming_out_of_a_corridor(tmp_path: Path) -> None:
    # rooms of 9 cells admitting 3 robots each on both sides of a one-robot passage; three
    # robots go each way: the room before the passage never fills with robots waiting to go
    # in, so the robot coming out always finds a slot (without the rule: two deadlocks)
    rows = ["......@@@......", "...............", "......@@@......"]
    pairs = [((0, 0), (14, 0)), ((1, 1), (13, 1)), ((0, 2), (14, 2)),
             ((14, 0), (0, 0)), ((13, 1), (1, 1)), ((14, 2), (0, 2))]
    result, records, _ = run_checked(instance(
        tmp_path, rows, pairs, tiles={"size": 3, "capacity": {"cells_per_robot": 3}}))
    s = result.summary
    assert s["arrived"] == 6 and s["deadlocks"] == 0
    assert not [r for r in records if isinstance(r, R.Deadlock)]


def test_three_robots_in_a_corridor_with_one_pocket_all_arrive(tmp_path: Path) -> None:
    # the lone robot must wait in the pocket while the two others pass (optimum: 31 s)
    rows = ["@@@.@@@", ".......", "@@@@@@@"]
    pairs = [((0, 1), (6, 1)), ((6, 1), (0, 1)), ((1, 1), (5, 1))]
    result, records, _ = run_checked(instance(tmp_path, rows, pairs))
    s = result.summary
    assert s["end_reason"] == "done" and s["arrived"] == 3
    assert s["sum_of_costs_s"] <= 40.0
    assert "plan" in {r.action for r in records if isinstance(r, R.Deadlock)}


def test_a_robot_parked_in_a_dead_end_gets_out_past_one_going_in(tmp_path: Path) -> None:
    # robot 0 stands in a dead-end corridor and leaves by a one-cell pocket, where robot 1
    # starts; robot 1 is going to the dead end's far end
    rows = ["@@@@@@", "......", "@@@@.@"]
    result, _, _ = run_checked(instance(tmp_path, rows, [((1, 1), (4, 2)), ((4, 2), (0, 1))]))
    assert result.summary["end_reason"] == "done" and result.summary["arrived"] == 2


def test_joint_plan_moves_one_robot_at_a_time_into_free_room() -> None:
    # a path graph 0-1-2-3 with a pocket 4 off node 1; robots at 0 and 2 swap ends
    neighbours = [(1,), (0, 2, 4), (1, 3), (2,), (1,)]
    room = {v: 1 for v in range(5)}
    moves = jointplan.solve([0, 2], [2, 0], range(5), room, neighbours)
    assert moves is not None
    where = [0, 2]
    for robot, node in moves:  # every move is into a free adjacent node
        assert node in neighbours[where[robot]] and node not in where
        where[robot] = node
    assert where == [2, 0] and len(moves) == 6  # 2 into the pocket, 0 across, 2 home
    # no room at all: no plan
    assert jointplan.solve([0, 2], [2, 0], range(4), {v: 1 for v in range(4)},
                           neighbours) is None


def test_robots_going_both_ways_keep_off_a_narrow_spot(tmp_path: Path) -> None:
    # tiles of 2: the top row's tile at x 4-5 keeps two cells (a narrow spot among nodes
    # admitting four); both robots go round below it, though straight along the top is
    # shorter, and meet no deadlock there
    rows = ["........", "....@@..", "........", "........"]
    result, records, _ = run_checked(instance(
        tmp_path, rows, [((0, 0), (7, 0)), ((7, 0), (0, 0))],
        tiles={"size": 2, "capacity": {"cells_per_robot": 1}}))
    assert result.summary["arrived"] == 2
    entered = {r.cell for r in records if isinstance(r, R.Enter)}
    assert not entered & {(4, 0), (5, 0)}
    assert {(3, 2), (4, 2)} <= entered


def test_a_jam_too_large_for_the_local_planner_is_planned_jointly(tmp_path: Path) -> None:
    # 800 robots at cell level on a MovingAI warehouse: its aisles jam in two-way traffic
    # beyond what deadlock searches reach; when the fleet has made no progress for a tenth of
    # run.stall_s, every robot on the floor is planned at once, and all arrive (with the
    # local planner alone: a livelock, about half of them arrived)
    scenario = scenario_from_dict({
        "name": "jam", "seed": 1, "map": {"file": str(MAP_DIR / "warehouse-10-20-10-2-1.map")},
        "fleet": {"robots": 800}, "run": {"stall_s": 100}})
    result, records, _ = run_checked(scenario)
    assert result.summary["end_reason"] == "done" and result.summary["arrived"] == 800
    arrived = 0
    plans: dict[float, list[int]] = {}  # t -> [robots rerouted, robots on the floor]
    for r in records:
        if isinstance(r, R.Arrive):
            arrived += 1
        elif isinstance(r, R.Reroute) and r.reason == "jam":
            assert r.t % 10.0 == 0.0  # at a look every tenth of stall_s
            plans.setdefault(r.t, [0, 800 - arrived])[0] += 1
    # the fleet, not a few robots
    assert plans and all(2 * sent >= on_floor for sent, on_floor in plans.values())
