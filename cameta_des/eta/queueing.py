"""First-come-first-served queues of several servers: the queue features of the ETA model
(:func:`cameta_des.eta.graph.eta_queue`, one queue at a time; :func:`cameta_des.eta.graph.
eta_network`, the whole floor's queues together). Compiled with mypyc (the planner runs them
for every candidate route); plain Python where it is not."""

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


def network_leave(node: list[int], start: list[float], dur: list[float], first: list[int],
                  servers: list[int]) -> tuple[list[float], list[float]]:
    """The floor as a network of first-come-first-served queues, one per floor node with
    ``servers[v]`` servers, which the robots cross along their routes: stay ``e`` (of node
    ``node[e]``) lasts ``dur[e]`` once the robot is in; the stays of robot ``r`` are
    ``first[r]`` to ``first[r + 1]``, and it stands in its first node from the start
    (``start[r]`` is when its first stay begins). Leaving a node it asks for the next
    one, and frees a server of the one it leaves (a point queue: it does not hold the node
    while it waits for the next, as a robot does on the floor). Returns every stay's
    leave time and its wait to enter its node, events taken in time order (ties in the
    order they were made)."""
    n = len(node)
    leave = [0.0] * n
    wait = [0.0] * n
    free = list(servers)
    queued: list[list[int]] = [[] for _ in servers]  # waiting stays per node, in order
    head = [0] * len(servers)  # the first still waiting in ``queued[v]``
    asked = [0.0] * n  # when each waiting stay asked for its node
    last = [0] * n  # each stay's robot's last stay
    events: list[tuple[float, int, int]] = []  # (time, order made, stay): the stay ends
    made = 0
    for r in range(len(first) - 1):
        a, b = first[r], first[r + 1]
        if a == b:
            continue
        for e in range(a, b):
            last[e] = b - 1
        free[node[a]] -= 1
        events.append((start[r] + dur[a], made, a))
        made += 1
    heapq.heapify(events)
    while events:
        t, _, e = heapq.heappop(events)
        leave[e] = t
        if e < last[e]:  # it asks for its next node
            f = e + 1
            v = node[f]
            if free[v] > 0:
                free[v] -= 1
                heapq.heappush(events, (t + dur[f], made, f))
                made += 1
            else:
                asked[f] = t
                queued[v].append(f)
        u = node[e]  # and frees its server here: the first in the queue goes in
        if head[u] < len(queued[u]):
            f = queued[u][head[u]]
            head[u] += 1
            wait[f] = t - asked[f]
            heapq.heappush(events, (t + dur[f], made, f))
            made += 1
        else:
            free[u] += 1
    return leave, wait


__all__ = ["fifo_waits", "network_leave"]
