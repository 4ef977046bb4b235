"""One whole run of the standard bench scenario (prepare and simulate), with its log or
without, or only this script's imports: to be counted by valgrind, whose instruction counts
do not move with the machine's load as its wall-clock seconds do (issue 38; with a fixed hash
seed the engine's share, ``World.run``, repeats within 0.1 %, the whole process within about
1.5 %: compare the inclusive counts of the parts). The log's cost in instructions is about
``log - none``, and the ratio ``bench log`` measures in seconds about
``(log - imports) / (none - imports)``::

    for m in imports none log; do
        PYTHONHASHSEED=0 valgrind --tool=callgrind --callgrind-out-file=cg.$m \\
            python docs/log-cost/instructions.py $m 2>&1 | grep Collected
    done
    callgrind_annotate --inclusive=yes cg.log | grep -E 'mcaplog|foxglove|fleet|batches'

Each run takes about half a minute under valgrind.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from cameta_des.bench import _timed_run, standard_scenario  # (the engine and the log too)
from cameta_des.scenario import scenario_from_dict

if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else "log"
    if mode not in ("imports", "none", "log"):
        sys.exit("usage: instructions.py imports|none|log")
    scenario = scenario_from_dict(standard_scenario())
    if mode != "imports":
        _timed_run(scenario, Path(tempfile.mkdtemp()) / "b.mcap" if mode == "log" else None)
