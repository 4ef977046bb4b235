"""Hypothesis on random small maps: every robot arrives or the gridlock is reported, and the
run checker (capacity, adjacency, accounting) holds either way."""

from __future__ import annotations

import tempfile
from pathlib import Path

from helpers import run_checked, write_map
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from cameta_des.scenario import scenario_from_dict


@st.composite
def small_instances(draw: st.DrawFn) -> dict:
    w, h = draw(st.integers(3, 8)), draw(st.integers(2, 7))
    cells = draw(st.lists(st.booleans(), min_size=w * h, max_size=w * h))
    rows = ["".join("." if (free or (x + y) % 3 == 0) else "@"
                    for x, free in enumerate(cells[y * w:(y + 1) * w])) for y in range(h)]
    n_free = sum(r.count(".") for r in rows)
    return {
        "rows": rows,
        "robots": draw(st.integers(1, max(1, min(8, n_free // 2)))),
        "tile": draw(st.sampled_from([1, 1, 2, 3])),
        "capacity": draw(st.integers(1, 3)),
        "conn": draw(st.sampled_from([4, 8])),
        "noise": draw(st.sampled_from([0.0, 0.05])),
        "lookahead": draw(st.integers(1, 2)),
        "seed": draw(st.integers(0, 10_000)),
    }


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_instances())
# found by Hypothesis: the livelock is reported at the instant of a push, before the pushed
# robots move (the checker counted them as standing where they no longer held a slot)
@example(inst={"rows": [".@..@@", "@..@@.", "@.@...", ".@..@@", "...@@."], "robots": 7,
               "tile": 1, "capacity": 1, "conn": 4, "noise": 0.0, "lookahead": 2,
               "seed": 565})
def test_every_robot_arrives_or_gridlock_is_reported(inst: dict) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = write_map(Path(tmp), inst["rows"])
        try:
            scn = scenario_from_dict({
                "name": "h", "seed": inst["seed"],
                "map": {"file": str(path), "connectivity": inst["conn"]},
                "tiles": {"size": inst["tile"], "capacity": inst["capacity"]},
                "fleet": {"robots": inst["robots"], "lookahead": inst["lookahead"]},
                "noise": {"forced_wait_prob": inst["noise"]},
                "run": {"watchdog_s": 20, "stall_s": 400, "until_s": 5000},
            })
            result, _, report = run_checked(scn)
        except Exception as exc:  # too many robots for a map is a clear user error
            from cameta_des.errors import TaskError

            assert isinstance(exc, TaskError), exc
            return
    s = result.summary
    assert s["end_reason"] in ("done", "gridlock")
    if s["end_reason"] == "done":
        assert s["arrived"] == report.arrived == inst["robots"]
    else:
        assert s["gridlock"] and s["gridlock_report"]
    assert max(report.max_load.values()) <= inst["capacity"]
