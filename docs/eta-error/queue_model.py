"""Does the model lack the queue that forms at a node? An experiment, not the shipped model:
three more eta-edge features from a point-queue model of the naive plans. Every floor node is a
FIFO queue with c servers (its free cells, or twice that: the queue model alone comes closest
to the simulated arrivals at twice); a robot waits there when c robots are in it; its later
stays are shifted by the waits before them, and the queues are computed again (3 rounds). The
features: the wait at the node (twice the cells), and the queue model's accumulated delay up
to leaving it (at the cells and at twice), each log(1 + seconds) / 5. It trains DMS on a
dataset with the recipe of the width test in ``docs/eta-error/experiments.md`` (6 epochs, 3 of
them the Huber warm-up, no route load) and prints the evaluation table on the 20 held-out
maps, with the queue model's own arrival times beside naive.

Run from the repository root (about 15 minutes on this machine)::

    cameta-des dataset --out data/eta300 --maps 300 --robots 250,500,1000 --seed 1
    python docs/eta-error/queue_model.py data/eta300 out/queue.pt [--local [--ahead]] [--epochs N]

``--local``: only the two waits at the node (the cells and twice), one round: the features
of ``cameta-des train --queue local`` (``cameta_des.eta.queues.eta_queue``), computed here again;
``--ahead``: and the same two at the next node of the route (what delays leaving this one).
"""

from __future__ import annotations

import sys
from itertools import pairwise
from pathlib import Path

import numpy as np
import numpy.typing as npt
from recipe import add_edge_features, train_and_report

import cameta_des.eta.graph as G
from cameta_des.eta.queueing import fifo_waits

ROUNDS = 3


def _waits(node: npt.NDArray[np.int64], start: npt.NDArray[np.float64],
           dur: npt.NDArray[np.float64], cap: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """Each stay's wait at its node, the nodes as FIFO queues of ``cap`` servers (the queues
    of ``cameta-des train --queue local``)."""
    wait = np.zeros(len(node))
    order = np.lexsort((start, node))
    nodes = node[order]
    bounds = np.flatnonzero(np.r_[True, nodes[1:] != nodes[:-1], True])
    for a, b in pairwise(bounds):
        c = int(cap[nodes[a]])
        if b - a <= c:
            continue
        idx = order[a:b]
        s, d = start[idx], dur[idx]
        ends = np.sort(s + d)
        if (np.arange(1, len(s) + 1) - np.searchsorted(ends, s, side="right")).max() <= c:
            continue  # never more than c at once: nobody waits
        wait[idx] = fifo_waits(s.tolist(), d.tolist(), [0, len(s)], [c])
    return wait


def queue_model(graph: G.EtaGraph, cap_scale: float, rounds: int = ROUNDS
                ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per eta edge: the wait at its node and the accumulated delay up to leaving it."""
    n = len(graph.eta_node)
    rob = graph.eta_robot
    dur = graph.eta_dur.astype(np.float64)
    start0 = graph.eta_naive.astype(np.float64) - dur
    cap = np.maximum(1, np.floor(G._cells(graph, G.TILE_CELLS) * cap_scale)).astype(np.int64)
    first = np.maximum.accumulate(np.where(np.r_[True, rob[1:] != rob[:-1]], np.arange(n), 0))
    wait = np.zeros(n)
    upto = np.zeros(n)
    for _ in range(rounds):
        cum = np.cumsum(wait)
        upto = cum - (cum[first] - wait[first]) if n else cum
        wait = _waits(graph.eta_node, start0 + upto - wait, dur, cap)
    cum = np.cumsum(wait)
    upto = cum - (cum[first] - wait[first]) if n else cum
    return wait, upto


def queue_features(graph: G.EtaGraph, local: bool = False, ahead: bool = False
                   ) -> npt.NDArray[np.float32]:
    """The three features; ``local``: two, the waits at the cells and at twice, of one round
    (what the naive stays at the node alone say: a candidate route changes them only at the
    nodes it crosses, as it does the load); ``ahead``: and the two waits at the next node of
    the robot's route (the wait to leave this one)."""
    if local:
        cols = [queue_model(graph, c, rounds=1)[0] for c in (1.0, 2.0)]
        if ahead:  # and the waits to enter the next node: to leave this one
            rob = graph.eta_robot
            same = np.r_[rob[1:] == rob[:-1], False]
            cols += [np.where(same, np.r_[w[1:], 0.0], 0.0) for w in cols]
    else:
        wait2, upto2 = queue_model(graph, 2.0)
        cols = [wait2, upto2, queue_model(graph, 1.0)[1]]
    # seconds, on a log scale: the model at the cells alone puts some robots 1000 s late
    return (np.log1p(np.stack(cols, axis=1)) / 5.0).astype(np.float32)


def main() -> None:
    data, out = Path(sys.argv[1]), Path(sys.argv[2])
    local, ahead = "--local" in sys.argv, "--ahead" in sys.argv
    add_edge_features(lambda graph: queue_features(graph, local, ahead),
                      (4 if ahead else 2) if local else 3)
    epochs = int(sys.argv[sys.argv.index("--epochs") + 1]) if "--epochs" in sys.argv else 6
    samples = train_and_report(data, out, "--resume" in sys.argv, epochs)
    mape: dict[int, list[float]] = {}
    for robots, g in samples:
        goal = g.goal_edges()
        assert g.eta_label is not None
        y = g.eta_label[goal].astype(np.float64)
        ok = np.isfinite(y) & (y > 0)
        q = g.eta_naive[goal].astype(np.float64) + queue_model(g, 2.0)[1][goal]
        mape.setdefault(robots, []).extend((np.abs(q[ok] - y[ok]) / y[ok]).tolist())
    each = [100 * float(np.mean(v)) for _, v in sorted(mape.items())]
    print("queue model alone (twice the cells), MAPE %: "
          + " / ".join(f"{x:.2f}" for x in each) + f", average {np.mean(each):.2f}")


if __name__ == "__main__":
    main()
