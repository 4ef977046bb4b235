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
the short trips for the longest ones. Valid candidates within the tolerance of the cheapest
sum count as alike, and the planner's default route (``prefer``: the congestion route where
it is weighed, else the shortest) wins among them: a smaller difference is below the model's
accuracy, and the choice would be left to its noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Choice:
    """The verdict on ``k`` candidates."""

    index: int
    cost: tuple[float, ...]
    valid: tuple[bool, ...]
    late: tuple[int, ...]  # robots predicted to miss their TC
    lateness_s: tuple[float, ...]  # their total predicted lateness


COSTS = ("deadline", "sum")


def choose(eta: npt.NDArray[np.float64], tc: npt.NDArray[np.float64],
           tolerance_s: float = 0.0, cost_rule: str = "deadline", prefer: int = 0) -> Choice:
    """``eta``: (k, N) predicted arrival times under each candidate; ``tc``: (N,). With none
    valid, candidates within ``tolerance_s`` of the least total lateness count as equally late
    and the cost decides among them (0: the least lateness exactly, as the paper says).
    ``cost_rule``: one of :data:`COSTS`; ``prefer``: the default candidate (rule ``sum``)."""
    eta = np.atleast_2d(np.asarray(eta, dtype=np.float64))
    tc = np.asarray(tc, dtype=np.float64)
    finite = np.isfinite(tc)
    top = float(tc[finite].max()) if finite.any() else 0.0
    tc = np.where(finite, tc, top)
    cost = eta.sum(axis=1) if cost_rule == "sum" else ((top - (tc - eta)) ** 2).sum(axis=1)
    over = np.where(finite, np.maximum(eta - tc, 0.0), 0.0)  # no deadline: never late
    late = (over > 1e-9).sum(axis=1)
    lateness = over.sum(axis=1)
    valid = late == 0
    if valid.any():
        index = int(np.flatnonzero(valid)[np.argmin(cost[valid])])
        if cost_rule == "sum" and valid[prefer] and cost[prefer] <= cost[index] + tolerance_s:
            index = prefer
    else:
        near = np.flatnonzero(lateness <= lateness.min() + tolerance_s)
        index = int(near[np.argmin(cost[near])])
    return Choice(index, tuple(cost.tolist()), tuple(valid.tolist()),
                  tuple(int(x) for x in late), tuple(lateness.tolist()))


__all__ = ["COSTS", "Choice", "choose"]
