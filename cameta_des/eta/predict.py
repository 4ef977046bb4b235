"""Predicted arrival times of a whole fleet under each candidate route of one robot: what the
planner agent asks at a dispatch.

The candidates differ in one robot's route, and a robot's effect on the model is local (one
HEAT hop, then a recurrence per robot): between two candidates only some robots' predictions
change. Those are the robots whose features change (the load of a node either route crosses,
so the mean load along their route), the robots with a changed edge, and the robots that
cross a floor node whose incoming messages change; of a model whose messages do not carry
the queue features (``queue_messages``), a robot whose queue features alone change is
decoded from its first changed edge, and reaches no one else. So the first candidate is
predicted in full, and the others, in one batch, recompute just the features at the nodes
the two routes cross, HEAT's terms of each node alone for the robots whose own features
changed, the HEAT hop (and the edge updater's product of its output) at the nodes whose
inputs changed and the recurrence of the robots they reach, keeping the first candidate's
results for the rest. A robot reached only through a floor node is taken up at that node,
from the decoder's state the first candidate left there (the steps before it read nothing
that changed). It is the same model, not an approximation: tested equal to full passes.

The first candidate is itself reused: after :meth:`EtaPredictor.commit`, a dispatch whose
first candidate makes exactly the committed fleet (robots dispatched one after another at the
same moment, as at the start of a one-shot run, each counted on its shortest route until its
turn) starts from the committed predictions, rearranged, instead of a full pass, and from
the committed graph: the fleet is not built again (a robot on the same leg as before, or on
one with the same nodes and lengths, is on the same edges; another is compared edge by edge).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import TypeVar

import numpy as np
import numpy.typing as npt
import torch

from ..route import Leg, leg_arrays
from .allocator import reuse_freed_memory
from .changes import Rows, View, changes
from .features import features_swapped
from .graph import EtaGraph, StaticLayer, build_graph, first_robots, with_robot
from .model import EtaModel
from .queues import WHOLE_FLEET, whole_fleet_features
from .tensors import Tensors, to_tensors
from .terms import Decoded, NodeTerms, Resume

_T = TypeVar("_T", bound=np.generic)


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
    decoded_edges: tuple[int, ...]  # of those robots' eta edges, how many candidate c decoded
    # (a robot is taken up where its prediction can first change)


@dataclass(frozen=True)
class _Work:
    robots: int  # decoded
    edges: int  # of their eta edges, decoded


@dataclass(frozen=True)
class _State:
    graph: EtaGraph
    out: npt.NDArray[np.float64]  # predicted leave time of every eta edge
    view: View  # its features
    nodes: _Nodes  # what the model computed per node
    memory: _Memory  # the decoder's state after every eta edge


@dataclass(frozen=True)
class _Nodes:
    """A state's results per node, its floor nodes and its robots apart: HEAT's terms of
    each node alone, its output after the hop, and the edge updater's product of that
    output. Another candidate computes them again only where they change."""

    terms_floor: NodeTerms
    terms_robot: NodeTerms
    h_floor: torch.Tensor
    h_robot: torch.Tensor
    up_floor: torch.Tensor
    up_robot: torch.Tensor

    @classmethod
    def of(cls, terms: NodeTerms, h: torch.Tensor, up: torch.Tensor,
           floors: tuple[int, int], robots: tuple[int, int]) -> _Nodes:
        """One graph's rows ``floors`` and ``robots`` (``(first, end)``) of a batch's nodes."""
        (f0, f1), (r0, r1) = floors, robots
        return cls(terms.part(f0, f1), terms.part(r0, r1), h[f0:f1], h[r0:r1], up[f0:f1],
                   up[r0:r1])


@dataclass(frozen=True)
class _Memory:
    """The decoder's GRU state (E, H) and accumulated delay (E,) after every eta edge of a
    state, so that another candidate can take a robot up half-way along its route. A
    candidate's is its reference's with the edges it decoded written over (``patch``), read
    whole only when it is the next reference (the committed candidate: one of k)."""

    state: torch.Tensor
    delay: torch.Tensor
    patch: _Patch | None = None

    @classmethod
    def of(cls, d: Decoded, n_edges: int) -> _Memory:
        """From what decoded every edge of a graph (a batch of one)."""
        empty = cls(d.state.new_empty((0, int(d.state.shape[1]))), d.delay.new_empty(0))
        return replace(empty, patch=_Patch(0, n_edges, 0, d)).rows(Rows(np.arange(n_edges)))

    def rows(self, idx: Rows) -> _Memory:
        """Rows ``idx`` of the memory with its patch applied, read from the reference's and
        the patch's rows at once."""
        p = self.patch
        if p is None:
            return _Memory(idx.of_tensor(self.state), idx.of_tensor(self.delay))
        at, ours = p.written()
        patched = torch.full((p.n_edges,), -1, dtype=torch.long)
        patched[at] = ours
        src = torch.index_select(patched, 0, idx.tensor)  # a row of the patch's, or -1
        new = torch.nonzero(src >= 0)[:, 0]
        src = torch.index_select(src, 0, new)

        def read(mine: torch.Tensor, theirs: torch.Tensor) -> torch.Tensor:
            # rows past ``common`` are all patched: what is read there is written over
            out = idx.of_tensor(mine, below=p.common)
            return out.index_copy_(0, new, torch.index_select(theirs, 0, src))

        return _Memory(read(self.state, p.decoded.state), read(self.delay, p.decoded.delay))


