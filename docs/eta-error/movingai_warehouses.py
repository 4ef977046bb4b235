"""Warehouse maps drawn by the MovingAI benchmark's rule, for the cell-level model's data.

``warehouse-B-R-L-D-A`` of the benchmark (Stern et al., 2019) is a wall ring round a free
floor with B x R shelf blocks of L x D cells, aisles A cells wide between and round them, and
25 free columns either side: ``warehouse-10-20-10-2-1`` (in ``scenarios/maps``) is exactly
``draw(10, 20, 10, 2, 1, 25)``, and ``warehouse-10-20-10-2-2`` (170 x 84, not in the repo)
would be ``draw(10, 20, 10, 2, 2, 25)``. The training set draws other shapes of the same kind
(never those two): one- and two-cell aisles, other block counts, shelf lengths and margins.

    python docs/eta-error/movingai_warehouses.py OUT_DIR     # writes the 14 maps
"""

from __future__ import annotations

import sys
from pathlib import Path

# (blocks across, blocks down, shelf length, shelf depth, aisle width, side margin)
SHAPES = [(8, 16, 10, 2, 1, 20), (12, 14, 8, 2, 1, 15), (6, 20, 12, 2, 1, 10),
          (10, 12, 10, 2, 1, 25), (9, 18, 9, 2, 1, 18), (7, 22, 11, 2, 1, 12),
          (8, 16, 10, 2, 2, 20), (12, 14, 8, 2, 2, 15), (6, 18, 12, 2, 2, 10),
          (10, 12, 10, 2, 2, 25), (9, 20, 10, 2, 2, 20), (11, 18, 9, 2, 2, 22),
          (8, 22, 10, 2, 2, 14), (12, 16, 10, 2, 2, 18)]


def draw(blocks_x: int, blocks_y: int, length: int, depth: int, aisle: int,
         margin: int) -> str:
    """The map file's text (MovingAI's format: ``T`` a wall, ``.`` free)."""
    w = 2 + 2 * margin + blocks_x * length + (blocks_x - 1) * aisle
    h = 2 + (blocks_y + 1) * aisle + blocks_y * depth
    rows = [["T" if x in (0, w - 1) or y in (0, h - 1) else "." for x in range(w)]
            for y in range(h)]
    for j in range(blocks_y):
        y0 = 1 + aisle + j * (depth + aisle)
        for i in range(blocks_x):
            x0 = 1 + margin + i * (length + aisle)
            for y in range(y0, y0 + depth):
                rows[y][x0:x0 + length] = ["T"] * length
    return f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(map("".join, rows)) + "\n"


if __name__ == "__main__":
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    for shape in SHAPES:
        name = "wh-{}-{}-{}-{}-{}-m{}.map".format(*shape)
        (out / name).write_text(draw(*shape))
        print(out / name)
