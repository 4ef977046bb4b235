"""Predicted arrival times of a whole fleet under each candidate route of one robot: what the
planner agent asks at a dispatch.

The candidates differ in one robot's route, and a robot's effect on the model is local (one
HEAT hop, then a recurrence per robot): between two candidates only some robots' predictions
change. Those are the robots whose features change (the load of a node either route crosses,
so the mean load along their route), the robots with a changed edge, and the robots that
cross a floor node whose incoming messages change. So the first candidate is predicted in
full, and the others, in one batch, recompute just the features at the nodes the two routes
cross, the HEAT hop at the nodes whose inputs changed and the recurrence of the robots they
reach, keeping the first candidate's results for the rest. It is the same model, not an
approximation: tested equal to full passes.

The first candidate is itself reused: after :meth:`EtaPredictor.commit`, a dispatch whose
first candidate makes exactly the committed fleet (robots dispatched one after another at the
same moment, as at the start of a one-shot run, each counted on its shortest route until its
turn) starts from the committed predictions, rearranged, instead of a full pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from .allocator import reuse_freed_memory
from .graph import (
    EtaGraph,
    Leg,
    StaticLayer,
    Tensors,
    build_graph,
    features_plus,
    to_tensors,
    with_robot,
)
from .model import EtaModel


@dataclass(frozen=True)
class Prediction:
    """``arrival[c, i]``: seconds from now until robot i reaches its goal under candidate c
    (the robot being dispatched is the last, i = R); ``naive`` the same without conflicts;
    ``decoded[c]`` how many robots candidate c had to decode; ``base_reused``: whether the
    fleet's predictions came from the last commit."""

    arrival: npt.NDArray[np.float64]
    naive: npt.NDArray[np.float64]
    decoded: tuple[int, ...]
    base_reused: bool


@dataclass(frozen=True)
class _State:
    graph: EtaGraph
    out: npt.NDArray[np.float64]  # predicted leave time of every eta edge
    view: _View  # its features
    h: torch.Tensor  # its nodes after the HEAT hop


