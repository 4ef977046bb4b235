"""The log's cost in two checkouts, each with its own `.venv` (a build before a change and
one after), alternating in fresh processes so that the machine's drift reaches both alike:
``python docs/log-cost/ab.py OLD_CHECKOUT NEW_CHECKOUT [ROUNDS]``. Each process runs the
standard bench scenario three times (as `bench log` does: prepare, simulate, and the log,
if any) and reports its best; each figure is the best of ``ROUNDS`` processes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

RUN = """
import sys, tempfile
from pathlib import Path
from cameta_des.bench import _timed_run, standard_scenario
from cameta_des.scenario import scenario_from_dict
sc = scenario_from_dict(standard_scenario())
d = Path(tempfile.mkdtemp())
ws = [_timed_run(sc, d / 'b.mcap' if sys.argv[1] == 'log' else None) for _ in range(3)]
print(min(w for w, _ in ws), ws[-1][1])
"""


def main() -> None:
    trees = [Path(p).resolve() for p in sys.argv[1:3]]
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    best: dict[tuple[Path, str], float] = {}
    size: dict[Path, float] = {}
    for _ in range(rounds):
        for tree in trees:
            for mode in ("none", "log"):
                out = subprocess.run([str(tree / ".venv/bin/python"), "-c", RUN, mode],
                                     cwd=tree, capture_output=True, text=True, check=True)
                wall, mb = map(float, out.stdout.split())
                best[tree, mode] = min(best.get((tree, mode), wall), wall)
                if mode == "log":
                    size[tree] = mb
    for tree in trees:
        none, log = best[tree, "none"], best[tree, "log"]
        print(f"{tree}: no log {none:.3f} s, log {log:.3f} s: {log / none:.3f} x, "
              f"{size[tree]:.2f} MB")


if __name__ == "__main__":
    main()
