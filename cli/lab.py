"""The ETA model's Lab: ``dataset``, ``train`` and ``eval``."""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from .common import (
    MAX_DATASET_MAPS,
    MAX_MAP_SIDE,
    MAX_SEED,
    Capacity,
    Connectivity,
    TileSize,
    _fail,
    _file_out,
    _int_list,
    _resolution,
    app,
)


@app.command()
def dataset(
    out: Annotated[Path, typer.Option(help="Folder for the samples and manifest.json.")],
    maps: Annotated[int, typer.Option(min=1, max=MAX_DATASET_MAPS,
                                      help="Generated warehouse maps.")] = 200,
    robots: Annotated[str, typer.Option(help="Fleet sizes, comma-separated.")] = "250,500,1000",
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED,
                                      help="Seed of the whole dataset.")] = 1,
    noise: Annotated[float, typer.Option(help="noise.forced_wait_prob of the runs.")] = 0.0,
    tile_size: TileSize = 4,
    capacity: Capacity = None,
    connectivity: Connectivity = 4,
    max_size: Annotated[int, typer.Option(
        min=20, max=MAX_MAP_SIDE, help="The generated maps' largest side in cells.")] = 100,
    map_file: Annotated[list[Path] | None, typer.Option(
        "--map", help="A map file to add samples on (repeatable; random tasks).")] = None,
    map_runs: Annotated[int, typer.Option(
        min=1, max=10_000, help="Task sets of each fleet size on each --map.")] = 8,
    jobs: Annotated[int | None, typer.Option(
        min=1, max=256, help="Worker processes (default: cores).")] = None,
) -> None:
    """Simulate training data for the ETA model (resumable: existing samples are kept)."""
    from dataclasses import asdict

    from rich.progress import Progress

    from cameta_des.lab.dataset import generate, plan_specs
    from cameta_des.movingai import load_map
    from cameta_des.outputs import make_folder
    from cameta_des.paths import reached, real

    if not 0.0 <= noise <= 1.0:  # (nan too)
        _fail(f"--noise: expected a probability from 0 to 1, got {noise}")
    fleets = _int_list(robots, "--robots")
    res = _resolution(tile_size, capacity, connectivity)
    out = reached(out)  # (new/../data is the folder data)
    files = [real(p) for p in map_file or []]
    if len(set(files)) < len(files):
        _fail("--map: a map file given twice")
    for p in files:
        load_map(p)  # a clear error before any simulation
    settings = {"maps": maps, "fleets": list(fleets), "noise": noise,
                "resolution": asdict(res), "max_size": max_size,
                "map_files": [str(p) for p in files], "map_runs": map_runs if files else 0}
    _check_dataset_out(out, {"seed": seed, **{k: v for k, v in settings.items() if k != "maps"}})
    specs = plan_specs(maps, fleets, seed, noise, max_size, res, files, map_runs)
    _check_room(specs, fleets, max_size, "lower --robots or raise --max-size")
    _check_map_room(specs, fleets, files)
    make_folder(out, "--out")  # (before the bar: a folder that cannot be made is said alone)
    with Progress() as bar:
        task = bar.add_task("simulating samples", total=len(specs))
        manifest = generate(out, specs, seed, jobs, progress=lambda: bar.advance(task),
                            settings=settings)
    splits = {s: sum(1 for r in manifest["samples"] if r["split"] == s)
              for s in ("train", "val", "test")}
    typer.echo(f"{len(manifest['samples'])} samples in {out} ({res.describe()}; {splits})")


