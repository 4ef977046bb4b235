"""The ETA graphs as the model reads them: one batch of tensors in HEAT's joint index space
(floors, then robots), the edges sorted by destination, and the edges into some nodes for a
hop over part of the graph."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
import torch

from .features import features
from .graph import FLOOR, ROBOT, EtaGraph
from .kernels import address, refuse

try:  # the edges into some nodes found in C (setup.py builds heat.c; PyTorch operations without)
    from .heat import into as fused_into
except ImportError:
    fused_into = None  # type: ignore[assignment]


@dataclass
class Tensors:
    """An :class:`EtaGraph` (or a batch of them) ready for the model. The joint graph's edge
    list and its CSR by destination (HEAT's) are made when first read: the planner's
    candidates read only the edges into some nodes (:meth:`edges_into`)."""

    x_floor: torch.Tensor  # (F, 10)
    x_robot: torch.Tensor  # (R, ROBOT_DIM) priority, route load, fleet density
    eta_attr: torch.Tensor  # (E, 5) duration, naive leave time, step, load, counterflow
    # wider with the queue features (queues.QUEUE_KINDS)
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


__all__ = ["Tensors", "to_tensors"]
