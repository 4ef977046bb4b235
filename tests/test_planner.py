"""The planner agent: the cost and validity rules by hand, candidate routes, the agent's choice
on a map where the right one is known, and whole runs with each planner, checked."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import get_args

import numpy as np
import pytest
from helpers import MAP_DIR, ROOT, instance, run_checked

import cameta_des
from cameta_des import records as R
from cameta_des.checker import validate_run
from cameta_des.engine import World
from cameta_des.eta.predict import Prediction
from cameta_des.planner.agent import CametaPlanner, occupancy
from cameta_des.planner.candidates import candidate_routes
from cameta_des.planner.oracle import forward_arrivals
from cameta_des.planner.selection import COSTS, Rule, choose
from cameta_des.planner.statedb import StateDB
from cameta_des.route import Leg
from cameta_des.runner import prepare, twin_factory
from cameta_des.scenario import PlannerConfig, load_scenario
from cameta_des.sinks import ListSink, Stream
from cameta_des.summary import WALL_CLOCK, to_json
from cameta_des.types import ARRIVED


def test_cost_validity_and_choice_by_hand() -> None:
    tc = np.array([10.0, 20.0])
    eta = np.array([[9.0, 25.0],  # robot 1 five seconds late
                    [12.0, 18.0],  # robot 0 two seconds late
                    [10.0, 19.0],  # valid: (20 - 0)^2 + (20 - 1)^2 = 761
                    [5.0, 15.0]])  # valid: 15^2 + 15^2 = 450, the cheapest
    c = choose(eta, tc)
    assert c.valid == (False, False, True, True)
    assert c.cost[2] == pytest.approx(761.0) and c.cost[3] == pytest.approx(450.0)
    assert c.index == 3 and c.late == (1, 1, 0, 0)
    assert c.lateness_s == pytest.approx((5.0, 2.0, 0.0, 0.0))
    # nobody valid: the least total lateness wins, though its cost is higher
    c = choose(eta[:2], tc)
    assert c.index == 1 and not any(c.valid)
    # within a lateness tolerance, the cost decides: 2.0 vs 2.01 s late, costs 884 vs 882.4
    near = np.array([[12.0, 20.0], [11.0, 21.01]])
    assert choose(near, tc).index == 0  # exact: 0.01 s less lateness wins
    assert choose(near, tc, Rule(0.5)).index == 1  # as late, within 0.5 s: cheaper
    assert choose(eta[:2], tc, Rule(0.5)).index == 1  # 2 s against 5 s: still lateness
    # no deadlines at all: TC = 0 for everyone, the cost is the sum of squared arrivals
    c = choose(np.array([[3.0, 4.0], [1.0, 5.0]]), np.array([math.inf, math.inf]))
    assert c.cost == pytest.approx((25.0, 26.0)) and c.index == 0 and all(c.valid)
    # a robot without a deadline takes the loosest one and is never late
    c = choose(np.array([[50.0, 5.0]]), np.array([math.inf, 10.0]))
    assert c.valid == (True,) and c.cost[0] == pytest.approx((10 - 10 + 50) ** 2 + 25)


def test_sum_cost_weighs_every_second_alike() -> None:
    # one deadline for all, none tight: the squared cost saves the long trip a second at the
    # price of three on the short ones (16^2 + 2 * 3.5^2 = 280.5 < 17^2 + 2 * 2^2 = 297); the
    # summed arrivals keep the short trips (21 against 23)
    tc = np.array([100.0, 100.0, 100.0])
    eta = np.array([[17.0, 2.0, 2.0], [16.0, 3.5, 3.5]])
    assert choose(eta, tc).index == 1
    c = choose(eta, tc, Rule(cost="sum"))
    assert c.index == 0 and c.cost == pytest.approx((21.0, 23.0))
    # the deadlines still decide validity: the cheaper sum is late, so the other wins
    c = choose(eta, np.array([16.5, 100.0, 100.0]), Rule(cost="sum"))
    assert c.valid == (False, True) and c.index == 1
    # the default route wins within the tolerance of the cheapest sum (2 s), not beyond it;
    # the paper's cost has no default route
    assert choose(eta, tc, Rule(cost="sum", sum_tolerance_s=2.5), prefer=1).index == 1
    assert choose(eta, tc, Rule(cost="sum", sum_tolerance_s=1.5), prefer=1).index == 0
    assert choose(eta, np.array([16.5, 100.0, 100.0]), Rule(cost="sum", sum_tolerance_s=2.5),
                  prefer=0).index == 1
    assert choose(eta, tc, Rule(sum_tolerance_s=1e9), prefer=0).index == 1
    # with nobody valid, the least lateness (2 s against 2.3 s), or within the tolerance the
    # smaller sum (15.3 against 17)
    late, tc = np.array([[12.0, 5.0], [12.3, 3.0]]), np.array([10.0, math.inf])
    assert choose(late, tc, Rule(0.0, "sum")).index == 0
    assert choose(late, tc, Rule(0.5, "sum")).index == 1
    # the makespan weight: candidate 1 costs 2 s more in sum but ends the fleet 1 s sooner
    # (16 against 17); at weight w its cost is 23 + 16 w against 21 + 17 w
    tc = np.array([100.0, 100.0, 100.0])
    assert choose(eta, tc, Rule(cost="sum", makespan_weight=1.5)).index == 0  # 46.5 < 47
    c = choose(eta, tc, Rule(cost="sum", makespan_weight=2.5))
    assert c.index == 1 and c.cost == pytest.approx((63.5, 63.0))
    # the scenario's choices are the selection's, and nonsense is refused
    assert get_args(PlannerConfig.model_fields["cost"].annotation) == COSTS
    with pytest.raises(ValueError, match="makespan_weight"):
        Rule(makespan_weight=1.0)  # (the paper's cost is squared seconds: no such weight)
    with pytest.raises(ValueError, match="cost"):
        Rule(cost="Sum")
    with pytest.raises(ValueError, match="prefer"):
        choose(eta, tc, Rule(cost="sum"), prefer=2)


def test_candidates_are_distinct_legal_and_shortest_first(tmp_path: Path) -> None:
    rows = ["..........", "..@@@@@@..", "..........", "..@@@@@@..", ".........."]
    scn = instance(tmp_path, rows, [((0, 2), (9, 2))], tiles={"size": 2, "capacity": 4})
    prep = prepare(scn)
    grid, router, tiles = prep.grid, prep.router, prep.tiles
    start, goal = grid.index_of((0, 2)), grid.index_of((9, 2))
    routes = candidate_routes(router, tiles, start, goal, 4)
    assert 3 <= len(routes) <= 4
    assert len({r.nodes for r in routes}) == len(routes)  # distinct floor-node sequences
    # diverse: between them they use all three corridors (rows 0, 2 and 4 at x = 5)
    rows_used = {grid.cell_of(c)[1] for r in routes for c in r.cells if grid.cell_of(c)[0] == 5}
    assert rows_used == {0, 2, 4}
    assert routes[0].cost == pytest.approx(9.0)  # the shortest first
    assert all(r.cost >= routes[0].cost for r in routes)
    for r in routes:
        assert r.cells[0] == start and r.cells[-1] == goal
        xy = [grid.cell_of(c) for c in r.cells]
        assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in itertools.pairwise(xy))


class CrowdPredictor:
    """A stand-in ETA model that knows one thing: every other robot whose remaining route
    shares a floor node with the candidate delays it (and is delayed) by 10 s."""

    def __init__(self) -> None:
        self.commits: list[int] = []

    def predict(self, routes: Sequence[Leg], priorities: Sequence[float],
                candidates: Sequence[Leg], priority: object, start_s: object = None,
                start: float = 0.0, fleet: int = 0, ids: object = None,
                robot_id: int = -1) -> Prediction:
        naive_others = np.array([sum(r.node_cost) for r in routes])
        arrival, naive = [], []
        for c in candidates:
            mine = set(c.nodes)
            shared = np.array([bool(mine & set(r.nodes)) for r in routes], dtype=bool)
            others = naive_others + 10.0 * shared
            arrival.append(np.append(others, sum(c.node_cost) + 10.0 * shared.sum()))
            naive.append(np.append(naive_others, sum(c.node_cost)))
        return Prediction(np.array(arrival), np.array(naive), (0,) * len(candidates), False,
                          (0,) * len(candidates))

    def commit(self, index: int) -> None:
        self.commits.append(index)


def test_agent_takes_the_free_detour_around_a_crowded_corridor(tmp_path: Path) -> None:
    # four robots head left along the one-wide corridor (row 3); robot 4 wants to go right:
    # straight through them (9 moves) or round the top (13 moves, nobody there)
    rows = ["@@@@@@@@@@@@",
            "@..........@",
            "@.@@@@@@@@.@",
            "............",
            "@@@@@@@@@@@@"]
    pairs = [((8, 3), (0, 3)), ((9, 3), (2, 3)), ((10, 3), (3, 3)), ((11, 3), (4, 3)),
             ((1, 3), (10, 3))]
    scn = instance(tmp_path, rows, pairs, tasks={"deadline_s": 60})
    prep = prepare(scn)
    sink = ListSink()
    predictor = CrowdPredictor()
    planner = CametaPlanner(predictor, k=4, penalty=1.0, rule=Rule())  # type: ignore[arg-type]
    world = World(scn, prep.grid, prep.tiles, prep.router, prep.starts, prep.goals,
                  Stream([sink]))
    sink.records.append(R.RunStart(0.0, "hand", 0, "cameta", 5, 12, 5, 1,
                                   prep.tiles.n_nodes, "one_shot", "1 robot a node"))
    world.place()
    for i in range(4):  # the others are on their way already (shortest paths)
        robot = world.robots[i]
        world.dispatch(robot, prep.routes[i], prep.goals[i], i, "goal", 60.0)  # type: ignore[index]
    me = world.robots[4]
    me.task, me.leg = 4, "goal"
    assert len(StateDB(world).snapshot(exclude=4)) == 4
    route = planner.route(world, me, prep.starts[4], prep.goals[4], 60.0, 0.0)  # type: ignore[index]
    assert route.cost == pytest.approx(13.0)  # the detour
    decision = [r for r in sink.records if isinstance(r, R.Decision)][-1]
    assert decision.robot == 4 and decision.fleet == 4 and len(decision.routes) >= 2
    assert decision.path_cost[0] == pytest.approx(9.0)  # the straight one was a candidate
    c = decision.chosen
    assert decision.routes[c] == route.nodes and predictor.commits == [c]
    assert decision.cost[c] == min(decision.cost)
    world.dispatch(me, route, prep.goals[4], 4, "goal", 60.0)  # type: ignore[index]
    world.run()
    sink.records.append(R.RunEnd(world.env.now, world.reason, world.count.transitions,
                                 world.events))
    report = validate_run(sink.records, prep.grid, prep.tiles)
    assert report.arrived == 5


def test_the_congestion_route_is_weighed_among_the_candidates(tmp_path: Path) -> None:
    """``planner.congestion_route``: the congestion planner's route is one more candidate (the
    only other one here, with one candidate of its own), and it is the route ``congestion``
    itself takes; off, it is not weighed."""
    rows = ["@@@@@@@@@@@@", "@..........@", "@.@@@@@@@@.@", "............", "@@@@@@@@@@@@"]
    pairs = [((8, 3), (0, 3)), ((9, 3), (2, 3)), ((10, 3), (3, 3)), ((11, 3), (4, 3)),
             ((1, 3), (10, 3))]
    costs = {}
    for kind, route_too in (("congestion", False), ("cameta", True), ("cameta", False)):
        scn = instance(tmp_path, rows, pairs, tasks={"deadline_s": 60}, planner={
            "kind": kind, "candidates": 1, "congestion_route": route_too})
        _, records, _ = run_checked(scn)
        [decision] = [r for r in records if isinstance(r, R.Decision) and r.robot == 4]
        costs[kind, route_too] = decision.path_cost
    assert costs["cameta", False] == pytest.approx((9.0,))  # the shortest alone
    assert costs["congestion", False] == pytest.approx((13.0,))  # round the top
    assert costs["cameta", True] == pytest.approx((9.0, 13.0))


def test_the_sum_cost_keeps_the_default_route_unless_the_model_sees_better(
        tmp_path: Path) -> None:
    """``planner.cost: sum``: a decision's cost is the summed predicted arrivals of the
    fleet (its EtaPrediction's), and the default route (the shortest; with
    ``congestion_route``, the congestion route, a candidate already or one more) is taken
    unless another valid candidate's sum is more than ``sum_tolerance_s`` below its own."""
    rows = ["@@@@@@@@@@@@", "@..........@", "@.@@@@@@@@.@", "............", "@@@@@@@@@@@@"]
    pairs = [((8, 3), (0, 3)), ((9, 3), (2, 3)), ((10, 3), (3, 3)), ((11, 3), (4, 3)),
             ((1, 3), (10, 3))]
    chosen = {}
    for k, tolerance, route_too in ((2, 0.0, False), (2, 1e6, False), (2, 1e6, True),
                                    (1, 1e6, True)):
        scn = instance(tmp_path, rows, pairs, tasks={"deadline_s": 60}, planner={
            "kind": "cameta", "candidates": k, "congestion_route": route_too, "cost": "sum",
            "sum_tolerance_s": tolerance})
        _, records, _ = run_checked(scn)
        decisions = [r for r in records if isinstance(r, R.Decision)]
        preds = [r for r in records if isinstance(r, R.EtaPrediction)]
        assert [d.robot for d in decisions] == [p.robot for p in preds]
        for d, p in zip(decisions, preds, strict=True):
            assert d.cost[d.chosen] == pytest.approx(sum(p.eta_s))
            if tolerance == 0.0:
                assert d.cost[d.chosen] == min(c for c, v in zip(d.cost, d.valid, strict=True)
                                               if v)
        [d] = [d for d in decisions if d.robot == 4]
        assert d.path_cost == pytest.approx((9.0, 13.0))  # along the row, or round the top
        chosen[k, tolerance, route_too] = d.path_cost[d.chosen]
    assert chosen[2, 0.0, False] == 13.0  # the model: round the top is cheaper
    assert chosen[2, 1e6, False] == 9.0  # no difference counts: the shortest
    assert chosen[2, 1e6, True] == 13.0  # ... or the congestion route, round the top too
    assert chosen[1, 1e6, True] == 13.0  # (the congestion route as one more candidate)


