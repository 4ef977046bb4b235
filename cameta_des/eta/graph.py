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
(``F .. F+R-1``), and every edge carries a 5-wide attribute (zeros on association edges);
wider for a model that reads queue features (``QUEUE_KINDS``: :func:`eta_queue`'s 2,
:func:`eta_network`'s 4, :func:`eta_replay`'s 2, or the last two together).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import torch

from ..routing import Leg, leg_arrays
from ..tiles import TileGraph
from .kernels import address, refuse
from .queueing import REPLAY_PATIENCE, fifo_waits, network_leave, replay_leave

try:  # the edges into some nodes found in C (setup.py builds heat.c; PyTorch operations without)
    from .heat import into as fused_into
except ImportError:
    fused_into = None  # type: ignore[assignment]
try:  # the network of queues and the replay in C (setup.py builds network.c; queueing.py's
    # without)
    from .network import leave_many as networks_in_c
    from .network import replay_many as replays_in_c
except ImportError:
    networks_in_c = replays_in_c = None  # type: ignore[assignment]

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
    capacity: npt.NDArray[np.int64] | None = None  # (F,) robots a node admits (None: free cells)

    @classmethod
    def of(cls, tiles: TileGraph) -> StaticLayer:
        return cls(tiles.features.astype(np.float32), tiles.edges.T.astype(np.int64).copy(),
                   np.ascontiguousarray(tiles.capacity, dtype=np.int64))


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
    fleet: int = 0  # robots on the floor, if more than the graph's (0: as many)
    # robots each floor node admits (the tile graph's; None: its free cells, as at the tiles
    # of 4 with a robot a cell that the datasets are made of): the replay's capacities
    capacity: npt.NDArray[np.int64] | None = None

    @property
    def floors(self) -> int:
        return len(self.floor_x)

    @property
    def robots(self) -> int:
        return len(self.robot_prio)

    def goal_edges(self) -> npt.NDArray[np.int64]:
        """The last eta edge of every robot (its arrival at the goal)."""
        last = np.full(self.robots, -1, dtype=np.int64)
        rob, step = self.eta_robot, self.eta_step
        if not len(rob):
            return last
        if (np.all(rob[1:] >= rob[:-1])
                         and np.all((step[1:] > step[:-1]) | (rob[1:] != rob[:-1]))):
            order = np.arange(len(rob))  # as built: robot by robot, each route in order
        else:
            order = np.lexsort((step, rob))
        rob = rob[order]
        ends = np.flatnonzero(np.r_[rob[1:] != rob[:-1], True])
        last[rob[ends]] = order[ends]
        return last


def build_graph(static: StaticLayer, routes: Sequence[Leg],
                priorities: Sequence[float] | npt.NDArray[np.float64],
                inv_speed: float = 1.0, start_s: Sequence[float] | None = None) -> EtaGraph:
    """The graph of robots on ``routes`` (each starting in its route's first node now, or
    ``start_s[i]`` seconds from now) with their priorities."""
    prio = np.asarray(priorities, dtype=np.float32)
    if not routes:
        return _graph(static.floor_x, static.assoc, prio, _concat([]), capacity=static.capacity)
    arrays = [leg_arrays(r) for r in routes]
    counts = np.fromiter((len(n) for n, _ in arrays), dtype=np.int64, count=len(routes))
    robot = np.repeat(np.arange(len(routes)), counts)
    first = np.cumsum(counts) - counts  # each robot's first edge
    node = np.concatenate([n for n, _ in arrays])
    cost = np.concatenate([c for _, c in arrays]) * inv_speed
    total = np.cumsum(cost)
    before = np.r_[0.0, total][first]  # cumulative cost up to each robot's first edge
    t0 = np.zeros(len(routes)) if start_s is None else np.asarray(start_s, dtype=np.float64)
    naive = total - before[robot] + t0[robot]
    step = np.arange(len(node)) - first[robot]
    return _graph(static.floor_x, static.assoc, prio,
                  (robot, node, step, cost.astype(np.float32), naive.astype(np.float32)),
                  capacity=static.capacity)


def with_robot(graph: EtaGraph, route: Leg, priority: float, inv_speed: float = 1.0,
               start_s: float = 0.0) -> EtaGraph:
    """``graph`` plus one more robot (the last) on ``route``: the other robots' edges keep
    their indices."""
    one = build_graph(StaticLayer(graph.floor_x, graph.assoc), [route], [priority], inv_speed,
                      [start_s])
    parts = [(graph.eta_robot, graph.eta_node, graph.eta_step, graph.eta_dur, graph.eta_naive),
             (one.eta_robot + graph.robots, one.eta_node, one.eta_step, one.eta_dur,
              one.eta_naive)]
    return _graph(graph.floor_x, graph.assoc, np.append(graph.robot_prio, np.float32(priority)),
                  _concat(parts), graph.fleet, graph.capacity)


def first_robots(graph: EtaGraph, n: int) -> EtaGraph:
    """``graph``'s first ``n`` robots (views: their edges come first, robot by robot)."""
    edges = int(np.searchsorted(graph.eta_robot, n)) if n < graph.robots else len(graph.eta_robot)
    cut = slice(0, edges)
    return EtaGraph(graph.floor_x, graph.assoc, graph.robot_prio[:n], graph.eta_robot[cut],
                    graph.eta_node[cut], graph.eta_step[cut], graph.eta_dur[cut],
                    graph.eta_naive[cut], fleet=graph.fleet, capacity=graph.capacity)


_Edges = tuple[npt.NDArray[Any], ...]


def _graph(floor_x: npt.NDArray[np.float32], assoc: npt.NDArray[np.int64],
           prio: npt.NDArray[np.float32], edges: _Edges, fleet: int = 0,
           capacity: npt.NDArray[np.int64] | None = None) -> EtaGraph:
    robot, node, step, dur, naive = edges
    return EtaGraph(floor_x, assoc, prio, robot, node, step, dur, naive, fleet=fleet,
                    capacity=capacity)


