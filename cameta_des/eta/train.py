"""Training the ETA model: MAPE loss, Adam (lr 1e-3, ×0.75 every 8 epochs, the paper's),
batch size one graph, validation each epoch, resumable checkpoints, a curve and a model card.

One change to the paper's recipe: trained with MAPE from the start, the model collapses to the
naive times (MAPE seeks a median, and most edges of most runs are not delayed). The first
``warmup`` epochs therefore fit the delays with a Huber loss (seconds / 100), then MAPE takes
over (``docs/eta-error/experiments.md``).

Files written for ``--out model.pt``: ``model.pt`` (the weights and config only: what
:func:`.checkpoint.load_model` reads with ``weights_only=True``), ``model.pt.state``
(optimizer, schedule, history: for ``--resume``), ``model.png`` (training curve),
``model.json`` and ``model.md`` (the card).

``average``: the checkpoint written at the end holds the mean of the last ``average`` epochs'
weights (stochastic weight averaging, PyTorch's ``AveragedModel``), validated as the other
epochs; the state keeps those epochs' weights for a resumed run. From one epoch to the next
the weights wander about a better point, which their mean comes nearer than any one epoch's
(``docs/eta-error/experiments.md``).
"""

from __future__ import annotations

import copy
import json
import math
import platform
import random
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from .. import __version__
from ..errors import UserError
from ..outputs import check_outputs, make_folder, save_atomic, write_atomic
from .checkpoint import load_blob, save_blob, save_model
from .data import TILES_OF_4, manifest_digest, read_manifest, samples
from .model import EtaModel, mape
from .queues import queue_kind
from .tensors import Tensors, to_tensors

LR, GAMMA, STEP_EPOCHS = 1e-3, 0.75, 8


def _load_split(folder: Path, split: str, limit: int | None = None,
                queue: str = "none") -> list[Tensors]:
    out = [to_tensors([g], queue=queue) for _, g in samples(folder, split)]
    return out[:limit] if limit else out


def _goal_edges(t: Tensors) -> torch.Tensor:
    """Every robot's last eta edge (its arrival at the goal)."""
    last = ((t.seq >= 0).sum(1) - 1).clamp(min=0)
    goal = t.seq.gather(1, last[:, None])[:, 0]
    return goal[goal >= 0]


def _mean_mape(data: list[Tensors], predict: Callable[[Tensors], torch.Tensor]) -> float:
    vals = [float(mape(predict(t), t.label, t.mask))
            for t in data if t.label is not None and t.mask is not None]
    return float(np.mean(vals)) if vals else float("nan")


def evaluate_loss(model: EtaModel, data: list[Tensors]) -> float:
    """Mean MAPE (DMS inference: predictions fed back) over ``data``."""
    model.eval()
    with torch.no_grad():
        return _mean_mape(data, lambda t: model(t, teacher=False))


def naive_loss(data: list[Tensors]) -> float:
    """The same mean MAPE of the naive times (no conflicts): what a model must beat."""
    return _mean_mape(data, lambda t: t.eta_naive)


