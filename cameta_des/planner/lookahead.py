"""Candidate routes searched ahead, in a worker process, for the trips a dispatch will ask for.

A robot's candidates are found without regard to the other robots (:mod:`.candidates`), so
when the engine dispatches a whole fleet at once (one-shot tasks) every robot's candidates are
known before its turn: a worker process searches them in dispatch order while the planner
agent (``cameta``, where PyTorch may use two threads or more) predicts the ETAs of the robots
before it, on the core that the agent's PyTorch operations leave idle (they run on one
thread; the recurrence in C takes both cores, and the worker, at the lowest scheduling
priority, yields them to it). The agent takes a robot's
routes from the worker when they are ready and searches them itself when they are not: the
same function on the same inputs, so the same routes either way.

The worker is forked, so it starts at once with the map and tiles it needs (no pickling, no
new interpreter); where processes cannot be forked, nothing is searched ahead.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import signal
import warnings
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from types import TracebackType

from ..engine.ports import Trip
from ..route import Route
from ..routing import Router
from ..tiles import TileGraph
from ..types import CellIndex
from .candidates import candidate_routes

_worker: tuple[Router, TileGraph, int, float] | None = None  # in the worker process


# signals held back from the fork until the worker has its own handlers (born with the
# run's, a ^C in between would interrupt its start)
_HELD = {signal.SIGINT, signal.SIGTERM, *((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ())}


def _start(router: Router, tiles: TileGraph, k: int, penalty: float) -> None:
    global _worker
    # the run's signal handlers are the run's: a ^C at the terminal or a hang-up (sent to the
    # worker too) is the run's to handle, and it stops the worker; a SIGTERM ends it at once
    for sig in _HELD - {signal.SIGTERM}:
        signal.signal(sig, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD)
    os.nice(19)  # the planner agent's threads first: the worker takes what they leave idle
    gc.freeze()  # what it inherited is the run's: never collected (finalized) here
    _worker = (router, tiles, k, penalty)


def _search(trips: Sequence[Trip]) -> list[list[Route]]:
    assert _worker is not None, "the pool's initializer sets up the worker"
    router, tiles, k, penalty = _worker
    return [candidate_routes(router, tiles, s, g, k, penalty) for s, g in trips]


class Lookahead:
    """The candidates of ``trips``, in order, searched by a worker process (a context
    manager: leaving it stops the worker). :meth:`take` hands out the next trip's."""

    MIN_TRIPS = 64  # fewer: not worth a process
    CHUNK = 16  # trips a request

    def __init__(self, router: Router, tiles: TileGraph, k: int, penalty: float,
                 trips: Sequence[Trip]) -> None:
        self.trips = list(trips)
        self._next = 0
        self._chunks: list[Future[list[list[Route]]] | None] = []
        self._pool: ProcessPoolExecutor | None = None
        forks = "fork" in multiprocessing.get_all_start_methods()
        if len(self.trips) < self.MIN_TRIPS or not forks:
            return
        try:  # (its queues need the system's semaphores)
            pool = ProcessPoolExecutor(1, multiprocessing.get_context("fork"),
                                       initializer=_start, initargs=(router, tiles, k, penalty))
        except OSError:  # none to be had: search in the agent, as without
            return
        with warnings.catch_warnings():  # (Python 3.12+: forking a process that has threads;
            # the worker runs no thread of its own and nothing of PyTorch's)
            warnings.simplefilter("ignore", DeprecationWarning)
            held = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)  # (the fork is here)
            try:
                self._chunks = [pool.submit(_search, self.trips[i:i + self.CHUNK])
                                for i in range(0, len(self.trips), self.CHUNK)]
            except OSError:  # no process to be had: the same (nothing kept of the chunks)
                pool.shutdown(wait=False, cancel_futures=True)
                return
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, held)
        self._pool = pool

    @property
    def working(self) -> bool:
        """Whether a worker is searching (or has searched) the trips ahead."""
        return self._pool is not None

    def take(self, start: CellIndex, goal: CellIndex) -> list[Route] | None:
        """The candidates of the next trip if it is ``(start, goal)`` and the worker has
        them ready; None if the caller must search them (a trip out of order ends the
        lookahead)."""
        i = self._next
        if i >= len(self.trips) or self.trips[i] != (start, goal):
            self.close()
            return None
        self._next += 1
        c, j = divmod(i, self.CHUNK)
        chunk = self._chunks[c] if c < len(self._chunks) else None
        if chunk is not None and (j == self.CHUNK - 1 or i == len(self.trips) - 1):
            self._chunks[c] = None  # its last trip: no longer needed (nor searched, if
            chunk.cancel()  # the worker has not begun it)
        if chunk is None or not chunk.done() or chunk.cancelled() or chunk.exception() is not None:
            return None
        return chunk.result()[j]

    def close(self) -> None:
        """Stop the worker at once (what it is searching is dropped; left to finish, its
        search would hold up the program's exit, e.g. after a signal)."""
        if self._pool is not None:
            workers = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            # Python 3.11's pool, broken by the workers' end, sets an error on every pending
            # future, a cancelled one too: its thread then dies with a traceback on stderr
            pending = getattr(self._pool, "_pending_work_items", None) or {}
            for key in [k for k, item in list(pending.items()) if item.future.cancelled()]:
                pending.pop(key, None)
            for proc in workers:  # no public way before Python 3.14's terminate_workers
                proc.terminate()
            self._pool = None
        self._chunks = []

    def __enter__(self) -> Lookahead:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


__all__ = ["Lookahead"]
