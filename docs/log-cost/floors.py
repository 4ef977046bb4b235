"""What the steps no log of the standard bench scenario can do without cost here (building
the records, writing them as JSON, compressing), against what ``cameta-des bench log``
allows (issue 3: with log <= 1.3 x without).

Run from the repository root: ``python docs/log-cost/floors.py`` (best of 5 of each part).
"""

from __future__ import annotations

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
    """Wants every record and keeps none: what building the records costs the engine."""

    kinds: frozenset[type[R.Record]] | None = None

    def emit(self, record: R.Record) -> None:
        pass

    def close(self) -> None:
        pass


def best(f: Callable[[], object], n: int = 5) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    scenario = scenario_from_dict(standard_scenario())
    t0 = time.perf_counter()
    prep = prepare(scenario)
    prepare_s = time.perf_counter() - t0
    plain = best(lambda: simulate(scenario, [], prepared=prep))
    built = best(lambda: simulate(scenario, [Drop()], prepared=prep))
    path = Path(tempfile.mkdtemp()) / "bench.mcap"

    def logged() -> None:
        sink = McapSink(path, scenario, prep.grid, prep.tiles)
        result = simulate(scenario, [sink], prepared=prep)
        sink.finish(result.summary)

    log_s = best(logged)  # (before the records below are kept: they slow the GC)
    kept = ListSink()
    simulate(scenario, [kept], prepared=prep)
    records = kept.records

    def encode() -> None:  # every record as the log's batches: a message per kind a second
        frames: dict[int, dict[type[R.Record], list[R.Record]]] = defaultdict(
            lambda: defaultdict(list))
        for rec in records:
            frames[int(rec.t)][type(rec)].append(rec)
        for second, kinds in frames.items():
            for cls, recs in kinds.items():
                encode_batch(cls, float(second), list(range(len(recs))), recs)

    json_s = best(encode)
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


if __name__ == "__main__":
    main()