HEAD_ON_ROWS = [".........", ".@@@.@@@.", ".........", ".@@@.@@@.", "........."]
HEAD_ON = [((0, 0), (8, 0)), ((8, 0), (0, 0))]  # head-on along the top row: two detours
NETWORK_MODEL = Path(cameta_des.__file__).parent / "models" / "dms-netdec.pt"


@pytest.mark.parametrize("kind", ["cameta", "congestion"])
def test_replan_lets_the_planner_choose_the_deadlock_detour(tmp_path: Path, kind: str) -> None:
    """``planner.replan``: when the local planner reroutes a robot around a deadlock, the
    planner agent chooses its new route (a Decision at that moment, its choice the route
    taken), among detours that all avoid the node it was stuck behind; without it, the local
    planner's detour, and no decision."""
    # (cameta with the network-of-queues model: the shipped replay model foresees this
    # deadlock and routes around it at dispatch, the next test)
    extra = {"checkpoint": str(NETWORK_MODEL)} if kind == "cameta" else {}
    for replan in (False, True):
        scn = instance(tmp_path, HEAD_ON_ROWS, HEAD_ON, planner={"kind": kind, "replan": replan,
                                                                 **extra})
        result, records, _ = run_checked(scn)
        assert result.summary["arrived"] == 2
        [reroute] = [r for r in records if isinstance(r, R.Reroute)]
        [knot] = [r for r in records if isinstance(r, R.Deadlock)]
        assert reroute.reason == "deadlock" and knot.action == "reroute"
        later = [r for r in records if isinstance(r, R.Decision) and r.t > 0]
        if not replan:
            assert later == []
            continue
        [decision] = later
        assert (decision.t, decision.robot) == (reroute.t, reroute.robot)
        assert decision.routes[decision.chosen] == reroute.route
        blocked = set(knot.nodes) - {reroute.route[0]}  # the node it waited for
        assert blocked and all(not blocked & set(route) for route in decision.routes)
        if kind == "cameta":  # both detours weighed (the middle and the bottom row)
            assert len(decision.routes) == 2


