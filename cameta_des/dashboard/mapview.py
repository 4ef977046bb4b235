"""The map on a terminal: half-block pixels (two map rows per text row), robots painted by
state, an optional tile-occupancy heat overlay, goals on demand, zoom, pan and follow.

:class:`MapPainter` does the work with numpy and caches styles, so a frame with a thousand
robots costs a few milliseconds; :class:`MapView` is the Textual widget around it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual import events
from textual.message import Message
from textual.strip import Strip
from textual.widget import Widget
from textual.widgets import Static

from ..types import ARRIVED, FORCED, IDLE, LATE, MOVING, WAITING, Cell
from .source import Scene
from .state import DashState

# palette: index -> colour
OUTSIDE, WALL, FLOOR, ROUTE, GOAL, SELECTED = 0, 1, 2, 3, 4, 5
HEAT0 = 6  # HEAT0 .. HEAT0 + 4: occupancy 1-25 %, ..., 100 %
ROBOT0 = 11  # ROBOT0 + state
PALETTE = [
    "#000000", "#6c6c6c", "#14181c", "#2f5d8a", "#3f8fff", "#ffffff",
    "#183a24", "#3d5a1c", "#7a6a12", "#8a3a12", "#8f1616",
    "#9a9ab0", "#3ddc5a", "#ff9f1a", "#b070ff", "#4fb3bf", "#ff3b3b",
]
STATE_COLOUR = {IDLE: ROBOT0 + IDLE, MOVING: ROBOT0 + MOVING, WAITING: ROBOT0 + WAITING,
                FORCED: ROBOT0 + FORCED, ARRIVED: ROBOT0 + ARRIVED, LATE: ROBOT0 + LATE}
# (arrived: parked on its goal, fleet.at_goal stay; a robot that left the floor has no cell)
GLYPHS = {IDLE: "○", MOVING: "●", WAITING: "◼", FORCED: "✱", ARRIVED: "◇", LATE: "!"}
# painted last wins: a late or waiting robot shows over a moving one in the same pixel
PAINT_ORDER = (ARRIVED, IDLE, MOVING, FORCED, WAITING, LATE)
ZOOMS = ("fit", 1.0, 2.0, 4.0)


@dataclass
class View:
    """Which part of the map is on screen."""

    zoom: str | float = "fit"
    x0: float = 0.0  # map cell at the left edge
    y0: float = 0.0  # map cell at the top edge
    heat: bool = False
    goals: bool = False
    follow: int | None = None
    selected: int | None = None


class MapPainter:
    """Paints a :class:`DashState` into text rows of a given size."""

    def __init__(self, scene: Scene) -> None:
        grid = scene.grid
        self.width, self.height = grid.width, grid.height
        self.cells = np.where(grid.free, FLOOR, WALL).astype(np.int16)
        index = grid.index_grid
        node = np.full(index.shape, -1, dtype=np.int64)
        node[index >= 0] = scene.tiles.cell_node[index[index >= 0]]
        self.node_of = node
        self.capacity = scene.tiles.capacity.astype(np.float64)
        self._styles: dict[tuple[int, int], Style] = {}
        self._glyph_styles: dict[tuple[int, int], Style] = {}

    def scale(self, view: View, cols: int, rows: int) -> float:
        """Pixels per map cell (a text row holds two pixel rows)."""
        if view.zoom == "fit":
            return min(cols / self.width, 2 * rows / self.height)
        assert isinstance(view.zoom, float)
        return view.zoom

    def clamp(self, view: View, cols: int, rows: int) -> None:
        """Keep the viewport on the map (centred when the map is smaller than the view)."""
        z = self.scale(view, cols, rows)
        vw, vh = cols / z, 2 * rows / z
        view.x0 = (self.width - vw) / 2 if vw >= self.width else min(max(view.x0, 0.0),
                                                                    self.width - vw)
        view.y0 = (self.height - vh) / 2 if vh >= self.height else min(max(view.y0, 0.0),
                                                                      self.height - vh)

    def centre(self, view: View, cell: tuple[int, int], cols: int, rows: int) -> None:
        z = self.scale(view, cols, rows)
        view.x0 = cell[0] + 0.5 - cols / z / 2
        view.y0 = cell[1] + 0.5 - rows / z
        self.clamp(view, cols, rows)

    def raster(self, state: DashState, view: View, cols: int, rows: int,
               ) -> npt.NDArray[np.int16]:
        """``(2 rows, cols)`` palette indices of what the view shows."""
        z = self.scale(view, cols, rows)
        xs = np.floor(view.x0 + (np.arange(cols) + 0.5) / z).astype(np.int64)
        ys = np.floor(view.y0 + (np.arange(2 * rows) + 0.5) / z).astype(np.int64)
        okx = (xs >= 0) & (xs < self.width)
        oky = (ys >= 0) & (ys < self.height)
        base = self.cells
        if view.heat:
            occ = np.asarray(state.fleet.occupancy, dtype=np.float64) / self.capacity
            level = np.where(occ > 0, HEAT0 + np.minimum(4, (occ * 5).astype(np.int64)), FLOOR)
            heat = np.where(self.node_of >= 0, level[np.maximum(self.node_of, 0)], WALL)
            base = heat.astype(np.int16)
        if state.closed:  # closed floor nodes: walls from then on
            base = np.where(np.isin(self.node_of, list(state.closed)), WALL, base)
        out = np.full((2 * rows, cols), OUTSIDE, dtype=np.int16)
        sub = base[np.clip(ys, 0, self.height - 1)][:, np.clip(xs, 0, self.width - 1)]
        mask = oky[:, None] & okx[None, :]
        out[mask] = sub[mask]
        fleet = state.fleet

        def paint(cells: list[tuple[int, int]], colour: int) -> None:
            if not cells:
                return
            a = np.asarray(cells, dtype=np.float64)
            px = np.floor((a[:, 0] - view.x0) * z).astype(np.int64)
            py = np.floor((a[:, 1] - view.y0) * z).astype(np.int64)
            size = max(1, int(z))  # a cell covers z x z pixels when zoomed in
            for dy in range(size):
                for dx in range(size):
                    qx, qy = px + dx, py + dy
                    ok = (qx >= 0) & (qx < cols) & (qy >= 0) & (qy < 2 * rows)
                    out[qy[ok], qx[ok]] = colour

        sel = view.selected
        if sel is not None and 0 <= sel < state.robots:
            path = state.stories[sel].path
            if path and fleet.cell[sel] is not None:
                paint(list(path), ROUTE)
        if view.goals:
            paint([g for g in fleet.goal if g is not None], GOAL)
        elif sel is not None and 0 <= sel < state.robots and fleet.goal[sel] is not None:
            paint([fleet.goal[sel]], GOAL)  # type: ignore[list-item]
        by_state: dict[int, list[tuple[int, int]]] = {s: [] for s in PAINT_ORDER}
        for r, cell in enumerate(fleet.cell):
            if cell is not None:
                by_state[fleet.state(r)].append(cell)
        for s in PAINT_ORDER:
            paint(by_state[s], STATE_COLOUR[s])
        if sel is not None and 0 <= sel < state.robots and fleet.cell[sel] is not None:
            paint([fleet.cell[sel]], SELECTED)  # type: ignore[list-item]
        return out

    def strips(self, state: DashState, view: View, cols: int, rows: int) -> list[Strip]:
        """The view as ``rows`` text rows of ``cols`` half-block characters."""
        px = self.raster(state, view, cols, rows)
        z = self.scale(view, cols, rows)
        glyphs = self._glyphs(state, view, z, cols, rows) if z >= 2 else {}
        out = []
        styles = self._styles
        for r in range(rows):
            top, bottom = px[2 * r], px[2 * r + 1]
            pairs = top.astype(np.int32) * 64 + bottom
            change = np.flatnonzero(np.diff(pairs)) + 1
            starts = np.concatenate(([0], change))
            ends = np.concatenate((change, [cols]))
            segs = []
            row_glyphs = glyphs.get(r)
            for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
                key = (int(top[a]), int(bottom[a]))
                style = styles.get(key)
                if style is None:
                    style = styles[key] = Style(color=PALETTE[key[0]], bgcolor=PALETTE[key[1]])
                if row_glyphs:
                    segs.extend(self._with_glyphs(a, b, style, row_glyphs))
                else:
                    segs.append(Segment("▀" * (b - a), style))
            out.append(Strip(segs, cols))
        return out

    def _glyphs(self, state: DashState, view: View, z: float, cols: int, rows: int,
                ) -> dict[int, dict[int, tuple[str, int]]]:
        """Zoomed in: a glyph per robot (text row -> column -> (glyph, colour))."""
        out: dict[int, dict[int, tuple[str, int]]] = {}
        fleet = state.fleet
        for r, cell in enumerate(fleet.cell):
            if cell is None:
                continue
            s = fleet.state(r)
            cx = int((cell[0] - view.x0) * z)
            cy = int((cell[1] - view.y0) * z) // 2
            if 0 <= cx < cols and 0 <= cy < rows:
                colour = SELECTED if r == view.selected else STATE_COLOUR[s]
                out.setdefault(cy, {})[cx] = (GLYPHS[s], colour)
        return out

    def _with_glyphs(self, a: int, b: int, style: Style,
                     row: dict[int, tuple[str, int]]) -> list[Segment]:
        segs = []
        run = a
        for x in range(a, b):
            g = row.get(x)
            if g is None:
                continue
            if x > run:
                segs.append(Segment("▀" * (x - run), style))
            key = (g[1], FLOOR)
            gs = self._glyph_styles.get(key)
            if gs is None:
                gs = self._glyph_styles[key] = Style(color=PALETTE[g[1]],
                                                     bgcolor=PALETTE[FLOOR], bold=True)
            segs.append(Segment(g[0], gs))
            run = x + 1
        if b > run:
            segs.append(Segment("▀" * (b - run), style))
        return segs

    def cell_at(self, view: View, cols: int, rows: int, x: int, y: int,
                ) -> tuple[int, int] | None:
        """The map cell under text position ``(x, y)`` of the view (its upper pixel)."""
        z = self.scale(view, cols, rows)
        cx = int(np.floor(view.x0 + (x + 0.5) / z))
        cy = int(np.floor(view.y0 + (2 * y + 0.5) / z))
        if 0 <= cx < self.width and 0 <= cy < self.height:
            return cx, cy
        return None


class MapView(Widget):
    """The map, drawn by a :class:`MapPainter` (which the app shares with the minimap)."""

    DEFAULT_CSS = "MapView { width: 1fr; height: 1fr; }"

    class Clicked(Message):
        """A cell of the map was clicked (the app selects the robot nearest it)."""

        def __init__(self, cell: Cell) -> None:
            super().__init__()
            self.cell = cell

    def __init__(self, painter: MapPainter, view: View, **kw: Any) -> None:
        super().__init__(**kw)
        self.painter = painter
        self.view = view
        self.state: DashState | None = None
        self._strips: list[Strip] = []
        self._dirty = True
        self.frames = 0

    def redraw(self, state: DashState) -> None:
        """Show ``state`` (painted when the widget next draws, at its size then)."""
        self.state = state
        self._dirty = True
        self.refresh()

    def _paint(self) -> None:
        cols, rows = self.size.width, self.size.height
        if self.state is None or cols <= 0 or rows <= 0:
            self._strips = []
            return
        v, state = self.view, self.state
        if v.follow is not None and state.fleet.cell[v.follow] is not None:
            self.painter.centre(v, state.fleet.cell[v.follow], cols, rows)  # type: ignore[arg-type]
        self.painter.clamp(v, cols, rows)
        self._strips = self.painter.strips(state, v, cols, rows)
        self._dirty = False
        self.frames += 1

    def on_resize(self, event: events.Resize) -> None:
        self._dirty = True

    def lines(self) -> list[Strip]:
        """The rows on screen (painted now if the state or the size changed)."""
        if self._dirty or len(self._strips) != self.size.height:
            self._paint()
        return self._strips

    def render_line(self, y: int) -> Strip:
        strips = self.lines()
        if 0 <= y < len(strips):
            return strips[y]
        return Strip.blank(self.size.width)

    def on_click(self, event: events.Click) -> None:
        cell = self.painter.cell_at(self.view, self.size.width, self.size.height,
                                    event.x, event.y)
        if cell is not None:
            self.post_message(self.Clicked(cell))


class Minimap(Static):
    """The whole map, with the viewport's outline, when the map is larger than the view."""

    def __init__(self, painter: MapPainter, **kw: Any) -> None:
        super().__init__(**kw)
        self.painter = painter

    def draw(self, state: DashState, view: View, view_cols: int, view_rows: int) -> None:
        cols, rows = 36, 9
        small = View(heat=view.heat)
        strips = self.painter.strips(state, small, cols, rows)
        z = self.painter.scale(view, view_cols, view_rows)
        zs = self.painter.scale(small, cols, rows)
        self.painter.clamp(small, cols, rows)
        x0 = int((view.x0 - small.x0) * zs)
        x1 = int((view.x0 + view_cols / z - small.x0) * zs)
        y0 = int((view.y0 - small.y0) * zs / 2)
        y1 = int((view.y0 + 2 * view_rows / z - small.y0) * zs / 2)
        text = Text()
        for r, strip in enumerate(strips):
            for seg in strip:
                text.append(seg.text, seg.style)
            if r < rows - 1:
                text.append("\n")
        # the viewport's outline, in white
        lines = text.split("\n")
        xa, xb = max(0, x0), min(cols - 1, x1)
        for r in range(max(0, y0), min(rows, y1 + 1)):
            line = lines[r]
            if r in (y0, y1):
                line.stylize("on white", xa, xb + 1)
            for x in (x0, x1):
                if 0 <= x < cols:
                    line.stylize("on white", x, x + 1)
        self.update(Text("\n").join(lines))


__all__ = ["GLYPHS", "PALETTE", "ZOOMS", "MapPainter", "MapView", "Minimap", "View"]
