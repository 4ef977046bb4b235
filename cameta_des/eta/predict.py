"""Predicted arrival times of a whole fleet under each candidate route of one robot: what the
planner agent asks at a dispatch.

The candidates differ in one robot's route, and a robot's effect on the model is local (one
HEAT hop, then a recurrence per robot): between two candidates only the robots whose inputs
change get a different prediction. Those are the robots whose features change (the load of a
node the candidate enters or leaves, so the mean load along their route), the robots with a
changed edge, and the robots that cross a floor node whose incoming messages change. So the
first candidate is one full pass; every other decodes just the robots it reaches and keeps the
first one's predictions for the rest. It is the same model, not an approximation: tested
equal to full passes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from ..routing import Route
from .graph import EtaGraph, StaticLayer, Tensors, build_graph, to_tensors, with_robot
from .model import EtaModel


@dataclass(frozen=True)
class Prediction:
    """``arrival[c, i]``: seconds from now until robot i reaches its goal under candidate c
    (the robot being dispatched is the last, i = R); ``naive`` the same without conflicts;
    ``decoded[c]`` how many robots candidate c had to decode."""

    arrival: npt.NDArray[np.float64]
    naive: npt.NDArray[np.float64]
    decoded: tuple[int, ...]


class EtaPredictor:
    """ETAs of the fleet under candidate routes, from one model on one map."""

    def __init__(self, model: EtaModel, static: StaticLayer, inv_speed: float = 1.0) -> None:
        self.model = model.eval()
        self.static = static
        self.inv_speed = inv_speed

    def predict(self, routes: Sequence[Route], priorities: Sequence[float],
                candidates: Sequence[Route], priority: float,
                start_s: Sequence[float] | None = None, start: float = 0.0) -> Prediction:
        """``routes``, ``priorities``, ``start_s``: the other robots (remaining routes, from
        now); ``candidates``, ``priority``, ``start``: the robot being dispatched.

        All candidates go through the model as one batch (one recurrence for all): the first
        candidate's graph decodes every robot, the others only the robots they reach."""
        base = build_graph(self.static, routes, priorities, self.inv_speed, start_s)
        common, n_robot = len(base.eta_robot), base.robots + 1
        graphs = [with_robot(base, c, priority, self.inv_speed, start) for c in candidates]
        t = to_tensors(graphs)
        views = [_View.of(t, g, graphs) for g in range(len(graphs))]
        chosen = [np.arange(n_robot)] + [affected(views[0], v, common) for v in views[1:]]
        robots = np.concatenate([r + g * n_robot for g, r in enumerate(chosen)])
        with torch.inference_mode():
            out = self.model(t, teacher=False, robots=torch.from_numpy(robots)).numpy()
        arrival, naive = [], []
        first = out[:views[0].edges]
        for g, (graph, view) in enumerate(zip(graphs, views, strict=True)):
            mine = out[view.first_edge:view.first_edge + view.edges].copy()
            keep = np.ones(n_robot, dtype=bool)
            keep[chosen[g]] = False
            reuse = keep[base.eta_robot]
            mine[:common][reuse] = first[:common][reuse]
            goal = _goal_edges(graph)
            arrival.append(mine[goal])
            naive.append(graph.eta_naive.astype(np.float64)[goal])
        return Prediction(np.array(arrival), np.array(naive), tuple(len(c) for c in chosen))


@dataclass(frozen=True)
class _View:
    """One graph's rows in a batch (numpy)."""

    x_robot: npt.NDArray[np.float32]
    eta_attr: npt.NDArray[np.float32]
    eta_robot: npt.NDArray[np.int64]  # local robot index
    eta_node: npt.NDArray[np.int64]  # local floor index
    floors: int
    first_edge: int
    edges: int

    @classmethod
    def of(cls, t: Tensors, g: int, graphs: Sequence[EtaGraph]) -> _View:
        r0 = sum(x.robots for x in graphs[:g])
        e0 = sum(len(x.eta_robot) for x in graphs[:g])
        f0 = sum(x.floors for x in graphs[:g])
        graph = graphs[g]
        e1 = e0 + len(graph.eta_robot)
        return cls(t.x_robot[r0:r0 + graph.robots].numpy(), t.eta_attr[e0:e1].numpy(),
                   t.eta_robot[e0:e1].numpy() - r0, t.eta_node[e0:e1].numpy() - f0,
                   graph.floors, e0, e1 - e0)


def affected(a: _View, b: _View, common: int) -> npt.NDArray[np.int64]:
    """The robots whose prediction can differ between two graphs of the same robots that
    agree on the first ``common`` eta edges' endpoints (only the last robot's route differs).
    """
    n_robot = len(a.x_robot)
    x_changed = (a.x_robot != b.x_robot).any(1)
    x_changed[n_robot - 1] = True  # the dispatched robot itself
    attr_changed = (a.eta_attr[:common] != b.eta_attr[:common]).any(1)
    floors = np.zeros(a.floors, dtype=bool)
    for v in (a, b):
        changed = x_changed[v.eta_robot]  # a changed robot sends changed messages
        changed[:common] |= attr_changed
        changed[common:] = True  # the dispatched robot's edges
        floors[v.eta_node[changed]] = True
    rob, node = b.eta_robot[:common], b.eta_node[:common]
    robots = x_changed.copy()
    robots[rob[attr_changed]] = True  # their own edge (and its reverse message) changed
    robots[rob[floors[node]]] = True  # they cross a floor node with changed messages
    return np.flatnonzero(robots)


def _goal_edges(graph: EtaGraph) -> npt.NDArray[np.int64]:
    """The last edge of every robot (edges come robot by robot, in route order)."""
    counts = np.bincount(graph.eta_robot, minlength=graph.robots)
    return np.cumsum(counts) - 1


__all__ = ["EtaPredictor", "Prediction", "affected"]
