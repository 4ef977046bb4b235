"""MAPF at cell level: joint plans executed as planned (at noise 0 exactly, under noise in the
plan's order through every cell), honest counters (no 0 s waits, planned rotations are no
deadlocks), and LaCAM, complete where PIBT stalls. Every run goes through the run checker."""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from helpers import MAP_DIR, instance, run_checked

from cameta_des import records as R
from cameta_des.engine.lacam import _Lacam, lacam
from cameta_des.engine.refine import refine
from cameta_des.engine.scatter import MARGIN, scatter
from cameta_des.errors import ScenarioError, TaskError, UserError
from cameta_des.planner.mapf import check_plan, entries, pibt, trim
from cameta_des.runner import prepare
from cameta_des.scenario import Scenario, scenario_from_dict


def _movingai(name: str, agents: int, kind: str, noise: float = 0.0,
              **fleet: str) -> Scenario:
    return scenario_from_dict({
        "name": name, "seed": 0, "map": {"file": str(MAP_DIR / f"{name}.map")},
        "tiles": {"size": 1, "capacity": 1}, "noise": {"forced_wait_prob": noise},
        "tasks": {"scen": str(MAP_DIR / f"{name}-random-1.scen"), "agents": agents},
        "planner": {"kind": kind}, "fleet": fleet})


@pytest.mark.parametrize("kind", ["pibt", "lacam"])
def test_a_joint_plan_runs_exactly_as_planned_at_noise_0(kind: str) -> None:
    """250 robots in a room map: the plan rotates whole rings of robots round a block at once
    (PIBT's: 22 robots in one); the run is the plan, with nothing counted as a conflict or
    deadlock."""
    result, records, report = run_checked(_movingai("room-32-32-4", 250, kind))
    s = result.summary
    assert report.arrived == 250 and s["arrived"] == 250
    assert s["plan_makespan_s"] is not None and s["plan_sum_of_costs_s"] is not None
    assert s["makespan_s"] == s["plan_makespan_s"]
    assert s["sum_of_costs_s"] == s["plan_sum_of_costs_s"]
    assert s["conflicts"] == 0 and s["deadlocks"] == 0
    assert not any(isinstance(r, (R.Reroute, R.Wait, R.Conflict)) for r in records)
    # a planned robot's naive ETA is its plan's arrival: its planned waits included
    assert all(r["naive_eta_s"] == pytest.approx(r["arrival_s"]) for r in s["robots"])
    rotations = [r for r in records if isinstance(r, R.Deadlock)]
    assert rotations and all(r.action == "planned" for r in rotations)
    if kind == "pibt":  # (LaCAM's refined plan rotates fewer at once)
        assert max(len(r.robots) for r in rotations) > 8  # past the local planner's own search


def test_under_noise_every_cell_is_entered_in_the_plans_order() -> None:
    scn = _movingai("room-32-32-4", 250, "pibt", noise=0.05)
    prep = prepare(scn)
    plan, done = pibt(prep.router, prep.starts, prep.goals, seed=scn.seed)
    assert done
    planned: dict[int, list[int]] = defaultdict(list)
    for rid, cell in entries([trim(p, g) for p, g in zip(plan, prep.goals, strict=True)]):
        planned[int(prep.tiles.cell_node[cell])].append(rid)
    result, records, report = run_checked(scn)
    assert report.arrived == 250 and result.summary["deadlocks"] == 0
    entered: dict[int, list[int]] = defaultdict(list)
    for r in records:
        if isinstance(r, R.Enter) and r.prev >= 0:
            entered[r.node].append(r.robot)
    assert entered == planned
    assert result.summary["makespan_s"] > result.summary["plan_makespan_s"]  # the noise's


def test_a_wait_of_no_time_is_no_wait_and_no_conflict(tmp_path: Path) -> None:
    """Robots in a line, each right behind the next, the last one first to ask: each asks for
    a cell at the instant it is left. With forced waits on, robots do wait for each other:
    every such wait is one conflict record and one wait record of some duration."""
    rows = ["........"]
    pairs = [((0, 0), (5, 0)), ((1, 0), (6, 0)), ((2, 0), (7, 0))]
    result, records, _ = run_checked(instance(tmp_path, rows, pairs))
    assert result.summary["conflicts"] == 0
    assert not any(isinstance(r, (R.Wait, R.Conflict)) for r in records)
    noisy = instance(tmp_path, rows, pairs, noise={"forced_wait_prob": 0.5})
    result, records, _ = run_checked(noisy)
    waits = [r for r in records if isinstance(r, R.Wait)]
    conflicts = [r for r in records if isinstance(r, R.Conflict)]
    assert waits and len(waits) == len(conflicts) == result.summary["conflicts"]
    assert all(w.duration_s > 0 for w in waits)
    assert sum(r["waits"] for r in result.summary["robots"]) == len(waits)


