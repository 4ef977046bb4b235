"""The eta edges' and robots' features: load and counterflow of a stay at its node, the
robots' route load and the fleet's density, and the same again after a candidate route swaps
one robot's edges (without computing the rest again)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .graph import (
    DUR,
    EDGE_DIM,
    FLOW,
    LOAD,
    NAIVE,
    PRIORITY_SCALE,
    STEP,
    STEP_SCALE,
    TIME_SCALE,
    EtaGraph,
    _Axis,
    _cells,
    _neighbours,
    _overlapping,
    _per_cell,
    _stays,
)
from .queues import _queue_waits, edge_dim, eta_queue, whole_fleet_features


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
    attr = np.empty((len(graph.eta_node), EDGE_DIM), dtype=np.float32)
    attr[:, DUR] = graph.eta_dur / 10.0
    attr[:, NAIVE] = graph.eta_naive / TIME_SCALE
    attr[:, STEP] = graph.eta_step / STEP_SCALE
    attr[:, LOAD] = load
    attr[:, FLOW] = eta_counterflow(graph)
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
    load, flow = np.rint(ref_attr[sub, LOAD] * cells), np.rint(ref_attr[sub, FLOW] * cells)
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
    attr[came_idx, DUR] = graph.eta_dur[common:] / 10.0
    attr[came_idx, NAIVE] = graph.eta_naive[common:] / TIME_SCALE
    attr[came_idx, STEP] = graph.eta_step[common:] / STEP_SCALE
    for at, node, ld, fl in ((sub, first.node, load, flow),
                             (came_idx, came.node, came_load, came_flow)):
        attr[at, LOAD] = _per_cell(graph, node, ld.astype(np.int64))
        attr[at, FLOW] = _per_cell(graph, node, fl.astype(np.int64))
    if queue == "local":  # every stay at the nodes involved: the first edges there, those that came
        there = np.concatenate([sub, came_idx])
        attr[there, EDGE_DIM:] = _queue_waits(graph, there)
    elif queue != "none":
        attr[:, EDGE_DIM:] = (whole_fleet_features([graph], queue)[0]
                              if whole_fleet is None else whole_fleet)
    return attr, robot_features(graph, attr[:, LOAD] if route_load else None)


__all__ = ["eta_counterflow", "eta_load", "features", "features_swapped", "robot_features"]