@dataclass(frozen=True)
class _Patch:
    """A candidate's decoder memory against its reference's: both share the first ``common``
    of its ``n_edges`` edges; those of its edges that ``decoded`` decoded again (the
    candidate's edges begin at ``first`` in that batch; every edge past ``common`` among
    them) are written over."""

    common: int
    n_edges: int
    first: int
    decoded: Decoded

    def written(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The candidate's edges written over (its own indices) and their rows in
        ``decoded``."""
        d = self.decoded
        ours = torch.nonzero((d.edges >= self.first)
                             & (d.edges < self.first + self.n_edges))[:, 0]
        return torch.index_select(d.edges, 0, ours) - self.first, ours


class EtaPredictor:
    """ETAs of the fleet under candidate routes, from one model on one map."""

    def __init__(self, model: EtaModel, static: StaticLayer, inv_speed: float = 1.0) -> None:
        reuse_freed_memory()  # a dispatch's tensors would page-fault afresh every time
        self.model = model.eval()
        self.static = static
        self.inv_speed = inv_speed
        self._base: tuple[_State, _Fleet] | None = None
        self._pending: list[tuple[_State, _Fleet]] = []

    def predict(self, routes: Sequence[Leg], priorities: Sequence[float] | npt.NDArray[np.float64],
                candidates: Sequence[Leg], priority: float | Sequence[float],
                start_s: Sequence[float] | None = None, start: float = 0.0,
                fleet: int = 0, ids: Sequence[int] | npt.NDArray[np.int64] | None = None,
                robot_id: int = -1) -> Prediction:
        """``routes``, ``priorities``, ``start_s``: the other robots (remaining routes, from
        now); ``candidates``, ``priority`` (one, or one per candidate), ``start``: the robot
        being dispatched; ``fleet``: robots on the floor (the density feature), if more than
        these; ``ids``, ``robot_id``: who they are, so that a fleet committed just before can
        be found again in another order.

        Only what a candidate changes is computed again: the features at the floor nodes it
        and the first candidate cross, the HEAT hop at the nodes whose inputs changed, the
        recurrence of the robots it reaches; the rest is the first candidate's."""
        with _pytorch_on_one_thread() as threads:  # (the C recurrence's)
            k = len(candidates)
            prio = [float(priority)] * k if np.ndim(priority) == 0 else list(priority)  # type: ignore[arg-type]
            order = None if ids is None else np.append(np.asarray(ids, dtype=np.int64), robot_id)
            starts = np.append(np.zeros(len(routes)) if start_s is None
                               else np.asarray(start_s, dtype=np.float64), start)
            fleet_now = _Fleet(order, (*routes, candidates[0]), starts,
                               np.append(np.asarray(priorities, dtype=np.float32),
                                         np.float32(prio[0])), fleet)
            ref = self._reuse(fleet_now)
            reused = ref is not None
            if ref is None:
                graph = build_graph(self.static, routes, priorities, self.inv_speed, start_s)
                graph.fleet = fleet
                ref, n0 = self._full(with_robot(graph, candidates[0], prio[0], self.inv_speed,
                                                start), threads)
            else:  # the fleet without the robot: the committed one's first edges
                graph = first_robots(ref.graph, len(routes))
                n0 = _Work(0, 0)
            graphs = [ref.graph, *(with_robot(graph, c, p, self.inv_speed, start)
                                   for c, p in zip(candidates[1:], prio[1:], strict=True))]
            common = len(graph.eta_robot)
            # the network of queues simulates the whole fleet for each candidate: all of them
            # at once, on the recurrence's threads (the networks, then the replays)
            queue = self.model.queue
            nets: Sequence[npt.NDArray[np.float32] | None] = [None] * (k - 1)
            if queue in WHOLE_FLEET:
                nets = whole_fleet_features(graphs[1:], queue, threads=threads)
            feats = [features_swapped(ref.view.eta_attr, ref.graph, g, common,
                                      queue=queue, route_load=self.model.route_load,
                                      whole_fleet=net)
                     for g, net in zip(graphs[1:], nets, strict=True)]
            states = [(ref, n0), *self._partial(ref, graphs[1:], feats, common, threads)]
            self._pending = [(s, fleet_now.dispatched(c, p))
                             for (s, _), c, p in zip(states, candidates, prio, strict=True)]
            # each robot's last edge: the other robots' are where they are in ``graph``
            others = graph.goal_edges()
            goals = [np.append(others, len(g.eta_robot) - 1) for g in graphs]
            arrival = np.array([s.out[goal] for (s, _), goal in zip(states, goals, strict=True)])
            naive = np.array([g.eta_naive[goal].astype(np.float64)
                              for g, goal in zip(graphs, goals, strict=True)])
            return Prediction(arrival, naive, tuple(w.robots for _, w in states), reused,
                              tuple(w.edges for _, w in states))

    def _reuse(self, now: _Fleet) -> _State | None:
        """The committed fleet, rearranged, if it is exactly ``now`` (the fleet with the robot
        on its first candidate) in another order: robots dispatched one after another at one
        moment. A robot on another leg object than before is compared by its edges."""
        if self._base is None:
            return None
        state, then = self._base
        where = then.found(now)
        if where is None:
            return None
        moved = _permuted(state, where)
        n = len(now.legs)  # the same leg objects (compared at once), or legs found equal
        same = (np.fromiter(map(id, now.legs), np.int64, n)
                == np.fromiter(map(id, then.legs), np.int64, len(then.legs))[where])
        for i in np.flatnonzero(~same).tolist():
            leg, old = now.legs[i], then.legs[int(where[i])]
            if not (_same_arrays(leg, old) or self._same_robot(moved.graph, i, leg, now)):
                return None
        return moved

    def _same_robot(self, graph: EtaGraph, i: int, leg: Leg, fleet: _Fleet) -> bool:
        """Whether robot ``i``'s edges in ``graph`` are those of ``leg`` (with its start and
        priority in ``fleet``)."""
        one = build_graph(self.static, [leg], [float(fleet.priorities[i])], self.inv_speed,
                          [float(fleet.starts[i])])
        lo, hi = np.searchsorted(graph.eta_robot, [i, i + 1])
        return all(np.array_equal(mine[lo:hi], theirs) for mine, theirs in (
            (graph.eta_node, one.eta_node), (graph.eta_step, one.eta_step),
            (graph.eta_dur, one.eta_dur), (graph.eta_naive, one.eta_naive)))

    def _partial(self, ref: _State, graphs: Sequence[EtaGraph],
                 feats: Sequence[tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]],
                 common: int, threads: int) -> list[tuple[_State, _Work]]:
        """Candidates against ``ref`` (the same fleet with the dispatched robot on another
        route), in one batch: their states and what each decoded (the recurrence on
        ``threads`` threads). Only what a candidate changes is computed again: the nodes
        whose features or messages changed, and each robot's recurrence from the first step
        whose input changed (taken up from the reference's memory of the step before)."""
        if not graphs:
            return []
        k, n_floor, n = len(graphs), ref.graph.floors, graphs[0].robots  # n: with the robot
        tensors = to_tensors(graphs, feats)
        views = [View.of(tensors, g, graphs) for g in range(k)]
        first_edge = np.cumsum([0] + [len(g.eta_robot) for g in graphs])
        found = [changes(ref.view, v, common, self.model.robot_cols, self.model.message_cols)
                 for v in views]
        robots_at = k * n_floor  # where the batch's robot nodes begin
        # the reference's node tables for every candidate, floors first, then robots
        rn = ref.nodes
        terms = NodeTerms.cat([rn.terms_floor] * k + [rn.terms_robot] * k)
        hidden = torch.cat([rn.h_floor] * k + [rn.h_robot] * k)
        updater = torch.cat([rn.up_floor] * k + [rn.up_robot] * k)

        def batched(part: str) -> npt.NDArray[np.int64]:  # a changes' field, batch indices
            return np.concatenate([getattr(c, part) + g * n for g, c in enumerate(found)])

        changed_floors = np.concatenate([np.flatnonzero(c.floors) + g * n_floor
                                         for g, c in enumerate(found)])
        own, featured, decoded_robots = batched("nodes"), batched("features"), batched("decode")
        first_steps = np.concatenate([c.begin for c in found])
        assert ref.memory.patch is None, "a reference's memory is whole"
        with torch.inference_mode():
            refeatured = torch.from_numpy(featured + robots_at)  # own features changed
            terms.put(refeatured, self.model.node_terms(tensors, refeatured))
            changed = torch.from_numpy(np.concatenate([changed_floors, own + robots_at]))
            hidden_changed = self.model.nodes(tensors, changed, terms)
            hidden[changed] = hidden_changed
            updater[changed] = self.model.updater_parts(hidden_changed, len(changed_floors))
            robots, steps = torch.from_numpy(decoded_robots), torch.from_numpy(first_steps)
            resume = self._resumed(ref, tensors, robots, steps, first_edge)
            decoded = self.model.decode(tensors, teacher=False, robots=robots, h=hidden,
                                        resume=resume, parts=updater, threads=threads)
        out = decoded.out.numpy()
        edges_of = np.bincount(
            np.searchsorted(first_edge, decoded.edges.numpy(), side="right") - 1, minlength=k)
        never = np.iinfo(np.int64).max
        states = []
        for g, (cand, view) in enumerate(zip(graphs, views, strict=True)):
            lo, hi = int(first_edge[g]), int(first_edge[g + 1])
            mine = out[lo:hi].copy()
            # the edges before a robot's first decoded step keep the reference's times
            start = np.full(n, never)
            start[found[g].decode] = found[g].begin
            kept = cand.eta_step[:common] < start[cand.eta_robot[:common]]
            mine[:common][kept] = ref.out[:common][kept]
            first = robots_at + g * n
            memory = _Memory(ref.memory.state, ref.memory.delay,
                             _Patch(common, hi - lo, lo, decoded))
            nodes = _Nodes.of(terms, hidden, updater, (g * n_floor, (g + 1) * n_floor),
                              (first, first + n))
            states.append((_State(cand, mine, view, nodes, memory),
                           _Work(len(found[g].decode), int(edges_of[g]))))
        return states

    @staticmethod
    def _resumed(ref: _State, tensors: Tensors, robots: torch.Tensor, steps: torch.Tensor,
                 first_edge: npt.NDArray[np.int64]) -> Resume:
        """Where each decoded robot's recurrence resumes: at step ``steps`` (0: from the
        start), with the reference's state and delay after the step before (its edge in the
        reference, the batch's edge less the candidate's first)."""
        later = steps > 0
        before = tensors.seq[robots[later], steps[later] - 1]
        before -= torch.from_numpy(first_edge[:-1])[tensors.graph_of_robot[robots[later]]]
        width = int(ref.memory.state.shape[1])
        state = ref.memory.state.new_zeros((len(robots), width))
        delay = ref.memory.delay.new_zeros(len(robots))
        state[later] = torch.index_select(ref.memory.state, 0, before)
        delay[later] = torch.index_select(ref.memory.delay, 0, before)
        return Resume(steps, state, delay)

    def _full(self, graph: EtaGraph, threads: int) -> tuple[_State, _Work]:
        t = to_tensors([graph], queue=self.model.queue)
        with torch.inference_mode():
            terms = self.model.node_terms(t)
            h = self.model.nodes(t, terms=terms)
            up = self.model.updater_parts(h, graph.floors)
            d = self.model.decode(t, teacher=False, h=h, parts=up, threads=threads)
        memory = _Memory.of(d, len(graph.eta_robot))
        f = graph.floors
        nodes = _Nodes.of(terms, h, up, (0, f), (f, f + graph.robots))
        return (_State(graph, d.out.numpy(), View.of(t, 0, [graph]), nodes, memory),
                _Work(graph.robots, len(graph.eta_robot)))

    def commit(self, index: int) -> None:
        """Candidate ``index`` of the last prediction was dispatched: its fleet is the base of
        the next prediction if nothing else changes in between."""
        self._base = None
        if 0 <= index < len(self._pending):
            self._base = self._pending[index]  # its memory made whole when it is read
        self._pending = []