@pytest.mark.parametrize("kind", ["pibt", "lacam"])
def test_replan_changes_nothing_for_a_mapf_planner(tmp_path: Path, kind: str) -> None:
    """A MAPF planner's plan is one joint plan: ``planner.replan`` (set for a scenario's
    other planners) is accepted and the run is the same."""
    runs = [run_checked(instance(tmp_path, HEAD_ON_ROWS, HEAD_ON,
                                 planner={"kind": kind, "replan": replan}))
            for replan in (False, True)]
    (a, ra, _), (b, rb, _) = runs
    timeless = [[dataclasses.replace(r, latency_ms=0.0) if isinstance(r, R.Decision) else r
                 for r in recs] for recs in (ra, rb)]
    assert timeless[0] == timeless[1]
    assert {k: v for k, v in a.summary.items() if k not in WALL_CLOCK} == {
        k: v for k, v in b.summary.items() if k not in WALL_CLOCK}


def test_the_replay_model_foresees_a_head_on_deadlock(tmp_path: Path) -> None:
    """The shipped DMS of tiles of 4 replays the floor by the engine's rules: two robots
    head-on along a row of one-robot cells cannot swap, so the second one dispatched takes a
    detour at once, and no deadlock happens (the network-of-queues model lets both in: the
    test above; the cell-level model, whose replay pushes a knot through after 2 s, does
    too: its card)."""
    scn = instance(tmp_path, HEAD_ON_ROWS, HEAD_ON, planner={
        "kind": "cameta", "checkpoint": str(NETWORK_MODEL.with_name("dms.pt"))})
    result, records, _ = run_checked(scn)
    assert result.summary["arrived"] == 2
    assert not [r for r in records if isinstance(r, (R.Deadlock, R.Reroute))]
    decisions = [r for r in records if isinstance(r, R.Decision)]
    assert any(d.path_cost[d.chosen] > min(d.path_cost) for d in decisions)  # a detour


