"""The floor as a network of queues in reservation order, alone, as a predictor of the
arrivals (issue 5): a candidate route would change no other robot's features if each robot
yielded to those before it (robot i plans its stays around robots 0 .. i-1's, which never see
it), as it does in the first-come-first-served network of
:func:`cameta_des.eta.queues.eta_network`. How close does that come to the simulated arrivals,
beside the first-come-first-served network and naive? The 20 held-out maps of ``cameta-des
eval --maps 20 --robots 250,500,1000 --seed 99``; MAPE % of the arrivals.

Each robot, in turn, enters its next node at the first whole second (the routes' times are
whole seconds) after it leaves the one before at which the node's reserved stays leave one of
its servers (the free cells times 1, 1.5 or 2) free for its whole stay, and reserves it; as
in ``eta_network``, it holds no node while it waits (a point queue).

Run from the repository root (about a minute)::

    python docs/eta-error/reserve_alone.py
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from network_alone import Errors, add, arrivals, print_table  # (this folder's)

import cameta_des.eta.graph as G
import cameta_des.eta.queues as Q


def reserve(g: G.EtaGraph, scale: float,
            order: npt.NDArray[np.int64] | None = None) -> npt.NDArray[np.float64]:
    """Every stay's leave time with the robots planned one after another in ``order``
    (default: as numbered)."""
    node, naive = g.eta_node, g.eta_naive.astype(np.float64)
    dur = g.eta_dur.astype(np.float64)
    if not np.array_equal(dur, np.round(dur)):
        raise ValueError("reserve: the stays must last whole seconds")
    cap = np.maximum(1, np.floor(G._cells(g, G.TILE_CELLS) * scale)).astype(int)
    counts = np.bincount(g.eta_robot, minlength=g.robots)
    first = np.r_[0, np.cumsum(counts)]
    occ = np.zeros((len(cap), int(naive.max() * 6 + 2000)), dtype=np.int16)  # servers taken
    leave = np.zeros(len(node))
    for r in (range(g.robots) if order is None else order.tolist()):
        a, b = first[r], first[r + 1]
        if a == b:
            continue
        s = round(naive[a] - dur[a])  # its first stay begins: it is there
        for e in range(a, b):
            v, d = node[e], int(dur[e])
            if d > 0:
                while e > a and occ[v, s:s + d].max() >= cap[v]:
                    s += 1
                occ[v, s:s + d] += 1
            s += d
            leave[e] = s
    return leave


def main() -> None:
    err: Errors = {}
    rng = np.random.default_rng(0)
    for robots, g, goal, y, naive in arrivals():
        fifo = np.expm1(5.0 * Q.eta_network(g).astype(np.float64))
        preds = {"naive": naive, "first come, first served, 1.5 x the cells": naive + fifo[goal, 1]}
        for k in (1.0, 1.5, 2.0):
            preds[f"reservation order, {k:g} x the cells"] = reserve(g, k)[goal]
        preds["reservation order, 1.5 x, the robots shuffled"] = reserve(
            g, 1.5, rng.permutation(g.robots))[goal]
        add(err, robots, preds, y)
    print_table(err)


if __name__ == "__main__":
    main()
