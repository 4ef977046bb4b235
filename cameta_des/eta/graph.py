"""The spatio-temporal heterogeneous graph of the ETA model (paper, "Graph representation").

Node types: ``floor`` (one per floor node of the tile graph: its static features) and
``robot`` (its priority). Edge types: ``association`` (floor -> floor, the tile graph's edges
with their self-loops, no features), ``eta`` (robot -> every floor node on its route, one per
visit: duration in the node, naive time of leaving it, timestamp = position along the route)
and ``reverse`` (floor -> robot, the same pairs: so robots hear about the tiles they will cross;
HEAT's messages only reach the destination node). The static layer (floor nodes, association
edges) is built once per map. Each eta edge also carries the *load* of its node during the
robot's stay (see :func:`eta_load`).

For ``HEATConv`` every node lives in one index space, floors first (``0 .. F-1``) then robots
(``F .. F+R-1``), and every edge carries a 4-wide attribute (zeros on association edges).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from ..routing import Route
from ..tiles import TileGraph

ASSOCIATION, ETA, REVERSE = 0, 1, 2
FLOOR, ROBOT = 0, 1
TIME_SCALE = 100.0  # seconds -> model units
STEP_SCALE = 50.0  # route positions -> model units
PRIORITY_SCALE = 100.0


@dataclass(frozen=True)
class StaticLayer:
    """Floor nodes and association edges of one map (built once)."""

    floor_x: npt.NDArray[np.float32]  # (F, 10)
    assoc: npt.NDArray[np.int64]  # (2, A) source, destination

    @classmethod
    def of(cls, tiles: TileGraph) -> StaticLayer:
        return cls(tiles.features.astype(np.float32), tiles.edges.T.astype(np.int64).copy())


@dataclass
class EtaGraph:
    """One state: a static layer plus every robot's route as eta edges (numpy, on disk).

    ``eta_robot[e]``, ``eta_node[e]``: the edge's robot and floor node; ``eta_step[e]``: its
    position on the robot's route (0 = the node it stands in); ``eta_dur[e]``: naive seconds
    in the node; ``eta_naive[e]``: naive time of leaving it (seconds from now). Labels, when
    known: ``eta_label[e]`` the simulated time of leaving it, ``eta_mask[e]`` whether known.
    """

    floor_x: npt.NDArray[np.float32]
    assoc: npt.NDArray[np.int64]
    robot_prio: npt.NDArray[np.float32]
    eta_robot: npt.NDArray[np.int64]
    eta_node: npt.NDArray[np.int64]
    eta_step: npt.NDArray[np.int64]
    eta_dur: npt.NDArray[np.float32]
    eta_naive: npt.NDArray[np.float32]
    eta_label: npt.NDArray[np.float32] | None = None
    eta_mask: npt.NDArray[np.bool_] | None = None

    @property
    def floors(self) -> int:
        return len(self.floor_x)

    @property
    def robots(self) -> int:
        return len(self.robot_prio)

    def goal_edges(self) -> npt.NDArray[np.int64]:
        """The last eta edge of every robot (its arrival at the goal)."""
        last = np.full(self.robots, -1, dtype=np.int64)
        order = np.lexsort((self.eta_step, self.eta_robot))
        rob = self.eta_robot[order]
        ends = np.flatnonzero(np.r_[rob[1:] != rob[:-1], True])
        last[rob[ends]] = order[ends]
        return last


def build_graph(static: StaticLayer, routes: Sequence[Route], priorities: Sequence[float],
                inv_speed: float = 1.0, start_s: Sequence[float] | None = None) -> EtaGraph:
    """The graph of robots on ``routes`` (each starting in its route's first node now, or
    ``start_s[i]`` seconds from now) with their priorities."""
    prio = np.asarray(priorities, dtype=np.float32)
    if not routes:
        return EtaGraph(static.floor_x, static.assoc, prio, *_concat([]))
    counts = np.fromiter((len(r.nodes) for r in routes), dtype=np.int64, count=len(routes))
    robot = np.repeat(np.arange(len(routes)), counts)
    first = np.cumsum(counts) - counts  # each robot's first edge
    node = np.fromiter(itertools.chain.from_iterable(r.nodes for r in routes), np.int64)
    cost = np.fromiter(itertools.chain.from_iterable(r.node_cost for r in routes),
                       np.float64) * inv_speed
    total = np.cumsum(cost)
    before = np.r_[0.0, total][first]  # cumulative cost up to each robot's first edge
    t0 = np.zeros(len(routes)) if start_s is None else np.asarray(start_s, dtype=np.float64)
    naive = total - before[robot] + t0[robot]
    step = np.arange(len(node)) - first[robot]
    return EtaGraph(static.floor_x, static.assoc, prio, robot, node, step,
                    cost.astype(np.float32), naive.astype(np.float32))


def with_robot(graph: EtaGraph, route: Route, priority: float, inv_speed: float = 1.0,
               start_s: float = 0.0) -> EtaGraph:
    """``graph`` plus one more robot (the last) on ``route``: the other robots' edges keep
    their indices."""
    parts = [(graph.eta_robot, graph.eta_node, graph.eta_step, graph.eta_dur, graph.eta_naive),
             _route_edges(graph.robots, route, inv_speed, start_s)]
    return EtaGraph(graph.floor_x, graph.assoc,
                    np.append(graph.robot_prio, np.float32(priority)), *_concat(parts))


_Edges = tuple[npt.NDArray[Any], ...]


def _route_edges(i: int, route: Route, inv_speed: float, t0: float) -> _Edges:
    cost = np.asarray(route.node_cost, dtype=np.float64) * inv_speed
    k = len(route.nodes)
    return (np.full(k, i, dtype=np.int64), np.asarray(route.nodes, dtype=np.int64),
            np.arange(k, dtype=np.int64), cost.astype(np.float32),
            (t0 + np.cumsum(cost)).astype(np.float32))


def _concat(parts: Sequence[_Edges]) -> _Edges:
    types = (np.int64, np.int64, np.int64, np.float32, np.float32)
    if not parts:
        return tuple(np.zeros(0, dt) for dt in types)
    return tuple(np.concatenate([p[j] for p in parts]).astype(dt, copy=False)
                 for j, dt in enumerate(types))


@dataclass
class Tensors:
    """An :class:`EtaGraph` (or a batch of them) ready for the model."""

    x_floor: torch.Tensor  # (F, 10)
    x_robot: torch.Tensor  # (R, ROBOT_DIM) priority, route load, fleet density
    eta_attr: torch.Tensor  # (E, 4) normalised duration, naive leave time, step, load
    edge_index: torch.Tensor  # (2, A + 2E) in the joint index space
    edge_type: torch.Tensor  # (A + 2E,)
    node_type: torch.Tensor  # (F + R,)
    eta_robot: torch.Tensor  # (E,) robot index (0..R-1)
    eta_node: torch.Tensor  # (E,) floor index
    eta_naive: torch.Tensor  # (E,) seconds
    seq: torch.Tensor  # (R, L) eta edge of each robot at each step, -1 past its end
    label: torch.Tensor | None
    mask: torch.Tensor | None
    graph_of_robot: torch.Tensor  # (R,) which graph of the batch
    csr_order: torch.Tensor  # (A + 2E,) the edges sorted by destination (stable)
    csr_crow: torch.Tensor  # (F + R + 1,) where each destination's edges start in that order

    @property
    def floors(self) -> int:
        return int(self.x_floor.shape[0])


def eta_load(graph: EtaGraph, tile_cells: int = 16) -> npt.NDArray[np.float32]:
    """For every eta edge: how many other robots plan to be in the same floor node while this
    one is (naive stays overlapping), per free cell of the node.

    HEAT aggregates with attention, a weighted mean: it cannot count how many robots share a
    tile, and that count is what congestion is. This feature gives the model the count (we
    measured: without it the trained model learned nothing over naive, val MAPE 8.75 % vs
    8.74 % naive)."""
    if len(graph.eta_node) == 0:
        return np.zeros(0, dtype=np.float32)
    end = graph.eta_naive.astype(np.float64)
    start = end - graph.eta_dur.astype(np.float64)
    # one sorted axis for all nodes: node v's stays live in [v * span, v * span + span)
    low = float(start.min())
    start, end = start - low, end - low
    span = float(end.max()) + 1.0
    base = graph.eta_node.astype(np.float64) * span
    starts, ends = np.sort(base + start), np.sort(base + end)
    # stays at the node that start before this one ends, minus those that ended before it
    # began, minus itself
    overlap = (np.searchsorted(starts, base + end, side="left")
               - np.searchsorted(ends, base + start, side="right") - 1)
    out: npt.NDArray[np.float64] = np.maximum(overlap, 0).astype(np.float64)
    cells = np.maximum(1.0, graph.floor_x[:, 0].astype(np.float64) * tile_cells)
    load: npt.NDArray[np.float32] = (out / cells[graph.eta_node]).astype(np.float32)
    return load


ROBOT_DIM = 3


def robot_features(graph: EtaGraph, load: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """Per robot: its priority (the paper's feature), the mean load along its route, and the
    fleet's density (robots per free cell of the map): what the model needs to tell a
    congested run from a free-flowing one, which one attention hop cannot gather."""
    r = graph.robots
    sums = np.bincount(graph.eta_robot, weights=load, minlength=r)
    counts = np.maximum(1, np.bincount(graph.eta_robot, minlength=r))
    free = max(1.0, float(graph.floor_x[:, 0].sum()) * 16)
    density = np.full(r, r / free)
    return np.stack([graph.robot_prio / PRIORITY_SCALE, sums / counts, 10 * density],
                    axis=1).astype(np.float32)


def to_tensors(graphs: Sequence[EtaGraph]) -> Tensors:
    """One disjoint union of ``graphs`` (a batch of one is a single graph)."""
    fl, rb, ea, ai, er, en, es, naive, lab, msk, gor = ([] for _ in range(11))
    f_off = r_off = 0
    for g, graph in enumerate(graphs):
        fl.append(graph.floor_x)
        load = eta_load(graph)
        ea.append(np.stack([graph.eta_dur / 10.0, graph.eta_naive / TIME_SCALE,
                            graph.eta_step / STEP_SCALE, load], axis=1).astype(np.float32))
        rb.append(robot_features(graph, load))
        ai.append(graph.assoc + f_off)
        er.append(graph.eta_robot + r_off)
        en.append(graph.eta_node + f_off)
        es.append(graph.eta_step)
        naive.append(graph.eta_naive)
        if graph.eta_label is not None and graph.eta_mask is not None:
            lab.append(graph.eta_label)
            msk.append(graph.eta_mask)
        gor.append(np.full(graph.robots, g, dtype=np.int64))
        f_off += graph.floors
        r_off += graph.robots
    n_floor, n_robot = f_off, r_off
    assoc = torch.from_numpy(np.concatenate(ai, axis=1))
    eta_robot = torch.from_numpy(np.concatenate(er))
    eta_node = torch.from_numpy(np.concatenate(en))
    steps = torch.from_numpy(np.concatenate(es))
    robot_ids = eta_robot + n_floor
    edge_index = torch.cat([assoc, torch.stack([robot_ids, eta_node]),
                            torch.stack([eta_node, robot_ids])], dim=1)
    n_eta = int(eta_robot.shape[0])
    edge_type = torch.cat([torch.full((assoc.shape[1],), ASSOCIATION, dtype=torch.long),
                           torch.full((n_eta,), ETA, dtype=torch.long),
                           torch.full((n_eta,), REVERSE, dtype=torch.long)])
    node_type = torch.cat([torch.full((n_floor,), FLOOR, dtype=torch.long),
                           torch.full((n_robot,), ROBOT, dtype=torch.long)])
    length = int(steps.max()) + 1 if n_eta else 0
    seq = torch.full((n_robot, length), -1, dtype=torch.long)
    seq[eta_robot, steps] = torch.arange(n_eta)
    order = torch.argsort(edge_index[1], stable=True)
    crow = torch.zeros(n_floor + n_robot + 1, dtype=torch.long)
    crow[1:] = torch.bincount(edge_index[1], minlength=n_floor + n_robot).cumsum(0)
    return Tensors(
        x_floor=torch.from_numpy(np.concatenate(fl)),
        x_robot=torch.from_numpy(np.concatenate(rb)),
        eta_attr=torch.from_numpy(np.concatenate(ea)),
        edge_index=edge_index, edge_type=edge_type, node_type=node_type,
        eta_robot=eta_robot, eta_node=eta_node,
        eta_naive=torch.from_numpy(np.concatenate(naive)).double(),
        seq=seq,
        label=torch.from_numpy(np.concatenate(lab)).double() if lab else None,
        mask=torch.from_numpy(np.concatenate(msk)) if msk else None,
        graph_of_robot=torch.from_numpy(np.concatenate(gor)),
        csr_order=order, csr_crow=crow,
    )


EDGE_DIM = 4

__all__ = [
    "ASSOCIATION",
    "EDGE_DIM",
    "ETA",
    "FLOOR",
    "REVERSE",
    "ROBOT",
    "ROBOT_DIM",
    "EtaGraph",
    "StaticLayer",
    "Tensors",
    "build_graph",
    "eta_load",
    "robot_features",
    "to_tensors",
    "with_robot",
]