def test_lacam_finishes_where_one_shot_pibt_stalls(tmp_path: Path) -> None:
    rows = ["......", "@@.@@@"]  # a dead end below the corridor
    pairs = [((5, 0), (0, 0)), ((3, 0), (3, 0)), ((1, 0), (2, 1))]
    prep = prepare(instance(tmp_path, rows, pairs, planner={"kind": "lacam"}))
    _, done = pibt(prep.router, prep.starts, prep.goals, seed=0)
    assert not done
    plan = [trim(p, g) for p, g in zip(lacam(prep.router, prep.starts, prep.goals),
                                        prep.goals, strict=True)]
    assert check_plan(plan, prep.router, prep.starts, prep.goals) == []
    result, _, report = run_checked(instance(tmp_path, rows, pairs, planner={"kind": "lacam"}))
    assert report.arrived == 3 and result.summary["plan_fallback"] is None
    assert result.summary["sum_of_costs_s"] == sum(len(p) - 1 for p in plan)


def test_lacam_passes_robots_face_to_face_through_a_pocket(tmp_path: Path) -> None:
    rows = ["@@.@@", "....."]  # CBS's optimum here is 11 (see test_planner)
    prep = prepare(instance(tmp_path, rows, [((0, 1), (4, 1)), ((4, 1), (0, 1))]))
    plan = [trim(p, g) for p, g in zip(lacam(prep.router, prep.starts, prep.goals),
                                        prep.goals, strict=True)]
    assert check_plan(plan, prep.router, prep.starts, prep.goals) == []
    assert sum(len(p) - 1 for p in plan) >= 11


def test_lacam_says_when_an_instance_has_no_solution(tmp_path: Path) -> None:
    prep = prepare(instance(tmp_path, ["....."], [((0, 0), (4, 0)), ((4, 0), (0, 0))]))
    with pytest.raises(UserError, match="lacam: the instance has no solution"):
        lacam(prep.router, prep.starts, prep.goals)


def test_lacam_solves_a_movingai_warehouse_with_400_robots_within_15_percent() -> None:
    """The issue's target (lacam3's first solution: 15.5 % over the lower bound)."""
    prep = prepare(_movingai("warehouse-10-20-10-2-1", 400, "lacam"))
    plan = [trim(p, g) for p, g in zip(lacam(prep.router, prep.starts, prep.goals),
                                        prep.goals, strict=True)]
    assert check_plan(plan, prep.router, prep.starts, prep.goals) == []
    lower = sum(r.cost for r in prep.routes)
    assert lower <= sum(len(p) - 1 for p in plan) <= 1.15 * lower


def test_scattered_paths_spread_robots_over_parallel_aisles(tmp_path: Path) -> None:
    """Three robots go right and three left, along the middle row of a block with a one-cell
    aisle above and below, both as short: shortest paths alone send all six through one
    aisle, head on; scattered, the aisles carry one way each, with no path longer than the
    margin allows."""
    rows = ["...........", "...@@@@@...", "...@@@@@...", "...@@@@@...", "..........."]
    pairs = [((x, 2), (x + 8, 2)) for x in range(3)] + [((x + 8, 2), (x, 2)) for x in range(3)]
    prep = prepare(instance(tmp_path, rows, pairs))
    xy = prep.grid.free_cells()
    middle = {int(c) for c in np.flatnonzero(xy[:, 0] == 5)}

    def lanes(path: list[int]) -> set[int]:
        return {int(xy[c, 1]) for c in path if c in middle}

    shortest = [prep.router.path(s, g) for s, g in zip(prep.starts, prep.goals, strict=True)]
    assert len(set().union(*(lanes(p) for p in shortest if p is not None))) == 1
    solver = _Lacam(prep.router, prep.starts, prep.goals, 0)
    guide = scatter(solver.nbrs, solver.starts, solver.goals, solver.table, 0,
                    time.perf_counter() + 30)
    used = []
    for i, nxt in enumerate(guide):
        path = [prep.starts[i]]
        while path[-1] in nxt:
            path.append(nxt[path[-1]])
        assert path[-1] == prep.goals[i]
        assert len(path) - 1 <= solver.dist[i][prep.starts[i]] + MARGIN
        used.append(lanes(path))
    assert len(set().union(*used[:3])) == len(set().union(*used[3:])) == 1
    assert used[0] != used[3]


