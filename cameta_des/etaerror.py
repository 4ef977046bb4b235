"""The planner's predictions held against what happened, folded from the record stream: each
``EtaPrediction`` (every robot a dispatch predicted, under the route chosen) waits for that
robot's next arrival, and its error goes into the figures: overall, by the fleet size the
prediction covered, and by when it was made.

Error = predicted - actual arrival (seconds; positive: predicted late). The percentage is of
the travel time left when it was predicted (actual arrival - prediction time). A robot
dispatched again before it arrives (a leg ended with no arrival: it stepped aside) drops its
older predictions; those of robots that never arrive stay ``open``.
"""

from __future__ import annotations

from typing import Any

from . import records as R

FLEET_BINS = (1, 50, 100, 250, 500, 1000)  # lower edges of the fleet-size bins (robots)
TIME_BIN_S = 60.0  # width of the prediction-time bins (simulated s)


class _Tally:
    """Errors added up: count, absolute, signed, and relative (where travel time is > 0)."""

    def __init__(self) -> None:
        self.n = 0
        self.abs_s = 0.0
        self.err_s = 0.0
        self.ape = 0.0
        self.n_ape = 0

    def add(self, err: float, travel: float) -> None:
        self.n += 1
        self.abs_s += abs(err)
        self.err_s += err
        if travel > 1e-9:
            self.ape += abs(err) / travel
            self.n_ape += 1

    def figures(self) -> dict[str, Any]:
        n = self.n
        return {"n": n,
                "mape": round(100.0 * self.ape / self.n_ape, 4) if self.n_ape else None,
                "mae_s": round(self.abs_s / n, 6) if n else None,
                "bias_s": round(self.err_s / n, 6) if n else None}

    def copy(self) -> _Tally:
        out = _Tally()
        out.n, out.abs_s, out.err_s, out.ape, out.n_ape = (
            self.n, self.abs_s, self.err_s, self.ape, self.n_ape)
        return out


class EtaErrors:
    """The fold (fed by the summary's sink)."""

    def __init__(self) -> None:
        self.pending: dict[int, list[tuple[float, float, int]]] = {}  # robot: (t, eta, fleet)
        self.all = _Tally()
        self.by_fleet: dict[int, _Tally] = {}  # lower edge of the bin: tally
        self.by_time: dict[int, _Tally] = {}  # bin index: tally
        self.predictions = 0

    def predicted(self, rec: R.EtaPrediction) -> None:
        self.predictions += 1
        n = len(rec.robots)
        pending = self.pending
        for rid, eta in zip(rec.robots, rec.eta_s, strict=True):
            mine = pending.get(rid)
            if mine is None:
                pending[rid] = [(rec.t, eta, n)]
            else:
                mine.append((rec.t, eta, n))

    def dispatched(self, rec: R.Dispatch) -> None:
        mine = self.pending.get(rec.robot)
        if mine:
            kept = [p for p in mine if p[0] >= rec.t]
            if len(kept) < len(mine):
                self.pending[rec.robot] = kept

    def arrived(self, rec: R.Arrive) -> None:
        mine = self.pending.pop(rec.robot, None)
        if not mine:
            return
        for t, eta, n in mine:
            err, travel = eta - rec.t, rec.t - t
            self.all.add(err, travel)
            edge = max(e for e in FLEET_BINS if e <= max(n, 1))
            tally = self.by_fleet.get(edge)
            if tally is None:
                tally = self.by_fleet[edge] = _Tally()
            tally.add(err, travel)
            k = int(t // TIME_BIN_S)
            tally = self.by_time.get(k)
            if tally is None:
                tally = self.by_time[k] = _Tally()
            tally.add(err, travel)

    def open(self) -> int:
        return sum(len(v) for v in self.pending.values())

    def figures(self) -> dict[str, Any]:
        """The summary's ``eta_error``."""
        out = self.all.figures()
        out["open"] = self.open()
        out["by_fleet"] = [{"robots": _bin(edge), **self.by_fleet[edge].figures()}
                           for edge in sorted(self.by_fleet)]
        out["by_time"] = [{"from_s": k * TIME_BIN_S, "to_s": (k + 1) * TIME_BIN_S,
                           **self.by_time[k].figures()} for k in sorted(self.by_time)]
        return out

    def copy(self) -> EtaErrors:
        out = EtaErrors()
        out.pending = {k: list(v) for k, v in self.pending.items()}
        out.all = self.all.copy()
        out.by_fleet = {k: v.copy() for k, v in self.by_fleet.items()}
        out.by_time = {k: v.copy() for k, v in self.by_time.items()}
        out.predictions = self.predictions
        return out


def _bin(edge: int) -> str:
    i = FLEET_BINS.index(edge)
    return f"{edge}-{FLEET_BINS[i + 1] - 1}" if i + 1 < len(FLEET_BINS) else f"{edge}+"


__all__ = ["FLEET_BINS", "TIME_BIN_S", "EtaErrors"]
