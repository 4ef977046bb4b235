"""Reading a run log back: the same typed records the engine emitted, seekable by time.

A finished log is read through its MCAP index (the summary section: chunk offsets and time
ranges). A log without one (the run was killed) is walked record by record up to the first
incomplete record; a chunk that fails its checksum or does not decompress is skipped. Either
way :attr:`LogReader.problems` says what was skipped, and everything sound is read.
"""

from __future__ import annotations

import io
import json
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from . import records as R
from .errors import UserError
from .logformat import (
    MAGIC,
    MOVES_TOPIC,
    SEAL,
    decode_batch,
    decode_moves,
    log_time,
    seal_broken,
    sim_time,
)
from .paths import missing

_BY_TOPIC = {f"/cameta/{cls.kind}": cls for cls in R.RECORD_TYPES}


def _first(row: tuple[int, int, R.Record]) -> int:
    return row[0]


class LogError(UserError):
    """The file is not a log this reader can open."""


MAX_CHUNK = 1 << 30  # bytes of a chunk once decompressed (the writer's are about 1 MiB)


@dataclass(frozen=True)
class ChunkRef:
    offset: int  # of the chunk record in the file
    length: int  # of its body
    start_ns: int
    end_ns: int


@dataclass
class AttachmentInfo:
    name: str
    media_type: str
    size: int
    data: bytes = field(repr=False)