def _check_dataset_out(out: Path, settings: dict[str, Any]) -> None:
    """A new folder, or one a dataset of the same ``settings`` (seed, fleets, noise: what its
    samples depend on) was written into (resumed): never a file, a device or a folder whose
    manifest.json is something else's."""
    from cameta_des.outputs import check_folder, check_outputs

    check_folder("--out", out)
    manifest = out / "manifest.json"
    check_outputs({"--out (its manifest.json)": manifest}, [])
    if out.is_dir() and not manifest.exists():
        from cameta_des.lab.dataset import is_sample_file

        others = sorted(p.name for p in out.iterdir()
                        if not (is_sample_file(p.name) or p.name.startswith(".")))
        if others:
            _fail(f"--out {out}: expected a new or empty folder or a dataset's, found "
                  f"{len(others)} other file{'s' if len(others) > 1 else ''} in it (such as "
                  f"{others[0]!r}): the samples would be mixed in with them; give another --out")
    if manifest.is_file():
        try:
            data = json.loads(manifest.read_text("utf-8"))
        except (ValueError, UnicodeDecodeError):
            data = None
        if not (isinstance(data, dict) and isinstance(data.get("samples"), list)):
            _fail(f"--out {out}: expected a new folder or a dataset's, found a manifest.json "
                  "that is not a dataset's (it would be overwritten); give another --out")
        flags = {"seed": "--seed", "fleets": "--robots", "noise": "--noise",
                 "resolution": "--tile-size, --capacity and --connectivity",
                 "max_size": "--max-size", "map_files": "--map", "map_runs": "--map-runs"}
        for key, value in settings.items():
            if data.get(key) != value:
                _fail(f"--out {out}: a dataset made with {key} {data.get(key)}, not {value}: "
                      f"its samples would not be this dataset's; give another --out, or the "
                      f"same {flags[key]}")


def _check_room(specs: Sequence[Any], fleets: Sequence[int], side: int, fix: str) -> None:
    """Fail for the fleets the generated maps (sides up to ``side``) have no room for."""
    room = [f for f in fleets if f not in {s.robots for s in specs}]
    if room:
        _fail(f"--robots {','.join(map(str, room))}: no generated map of at most {side} x {side} "
              f"cells has room for that fleet (robots may take 30 % of the free cells); {fix}")


def _check_map_room(specs: Sequence[Any], fleets: Sequence[int], files: Sequence[Path]) -> None:
    """Fail for a ``--map`` with room for none of the fleets; warn of the fleets one has no
    room for (they are left out on it)."""
    for path in files:
        fits = {s.robots for s in specs if s.map_file == str(path)}
        left = [f for f in fleets if f not in fits]
        if not left:
            continue
        sizes = ",".join(map(str, left))
        if not fits:
            _fail(f"--map {path}: no room for --robots {sizes} on it (robots may take 30 % of "
                  "its free cells); lower --robots or give a larger map")
        typer.echo(f"cameta-des: warning: --map {path}: no room for --robots {sizes} on it "
                   "(robots may take 30 % of its free cells): those fleets are left out on it",
                   err=True)


