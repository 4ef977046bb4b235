"""Foxglove messages (``foxglove.Grid``, ``foxglove.SceneUpdate``, ``foxglove.Log``) as JSON.

The world frame ``map`` has x to the right and y up, in metres; cell ``(x, y)`` (y = row from
the top, MovingAI) has its centre at ``((x + 0.5) s, (H - y - 0.5) s)`` for cell size ``s``.
Grid data start at the bottom-left, so rows are written bottom row first. Robot entities are
built from cached strings: a log holds tens of thousands of them.
"""

from __future__ import annotations

import base64
import json
from typing import Any

import numpy as np
import numpy.typing as npt
import orjson

from .logformat import FRAME_ID
from .types import ARRIVED, FORCED, IDLE, LATE, MOVING, WAITING, Cell

# robot colours by state (r, g, b)
COLOURS: dict[int, tuple[float, float, float]] = {
    IDLE: (0.55, 0.55, 0.6), MOVING: (0.2, 0.75, 0.3), WAITING: (1.0, 0.6, 0.1),
    FORCED: (0.6, 0.35, 0.95), ARRIVED: (0.31, 0.7, 0.75), LATE: (0.9, 0.15, 0.15),
}  # (arrived: parked on its goal, fleet.at_goal stay; one that left the floor is not drawn)
LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4}


def _pose(x: float, y: float, z: float) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _stamp_json(t_ns: int) -> str:
    return f'{{"sec":{t_ns // 1_000_000_000},"nsec":{t_ns % 1_000_000_000}}}'


_POSE0 = json.dumps(_pose(0.0, 0.0, 0.0), separators=(",", ":"))


def grid(t_ns: int, values: npt.NDArray[np.uint8], cell_m: float) -> bytes:
    """A ``foxglove.Grid`` of uint8 ``values`` given top row first (as maps are read).
    (Written as text: the log holds one a frame.)"""
    cols = int(values.shape[1])
    data = np.ascontiguousarray(values[::-1], dtype=np.uint8)
    m = float(cell_m)
    return (f'{{"timestamp":{_stamp_json(t_ns)},"frame_id":"{FRAME_ID}","pose":{_POSE0},'
            f'"column_count":{cols},"cell_size":{{"x":{m!r},"y":{m!r}}},'
            f'"row_stride":{cols},"cell_stride":1,'
            '"fields":[{"name":"value","offset":0,"type":1}],'
            f'"data":"{base64.b64encode(data.tobytes()).decode()}"}}').encode()


def log(t_ns: int, level: str, message: str, name: str = "cameta-des") -> bytes:
    return b"".join((f'{{"timestamp":{_stamp_json(t_ns)},"level":{LEVELS[level]},"message":'
                     .encode(), orjson.dumps(message), b',"name":', orjson.dumps(name),
                     b',"file":"","line":0}'))


