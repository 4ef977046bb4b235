"""The Lab and training end to end: datasets split by map, damaged or resumed; a tiny
training that lowers the loss, resumes and averages; eval's table."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from helpers import ROOT

from cameta_des.errors import UserError
from cameta_des.eta.checkpoint import load_model, save_model
from cameta_des.eta.data import load_graph, read_manifest, samples
from cameta_des.eta.evaluate import table
from cameta_des.eta.model import EtaModel
from cameta_des.eta.tensors import to_tensors
from cameta_des.eta.train import train
from cameta_des.lab.dataset import generate, plan_specs
from cameta_des.movingai import load_map


def cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``cameta-des ARGS`` in a fresh process, from the repository root."""
    return subprocess.run([sys.executable, "-m", "cameta_des.cli.main", *args],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)


def test_dataset_is_split_by_map_and_reproducible(tiny: Path, tmp_path: Path) -> None:
    manifest = read_manifest(tiny)
    rows = manifest["samples"]
    assert len(rows) == 4 and {r["robots"] for r in rows} == {150}
    by_map: dict[int, set[str]] = {}
    for r in rows:
        by_map.setdefault(r["map_id"], set()).add(r["split"])
    assert all(len(s) == 1 for s in by_map.values())
    again = tmp_path / "again"
    generate(again, plan_specs(1, (150,), 5), 5, jobs=1)
    first = read_manifest(again)["samples"][0]["file"]
    a, b = load_graph(tiny / first), load_graph(again / first)
    assert np.array_equal(a.eta_label, b.eta_label, equal_nan=True)  # type: ignore[arg-type]
    assert not any(p.suffix == ".pkl" for p in tiny.iterdir())


def _flipped(data: bytes) -> bytes:
    """The bytes with 64 of the middle ones inverted."""
    mid = len(data) // 2
    return data[:mid] + bytes(b ^ 0xFF for b in data[mid:mid + 64]) + data[mid + 64:]


def test_a_damaged_dataset_is_named_not_a_crash(tiny: Path, tmp_path: Path) -> None:
    """A manifest that is not one, a sample without its split, a file outside the folder, a
    truncated or junk sample: each one clear error (train, eval); resuming makes a damaged
    sample again."""
    import shutil

    manifest = json.loads((tiny / "manifest.json").read_text())
    first = manifest["samples"][0]

    def damaged(name: str, text: str | None = None, sample: bytes | None = None) -> Path:
        folder = tmp_path / name
        shutil.copytree(tiny, folder)
        if text is not None:
            (folder / "manifest.json").write_text(text)
        if sample is not None:
            (folder / first["file"]).write_bytes(sample)
        return folder

    cases = [
        (damaged("notjson", "{"), "manifest.json: not a readable manifest"),
        (damaged("list", "[1, 2]"), "manifest.json: samples: expected a list of samples"),
        (damaged("nosplit", json.dumps({**manifest, "samples": [
            {k: v for k, v in first.items() if k != "split"}]})),
         r"samples\[0\]\.split: expected one of train, val, test, found 'None'"),
        (damaged("bogus", json.dumps({**manifest, "samples": [{**first, "split": "bogus"}]})),
         r"samples\[0\]\.split: expected one of train, val, test, found 'bogus'"),
        (damaged("huge", json.dumps({**manifest, "samples": [{**first, "robots_n": 10**12}]})),
         r"samples\[0\]\.robots_n: expected a count from 0 to 1,000,000,000"),
        (damaged("listed", json.dumps({**manifest, "samples": [5]})),
         r"samples\[0\]: expected a sample with its file"),
        (damaged("escape", json.dumps({**manifest, "samples": [
            {**first, "file": "../../../etc/passwd"}]})),
         r"samples\[0\]\.file: expected a file name in the dataset's folder"),
        (damaged("junk", sample=b"not a zip at all"), "not a readable sample"),
        (damaged("cut", sample=(tiny / first["file"]).read_bytes()[:200]),
         "not a readable sample"),
        (damaged("flipped", sample=_flipped((tiny / first["file"]).read_bytes())),
         "not a readable sample"),  # (inside a compressed member: zlib's error)
    ]
    with np.load(tiny / first["file"]) as z:  # a feature that is not a number
        arrays = {k: z[k] for k in z.files}
    arrays["floor_x"][0, 0] = np.nan
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    cases.append((damaged("nan", sample=buffer.getvalue()),
                  "floor_x: expected finite numbers, found nan or inf"))
    other = next(r for r in manifest["samples"] if r["edges"] != first["edges"])
    swapped = damaged("swapped", sample=(tiny / other["file"]).read_bytes())
    cases.append((swapped, rf"{first['file']}: holds a sample of 150 robots and "
                           rf"{other['edges']} eta edges, but manifest.json says 150 and "
                           rf"{first['edges']}: the file was changed or swapped"))
    for folder, message in cases:
        with pytest.raises(UserError, match=message):
            list(samples(folder, first["split"]))
    p = cli("eval", "--data", str(tmp_path / "junk"), "--checkpoint",
            str(ROOT / "cameta_des" / "models" / "dms.pt"))
    assert p.returncode == 2 and "not a readable sample" in p.stderr, p.stderr
    untested = damaged("untested", json.dumps({**manifest, "samples": [
        {**r, "split": "train"} for r in manifest["samples"]]}))
    p = cli("eval", "--data", str(untested), "--checkpoint",
            str(ROOT / "cameta_des" / "models" / "dms.pt"))  # (a table of nan, exit 0)
    assert p.returncode == 2 and "the dataset has no test samples" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    cut = tmp_path / "cut"
    generate(cut, plan_specs(4, (150,), 5), 5, jobs=1)  # resumed: made again
    assert load_graph(cut / first["file"]).eta_label.shape == load_graph(
        tiny / first["file"]).eta_label.shape


