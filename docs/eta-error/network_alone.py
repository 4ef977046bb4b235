"""The floor as a network of queues, alone, as a predictor of the arrivals (issue 5): how close
:func:`cameta_des.eta.queues.eta_network` comes to the simulated arrival times on the 20
held-out maps of ``cameta-des eval --maps 20 --robots 250,500,1000 --seed 99``, at each of its
server counts (the free cells times 1, 1.5, 2), beside naive.

And a diagnostic: the same network with blocking (a robot waiting for its next node holds the
one it is in, as on the floor), but without the simulator's local planner, which breaks the
wait-for cycles: how many robots never arrive (deadlocked), and the MAPE of the others (the
deadlocked ones counted at their naive times).

Run from the repository root (about two minutes)::

    python docs/eta-error/network_alone.py
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Iterator

import numpy as np
import numpy.typing as npt

import cameta_des.eta.graph as G
import cameta_des.eta.queues as Q
from cameta_des.lab.heldout import held_out

FLEETS = (250, 500, 1000)


def blocking(graph: G.EtaGraph, scale: float) -> npt.NDArray[np.float64]:
    """Leave times in the network with blocking (NaN: deadlocked, never left)."""
    node, dur = graph.eta_node.tolist(), graph.eta_dur.astype(np.float64).tolist()
    n = len(node)
    cap = np.maximum(1, np.floor(G._cells(graph, G.TILE_CELLS) * scale)).astype(int).tolist()
    rob = graph.eta_robot
    firsts = np.flatnonzero(np.r_[True, rob[1:] != rob[:-1]]).tolist()
    last = np.repeat(np.r_[firsts[1:], n] - 1, np.diff(np.r_[firsts, n])).tolist()
    free, queue = list(cap), [deque[int]() for _ in cap]
    leave = [float("nan")] * n
    events: list[tuple[float, int, int]] = []
    made = 0
    for s in firsts:
        free[node[s]] -= 1
        events.append((graph.eta_naive[s].item(), made, s))
        made += 1
    heapq.heapify(events)

    def release(u: int, t: float) -> None:  # a server of u frees: who waited for u goes in
        nonlocal made
        while queue[u]:
            f = queue[u].popleft()
            leave[f - 1] = t
            heapq.heappush(events, (t + dur[f], made, f))
            made += 1
            u = node[f - 1]  # and frees its old node in turn
        free[u] += 1

    while events:
        t, _, e = heapq.heappop(events)
        if e == last[e]:
            leave[e] = t
            release(node[e], t)
            continue
        v = node[e + 1]
        if free[v] > 0:
            free[v] -= 1
            heapq.heappush(events, (t + dur[e + 1], made, e + 1))
            made += 1
            leave[e] = t
            release(node[e], t)
        else:
            queue[v].append(e + 1)  # it waits, holding node[e]
    return np.asarray(leave)


Errors = dict[tuple[str, int], list[npt.NDArray[np.float64]]]


def arrivals() -> Iterator[tuple[int, G.EtaGraph, npt.NDArray[np.int64],
                                 npt.NDArray[np.float64], npt.NDArray[np.float64]]]:
    """The held-out samples: fleet size, graph, every robot's goal edge, its simulated
    arrival (where it arrived) and its naive one."""
    for robots, g in held_out(20, list(FLEETS), 99):
        goal = g.goal_edges()
        assert g.eta_label is not None
        y = g.eta_label[goal].astype(np.float64)
        ok = np.isfinite(y) & (y > 0)
        yield robots, g, goal[ok], y[ok], g.eta_naive[goal[ok]].astype(np.float64)


def add(err: Errors, robots: int, preds: dict[str, npt.NDArray[np.float64]],
        y: npt.NDArray[np.float64]) -> None:
    """Each predictor's absolute percentage errors of one sample's arrivals."""
    for name, p in preds.items():
        err.setdefault((name, robots), []).append(np.abs(p - y) / y)


def print_table(err: Errors, stuck: dict[tuple[str, int], list[float]] | None = None) -> None:
    """The MAPE table (markdown), one row per predictor."""
    stuck = stuck or {}
    fleets = sorted({r for _, r in err})
    print("| predictor | " + " | ".join(f"{r} robots" for r in fleets) + " | average |")
    print("|---|" + "---|" * (len(fleets) + 1))
    for name in dict.fromkeys(name for name, _ in err):
        each = [100 * float(np.concatenate(err[(name, r)]).mean()) for r in fleets]
        cells = [f"{x:.2f}" for x in each]
        if (name, fleets[0]) in stuck:
            cells = [f"{c} ({100 * np.mean(stuck[(name, r)]):.1f} % deadlocked)"
                     for c, r in zip(cells, fleets, strict=True)]
        print(f"| {name} | " + " | ".join(cells) + f" | {np.mean(each):.2f} |")


def main() -> None:
    err: Errors = {}
    stuck: dict[tuple[str, int], list[float]] = {}
    for robots, g, goal, y, naive in arrivals():
        delays = np.expm1(5.0 * Q.eta_network(g).astype(np.float64))
        preds = {"naive": naive}
        for j, k in enumerate(Q.NETWORK_SERVERS):
            preds[f"network, {k:g} x the cells"] = naive + delays[goal, j]
        for k in (1.0, 2.0):
            b = blocking(g, k)
            name = f"blocking, {k:g} x the cells"  # deadlocked: of every robot of the fleet
            stuck.setdefault((name, robots), []).append(float(np.isnan(b[g.goal_edges()]).mean()))
            preds[name] = np.where(np.isnan(b[goal]), naive, b[goal])
        add(err, robots, preds, y)
    print_table(err, stuck)


if __name__ == "__main__":
    main()