def test_occupancy_counts_robot_seconds_per_node_within_the_horizon() -> None:
    from cameta_des.planner.statedb import Snapshot
    from cameta_des.route import Remaining

    legs = (Remaining((0, 1, 2), (1.0, 2.0, 4.0)), Remaining((1,), (10.0,)))
    snap = Snapshot(0.0, np.array([0, 1]), legs, np.array([9.0, 9.0]), np.array([7.0, 10.0]))
    occ = occupancy(snap, 3, inv_speed=1.0, horizon=5.0)
    # node 0: 1 s of 5; node 1: 2 s (robot 0) + 5 s (robot 1, capped); node 2: 2 s of its 4
    assert occ.tolist() == pytest.approx([0.2, 1.4, 0.4])


@pytest.mark.parametrize("kind", ["cameta", "congestion", "oracle"])
def test_planner_runs_are_valid_and_reproducible(kind: str) -> None:
    scn = load_scenario(ROOT / "scenarios" / "demo.yaml", [f"planner.kind={kind}"])
    result, records, report = run_checked(scn)
    assert report.arrived == report.robots == result.summary["arrived"]
    decisions = [r for r in records if isinstance(r, R.Decision)]
    assert len(decisions) == report.robots and all(d.planner == kind for d in decisions)
    dispatches = {r.robot: r for r in records if isinstance(r, R.Dispatch)}
    for d in decisions:  # the dispatched route is the one chosen
        assert dispatches[d.robot].route == d.routes[d.chosen]
    if kind in ("cameta", "oracle"):
        assert max(len(d.routes) for d in decisions) == 4
        assert any(d.chosen > 0 for d in decisions)  # it does not always take the shortest
    assert result.summary["dispatch_ms"]["n"] == report.robots
    again = run_checked(scn)[0].summary
    strip = lambda s: to_json({k: v for k, v in s.items() if k not in WALL_CLOCK})  # noqa: E731
    assert strip(again) == strip(result.summary)


