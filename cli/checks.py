"""Looking before running: ``validate`` (a scenario or a sweep, every run prepared) and
``map`` (a floor's figures, its picture and its file)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from .common import (
    _fail,
    _file_out,
    _print_table,
    _stderr_console,
    _warn_caveats,
    app,
)
from .runs import CAPACITY_HELP, _one_source, _overrides, _prompt_stop, _scenario


@app.command()
def validate(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file, or a sweep spec.")],
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="KEY.PATH=VALUE", help="Override a scenario key (repeatable).")] = None,
) -> None:
    """Check a scenario and print it resolved (a sweep spec: every run's scenario, and what
    the sweep runs). A scenario's map, tiles, robots and routes are made as a run makes them:
    what a run refuses, validate refuses."""
    import yaml

    from cameta_des.errors import KeyedTaskError
    from cameta_des.runner import prepare
    from cameta_des.sweep import is_sweep_file, load_sweep

    if is_sweep_file(scenario):
        swp = load_sweep(scenario, [], None, set_ or [])
        _prepare_runs(scenario, swp)
        sys.stdout.write(yaml.safe_dump(swp.outline(), sort_keys=False,
                                        default_flow_style=None, width=100))
        return
    scn = _scenario(scenario, None, set_ or [])
    if scn.planner.checkpoint is not None:  # as run would read it
        from cameta_des.eta.checkpoint import load_model

        load_model(scn.planner.checkpoint)
    try:
        with _prompt_stop():
            prepare(scn)
    except KeyedTaskError as exc:  # named by its keys: the file they are in, too
        _fail(f"{scenario}: {exc}")
    sys.stdout.write(scn.to_yaml())
    _warn_caveats(scn)


@app.command("map")
def map_(
    scenario: Annotated[Path | None, typer.Argument(help="Scenario YAML file.")] = None,
    map_file: Annotated[Path | None, typer.Option("--map", help="A MovingAI .map file.")] = None,
    tile_size: Annotated[int | None, typer.Option(help="tiles.size")] = None,
    connectivity: Annotated[int | None, typer.Option(help="map.connectivity: 4 or 8")] = None,
    capacity: Annotated[str | None, typer.Option(help=CAPACITY_HELP)] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="KEY.PATH=VALUE", help="Override a scenario key (repeatable).")] = None,
    out_: Annotated[str | None, typer.Option(
        "--out", metavar="PATH",
        help="Write the map as a MovingAI .map file (e.g. a generated one, to edit).")] = None,
    png_: Annotated[str | None, typer.Option(
        "--png", metavar="PATH", help="Draw the floor as a PNG.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the figures as JSON.")] = False,
) -> None:
    """A scenario's floor: cells, tiles, nodes, capacity, narrow places (--out, --png)."""
    from cameta_des.floor import load_grid, make_tiles
    from cameta_des.layout import figures, picture
    from cameta_des.movingai import map_text
    from cameta_des.outputs import check_outputs, check_replaceable, write_atomic

    _one_source(scenario, map_file)
    sets = _overrides(None, None, None, None, tile_size, connectivity, set_ or [], False,
                      capacity)
    scn = _scenario(scenario, map_file, sets)
    out, png = _file_out("--out", out_), _file_out("--png", png_)
    if png is not None and png.suffix.lower() != ".png":
        _fail(f"--png {png}: expected a file name ending in .png, got {png.suffix or 'none'}")
    if out is not None and out.suffix.lower() != ".map":  # (a MovingAI map's text)
        _fail(f"--out {out}: expected a file name ending in .map, got {out.suffix or 'none'}")
    check_outputs({"--out": out, "--png": png}, [scenario, scn.map.file, scn.map.image])
    check_replaceable("--out", out, b"type ", "a MovingAI map (.map)")
    check_replaceable("--png", png, b"\x89PNG", "a PNG picture")
    grid = load_grid(scn.map, scn.seed)
    tiles = make_tiles(scn, grid)
    # a fleet only a scenario file names
    info = figures(grid, tiles, scn.robots if scenario is not None else None,
                   scn.tiles.describe())
    if out is not None:
        write_atomic(out, map_text(grid), "--out")
        info["written"] = str(out)
    if png is not None:
        w, h = picture(grid, tiles, png, flag="--png")
        info["picture"] = f"{png} ({w} x {h} px)"
    if json_out:
        sys.stdout.write(json.dumps(info, indent=2) + "\n")
        return
    stations = info.pop("stations")
    info["stations"] = len(stations)
    _print_table(f"map: {info['map']}", {k: v for k, v in info.items() if v is not None})


def _prepare_runs(spec: Path, swp: Any) -> None:
    """Every run of a sweep prepared as it would be (its map, tiles, robots and routes):
    what a run would fail on, validate refuses, naming the run."""
    from rich.progress import Progress

    from cameta_des.errors import UserError
    from cameta_des.runner import prepare
    from cameta_des.scenario import Scenario

    with _prompt_stop(), Progress(console=_stderr_console(), transient=True) as bar:
        for run in bar.track(swp.runs, description="preparing the runs"):
            try:
                prepare(Scenario.model_validate(run.scenario))
            except UserError as exc:
                _fail(f"{spec}: the run {run.label()}: {exc}")
