"""A sweep's report from its stored table: per grid cell mean, standard deviation and 95 %
confidence interval (Student's t), PNG plots with CI bands, a markdown report that embeds
them, and the same tables and a plot for the terminal.

The plots put one grid axis along x (by default the noise), draw one line per value of
another (by default the planner), and one panel per combination of the rest; along an x of
categories (planners) the means are points with error bars, not joined.
"""

from __future__ import annotations

import functools
import io
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from ..errors import UserError
from ..outputs import check_outputs, save_atomic, write_atomic
from .results import (
    MANIFEST,
    TABLE,
    TEXT_FIGURES,
    WALL_COLUMNS,
    check_rows,
    read_manifest,
    read_table_lines,
)

PLOTTED = ("makespan_s", "sum_of_costs_s", "deadline_misses")
LABELS = {"makespan_s": "makespan (s)", "sum_of_costs_s": "sum of costs (s)",
          "deadline_misses": "deadline misses", "conflicts": "conflicts",
          "arrived": "robots arrived", "deadlocks": "deadlocks", "gridlock": "gridlocked runs",
          "dispatch_ms.p50": "dispatch p50 (ms)", "dispatch_ms.p95": "dispatch p95 (ms)"}


@dataclass(frozen=True)
class Stat:
    n: int
    mean: float
    std: float
    ci95: float  # half-width; nan below two runs

    def text(self, digits: int) -> str:
        if math.isnan(self.mean):
            return "–"
        ci = "" if math.isnan(self.ci95) else f" ± {self.ci95:.{digits}f}"
        return f"{self.mean:.{digits}f}{ci}"


@dataclass(frozen=True)
class Cell:
    values: tuple[str, ...]  # one per axis
    runs: int
    failed: int
    stats: dict[str, Stat]


