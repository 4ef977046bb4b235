"""A run branched from a logged instant: rebuilt from the log to ``T`` (every record checked
against the log's), then on with the changes given; with none, the logged run again."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers import ROOT

from cameta_des import records as R
from cameta_des.branch import Branch
from cameta_des.errors import UserError
from cameta_des.logreader import LogReader
from cameta_des.runner import build_world, prepare, simulate
from cameta_des.summary import WALL_CLOCK

EXE = [sys.executable, "-m", "cameta_des.cli.main"]


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*EXE, *args], capture_output=True, text=True, cwd=ROOT, timeout=600)


def _logged(folder: Path, name: str, *args: str) -> tuple[Path, dict[str, Any]]:
    log = folder / f"{name}.mcap"
    p = _cli("run", *args, "--headless", "--out", str(log))
    assert p.returncode == 0, p.stderr
    return log, json.loads(log.with_suffix(".json").read_text())


def _stable(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k not in (*WALL_CLOCK, "branch")}


def _records(log: Path) -> list[str]:
    """A log's records, a decision's wall-clock latency aside."""
    with LogReader(log) as r:
        return [re.sub(r"latency_ms=[0-9.e+-]+", "", repr(x)) for x in r.singles()]


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """The MovingAI warehouse at cell level, 400 robots, forced waits (their streams are
    what a rebuild must draw again), a dense run with deadlocks."""
    return _logged(tmp_path_factory.mktemp("branch"), "cell",
                   "scenarios/movingai-warehouse-cell.yaml", "--noise", "0.01")


def test_a_branch_with_no_change_is_the_logged_run_again(cell: tuple[Path, dict],
                                                         tmp_path: Path) -> None:
    """Branched half way with nothing changed: the same summary and the same records, every
    one (the rebuild to T, then the run on from T)."""
    log, summary = cell
    at = summary["end_s"] / 2
    out = tmp_path / "b.mcap"
    p = _cli("run", "--from", str(log), "--at", f"{at:g}", "--headless", "--out", str(out))
    assert p.returncode == 0, p.stderr
    branched = json.loads(out.with_suffix(".json").read_text())
    assert _stable(branched) == _stable(summary) and summary["deadlocks"] > 0
    assert _records(out) == _records(log)
    b = branched["branch"]
    assert b["at_s"] == at and b["changed"] == [] and b["logged"] == b["branch"]
    assert b["logged"]["arrived"] == sum(1 for r in summary["robots"]
                                         if r["arrival_s"] >= at)


def test_a_branch_with_other_noise_shares_the_past_and_not_the_future(
        cell: tuple[Path, dict], tmp_path: Path) -> None:
    log, _ = cell
    at = 60.0
    out = tmp_path / "b.mcap"
    p = _cli("run", "--from", str(log), "--at", "60", "--noise", "0.2", "--headless",
             "--out", str(out))
    assert p.returncode == 0, p.stderr
    b = json.loads(out.with_suffix(".json").read_text())["branch"]
    assert b["changed"] == ["noise.forced_wait_prob: 0.01 -> 0.2"]
    assert b["branch"]["last_s"] > b["logged"]["last_s"]  # (more forced waits: later)
    mine, theirs = _records(out), _records(log)
    before = [x for x in theirs if float(re.search(r"t=([0-9.e+-]+)", x)[1]) < at]
    assert mine[:len(before)] == before and mine != theirs


def test_a_branch_at_0_with_another_planner_is_that_planners_run(tmp_path: Path) -> None:
    """At t = 0 nothing is rebuilt: the branch is the other planner's run from the start."""
    log, _ = _logged(tmp_path, "astar", "scenarios/warehouse-250.yaml")
    _, congestion = _logged(tmp_path, "cong", "scenarios/warehouse-250.yaml", "--planner",
                            "congestion")
    p = _cli("run", "--from", str(log), "--at", "0", "--planner", "congestion", "--headless",
             "--json", "--no-log")
    assert p.returncode == 0, p.stderr
    branched = json.loads(p.stdout)
    assert _stable(branched) == _stable(congestion)
    assert branched["branch"]["changed"] == ["planner.kind: astar -> congestion"]