def test_a_dataset_resumes_only_with_the_settings_it_was_made_with(tiny: Path) -> None:
    before = (tiny / "manifest.json").read_text()
    for flag, value, what in (("--seed", "6", "seed 5, not 6"),
                              ("--robots", "150,300", "fleets [150], not [150, 300]"),
                              ("--noise", "0.01", "noise 0.0, not 0.01"),
                              ("--tile-size", "1", "resolution {'tile_size': 4,")):
        args = {"--seed": "5", "--robots": "150", "--noise": "0", "--jobs": "1", flag: value}
        p = cli("dataset", "--out", str(tiny), "--maps", "4",
                *(x for kv in args.items() for x in kv))
        assert p.returncode == 2 and f"a dataset made with {what}" in p.stderr, p.stderr
    assert (tiny / "manifest.json").read_text() == before


def test_dataset_and_eval_at_cell_level_on_generated_maps_and_a_map_file(
        tmp_path: Path) -> None:
    """At --tile-size 1 every floor node is one cell admitting one robot, the samples on a
    map file are on that map, and eval says the resolution it ran at."""
    room = ROOT / "scenarios" / "maps" / "room-32-32-4.map"
    out = tmp_path / "cell"
    p = cli("dataset", "--out", str(out), "--maps", "2", "--robots", "60", "--seed", "3",
            "--tile-size", "1", "--max-size", "40", "--map", str(room), "--map-runs", "2",
            "--jobs", "1")
    assert p.returncode == 0 and "cell level, 4-connected" in p.stdout, p.stderr
    manifest = read_manifest(out)
    assert manifest["resolution"] == {"tile_size": 1, "capacity": None, "connectivity": 4}
    on_room = [r for r in manifest["samples"] if r["map_file"] is not None]
    assert len(on_room) == 2 and len(manifest["samples"]) == 4
    free = int(load_map(room).free.sum())
    for row in manifest["samples"]:
        g = load_graph(out / row["file"])
        assert g.capacity is not None and (g.capacity == 1).all()
        assert (g.floor_x[:, 0] == 1.0).all()  # each node its one free cell
        if row["map_file"] is not None:
            assert g.floors == free and row["split"] == on_room[0]["split"]
    dms = str(ROOT / "cameta_des" / "models" / "dms.pt")
    p = cli("eval", "--map", str(room), "--tile-size", "1", "--robots", "40", "--checkpoint",
            dms, "--json")
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    assert report["resolution"]["describe"] == "cell level, 4-connected"
    assert {r["method"] for r in report["rows"]} == {"naive", "dms"}
    assert (f"warning: --checkpoint {dms} (dms) was trained on runs at tiles of 4 x 4 cells; "
            "at --tile-size 1 its inputs are outside what it was trained on") in p.stderr
    p = cli("eval", "--data", str(out), "--tile-size", "2", "--checkpoint", dms)
    assert p.returncode == 2 and "only without --data" in p.stderr, p.stderr


