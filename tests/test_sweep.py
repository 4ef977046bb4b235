"""Sweeps: grid expansion and override paths, failures kept, resume after an interruption,
local and Ray executors giving the same table, and the report on a stored fixture table."""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import ROOT

from cameta_des.errors import ScenarioError, UserError
from cameta_des.runner import simulate
from cameta_des.scenario import Scenario, load_scenario
from cameta_des.summary import FIGURES, figure
from cameta_des.sweep import load_sweep, read_table, run_sweep, sweep_of_scenario
from cameta_des.sweep.report import build_report
from cameta_des.sweep.results import WALL_COLUMNS

EXE = [sys.executable, "-m", "cameta_des.cli.main"]
FIXTURE = ROOT / "tests" / "golden" / "sweep"

BASE = """\
name: tiny
seed: 3
map: {generator: warehouse, width: 32, height: 24, bottlenecks: 1, stations: 4}
tiles: {size: 4, capacity: {cells_per_robot: 1}}
fleet: {robots: 20}
tasks: {kind: one_shot, deadline_s: 60}
"""


def _base(folder: Path) -> Path:
    path = folder / "base.yaml"
    path.write_text(BASE)
    return path


def _spec(folder: Path, body: str) -> Path:
    _base(folder)
    path = folder / "sweep.yaml"
    path.write_text("base: base.yaml\n" + body)
    return path


def _table(folder: Path) -> list[dict[str, str]]:
    """The results table without its wall-clock columns."""
    _, rows = read_table(folder / "results.csv")
    return [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows]


def test_grid_expands_key_paths_named_sets_seeds_and_repeats(tmp_path: Path) -> None:
    spec = _spec(tmp_path, """\
set: {tasks.deadline_s: 90}
grid:
  planner:
    astar: {planner.kind: astar}
    cell: {planner.kind: pibt, tiles.size: 1, tiles.capacity: 1}
  noise.forced_wait_prob: [0, 1e-3, 1.0e-2]
seeds: [5, 9]
repeats: 2
""")
    sweep = load_sweep(spec)
    assert sweep.axes == ("planner", "noise.forced_wait_prob")
    assert len(sweep.runs) == 2 * 3 * 2 * 2
    assert len({r.run_id for r in sweep.runs}) == len(sweep.runs)
    for run in sweep.runs:
        scn = Scenario.model_validate(run.scenario)
        values = dict(run.values)
        assert scn.seed == run.seed and run.seed in (5, 9)
        assert scn.tasks.deadline_s == 90  # `set` reaches every run
        assert scn.noise.forced_wait_prob == float(values["noise.forced_wait_prob"])
        if values["planner"] == "cell":
            assert (scn.planner.kind, scn.tiles.size, scn.tiles.capacity) == ("pibt", 1, 1)
        else:
            assert (scn.planner.kind, scn.tiles.size) == ("astar", 4)
    assert [v for _, v in sweep.runs[0].values] == ["astar", "0"]
    assert {dict(r.values)["noise.forced_wait_prob"] for r in sweep.runs} == {
        "0", "0.001", "0.01"}  # 1e-3 (a string to YAML 1.1) is the number
    # ids are stable, and another value is another run
    again = load_sweep(spec)
    assert [r.run_id for r in again.runs] == [r.run_id for r in sweep.runs]
    more = load_sweep(spec, grid=["noise.forced_wait_prob=0,0.5"])
    assert len(more.runs) == 2 * 2 * 2 * 2
    assert {r.run_id for r in more.runs} & {r.run_id for r in sweep.runs}  # 0 is shared
    # the command-line form: a scenario, --grid, --seeds
    cli = sweep_of_scenario(tmp_path / "base.yaml", ["fleet.robots=10,20"], seeds=3)
    assert [(dict(r.values)["fleet.robots"], r.seed) for r in cli.runs] == [
        ("10", 3), ("10", 4), ("10", 5), ("20", 3), ("20", 4), ("20", 5)]