class Scene:
    """``foxglove.SceneUpdate`` messages for the robots and their goals.

    Robots: one entity ``robots`` holding a ``LINE_LIST`` per state colour, each robot a
    thick segment that draws as a square of 0.8 cell (the smallest message that shows a
    thousand robots: the log holds one per frame). Goals: an entity ``goal/<robot>`` each
    (a flat square, blue on time, red once late), sent when they change. The text of a
    cell's segment and of its goal is made once.
    """

    def __init__(self, height: int, cell_m: float) -> None:
        self.height = height
        self.cell_m = cell_m
        self._points: dict[Cell, str] = {}
        self._xs: dict[int, tuple[str, str]] = {}
        self._ys: dict[int, str] = {}
        self._goals: dict[tuple[Cell, bool], str] = {}
        m = cell_m
        self._goal_tail = (  # (json.dumps's text of the fixed fields, as a template)
            f'}},"orientation":{{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}}},'
            f'"size":{{"x":{0.6 * m!r},"y":{0.6 * m!r},"z":{0.04 * m!r}}},"color":')
        self._goal_z = f',"z":{0.02 * m!r}'
        self._goal_colour = {late: '{{"r":{!r},"g":{!r},"b":{!r},"a":0.6}}}}'.format(
            *(COLOURS[LATE] if late else (0.25, 0.5, 1.0))) for late in (False, True)}
        self._robot_head = (f'{{"type":2,"pose":{_POSE0},"thickness":{0.8 * m:.4g},'
                            '"scale_invariant":false,"points":[')
        self._robot_tail = {state: (']' + ',"color":{{"r":{},"g":{},"b":{},"a":1.0}},'
                                    .format(*COLOURS[state]) + '"colors":[],"indices":[]}')
                            for state in COLOURS}

    def _xy(self, cell: Cell) -> tuple[float, float]:
        m = self.cell_m
        return (cell[0] + 0.5) * m, (self.height - cell[1] - 0.5) * m

    def points(self, cell: Cell) -> str:
        """The two points of ``cell``'s segment, as JSON (cached, and so are the texts of
        its column's two x and its row's y)."""
        s = self._points.get(cell)
        if s is None:
            x, y = self._xy(cell)
            # (to the millimetre: four digits would move the robots of floors past 1,000 m)
            xs = self._xs.get(cell[0])
            if xs is None:
                h = 0.4 * self.cell_m
                xs = self._xs[cell[0]] = (repr(round(x - h, 3)), repr(round(x + h, 3)))
            ys = self._ys.get(cell[1])
            if ys is None:
                ys = self._ys[cell[1]] = repr(round(y, 3))
            s = self._points[cell] = (f'{{"x":{xs[0]},"y":{ys},"z":0.3}},'
                                      f'{{"x":{xs[1]},"y":{ys},"z":0.3}}')
        return s

    def robots(self, t_ns: int, points: list[dict[int, str]]) -> bytes:
        """The ``robots`` entity from ``points`` (by state: robot -> its segment's points,
        in the order they are to be listed)."""
        lines = []
        head, tail = self._robot_head, self._robot_tail
        for state in sorted(COLOURS):
            pts = points[state]
            if pts:
                lines.append(head + ",".join(pts.values()) + tail[state])
        return self._update(t_ns, self._entities(t_ns, "lines", [("robots", ",".join(lines))]),
                            [])

    def goals(self, t_ns: int, goals: list[tuple[int, Cell, bool]], deletions: list[int],
              clear: bool = False) -> bytes:
        """Entities ``goal/<robot>`` for ``(robot, cell, late)``; ``deletions`` are robots
        whose goal is gone (every goal first, if ``clear``)."""
        entities = self._entities(t_ns, "cubes", [(f"goal/{r}", self._goal(c, late))
                                                   for r, c, late in goals])
        return self._update(t_ns, entities, [f"goal/{r}" for r in deletions], clear)

    def _goal(self, cell: Cell, late: bool) -> str:
        s = self._goals.get((cell, late))
        if s is None:
            x, y = self._xy(cell)
            s = self._goals[(cell, late)] = (f'{{"pose":{{"position":{{"x":{x!r},"y":{y!r}'
                                             f'{self._goal_z}{self._goal_tail}'
                                             f'{self._goal_colour[late]}')
        return s

    @staticmethod
    def _entities(t_ns: int, kind: str, items: list[tuple[str, str]]) -> list[str]:
        """SceneEntity JSON for ``(id, primitives of kind)`` pairs."""
        stamp = _stamp_json(t_ns)
        head = (f'{{"timestamp":{stamp},"frame_id":"{FRAME_ID}","id":"')
        mid = '","lifetime":{"sec":0,"nsec":0},"frame_locked":false,"metadata":[],'
        kinds = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                 "models")
        i = kinds.index(kind)
        before = "".join(f'"{k}":[],' for k in kinds[:i]) + f'"{kind}":['
        after = "]" + "".join(f',"{k}":[]' for k in kinds[i + 1:]) + "}"
        return [f"{head}{eid}{mid}{before}{body}{after}" for eid, body in items]

    @staticmethod
    def _update(t_ns: int, entities: list[str], deletions: list[str],
                clear: bool = False) -> bytes:
        stamp = _stamp_json(t_ns)
        dels = [f'{{"timestamp":{stamp},"type":0,"id":"{i}"}}' for i in deletions]
        if clear:
            dels.insert(0, f'{{"timestamp":{stamp},"type":1,"id":""}}')
        return ('{"deletions":[' + ",".join(dels) + '],"entities":[' + ",".join(entities)
                + "]}").encode()


__all__ = ["COLOURS", "LEVELS", "Scene", "grid", "log"]