@contextmanager
def _pytorch_on_one_thread() -> Iterator[int]:
    """PyTorch's own operations on one thread while a prediction runs; its threads (yielded)
    go to the decoder's recurrence in C. A prediction's hundreds of operations are small:
    PyTorch's threads split each for little and, between them, wait spinning on the cores
    that the recurrence's threads need (warehouse-500's one-shot dispatch on this 2-core
    machine, the two ways alternating prediction by prediction: 31.2 against 35.2 s of
    prediction in four runs; warehouse-1000's, the recurrence alone: 12.0 against 15.5 s)."""
    threads = torch.get_num_threads()
    if threads > 1:
        torch.set_num_threads(1)
    try:
        yield threads
    finally:
        if threads > 1:
            torch.set_num_threads(threads)


def _permuted(state: _State, order: npt.NDArray[np.int64]) -> _State:
    """``state`` with its robots in ``order`` (old robot indices, new order): the same fleet,
    so the same features, node outputs and predictions, rearranged."""
    g, v = state.graph, state.view
    counts = np.bincount(g.eta_robot, minlength=g.robots)
    first = np.cumsum(counts) - counts
    c = counts[order]
    ends = np.cumsum(c)
    perm = Rows(np.repeat(first[order] - (ends - c), c)
                 + np.arange(int(ends[-1]) if len(c) else 0))
    take = perm.of
    robot = np.repeat(np.arange(len(order)), c)
    graph = EtaGraph(g.floor_x, g.assoc, g.robot_prio[order], robot, take(g.eta_node),
                     take(g.eta_step), take(g.eta_dur), take(g.eta_naive), fleet=g.fleet)
    view = View(v.x_robot[order], take(v.eta_attr), robot, graph.eta_node, graph.eta_step,
                 v.floors)
    idx = torch.from_numpy(order)
    n = state.nodes
    nodes = replace(n, terms_robot=n.terms_robot.rows(idx),
                    h_robot=torch.index_select(n.h_robot, 0, idx),
                    up_robot=torch.index_select(n.up_robot, 0, idx))
    return _State(graph, perm.of(state.out), view, nodes, state.memory.rows(perm))


