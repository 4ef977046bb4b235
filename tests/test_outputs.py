"""Output paths: safe names, no output over an input or another output, a locked log."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import time
from pathlib import Path

import pytest
from helpers import ROOT
from test_cli import EXE, cli

from cameta_des.errors import UserError
from cameta_des.outputs import (
    check_outputs,
    file_name,
    followed,
    locked_target,
    open_locked,
    save_atomic,
    write_atomic,
)

DEMO = ROOT / "scenarios" / "demo.yaml"


def _scenario(folder: Path, name: str = "demo", **lines: str) -> Path:
    text = DEMO.read_text().replace("name: demo", f"name: {json.dumps(name)}")
    path = folder / "s.yaml"
    path.write_text(text + "".join(f"{k}: {v}\n" for k, v in lines.items()))
    return path


@pytest.mark.parametrize(("name", "safe"), [
    ("../../../x", "x"), ("demo", "demo"), ("warehouse-1.5", "warehouse-1.5"), ("..", "scenario"),
    ("a/b\\c", "a_b_c"), (".hidden", "hidden"), ("a..b", "a_b"), ("x" * 300, "x" * 100),
])
def test_file_name_keeps_a_name_in_its_folder(name: str, safe: str) -> None:
    assert file_name(name) == safe


def test_a_scenario_name_never_leads_the_log_out_of_its_folder(tmp_path: Path) -> None:
    logs, work = tmp_path / "logs", tmp_path / "a" / "b"
    work.mkdir(parents=True)
    p = cli("run", str(_scenario(tmp_path, "../../../escaped")), "--headless", "--json",
            cwd=work, logs=logs)
    assert p.returncode == 0, p.stderr
    written = sorted(x.name for x in tmp_path.rglob("*escaped*"))
    assert len(written) == 2 and all((logs / n).is_file() for n in written), written


def test_a_sweep_name_never_leads_the_results_out_of_their_folder(tmp_path: Path) -> None:
    spec = tmp_path / "sweep.yaml"
    spec.write_text(f"name: ../../escaped\nbase: {DEMO}\nseeds: 1\n"
                    "set: {fleet.robots: 4}\n")
    work = tmp_path / "w"
    work.mkdir()
    p = cli("sweep", str(spec), "--jobs", "1", "--no-report", cwd=work)
    assert p.returncode == 0, p.stderr
    assert (work / "results" / "escaped" / "results.csv").is_file()
    assert not (tmp_path / "escaped").exists()


def test_an_output_never_overwrites_an_input_or_another_output(tmp_path: Path) -> None:
    scn = _scenario(tmp_path)
    before = scn.read_text()
    summary = tmp_path / "x.json"
    for args, text in [
        (("--out", str(scn)), "that is an input of this run"),
        (("--out", str(tmp_path / "new" / ".." / scn.name)), "that is an input of this run"),
        (("--no-log", "--summary", str(tmp_path / "a" / "b" / ".." / ".." / scn.name)),
         "that is an input of this run"),
        (("--out", str(tmp_path / "run.json")), "the log's summary is written beside it"),
        (("--out", str(tmp_path / "r.mcap"), "--summary", str(tmp_path / "r.mcap")),
         "the same file as --out"),
        (("--no-log", "--summary", str(scn)), "that is an input of this run"),
        (("--summary", str(tmp_path)), "expected a file to write, found a folder"),
        (("--out", "/dev/null"), "expected a regular file to write, found a device"),
        (("--no-log", "--summary", "/dev/stdout"),  # (named as given, not as /proc/... )
         "--summary /dev/stdout: expected a regular file to write, found a device, FIFO"),
    ]:
        p = cli("run", str(scn), "--headless", *args)
        assert p.returncode == 2 and text in p.stderr, (args, p.stderr)
    assert scn.read_text() == before and not summary.exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.yaml"]
    # the summary beside the log given again as --summary: the same text, written once
    p = cli("run", str(scn), "--headless", "--out", str(tmp_path / "r.mcap"), "--summary",
            str(tmp_path / "r.json"))
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp_path / "r.json").read_text())["scenario"] == "demo"


def test_map_outputs_are_checked_before_anything_is_written(tmp_path: Path) -> None:
    m = tmp_path / "m.map"
    m.write_text("type octile\nheight 2\nwidth 2\nmap\n..\n..\n")
    before = m.read_text()
    for args, text in [
        (("--out", str(m)), "that is an input of this run"),
        (("--out", str(tmp_path / "sub" / ".." / "m.map")), "that is an input of this run"),
        (("--png", str(tmp_path / "x.txt")), "expected a file name ending in .png, got .txt"),
        (("--png", str(tmp_path)), "expected a file name ending in .png"),
        (("--png", str(tmp_path / "a.png"), "--out", str(tmp_path / "a.png")),
         "expected a file name ending in .map, got .png"),  # (so never the same file)
    ]:
        p = cli("map", "--map", str(m), *args)
        assert p.returncode == 2 and text in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert m.read_text() == before and sorted(x.name for x in tmp_path.iterdir()) == ["m.map"]


def test_a_run_refused_for_its_checkpoint_leaves_the_old_log_as_it_was(tmp_path: Path) -> None:
    out = tmp_path / "old.mcap"
    out.write_bytes(b"the log of an earlier run")
    bad = tmp_path / "bad.pt"
    bad.write_text("not a model")
    p = cli("run", str(DEMO), "--headless", "--out", str(out), "--set", "planner.kind=cameta",
            "--set", f"planner.checkpoint={bad}")
    assert p.returncode == 2 and "bad.pt: not a cameta-des checkpoint" in p.stderr, p.stderr
    assert out.read_bytes() == b"the log of an earlier run"
    assert not out.with_suffix(".json").exists()


def test_an_output_its_permissions_keep_from_being_written_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Replaced whole (a new file renamed over it), a read-only file of another user would go:
    it is refused instead (as root every file is writable: the permission check is faked)."""
    kept = tmp_path / "theirs.json"
    kept.write_text("theirs")
    monkeypatch.setattr(os, "access", lambda p, mode: Path(p) != kept)
    with pytest.raises(UserError, match="its permissions keep from being written"):
        check_outputs({"--summary": kept}, [])
    check_outputs({"--summary": tmp_path / "new.json"}, [])


