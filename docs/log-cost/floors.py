"""What the steps no log of the standard bench scenario can do without cost here (building
the records, writing them as JSON, compressing), against what ``cameta-des bench log``
allows (issue 3: with log <= 1.3 x without); and what the engine's process would still pay
with a writer process on the second core doing the rest (forking it, and handing it the
records in their cheapest form: the JSON batches).

Run from the repository root: ``python docs/log-cost/floors.py`` (best of 7 of each part; the
runs with and without records, the log or a forked process alternate, so that a change in the
machine's speed reaches them all alike).
"""

from __future__ import annotations

import os
import signal
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import zstandard
from mcap.reader import make_reader

from cameta_des import records as R
from cameta_des.bench import standard_scenario
from cameta_des.logformat import encode_batch
from cameta_des.mcaplog import McapSink
from cameta_des.runner import prepare, simulate
from cameta_des.scenario import scenario_from_dict
from cameta_des.sinks import ListSink


class Drop:
    """Wants every record, one by one, and keeps none: what building the records costs the
    engine (as it did before the moves were batched: ``batches.py`` measures the batches)."""

    kinds: frozenset[type[R.Record]] | None = frozenset(R.RECORD_TYPES)

    def emit(self, record: R.Record) -> None:
        pass

    def close(self) -> None:
        pass


def best(f: Callable[[], object], n: int = 7) -> float:
    return min(alternating([f], n))


def alternating(fs: list[Callable[[], object]], n: int = 7) -> list[float]:
    """The best time of each of ``fs``, run in turn ``n`` times."""
    times: list[list[float]] = [[] for _ in fs]
    for _ in range(n):
        for f, ts in zip(fs, times, strict=True):
            t0 = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t0)
    return [min(ts) for ts in times]


def main() -> None:
    scenario = scenario_from_dict(standard_scenario())
    t0 = time.perf_counter()
    prep = prepare(scenario)
    prepare_s = time.perf_counter() - t0
    path = Path(tempfile.mkdtemp()) / "bench.mcap"

    def logged() -> None:
        sink = McapSink(path, scenario, prep.grid, prep.tiles)
        result = simulate(scenario, [sink], prepared=prep)
        sink.finish(result.summary)

    def sim() -> None:
        simulate(scenario, [], prepared=prep)

    # (before the records below are kept: they slow the GC)
    plain, built, log_s, fork_s = alternating([
        sim, lambda: simulate(scenario, [Drop()], prepared=prep), logged,
        lambda: _beside_a_fork(sim)])
    kept = ListSink()
    simulate(scenario, [kept], prepared=prep)
    records = kept.records

    def encode() -> None:  # every record as the log's batches: a message per kind a second
        for second, kinds in _frames(records).items():
            for cls, recs in kinds.items():
                encode_batch(cls, float(second), list(range(len(recs))), recs)

    json_s = best(encode)
    batches = [encode_batch(cls, float(second), list(range(len(recs))), recs)
               for second, kinds in _frames(records).items() for cls, recs in kinds.items()]
    pipe_s = min(_through_a_pipe(batches) for _ in range(7))
    with open(path, "rb") as f:
        blob = b"".join(m.data for _, _, m in make_reader(f).iter_messages())
    zstd = zstandard.ZstdCompressor()
    chunk = 1 << 20
    zstd_s = best(lambda: [zstd.compress(blob[i:i + chunk]) for i in range(0, len(blob), chunk)])
    budget = 0.3 * (prepare_s + plain)
    floor = (built - plain) + json_s + zstd_s
    print(f"prepare {prepare_s:.3f} s, simulation {plain:.3f} s: the log may add "
          f"{budget:.3f} s (30 %)")
    print(f"  building the {len(records)} records: {built - plain:.3f} s")
    print(f"  writing them as JSON batches (orjson): {json_s:.3f} s")
    print(f"  compressing the {len(blob) / 1e6:.1f} MB of messages (zstd): {zstd_s:.3f} s")
    print(f"  together, before any Foxglove picture, MCAP framing or write: {floor:.3f} s")
    print(f"the MCAP sink as it is: {log_s - plain:.3f} s")
    engine = (built - plain) + json_s + pipe_s + (fork_s - plain)
    print("with a writer process doing all the rest, the engine's process still pays:")
    print(f"  the records and their JSON, as above: {built - plain + json_s:.3f} s")
    print(f"  writing the {len(batches)} batches ({sum(map(len, batches)) / 1e6:.1f} MB) "
          f"into a pipe: {pipe_s:.3f} s")
    print(f"  the simulation beside a forked process (copy-on-write): {fork_s - plain:+.3f} s")
    print(f"  together: {engine:.3f} s")
    print(f"and the writer's share of the sink as it is (all but the JSON; decoding it back to "
          f"records not counted): {log_s - plain - json_s:.3f} s, beside the engine's "
          f"{plain + engine:.3f} s of simulation and hand-over")


def _frames(records: list[R.Record]) -> dict[int, dict[type[R.Record], list[R.Record]]]:
    frames: dict[int, dict[type[R.Record], list[R.Record]]] = defaultdict(
        lambda: defaultdict(list))
    for rec in records:
        frames[int(rec.t)][type(rec)].append(rec)
    return frames


def _through_a_pipe(batches: list[bytes]) -> float:
    """Seconds to write every batch into a pipe that a child process drains (the fork not
    counted: the run beside a fork is measured apart)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(w)
        while os.read(r, 1 << 20):
            pass
        os._exit(0)
    os.close(r)
    t0 = time.perf_counter()
    for b in batches:
        os.write(w, len(b).to_bytes(4, "little") + b)
    os.close(w)
    elapsed = time.perf_counter() - t0
    os.waitpid(pid, 0)
    return elapsed


def _beside_a_fork(f: Callable[[], object]) -> None:
    """``f`` run with a forked child alive (the parent's writes copy the pages they touch)."""
    pid = os.fork()
    if pid == 0:
        signal.pause()
        os._exit(0)
    try:
        f()
    finally:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)


if __name__ == "__main__":
    main()
