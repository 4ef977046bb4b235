"""An MCAP writer for a run's log: messages framed where the run is, chunks closed beside it.

A message is framed into the open chunk as it comes (a struct header and its bytes, its
place in the chunk's message index). :meth:`McapFile.flush` hands the chunk to a writer
thread, which compresses it (zstd releases Python's lock, so it runs beside the
simulation on another core), writes the chunk and its message indexes and flushes them to
the operating system; everything else bound for the file goes through the same thread, so
the file is written in the order it was given. The records other than messages and message
indexes are the ``mcap`` library's (``mcap.records``). A file written up to any flushed
chunk is readable; :meth:`McapFile.finish` writes the summary section (schemas, channels,
statistics and the indexes) and the footer. The library's own writer frames a message in
Python and compresses in the caller's thread, at a few times the cost.
"""

from __future__ import annotations

import atexit
import functools
import queue
import struct
import threading
import zlib
from collections.abc import Callable
from typing import IO, Any

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from .logformat import MAGIC

_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log and publish time
_MESSAGE_BODY = 2 + 4 + 8 + 8
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel, byte length of the entries


def _record(write: Callable[[RecordBuilder], None]) -> bytes:
    rb = RecordBuilder()
    write(rb)
    return bytes(rb.end())  # type: ignore[no-untyped-call]


def message_index(channel: int, entries: list[int]) -> bytes:
    """A MessageIndex record of ``entries``: log time, offset in the chunk, in turn."""
    n = len(entries)
    return (_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + 8 * n, channel, 8 * n)
            + struct.pack(f"<{n}Q", *entries))


# the jobs the writer thread may have waiting: the run waits beyond that (a slow disk slows
# the run, as writing in its own thread would, and a killed run loses no more than these)
QUEUED = 8


def _drain(jobs: queue.Queue[tuple[str, Any] | None], thread: threading.Thread) -> None:
    if thread.is_alive():
        jobs.put(None)
        thread.join()