class LogReader:
    """A run log opened for reading. Cheap to open: chunks are read when asked for."""

    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.is_file():  # (a FIFO would block the read for ever)
            found = missing(path)
            raise LogError(f"{path}: expected a log file (.mcap), found {found}")
        try:
            self._f = open(path, "rb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise LogError(f"{path}: cannot open: {exc.strerror}") from None
        head = self._f.read(len(MAGIC))
        if head != MAGIC:
            self._f.close()
            raise LogError(f"{path}: not an MCAP file (it does not start with the MCAP magic "
                           "bytes); give a log written by `cameta-des run`")
        self.size = path.stat().st_size
        self.problems: list[str] = []
        self.profile: str | None = None  # its header's MCAP profile ("cameta": ours); None: no
        self._read_header()             # whole header, the file cut off before it ends
        self.damaged: set[str] = set()  # the metadata records left out for a broken checksum
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: list[AttachmentInfo] = []
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.chunks: list[ChunkRef] = []
        self.lost = 0  # records found missing by reading them all (records())
        self.indexed = self._read_index()
        if not self.indexed:
            self._scan()

    # -- opening -----------------------------------------------------------------------------
    def _read_header(self) -> None:
        """The profile of the header record, which follows the magic bytes."""
        head = self._f.read(9)
        if len(head) < 9:
            return
        op, length = struct.unpack("<BQ", head)
        body = self._f.read(min(length, 4096))
        if op != Opcode.HEADER or len(body) < min(length, 4096) or len(body) < 4:
            return
        n = struct.unpack("<I", body[:4])[0]
        self.profile = body[4:4 + n].decode("utf-8", "replace")

    def _read_index(self) -> bool:
        """Use the file's summary section; False if there is none (an unfinished file)."""
        self._f.seek(max(0, self.size - len(MAGIC)))
        if self.size < 2 * len(MAGIC) or self._f.read(len(MAGIC)) != MAGIC:
            self.problems.append("no index: the file does not end with the MCAP footer (the "
                                 "run was cut off, or the file cut short); read record by "
                                 "record")
            return False
        end = self._log_end()
        if end is not None:  # (mcap's reader would take the last log's index as the file's)
            self.problems.append(f"the file goes on past its log's end (at byte {end}): two "
                                 "logs joined, or data appended; read up to it")
            return False
        try:
            self._f.seek(0)
            reader = SeekingReader(self._f)
            summary = reader.get_summary()
            if summary is None or not summary.chunk_indexes:
                return False
            self.channels = dict(summary.channels)
            self.schemas = dict(summary.schemas)
            self.chunks = [ChunkRef(c.chunk_start_offset, c.chunk_length - 9,
                                    c.message_start_time, c.message_end_time)
                           for c in summary.chunk_indexes]
            for m in reader.iter_metadata():
                self._take(m)
            for a in reader.iter_attachments():
                self.attachments.append(AttachmentInfo(a.name, a.media_type, len(a.data),
                                                       a.data))
            self._counts = Counter({summary.channels[cid].topic: n for cid, n in
                                    summary.statistics.channel_message_counts.items()}
                                   if summary.statistics else {})
            return True
        except Exception as exc:  # a damaged summary: fall back to walking the file
            self.problems.append(f"index unreadable ({type(exc).__name__}: {exc}); "
                                 "read the file record by record")
            return False

    def _log_end(self) -> int | None:
        """Where the log ends if the file holds more after it, else None: the summary section
        the footer points to must run on, record by record, to the footer itself."""
        footer = self.size - len(MAGIC) - 9 - 20  # (opcode, length; 2 offsets and a CRC)
        if footer < len(MAGIC):
            return None
        self._f.seek(footer)
        head = self._f.read(9 + 8)
        op, length, start = struct.unpack("<BQQ", head)
        if op != Opcode.FOOTER or length != 20 or not len(MAGIC) <= start <= footer:
            return None  # (no summary section, or a damaged footer: the reader says so)
        pos = start
        while pos < footer:
            self._f.seek(pos)
            head = self._f.read(9)
            if len(head) < 9:
                return None
            op, length = struct.unpack("<BQ", head)
            if op == Opcode.FOOTER:
                return int(pos + 9 + length + len(MAGIC))  # another log's footer, and magic
            pos += 9 + length
        return None

    def _footer_end(self, pos: int) -> int | None:
        """Where the log ends if its records run on from ``pos`` to a footer and the magic
        bytes, else None."""
        f = self._f
        while pos + 9 <= self.size:
            f.seek(pos)
            op, length = struct.unpack("<BQ", f.read(9))
            if op == Opcode.FOOTER:
                f.seek(pos + 9 + length)
                end = pos + 9 + length + len(MAGIC)
                return end if f.read(len(MAGIC)) == MAGIC else None
            if op not in _KNOWN or pos + 9 + length > self.size:
                return None
            pos += 9 + length
        return None

    def _scan(self) -> None:
        f = self._f
        pos = len(MAGIC)
        while True:
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                if pos < self.size:
                    self.problems.append(f"truncated: {self.size - pos} bytes at the end "
                                         "are part of an incomplete record")
                else:
                    self.problems.append("truncated: the file ends without its index "
                                         "(the run did not finish, or the file was cut short)")
                break
            op, length = struct.unpack("<BQ", head)
            if pos + 9 + length > self.size:
                self.problems.append(f"truncated: the last record (at byte {pos}) is "
                                     f"incomplete; {self.size - pos} bytes skipped")
                break
            if op in (Opcode.DATA_END, Opcode.FOOTER):
                end = self._footer_end(pos)
                if end is not None and end < self.size:  # (whole, with more after it)
                    self.problems[:] = [
                        p for p in self.problems if not p.startswith("no index")] + [
                        f"the file goes on past its log's end (at byte {end}): data appended, "
                        "or two logs joined; read up to it"]
                break
            if op == Opcode.CHUNK:
                start, end = struct.unpack("<QQ", f.read(16))
                self.chunks.append(ChunkRef(pos, length, start, end))
            elif op in (Opcode.METADATA, Opcode.ATTACHMENT, Opcode.SCHEMA, Opcode.CHANNEL):
                self._take(self._record(op, f.read(length), pos))
            elif op not in _KNOWN:
                self.problems.append(f"unknown record (opcode {op}) at byte {pos}: the rest "
                                     "of the file is unreadable")
                break
            pos += 9 + length
        self._counts = Counter()
        for chunk in self.chunks:  # (channels may be in chunks: older logs', other writers')
            for rec in self.chunk_records(chunk):
                if isinstance(rec, Message):
                    ch = self.channels.get(rec.channel_id)
                    if ch is not None:
                        self._counts[ch.topic] += 1

    def _record(self, op: int, body: bytes, pos: int) -> Any:
        """One record outside the chunks (no checksum guards these), or None if damaged."""
        stream = ReadDataStream(io.BytesIO(body))
        readers: dict[int, Any] = {Opcode.METADATA: Metadata.read,
                                   Opcode.ATTACHMENT: Attachment.read,
                                   Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read}
        try:
            return readers[op](stream)
        except Exception:  # (the mcap reader's struct, Unicode and value errors)
            self.problems.append(f"a damaged {Opcode(op).name.lower()} record at byte {pos} "
                                 "skipped")
            return None

    def _take(self, rec: Any) -> None:
        if isinstance(rec, Metadata):
            meta = dict(rec.metadata)
            if seal_broken(meta):  # (a damaged summary is none: the log is not complete)
                self.problems.append(f"the {rec.name} metadata is damaged (its checksum does "
                                     "not match): left out")
                self.damaged.add(rec.name)
                return
            meta.pop(SEAL, None)
            self.metadata[rec.name] = meta
        elif isinstance(rec, Attachment):
            self.attachments.append(AttachmentInfo(rec.name, rec.media_type, len(rec.data),
                                                   rec.data))
        elif isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self.channels[rec.id] = rec

    # -- chunks ----------------------------------------------------------------------------------
    def chunk_records(self, ref: ChunkRef) -> list[Any]:
        """The MCAP records in a chunk ([] if it is damaged: noted in ``problems``)."""
        try:
            if ref.offset < 0 or ref.offset + 9 + ref.length > self.size:  # a damaged index
                raise ValueError("beyond the end of the file")
            self._f.seek(ref.offset)
            head = self._f.read(9)
            op, length = struct.unpack("<BQ", head) if len(head) == 9 else (None, None)
            if op != Opcode.CHUNK or length != ref.length:  # (zeroed or overwritten)
                raise ValueError("not the chunk the index names")
            chunk = Chunk.read(ReadDataStream(io.BytesIO(self._f.read(ref.length))))
            if chunk.uncompressed_size > MAX_CHUNK:  # (a damaged size: nothing allocated)
                raise ValueError("an impossible size")
            out = breakup_chunk(chunk, validate_crc=True)
            if not out:  # the writer never writes an empty chunk
                raise ValueError("no records")
        except Exception as exc:
            note = (f"damaged chunk at byte {ref.offset} (t {sim_time(ref.start_ns):g}–"
                    f"{sim_time(ref.end_ns):g} s) skipped: {type(exc).__name__}")
            if note not in self.problems:
                self.problems.append(note)
            return []
        for rec in out:
            self._take(rec)
        return out

    def messages(self, topic: str, start: float | None = None,
                 end: float | None = None) -> Iterator[tuple[float, Any]]:
        """``(simulated time, decoded JSON)`` of the messages on ``topic``, in time order."""
        lo = log_time(start) if start is not None else None
        hi = log_time(end) if end is not None else None
        for ref in self.chunks:
            if (lo is not None and ref.end_ns < lo) or (hi is not None and ref.start_ns > hi):
                continue
            found = []
            for rec in self.chunk_records(ref):
                if isinstance(rec, Message):
                    ch = self.channels.get(rec.channel_id)
                    if ch is not None and ch.topic == topic:
                        found.append((rec.log_time, rec.data))
            found.sort(key=lambda x: x[0])
            for t_ns, data in found:
                if (lo is None or t_ns >= lo) and (hi is None or t_ns <= hi):
                    try:
                        batch = json.loads(data)
                    except ValueError:  # (damaged in a chunk without a checksum)
                        self.problems.append(f"a damaged message on {topic} skipped")
                        continue
                    yield sim_time(t_ns), batch

    def records(self, start: float | None = None,
                end: float | None = None) -> Iterator[R.Record]:
        """The run's records with ``start <= t < end``, in the order the engine emitted them,
        the hot kinds in its :class:`~cameta_des.records.Moves` batches (a batch cut by the
        range gives its rows within it; a log written before the batches, its records one by
        one).

        Seeking goes through the chunk index: only chunks that can hold such records are
        read (a frame's batches start at its beginning, so one frame before ``start``)."""
        frame = float(self.metadata.get("run", {}).get("frame_s", "1.0"))
        lo = log_time(start - frame) if start is not None else None
        whole = start is None and end is None
        last = -1  # records are numbered 0, 1, ... as emitted: a gap read whole was lost
        for ref in self.chunks:
            if lo is not None and ref.end_ns < lo:
                continue
            if end is not None and ref.start_ns > log_time(end):
                break
            batch: list[tuple[int, int, R.Record]] = []  # (seq, rows, record)
            for rec in self.chunk_records(ref):
                if not isinstance(rec, Message):
                    continue
                ch = self.channels.get(rec.channel_id)
                if ch is None:
                    continue
                try:
                    if ch.topic == MOVES_TOPIC:
                        batch.extend((seq, len(b), b) for seq, b in decode_moves(rec.data))
                        continue
                    cls = _BY_TOPIC.get(ch.topic)
                    if cls is not None:
                        batch.extend((seq, 1, r) for seq, r in decode_batch(cls, rec.data))
                except (ValueError, KeyError, TypeError, IndexError) as exc:
                    self.problems.append(f"bad {ch.topic.rsplit('/', 1)[-1]} message at t "
                                         f"{sim_time(rec.log_time):g} s skipped: {exc}")
            batch.sort(key=_first)
            for seq, rows, r in batch:
                if whole and seq > last + 1:
                    self.lost += seq - last - 1
                last = max(last, seq + rows - 1)
                if isinstance(r, R.Moves) and not whole:
                    part = r.within(start, end)
                    if part is not None:
                        yield part
                elif (start is None or r.t >= start) and (end is None or r.t < end):
                    yield r
        if whole and self.recorded is not None and self.recorded > last + 1:
            self.lost += self.recorded - last - 1  # (the last chunks' records)

    def singles(self, start: float | None = None,
                end: float | None = None) -> Iterator[R.Record]:
        """:meth:`records`, the batches given row by row as single records."""
        return R.expand(self.records(start, end))

    @property
    def recorded(self) -> int | None:
        """How many records the run wrote, as its log's end says (None: not said, as in a
        log cut off before its end)."""
        count = self.metadata.get("records", {}).get("count", "")
        return int(count) if count.isdigit() else None

    # -- what is in it ---------------------------------------------------------------------------
    @property
    def complete(self) -> bool:
        """Finished by its run (index and summary written) and read without a problem."""
        return self.indexed and self.summary is not None and not self.problems

    @property
    def summary(self) -> dict[str, Any] | None:
        meta = self.metadata.get("summary")
        if meta is None:
            return None
        try:
            summary = json.loads(meta.get("json", ""))
        except ValueError:  # damaged: the log is read as one whose run did not finish
            return None
        return summary if isinstance(summary, dict) else None

    def channel_counts(self) -> dict[str, int]:
        """Messages per topic (from the index; counted, for an unfinished file)."""
        return dict(sorted(self._counts.items()))

    def time_range(self) -> tuple[float, float]:
        """Simulated seconds spanned by the messages read."""
        if not self.chunks:
            return 0.0, 0.0
        return (sim_time(min(c.start_ns for c in self.chunks)),
                sim_time(max(c.end_ns for c in self.chunks)))

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> LogReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_KNOWN = {int(o) for o in Opcode}

__all__ = ["ChunkRef", "LogError", "LogReader"]