def test_dataset_refuses_a_fleet_no_map_has_room_for(tmp_path: Path) -> None:
    p = cli("dataset", "--out", str(tmp_path / "d"), "--maps", "2", "--robots", "250,5000")
    assert p.returncode == 2
    assert "--robots 5000: no generated map of at most 100 x 100 cells" in p.stderr
    assert not (tmp_path / "d").exists()  # nothing simulated
    small = ROOT / "scenarios" / "maps" / "empty-32-32.map"  # (1,024 free cells)
    p = cli("dataset", "--out", str(tmp_path / "d"), "--maps", "1", "--robots", "400",
            "--map", str(small))
    assert p.returncode == 2 and not (tmp_path / "d").exists()
    assert f"--map {small}: no room for --robots 400 on it" in p.stderr, p.stderr
    p = cli("dataset", "--out", str(tmp_path / "d"), "--maps", "1", "--robots", "10,400",
            "--map", str(small), "--map-runs", "1", "--jobs", "1")
    assert p.returncode == 0, p.stderr
    assert f"warning: --map {small}: no room for --robots 400 on it" in p.stderr
    assert {(r["map_file"] is not None, r["robots"]) for r in read_manifest(
        tmp_path / "d")["samples"]} == {(True, 10), (False, 10), (False, 400)}


