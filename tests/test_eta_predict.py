"""The planner's question: a fleet's ETAs under each candidate route, equal to full passes,
decoding only what changes."""

from __future__ import annotations

import platform
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
import torch

from cameta_des.eta.features import features
from cameta_des.eta.graph import (
    EDGE_DIM,
    StaticLayer,
    build_graph,
)
from cameta_des.eta.model import EtaModel
from cameta_des.eta.tensors import to_tensors


@pytest.mark.parametrize(("route_load", "queue", "messages", "n"), [
    (True, "none", True, 150), (False, "none", True, 150), (False, "local", True, 150),
    (False, "network", True, 150), (False, "network", False, 300),
    (False, "replay", False, 300)])
def test_predictor_equals_full_passes_and_decodes_only_what_changes(
        route_load: bool, queue: str, messages: bool, n: int) -> None:
    """The planner's predictor: four candidates for one robot in one batch, decoding only the
    robots a candidate can reach, give the same ETAs as a full pass per candidate; after a
    commit, the next robot's prediction starts from the committed fleet's and still agrees.
    A model without the robots' route load reaches fewer robots, and is as exact; so is one
    that reads the queue features, and one whose messages do not carry them (it decodes
    fewer edges than one whose messages do; 300 robots: a candidate there delays robots that
    delay others, away from its route, and only the decoder sees it)."""
    from cameta_des.bench import standard_scenario
    from cameta_des.eta.features import features_swapped
    from cameta_des.eta.graph import with_robot
    from cameta_des.eta.predict import EtaPredictor
    from cameta_des.planner.candidates import candidate_routes
    from cameta_des.runner import prepare
    from cameta_des.scenario import scenario_from_dict

    prep = prepare(scenario_from_dict(standard_scenario(n, 40, 2)))
    torch.manual_seed(2)
    def strong(model: EtaModel) -> EtaModel:
        with torch.no_grad():  # robot features that matter: a missed change shows
            model.enc_robot[0].weight.mul_(50.0)
            model.enc_eta[0].weight[:, 5:].mul_(50.0)  # and so do the queue's
        return model

    model = strong(EtaModel(route_load=route_load, queue=queue, queue_messages=messages).eval())
    static = StaticLayer.of(prep.tiles)
    routes = list(prep.routes)
    prio = [-r.cost for r in routes]

    def detours(i: int) -> list[object]:
        out = candidate_routes(prep.router, prep.tiles, routes[i].cells[0], routes[i].cells[-1],
                               4)
        assert len(out) == 4 and out[0].nodes == routes[i].nodes
        return out  # type: ignore[return-value]

    def full(ids: list[int], fleet: dict[int, object], cand: object, p: float) -> np.ndarray:
        legs = [fleet[i] for i in ids]
        g = with_robot(build_graph(static, legs, [prio[i] for i in ids]), cand, p)  # type: ignore[arg-type]
        g.fleet = n
        with torch.no_grad():
            return model(to_tensors([g], queue=queue), teacher=False).numpy()[g.goal_edges()]

    predictor = EtaPredictor(model, static)
    cands = detours(n - 2)
    base = build_graph(static, routes[:n - 2], prio[:n - 2])
    first = with_robot(base, cands[0], prio[n - 2])  # type: ignore[arg-type]
    common = len(base.eta_node)
    for cand in cands:  # a candidate's features, counted again only where it goes
        g = with_robot(base, cand, prio[n - 2])  # type: ignore[arg-type]
        slow = features(g, queue)
        for ref in (base, first):  # from the fleet without the robot, or with it elsewhere
            fast = features_swapped(features(ref, queue)[0], ref, g, common, queue=queue)
            assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])
        # somebody queues: the queue features are put to the test
        assert queue == "none" or slow[0][:, EDGE_DIM:].any()
    # the last robot but one is dispatched, the others (the last still on its shortest
    # route) in id order
    others = [i for i in range(n) if i != n - 2]
    got = predictor.predict([routes[i] for i in others], [prio[i] for i in others], cands,
                            prio[n - 2], fleet=n, ids=others, robot_id=n - 2)
    assert got.arrival.shape == (4, n) and not got.base_reused
    assert got.decoded[0] == n and min(got.decoded[1:]) < n  # some out of reach
    assert got.decoded_edges[0] == sum(len(routes[i].nodes) for i in others) + len(cands[0].nodes)
    if not route_load:  # the same question to a model with it: more robots within reach
        torch.manual_seed(2)
        wide = EtaPredictor(EtaModel().eval(), static).predict(
            [routes[i] for i in others], [prio[i] for i in others], cands, prio[n - 2],
            fleet=n, ids=others, robot_id=n - 2)
        assert sum(got.decoded[1:]) < sum(wide.decoded[1:])
    if not messages:  # the same question to a model whose messages carry the queue features
        torch.manual_seed(2)
        loud = EtaPredictor(strong(EtaModel(route_load=False, queue=queue).eval()),
                            static).predict([routes[i] for i in others],
                                            [prio[i] for i in others], cands, prio[n - 2],
                                            fleet=n, ids=others, robot_id=n - 2)
        assert sum(got.decoded_edges[1:]) < sum(loud.decoded_edges[1:])
    start = dict(enumerate(routes))
    for c, cand in enumerate(cands):
        expected = full(others, start, cand, prio[n - 2])
        assert np.allclose(got.arrival[c], expected, atol=1e-3)
        assert got.naive[c, -1] == pytest.approx(cand.cost)  # type: ignore[attr-defined]
    predictor.commit(2)  # robot n - 2 goes on its third candidate; robot n - 1 is next
    fleet = {**{i: routes[i] for i in range(n)}, n - 2: cands[2]}
    others = list(range(n - 1))
    nxt = detours(n - 1)
    again = predictor.predict([fleet[i] for i in others], [prio[i] for i in others], nxt,
                              prio[n - 1], fleet=n, ids=others, robot_id=n - 1)
    assert again.base_reused and again.decoded[0] == 0  # the committed fleet, rearranged
    for c, cand in enumerate(nxt):
        expected = full(others, fleet, cand, prio[n - 1])
        assert np.allclose(again.arrival[c], expected, atol=1e-3)
    predictor.commit(0)  # robot n - 1 on its first candidate; then robot 7 changes its route
    other = candidate_routes(prep.router, prep.tiles, routes[7].cells[0], routes[7].cells[-1], 2)
    assert other[1].nodes != routes[7].nodes
    fleet = {**fleet, n - 1: nxt[0], 7: other[1]}
    others = [i for i in range(n) if i != n - 2]
    changed = predictor.predict([fleet[i] for i in others], [prio[i] for i in others],
                                [cands[2]], prio[n - 2], fleet=n, ids=others, robot_id=n - 2)
    assert not changed.base_reused and changed.decoded[0] == n  # not the committed fleet
    assert np.allclose(changed.arrival[0], full(others, fleet, cands[2], prio[n - 2]), atol=1e-3)


