"""The ETA model: shapes and batching, fast inference equal to the trained model, the C hop
and recurrence equal to PyTorch, the model's options, and safe checkpoints."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from helpers import ROOT
from torch.nn import functional as F

from cameta_des.errors import UserError
from cameta_des.eta import fused
from cameta_des.eta.checkpoint import load_model, save_model
from cameta_des.eta.data import load_graph
from cameta_des.eta.graph import (
    EDGE_DIM,
)
from cameta_des.eta.model import DELAY_SCALE, EtaModel, mape
from cameta_des.eta.tensors import to_tensors
from cameta_des.eta.train import train


def test_labels_come_from_the_simulated_run(sample: object) -> None:
    g = sample
    assert g.eta_label is not None and g.eta_mask is not None  # type: ignore[attr-defined]
    goal = g.goal_edges()  # type: ignore[attr-defined]
    assert g.eta_mask[goal].all()  # type: ignore[attr-defined]
    known = g.eta_mask  # type: ignore[attr-defined]
    # nobody leaves a node before its naive time (the engine only slows robots down)
    assert (g.eta_label[known] >= g.eta_naive[known] - 1e-4).all()  # type: ignore[attr-defined]
    assert known.mean() > 0.8


def test_model_shapes_and_batching(sample: object, tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = EtaModel(method="dms").eval()
    g1 = sample
    g2 = load_graph(_saved(g1, tmp_path))  # the same graph, through the npz round trip
    g2.robot_prio = g2.robot_prio + 50.0  # and a different one
    single = [model(to_tensors([g]), teacher=False) for g in (g1, g2)]
    batched = model(to_tensors([g1, g2]), teacher=False)
    assert single[0].shape == (len(g1.eta_robot),)  # type: ignore[attr-defined]
    assert torch.allclose(torch.cat(single), batched, atol=1e-4)
    upd, robots = model.embed(to_tensors([g1]))
    assert upd.shape == (len(g1.eta_robot), 64) and robots.shape == (g1.robots, 3 * 64)
    naive = torch.from_numpy(g1.eta_naive).double()  # type: ignore[attr-defined]
    assert (single[0] >= naive - 1e-4).all()  # predicted delays are never negative


def test_edges_sorted_by_destination_as_a_stable_sort(sample: object) -> None:
    """HEAT's CSR order: every edge of a batch by destination, ties in edge order; radix on
    16-bit keys, robots taken as they come when in order, a full sort otherwise."""
    from cameta_des.eta.tensors import _by_destination

    t = to_tensors([sample, sample])  # type: ignore[list-item]
    assert torch.equal(t.csr_order, torch.argsort(t.edge_index[1], stable=True))
    rng = np.random.default_rng(0)
    for n_floor in (300, 70_000):  # the 16-bit radix and the wide keys
        to_floor = rng.integers(0, n_floor, 5000)
        to_robot = rng.integers(0, 40, 3000)  # out of order
        for robots in (to_robot, np.sort(to_robot)):
            dst = np.concatenate([to_floor, robots + n_floor])
            expected = np.argsort(dst, kind="stable")
            assert np.array_equal(_by_destination(to_floor, robots, n_floor), expected)


def test_edges_into_some_nodes_are_their_rows_of_the_csr(sample: object) -> None:
    """What HEAT reads for some nodes (the planner's changed ones), found from those nodes
    alone, is exactly their rows of the whole graph's CSR, in the order asked, whether found
    by PyTorch operations or in C; also where the eta edges do not come robot by robot (then
    read from the CSR itself)."""
    from dataclasses import replace

    g = sample
    mixed = np.random.default_rng(1).permutation(len(g.eta_robot))  # type: ignore[attr-defined]
    shuffled = replace(g, **{f: getattr(g, f)[mixed] for f in (  # type: ignore[call-overload]
        "eta_robot", "eta_node", "eta_step", "eta_dur", "eta_naive", "eta_label", "eta_mask")})
    rng = np.random.default_rng(0)
    for graphs in ([g, g], [shuffled]):
        t = to_tensors(graphs)  # type: ignore[arg-type]
        n = t.floors + t.robots
        rows = torch.from_numpy(rng.permutation(n)[: n // 3])  # floors and robots, any order
        crow, order, src, row = t.edges_into(rows)
        mine = [t.csr_order[t.csr_crow[v]:t.csr_crow[v + 1]] for v in rows.tolist()]
        assert torch.equal(crow[1:] - crow[:-1], torch.tensor([len(m) for m in mine]))
        assert torch.equal(order, torch.cat(mine))
        assert torch.equal(src, torch.index_select(t.edge_index[0], 0, order))
        assert row is not None and torch.equal(torch.index_select(rows, 0, row),
                                               torch.index_select(t.edge_index[1], 0, order))
        fast = t.edges_into(rows, with_row=False)  # (robot by robot: found in C, heat.c)
        assert (fast[3] is None) == (len(graphs) == 2)  # (shuffled: from the CSR, with rows)
        for mine_, theirs in zip(fast[:3], (crow, order, src), strict=True):
            assert torch.equal(mine_, theirs)


def test_fast_inference_is_the_trained_model(sample: object) -> None:
    """Inference computes HEAT per node (CSR products) and the GRU written out, longest route
    first; training runs PyG's HEATConv. Both must be the same function, and the decoder the
    plain GRUCell recurrence over each robot's route."""
    torch.manual_seed(1)
    model = EtaModel(method="dms")
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():  # some nodes alone, as the predictor asks
        rows = torch.tensor([0, 3, t.floors + 2, t.floors])
        assert torch.allclose(model.eval().nodes(t, rows), model.nodes(t)[rows], atol=1e-5)
    x = model.encode(t)
    n_assoc = int(t.edge_index.shape[1]) - 2 * int(t.eta_attr.shape[0])
    attr = torch.cat([t.eta_attr.new_zeros((n_assoc, EDGE_DIM)), t.eta_attr, t.eta_attr])
    with torch.no_grad():
        reference = model.conv(x, t.edge_index, t.node_type, t.edge_type, attr)
        assert torch.allclose(model.heat(t, model.node_terms(t)), reference, atol=1e-4)
        rows = torch.tensor([1, 2, t.floors + 1])  # a node's terms are its own
        assert torch.allclose(model.node_terms(t, rows).msg, model.node_terms(t).msg[rows],
                              atol=1e-6)
        model.train()
        trained = model(t, teacher=False)
        model.eval()
        fast = model(t, teacher=False)
        assert torch.allclose(fast, trained, atol=1e-3)
        upd, robots = model.embed(t)  # the recurrence as the paper writes it, one robot a row
        h = torch.tanh(model.h0(robots))
        delay = torch.zeros(t.seq.shape[0])
        out = torch.zeros(upd.shape[0])
        for k in range(t.seq.shape[1]):
            idx = t.seq[:, k]
            on = idx >= 0
            h_new = model.cell(torch.cat([upd[idx.clamp(min=0)], delay[:, None]], 1), h)
            step = F.softplus(model.head(h_new).squeeze(1))
            h = torch.where(on[:, None], h_new, h)
            delay = torch.where(on, delay + step, delay)
            out[idx[on]] = delay[on]
    expected = t.eta_naive + out.double() * DELAY_SCALE
    assert torch.allclose(fast, expected, atol=1e-3)


def _counted(name: str, source: str) -> tuple[Callable[..., None], list[object]]:
    """The model's kernel ``name`` (built from ``source``), wrapped to count its calls."""
    from cameta_des.eta import fused as model_module

    real = getattr(model_module, name)
    assert real is not None, f"{source} is not built: run `pip install -e .` again"
    calls: list[object] = []

    def counted(*args: Any) -> None:
        calls.append(args[0])
        real(*args)

    return counted, calls


def test_the_hop_in_c_is_the_pytorch_one(sample: object, monkeypatch: pytest.MonkeyPatch
                                          ) -> None:
    """Inference runs HEAT's hop in C (heat.c), every node or some nodes, as the planner asks;
    it gives :meth:`EtaModel.heat`'s PyTorch operations, the queue features' widths too (and
    without them in the messages); with
    autograd (training's gradients) the PyTorch operations run."""
    from cameta_des.eta import fused as model_module

    counted, calls = _counted("fused_hop", "heat.c")
    for queue, messages in (("none", True), ("local", True), ("network", True),
                            ("network", False)):
        torch.manual_seed(5)
        model = EtaModel(method="dms", queue=queue, queue_messages=messages).eval()
        t = to_tensors([sample], queue=queue)  # type: ignore[list-item]
        terms = model.node_terms(t)
        rows = torch.tensor([0, 3, 7, t.floors - 1, t.floors, t.floors + 5])
        for some in (None, rows):
            monkeypatch.setattr(model_module, "fused_hop", None)
            with torch.no_grad():
                slow = model.heat(t, terms, some)
            monkeypatch.setattr(model_module, "fused_hop", counted)
            with torch.no_grad():
                fast = model.heat(t, terms, some)
            assert fast.shape == slow.shape == (len(rows) if some is not None else
                                                t.floors + t.robots, model.heads * model.hidden)
            assert torch.allclose(fast, slow, atol=1e-5, rtol=1e-5)
            assert not torch.allclose(fast, torch.zeros_like(fast))
        assert model.heat(t, terms, rows).requires_grad  # with autograd: not in C
    assert len(calls) == 8  # two calls for each width


def test_decoder_taken_up_half_way_continues_the_recurrence(sample: object) -> None:
    """A robot taken up at step k of its route, from the GRU state and delay the decoder had
    after step k - 1, gives the same predictions from k on as the whole recurrence, and
    decodes only those steps (the predictor resumes robots so)."""
    from cameta_des.eta.terms import Resume

    torch.manual_seed(4)
    model = EtaModel(method="dms").eval()
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():
        whole = model.decode(t, teacher=False)
        state = whole.state.new_empty((len(t.eta_naive), model.hidden))
        delay = whole.delay.new_empty(len(t.eta_naive))
        state[whole.edges], delay[whole.edges] = whole.state, whole.delay
        lengths = (t.seq >= 0).sum(1)
        robots = torch.arange(0, t.seq.shape[0], 3)  # every third robot, taken up at
        begin = torch.minimum(torch.arange(len(robots)) % 5, lengths[robots] - 1)  # 0..4
        before = t.seq[robots, (begin - 1).clamp(min=0)]
        later = (begin > 0)[:, None]
        resume = Resume(begin, torch.where(later, state[before], 0.0),
                        torch.where(later[:, 0], delay[before], 0.0))
        part = model.decode(t, teacher=False, robots=robots, resume=resume)
    assert int(begin.max()) == 4 and len(part.edges) == int((lengths[robots] - begin).sum())
    steps = torch.arange(t.seq.shape[1])
    mine = t.seq[robots][steps[None, :] >= begin[:, None]]
    mine = mine[mine >= 0]
    assert set(part.edges.tolist()) == set(mine.tolist())  # only the steps from begin on
    assert torch.allclose(part.out[mine], whole.out[mine], atol=1e-4)
    skipped = torch.ones(len(t.eta_naive), dtype=torch.bool)
    skipped[mine] = False
    assert torch.equal(part.out[skipped], t.eta_naive[skipped])  # the rest: naive
    at = {int(e): i for i, e in enumerate(whole.edges)}
    assert torch.allclose(part.state, whole.state[[at[int(e)] for e in part.edges]], atol=1e-5)


def _recurrences(seed: int, width: int = 64) -> tuple[EtaModel, list[dict[str, Any]]]:
    """A model and ragged recurrences for it (robots longest first, some of them one step
    long; a batch too small to share out and one large enough), on eta edges of random
    attributes, robots and nodes."""
    from types import SimpleNamespace

    torch.manual_seed(seed)
    model = EtaModel(method="ims", hidden=width).eval()
    cases = []
    for robots, longest in ((5, 3), (200, 40), (1200, 25)):
        lengths = torch.randint(1, longest + 1, (robots,)).sort(descending=True).values
        count = torch.bincount(lengths, minlength=longest + 1)
        active = count.flip(0).cumsum(0).flip(0)[1:].tolist()
        rows, floors, n_eta = int(lengths.sum()), 50, int(lengths.sum()) + 7
        t = SimpleNamespace(eta_attr=torch.rand(n_eta, 5), floors=floors,
                            eta_robot=torch.randint(0, robots, (n_eta,)),
                            eta_node=torch.randint(0, floors, (n_eta,)))
        cases.append({"t": t, "h": torch.randn(floors + robots, 3 * width),
                      "edges": torch.randperm(n_eta)[:rows],
                      "state": torch.tanh(torch.randn(robots, width)),
                      "delay": torch.rand(robots), "active": active,
                      "fed": (torch.rand(rows), torch.rand(rows) < 0.5)})
    return model, cases


def _fused(model: EtaModel, case: dict[str, Any], fed: Any
           ) -> tuple[torch.Tensor, torch.Tensor]:
    with torch.no_grad():
        up = model.updater_parts(case["h"], case["t"].floors)
        return fused.recur(model.cell, model.head, model.edge_layers(), up, case["t"],
                           case["edges"], case["state"], case["delay"], case["active"], fed,
                           torch.get_num_threads())


def test_the_fused_recurrence_is_the_pytorch_one() -> None:
    """The decoder's recurrence in C (gru.c, what inference runs: the edge updater, then the
    GRU cell's steps) gives the PyTorch modules' states and delays, with and without the
    actual delays fed back (IMS), at the shipped width and another."""
    from cameta_des.eta.fused import fused_recur

    assert fused_recur is not None, "gru.c is not built: run `pip install -e .` again"
    for width in (64, 24):
        model, cases = _recurrences(1, width)
        w_in = model.cell.weight_ih[:, :width].T
        for case in cases:
            for fed in (None, case["fed"]):
                fast = _fused(model, case, fed)
                with torch.no_grad():
                    upd = model.edges(case["t"], case["h"], case["edges"])
                    slow = model._recur(torch.addmm(model.cell.bias_ih, upd, w_in),
                                        case["state"], case["delay"], case["active"], fed)
                assert torch.allclose(fast[0], slow[0], atol=1e-5)
                assert torch.allclose(fast[1], slow[1], atol=1e-5, rtol=1e-5)
        assert not torch.allclose(_fused(model, case, case["fed"])[1],
                                  _fused(model, case, None)[1])  # what is fed back matters


def test_the_fused_recurrence_is_the_same_on_any_number_of_threads() -> None:
    """gru.c shares the robots out among threads: every robot is decoded, by the same
    arithmetic, however many there are (a row missed would keep whatever its memory held)."""
    model, cases = _recurrences(2)
    before = torch.get_num_threads()
    runs = []
    try:
        for threads in (1, 2, 3):
            torch.set_num_threads(threads)
            runs.append(_fused(model, cases[-1], None))
    finally:
        torch.set_num_threads(before)
    for states, delays in runs:
        assert torch.equal(states, runs[0][0]) and torch.equal(delays, runs[0][1])


def test_inference_decodes_in_c_and_training_in_pytorch(sample: object,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """Without autograd (inference: the planner, eval) the decoder runs gru.c; with it
    (training) the PyTorch modules, whose gradients it needs."""
    from cameta_des.eta import fused as model_module

    counted, calls = _counted("fused_recur", "gru.c")
    monkeypatch.setattr(model_module, "fused_recur", counted)
    model = EtaModel(method="dms").eval()
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():
        fast = model(t, teacher=False)
    assert len(calls) == 1
    slow = model(t, teacher=False)
    assert len(calls) == 1 and slow.requires_grad
    assert torch.allclose(fast, slow.detach(), atol=1e-3)


def _saved(g: object, tmp_path: Path) -> Path:
    from cameta_des.eta.data import save_graph

    path = tmp_path / "g.npz"
    save_graph(g, path)  # type: ignore[arg-type]
    return path


def test_ims_feeds_back_actual_delays(sample: object) -> None:
    torch.manual_seed(0)
    model = EtaModel(method="ims")
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():
        taught = model(t, teacher=True)
        free = model(t, teacher=False)
    assert not torch.allclose(taught, free)
    assert t.label is not None and t.mask is not None
    assert float(mape(taught, t.label, t.mask)) >= 0.0


def _saved_and_loaded(model: EtaModel, path: Path) -> EtaModel:
    save_model(model, path)
    return load_model(path)


def test_a_model_without_route_load_ignores_it_and_loads_back(sample: object, tiny: Path,
                                                            tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = _saved_and_loaded(EtaModel(route_load=False), tmp_path / "m.pt")
    assert not model.route_load and model.enc_robot[0].in_features == 2
    t = to_tensors([sample])  # type: ignore[list-item]
    with torch.no_grad():
        before = model(t, teacher=False)
        t.x_robot[:, 1] += 1.0  # another route load: nothing changes
        assert torch.equal(model(t, teacher=False), before)
        t.x_robot[:, 2] += 1.0  # another density: predictions change
        assert not torch.equal(model(t, teacher=False), before)
    state = tmp_path / "run.pt"  # a run resumed with the other setting is refused
    torch.save({"config": model.config(), "state_dict": {}}, state.with_name("run.pt.state"))
    with pytest.raises(UserError, match="a run with --no-route-load"):
        train(tiny, state, "dms", epochs=1, resume=True, log=lambda s: None)


def test_a_model_with_the_queue_features_reads_them_and_loads_back(sample: object, tiny: Path,
                                                                 tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = _saved_and_loaded(EtaModel(queue="local"), tmp_path / "q.pt")
    assert model.queue == "local" and model.enc_eta[0].in_features == EDGE_DIM + 2
    t = to_tensors([sample], queue="local")  # type: ignore[list-item]
    assert t.eta_attr[:, EDGE_DIM:].any()  # the sample queues somewhere
    with torch.no_grad():
        before = model(t, teacher=False)
        t.eta_attr[:, EDGE_DIM:] += 0.5  # other waits: other predictions
        assert not torch.equal(model(t, teacher=False), before)
    old = tmp_path / "old.pt"  # a checkpoint from before the queue features: without them
    save_model(EtaModel(), old)
    blob = torch.load(old, weights_only=True)
    del blob["config"]["queue"]
    torch.save(blob, old)
    assert load_model(old).queue == "none"
    blob["config"]["queue"] = True  # one from before the network: True, the waits at a node
    torch.save(blob, old)
    with pytest.raises(UserError, match="another version of the ETA model's inputs"):
        load_model(old)  # (read as "local": two more edge features than its weights have)
    blob["config"]["queue"] = "rounds"  # a kind this version does not know
    torch.save(blob, old)
    with pytest.raises(UserError,
                       match="expected one of none, local, network, replay, network-replay, "
                             "replay-cell, detour-cell, found 'rounds'"):
        load_model(old)
    state = tmp_path / "run.pt"  # a run resumed without the queue features is refused
    torch.save({"config": model.config(), "state_dict": {}}, state.with_name("run.pt.state"))
    with pytest.raises(UserError, match="a run with --queue local; resume it with --queue local"):
        train(tiny, state, "dms", epochs=1, resume=True, log=lambda s: None)


def test_queue_features_kept_out_of_the_messages_reach_only_the_decoder(
        sample: object, tiny: Path, tmp_path: Path) -> None:
    """``queue_messages=False``: HEAT's messages read the edge attributes without the queue
    features (the node outputs do not move with them; the predictions do), in training's
    PyG layer and inference's hop alike; the setting loads back and a resumed run keeps it."""
    torch.manual_seed(3)
    model = _saved_and_loaded(EtaModel(queue="network", queue_messages=False), tmp_path / "n.pt")
    assert not model.queue_messages and model.message_cols == EDGE_DIM
    assert model.enc_eta[0].in_features == EDGE_DIM + 4  # the decoder's side reads them
    t = to_tensors([sample], queue="network")  # type: ignore[list-item]
    assert t.eta_attr[:, EDGE_DIM:].any()  # the sample queues somewhere
    with torch.no_grad():
        nodes, before = model.nodes(t), model(t, teacher=False)
        model.train()
        assert torch.allclose(model.nodes(t), nodes, atol=1e-4)  # PyG's layer: the same
        assert torch.allclose(model(t, teacher=False), before, atol=1e-3)
        model.eval()
        t.eta_attr[:, EDGE_DIM:] += 0.5  # other queue features
        assert torch.equal(model.nodes(t), nodes)
        assert not torch.allclose(model(t, teacher=False), before, atol=1e-3)
    assert EtaModel(queue="none", queue_messages=False).queue_messages  # nothing to keep out
    state = tmp_path / "run.pt"  # a run resumed with the queue features in the messages
    torch.save({"config": model.config(), "state_dict": {}}, state.with_name("run.pt.state"))
    with pytest.raises(UserError, match="resume it with --no-queue-messages"):
        train(tiny, state, "dms", epochs=1, resume=True, queue="network", log=lambda s: None)


def test_checkpoint_loading_rejects_a_pickled_module(tmp_path: Path) -> None:
    model = EtaModel()
    good = tmp_path / "good.pt"
    save_model(model, good)
    loaded = load_model(good)
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(),
                                                 loaded.state_dict().values(), strict=True))
    bad = tmp_path / "bad.pt"
    torch.save(model, bad)  # the whole module, pickled: code, not weights
    with pytest.raises(UserError, match=r"not a cameta-des checkpoint.*pickled objects"):
        load_model(bad)
    text = tmp_path / "notes.pt"
    text.write_text("not weights")
    with pytest.raises(UserError, match=r"not a cameta-des checkpoint.*not a PyTorch file"):
        load_model(text)
    with pytest.raises(UserError, match="no such checkpoint"):
        load_model(tmp_path / "missing.pt")


def test_building_a_model_leaves_no_file_in_the_temporary_folder(tmp_path: Path) -> None:
    # PyG writes the layer's rendered ``propagate`` to a file there and keeps it; a model
    # built in a fresh process must still predict once its file is gone
    code = ("from cameta_des.eta.model import EtaModel\n"
            "from cameta_des.eta.graph import StaticLayer, build_graph\n"
            "from cameta_des.eta.tensors import to_tensors\n"
            "from types import SimpleNamespace\n"
            "import numpy as np\n"
            "static = StaticLayer(np.ones((3, 10), np.float32),\n"
            "                     np.array([[0, 1, 1, 2], [1, 0, 2, 1]]))\n"
            "route = SimpleNamespace(nodes=[0, 1, 2], node_cost=[0.0, 4.0, 4.0])\n"
            "t = to_tensors([build_graph(static, [route], [1.0])])\n"
            "print(EtaModel().eval()(t).shape[0])\n")
    env = dict(os.environ, TMPDIR=str(tmp_path))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["3"]
    assert list(tmp_path.iterdir()) == []


def test_checkpoint_shapes_and_config_are_checked_before_the_model_is_made(
        tmp_path: Path) -> None:
    """A config asking for a huge model, a weight of another shape, a config that is not one,
    code in a pickle of any protocol: each one clear error, nothing allocated first."""
    import os
    import pickle
    import resource

    good = tmp_path / "good.pt"
    save_model(EtaModel(hidden=8), good)
    blob = torch.load(good, weights_only=True)

    def refused(name: str, change: Any, message: str) -> None:
        b = {"config": dict(blob["config"]), "state_dict": dict(blob["state_dict"])}
        change(b)
        path = tmp_path / name
        torch.save(b, path)
        with pytest.raises(UserError, match=message):
            load_model(path)

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    refused("huge.pt", lambda b: b["config"].update(hidden=20_000),
            r"config.hidden: expected an integer from 1 to 4096, found 20000")
    refused("wide.pt", lambda b: b["config"].update(hidden=4000),
            r"state_dict.enc_floor.0.weight: expected shape \[4000, 10\] for its config, "
            r"found shape \[8, 10\]")
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss < 200_000  # kB: no model
    refused("heads.pt", lambda b: b["config"].update(heads="3"), "config.heads: expected an")
    refused("method.pt", lambda b: b["config"].update(method="xyz"), "method must be 'dms'")
    refused("gone.pt", lambda b: b["state_dict"].pop("head.bias"),
            "state_dict.head.bias: expected shape .* found missing")
    refused("extra.pt", lambda b: b["state_dict"].update(spare=torch.zeros(1)),
            "state_dict.spare: a weight this version's ETA model does not have")
    refused("unknown.pt", lambda b: b["config"].update(dropout=0.1),
            "config.dropout: a setting this version's ETA model does not have")
    refused("sparse.pt", lambda b: b["state_dict"].update(
        {"head.bias": b["state_dict"]["head.bias"].to_sparse()}),
        "state_dict.head.bias: expected shape .* found a sparse_coo tensor")

    def diverged(b: dict[str, Any]) -> None:
        b["state_dict"]["head.bias"] = torch.full_like(b["state_dict"]["head.bias"], math.nan)

    refused("nan.pt", diverged, "state_dict.head.bias: expected finite weights")
    refused("huge64.pt", lambda b: b["state_dict"].update(  # (finite as float64 only)
        {"head.bias": torch.full_like(b["state_dict"]["head.bias"], 1e300, dtype=torch.float64)}),
        r"state_dict.head.bias: expected finite weights \(as 32-bit floats\)")
    for dtype in (torch.complex64, torch.int64, torch.bool):
        refused(f"{dtype}.pt", lambda b, d=dtype: b["state_dict"].update(
            {"head.bias": b["state_dict"]["head.bias"].to(d)}),
            f"state_dict.head.bias: expected float weights, found {str(dtype)[6:]}")

    class Code:
        def __reduce__(self) -> tuple[Any, ...]:
            return (os.system, (f"touch {tmp_path / 'ran'}",))

    for protocol in (2, 4):
        evil = tmp_path / f"evil{protocol}.pt"
        evil.write_bytes(pickle.dumps(Code(), protocol=protocol))
        with pytest.raises(UserError, match="it holds pickled objects or code"):
            load_model(evil)
    assert not (tmp_path / "ran").exists()
    with pytest.raises(UserError, match="expected a checkpoint file, found a folder"):
        load_model(tmp_path)
