"""One-robot corridors and their gates: the traffic rules that keep head-on deadlocks from
forming, instead of breaking them once they have.

A *corridor* is a maximal chain of floor nodes that admit one robot each and are the only way
between their two neighbouring nodes (a one-robot-wide passage, not a room's corner), or dead
ends. A *gate* is a node admitting two robots or more next to a node that admits one (a
corridor's end, or any other narrow spot). Two rules:

1. **One way at a time.** A robot enters a corridor from one end only while no robot that
   entered from the other end is still inside (a robot counts as inside once it is let in);
   and once robots wait at the other end, the side closes behind the robots going in: the
   corridor drains and turns, and they go next.
2. **Keep the gate clear.** At most all but one of a gate's robots are headed into one-robot
   nodes: a robot that would be one more waits before the gate (unless it comes out of a
   one-robot node itself), so a robot coming out of a narrow spot never finds the gate
   filled with robots waiting to go in.

Pure bookkeeping over node ids; the world asks :meth:`Corridors.entry_blocked` (and applies
the gate rule with :attr:`Corridors.gate` and :attr:`Corridors.one`) before granting a node or
a rotation, tells it whom it let in (:meth:`Corridors.enter`), and reports every move
(:meth:`Corridors.moved`).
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
        """``rules``: False where a joint plan (pibt, cbs, lacam) already orders every robot: no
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
        self.closed: list[int] = [NONE] * k  # per corridor: the side let in no more for now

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
    def side(self, c: int, frm: int, to: int) -> int:
        """The end of corridor ``c`` a robot enters by (0 or 1), coming from outside node
        ``frm`` into its end node ``to`` (a one-node corridor: by the neighbour it comes
        from)."""
        chain = self.chains[c]
        if len(chain) > 1:
            return 0 if to == chain[0] else 1
        return 0 if frm in self.sides[c][0] else 1

    def entry_blocked(self, rid: int, frm: int, to: int) -> bool:
        """Rule 1: whether a robot in ``frm`` must wait before entering ``to``'s corridor."""
        c = self.of[to]
        if c == NONE or self.of[frm] == c:
            return False
        way = self.way.get(rid)
        if way is not None and way[0] == c:
            return False  # it has been let in already (granted, not moved yet)
        k = self.side(c, frm, to)
        return bool(self.inside[c][1 - k]) or self.closed[c] == k

    def blockers(self, frm: int, to: int) -> set[int]:
        """The robots inside ``to``'s corridor that keep a robot in ``frm`` out (rule 1): those
        coming the other way, or those of its own side's batch while its side is closed."""
        c = self.of[to]
        if c == NONE or self.of[frm] == c:
            return set()
        k = self.side(c, frm, to)
        other = self.inside[c][1 - k]
        return other if other or self.closed[c] != k else self.inside[c][k]

    # -- bookkeeping ---------------------------------------------------------------------------
    def wait(self, rid: int, frm: int, to: int) -> None:
        c = self.of[to]
        if c != NONE and self.of[frm] != c:
            self.waiting[c][self.side(c, frm, to)].add(rid)

    def unwait(self, rid: int, frm: int, to: int) -> None:
        c = self.of[to]
        if c != NONE and self.of[frm] != c:
            self.waiting[c][self.side(c, frm, to)].discard(rid)

    def enter(self, rid: int, frm: int, to: int) -> None:
        """A robot in ``frm`` is let into ``to``: inside its corridor from now (before it
        moves, so that nobody is let in at the other end meanwhile). While robots wait at
        the other end, its side closes behind it: they go next."""
        c = self.of[to]
        if c == NONE or self.of[frm] == c:
            return
        way = self.way.get(rid)
        if way is not None and way[0] == c:
            return
        self.leave(rid)
        k = self.side(c, frm, to)
        self.inside[c][k].add(rid)
        self.waiting[c][k].discard(rid)
        self.way[rid] = (c, k)
        if self.waiting[c][1 - k]:
            self.closed[c] = k

    def moved(self, rid: int, frm: int, to: int) -> int:
        """A robot moved from ``frm`` into ``to``; returns the corridor it left, else -1."""
        cf, ct = self.of[frm] if frm >= 0 else NONE, self.of[to]
        if cf == ct:
            return NONE
        left = NONE
        if cf != NONE:
            left = self.leave(rid)
        if ct != NONE:
            self.enter(rid, frm, to)
        return left

    def leave(self, rid: int) -> int:
        """The robot is out of its corridor (left it, or left the floor): the corridor, else
        -1. A side left empty opens again."""
        got = self.way.pop(rid, None)
        if got is None:
            return NONE
        c, k = got
        inside = self.inside[c][k]
        inside.discard(rid)
        if not inside and self.closed[c] == k:
            self.closed[c] = NONE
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
        j = next((j for j, v in enumerate(route) if self.of[v] != c), None)
        if j is None:
            return emptied
        # it leaves by side k' (from end node route[j - 1] to route[j]): as if it had entered
        # by the other
        k = 1 - self.side(c, route[j], route[j - 1])
        self.inside[c][k].add(rid)
        self.way[rid] = (c, k)
        return emptied


__all__ = ["Corridors"]