def test_check_outputs_knows_a_file_by_any_of_its_paths(tmp_path: Path) -> None:
    f = tmp_path / "in.yaml"
    f.write_text("x")
    (tmp_path / "sub").mkdir()
    os.link(f, tmp_path / "hard.yaml")
    for other in (tmp_path / "sub" / ".." / "in.yaml", tmp_path / "hard.yaml"):
        with pytest.raises(UserError, match="that is an input of this run"):
            check_outputs({"--out": other}, [f])
    with pytest.raises(UserError, match="the same file as --a"):
        check_outputs({"--a": tmp_path / "new", "--b": tmp_path / "sub" / ".." / "new"}, [])
    check_outputs({"--a": tmp_path / "new", "--b": None}, [f, None])


def test_a_locked_file_is_refused_to_a_second_writer_and_left_intact(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    first = open_locked(path, "--out")
    first.write(b"first run")
    first.flush()
    with pytest.raises(UserError, match="another run is writing this file"):
        open_locked(path, "--out")
    assert path.read_bytes() == b"first run"
    first.close()
    second = open_locked(path, "--out")  # released: the next run may write it
    second.close()
    assert path.read_bytes() == b""


def test_write_atomic_replaces_a_file_whole(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "s.json"
    write_atomic(path, "one")
    write_atomic(path, "two")
    assert path.read_text() == "two" and os.listdir(path.parent) == ["s.json"]
    plain = tmp_path / "plain.json"  # as open() makes it: the umask's permissions (not 0600)
    plain.write_text("x")
    assert path.stat().st_mode == plain.stat().st_mode


def test_a_summary_given_as_a_link_is_written_through_it(tmp_path: Path) -> None:
    """As open() does: the link stays, its target (dangling or not) gets the file."""
    elsewhere = tmp_path / "results"
    elsewhere.mkdir()
    dangling, kept = tmp_path / "s.json", tmp_path / "k.json"
    dangling.symlink_to(elsewhere / "s.json")
    (elsewhere / "k.json").write_text("old")
    kept.symlink_to(elsewhere / "k.json")
    assert cli("run", str(DEMO), "--no-log", "--summary", str(dangling)).returncode == 0
    write_atomic(followed(kept), "new")
    assert dangling.is_symlink() and kept.is_symlink()
    assert json.loads((elsewhere / "s.json").read_text())["end_reason"] == "done"
    assert (elsewhere / "k.json").read_text() == "new"


def test_a_full_disk_keeps_the_old_file_and_names_the_new_one(tmp_path: Path) -> None:
    path = tmp_path / "m.map"
    path.write_text("the old map")

    def full(tmp: Path) -> None:
        tmp.write_text("half a ma")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(UserError, match=r"--out .*m\.map: cannot write it \(No space left"):
        save_atomic(path, full, "--out")
    assert path.read_text() == "the old map" and os.listdir(tmp_path) == ["m.map"]


def test_a_summary_being_written_is_refused_to_a_second_run(tmp_path: Path) -> None:
    """Two runs given one --summary: the second is refused while the first runs (the summary
    is written whole at the end, so the first's would be lost); after it, the lock is gone."""
    summary = tmp_path / "s.json"
    with locked_target(summary, "--summary"):  # (as a first run holds it)
        p = cli("run", str(DEMO), "--headless", "--summary", str(summary),
                "--out", str(tmp_path / "b.mcap"))
        assert p.returncode == 2, p.stderr
        assert "--summary" in p.stderr and "another run is writing this file" in p.stderr
        assert not summary.exists()
    assert os.listdir(tmp_path) == []  # (the refused run wrote nothing)
    p = cli("run", str(DEMO), "--headless", "--summary", str(summary),
            "--out", str(tmp_path / "b.mcap"))
    assert p.returncode == 0, p.stderr
    assert json.loads(summary.read_text())["arrived"] > 0
    assert sorted(os.listdir(tmp_path)) == ["b.json", "b.mcap", "s.json"]
    # the summary beside a log is held as well: a run whose --summary is another's
    # R.json is refused while that run writes R.mcap (and the other way round)
    with locked_target(tmp_path / "R.json", "--out (the summary beside it)"):
        p = cli("run", str(DEMO), "--headless", "--out", str(tmp_path / "R.mcap"))
        assert p.returncode == 2 and "R.json: another run is writing this file" in p.stderr
        assert not (tmp_path / "R.mcap").exists()
    p = cli("run", str(DEMO), "--headless", "--out", "")
    assert p.returncode == 2 and "--out: expected a file name" in p.stderr, p.stderr


def test_a_second_run_on_the_same_out_refuses_while_the_first_writes(tmp_path: Path) -> None:
    scn = tmp_path / "long.yaml"  # a lifelong run that goes on until it is stopped
    scn.write_text((ROOT / "scenarios" / "lifelong.yaml").read_text()
                   .replace("duration_s: 600", "duration_s: 100000")
                   + "run: {until_s: 100000}\n")
    out = tmp_path / "same.mcap"
    first = subprocess.Popen([*EXE, "run", str(scn), "--headless", "--out", str(out)],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        deadline = time.monotonic() + 120
        while out.stat().st_size < 100_000 if out.exists() else True:
            assert time.monotonic() < deadline and first.poll() is None
            time.sleep(0.2)
        p = cli("run", str(DEMO), "--headless", "--out", str(out))
        assert p.returncode == 2, p.stderr
        assert "another run is writing this file" in p.stderr
    finally:
        first.send_signal(2)
        first.communicate(timeout=60)
    assert first.returncode == 130
    info = json.loads(cli("inspect", str(out), "--json").stdout)
    assert info["complete"] and info["scenario"] == "lifelong" and not info["problems"]


def _dataset(folder: Path) -> Path:
    data = folder / "data"
    data.mkdir()
    (data / "s1.npz").write_bytes(b"a sample")
    (data / "manifest.json").write_text(json.dumps(
        {"seed": 1, "samples": [{"file": "s1.npz", "split": "train", "robots": 5}]}))
    return data


def test_train_outputs_are_checked_against_the_dataset_before_anything_is_written(
        tmp_path: Path) -> None:
    from cameta_des.eta.train import train

    data = _dataset(tmp_path)
    before = {p.name: p.read_bytes() for p in data.iterdir()}
    fifo = tmp_path / "fifo.pt"
    os.mkfifo(fifo)
    for out, message in [
        (data, r"--out .*data: expected a file to write, found a folder"),
        (data / "manifest.json", r"--out .*manifest.json: that is an input"),
        (data / "s1.npz", r"--out .*s1.npz: that is an input"),
        (fifo, r"--out .*fifo.pt: expected a regular file to write, found a device, FIFO"),
        (tmp_path / "m.md", r"the card's text beside it .*m.md: the same file as --out"),
        (tmp_path / "demo.yaml", r"--out .*demo.yaml: expected a checkpoint name ending in .pt"),
    ]:
        with pytest.raises(UserError, match=message):
            train(data, out, epochs=1)
    assert {p.name: p.read_bytes() for p in data.iterdir()} == before
    p = cli("train", "--data", str(data), "--out", str(data / "manifest.json"))
    assert p.returncode == 2 and "that is an input" in p.stderr, p.stderr
    assert {p.name: p.read_bytes() for p in data.iterdir()} == before


def test_a_summary_is_a_json_file_never_a_scenario_or_a_map(tmp_path: Path) -> None:
    other = tmp_path / "other.yaml"  # not this run's input, but no summary either
    other.write_text("name: mine")
    for target in (other, tmp_path / "plain"):
        p = cli("run", str(DEMO), "--headless", "--no-log", "--summary", str(target))
        assert p.returncode == 2 and "expected a file name ending in .json" in p.stderr
    assert other.read_text() == "name: mine"


def test_scen_without_a_map_says_what_it_needs() -> None:
    p = cli("run", "--scen", "scenarios/maps/room-32-32-4-random-1.scen", "--headless")
    assert p.returncode == 2 and "--scen and --agents go with --map FILE" in p.stderr


def test_dataset_out_is_a_folder_and_not_another_tools(tmp_path: Path) -> None:
    taken = tmp_path / "notes.txt"
    taken.write_text("mine")
    foreign = tmp_path / "app"
    foreign.mkdir()
    (foreign / "manifest.json").write_text('{"name": "an app"}')
    home = tmp_path / "home"  # a folder of other files: the samples went in among them
    home.mkdir()
    (home / "map00000-r10.npz").write_bytes(b"")  # (a sample of a killed run is no bar)
    (home / "thesis.tex").write_text("mine")
    for out, text in [(taken, "expected a folder to write into, found a file"),
                      (foreign, "a manifest.json that is not a dataset's"),
                      (home, "expected a new or empty folder or a dataset's, found 1 other "
                             "file in it (such as 'thesis.tex')")]:
        p = cli("dataset", "--out", str(out), "--maps", "1", "--robots", "10")
        assert p.returncode == 2, p.stderr
        assert f"--out {out}: " in p.stderr and text in p.stderr, p.stderr
    assert taken.read_text() == "mine"
    assert (foreign / "manifest.json").read_text() == '{"name": "an app"}'
    assert os.listdir(foreign) == ["manifest.json"]
    assert sorted(os.listdir(home)) == ["map00000-r10.npz", "thesis.tex"]


def test_sweep_and_report_outputs_never_overwrite_their_inputs(tmp_path: Path) -> None:
    from cameta_des.sweep.report import build_report

    spec = _scenario(tmp_path)
    before = spec.read_text()
    p = cli("sweep", str(spec), "--out", str(spec), "--no-report")
    assert p.returncode == 2, p.stderr
    assert f"--out {spec}: expected a folder to write into, found a file" in p.stderr
    assert spec.read_text() == before
    folder = tmp_path / "r"
    folder.mkdir()
    fixture = ROOT / "tests" / "golden" / "sweep"
    for name in ("manifest.json", "results.csv"):
        (folder / name).write_bytes((fixture / name).read_bytes())
    (folder / "report.md").symlink_to(folder / "results.csv")
    with pytest.raises(UserError, match=r"the report's report.md .*: that is an input"):
        build_report(folder, plots=False)
    assert (folder / "results.csv").read_bytes() == (fixture / "results.csv").read_bytes()


def test_links_in_a_results_folder_lead_nowhere_else(tmp_path: Path) -> None:
    """A report's files, the sweep's table and the summary beside a log are the tool's own:
    a link already there is replaced (or, the table, refused), its target left as it was."""
    from cameta_des.sweep.report import build_report

    victim, other = tmp_path / "victim", tmp_path / "other"
    victim.write_text("ORIGINAL")
    other.write_text("OTHER")
    folder = tmp_path / "r"
    folder.mkdir()
    fixture = ROOT / "tests" / "golden" / "sweep"
    for name in ("manifest.json", "results.csv"):
        (folder / name).write_bytes((fixture / name).read_bytes())
    (folder / "report.md").symlink_to(victim)
    (folder / "cells.csv").symlink_to(other)
    build_report(folder, plots=False)
    assert victim.read_text() == "ORIGINAL" and other.read_text() == "OTHER"
    assert not (folder / "report.md").is_symlink() and (folder / "cells.csv").is_file()
    swept = tmp_path / "s"
    swept.mkdir()
    empty = tmp_path / "empty"
    empty.write_text("")
    (swept / "results.csv").symlink_to(empty)
    p = cli("sweep", str(DEMO), "--seeds", "1", "--jobs", "1", "--out", str(swept),
            "--no-report")
    assert p.returncode == 2 and "a link, not the sweep's table" in p.stderr, p.stderr
    assert empty.read_text() == ""
    log = tmp_path / "run.mcap"
    log.with_suffix(".json").symlink_to(victim)
    assert cli("run", str(DEMO), "--headless", "--out", str(log)).returncode == 0
    assert victim.read_text() == "ORIGINAL" and json.loads(log.with_suffix(".json").read_text())


def test_a_second_sweep_into_the_same_folder_refuses_while_the_first_holds_it(
        tmp_path: Path) -> None:
    from cameta_des.outputs import LOCK, lock_folder
    from cameta_des.sweep import run_sweep, sweep_of_scenario

    spec = tmp_path / "tiny.yaml"
    spec.write_text("name: tiny\nmap: {generator: warehouse, width: 32, height: 24, "
                    "stations: 4}\ntiles: {size: 4}\nfleet: {robots: 10}\n")
    out = tmp_path / "r"
    held = lock_folder(out, "--out", "sweep")  # as a first sweep holds it
    try:
        p = cli("sweep", str(spec), "--out", str(out), "--no-report", "--jobs", "1")
        assert p.returncode == 2, p.stderr
        assert f"--out {out}: another sweep is writing into this folder" in p.stderr
        assert sorted(os.listdir(out)) == [LOCK]  # nothing of the second one written
    finally:
        held.close()
    # a holder killed (SIGKILL) leaves the lock file, and no lock: the next sweep runs
    code = (f"from pathlib import Path; from cameta_des.outputs import lock_folder; "
            f"f = lock_folder(Path({str(out)!r}), '--out'); print('held', flush=True); "
            "import time; time.sleep(600)")
    holder = subprocess.Popen([EXE[0], "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        with pytest.raises(UserError, match="another sweep is writing into this folder"):
            run_sweep(sweep_of_scenario(spec, [], 1, []), out, jobs=1)
    finally:
        holder.kill()
        holder.wait()
    outcome = run_sweep(sweep_of_scenario(spec, [], 1, []), out, jobs=1)
    assert (outcome.ran, outcome.failed) == (1, 0)
    assert (out / LOCK).exists()


def test_a_second_dataset_into_the_same_folder_refuses_while_the_first_writes(
        tmp_path: Path) -> None:
    from cameta_des.outputs import LOCK, lock_folder

    out = tmp_path / "data"
    held = lock_folder(out, "--out", "dataset")  # as a first dataset run holds it
    try:
        p = cli("dataset", "--out", str(out), "--maps", "1", "--robots", "10")
        assert p.returncode == 2, p.stderr
        assert f"--out {out}: another dataset is writing into this folder" in p.stderr
        assert sorted(os.listdir(out)) == [LOCK]
    finally:
        held.close()


def test_a_second_training_onto_the_same_checkpoint_refuses_while_the_first_writes(
        tmp_path: Path) -> None:
    out = tmp_path / "m.pt"
    with locked_target(out, "--out"):  # as a first training holds it
        p = cli("train", "--data", str(tmp_path / "data"), "--out", str(out))
    assert p.returncode == 2, p.stderr
    assert f"--out {out}: another run is writing this file" in p.stderr
    assert not out.exists()


def test_a_sweep_holds_its_folder_while_its_report_is_written(tmp_path: Path) -> None:
    from cameta_des.outputs import lock_folder
    from cameta_des.sweep import run_sweep, sweep_of_scenario

    spec = tmp_path / "tiny.yaml"
    spec.write_text("name: tiny\nmap: {generator: warehouse, width: 32, height: 24, "
                    "stations: 4}\ntiles: {size: 4}\nfleet: {robots: 10}\n")
    out = tmp_path / "r"
    refused: list[str] = []

    def report(outcome: object) -> None:  # another writer, while the report would be made
        with pytest.raises(UserError, match="another sweep is writing") as err:
            lock_folder(out, "--out", "sweep")
        refused.append(str(err.value))

    run_sweep(sweep_of_scenario(spec, [], 1, []), out, jobs=1, then=report)
    assert len(refused) == 1
    lock_folder(out, "--out", "sweep").close()  # let go once the sweep has ended


def test_out_as_a_folder_gets_the_logs_own_name_and_file_outputs_need_a_name(
        tmp_path: Path) -> None:
    for given in (f"{tmp_path / 'new'}/", str(tmp_path / "new")):  # made, then existing
        p = cli("run", str(DEMO), "--headless", "--json", "--out", given)
        assert p.returncode == 0, p.stderr
        log = Path(p.stderr.split("log: ")[-1].strip())
        assert log.parent == tmp_path / "new" and log.name.startswith("demo-")
        assert log.suffix == ".mcap" and log.with_suffix(".json").exists()
    assert len(list((tmp_path / "new").glob("*.mcap"))) == 2
    for args in (["run", str(DEMO), "--headless", "--summary", f"{tmp_path / 's'}/"],
                 ["map", str(DEMO), "--png", f"{tmp_path / 'p'}/"],
                 ["train", "--data", str(tmp_path), "--out", f"{tmp_path / 'm'}/"]):
        p = cli(*args)
        assert p.returncode == 2 and "expected a file name, got a folder" in p.stderr, p.stderr
    assert sorted(os.listdir(tmp_path)) == ["new"]  # (nothing written for a refused output)


def test_an_output_under_a_file_or_with_too_long_a_name_is_refused_before_the_run(
        tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("kept")
    p = cli("map", str(DEMO), "--out", str(tmp_path / "afile" / "x.map"))
    assert p.returncode == 2, p.stderr
    assert f"{tmp_path / 'afile'} is a file, not a folder" in p.stderr, p.stderr
    long = tmp_path / ("a" * 250 + ".mcap")  # fits, but its hidden lock file would not
    p = cli("run", str(DEMO), "--headless", "--out", str(long))
    assert p.returncode == 2 and "bytes long; this file system takes at most" in p.stderr
    assert str(long) in p.stderr and ".lock" not in p.stderr, p.stderr
    p = cli("run", str(DEMO), "--headless", "--out", str(tmp_path / ("b" * 300) / "x.mcap"))
    assert p.returncode == 2 and "300 bytes long" in p.stderr, p.stderr
    assert sorted(os.listdir(tmp_path)) == ["afile"]
    assert (tmp_path / "afile").read_text() == "kept"


def test_runs_started_in_the_same_second_take_distinct_default_logs(tmp_path: Path) -> None:
    """Runs of one scenario with no --out, started together: each gets its own log name
    (one was refused, told to change an --out it never gave)."""
    scn = _scenario(tmp_path)
    env = dict(os.environ, CAMETA_DES_LOGS=str(tmp_path / "logs"))
    procs = [subprocess.Popen([*EXE, "run", str(scn), "--headless", "--seed", str(i)],
                              cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True) for i in range(8)]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 8, errs
    logs = sorted((tmp_path / "logs").glob("*.mcap"))
    assert len(logs) == 8 and all(p.with_suffix(".json").exists() for p in logs)
    assert {json.loads(p.with_suffix(".json").read_text())["seed"] for p in logs} == set(
        range(8))


def test_a_folder_that_cannot_be_written_is_said_of_the_path_given(tmp_path: Path) -> None:
    """A write refused where the output goes names the path and flag the user gave, not the
    hidden lock or temporary file beside it."""
    scn = _scenario(tmp_path)
    for args, message in (
            (["--no-log", "--summary", "/proc/self/s.json"], "--summary /proc/"),
            (["--out", "/proc/self/x.mcap"], "--out (the summary beside it) /proc/self/x.json"),
    ):
        p = cli("run", str(scn), "--headless", *args)
        assert p.returncode == 2 and message in p.stderr, p.stderr
        assert "cannot write there" in p.stderr and ".lock" not in p.stderr
        assert ".tmp" not in p.stderr


def test_a_folder_that_cannot_be_made_is_said_of_the_flag_that_gave_it(tmp_path: Path) -> None:
    """An output folder in a place that takes none, or behind a link in a loop, is named with
    its flag before any work (the dataset's bar not started)."""
    scn = _scenario(tmp_path)
    (tmp_path / "a").symlink_to("b")
    (tmp_path / "b").symlink_to("a")
    loop = str(tmp_path / "a" / "x")
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(f"base: {scn.name}\ngrid: {{noise.forced_wait_prob: [0]}}\n")
    for args, message in (
            (["map", str(scn), "--png", "/proc/self/new/x.png"],
             "--png /proc/self/new/x.png: cannot make the folder /proc/self/new"),
            (["sweep", str(sweep), "--out", "/proc/self/new"],
             "--out /proc/self/new: cannot make the folder /proc/self/new"),
            (["dataset", "--out", "/proc/self/new", "--maps", "1", "--robots", "10"],
             "--out /proc/self/new: cannot make the folder /proc/self/new"),
            (["run", str(scn), "--headless", "--out", loop + ".mcap"],
             "a link that leads nowhere or in a loop is in its way"),
            (["map", str(scn), "--png", loop + ".png"],
             "a link that leads nowhere or in a loop is in its way"),
    ):
        p = cli(*args)
        assert p.returncode == 2 and message in p.stderr, p.stderr
        assert "simulating" not in p.stderr and "File exists" not in p.stderr


def test_an_existing_file_of_another_kind_is_never_replaced(tmp_path: Path) -> None:
    """An output's path holding the user's other file (notes under a map's, a picture's, a
    summary's or a log's name) is refused and left as it was; the tool's own file of that
    kind is replaced."""
    scn = _scenario(tmp_path)
    for flag, name, what in (("--out", "notes.map", "a MovingAI map"),
                             ("--png", "notes.png", "a PNG picture")):
        notes = tmp_path / name
        notes.write_text("my notes\n")
        p = cli("map", str(scn), flag, str(notes))
        assert p.returncode == 2 and f"an existing file that is not {what}" in p.stderr
        assert notes.read_text() == "my notes\n"
        notes.unlink()
        assert cli("map", str(scn), flag, str(notes)).returncode == 0
        assert cli("map", str(scn), flag, str(notes)).returncode == 0  # (its own: replaced)
    notes = tmp_path / "notes.json"
    notes.write_text("my notes\n")
    p = cli("run", str(scn), "--headless", "--no-log", "--summary", str(notes))
    assert p.returncode == 2 and "an existing file that is not a summary" in p.stderr
    assert notes.read_text() == "my notes\n"


def test_a_default_log_that_cannot_be_written_names_what_gave_its_folder(
        tmp_path: Path) -> None:
    """No --out given: the default log's folder came from CAMETA_DES_LOGS, which the message
    names (not --out, which the user never gave)."""
    scn = _scenario(tmp_path)
    env = dict(os.environ, CAMETA_DES_LOGS=str(scn))  # (a file, not a folder)
    p = subprocess.run([*EXE, "run", str(scn), "--headless"], capture_output=True, text=True,
                       timeout=300, env=env, cwd=tmp_path)
    assert p.returncode == 2 and "the default log (CAMETA_DES_LOGS)" in p.stderr, p.stderr
    assert "--out" not in p.stderr
