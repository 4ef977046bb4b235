"""The ETA model's training data as it lies on disk (``cameta_des.lab.dataset`` makes it).

A *sample* is the graph of a fleet's naive A* routes at time 0 (the model's input) with, from
the simulated run, the time each robot left each node of its planned route (the labels; after
a robot leaves its planned route, only its arrival at the goal stays known). Samples are
``.npz`` files (numpy arrays, no pickle); ``manifest.json`` lists them with their map, fleet
size, split and seed.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from ..outputs import save_atomic
from .graph import TILE_SIDE, EtaGraph

SPLITS = {"train": 0.8, "val": 0.1, "test": 0.1}


@dataclass(frozen=True)
class Resolution:
    """The floor the runs are simulated on: tiles of ``tile_size`` x ``tile_size`` cells,
    ``capacity`` robots a floor node (None: one a free cell), ``connectivity`` 4 or 8."""

    tile_size: int = TILE_SIDE
    capacity: int | None = None
    connectivity: int = 4

    def tiles(self) -> dict[str, Any]:
        """The scenario's ``tiles`` block."""
        cap: Any = {"cells_per_robot": 1} if self.capacity is None else self.capacity
        return {"size": self.tile_size, "capacity": cap}

    def describe(self) -> str:
        if self.tile_size == 1:
            where = "cell level" if self.capacity in (None, 1) else \
                f"cell level, {self.capacity} robots a cell"
        else:
            side = f"tiles of {self.tile_size} x {self.tile_size}"
            where = f"{side}, " + ("one robot a free cell" if self.capacity is None
                                   else f"{self.capacity} robots a tile")
        return f"{where}, {self.connectivity}-connected"


TILES_OF_4 = Resolution()  # the paper's floor, and the datasets' by default


def save_graph(graph: EtaGraph, path: Path) -> None:
    arrays = {k: v for k, v in vars(graph).items() if v is not None}

    def save(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # (a file object: numpy adds no .npz to the name)
            np.savez_compressed(f, **arrays)

    save_atomic(path, save, "--out")


UNLABELLED = ("eta_label",)  # arrays whose nan says "no label here" (a node not left)


def load_graph(path: Path) -> EtaGraph:
    """A sample written by :func:`save_graph`; a damaged or foreign file is a
    :class:`UserError` naming it."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
            graph = EtaGraph(**arrays)
    except (OSError, ValueError, TypeError, KeyError, EOFError, zipfile.BadZipFile,
            zlib.error) as exc:  # (zlib: a compressed member with damaged bytes)
        raise UserError(f"{path}: not a readable sample of this version "
                        f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]}); "
                        "make the dataset again with cameta-des dataset") from None
    odd = next((k for k, a in arrays.items() if a.dtype.kind == "f" and not bool(
        (~np.isinf(a) if k in UNLABELLED else np.isfinite(a)).all())), None)
    if odd is not None:  # (trained on, it makes the loss nan)
        raise UserError(f"{path}: {odd}: expected finite numbers, found nan or inf; make the "
                        "dataset again with cameta-des dataset")
    return graph


MAX_COUNT = 10**9  # robots or eta edges a sample may say it holds


def read_manifest(folder: Path) -> dict[str, Any]:
    """A dataset's manifest, checked: every sample a file of the folder, with its split."""
    path = folder / "manifest.json"
    if not path.is_file():
        raise UserError(f"{folder}: no manifest.json (make one with `cameta-des dataset`)")
    try:
        data: dict[str, Any] = json.loads(path.read_text("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: not a readable manifest ({exc})") from None
    if isinstance(data, dict) and data.get("complete") is False:
        raise UserError(f"{folder}: an unfinished dataset (its `cameta-des dataset` run was "
                        "stopped): run the same command again to finish it")
    rows = data.get("samples") if isinstance(data, dict) else None
    if not isinstance(rows, list):
        raise UserError(f"{path}: samples: expected a list of samples, found "
                        f"{type(rows).__name__ if isinstance(data, dict) else type(data).__name__}")
    for k, row in enumerate(rows):
        name = row.get("file") if isinstance(row, dict) else None
        if not isinstance(row, dict):
            raise UserError(f"{path}: samples[{k}]: expected a sample with its file, split "
                            f"({', '.join(SPLITS)}) and robots, found {str(row)[:80]}")
        if row.get("split") not in SPLITS:
            raise UserError(f"{path}: samples[{k}].split: expected one of "
                            f"{', '.join(SPLITS)}, found {str(row.get('split'))[:80]!r}")
        for key in ("robots", "edges", "robots_n"):  # (counts: the sample's own say)
            value = row.get(key)
            if (value is not None or key == "robots") and not (
                    isinstance(value, int) and not isinstance(value, bool)
                    and 0 <= value <= MAX_COUNT):
                raise UserError(f"{path}: samples[{k}].{key}: expected a count from 0 to "
                                f"{MAX_COUNT:,}, found {str(value)[:80]!r}")
        if not isinstance(name, str) or Path(name).name != name or name in ("", ".", ".."):
            raise UserError(f"{path}: samples[{k}].file: expected a file name in the "
                            f"dataset's folder, found {str(name)[:80]!r}")
    gone = [row["file"] for row in rows if not (folder / row["file"]).is_file()]
    if gone:
        raise UserError(f"{folder}: {len(gone)} of the manifest's {len(rows)} samples are "
                        f"missing (first {gone[0]}): run the `cameta-des dataset` command "
                        "that made it again to make them")
    return data


def manifest_digest(folder: Path) -> str:
    """What identifies a dataset's content: its manifest's digest (a copy elsewhere is the
    same dataset, one grown or made again is another)."""
    return hashlib.sha256((folder / "manifest.json").read_bytes()).hexdigest()[:16]


def samples(folder: Path, split: str) -> Iterator[tuple[dict[str, Any], EtaGraph]]:
    """The samples of ``split``, each checked against its manifest row (a file changed or
    swapped with another since the dataset was made is refused)."""
    for row in read_manifest(folder)["samples"]:
        if row["split"] == split:
            graph = load_graph(folder / row["file"])
            found = (len(graph.eta_robot), len(graph.robot_prio))
            said = (row.get("edges"), row.get("robots_n"))
            if None not in said and found != said:
                raise UserError(f"{folder / row['file']}: holds a sample of {found[1]} robots "
                                f"and {found[0]} eta edges, but manifest.json says {said[1]} "
                                f"and {said[0]}: the file was changed or swapped with another "
                                "since the dataset was made; make the dataset again")
            yield row, graph


__all__ = ["SPLITS", "TILES_OF_4", "Resolution", "load_graph", "manifest_digest", "read_manifest",
           "samples", "save_graph"]
