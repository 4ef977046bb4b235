"""A whole sweep: skip the runs a results folder already has, run the rest, keep every row."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from .. import __version__
from ..errors import UserError
from ..outputs import LOCK, check_folder, check_outputs, lock_folder
from .execute import Row, Task, run_local, run_ray
from .results import MANIFEST, TABLE, Results, read_manifest, row_text
from .spec import Run, Sweep

EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class Outcome:
    total: int
    skipped: int
    ran: int
    failed: int  # of those that ran


def run_sweep(sweep: Sweep, out: Path, *, executor: str = "local", jobs: int | None = None,
              address: str | None = None, retry_failed: bool = False,
              on_start: Callable[[int, int], None] | None = None,
              on_row: Callable[[dict[str, str]], None] | None = None,
              then: Callable[[Outcome], None] | None = None) -> Outcome:
    """Run what ``out`` lacks; ``on_start(todo, total)``, then ``on_row`` per finished run,
    and ``then(outcome)`` at the end (the report), all while holding the folder. Interrupted
    (KeyboardInterrupt), the rows so far are kept and the table is tidy."""
    if executor not in EXECUTORS:
        raise UserError(f"--executor: expected one of {', '.join(EXECUTORS)}, got {executor!r}")
    if jobs is not None and jobs < 1:
        raise UserError(f"--jobs: expected >= 1, got {jobs}")
    inputs = [sweep.source, sweep.base]
    check_folder("--out", out, inputs)
    if (out / MANIFEST).is_file():
        read_manifest(out)  # a sweep's, or refused: another tool's folder
    elif out.is_dir() and any(p.name not in (TABLE, LOCK) for p in out.iterdir()):
        raise UserError(f"--out {out}: expected a new or empty folder, or a sweep's results "
                        f"folder; found other files there "
                        f"({', '.join(sorted(p.name for p in out.iterdir())[:3])}), which its "
                        "report would overwrite; give another --out")
    check_outputs({f"--out (its {name})": out / name for name in (TABLE, MANIFEST)},
                  inputs)
    lock = lock_folder(out, "--out", "sweep")  # released at the end, or with the process
    try:
        outcome = _run(sweep, out, executor, jobs, address, retry_failed, on_start, on_row)
        if then is not None:
            then(outcome)
        return outcome
    finally:
        lock.close()


def _run(sweep: Sweep, out: Path, executor: str, jobs: int | None, address: str | None,
         retry_failed: bool, on_start: Callable[[int, int], None] | None,
         on_row: Callable[[dict[str, str]], None] | None) -> Outcome:
    results = Results.open(out, sweep)
    # runs kept without their log (made before keep_logs was set, or the log removed) again
    finished = results.finished(retry_failed, out / "logs" if sweep.keep_logs else None)
    # seed by seed: a sweep cut short has every grid cell on the same seeds
    seed_rank = {s: i for i, s in enumerate(dict.fromkeys(r.seed for r in sweep.runs))}
    todo = sorted((r for r in sweep.runs if r.run_id not in finished),
                  key=lambda r: (seed_rank[r.seed], r.repeat, r.index))
    results.drop({r.run_id for r in todo}, sweep)  # (a killed rerun leaves no row twice)
    results.write_manifest(sweep, {"version": __version__, "executor": executor,
                                   "updated": datetime.now(UTC).isoformat(timespec="seconds")})
    if on_start is not None:
        on_start(len(todo), len(sweep.runs))
    log_dir = str((out / "logs").resolve()) if sweep.keep_logs else None
    tasks: list[Task] = [(r, sweep.metrics, log_dir) for r in todo]
    by_id = {r.run_id: r for r in todo}
    n_jobs = jobs if jobs is not None else (os.cpu_count() or 1)
    rows = (run_local(tasks, min(n_jobs, max(len(tasks), 1))) if executor == "local"
            else run_ray(tasks, address, jobs))
    ran = failed = 0
    appender = results.appender()
    try:
        for raw in rows:
            row = _table_row(raw, by_id, results)
            appender.add(row)
            ran += 1
            failed += row["status"] != "ok"
            if on_row is not None:
                on_row(row)
    finally:
        appender.close()
        results.rewrite(sweep)
    return Outcome(len(sweep.runs), len(sweep.runs) - len(todo), ran, failed)


def _table_row(raw: Row, by_id: dict[str, Run], results: Results) -> dict[str, str]:
    run = by_id[raw["run_id"]]
    return row_text(raw, dict(run.values), run.seed, run.repeat, results.header)


__all__ = ["EXECUTORS", "Outcome", "run_sweep"]
