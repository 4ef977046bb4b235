"""Type aliases shared by every layer."""

from __future__ import annotations

from typing import Literal, get_args

Cell = tuple[int, int]
"""A grid cell as ``(x, y)``: x = column, y = row from the top (MovingAI convention)."""

CellIndex = int
"""Index of a free cell in a map's compact free-cell numbering."""

NodeId = int
"""Index of a floor node in a :class:`~cameta_des.tiles.TileGraph`."""

RobotId = int
"""Index of a robot in the fleet (0-based)."""

PlannerKind = Literal["astar", "cameta", "congestion", "oracle", "pibt", "cbs",
                      "lacam"]
"""A planner's name (``planner.kind``)."""

PLANNERS: tuple[str, ...] = get_args(PlannerKind)

# A robot's state: the engine's robots are idle, moving, waiting or arrived; the fleet's
# picture, folded from the records, also tells a forced wait and a late robot apart.
IDLE, MOVING, WAITING, FORCED, ARRIVED, LATE = range(6)
STATE_NAMES = ("idle", "moving", "waiting", "forced", "arrived", "late")

__all__ = ["ARRIVED", "FORCED", "IDLE", "LATE", "MOVING", "PLANNERS", "STATE_NAMES", "WAITING",
           "Cell", "CellIndex", "NodeId", "PlannerKind", "RobotId"]
