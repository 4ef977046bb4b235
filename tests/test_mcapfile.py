"""The log's MCAP writer: what the ``mcap`` library (and so Foxglove's readers) reads back."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import zlib
from pathlib import Path

import pytest
import zstandard
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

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
        # read through the index (chunks and message indexes): in log time order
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


class _FullDisk(io.RawIOBase):
    """A file that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, room: int) -> None:
        self.room, self.pos = room, 0

    def writable(self) -> bool:
        return True

    def write(self, b: bytes) -> int:  # type: ignore[override]
        if self.pos + len(b) > self.room:
            raise OSError(28, "No space left on device")
        self.pos += len(b)
        return len(b)

    def tell(self) -> int:
        return self.pos


def test_a_failed_write_of_the_writer_thread_is_raised_in_the_run() -> None:
    f = McapFile(_FullDisk(2000), "test", "tests")  # type: ignore[arg-type]
    ch = f.register_channel("/x", "json", 0)
    f.add_message(ch, 0, os.urandom(5000))  # (no smaller compressed)
    f.flush()  # (handed to the thread, which fails on it)
    with pytest.raises(OSError, match="No space left"):
        f.finish()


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