def _movingai(agents: int) -> object:
    from cameta_des.scenario import scenario_from_dict

    return prepare(scenario_from_dict({
        "name": "mapf", "map": {"file": str(MAP_DIR / "warehouse-10-20-10-2-1.map")},
        "tiles": {"size": 1, "capacity": 1},
        "tasks": {"scen": str(MAP_DIR / "warehouse-10-20-10-2-1-random-1.scen"),
                  "agents": agents}}))


def test_pibt_solves_a_movingai_instance_without_conflicts() -> None:
    from cameta_des.planner.mapf import check_plan, pibt, trim

    prep = _movingai(40)
    plan, done = pibt(prep.router, prep.starts, prep.goals, seed=1)  # type: ignore[attr-defined]
    assert done
    plan = [trim(p, g) for p, g in zip(plan, prep.goals, strict=True)]  # type: ignore[attr-defined]
    assert check_plan(plan, prep.router, prep.starts, prep.goals) == []  # type: ignore[attr-defined]
    lower = sum(r.cost for r in prep.routes)  # type: ignore[attr-defined]
    assert lower <= sum(len(p) - 1 for p in plan) < 1.5 * lower


def test_the_checker_catches_vertex_and_swap_conflicts(tmp_path: Path) -> None:
    from cameta_des.planner.mapf import check_plan

    scn = instance(tmp_path, ["....."], [((0, 0), (4, 0)), ((4, 0), (0, 0))])
    prep = prepare(scn)
    c = [prep.grid.index_of((x, 0)) for x in range(5)]
    s, g = prep.starts, prep.goals
    swap = [[c[0], c[1], c[2], c[3], c[4]], [c[4], c[3], c[2], c[1], c[0]]]
    assert any("both in cell" in p for p in check_plan(swap, prep.router, s, g))  # type: ignore[arg-type]
    cross = [[c[0], c[1], c[2], c[3], c[4]], [c[4], c[3], c[3], c[2], c[1], c[0]]]
    assert any("swap" in p for p in check_plan(cross, prep.router, s, g))  # type: ignore[arg-type]
    jump = [[c[0], c[2], c[3], c[4]], [c[4], c[4], c[4], c[4], c[4]]]
    assert any("jumps" in p for p in check_plan(jump, prep.router, s, g))  # type: ignore[arg-type]


