"""Signals: a run stopped by SIGINT, SIGTERM or SIGHUP, once or again, in any phase, ends
soon with its log and summary complete (or, before the clock starts, writes nothing)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import ROOT
from test_cli import EXE, cli


def _long(folder: Path) -> Path:
    """A lifelong run that goes on until it is stopped."""
    scn = folder / "long.yaml"
    scn.write_text((ROOT / "scenarios" / "lifelong.yaml").read_text()
                   .replace("duration_s: 600", "duration_s: 100000")
                   + "run: {until_s: 100000}\n")
    return scn


def _start(args: list[str], until: Path | None = None) -> subprocess.Popen[str]:
    """The command line, once ``until`` holds 100 kB (the run is under way), if given."""
    proc = subprocess.Popen([*EXE, *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while until is not None and (not until.exists() or until.stat().st_size < 100_000):
        assert time.monotonic() < deadline and proc.poll() is None, proc.stderr
        time.sleep(0.1)
    return proc


def _wait_catching(proc: subprocess.Popen[str], sig: int = signal.SIGTERM) -> None:
    """Until the command catches ``sig`` (its handler is installed: Linux's
    /proc/PID/status), so a signal sent next is the command's to handle, not Python's
    start-up's. (SIGTERM: the command's entry point catches it with SIGINT, which Python
    catches from its start.)"""
    deadline = time.monotonic() + 120
    status = Path(f"/proc/{proc.pid}/status")
    while True:
        caught = next((int(line.split()[1], 16) for line in status.read_text().splitlines()
                       if line.startswith("SigCgt:")), 0)
        if caught >> (sig - 1) & 1:
            return
        assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)


@pytest.mark.parametrize("signals", [
    (signal.SIGINT, signal.SIGINT),  # a second Ctrl-C still finishes the log and summary
    (signal.SIGHUP,),  # the terminal closed
    (signal.SIGTERM, signal.SIGTERM, signal.SIGINT),
])
def test_a_stopped_run_finishes_its_log_and_summary(tmp_path: Path,
                                                      signals: tuple[int, ...]) -> None:
    out, summary = tmp_path / "run.mcap", tmp_path / "s.json"
    proc = _start(["run", str(_long(tmp_path)), "--headless", "--out", str(out),
                   "--summary", str(summary)], until=out)
    for sig in signals:
        proc.send_signal(sig)
        time.sleep(0.02)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signals[0], err
    assert "the log and summary are complete" in err
    assert json.loads(summary.read_text())["end_reason"] == "stopped"
    assert json.loads(out.with_suffix(".json").read_text())["end_reason"] == "stopped"
    info = json.loads(cli("inspect", str(out), "--json").stdout)
    assert info["complete"] and info["summary"] is not None and not info["problems"]


def test_a_signal_while_the_map_is_prepared_stops_at_once(tmp_path: Path) -> None:
    scn = tmp_path / "big.yaml"  # about 10 s of map preparation
    scn.write_text("name: big\nmap: {generator: warehouse, width: 3000, height: 3000}\n"
                   "tiles: {size: 4}\nfleet: {robots: 10}\n")
    out = tmp_path / "big.mcap"
    proc = _start(["run", str(scn), "--headless", "--out", str(out)])
    time.sleep(4)  # the map is being cut into tiles
    assert proc.poll() is None
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 5.0, "the signal took effect late"
    assert proc.returncode == 143 and \
        "stopped by a signal before it began; nothing was written" in err, err
    assert not out.exists()


# the World as a huge map's takes to build: one long call into C (here a sum, which runs no
# Python handler until it returns: about a minute), with a signal arriving a second into it
_SLOW_WORLD = """
import os, subprocess, sys
import cameta_des.runner as runner
build = runner.World
def slow_world(*args, **kwargs):
    world = build(*args, **kwargs)
    subprocess.Popen(["sh", "-c", f"sleep 1; kill -TERM {os.getpid()}"])
    sum(range(4 * 10**9))
    return world
