"""What one candidate route changes against the reference fleet, and the rows a prediction
gathers: the predictor recomputes only what these say changed."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import TypeVar

import numpy as np
import numpy.typing as npt
import torch

from .graph import EtaGraph
from .tensors import Tensors

_T = TypeVar("_T", bound=np.generic)


class Rows:
    """Row indices to gather, ``x[idx]``; where they are a few runs of consecutive indices
    (a fleet rearranged by moving a robot or two: four runs), copies of those blocks instead
    of a gather row by row (2-3x faster)."""

    FEW = 16

    def __init__(self, idx: npt.NDArray[np.int64]) -> None:
        self.idx = idx
        self.tensor = torch.from_numpy(idx)
        starts = np.flatnonzero(np.diff(idx) != 1) + 1
        bounds = [0, *starts.tolist(), len(idx)]
        self.runs = ([(int(idx[a]), b - a) for a, b in pairwise(bounds)]
                     if len(idx) and len(starts) < self.FEW else None)

    def of(self, x: npt.NDArray[_T]) -> npt.NDArray[_T]:
        """``x[idx]``, a numpy array."""
        if self.runs is None:
            return x[self.idx]
        return np.concatenate([x[s:s + m] for s, m in self.runs])

    def of_tensor(self, x: torch.Tensor, below: int | None = None) -> torch.Tensor:
        """``x[idx]``, a tensor; with ``below``, only the rows ``idx < below`` are read (the
        others are left unset, for the caller to write)."""
        if self.runs is None:
            if below is None:
                return torch.index_select(x, 0, self.tensor)
            if below <= 0:
                return x.new_empty((len(self.idx), *x.shape[1:]))
            return torch.index_select(x, 0, self.tensor.clamp(max=below - 1))
        if below is None:
            return torch.cat([x[s:s + m] for s, m in self.runs])
        out, at = x.new_empty((len(self.idx), *x.shape[1:])), 0
        for s, m in self.runs:
            read = min(m, max(0, below - s))
            if read:
                out[at:at + read] = x[s:s + read]
            at += m
        return out


@dataclass(frozen=True)
class View:
    """One graph's rows in a batch (numpy)."""

    x_robot: npt.NDArray[np.float32]
    eta_attr: npt.NDArray[np.float32]
    eta_robot: npt.NDArray[np.int64]  # local robot index
    eta_node: npt.NDArray[np.int64]  # local floor index
    eta_step: npt.NDArray[np.int64]  # position on the robot's route
    floors: int

    @classmethod
    def of(cls, t: Tensors, g: int, graphs: Sequence[EtaGraph]) -> View:
        r0 = sum(x.robots for x in graphs[:g])
        e0 = sum(len(x.eta_robot) for x in graphs[:g])
        f0 = sum(x.floors for x in graphs[:g])
        graph = graphs[g]
        e1 = e0 + len(graph.eta_robot)
        return cls(t.x_robot[r0:r0 + graph.robots].numpy(), t.eta_attr[e0:e1].numpy(),
                   t.eta_robot[e0:e1].numpy() - r0, t.eta_node[e0:e1].numpy() - f0,
                   graph.eta_step, graph.floors)


@dataclass(frozen=True)
class Changes:
    """What one candidate changes against the reference (indices local to its graph):
    the robots whose own features change, the floor nodes and robot nodes whose HEAT output
    changes, the robots to decode and, for each of them, the first step of its route whose
    prediction can change (before it, the reference's recurrence holds)."""

    features: npt.NDArray[np.int64]
    floors: npt.NDArray[np.bool_]
    nodes: npt.NDArray[np.int64]
    decode: npt.NDArray[np.int64]
    begin: npt.NDArray[np.int64]


def _rows_differ(a: npt.NDArray[np.float32], b: npt.NDArray[np.float32]
                 ) -> npt.NDArray[np.bool_]:
    """``(a != b).any(1)``, column by column (numpy reduces a short axis slowly: 3x)."""
    out: npt.NDArray[np.bool_] = a[:, 0] != b[:, 0]
    for j in range(1, a.shape[1]):
        out |= a[:, j] != b[:, j]
    return out


def changes(ref: View, cand: View, common: int,
            robot_cols: Sequence[int] | None = None,
            message_cols: int | None = None) -> Changes:
    """Against ``ref`` (the same robots on their first ``common`` eta edges, without the
    dispatched one or with it on another route): a robot's HEAT output changes with its
    features or its edges (their reverse messages), a floor node's with the messages into it
    (from a robot whose features changed, along a changed edge, or from the dispatched robot,
    on either route); a robot's prediction changes if its output does (from its first step),
    or from the first floor node on its route whose output does, or from its first edge
    whose attributes change. ``robot_cols``: the robot features the model reads (default
    all); ``message_cols``: how many of the edge attributes (the first) HEAT's messages read
    (default all: the others only the decoder reads, at their edge)."""
    n = len(cand.x_robot) - 1
    x_changed = np.ones(n + 1, dtype=bool)  # the dispatched robot (last) changed
    cols = slice(None) if robot_cols is None else list(robot_cols)
    x_changed[:n] = (ref.x_robot[:n, cols] != cand.x_robot[:n, cols]).any(1)
    width = ref.eta_attr.shape[1]
    read = width if message_cols is None else message_cols
    attr_changed = _rows_differ(ref.eta_attr[:common, :read], cand.eta_attr[:common, :read])
    decoded_only = (_rows_differ(ref.eta_attr[:common, read:], cand.eta_attr[:common, read:])
                    if read < width else None)
    floors = np.zeros(cand.floors, dtype=bool)
    for v in (ref, cand):
        changed = x_changed[v.eta_robot]  # a changed robot sends changed messages
        changed[:common] |= attr_changed
        changed[common:] = True  # the dispatched robot's edges
        floors[v.eta_node[changed]] = True
    rob, node = cand.eta_robot[:common], cand.eta_node[:common]
    own = x_changed.copy()
    own[rob[attr_changed]] = True  # their own edge (and its reverse message) changed
    never = np.iinfo(np.int64).max
    begin = np.where(own, 0, never)
    crossed = floors[node]  # they cross a floor node with changed messages
    if decoded_only is not None:  # or have an edge whose attributes only the decoder reads
        crossed |= decoded_only
    hit = np.flatnonzero(crossed)
    np.minimum.at(begin, rob[hit], cand.eta_step[hit])
    decode = np.flatnonzero(begin < never)
    return Changes(np.flatnonzero(x_changed), floors, np.flatnonzero(own), decode,
                   begin[decode])


__all__ = ["Changes", "Rows", "View", "changes"]