def test_refining_shortens_a_plan_and_keeps_it_valid(tmp_path: Path) -> None:
    """Robot 0 waits 5 steps at its start for nothing (robot 1 keeps to its own row): the
    refined plan sends it at once, the optimum (5 + 5 steps)."""
    rows = ["......", "......"]
    prep = prepare(instance(tmp_path, rows, [((0, 0), (5, 0)), ((5, 1), (0, 1))]))
    row0, row1 = prep.router.path(prep.starts[0], prep.goals[0]), \
        prep.router.path(prep.starts[1], prep.goals[1])
    assert row0 is not None and row1 is not None
    slow = [[row0[0]] * 5 + row0, row1]
    assert check_plan(slow, prep.router, prep.starts, prep.goals) == []
    solver = _Lacam(prep.router, prep.starts, prep.goals, 0)
    for in_c in (True, False):
        better = refine(slow, prep.goals, solver.nbrs, solver.table, time.perf_counter() + 30,
                        in_c=in_c)
        assert check_plan(better, prep.router, prep.starts, prep.goals) == []
        assert [len(p) - 1 for p in better] == [5, 5]


def test_the_scatter_in_c_and_in_python_gives_the_same_paths() -> None:
    from cameta_des.engine import scatter as scattering

    if scattering.scatter_in_c is None:
        pytest.fail("spacetime.c is not built: run `pip install -e .` again")
    prep = prepare(_movingai("warehouse-10-20-10-2-1", 150, "lacam"))
    solver = _Lacam(prep.router, prep.starts, prep.goals, 0)
    got = [scatter(solver.nbrs, solver.starts, solver.goals, solver.table, 3,
                   time.perf_counter() + 60, in_c=in_c) for in_c in (True, False)]
    assert got[0] == got[1]
    assert sum(map(len, got[0])) >= sum(solver.dist[i][s] for i, s in enumerate(solver.starts))


def test_the_refiners_search_in_c_and_in_python_give_the_same_plans() -> None:
    from cameta_des.engine import refine as refiner

    if refiner.earliest_in_c is None:
        pytest.fail("spacetime.c is not built: run `pip install -e .` again")
    prep = prepare(_movingai("room-32-32-4", 150, "pibt"))
    slow, done = pibt(prep.router, prep.starts, prep.goals, seed=0)
    assert done
    slow = [trim(p, g) for p, g in zip(slow, prep.goals, strict=True)]
    solver = _Lacam(prep.router, prep.starts, prep.goals, 0)
    got = [refine(slow, prep.goals, solver.nbrs, solver.table, time.perf_counter() + 60,
                  in_c=in_c) for in_c in (True, False)]
    assert got[0] == got[1] != slow
    assert check_plan(got[0], prep.router, prep.starts, prep.goals) == []


def test_robots_staying_on_their_goals_in_one_cell_aisles_all_get_there() -> None:
    """400 robots of warehouse-10-20-10-2-1 under astar with fleet.at_goal stay: parked
    robots fill aisles one cell wide, where a jam plan by PIBT pushes them off their goals for
    ever (a livelock, exit 3, 13 robots off their goals); the engine's jam plan is LaCAM's
    there, and every robot ends on its goal."""
    scn = _movingai("warehouse-10-20-10-2-1", 400, "astar", at_goal="stay")
    result, records, report = run_checked(scn)
    s = result.summary
    assert s["end_reason"] == "done" and s["at_goal"] == "stay"
    assert report.arrived == 400 and s["arrived"] == 400
    # an arrival is a move on to the goal: none again without one (a robot back on its goal
    # was sent there again from it, and its arrival counted twice)
    moved: set[int] = set()
    for r in records:
        if isinstance(r, R.Enter):
            moved.add(r.robot)
        elif isinstance(r, R.Arrive):
            assert r.robot in moved, f"robot {r.robot} arrives at t={r.t} without moving"
            moved.discard(r.robot)