@app.command()
def train(
    data: Annotated[Path, typer.Option(help="A dataset folder (cameta-des dataset).")],
    out_: Annotated[str, typer.Option("--out", metavar="PATH",
                                      help="The checkpoint to write.")] = "model.pt",
    method: Annotated[Literal["dms", "ims"], typer.Option(
        help="Direct (dms) or iterative (ims) multi-step decoding.")] = "dms",
    epochs: Annotated[int, typer.Option(min=1, max=100_000)] = 20,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED)] = 0,
    resume: Annotated[bool, typer.Option(help="Go on from the last saved epoch.")] = False,
    route_load: Annotated[bool, typer.Option(
        help="Give the model each robot's mean load along its route (without it, a candidate "
             "route changes fewer robots' predictions: faster planning).")] = True,
    arrival_weight: Annotated[float, typer.Option(
        min=0.0, max=1e6, help="Weight of the arrivals' MAPE added to the loss (every "
                                "leave time's) in the MAPE epochs.")] = 0.0,
    warmup: Annotated[int, typer.Option(
        min=0, help="Epochs of Huber loss on the delays before MAPE takes over (MAPE from "
                    "the start learns nothing; an IMS model, fed the actual delays, "
                    "collapses to the naive times under MAPE: give it --warmup >= --epochs)."
    )] = 3,
    hidden: Annotated[int, typer.Option(
        min=4, max=4096, help="Width of the model's layers (the shipped models: 64; the planner's "
                    "time grows with it).")] = 64,
    queue: Annotated[str, typer.Option(
        help="Queue features of the eta edges: none; local (each robot's wait to enter a "
             "node if the node were a first-come-first-served queue of its free cells); "
             "network (the floor a network of such queues: the delays travel along the "
             "routes); replay (the floor replayed by the engine's rules without its "
             "noise: blocking, priorities, rotated cycles); network-replay (both); "
             "replay-cell (the replay at one robot a cell: knots pushed through sooner); "
             "detour-cell (that replay, and beside it one with the local planner's ways "
             "round: one-way corridors, detours, reroutes out of deadlocks).")] = "none",
    queue_messages: Annotated[bool, typer.Option(
        help="Whether the queue features also travel in HEAT's messages (to the floor nodes "
             "and robots); without, only the decoder reads them, and a robot whose queue "
             "features a candidate route changes changes no other robot's prediction "
             "(faster planning).")] = True,
    average: Annotated[int, typer.Option(
        min=1, help="Save the mean of the last N epochs' weights (stochastic weight "
                    "averaging; 1: the last epoch's).")] = 1,
) -> None:
    """Train the ETA model (progress bar; resumable; curve and model card beside it)."""
    from rich.progress import Progress

    from cameta_des.eta.data import read_manifest
    from cameta_des.eta.queues import QUEUE_KINDS
    from cameta_des.eta.train import train as run_train

    if queue not in QUEUE_KINDS:
        _fail(f"--queue: expected one of {', '.join(QUEUE_KINDS)}, found {queue!r}")
    from cameta_des.outputs import check_outputs, locked_target

    out = _file_out("--out", out_)
    # a folder, a device or the manifest: said before the bar (train checks the rest)
    check_outputs({"--out": out}, [data, data / "manifest.json"])
    with locked_target(out, "--out"):  # (one training a checkpoint)
        read_manifest(data)  # (a missing dataset said before the progress bar starts)
        with Progress() as bar:
            task = bar.add_task("training", total=None)

            def step(label: str, done: int, total: int) -> None:
                bar.update(task, description=label, completed=done, total=total)

            card = run_train(data, out, method, epochs, seed, resume, route_load=route_load,
                             arrival_weight=arrival_weight, warmup=warmup, hidden=hidden,
                             queue=queue, queue_messages=queue_messages, average=average,
                             progress=step, log=bar.console.print)
    val = card["val_mape"]
    mean = card["averaged"]
    saved = f" (the mean of epochs {mean['epochs'][0]}-{mean['epochs'][1]})" if mean else ""
    measured = ("validation MAPE not measured (the dataset has no validation split)"
                if val is None or val != val else f"validation MAPE {100 * val:.2f} %")
    typer.echo(f"{out}: {len(card['history'])} epochs, {measured}{saved}; "
               f"card {out.with_suffix('.md')}")


