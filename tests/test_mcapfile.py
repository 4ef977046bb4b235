"""The log's MCAP writer: what the ``mcap`` library (and so Foxglove's readers) reads back."""

from __future__ import annotations

import io
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest
import zstandard
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Chunk, ChunkIndex, SummaryOffset
from mcap.stream_reader import StreamReader

from cameta_des.logformat import MAGIC
from cameta_des.mcapfile import McapFile

pytestmark = pytest.mark.pure_python  # (also run with nothing compiled)


def _write(out: io.BufferedIOBase | io.BytesIO) -> list[tuple[str, int, bytes]]:
    """A small file of two channels over three chunks (the second out of time order), an
    attachment and a metadata record; the messages as written."""
    f = McapFile(out, "test", "tests")  # type: ignore[arg-type]
    s1 = f.register_schema("a.One", "jsonschema", b'{"type": "object"}')
    s2 = f.register_schema("a.Two", "jsonschema", b"{}")
    one = f.register_channel("/one", "json", s1)
    two = f.register_channel("/two", "json", s2)
    f.add_attachment(1, 0, "scenario.yaml", "application/yaml", b"name: x\n")
    written = []
    for chunk, times in enumerate(([0, 5, 5, 9], [30, 12, 20], [40])):
        for i, t in enumerate(times):
            ch, topic = (one, "/one") if i % 2 == 0 else (two, "/two")
            data = b'{"chunk": %d, "i": %d}' % (chunk, i) + b" " * (i * 100)
            f.add_message(ch, t, data)
            written.append((topic, t, data))
        f.flush()
    f.flush()  # (no message since: no chunk)
    f.add_metadata("run", {"seed": "1"})
    f.finish()
    return written


def test_the_library_reads_back_every_message_its_index_and_summary(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with open(path, "wb") as out:
        written = _write(out)
    with open(path, "rb") as f:
        stream = [(c.topic, m.log_time, m.data) for _, c, m in
                  NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False)]
    assert stream == written  # the order written, chunk by chunk
    with open(path, "rb") as f:
        reader = SeekingReader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        stats = summary.statistics
        assert (stats.message_count, stats.chunk_count, stats.schema_count,
                stats.channel_count, stats.attachment_count, stats.metadata_count) == (
            8, 3, 2, 2, 1, 1)
        assert (stats.message_start_time, stats.message_end_time) == (0, 40)
        by_id = {c.id: c.topic for c in summary.channels.values()}
        assert {by_id[k]: v for k, v in stats.channel_message_counts.items()} == {
            "/one": 5, "/two": 3}
        assert [(i.message_start_time, i.message_end_time) for i in summary.chunk_indexes] == [
            (0, 9), (12, 30), (40, 40)]
        # read through the summary's chunk indexes: in log time order
        assert [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()] == sorted(
            written, key=lambda w: w[1])
        assert [(c.topic, m.log_time) for _, c, m in reader.iter_messages(
            starting_at=10, ending_before=31, topics=["/one"])] == [("/one", 20), ("/one", 30)]
        assert [(a.name, a.data) for a in reader.iter_attachments()] == [
            ("scenario.yaml", b"name: x\n")]
        assert [(m.name, m.metadata) for m in reader.iter_metadata()] == [("run", {"seed": "1"})]