def test_a_robot_that_stays_on_its_goal_steps_aside_and_comes_back(tmp_path: Path) -> None:
    """fleet.at_goal stay: robot 0 parks on its goal in a corridor, robot 1 must pass
    through it; robot 0 steps aside into the pocket and comes back. The run is done with
    both on their goals, and robot 0's arrival is its last one (MAPF's sum of costs)."""
    rows = ["@@.@@@", "......"]
    pairs = [((1, 1), (2, 1)), ((0, 1), (5, 1))]
    result, records, report = run_checked(instance(tmp_path, rows, pairs,
                                                   fleet={"at_goal": "stay"}))
    s = result.summary
    assert s["end_reason"] == "done" and s["at_goal"] == "stay" and report.arrived == 2
    arrivals = [r.t for r in records if isinstance(r, R.Arrive) and r.robot == 0
                and r.leg == "goal"]
    assert len(arrivals) == 2 and s["robots"][0]["arrival_s"] == arrivals[-1] > arrivals[0]
    assert s["sum_of_costs_s"] == arrivals[-1] + s["robots"][1]["arrival_s"]
    assert not any(isinstance(r, R.Leave) and r.robot == 0 and r.t == arrivals[-1]
                   for r in records)  # it holds its goal to the end
    # the same with robots leaving the floor: robot 1 drives through the goal cell
    (tmp_path / "leave").mkdir()
    result, records, _ = run_checked(instance(tmp_path / "leave", rows, pairs))
    assert result.summary["at_goal"] == "leave"
    assert sum(isinstance(r, R.Arrive) for r in records) == 2


def test_stay_on_a_movingai_map_with_100_robots_under_astar() -> None:
    result, _, report = run_checked(_movingai("room-32-32-4", 100, "astar", at_goal="stay"))
    assert result.summary["end_reason"] == "done" and report.arrived == 100


def test_mapf_planners_stay_on_their_goals() -> None:
    assert _movingai("room-32-32-4", 10, "lacam").at_goal == "stay"
    assert _movingai("room-32-32-4", 10, "astar").at_goal == "leave"
    with pytest.raises(ScenarioError, match=r"fleet\.at_goal: expected stay for planner\.kind"):
        _movingai("room-32-32-4", 10, "pibt", at_goal="leave")


def _optimum(nbrs: list[list[int]], starts: list[int], goals: list[int]) -> int:
    """The least sum of costs, by Dijkstra over joint states: every robot's cell and whether
    it has finished (it stays on its goal for good from then on; until then it pays one a
    step). Vertex and swap conflicts are not allowed."""
    import heapq
    import itertools

    n = len(starts)
    start = (tuple(starts), (False,) * n)
    best = {start: 0}
    heap = [(0, start)]
    while heap:
        cost, (cells, done) = heapq.heappop(heap)
        if all(done):
            return cost
        if cost > best[(cells, done)]:
            continue
        options = [[c] if done[i] else [*nbrs[c], c] for i, c in enumerate(cells)]
        for nxt in itertools.product(*options):
            if len(set(nxt)) < n or any(
                    nxt[i] == cells[j] and nxt[j] == cells[i] and i < j
                    for i in range(n) for j in range(n) if i != j):
                continue
            # robots on their goals may finish now: each choice is a state of its own
            can = [i for i in range(n) if not done[i] and nxt[i] == goals[i]]
            pay = sum(not d for d in done)
            for k in range(len(can) + 1):
                for finish in itertools.combinations(can, k):
                    state = (nxt, tuple(d or i in finish for i, d in enumerate(done)))
                    if cost + pay < best.get(state, cost + pay + 1):
                        best[state] = cost + pay
                        heapq.heappush(heap, (cost + pay, state))
    raise AssertionError("no solution")


def test_cbs_finds_the_optimum_of_small_instances_found_by_exhaustive_search(
        tmp_path: Path) -> None:
    import random

    from cameta_des.planner.mapf import cbs, neighbours

    rng = random.Random(7)
    checked = 0
    for k in range(12):
        rows = ["".join("@" if rng.random() < 0.2 else "." for _ in range(4)) for _ in range(3)]
        free = [(x, y) for y, row in enumerate(rows) for x, ch in enumerate(row) if ch == "."]
        if len(free) < 7:
            continue
        cells = rng.sample(free, 6)
        pairs = [(cells[i], cells[3 + i]) for i in range(3)]
        folder = tmp_path / str(k)
        folder.mkdir()
        try:
            prep = prepare(instance(folder, rows, pairs))
        except TaskError:  # a goal walled off from its start
            continue
        optimum = _optimum(neighbours(prep.router), list(prep.starts), list(prep.goals))
        plan = cbs(prep.router, prep.starts, prep.goals, time_limit_s=30)
        trimmed = [trim(p, g) for p, g in zip(plan, prep.goals, strict=True)]
        assert check_plan(trimmed, prep.router, prep.starts, prep.goals) == []
        assert sum(len(p) - 1 for p in trimmed) == optimum, (rows, pairs)
        checked += 1
    assert checked >= 6


