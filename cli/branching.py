"""``run --from LOG --at T``: a branch of a logged run, and its comparison with the log."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from .common import _fail, _file_out
from .runs import _blamed, _overrides, _run_and_report


def branch_run(log: Path | None, at: float | None, scenario: Path | None, planner: str | None,
               noise: float | None, until: float | None, sets: list[str], close: list[str],
               kept: dict[str, Any],
               headless: bool, json_out: bool, summary: str | None, out: str | None,
               no_log: bool) -> None:
    """``run --from LOG --at T``: the logged run rebuilt to ``T``, then on with the changes."""
    from cameta_des.branch import Branch
    from cameta_des.errors import ScenarioError

    if log is None or at is None:
        _fail("--from LOG and --at SECONDS go together" + (
            " (--close closes floor nodes in a branch; a scenario closes them with its "
            "changes key)" if close else ""))
    if scenario is not None:
        _fail("--from branches the logged run: give no scenario file")
    robots = kept.pop("--robots", None)
    for flag, value in kept.items():
        if value is not None:
            _fail(f"{flag}: a branch keeps the logged run's floor, tasks and seed; it may "
                  "change --planner, --noise, --until, --close, --robots and --set planner.*")
    items = _overrides(None, planner, None, noise, None, None, sets, scen_mode=False,
                       until=until)
    cells = [_cell(text) for text in close]
    try:
        branch = Branch(log, at, items, cells, robots)
    except ScenarioError as exc:
        raise _blamed(exc, items) from None
    try:
        path = None
        if out is not None:
            from cameta_des.mcaplog import default_log_path

            path = (default_log_path(branch.scenario, Path(out)) if out and (
                out.endswith(("/", os.sep)) or os.path.isdir(out)) else _file_out("--out", out))
        dashboard = not headless and not json_out and sys.stdout.isatty() and sys.stdin.isatty()
        _run_and_report(branch.scenario, path, no_log, _file_out("--summary", summary),
                        json_out, dashboard, None, branch)
    finally:
        branch.close()


def _cell(text: str) -> tuple[int, int]:
    """``--close X,Y``'s cell."""
    x, sep, y = text.partition(",")
    try:
        if sep:
            return int(x), int(y)
    except ValueError:
        pass
    _fail(f"--close: expected a cell X,Y (two whole numbers), got {text!r}")


def print_branch(branch: dict[str, Any]) -> None:
    """The two runs from the branch on, side by side."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"from t = {branch['at_s']:g} s: logged against this branch "
                        f"({'; '.join(branch['changed']) or 'no change'})")
    for col in ("figure", "logged", "branch"):
        table.add_column(col, justify="left" if col == "figure" else "right")
    for k, v in branch["logged"].items():
        table.add_row(k, str(v), str(branch["branch"].get(k)))
    Console().print(table)