@pytest.mark.parametrize(("body", "where", "says"), [
    ("grid: {noise.forced_wai_prob: [0]}\n", "grid.noise.forced_wai_prob[0]",
     "did you mean 'forced_wait_prob'"),
    ("grid: {noise.forced_wait_prob: [0, 2]}\n", "grid.noise.forced_wait_prob[1]", "<= 1"),
    ("grid: {planner: {p: {planner.kind: pibt}}}\n", "the run planner=p, seed=3",
     "tiles.size"),
    ("set: {fleet.robots: many}\n", "set.fleet.robots", "an integer"),
    ("seed: 3\n", "seed", "did you mean 'seeds'"),
    ("metrics: [makespan]\n", "metrics[0]", "did you mean 'makespan_s'"),
    ("seeds: 0\n", "seeds", ">= 1"),
    ("name: ''\n", "name", "a non-empty string"),
    ("grid: {fleet.robots: [10, 10]}\n", "grid.fleet.robots", "distinct values"),
    ("grid: {noise.forced_wait_prob: 0.1}\n", "grid.noise.forced_wait_prob",
     "expected a list of values, or a mapping of named override sets, got 0.1"),
    # the seed is the sweep's own (seeds:): an axis or override of it was ignored
    ("set: [1, 2]\n", "set", "a mapping of scenario keys to values, got [1, 2]"),
    ("grid: {seed: [1, 2]}\n", "grid.seed", "does not set the seed"),
    ("grid: {s: {a: {seed: 5}}}\n", "grid.s", "does not set the seed"),
    ("set: {seed: 5}\n", "set.seed", "no seed here"),
    # two axes on one key: the table recorded one value, the run used the other
    ("grid: {fleet.robots: [3], cells: {a: {fleet.robots: 4}}}\n", "grid.cells",
     "(fleet.robots: grid.fleet.robots sets fleet.robots)"),
    # one value written twice (n = 2 of one run), a key the grid sets, a column twice
    ("grid: {fleet.robots: [10, 10.0]}\n", "grid",
     "got fleet.robots=10, seed=3 and fleet.robots=10, seed=3 resolve to the same scenario"),
    ("grid: {fleet.robots: [3]}\nset: {fleet.robots: 5}\n", "set.fleet.robots",
     "a key no grid axis sets (grid.fleet.robots sets fleet.robots in every run)"),
    ("grid: {cells: {a: {fleet.robots: 4}, b: {fleet.robots: 6}}}\nset: {fleet.robots: 5}\n",
     "set.fleet.robots", "a key no grid axis sets (grid.cells sets fleet.robots in every run)"),
    ("metrics: [makespan_s, makespan_s]\n", "metrics[1]", "each figure once"),
])
def test_bad_specs_name_the_file_and_the_key(tmp_path: Path, body: str, where: str,
                                             says: str) -> None:
    spec = _spec(tmp_path, body)
    with pytest.raises(ScenarioError) as err:
        load_sweep(spec)
    message = str(err.value)
    assert message.startswith(f"{spec}: {where}: expected"), message
    assert says in message, message


def test_a_bad_set_from_the_command_line_is_said_of_it_not_of_the_spec(tmp_path: Path) -> None:
    spec = _spec(tmp_path, "grid: {noise.forced_wait_prob: [0]}\n")
    for item, says in (("seed=x", "<command line>: --set seed: expected no seed here"),
                       ("=5", "<command line>: --set =5: expected an override KEY.PATH"),
                       ("noise.forced_wait_prob=0.5", "<command line>: --set "
                        "noise.forced_wait_prob: expected a key no grid axis sets")):
        with pytest.raises(ScenarioError, match=re.escape(says)):
            load_sweep(spec, sets=[item])
    with pytest.raises(ScenarioError) as err:
        load_sweep(spec, sets=["fleet.robots=-1"])
    assert str(err.value).startswith("<command line>: --set fleet.robots: expected >= 1"), err
    (tmp_path / "sweep.yaml").write_text("base: base.yaml\nset: {fleet.robots: -2}\n")
    with pytest.raises(ScenarioError, match=r"sweep.yaml: set\.fleet\.robots: expected >= 1"):
        load_sweep(tmp_path / "sweep.yaml")


def test_a_base_that_is_no_path_says_a_file_path(tmp_path: Path) -> None:
    spec = tmp_path / "sweep.yaml"
    spec.write_text("base: [1]\ngrid: {fleet.robots: [3]}\n")
    with pytest.raises(ScenarioError, match=r"sweep.yaml: base: expected a file path, got \[1\]$"):
        load_sweep(spec)


