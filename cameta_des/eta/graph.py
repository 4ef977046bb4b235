"""The spatio-temporal heterogeneous graph of the ETA model (paper, "Graph representation").

Node types: ``floor`` (one per floor node of the tile graph: its static features) and
``robot`` (its priority). Edge types: ``association`` (floor -> floor, the tile graph's edges
with their self-loops, no features), ``eta`` (robot -> every floor node on its route, one per
visit: duration in the node, naive time of leaving it, timestamp = position along the route)
and ``reverse`` (floor -> robot, the same pairs: so robots hear about the tiles they will cross;
HEAT's messages only reach the destination node). The static layer (floor nodes, association
edges) is built once per map. Each eta edge also carries the *load* of its node during the
robot's stay (``features.eta_load``).

For ``HEATConv`` every node lives in one index space, floors first (``0 .. F-1``) then robots
(``F .. F+R-1``), and every edge carries a 5-wide attribute (zeros on association edges);
wider for a model that reads queue features (``queues.QUEUE_KINDS``: ``eta_queue``'s 2,
``eta_network``'s 4, ``eta_replay``'s 2, or the last two together).

The features on the eta edges are made in :mod:`.features` and :mod:`.queues`; the
tensors the model reads, in :mod:`.tensors`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..route import Leg, leg_arrays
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


ROBOT_DIM = 3
ROUTE_LOAD = 1  # the robot feature a model may go without (EtaModel's ``route_load``)

# the eta edge attributes' columns: seconds in the node (/10), the naive time of leaving it
# and the position on the route (scaled), the load and the counterflow (per robot the node
# admits); a queue model's features after them
DUR, NAIVE, STEP, LOAD, FLOW = range(5)
EDGE_DIM = 5


__all__ = [
    "ASSOCIATION",
    "DUR",
    "EDGE_DIM",
    "ETA",
    "FLOOR",
    "FLOW",
    "LOAD",
    "NAIVE",
    "PRIORITY_SCALE",
    "REVERSE",
    "ROBOT",
    "ROBOT_DIM",
    "ROUTE_LOAD",
    "STEP",
    "STEP_SCALE",
    "TILE_CELLS",
    "TILE_SIDE",
    "TIME_SCALE",
    "EtaGraph",
    "StaticLayer",
    "build_graph",
    "first_robots",
    "with_robot",
]