class _OpenChunk:
    """The chunk messages are framed into."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.index: dict[int, list[int]] = {}  # channel -> log time, offset, ...
        self.start = 0
        self.end = 0
        self.messages = 0


class McapFile:
    """Writes an MCAP file to ``out`` (opened for binary writing; closed by the caller after
    :meth:`finish`). An error of the writer thread (a full disk) is raised by the next call
    that hands it work (and by :meth:`finish`); nothing is written after it."""

    def __init__(self, out: IO[bytes], profile: str, library: str, level: int = 3) -> None:
        self._out = out
        self._level = level
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk = _OpenChunk()
        self._finished = False
        # filled by the writer thread, read once it is done
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._error: BaseException | None = None  # to be raised in the run's thread
        self._failed = False  # (the writer thread's: it writes nothing more)
        self._jobs: queue.Queue[tuple[str, Any] | None] = queue.Queue(QUEUED)
        self._thread = threading.Thread(target=self._work, name="mcap-writer", daemon=True)
        self._thread.start()
        # a run that ends without finish() (an error) still writes what it handed over
        self._at_exit = functools.partial(_drain, self._jobs, self._thread)
        atexit.register(self._at_exit)
        self._put("raw", MAGIC + _record(Header(profile, library).write))

    # -- what the run writes ---------------------------------------------------------------
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._put("raw", _record(schema.write))
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id, metadata={})
        self._channels.append(channel)
        self._put("raw", _record(channel.write))
        return channel.id

    def add_message(self, channel: int, log_time: int, data: bytes) -> None:
        c = self._chunk
        buf = c.data
        entries = c.index.get(channel)
        if entries is None:
            entries = c.index[channel] = []
        entries.append(log_time)
        entries.append(len(buf))
        if c.messages == 0 or log_time < c.start:
            c.start = log_time
        if log_time > c.end:
            c.end = log_time
        c.messages += 1
        buf += _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_BODY + len(data), channel, 0, log_time,
                             log_time)
        buf += data

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        self._put("attachment", Attachment(create_time=create_time, log_time=log_time,
                                           name=name, media_type=media_type, data=data))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._put("metadata", Metadata(name=name, metadata=data))

    def flush(self) -> None:
        """Close the chunk in progress (if it holds a message); the writer thread writes it
        and flushes the file."""
        self._raise()  # (the chunk stays open where the file cannot take it)
        c = self._chunk
        if c.messages:
            self._chunk = _OpenChunk()
            self._put("chunk", c)
        else:
            self._put("flush", None)

    def finish(self) -> None:
        """Close the last chunk, write the summary section and the footer, and wait for the
        writer thread to have written everything (the thread ends, even on an error)."""
        if self._finished:
            raise ValueError("this MCAP file is finished")
        self._finished = True
        try:
            self.flush()
            self._put("summary", None)
        finally:
            _drain(self._jobs, self._thread)
            atexit.unregister(self._at_exit)
        self._raise()

    # -- the writer thread -------------------------------------------------------------------
    def _put(self, kind: str, item: Any) -> None:
        self._raise()
        if not self._thread.is_alive():
            raise ValueError("this MCAP file is finished")
        self._jobs.put((kind, item))

    def _raise(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def _work(self) -> None:
        compress = zstandard.ZstdCompressor(level=self._level).compress
        while True:
            job = self._jobs.get()
            if job is None:
                return
            if self._failed:
                continue  # (nothing more is written after a failed write)
            try:
                self._do(job[0], job[1], compress)
            except BaseException as exc:  # handed to the run's thread
                self._failed = True
                self._error = exc

    def _do(self, kind: str, item: Any, compress: Callable[[bytearray], bytes]) -> None:
        out = self._out
        if kind == "raw":
            out.write(item)
        elif kind == "chunk":
            self._write_chunk(item, compress)
        elif kind == "attachment":
            offset, data = out.tell(), _record(item.write)
            out.write(data)
            self._attachment_indexes.append(AttachmentIndex(
                offset=offset, length=len(data), create_time=item.create_time,
                log_time=item.log_time, data_size=len(item.data), name=item.name,
                media_type=item.media_type))
        elif kind == "metadata":
            offset, data = out.tell(), _record(item.write)
            out.write(data)
            self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(data),
                                                        name=item.name))
        elif kind == "summary":
            self._write_summary()
        out.flush()

    def _write_chunk(self, c: _OpenChunk, compress: Callable[[bytearray], bytes]) -> None:
        out = self._out
        raw = c.data
        packed = compress(raw)
        chunk = Chunk(compression="zstd", data=packed, message_start_time=c.start,
                      message_end_time=c.end, uncompressed_crc=zlib.crc32(raw),
                      uncompressed_size=len(raw))
        start = out.tell()
        record = _record(chunk.write)
        out.write(record)
        offsets: dict[int, int] = {}
        pos = start + len(record)
        indexes = []
        for channel in sorted(c.index):
            entries = c.index[channel]
            offsets[channel] = pos
            data = message_index(channel, entries)
            indexes.append(data)
            pos += len(data)
            self._counts[channel] = self._counts.get(channel, 0) + len(entries) // 2
        out.write(b"".join(indexes))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=c.start, message_end_time=c.end, chunk_start_offset=start,
            chunk_length=len(record), message_index_offsets=offsets,
            message_index_length=pos - start - len(record), compression="zstd",
            compressed_size=len(packed), uncompressed_size=len(raw)))

    def _write_summary(self) -> None:
        out = self._out
        out.write(_record(DataEnd(0).write))
        summary_start = out.tell()
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []
        chunks = self._chunk_indexes
        stats = Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(chunks),
            message_start_time=min((c.message_start_time for c in chunks), default=0),
            message_end_time=max((c.message_end_time for c in chunks), default=0),
            channel_message_counts=dict(sorted(self._counts.items())))
        groups: list[tuple[int, list[Any]]] = [
            (Opcode.SCHEMA, list(self._schemas)), (Opcode.CHANNEL, list(self._channels)),
            (Opcode.STATISTICS, [stats]), (Opcode.CHUNK_INDEX, list(chunks)),
            (Opcode.ATTACHMENT_INDEX, list(self._attachment_indexes)),
            (Opcode.METADATA_INDEX, list(self._metadata_indexes))]
        for opcode, records in groups:
            begin = rb.count
            for rec in records:
                rec.write(rb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=rb.count - begin))
        offset_start = summary_start + rb.count
        for so in offsets:
            so.write(rb)
        summary = bytes(rb.end())  # type: ignore[no-untyped-call]
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                     offset_start), zlib.crc32(summary))
        out.write(summary)
        out.write(_record(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                                 summary_crc=crc).write))
        out.write(MAGIC)


__all__ = ["McapFile", "message_index"]
