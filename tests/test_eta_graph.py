"""The ETA graph and its features: built by hand, counted again after a swap, the queue
features by hand, and their C kernels equal to the Python."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from helpers import write_map

from cameta_des.eta.features import features
from cameta_des.eta.graph import (
    ASSOCIATION,
    EDGE_DIM,
    ETA,
    REVERSE,
    ROBOT_DIM,
    ROUTE_LOAD,
    StaticLayer,
    build_graph,
)
from cameta_des.eta.tensors import to_tensors
from cameta_des.movingai import load_map
from cameta_des.routing import Router
from cameta_des.tiles import build_tiles


def corridor(tmp_path: Path) -> tuple[StaticLayer, Router, object]:
    grid = load_map(write_map(tmp_path, ["........", "@@@@@@@@", "@@@@@@@@", "@@@@@@@@"]))
    tiles = build_tiles(grid, 4, 4, None, 1.0)  # one robot a free cell: four a node
    return StaticLayer.of(tiles), Router(grid, 4), (grid, tiles)


def test_graph_of_one_robot_in_a_corridor(tmp_path: Path) -> None:
    static, router, (grid, tiles) = corridor(tmp_path)  # type: ignore[misc]
    # two tiles of 4 x 4, each holding four free cells of the corridor: two floor nodes
    assert static.floor_x.shape == (2, 10)
    assert sorted(map(tuple, static.assoc.T.tolist())) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    path = router.path(grid.index_of((0, 0)), grid.index_of((7, 0)))
    assert path is not None
    route = router.route(path, tiles)
    g = build_graph(static, [route], [12.5])
    assert g.eta_node.tolist() == [0, 1] and g.eta_step.tolist() == [0, 1]
    # three moves inside node 0 (x 0 -> 3), then four into and through node 1 (x 4 -> 7):
    # it leaves node 0 at 3 s and arrives at 7 s (the engine's node costs)
    assert g.eta_naive.tolist() == pytest.approx([3.0, 7.0])
    assert g.eta_dur.tolist() == pytest.approx([3.0, 4.0])
    assert g.robot_prio.tolist() == [12.5] and g.goal_edges().tolist() == [1]
    t = to_tensors([g])
    assert t.edge_index.shape == (2, 4 + 2 + 2)
    assert t.edge_type.tolist() == [ASSOCIATION] * 4 + [ETA] * 2 + [REVERSE] * 2
    # robots are numbered after the floor nodes: robot 0 is node 2
    assert t.edge_index[:, 4:6].tolist() == [[2, 2], [0, 1]]
    assert t.edge_index[:, 6:].tolist() == [[0, 1], [2, 2]]
    assert t.node_type.tolist() == [0, 0, 1] and t.seq.tolist() == [[0, 1]]


def test_two_robots_share_the_static_layer(tmp_path: Path) -> None:
    static, router, (grid, tiles) = corridor(tmp_path)  # type: ignore[misc]
    a = router.route(router.path(grid.index_of((0, 0)), grid.index_of((7, 0))), tiles)
    b = router.route(router.path(grid.index_of((6, 0)), grid.index_of((5, 0))), tiles)
    g = build_graph(static, [a, b], [1.0, 2.0], inv_speed=0.5)
    assert g.eta_robot.tolist() == [0, 0, 1] and g.eta_node.tolist() == [0, 1, 1]
    assert g.eta_naive.tolist() == pytest.approx([1.5, 3.5, 0.5])  # speed 2 cells/s
    t = to_tensors([g])
    assert t.seq.tolist() == [[0, 1], [2, -1]]


class Leg:
    """A hand-made route: floor nodes and the cells travelled in each."""

    def __init__(self, nodes: list[int], node_cost: list[float]) -> None:
        self.nodes, self.node_cost = nodes, node_cost


def test_load_and_counterflow_features_by_hand(tmp_path: Path) -> None:
    static, _, _ = corridor(tmp_path)  # two floor nodes of four free cells each
    # A: node 0 during [0, 3], node 1 during [3, 7]; B the other way: node 1 [0, 2], node 0
    # [2, 6]; C stays in node 0 during [0, 5], D in node 1 during [0, 3]
    legs = [Leg([0, 1], [3, 4]), Leg([1, 0], [2, 4]), Leg([0], [5]), Leg([1], [3])]
    g = build_graph(static, legs, [100.0, 0.0, 0.0, 0.0])
    assert g.eta_naive.tolist() == [3, 7, 2, 6, 5, 3]
    attr, x_robot = features(g)
    # load: the other robots in the node at the same time, per free cell: A in node 0 meets
    # B and C; in node 1 nobody (B left at 2, D's stay ends as A's begins: touching stays
    # don't overlap); B and D meet in node 1
    assert attr[:, 3].tolist() == [0.5, 0.0, 0.25, 0.5, 0.5, 0.25]
    # counterflow: A in node 0 (on its way to 1) meets B coming from 1; B in node 0 meets A
    # going to 1, where B came from; C and D go nowhere; in node 1 A and B never meet
    assert attr[:, 4].tolist() == [0.25, 0.0, 0.0, 0.25, 0.0, 0.0]
    # robots: priority / 100, mean load along the route, 10 x robots per free cell (4 / 8)
    assert np.allclose(x_robot, [[1.0, 0.25, 5.0], [0.0, 0.375, 5.0], [0.0, 0.5, 5.0],
                                 [0.0, 0.25, 5.0]])
    # the counts are per robot a node admits: two each, twice the figures; at cell level
    # (one cell a node, one robot) the plain counts
    for capacity, scale in ((2, 2.0), (4, 1.0)):
        halved = dataclasses.replace(g, capacity=np.full(2, capacity, np.int64))
        again, x_again = features(halved)
        assert np.array_equal(again[:, 3:5], attr[:, 3:5] * scale)
        assert np.allclose(x_again[:, 2], 10 * 4 / (2 * capacity))


def test_features_counted_again_from_a_swapped_fleet_equal_a_full_count() -> None:
    """Random fleets on a few floor nodes (routes that revisit a node and turn back, stays
    that touch or overlap): the features of the fleet with some robots swapped for others,
    counted from those of the fleet before, are those counted afresh, bit for bit."""
    from cameta_des.eta.features import features_swapped

    rng = np.random.default_rng(0)

    def legs(count: int, floors: int) -> list[Leg]:
        return [Leg([int(v) for v in rng.integers(floors, size=n)],
                    [float(c) for c in rng.integers(1, 4, size=n)])
                for n in rng.integers(1, 8, size=count)]

    queued = 0
    for _ in range(200):
        floors = int(rng.integers(2, 12))
        floor_x = np.zeros((floors, 10), np.float32)
        floor_x[:, 0] = rng.integers(1, 16, floors) / 16  # free cells, of 16
        static = StaticLayer(floor_x, np.zeros((2, 0), np.int64))
        fleet, went, came = (legs(int(rng.integers(lo, hi)), floors)
                             for lo, hi in ((0, 15), (0, 3), (0, 3)))
        start = list(rng.integers(0, 5, len(fleet) + 3).astype(float))
        before, after = (build_graph(static, fleet + tail, [0.0] * (len(fleet) + len(tail)),
                                     1.0, start[:len(fleet) + len(tail)])
                         for tail in (went, came))
        common = sum(len(leg.nodes) for leg in fleet)
        for queue in ("none", "local", "network", "replay", "network-replay"):
            fast = features_swapped(features(before, queue)[0], before, after, common,
                                    queue=queue)
            slow = features(after, queue)
            assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])
            attr, robots = features_swapped(features(before, queue)[0], before, after, common,
                                            queue=queue, route_load=False)
            assert np.array_equal(attr, slow[0]) and not robots[:, ROUTE_LOAD].any()
            others = [c for c in range(ROBOT_DIM) if c != ROUTE_LOAD]
            assert np.array_equal(robots[:, others], slow[1][:, others])
            queued += queue != "none" and bool(slow[0][:, EDGE_DIM:].any())
    assert queued > 40  # fleets that queue somewhere: the queue features were put to the test


def test_queue_features_by_hand(tmp_path: Path) -> None:
    """Six robots want node 0 (four free cells) for 2 s: five at once, one a second later.
    Four go in; the fifth waits until one leaves (2 s), the sixth, who came later, 1 s. With
    twice the servers (8) nobody waits; node 1 holds one robot, who never waits."""
    from cameta_des.eta.queues import eta_queue

    static, _, _ = corridor(tmp_path)
    legs = [Leg([0], [2])] * 5 + [Leg([0], [2]), Leg([1], [3])]
    g = build_graph(static, legs, [0.0] * 7, 1.0, [0, 0, 0, 0, 0, 1, 0])
    waits = np.expm1(5.0 * eta_queue(g).astype(np.float64))
    assert np.allclose(waits[:, 0], [0, 0, 0, 0, 2, 1, 0], atol=1e-5)
    assert np.allclose(waits[:, 1], 0.0)
    attr, _ = features(g, queue="local")
    assert attr.shape == (7, EDGE_DIM + 2) and np.array_equal(attr[:, EDGE_DIM:], eta_queue(g))
    assert np.array_equal(attr[:, :EDGE_DIM], features(g)[0])  # the other five as before


def test_network_features_by_hand() -> None:
    """Nodes 0 and 1 hold one robot each, node 2 sixteen. Robot 0 goes 2 -> 0 -> 1 (1, 2, 2 s
    in them), robot 1 2 -> 0 (2, 2 s), robot 2 stays 4 s in node 1. Robot 1 leaves node 2
    at 2 s and waits for robot 0 to leave node 0 (at 3 s); robot 0 then waits for node 1
    until robot 2 leaves it (4 s): a point queue, it does not hold node 0 meanwhile. Each is
    a second late. With twice the servers, nobody waits."""
    import cameta_des.eta.queues as Q

    floor_x = np.zeros((3, 10), np.float32)
    floor_x[:, 0] = [1 / 16, 1 / 16, 1.0]
    static = StaticLayer(floor_x, np.zeros((2, 0), np.int64))
    legs = [Leg([2, 0, 1], [1, 2, 2]), Leg([2, 0], [2, 2]), Leg([1], [4])]
    g = build_graph(static, legs, [0.0] * 3)
    cols = np.expm1(5.0 * Q.eta_network(g).astype(np.float64))
    late = [0, 0, 1, 0, 1, 0]  # the edges robot by robot
    assert Q.NETWORK_SERVERS == (1.0, 1.5, 2.0) and Q.NETWORK_WAIT == 1
    for j, expected in enumerate([late, late, [0] * 6, late]):  # delays at 1, 1.5, 2; wait
        assert np.allclose(cols[:, j], expected, atol=1e-5), j
    attr, _ = features(g, queue="network")
    assert attr.shape == (6, EDGE_DIM + 4) and np.array_equal(attr[:, EDGE_DIM:], Q.eta_network(g))


def _replayed(free: list[int], legs: list[Leg], prio: list[float] | None = None,
              start: list[float] | None = None, capacity: list[int] | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`eta_replay` of ``legs`` on floor nodes of ``free`` free cells (of 16; or of
    ``capacity``, the tile graph's), as seconds: each edge's delay on leaving its node and
    its wait to enter it."""
    import cameta_des.eta.queues as Q

    floor_x = np.zeros((len(free), 10), np.float32)
    floor_x[:, 0] = np.asarray(free) / 16
    static = StaticLayer(floor_x, np.zeros((2, 0), np.int64),
                         None if capacity is None else np.asarray(capacity, np.int64))
    g = build_graph(static, legs, prio or [0.0] * len(legs), 1.0, start)
    cols = np.expm1(5.0 * Q.eta_replay(g).astype(np.float64))
    attr, _ = features(g, queue="replay")
    assert np.array_equal(attr, np.concatenate([features(g)[0], Q.eta_replay(g)], axis=1))
    attr, _ = features(g, queue="network-replay")
    assert attr.shape == (len(g.eta_node), EDGE_DIM + 6)
    assert np.array_equal(attr[:, EDGE_DIM:EDGE_DIM + 4], Q.eta_network(g))
    assert np.array_equal(attr[:, EDGE_DIM + 4:], Q.eta_replay(g))
    return cols[:, 0], cols[:, 1]


