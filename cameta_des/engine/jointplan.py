"""Local joint planning: the moves that untangle a few robots stuck around each other.

When back-offs and detours keep undoing each other (the same robots deadlock again and
again, e.g. three robots in a corridor with one side pocket), the local planner searches the
robots' joint moves on the floor nodes around them: one robot moves one node at a time, into
a node with a free slot (other robots stay where they are), until every robot stands on its
target (its goal, or where its route leaves the region). A* on the sum of the robots' node
distances to their targets, bounded in nodes, robots and expansions: complete within those
bounds, so a small solvable knot is solved. Pure: node ids in, a move list out.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence

ANYWHERE = -1  # a robot with no target (idle): any node will do

MAX_ROBOTS = 6
MAX_NODES = 48
MAX_EXPANDED = 4_000


def region(seeds: Sequence[int], neighbours: Sequence[Sequence[int]],
           max_nodes: int = MAX_NODES) -> list[int]:
    """The floor nodes nearest to ``seeds`` (breadth-first), at most ``max_nodes``."""
    out = list(dict.fromkeys(seeds))
    seen = set(out)
    i = 0
    while i < len(out) and len(out) < max_nodes:
        for m in neighbours[out[i]]:
            if m not in seen and len(out) < max_nodes:
                seen.add(m)
                out.append(m)
        i += 1
    return out


def _distances(target: int, nodes: set[int], neighbours: Sequence[Sequence[int]]
               ) -> dict[int, int]:
    """Hops to ``target`` from every node of the region it can reach inside the region."""
    dist = {target: 0}
    frontier = [target]
    while frontier:
        nxt = []
        for v in frontier:
            for m in neighbours[v]:
                if m in nodes and m not in dist:
                    dist[m] = dist[v] + 1
                    nxt.append(m)
        frontier = nxt
    return dist


def solve(starts: Sequence[int], targets: Sequence[int], nodes: Sequence[int],
          room: dict[int, int], neighbours: Sequence[Sequence[int]],
          max_expanded: int = MAX_EXPANDED) -> list[tuple[int, int]] | None:
    """The fewest single moves ``(robot, node)`` that bring robot j from ``starts[j]`` to
    ``targets[j]`` (or anywhere, :data:`ANYWHERE`) inside ``nodes``, each into a node with
    room (``room[v]``: the robots node v admits besides the others standing there); None if
    there are none within ``max_expanded`` expansions."""
    inside = set(nodes)
    wanted: dict[int, int] = {}
    for t in targets:
        if t != ANYWHERE:
            wanted[t] = wanted.get(t, 0) + 1
    if any(room.get(t, 0) < k for t, k in wanted.items()):
        return None  # a target taken by robots that stay where they are
    fields = [None if t == ANYWHERE else _distances(t, inside, neighbours) for t in targets]
    for j, field in enumerate(fields):
        if field is not None and starts[j] not in field:
            return None  # its target cannot be reached inside the region

    def h(state: tuple[int, ...]) -> int:
        return sum(d[v] if d is not None else 0 for v, d in zip(state, fields, strict=True))

    start = tuple(starts)
    best = {start: 0}
    came: dict[tuple[int, ...], tuple[tuple[int, ...], int, int]] = {}
    heap = [(h(start), 0, start)]
    while heap and max_expanded > 0:
        max_expanded -= 1
        f, g, state = heapq.heappop(heap)
        if f == g:  # every robot on its target (h is 0 exactly there)
            moves = []
            while state != start:
                state, j, v = came[state]
                moves.append((j, v))
            return moves[::-1]
        if g > best[state]:
            continue
        load: dict[int, int] = {}
        for v in state:
            load[v] = load.get(v, 0) + 1
        for j, v in enumerate(state):
            fj = fields[j]
            for m in neighbours[v]:
                if m not in inside or load.get(m, 0) >= room[m]:
                    continue
                if fj is not None and m not in fj:
                    continue
                nxt = (*state[:j], m, *state[j + 1:])
                ng = g + 1
                if ng < best.get(nxt, ng + 1):
                    best[nxt] = ng
                    came[nxt] = (state, j, m)
                    heapq.heappush(heap, (ng + h(nxt), ng, nxt))
    return None


__all__ = ["ANYWHERE", "MAX_NODES", "MAX_ROBOTS", "region", "solve"]