class EtaPredictor:
    """ETAs of the fleet under candidate routes, from one model on one map."""

    def __init__(self, model: EtaModel, static: StaticLayer, inv_speed: float = 1.0) -> None:
        reuse_freed_memory()  # a dispatch's tensors would page-fault afresh every time
        self.model = model.eval()
        self.static = static
        self.inv_speed = inv_speed
        self._base: tuple[_State, npt.NDArray[np.int64] | None] | None = None
        self._pending: list[tuple[_State, npt.NDArray[np.int64] | None]] = []

    def predict(self, routes: Sequence[Leg], priorities: Sequence[float],
                candidates: Sequence[Leg], priority: float | Sequence[float],
                start_s: Sequence[float] | None = None, start: float = 0.0,
                fleet: int = 0, ids: Sequence[int] | None = None,
                robot_id: int = -1) -> Prediction:
        """``routes``, ``priorities``, ``start_s``: the other robots (remaining routes, from
        now); ``candidates``, ``priority`` (one, or one per candidate), ``start``: the robot
        being dispatched; ``fleet``: robots on the floor (the density feature), if more than
        these; ``ids``, ``robot_id``: who they are, so that a fleet committed just before can
        be found again in another order.

        Only what a candidate changes is computed again: the features at the floor nodes it
        and the first candidate cross, the HEAT hop at the nodes whose inputs changed, the
        recurrence of the robots it reaches; the rest is the first candidate's."""
        graph = build_graph(self.static, routes, priorities, self.inv_speed, start_s)
        graph.fleet = fleet
        k = len(candidates)
        prio = [float(priority)] * k if np.ndim(priority) == 0 else list(priority)  # type: ignore[arg-type]
        graphs = [with_robot(graph, c, p, self.inv_speed, start)
                  for c, p in zip(candidates, prio, strict=True)]
        order = None if ids is None else np.asarray([*ids, robot_id], dtype=np.int64)
        ref = self._reuse(order, graphs[0])
        reused = ref is not None
        if ref is None:
            ref, n0 = self._full(graphs[0])
        else:
            n0 = 0
        common = len(graph.eta_robot)
        gone = graphs[0].eta_node[common:]  # the first candidate's nodes
        feats = [features_plus(ref.view.eta_attr[:common], g, gone) for g in graphs[1:]]
        states = [(ref, n0), *self._partial(ref, graphs[1:], feats, common)]
        self._pending = [(s, order) for s, _ in states]
        arrival = np.array([s.out[s.graph.goal_edges()] for s, _ in states])
        naive = np.array([g.eta_naive.astype(np.float64)[g.goal_edges()] for g in graphs])
        return Prediction(arrival, naive, tuple(n for _, n in states), reused)

    def _reuse(self, order: npt.NDArray[np.int64] | None, first: EtaGraph) -> _State | None:
        """The committed fleet, in ``order``, if it is exactly ``first`` (the fleet with the
        robot on its first candidate): robots dispatched one after another at one moment."""
        if self._base is None or order is None:
            return None
        state, ids = self._base
        if ids is None or len(ids) != len(order) or set(ids.tolist()) != set(order.tolist()):
            return None
        pos = {int(r): i for i, r in enumerate(ids)}
        moved = _permuted(state, np.asarray([pos[int(r)] for r in order], dtype=np.int64))
        return moved if _same(moved.graph, first) else None

    def _partial(self, ref: _State, graphs: Sequence[EtaGraph],
                 feats: Sequence[tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]],
                 common: int) -> list[tuple[_State, int]]:
        """Candidates against ``ref`` (the same fleet with the dispatched robot on another
        route), in one batch: their states and how many robots each decoded."""
        if not graphs:
            return []
        k, n_floor, n = len(graphs), ref.graph.floors, graphs[0].robots  # n: with the robot
        t = to_tensors(graphs, feats)
        views = [_View.of(t, g, graphs) for g in range(k)]
        first_edge = np.cumsum([0] + [len(g.eta_robot) for g in graphs])
        found = [changes(ref.view, v, common, self.model.robot_cols) for v in views]
        robots_at = k * n_floor  # where the batch's robot nodes begin
        h = ref.h.new_empty((robots_at + k * n, int(ref.h.shape[1])))
        rows = []
        for g, c in enumerate(found):  # the reference's nodes, then those that changed
            h[g * n_floor:(g + 1) * n_floor] = ref.h[:n_floor]
            at = robots_at + g * n
            h[at:at + n] = ref.h[n_floor:]
            rows += [np.flatnonzero(c.floors) + g * n_floor, c.nodes + at]
        decode = np.concatenate([c.decode + g * n for g, c in enumerate(found)])
        with torch.inference_mode():
            sel = torch.from_numpy(np.concatenate(rows))
            h[sel] = self.model.nodes(t, sel)
            out = self.model(t, teacher=False, robots=torch.from_numpy(decode), h=h).numpy()
        states = []
        for g, (cand, view) in enumerate(zip(graphs, views, strict=True)):
            mine = out[first_edge[g]:first_edge[g + 1]].copy()
            keep = np.ones(n, dtype=bool)
            keep[found[g].decode] = False
            reuse = keep[cand.eta_robot[:common]]
            mine[:common][reuse] = ref.out[:common][reuse]
            at = robots_at + g * n
            mine_h = torch.cat([h[g * n_floor:(g + 1) * n_floor], h[at:at + n]])
            states.append((_State(cand, mine, view, mine_h), len(found[g].decode)))
        return states

    def _full(self, graph: EtaGraph) -> tuple[_State, int]:
        t = to_tensors([graph])
        with torch.inference_mode():
            h = self.model.nodes(t)
            out = self.model(t, teacher=False, h=h).numpy()
        return _State(graph, out, _View.of(t, 0, [graph]), h), graph.robots

    def commit(self, index: int) -> None:
        """Candidate ``index`` of the last prediction was dispatched: its fleet is the base of
        the next prediction if nothing else changes in between."""
        self._base = self._pending[index] if 0 <= index < len(self._pending) else None
        self._pending = []


