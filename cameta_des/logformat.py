"""How runs are stored in MCAP: topics, schemas, time base and the record batches.

Every record kind has a topic ``/cameta/<kind>`` with a ``cameta.<Kind>`` JSON schema. The
engine emits tens of thousands of records a second, so each message is a *batch*: the records
of one kind emitted in one frame of simulated time, stored column by column
(``{"t0": frame start, "seq": [...], "t": [...], "robot": [...], ...}``). ``seq`` numbers every
record of the run in stream order, so a reader restores the exact interleaving of kinds.
The hot kinds come as the engine's :class:`~cameta_des.records.Moves` batches on
``/cameta/moves`` (``cameta.Moves``): a frame's batches one after the other, their columns as
the engine made them, ``seq`` the number of each batch's first row and ``rows`` its rows.
(Logs written before batches have the hot kinds on their own topics; they are read too.)
Non-finite floats (a missing deadline) are stored as ``null``.

Log time is simulated time: :data:`EPOCH_NS` plus simulated seconds, in nanoseconds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import zlib
from collections.abc import Callable, Iterator, Sequence
from functools import cache
from importlib import resources
from operator import attrgetter
from typing import Any

import orjson

from . import records as R

PROFILE = "cameta"
MAGIC = b"\x89MCAP0\r\n"  # (an MCAP file begins and ends with it)
EPOCH_NS = 946_684_800 * 10**9  # 2000-01-01T00:00:00Z: simulated second 0
EPOCH_ISO = "2000-01-01T00:00:00Z"
MAP_TOPIC, OCCUPANCY_TOPIC, LOG_TOPIC = "/map", "/tiles/occupancy", "/log"
ROBOTS_TOPIC, GOALS_TOPIC = "/robots", "/goals"
MOVES_TOPIC = "/cameta/moves"
FRAME_ID = "map"


SEAL = "crc32"  # the metadata entry that checks the others (MCAP guards only the chunks)


def sealed(meta: dict[str, str]) -> dict[str, str]:
    """A metadata record's entries with their checksum added."""
    return {**meta, SEAL: str(_crc(meta))}


def seal_broken(meta: dict[str, str]) -> bool:
    """Whether a metadata record's entries no longer match their checksum (one without a
    checksum, of an older log, is taken as it is)."""
    kept = meta.get(SEAL)
    return kept is not None and kept != str(_crc({k: v for k, v in meta.items() if k != SEAL}))


def _crc(meta: dict[str, str]) -> int:
    return zlib.crc32(json.dumps(meta, sort_keys=True).encode())


def log_time(t: float) -> int:
    """Nanoseconds of log time for simulated second ``t``."""
    return EPOCH_NS + round(t * 1e9)


def sim_time(ns: int) -> float:
    return (ns - EPOCH_NS) / 1e9


def topic(cls: type[R.Record]) -> str:
    return f"/cameta/{cls.kind}"


def schema_name(cls: type[R.Record]) -> str:
    return f"cameta.{cls.__name__}"


@cache
def foxglove_schema(name: str) -> bytes:
    """The published JSON schema of ``foxglove.<name>`` (shipped with the package)."""
    return (resources.files("cameta_des") / "schemas" / f"{name}.json").read_bytes()


# -- field types -----------------------------------------------------------------------------
_INT: dict[str, Any] = {"type": "integer"}
_CELL: dict[str, Any] = {"type": "array", "items": _INT, "minItems": 2, "maxItems": 2}
_JSON_TYPES: dict[str, dict[str, Any]] = {
    "float": {"type": ["number", "null"]},
    "int": _INT, "RobotId": _INT, "NodeId": _INT,
    "str": {"type": "string"},
    "bool": {"type": "boolean"},
    "Cell": _CELL,
    "tuple[Cell, ...]": {"type": "array", "items": _CELL},
    "tuple[int, ...]": {"type": "array", "items": _INT},
    "tuple[RobotId, ...]": {"type": "array", "items": _INT},
    "tuple[NodeId, ...]": {"type": "array", "items": _INT},
    "tuple[float, ...]": {"type": "array", "items": {"type": ["number", "null"]}},
    "tuple[bool, ...]": {"type": "array", "items": {"type": "boolean"}},
    "tuple[tuple[NodeId, ...], ...]": {"type": "array", "items": {"type": "array",
                                                                   "items": _INT}},
}


