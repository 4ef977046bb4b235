"""Candidate routes searched ahead by a worker process (cameta_des.planner.lookahead)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from helpers import ROOT, run_checked

from cameta_des import records as R
from cameta_des.planner.candidates import candidate_routes
from cameta_des.planner.lookahead import Lookahead
from cameta_des.route import Route
from cameta_des.runner import Prepared, prepare
from cameta_des.scenario import load_scenario


def _demo_trips(n: int) -> tuple[Prepared, list[tuple[int, int]]]:
    prep = prepare(load_scenario(ROOT / "scenarios" / "demo.yaml"))
    rng = np.random.default_rng(3)
    free = prep.grid.n_free
    trips = [(int(a), int(b)) for a, b in rng.integers(0, free, size=(n, 2))]
    return prep, trips


def _same(a: list[Route], b: list[Route]) -> bool:
    return [(r.cells, r.nodes, r.node_cost, r.cost) for r in a] == [
        (r.cells, r.nodes, r.node_cost, r.cost) for r in b]


def test_the_worker_hands_out_the_routes_the_agent_would_search(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(Lookahead, "MIN_TRIPS", 1)
    prep, trips = _demo_trips(40)
    with Lookahead(prep.router, prep.tiles, 4, 1.0, trips) as look:
        for chunk in look._chunks:  # wait for the worker: every trip's routes are ready
            assert chunk is not None
            chunk.result(timeout=60)
        for start, goal in trips:
            ready = look.take(start, goal)
            assert ready is not None  # from the worker, not searched here
            assert _same(ready, candidate_routes(prep.router, prep.tiles, start, goal, 4, 1.0))
        assert look.take(*trips[0]) is None  # past the last trip: nothing more


def test_a_trip_out_of_order_or_a_small_fleet_gets_nothing_from_a_worker(
        monkeypatch: pytest.MonkeyPatch) -> None:
    prep, trips = _demo_trips(20)
    with Lookahead(prep.router, prep.tiles, 4, 1.0, trips) as look:
        assert not look.working  # fewer than MIN_TRIPS: no process started
        assert look.take(*trips[0]) is None
    monkeypatch.setattr(Lookahead, "MIN_TRIPS", 1)
    with Lookahead(prep.router, prep.tiles, 4, 1.0, trips) as look:
        assert look.working
        assert look.take(*trips[1]) is None  # not the next trip: the lookahead ends
        assert not look.working
        assert look.take(*trips[0]) is None


def test_without_a_process_to_be_had_the_agent_searches_itself(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """No semaphores or no fork (a sandbox): no worker, and every trip left to the agent."""
    from cameta_des.planner import lookahead

    def refused(*args: object, **kwargs: object) -> None:
        raise PermissionError("no semaphores here")

    monkeypatch.setattr(Lookahead, "MIN_TRIPS", 1)
    monkeypatch.setattr(lookahead, "ProcessPoolExecutor", refused)
    prep, trips = _demo_trips(20)
    with Lookahead(prep.router, prep.tiles, 4, 1.0, trips) as look:
        assert not look.working
        assert all(look.take(*trip) is None for trip in trips)


def test_a_one_shot_run_decides_the_same_with_its_candidates_searched_ahead(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """`cameta` takes a one-shot fleet's candidates from the worker, and decides as it does
    searching them itself; a run that gives PyTorch one thread (a sweep's) starts none."""
    scn = load_scenario(ROOT / "scenarios" / "demo.yaml", ["planner.kind=cameta"])

    def decisions() -> list[tuple[object, ...]]:
        _, records, report = run_checked(scn)
        assert report.arrived == report.robots
        return [(d.robot, d.routes, d.path_cost, d.eta_s, d.cost, d.chosen)
                for d in records if isinstance(d, R.Decision)]

    alone = decisions()  # demo's 60 robots: under MIN_TRIPS, searched by the agent
    monkeypatch.setattr(Lookahead, "MIN_TRIPS", 1)
    taken: list[bool] = []
    real_take = Lookahead.take

    def take(self: Lookahead, start: int, goal: int) -> list[Route] | None:
        for chunk in self._chunks:  # (waits for the worker: every trip's routes from it)
            if chunk is not None:
                chunk.result(timeout=60)
        ready = real_take(self, start, goal)
        taken.append(ready is not None)
        return ready

    monkeypatch.setattr(Lookahead, "take", take)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        assert decisions() == alone
        assert len(taken) == len(alone) and all(taken)
        torch.set_num_threads(1)
        taken.clear()
        assert decisions() == alone and not taken
    finally:
        torch.set_num_threads(before)


def test_what_the_run_printed_before_the_worker_comes_out_once() -> None:
    """The worker is a fork of the run and flushes the output streams it inherited as it
    exits: what they held unwritten when it started must not come out twice (multiprocessing
    flushes them before it forks)."""
    script = f"""
import sys
sys.path.insert(0, {str(ROOT / "tests")!r})
from test_lookahead import _demo_trips
from cameta_des.planner.lookahead import Lookahead
Lookahead.MIN_TRIPS = 1
prep, trips = _demo_trips(20)
print("before the worker", end=" ")  # stdout to a pipe: held in its buffer
with Lookahead(prep.router, prep.tiles, 4, 1.0, trips) as look:
    for chunk in look._chunks:
        chunk.result(timeout=60)
print("after")
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert out.count("before the worker") == 1 and out.endswith("after\n")