def test_replay_features_by_hand() -> None:
    """The floor replayed by the engine's rules (``queueing.replay_leave``), four fleets.

    Blocking: the network test's fleet. Robot 0 (2 -> 0 -> 1) waits in node 0 from 3 s for
    robot 2 to leave node 1 (4 s), and holds node 0 meanwhile: robot 1, who wants node 0 from
    2 s, goes in only at 4 s (2 s late; 1 s in the point queue, which does not block).
    Priority: robots 1 and 2 wait for node 0, held until 5 s; robot 2 asked later but has the
    lower key (the engine's slack order), so it goes first, and robot 1 when it leaves.
    A cycle: three robots each in a one-robot node, each wanting the next one's: the third
    wait closes the cycle and all three move on at once, in time. A swap of two robots where
    the nodes admit one each never happens (as in the engine): they wait until the first one
    is pushed through after ``REPLAY_PATIENCE``, and the second follows it."""
    from cameta_des.eta.queueing import REPLAY_PATIENCE

    blocking = [Leg([2, 0, 1], [1, 2, 2]), Leg([2, 0], [2, 2]), Leg([1], [4])]
    late, wait = _replayed([1, 1, 16], blocking)
    assert np.allclose(late, [0, 1, 1, 2, 2, 0], atol=1e-5)  # the edges robot by robot
    assert np.allclose(wait, [0, 0, 1, 0, 2, 0], atol=1e-5)
    # the tile graph's capacities where the graph has them (at cell level a free cell holds
    # one robot, not 16): the same fleet on nodes of 16 free cells that admit one each
    assert np.array_equal(_replayed([16, 16, 16], blocking, capacity=[1, 1, 16])[0], late)
    assert not _replayed([16, 16, 16], blocking)[0].any()
    late, wait = _replayed([1, 16, 16], [Leg([0], [5]), Leg([1, 0], [2, 1]), Leg([2, 0], [3, 1])],
                           prio=[0.0, 0.0, -10.0])
    assert np.allclose(late, [0, 4, 4, 2, 2], atol=1e-5)
    assert np.allclose(wait, [0, 0, 4, 0, 2], atol=1e-5)
    late, wait = _replayed([1, 1, 1], [Leg([0, 1], [1, 1]), Leg([1, 2], [1, 1]),
                                       Leg([2, 0], [1, 1])])
    assert np.allclose(late, 0.0, atol=1e-5) and np.allclose(wait, 0.0, atol=1e-5)
    late, wait = _replayed([1, 1], [Leg([0, 1], [1, 1]), Leg([1, 0], [1, 1])])
    p = REPLAY_PATIENCE
    assert np.allclose(late, [p, p, p, p], atol=1e-4) and np.allclose(wait, [0, p, 0, p], atol=1e-4)


