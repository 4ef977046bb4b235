"""Who delayed whom: every wait charged to the robots that held what was asked for, the
figures adding up to the summary's, and ``cameta-des why`` telling it from the log alone."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT, instance

from cameta_des import records as R
from cameta_des.checker import validate_run
from cameta_des.delays import roots
from cameta_des.explain import fold, late_report, robot_report
from cameta_des.mcaplog import McapSink
from cameta_des.runner import prepare, simulate
from cameta_des.scenario import Scenario, load_scenario
from cameta_des.sinks import ListSink

EXE = [sys.executable, "-m", "cameta_des.cli.main"]


def _why(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*EXE, "why", *args], capture_output=True, text=True, timeout=300,
                          cwd=ROOT)


def _logged(scn: Scenario, log: Path) -> tuple[dict, list[R.Record]]:
    """Run ``scn`` into a log and a list of every record, the run checked (the oracle)."""
    prep = prepare(scn)
    sink, mcap = ListSink(), McapSink(log, scn, prep.grid, prep.tiles)
    result = simulate(scn, [sink, mcap], prepared=prep)
    mcap.finish(result.summary)
    report = validate_run(sink.records, prep.grid, prep.tiles)  # (raises if broken)
    assert prep.goals is None or report.arrived == report.robots == len(prep.routes)
    return result.summary, sink.records


@pytest.fixture(scope="module")
def dense(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, list[R.Record]]:
    """The MovingAI warehouse at cell level, 400 robots, with noise (forced waits) and
    deadlines some miss: its log, its summary and every record."""
    log = tmp_path_factory.mktemp("why") / "run.mcap"
    scn = load_scenario(ROOT / "scenarios" / "movingai-warehouse-cell.yaml",
                        ["noise.forced_wait_prob=0.02", "tasks.deadline_s=150"])
    summary, recs = _logged(scn, log)
    return log, summary, recs


def test_the_delays_add_up_to_the_summarys_waits(dense: tuple[Path, dict, list]) -> None:
    """Per robot, its waits (blocked or in a deadlock) add up to the summary's ``wait_s``,
    its forced waits to the noise's seconds, its delayers' shares to no more than its waits;
    the hot nodes are the nodes waited at most, in order."""
    log, summary, recs = dense
    sink, problems = fold(log)
    assert not problems
    waited = 0
    for r in summary["robots"]:
        mine = sink.delays.delays.get(r["id"], [])
        assert sum(d.seconds for d in mine if d.cause != "forced") == pytest.approx(
            r["wait_s"], abs=1e-6)
        forced = sum(x.duration_s for x in recs
                     if isinstance(x, R.ForcedWait) and x.robot == r["id"])
        assert sum(d.seconds for d in mine if d.cause == "forced") == pytest.approx(forced)
        assert sum(d["wait_s"] for d in r["delayed_by"]) <= r["wait_s"] + 1e-6
        waited += r["wait_s"] > 0
    assert waited > 50 and any(d.cause == "deadlock" for v in sink.delays.delays.values()
                               for d in v)
    hot = summary["hot_nodes"]
    assert len(hot) == 10 and [h["wait_s"] for h in hot] == sorted(
        (h["wait_s"] for h in hot), reverse=True)
    per_node: dict[int, float] = {}
    for x in recs:
        if isinstance(x, R.Wait):
            per_node[x.node] = per_node.get(x.node, 0.0) + x.duration_s
    assert hot[0]["wait_s"] == pytest.approx(max(per_node.values()), abs=1e-6)


def test_each_wait_is_charged_to_the_robots_holding_the_node(
        dense: tuple[Path, dict, list]) -> None:
    """The log's delays are the run's waits; the holders a delay names held the node it
    waited for at the moment it asked (their holdings replayed from the Enter, Reserve and
    Leave records); a delay's roots share out its seconds."""
    log, _, recs = dense
    sink, _ = fold(log)
    assert sum(len(ds) for ds in sink.delays.delays.values()) == sum(
        isinstance(x, R.Wait | R.ForcedWait) for x in recs)
    since: dict[tuple[int, int], float] = {}  # (robot, node): held since
    spans: dict[tuple[int, int], list[tuple[float, float]]] = {}
    for x in recs:
        if isinstance(x, R.Enter | R.Reserve):
            since.setdefault((x.robot, x.node), x.t)
        elif isinstance(x, R.Leave):
            spans.setdefault((x.robot, x.node), []).append(
                (since.pop((x.robot, x.node)), x.t))
    for key, t0 in since.items():  # held to the end (parked, or the run ended)
        spans.setdefault(key, []).append((t0, float("inf")))
    checked = 0
    for rid, ds in sink.delays.delays.items():
        for d in ds:
            assert sum(roots(sink.delays, rid, d).values()) == pytest.approx(d.seconds)
            for h in d.holders:
                assert any(a <= d.t <= b for a, b in spans.get((h, d.node), [])), (rid, d)
                checked += 1
    assert checked > 1000