def test_cbs_is_optimal_where_the_optimum_is_known_by_hand(tmp_path: Path) -> None:
    from cameta_des.planner.mapf import cbs, check_plan, trim

    # a corridor with one pocket above its middle: to swap ends, one robot steps into the
    # pocket and out again (+2) and the other waits once (+1): 4 + 4 + 3 = 11
    rows = ["@@.@@", "....."]
    scn = instance(tmp_path, rows, [((0, 1), (4, 1)), ((4, 1), (0, 1))])
    prep = prepare(scn)
    plan = cbs(prep.router, prep.starts, prep.goals)  # type: ignore[arg-type]
    plan = [trim(p, g) for p, g in zip(plan, prep.goals, strict=True)]  # type: ignore[arg-type]
    assert check_plan(plan, prep.router, prep.starts, prep.goals) == []  # type: ignore[arg-type]
    assert sum(len(p) - 1 for p in plan) == 11
    # three robots in a plain corridor, already in order: nobody waits
    (tmp_path / "b").mkdir()
    scn = instance(tmp_path / "b", ["......"], [((0, 0), (3, 0)), ((1, 0), (4, 0)),
                                                ((2, 0), (5, 0))])
    prep = prepare(scn)
    plan = cbs(prep.router, prep.starts, prep.goals)  # type: ignore[arg-type]
    assert sum(len(trim(p, g)) - 1 for p, g in zip(plan, prep.goals, strict=True)) == 9  # type: ignore[arg-type]


def test_cbs_says_when_it_runs_out_of_time() -> None:
    from cameta_des.errors import UserError
    from cameta_des.planner.mapf import cbs

    prep = _movingai(120)  # (the limit is checked before each node: past it on any machine)
    with pytest.raises(UserError, match=r"cbs: no solution within planner\.time_limit_s = 1e-09"):
        cbs(prep.router, prep.starts, prep.goals, time_limit_s=1e-9)  # type: ignore[attr-defined]


@pytest.mark.parametrize("kind", ["pibt", "cbs"])
def test_mapf_plans_run_in_the_engine_with_their_waits(tmp_path: Path, kind: str) -> None:
    """Without noise the engine executes a plan as planned: every robot arrives when its plan
    says (waits included); robots following each other into a cell neither wait nor
    conflict."""
    from cameta_des.planner.mapf import cbs, pibt, trim

    rows = [".....", ".@.@.", "....."]
    pairs = [((0, 0), (4, 2)), ((4, 2), (0, 0)), ((4, 0), (0, 2)), ((2, 1), (2, 0))]
    scn = instance(tmp_path, rows, pairs, planner={"kind": kind})
    prep = prepare(scn)
    if kind == "pibt":
        plan, done = pibt(prep.router, prep.starts, prep.goals, seed=scn.seed)  # type: ignore[arg-type]
        assert done
    else:
        plan = cbs(prep.router, prep.starts, prep.goals)  # type: ignore[arg-type]
    planned = [len(trim(p, g)) - 1 for p, g in zip(plan, prep.goals, strict=True)]  # type: ignore[arg-type]
    _, records, report = run_checked(scn)
    assert report.arrived == 4
    arrivals = {r.robot: r.t for r in records if isinstance(r, R.Arrive)}
    assert [arrivals[i] for i in range(4)] == pytest.approx(planned)
    assert not any(isinstance(r, (R.Wait, R.Conflict)) for r in records)


