"""Running a sweep's runs: one run per task, on local processes or on a Ray cluster.

Either way a task is :func:`run_one` on one core (torch limited to one thread, so the numbers
do not depend on where a run lands), and a run that fails comes back as a row with its error:
it never stops the sweep.
"""

from __future__ import annotations

import os
import signal
import threading
import time
import traceback
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from ..errors import CametaError, PlacementError, UserError
from ..summary import figure
from .spec import Run

Row = dict[str, Any]


def run_one(run: Run, metrics: tuple[str, ...], log_dir: str | None) -> Row:
    """Run one scenario; the row holds its metrics, or ``status: error`` and the error."""
    _one_thread()
    from ..mcaplog import McapSink
    from ..runner import prepare, simulate
    from ..scenario import Scenario
    from ..summary import to_json

    t0 = time.perf_counter()
    row: Row = {"run_id": run.run_id, "status": "ok", "error": ""}
    log: McapSink | None = None
    try:
        scn = Scenario.model_validate(run.scenario)
        prep = prepare(scn)
        if log_dir is not None:
            log = McapSink(Path(log_dir) / f"{run.run_id}.mcap", scn, prep.grid, prep.tiles)
        result = simulate(scn, [log] if log is not None else [], prepared=prep)
        if log is not None:
            log.finish(result.summary)
            log.path.with_suffix(".json").write_text(to_json(result.summary), "utf-8")
        row.update({m: figure(result.summary, m) for m in metrics})
    except PlacementError as exc:  # named by the run's grid values, where its keys come from
        row.update(status="error", error=_message(exc, _values(run)))
    except (CametaError, MemoryError, RecursionError) as exc:
        row.update(status="error", error=_message(exc))
    except Exception as exc:  # a bug in a run is that run's failure, not the sweep's
        row.update(status="error", error=_message(exc) + " | " + _where(exc))
    finally:
        if log is not None:
            log.finish()
    row["run_wall_s"] = round(time.perf_counter() - t0, 3)
    return row


def _one_thread() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def _message(exc: BaseException, context: str = "") -> str:
    text = str(exc) if isinstance(exc, UserError) else f"{type(exc).__name__}: {exc}"
    return " ".join(f"{context}{text}".split())[:2000]


def _values(run: Run) -> str:
    """The run's grid values and seed, as a prefix: ``fleet.robots=900, seed 2: ``."""
    return run.label() + ": "


def _where(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    return f"at {Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else ""


Task = tuple[Run, tuple[str, ...], str | None]


def run_local(tasks: Iterable[Task], jobs: int) -> Iterator[Row]:
    """Rows as runs finish, on ``jobs`` worker processes (a worker that dies takes only its
    run with it: the pool is rebuilt and the sweep goes on)."""
    pending = list(tasks)
    pending.reverse()
    _tracker_deaf_to_hangups()
    ctx = get_context("spawn")  # no fork of a process that may hold torch threads
    while pending:
        broken = False
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_end_with,
                                 initargs=(os.getpid(),)) as pool:
            running: dict[Future[Row], Task] = {}
            try:
                while (pending or running) and not broken:
                    while pending and len(running) < jobs * 2:
                        task = pending.pop()
                        running[pool.submit(run_one, *task)] = task
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for fut in done:
                        task = running.pop(fut)
                        try:
                            yield fut.result()
                        except BrokenProcessPool:
                            broken = True
                            yield _crashed(task[0], "its worker process died")
                if broken:  # the others' futures are lost with the pool: run them again
                    pending.extend(t for t in running.values())
                    running.clear()
            except BaseException:  # interrupted: stop the runs in flight too
                workers = list((getattr(pool, "_processes", None) or {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for proc in workers:  # no public way before Python 3.14's terminate_workers
                    proc.terminate()
                raise


def _tracker_deaf_to_hangups() -> None:
    """multiprocessing's resource tracker (one process for the pools) is made deaf to SIGHUP
    as it is to SIGINT and SIGTERM: a closed terminal hangs up the whole process group, and a
    dead tracker fills the sweep's end with tracebacks. (It keeps the ignored signal.)"""
    from multiprocessing import resource_tracker

    if not hasattr(signal, "SIGHUP") or threading.current_thread() is not threading.main_thread():
        return
    old = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        resource_tracker.ensure_running()
    finally:
        signal.signal(signal.SIGHUP, old)


def _end_with(parent: int) -> None:
    """A worker ends within a second of the sweep's process, however that ended (SIGKILL
    included, where nothing can stop the workers): a thread watches its parent. SIGTERM ends
    a worker whatever its parent inherited (an ignored SIGTERM would outlive terminate())."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="cameta-parent-watch", daemon=True).start()


def run_ray(tasks: Iterable[Task], address: str | None, jobs: int | None) -> Iterator[Row]:
    """Rows as runs finish, one Ray task (one CPU) per run; ``address`` joins an existing
    cluster (``auto``: the one this machine belongs to), else Ray starts on this machine."""
    try:
        import ray
    except ImportError:
        raise UserError("--executor ray needs Ray: pip install 'cameta-des[ray]'") from None
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False}
        if address is not None:
            kwargs["address"] = address
        elif jobs is not None:
            kwargs["num_cpus"] = jobs
        stops = [s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None))
                 if s is not None]
        handlers = {s: signal.getsignal(s) for s in stops}
        try:
            ray.init(**kwargs)
            for s, handler in handlers.items():  # (Ray's own would end the sweep silently,
                signal.signal(s, handler)        # its agents left running)
        except Exception as exc:  # Ray's own error types vary by version
            where = f"--address {address}" if address is not None else "ray"
            raise UserError(f"{where}: cannot start or join a Ray cluster: "
                            f"{type(exc).__name__}: {exc}") from None
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_one)
        refs: dict[Any, Task] = {remote.remote(*t): t for t in tasks}
        while refs:  # (a short wait each time: a signal is handled within a second)
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
            if not ready:
                continue
            task = refs.pop(ready[0])
            try:
                yield ray.get(ready[0])
            except ray.exceptions.RayError as exc:
                yield _crashed(task[0], f"Ray: {type(exc).__name__}")
    finally:
        if started:
            ray.shutdown()


def _crashed(run: Run, why: str) -> Row:
    return {"run_id": run.run_id, "status": "error", "error": why, "run_wall_s": None}


__all__ = ["Row", "Task", "run_local", "run_one", "run_ray"]
