"""Where the MCAP log's cost is with the engine's batches (issue 38): the standard bench
scenario (1000 robots) without a log, with a sink that takes every record and batch and keeps
nothing (what the engine pays to hand them on), and with the log; then, on the run's own
batches, what writing the moves costs as JSON (what the log writes) against a compact binary
encoding of the same columns (numpy arrays, little-endian), each compressed as MCAP's chunks
are (zstd).

Run from the repository root: ``python docs/log-cost/batches.py`` (best of 7 of each part,
the three runs alternating, so that a change in the machine's speed reaches them all alike).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import orjson
import zstandard
from floors import alternating  # (this folder's)

from cameta_des import records as R
from cameta_des.bench import standard_scenario
from cameta_des.logformat import encode_moves
from cameta_des.mcaplog import McapSink
from cameta_des.runner import prepare, simulate
from cameta_des.scenario import scenario_from_dict
from cameta_des.sinks import ListSink


class Drop:
    """Takes every record and batch and keeps none."""

    kinds: frozenset[type[R.Record]] | None = None

    def emit(self, record: R.Record) -> None:
        pass

    def close(self) -> None:
        pass


def binary(b: R.Moves) -> bytes:
    """The batch's columns as little-endian arrays, one after the other."""
    cells = np.asarray(b.cell, dtype="<i4").reshape(-1)
    blockers = [x for bl in b.blockers for x in bl]
    parts = [np.asarray(b.ops, dtype="u1"), np.asarray(b.times, dtype="<f8"),
             np.asarray(b.robot, dtype="<i4"), np.asarray(b.node, dtype="<i4"),
             np.asarray(b.prev, dtype="<i4"), cells,
             np.asarray([len(x) for x in b.blockers], dtype="<i4"),
             np.asarray(blockers, dtype="<i4"), np.asarray(b.since, dtype="<f8"),
             np.asarray(b.duration_s, dtype="<f8")]
    head = np.asarray([len(p) for p in parts], dtype="<i4")
    return head.tobytes() + b"".join(p.tobytes() for p in parts)


def main() -> None:
    scenario = scenario_from_dict(standard_scenario())
    tmp = Path(tempfile.mkdtemp())

    def run(sink: Callable[[object], object] | None) -> None:
        prep = prepare(scenario)
        s = sink(prep) if sink is not None else None
        result = simulate(scenario, [s] if s is not None else [], prepared=prep)
        if isinstance(s, McapSink):
            s.finish(result.summary)

    plain, dropped, logged = alternating([
        lambda: run(None), lambda: run(lambda p: Drop()),
        lambda: run(lambda p: McapSink(tmp / "b.mcap", scenario, p.grid, p.tiles))])
    budget = 0.3 * plain
    print("| | seconds | of what 1.3 x allows |")
    print("|---|---|---|")
    print(f"| prepare + simulate, no log | {plain:.3f} | |")
    print(f"| what 1.3 x allows the log | {budget:.3f} | 100 % |")
    print(f"| handing every record and batch on (no log) | {dropped - plain:.3f} | "
          f"{100 * (dropped - plain) / budget:.0f} % |")
    print(f"| the log (`bench log`'s ratio: {logged / plain:.2f} x) | {logged - plain:.3f} | "
          f"{100 * (logged - plain) / budget:.0f} % |")

    made = ListSink(R.STREAM_TYPES)
    prep = prepare(scenario)
    simulate(scenario, [made], prepared=prep)
    batches = [r for r in made.records if isinstance(r, R.Moves)]
    frames: dict[int, list[R.Moves]] = {}
    for b in batches:
        frames.setdefault(int(b.t), []).append(b)

    def as_json() -> list[bytes]:
        out = []
        for t0, bs in frames.items():
            cols: dict[str, list[object]] = {k: [] for k in (
                "ops", "times", "robot", "node", "prev", "cell", "blockers", "since",
                "duration_s")}
            for b in bs:
                for k, col in cols.items():
                    col.extend(getattr(b, k))
            out.append(encode_moves(float(t0), [0] * len(bs), [len(b) for b in bs], cols))
        return out

    def as_binary() -> list[bytes]:
        return [b"".join(binary(b) for b in bs) for bs in frames.values()]

    zstd = zstandard.ZstdCompressor()
    js, bi = as_json(), as_binary()
    t_json, t_bin = alternating([as_json, as_binary])
    z_json, z_bin = alternating([lambda: zstd.compress(b"".join(js)),
                                 lambda: zstd.compress(b"".join(bi))])
    rows = sum(map(len, batches))
    print(f"\nthe run's {rows:,} hot records in {len(batches):,} batches, {len(frames)} frames:\n")
    print("| encoding | encode s | bytes | zstd s | zstd bytes |")
    print("|---|---|---|---|---|")
    for name, t, data, z in (("JSON (orjson)", t_json, js, z_json),
                             ("binary (numpy)", t_bin, bi, z_bin)):
        blob = b"".join(data)
        print(f"| {name} | {t:.4f} | {len(blob):,} | {z:.4f} | "
              f"{len(zstd.compress(blob)):,} |")
    assert orjson.loads(js[0])["rows"]  # (a real message)


if __name__ == "__main__":
    main()