def _same_arrays(a: Leg, b: Leg) -> bool:
    """Whether two legs have the same floor nodes and cell lengths."""
    return all(np.array_equal(x, y) for x, y in zip(leg_arrays(a), leg_arrays(b), strict=True))


@dataclass(frozen=True)
class _Fleet:
    """Who a prediction was for: the robots' ids (the dispatched one last), legs, start
    times and priorities, and the robots on the floor (the graph's ``fleet``)."""

    ids: npt.NDArray[np.int64] | None
    legs: tuple[Leg, ...]
    starts: npt.NDArray[np.float64]
    priorities: npt.NDArray[np.float32]
    fleet: int

    def dispatched(self, leg: Leg, priority: float) -> _Fleet:
        """The same fleet with the last robot on ``leg`` at ``priority``."""
        prio = self.priorities.copy()
        prio[-1] = priority
        return replace(self, legs=(*self.legs[:-1], leg), priorities=prio)

    def found(self, now: _Fleet) -> npt.NDArray[np.int64] | None:
        """Where each robot of ``now`` is in this fleet if ``now`` has the same robots with
        the same starts and priorities (their legs are not compared here), else None."""
        ids = self.ids
        if ids is None or now.ids is None or len(ids) != len(now.ids) or now.fleet != self.fleet:
            return None
        by_id = np.argsort(ids)
        if not np.array_equal(ids[by_id], np.sort(now.ids)):
            return None
        where = by_id[np.searchsorted(ids[by_id], now.ids)]
        same = (np.array_equal(self.starts[where], now.starts)
                and np.array_equal(self.priorities[where], now.priorities))
        return where if same else None


__all__ = ["EtaPredictor", "Prediction"]
