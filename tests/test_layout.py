"""``cameta-des map``: a floor's figures, its narrow places, its MovingAI file and picture."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from helpers import MAP_DIR, ROOT, write_map
from PIL import Image

from cameta_des.floor import load_grid, make_tiles
from cameta_des.gridmap import GridMap
from cameta_des.layout import cut_nodes, figures, picture, splits
from cameta_des.movingai import load_map
from cameta_des.scenario import load_scenario
from cameta_des.tiles import build_tiles

EXE = [sys.executable, "-m", "cameta_des.cli.main"]

# two rooms joined by a one-cell door at (3, 1), and a separate pocket at (7, 3)
ROOMS = ["...@...@",
         ".......@",
         "...@...@",
         "@@@@@@@."]


def test_figures_of_a_hand_made_floor(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ROOMS))
    tiles = build_tiles(grid, 1, 4)
    info = figures(grid, tiles, robots=4)
    assert info["free_cells"] == 20 and info["obstacle_fraction"] == round(1 - 20 / 32, 4)
    assert info["components"] == 2 and info["largest_component_fraction"] == round(19 / 20, 4)
    assert info["nodes"] == 20 and info["capacity"] == 20 and info["narrow_nodes"] == 20
    assert info["floor_use"] == round(4 / 20, 4)
    # the door, and the cells beside it that every crossing passes: (2,1), (3,1), (4,1)
    door = {int(tiles.cell_node[grid.index_of(c)]) for c in ((2, 1), (3, 1), (4, 1))}
    assert set(cut_nodes(tiles)) == door
    # at tiles of 2 the rooms' tiles merge: the door tile (2..3, 0..1) is still a gate
    coarse = build_tiles(grid, 2, 4, capacity=None, cells_per_robot=1.0)
    assert figures(grid, coarse)["tiles"] == 8
    assert cut_nodes(coarse) == [v for v in range(coarse.n_nodes) if splits(coarse, v) > 1]


def test_cut_nodes_match_brute_force_on_generated_warehouses() -> None:
    for seed in (1, 3):
        scn = load_scenario(ROOT / "scenarios" / "warehouse-500.yaml", [f"seed={seed}"])
        grid = load_grid(scn.map, scn.seed)
        tiles = make_tiles(scn, grid)
        brute = [v for v in range(tiles.n_nodes) if splits(tiles, v) > 1]
        assert cut_nodes(tiles) == brute
    assert brute  # seed 3's bottleneck walls leave pockets behind their doors


def test_picture_marks_walls_gates_and_stations(tmp_path: Path) -> None:
    free = np.ones((6, 9), dtype=bool)
    free[:, 4] = False
    free[2, 4] = True  # a door in a wall
    grid = GridMap(free=free, stations=((0, 0),))
    tiles = build_tiles(grid, 1, 4)
    w, h = picture(grid, tiles, tmp_path / "f.png", scale=5)
    img = np.asarray(Image.open(tmp_path / "f.png").convert("RGB"))
    assert (w, h) == (45, 30) and img.shape == (30, 45, 3)
    px = img[::5, ::5]  # one pixel per cell
    assert tuple(px[0, 4]) == (40, 40, 48)  # wall
    assert tuple(px[2, 4]) == (230, 90, 70)  # the door: a cut node
    assert tuple(px[0, 0]) == (60, 120, 230)  # the station
    assert tuple(px[5, 8]) == (236, 236, 230)  # plain floor


def test_map_command_writes_a_movingai_file_that_runs(tmp_path: Path) -> None:
    out, png = tmp_path / "gen.map", tmp_path / "gen.png"
    p = subprocess.run([*EXE, "map", str(ROOT / "scenarios" / "demo.yaml"), "--out", str(out),
                        "--png", str(png), "--json"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    scn = load_scenario(ROOT / "scenarios" / "demo.yaml")
    grid = load_grid(scn.map, scn.seed)
    assert np.array_equal(load_map(out).free, grid.free)  # the same floor, as a file
    assert info["free_cells"] == grid.n_free and info["stations"] == [list(c) for c in
                                                                       grid.stations]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the written file is a map like any other
    q = subprocess.run([*EXE, "run", "--map", str(out), "--robots", "5", "--headless",
                        "--no-log", "--json"], capture_output=True, text=True, timeout=120)
    assert q.returncode == 0, q.stderr
    assert json.loads(q.stdout)["arrived"] == 5


def test_map_command_on_a_movingai_map_and_bad_input(tmp_path: Path) -> None:
    movingai = MAP_DIR / "warehouse-10-20-10-2-1.map"
    p = subprocess.run([*EXE, "map", "--map", str(movingai), "--tile-size", "1"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert str(load_map(movingai).n_free) in p.stdout
    assert "robots" not in p.stdout  # no fleet without a scenario
    bad = write_map(tmp_path, ["..", ".x."])
    q = subprocess.run([*EXE, "map", "--map", str(bad)], capture_output=True, text=True,
                       timeout=120)
    assert q.returncode == 2 and "Traceback" not in q.stderr
    assert "m.map:6: expected a row of 2 characters (width), found 3" in q.stderr
    r = subprocess.run([*EXE, "map"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "give a scenario file or --map" in r.stderr
