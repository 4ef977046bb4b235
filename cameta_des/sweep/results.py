"""A sweep's results folder: ``results.csv`` (one row per run) and ``manifest.json``.

Rows are appended (and flushed) as runs finish, so an interrupted sweep keeps what it did and
the next one skips it; at the end the table is rewritten in the spec's run order, so the same
spec gives the same table (but for the wall-clock columns, :data:`WALL_COLUMNS`).
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import UserError
from ..outputs import make_folder, write_atomic
from .execute import Row
from .spec import Sweep

WALL_COLUMNS = ("run_wall_s", "wall_s", "dispatch_ms.p50", "dispatch_ms.p95", "dispatch_ms.max")
TABLE, MANIFEST = "results.csv", "manifest.json"
_A_LINK = "{path}: a link, not the sweep's table; remove it or give another --out"


def columns(axes: tuple[str, ...], metrics: tuple[str, ...]) -> list[str]:
    return ["run_id", *axes, "seed", "repeat", "status", "error", *metrics, "run_wall_s"]


@dataclass
class Results:
    """The rows of a results folder, keyed by run id."""

    folder: Path
    header: list[str]
    rows: dict[str, dict[str, str]]

    @classmethod
    def open(cls, folder: Path, sweep: Sweep) -> Results:
        """Read what an earlier sweep into ``folder`` left (a table with other columns is
        refused: another spec wrote it)."""
        make_folder(folder, "--out")
        header = columns(sweep.axes, sweep.metrics)
        rows: dict[str, dict[str, str]] = {}
        path = folder / TABLE
        if path.is_symlink():
            raise UserError(_A_LINK.format(path=path))
        if path.exists():
            old_header, old_rows, lines = read_table_lines(path)
            if old_header != header:
                raise UserError(f"{path}: its columns ({', '.join(old_header)}) are not this "
                                f"sweep's ({', '.join(header)}); give another --out")
            rows = {r["run_id"]: r for r in old_rows}
            planned = {r.run_id for r in sweep.runs}
            stale = [k for k in rows if k not in planned]
            if stale:
                raise UserError(f"{path}: {len(stale)} of its runs are not runs of this sweep "
                                f"(run {stale[0]}: {_values(rows[stale[0]], sweep.axes)}): "
                                "the spec has changed since; give another --out (a spec may "
                                "add runs to a folder, not drop them)")
            check_rows(path, old_rows, lines, {r.run_id: dict(r.values) for r in sweep.runs},
                       sweep.axes, [m for m in sweep.metrics if m not in TEXT_FIGURES],
                       "its value in this sweep's spec; a table edited, or a grid value "
                       "renamed since: give another --out")
        results = cls(folder, header, rows)
        if rows:
            results.rewrite(sweep)  # a clean file to append to
        return results

    def finished(self, retry_failed: bool, logs: Path | None = None) -> set[str]:
        """The runs done: failed ones too unless ``retry_failed``; with ``logs`` (the
        folder the logs are kept in), the ok ones only where their log is there (a run that
        failed before its log was opened has none)."""
        return {k for k, r in self.rows.items() if (r["status"] == "ok" or not retry_failed)
                and (logs is None or r["status"] != "ok" or (logs / f"{k}.mcap").is_file())}

    def drop(self, run_ids: set[str], sweep: Sweep) -> None:
        """Forget the rows of runs to be made again (their new rows are appended)."""
        if run_ids & self.rows.keys():
            for k in run_ids:
                self.rows.pop(k, None)
            self.rewrite(sweep)

    def write_manifest(self, sweep: Sweep, extra: dict[str, Any]) -> None:
        data = {**sweep.manifest(), **extra, "columns": self.header}
        for key in ("source", "base"):  # relative to the folder: it can move with its files
            if not Path(data[key]).name.startswith("<"):
                data[key] = os.path.relpath(Path(data[key]).resolve(), self.folder.resolve())
        write_atomic(self.folder / MANIFEST, json.dumps(data, indent=1) + "\n", "--out")

    def appender(self) -> _Appender:
        return _Appender(self)

    def rewrite(self, sweep: Sweep) -> None:
        """The table in the spec's run order (rows of runs not in this spec stay, after)."""
        order = {r.run_id: r.index for r in sweep.runs}
        rows = sorted(self.rows.values(),
                      key=lambda r: (order.get(r["run_id"], math.inf), r["run_id"]))
        text = io.StringIO()
        w = csv.DictWriter(text, self.header, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        write_atomic(self.folder / TABLE, text.getvalue(), "--out")


class _Appender:
    def __init__(self, results: Results) -> None:
        self.results = results
        path = results.folder / TABLE
        new = not path.exists() or path.stat().st_size == 0
        try:  # (never through a link: the folder's files lead nowhere else)
            fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        except OSError as exc:
            if exc.errno != errno.ELOOP:
                raise
            raise UserError(_A_LINK.format(path=path)) from None
        self._file = os.fdopen(fd, "a", newline="", encoding="utf-8")
        self._w = csv.DictWriter(self._file, results.header, lineterminator="\n")
        if new:
            self._w.writeheader()

    def add(self, row: dict[str, str]) -> None:
        self._w.writerow(row)
        self._file.flush()
        self.results.rows[row["run_id"]] = row

    def close(self) -> None:
        self._file.close()


def row_text(sweep_row: Row, values: dict[str, str], seed: int, repeat: int,
             header: list[str]) -> dict[str, str]:
    """A run's row as the table's strings."""
    full = {**sweep_row, **values, "seed": seed, "repeat": repeat}
    return {k: _cell(full.get(k)) for k in header}


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(round(v, 6))
    return str(v)


def read_table(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """Header and rows; a last line cut short by a kill is dropped, and anything else that is
    not the table a sweep writes is an error naming the line."""
    header, rows, _ = read_table_lines(path)
    return header, rows


def read_table_lines(path: Path) -> tuple[list[str], list[dict[str, str]], list[int]]:
    """:func:`read_table`, and the line of the file each row starts on (for messages)."""
    try:
        text = path.read_text(encoding="utf-8-sig")  # (a table saved by a spreadsheet: a BOM)
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a sweep's results table (binary data)") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    with io.StringIO(text, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, [])
        missing = [c for c in ("run_id", "status", "error") if c not in header]
        if header and missing:
            raise UserError(f"{path}: line 1: expected a header with the columns run_id, "
                            f"status and error, found no {missing[0]}")
        rows: list[dict[str, str]] = []
        lines: list[int] = []
        seen: set[str] = set()
        start = reader.line_num + 1
        for fields in reader:
            if len(fields) != len(header):
                raise UserError(f"{path}: line {reader.line_num}: expected {len(header)} "
                                f"fields, found {len(fields)}")
            row = dict(zip(header, fields, strict=True))
            if row["run_id"] in seen:
                raise UserError(f"{path}: line {reader.line_num}: run {row['run_id']} is in "
                                "the table twice")
            seen.add(row["run_id"])
            rows.append(row)
            lines.append(start)
            start = reader.line_num + 1
    return header, rows, lines


MAX_VALUE = 1e15  # the largest figure a table may hold (no run's comes near it)
TEXT_FIGURES = ("end_reason",)  # the summary figures that are words, not numbers


def check_rows(path: Path, rows: Sequence[dict[str, str]], lines: Sequence[int],
               planned: dict[str, dict[str, Any]], axes: Sequence[str],
               numeric: Sequence[str], where: str = f"its value in {MANIFEST}") -> None:
    """Each row as a sweep writes it (the table edited by hand is refused, naming the line):
    its status ok or error, its axes its run's planned values (``where`` says whose plan),
    its numbers numbers."""
    for r, line in zip(rows, lines, strict=True):
        if r["status"] not in ("ok", "error"):
            raise UserError(f"{path}: line {line}: column status: expected ok or error, "
                            f"found {r['status'][:80]!r}")
        values = planned[r["run_id"]]  # (a row of no planned run is refused before)
        off = next((a for a in axes if r.get(a) != str(values.get(a))), None)
        if off is not None:
            raise UserError(f"{path}: line {line}: column {off}: expected "
                            f"{str(values.get(off))[:80]!r} (run {r['run_id']}: {where}), "
                            f"found {str(r.get(off))[:80]!r}")
        bad = next((m for m in numeric if r["status"] == "ok" and _not_number(r.get(m, ""))),
                   None)
        if bad is not None:
            raise UserError(f"{path}: line {line}: column {bad}: expected a finite number of "
                            f"at most {MAX_VALUE:g} in size, found {r[bad][:80]!r}")


def _not_number(text: str) -> bool:
    """Neither a number within :data:`MAX_VALUE`, a boolean nor empty (a run writes no
    ``nan``, ``inf`` or anything near a float's limit, where means and bands overflow)."""
    if text in ("true", "false", ""):
        return False
    try:
        return not abs(float(text)) <= MAX_VALUE
    except ValueError:
        return True


def _values(row: dict[str, str], axes: Sequence[str]) -> str:
    return ", ".join(f"{a}={row.get(a, '')}" for a in axes) + f", seed {row.get('seed', '')}"


def read_manifest(folder: Path) -> dict[str, Any]:
    path = folder / MANIFEST
    if not path.is_file():
        raise UserError(f"{folder}: no {MANIFEST} here (not a sweep's results folder)")
    try:
        data: dict[str, Any] = json.loads(path.read_text("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: not a readable manifest ({exc})") from None
    runs = data.get("runs") if isinstance(data, dict) else None
    if not (isinstance(data, dict) and isinstance(data.get("axes"), list)
            and isinstance(data.get("metrics"), list) and isinstance(runs, list)
            and all(isinstance(r, dict) and isinstance(r.get("run_id"), str)
                    and isinstance(r.get("values"), dict) for r in runs)):
        raise UserError(f"{path}: expected a sweep's manifest (an object with axes, metrics "
                        f"and runs, each run with run_id and values), found "
                        f"{type(data).__name__ if not isinstance(data, dict) else 'another'}"
                        f"{' object' if isinstance(data, dict) else ''}")
    return data


__all__ = ["MANIFEST", "MAX_VALUE", "TABLE", "TEXT_FIGURES", "WALL_COLUMNS", "Results",
           "check_rows", "columns", "read_manifest", "read_table", "read_table_lines",
           "row_text"]
