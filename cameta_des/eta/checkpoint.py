"""ETA model checkpoints: saved as weights and config only, read back by PyTorch's
weights-only unpickler with every shape checked against the config before the model is
made; which models ship in the package, and the resolution each was trained at. What the
planner needs to load a model, without the trainer."""

from __future__ import annotations

import functools
import pickle
import warnings
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from ..errors import UserError
from ..outputs import save_atomic
from ..paths import missing
from .graph import TILE_SIDE
from .model import EtaModel
from .queues import queue_kind

SHIPPED = ("dms.pt", "dms-cell.pt", "ims.pt")  # DMS first: the planner's choice


def shipped_models() -> list[Path]:
    """The checkpoints that ship in the package (DMS first)."""
    folder = resources.files("cameta_des") / "models"
    return [Path(str(folder / name)) for name in SHIPPED if (folder / name).is_file()]


def _save(obj: dict[str, Any], path: Path) -> None:
    torch.save(obj, path)


def save_blob(obj: dict[str, Any], path: Path) -> None:
    """Plain tensors and values, written whole (``--out``'s: a training's files)."""
    save_atomic(path, functools.partial(_save, obj), "--out")


def save_model(model: EtaModel, path: Path, extra: dict[str, Any] | None = None) -> None:
    """Weights and config as plain tensors and values (loadable with weights_only=True)."""
    save_blob({"config": model.config(), "state_dict": model.state_dict(),
               "meta": extra or {}}, path)


def trained_tile_size(path: Path) -> int:
    """The tile side of the runs the model at ``path`` was trained on (what its checkpoint
    records; the datasets' tiles of 4 for a checkpoint that records none)."""
    meta = load_blob(path).get("meta")
    res = meta.get("resolution") if isinstance(meta, dict) else None
    size = res.get("tile_size") if isinstance(res, dict) else None
    return size if isinstance(size, int) and not isinstance(size, bool) else TILE_SIDE


def load_model(path: Path) -> EtaModel:
    """A trained model; refuses anything but weights and plain values (no pickled code), and
    checks the weights' shapes against the config before any tensor of the model is made."""
    blob = load_blob(path)
    cfg, weights = blob["config"], blob["state_dict"]
    try:
        kwargs: dict[str, Any] = {
            "floor_dim": _config_int(path, cfg, "floor_dim"),
            "hidden": _config_int(path, cfg, "hidden"), "heads": _config_int(path, cfg, "heads"),
            "method": str(cfg["method"]), "route_load": bool(cfg.get("route_load", True)),
            "queue": queue_kind(cfg.get("queue")),
            "queue_messages": bool(cfg.get("queue_messages", True))}
        with torch.device("meta"):  # shapes only: nothing allocated
            shape_of = EtaModel(**kwargs)
            expected = {k: tuple(v.shape) for k, v in shape_of.state_dict().items()}
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: config: not a config of this version's ETA model "
                        f"({type(exc).__name__}: {exc})") from None
    unknown = sorted(set(cfg) - set(shape_of.config()))
    if unknown:
        raise UserError(f"{path}: config.{unknown[0]}: a setting this version's ETA model does "
                        "not have (a checkpoint of another version?)")
    for key, shape in expected.items():
        got = weights.get(key)
        if not isinstance(got, torch.Tensor) or got.layout != torch.strided \
                or tuple(got.shape) != shape:
            found = "missing" if got is None else (
                "not a tensor" if not isinstance(got, torch.Tensor) else
                f"a {str(got.layout).removeprefix('torch.')} tensor"
                if got.layout != torch.strided else f"shape {list(got.shape)}")
            raise UserError(f"{path}: state_dict.{key}: expected shape {list(shape)} for its "
                            f"config, found {found} (a checkpoint for another version of the "
                            "ETA model's inputs); retrain it with cameta-des train")
    extra = sorted(set(weights) - set(expected))
    if extra:
        raise UserError(f"{path}: state_dict.{extra[0]}: a weight this version's ETA model "
                        "does not have; retrain it with cameta-des train")
    odd = next((k for k in expected if not weights[k].is_floating_point()), None)
    if odd is not None:
        raise UserError(f"{path}: state_dict.{odd}: expected float weights, found "
                        f"{str(weights[odd].dtype).removeprefix('torch.')}")
    # finite as the model holds them (float32: a float64 of 1e300 is inf there)
    broken = next((k for k in expected if not bool(torch.isfinite(
        weights[k].to(torch.float32)).all())), None)
    if broken is not None:
        raise UserError(f"{path}: state_dict.{broken}: expected finite weights (as 32-bit "
                        "floats), found nan or inf, or a value beyond 3.4e38 (a training run "
                        "that diverged?)")
    model = EtaModel(**kwargs)
    model.load_state_dict(weights)
    model.eval()
    return model


def load_blob(path: Path, what: str = "checkpoint") -> dict[str, Any]:
    """A checkpoint (or training state) read by the weights-only unpickler, holding a config
    and a state_dict."""
    if not path.exists():
        found = missing(path)
        raise UserError(f"{path}: no such {what}" if found == "no such file"
                        else f"{path}: expected a {what} file, found {found}")
    if not path.is_file():
        raise UserError(f"{path}: expected a {what} file, found a folder or special file")
    try:
        with warnings.catch_warnings():  # (torch warns of pickle protocols it reads anyway)
            warnings.simplefilter("ignore")
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:  # the weights-only unpickler refused something:
        # a global (code), or an opcode of a bare pickle (b"\x80", protocol 2+) of objects
        with open(path, "rb") as f:
            pickled = "unsupported global" in str(exc).lower() or f.read(1) == b"\x80"
        why = ("it holds pickled objects or code, not only weights" if pickled
               else "not a PyTorch file, or a damaged one")
        raise UserError(f"{path}: not a cameta-des {what} of weights ({why})") from None
    except Exception:
        raise UserError(f"{path}: not a cameta-des {what} of weights (not a PyTorch "
                        "file, or a damaged one)") from None
    if (not isinstance(blob, dict) or not isinstance(blob.get("state_dict"), dict)
            or not isinstance(blob.get("config"), dict)):
        raise UserError(f"{path}: not a cameta-des {what} (no config and state_dict)")
    return blob


MAX_CONFIG = {"floor_dim": 64, "hidden": 4096, "heads": 64}  # far above any trained model


def _config_int(path: Path, cfg: dict[str, Any], key: str) -> int:
    """``config.key`` as a positive integer within its bound."""
    value = cfg.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_CONFIG[key]:
        raise UserError(f"{path}: config.{key}: expected an integer from 1 to "
                        f"{MAX_CONFIG[key]}, found {value!r}")
    return value


__all__ = ["MAX_CONFIG", "SHIPPED", "load_blob", "load_model", "save_blob", "save_model",
           "shipped_models", "trained_tile_size"]
