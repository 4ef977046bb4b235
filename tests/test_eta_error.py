"""The planner's predictions held against what happened: the summary's ``eta_error`` is the
error of every robot each dispatch predicted, against that robot's next arrival."""

from __future__ import annotations

import pytest
from helpers import ROOT, run_checked

from cameta_des import records as R
from cameta_des.etaerror import FLEET_BINS, TIME_BIN_S
from cameta_des.scenario import load_scenario


def _expected(recs: list[R.Record]) -> list[tuple[float, float, float, int]]:
    """Each prediction resolved by brute force: (error, travel time, made at, fleet), if its
    robot arrives after it before it is dispatched again."""
    out = []
    for i, p in enumerate(recs):
        if not isinstance(p, R.EtaPrediction):
            continue
        for rid, eta in zip(p.robots, p.eta_s, strict=True):
            for q in recs[i + 1:]:
                if isinstance(q, R.Arrive) and q.robot == rid:
                    out.append((eta - q.t, q.t - p.t, p.t, len(p.robots)))
                    break
                if isinstance(q, R.Dispatch) and q.robot == rid and q.t > p.t:
                    break
    return out


@pytest.mark.parametrize("name", ["demo", "lifelong"])
def test_eta_error_is_every_prediction_against_its_arrival(name: str) -> None:
    scn = load_scenario(ROOT / "scenarios" / f"{name}.yaml",
                        ["planner.kind=cameta", "run.until_s=120"])
    result, recs, _ = run_checked(scn)
    got = result.summary["eta_error"]
    predictions = [r for r in recs if isinstance(r, R.EtaPrediction)]
    decisions = [r for r in recs if isinstance(r, R.Decision)]
    assert len(predictions) == len(decisions) > 0
    for p, d in zip(predictions, decisions, strict=True):  # the chosen route's own ETA
        assert p.robot == d.robot and p.eta_s[-1] == pytest.approx(d.eta_s[d.chosen])
    rows = _expected(recs)
    n = len(rows)
    assert got["n"] == n > 0
    assert got["mae_s"] == pytest.approx(sum(abs(e) for e, *_ in rows) / n, abs=1e-6)
    assert got["bias_s"] == pytest.approx(sum(e for e, *_ in rows) / n, abs=1e-6)
    rel = [abs(e) / tr for e, tr, *_ in rows if tr > 1e-9]
    assert got["mape"] == pytest.approx(100 * sum(rel) / len(rel), abs=1e-4)
    assert sum(b["n"] for b in got["by_fleet"]) == sum(b["n"] for b in got["by_time"]) == n
    for b in got["by_time"]:
        assert b["n"] == sum(1 for *_, t, _ in rows if b["from_s"] <= t < b["to_s"])
    for b in got["by_fleet"]:
        lo = int(b["robots"].split("-")[0].rstrip("+"))
        hi = FLEET_BINS[FLEET_BINS.index(lo) + 1] if lo != FLEET_BINS[-1] else 10**9
        assert b["n"] == sum(1 for *_, f in rows if lo <= f < hi)
    assert all(b["to_s"] - b["from_s"] == TIME_BIN_S for b in got["by_time"])
    if name == "demo":  # one-shot: every robot arrives, nothing left open
        assert got["open"] == 0


def test_a_planner_that_predicts_nothing_has_no_eta_error() -> None:
    scn = load_scenario(ROOT / "scenarios" / "demo.yaml")
    result, recs, _ = run_checked(scn)
    assert "eta_error" not in result.summary
    assert not any(isinstance(r, R.EtaPrediction) for r in recs)