def train(data: Path, out: Path, method: str = "dms", epochs: int = 20, seed: int = 0,
          resume: bool = False, limit: int | None = None, warmup: int = 3,
          route_load: bool = True, arrival_weight: float = 0.0, hidden: int = 64,
          queue: str = "none", queue_messages: bool = True, average: int = 1,
          progress: Callable[[str, int, int], None] | None = None,
          log: Callable[[str], None] = print) -> dict[str, Any]:
    """Train (or go on training, ``resume``) a model on the dataset in ``data``.

    ``arrival_weight``: in the MAPE epochs, the MAPE of the arrivals (each robot's last edge,
    what ``cameta-des eval`` and the planner's cost read) is added to the loss with this
    weight, on top of the MAPE of every leave time. ``hidden``: the width of every layer
    (the shipped models: 64; the planner's time grows with it). ``queue``: the queue features
    the eta edges carry (``none``, ``local``: :func:`~cameta_des.eta.queues.eta_queue`,
    ``network``: :func:`~cameta_des.eta.queues.eta_network`); ``queue_messages``: whether
    HEAT's messages carry them too (else only the edge updater, into the decoder, reads
    them). ``average``: the checkpoint is the mean of the last ``average`` epochs' weights
    (the module's note)."""
    manifest = read_manifest(data)
    resolution = manifest.get("resolution") or asdict(TILES_OF_4)  # (what the model saw)
    state_path = out.with_name(out.name + ".state")
    # the dataset's files are inputs: none is written over, nor is one output over another
    check_outputs({"--out": out, "the training state beside it": state_path,
                   "the curve beside it": out.with_suffix(".png"),
                   "the card beside it": out.with_suffix(".json"),
                   "the card's text beside it": out.with_suffix(".md")},
                  [data, data / "manifest.json",
                   *(data / str(r.get("file", "")) for r in manifest.get("samples", [])
                     if isinstance(r, dict) and r.get("file"))])
    if out.suffix != ".pt":  # (its card and curve go beside it: never over other files)
        raise UserError(f"--out {out}: expected a checkpoint name ending in .pt, got "
                        f"{out.suffix or 'none'}")
    _only_its_own(out)
    torch.manual_seed(seed)
    train_set = _load_split(data, "train", limit, queue)
    val_set = _load_split(data, "val", limit, queue)
    if not train_set:
        raise UserError(f"{data}: the dataset has no training samples")
    model = EtaModel(method=method, route_load=route_load, hidden=hidden, queue=queue,
                     queue_messages=queue_messages)
    opt = torch.optim.Adam(model.parameters(), lr=LR)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=STEP_EPOCHS, gamma=GAMMA)
    history: list[dict[str, Any]] = []
    first = 0
    started = time.time()
    spent = 0.0
    recent: list[dict[str, torch.Tensor]] = []  # the last ``average`` epochs' weights
    if resume and state_path.exists():
        st = load_blob(state_path, "training state")
        if st["config"]["method"] != method:
            raise UserError(f"{state_path}: a {st['config']['method']} run, not {method}")
        saved = bool(st["config"].get("route_load", True))
        if saved != route_load:
            flag = "--route-load" if saved else "--no-route-load"
            raise UserError(f"{state_path}: a run with {flag}; resume it with {flag}")
        saved_queue = queue_kind(st["config"].get("queue"))
        if saved_queue != queue:
            flag = f"--queue {saved_queue}"
            raise UserError(f"{state_path}: a run with {flag}; resume it with {flag}")
        saved = bool(st["config"].get("queue_messages", True)) or saved_queue == "none"
        if saved != model.queue_messages:
            flag = "--queue-messages" if saved else "--no-queue-messages"
            raise UserError(f"{state_path}: a run with {flag}; resume it with {flag}")
        if int(st["config"]["hidden"]) != hidden:
            raise UserError(f"{state_path}: a run with --hidden {st['config']['hidden']}; "
                            f"resume it with --hidden {st['config']['hidden']}")
        kept = st.get("data")
        was: dict[str, Any] = kept if isinstance(kept, dict) else {}
        if was.get("digest") not in (None, manifest_digest(data)):
            raise UserError(f"{state_path}: a run on another dataset ({was.get('path')}); "
                            "resume it with that --data, or train afresh without --resume")
        model.load_state_dict(st["state_dict"])
        opt.load_state_dict(st["optimizer"])
        sched.load_state_dict(st["scheduler"])
        history = [dict(h) for h in st["history"]]
        first = int(st["epoch"])
        spent = float(st["train_s"])
        recent = list(st.get("recent", []))
        log(f"resuming after epoch {first}")
    elif resume:  # (said, not silent: the user expected to go on)
        log(f"--resume: no saved training state at {state_path}; training from the first "
            "epoch")
    left = max(0, epochs - first)
    if average > 1 and len(recent) + left < min(average, epochs):
        raise UserError(f"{state_path}: --average {average} needs the weights of the last "
                        f"{average} epochs; the saved state keeps {len(recent)} and {left} "
                        f"are left to train (ask for --average {len(recent) + left} or fewer, "
                        "or for more --epochs)")
    make_folder(out.parent, "--out", out)
    for epoch in range(first, epochs):
        t0 = time.time()
        # each epoch's order from the seed and the epoch alone: a resumed run goes on exactly
        # as the run it resumes would have
        order = list(range(len(train_set)))
        random.Random(f"{seed}/{epoch}").shuffle(order)
        model.train()
        losses = []
        for n, i in enumerate(order):
            t = train_set[i]
            assert t.label is not None and t.mask is not None
            pred = model(t)
            if epoch < warmup:  # see the module's note: MAPE from scratch learns nothing
                err = (pred - t.label)[t.mask] / 100.0
                loss = F.smooth_l1_loss(err, torch.zeros_like(err), beta=0.1)
            else:
                loss = mape(pred, t.label, t.mask)
                if arrival_weight > 0:
                    goal = _goal_edges(t)
                    loss = loss + arrival_weight * mape(pred[goal], t.label[goal],
                                                        t.mask[goal])
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            losses.append(float(loss.detach()))
            if progress is not None:
                progress(f"epoch {epoch + 1}/{epochs}", n + 1, len(order))
        sched.step()
        val = evaluate_loss(model, val_set)
        spent += time.time() - t0
        history.append({"epoch": epoch + 1, "loss": "huber" if epoch < warmup else "mape",
                        "arrival_weight": 0.0 if epoch < warmup else arrival_weight,
                        "train_loss": float(np.mean(losses)),
                        "val_mape": val, "lr": float(opt.param_groups[0]["lr"]),
                        "seconds": time.time() - t0})
        log(f"epoch {epoch + 1} ({'huber' if epoch < warmup else 'mape'}): train loss "
            f"{np.mean(losses):.4f}, {_val_text(val)}")
        recent = [*recent, copy.deepcopy(model.state_dict())][-average:] if average > 1 else []
        state = {"config": model.config(), "state_dict": model.state_dict(),
                 "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                 "history": history, "epoch": epoch + 1, "train_s": spent, "recent": recent,
                 "data": {"path": str(data), "digest": manifest_digest(data)}}
        save_blob(state, state_path)
        save_model(model, out, {"epochs": epoch + 1, "resolution": resolution})
    averaged: dict[str, Any] | None = None
    if left == 0 and average <= 1:  # resumed with nothing left to train: the checkpoint too
        save_model(model, out, {"epochs": len(history), "resolution": resolution})
    if average > 1:
        n = min(average, len(recent))
        model.load_state_dict(_mean_weights(model, recent[-n:]))
        val = evaluate_loss(model, val_set)
        averaged = {"epochs": [len(history) - n + 1, len(history)], "val_mape": val}
        log(f"the mean of epochs {len(history) - n + 1}-{len(history)}'s weights: "
            f"{_val_text(val)}")
        save_model(model, out, {"epochs": len(history), "averaged": n,
                                "resolution": resolution})
    naive = naive_loss(val_set)
    card = _card(out, model, manifest, data, history, spent, epochs, seed, started, warmup,
                 arrival_weight, naive, averaged)
    _curve(out.with_suffix(".png"), history, method, naive, averaged)
    return card


