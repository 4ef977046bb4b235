"""MovingAI benchmark files: ``.map`` grids and ``.scen`` start/goal lists.

Format (https://movingai.com/benchmarks/formats.html): a map starts with ``type octile``,
``height H``, ``width W``, ``map``, then H rows of W characters; ``.`` (and ``G``, ``S``) are
passable, everything else (``@``, ``T``, ``O``, ``W``) is blocked. A scenario starts with
``version 1`` and has one tab-separated line per problem:
``bucket map width height start_x start_y goal_x goal_y optimal_length``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePath

import numpy as np

from .errors import MapError, quoted
from .gridmap import MAX_SIDE, GridMap
from .paths import missing
from .types import Cell

PASSABLE = frozenset(".GS")
CELLS = frozenset(".GS@OTW")  # MovingAI's terrain: free (. G S), walls (@ O T), water (W)


@dataclass(frozen=True)
class ScenEntry:
    """One line of a ``.scen`` file."""

    bucket: int
    map_name: str
    width: int
    height: int
    start: Cell
    goal: Cell
    optimal_length: float
    optimal_text: str
    line: int


MAX_FILE_BYTES = 64 << 20  # a 4096 x 4096 map is 16 MiB; a .scen of 100,000 robots, ~10 MiB


def _read_text(path: Path) -> list[str]:
    if not path.is_file():
        found = missing(path)
        raise MapError(path, found if found == "no such file" else f"expected a file, found "
                       f"{found}")
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise MapError(path, f"expected a file of at most {MAX_FILE_BYTES >> 20} MiB, found "
                       f"{size / (1 << 20):,.0f} MiB")
    try:
        text = path.read_text(encoding="ascii")
    except UnicodeDecodeError as exc:
        what = "a UTF-8 byte order mark" if path.read_bytes()[:3] == b"\xef\xbb\xbf" \
            else "not ASCII"
        raise MapError(path, f"not a text file of ASCII (byte {exc.start} is {what})"
                       ) from None
    if "\x00" in text:
        raise MapError(path, f"not a text file (byte {text.index(chr(0))} is a NUL)")
    return text.splitlines()


def _header_int(path: Path, lines: list[str], i: int, key: str) -> int:
    if i >= len(lines):
        raise MapError(path, f"expected '{key} N', found the end of the file", i + 1)
    parts = lines[i].split()
    if len(parts) != 2 or parts[0] != key or not parts[1].isdigit() or int(parts[1]) == 0:
        raise MapError(path, f"expected '{key} N' with N > 0, found {quoted(lines[i])}", i + 1)
    return int(parts[1])


def map_text(grid: GridMap) -> str:
    """``grid`` as a MovingAI ``.map`` file (what a generated map is attached to its log as,
    and what ``cameta-des map --out`` writes)."""
    rows = ["".join("." if f else "@" for f in row) for row in grid.free]
    return f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n" + "\n".join(rows) + "\n"


def load_map(path: Path) -> GridMap:
    """Read a MovingAI ``.map`` file; malformed files are rejected with their line number."""
    lines = _read_text(path)
    if not lines or lines[0].split() != ["type", "octile"]:
        found = lines[0] if lines else "an empty file"
        raise MapError(path, f"expected 'type octile' on the first line, found {quoted(found)}", 1)
    # height and width may come in either order
    keys = [ln.split()[0] if ln.split() else "" for ln in lines[1:3]]
    if keys == ["width", "height"]:
        width, height = _header_int(path, lines, 1, "width"), _header_int(path, lines, 2, "height")
    else:
        height, width = _header_int(path, lines, 1, "height"), _header_int(path, lines, 2, "width")
    if width > MAX_SIDE or height > MAX_SIDE:
        raise MapError(path, f"expected a map of at most {MAX_SIDE} x {MAX_SIDE} cells, found "
                       f"{width} x {height}", 2)
    if len(lines) < 4 or lines[3].strip() != "map":
        raise MapError(path, "expected 'map' after the header", 4)
    rows = lines[4:]
    while rows and not rows[-1].strip():
        rows.pop()
    if len(rows) != height:
        raise MapError(path, f"expected {height} map rows (height), found {len(rows)}",
                       4 + min(len(rows), height) + (len(rows) > height))
    free = np.zeros((height, width), dtype=bool)
    for y, row in enumerate(rows):
        row = row.rstrip("\r")
        if len(row) != width:
            raise MapError(path, f"expected a row of {width} characters (width), "
                           f"found {len(row)}", 5 + y)
        unknown = set(row) - CELLS
        if unknown:
            ch = min(unknown)
            raise MapError(path, f"unknown cell {ch!r} at x = {row.index(ch)} (expected one of "
                           f"{' '.join(sorted(CELLS))})", 5 + y)
        free[y] = [ch in PASSABLE for ch in row]
    if not free.any():
        raise MapError(path, "the map has no free cell")
    return GridMap(free=free, name=path.stem, source=str(path))


def load_scen(path: Path, grid: GridMap | None = None) -> list[ScenEntry]:
    """Read a MovingAI ``.scen`` file, checking it against ``grid`` when given."""
    lines = _read_text(path)
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        found = lines[0] if lines else "an empty file"
        raise MapError(path, f"expected 'version 1' on the first line, found {quoted(found)}", 1)
    out: list[ScenEntry] = []
    for n, ln in enumerate(lines[1:], start=2):
        if not ln.strip():
            continue
        parts = ln.split("\t")
        if len(parts) != 9:
            parts = ln.split()
        if len(parts) != 9:
            raise MapError(path, "expected 9 tab-separated fields (bucket map width height "
                           f"start_x start_y goal_x goal_y optimal_length), found {len(parts)}", n)
        try:
            bucket, w, h, sx, sy, gx, gy = (int(parts[i]) for i in (0, 2, 3, 4, 5, 6, 7))
            opt = float(parts[8])
        except ValueError:
            raise MapError(path, f"expected integers and a number, found {quoted(ln.strip())}",
                           n) from None
        entry = ScenEntry(bucket, parts[1], w, h, (sx, sy), (gx, gy), opt, parts[8].strip(), n)
        if grid is not None:
            _check_entry(path, entry, grid)
        out.append(entry)
    if not out:
        raise MapError(path, "the scenario file lists no start/goal pair")
    return out


def _check_entry(path: Path, e: ScenEntry, grid: GridMap) -> None:
    named = PurePath(e.map_name.strip().replace("\\", "/")).name
    if named and grid.source is not None and Path(grid.source).suffix == ".map" and \
            named != Path(grid.source).name:
        raise MapError(path, f"the line is for the map {quoted(named)} (its second field), but "
                       f"the scenario's map is {Path(grid.source).name!r} (a copy of that "
                       f"map: name it {named!r}, or give the .scen of this map)", e.line)
    if (e.width, e.height) != (grid.width, grid.height):
        raise MapError(path, f"the line is for a {e.width}x{e.height} map, but "
                       f"{grid.name} is {grid.width}x{grid.height}", e.line)
    for what, cell in (("start", e.start), ("goal", e.goal)):
        if not grid.in_bounds(cell):
            raise MapError(path, f"{what} {list(cell)} is outside the map", e.line)
        if not grid.is_free(cell):
            raise MapError(path, f"{what} {list(cell)} is on an obstacle", e.line)


__all__ = ["PASSABLE", "ScenEntry", "load_map", "load_scen", "map_text"]