def test_bad_spec_exits_2_without_traceback(tmp_path: Path) -> None:
    spec = _spec(tmp_path, "grid: {noise.forced_wai_prob: [0]}\n")
    p = subprocess.run([*EXE, "sweep", str(spec), "--out", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and "grid.noise.forced_wai_prob[0]" in p.stderr


def test_validate_prepares_every_run_and_names_the_one_that_would_fail(tmp_path: Path) -> None:
    spec = _spec(tmp_path, "grid: {fleet.robots: [3, 100000]}\nseeds: 2\n")
    p = subprocess.run([*EXE, "validate", str(spec)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"{spec}: the run fleet.robots=100000, seed " in p.stderr
    assert "cannot place 100000 robots" in p.stderr and not p.stdout
    spec = _spec(tmp_path, "grid: {fleet.robots: [3, 4]}\nseeds: 2\n")
    p = subprocess.run([*EXE, "validate", str(spec)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0 and "runs: 4" in p.stdout, p.stderr


def test_a_sweep_with_failed_runs_exits_2_and_says_where_their_errors_are(
        tmp_path: Path) -> None:
    """Every row an error (no floor holds the fleets) exited 0: a script took the table of
    errors for results."""
    out = tmp_path / "r"
    p = subprocess.run([*EXE, "sweep", str(_base(tmp_path)), "--grid",
                        "fleet.robots=100000,99999", "--out", str(out), "--no-report"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert f"2 of the 2 runs made now failed; their errors are in {out / 'results.csv'}" \
        in p.stderr
    assert {r["status"] for r in _table(out)} == {"error"}


def test_summary_figures_are_what_a_summary_holds(tmp_path: Path) -> None:
    result = simulate(load_scenario(_base(tmp_path)))
    lifelong_only = {"tasks_created", "tasks_done", "throughput_per_h", "on_time_rate"}
    for name in FIGURES:
        value = figure(result.summary, name)
        assert (value is None) == (name in lifelong_only), name
    assert figure(result.summary, "makespan_s") == result.summary["makespan_s"]
    assert figure(result.summary, "dispatch_ms.n") == result.summary["robots_total"]


def test_a_failed_run_is_a_row_and_the_sweep_goes_on(tmp_path: Path) -> None:
    spec = _spec(tmp_path, """\
grid:
  planner:
    astar: {planner.kind: astar}
    cbs: {planner.kind: cbs, tiles.size: 1, tiles.capacity: 1, planner.time_limit_s: 1.0e-6}
seeds: 2
""")
    out = tmp_path / "r"
    outcome = run_sweep(load_sweep(spec), out, jobs=2)
    assert (outcome.total, outcome.ran, outcome.failed) == (4, 4, 2)
    rows = _table(out)
    assert [r["status"] for r in rows] == ["ok", "ok", "error", "error"]
    assert all("planner.time_limit_s" in r["error"] and r["makespan_s"] == ""
               for r in rows[2:])
    assert all(float(r["makespan_s"]) > 0 for r in rows[:2])
    # failed runs are finished runs, unless asked to retry them
    assert run_sweep(load_sweep(spec), out).ran == 0
    assert run_sweep(load_sweep(spec), out, retry_failed=True).ran == 2


def test_a_run_with_more_robots_than_fit_names_its_grid_values(tmp_path: Path) -> None:
    spec = _spec(tmp_path, "grid: {fleet.robots: [5, 100000]}\n")
    out = tmp_path / "r"
    outcome = run_sweep(load_sweep(spec), out, jobs=1)
    assert (outcome.ran, outcome.failed) == (2, 1)
    (failed,) = [r for r in _table(out) if r["status"] == "error"]
    assert failed["error"].startswith("fleet.robots=100000, seed 3: cannot place 100000 robots")


def test_a_sweep_over_a_map_file_runs_what_the_scenario_runs(tmp_path: Path) -> None:
    # a map file's scenario holds none of the generator's keys: its runs must not get them
    rows = ["." * 12] * 10
    rows[4] = "." * 5 + "@@" + "." * 5
    (tmp_path / "floor.map").write_text("type octile\nheight 10\nwidth 12\nmap\n"
                                         + "\n".join(rows) + "\n")
    base = tmp_path / "base.yaml"
    base.write_text("seed: 5\nmap: {file: floor.map}\nfleet: {robots: 12}\n"
                    "tasks: {kind: one_shot}\n")
    out = tmp_path / "r"
    outcome = run_sweep(sweep_of_scenario(base, ["noise.forced_wait_prob=0,0.05"], 2), out,
                        jobs=1)
    assert (outcome.total, outcome.failed) == (4, 0)
    for row in _table(out):
        scn = load_scenario(base, [f"seed={row['seed']}",
                                   f"noise.forced_wait_prob={row['noise.forced_wait_prob']}"])
        summary = simulate(scn).summary
        assert float(row["makespan_s"]) == summary["makespan_s"]
        assert int(row["arrived"]) == summary["robots_total"] == 12


def test_kept_logs_hold_each_run(tmp_path: Path) -> None:
    from cameta_des import records as R
    from cameta_des.logreader import LogReader

    spec = _spec(tmp_path, "grid: {noise.forced_wait_prob: [0, 0.01]}\nkeep_logs: true\n")
    out = tmp_path / "r"
    run_sweep(load_sweep(spec), out, jobs=1)
    for row in _table(out):
        reader = LogReader(out / "logs" / f"{row['run_id']}.mcap")
        summary = reader.summary
        assert summary is not None and summary["makespan_s"] == float(row["makespan_s"])
        arrivals = [r for r in reader.records() if isinstance(r, R.Arrive)]
        assert len(arrivals) == int(row["arrived"]) == 20
        reader.close()


def test_a_sweep_resumed_with_keep_logs_makes_the_logs_its_runs_lack(tmp_path: Path) -> None:
    """Rows made without a log are made again when the sweep goes on keeping logs; the
    table holds each run once."""
    out = tmp_path / "r"
    grid = "grid: {noise.forced_wait_prob: [0, 0.01]}\n"
    first = run_sweep(load_sweep(_spec(tmp_path, grid)), out, jobs=1)
    assert first.ran == 2 and not (out / "logs").exists()
    again = run_sweep(load_sweep(_spec(tmp_path, grid + "keep_logs: true\n")), out, jobs=1)
    rows = _table(out)
    assert (again.skipped, again.ran) == (0, 2) and len(rows) == 2
    assert len({r["run_id"] for r in rows}) == 2
    assert all((out / "logs" / f"{r['run_id']}.mcap").is_file() for r in rows)
    (out / "logs" / f"{rows[0]['run_id']}.mcap").unlink()
    third = run_sweep(load_sweep(_spec(tmp_path, grid + "keep_logs: true\n")), out, jobs=1)
    assert (third.skipped, third.ran) == (1, 1) and len(_table(out)) == 2
    # a run that failed before its log was opened has none: done all the same
    failing = "grid: {fleet.robots: [5, 100000]}\nkeep_logs: true\n"
    out = tmp_path / "f"
    assert run_sweep(load_sweep(_spec(tmp_path, failing)), out, jobs=1).failed == 1
    again = run_sweep(load_sweep(_spec(tmp_path, failing)), out, jobs=1)
    assert (again.skipped, again.ran) == (2, 0)


def test_a_sweep_resumes_only_on_a_table_as_it_wrote_it(tmp_path: Path) -> None:
    """A figure edited into words, or a row's axis moved, is refused when the sweep goes on
    (not only by its report), naming the line."""
    spec = _spec(tmp_path, "grid: {noise.forced_wait_prob: [0, 0.01]}\n")
    out = tmp_path / "r"
    run_sweep(load_sweep(spec), out, jobs=1)
    table = out / "results.csv"
    text = table.read_text()
    header = text.splitlines()[0].split(",")
    row = text.splitlines()[1].split(",")
    for column, value, says in (("makespan_s", "abc", "expected a finite number"),
                                ("noise.forced_wait_prob", "0.5", "expected '0'")):
        edited = list(row)
        edited[header.index(column)] = value
        table.write_text(text.replace(",".join(row), ",".join(edited), 1))
        with pytest.raises(UserError, match=rf"results.csv: line 2: column {column}: {says}"):
            run_sweep(load_sweep(spec), out, jobs=1)


def test_the_sweeps_resource_tracker_outlives_a_hang_up() -> None:
    """A closed terminal hangs up the sweep's whole process group: multiprocessing's resource
    tracker is started deaf to it (it dies else, and the sweep ends in its tracebacks)."""
    from multiprocessing import resource_tracker

    from cameta_des.sweep.execute import _tracker_deaf_to_hangups

    resource_tracker._resource_tracker._stop()  # (one started by an earlier test: afresh)
    _tracker_deaf_to_hangups()
    pid = resource_tracker._resource_tracker._pid
    assert pid is not None
    os.kill(pid, signal.SIGHUP)
    time.sleep(0.5)
    assert os.waitpid(pid, os.WNOHANG) == (0, 0)  # still running


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP])
def test_an_interrupted_sweep_resumes_where_it_stopped(tmp_path: Path, sig: int) -> None:
    """Stopped by Ctrl-C, or the terminal closing (SIGHUP: exit 129, as a run's)."""
    # runs of ~0.2 s each: the interrupt lands while the rest are still to come
    spec = _spec(tmp_path, "set: {map.width: 128, map.height: 96, fleet.robots: 600}\n"
                 "grid: {noise.forced_wait_prob: [0, 0.01]}\nseeds: 4\n")
    reference = tmp_path / "ref"
    run_sweep(load_sweep(spec), reference, jobs=1)
    out = tmp_path / "r"
    cmd = [*EXE, "sweep", str(spec), "--out", str(out), "--jobs", "1", "--no-report"]
    # the child's Ctrl-C as an interactive shell gives it: the tests run in the background of
    # a script (`bash -c '... &'`) have SIGINT ignored, which the child would inherit (and then
    # finish every run)
    # (and SIGHUP as a terminal gives it: `nohup` would have it ignored, as it should be)
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True,
                         preexec_fn=lambda: [signal.signal(s, signal.SIG_DFL)
                                             for s in (signal.SIGINT, signal.SIGHUP)])
    table = out / "results.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (
            not table.exists() or len(table.read_text().splitlines()) < 2):
        time.sleep(0.01)
    # the sweep and its worker held still while the signal is sent: it lands with one run
    # done and at most the one in flight to finish, whatever the machine's speed
    os.killpg(p.pid, signal.SIGSTOP)
    done_before = len(_table(out))
    p.send_signal(sig)
    os.killpg(p.pid, signal.SIGCONT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + sig, err
    assert "the same command goes on from there" in err and "Traceback" not in err, err
    done = len(_table(out))
    assert 1 <= done_before <= done <= done_before + 1 < 8
    outcome = run_sweep(load_sweep(spec), out, jobs=1)
    assert (outcome.skipped, outcome.ran) == (done, 8 - done)
    assert _table(out) == _table(reference)  # deterministic, and in the spec's order


def test_a_sweep_interrupted_in_its_report_says_every_run_is_done(tmp_path: Path) -> None:
    """Stopped in its report, a sweep with nothing left to run says so, and how to write
    the report."""
    spec = _spec(tmp_path, "grid: {noise.forced_wait_prob: [0, 0.01]}\n")
    out = tmp_path / "r"
    run_sweep(load_sweep(spec), out, jobs=1)
    p = subprocess.Popen([*EXE, "sweep", str(spec), "--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert p.stderr is not None
    seen = []
    while not seen or " runs (2 already there, 0 run now" not in seen[-1]:
        seen.append(p.stderr.readline())
        assert seen[-1], seen
    p.send_signal(signal.SIGINT)  # (the report and its plots take a second or more)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert f"interrupted while writing the report; every run is in {out}; `cameta-des " \
        f"report {out}` writes the report" in err and "Traceback" not in err, err


def test_local_and_ray_executors_give_the_same_table(tmp_path: Path) -> None:
    pytest.importorskip("ray")  # a test extra: installed in CI
    spec = _spec(tmp_path, """\
grid:
  planner.kind: [astar, cameta]
  noise.forced_wait_prob: [0, 0.01]
""")
    local, ray = tmp_path / "local", tmp_path / "ray"
    run_sweep(load_sweep(spec), local, jobs=2)
    outcome = run_sweep(load_sweep(spec), ray, executor="ray", jobs=2)
    assert (outcome.ran, outcome.failed) == (4, 0)
    assert _table(local) == _table(ray)
    rows = _table(local)
    assert {r["status"] for r in rows} == {"ok"} and len(rows) == 4


def test_report_on_a_stored_table(tmp_path: Path) -> None:
    folder = tmp_path / "rep"
    folder.mkdir()
    for name in ("manifest.json", "results.csv"):
        (folder / name).write_text((FIXTURE / name).read_text())
    rep = build_report(folder)
    assert (rep.x, rep.lines) == ("noise.forced_wait_prob", "planner")
    cells = {c.values: c for c in rep.cells}
    # astar at noise 0: makespans 10, 12, 14 -> mean 12, std 2, t(0.975, 2) = 4.3027
    a0 = cells[("astar", "0")].stats["makespan_s"]
    assert (a0.n, a0.mean, a0.std) == (3, 12.0, 2.0)
    assert math.isclose(a0.ci95, 4.302653 * 2 / math.sqrt(3), rel_tol=1e-5)
    # the failed run counts as a run, not in the figures
    c1 = cells[("cameta", "0.01")]
    assert (c1.runs, c1.failed, c1.stats["makespan_s"].n) == (3, 1, 2)
    assert c1.stats["makespan_s"].mean == 9.0 and c1.stats["gridlock"].mean == 0.0
    assert "end_reason" not in rep.metrics  # text is not averaged
    assert rep.planned == 12 and rep.done == 11  # one run not there yet
    md = (folder / "report.md").read_text()
    assert "11 of 12 runs" in md and "| astar | 0 | 3 | 0 | 12.0 ± 5.0 |" in md
    assert "1 × cbs: no solution" in md
    for metric in ("makespan_s", "sum_of_costs_s", "deadline_misses"):
        png = folder / f"{metric}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"]({metric}.png)" in md
    with (folder / "cells.csv").open() as f:
        stats = list(csv.DictReader(f))
    assert stats[0]["makespan_s_mean"] == "12.0" and stats[0]["makespan_s_std"] == "2.0"
    with pytest.raises(UserError, match="--x: expected one of the grid axes"):
        build_report(folder, x="seed")


def test_categories_along_x_are_points_not_lines(tmp_path: Path) -> None:
    """Planners along x: nothing lies between two of them, so their means are points with
    error bars, not a line and a band through them; the noise along x is drawn as lines."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    folder = tmp_path / "rep"
    folder.mkdir()
    for name in ("manifest.json", "results.csv"):
        (folder / name).write_text((FIXTURE / name).read_text())
    by_planner = build_report(folder, x="planner", lines="noise.forced_wait_prob", plots=False)
    assert not by_planner.x_is_numeric()
    ax = Figure().subplots()
    by_planner.draw(ax, "makespan_s")
    assert ax.lines and all(line.get_linestyle() == "None" for line in ax.lines)
    assert not any(isinstance(c, PolyCollection) for c in ax.collections)
    by_noise = build_report(folder, plots=False)
    assert by_noise.x_is_numeric()
    ax = Figure().subplots()
    by_noise.draw(ax, "makespan_s")
    assert any(line.get_linestyle() == "-" for line in ax.lines)
    assert any(isinstance(c, PolyCollection) for c in ax.collections)


def test_report_command_prints_tables_and_a_plot(tmp_path: Path) -> None:
    folder = tmp_path / "rep"
    folder.mkdir()
    for name in ("manifest.json", "results.csv"):
        (folder / name).write_text((FIXTURE / name).read_text())
    p = subprocess.run([*EXE, "report", str(folder), "--no-plots"], capture_output=True,
                       text=True, timeout=120, env=dict(os.environ, COLUMNS="140"))
    assert p.returncode == 0, p.stderr
    assert "11 of 12 runs" in p.stdout and "12.0 ± 5.0" in p.stdout
    assert "makespan (s) against noise.forced_wait_prob" in p.stdout
    assert not (folder / "makespan_s.png").exists()


def test_the_shipped_paper_sweep_is_the_papers_setting() -> None:
    sweep = load_sweep(ROOT / "scenarios" / "sweeps" / "paper-noise.yaml")
    scns = [Scenario.model_validate(r.scenario) for r in sweep.runs]
    assert len(sweep.runs) == 6 * 7 * 20
    assert {s.planner.kind for s in scns} == {"astar", "pibt", "lacam", "congestion", "cameta"}
    assert {s.planner.lateness_tolerance_s for s in scns if s.planner.kind == "cameta"} == {
        0.0, 0.5}  # the default and the paper's exact rule, side by side
    assert {s.noise.forced_wait_prob for s in scns} == {0, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2}
    assert {(s.fleet.robots, s.map.seed, s.tasks.seed, s.tasks.deadline_s) for s in scns} == {
        (500, 2026, 2026, 180)}  # one map, the same tasks, one constant time constraint
    assert {s.tiles.size for s in scns if s.planner.kind in ("pibt", "lacam")} == {1}
    assert len({s.seed for s in scns}) == 20


def test_a_grid_of_too_many_runs_is_refused_before_any_is_resolved(tmp_path: Path) -> None:
    values = ",".join(str(i / 1e4) for i in range(1000))
    t0 = time.monotonic()
    with pytest.raises(ScenarioError, match=r"grid: expected at most 100,000 runs .*got "
                                            r"1000 x 200 x 1 = 200,000"):
        sweep_of_scenario(_base(tmp_path), [f"noise.forced_wait_prob={values}"], seeds=200)
    with pytest.raises(ScenarioError, match="got 1000000000 x 1 = 1,000,000,000"):
        sweep_of_scenario(_base(tmp_path), [], seeds=10**9)
    assert time.monotonic() - t0 < 5.0


def test_a_killed_sweep_takes_its_workers_with_it(tmp_path: Path) -> None:
    spec = _spec(tmp_path, "set: {map.width: 128, map.height: 96, fleet.robots: 600}\n"
                 "seeds: 200\n")
    p = subprocess.Popen([*EXE, "sweep", str(spec), "--out", str(tmp_path / "r"), "--jobs",
                          "2", "--no-report"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)

    def workers() -> list[int]:
        out = []
        for proc in Path("/proc").iterdir():
            try:
                ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
                if ppid == p.pid and b"spawn_main" in (proc / "cmdline").read_bytes():
                    out.append(int(proc.name))
            except (OSError, ValueError, IndexError):
                continue  # not a process, or gone meanwhile
        return out

    deadline = time.monotonic() + 120
    while len(workers()) < 2:
        assert time.monotonic() < deadline and p.poll() is None
        time.sleep(0.2)
    started = workers()
    p.kill()  # SIGKILL: nothing of the sweep runs to stop them
    p.wait()
    deadline = time.monotonic() + 10
    alive = started
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [w for w in started if Path(f"/proc/{w}").exists()
                 and Path(f"/proc/{w}/stat").read_text().split()[2] != "Z"]
    for w in alive:  # (left running, they would hold the machine's cores)
        os.kill(w, signal.SIGKILL)
    assert not alive, "workers outlived the sweep"


@pytest.mark.parametrize(("change", "message"), [
    (lambda t: t + t.splitlines()[1] + "\n", r"line 13: run r01 is in the table twice"),
    (lambda t: t + "r99,astar,0\n", r"line 13: expected 13 fields, found 3"),
    (lambda t: t + "zz" + t.splitlines()[1][3:] + "\n", r"run zz: not a run of this sweep"),
    (lambda t: t.replace("planner", "plnr", 1), r"line 1: expected a column planner"),
    (lambda t: t.replace("run_id", "id", 1), r"line 1: expected a header with the columns"),
    (lambda t: t.replace(",ok,,10.0,", ",ok,,ten,", 1),
     r"results.csv: line 2: column makespan_s: expected a finite number of at most 1e\+15 "
     r"in size, found 'ten'"),
    (lambda t: t.replace(",ok,,10.0,", ",ok,,inf,", 1),
     r"results.csv: line 2: column makespan_s: expected a finite number .* found 'inf'"),
    (lambda t: t.replace(",ok,,10.0,", ",ok,,1e308,", 1),  # (its mean and band overflowed)
     r"results.csv: line 2: column makespan_s: expected a finite number .* found '1e308'"),
    (lambda t: t.replace(",ok,,10.0,", ",weird,,10.0,", 1),
     r"results.csv: line 2: column status: expected ok or error, found 'weird'"),
    (lambda t: t.replace("r01,astar,", "r01,cameta,", 1),  # (a row moved to another cell)
     r"results.csv: line 2: column planner: expected 'astar' \(run r01: its value in "
     r"manifest.json\), found 'cameta'"),
])
def test_a_malformed_results_table_is_named_not_miscounted(
        tmp_path: Path, change: object, message: str) -> None:
    folder = tmp_path / "r"
    folder.mkdir()
    (folder / "manifest.json").write_bytes((FIXTURE / "manifest.json").read_bytes())
    text = (FIXTURE / "results.csv").read_text()
    assert callable(change)
    (folder / "results.csv").write_text(change(text))
    with pytest.raises(UserError, match=message):
        build_report(folder, None, None, plots=False)
    (folder / "results.csv").write_bytes(text.encode() + b"\xff\xfe\n")
    with pytest.raises(UserError, match="not a sweep's results table"):
        build_report(folder, None, None, plots=False)
    (folder / "results.csv").write_bytes(b"\xef\xbb\xbf" + text.encode())  # (a spreadsheet's)
    assert build_report(folder, None, None, plots=False).done == 11
    (folder / "results.csv").write_text(text)
    for manifest in ("[1, 2]", '{"axes": [], "metrics": [], "runs": [1]}'):
        (folder / "manifest.json").write_text(manifest)
        with pytest.raises(UserError, match=r"manifest\.json: expected a sweep's manifest"):
            build_report(folder, None, None, plots=False)


def test_a_results_folder_takes_more_runs_but_not_another_sweeps_or_tools(
        tmp_path: Path) -> None:
    base = _base(tmp_path)
    out = tmp_path / "r"
    run_sweep(sweep_of_scenario(base, ["noise.forced_wait_prob=0,0.05"], 1), out, jobs=1)
    before = (out / "results.csv").read_text()
    # a grid that adds a value adds runs; one that drops a value is another sweep
    assert run_sweep(sweep_of_scenario(base, ["noise.forced_wait_prob=0,0.05,0.1"], 1), out,
                     jobs=1).ran == 1
    with pytest.raises(UserError, match=r"results\.csv: 1 of its runs are not runs of this "
                                        r"sweep \(run \w+: noise\.forced_wait_prob=0\.1"):
        run_sweep(sweep_of_scenario(base, ["noise.forced_wait_prob=0,0.05"], 1), out, jobs=1)
    assert (out / "results.csv").read_text().startswith(before.splitlines()[0])
    # a folder another tool wrote: a dataset's manifest, or a report and plots of its own
    dataset = tmp_path / "d"
    dataset.mkdir()
    (dataset / "manifest.json").write_text('{"seed": 1, "samples": []}')
    with pytest.raises(UserError, match=r"manifest\.json: expected a sweep's manifest"):
        run_sweep(sweep_of_scenario(base, [], 1), dataset, jobs=1)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my notes")
    with pytest.raises(UserError, match=r"--out .*mine: expected a new or empty folder"):
        run_sweep(sweep_of_scenario(base, [], 1), mine, jobs=1)
    assert (mine / "report.md").read_text() == "my notes"
    assert (dataset / "manifest.json").read_text() == '{"seed": 1, "samples": []}'


def test_a_base_that_is_no_scenario_is_named(tmp_path: Path) -> None:
    import os

    (tmp_path / "self.yaml").write_text("base: self.yaml\n")
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "f.yaml").write_text("base: fifo\n")
    for name, message in (("self", r"base: expected a scenario file \(not a sweep spec\), "
                                   r"got .*self\.yaml, a sweep spec \(this one\)"),
                          ("a", r"base: expected a scenario file \(not a sweep spec\), got "
                                r".*b\.yaml, a sweep spec"),
                          ("f", r"base: expected an existing scenario file, got .*fifo is a "
                                r"device, FIFO or socket")):
        with pytest.raises(ScenarioError, match=message):
            load_sweep(tmp_path / f"{name}.yaml")


def test_a_grid_value_that_is_a_list_keeps_its_commas(tmp_path: Path) -> None:
    """``--grid KEY=V1,V2`` reads as one YAML flow list: a list value keeps its commas, a
    quoted value stays a string (and reaches the scenario as one), null is a value."""
    from cameta_des.sweep.spec import _grid_values

    assert _grid_values('[1, 2],null,"yes",no,"1",1e-3') == [[1, 2], None, "yes", False, "1",
                                                              0.001]
    named = sweep_of_scenario(_base(tmp_path), ['name="1"'], seeds=1)
    assert named.runs[0].scenario["name"] == "1"
    cli = sweep_of_scenario(_base(tmp_path), ["tasks.stations=[[1, 1], [2, 2]],map",
                                                    "noise.forced_wait_prob=0,1e-3"], seeds=1)
    assert sorted({dict(r.values)["tasks.stations"] for r in cli.runs}) == [
        "[[1, 1], [2, 2]]", "map"]
    assert {dict(r.values)["noise.forced_wait_prob"] for r in cli.runs} == {"0", "0.001"}


@pytest.mark.parametrize(("body", "message"), [
    ("grid:\n  noise.forced_wait_prob: [0]\n  noise: [{forced_wait_prob: 1.0}]\n",
     "grid.noise: expected an axis that sets no key another axis sets (noise: "
     "grid.noise.forced_wait_prob sets noise.forced_wait_prob)"),
    ("grid:\n  noise: [{forced_wait_prob: 1.0}]\n  noise.forced_wait_prob: [0]\n",
     "grid.noise.forced_wait_prob: expected an axis that sets no key another axis sets"),
    ("set: {noise.forced_wait_prob: 1.0}\ngrid:\n  noise: [{wait_s: 1}]\n",
     "grid.noise: expected an axis that keeps set.noise.forced_wait_prob"),
])
def test_axes_that_set_a_key_and_one_inside_it_are_refused(tmp_path: Path, body: str,
                                                           message: str) -> None:
    """Whichever of ``noise`` and ``noise.forced_wait_prob`` came last won, and the table
    recorded the other; an axis that replaces the mapping a ``set`` key is in dropped it."""
    with pytest.raises(ScenarioError, match=re.escape(message)):
        load_sweep(_spec(tmp_path, body))


def test_a_set_default_one_named_set_changes_is_the_others_value(tmp_path: Path) -> None:
    """``set`` gives a default; a named override set that changes it for its own runs is
    not refused (only an axis that sets the key in every run makes the set value moot)."""
    spec = _spec(tmp_path, "set: {fleet.robots: 5}\n"
                 "grid: {size: {small: {noise.forced_wait_prob: 0}, big: {fleet.robots: 8}}}\n")
    runs = {dict(r.values)["size"]: r.scenario for r in load_sweep(spec).runs}
    assert runs["small"]["fleet"]["robots"] == 5 and runs["big"]["fleet"]["robots"] == 8