def _only_its_own(out: Path) -> None:
    """A training replaces a checkpoint, and the card and curve beside it, only if they are
    a checkpoint and this checkpoint's card (a file of the same name is not written over)."""
    card = out.with_suffix(".json")
    try:
        ours = card.is_file() and json.loads(card.read_text("utf-8")).get("model") == out.name
    except (ValueError, UnicodeDecodeError, AttributeError):
        ours = False
    if out.is_file():
        with open(out, "rb") as f:
            if f.read(4) != b"PK\x03\x04":  # (torch.save writes a zip archive)
                raise UserError(f"--out {out}: an existing file that is not a checkpoint; "
                                "give another --out, or remove it first")
    for other in (card, out.with_suffix(".md"), out.with_suffix(".png")):
        if other.exists() and not ours:
            raise UserError(f"--out {out}: {other.name} beside it is not this model's card "
                            "(a training writes its card and curve there); give another "
                            "--out, or remove it first")


def _val_text(val: float) -> str:
    return "no validation split" if math.isnan(val) else f"val MAPE {100 * val:.2f} %"


def _mean_weights(model: EtaModel, weights: list[dict[str, torch.Tensor]]
                  ) -> dict[str, torch.Tensor]:
    """The mean of several state dicts of ``model``'s architecture (``AveragedModel``'s
    running mean, fed each in turn)."""
    from torch.optim.swa_utils import AveragedModel

    snap = copy.deepcopy(model)
    mean = AveragedModel(snap)
    for w in weights:
        snap.load_state_dict(w)
        mean.update_parameters(snap)
    return {k: v.detach().clone() for k, v in mean.module.state_dict().items()}