def test_pibt_stalled_says_which_robots_finish_on_shortest_paths(tmp_path: Path) -> None:
    """In a dead end PIBT pushes robots off their goals for ever: it gives up, the robots left
    over finish on shortest paths, and the record stream and the summary say so."""
    rows = ["......", "@@.@@@"]
    pairs = [((5, 0), (0, 0)), ((3, 0), (3, 0)), ((1, 0), (2, 1))]
    scn = instance(tmp_path, rows, pairs, planner={"kind": "pibt"})
    result, records, report = run_checked(scn)
    assert report.arrived == 3
    notes = [r for r in records if isinstance(r, R.PlanFallback)]
    assert len(notes) == 1 and notes[0].planner == "pibt" and notes[0].robots
    fallback = result.summary["plan_fallback"]
    assert fallback["robots"] == len(notes[0].robots) and "stalled" in fallback["message"]
    # a plan that reaches every goal says nothing
    easy = instance(tmp_path, [".....", ".@.@.", "....."], [((0, 0), (4, 2))],
                    planner={"kind": "pibt"})
    result, records, _ = run_checked(easy)
    assert result.summary["plan_fallback"] is None
    assert not any(isinstance(r, R.PlanFallback) for r in records)


def test_mapf_planners_need_cell_level_one_shot_runs() -> None:
    from cameta_des.errors import UserError

    for over, what in ((["planner.kind=pibt"], "tiles.size: expected 1"),
                       (["planner.kind=cbs", "tiles.size=1", "tiles.capacity=1",
                         "tasks.kind=lifelong"], "tasks.kind: expected one_shot")):
        with pytest.raises(UserError, match=what):
            load_scenario(ROOT / "scenarios" / "demo.yaml", over)


def test_the_oracle_predicts_the_run_it_then_sees(tmp_path: Path) -> None:
    """Without noise, the oracle's prediction for the last robot dispatched is exact: its
    chosen candidate's predicted arrivals are the arrivals of the run."""
    rows = ["@@@@@@@@@@@@", "@..........@", "@.@@@@@@@@.@", "............", "@@@@@@@@@@@@"]
    pairs = [((8, 3), (0, 3)), ((9, 3), (2, 3)), ((1, 3), (10, 3))]
    scn = instance(tmp_path, rows, pairs, planner={"kind": "oracle"}, noise={
        "forced_wait_prob": 0.0})
    _, records, report = run_checked(scn)
    assert report.arrived == 3
    last = next(r for r in records if isinstance(r, R.Decision) and r.robot == 2)
    arrive = {r.robot: r.t for r in records if isinstance(r, R.Arrive)}
    assert last.eta_s[last.chosen] == pytest.approx(arrive[2])
    assert last.makespan_s[last.chosen] == pytest.approx(max(arrive.values()))


def test_the_oracle_forward_copy_leaves_out_robots_that_arrived(tmp_path: Path) -> None:
    """Mid-run (a reroute with ``planner.replan``), a one-shot robot that has arrived is off
    the floor and another may stand on its goal: the oracle's copy of the world places only
    the robots still there, and predicts the walking robot's arrival (one move early: asked as
    it enters a cell, the copy starts it there, as the module says)."""
    rows = ["........"]
    pairs = [((1, 0), (2, 0)), ((0, 0), (6, 0))]  # robot 0 arrives where robot 1 then passes
    scn = instance(tmp_path, rows, pairs, noise={"forced_wait_prob": 0.0})
    prep = prepare(scn)
    predicted: list[float] = []

    class AskOnEntering(ListSink):
        """Asks the oracle when robot 1 enters robot 0's goal, robot 0 gone."""

        def emit(self, record: R.Record) -> None:
            super().emit(record)
            gone, walker = world.robots
            if (isinstance(record, R.Enter) and record.robot == 1 and gone.state == ARRIVED
                    and walker.cell == gone.goal):
                rest = world.router.path(walker.cell, walker.goal)
                assert rest is not None
                predicted.extend(forward_arrivals(
                    world, walker, world.router.route(rest, world.tiles), walker.deadline,
                    np.zeros(0, dtype=np.int64), twin_factory(prep)))

    sink = AskOnEntering([R.Enter, R.Arrive])
    world = World(scn, prep.grid, prep.tiles, prep.router, prep.starts, prep.goals,
                  Stream([sink]))
    world.place()
    for i in range(2):
        world.dispatch(world.robots[i], prep.routes[i], prep.goals[i], i, "goal", 60.0)  # type: ignore[index]
    world.run()
    arrived = [r.t for r in sink.records if isinstance(r, R.Arrive) and r.robot == 1]
    assert len(arrived) == 1 and predicted == pytest.approx([arrived[0] - 1.0])


