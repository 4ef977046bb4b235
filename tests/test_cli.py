"""The command line as a user meets it: exit codes, JSON, clear one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from helpers import MAP_DIR, ROOT, write_map, write_scen

EXE = [sys.executable, "-m", "cameta_des.cli.main"]


def cli(*args: str, cwd: Path = ROOT, logs: Path | None = None,
        ) -> subprocess.CompletedProcess[str]:
    """Run the command line; its default logs go to ``logs`` (a scratch folder if None)."""
    env = dict(os.environ, CAMETA_DES_LOGS=str(logs or Path(tempfile.mkdtemp()) / "logs"))
    return subprocess.run([*EXE, *args], capture_output=True, text=True, cwd=cwd, timeout=300,
                          env=env)


def test_run_demo_prints_json_summary(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    p = cli("run", "scenarios/demo.yaml", "--headless", "--json", "--summary", str(out))
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["scenario"] == "demo" and summary["arrived"] == summary["robots_total"]
    assert json.loads(out.read_text()) == summary
    for key in ("scenario", "seed", "planner", "version", "makespan_s", "sum_of_costs_s",
                "deadline_misses", "conflicts", "deadlocks", "gridlock", "transitions",
                "events", "wall_s", "robots"):
        assert key in summary
    robot = summary["robots"][0]
    for key in ("id", "start", "goal", "path_cells", "path_cost", "naive_eta_s", "arrival_s",
                "deadline_s", "waits", "wait_s", "conflicts", "reroutes", "forced_waits"):
        assert key in robot


def test_run_prints_a_table_without_json() -> None:
    p = cli("run", "scenarios/demo.yaml", "--headless", "--robots", "10")
    assert p.returncode == 0 and "makespan_s" in p.stdout and "arrived" in p.stdout


def test_run_a_movingai_instance_with_overrides() -> None:
    p = cli("run", "--map", str(MAP_DIR / "warehouse-10-20-10-2-1.map"),
            "--scen", str(MAP_DIR / "warehouse-10-20-10-2-1-random-1.scen"),
            "--agents", "50", "--tile-size", "1", "--connectivity", "8", "--seed", "4",
            "--noise", "0.01", "--headless", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["robots_total"] == 50 and s["arrived"] == 50 and s["seed"] == 4


def test_robots_override_picks_scen_pairs_in_a_scen_scenario() -> None:
    p = cli("run", "scenarios/movingai-warehouse.yaml", "--robots", "40", "--headless", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["robots_total"] == s["arrived"] == 40


def test_run_random_robots_on_a_map() -> None:
    p = cli("run", "--map", str(MAP_DIR / "room-32-32-4.map"), "--robots", "30",
            "--headless", "--json", "--set", "tiles.capacity=1")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["robots_total"] == 30


def test_user_errors_exit_2_with_one_line_and_no_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("map: {generator: warehouse}\nfleet: {robtos: 4}\n")
    for args, text in [
        (("run", str(bad)), "fleet.robtos: expected one of the keys"),
        (("validate", str(bad)), "did you mean 'robots'?"),
        (("run", "scenarios/demo.yaml", "--set", "planner.kind=cbs"),
         "demo.yaml: tiles.size: expected 1 for planner.kind cbs"),
        (("run", "scenarios/demo.yaml", "--planner", "astr"), "did you mean 'astar'?"),
        (("validate", "scenarios/demo.yaml", "--set", "planner.kind=pibt", "--set",
          "planner.replan=true"), "planner.replan: expected false for pibt"),
        (("run", "nope.yaml"), "nope.yaml: <file>: expected an existing scenario file"),
        (("run", "--bogus"), "No such option: --bogus"),
        (("run",), "give a scenario file or --map FILE"),
        (("run", "scenarios/demo.yaml", "--robots", "100000"), "cannot place 100000 robots"),
        # a MovingAI file where a scenario goes
        (("run", str(MAP_DIR / "warehouse-10-20-10-2-1.map")),
         "a MovingAI map: give it as --map FILE"),
        (("map", str(MAP_DIR / "warehouse-10-20-10-2-1-random-1.scen")),
         "a MovingAI scenario: give it as --scen FILE"),
        # output paths that cannot be written: a file stands where a folder must be made
        (("run", "scenarios/demo.yaml", "--headless", "--no-log", "--summary",
          str(bad / "s.json")), f"{bad}: cannot read or write there"),
        (("map", "scenarios/demo.yaml", "--png", str(bad / "x.png")),
         f"{bad}: cannot read or write there"),
    ]:
        p = cli(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert text in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_malformed_map_exits_2_with_line(tmp_path: Path) -> None:
    m = tmp_path / "x.map"
    m.write_text("type octile\nheight 2\nwidth 2\nmap\n..\n.\n")
    p = cli("run", "--map", str(m), "--robots", "1", "--headless")
    assert p.returncode == 2 and f"{m}:6: expected a row of 2 characters" in p.stderr


def test_duplicate_starts_and_unreachable_goals_are_rejected(tmp_path: Path) -> None:
    rows = [".@."]
    m = write_map(tmp_path, rows)
    unreachable = write_scen(tmp_path, m, [((0, 0), (2, 0))], rows)
    p = cli("run", "--map", str(m), "--scen", str(unreachable), "--agents", "1")
    assert p.returncode == 2 and "cannot be reached" in p.stderr
    dup = write_scen(tmp_path, m, [((0, 0), (0, 0)), ((0, 0), (2, 0))], rows, name="d")
    p = cli("run", "--map", str(m), "--scen", str(dup), "--agents", "2")
    assert p.returncode == 2 and "duplicate starts" in p.stderr


def test_gridlock_exits_3(tmp_path: Path) -> None:
    rows = [".."]
    m = write_map(tmp_path, rows)
    s = write_scen(tmp_path, m, [((0, 0), (1, 0)), ((1, 0), (0, 0))], rows)
    p = cli("run", "--map", str(m), "--scen", str(s), "--agents", "2", "--headless", "--json",
            "--set", "run.watchdog_s=5")
    assert p.returncode == 3
    assert json.loads(p.stdout)["gridlock"] is True and "gridlock at t=" in p.stderr


def test_pibt_stalled_is_said_on_the_terminal(tmp_path: Path) -> None:
    rows = ["......", "@@.@@@"]
    m = write_map(tmp_path, rows)
    s = write_scen(tmp_path, m, [((5, 0), (0, 0)), ((3, 0), (3, 0)), ((1, 0), (2, 1))], rows)
    p = cli("run", "--map", str(m), "--scen", str(s), "--agents", "3", "--tile-size", "1",
            "--capacity", "1", "--connectivity", "4", "--planner", "pibt", "--headless",
            "--no-log")
    assert p.returncode == 0, p.stderr
    assert "note: pibt stalled after" in p.stderr and "finish on shortest paths" in p.stderr


def test_validate_prints_the_resolved_scenario() -> None:
    p = cli("validate", "scenarios/lifelong.yaml")
    assert p.returncode == 0
    assert "kind: lifelong" in p.stdout and "watchdog_s: 120.0" in p.stdout


def test_cameta_off_its_training_tiles_is_warned_about() -> None:
    """The ETA model's inputs are counted for the tiles it was trained on (4 x 4 cells): at
    cell level the user is told, at tiles of 4 not."""
    cell = cli("validate", "scenarios/movingai-warehouse-cell.yaml", "--set",
               "planner.kind=cameta")
    assert cell.returncode == 0, cell.stderr
    assert "warning: planner cameta" in cell.stderr and "tiles.size 1" in cell.stderr
    for args in (("scenarios/warehouse-500.yaml", "--set", "planner.kind=cameta"),
                 ("scenarios/movingai-warehouse-cell.yaml",)):
        p = cli("validate", *args)
        assert p.returncode == 0 and "warning" not in p.stderr, p.stderr


def test_bench_sim_json_reports_the_figures() -> None:
    p = cli("bench", "sim", "--robots", "200", "--size", "60", "--no-dense", "--json")
    assert p.returncode == 0, p.stderr
    figures = json.loads(p.stdout)
    for key in ("transitions", "events", "plan_s", "sim_cpu_s", "transitions_per_s",
                "wall_s", "peak_rss_mb"):
        assert key in figures
    assert figures["transitions"] > 0 and figures["arrived"] == 200
    assert figures["cores"] == os.cpu_count() and figures["cpu"]  # what ran it


def test_bench_eta_json_reports_latency_and_work() -> None:
    p = cli("bench", "eta", "--robots", "200", "--json")
    assert p.returncode == 0, p.stderr
    f = json.loads(p.stdout)
    assert f["robots"] == 200 and f["k1_ms"] > 0 and f["k4_ms"] > 0
    # the first candidate is a full pass; the others decode part of it
    assert f["k4_robots_decoded"][0] == 200 and f["k4_edges_decoded"][0] == f["eta_edges"]
    assert all(e <= f["eta_edges"] for e in f["k4_edges_decoded"][1:])


def test_bench_planner_json_reports_plan_time_and_latency() -> None:
    p = cli("bench", "planner", "--scenario", "scenarios/demo.yaml", "--planner", "congestion",
            "--repeat", "2", "--json")
    assert p.returncode == 0, p.stderr
    figures = json.loads(p.stdout)
    assert figures["planner"] == "congestion" and figures["repeat"] == 2
    runs = figures["plan_s_60_runs"]
    assert len(runs) == 2 and abs(figures["plan_s_60"] - sum(runs) / 2) <= 0.011  # the median
    assert figures["same_choices_60"] is True
    assert 0 < figures["dispatch_p50_ms"] <= figures["dispatch_p95_ms"]
    bad = cli("bench", "planner", "--scenario", "scenarios/demo.yaml", "--planner", "pibt")
    assert bad.returncode == 2 and "tiles.size: expected 1" in bad.stderr


def test_capacity_shortcut_sets_what_a_node_admits(tmp_path: Path) -> None:
    m = write_map(tmp_path, ["........", "........"])
    p = cli("run", "--map", str(m), "--robots", "3", "--tile-size", "2", "--capacity",
            "cells:2", "--headless", "--json", "--no-log")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["capacity"] == "1 robot per 2 free cells: 2 a node, 8 in all"
    p = cli("map", "--map", str(m), "--tile-size", "2", "--capacity", "3", "--json")
    assert json.loads(p.stdout)["node_capacity"] == "3 robots a node: 3 a node, 12 in all"
    p = cli("run", "--map", str(m), "--capacity", "lots", "--headless")
    assert p.returncode == 2 and "--capacity: expected a number N" in p.stderr
    assert "Traceback" not in p.stderr