def _float(v: Any) -> float:
    return math.inf if v is None else float(v)


def _floats(col: list[Any]) -> list[Any]:
    return list(map(float, col)) if None not in col else list(map(_float, col))


def _tuples(col: list[Any]) -> list[Any]:
    return list(map(tuple, col))


def _nested(col: list[Any]) -> list[Any]:
    return [tuple(map(tuple, v)) for v in col]


def _same(col: list[Any]) -> list[Any]:
    return col


# column decoders, by annotation: a log holds hundreds of thousands of values, so each
# column is converted at once (JSON already gives ints, strings and booleans as they were)
_DECODE: dict[str, Callable[[list[Any]], list[Any]]] = {
    "float": _floats, "int": _same, "RobotId": _same, "NodeId": _same, "str": _same,
    "bool": _same, "Cell": _tuples,
    "tuple[Cell, ...]": _nested,
    "tuple[int, ...]": _tuples, "tuple[RobotId, ...]": _tuples, "tuple[NodeId, ...]": _tuples,
    "tuple[float, ...]": lambda col: [tuple(map(_float, v)) for v in col],
    "tuple[bool, ...]": _tuples,
    "tuple[tuple[NodeId, ...], ...]": _nested,
}


def _fields(cls: type[R.Record]) -> tuple[tuple[str, str], ...]:
    out = tuple((f.name, str(f.type)) for f in dataclasses.fields(cls))
    for name, ann in out:
        if ann not in _JSON_TYPES:
            raise TypeError(f"{cls.__name__}.{name}: no JSON mapping for {ann!r}")
    return out


_FIELDS = {cls: _fields(cls) for cls in R.RECORD_TYPES}


def fields(cls: type[R.Record]) -> tuple[tuple[str, str], ...]:
    """``(name, annotation)`` of every field of a record class, in order."""
    return _FIELDS[cls]


_MOVES_COLUMNS: dict[str, tuple[dict[str, Any], str]] = {
    "ops": (_INT, "each row's kind: 0 enter, 1 leave, 2 reserve, 3 conflict, 4 wait"),
    "times": ({"type": "number"}, "each row's simulated time"),
    "robot": (_INT, "each row's robot"),
    "node": (_INT, "each row's floor node"),
    "prev": (_INT, "each enter row's node before (-1: placed on the floor)"),
    "cell": (_CELL, "each enter row's cell"),
    "blockers": ({"type": "array", "items": _INT}, "each conflict row's robots holding the node"),
    "since": ({"type": "number"}, "each wait row's start"),
    "duration_s": ({"type": "number"}, "each wait row's length"),
}


def moves_schema() -> bytes:
    """The ``cameta.Moves`` JSON schema: a frame's batches of the hot kinds."""
    props: dict[str, Any] = {
        "t0": {"type": "number", "description": "start of the frame, simulated seconds"},
        "seq": {"type": "array", "items": _INT, "description": "position of each batch's "
                "first row in the run's record stream (its rows follow on)"},
        "rows": {"type": "array", "items": _INT, "description": "each batch's rows"},
    }
    for name, (items, what) in _MOVES_COLUMNS.items():
        props[name] = {"type": "array", "items": items, "description": what}
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "cameta.Moves",
        "description": "The hot records (enter, leave, reserve, conflict, wait) of one frame, "
                       "in the engine's batches, by column in emitted order: times, robot and "
                       "node for every row, the other columns for the rows of their kind.",
        "type": "object",
        "properties": props,
        "required": list(props),
    }
    return json.dumps(schema, separators=(",", ":")).encode()