def test_why_tells_a_waiting_robot_who_held_it_up(tmp_path: Path) -> None:
    """Two robots want the same cell of a crossing at the same moment: the one that waits is
    told the other held it, the root of its delay, from the log alone."""
    rows = [".....", "@@.@@", "@@.@@"]
    scn = instance(tmp_path, rows, [((0, 0), (4, 0)), ((2, 2), (2, 0))])
    log = tmp_path / "run.mcap"
    _, recs = _logged(scn, log)
    waits = [x for x in recs if isinstance(x, R.Wait)]
    assert len(waits) == 1
    waiter, other = waits[0].robot, 1 - waits[0].robot
    p = _why(str(log), "--robot", str(waiter), "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["wait_s"] == pytest.approx(waits[0].duration_s) and rep["wait_s"] > 0
    (delay,) = rep["delays"]
    assert delay["holders"] == [other] and delay["cause"] == "blocked"
    assert rep["root_causes"] == [{"robot": other, "how": "holding",
                                   "seconds": delay["seconds"]}]
    assert rep["delayed_by"] == [{"robot": other, "wait_s": delay["seconds"]}]
    p = _why(str(log), "--robot", str(other), "--json")
    assert json.loads(p.stdout)["delays"] == []


def test_why_late_ranks_the_late_robots(dense: tuple[Path, dict, list]) -> None:
    """``--late`` lists exactly the robots that missed their deadline, latest first, each
    with how late it was; the text report names the worst."""
    log, summary, _ = dense
    late = [r for r in summary["robots"]
            if r["arrival_s"] is None or r["arrival_s"] > r["deadline_s"] + 1e-9]
    assert summary["deadline_misses"] == len(late) > 0
    p = _why(str(log), "--late", "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert sorted(r["robot"] for r in rep["late"]) == sorted(r["id"] for r in late)
    assert [r["lateness_s"] for r in rep["late"]] == sorted(
        (r["lateness_s"] for r in rep["late"]), reverse=True)
    worst = rep["late"][0]
    by_id = {r["id"]: r for r in summary["robots"]}
    assert worst["lateness_s"] == pytest.approx(
        by_id[worst["robot"]]["arrival_s"] - by_id[worst["robot"]]["deadline_s"], abs=1e-6)
    sink, _ = fold(log)
    for r in rep["late"]:  # its time: its first route, its delays and the rest moving
        spent = by_id[r["robot"]]["arrival_s"]
        took = r["wait_s"] + r["forced_s"] + robot_report(sink, r["robot"])["naive_s"]
        assert r["moving_extra_s"] == pytest.approx(max(0.0, spent - took), abs=1e-6)
        detour = {"robot": r["robot"], "how": "detours", "seconds": r["moving_extra_s"]}
        if r["moving_extra_s"] >= 1.0 and detour not in r["main_causes"]:  # (3 larger ones)
            assert len(r["main_causes"]) == 3
            assert min(c["seconds"] for c in r["main_causes"]) >= detour["seconds"]
    assert late_report(sink) == rep
    text = _why(str(log), "--late")
    assert text.returncode == 0 and f"late robots: {len(late)} of 400" in text.stdout
    assert robot_report(sink, worst["robot"])["lateness_s"] == worst["lateness_s"]


@pytest.mark.parametrize(("args", "message"), [
    (["--robot", "400"], "--robot 400: expected a robot of this run, 0 to 399, found 400"),
    (["--robot", "-1"], "expected a robot of this run"),
    ([], "give --robot N or --late"),
    (["--robot", "3", "--late"], "give --robot N or --late"),
    (["--robot", "3", "--robot", "4"], "--robot: given 2 times (3, 4); give one robot"),
])
def test_why_refuses_what_it_cannot_answer(dense: tuple[Path, dict, list], args: list[str],
                                           message: str) -> None:
    log, _, _ = dense
    p = _why(str(log), *args)
    assert p.returncode == 2 and message in p.stderr and "Traceback" not in p.stderr


def test_why_calls_a_foreign_mcap_foreign(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    p = _why(str(path), "--late")
    assert p.returncode == 2 and "foreign" in p.stderr and "Traceback" not in p.stderr


def test_why_on_a_log_whose_first_records_are_damaged_says_so(tmp_path: Path) -> None:
    """Every chunk damaged (the run's first records with them): said so, not "cut off
    before its run metadata"."""
    from cameta_des.logreader import LogReader

    log = tmp_path / "demo.mcap"
    _logged(load_scenario(ROOT / "scenarios" / "demo.yaml"), log)
    data = bytearray(log.read_bytes())
    with LogReader(log) as reader:
        for chunk in reader.chunks:
            data[chunk.offset + 100:chunk.offset + 120] = bytes(20)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    p = _why(str(bad), "--late")
    assert p.returncode == 2, p.stderr
    assert "its first records, which say what ran, are lost (damaged chunk at byte" in p.stderr
    assert "cut off" not in p.stderr


def test_why_tells_a_lifelong_robot_by_its_tasks(tmp_path: Path) -> None:
    """A lifelong robot has tasks, not one arrival: its report counts them and their
    lateness added up (it said "not arrived, deadline ..." of a run that ended done)."""
    log = tmp_path / "life.mcap"
    scn = load_scenario(ROOT / "scenarios" / "lifelong.yaml",
                        ["tasks.deadline_s=20", "run.until_s=300"])
    summary, _ = _logged(scn, log)
    done = [t for t in summary["tasks"] if t["done_s"] is not None]
    late = [t for t in done if t["late"]]
    assert late, "the deadlines are tight enough for some to be late"
    robot = late[0]["robot"]
    p = _why(str(log), "--robot", str(robot), "--json")
    rep = json.loads(p.stdout)
    assert "arrival_s" not in rep and rep["tasks_done"] == sum(
        1 for t in done if t["robot"] == robot)
    assert rep["late_tasks"] == sum(1 for t in late if t["robot"] == robot)
    assert rep["lateness_s"] == pytest.approx(sum(t["done_s"] - t["deadline_s"]
                                                  for t in late if t["robot"] == robot))
    text = _why(str(log), "--robot", str(robot)).stdout
    assert f"robot {robot}: {rep['tasks_done']} tasks done, {rep['late_tasks']} late" in text
