"""Tiles on hand-made maps: stacked nodes, association edges, capacities, features."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import write_map

from cameta_des.errors import TaskError
from cameta_des.movingai import load_map
from cameta_des.runner import prepare
from cameta_des.scenario import scenario_from_dict
from cameta_des.tiles import FEATURE_NAMES, admits, build_tiles

pytestmark = pytest.mark.pure_python  # (also run with nothing compiled)


def test_a_wall_splits_a_tile_into_stacked_nodes(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["..@...", "..@...", "......"]))
    tiles = build_tiles(grid, 3, 4)
    # tile (0,0) covers columns 0-2: the wall at x=2 does not split it (x 0-1 connect below)
    # tile (1,0) covers columns 3-5: one node
    assert tiles.n_nodes == 2
    grid2 = load_map(write_map(tmp_path, [".@.", ".@.", ".@."], "w"))
    split = build_tiles(grid2, 3, 4)
    assert split.n_nodes == 2 and split.features[0, FEATURE_NAMES.index("stacked")] == 2
    # the two sides touch nothing across the wall: only self-loops
    assert split.edges.tolist() == [[0, 0], [1, 1]]


def test_association_edges_follow_legal_moves(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["..", ".."]))
    four = build_tiles(grid, 1, 4)
    eight = build_tiles(grid, 1, 8)
    loops = {(n, n) for n in range(4)}
    assert len({tuple(e) for e in four.edges.tolist()} - loops) == 8  # 4 sides, both ways
    assert len({tuple(e) for e in eight.edges.tolist()} - loops) == 12  # + 2 diagonals
    blocked = load_map(write_map(tmp_path, [".@", ".."], "c"))
    no_cut = build_tiles(blocked, 1, 8)
    diag = (blocked.index_of((0, 0)), blocked.index_of((1, 1)))
    assert list(diag) not in no_cut.edges.tolist()


def test_capacities_fixed_or_per_free_cells(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["....@.", "....@@"]))
    assert build_tiles(grid, 2, 4, capacity=3).capacity.tolist() == [3, 3, 3]
    per = build_tiles(grid, 2, 4, capacity=None, cells_per_robot=2)
    assert per.node_size.tolist() == [4, 4, 1]
    assert per.capacity.tolist() == [2, 2, 1]


def test_static_features(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["....", ".@..", "....", "...."]))
    tiles = build_tiles(grid, 2, 4)
    f = dict(zip(FEATURE_NAMES, tiles.features[0], strict=True))
    assert f["free_fraction"] == 0.75 and f["tile_free_fraction"] == 0.75
    assert f["open_e"] == 0.5 and f["open_s"] == 0.5 and f["open_n"] == 0.0
    assert f["degree"] == 2 / 8
    assert np.all((tiles.features[:, 8:] > 0) & (tiles.features[:, 8:] < 1))
    assert tiles.cell_node[grid.index_of((3, 3))] == 3


def test_a_node_admits_one_robot_per_free_cell_by_default(tmp_path: Path) -> None:
    write_map(tmp_path, ["....@", "..@..", "....."])
    scn = scenario_from_dict({"map": {"file": str(tmp_path / "m.map")}, "fleet": {"robots": 2},
                              "tiles": {"size": 2}})
    prep = prepare(scn)
    assert prep.tiles.capacity.tolist() == prep.tiles.node_size.tolist()
    assert admits(prep.tiles, scn.tiles.describe()) == \
        f"1 robot per free cell: 1-4 a node, {prep.grid.n_free} in all"


def test_too_many_robots_says_how_many_fit_and_which_key(tmp_path: Path) -> None:
    write_map(tmp_path, ["........", "........"])
    scn = scenario_from_dict({"map": {"file": str(tmp_path / "m.map")}, "fleet": {"robots": 5},
                              "tiles": {"size": 2, "capacity": 1}})
    with pytest.raises(TaskError) as err:
        prepare(scn)
    msg = str(err.value)
    assert "cannot place 5 robots: 4 fit" in msg and "fleet.robots" in msg
    assert "tiles.capacity" in msg and "--capacity" in msg
    # as many robots as a node admits, past the cells: more capacity would not help
    scn = scenario_from_dict({"map": {"file": str(tmp_path / "m.map")}, "fleet": {"robots": 17},
                              "tiles": {"size": 2, "capacity": 1000}})
    with pytest.raises(TaskError) as err:
        prepare(scn)
    msg = str(err.value)
    assert "cannot place 17 robots: each starts on a free cell of its own and this floor " \
        "has 16" in msg and "fleet.robots" in msg and "--capacity" not in msg