@app.command("eval")
def eval_(
    checkpoint: Annotated[list[Path] | None, typer.Option(
        help="A trained model (repeatable); default: the models that ship in the package.")
    ] = None,
    maps: Annotated[int, typer.Option(min=1, help="Held-out generated maps.")] = 20,
    robots: Annotated[str, typer.Option(help="Fleet sizes, comma-separated.")] = "250,500,1000",
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED,
                                      help="Seed of the held-out maps.")] = 99,
    max_size: Annotated[int, typer.Option(
        min=20, max=MAX_MAP_SIDE,
        help="The held-out maps' largest side in cells (smaller: denser fleets).")] = 100,
    map_file: Annotated[Path | None, typer.Option(
        "--map", help="Evaluate on this map file instead (random tasks, 3 runs a fleet).")] = None,
    data: Annotated[Path | None, typer.Option(
        help="Evaluate on a dataset's test split instead.")] = None,
    tile_size: TileSize = 4,
    capacity: Capacity = None,
    connectivity: Connectivity = 4,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Arrival-time RMSE, MAPE and MAE of the naive ETA and of the models (the paper's table),
    at the resolution given (a dataset's: its own)."""
    from rich.progress import Progress

    from cameta_des.eta.checkpoint import load_model, shipped_models
    from cameta_des.eta.data import samples
    from cameta_des.eta.evaluate import table
    from cameta_des.lab.heldout import held_out, on_map
    from cameta_des.paths import real

    if data is not None and map_file is not None:
        _fail("--data and --map do not go together: evaluate on a dataset's test split or on "
              "a map's runs")
    paths = checkpoint or shipped_models()
    if not paths:
        _fail("no checkpoint given and none ships in the package")
    if len({real(p) for p in paths}) < len(paths):
        _fail("--checkpoint: a file given twice")
    models = {}
    for p in paths:  # labelled by method; two of a method by file name, then by path
        m = load_model(p)
        label = next((x for x in (m.method, f"{m.method}:{p.stem}", f"{m.method}:{p}")
                      if x not in models), None)
        if label is None:
            _fail(f"--checkpoint {p}: no label for it that another model does not have")
        models[label] = m
    fleets = _int_list(robots, "--robots")
    res = _resolution(tile_size, capacity, connectivity)
    if map_file is not None:
        from cameta_des.movingai import load_map

        load_map(map_file)  # a clear error before any simulation
        source = on_map(map_file, fleets, seed, resolution=res)
        total = 3 * len(fleets)
    elif data is not None:
        from cameta_des.eta.data import TILES_OF_4, Resolution, read_manifest

        manifest = read_manifest(data)
        if res != TILES_OF_4:
            _fail(f"--data {data}: its samples were simulated at their own resolution; give "
                  "--tile-size, --capacity and --connectivity only without --data")
        made = manifest.get("resolution")
        if isinstance(made, dict):
            with contextlib.suppress(TypeError):
                res = Resolution(**made)
        rows_ = [r for r in manifest["samples"] if r["split"] == "test"]
        if not rows_:
            _fail(f"--data {data}: the dataset has no test samples (its maps are split "
                  "train / val / test by map); give a larger dataset")
        source = ((row["robots"], g) for row, g in samples(data, "test"))
        total = len(rows_)
    else:
        from cameta_des.lab.dataset import plan_specs

        specs = plan_specs(maps, fleets, seed, max_size=max_size, resolution=res)
        _check_room(specs, fleets, max_size, "lower --robots or raise --max-size")
        source = held_out(maps, fleets, seed, max_size, res)
        total = len(specs)
    from cameta_des.errors import PlacementError
    from cameta_des.eta.checkpoint import trained_tile_size

    for p, label in zip(paths, models, strict=True):
        trained = trained_tile_size(p)
        if trained != res.tile_size:  # (its scores here are off the ground it was fit on)
            typer.echo(f"cameta-des: warning: --checkpoint {p} ({label}) was trained on runs "
                       f"at tiles of {trained} x {trained} cells; at --tile-size "
                       f"{res.tile_size} its inputs are outside what it was trained on",
                       err=True)
    try:
        with Progress(transient=True) as bar:
            task = bar.add_task("evaluating", total=total)
            rows = table(source, models, progress=lambda: bar.advance(task))
    except PlacementError as exc:
        where = f"--map {map_file}: " if map_file is not None else ""
        _fail(f"{where}{str(exc).split('; lower', 1)[0]}; lower --robots")
    if json_out:
        from dataclasses import asdict

        sys.stdout.write(json.dumps({"resolution": {**asdict(res), "describe": res.describe()},
                                     "rows": rows}, indent=2) + "\n")
        return
    _print_eta_table(rows, res.describe())


def _print_eta_table(rows: list[dict[str, Any]], resolution: str) -> None:
    from rich.console import Console
    from rich.table import Table

    fleets = list(dict.fromkeys(str(r["robots"]) for r in rows))
    table = Table(title=f"arrival time: RMSE / MAPE % / MAE (s); {resolution}")
    table.add_column("method", style="bold")
    for f in fleets:
        table.add_column(f if f == "average" else f"{f} robots", justify="right")
    for method in dict.fromkeys(r["method"] for r in rows):
        cells = []
        for f in fleets:
            r = next(x for x in rows if x["method"] == method and str(x["robots"]) == f)
            cells.append(f"{r['rmse']:.2f} / {r['mape']:.2f} / {r['mae']:.2f}")
        table.add_row(method, *cells)
    Console().print(table)
