"""The ETA layer: graph construction by hand, model shapes and batching, a tiny end-to-end
dataset -> train -> eval run, and safe checkpoint loading."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from helpers import ROOT, write_map
from torch.nn import functional as F

from cameta_des.errors import UserError
from cameta_des.eta.checkpoint import load_model, save_model
from cameta_des.eta.data import load_graph, read_manifest, samples
from cameta_des.eta.evaluate import table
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
from cameta_des.eta.model import DELAY_SCALE, EtaModel, mape
from cameta_des.eta.tensors import to_tensors
from cameta_des.eta.train import train
from cameta_des.lab.dataset import generate, plan_specs, simulate_sample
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


def cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``cameta-des ARGS`` in a fresh process, from the repository root."""
    return subprocess.run([sys.executable, "-m", "cameta_des.cli.main", *args],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)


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


@pytest.fixture(scope="module")
def sample() -> object:
    from cameta_des.lab.dataset import plan_specs

    spec = plan_specs(1, (120,), seed=3, max_size=50)[0]
    return simulate_sample(spec)


def test_labels_come_from_the_simulated_run(sample: object) -> None:
    g = sample
    assert g.eta_label is not None and g.eta_mask is not None  # type: ignore[attr-defined]
    goal = g.goal_edges()  # type: ignore[attr-defined]
    assert g.eta_mask[goal].all()  # type: ignore[attr-defined]
    known = g.eta_mask  # type: ignore[attr-defined]
    # nobody leaves a node before its naive time (the engine only slows robots down)
    assert (g.eta_label[known] >= g.eta_naive[known] - 1e-4).all()  # type: ignore[attr-defined]
    assert known.mean() > 0.8


