"""The queue features of the eta edges: the floor as first-come-first-served queues at each
node (``local``), as networks of queues over the whole fleet (``network``), or replayed by the
engine's rules (``replay``); in C where ``network.c`` is built (``queueing.py`` without)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from .detour import detour_leave
from .graph import EDGE_DIM, EtaGraph, _Axis, _cells, _overlapping, _stays
from .kernels import address, refuse
from .queueing import REPLAY_PATIENCE, fifo_waits, network_leave, replay_leave

try:  # the network of queues and the replay in C (setup.py builds network.c; queueing.py's
    # without)
    from .network import detour_many as detours_in_c
    from .network import leave_many as networks_in_c
    from .network import replay_many as replays_in_c
except ImportError:
    networks_in_c = replays_in_c = detours_in_c = None  # type: ignore[assignment]


PATIENCE_CELL = 2.0  # s: at one robot a cell the floor's own knots break within a few moves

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


class _Fleet(NamedTuple):
    """A graph's fleet as the replays read it (contiguous arrays), and its features' buffer."""

    node: npt.NDArray[np.int64]
    start: npt.NDArray[np.float64]
    dur: npt.NDArray[np.float64]
    first: npt.NDArray[np.int64]
    servers: npt.NDArray[np.int64]
    key: npt.NDArray[np.float64]
    naive: npt.NDArray[np.float64]
    out: npt.NDArray[np.float32]
    floors: int

    @classmethod
    def of(cls, graph: EtaGraph) -> _Fleet:
        node, starts, dur, first = _fleet_stays(graph)
        servers = (np.maximum(1, np.floor(_cells(graph))).astype(np.int64)
                   if graph.capacity is None else np.ascontiguousarray(graph.capacity, np.int64))
        return cls(node, starts, dur, first, servers, graph.robot_prio.astype(np.float64),
                   graph.eta_naive.astype(np.float64), np.zeros((len(node), 2), np.float32),
                   graph.floors)

    def lists(self) -> list[list[Any]]:
        """node, start, dur, first, servers and key as lists (the Python replays' input)."""
        return [x.tolist() for x in (self.node, self.start, self.dur, self.first,
                                     self.servers, self.key)]

    def write(self, leave: list[float], wait: list[float]) -> None:
        """The features from a Python replay's leave times (NaN: never left, no delay) and
        waits, as network.c writes them."""
        left = np.asarray(leave)
        self.out[:, 0] = _scaled(np.where(np.isnan(left), 0.0,
                                          np.maximum(0.0, left - self.naive)))
        self.out[:, 1] = _scaled(np.asarray(wait))

    def spec(self, kernel: str) -> list[int]:
        """The first 11 int64 of the fleet's row in ``kernel``'s spec: its stays, robots and
        floor nodes, the addresses of node, start, dur, first, servers, key, naive and the
        features (columns 0 and 1 written)."""
        n, robots, floors = len(self.node), len(self.start), self.floors
        return [n, robots, floors,
                address(kernel, "node", self.node, "int64", (n,), within=(0, floors)),
                address(kernel, "start", self.start, "float64", (robots,)),
                address(kernel, "dur", self.dur, "float64", (n,)),
                address(kernel, "first", self.first, "int64", (robots + 1,),
                        within=(0, n + 1), order="rising"),
                address(kernel, "servers", self.servers, "int64", (floors,)),
                address(kernel, "key", self.key, "float64", (robots,)),
                address(kernel, "naive", self.naive, "float64", (n,)),
                address(kernel, "feats", self.out, "float32", (n, 2))]


def eta_replays(graphs: Sequence[EtaGraph], threads: int = 1,
                patience: float = REPLAY_PATIENCE) -> list[npt.NDArray[np.float32]]:
    """:func:`eta_replay` of each graph, on up to ``threads`` threads at once (in C, without
    Python's lock, where network.c is built; the same events in the same order: tested
    equal)."""
    fleets = [_Fleet.of(graph) for graph in graphs]  # (the arrays C reads, kept until done)
    if replays_in_c is None:
        for f in fleets:  # type: ignore[unreachable]
            f.write(*replay_leave(*f.lists(), patience=patience))
    elif fleets:
        # a row: the fleet's (see _Fleet.spec), then the features' width and first column
        spec = np.array([[*f.spec("network.replay_many"), 2, 0] for f in fleets], np.int64)
        replays_in_c(len(fleets), threads,
                     address("network.replay_many", "spec", spec, "int64", (len(fleets), 13)),
                     patience)
    return [f.out for f in fleets]


def eta_detours(graphs: Sequence[EtaGraph], threads: int = 1,
                patience: float = PATIENCE_CELL) -> list[npt.NDArray[np.float32]]:
    """For every eta edge of each graph, (E, 2): :func:`eta_replay`'s two columns on the floor
    replayed with the local planner's ways round, at one robot a cell (:mod:`.detour`: the
    one-way corridors, the detours round them, the reroutes out of a deadlock); in C where
    network.c is built, on up to ``threads`` threads (the same events in the same order:
    tested equal)."""
    fleets, neighbours_of = [_Fleet.of(graph) for graph in graphs], []
    steps: list[float] = []
    for graph in graphs:
        src, dst = graph.assoc
        off = src != dst  # (the association edges' self-loops are no moves)
        nb = np.ascontiguousarray(dst[off][np.argsort(src[off], kind="stable")], np.int64)
        nb_first = np.ascontiguousarray(
            np.r_[0, np.cumsum(np.bincount(src[off], minlength=graph.floors))], np.int64)
        neighbours_of.append((nb_first, nb))
        moving = graph.eta_dur[graph.eta_step > 0]
        steps.append(float(np.median(moving)) if len(moving) else 1.0)  # a way round's step
    if detours_in_c is None:
        for f, (nb_first, nb), step_s in zip(  # type: ignore[unreachable]
                fleets, neighbours_of, steps, strict=True):
            neighbours = [nb[nb_first[v]:nb_first[v + 1]].tolist()
                          for v in range(len(nb_first) - 1)]
            f.write(*detour_leave(*f.lists(), neighbours, step_s, patience))
        return [f.out for f in fleets]
    k = "network.detour_many"  # a row: the fleet's (see _Fleet.spec), then the floor's
    rows = [[*f.spec(k), address(k, "nb_first", nb_first, "int64", (f.floors + 1,),
                                 within=(0, len(nb) + 1), order="rising"),
             address(k, "nb", nb, "int64", (len(nb),), within=(0, f.floors))]
            for f, (nb_first, nb) in zip(fleets, neighbours_of, strict=True)]
    for step_s in sorted(set(steps)):  # (one call a step's length: every graph of a run's)
        spec = np.array([r for r, s in zip(rows, steps, strict=True) if s == step_s], np.int64)
        detours_in_c(len(spec), threads, address(k, "spec", spec, "int64", (len(spec), 13)),
                     step_s, patience)
    return [f.out for f in fleets]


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
               "replay": 2, "network-replay": len(NETWORK_SERVERS) + 3, "replay-cell": 2,
               "detour-cell": 4}