def encode_moves(t0: float, seq: list[int], rows: list[int],
                 cols: dict[str, list[Any]]) -> bytes:
    """One ``/cameta/moves`` message: a frame's batches, their columns joined."""
    return orjson.dumps({"t0": t0, "seq": seq, "rows": rows, **cols})


def decode_moves(data: bytes) -> list[tuple[int, R.Moves]]:
    """``(seq of its first row, batch)`` for every batch of a ``/cameta/moves`` message
    (a ``ValueError`` if its columns do not fit together)."""
    obj = orjson.loads(data)
    ops, rows = obj["ops"], obj["rows"]
    e, c, w = R.kind_rows(ops)
    want = {"times": len(ops), "robot": len(ops), "node": len(ops), "prev": e, "cell": e,
            "blockers": c, "since": w, "duration_s": w}
    wrong = [k for k, n in want.items() if len(obj[k]) != n]
    if wrong or sum(rows) != len(ops) or len(obj["seq"]) != len(rows) \
            or not set(ops) <= set(range(len(R.HOT))):
        raise ValueError(f"its columns do not fit its {len(ops)} rows "
                         f"({', '.join(wrong) or 'ops'})")
    frame = R.Moves(0.0, ops, _floats(obj["times"]), obj["robot"], obj["node"], obj["prev"],
                    _tuples(obj["cell"]), _tuples(obj["blockers"]), _floats(obj["since"]),
                    _floats(obj["duration_s"]))
    out = []
    i = e = c = w = 0  # (where the batch starts in each column)
    for seq, n in zip(obj["seq"], rows, strict=True):
        batch = frame.rows(i, i + n, (e, c, w))
        out.append((seq, batch))
        ne, nc, nw = R.kind_rows(batch.ops)
        i, e, c, w = i + n, e + ne, c + nc, w + nw
    return out


def record_schema(cls: type[R.Record]) -> bytes:
    """The ``cameta.<Kind>`` JSON schema of a batch of ``cls`` records."""
    doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
    props: dict[str, Any] = {
        "t0": {"type": "number", "description": "start of the frame, simulated seconds"},
        "seq": {"type": "array", "items": _INT,
                "description": "position of each record in the run's record stream"},
    }
    for name, ann in fields(cls):
        props[name] = {"type": "array", "items": _JSON_TYPES[ann]}
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": schema_name(cls),
        "description": f"{doc} One batch: the {cls.kind} records of one frame, by column.",
        "type": "object",
        "properties": props,
        "required": list(props),
    }
    return json.dumps(schema, separators=(",", ":")).encode()


def encode_batch(cls: type[R.Record], t0: float, seq: Sequence[int],
                 recs: Sequence[R.Record]) -> bytes:
    """One message: ``recs`` (all of class ``cls``) by column (orjson writes non-finite
    floats as null)."""
    out: dict[str, Any] = {"t0": t0, "seq": seq}
    for name, _ in _FIELDS[cls]:
        out[name] = list(map(attrgetter(name), recs))
    return orjson.dumps(out)


def decode_batch(cls: type[R.Record], data: bytes) -> Iterator[tuple[int, R.Record]]:
    """``(seq, record)`` for every record of a batch message."""
    obj = orjson.loads(data)
    cols = [_DECODE[ann](obj[name]) for name, ann in fields(cls)]
    return zip(obj["seq"], map(cls, *cols), strict=True)


__all__ = [
    "EPOCH_ISO",
    "EPOCH_NS",
    "FRAME_ID",
    "GOALS_TOPIC",
    "LOG_TOPIC",
    "MAGIC",
    "MAP_TOPIC",
    "MOVES_TOPIC",
    "OCCUPANCY_TOPIC",
    "PROFILE",
    "ROBOTS_TOPIC",
    "decode_batch",
    "decode_moves",
    "encode_batch",
    "encode_moves",
    "fields",
    "foxglove_schema",
    "log_time",
    "moves_schema",
    "record_schema",
    "schema_name",
    "sim_time",
    "topic",
]