def test_chunks_are_zstd_with_their_size_and_crc(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with open(path, "wb") as out:
        _write(out)
    with open(path, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert [c.compression for c in chunks] == ["zstd"] * 3
    for c in chunks:
        raw = zstandard.ZstdDecompressor().decompress(c.data)
        assert (len(raw), zlib.crc32(raw)) == (c.uncompressed_size, c.uncompressed_crc)
        assert len(c.data) < len(raw)


def test_the_indexes_point_at_their_records_and_the_footer_checks_the_summary(
        tmp_path: Path) -> None:
    """What an indexed reader (Foxglove's) relies on and the library's readers do not look
    at: the message indexes, the summary offsets and the summary's CRC."""
    path = tmp_path / "f.mcap"
    with open(path, "wb") as out:
        written = _write(out)
    buf = path.read_bytes()
    assert buf.endswith(MAGIC)
    footer = len(buf) - len(MAGIC) - 29
    op, _, summary_start, offsets_start, crc = struct.unpack_from("<BQQQI", buf, footer)
    assert op == Opcode.FOOTER and zlib.crc32(buf[summary_start:footer + 25]) == crc
    records = list(StreamReader(io.BytesIO(buf), emit_chunks=True).records)
    groups = [r for r in records if isinstance(r, SummaryOffset)]
    assert [g.group_opcode for g in groups] == [
        Opcode.SCHEMA, Opcode.CHANNEL, Opcode.STATISTICS, Opcode.CHUNK_INDEX,
        Opcode.ATTACHMENT_INDEX, Opcode.METADATA_INDEX]
    pos = summary_start
    for g in groups:  # back to back from the summary's start, each its records' opcode
        assert g.group_start == pos
        end = pos + g.group_length
        while pos < end:
            rop, length = struct.unpack_from("<BQ", buf, pos)
            assert rop == g.group_opcode
            pos += 9 + length
    assert pos == offsets_start
    indexed = []
    for ci in (r for r in records if isinstance(r, ChunkIndex)):
        rop, length = struct.unpack_from("<BQ", buf, ci.chunk_start_offset)
        assert rop == Opcode.CHUNK and 9 + length == ci.chunk_length
        start = ci.chunk_start_offset + ci.chunk_length
        assert min(ci.message_index_offsets.values()) == start
        size = 0
        for channel, at in ci.message_index_offsets.items():
            rop, length, ch, n = struct.unpack_from("<BQHI", buf, at)
            assert (rop, ch) == (Opcode.MESSAGE_INDEX, channel)
            size += 9 + length
        assert size == ci.message_index_length
        chunk = next(r for r in records if isinstance(r, Chunk)
                     and r.message_start_time == ci.message_start_time)
        raw = zstandard.ZstdDecompressor().decompress(chunk.data)
        for channel, at in ci.message_index_offsets.items():
            n = struct.unpack_from("<I", buf, at + 11)[0] // 16
            for k in range(n):  # each entry: a message of that channel at that time
                t, offset = struct.unpack_from("<QQ", buf, at + 15 + 16 * k)
                mop, _, mch, _, log_time, _ = struct.unpack_from("<BQHIQQ", raw, offset)
                assert (mop, mch, log_time) == (Opcode.MESSAGE, channel, t)
                indexed.append(t)
    assert sorted(indexed) == sorted(t for _, t, _ in written)


class _FullDisk(io.RawIOBase):
    """A file that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, room: int) -> None:
        self.room, self.pos, self.data = room, 0, bytearray()

    def writable(self) -> bool:
        return True

    def write(self, b: bytes) -> int:  # type: ignore[override]
        if self.pos + len(b) > self.room:
            raise OSError(28, "No space left on device")
        self.pos += len(b)
        self.data += b
        return len(b)

    def tell(self) -> int:
        return self.pos


def test_a_failed_write_is_raised_in_the_run_and_nothing_written_after_it() -> None:
    disk = _FullDisk(2000)
    f = McapFile(disk, "test", "tests")  # type: ignore[arg-type]
    ch = f.register_channel("/x", "json", 0)
    f.add_message(ch, 0, os.urandom(5000))  # (no smaller compressed)
    f.flush()  # (handed to the thread, which fails on it)
    with pytest.raises(OSError, match="No space left"):
        f.finish()
    ops, pos = [], len(MAGIC)  # no summary, no footer after the failed chunk
    while pos < len(disk.data):
        op, length = struct.unpack_from("<BQ", disk.data, pos)
        ops.append(op)
        pos += 9 + length
    assert disk.data.startswith(MAGIC) and ops == [Opcode.HEADER, Opcode.CHANNEL]
    assert not f._thread.is_alive()
    with pytest.raises(ValueError, match="finished"):
        f.finish()
    with pytest.raises(ValueError, match="finished"):
        f.add_metadata("late", {})


def test_what_was_handed_over_is_written_when_the_process_ends_without_finish(
        tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    code = (f"from cameta_des.mcapfile import McapFile\n"
            f"f = McapFile(open({str(path)!r}, 'wb'), 'test', 'tests')\n"
            "ch = f.register_channel('/x', 'json', 0)\n"
            "for i in range(200):\n"
            "    f.add_message(ch, i, b'%d' % i * 1000)\n"
            "    f.flush()\n"
            "raise SystemExit(3)  # (an error: no finish)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 3, p.stderr
    times = []
    with open(path, "rb") as f, pytest.raises(EndOfFile):  # (no summary, no footer)
        for _, _, m in NonSeekingReader(f, validate_crcs=True).iter_messages(
                log_time_order=False):
            times.append(m.log_time)
    assert times == list(range(200))
