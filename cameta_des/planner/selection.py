"""The selection layer: the paper's deadline-aware cost and the choice among candidates.

For candidate c with predicted arrival times ``eta[c, i]`` (absolute, seconds) and time
constraints ``TC[i]``: ``cost[c] = Σ_i (max(TC) − (TC[i] − eta[c, i]))²``, i.e. the squared
lateness relative to the loosest constraint; a candidate is *valid* if no robot is predicted to
miss its TC. The cheapest valid candidate wins; if none is valid, the one with the least total
lateness (ties, or within ``planner.lateness_tolerance_s`` of it: the cheaper). Robots without
a deadline (TC = inf) take the largest finite TC, so they count by their arrival time alone;
with no finite TC at all, TC = 0 for everyone and the cost is ``Σ_i eta[c, i]²``.

``planner.cost: sum`` keeps the deadlines' say on validity and lateness but costs a candidate
by its summed arrival times ``Σ_i eta[c, i]`` (the fleet's sum of costs, the MAPF objective):
the squared form weighs a robot by how late it arrives, so with no deadline tight it trades
the short trips for the longest ones. Valid candidates within ``planner.sum_tolerance_s`` of
the cheapest sum count as alike, and the planner's default route (``prefer``: the congestion
route where it is weighed, else the first candidate: the shortest path, or on a replan round
a deadlock the local planner's detour) wins among them, ties included: a smaller difference
is below the model's accuracy, and the choice would be left to its noise. With
``planner.makespan_weight`` w, a candidate's sum counts its latest predicted arrival (the
fleet's predicted makespan) w times more: at cell level the makespan is the longest trip's
arrival, and the sum alone leaves it to chance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

COSTS = ("deadline", "sum")


@dataclass(frozen=True)
class Rule:
    """How candidates are costed and compared (``planner.cost``, ``planner.*_tolerance_s``)."""

    lateness_tolerance_s: float = 0.0
    cost: str = "deadline"  # one of COSTS
    sum_tolerance_s: float = 0.0
    makespan_weight: float = 0.0  # (cost sum only)

    def __post_init__(self) -> None:
        if self.cost not in COSTS:
            raise ValueError(f"cost: one of {COSTS}, got {self.cost!r}")
        if self.makespan_weight and self.cost != "sum":
            raise ValueError(f"makespan_weight: with cost sum only, got cost {self.cost!r}")


@dataclass(frozen=True)
class Choice:
    """The verdict on ``k`` candidates."""

    index: int
    cost: tuple[float, ...]
    valid: tuple[bool, ...]
    late: tuple[int, ...]  # robots predicted to miss their TC
    lateness_s: tuple[float, ...]  # their total predicted lateness


def choose(eta: npt.NDArray[np.float64], tc: npt.NDArray[np.float64], rule: Rule = Rule(),
           prefer: int = 0) -> Choice:
    """``eta``: (k, N) predicted arrival times under each candidate; ``tc``: (N,). With none
    valid, candidates within ``rule.lateness_tolerance_s`` of the least total lateness count
    as equally late and the cost decides among them (0: the least lateness exactly, as the
    paper says). ``prefer``: the default candidate (cost ``sum``)."""
    eta = np.atleast_2d(np.asarray(eta, dtype=np.float64))
    if not 0 <= prefer < len(eta):
        raise ValueError(f"prefer: a candidate's index (0-{len(eta) - 1}), got {prefer}")
    tc = np.asarray(tc, dtype=np.float64)
    finite = np.isfinite(tc)
    top = float(tc[finite].max()) if finite.any() else 0.0
    tc = np.where(finite, tc, top)
    by_sum = rule.cost == "sum"
    cost = eta.sum(axis=1) if by_sum else ((top - (tc - eta)) ** 2).sum(axis=1)
    if rule.makespan_weight:
        cost = cost + rule.makespan_weight * eta.max(axis=1)
    over = np.where(finite, np.maximum(eta - tc, 0.0), 0.0)  # no deadline: never late
    late = (over > 1e-9).sum(axis=1)
    lateness = over.sum(axis=1)
    valid = late == 0
    if valid.any():
        index = int(np.flatnonzero(valid)[np.argmin(cost[valid])])
        if by_sum and valid[prefer] and cost[prefer] <= cost[index] + rule.sum_tolerance_s:
            index = prefer
    else:
        near = np.flatnonzero(lateness <= lateness.min() + rule.lateness_tolerance_s)
        index = int(near[np.argmin(cost[near])])
    return Choice(index, tuple(cost.tolist()), tuple(valid.tolist()),
                  tuple(int(x) for x in late), tuple(lateness.tolist()))


__all__ = ["COSTS", "Choice", "Rule", "choose"]