def test_the_cell_level_replay_pushes_a_knot_through_sooner(sample: object,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    """``replay-cell`` is the replay with a patience of 2 s: the swap that the tiles' replay
    holds for 30 s is through in 2; in C and in Python alike; a model of that kind reads it."""
    import cameta_des.eta.queues as Q
    from cameta_des.eta.graph import EtaGraph

    assert Q.PATIENCE["replay-cell"] == 2.0 and Q.edge_dim("replay-cell") == Q.edge_dim("replay")
    floor_x = np.zeros((2, 10), np.float32)
    floor_x[:, 0] = 1 / 16  # two one-cell nodes, one robot in each, swapping
    static = StaticLayer(floor_x, np.zeros((2, 0), np.int64), None)
    two = build_graph(static, [Leg([0, 1], [1, 1]), Leg([1, 0], [1, 1])], [0.0, 0.0], 1.0)
    short = np.expm1(5.0 * Q.whole_fleet_features([two], "replay-cell")[0].astype(np.float64))
    long = np.expm1(5.0 * Q.whole_fleet_features([two], "replay")[0].astype(np.float64))
    assert np.allclose(short[:, 0], [2, 2, 2, 2], atol=1e-4)
    assert np.allclose(long[:, 0], [30, 30, 30, 30], atol=1e-3)
    g: EtaGraph = sample  # type: ignore[assignment]
    fast = Q.whole_fleet_features([g], "replay-cell")[0]
    monkeypatch.setattr(Q, "replays_in_c", None)
    assert np.array_equal(Q.whole_fleet_features([g], "replay-cell")[0], fast)


def test_the_network_in_c_is_the_python_one(sample: object,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """network.c takes the same events in the same order as queueing.py: the same times; the
    planner's batch of networks (several graphs, on threads) gives each graph's own."""
    import cameta_des.eta.graph as G
    import cameta_des.eta.queues as Q

    if Q.networks_in_c is None:
        pytest.fail("network.c is not built: run `pip install -e .` again")
    fast = Q.eta_network(sample)  # type: ignore[arg-type]
    assert (fast > 0).mean() > 0.05  # the sample queues: the two are put to the test
    half = G.first_robots(sample, sample.robots // 2)  # type: ignore[attr-defined]
    one = Q.eta_network(half)
    assert not np.array_equal(one, fast[:len(one)])  # (the other half's queues move it)
    for threads in (1, 2, 5):
        batch = Q.eta_networks([sample, half, sample], threads=threads)  # type: ignore[list-item]
        assert all(np.array_equal(a, b) for a, b in zip(batch, (fast, one, fast), strict=True))
    monkeypatch.setattr(Q, "networks_in_c", None)
    assert np.array_equal(Q.eta_network(sample), fast)  # type: ignore[arg-type]


def test_the_replay_in_c_is_the_python_one(sample: object,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """network.c's replay takes queueing.replay_leave's events in the same order: the same
    features, alone and in the planner's batch on threads."""
    import cameta_des.eta.graph as G
    import cameta_des.eta.queues as Q

    if Q.replays_in_c is None:
        pytest.fail("network.c is not built: run `pip install -e .` again")
    fast = Q.eta_replay(sample)  # type: ignore[arg-type]
    assert (fast[:, 1] > 0).mean() > 0.05  # robots wait: the two are put to the test
    half = G.first_robots(sample, sample.robots // 2)  # type: ignore[attr-defined]
    one = Q.eta_replay(half)
    for threads in (1, 3):
        batch = Q.eta_replays([sample, half, sample], threads=threads)  # type: ignore[list-item]
        assert all(np.array_equal(a, b) for a, b in zip(batch, (fast, one, fast), strict=True))
    monkeypatch.setattr(Q, "replays_in_c", None)
    assert np.array_equal(Q.eta_replay(sample), fast)  # type: ignore[arg-type]
    assert np.array_equal(Q.eta_replay(half), one)


def _detoured(neighbours: list[list[int]], servers: list[int], routes: list[list[int]],
              key: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """detour_leave on one-second stays from t = 0: each stay's leave time and wait."""
    from cameta_des.eta.detour import detour_leave

    first = np.cumsum([0] + [len(r) for r in routes]).tolist()
    node = [v for r in routes for v in r]
    leave, wait = detour_leave(node, [0.0] * len(routes), [1.0] * len(node), first, servers,
                               key, neighbours, 1.0, 2.0)
    return np.asarray(leave), np.asarray(wait)


def test_the_detour_replay_goes_round_as_the_local_planner_does() -> None:
    """``detour-cell``'s replay (``eta/detour.py``) by hand, one-second stays, one robot a node.

    A deadlock in a two-lane aisle (nodes 0 1 2 over 3 4 5): robot 0 (0 -> 1 -> 2) and robot 1
    (1 -> 0) swap. Robot 1 is of the lower priority but cannot go round (its goal is robot 0's
    node), so robot 0 goes round by the other lane (0 3 4 5 2: two steps longer) at once and
    robot 1 takes its node: 1 on time, 0 two seconds late; robot 0's stay in node 1, gone
    round, leaves when its next stay does. The replay without ways round holds the swap for
    its patience (2 s) and pushes both through, both late.
    A one-robot corridor (1 2 3 between gates 0 and 4, which admit two, and a way round
    0 5 6 7 8 4): robot 0 goes in from 0 first, so robot 1, coming from 4, is kept out and
    goes round (five steps against four, within the route and the corridor's length): one
    second late, robot 0 on time."""
    from cameta_des.eta.queueing import replay_leave

    lanes = [[1, 3], [0, 2, 4], [1, 5], [0, 4], [3, 1, 5], [4, 2]]
    leave, wait = _detoured(lanes, [1] * 6, [[0, 1, 2], [1, 0]], [0.0, 1.0])
    assert np.allclose(leave, [1, 5, 5, 1, 2]) and np.allclose(wait, 0.0)
    held, _ = replay_leave([0, 1, 2, 1, 0], [0.0, 0.0], [1.0] * 5, [0, 3, 5], [1] * 6,
                           [0.0, 1.0], 2.0)
    assert np.allclose(held, [3, 4, 5, 3, 4])
    ring = [[1, 5], [0, 2], [1, 3], [2, 4], [3, 8], [0, 6], [5, 7], [6, 8], [7, 4]]
    leave, wait = _detoured(ring, [2, 1, 1, 1, 2, 1, 1, 1, 1],
                            [[0, 1, 2, 3, 4], [4, 3, 2, 1, 0]], [0.0, 1.0])
    assert np.allclose(leave[:5], [1, 2, 3, 4, 5])
    assert np.allclose(leave[5:], [1, 6, 6, 6, 6])


@pytest.fixture(scope="module")
def cell_sample() -> object:
    """One simulated sample at one robot a cell: 200 robots on a generated map."""
    from cameta_des.eta.data import Resolution
    from cameta_des.lab.dataset import plan_specs, simulate_sample

    spec = plan_specs(1, (200,), seed=5, max_size=48, resolution=Resolution(1, None, 4))[0]
    return simulate_sample(spec)


def test_the_detour_replay_in_c_is_the_python_one(cell_sample: object,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """network.c's detour replay takes eta/detour.py's events in the same order: the same
    features, alone and in the planner's batch on threads; robots go round on that floor, so
    its columns are not the replay's."""
    import cameta_des.eta.graph as G
    import cameta_des.eta.queues as Q

    if Q.detours_in_c is None:
        pytest.fail("network.c is not built: run `pip install -e .` again")
    g = cell_sample
    both = Q.whole_fleet_features([g], "detour-cell")[0]  # type: ignore[list-item]
    assert both.shape[1] == 4 and Q.edge_dim("detour-cell") == Q.edge_dim("replay-cell") + 2
    fast = both[:, 2:]
    assert (fast[:, 1] > 0).mean() > 0.05 and not np.array_equal(fast, both[:, :2])
    half = G.first_robots(g, g.robots // 2)  # type: ignore[attr-defined]
    one = Q.eta_detours([half])[0]
    for threads in (1, 3):
        batch = Q.eta_detours([g, half, g], threads=threads)  # type: ignore[list-item]
        assert all(np.array_equal(a, b) for a, b in zip(batch, (fast, one, fast), strict=True))
    monkeypatch.setattr(Q, "detours_in_c", None)
    assert np.array_equal(Q.eta_detours([g])[0], fast)  # type: ignore[list-item]
    assert np.array_equal(Q.eta_detours([half])[0], one)