@contextlib.contextmanager
def _one_thread() -> Iterator[None]:
    """Two trainings the same bit for bit need one thread: with two, a parallel sum's order
    (and so its last bits) varies from run to run."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _all_train_but_last(data: Path) -> dict[str, Any]:
    """Every sample of ``data`` trains but the last (a tiny dataset may put none in "val")."""
    manifest = read_manifest(data)
    for r in manifest["samples"]:
        r["split"] = "train" if r is not manifest["samples"][-1] else "val"
    (data / "manifest.json").write_text(json.dumps(manifest))
    return manifest


def test_tiny_training_lowers_the_loss_and_evaluates(tiny: Path, tmp_path: Path) -> None:
    manifest = _all_train_but_last(tiny)
    out = tmp_path / "tiny.pt"
    card = train(tiny, out, "dms", epochs=6, seed=0, warmup=3, log=lambda s: None)
    huber = [h["train_loss"] for h in card["history"] if h["loss"] == "huber"]
    later = [h["train_loss"] for h in card["history"] if h["loss"] == "mape"]
    assert len(huber) == 3 and len(later) == 3
    assert huber[-1] < huber[0] and later[-1] <= later[0]
    for suffix in (".pt", ".png", ".json", ".md"):
        assert out.with_suffix(suffix).is_file()
    model = load_model(out)
    rows = table(((150, load_graph(tiny / r["file"])) for r in manifest["samples"]),
                 {"dms": model})
    methods = {(r["method"], r["robots"]) for r in rows}
    assert methods == {("naive", 150), ("naive", "average"), ("dms", 150), ("dms", "average")}
    # resuming after the last epoch trains nothing more and keeps the history
    again = train(tiny, out, "dms", epochs=6, seed=0, warmup=3, resume=True, log=lambda s: None)
    assert again["history"] == card["history"]


def test_a_resumed_training_run_ends_as_the_unbroken_run(tiny: Path, tmp_path: Path) -> None:
    """Stopped after epoch 2 and resumed to 4, a run ends with the weights of a 4-epoch run
    (each epoch's sample order comes from the seed and the epoch, not from a generator the
    interruption would restart)."""
    _all_train_but_last(tiny)
    quiet = {"seed": 0, "warmup": 3, "log": lambda s: None}
    with _one_thread():
        train(tiny, tmp_path / "whole.pt", "dms", epochs=4, **quiet)
        train(tiny, tmp_path / "broken.pt", "dms", epochs=2, **quiet)
        train(tiny, tmp_path / "broken.pt", "dms", epochs=4, resume=True, **quiet)
    whole = torch.load(tmp_path / "whole.pt", weights_only=True)["state_dict"]
    broken = torch.load(tmp_path / "broken.pt", weights_only=True)["state_dict"]
    assert whole.keys() == broken.keys()
    assert all(torch.equal(whole[k], broken[k]) for k in whole)
    # the state alone (its checkpoint elsewhere), resumed with nothing left to train: the
    # checkpoint of those weights is written beside its card
    (tmp_path / "copy.pt.state").write_bytes((tmp_path / "broken.pt.state").read_bytes())
    with _one_thread():
        train(tiny, tmp_path / "copy.pt", "dms", epochs=4, resume=True, **quiet)
    again = torch.load(tmp_path / "copy.pt", weights_only=True)
    assert again["meta"]["epochs"] == 4 and (tmp_path / "copy.md").is_file()
    assert all(torch.equal(whole[k], again["state_dict"][k]) for k in whole)


def test_average_saves_the_mean_of_the_last_epochs_weights(tiny: Path, tmp_path: Path) -> None:
    """``average=2``: the checkpoint is the mean of epochs 3 and 4's weights (those of an
    unaveraged run of the same seed, stopped after each), validated and carded as such; a
    resumed run whose state lacks the epochs to average is refused with a clear error."""
    _all_train_but_last(tiny)
    quiet = {"seed": 0, "warmup": 3, "log": lambda s: None}
    with _one_thread():
        train(tiny, tmp_path / "plain.pt", "dms", epochs=3, **quiet)
        third = torch.load(tmp_path / "plain.pt", weights_only=True)["state_dict"]
        train(tiny, tmp_path / "plain.pt", "dms", epochs=4, resume=True, **quiet)
        fourth = torch.load(tmp_path / "plain.pt", weights_only=True)["state_dict"]
        card = train(tiny, tmp_path / "mean.pt", "dms", epochs=4, average=2, **quiet)
    mean = torch.load(tmp_path / "mean.pt", weights_only=True)
    assert mean["meta"] == {"epochs": 4, "averaged": 2, "resolution": {
        "tile_size": 4, "capacity": None, "connectivity": 4}}  # (the dataset's)
    w = mean["state_dict"]
    assert all(torch.allclose(w[k], (third[k] + fourth[k]) / 2, atol=1e-6) for k in w)
    assert not all(torch.equal(w[k], fourth[k]) for k in w)
    assert card["averaged"]["epochs"] == [3, 4]
    assert card["val_mape"] == card["averaged"]["val_mape"] != card["final"]["val_mape"]
    assert "the mean of epochs 3-4's weights" in (tmp_path / "mean.md").read_text()
    with pytest.raises(UserError, match="--average 3 needs the weights of the last 3 epochs"):
        train(tiny, tmp_path / "plain.pt", "dms", epochs=4, resume=True, average=3, **quiet)


def test_the_arrival_weight_adds_the_arrivals_to_the_loss(tiny: Path, tmp_path: Path) -> None:
    """The arrivals the loss weighs are every robot's last edge, and weighing them changes
    what the MAPE epochs learn (and the card says so)."""
    from cameta_des.eta.train import _goal_edges

    graph = load_graph(tiny / read_manifest(tiny)["samples"][0]["file"])
    assert _goal_edges(to_tensors([graph])).tolist() == graph.goal_edges().tolist()
    quiet = {"seed": 0, "warmup": 3, "log": lambda s: None}
    with _one_thread():
        plain = train(tiny, tmp_path / "plain.pt", "dms", epochs=4, **quiet)
        weighed = train(tiny, tmp_path / "weighed.pt", "dms", epochs=4, arrival_weight=2.0,
                        **quiet)
    assert plain["training"]["arrival_weight"] == 0.0
    assert weighed["training"]["arrival_weight"] == 2.0
    assert [h["arrival_weight"] for h in weighed["history"]] == [0.0, 0.0, 0.0, 2.0]
    a = torch.load(tmp_path / "plain.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "weighed.pt", weights_only=True)["state_dict"]
    assert not all(torch.equal(a[k], b[k]) for k in a)
    huber = [h["train_loss"] for h in weighed["history"][:3]]
    assert huber == [h["train_loss"] for h in plain["history"][:3]]  # the warm-up is the same


def test_train_warmup_as_long_as_the_run_trains_on_the_huber_loss_alone(
        tiny: Path, tmp_path: Path) -> None:
    """``cameta-des train --warmup N`` with N >= --epochs: every epoch is a Huber epoch (what
    an IMS model needs: under MAPE it collapses to the naive times), and the card says so; a
    shorter warm-up hands over to MAPE."""
    _all_train_but_last(tiny)
    exe = [sys.executable, "-m", "cameta_des.cli.main", "train", "--data", str(tiny),
           "--method", "ims", "--epochs", "2"]
    for warmup, losses in (("2", ["huber", "huber"]), ("1", ["huber", "mape"])):
        out = tmp_path / f"ims-{warmup}.pt"
        p = subprocess.run([*exe, "--warmup", warmup, "--out", str(out)], capture_output=True,
                           text=True, cwd=ROOT, timeout=300)
        assert p.returncode == 0, p.stderr
        card = json.loads(out.with_suffix(".json").read_text())
        assert [h["loss"] for h in card["history"]] == losses
        assert card["training"]["warmup_huber_epochs"] == int(warmup)
        huber_only = warmup == "2"
        assert card["training"]["loss"] == ("Huber on the delays (seconds / 100)" if huber_only
                                            else "MAPE")
        md = out.with_suffix(".md").read_text()
        assert ("every epoch Huber" in md) == huber_only
        assert 0 <= card["naive_val_mape"] < 1 and f"{100 * card['naive_val_mape']:.2f} %" in md


def test_training_without_a_validation_split_says_so_not_nan(tiny: Path, tmp_path: Path) -> None:
    import shutil

    data = tmp_path / "data"
    shutil.copytree(tiny, data)
    manifest = read_manifest(data)
    for r in manifest["samples"]:
        r["split"] = "train"
    (data / "manifest.json").write_text(json.dumps(manifest))
    p = subprocess.run([sys.executable, "-m", "cameta_des.cli.main", "train", "--data",
                        str(data), "--epochs", "1", "--hidden", "8", "--out",
                        str(tmp_path / "m.pt")], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert "validation MAPE not measured (the dataset has no validation split)" in p.stdout
    assert "nan" not in p.stdout


def test_train_hidden_sets_the_width_and_a_resume_must_keep_it(tiny: Path, tmp_path: Path
                                                                ) -> None:
    """``--hidden`` is the width of every layer, saved in the checkpoint (so it loads and
    predicts); resuming that run with another width is refused with a clear message."""
    _all_train_but_last(tiny)
    out = tmp_path / "narrow.pt"
    exe = [sys.executable, "-m", "cameta_des.cli.main", "train", "--data", str(tiny),
           "--out", str(out)]
    p = subprocess.run([*exe, "--epochs", "1", "--hidden", "8"], capture_output=True,
                       text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    model = load_model(out)
    assert model.hidden == 8 and model.cell.hidden_size == 8
    graph = load_graph(tiny / read_manifest(tiny)["samples"][0]["file"])
    with torch.no_grad():
        pred = model(to_tensors([graph]), teacher=False)
    assert pred.shape == graph.eta_naive.shape and bool(torch.isfinite(pred).all())
    p = subprocess.run([*exe, "--epochs", "2", "--hidden", "16", "--resume"],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 2 and "resume it with --hidden 8" in p.stderr, p.stderr


def test_eval_command_prints_the_table(tmp_path: Path) -> None:
    ckpt = tmp_path / "m.pt"
    save_model(EtaModel(method="ims"), ckpt)
    env = dict(os.environ, CAMETA_DES_LOGS=str(tmp_path))
    p = cli("eval", "--checkpoint", str(ckpt), "--maps", "1", "--robots", "120", "--json",
            env=env)
    assert p.returncode == 0, p.stderr
    rows = json.loads(p.stdout)["rows"]
    assert {r["method"] for r in rows} == {"naive", "ims"}
    assert all({"method", "robots", "rmse", "mape", "mae", "n"} <= set(r) for r in rows)
    p = cli("eval", "--checkpoint", str(tmp_path / "nope.pt"), env=env)
    assert p.returncode == 2 and "no such checkpoint" in p.stderr
    # models of one method and one file name are told apart (by name, then by path)
    twins = [ckpt, tmp_path / "b" / "m.pt", tmp_path / "c" / "m.pt"]
    for path in twins[1:]:
        path.parent.mkdir()
        save_model(EtaModel(method="ims"), path)
    p = cli("eval", *(f"--checkpoint={path}" for path in twins), "--maps", "1", "--robots",
            "120", "--json", env=env)
    assert p.returncode == 0, p.stderr
    labels = {r["method"] for r in json.loads(p.stdout)["rows"]}
    assert labels == {"naive", "ims", "ims:m", f"ims:{twins[2]}"}
    p = cli("eval", "--checkpoint", str(ckpt), "--checkpoint", str(ckpt), env=env)
    assert p.returncode == 2 and "a file given twice" in p.stderr
    # smaller held-out maps: the same fleet, denser; a fleet no map has room for is refused
    p = cli("eval", "--checkpoint", str(ckpt), "--maps", "1", "--robots", "120,400",
            "--max-size", "30", "--json", env=env)
    assert p.returncode == 2 and "--robots 400: no generated map of at most 30 x 30" in p.stderr
    p = cli("eval", "--checkpoint", str(ckpt), "--maps", "1", "--robots", "120",
            "--max-size", "30", "--json", env=env)
    assert p.returncode == 0, p.stderr
    dense = {r["method"]: r for r in json.loads(p.stdout)["rows"] if r["robots"] == 120}
    sparse = {r["method"]: r for r in rows if r["robots"] == 120}
    assert dense["naive"]["n"] == 120 and dense["naive"]["mape"] > sparse["naive"]["mape"]


def test_an_unfinished_dataset_is_said_so_and_the_same_command_finishes_it(
        tiny: Path, tmp_path: Path) -> None:
    """A dataset run writes its manifest first, marked unfinished, so a stopped run is known
    as one (not as a dataset with no samples) and resumes only with its own settings."""
    import shutil

    data = tmp_path / "data"
    shutil.copytree(tiny, data)
    manifest = json.loads((data / "manifest.json").read_text())
    (data / "manifest.json").write_text(json.dumps({**manifest, "complete": False,
                                                    "samples": []}))
    p = cli("train", "--data", str(data), "--out", str(tmp_path / "m.pt"))
    assert p.returncode == 2 and f"{data}: an unfinished dataset" in p.stderr, p.stderr
    p = cli("dataset", "--out", str(data), "--maps", "4", "--robots", "150", "--seed", "5",
            "--jobs", "1")
    assert p.returncode == 0, p.stderr
    finished = read_manifest(data)  # (the files there kept: the same samples)
    assert "complete" not in finished
    assert [r["file"] for r in finished["samples"]] == [r["file"] for r in manifest["samples"]]


def test_a_fleet_size_given_twice_or_empty_is_refused(tmp_path: Path) -> None:
    """``--robots 10,10`` listed two samples in one file (the second overwrote the first)."""
    for robots, what in (("10,10", "expected distinct values, found 10 twice"),
                         ("10,,20", "expected comma-separated integers")):
        p = cli("dataset", "--out", str(tmp_path / "ds"), "--maps", "1", "--robots", robots)
        assert p.returncode == 2 and what in p.stderr, p.stderr
    assert not (tmp_path / "ds").exists()


def test_training_resumes_only_on_its_dataset_and_needs_every_sample(tiny: Path,
                                                                    tmp_path: Path) -> None:
    """A resumed run on another dataset is refused (its card would describe the wrong
    one); a dataset with a sample file gone is named, not trained on as if whole."""
    import shutil

    out = tmp_path / "m.pt"
    args = ["--out", str(out), "--hidden", "8"]
    p = cli("train", "--data", str(tiny), "--epochs", "1", *args)
    assert p.returncode == 0, p.stderr
    copy = tmp_path / "copy"
    shutil.copytree(tiny, copy)  # the same dataset elsewhere: it resumes
    p = cli("train", "--data", str(copy), "--epochs", "2", "--resume", *args)
    assert p.returncode == 0 and "resuming after epoch 1" in p.stdout + p.stderr, p.stderr
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["samples"] = manifest["samples"][1:]  # another dataset
    (copy / "manifest.json").write_text(json.dumps(manifest))
    p = cli("train", "--data", str(copy), "--epochs", "3", "--resume", *args)
    assert p.returncode == 2 and "a run on another dataset" in p.stderr, p.stderr
    (copy / manifest["samples"][0]["file"]).unlink()
    p = cli("train", "--data", str(copy), "--out", str(tmp_path / "n.pt"), "--epochs", "1")
    assert p.returncode == 2 and "samples are missing (first " in p.stderr, p.stderr


def test_training_writes_over_only_its_own_checkpoint_and_card(tiny: Path,
                                                               tmp_path: Path) -> None:
    """``train --out m.pt`` replaced any m.json, m.md, m.png and m.pt there without a word."""
    mine = tmp_path / "m.json"
    mine.write_text('{"mine": 1}')
    p = cli("train", "--data", str(tiny), "--out", str(tmp_path / "m.pt"), "--epochs", "1",
            "--hidden", "8")
    assert p.returncode == 2 and "m.json beside it is not this model's card" in p.stderr
    assert mine.read_text() == '{"mine": 1}'
    text = tmp_path / "t.pt"
    text.write_text("notes")
    p = cli("train", "--data", str(tiny), "--out", str(text), "--epochs", "1", "--hidden", "8")
    assert p.returncode == 2 and "an existing file that is not a checkpoint" in p.stderr
    assert text.read_text() == "notes"
    out = tmp_path / "ok.pt"
    for _ in range(2):  # its own checkpoint and card: trained again over them
        p = cli("train", "--data", str(tiny), "--out", str(out), "--epochs", "1",
                "--hidden", "8")
        assert p.returncode == 0, p.stderr
