"""The example scenarios run green, checked, and match their golden summaries.

Regenerate the goldens after a deliberate change with ``UPDATE_GOLDEN=1 pytest``.
"""

from __future__ import annotations

import json
import os

import pytest
from helpers import ROOT, run_checked

from cameta_des.scenario import load_scenario
from cameta_des.summary import WALL_CLOCK, to_json

EXAMPLES = ["demo", "warehouse-250", "warehouse-500", "warehouse-1000", "lifelong",
            "movingai-warehouse"]
GOLDEN = ROOT / "tests" / "golden"


def _stable(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in WALL_CLOCK}


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_matches_golden_summary(name: str) -> None:
    scn = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    result, _, report = run_checked(scn)
    summary = _stable(result.summary)
    assert result.reason == "done" and not summary["gridlock"]
    if summary["tasks_kind"] == "one_shot":
        assert report.arrived == summary["robots_total"]
    else:
        assert summary["tasks_done"] == summary["tasks_created"] > 0
    path = GOLDEN / f"{name}.json"
    if os.environ.get("UPDATE_GOLDEN"):
        path.write_text(to_json(summary))
    assert summary == json.loads(path.read_text())


def test_same_seed_same_summary_byte_for_byte() -> None:
    from cameta_des.runner import simulate

    scn = load_scenario(ROOT / "scenarios" / "demo.yaml")
    a, b = (to_json(_stable(simulate(scn).summary)) for _ in range(2))
    assert a == b
    other = load_scenario(ROOT / "scenarios" / "demo.yaml", ["seed=8"])
    assert to_json(_stable(simulate(other).summary)) != a


def test_noise_of_one_robot_does_not_shift_another() -> None:
    from cameta_des.engine.robot import ForcedWaits

    a, b = ForcedWaits(0.1, 1), ForcedWaits(0.1, 1)
    seq_a = [a.count(5) for _ in range(50)]
    seq_b = [b.count(3) + b.count(2) for _ in range(50)]  # same steps, split differently
    assert seq_a == seq_b and sum(seq_a) > 0


def test_a_copied_noise_stream_draws_what_the_original_would() -> None:
    """The oracle simulates forward on copies of the robots' noise streams: a copy makes the
    original's next draws, and drawing from it leaves the original where it was."""
    from cameta_des.engine.robot import ForcedWaits

    original = ForcedWaits(0.2, 7)
    for _ in range(10):
        original.count(3)
    twin = original.copy()
    ahead = [twin.count(4) for _ in range(40)]
    assert sum(ahead) > 0
    assert [original.count(4) for _ in range(40)] == ahead
    assert twin.count(4) == original.copy().count(4)
