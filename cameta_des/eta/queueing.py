"""First-come-first-served queues of several servers: the queue features of the ETA model
(:func:`cameta_des.eta.graph.eta_queue`). Compiled with mypyc (the planner runs them for every
candidate route); plain Python where it is not."""

from __future__ import annotations

import heapq


def fifo_waits(start: list[float], dur: list[float], bounds: list[int],
               servers: list[int]) -> list[float]:
    """Each stay's wait to be served: the stays of queue ``g`` are ``bounds[g]`` to
    ``bounds[g + 1]``, sorted by ``start``; the queue has ``servers[g]`` servers, each busy
    for a stay's ``dur`` once it starts. A stay is served when the earliest of the
    ``servers[g]`` latest ends before it comes (so, first come, first served)."""
    wait = [0.0] * len(start)
    for g in range(len(servers)):
        c = servers[g]
        ends: list[float] = []  # the latest c ends so far: the earliest of them frees next
        for i in range(bounds[g], bounds[g + 1]):
            t = start[i]
            if len(ends) < c:
                heapq.heappush(ends, t + dur[i])
                continue
            free = ends[0]
            if free > t:
                wait[i] = free - t
                t = free
            heapq.heapreplace(ends, t + dur[i])
    return wait


__all__ = ["fifo_waits"]
