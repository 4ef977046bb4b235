"""One-robot corridors and their gates: the traffic rules that keep head-on deadlocks from
forming, instead of breaking them once they have.

A *corridor* is a maximal chain of floor nodes that admit one robot each and are the only way
between their two neighbouring nodes (a one-robot-wide passage, not a room's corner), or dead
ends. A *gate* is a node admitting two robots or more next to a node that admits one (a
corridor's end, or any other narrow spot). Two rules:

1. **One way at a time.** A robot enters a corridor from one end only while no robot that
   entered from the other end is still inside; and it does not join robots going its way while
   robots wait at the other end (they go next: the corridor drains and turns).
2. **Keep the gate clear.** At most all but one of a gate's robots are headed into one-robot
   nodes: a robot that would be one more waits before the gate, so a robot coming out of a
   narrow spot never finds the gate filled with robots waiting to go in.

Pure bookkeeping over node ids; the world asks :meth:`Corridors.entry_blocked` and
:meth:`Corridors.gate_blocked` before granting a node (and a rotation), and reports every move with
:meth:`Corridors.moved`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

NONE = -1


def _passage(v: int, neighbours: Sequence[Sequence[int]]) -> bool:
    """Whether node ``v`` is a dead end, or the only way between its two neighbours nearby
    (they share no other neighbour: not the corner of a room)."""
    nb = neighbours[v]
    if len(nb) <= 1:
        return True
    if len(nb) > 2:
        return False
    a, b = nb
    return not (set(neighbours[a]) & set(neighbours[b])) - {v}


class Corridors:
    """The corridors of a floor-node graph and who is in them, which way."""

    def __init__(self, neighbours: Sequence[Sequence[int]],
                 capacity: npt.NDArray[np.int64], rules: bool = True) -> None:
        """``rules``: False where a joint plan (pibt, cbs) already orders every robot: no
        corridors then."""
        n = len(neighbours)
        narrow = [rules and int(capacity[v]) == 1 and _passage(v, neighbours)
                  for v in range(n)]
        self.of: list[int] = [NONE] * n  # node -> its corridor, or -1
        # per corridor: its two ends' outside neighbours (side 0, side 1)
        self.sides: list[tuple[frozenset[int], frozenset[int]]] = []
        self.chains: list[list[int]] = []
        seen = [False] * n
        for v in range(n):
            if not narrow[v] or seen[v]:
                continue
            chain = self._chain(v, neighbours, narrow, seen)
            c = len(self.sides)
            for u in chain:
                self.of[u] = c
            self.sides.append(self._sides(chain, neighbours, narrow))
            self.chains.append(chain)
        # a node admitting 2+ next to a node admitting one (a corridor's end, or a narrow
        # spot a way round would also pass)
        self.one: list[bool] = [rules and int(capacity[v]) == 1 for v in range(n)]
        self.gate: list[bool] = [int(capacity[v]) >= 2 and any(self.one[u]
                                                                for u in neighbours[v])
                                 for v in range(n)]
        # nodes where a grant must ask allows(): corridor nodes and gates
        self.special: list[bool] = [self.of[v] != NONE or self.gate[v] for v in range(n)]
        k = len(self.sides)
        self.inside: list[tuple[set[int], set[int]]] = [(set(), set()) for _ in range(k)]
        self.waiting: list[tuple[set[int], set[int]]] = [(set(), set()) for _ in range(k)]
        self.way: dict[int, tuple[int, int]] = {}  # robot -> (corridor, side it entered from)

    @staticmethod
    def _chain(v: int, neighbours: Sequence[Sequence[int]], narrow: list[bool],
               seen: list[bool]) -> list[int]:
        """The chain of narrow nodes through ``v``, in order from one end to the other."""
        seen[v] = True
        ends: list[list[int]] = []
        for first in [u for u in neighbours[v] if narrow[u]][:2]:
            part: list[int] = []
            prev, cur = v, first
            while narrow[cur] and not seen[cur]:
                seen[cur] = True
                part.append(cur)
                nxt = [u for u in neighbours[cur] if u != prev and narrow[u] and not seen[u]]
                if not nxt:
                    break
                prev, cur = cur, nxt[0]
            ends.append(part)
        left = ends[0][::-1] if ends else []
        right = ends[1] if len(ends) > 1 else []
        return [*left, v, *right]

    @staticmethod
    def _sides(chain: list[int], neighbours: Sequence[Sequence[int]],
               narrow: list[bool]) -> tuple[frozenset[int], frozenset[int]]:
        """The outside neighbours at each end of a chain (a one-node chain: split in two)."""
        inner = set(chain)
        if len(chain) == 1:
            out = sorted(u for u in neighbours[chain[0]] if u not in inner)
            return frozenset(out[:1]), frozenset(out[1:])
        a = frozenset(u for u in neighbours[chain[0]] if u not in inner)
        b = frozenset(u for u in neighbours[chain[-1]] if u not in inner)
        return a, b

    # -- the rules -----------------------------------------------------------------------------
    def side(self, c: int, frm: int) -> int:
        """The end of corridor ``c`` a robot coming from node ``frm`` enters by (0 or 1)."""
        return 0 if frm in self.sides[c][0] else 1

    def entry_blocked(self, rid: int, frm: int, to: int) -> bool:
        """Rule 1: whether a robot in ``frm`` must wait before entering ``to``'s corridor."""
        c = self.of[to]
        if c == NONE or self.of[frm] == c:
            return False
        k = self.side(c, frm)
        inside, waiting = self.inside[c], self.waiting[c]
        if inside[1 - k]:
            return True
        # robots wait at the other end: do not join the ones going this way; they go next
        return bool(waiting[1 - k]) and bool(inside[k]) and rid not in waiting[k]

    def gate_blocked(self, at: int, then: int, bound: int, capacity: int) -> bool:
        """Rule 2: whether a robot whose next node after gate ``at`` is ``then`` must keep out
        of ``at``, where ``bound`` of the robots holding it are headed into one-robot nodes."""
        return self.gate[at] and then >= 0 and self.one[then] and bound >= capacity - 1

    def blockers(self, rid: int, frm: int, to: int) -> set[int]:
        """The robots inside ``to``'s corridor that keep a robot in ``frm`` out (rule 1)."""
        c = self.of[to]
        if c == NONE or self.of[frm] == c:
            return set()
        return self.inside[c][1 - self.side(c, frm)]

    # -- bookkeeping ---------------------------------------------------------------------------
    def wait(self, rid: int, frm: int, to: int) -> None:
        c = self.of[to]
        if c != NONE and self.of[frm] != c:
            self.waiting[c][self.side(c, frm)].add(rid)

    def unwait(self, rid: int, frm: int, to: int) -> None:
        c = self.of[to]
        if c != NONE and self.of[frm] != c:
            self.waiting[c][self.side(c, frm)].discard(rid)

    def moved(self, rid: int, frm: int, to: int) -> int:
        """A robot moved from ``frm`` into ``to``; returns the corridor it left, else -1."""
        cf, ct = self.of[frm] if frm >= 0 else NONE, self.of[to]
        if cf == ct:
            return NONE
        emptied = NONE
        if cf != NONE:
            emptied = self.leave(rid)
        if ct != NONE:
            k = self.side(ct, frm)
            self.inside[ct][k].add(rid)
            self.waiting[ct][k].discard(rid)
            self.way[rid] = (ct, k)
        return emptied

    def leave(self, rid: int) -> int:
        """The robot is out of its corridor (left it, or left the floor): the corridor, else
        -1."""
        got = self.way.pop(rid, None)
        if got is None:
            return NONE
        c, k = got
        self.inside[c][k].discard(rid)
        return c

    def ends(self, c: int) -> tuple[int, int]:
        """The corridor's end nodes (where robots waiting to enter it queue)."""
        chain = self.chains[c]
        return chain[0], chain[-1]

    def start(self, rid: int, route: Sequence[int]) -> int:
        """A robot given ``route`` while it stands in ``route[0]``: inside a corridor, it goes
        the way it leaves by (none known if its route ends inside). Returns the corridor that
        it was counted in before (its way may have changed), else -1."""
        emptied = self.leave(rid)
        c = self.of[route[0]]
        if c == NONE:
            return emptied
        out = next((v for v in route if self.of[v] != c), None)
        if out is None:
            return emptied
        k = 1 - self.side(c, out)  # it leaves by side k': as if it had entered by the other
        self.inside[c][k].add(rid)
        self.way[rid] = (c, k)
        return emptied


__all__ = ["Corridors"]
