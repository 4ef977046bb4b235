"""MovingAI .map/.scen loading: real benchmark files, and malformed ones with line numbers."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import MAP_DIR, write_map

from cameta_des.errors import MapError
from cameta_des.gridmap import load_image
from cameta_des.movingai import load_map, load_scen

MAPS = ["empty-32-32", "maze-32-32-2", "random-32-32-10", "room-32-32-4",
        "warehouse-10-20-10-2-1"]


@pytest.mark.parametrize("name", MAPS)
def test_benchmark_maps_and_scens_load(name: str) -> None:
    grid = load_map(MAP_DIR / f"{name}.map")
    entries = load_scen(MAP_DIR / f"{name}-random-1.scen", grid)
    assert grid.width > 0 and grid.n_free > 0 and len(entries) > 100
    assert all(grid.is_free(e.start) and grid.is_free(e.goal) for e in entries)


def test_rows_are_y_from_the_top(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path, ["@..", "..."]))
    assert (grid.width, grid.height) == (3, 2)
    assert not grid.is_free((0, 0)) and grid.is_free((0, 1)) and grid.is_free((2, 0))


@pytest.mark.parametrize("text, line, problem", [
    ("type grid\nheight 1\nwidth 1\nmap\n.\n", 1, "expected 'type octile'"),
    ("type octile\nheight x\nwidth 1\nmap\n.\n", 2, "expected 'height N'"),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n", 5, "expected 2 map rows"),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", 6, "expected a row of 3 characters"),
    ("type octile\nheight 1\nwidth 2\nfoo\n..\n", 4, "expected 'map'"),
    ("type octile\nheight 1\nwidth 2\nmap\n@@\n", None, "no free cell"),
    ("type " + "x" * 1_000_000 + "\n", 1, "found 'type xxxx"),  # (cut short: below)
    ("\x00" * 300, None, "not a text file (byte 0 is a NUL)"),
    ("\ufefftype octile\n", None, "byte 0 is a UTF-8 byte order mark"),
])
def test_malformed_maps_are_rejected_with_line_numbers(tmp_path: Path, text: str,
                                                       line: int | None, problem: str) -> None:
    path = tmp_path / "bad.map"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(MapError) as info:
        load_map(path)
    assert problem in str(info.value) and len(str(info.value)) < 300
    assert info.value.line == line


@pytest.mark.parametrize("row, problem", [
    ("0\tm.map\t3\t1\t0\t0\t9\t0\t1", "goal [9, 0] is outside the map"),
    ("0\tm.map\t3\t1\t0\t0\t2\t0", "expected 9 tab-separated fields"),
    ("0\tm.map\t3\t1\ta\t0\t2\t0\t1", "expected integers and a number"),
    ("0\tm.map\t4\t1\t0\t0\t2\t0\t1", "the line is for a 4x1 map"),
    ("0\tm.map\t3\t1\t1\t0\t2\t0\t1", "start [1, 0] is on an obstacle"),
    # a .scen made for another map of the same size was taken as this map's
    ("0\tother.map\t3\t1\t0\t0\t2\t0\t1",
     "the line is for the map 'other.map' (its second field), but the scenario's map is "
     "'m.map'"),
])
def test_malformed_scen_lines(tmp_path: Path, row: str, problem: str) -> None:
    grid = load_map(write_map(tmp_path, [".@."]))
    path = tmp_path / "bad.scen"
    path.write_text("version 1\n" + row + "\n")
    with pytest.raises(MapError, match=re.escape(problem)) as info:
        load_scen(path, grid)
    assert info.value.line == 2


def test_image_maps_threshold_and_negate(tmp_path: Path) -> None:
    from PIL import Image

    pixels = np.array([[255, 0, 255], [200, 100, 30]], dtype=np.uint8)
    for ext in ("png", "pgm"):
        path = tmp_path / f"m.{ext}"
        Image.fromarray(pixels).save(path)
        grid = load_image(path, threshold=0.5)
        assert grid.free.tolist() == [[True, False, True], [True, False, False]]
        assert load_image(path, 0.5, negate=True).free.tolist() == \
            [[False, True, False], [False, True, True]]
    # 16-bit images by their own full scale (a 1.5 % grey block is dark, not clipped to white)
    wide = np.full((16, 16), 65535, dtype=np.uint16)
    wide[2:7, 2:7] = 1000
    Image.fromarray(wide).save(tmp_path / "w.png")
    (tmp_path / "w.pgm").write_bytes(b"P5 16 16 65535\n" + wide.astype(">u2").tobytes())
    for name in ("w.png", "w.pgm"):
        assert int(load_image(tmp_path / name).free.sum()) == 256 - 25, name
    bad = tmp_path / "x.png"
    bad.write_text("not an image")
    with pytest.raises(MapError, match="not a readable PGM/PNG image"):
        load_image(bad)


def test_an_image_of_too_many_pixels_is_refused_from_its_header(tmp_path: Path) -> None:
    import resource
    import warnings

    from PIL import Image

    path = tmp_path / "huge.png"  # ~170 kB that decode to 144 million pixels
    Image.new("L", (12000, 12000), 255).save(path, optimize=True)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PIL's bomb warning is not shown either
        with pytest.raises(MapError, match=r"huge.png: expected an image of at most "
                                           r"4096 x 4096 pixels, found 12000 x 12000"):
            load_image(path)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss < 100_000  # kB
    long = tmp_path / "long.png"  # few pixels, but a side past a .map's (it was accepted)
    Image.new("L", (5000, 10), 255).save(long)
    with pytest.raises(MapError, match=r"long.png: expected an image of at most 4096 x 4096 "
                                       r"pixels, found 5000 x 10"):
        load_image(long)
    for name, data, says in (  # PGMs Pillow refuses: named, not a crash
            ("huge.pgm", b"P5\n99999 99999\n255\n" + bytes(100), "at most 4096 x 4096"),
            ("neg.pgm", b"P2\n3 2\n255\n0 255 -9\n255 255 255\n", "Channel value is negative"),
            ("max0.pgm", b"P5\n3 2\n0\n" + bytes(6), "maxval must be greater than 0")):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(MapError, match=f"{name}: .*{says}"):
            load_image(tmp_path / name)


def test_a_cell_that_is_no_movingai_terrain_is_named(tmp_path: Path) -> None:
    odd = tmp_path / "odd.map"  # (it was read as a wall without a word)
    odd.write_text("type octile\nheight 2\nwidth 4\nmap\n....\n..Z.\n")
    with pytest.raises(MapError, match=r"odd.map:6: unknown cell 'Z' at x = 2 \(expected one "
                                       r"of \. @ G O S T W\)"):
        load_map(odd)


def test_a_map_past_the_size_limit_is_refused_from_its_header(tmp_path: Path) -> None:
    wide = tmp_path / "wide.map"
    wide.write_text("type octile\nheight 2\nwidth 5000\nmap\n" + ("." * 5000 + "\n") * 2)
    with pytest.raises(MapError, match=r"wide.map:2: expected a map of at most 4096 x 4096 "
                                       r"cells, found 5000 x 2"):
        load_map(wide)
    big = tmp_path / "big.map"
    with open(big, "wb") as f:
        f.truncate(65 << 20)  # sparse: nothing read
    with pytest.raises(MapError, match="expected a file of at most 64 MiB, found 65 MiB"):
        load_map(big)