def test_8_connected_robots_never_cross_on_the_diagonals_of_a_square(tmp_path: Path) -> None:
    """Two robots whose shortest moves are the two diagonals of one 2 x 2 square, at the same
    instant: one goes, the other waits until it is through (a conflict), and the run checker
    sees no crossing. The checker itself catches one: the same moves at once."""
    rows = ["....", "....", "...."]
    pairs = [((1, 0), (2, 1)), ((2, 0), (1, 1))]
    scn = instance(tmp_path, rows, pairs, map={"connectivity": 8})
    result, records, report = run_checked(scn)
    assert report.arrived == 2
    arrivals = sorted(r.t for r in records if isinstance(r, R.Arrive))
    assert arrivals[0] == pytest.approx(2 ** 0.5) and arrivals[1] == pytest.approx(2 * 2 ** 0.5)
    assert result.summary["conflicts"] == 1
    waits = [r for r in records if isinstance(r, R.Wait)]
    assert len(waits) == 1 and waits[0].duration_s == pytest.approx(2 ** 0.5)
    # both moves at t = 0, as an engine without the rule made them
    from cameta_des.checker import RunInvalid, validate_run

    prep = prepare(scn)
    node = {xy: int(prep.tiles.cell_node[prep.grid.index_of(xy)]) for xy in
            [(1, 0), (2, 1), (2, 0), (1, 1)]}
    crossing = [
        next(r for r in records if isinstance(r, R.RunStart)),
        R.Enter(0.0, 0, node[(1, 0)], -1, (1, 0)), R.Enter(0.0, 1, node[(2, 0)], -1, (2, 0)),
        R.Enter(0.0, 0, node[(2, 1)], node[(1, 0)], (2, 1)),
        R.Leave(0.0, 0, node[(1, 0)]),
        R.Enter(0.0, 1, node[(1, 1)], node[(2, 0)], (1, 1)),
        R.Leave(0.0, 1, node[(2, 0)]),
        R.RunEnd(1.5, "until", 2, 4)]
    with pytest.raises(RunInvalid, match="cross on the diagonals"):
        validate_run(crossing, prep.grid, prep.tiles)


def test_a_dense_8_connected_warehouse_runs_without_crossings() -> None:
    scn = scenario_from_dict({**_movingai("warehouse-10-20-10-2-1", 400, "astar").to_data(),
                              "map": {"file": str(MAP_DIR / "warehouse-10-20-10-2-1.map"),
                                      "connectivity": 8}})
    result, _, report = run_checked(scn)
    assert report.arrived == 400 and result.summary["end_reason"] == "done"


@pytest.mark.parametrize("kind", ["lacam", "pibt", "cbs"])
def test_robots_staying_on_one_goal_are_refused_before_the_run(tmp_path: Path,
                                                                  kind: str) -> None:
    """Parked on its goal, a robot keeps every other off it: two robots given one goal can
    never be all on their goals (the planners searched until their time ran out, or the run
    until its watchdog); refused at once, naming the robots and the cell."""
    from cameta_des.errors import KeyedTaskError
    from cameta_des.runner import prepare

    scn = instance(tmp_path, ["....", "....", "...."], [((0, 0), (2, 2)), ((3, 0), (2, 2))],
                   planner={"kind": kind})
    with pytest.raises(KeyedTaskError, match=r"robots 0 and 1 share the goal \[2, 2\]"):
        prepare(scn)
    leave = instance(tmp_path, ["....", "....", "...."], [((0, 0), (2, 2)), ((3, 0), (2, 2))],
                     fleet={"at_goal": "leave"})
    assert len(prepare(leave).routes) == 2  # leaving the floor there, both may


def test_a_joint_plan_is_solved_as_the_world_is_built_and_counts_in_the_run(
        tmp_path: Path) -> None:
    """The plan is made before any output is opened (a world built ahead of the run, as the
    command line builds it); its time still counts in the run's wall and CPU seconds and in
    the first decision's latency, and its records come at the first dispatch."""
    from cameta_des.runner import build_world, simulate
    from cameta_des.sinks import ListSink

    scn = _movingai("room-32-32-4", 250, "lacam")
    prep = prepare(scn)
    world = build_world(scn, prep)
    planned_wall = world.planner.planned_s
    assert planned_wall > 0  # (solved already)
    sink = ListSink()
    s = simulate(scn, [sink], prepared=prep, world=world).summary
    assert s["wall_s"] >= planned_wall
    assert s["dispatch_ms"]["max"] >= 1000 * planned_wall
    [plan] = [r for r in sink.records if isinstance(r, R.JointPlan)]
    first = next(r for r in sink.records if isinstance(r, R.Decision))
    assert plan.t == first.t == 0.0
    assert sink.records.index(plan) < sink.records.index(first)
