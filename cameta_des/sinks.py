"""Sinks consume the record stream; the stream routes each record kind to its subscribers."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Protocol, runtime_checkable

from .batches import MovesBuffer
from .records import HOT, RECORD_TYPES, STREAM_TYPES, Moves, Record

_HOT = frozenset(HOT)


@runtime_checkable
class Sink(Protocol):
    """Something that consumes records.

    ``kinds`` names the record classes it wants (None: all, batches included); the engine
    skips building records nobody wants, so a sink that only needs arrivals costs nothing per
    move. A sink that lists :class:`~cameta_des.records.Moves` (or takes everything) reads
    every hot kind, in batches, and the stream batches for it; a sink that lists a hot kind
    without ``Moves`` is handed that kind's records one by one (as they happen where nobody
    reads batches, else at each batch's end), unless it says ``reads_batches = True``: then it
    gets the batches whenever the stream makes them (with every hot kind wanted: it picks its
    own by ``ops``).
    """

    kinds: frozenset[type[Record]] | None

    def emit(self, record: Record) -> None: ...

    def close(self) -> None: ...


def _wants_batches(sink: Sink) -> bool:
    return sink.kinds is None or Moves in sink.kinds


def _wants(sink: Sink, cls: type[Record]) -> bool:
    """Whether ``sink`` subscribes to ``cls`` (listing batches is listing every hot kind)."""
    return sink.kinds is None or cls in sink.kinds or (cls in HOT and Moves in sink.kinds)


def _takes_hot(sink: Sink) -> bool:
    return any(_wants(sink, cls) for cls in HOT)


class Stream:
    """Fans records out to sinks by kind. Where a sink wants batches, the hot kinds go
    through :attr:`moves`, the buffer whose batches stand in the stream where their rows
    were emitted; else each is a record of its own (:attr:`moves` None)."""

    def __init__(self, sinks: Iterable[Sink] = ()) -> None:
        self.sinks = list(sinks)
        self._routes: dict[type[Record], list[Sink]] = {
            cls: [s for s in self.sinks if _wants(s, cls)] for cls in STREAM_TYPES}
        batching = any(_wants_batches(s) for s in self.sinks) and any(
            self._routes[cls] for cls in HOT)
        self._batch_sinks = [s for s in self.sinks if batching and _takes_hot(s) and (
            _wants_batches(s) or getattr(s, "reads_batches", False))]
        # the sinks handed hot records one by one, and the kinds each wants
        self._one_by_one = [(s, s.kinds) for s in self.sinks
                            if s.kinds is not None and _takes_hot(s)
                            and s not in self._batch_sinks]
        self.moves: MovesBuffer | None = MovesBuffer(self._deliver) if batching else None

    def wants(self, cls: type[Record]) -> bool:
        return bool(self._routes[cls])

    def emit(self, record: Record) -> None:
        moves = self.moves
        if moves is not None:
            if type(record) in _HOT:  # (a row of the batch, where one is made)
                moves.add(record)
                return
            moves.flush()  # (the moves before it go first)
            if type(record) is Moves:
                assert isinstance(record, Moves)
                self._deliver(record)
                return
        elif type(record) is Moves:  # (no batches made here: its rows, one by one)
            assert isinstance(record, Moves)
            for row in record.records():
                self.emit(row)
            return
        for sink in self._routes[type(record)]:
            sink.emit(record)

    def _deliver(self, batch: Moves) -> None:
        for sink in self._batch_sinks:
            sink.emit(batch)
        if self._one_by_one:
            rows = list(batch.records())
            for sink, kinds in self._one_by_one:
                for rec in rows:
                    if type(rec) in kinds:
                        sink.emit(rec)

    def emitter(self, cls: type[Record]) -> Callable[[Record], None] | None:
        """The cheapest way to emit records of ``cls`` one at a time (the engine's hot paths
        use this): None if nobody wants them; with one subscriber and no batches to keep in
        order, its ``handler(cls)`` if it has one (a sink may offer it to skip its own
        dispatch by kind), else its ``emit``."""
        route = self._routes[cls]
        if not route:
            return None
        if len(route) == 1 and self.moves is None:
            handler = getattr(route[0], "handler", None)
            return handler(cls) if handler is not None else route[0].emit
        return self.emit

    def flush(self) -> None:
        """Hand on the batch in progress (the sinks have every record emitted so far)."""
        if self.moves is not None:
            self.moves.flush()

    def close(self) -> None:
        self.flush()
        for sink in self.sinks:
            sink.close()


class ListSink:
    """Keeps every record (or the kinds asked for) in a list: tests and replays. Unless
    :class:`~cameta_des.records.Moves` is asked for, the hot kinds come one by one."""

    def __init__(self, kinds: Iterable[type[Record]] | None = None) -> None:
        self.kinds: frozenset[type[Record]] | None = frozenset(
            kinds if kinds is not None else RECORD_TYPES)
        self.records: list[Record] = []

    def emit(self, record: Record) -> None:
        self.records.append(record)

    def close(self) -> None:
        pass


__all__ = ["ListSink", "Sink", "Stream"]
