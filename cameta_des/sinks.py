"""Sinks consume the record stream; the stream routes each record kind to its subscribers."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Protocol, runtime_checkable

from .records import RECORD_TYPES, Record


@runtime_checkable
class Sink(Protocol):
    """Something that consumes records.

    ``kinds`` names the record classes it wants (None: all); the engine skips building records
    nobody wants, so a sink that only needs arrivals costs nothing per move.
    """

    kinds: frozenset[type[Record]] | None

    def emit(self, record: Record) -> None: ...

    def close(self) -> None: ...


class Stream:
    """Fans records out to sinks by kind."""

    def __init__(self, sinks: Iterable[Sink] = ()) -> None:
        self.sinks = list(sinks)
        self._routes: dict[type[Record], list[Sink]] = {
            cls: [s for s in self.sinks if s.kinds is None or cls in s.kinds]
            for cls in RECORD_TYPES
        }

    def wants(self, cls: type[Record]) -> bool:
        return bool(self._routes[cls])

    def emit(self, record: Record) -> None:
        for sink in self._routes[type(record)]:
            sink.emit(record)

    def emitter(self, cls: type[Record]) -> Callable[[Record], None] | None:
        """The cheapest way to emit records of ``cls`` (the engine's hot paths use this):
        None if nobody wants them; with one subscriber, its ``handler(cls)`` if it has one
        (a sink may offer it to skip its own dispatch by kind), else its ``emit``."""
        route = self._routes[cls]
        if not route:
            return None
        if len(route) == 1:
            handler = getattr(route[0], "handler", None)
            return handler(cls) if handler is not None else route[0].emit
        return self.emit

    def close(self) -> None:
        for sink in self.sinks:
            sink.close()


class ListSink:
    """Keeps every record (or the kinds asked for) in a list: tests and replays."""

    def __init__(self, kinds: Iterable[type[Record]] | None = None) -> None:
        self.kinds = frozenset(kinds) if kinds is not None else None
        self.records: list[Record] = []

    def emit(self, record: Record) -> None:
        self.records.append(record)

    def close(self) -> None:
        pass


__all__ = ["ListSink", "Sink", "Stream"]