def test_model_shapes_and_batching(sample: object, tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = EtaModel(method="dms").eval()
    g1 = sample
    g2 = load_graph(_saved(g1, tmp_path))  # the same graph, through the npz round trip
    g2.robot_prio = g2.robot_prio + 50.0  # and a different one
    single = [model(to_tensors([g]), teacher=False) for g in (g1, g2)]
    batched = model(to_tensors([g1, g2]), teacher=False)
    assert single[0].shape == (len(g1.eta_robot),)  # type: ignore[attr-defined]
    assert torch.allclose(torch.cat(single), batched, atol=1e-4)
    upd, robots = model.embed(to_tensors([g1]))
    assert upd.shape == (len(g1.eta_robot), 64) and robots.shape == (g1.robots, 3 * 64)
    naive = torch.from_numpy(g1.eta_naive).double()  # type: ignore[attr-defined]
    assert (single[0] >= naive - 1e-4).all()  # predicted delays are never negative


def test_edges_sorted_by_destination_as_a_stable_sort(sample: object) -> None:
    """HEAT's CSR order: every edge of a batch by destination, ties in edge order; radix on
    16-bit keys, robots taken as they come when in order, a full sort otherwise."""
    from cameta_des.eta.tensors import _by_destination

    t = to_tensors([sample, sample])  # type: ignore[list-item]
    assert torch.equal(t.csr_order, torch.argsort(t.edge_index[1], stable=True))
    rng = np.random.default_rng(0)
    for n_floor in (300, 70_000):  # the 16-bit radix and the wide keys
        to_floor = rng.integers(0, n_floor, 5000)
        to_robot = rng.integers(0, 40, 3000)  # out of order
        for robots in (to_robot, np.sort(to_robot)):
            dst = np.concatenate([to_floor, robots + n_floor])
            expected = np.argsort(dst, kind="stable")
            assert np.array_equal(_by_destination(to_floor, robots, n_floor), expected)


def test_edges_into_some_nodes_are_their_rows_of_the_csr(sample: object) -> None:
    """What HEAT reads for some nodes (the planner's changed ones), found from those nodes
    alone, is exactly their rows of the whole graph's CSR, in the order asked, whether found
    by PyTorch operations or in C; also where the eta edges do not come robot by robot (then
    read from the CSR itself)."""
    from dataclasses import replace

    g = sample
    mixed = np.random.default_rng(1).permutation(len(g.eta_robot))  # type: ignore[attr-defined]
    shuffled = replace(g, **{f: getattr(g, f)[mixed] for f in (  # type: ignore[call-overload]
        "eta_robot", "eta_node", "eta_step", "eta_dur", "eta_naive", "eta_label", "eta_mask")})
    rng = np.random.default_rng(0)
    for graphs in ([g, g], [shuffled]):
        t = to_tensors(graphs)  # type: ignore[arg-type]
        n = t.floors + t.robots
        rows = torch.from_numpy(rng.permutation(n)[: n // 3])  # floors and robots, any order
        crow, order, src, row = t.edges_into(rows)
        mine = [t.csr_order[t.csr_crow[v]:t.csr_crow[v + 1]] for v in rows.tolist()]
        assert torch.equal(crow[1:] - crow[:-1], torch.tensor([len(m) for m in mine]))
        assert torch.equal(order, torch.cat(mine))
        assert torch.equal(src, torch.index_select(t.edge_index[0], 0, order))
        assert row is not None and torch.equal(torch.index_select(rows, 0, row),
                                               torch.index_select(t.edge_index[1], 0, order))
        fast = t.edges_into(rows, with_row=False)  # (robot by robot: found in C, heat.c)
        assert (fast[3] is None) == (len(graphs) == 2)  # (shuffled: from the CSR, with rows)
        for mine_, theirs in zip(fast[:3], (crow, order, src), strict=True):
            assert torch.equal(mine_, theirs)


def test_fast_inference_is_the_trained_model(sample: object) -> None:
    """Inference computes HEAT per node (CSR products) and the GRU written out, longest route
    first; training runs PyG's HEATConv. Both must be the same function, and the decoder the
    plain GRUCell recurrence over each robot's route."""
    torch.manual_seed(1)
    model = EtaModel(method="dms")
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():  # some nodes alone, as the predictor asks
        rows = torch.tensor([0, 3, t.floors + 2, t.floors])
        assert torch.allclose(model.eval().nodes(t, rows), model.nodes(t)[rows], atol=1e-5)
    x = model.encode(t)
    n_assoc = int(t.edge_index.shape[1]) - 2 * int(t.eta_attr.shape[0])
    attr = torch.cat([t.eta_attr.new_zeros((n_assoc, EDGE_DIM)), t.eta_attr, t.eta_attr])
    with torch.no_grad():
        reference = model.conv(x, t.edge_index, t.node_type, t.edge_type, attr)
        assert torch.allclose(model.heat(t, model.node_terms(t)), reference, atol=1e-4)
        rows = torch.tensor([1, 2, t.floors + 1])  # a node's terms are its own
        assert torch.allclose(model.node_terms(t, rows).msg, model.node_terms(t).msg[rows],
                              atol=1e-6)
        model.train()
        trained = model(t, teacher=False)
        model.eval()
        fast = model(t, teacher=False)
        assert torch.allclose(fast, trained, atol=1e-3)
        upd, robots = model.embed(t)  # the recurrence as the paper writes it, one robot a row
        h = torch.tanh(model.h0(robots))
        delay = torch.zeros(t.seq.shape[0])
        out = torch.zeros(upd.shape[0])
        for k in range(t.seq.shape[1]):
            idx = t.seq[:, k]
            on = idx >= 0
            h_new = model.cell(torch.cat([upd[idx.clamp(min=0)], delay[:, None]], 1), h)
            step = F.softplus(model.head(h_new).squeeze(1))
            h = torch.where(on[:, None], h_new, h)
            delay = torch.where(on, delay + step, delay)
            out[idx[on]] = delay[on]
    expected = t.eta_naive + out.double() * DELAY_SCALE
    assert torch.allclose(fast, expected, atol=1e-3)


def _counted(name: str, source: str) -> tuple[Callable[..., None], list[object]]:
    """model.py's kernel ``name`` (built from ``source``), wrapped to count its calls."""
    from cameta_des.eta import model as model_module

    real = getattr(model_module, name)
    assert real is not None, f"{source} is not built: run `pip install -e .` again"
    calls: list[object] = []

    def counted(*args: Any) -> None:
        calls.append(args[0])
        real(*args)

    return counted, calls


def test_the_hop_in_c_is_the_pytorch_one(sample: object, monkeypatch: pytest.MonkeyPatch
                                          ) -> None:
    """Inference runs HEAT's hop in C (heat.c), every node or some nodes, as the planner asks;
    it gives :meth:`EtaModel.heat`'s PyTorch operations, the queue features' widths too (and
    without them in the messages); with
    autograd (training's gradients) the PyTorch operations run."""
    from cameta_des.eta import model as model_module

    counted, calls = _counted("fused_hop", "heat.c")
    for queue, messages in (("none", True), ("local", True), ("network", True),
                            ("network", False)):
        torch.manual_seed(5)
        model = EtaModel(method="dms", queue=queue, queue_messages=messages).eval()
        t = to_tensors([sample], queue=queue)  # type: ignore[list-item]
        terms = model.node_terms(t)
        rows = torch.tensor([0, 3, 7, t.floors - 1, t.floors, t.floors + 5])
        for some in (None, rows):
            monkeypatch.setattr(model_module, "fused_hop", None)
            with torch.no_grad():
                slow = model.heat(t, terms, some)
            monkeypatch.setattr(model_module, "fused_hop", counted)
            with torch.no_grad():
                fast = model.heat(t, terms, some)
            assert fast.shape == slow.shape == (len(rows) if some is not None else
                                                t.floors + t.robots, model.heads * model.hidden)
            assert torch.allclose(fast, slow, atol=1e-5, rtol=1e-5)
            assert not torch.allclose(fast, torch.zeros_like(fast))
        assert model.heat(t, terms, rows).requires_grad  # with autograd: not in C
    assert len(calls) == 8  # two calls for each width


def test_decoder_taken_up_half_way_continues_the_recurrence(sample: object) -> None:
    """A robot taken up at step k of its route, from the GRU state and delay the decoder had
    after step k - 1, gives the same predictions from k on as the whole recurrence, and
    decodes only those steps (the predictor resumes robots so)."""
    from cameta_des.eta.model import Resume

    torch.manual_seed(4)
    model = EtaModel(method="dms").eval()
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():
        whole = model.decode(t, teacher=False)
        state = whole.state.new_empty((len(t.eta_naive), model.hidden))
        delay = whole.delay.new_empty(len(t.eta_naive))
        state[whole.edges], delay[whole.edges] = whole.state, whole.delay
        lengths = (t.seq >= 0).sum(1)
        robots = torch.arange(0, t.seq.shape[0], 3)  # every third robot, taken up at
        begin = torch.minimum(torch.arange(len(robots)) % 5, lengths[robots] - 1)  # 0..4
        before = t.seq[robots, (begin - 1).clamp(min=0)]
        later = (begin > 0)[:, None]
        resume = Resume(begin, torch.where(later, state[before], 0.0),
                        torch.where(later[:, 0], delay[before], 0.0))
        part = model.decode(t, teacher=False, robots=robots, resume=resume)
    assert int(begin.max()) == 4 and len(part.edges) == int((lengths[robots] - begin).sum())
    steps = torch.arange(t.seq.shape[1])
    mine = t.seq[robots][steps[None, :] >= begin[:, None]]
    mine = mine[mine >= 0]
    assert set(part.edges.tolist()) == set(mine.tolist())  # only the steps from begin on
    assert torch.allclose(part.out[mine], whole.out[mine], atol=1e-4)
    skipped = torch.ones(len(t.eta_naive), dtype=torch.bool)
    skipped[mine] = False
    assert torch.equal(part.out[skipped], t.eta_naive[skipped])  # the rest: naive
    at = {int(e): i for i, e in enumerate(whole.edges)}
    assert torch.allclose(part.state, whole.state[[at[int(e)] for e in part.edges]], atol=1e-5)


def _recurrences(seed: int, width: int = 64) -> tuple[EtaModel, list[dict[str, Any]]]:
    """A model and ragged recurrences for it (robots longest first, some of them one step
    long; a batch too small to share out and one large enough), on eta edges of random
    attributes, robots and nodes."""
    from types import SimpleNamespace

    torch.manual_seed(seed)
    model = EtaModel(method="ims", hidden=width).eval()
    cases = []
    for robots, longest in ((5, 3), (200, 40), (1200, 25)):
        lengths = torch.randint(1, longest + 1, (robots,)).sort(descending=True).values
        count = torch.bincount(lengths, minlength=longest + 1)
        active = count.flip(0).cumsum(0).flip(0)[1:].tolist()
        rows, floors, n_eta = int(lengths.sum()), 50, int(lengths.sum()) + 7
        t = SimpleNamespace(eta_attr=torch.rand(n_eta, 5), floors=floors,
                            eta_robot=torch.randint(0, robots, (n_eta,)),
                            eta_node=torch.randint(0, floors, (n_eta,)))
        cases.append({"t": t, "h": torch.randn(floors + robots, 3 * width),
                      "edges": torch.randperm(n_eta)[:rows],
                      "state": torch.tanh(torch.randn(robots, width)),
                      "delay": torch.rand(robots), "active": active,
                      "fed": (torch.rand(rows), torch.rand(rows) < 0.5)})
    return model, cases


def _fused(model: EtaModel, case: dict[str, Any], fed: Any
           ) -> tuple[torch.Tensor, torch.Tensor]:
    with torch.no_grad():
        return model._recur_fused(case["t"], case["h"], case["edges"], None, case["state"],
                                  case["delay"], case["active"], fed)


def test_the_fused_recurrence_is_the_pytorch_one() -> None:
    """The decoder's recurrence in C (gru.c, what inference runs: the edge updater, then the
    GRU cell's steps) gives the PyTorch modules' states and delays, with and without the
    actual delays fed back (IMS), at the shipped width and another."""
    from cameta_des.eta.model import fused_recur

    assert fused_recur is not None, "gru.c is not built: run `pip install -e .` again"
    for width in (64, 24):
        model, cases = _recurrences(1, width)
        w_in = model.cell.weight_ih[:, :width].T
        for case in cases:
            for fed in (None, case["fed"]):
                fast = _fused(model, case, fed)
                with torch.no_grad():
                    upd = model.edges(case["t"], case["h"], case["edges"])
                    slow = model._recur(torch.addmm(model.cell.bias_ih, upd, w_in),
                                        case["state"], case["delay"], case["active"], fed)
                assert torch.allclose(fast[0], slow[0], atol=1e-5)
                assert torch.allclose(fast[1], slow[1], atol=1e-5, rtol=1e-5)
        assert not torch.allclose(_fused(model, case, case["fed"])[1],
                                  _fused(model, case, None)[1])  # what is fed back matters


def test_the_fused_recurrence_is_the_same_on_any_number_of_threads() -> None:
    """gru.c shares the robots out among threads: every robot is decoded, by the same
    arithmetic, however many there are (a row missed would keep whatever its memory held)."""
    model, cases = _recurrences(2)
    before = torch.get_num_threads()
    runs = []
    try:
        for threads in (1, 2, 3):
            torch.set_num_threads(threads)
            runs.append(_fused(model, cases[-1], None))
    finally:
        torch.set_num_threads(before)
    for states, delays in runs:
        assert torch.equal(states, runs[0][0]) and torch.equal(delays, runs[0][1])


def test_inference_decodes_in_c_and_training_in_pytorch(sample: object,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """Without autograd (inference: the planner, eval) the decoder runs gru.c; with it
    (training) the PyTorch modules, whose gradients it needs."""
    from cameta_des.eta import model as model_module

    counted, calls = _counted("fused_recur", "gru.c")
    monkeypatch.setattr(model_module, "fused_recur", counted)
    model = EtaModel(method="dms").eval()
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():
        fast = model(t, teacher=False)
    assert len(calls) == 1
    slow = model(t, teacher=False)
    assert len(calls) == 1 and slow.requires_grad
    assert torch.allclose(fast, slow.detach(), atol=1e-3)


def _saved(g: object, tmp_path: Path) -> Path:
    from cameta_des.eta.data import save_graph

    path = tmp_path / "g.npz"
    save_graph(g, path)  # type: ignore[arg-type]
    return path


def test_ims_feeds_back_actual_delays(sample: object) -> None:
    torch.manual_seed(0)
    model = EtaModel(method="ims")
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():
        taught = model(t, teacher=True)
        free = model(t, teacher=False)
    assert not torch.allclose(taught, free)
    assert t.label is not None and t.mask is not None
    assert float(mape(taught, t.label, t.mask)) >= 0.0


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("eta") / "data"
    p = cli("dataset", "--out", str(folder), "--maps", "4", "--robots", "150", "--seed", "5",
            "--jobs", "1")
    assert p.returncode == 0, p.stderr
    return folder


def test_dataset_is_split_by_map_and_reproducible(tiny: Path, tmp_path: Path) -> None:
    manifest = read_manifest(tiny)
    rows = manifest["samples"]
    assert len(rows) == 4 and {r["robots"] for r in rows} == {150}
    by_map: dict[int, set[str]] = {}
    for r in rows:
        by_map.setdefault(r["map_id"], set()).add(r["split"])
    assert all(len(s) == 1 for s in by_map.values())
    again = tmp_path / "again"
    generate(again, plan_specs(1, (150,), 5), 5, jobs=1)
    first = read_manifest(again)["samples"][0]["file"]
    a, b = load_graph(tiny / first), load_graph(again / first)
    assert np.array_equal(a.eta_label, b.eta_label, equal_nan=True)  # type: ignore[arg-type]
    assert not any(p.suffix == ".pkl" for p in tiny.iterdir())


def _flipped(data: bytes) -> bytes:
    """The bytes with 64 of the middle ones inverted."""
    mid = len(data) // 2
    return data[:mid] + bytes(b ^ 0xFF for b in data[mid:mid + 64]) + data[mid + 64:]


def test_a_damaged_dataset_is_named_not_a_crash(tiny: Path, tmp_path: Path) -> None:
    """A manifest that is not one, a sample without its split, a file outside the folder, a
    truncated or junk sample: each one clear error (train, eval); resuming makes a damaged
    sample again."""
    import shutil

    manifest = json.loads((tiny / "manifest.json").read_text())
    first = manifest["samples"][0]

    def damaged(name: str, text: str | None = None, sample: bytes | None = None) -> Path:
        folder = tmp_path / name
        shutil.copytree(tiny, folder)
        if text is not None:
            (folder / "manifest.json").write_text(text)
        if sample is not None:
            (folder / first["file"]).write_bytes(sample)
        return folder

    cases = [
        (damaged("notjson", "{"), "manifest.json: not a readable manifest"),
        (damaged("list", "[1, 2]"), "manifest.json: samples: expected a list of samples"),
        (damaged("nosplit", json.dumps({**manifest, "samples": [
            {k: v for k, v in first.items() if k != "split"}]})), r"samples\[0\]: expected a"),
        (damaged("escape", json.dumps({**manifest, "samples": [
            {**first, "file": "../../../etc/passwd"}]})),
         r"samples\[0\]\.file: expected a file name in the dataset's folder"),
        (damaged("junk", sample=b"not a zip at all"), "not a readable sample"),
        (damaged("cut", sample=(tiny / first["file"]).read_bytes()[:200]),
         "not a readable sample"),
        (damaged("flipped", sample=_flipped((tiny / first["file"]).read_bytes())),
         "not a readable sample"),  # (inside a compressed member: zlib's error)
    ]
    for folder, message in cases:
        with pytest.raises(UserError, match=message):
            list(samples(folder, first["split"]))
    p = cli("eval", "--data", str(tmp_path / "junk"), "--checkpoint",
            str(ROOT / "cameta_des" / "models" / "dms.pt"))
    assert p.returncode == 2 and "not a readable sample" in p.stderr, p.stderr
    untested = damaged("untested", json.dumps({**manifest, "samples": [
        {**r, "split": "train"} for r in manifest["samples"]]}))
    p = cli("eval", "--data", str(untested), "--checkpoint",
            str(ROOT / "cameta_des" / "models" / "dms.pt"))  # (a table of nan, exit 0)
    assert p.returncode == 2 and "the dataset has no test samples" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    cut = tmp_path / "cut"
    generate(cut, plan_specs(4, (150,), 5), 5, jobs=1)  # resumed: made again
    assert load_graph(cut / first["file"]).eta_label.shape == load_graph(
        tiny / first["file"]).eta_label.shape


def test_a_dataset_resumes_only_with_the_settings_it_was_made_with(tiny: Path) -> None:
    before = (tiny / "manifest.json").read_text()
    for flag, value, what in (("--seed", "6", "seed 5, not 6"),
                              ("--robots", "150,300", "fleets [150], not [150, 300]"),
                              ("--noise", "0.01", "noise 0.0, not 0.01"),
                              ("--tile-size", "1", "resolution {'tile_size': 4,")):
        args = {"--seed": "5", "--robots": "150", "--noise": "0", "--jobs": "1", flag: value}
        p = cli("dataset", "--out", str(tiny), "--maps", "4",
                *(x for kv in args.items() for x in kv))
        assert p.returncode == 2 and f"a dataset made with {what}" in p.stderr, p.stderr
    assert (tiny / "manifest.json").read_text() == before


def test_dataset_and_eval_at_cell_level_on_generated_maps_and_a_map_file(
        tmp_path: Path) -> None:
    """At --tile-size 1 every floor node is one cell admitting one robot, the samples on a
    map file are on that map, and eval says the resolution it ran at."""
    room = ROOT / "scenarios" / "maps" / "room-32-32-4.map"
    out = tmp_path / "cell"
    p = cli("dataset", "--out", str(out), "--maps", "2", "--robots", "60", "--seed", "3",
            "--tile-size", "1", "--max-size", "40", "--map", str(room), "--map-runs", "2",
            "--jobs", "1")
    assert p.returncode == 0 and "cell level, 4-connected" in p.stdout, p.stderr
    manifest = read_manifest(out)
    assert manifest["resolution"] == {"tile_size": 1, "capacity": None, "connectivity": 4}
    on_room = [r for r in manifest["samples"] if r["map_file"] is not None]
    assert len(on_room) == 2 and len(manifest["samples"]) == 4
    free = int(load_map(room).free.sum())
    for row in manifest["samples"]:
        g = load_graph(out / row["file"])
        assert g.capacity is not None and (g.capacity == 1).all()
        assert (g.floor_x[:, 0] == 1.0).all()  # each node its one free cell
        if row["map_file"] is not None:
            assert g.floors == free and row["split"] == on_room[0]["split"]
    dms = str(ROOT / "cameta_des" / "models" / "dms.pt")
    p = cli("eval", "--map", str(room), "--tile-size", "1", "--robots", "40", "--checkpoint",
            dms, "--json")
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    assert report["resolution"]["describe"] == "cell level, 4-connected"
    assert {r["method"] for r in report["rows"]} == {"naive", "dms"}
    p = cli("eval", "--data", str(out), "--tile-size", "2", "--checkpoint", dms)
    assert p.returncode == 2 and "only without --data" in p.stderr, p.stderr


def test_dataset_refuses_a_fleet_no_map_has_room_for(tmp_path: Path) -> None:
    p = cli("dataset", "--out", str(tmp_path / "d"), "--maps", "2", "--robots", "250,5000")
    assert p.returncode == 2
    assert "--robots 5000: no generated map of at most 100 x 100 cells" in p.stderr
    assert not (tmp_path / "d").exists()  # nothing simulated


@contextlib.contextmanager
def _one_thread() -> Iterator[None]:
    """Two trainings the same bit for bit need one thread: with two, a parallel sum's order
    (and so its last bits) varies from run to run."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _all_train_but_last(data: Path) -> dict[str, Any]:
    """Every sample of ``data`` trains but the last (a tiny dataset may put none in "val")."""
    manifest = read_manifest(data)
    for r in manifest["samples"]:
        r["split"] = "train" if r is not manifest["samples"][-1] else "val"
    (data / "manifest.json").write_text(json.dumps(manifest))
    return manifest


def test_tiny_training_lowers_the_loss_and_evaluates(tiny: Path, tmp_path: Path) -> None:
    manifest = _all_train_but_last(tiny)
    out = tmp_path / "tiny.pt"
    card = train(tiny, out, "dms", epochs=6, seed=0, warmup=3, log=lambda s: None)
    huber = [h["train_loss"] for h in card["history"] if h["loss"] == "huber"]
    later = [h["train_loss"] for h in card["history"] if h["loss"] == "mape"]
    assert len(huber) == 3 and len(later) == 3
    assert huber[-1] < huber[0] and later[-1] <= later[0]
    for suffix in (".pt", ".png", ".json", ".md"):
        assert out.with_suffix(suffix).is_file()
    model = load_model(out)
    rows = table(((150, load_graph(tiny / r["file"])) for r in manifest["samples"]),
                 {"dms": model})
    methods = {(r["method"], r["robots"]) for r in rows}
    assert methods == {("naive", 150), ("naive", "average"), ("dms", 150), ("dms", "average")}
    # resuming after the last epoch trains nothing more and keeps the history
    again = train(tiny, out, "dms", epochs=6, seed=0, warmup=3, resume=True, log=lambda s: None)
    assert again["history"] == card["history"]


def test_a_resumed_training_run_ends_as_the_unbroken_run(tiny: Path, tmp_path: Path) -> None:
    """Stopped after epoch 2 and resumed to 4, a run ends with the weights of a 4-epoch run
    (each epoch's sample order comes from the seed and the epoch, not from a generator the
    interruption would restart)."""
    _all_train_but_last(tiny)
    quiet = {"seed": 0, "warmup": 3, "log": lambda s: None}
    with _one_thread():
        train(tiny, tmp_path / "whole.pt", "dms", epochs=4, **quiet)
        train(tiny, tmp_path / "broken.pt", "dms", epochs=2, **quiet)
        train(tiny, tmp_path / "broken.pt", "dms", epochs=4, resume=True, **quiet)
    whole = torch.load(tmp_path / "whole.pt", weights_only=True)["state_dict"]
    broken = torch.load(tmp_path / "broken.pt", weights_only=True)["state_dict"]
    assert whole.keys() == broken.keys()
    assert all(torch.equal(whole[k], broken[k]) for k in whole)


def test_average_saves_the_mean_of_the_last_epochs_weights(tiny: Path, tmp_path: Path) -> None:
    """``average=2``: the checkpoint is the mean of epochs 3 and 4's weights (those of an
    unaveraged run of the same seed, stopped after each), validated and carded as such; a
    resumed run whose state lacks the epochs to average is refused with a clear error."""
    _all_train_but_last(tiny)
    quiet = {"seed": 0, "warmup": 3, "log": lambda s: None}
    with _one_thread():
        train(tiny, tmp_path / "plain.pt", "dms", epochs=3, **quiet)
        third = torch.load(tmp_path / "plain.pt", weights_only=True)["state_dict"]
        train(tiny, tmp_path / "plain.pt", "dms", epochs=4, resume=True, **quiet)
        fourth = torch.load(tmp_path / "plain.pt", weights_only=True)["state_dict"]
        card = train(tiny, tmp_path / "mean.pt", "dms", epochs=4, average=2, **quiet)
    mean = torch.load(tmp_path / "mean.pt", weights_only=True)
    assert mean["meta"] == {"epochs": 4, "averaged": 2, "resolution": {
        "tile_size": 4, "capacity": None, "connectivity": 4}}  # (the dataset's)
    w = mean["state_dict"]
    assert all(torch.allclose(w[k], (third[k] + fourth[k]) / 2, atol=1e-6) for k in w)
    assert not all(torch.equal(w[k], fourth[k]) for k in w)
    assert card["averaged"]["epochs"] == [3, 4]
    assert card["val_mape"] == card["averaged"]["val_mape"] != card["final"]["val_mape"]
    assert "the mean of epochs 3-4's weights" in (tmp_path / "mean.md").read_text()
    with pytest.raises(UserError, match="--average 3 needs the weights of the last 3 epochs"):
        train(tiny, tmp_path / "plain.pt", "dms", epochs=4, resume=True, average=3, **quiet)


def test_the_arrival_weight_adds_the_arrivals_to_the_loss(tiny: Path, tmp_path: Path) -> None:
    """The arrivals the loss weighs are every robot's last edge, and weighing them changes
    what the MAPE epochs learn (and the card says so)."""
    from cameta_des.eta.train import _goal_edges

    graph = load_graph(tiny / read_manifest(tiny)["samples"][0]["file"])
    assert _goal_edges(to_tensors([graph])).tolist() == graph.goal_edges().tolist()
    quiet = {"seed": 0, "warmup": 3, "log": lambda s: None}
    with _one_thread():
        plain = train(tiny, tmp_path / "plain.pt", "dms", epochs=4, **quiet)
        weighed = train(tiny, tmp_path / "weighed.pt", "dms", epochs=4, arrival_weight=2.0,
                        **quiet)
    assert plain["training"]["arrival_weight"] == 0.0
    assert weighed["training"]["arrival_weight"] == 2.0
    assert [h["arrival_weight"] for h in weighed["history"]] == [0.0, 0.0, 0.0, 2.0]
    a = torch.load(tmp_path / "plain.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "weighed.pt", weights_only=True)["state_dict"]
    assert not all(torch.equal(a[k], b[k]) for k in a)
    huber = [h["train_loss"] for h in weighed["history"][:3]]
    assert huber == [h["train_loss"] for h in plain["history"][:3]]  # the warm-up is the same


def test_train_warmup_as_long_as_the_run_trains_on_the_huber_loss_alone(
        tiny: Path, tmp_path: Path) -> None:
    """``cameta-des train --warmup N`` with N >= --epochs: every epoch is a Huber epoch (what
    an IMS model needs: under MAPE it collapses to the naive times), and the card says so; a
    shorter warm-up hands over to MAPE."""
    _all_train_but_last(tiny)
    exe = [sys.executable, "-m", "cameta_des.cli.main", "train", "--data", str(tiny),
           "--method", "ims", "--epochs", "2"]
    for warmup, losses in (("2", ["huber", "huber"]), ("1", ["huber", "mape"])):
        out = tmp_path / f"ims-{warmup}.pt"
        p = subprocess.run([*exe, "--warmup", warmup, "--out", str(out)], capture_output=True,
                           text=True, cwd=ROOT, timeout=300)
        assert p.returncode == 0, p.stderr
        card = json.loads(out.with_suffix(".json").read_text())
        assert [h["loss"] for h in card["history"]] == losses
        assert card["training"]["warmup_huber_epochs"] == int(warmup)
        huber_only = warmup == "2"
        assert card["training"]["loss"] == ("Huber on the delays (seconds / 100)" if huber_only
                                            else "MAPE")
        md = out.with_suffix(".md").read_text()
        assert ("every epoch Huber" in md) == huber_only
        assert 0 <= card["naive_val_mape"] < 1 and f"{100 * card['naive_val_mape']:.2f} %" in md


def test_training_without_a_validation_split_says_so_not_nan(tiny: Path, tmp_path: Path) -> None:
    import shutil

    data = tmp_path / "data"
    shutil.copytree(tiny, data)
    manifest = read_manifest(data)
    for r in manifest["samples"]:
        r["split"] = "train"
    (data / "manifest.json").write_text(json.dumps(manifest))
    p = subprocess.run([sys.executable, "-m", "cameta_des.cli.main", "train", "--data",
                        str(data), "--epochs", "1", "--hidden", "8", "--out",
                        str(tmp_path / "m.pt")], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert "validation MAPE not measured (the dataset has no validation split)" in p.stdout
    assert "nan" not in p.stdout


def test_train_hidden_sets_the_width_and_a_resume_must_keep_it(tiny: Path, tmp_path: Path
                                                                ) -> None:
    """``--hidden`` is the width of every layer, saved in the checkpoint (so it loads and
    predicts); resuming that run with another width is refused with a clear message."""
    _all_train_but_last(tiny)
    out = tmp_path / "narrow.pt"
    exe = [sys.executable, "-m", "cameta_des.cli.main", "train", "--data", str(tiny),
           "--out", str(out)]
    p = subprocess.run([*exe, "--epochs", "1", "--hidden", "8"], capture_output=True,
                       text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    model = load_model(out)
    assert model.hidden == 8 and model.cell.hidden_size == 8
    graph = load_graph(tiny / read_manifest(tiny)["samples"][0]["file"])
    with torch.no_grad():
        pred = model(to_tensors([graph]), teacher=False)
    assert pred.shape == graph.eta_naive.shape and bool(torch.isfinite(pred).all())
    p = subprocess.run([*exe, "--epochs", "2", "--hidden", "16", "--resume"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 2 and "resume it with --hidden 8" in p.stderr, p.stderr


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc",
                    reason="the predictor tunes glibc's malloc (mallopt): Linux with glibc only")
def test_freed_tensor_memory_is_reused_without_page_faults() -> None:
    """The predictor sets glibc's malloc to keep freed blocks: tensors made and freed over and
    over touch fresh pages only the first time (by default every ~5 MB tensor is mapped anew)."""
    code = """
import resource, torch
from cameta_des.eta.predict import EtaPredictor
from cameta_des.eta.model import EtaModel
from cameta_des.eta.graph import StaticLayer
import numpy as np
EtaPredictor(EtaModel(), StaticLayer(np.zeros((1, 10), np.float32), np.zeros((2, 0), np.int64)))
torch.ones(1)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    held = [torch.ones(1_250_000 + 1000 * k) for k in range(20)]
    del held
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    pages = 20 * 1_260_000 * 4 // 4096  # one round of tensors
    assert int(out.stdout) < 2 * pages  # the first round only (about 20 x that by default)


def _saved_and_loaded(model: EtaModel, path: Path) -> EtaModel:
    save_model(model, path)
    return load_model(path)


def test_a_model_without_route_load_ignores_it_and_loads_back(sample: object, tiny: Path,
                                                            tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = _saved_and_loaded(EtaModel(route_load=False), tmp_path / "m.pt")
    assert not model.route_load and model.enc_robot[0].in_features == 2
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():
        before = model(t, teacher=False)
        t.x_robot[:, 1] += 1.0  # another route load: nothing changes
        assert torch.equal(model(t, teacher=False), before)
        t.x_robot[:, 2] += 1.0  # another density: predictions change
        assert not torch.equal(model(t, teacher=False), before)
    state = tmp_path / "run.pt"  # a run resumed with the other setting is refused
    torch.save({"config": model.config(), "state_dict": {}}, state.with_name("run.pt.state"))
    with pytest.raises(UserError, match="a run with --no-route-load"):
        train(tiny, state, "dms", epochs=1, resume=True, log=lambda s: None)


def test_a_model_with_the_queue_features_reads_them_and_loads_back(sample: object, tiny: Path,
                                                                 tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = _saved_and_loaded(EtaModel(queue="local"), tmp_path / "q.pt")
    assert model.queue == "local" and model.enc_eta[0].in_features == EDGE_DIM + 2
    t = to_tensors([sample], queue="local")  # type: ignore[list-item]
    assert t.eta_attr[:, EDGE_DIM:].any()  # the sample queues somewhere
    with torch.no_grad():
        before = model(t, teacher=False)
        t.eta_attr[:, EDGE_DIM:] += 0.5  # other waits: other predictions
        assert not torch.equal(model(t, teacher=False), before)
    old = tmp_path / "old.pt"  # a checkpoint from before the queue features: without them
    save_model(EtaModel(), old)
    blob = torch.load(old, weights_only=True)
    del blob["config"]["queue"]
    torch.save(blob, old)
    assert load_model(old).queue == "none"
    blob["config"]["queue"] = True  # one from before the network: True, the waits at a node
    torch.save(blob, old)
    with pytest.raises(UserError, match="another version of the ETA model's inputs"):
        load_model(old)  # (read as "local": two more edge features than its weights have)
    blob["config"]["queue"] = "rounds"  # a kind this version does not know
    torch.save(blob, old)
    with pytest.raises(UserError,
                       match="expected one of none, local, network, replay, network-replay, "
                             "found 'rounds'"):
        load_model(old)
    state = tmp_path / "run.pt"  # a run resumed without the queue features is refused
    torch.save({"config": model.config(), "state_dict": {}}, state.with_name("run.pt.state"))
    with pytest.raises(UserError, match="a run with --queue local; resume it with --queue local"):
        train(tiny, state, "dms", epochs=1, resume=True, log=lambda s: None)


def test_queue_features_kept_out_of_the_messages_reach_only_the_decoder(
        sample: object, tiny: Path, tmp_path: Path) -> None:
    """``queue_messages=False``: HEAT's messages read the edge attributes without the queue
    features (the node outputs do not move with them; the predictions do), in training's
    PyG layer and inference's hop alike; the setting loads back and a resumed run keeps it."""
    torch.manual_seed(3)
    model = _saved_and_loaded(EtaModel(queue="network", queue_messages=False), tmp_path / "n.pt")
    assert not model.queue_messages and model.message_cols == EDGE_DIM
    assert model.enc_eta[0].in_features == EDGE_DIM + 4  # the decoder's side reads them
    t = to_tensors([sample], queue="network")  # type: ignore[list-item]
    assert t.eta_attr[:, EDGE_DIM:].any()  # the sample queues somewhere
    with torch.no_grad():
        nodes, before = model.nodes(t), model(t, teacher=False)
        model.train()
        assert torch.allclose(model.nodes(t), nodes, atol=1e-4)  # PyG's layer: the same
        assert torch.allclose(model(t, teacher=False), before, atol=1e-3)
        model.eval()
        t.eta_attr[:, EDGE_DIM:] += 0.5  # other queue features
        assert torch.equal(model.nodes(t), nodes)
        assert not torch.allclose(model(t, teacher=False), before, atol=1e-3)
    assert EtaModel(queue="none", queue_messages=False).queue_messages  # nothing to keep out
    state = tmp_path / "run.pt"  # a run resumed with the queue features in the messages
    torch.save({"config": model.config(), "state_dict": {}}, state.with_name("run.pt.state"))
    with pytest.raises(UserError, match="resume it with --no-queue-messages"):
        train(tiny, state, "dms", epochs=1, resume=True, queue="network", log=lambda s: None)


def test_checkpoint_loading_rejects_a_pickled_module(tmp_path: Path) -> None:
    model = EtaModel()
    good = tmp_path / "good.pt"
    save_model(model, good)
    loaded = load_model(good)
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(),
                                                 loaded.state_dict().values(), strict=True))
    bad = tmp_path / "bad.pt"
    torch.save(model, bad)  # the whole module, pickled: code, not weights
    with pytest.raises(UserError, match=r"not a cameta-des checkpoint.*pickled objects"):
        load_model(bad)
    text = tmp_path / "notes.pt"
    text.write_text("not weights")
    with pytest.raises(UserError, match=r"not a cameta-des checkpoint.*not a PyTorch file"):
        load_model(text)
    with pytest.raises(UserError, match="no such checkpoint"):
        load_model(tmp_path / "missing.pt")


def test_building_a_model_leaves_no_file_in_the_temporary_folder(tmp_path: Path) -> None:
    # PyG writes the layer's rendered ``propagate`` to a file there and keeps it; a model
    # built in a fresh process must still predict once its file is gone
    code = ("from cameta_des.eta.model import EtaModel\n"
            "from cameta_des.eta.graph import StaticLayer, build_graph\n"
            "from cameta_des.eta.tensors import to_tensors\n"
            "from types import SimpleNamespace\n"
            "import numpy as np\n"
            "static = StaticLayer(np.ones((3, 10), np.float32),\n"
            "                     np.array([[0, 1, 1, 2], [1, 0, 2, 1]]))\n"
            "route = SimpleNamespace(nodes=[0, 1, 2], node_cost=[0.0, 4.0, 4.0])\n"
            "t = to_tensors([build_graph(static, [route], [1.0])])\n"
            "print(EtaModel().eval()(t).shape[0])\n")
    env = dict(os.environ, TMPDIR=str(tmp_path))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["3"]
    assert list(tmp_path.iterdir()) == []


def test_eval_command_prints_the_table(tmp_path: Path) -> None:
    ckpt = tmp_path / "m.pt"
    save_model(EtaModel(method="ims"), ckpt)
    env = dict(os.environ, CAMETA_DES_LOGS=str(tmp_path))
    p = cli("eval", "--checkpoint", str(ckpt), "--maps", "1", "--robots", "120", "--json",
            env=env)
    assert p.returncode == 0, p.stderr
    rows = json.loads(p.stdout)["rows"]
    assert {r["method"] for r in rows} == {"naive", "ims"}
    assert all({"method", "robots", "rmse", "mape", "mae", "n"} <= set(r) for r in rows)
    p = cli("eval", "--checkpoint", str(tmp_path / "nope.pt"), env=env)
    assert p.returncode == 2 and "no such checkpoint" in p.stderr
    # models of one method and one file name are told apart (by name, then by path)
    twins = [ckpt, tmp_path / "b" / "m.pt", tmp_path / "c" / "m.pt"]
    for path in twins[1:]:
        path.parent.mkdir()
        save_model(EtaModel(method="ims"), path)
    p = cli("eval", *(f"--checkpoint={path}" for path in twins), "--maps", "1", "--robots",
            "120", "--json", env=env)
    assert p.returncode == 0, p.stderr
    labels = {r["method"] for r in json.loads(p.stdout)["rows"]}
    assert labels == {"naive", "ims", "ims:m", f"ims:{twins[2]}"}
    p = cli("eval", "--checkpoint", str(ckpt), "--checkpoint", str(ckpt), env=env)
    assert p.returncode == 2 and "a file given twice" in p.stderr
    # smaller held-out maps: the same fleet, denser; a fleet no map has room for is refused
    p = cli("eval", "--checkpoint", str(ckpt), "--maps", "1", "--robots", "120,400",
            "--max-size", "30", "--json", env=env)
    assert p.returncode == 2 and "--robots 400: no generated map of at most 30 x 30" in p.stderr
    p = cli("eval", "--checkpoint", str(ckpt), "--maps", "1", "--robots", "120",
            "--max-size", "30", "--json", env=env)
    assert p.returncode == 0, p.stderr
    dense = {r["method"]: r for r in json.loads(p.stdout)["rows"] if r["robots"] == 120}
    sparse = {r["method"]: r for r in rows if r["robots"] == 120}
    assert dense["naive"]["n"] == 120 and dense["naive"]["mape"] > sparse["naive"]["mape"]


@pytest.mark.parametrize(("route_load", "queue", "messages", "n"), [
    (True, "none", True, 150), (False, "none", True, 150), (False, "local", True, 150),
    (False, "network", True, 150), (False, "network", False, 300),
    (False, "replay", False, 300)])
def test_predictor_equals_full_passes_and_decodes_only_what_changes(
        route_load: bool, queue: str, messages: bool, n: int) -> None:
    """The planner's predictor: four candidates for one robot in one batch, decoding only the
    robots a candidate can reach, give the same ETAs as a full pass per candidate; after a
    commit, the next robot's prediction starts from the committed fleet's and still agrees.
    A model without the robots' route load reaches fewer robots, and is as exact; so is one
    that reads the queue features, and one whose messages do not carry them (it decodes
    fewer edges than one whose messages do; 300 robots: a candidate there delays robots that
    delay others, away from its route, and only the decoder sees it)."""
    from cameta_des.bench import standard_scenario
    from cameta_des.eta.features import features, features_swapped
    from cameta_des.eta.graph import with_robot
    from cameta_des.eta.predict import EtaPredictor
    from cameta_des.planner.candidates import candidate_routes
    from cameta_des.runner import prepare
    from cameta_des.scenario import scenario_from_dict

    prep = prepare(scenario_from_dict(standard_scenario(n, 40, 2)))
    torch.manual_seed(2)
    def strong(model: EtaModel) -> EtaModel:
        with torch.no_grad():  # robot features that matter: a missed change shows
            model.enc_robot[0].weight.mul_(50.0)
            model.enc_eta[0].weight[:, 5:].mul_(50.0)  # and so do the queue's
        return model

    model = strong(EtaModel(route_load=route_load, queue=queue, queue_messages=messages).eval())
    static = StaticLayer.of(prep.tiles)
    routes = list(prep.routes)
    prio = [-r.cost for r in routes]

    def detours(i: int) -> list[object]:
        out = candidate_routes(prep.router, prep.tiles, routes[i].cells[0], routes[i].cells[-1],
                               4)
        assert len(out) == 4 and out[0].nodes == routes[i].nodes
        return out  # type: ignore[return-value]

    def full(ids: list[int], fleet: dict[int, object], cand: object, p: float) -> np.ndarray:
        legs = [fleet[i] for i in ids]
        g = with_robot(build_graph(static, legs, [prio[i] for i in ids]), cand, p)  # type: ignore[arg-type]
        g.fleet = n
        with torch.no_grad():
            return model(to_tensors([g], queue=queue), teacher=False).numpy()[g.goal_edges()]

    predictor = EtaPredictor(model, static)
    cands = detours(n - 2)
    base = build_graph(static, routes[:n - 2], prio[:n - 2])
    first = with_robot(base, cands[0], prio[n - 2])  # type: ignore[arg-type]
    common = len(base.eta_node)
    for cand in cands:  # a candidate's features, counted again only where it goes
        g = with_robot(base, cand, prio[n - 2])  # type: ignore[arg-type]
        slow = features(g, queue)
        for ref in (base, first):  # from the fleet without the robot, or with it elsewhere
            fast = features_swapped(features(ref, queue)[0], ref, g, common, queue=queue)
            assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])
        # somebody queues: the queue features are put to the test
        assert queue == "none" or slow[0][:, EDGE_DIM:].any()
    # the last robot but one is dispatched, the others (the last still on its shortest
    # route) in id order
    others = [i for i in range(n) if i != n - 2]
    got = predictor.predict([routes[i] for i in others], [prio[i] for i in others], cands,
                            prio[n - 2], fleet=n, ids=others, robot_id=n - 2)
    assert got.arrival.shape == (4, n) and not got.base_reused
    assert got.decoded[0] == n and min(got.decoded[1:]) < n  # some out of reach
    assert got.decoded_edges[0] == sum(len(routes[i].nodes) for i in others) + len(cands[0].nodes)
    if not route_load:  # the same question to a model with it: more robots within reach
        torch.manual_seed(2)
        wide = EtaPredictor(EtaModel().eval(), static).predict(
            [routes[i] for i in others], [prio[i] for i in others], cands, prio[n - 2],
            fleet=n, ids=others, robot_id=n - 2)
        assert sum(got.decoded[1:]) < sum(wide.decoded[1:])
    if not messages:  # the same question to a model whose messages carry the queue features
        torch.manual_seed(2)
        loud = EtaPredictor(strong(EtaModel(route_load=False, queue=queue).eval()),
                            static).predict([routes[i] for i in others],
                                            [prio[i] for i in others], cands, prio[n - 2],
                                            fleet=n, ids=others, robot_id=n - 2)
        assert sum(got.decoded_edges[1:]) < sum(loud.decoded_edges[1:])
    start = dict(enumerate(routes))
    for c, cand in enumerate(cands):
        expected = full(others, start, cand, prio[n - 2])
        assert np.allclose(got.arrival[c], expected, atol=1e-3)
        assert got.naive[c, -1] == pytest.approx(cand.cost)  # type: ignore[attr-defined]
    predictor.commit(2)  # robot n - 2 goes on its third candidate; robot n - 1 is next
    fleet = {**{i: routes[i] for i in range(n)}, n - 2: cands[2]}
    others = list(range(n - 1))
    nxt = detours(n - 1)
    again = predictor.predict([fleet[i] for i in others], [prio[i] for i in others], nxt,
                              prio[n - 1], fleet=n, ids=others, robot_id=n - 1)
    assert again.base_reused and again.decoded[0] == 0  # the committed fleet, rearranged
    for c, cand in enumerate(nxt):
        expected = full(others, fleet, cand, prio[n - 1])
        assert np.allclose(again.arrival[c], expected, atol=1e-3)
    predictor.commit(0)  # robot n - 1 on its first candidate; then robot 7 changes its route
    other = candidate_routes(prep.router, prep.tiles, routes[7].cells[0], routes[7].cells[-1], 2)
    assert other[1].nodes != routes[7].nodes
    fleet = {**fleet, n - 1: nxt[0], 7: other[1]}
    others = [i for i in range(n) if i != n - 2]
    changed = predictor.predict([fleet[i] for i in others], [prio[i] for i in others],
                                [cands[2]], prio[n - 2], fleet=n, ids=others, robot_id=n - 2)
    assert not changed.base_reused and changed.decoded[0] == n  # not the committed fleet
    assert np.allclose(changed.arrival[0], full(others, fleet, cands[2], prio[n - 2]), atol=1e-3)


def test_a_prediction_runs_pytorch_on_one_thread_and_its_recurrence_on_all(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The planner's predictor runs PyTorch's operations on one thread and gives PyTorch's
    threads to the recurrence in C, then hands them back to PyTorch (also when it fails)."""
    from cameta_des.bench import standard_scenario
    from cameta_des.eta import model as model_module
    from cameta_des.eta.predict import EtaPredictor
    from cameta_des.planner.candidates import candidate_routes
    from cameta_des.runner import prepare
    from cameta_des.scenario import scenario_from_dict

    real = model_module.fused_recur
    assert real is not None, "gru.c is not built: run `pip install -e .` again"
    seen: list[tuple[int, int]] = []

    def watched(*args: Any) -> None:
        seen.append((torch.get_num_threads(), args[-1]))  # PyTorch's, the recurrence's
        real(*args)

    monkeypatch.setattr(model_module, "fused_recur", watched)
    prep = prepare(scenario_from_dict(standard_scenario(60, 30, 3)))
    routes = list(prep.routes)
    prio = [-r.cost for r in routes]
    cands = candidate_routes(prep.router, prep.tiles, routes[0].cells[0], routes[0].cells[-1], 3)
    predictor = EtaPredictor(EtaModel().eval(), StaticLayer.of(prep.tiles))
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(3)
        predictor.predict(routes[1:], prio[1:], cands, prio[0])
        assert seen and all(s == (1, 3) for s in seen)
        assert torch.get_num_threads() == 3  # handed back
        with pytest.raises(IndexError):
            predictor.predict(routes[1:], prio[1:], [], prio[0])  # no candidate: it fails
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)


def test_checkpoint_shapes_and_config_are_checked_before_the_model_is_made(
        tmp_path: Path) -> None:
    """A config asking for a huge model, a weight of another shape, a config that is not one,
    code in a pickle of any protocol: each one clear error, nothing allocated first."""
    import os
    import pickle
    import resource

    good = tmp_path / "good.pt"
    save_model(EtaModel(hidden=8), good)
    blob = torch.load(good, weights_only=True)

    def refused(name: str, change: Any, message: str) -> None:
        b = {"config": dict(blob["config"]), "state_dict": dict(blob["state_dict"])}
        change(b)
        path = tmp_path / name
        torch.save(b, path)
        with pytest.raises(UserError, match=message):
            load_model(path)

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    refused("huge.pt", lambda b: b["config"].update(hidden=20_000),
            r"config.hidden: expected an integer from 1 to 4096, found 20000")
    refused("wide.pt", lambda b: b["config"].update(hidden=4000),
            r"state_dict.enc_floor.0.weight: expected shape \[4000, 10\] for its config, "
            r"found shape \[8, 10\]")
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss < 200_000  # kB: no model
    refused("heads.pt", lambda b: b["config"].update(heads="3"), "config.heads: expected an")
    refused("method.pt", lambda b: b["config"].update(method="xyz"), "method must be 'dms'")
    refused("gone.pt", lambda b: b["state_dict"].pop("head.bias"),
            "state_dict.head.bias: expected shape .* found missing")
    refused("extra.pt", lambda b: b["state_dict"].update(spare=torch.zeros(1)),
            "state_dict.spare: a weight this version's ETA model does not have")
    refused("unknown.pt", lambda b: b["config"].update(dropout=0.1),
            "config.dropout: a setting this version's ETA model does not have")
    refused("sparse.pt", lambda b: b["state_dict"].update(
        {"head.bias": b["state_dict"]["head.bias"].to_sparse()}),
        "state_dict.head.bias: expected shape .* found a sparse_coo tensor")

    def diverged(b: dict[str, Any]) -> None:
        b["state_dict"]["head.bias"] = torch.full_like(b["state_dict"]["head.bias"], math.nan)

    refused("nan.pt", diverged, "state_dict.head.bias: expected finite weights, found nan")

    class Code:
        def __reduce__(self) -> tuple[Any, ...]:
            return (os.system, (f"touch {tmp_path / 'ran'}",))

    for protocol in (2, 4):
        evil = tmp_path / f"evil{protocol}.pt"
        evil.write_bytes(pickle.dumps(Code(), protocol=protocol))
        with pytest.raises(UserError, match="it holds pickled objects or code"):
            load_model(evil)
    assert not (tmp_path / "ran").exists()
    with pytest.raises(UserError, match="expected a checkpoint file, found a folder"):
        load_model(tmp_path)
