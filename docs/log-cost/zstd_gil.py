"""Does zstd compression, as the MCAP writer calls it (``zstandard.compress`` of each chunk),
let other Python threads run? A pure-Python loop is timed alone and beside a thread that
compresses 13 chunks of 1 MB (about the standard run's log), best of 5 each.

    python docs/log-cost/zstd_gil.py
"""

from __future__ import annotations

import json
import random
import threading
import time
from collections.abc import Callable

import zstandard

random.seed(1)
CHUNK = json.dumps([{"t": random.random(), "robot": i,
                     "cell": [random.randrange(300), random.randrange(300)]}
                    for i in range(20_000)]).encode()[:1 << 20]


def compress() -> None:
    for _ in range(13):
        zstandard.compress(CHUNK)


def loop(n: int = 3_000_000) -> int:
    x = 0
    for i in range(n):
        x += i & 7
    return x


def timed(f: Callable[[], object]) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def main() -> None:
    alone, beside, comp = [], [], []
    for _ in range(5):
        alone.append(timed(loop))
        comp.append(timed(compress))
        th = threading.Thread(target=lambda: [compress() for _ in range(3)])
        th.start()
        beside.append(timed(loop))
        th.join()
    print(f"loop alone {min(alone):.3f} s; beside a compressing thread {min(beside):.3f} s "
          f"(the thread compressing {3 * min(comp):.3f} s meanwhile)")


if __name__ == "__main__":
    main()
