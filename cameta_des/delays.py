"""Who delayed whom, folded from the record stream: every wait charged to the robots that
held what the waiting robot asked for when it asked (its ``Conflict`` record's blockers,
shared equally among them), a forced wait to the noise.

A wait is ``blocked`` or, if the robot was in a deadlock while it waited, ``deadlock``; a
forced wait is ``forced``. The summary keeps the totals (per floor node, and per robot its
delayers); with ``detail`` every delay is kept too, for ``cameta-des why``, which follows
each one along the robots that delayed the holders (:func:`roots`).
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

from . import records as R

HOT_NODES = 10  # floor nodes the summary lists, most waited at first
TOP = 3  # delayers the summary lists a robot, and robots it lists a hot node
MAX_CHAIN = 32  # links a root search follows (a wait-for chain is rarely longer)


@dataclass(frozen=True)
class Delay:
    """One wait of a robot: from ``t``, ``seconds`` long, at floor ``node``, charged to
    ``holders`` (none for a forced wait, or where the request named nobody)."""

    t: float
    node: int
    seconds: float
    holders: tuple[int, ...]
    cause: str  # "blocked", "deadlock" or "forced"


class Delays:
    """The fold (fed by the summary's sink, which subscribes to the kinds it reads)."""

    def __init__(self, detail: bool = False) -> None:
        self.detail = detail
        self.asked: dict[int, tuple[float, int, tuple[int, ...]]] = {}  # robot: last request
        self.in_deadlock: dict[int, float] = {}  # robot: when it was last in a deadlock
        self.node_s: dict[int, float] = {}  # floor node: seconds waited there
        self.node_waits: dict[int, int] = {}
        self.node_robots: dict[int, dict[int, float]] = {}  # node: robot: seconds there
        self.by: dict[int, dict[int, float]] = {}  # robot: holder: seconds charged to it
        self.forced_s: dict[int, float] = {}  # robot: seconds of forced waits
        self.delays: dict[int, list[Delay]] = {}  # robot: its delays, in time (``detail``)

    def conflict(self, t: float, robot: int, node: int, blockers: tuple[int, ...]) -> None:
        self.asked[robot] = (t, node, blockers)

    def deadlock(self, rec: R.Deadlock) -> None:
        if rec.action != "planned":
            for r in rec.robots:
                self.in_deadlock[r] = rec.t

    def wait(self, robot: int, node: int, since: float, seconds: float) -> None:
        """A wait for ``node`` from ``since`` ended after ``seconds``."""
        got = self.asked.get(robot)
        holders = got[2] if got is not None and got[0] == since and got[1] == node else ()
        self.node_s[node] = self.node_s.get(node, 0.0) + seconds
        self.node_waits[node] = self.node_waits.get(node, 0) + 1
        there = self.node_robots.setdefault(node, {})
        there[robot] = there.get(robot, 0.0) + seconds
        if holders:
            share = seconds / len(holders)
            mine = self.by.setdefault(robot, {})
            for h in holders:
                mine[h] = mine.get(h, 0.0) + share
        if self.detail:
            cause = "deadlock" if self.in_deadlock.get(robot, -1.0) >= since else "blocked"
            self._keep(robot, Delay(since, node, seconds, holders, cause))

    def forced(self, rec: R.ForcedWait) -> None:
        self.forced_s[rec.robot] = self.forced_s.get(rec.robot, 0.0) + rec.duration_s
        if self.detail:
            self._keep(rec.robot, Delay(rec.t, rec.node, rec.duration_s, (), "forced"))

    def _keep(self, robot: int, delay: Delay) -> None:
        self.delays.setdefault(robot, []).append(delay)

    def copy(self) -> Delays:
        out = Delays(self.detail)
        out.asked, out.in_deadlock = dict(self.asked), dict(self.in_deadlock)
        out.node_s, out.node_waits = dict(self.node_s), dict(self.node_waits)
        out.node_robots = {k: dict(v) for k, v in self.node_robots.items()}
        out.by = {k: dict(v) for k, v in self.by.items()}
        out.forced_s = dict(self.forced_s)
        out.delays = {k: list(v) for k, v in self.delays.items()}
        return out

    def delayers(self, robot: int, top: int = TOP) -> list[tuple[int, float]]:
        """The robots that delayed ``robot`` most: (robot, seconds), most first."""
        got = self.by.get(robot, {})
        return sorted(got.items(), key=lambda kv: (-kv[1], kv[0]))[:top]

    def hot_nodes(self, top: int = HOT_NODES) -> list[tuple[int, float, int, list[int]]]:
        """The floor nodes waited at most: (node, seconds, waits, the robots that waited
        there most)."""
        nodes = sorted(self.node_s, key=lambda n: (-self.node_s[n], n))[:top]
        out = []
        for n in nodes:
            there = self.node_robots[n]
            robots = sorted(there, key=lambda r: (-there[r], r))[:TOP]
            out.append((n, self.node_s[n], self.node_waits[n], robots))
        return out


def roots(delays: Delays, robot: int, delay: Delay) -> dict[tuple[int, str], float]:
    """Where a delay's seconds come from at the end of the chain: each holder's share goes
    on to whoever delayed that holder at that moment (it was waiting itself), until a
    robot that was not waiting (``holding``: moving, parked or idle on the node) or one held
    up by the noise (``forced``). A delay that names no holder is its own root (the noise, or
    a rule). Keys: (robot, how)."""
    out: dict[tuple[int, str], float] = {}
    if delay.cause == "forced" or not delay.holders:
        out[(robot, "forced" if delay.cause == "forced" else "rule")] = delay.seconds
        return out
    starts: dict[int, list[float]] = {}
    stack = [(h, delay.t, delay.seconds / len(delay.holders), 0, frozenset({robot}))
             for h in delay.holders]
    while stack:
        h, t, seconds, depth, seen = stack.pop()
        own = _at(delays.delays.get(h, []), starts, h, t)
        if own is None or depth >= MAX_CHAIN or h in seen:
            key = (h, "holding")
        elif own.cause == "forced":
            key = (h, "forced")
        elif not own.holders:
            key = (h, "rule")
        else:
            share = seconds / len(own.holders)
            stack.extend((g, t, share, depth + 1, seen | {h}) for g in own.holders)
            continue
        out[key] = out.get(key, 0.0) + seconds
    return out


def _at(delays: list[Delay], starts: dict[int, list[float]], robot: int, t: float
        ) -> Delay | None:
    """The delay of ``robot`` under way at time ``t`` (``delays``: its own, in time order;
    ``starts``: their start times, kept per robot)."""
    times = starts.get(robot)
    if times is None:
        times = starts[robot] = [d.t for d in delays]
    i = bisect_right(times, t) - 1
    if i >= 0 and delays[i].t + delays[i].seconds > t + 1e-9:
        return delays[i]
    return None


__all__ = ["HOT_NODES", "Delay", "Delays", "roots"]