def _permuted(state: _State, order: npt.NDArray[np.int64]) -> _State:
    """``state`` with its robots in ``order`` (old robot indices, new order): the same fleet,
    so the same features, node outputs and predictions, rearranged."""
    g, v = state.graph, state.view
    counts = np.bincount(g.eta_robot, minlength=g.robots)
    first = np.cumsum(counts) - counts
    c = counts[order]
    ends = np.cumsum(c)
    perm = np.repeat(first[order] - (ends - c), c) + np.arange(int(ends[-1]) if len(c) else 0)
    robot = np.repeat(np.arange(len(order)), c)
    graph = EtaGraph(g.floor_x, g.assoc, g.robot_prio[order], robot, g.eta_node[perm],
                     g.eta_step[perm], g.eta_dur[perm], g.eta_naive[perm], fleet=g.fleet)
    view = _View(v.x_robot[order], v.eta_attr[perm], robot, g.eta_node[perm], v.floors)
    idx = torch.from_numpy(order)
    h = torch.cat([state.h[:g.floors], state.h[g.floors:][idx]])
    return _State(graph, state.out[perm], view, h)


def _same(a: EtaGraph, b: EtaGraph) -> bool:
    return (a.fleet == b.fleet and len(a.eta_robot) == len(b.eta_robot)
            and np.array_equal(a.robot_prio, b.robot_prio)
            and all(np.array_equal(x, y) for x, y in (
                (a.eta_robot, b.eta_robot), (a.eta_node, b.eta_node), (a.eta_step, b.eta_step),
                (a.eta_dur, b.eta_dur), (a.eta_naive, b.eta_naive))))


@dataclass(frozen=True)
class _View:
    """One graph's rows in a batch (numpy)."""

    x_robot: npt.NDArray[np.float32]
    eta_attr: npt.NDArray[np.float32]
    eta_robot: npt.NDArray[np.int64]  # local robot index
    eta_node: npt.NDArray[np.int64]  # local floor index
    floors: int

    @classmethod
    def of(cls, t: Tensors, g: int, graphs: Sequence[EtaGraph]) -> _View:
        r0 = sum(x.robots for x in graphs[:g])
        e0 = sum(len(x.eta_robot) for x in graphs[:g])
        f0 = sum(x.floors for x in graphs[:g])
        graph = graphs[g]
        e1 = e0 + len(graph.eta_robot)
        return cls(t.x_robot[r0:r0 + graph.robots].numpy(), t.eta_attr[e0:e1].numpy(),
                   t.eta_robot[e0:e1].numpy() - r0, t.eta_node[e0:e1].numpy() - f0,
                   graph.floors)


@dataclass(frozen=True)
class Changes:
    """What one candidate changes against the reference (indices local to its graph):
    the floor nodes and robot nodes whose HEAT output changes, and the robots to decode."""

    floors: npt.NDArray[np.bool_]
    nodes: npt.NDArray[np.int64]
    decode: npt.NDArray[np.int64]


def changes(ref: _View, cand: _View, common: int,
            robot_cols: Sequence[int] | None = None) -> Changes:
    """Against ``ref`` (the same robots on their first ``common`` eta edges, without the
    dispatched one or with it on another route): a robot's HEAT output changes with its
    features or its edges (their reverse messages), a floor node's with the messages into it
    (from a robot whose features changed, along a changed edge, or from the dispatched robot,
    on either route); a robot's prediction changes if its output or a floor node on its route
    does. ``robot_cols``: the robot features the model reads (default all)."""
    n = len(cand.x_robot) - 1
    x_changed = np.ones(n + 1, dtype=bool)  # the dispatched robot (last) changed
    cols = slice(None) if robot_cols is None else list(robot_cols)
    x_changed[:n] = (ref.x_robot[:n, cols] != cand.x_robot[:n, cols]).any(1)
    attr_changed = (ref.eta_attr[:common] != cand.eta_attr[:common]).any(1)
    floors = np.zeros(cand.floors, dtype=bool)
    for v in (ref, cand):
        changed = x_changed[v.eta_robot]  # a changed robot sends changed messages
        changed[:common] |= attr_changed
        changed[common:] = True  # the dispatched robot's edges
        floors[v.eta_node[changed]] = True
    rob, node = cand.eta_robot[:common], cand.eta_node[:common]
    own = x_changed.copy()
    own[rob[attr_changed]] = True  # their own edge (and its reverse message) changed
    decode = own.copy()
    decode[rob[floors[node]]] = True  # they cross a floor node with changed messages
    return Changes(floors, np.flatnonzero(own), np.flatnonzero(decode))


__all__ = ["Changes", "EtaPredictor", "Prediction", "changes"]
