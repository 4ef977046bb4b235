"""First-come-first-served queues of several servers: the queue features of the ETA model
(:func:`cameta_des.eta.queues.eta_queue`, one queue at a time; :func:`cameta_des.eta.queues.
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


REPLAY_PATIENCE = 30.0  # s a robot waits on a knot before it is pushed through (below)


def replay_leave(node: list[int], start: list[float], dur: list[float], first: list[int],
                 servers: list[int], key: list[float], patience: float = REPLAY_PATIENCE
                 ) -> tuple[list[float], list[float]]:
    """The floor replayed as the engine moves the robots (``engine/world.py``,
    ``localplanner.py``), without its execution noise: :func:`network_leave`'s stays and
    nodes, but a robot waiting for its next node holds the one it is in (blocking), the
    robots waiting for a node go in by priority (``key[r]``, lowest first, ties by robot:
    the engine's slack order), a wait that closes a wait-for cycle rotates it at once (every
    robot of the cycle into the next one's node; two robots swap only where both nodes
    admit two), and a robot that has waited ``patience`` seconds on a deadlock that is no
    cycle (the engine reroutes or backs off a robot there) is pushed through, over its next
    node's capacity. A robot leaves the floor when its last stay ends (one-shot). Returns
    every stay's leave time and its wait to enter its node (NaN: never left).

    The shipped ``patience`` (30 s) is the one whose replay alone came nearest the simulated
    arrivals of validation maps, never the held-out ones (``docs/eta-error/experiments.md``)."""
    n = len(node)
    nan = float("nan")
    leave = [nan] * n
    wait = [0.0] * n
    free = list(servers)
    # each node's waiting holders: the stays in it whose robot waits for its next node (the
    # cycle search follows them alone, as network.c does)
    waiting: list[set[int]] = [set() for _ in servers]
    queued: list[list[tuple[float, int, int]]] = [[] for _ in servers]  # (key, robot, stay)
    wants = [-1] * n  # stay e done, its robot waiting in node[e] for this node (-1: not)
    asked = [0.0] * n
    last = [0] * n
    robot_of = [0] * n
    events: list[tuple[float, int, int, int]] = []  # (time, order made, kind, stay)
    made = 0
    for r in range(len(first) - 1):
        a, b = first[r], first[r + 1]
        for e in range(a, b):
            last[e] = b - 1
            robot_of[e] = r
        if a == b:
            continue
        free[node[a]] -= 1
        events.append((start[r] + dur[a], made, 0, a))
        made += 1
    heapq.heapify(events)
    while events:
        t, _, kind, e = heapq.heappop(events)
        if kind == 1:  # patience over: pushed through if it still waits
            if wants[e] >= 0:
                free[wants[e]] -= 1
                made = _replay_move(e, t, node, dur, leave, wait, asked, wants, waiting,
                                    events, made)
                made = _replay_release(node[e], t, node, dur, leave, wait, asked, wants,
                                       waiting, free, queued, events, made)
            continue
        u = node[e]
        if e == last[e]:  # arrived: off the floor
            leave[e] = t
            made = _replay_release(u, t, node, dur, leave, wait, asked, wants, waiting, free,
                                   queued, events, made)
            continue
        v = node[e + 1]
        asked[e] = t
        if free[v] > 0:
            free[v] -= 1
            made = _replay_move(e, t, node, dur, leave, wait, asked, wants, waiting, events,
                                made)
            made = _replay_release(u, t, node, dur, leave, wait, asked, wants, waiting, free,
                                   queued, events, made)
            continue
        wants[e] = v
        waiting[u].add(e)
        heapq.heappush(queued[v], (key[robot_of[e]], robot_of[e], e))
        cycle = _replay_cycle(e, node, servers, wants, waiting, queued)
        if cycle:
            for x in cycle:  # occupancies stay as they are
                made = _replay_move(x, t, node, dur, leave, wait, asked, wants, waiting,
                                    events, made)
        else:
            heapq.heappush(events, (t + patience, made, 1, e))
            made += 1
    return leave, wait


def _replay_move(e: int, t: float, node: list[int], dur: list[float], leave: list[float],
                 wait: list[float], asked: list[float], wants: list[int],
                 waiting: list[set[int]], events: list[tuple[float, int, int, int]],
                 made: int) -> int:
    """Stay ``e``'s robot (done, waiting or not) moves into its next node at ``t``; returns
    the events made so far."""
    f = e + 1
    leave[e] = t
    wait[f] = t - asked[e]
    if wants[e] >= 0:
        waiting[node[e]].discard(e)
    wants[e] = -1
    heapq.heappush(events, (t + dur[f], made, 0, f))
    return made + 1


def _replay_release(u: int, t: float, node: list[int], dur: list[float], leave: list[float],
                    wait: list[float], asked: list[float], wants: list[int],
                    waiting: list[set[int]], free: list[int],
                    queued: list[list[tuple[float, int, int]]],
                    events: list[tuple[float, int, int, int]], made: int) -> int:
    """A robot left node ``u`` at ``t``: its slot goes to the first robot waiting for ``u``
    (which leaves its own node in turn, and so on), else it is free (or pays back a robot
    pushed in over the capacity)."""
    while True:
        if free[u] < 0:
            free[u] += 1
            return made
        q = queued[u]
        e = -1
        while q:
            _, _, x = heapq.heappop(q)
            if wants[x] == u:  # (a stale entry: it moved on by a rotation or a push)
                e = x
                break
        if e < 0:
            free[u] += 1
            return made
        made = _replay_move(e, t, node, dur, leave, wait, asked, wants, waiting, events, made)
        u = node[e]


REPLAY_CYCLE_LEN, REPLAY_CYCLE_SEEN = 4, 24  # the engine's bounds (localplanner._cycle_from)


def _replay_cycle(e: int, node: list[int], servers: list[int], wants: list[int],
                  waiting: list[set[int]], queued: list[list[tuple[float, int, int]]]
                  ) -> list[int]:
    """The stays of the shortest wait-for cycle that stay ``e``'s wait closes, ``e`` first
    (empty: none): a breadth-first search through the waiting holders of the nodes waited
    for (``waiting``), in robot order, bounded as the engine's (``localplanner._cycle_from``: at
    most ``REPLAY_CYCLE_LEN`` robots, ``REPLAY_CYCLE_SEEN`` visited); ``queued``: who waits
    for each node."""
    home = node[e]
    # a cycle ends with a robot q waiting for e's node, and somebody waiting for q's (the
    # engine's test too: most waits close no cycle)
    if not any(wants[q] == home and any(wants[r] == node[q] for _, _, r in queued[node[q]])
               for _, _, q in queued[home]):
        return []
    parent = {e: e}
    frontier = [e]
    for _ in range(REPLAY_CYCLE_LEN):
        nxt: list[int] = []
        for r in frontier:
            if r != e and wants[r] == home:  # r waits for e's node: a cycle
                cycle = [r]
                while cycle[-1] != e:
                    cycle.append(parent[cycle[-1]])
                cycle.reverse()
                if len(cycle) > 2 or (servers[home] >= 2 and servers[wants[e]] >= 2):
                    return cycle
            for h in sorted(waiting[wants[r]]):
                if h not in parent:
                    parent[h] = r
                    nxt.append(h)
        if not nxt or len(parent) > REPLAY_CYCLE_SEEN:
            break
        frontier = nxt
    return []


__all__ = ["REPLAY_PATIENCE", "fifo_waits", "network_leave", "replay_leave"]