@dataclass
class Report:
    folder: Path
    name: str
    axes: tuple[str, ...]
    x: str | None
    lines: str | None
    metrics: tuple[str, ...]
    cells: list[Cell]
    planned: int
    errors: dict[str, int]
    pngs: list[Path] = field(default_factory=list)

    @property
    def markdown_path(self) -> Path:
        return self.folder / "report.md"

    def table_rows(self, metrics: Sequence[str] | None = None
                   ) -> tuple[list[str], list[list[str]]]:
        shown = self.metrics if metrics is None else [m for m in metrics if m in self.metrics]
        head = [*self.axes, "runs", "failed", *(LABELS.get(m, m) for m in shown)]
        rows = [[*c.values, str(c.runs), str(c.failed),
                 *(c.stats[m].text(_digits(m)) for m in shown)] for c in self.cells]
        return head, rows

    def terminal(self) -> list[Any]:
        from rich.table import Table
        from rich.text import Text

        head, rows = self.table_rows((*PLOTTED, "conflicts"))  # the rest: report.md
        table = Table(title=f"{self.name}: mean ± 95 % CI per grid cell "
                            f"({self.done} of {self.planned} runs)")
        for h in head:
            table.add_column(h, justify="left" if h in self.axes else "right")
        for r in rows:
            table.add_row(*r)
        out: list[Any] = [table]
        metric = next((m for m in PLOTTED if m in self.metrics), None)
        if metric is not None and self.x is not None:
            out.append(Text.from_ansi(self._text_plot(metric)))
        if self.errors:
            out.append(Text("failed runs: " + "; ".join(
                f"{n} × {e}" for e, n in self.errors.items()), style="yellow"))
        return out

    @property
    def done(self) -> int:
        return sum(c.runs for c in self.cells)

    def _text_plot(self, metric: str) -> str:
        import plotext as plt

        plt.clear_figure()
        plt.plotsize(min(100, max(72, 20 + 12 * len(self._xs()))), 18)
        plt.theme("clear")
        draw = plt.plot if self.x_is_numeric() else plt.scatter  # categories: no lines
        for label, xs, means, _ in self._series(metric, self._facets()[0]):
            draw(xs, means, label=label, marker="braille")
        ticks = self._xs()
        plt.xticks(list(range(len(ticks))), ticks)
        plt.title(f"{LABELS.get(metric, metric)} against {self.x}")
        return str(plt.build())

    # -- the plots' data --------------------------------------------------------------------

    def _xs(self) -> list[str]:
        i = self.axes.index(self.x) if self.x is not None else None
        return [] if i is None else list(dict.fromkeys(c.values[i] for c in self.cells))

    def _facets(self) -> list[tuple[tuple[int, str], ...]]:
        rest = [i for i, a in enumerate(self.axes) if a not in (self.x, self.lines)]
        combos = dict.fromkeys(tuple((i, c.values[i]) for i in rest) for c in self.cells)
        return list(combos) or [()]

    def _series(self, metric: str, facet: tuple[tuple[int, str], ...]
                ) -> list[tuple[str, list[int], list[float], list[float]]]:
        """(line label, x positions, means, CI half-widths) per line in a panel."""
        assert self.x is not None
        xi = self.axes.index(self.x)
        li = self.axes.index(self.lines) if self.lines is not None else None
        xpos = {v: k for k, v in enumerate(self._xs())}
        out = []
        labels = list(dict.fromkeys(c.values[li] for c in self.cells)) if li is not None else [""]
        for label in labels:
            pts = sorted((xpos[c.values[xi]], c.stats[metric]) for c in self.cells
                         if (li is None or c.values[li] == label)
                         and all(c.values[i] == v for i, v in facet)
                         and not math.isnan(c.stats[metric].mean))
            if pts:  # a line with no finished run (every one failed) is left out
                out.append((label, [p for p, _ in pts], [s.mean for _, s in pts],
                            [0.0 if math.isnan(s.ci95) else s.ci95 for _, s in pts]))
        return out

    def x_is_numeric(self) -> bool:
        """Whether the x axis's values are numbers (the noise), not categories (planners)."""
        return all(v not in ("", "true", "false") and not _is_text(v) for v in self._xs())

    def draw(self, ax: Any, metric: str, facet: tuple[tuple[int, str], ...] = ()) -> None:
        """One panel: each line's means with their 95 % CI, along a numeric x as lines and
        bands; along categories as points with error bars side by side (nothing lies
        between two planners to draw a line through)."""
        series = self._series(metric, facet)
        numeric = self.x_is_numeric()
        width = 0.6 / max(len(series), 1)
        for k, (label, xs, means, cis) in enumerate(series):
            m, c = np.asarray(means), np.asarray(cis)
            if numeric:
                ax.plot(xs, m, marker="o", label=label or None)
                ax.fill_between(xs, m - c, m + c, alpha=0.2)
            else:
                at = np.asarray(xs) + (k - (len(series) - 1) / 2) * width
                ax.errorbar(at, m, yerr=c, fmt="o", capsize=3, label=label or None)
        ticks = self._xs()
        ax.set_xticks(range(len(ticks)), ticks)
        ax.set_xlabel(self.x)
        ax.set_ylabel(LABELS.get(metric, metric))
        where = ", ".join(f"{self.axes[i]}={v}" for i, v in facet)
        ax.set_title(f"{self.name}: {LABELS.get(metric, metric)}"
                     + (f" ({where})" if where else "") + ", mean and 95 % CI")
        ax.grid(alpha=0.3)
        if self.lines is not None:
            ax.legend(title=self.lines)

    def write_pngs(self) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if self.x is None:
            return
        facets = self._facets()
        for metric in (m for m in PLOTTED if m in self.metrics):
            fig, axs = plt.subplots(len(facets), 1, figsize=(7.5, 4.2 * len(facets)),
                                    squeeze=False)
            for ax, facet in zip(axs[:, 0], facets, strict=True):
                self.draw(ax, metric, facet)
            fig.tight_layout()
            path = self.folder / f"{metric}.png"
            save_atomic(path, functools.partial(fig.savefig, dpi=110, format="png"), "--out")
            plt.close(fig)
            self.pngs.append(path)

    def write_markdown(self) -> None:
        head, rows = self.table_rows()
        lines = [f"# Sweep `{self.name}`", "",
                 f"{self.done} of {self.planned} runs in `{TABLE}`"
                 + (f" ({sum(self.errors.values())} failed)" if self.errors else "")
                 + ". Each figure: mean ± 95 % confidence interval (Student's t) over the "
                   "runs of the grid cell. Made by `cameta-des report` from the stored "
                   "table.", "",
                 "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        lines.append("")
        for p in self.pngs:
            lines += [f"![{p.stem}]({p.name})", ""]
        if self.errors:
            lines += ["## Failed runs", ""]
            lines += [f"- {n} × {e}" for e, n in self.errors.items()]
            lines.append("")
        write_atomic(self.markdown_path, "\n".join(lines), "--out")

    def write_cells_csv(self) -> None:
        import csv

        text = io.StringIO()
        w = csv.writer(text, lineterminator="\n")
        w.writerow([*self.axes, "runs", "failed",
                    *(f"{m}_{s}" for m in self.metrics for s in ("mean", "std", "ci95"))])
        for c in self.cells:
            w.writerow([*c.values, c.runs, c.failed,
                        *(_num(getattr(c.stats[m], s)) for m in self.metrics
                          for s in ("mean", "std", "ci95"))])
        write_atomic(self.folder / "cells.csv", text.getvalue(), "--out")


def build_report(folder: Path, x: str | None = None, lines: str | None = None, *,
                 plots: bool = True) -> Report:
    """Read ``folder`` (a sweep's results), compute the cells, write ``report.md``,
    ``cells.csv`` and (``plots``) the PNGs there."""
    manifest = read_manifest(folder)
    if not (folder / TABLE).is_file():
        raise UserError(f"{folder}: no {TABLE} here yet (the sweep has not run)")
    header, rows, line_of = read_table_lines(folder / TABLE)
    axes = tuple(manifest["axes"])
    planned = {r["run_id"]: r for r in manifest["runs"]}
    unknown = [r["run_id"] for r in rows if r["run_id"] not in planned]
    if unknown:
        raise UserError(f"{folder / TABLE}: run {unknown[0]}: not a run of this sweep "
                        f"({MANIFEST} plans {len(planned)} runs)")
    metrics = tuple(m for m in manifest["metrics"]
                    if m not in WALL_COLUMNS or m.startswith("dispatch_ms"))
    gone = [c for c in (*axes, *metrics) if c not in header]
    if gone:
        raise UserError(f"{folder / TABLE}: line 1: expected a column {gone[0]} (the "
                        f"{'axis' if gone[0] in axes else 'metric'} {MANIFEST} names), found none")
    numeric = tuple(m for m in metrics if m not in TEXT_FIGURES)
    check_rows(folder / TABLE, rows, line_of, {k: r["values"] for k, r in planned.items()},
               axes, numeric)
    x = _pick(x, axes, ("noise.forced_wait_prob",), "--x", 0)
    lines = _pick(lines, tuple(a for a in axes if a != x), ("planner", "planner.kind"),
                  "--lines", 0) if len(axes) > 1 or lines else None
    order = {a: list(dict.fromkeys(r["values"][a] for r in manifest["runs"])) for a in axes}
    groups: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for key in _product(order, axes):
        groups[key] = []
    for r in rows:
        groups.setdefault(tuple(r[a] for a in axes), []).append(r)
    cells = []
    errors: dict[str, int] = {}
    for key, rs in groups.items():
        ok = [r for r in rs if r["status"] == "ok"]
        for r in rs:
            if r["status"] != "ok":
                errors[r["error"]] = errors.get(r["error"], 0) + 1
        if not rs:
            continue
        cells.append(Cell(key, len(rs), len(rs) - len(ok),
                          {m: _stat([_float(r[m]) for r in ok]) for m in numeric}))
    rep = Report(folder, manifest.get("name", folder.name), axes, x, lines, numeric, cells,
                 len(planned), errors)
    written = {"report.md": rep.markdown_path, "cells.csv": folder / "cells.csv",
               **({f"{m}.png": folder / f"{m}.png" for m in PLOTTED if m in numeric}
                  if plots else {})}
    check_outputs({f"the report's {name}": path for name, path in written.items()},
                  [folder / TABLE, folder / MANIFEST])
    if plots:
        rep.write_pngs()
    rep.write_cells_csv()
    rep.write_markdown()
    return rep


def _product(order: dict[str, list[str]], axes: Sequence[str]) -> list[tuple[str, ...]]:
    return [tuple(c) for c in itertools.product(*(order[a] for a in axes))]


def _pick(given: str | None, axes: Sequence[str], preferred: Sequence[str], option: str,
          fallback: int) -> str | None:
    if given is not None:
        if given not in axes:
            raise UserError(f"{option}: expected one of the grid axes "
                            f"{', '.join(axes) or '(none)'}, got {given!r}")
        return given
    for p in preferred:
        if p in axes:
            return p
    return axes[fallback] if len(axes) > fallback else None


def _stat(values: Sequence[float | None]) -> Stat:
    a = np.asarray([v for v in values if v is not None], dtype=float)
    n = len(a)
    if n == 0:
        return Stat(0, math.nan, math.nan, math.nan)
    mean = float(a.mean())
    if n < 2:
        return Stat(1, mean, math.nan, math.nan)
    std = float(a.std(ddof=1))
    return Stat(n, mean, std, float(stats.t.ppf(0.975, n - 1)) * std / math.sqrt(n))


def _float(text: str) -> float | None:
    if text in ("true", "false"):
        return float(text == "true")
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return math.nan


def _is_text(text: str) -> bool:
    v = _float(text)
    return v is not None and math.isnan(v)


def _num(v: float) -> str:
    return "" if math.isnan(v) else repr(round(v, 6))


def _digits(metric: str) -> int:
    return 2 if metric in ("deadline_misses", "gridlock", "deadlocks") or "ms" in metric else 1


__all__ = ["MANIFEST", "Cell", "Report", "Stat", "build_report"]