def test_at_the_start_every_other_robot_is_in_the_state_database() -> None:
    """One-shot robots are dispatched one by one but set off together: each dispatch sees
    the robots already dispatched on their chosen routes and the rest on their shortest."""
    from cameta_des.planner.agent import AstarPlanner

    seen: list[tuple[int, int, bool]] = []

    class Spy(AstarPlanner):
        def route(self, world, robot, start, goal, deadline, after_s, shortest=None):  # type: ignore[no-untyped-def]
            snap = StateDB(world).snapshot(exclude=robot.id)
            later = robot.id + 1 if robot.id + 1 < len(world.robots) else robot.id - 1
            i = snap.robots.tolist().index(later)
            seen.append((robot.id, len(snap), snap.legs[i].nodes == world.pending.get(
                later, (world.robots[later].route, 0))[0].nodes))  # type: ignore[union-attr]
            return super().route(world, robot, start, goal, deadline, after_s, shortest)

    scn = load_scenario(ROOT / "scenarios" / "demo.yaml")
    prep = prepare(scn)
    world = World(scn, prep.grid, prep.tiles, prep.router, prep.starts, prep.goals,
                  Stream([]), Spy())
    world.place()
    world.dispatch_one_shot(prep.routes, prep.deadlines)
    n = len(prep.routes)
    assert [s[1] for s in seen] == [n - 1] * n and all(s[2] for s in seen)
    assert not world.pending


@pytest.mark.parametrize("kind", ["cameta", "congestion"])
def test_planners_route_lifelong_legs(kind: str) -> None:
    scn = load_scenario(ROOT / "scenarios" / "lifelong.yaml",
                        [f"planner.kind={kind}", "tasks.duration_s=40"])
    result, records, _ = run_checked(scn)
    legs = [r for r in records if isinstance(r, R.Decision)]
    assert result.summary["tasks_done"] == result.summary["tasks_created"] > 0
    assert {d.leg for d in legs} == {"pickup", "drop"} and all(d.planner == kind for d in legs)
    assert len(legs) == 2 * result.summary["tasks_done"]


def test_cameta_predicts_with_the_shipped_model_of_the_runs_tile_size(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without planner.checkpoint the planner takes the shipped DMS trained at the run's tile
    size (dms.pt, at tiles of 4, when none is), says so in the summary, and warns only when
    the model's tiles are not the run's."""
    import torch

    import cameta_des.eta.checkpoint as checkpoint
    from cameta_des.planner.agent import caveats, checkpoint_of
    from cameta_des.runner import simulate

    models = ROOT / "cameta_des" / "models"
    blob = torch.load(models / "dms.pt", weights_only=True)
    cell = tmp_path / "dms-cell.pt"
    torch.save({**blob, "meta": {**blob["meta"], "resolution": {
        "tile_size": 1, "capacity": None, "connectivity": 4}}}, cell)
    monkeypatch.setattr(checkpoint, "shipped_models", lambda: [models / "dms.pt", cell])
    at_cells = load_scenario(ROOT / "scenarios/movingai-warehouse-cell.yaml",
                             ["planner.kind=cameta", "planner.checkpoint=null"])
    at_tiles = load_scenario(ROOT / "scenarios/demo.yaml", ["planner.kind=cameta"])
    assert checkpoint_of(at_cells) == cell and caveats(at_cells) == []
    assert checkpoint_of(at_tiles) == models / "dms.pt" and caveats(at_tiles) == []
    monkeypatch.setattr(checkpoint, "shipped_models", lambda: [models / "dms.pt"])
    assert checkpoint_of(at_cells) == models / "dms.pt"
    assert "(dms.pt) was trained on runs at tiles of 4 x 4" in caveats(at_cells)[0]
    assert checkpoint_of(load_scenario(ROOT / "scenarios/demo.yaml")) is None  # astar
    assert simulate(at_tiles).summary["eta_model"] == "dms.pt"
    assert "eta_model" not in simulate(load_scenario(ROOT / "scenarios/demo.yaml")).summary