def test_a_cameta_run_is_rebuilt_from_its_logged_choices(tmp_path: Path) -> None:
    """A cameta run's choices up to T are the log's (its candidates rebuilt and checked, the
    model not asked); from T on it predicts again: the same run as logged."""
    log, summary = _logged(tmp_path, "cameta", "scenarios/lifelong.yaml", "--planner",
                           "cameta", "--set", "fleet.robots=30", "--until", "150")
    p = _cli("run", "--from", str(log), "--at", "75", "--headless", "--json", "--no-log")
    assert p.returncode == 0, p.stderr
    assert _stable(json.loads(p.stdout)) == _stable(summary) and summary["tasks_done"] > 0


def test_a_log_the_engine_does_not_rebuild_is_refused(cell: tuple[Path, dict]) -> None:
    """Records before T that differ from the log's (another version, an edited log): the
    branch is refused, naming the first record that differs."""
    log, _ = cell
    branch = Branch(log, 30.0, [])
    i = next(i for i, r in enumerate(branch.check.expected) if isinstance(r, R.Enter))
    branch.check.expected[i] = R.Enter(0.0, 0, 0, 0, (0, 0))  # as if the log said so
    prep = prepare(branch.base)
    world = build_world(branch.base, prep, branch.planner(prep))
    world.env.process(branch.at_branch(world))
    result = simulate(branch.base, [branch.check, branch.since], prepared=prep, world=world)
    assert result.reason == "stopped" and result.world.env.now == 30.0
    with pytest.raises(UserError, match=rf"does not rebuild this log .*record {i} "):
        branch.finish(result.summary)


@pytest.mark.parametrize(("args", "message"), [
    (["--at", "30"], "--from LOG and --at SECONDS go together"),
    (["--from", "LOG"], "--from LOG and --at SECONDS go together"),
    (["--from", "LOG", "--at", "1e9"], "--at: expected a time within the logged run"),
    (["--from", "LOG", "--at", "-1"], "--at: expected a time within the logged run"),
    (["--from", "LOG", "--at", "30", "--seed", "5"], "--seed: a branch keeps the logged"),
    (["--from", "LOG", "--at", "30", "--set", "fleet.robots=5"],
     "fleet.robots: a branch keeps the logged run's fleet.robots (400)"),
    (["--from", "LOG", "--at", "30", "--planner", "pibt"], "a pibt run is one joint plan"),
    (["--from", "LOG", "--at", "30", "--until", "20"], "--until: expected a time after --at"),
    (["scenarios/demo.yaml", "--from", "LOG", "--at", "30"], "give no scenario file"),
])
def test_what_a_branch_cannot_do_is_refused(cell: tuple[Path, dict], args: list[str],
                                            message: str) -> None:
    log, _ = cell
    p = _cli("run", *[str(log) if a == "LOG" else a for a in args], "--headless", "--no-log")
    assert p.returncode == 2 and message in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def test_a_branch_runs_on_the_logged_map_when_its_file_has_changed(tmp_path: Path) -> None:
    """The map file edited after the run: the branch takes the log's own copy of the map (the
    floor the run had), and rebuilds the logged run."""
    import shutil

    floor = tmp_path / "floor.map"
    shutil.copy(ROOT / "scenarios" / "maps" / "random-32-32-10.map", floor)
    log, summary = _logged(tmp_path, "run", "--map", str(floor), "--robots", "60")
    lines = floor.read_text().splitlines()
    lines[4] = "@" * len(lines[4])  # (a row walled off)
    floor.write_text("\n".join(lines) + "\n")
    out = tmp_path / "b.mcap"
    p = _cli("run", "--from", str(log), "--at", f"{summary['end_s'] / 2:g}", "--headless",
             "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert _stable(json.loads(out.with_suffix(".json").read_text())) == _stable(summary)
