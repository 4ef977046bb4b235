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
    small = tmp_path / "small.map"
    small.write_text("type octile\nheight 6\nwidth 6\nmap\n" + "......\n" * 6)
    cell = tmp_path / "cell.map"  # (one free cell: nowhere to move)
    cell.write_text("type octile\nheight 1\nwidth 3\nmap\n.@@\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text("map: {generator: warehouse}\nfleet: {robtos: 4}\n")
    for args, text in [
        (("run", str(bad)), "fleet.robtos: expected one of the keys"),
        (("validate", str(bad)), "did you mean 'robots'?"),
        (("run", "scenarios/demo.yaml", "--set", "planner.kind=cbs"),
         "demo.yaml: tiles.size: expected 1 for planner.kind cbs"),
        (("run", "scenarios/demo.yaml", "--planner", "astr"),
         "'astr' is not one of 'astar', 'cameta', 'congestion', 'oracle', 'pibt', 'cbs', "
         "'lacam'"),
        (("run", "scenarios/demo.yaml", "--set", "planner.kind=astr"), "did you mean 'astar'?"),
        (("validate", "scenarios/demo.yaml", "--set", "planner.makespan_weight=50"),
         "planner.makespan_weight: expected 0 unless cost is sum"),
        (("run", "nope.yaml"), "nope.yaml: <file>: expected an existing scenario file"),
        (("run", "--map", str(tmp_path)), f"cameta-des: <command line>: --map (map.file): "
         f"expected an existing file, got {tmp_path} is a folder"),
        (("run", "--map", str(small), "--scen", str(tmp_path / "no.scen")),
         "cameta-des: <command line>: --scen (tasks.scen): expected an existing file, got "),
        (("run", "--bogus"), "cameta-des run: No such option: --bogus (Possible options: "
         "--out, --robots); see cameta-des run -h\n"),  # (one line: click's usage took four)
        (("sweep", "x.yaml", "--grid"), "cameta-des sweep: Option '--grid' requires an "
         "argument; see cameta-des sweep -h\n"),
        (("run",), "give a scenario file or --map FILE"),
        (("run", "scenarios/demo.yaml", "--map", str(small)),
         "give a scenario file or --map FILE, not both"),
        (("run", "--map", str(cell), "--robots", "1"), "cannot place 1 robots: no free cell "
         "of this floor lets a robot move"),
        (("validate", "scenarios/demo.yaml", "--set", "seed="),
         "seed: expected an integer, got nothing (null)"),
        (("eval", "--data", str(tmp_path), "--map", str(small)),
         "--data and --map do not go together"),
        (("run", "scenarios/demo.yaml", "--robots", "100000"),
         "scenarios/demo.yaml: cannot place 100000 robots"),
        (("validate", "scenarios/demo.yaml", "--set", "fleet.robots=100000"),
         "scenarios/demo.yaml: cannot place 100000 robots"),  # what run refuses, validate too
        # a MovingAI file where a scenario goes
        (("run", str(MAP_DIR / "warehouse-10-20-10-2-1.map")),
         "a MovingAI map: give it as --map FILE"),
        (("map", str(MAP_DIR / "warehouse-10-20-10-2-1-random-1.scen")),
         "a MovingAI scenario: give it as --scen FILE"),
        # output paths that cannot be written: a file stands where a folder must be made
        (("run", "scenarios/demo.yaml", "--headless", "--no-log", "--summary",
          str(bad / "s.json")), f"--summary {bad / 's.json'}: {bad} is a file, not a folder"),
        (("map", "scenarios/demo.yaml", "--png", str(bad / "x.png")),
         f"{bad} is a file, not a folder"),
        # limits and bounds, checked before the work
        (("run", "scenarios/demo.yaml", "--seed", str(2**64), "--out", str(tmp_path / "l.mcap")),
         "<command line>: --seed (seed): expected <= 4294967295"),
        # a flag's or --set's value: said of the command line, not of the file
        (("run", "scenarios/demo.yaml", "--robots=-1"),
         "cameta-des: <command line>: --robots (fleet.robots): expected >= 1, got -1"),
        (("map", "scenarios/demo.yaml", "--set", "tiles.size=0"),
         "cameta-des: <command line>: --set tiles.size: expected >= 1, got 0"),
        # keys that run into the file's: said of the --set too
        (("validate", "scenarios/demo.yaml", "--set", "=5"),
         "cameta-des: <command line>: --set =5: expected a path of keys"),
        (("validate", "scenarios/demo.yaml", "--set", "map.width.x=1"),
         "cameta-des: <command line>: --set map.width: expected a mapping to set a key in"),
        (("validate", "scenarios/demo.yaml", "--set", "MAP.WIDTH=40"),
         "cameta-des: <command line>: --set MAP: expected one of the keys"),
        (("run", "scenarios/demo.yaml", "--set", "fleet.speed_cells_s=1e6"),
         "fleet.speed_cells_s: expected <= 1000"),
        (("run", "scenarios/demo.yaml", "--set", "fleet.speed_cells_s=1e-5"),
         "run.watchdog_s: expected at least 5 moves' time"),
        (("dataset", "--out", str(tmp_path / "d"), "--maps", "2", "--noise", "5"),
         "--noise: expected a probability from 0 to 1, got 5.0"),
        (("dataset", "--out", str(tmp_path / "d"), "--noise", "nan"), "got nan"),
        (("dataset", "--out", str(tmp_path / "d"), "--maps", "100000000"), "'--maps'"),
        (("train", "--data", str(tmp_path), "--out", str(tmp_path / "m.pt"), "--hidden",
          "100000"), "'--hidden'"),
        (("bench", "log", "--repeat", "0"), "'--repeat'"),
        (("bench", "sim", "--size", "100000"), "'--size'"),
        (("eval", "--max-size", "100000"), "'--max-size'"),
        (("bench", "dashboard", "--speed", "-1"), "--speed: expected a number above 0"),
        (("bench", "dashboard", "--seconds", "nan"), "--seconds: expected a number above 0"),
        (("eval", "--map", str(tmp_path), "--robots", "10"),
         f"{tmp_path}: expected a file, found a folder"),
        (("eval", "--map", "/dev/zero", "--robots", "10"),
         "/dev/zero: expected a file, found a device, FIFO or socket"),
        (("eval", "--map", str(small), "--robots", "50"),
         f"--map {small}: cannot place 50 robots: each starts on a free cell of its own and "
         "this floor has 36"),
    ]:
        p = cli(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert text in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_a_training_without_its_dataset_says_so_before_any_progress(tmp_path: Path) -> None:
    p = cli("train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "m.pt"))
    assert (p.returncode, p.stderr) == (2, f"cameta-des: {tmp_path / 'none'}: no manifest.json "
                                           "(make one with `cameta-des dataset`)\n")
    p = cli("train", "--data", str(tmp_path / "none"), "--out", str(tmp_path))  # (a folder)
    assert (p.returncode, p.stderr) == (2, f"cameta-des: --out {tmp_path}: expected a file to "
                                           "write, found a folder\n")
    with open("/dev/full", "w") as full:  # (its message cannot be written: still exit 2)
        code = subprocess.run([*EXE, "run", "nowhere.yaml"], stderr=full, timeout=120,
                              cwd=ROOT).returncode
    assert code == 2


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


def test_stations_off_the_map_name_the_scenario_file(tmp_path: Path) -> None:
    scn = tmp_path / "ll.yaml"
    scn.write_text("name: ll\nmap: {generator: warehouse, width: 64, height: 40}\n"
                   "tasks: {kind: lifelong, duration_s: 60, stations: [[1, 1], [500, 3]]}\n")
    for command in ("run", "validate"):
        p = cli(command, str(scn), *(["--headless", "--out", str(tmp_path / "x.mcap")]
                                     if command == "run" else []))
        assert p.returncode == 2, p.stderr
        assert f"{scn}: tasks.stations[1] [500, 3] is outside the 64x40 map" in p.stderr
    assert not (tmp_path / "x.mcap").exists()
    for stations, says in (("[[true, 1], [2, 2]]", "tasks.stations"),  # (was read as [1, 1])
                           ("[[1, 1], [1, 1]]", f"{scn}: tasks.stations: a lifelong run needs "
                                                "at least two distinct stations")):
        scn.write_text("name: ll\nmap: {generator: warehouse, width: 64, height: 40}\n"
                       f"tasks: {{kind: lifelong, duration_s: 60, stations: {stations}}}\n")
        p = cli("validate", str(scn))
        assert p.returncode == 2 and says in p.stderr, p.stderr
    p = cli("replay", str(tmp_path / "none.mcap"), "--start", "nan")
    assert p.returncode == 2 and "--start: expected a simulated time in seconds >= 0, got " \
        "nan" in p.stderr, p.stderr


def test_validate_checks_every_run_of_a_sweep_spec(tmp_path: Path) -> None:
    import yaml

    spec = tmp_path / "s.yaml"
    spec.write_text(f"base: {ROOT / 'scenarios/demo.yaml'}\nseeds: 2\n"
                    "grid: {planner.kind: [astar, congestion]}\n")
    p = cli("validate", str(spec))
    assert p.returncode == 0, p.stderr
    outline = yaml.safe_load(p.stdout)
    assert outline["runs"] == 4 and outline["grid"] == {"planner.kind": ["astar", "congestion"]}
    assert outline["seeds"] == [7, 8]  # from the base scenario's seed
    spec.write_text(f"base: {ROOT / 'scenarios/demo.yaml'}\n"
                    "grid: {noise.forced_wait_prob: [0, -1]}\n")
    p = cli("validate", str(spec))
    assert p.returncode == 2 and "grid.noise.forced_wait_prob[1]" in p.stderr, p.stderr


def test_cameta_off_its_training_tiles_is_warned_about() -> None:
    """The ETA model's inputs are counted for the tiles it was trained on: the model of
    tiles of 4 named at cell level, the user is told; the package's own choice (the model of
    the run's tile size), not."""
    cell = cli("validate", "scenarios/movingai-warehouse-cell.yaml", "--set",
               "planner.kind=cameta", "--set", "planner.checkpoint=cameta_des/models/dms.pt")
    assert cell.returncode == 0, cell.stderr
    assert "warning: planner cameta" in cell.stderr and "tiles.size 1" in cell.stderr
    for args in (("scenarios/warehouse-500.yaml", "--set", "planner.kind=cameta"),
                 ("scenarios/movingai-warehouse-cell.yaml", "--set", "planner.kind=cameta"),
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


def test_bench_flags_are_checked_and_named_not_the_benchs_scenario_keys() -> None:
    for args, message in (
            (["sim", "--robots", "0"], "Invalid value for '--robots'"),
            (["sim", "--size", "8"], "Invalid value for '--size'"),
            (["log", "--seed", "-1"], "Invalid value for '--seed'"),
            (["sim", "--robots", "1000", "--size", "20", "--no-dense"],
             "--robots 1000: cannot place 1000 robots: each starts on a free cell of its own "
             "and this floor has 270 (where a robot can move); lower --robots or raise --size"),
    ):
        p = cli("bench", *args)
        assert p.returncode == 2 and message in p.stderr, p.stderr
        assert "fleet.robots" not in p.stderr and "<scenario>" not in p.stderr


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
    bad = cli("bench", "planner", "--scenario", "scenarios/lifelong.yaml", "--planner",
              "astar", "--repeat", "1")
    assert bad.returncode == 2 and "expected a one-shot scenario" in bad.stderr, bad.stderr


def test_bench_planner_reports_a_mapf_plan_against_its_lower_bound() -> None:
    p = cli("bench", "planner", "--scenario", "scenarios/movingai-warehouse-cell.yaml",
            "--planner", "lacam", "--repeat", "1", "--json")
    assert p.returncode == 0, p.stderr
    f = json.loads(p.stdout)
    assert f["plan_reaches_every_goal_400"] is True
    assert f["lower_bound_s_400"] <= f["plan_sum_of_costs_s_400"]
    over = 100 * (f["plan_sum_of_costs_s_400"] / f["lower_bound_s_400"] - 1)
    assert abs(f["over_lower_bound_pct_400"] - over) <= 0.06
    assert f["over_lower_bound_pct_400"] <= 15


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


def test_lifelong_progress_counts_tasks_done_of_those_released() -> None:
    from cameta_des.cli.runs import _progress_sink

    from cameta_des import records as R

    sink = _progress_sink()
    sink.emit(R.RunStart(0.0, "life", 0, "astar", 40, 4, 1, 1, 4, "lifelong", "-", 600.0))
    for i in range(3):
        sink.emit(R.TaskCreated(float(i), i, (0, 0), (3, 0), 100.0))
    for i in range(2):
        sink.emit(R.Arrive(10.0 + i, 0, i, "pickup", (0, 0), 100.0, False))
        sink.emit(R.Arrive(20.0 + i, 0, i, "drop", (3, 0), 100.0, False))
    sink.stop()
    task = sink.bar.tasks[0]
    assert (task.completed, task.total) == (2, 3)  # not 2 of the 40 robots
    assert str(sink.bar.columns[2].render(task)) == "2/3 tasks done"


COMMANDS = ["run", "replay", "dataset", "train", "eval", "validate", "sweep", "report", "map",
            "inspect", "bench", "bench sim", "bench log", "bench dashboard", "bench eta",
            "bench planner"]


def test_version_and_help_by_the_usual_conventions() -> None:
    import cameta_des

    p = cli("--version")
    assert p.returncode == 0 and p.stdout == f"cameta-des {cameta_des.__version__}\n"
    from cameta_des.cli.main import app
    from typer.testing import CliRunner

    def help_of(*args: str) -> str:
        r = CliRunner().invoke(app, list(args), env={"COLUMNS": "200"}, terminal_width=200)
        assert r.exit_code == 0 and "Usage:" in r.output, (args, r.output)
        return r.output

    for command in ["", *COMMANDS]:
        for flag in ("-h", "--help"):
            text = help_of(*command.split(), flag)
            # placeholders in words, not Python types
            for python_type in ("<bool>", "<list[", "<int>", "<float>", "<str>"):
                assert python_type not in text, (command, python_type)
    p = cli("run", "-h")  # and in a process of its own
    assert p.returncode == 0 and "--until" in p.stdout
    run = help_of("run", "-h")
    assert "<astar|cameta|congestion|oracle|pibt|cbs|lacam>" in run
    assert "--no-headless" not in run and "KEY.PATH=VALUE" in run and "--until" in run
    assert "missing folders are made" in run  # --summary and --out make their folders


def test_until_stops_the_run_at_that_time() -> None:
    p = cli("run", "scenarios/demo.yaml", "--until", "5", "--headless", "--json", "--no-log")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["end_reason"] == "until" and s["end_s"] <= 5.0 and s["arrived"] < 60


def test_summary_folders_are_made(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b" / "s.json"
    p = cli("run", "scenarios/demo.yaml", "--until", "2", "--headless", "--no-log",
            "--summary", str(out))
    assert p.returncode == 0, p.stderr
    assert json.loads(out.read_text())["end_reason"] == "until"


def _log(tmp_path: Path) -> Path:
    log = tmp_path / "demo.mcap"
    p = cli("run", "scenarios/demo.yaml", "--headless", "--json", "--out", str(log))
    assert p.returncode == 0, p.stderr
    return log


def test_inspect_records_dumps_the_records_as_json_lines(tmp_path: Path) -> None:
    log = _log(tmp_path)
    info = json.loads(cli("inspect", str(log), "--json").stdout)
    p = cli("inspect", str(log), "--jsonl")
    assert p.returncode == 0, p.stderr
    rows = [json.loads(line) for line in p.stdout.splitlines()]
    assert len(rows) == info["records"]  # every record of every batch
    assert rows[0]["kind"] == "run_start" and rows[-1]["kind"] == "run_end"
    assert [r["t"] for r in rows] == sorted(r["t"] for r in rows)  # stream order
    summary = json.loads(log.with_suffix(".json").read_text())
    arrivals = cli("inspect", str(log), "--records", "--kind", "arrive", "--jsonl").stdout
    arrive = [json.loads(line) for line in arrivals.splitlines()]
    assert {r["kind"] for r in arrive} == {"arrive"} and len(arrive) == summary["arrived"]
    assert arrive[0]["cell"] == list(arrive[0]["cell"]) and "late" in arrive[0]
    text = cli("inspect", str(log), "--records", "--kind", "deadlock", "--kind", "run_end")
    lines = text.stdout.splitlines()
    assert lines and all(" deadlock " in x or " run_end " in x for x in lines)
    assert lines[-1].split()[1] == "run_end" and "reason=done" in lines[-1]
    bad = cli("inspect", str(log), "--records", "--kind", "arive")
    assert bad.returncode == 2 and "did you mean 'arrive'?" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_replay_start_past_the_end_is_a_clear_error(tmp_path: Path) -> None:
    log = _log(tmp_path)
    p = cli("replay", str(log), "--start", "100000")
    assert p.returncode == 2 and "--start 100000: the log ends at t=" in p.stderr
    p = cli("replay", str(log), "--start", "-1")
    assert p.returncode == 2 and "Traceback" not in p.stderr


def _patched_run(patch: str, args: list[str]) -> subprocess.CompletedProcess[str]:
    """``cameta-des run --headless ARGS`` in a Python whose library ``patch`` (source, with
    errno imported) has changed first: a full disk made to order."""
    script = (f"import errno, sys\n{patch}from cameta_des.cli.main import main\n"
              f"sys.argv = ['cameta-des', 'run', '--headless', *{args!r}]\nmain()\n")
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)


def test_bad_flags_and_unwritable_outputs_exit_2(tmp_path: Path) -> None:
    for speed in ("0", "-5", "nan", "inf"):  # checked before the log is read
        p = cli("replay", str(tmp_path / "none.mcap"), "--speed", speed)
        assert p.returncode == 2 and "--speed: expected a number of simulated seconds per " \
            "second > 0" in p.stderr, p.stderr
    bad = tmp_path / "bad.pt"
    bad.write_text("not a model")
    p = cli("validate", "scenarios/demo.yaml", "--set", "planner.kind=cameta", "--set",
            f"planner.checkpoint={bad}")  # validate reads the checkpoint as run would
    assert p.returncode == 2 and "bad.pt: not a cameta-des checkpoint" in p.stderr, p.stderr
    # a full disk: the summary's write fails with ENOSPC (with or without the file's name):
    # named with its flag, nothing half written left
    for error in ("OSError(errno.ENOSPC, 'No space left on device', str(self))",
                  "OSError(errno.ENOSPC, 'No space left on device')"):
        p = _patched_run("import pathlib\nreal = pathlib.Path.write_text\n"
                         "def full(self, *a, **k):\n"
                         f"    if self.name.startswith('.s.json'):\n        raise {error}\n"
                         "    return real(self, *a, **k)\n"
                         "pathlib.Path.write_text = full\n",
                         ["scenarios/demo.yaml", "--no-log", "--summary",
                          str(tmp_path / "s.json")])
        assert p.returncode == 2, p.stderr
        assert f"--summary {tmp_path / 's.json'}: cannot write it (No space left on " \
            "device)" in p.stderr and "internal error" not in p.stderr, p.stderr
        assert not [f for f in os.listdir(tmp_path) if f.startswith(".s.json") or
                    f == "s.json"]
    # the log's disk fills during the run: named with --out; what was written stays
    p = _patched_run("import io\nimport cameta_des.mcaplog as m\nreal = m.open_locked\n"
                     "class Full(io.BufferedWriter):\n    written = 0\n"
                     "    def write(self, b):\n        Full.written += len(b)\n"
                     "        if Full.written > 20000:\n"
                     "            raise OSError(errno.ENOSPC, 'No space left on device')\n"
                     "        return super().write(b)\n"
                     "def full(path, flag):\n    f = real(path, flag)\n    Full.keep = f\n"
                     "    return Full(f.raw)\n"
                     "m.open_locked = full\n",
                     ["scenarios/lifelong.yaml", "--out", str(tmp_path / "l.mcap")])
    assert p.returncode == 2, p.stderr
    assert f"--out {tmp_path / 'l.mcap'}: cannot write it (No space left on device)" \
        in p.stderr, p.stderr
    assert (tmp_path / "l.mcap").stat().st_size > 0 and not (tmp_path / "l.json").exists()


def test_the_clis_bounds_are_the_librarys() -> None:
    """The CLI states a few limits itself (it imports the library late): the same numbers."""
    from cameta_des.cli import common

    from cameta_des.gridmap import MAX_SIDE
    from cameta_des.scenario import MAX_SEED

    assert common.MAX_SEED == MAX_SEED and common.MAX_MAP_SIDE == MAX_SIDE


def test_a_link_loop_given_as_an_input_is_named_not_a_crash(tmp_path: Path) -> None:
    """A symbolic link loop at any input path: exit 2 saying so (it raised RuntimeError)."""
    loop = tmp_path / "l1.map"
    os.symlink(tmp_path / "l2.map", loop)
    os.symlink(loop, tmp_path / "l2.map")
    scn = tmp_path / "s.yaml"
    scn.write_text(f"name: s\nmap: {{file: {loop}}}\n")
    real_map = str(ROOT / "scenarios/maps/warehouse-10-20-10-2-1.map")
    for args in (["run", "--map", str(loop), "--headless"], ["validate", str(scn)],
                 ["run", "--map", real_map, "--set", f"tasks.scen={loop}", "--headless"],
                 ["run", str(scn), "--set", f"planner.checkpoint={loop}", "--headless"],
                 ["inspect", str(loop)], ["eval", "--checkpoint", str(loop)],
                 ["dataset", "--out", str(tmp_path / "ds"), "--map", str(loop)],
                 ["validate", str(loop)]):
        p = cli(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert "a symbolic link that leads nowhere" in p.stderr and "Traceback" not in p.stderr


def test_a_name_an_ascii_terminal_cannot_show_is_escaped(tmp_path: Path) -> None:
    scn = tmp_path / "e.yaml"
    scn.write_text('name: "\\U0001F916 robo"\nmap: {generator: warehouse, width: 30, '
                   'height: 20}\nfleet: {robots: 5}\n', encoding="utf-8")
    env = dict(os.environ, PYTHONIOENCODING="ascii")
    p = subprocess.run([*EXE, "run", str(scn), "--headless", "--no-log"], capture_output=True,
                       text=True, cwd=ROOT, timeout=300, env=env, encoding="ascii",
                       errors="replace")
    assert p.returncode == 0, p.stderr
    assert "\\U0001f916 robo" in p.stdout


def test_errors_and_clashes_of_the_command_line_name_the_flag(tmp_path: Path) -> None:
    """What a flag or --set caused is said of it, not of the scenario file; two that set one
    key are refused (one won without a word)."""
    scen = ["--map", str(ROOT / "scenarios/maps/warehouse-10-20-10-2-1.map"), "--scen",
            str(ROOT / "scenarios/maps/warehouse-10-20-10-2-1-random-1.scen")]
    for args, message in (
            (["validate", "scenarios/demo.yaml", "--set", "map.width=7"],
             "<command line>: --set map.width: expected >= 8, got 7"),
            (["run", *scen, "--agents", "0", "--headless"],
             "--agents (tasks.agents): expected >= 1, got 0"),
            (["run", "scenarios/demo.yaml", "--robots", "5", "--set", "fleet.robots=7"],
             "--robots and --set fleet.robots both set fleet.robots: give one of them"),
            (["run", *scen, "--agents", "3", "--robots", "2"],
             "--agents and --robots both pick how many robots of --scen run: give one")):
        p = cli(*args)
        assert p.returncode == 2 and message in p.stderr, (args, p.stderr)


def test_small_things_once_accepted_without_a_word(tmp_path: Path) -> None:
    """COLUMNS=0 printed nothing; map --out wrote a map's text under any name; run --out
    replaced any file; inspect --records --json ignored --json."""
    env = dict(os.environ, COLUMNS="0")
    p = subprocess.run([*EXE, "run", "scenarios/demo.yaml", "--headless", "--no-log"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)
    assert p.returncode == 0 and "makespan_s" in p.stdout
    for narrow in ("1", "20"):  # (a letter a line: drawn at 60 columns, wrapped if need be)
        p = subprocess.run([*EXE, "--help"], capture_output=True, text=True, cwd=ROOT,
                           timeout=300, env=dict(os.environ, COLUMNS=narrow))
        assert p.returncode == 0 and "Usage: cameta-des" in p.stdout
        assert "Run a scenario" in p.stdout and max(map(len, p.stdout.splitlines())) == 60
    p = cli("map", "scenarios/demo.yaml", "--out", str(tmp_path / "floor.png"))
    assert p.returncode == 2 and "expected a file name ending in .map, got .png" in p.stderr
    notes = tmp_path / "notes.mcap"
    notes.write_text("mine")
    p = cli("run", "scenarios/demo.yaml", "--headless", "--out", str(notes))
    assert p.returncode == 2 and "an existing file that is not a run log" in p.stderr
    assert notes.read_text() == "mine"
    log = tmp_path / "run.mcap"
    assert cli("run", "scenarios/demo.yaml", "--headless", "--out", str(log)).returncode == 0
    assert cli("run", "scenarios/demo.yaml", "--headless", "--out", str(log)).returncode == 0
    p = cli("inspect", str(log), "--records", "--json", "--kind", "arrive")
    assert p.returncode == 0 and json.loads(p.stdout.splitlines()[0])["kind"] == "arrive"
    for out, message in (("-", "--out -: expected a file name (this output is a file"),
                         ("a\nb.mcap", r"--out 'a\nb.mcap': expected a file name without "
                                       r"control characters, found '\n'"),
                         (str(tmp_path / "x.txt"), "expected a log's name ending in .mcap"),
                         (str(tmp_path / "run1"), "ending in /), got none")):
        p = cli("run", str(ROOT / "scenarios" / "demo.yaml"), "--headless", "--out", out,
                cwd=tmp_path)
        assert p.returncode == 2 and message in p.stderr, p.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.mcap", "run.json", "run.mcap"]