runner.World = slow_world
from cameta_des.cli.main import main
sys.argv = ["cameta-des", *sys.argv[1:]]
main()
"""


def test_a_signal_while_the_world_is_built_ends_the_run_at_once(tmp_path: Path) -> None:
    """Python runs its handlers only after a call into compiled code returns: the World of a
    huge map (seconds of mypyc's C) would keep a signal waiting; nothing is written yet, so
    the process ends at once, saying so."""
    out = tmp_path / "run.mcap"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", _SLOW_WORLD, "run", "scenarios/demo.yaml",
                           "--headless", "--out", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert time.monotonic() - t0 < 30.0, "the signal waited for the World"
    assert proc.returncode == 143, proc.stderr
    assert "stopped by a signal before it began; nothing was written" in proc.stderr
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_a_signal_while_the_planner_dispatches_ends_the_run_at_time_0(tmp_path: Path) -> None:
    out = tmp_path / "c.mcap"
    proc = _start(["run", "scenarios/warehouse-1000.yaml", "--planner", "cameta",
                   "--headless", "--json", "--out", str(out)])
    deadline = time.monotonic() + 120  # the log is opened once the model is loaded
    while not out.exists():
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.1)
    time.sleep(1.0)  # dispatching 1000 robots takes the cameta planner a minute or more
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    stdout, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 10.0, "the signal took effect late"
    assert proc.returncode == 130, err
    s = json.loads(stdout)
    assert s["end_reason"] == "stopped" and s["makespan_s"] == 0.0
    assert json.loads(cli("inspect", str(out), "--json").stdout)["complete"]


def _in_a_terminal(args: list[str]) -> tuple[int, int]:
    """The command line started on a terminal of its own: (its pid, the terminal)."""
    import pty

    pid, fd = pty.fork()
    if pid == 0:  # (the child)
        os.chdir(ROOT)
        os.execv(EXE[0], [*EXE, *args])
    return pid, fd


def _drain(pid: int, fd: int, seconds: float, shown: bytearray | None = None) -> int | None:
    """Read what the terminal shows for up to ``seconds``; the exit code once it ends."""
    import select

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if select.select([fd], [], [], 0.1)[0]:
            with contextlib.suppress(OSError):  # (the child closed the terminal)
                data = os.read(fd, 1 << 16)
                if shown is not None:
                    shown.extend(data)
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
    return None


@pytest.mark.parametrize("how", ["SIGTERM", "ctrl-c"])
def test_a_signal_closes_the_live_dashboard_and_finishes_the_run(tmp_path: Path,
                                                                  how: str) -> None:
    """SIGTERM, or Ctrl-C typed into the dashboard (a key there, the terminal being raw)."""

    out = tmp_path / "dash.mcap"
    pid, fd = _in_a_terminal(["run", str(_long(tmp_path)), "--out", str(out)])

    def drain(seconds: float) -> int | None:
        return _drain(pid, fd, seconds)

    code = None
    try:
        deadline = time.monotonic() + 120
        while not out.exists():  # opened once the run is prepared
            code = drain(0.2)
            assert code is None and time.monotonic() < deadline
        code = drain(3.0)  # the dashboard shows the run
        assert code is None
        if how == "SIGTERM":
            os.kill(pid, signal.SIGTERM)
        else:
            os.write(fd, b"\x03")
        code = drain(10.0)
        assert code == (143 if how == "SIGTERM" else 130)  # (the dashboard had waited for q)
    finally:
        if code is None:  # still running: ended here
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        os.close(fd)
    info = json.loads(cli("inspect", str(out), "--json").stdout)
    assert info["complete"] and info["summary"]["end_reason"] == "stopped"


def test_a_run_whose_terminal_closes_ends_as_hung_up_with_its_log_whole(
        tmp_path: Path) -> None:
    """The terminal closed under a headless run: a hang-up, then every write to it fails
    (EIO). The run ends as a SIGHUP ends it (129), its log and summary finished, no
    internal error."""
    out = tmp_path / "run.mcap"
    pid, fd = _in_a_terminal(["run", str(_long(tmp_path)), "--headless", "--out", str(out)])
    code = None
    try:
        deadline = time.monotonic() + 120
        while not out.exists() or out.stat().st_size < 100_000:  # under way
            code = _drain(pid, fd, 0.2)
            assert code is None and time.monotonic() < deadline
    finally:
        os.close(fd)  # (the terminal closes)
    try:
        deadline = time.monotonic() + 60
        while code is None and time.monotonic() < deadline:
            done, status = os.waitpid(pid, os.WNOHANG)
            code = os.waitstatus_to_exitcode(status) if done else None
            time.sleep(0.1)
    finally:
        if code is None:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
    assert code == 129
    info = json.loads(cli("inspect", str(out), "--json").stdout)
    assert info["complete"] and info["summary"]["end_reason"] == "stopped"
    assert json.loads(out.with_suffix(".json").read_text())["end_reason"] == "stopped"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_ends_a_replay_and_gives_the_terminal_back(tmp_path: Path, sig: int) -> None:

    log = tmp_path / "demo.mcap"
    assert cli("run", "scenarios/demo.yaml", "--headless", "--out", str(log)).returncode == 0
    pid, fd = _in_a_terminal(["replay", str(log)])
    shown = bytearray()

    def drain(seconds: float) -> int | None:
        return _drain(pid, fd, seconds, shown)

    code = None
    try:
        code = drain(8.0)  # the dashboard replays
        assert code is None
        assert b"\x1b[?1049h" in shown  # (the dashboard's own screen)
        os.kill(pid, sig)
        code = drain(10.0)
        assert code == 128 + sig
        assert shown.rfind(b"\x1b[?1049l") > shown.rfind(b"\x1b[?1049h")  # screen given back
    finally:
        if code is None:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        os.close(fd)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_ctrl_c_in_a_command_without_a_log_says_it_stopped(tmp_path: Path, sig: int) -> None:
    """`map` of a 4096 x 4096 floor, interrupted while it is cut into tiles: exit 128 + the
    signal with a line saying so (it ended silently), nothing written."""
    scn = tmp_path / "big.yaml"
    scn.write_text("name: big\nmap: {generator: warehouse, width: 4096, height: 4096}\n"
                   "tiles: {size: 4}\n")
    png = tmp_path / "big.png"
    # (SIGINT as an interactive shell gives it: a background test run has it ignored)
    proc = subprocess.Popen([*EXE, "map", str(scn), "--png", str(png)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(2)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig and "stopped by a signal" in err, err
    assert not png.exists()


def test_ctrl_c_while_the_command_line_loads_ends_it_with_a_line() -> None:
    """The SIGINT lands in the middle of importing typer (as a ^C in the first tenth of a
    second does): one line, exit 130, no traceback of the interrupted import."""
    code = ("import builtins, os, signal, sys\nreal = builtins.__import__\n"
            "def hit(name, *a, **k):\n"
            "    if name == 'typer':\n        os.kill(os.getpid(), signal.SIGINT)\n"
            "    return real(name, *a, **k)\n"
            "builtins.__import__ = hit\nsys.argv = ['cameta-des', '--help']\n"
            "from cameta_des.cli import entry\nentry()\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert p.returncode == 130 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr == "cameta-des: stopped by a signal before it began; nothing was written\n"


def test_help_piped_into_head_exits_0() -> None:
    p = subprocess.Popen([*EXE, "--help"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         cwd=ROOT)
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()  # (as head does once it has its lines: before the help is written)
    assert p.wait(timeout=60) == 0
    assert p.stderr.read() == b""


@pytest.mark.parametrize("command", ["validate", "map", "train"])
def test_sigint_stops_a_command_started_with_it_ignored(tmp_path: Path, command: str,
                                                        tiny: Path) -> None:
    """A script's ``cmd &`` starts with SIGINT ignored; a ``kill -INT`` still stops every
    command within a second (exit 130), as it stops ``run``."""
    scn = tmp_path / "big.yaml"
    scn.write_text("name: big\nmap: {generator: warehouse, width: 4096, height: 4096}\n"
                   "tiles: {size: 1}\nfleet: {robots: 10}\n")
    args = {"validate": ["validate", str(scn)], "map": ["map", str(scn)],
            "train": ["train", "--data", str(tiny), "--out", str(tmp_path / "m.pt"),
                      "--epochs", "100000"]}[command]
    proc = subprocess.Popen([*EXE, *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    time.sleep(5)
    assert proc.poll() is None, proc.communicate()
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 2.0, "the signal took effect late"
    assert proc.returncode == 130 and "stopped by a signal" in err, err


def test_an_ignored_hang_up_stays_ignored(tmp_path: Path) -> None:
    """Under ``nohup`` (SIGHUP ignored) the run outlives its terminal: a hang-up changes
    nothing, and the run ends done."""
    out = tmp_path / "run.mcap"
    proc = subprocess.Popen([*EXE, "run", "scenarios/warehouse-250.yaml", "--headless",
                             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    time.sleep(2)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert json.loads(out.with_suffix(".json").read_text())["end_reason"] == "done"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_sim_bench_with_its_code(sig: int) -> None:
    """``bench sim`` stopped mid-run: 128 + the signal (its stopped run failed an assertion
    that two runs agree: exit 1)."""
    proc = subprocess.Popen([*EXE, "bench", "sim", "--repeat", "100000"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_catching(proc)
    time.sleep(0.5)  # (into its runs, which a machine of any speed does not end meanwhile)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig and "stopped by a signal" in err, err
    assert "internal error" not in err