def test_a_prediction_runs_pytorch_on_one_thread_and_its_recurrence_on_all(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The planner's predictor runs PyTorch's operations on one thread and gives PyTorch's
    threads to the recurrence in C, then hands them back to PyTorch (also when it fails)."""
    from cameta_des.bench import standard_scenario
    from cameta_des.eta import fused as model_module
    from cameta_des.eta.predict import EtaPredictor
    from cameta_des.planner.candidates import candidate_routes
    from cameta_des.runner import prepare
    from cameta_des.scenario import scenario_from_dict

    real = model_module.fused_recur
    assert real is not None, "gru.c is not built: run `pip install -e .` again"
    seen: list[tuple[int, int]] = []

    def watched(*args: Any) -> None:
        seen.append((torch.get_num_threads(), args[-1]))  # PyTorch's, the recurrence's
        real(*args)

    monkeypatch.setattr(model_module, "fused_recur", watched)
    prep = prepare(scenario_from_dict(standard_scenario(60, 30, 3)))
    routes = list(prep.routes)
    prio = [-r.cost for r in routes]
    cands = candidate_routes(prep.router, prep.tiles, routes[0].cells[0], routes[0].cells[-1], 3)
    predictor = EtaPredictor(EtaModel().eval(), StaticLayer.of(prep.tiles))
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(3)
        predictor.predict(routes[1:], prio[1:], cands, prio[0])
        assert seen and all(s == (1, 3) for s in seen)
        assert torch.get_num_threads() == 3  # handed back
        with pytest.raises(IndexError):
            predictor.predict(routes[1:], prio[1:], [], prio[0])  # no candidate: it fails
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc",
                    reason="the predictor tunes glibc's malloc (mallopt): Linux with glibc only")
def test_freed_tensor_memory_is_reused_without_page_faults() -> None:
    """The predictor sets glibc's malloc to keep freed blocks: tensors made and freed over and
    over touch fresh pages only the first time (by default every ~5 MB tensor is mapped anew)."""
    code = """
import resource, torch
from cameta_des.eta.predict import EtaPredictor
from cameta_des.eta.model import EtaModel
from cameta_des.eta.graph import StaticLayer
import numpy as np
EtaPredictor(EtaModel(), StaticLayer(np.zeros((1, 10), np.float32), np.zeros((2, 0), np.int64)))
torch.ones(1)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    held = [torch.ones(1_250_000 + 1000 * k) for k in range(20)]
    del held
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    pages = 20 * 1_260_000 * 4 // 4096  # one round of tensors
    assert int(out.stdout) < 2 * pages  # the first round only (about 20 x that by default)