def _curve(path: Path, history: list[dict[str, Any]], method: str, naive: float,
           averaged: dict[str, Any] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    ep = [h["epoch"] for h in history]
    # (the Huber epochs' loss is not a MAPE, nor is one with the arrivals' MAPE weighed in)
    mp = [h for h in history if h["loss"] == "mape" and not h.get("arrival_weight")]
    if mp:
        ax.plot([h["epoch"] for h in mp], [100 * h["train_loss"] for h in mp], "o-",
                label="train (MAPE epochs)")
    ax.plot(ep, [100 * h["val_mape"] for h in history], "s-",
            label="validation, fed its own predictions")
    if averaged is not None:
        a, b = averaged["epochs"]
        ax.plot([b], [100 * averaged["val_mape"]], "*", markersize=12,
                label=f"validation, mean weights of epochs {a}-{b} (saved)")
    ax.axhline(100 * naive, color="grey", linestyle="--", label="validation, naive times")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MAPE of leave times (%)")
    ax.set_title(f"ETA model ({method.upper()})")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_atomic(path, lambda tmp: fig.savefig(tmp, format="png"), "--out")
    plt.close(fig)


def _card(out: Path, model: EtaModel, manifest: dict[str, Any], data: Path,
          history: list[dict[str, Any]], spent: float, epochs: int, seed: int,
          started: float, warmup: int, arrival_weight: float = 0.0,
          naive: float = float("nan"), averaged: dict[str, Any] | None = None
          ) -> dict[str, Any]:
    rows = manifest["samples"]
    huber_only = warmup >= epochs
    loss = "Huber on the delays (seconds / 100)" if huber_only else "MAPE"
    by_split = {s: sum(1 for r in rows if r["split"] == s) for s in ("train", "val", "test")}
    card: dict[str, Any] = {
        "model": out.name, "method": model.method, "config": model.config(),
        "parameters": sum(p.numel() for p in model.parameters()),
        "data": {"folder": str(data), "seed": manifest["seed"], "maps": manifest["maps"],
                 "fleets": manifest["fleets"], "noise": manifest["noise"],
                 "samples": by_split},
        "training": {"epochs": epochs, "warmup_huber_epochs": warmup, "optimizer": "Adam",
                     "lr": LR,
                     "schedule": f"x{GAMMA} every {STEP_EPOCHS} epochs", "loss": loss,
                     "arrival_weight": arrival_weight,
                     "batch": "one graph", "seed": seed, "train_s": round(spent, 1),
                     "machine": f"{platform.machine()} CPU, torch {torch.__version__}",
                     "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                     "version": __version__},
        "history": history,
        "final": history[-1] if history else None,
        "averaged": averaged,
        "val_mape": (averaged or (history[-1] if history else {})).get("val_mape"),
        "naive_val_mape": naive,
    }
    write_atomic(out.with_suffix(".json"), json.dumps(card, indent=1), "--out")
    last = history[-1] if history else {}
    weight = (f" (+ {arrival_weight:g} x the arrivals MAPE)"
              if arrival_weight and not huber_only else "")
    schedule = ("every epoch Huber on the delays" if huber_only
                else f"first {warmup} epochs Huber on the delays, then MAPE")
    md = [f"# ETA model card: `{out.name}`", "",
          f"- method: **{model.method.upper()}**, {card['parameters']:,} parameters, "
          f"config {model.config()}",
          f"- data: `{data}` (seed {manifest['seed']}, {manifest['maps']} generated maps, "
          f"fleets {manifest['fleets']}, noise {manifest['noise']}; samples {by_split}, "
          "split by map)",
          f"- training: {len(history)} epochs, Adam lr {LR} ×{GAMMA} every {STEP_EPOCHS}, "
          f"loss: {loss}{weight}, one graph a step, {spent / 60:.1f} min on "
          f"{card['training']['machine']}",
          f"- {schedule} (see `train.py`); last epoch: train loss "
          f"{last.get('train_loss', float('nan')):.4f}, "
          f"validation MAPE (fed its own predictions) "
          f"{100 * last.get('val_mape', float('nan')):.2f} %, of the naive times "
          f"{100 * naive:.2f} %",
          *([f"- saved: the mean of epochs {averaged['epochs'][0]}-{averaged['epochs'][1]}'s "
             f"weights (stochastic weight averaging), validation MAPE "
             f"{100 * averaged['val_mape']:.2f} %"] if averaged else []),
          f"- curve: `{out.with_suffix('.png').name}`; the evaluation table: "
          "`cameta-des eval --checkpoint " + out.name + "`", ""]
    write_atomic(out.with_suffix(".md"), "\n".join(md), "--out")
    return card


__all__ = ["evaluate_loss", "train"]
