"""The scenario's ``changes``, each at its time: floor nodes closing (:mod:`.closures`), the
fleet's size changing (:mod:`.fleetsize`)."""

from __future__ import annotations

from collections.abc import Generator
from typing import TYPE_CHECKING, Any

from . import closures, fleetsize

if TYPE_CHECKING:
    from .world import World


def scheduled(world: World) -> Generator[Any, Any, None]:
    """A process of the world: each change at its time (closures first, then the fleet)."""
    for i, change in enumerate(world.scenario.changes):
        delay = change.at_s - world.env.now
        if delay > 0:
            yield world.env.timeout(delay)
            world.events += 1
        if change.close:
            closures.close(world, change.close, f"changes[{i}]")
        if change.robots is not None:
            world.resizes -= 1
            fleetsize.resize(world, change.robots, i)
            fleetsize.done_yet(world)


__all__ = ["scheduled"]