def _concat(parts: Sequence[_Edges]) -> _Edges:
    types = (np.int64, np.int64, np.int64, np.float32, np.float32)
    if not parts:
        return tuple(np.zeros(0, dt) for dt in types)
    return tuple(np.concatenate([p[j] for p in parts]).astype(dt, copy=False)
                 for j, dt in enumerate(types))


@dataclass
class Tensors:
    """An :class:`EtaGraph` (or a batch of them) ready for the model. The joint graph's edge
    list and its CSR by destination (HEAT's) are made when first read: the planner's
    candidates read only the edges into some nodes (:meth:`edges_into`)."""

    x_floor: torch.Tensor  # (F, 10)
    x_robot: torch.Tensor  # (R, ROBOT_DIM) priority, route load, fleet density
    eta_attr: torch.Tensor  # (E, 5) duration, naive leave time, step, load, counterflow
    # (E, 7) with the queue features: the two waits of :func:`eta_queue`
    assoc: torch.Tensor  # (2, A) association edges (floor indices)
    eta_robot: torch.Tensor  # (E,) robot index (0..R-1)
    eta_node: torch.Tensor  # (E,) floor index
    eta_naive: torch.Tensor  # (E,) seconds
    seq: torch.Tensor  # (R, L) eta edge of each robot at each step, -1 past its end
    label: torch.Tensor | None
    mask: torch.Tensor | None
    graph_of_robot: torch.Tensor  # (R,) which graph of the batch

    @property
    def floors(self) -> int:
        return int(self.x_floor.shape[0])

    @property
    def robots(self) -> int:
        return int(self.x_robot.shape[0])

    @property
    def assoc_edges(self) -> int:
        """A: the association edges, the first columns of ``edge_index``."""
        return int(self.assoc.shape[1])

    @cached_property
    def edge_index(self) -> torch.Tensor:
        """(2, A + 2E) in the joint index space: association, eta (robot -> floor) and
        reverse (floor -> robot) edges, in that order."""
        robot_ids = self.eta_robot + self.floors
        return torch.cat([self.assoc, torch.stack([robot_ids, self.eta_node]),
                          torch.stack([self.eta_node, robot_ids])], dim=1)

    @cached_property
    def node_type(self) -> torch.Tensor:
        """(F + R,): floor nodes, then robots."""
        return torch.cat([torch.full((self.floors,), FLOOR, dtype=torch.long),
                          torch.full((self.robots,), ROBOT, dtype=torch.long)])

    @property
    def edge_type(self) -> torch.Tensor:
        """(A + 2E,): association, eta and reverse edges, in that order."""
        return self.edge_types(torch.arange(self.assoc_edges + 2 * int(self.eta_attr.shape[0])))

    def edge_types(self, ids: torch.Tensor) -> torch.Tensor:
        """The type of the joint graph's edges ``ids``: ASSOCIATION, ETA or REVERSE (0, 1, 2),
        as they come in :attr:`edge_index`."""
        n_assoc, n_eta = self.assoc_edges, int(self.eta_attr.shape[0])
        return (ids >= n_assoc).long() + (ids >= n_assoc + n_eta)

    @cached_property
    def _csr(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Every edge by destination (a stable sort) and where each node's edges begin."""
        order = torch.from_numpy(_by_destination(
            np.concatenate([self.assoc[1].numpy(), self.eta_node.numpy()]),
            self.eta_robot.numpy(), self.floors))
        return order, _starts(torch.bincount(self.edge_index[1],
                                             minlength=self.floors + self.robots))

    @property
    def csr_order(self) -> torch.Tensor:
        """(A + 2E,) the edges sorted by destination (stable)."""
        return self._csr[0]

    @property
    def csr_crow(self) -> torch.Tensor:
        """(F + R + 1,) where each destination's edges start in that order."""
        return self._csr[1]

    @property
    def csr_src(self) -> torch.Tensor:
        """(A + 2E,) the source of each edge, in that order."""
        return torch.index_select(self.edge_index[0], 0, self.csr_order)

    @property
    def csr_type(self) -> torch.Tensor:
        """(A + 2E,) the type of each edge, in that order."""
        return self.edge_types(self.csr_order)

    @cached_property
    def _assoc_csr(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The association edges by destination floor (a stable sort), and where each
        floor's begin."""
        order = _stable_order(self.assoc[1], self.floors)
        return order, _starts(torch.bincount(self.assoc[1], minlength=self.floors))

    @cached_property
    def _robot_first(self) -> torch.Tensor | None:
        """(R + 1,) each robot's first eta edge (and the end), where the edges come robot by
        robot, as built; None otherwise."""
        rob = self.eta_robot.numpy()
        if not np.all(rob[1:] >= rob[:-1]):
            return None
        return torch.from_numpy(np.searchsorted(rob, np.arange(self.robots + 1)))

    def edges_into(self, rows: torch.Tensor, with_row: bool = True
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """The edges into the nodes ``rows`` (joint indices, each once), row by row, each
        row's in the order of the whole graph's CSR: ``(crow, order, src, row)``, where row i's
        edges are ``order[crow[i]:crow[i + 1]]`` (joint edge indices), ``src`` their sources
        and ``row`` the position in ``rows`` of each one's destination (None if not
        ``with_row``: then found in C, where it is built). Found from the rows alone, without
        sorting every edge of the graph."""
        first = self._robot_first
        if not with_row and first is not None and fused_into is not None:
            return (*self._edges_into_fused(rows), None)
        if first is None:  # from the whole graph's CSR
            crow = self.csr_crow
            start = torch.index_select(crow, 0, rows)
            count = torch.index_select(crow, 0, rows + 1) - start
            pos = _segments(start, count)
            order = torch.index_select(self.csr_order, 0, pos)
            row = torch.repeat_interleave(torch.arange(len(rows)), count)
            return (_starts(count), order, torch.index_select(self.csr_src, 0, pos), row)
        n_floor, n_assoc, n_eta = self.floors, self.assoc_edges, int(self.eta_attr.shape[0])
        at = torch.arange(len(rows))
        is_floor = rows < n_floor
        floor_at, floors = at[is_floor], rows[is_floor]
        robot_at, robots = at[~is_floor], rows[~is_floor] - n_floor
        a_order, a_crow = self._assoc_csr  # association edges into the floors
        a_start = torch.index_select(a_crow, 0, floors)
        a_count = torch.index_select(a_crow, 0, floors + 1) - a_start
        a_ids = torch.index_select(a_order, 0, _segments(a_start, a_count))
        where = torch.full((n_floor,), -1, dtype=torch.long)  # eta edges into the floors
        where[floors] = floor_at
        e_at = torch.index_select(where, 0, self.eta_node)
        e_ids = torch.nonzero(e_at >= 0)[:, 0]
        r_start = torch.index_select(first, 0, robots)  # the robots' reverse edges
        r_count = torch.index_select(first, 0, robots + 1) - r_start
        r_ids = _segments(r_start, r_count)
        row = torch.cat([torch.repeat_interleave(floor_at, a_count),
                         torch.index_select(e_at, 0, e_ids),
                         torch.repeat_interleave(robot_at, r_count)])
        by_row = _stable_order(row, len(rows))  # a floor's association edges first
        ids = torch.cat([a_ids, e_ids + n_assoc, r_ids + n_assoc + n_eta])
        src = torch.cat([torch.index_select(self.assoc[0], 0, a_ids),
                         torch.index_select(self.eta_robot, 0, e_ids) + n_floor,
                         torch.index_select(self.eta_node, 0, r_ids)])
        count = torch.bincount(row, minlength=len(rows))
        return (_starts(count), torch.index_select(ids, 0, by_row),
                torch.index_select(src, 0, by_row), torch.index_select(row, 0, by_row))

    def _edges_into_fused(self, rows: torch.Tensor
                          ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`edges_into`'s ``(crow, order, src)`` in C (``heat.c``: one pass over the
        eta edges and one over the rows' edges, where PyTorch makes a dozen), where the eta
        edges come robot by robot."""
        first = self._robot_first
        assert first is not None and fused_into is not None
        a_order, a_crow = self._assoc_csr
        n_assoc, n_eta = self.assoc_edges, int(self.eta_attr.shape[0])
        rows = rows.to(torch.int64).contiguous()
        assoc_src, a_order, a_crow, node, robot, first = (
            x.to(torch.int64).contiguous() for x in (  # (alive while C reads them)
                self.assoc[0], a_order, a_crow, self.eta_node, self.eta_robot, first))
        crow = torch.empty(len(rows) + 1, dtype=torch.int64)
        most = n_assoc + 2 * n_eta  # (every edge into some row)
        order, src = torch.empty(most, dtype=torch.int64), torch.empty(most, dtype=torch.int64)
        # what heat.c reads and writes: the rows, each node once (a node twice would write
        # its edges twice, past ``most``), the floors' association edges by assoc_crow and
        # assoc_order, the robots' eta edges by first (R + 1 offsets) and eta_node
        k, m, n_floor, n_robot = "heat.into", len(rows), self.floors, len(first) - 1
        at_rows = address(k, "rows", rows, "int64", (m,), within=(0, n_floor + n_robot))
        if m and int((count := np.bincount(rows.numpy())).max()) > 1:
            raise refuse(k, "rows", "each node once", f"node {int(count.argmax())} twice")
        n = fused_into(m, n_floor, n_assoc, n_eta, at_rows,
                       address(k, "assoc_src", assoc_src, "int64", (n_assoc,)),
                       address(k, "assoc_order", a_order, "int64", (n_assoc,),
                               within=(0, n_assoc)),
                       address(k, "assoc_crow", a_crow, "int64", (n_floor + 1,),
                               within=(0, n_assoc + 1), order="rising"),
                       address(k, "eta_node", node, "int64", (n_eta,), within=(0, n_floor)),
                       address(k, "eta_robot", robot, "int64", (n_eta,)),
                       address(k, "first", first, "int64", (None,), within=(0, n_eta + 1),
                               order="rising"),
                       address(k, "crow", crow, "int64", (m + 1,)),
                       address(k, "order", order, "int64", (most,)),
                       address(k, "src", src, "int64", (most,)))
        return crow, order[:n], src[:n]


def _stable_order(keys: torch.Tensor, bound: int) -> torch.Tensor:
    """``torch.argsort(keys, stable=True)`` for keys in ``[0, bound)``: numpy's radix sort
    where they fit in 16 bits (8x faster than torch's stable sort at 20k keys)."""
    if bound <= 1 << 16:
        return torch.from_numpy(np.argsort(keys.numpy().astype(np.uint16), kind="stable"))
    return torch.argsort(keys, stable=True)


def _starts(count: torch.Tensor) -> torch.Tensor:
    """``[0, cumsum(count)]``: where each of a list of segments begins, and the end."""
    out = torch.zeros(len(count) + 1, dtype=torch.long)
    out[1:] = count.cumsum(0)
    return out


def _segments(start: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    """``start[i], start[i] + 1, ..., start[i] + count[i] - 1`` for every i, joined."""
    ends = count.cumsum(0)
    return torch.repeat_interleave(start - (ends - count), count) + torch.arange(
        int(ends[-1]) if len(ends) else 0)


class _Axis:
    """Stays on one sorted axis, each sorted by start and by end: group g's times live in
    ``[g * span, g * span + span)`` (groups are non-negative ints, ``low`` the earliest
    start), so that counts over the axis never mix groups."""

    def __init__(self, group: npt.NDArray[np.int64], start: npt.NDArray[np.float64],
                 end: npt.NDArray[np.float64], low: float, span: float) -> None:
        base = group * span - low
        self.start, self.end = base + start, base + end
        self.by_start, self.by_end = np.argsort(self.start), np.argsort(self.end)
        self.starts, self.ends = self.start[self.by_start], self.end[self.by_end]

    @staticmethod
    def bounds(start: npt.NDArray[np.float64], end: npt.NDArray[np.float64]
               ) -> tuple[float, float]:
        """``(low, span)`` for stays from ``start`` to ``end``."""
        low = float(start.min())
        return low, float(end.max()) - low + 1.0


def _overlapping(stays: _Axis, queries: _Axis, ask: npt.NDArray[np.bool_] | None = None
                 ) -> npt.NDArray[np.int64]:
    """For each query (those where ``ask``, 0 elsewhere): how many stays of its group overlap
    its interval: stays that start before it ends, minus those that ended before it began.
    The queries go in sorted order (binary searches in random order are 4x slower)."""
    count = np.zeros(len(queries.start), dtype=np.int64)
    order = queries.by_end if ask is None else queries.by_end[ask[queries.by_end]]
    count[order] = np.searchsorted(stays.starts, queries.end[order], side="left")
    order = queries.by_start if ask is None else queries.by_start[ask[queries.by_start]]
    count[order] -= np.searchsorted(stays.ends, queries.start[order], side="right")
    return count


def _stays(graph: EtaGraph, idx: npt.NDArray[np.int64]
           ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The naive stay (start, end) of the eta edges ``idx``."""
    end = graph.eta_naive[idx].astype(np.float64)
    return end - graph.eta_dur[idx].astype(np.float64), end


# the tiles of 4 x 4 cells, one robot a free cell, that ``cameta-des dataset`` simulates by default
TILE_SIDE = 4
TILE_CELLS = TILE_SIDE * TILE_SIDE


def _cells(graph: EtaGraph) -> npt.NDArray[np.float64]:
    """Robots each floor node admits (at least 1): what the load features count per, and the
    servers of the queues. A graph without capacities is one of the datasets' tiles of 4 x 4
    with a robot a free cell, whose capacities are their free cells."""
    if graph.capacity is not None:
        return np.maximum(1.0, graph.capacity.astype(np.float64))
    out: npt.NDArray[np.float64] = np.maximum(1.0, graph.floor_x[:, 0].astype(np.float64)
                                              * TILE_CELLS)
    return out


def _per_cell(graph: EtaGraph, node: npt.NDArray[np.int64], count: npt.NDArray[Any]
              ) -> npt.NDArray[np.float32]:
    out: npt.NDArray[np.float32] = (np.maximum(count, 0)
                                    / _cells(graph)[node]).astype(np.float32)
    return out


def _neighbours(graph: EtaGraph, idx: npt.NDArray[np.int64]
                ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The floor node before and after each eta edge ``idx`` on its robot's route (-1:
    none); edges come robot by robot, each route in order."""
    node, rob, n = graph.eta_node, graph.eta_robot, len(graph.eta_node)
    before, after = np.maximum(idx - 1, 0), np.minimum(idx + 1, n - 1)
    mine = rob[idx]
    return (np.where((idx > 0) & (rob[before] == mine), node[before], -1),
            np.where((idx < n - 1) & (rob[after] == mine), node[after], -1))


def eta_load(graph: EtaGraph) -> npt.NDArray[np.float32]:
    """For every eta edge: how many other robots plan to be in the same floor node while this
    one is (naive stays overlapping), per free cell of the node.

    HEAT aggregates with attention, a weighted mean: it cannot count how many robots share a
    tile, and that count is what congestion is. This feature gives the model the count
    (without it a trained model did no better than naive: ``docs/eta-error/experiments.md``)."""
    idx = np.arange(len(graph.eta_node))
    if len(idx) == 0:
        return np.zeros(0, dtype=np.float32)
    start, end = _stays(graph, idx)
    node = graph.eta_node
    stays = _Axis(node, start, end, *_Axis.bounds(start, end))
    count = _overlapping(stays, stays) - 1
    return _per_cell(graph, node, count)


def eta_counterflow(graph: EtaGraph) -> npt.NDArray[np.float32]:
    """For every eta edge: how many robots plan to cross the same floor node the other way
    while this one is in it (they come from the node this one goes to, or go to the node it
    came from), per free cell. Head-on traffic is what deadlocks narrow aisles, and the
    load alone cannot tell it from robots following each other."""
    idx = np.arange(len(graph.eta_node))
    if len(idx) == 0:
        return np.zeros(0, dtype=np.float32)
    prev, nxt = _neighbours(graph, idx)
    start, end = _stays(graph, idx)
    node = graph.eta_node
    width = int(graph.floors) + 1
    bounds = _Axis.bounds(start, end)
    # the stays by (node, where they came from) and by (node, where they go): each is counted
    # by the other's queries
    came, going = (_Axis(node * width + via + 1, start, end, *bounds) for via in (prev, nxt))
    count = _overlapping(came, going, nxt >= 0) + _overlapping(going, came, prev >= 0)
    return _per_cell(graph, node, count)


# the queue features (:func:`eta_queue`): a node's servers are its free cells times these
QUEUE_SERVERS = (1.0, 2.0)


def _queue_waits(graph: EtaGraph, idx: npt.NDArray[np.int64]
                 ) -> npt.NDArray[np.float32]:
    """:func:`eta_queue` of the eta edges ``idx`` (ascending), which hold every stay at their
    nodes: the queue at a node reads the stays there and nothing else."""
    out = np.zeros((len(idx), len(QUEUE_SERVERS)))
    if len(idx):
        node = graph.eta_node[idx]
        start, end = _stays(graph, idx)
        dur = graph.eta_dur[idx].astype(np.float64)
        # the most robots a node holds at once on the naive plans: where no more than its
        # servers, nobody waits (no need to run the queue)
        stays = _Axis(node, start, end, *_Axis.bounds(start, end))
        peak = np.zeros(graph.floors, dtype=np.int64)
        np.maximum.at(peak, node, _overlapping(stays, stays))
        cells = _cells(graph)
        servers = [np.maximum(1, np.floor(cells * k)).astype(np.int64) for k in QUEUE_SERVERS]
        for j, c in enumerate(servers):
            queued = peak > c  # the nodes where somebody waits
            sel = np.flatnonzero(queued[node])
            if not len(sel):
                continue
            order = sel[np.lexsort((start[sel], node[sel]))]  # stable: ties in index order
            nodes = node[order]
            bounds = np.flatnonzero(np.r_[True, nodes[1:] != nodes[:-1], True])
            out[order, j] = fifo_waits(start[order].tolist(), dur[order].tolist(),
                                       bounds.tolist(), c[nodes[bounds[:-1]]].tolist())
    # seconds, on a log scale (the queue of the free cells alone makes some waits 1000 s)
    return (np.log1p(out) / 5.0).astype(np.float32)


def eta_queue(graph: EtaGraph) -> npt.NDArray[np.float32]:
    """For every eta edge, (E, 2): how long the robot would wait to enter the node if the
    node were a first-come-first-served queue whose servers are its free cells (and twice
    as many), fed the naive stays of every robot that crosses it: log(1 + seconds) / 5.

    The load counts who is in the node at the same moment; a queue also remembers who came
    before. Where a stream of robots crosses a narrow node faster than it drains, the queue
    grows, and the robots at its end wait longest, though each sees the same load: the
    heavily delayed robots the model predicted too early (``docs/eta-error/``). It helped a
    model trained on 300 maps, not on average one trained on 900
    (``docs/eta-error/experiments.md``).
    Like the load, it reads only the stays at the node, so a candidate route changes it only
    at the nodes it crosses; but there, for every robot queued behind it (at 1000 robots, a
    robot more or less changes the waits of up to 300 others)."""
    return _queue_waits(graph, np.arange(len(graph.eta_node)))


# the floor as a network of queues (:func:`eta_network`): each node's servers are its free
# cells times these
NETWORK_SERVERS = (1.0, 1.5, 2.0)
NETWORK_WAIT = 1  # the one of them whose waits are a feature too


def eta_network(graph: EtaGraph) -> npt.NDArray[np.float32]:
    """For every eta edge, (E, 4): the robot's delay when it leaves the node (against its
    naive time) if the floor were a network of first-come-first-served queues, one per floor
    node whose servers are its free cells (times 1, 1.5 and 2), crossed by every robot along
    its naive route (:func:`~cameta_des.eta.queueing.network_leave`), and its wait to enter
    the node at 1.5: log(1 + seconds) / 5.

    Unlike :func:`eta_queue`, a robot's wait delays it at every later node and so moves it
    in the queues there: the delays travel along the routes, as on the floor (alone, it is
    nearer the simulated arrivals than naive: ``docs/eta-error/experiments.md``). It reads
    the whole fleet: a candidate route
    changes it wherever the delays it causes reach (the planner's predictor computes it
    again for every candidate, :func:`eta_networks`, and decodes the robots whose features
    changed)."""
    return eta_networks([graph])[0]


def eta_networks(graphs: Sequence[EtaGraph], threads: int = 1
                 ) -> list[npt.NDArray[np.float32]]:
    """:func:`eta_network` of each graph, its networks (three a graph) simulated on up to
    ``threads`` threads at once (in C, without Python's lock, where network.c is built)."""
    jobs: list[_Network] = []
    outs = []
    for graph in graphs:
        stays = _fleet_stays(graph)
        naive = graph.eta_naive.astype(np.float64)
        cells = _cells(graph)
        out = np.zeros((len(naive), len(NETWORK_SERVERS) + 1), dtype=np.float32)
        jobs += [_Network(*stays, np.maximum(1, np.floor(cells * k)).astype(np.int64), naive,
                          out, j, len(NETWORK_SERVERS) if j == NETWORK_WAIT else -1)
                 for j, k in enumerate(NETWORK_SERVERS)]
        outs.append(out)
    _networks(jobs, threads)
    return outs


def _fleet_stays(graph: EtaGraph) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64],
                                           npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """The fleet as the queue networks take it: every stay's node and duration, each robot's
    first stay (``first[r]`` to ``first[r + 1]`` are robot r's) and when it begins."""
    rob = graph.eta_robot
    if np.any(rob[1:] < rob[:-1]):
        raise ValueError("the queue networks: the eta edges must come robot by robot (as built)")
    counts = np.bincount(rob, minlength=graph.robots)
    first = np.r_[0, np.cumsum(counts)]
    has = first[:-1][counts > 0]  # each robot's first edge: when its first stay begins
    starts = np.zeros(graph.robots)
    starts[counts > 0] = (graph.eta_naive[has].astype(np.float64)
                          - graph.eta_dur[has].astype(np.float64))
    return (np.ascontiguousarray(graph.eta_node, dtype=np.int64), starts,
            graph.eta_dur.astype(np.float64), np.ascontiguousarray(first, dtype=np.int64))


def eta_replay(graph: EtaGraph) -> npt.NDArray[np.float32]:
    """For every eta edge, (E, 2): the robot's delay when it leaves the node (against its
    naive time) and its wait to enter it, log(1 + seconds) / 5, if the floor were replayed
    by the engine's rules without its noise (:func:`~cameta_des.eta.queueing.replay_leave`):
    each floor node holds its capacity in robots (the tile graph's, ``graph.capacity``; else
    its free cells, as in the datasets: tiles of 4, a robot a cell), a waiting robot holds its node,
    the waiting go in by priority (the robots' ``robot_prio``, the engine's slack), wait-for
    cycles rotate. The network of queues (:func:`eta_network`) lets a robot wait without
    holding its node, so the queue at a bottleneck never reaches back into the aisles that
    feed it; here it does, as on the floor. Like the network, it reads the whole fleet (the
    planner computes it again for every candidate, :func:`eta_replays`)."""
    return eta_replays([graph])[0]


def eta_replays(graphs: Sequence[EtaGraph], threads: int = 1
                ) -> list[npt.NDArray[np.float32]]:
    """:func:`eta_replay` of each graph, on up to ``threads`` threads at once (in C, without
    Python's lock, where network.c is built; the same events in the same order: tested
    equal)."""
    outs, rows, alive = [], [], []  # (alive: the arrays C reads, kept until it is done)
    for graph in graphs:
        node, starts, dur, first = _fleet_stays(graph)
        servers = (np.maximum(1, np.floor(_cells(graph))).astype(np.int64)
                   if graph.capacity is None else np.ascontiguousarray(graph.capacity, np.int64))
        key = graph.robot_prio.astype(np.float64)
        naive = graph.eta_naive.astype(np.float64)
        out = np.zeros((len(node), 2), dtype=np.float32)
        outs.append(out)
        if replays_in_c is None:
            lists = [x.tolist() for x in (node, starts, dur, first, servers, key)]  # type: ignore[unreachable]
            leave, wait = replay_leave(*lists)
            left = np.asarray(leave)
            out[:, 0] = _scaled(np.where(np.isnan(left), 0.0, np.maximum(0.0, left - naive)))
            out[:, 1] = _scaled(np.asarray(wait))
            continue
        alive.append((node, starts, dur, first, servers, key, naive, out))
        # what network.c reads: n stays of R robots (first: R + 1 offsets) on F floor nodes,
        # and it writes columns 0 and 1 of out
        k, n, robots, floors = "network.replay_many", len(node), graph.robots, graph.floors
        rows.append([n, robots, floors,
                     address(k, "node", node, "int64", (n,), within=(0, floors)),
                     address(k, "start", starts, "float64", (robots,)),
                     address(k, "dur", dur, "float64", (n,)),
                     address(k, "first", first, "int64", (robots + 1,), within=(0, n + 1),
                             order="rising"),
                     address(k, "servers", servers, "int64", (floors,)),
                     address(k, "key", key, "float64", (robots,)),
                     address(k, "naive", naive, "float64", (n,)),
                     address(k, "feats", out, "float32", (n, 2)), 2, 0])
    if rows:
        spec = np.array(rows, dtype=np.int64)
        replays_in_c(len(rows), threads,
                     address("network.replay_many", "spec", spec, "int64", (len(rows), 13)),
                     REPLAY_PATIENCE)
    return outs


class _Network(NamedTuple):
    """One network of queues to simulate (contiguous arrays: node, start, dur, first,
    servers and each stay's naive leave time), and where its features go: column ``col``
    of ``out`` (the delay) and ``wait_col`` (the wait; -1: none)."""

    node: npt.NDArray[np.int64]
    start: npt.NDArray[np.float64]
    dur: npt.NDArray[np.float64]
    first: npt.NDArray[np.int64]
    servers: npt.NDArray[np.int64]
    naive: npt.NDArray[np.float64]
    out: npt.NDArray[np.float32]
    col: int
    wait_col: int


def _networks(jobs: Sequence[_Network], threads: int) -> None:
    """Simulates the networks :func:`~cameta_des.eta.queueing.network_leave` and writes their
    features, log(1 + seconds) / 5: in C where network.c is built, on up to ``threads``
    threads (the same events in the same order: tested equal)."""
    if networks_in_c is None:
        for job in jobs:  # type: ignore[unreachable]
            leave, wait = network_leave(job.node.tolist(), job.start.tolist(), job.dur.tolist(),
                                        job.first.tolist(), job.servers.tolist())
            job.out[:, job.col] = _scaled(np.maximum(0.0, np.asarray(leave) - job.naive))
            if job.wait_col >= 0:
                job.out[:, job.wait_col] = _scaled(np.asarray(wait))
        return
    # what network.c reads of each network: n stays of R robots (first: R + 1 offsets) on F
    # floor nodes; it writes columns col and wait_col (-1: none) of out
    k, rows = "network.leave_many", []
    for j in jobs:
        n, robots, floors = len(j.dur), len(j.start), len(j.servers)
        row = [n, robots, floors,
               address(k, "node", j.node, "int64", (n,), within=(0, floors)),
               address(k, "start", j.start, "float64", (robots,)),
               address(k, "dur", j.dur, "float64", (n,)),
               address(k, "first", j.first, "int64", (robots + 1,), within=(0, n + 1),
                       order="rising"),
               address(k, "servers", j.servers, "int64", (floors,)),
               address(k, "naive", j.naive, "float64", (n,)),
               address(k, "feats", j.out, "float32", (n, None))]
        width = int(j.out.shape[1])
        if not 0 <= j.col < width:
            raise refuse(k, "col", f"a column of feats, in [0, {width})", str(j.col))
        if not -1 <= j.wait_col < width:
            raise refuse(k, "wait_col", f"-1 or a column of feats, in [0, {width})",
                         str(j.wait_col))
        rows.append([*row, width, j.col, j.wait_col])
    spec = np.array(rows, dtype=np.int64).reshape(len(jobs), 13)
    networks_in_c(len(jobs), threads, address(k, "spec", spec, "int64", (len(jobs), 13)))


def _scaled(seconds: npt.NDArray[np.float64]) -> npt.NDArray[np.float32]:
    """log(1 + seconds) / 5, as network.c computes it."""
    return (np.log1p(seconds) / 5.0).astype(np.float32)


# which queue features the eta edges carry: none, the waits at each node alone
# (:func:`eta_queue`), the floor's network of queues (:func:`eta_network`), the floor
# replayed by the engine's rules (:func:`eta_replay`), or both of the last two
QUEUE_KINDS = {"none": 0, "local": len(QUEUE_SERVERS), "network": len(NETWORK_SERVERS) + 1,
               "replay": 2, "network-replay": len(NETWORK_SERVERS) + 3}
WHOLE_FLEET = ("network", "replay", "network-replay")  # the kinds that read the whole fleet


def queue_kind(value: object) -> str:
    """A checkpoint's ``queue`` setting as a kind of ``QUEUE_KINDS`` (checkpoints before the
    network said ``True`` for the waits at each node, ``False`` for none)."""
    if isinstance(value, bool) or value is None:
        return "local" if value else "none"
    if value not in QUEUE_KINDS:
        raise ValueError(f"queue features: expected one of {', '.join(QUEUE_KINDS)}, "
                         f"found {value!r}")
    return str(value)


def whole_fleet_features(graphs: Sequence[EtaGraph], queue: str,
                         threads: int = 1) -> list[npt.NDArray[np.float32]]:
    """The queue features that read the whole fleet (kinds ``WHOLE_FLEET``) of each graph,
    (E, ``QUEUE_KINDS[queue]``): the graphs' networks and their replays, each on up to
    ``threads`` threads."""
    if queue == "network":
        return eta_networks(graphs, threads)
    replays = eta_replays(graphs, threads)
    if queue == "replay":
        return replays
    return [np.concatenate([n, r], axis=1)
            for n, r in zip(eta_networks(graphs, threads), replays, strict=True)]


def edge_dim(queue: str) -> int:
    """The width of the eta edge attributes with the queue features ``queue``."""
    return EDGE_DIM + QUEUE_KINDS[queue]


ROBOT_DIM = 3
ROUTE_LOAD = 1  # the robot feature a model may go without (EtaModel's ``route_load``)


def robot_features(graph: EtaGraph, load: npt.NDArray[np.float32] | None
                   ) -> npt.NDArray[np.float32]:
    """Per robot: its priority (the paper's feature), the mean load along its route, and the
    fleet's density (robots per free cell of the map): what the model needs to tell a
    congested run from a free-flowing one, which one attention hop cannot gather. Without
    ``load`` (for a model that does not read the route load), that column is 0."""
    r = graph.robots
    route_load = np.zeros(r)
    if load is not None:
        sums = np.bincount(graph.eta_robot, weights=load, minlength=r)
        route_load = sums / np.maximum(1, np.bincount(graph.eta_robot, minlength=r))
    free = max(1.0, float(_cells(graph).sum()))
    density = np.full(r, (graph.fleet or r) / free)
    return np.stack([graph.robot_prio / PRIORITY_SCALE, route_load, 10 * density],
                    axis=1).astype(np.float32)


def features(graph: EtaGraph, queue: str = "none"
             ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """The model's inputs that depend on the routes: eta edge attributes (E,
    ``edge_dim(queue)``) and robot features (R, ROBOT_DIM)."""
    load = eta_load(graph)
    cols = [graph.eta_dur / 10.0, graph.eta_naive / TIME_SCALE, graph.eta_step / STEP_SCALE,
            load, eta_counterflow(graph)]
    attr = np.stack(cols, axis=1).astype(np.float32)
    if queue == "local":
        attr = np.concatenate([attr, eta_queue(graph)], axis=1)
    elif queue != "none":
        attr = np.concatenate([attr, whole_fleet_features([graph], queue)[0]], axis=1)
    return attr, robot_features(graph, load)


@dataclass(frozen=True)
class _Stays:
    """Some eta edges' stays: floor node, naive start and end, and the nodes before and after
    on their robots' routes (-1: none)."""

    node: npt.NDArray[np.int64]
    start: npt.NDArray[np.float64]
    end: npt.NDArray[np.float64]
    prev: npt.NDArray[np.int64]
    next: npt.NDArray[np.int64]

    @classmethod
    def of(cls, graph: EtaGraph, idx: npt.NDArray[np.int64]) -> _Stays:
        return cls(graph.eta_node[idx], *_stays(graph, idx), *_neighbours(graph, idx))


def _met(q: _Stays, s: _Stays) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64],
                                         npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Every pair of a stay of ``q`` and a stay of ``s`` (few) at the same floor node: their
    indices, whether they overlap (what :func:`eta_load` counts) and how many of the two ways
    they cross the node against each other while they do (what :func:`eta_counterflow`
    counts; both are symmetric: each stay counts the other the same)."""
    by_node = np.argsort(s.node, kind="stable")
    nodes = s.node[by_node]
    lo = np.searchsorted(nodes, q.node, side="left")
    many = np.searchsorted(nodes, q.node, side="right") - lo
    qi = np.repeat(np.arange(len(q.node)), many)
    first = np.cumsum(many) - many
    sj = by_node[np.repeat(lo - first, many) + np.arange(len(qi))]
    ov = (s.start[sj] < q.end[qi]) & (s.end[sj] > q.start[qi])
    q_next, q_prev = q.next[qi], q.prev[qi]
    ways = (((q_next >= 0) & (s.prev[sj] == q_next)).astype(np.int64)
            + ((q_prev >= 0) & (s.next[sj] == q_prev)))
    return qi, sj, ov.astype(np.float64), (ways * ov).astype(np.float64)


def features_swapped(ref_attr: npt.NDArray[np.float32], ref: EtaGraph, graph: EtaGraph,
                     common: int, queue: str = "none",
                     route_load: bool = True,
                     whole_fleet: npt.NDArray[np.float32] | None = None
                     ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """:func:`features` of ``graph`` from those of ``ref`` (its edge attributes
    ``ref_attr``): the two have the same first ``common`` eta edges (the same robots on the
    same routes) and differ in the robots after them (``ref`` may have none).

    The load and the counterflow of a stay count the stays that overlap it at its node, one
    pair at a time. So those of the first edges change only by their pairs with the stays
    that went (``ref``'s after ``common``) and with those that came (``graph``'s), and the
    stays that came are counted against every stay at their nodes: no sort of all the
    stays at the nodes involved. The queue features at each node (``queue`` "local") are
    computed again at those nodes, from every stay there; those that read the whole fleet
    (``WHOLE_FLEET``), for every edge (``whole_fleet``: :func:`whole_fleet_features` of
    ``graph``, if the caller has them). Equal to :func:`features` (tested); without ``route_load``
    the robots' route load is left 0 (:func:`robot_features`: a sum over every edge, for a
    model that does not read it)."""
    n = len(graph.eta_node)
    went = _Stays.of(ref, np.arange(common, len(ref.eta_node)))
    came_idx = np.arange(common, n)
    came = _Stays.of(graph, came_idx)
    touched = np.zeros(graph.floors, dtype=bool)
    touched[went.node] = touched[came.node] = True
    sub = np.flatnonzero(touched[graph.eta_node[:common]])  # first edges at those nodes
    first = _Stays.of(graph, sub)
    cells = _cells(graph)[first.node]
    # their counts as ``ref`` had them (stored per free cell: whole numbers again, exactly)
    load, flow = np.rint(ref_attr[sub, 3] * cells), np.rint(ref_attr[sub, 4] * cells)
    m = len(came_idx)
    came_load, came_flow = np.zeros(m), np.zeros(m)
    for stays, sign in ((went, -1.0), (came, 1.0)):
        qi, sj, ov, ways = _met(first, stays)
        load += sign * np.bincount(qi, weights=ov, minlength=len(sub))
        flow += sign * np.bincount(qi, weights=ways, minlength=len(sub))
        if sign > 0:  # what the first edges are to the stays that came
            came_load += np.bincount(sj, weights=ov, minlength=m)
            came_flow += np.bincount(sj, weights=ways, minlength=m)
    if m:  # the stays that came, against each other (and themselves: the load says "other")
        _, sj, ov, ways = _met(came, came)
        came_load += np.bincount(sj, weights=ov, minlength=m) - 1.0
        came_flow += np.bincount(sj, weights=ways, minlength=m)
    attr = np.empty((n, edge_dim(queue)), dtype=np.float32)
    attr[:common] = ref_attr[:common]
    attr[came_idx, 0] = graph.eta_dur[common:] / 10.0
    attr[came_idx, 1] = graph.eta_naive[common:] / TIME_SCALE
    attr[came_idx, 2] = graph.eta_step[common:] / STEP_SCALE
    for at, node, ld, fl in ((sub, first.node, load, flow),
                             (came_idx, came.node, came_load, came_flow)):
        attr[at, 3] = _per_cell(graph, node, ld.astype(np.int64))
        attr[at, 4] = _per_cell(graph, node, fl.astype(np.int64))
    if queue == "local":  # every stay at the nodes involved: the first edges there, those that came
        there = np.concatenate([sub, came_idx])
        attr[there, EDGE_DIM:] = _queue_waits(graph, there)
    elif queue != "none":
        attr[:, EDGE_DIM:] = (whole_fleet_features([graph], queue)[0]
                              if whole_fleet is None else whole_fleet)
    return attr, robot_features(graph, attr[:, 3] if route_load else None)


def _by_destination(to_floor: npt.NDArray[np.int64], to_robot: npt.NDArray[np.int64],
                    n_floor: int) -> npt.NDArray[np.int64]:
    """The stable sort of the joint graph's edges by destination: first the edges into floor
    nodes (association and eta: ``to_floor``, floors below ``n_floor``), then the reverse
    edges into robot nodes (``to_robot``, robot indices), which come in robot order (as
    built); a radix sort on 16-bit keys where the floors fit in them."""
    if n_floor < 1 << 16:
        floor_order = np.argsort(to_floor.astype(np.uint16), kind="stable")
    else:
        floor_order = np.argsort(to_floor, kind="stable")
    if np.all(to_robot[1:] >= to_robot[:-1]):
        robot_order = np.arange(len(to_robot))
    else:
        robot_order = np.argsort(to_robot, kind="stable")
    return np.concatenate([floor_order, robot_order + len(to_floor)]).astype(np.int64,
                                                                             copy=False)


def to_tensors(graphs: Sequence[EtaGraph],
               given: Sequence[tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]]
               | None = None, queue: str = "none") -> Tensors:
    """One disjoint union of ``graphs`` (a batch of one is a single graph); ``given``: their
    :func:`features`, if already known; ``queue``: which queue features (the model's
    ``queue``)."""
    fl, rb, ea, ai, er, en, es, naive, lab, msk, gor = ([] for _ in range(11))
    f_off = r_off = 0
    for g, graph in enumerate(graphs):
        fl.append(graph.floor_x)
        attr, x_robot = given[g] if given is not None else features(graph, queue)
        ea.append(attr)
        rb.append(x_robot)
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
    n_robot = r_off
    eta_robot = torch.from_numpy(np.concatenate(er))
    steps = torch.from_numpy(np.concatenate(es))
    n_eta = int(eta_robot.shape[0])
    length = int(steps.max()) + 1 if n_eta else 0
    seq = torch.full((n_robot, length), -1, dtype=torch.long)
    seq[eta_robot, steps] = torch.arange(n_eta)
    return Tensors(
        x_floor=torch.from_numpy(np.concatenate(fl)),
        x_robot=torch.from_numpy(np.concatenate(rb)),
        eta_attr=torch.from_numpy(np.concatenate(ea)),
        assoc=torch.from_numpy(np.concatenate(ai, axis=1)),
        eta_robot=eta_robot, eta_node=torch.from_numpy(np.concatenate(en)),
        eta_naive=torch.from_numpy(np.concatenate(naive)).double(),
        seq=seq,
        label=torch.from_numpy(np.concatenate(lab)).double() if lab else None,
        mask=torch.from_numpy(np.concatenate(msk)) if msk else None,
        graph_of_robot=torch.from_numpy(np.concatenate(gor)),
    )

EDGE_DIM = 5

__all__ = [
    "ASSOCIATION",
    "EDGE_DIM",
    "ETA",
    "FLOOR",
    "NETWORK_SERVERS",
    "QUEUE_KINDS",
    "QUEUE_SERVERS",
    "REVERSE",
    "ROBOT",
    "ROBOT_DIM",
    "ROUTE_LOAD",
    "WHOLE_FLEET",
    "EtaGraph",
    "Leg",
    "StaticLayer",
    "Tensors",
    "build_graph",
    "edge_dim",
    "eta_counterflow",
    "eta_load",
    "eta_network",
    "eta_networks",
    "eta_queue",
    "eta_replay",
    "eta_replays",
    "features",
    "features_swapped",
    "first_robots",
    "queue_kind",
    "robot_features",
    "to_tensors",
    "whole_fleet_features",
    "with_robot",
]