# read the whole fleet
WHOLE_FLEET = ("network", "replay", "network-replay", "replay-cell", "detour-cell")
# how long a replayed robot waits on a knot before it is pushed through, by kind: at one robot
# a cell the floor's own deadlocks break within a few moves (docs/eta-error/replay_alone.py)
PATIENCE = {"replay": REPLAY_PATIENCE, "network-replay": REPLAY_PATIENCE,
            "replay-cell": PATIENCE_CELL, "detour-cell": PATIENCE_CELL}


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
    replays = eta_replays(graphs, threads, PATIENCE[queue])
    if queue in ("replay", "replay-cell"):
        return replays
    if queue == "detour-cell":
        return [np.concatenate([r, d], axis=1) for r, d in
                zip(replays, eta_detours(graphs, threads, PATIENCE[queue]), strict=True)]
    return [np.concatenate([n, r], axis=1)
            for n, r in zip(eta_networks(graphs, threads), replays, strict=True)]


def edge_dim(queue: str) -> int:
    """The width of the eta edge attributes with the queue features ``queue``."""
    return EDGE_DIM + QUEUE_KINDS[queue]


__all__ = ["NETWORK_SERVERS", "NETWORK_WAIT", "PATIENCE", "PATIENCE_CELL", "QUEUE_KINDS",
           "QUEUE_SERVERS", "WHOLE_FLEET", "edge_dim", "eta_detours", "eta_network",
           "eta_networks", "eta_queue", "eta_replay",
           "eta_replays", "queue_kind", "whole_fleet_features"]
