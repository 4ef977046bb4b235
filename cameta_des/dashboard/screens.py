"""The dashboard's modal screens: the help, a question (go to a time, filter the events),
quitting a live run, and the results when a run ends."""

from __future__ import annotations

from typing import Any, ClassVar

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Static

from ..types import STATE_NAMES
from .mapview import GLYPHS, PALETTE

SUMMARY_KEYS = (
    "scenario", "seed", "planner", "end_reason", "robots_total", "arrived", "tasks_created",
    "tasks_done", "makespan_s", "sum_of_costs_s", "deadline_misses", "on_time_rate",
    "throughput_per_h", "conflicts", "deadlocks", "gridlock", "transitions", "events", "wall_s",
)


class HelpScreen(ModalScreen[None]):
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape,q,question_mark", "close", "Close")]
    DEFAULT_CSS = """
    HelpScreen { align: center middle; }
    #help { width: 72; height: auto; border: round $accent; background: $panel; padding: 1 2; }
    """

    def __init__(self, seekable: bool) -> None:
        super().__init__()
        self.seekable = seekable

    def compose(self) -> ComposeResult:
        rows = [
            ("space", "pause / resume"), ("+ / -", "speed ×0.25 … ×256, max"),
            (".", "one step (1 s) while paused"), ("h", "tile-occupancy heat overlay"),
            ("o", "show every robot's goal"), ("[ / ]", "select the previous / next robot"),
            ("r", "select a robot by id (or click it)"),
            ("f", "follow the selected robot (from fit: zoomed in a step)"),
            ("z", "zoom: fit, 1:1, ×2, ×4"), ("w a s d", "pan"),
            ("/", "filter the event log (kind and/or robot id)"), ("q", "quit"),
        ]
        if self.seekable:
            rows += [("← / →", "seek 1 s (shift: 10 s)"), ("home / end", "start / end"),
                     ("g", "go to a time"),
                     ("n / N", "next / previous deadlock, reroute, late arrival, gridlock "
                               "(those / lets through)")]
        else:
            rows += [("x", "close the dashboard; the run goes on to the end, headless"),
                     ("ctrl+c", "stop the run now (the log and summary are kept)")]
        table = Table.grid(padding=(0, 2))
        for k, v in rows:
            table.add_row(Text(k, style="bold"), v)
        legend = Text("robots: ")
        for state, glyph in GLYPHS.items():
            legend.append(f"{glyph} {STATE_NAMES[state]}  ",
                          style=PALETTE[11 + state])
        yield Vertical(Static(Text("cameta-des dashboard — keys", style="bold")),
                       Static(table), Static(legend), id="help")

    def action_close(self) -> None:
        self.dismiss(None)


class AskScreen(ModalScreen[str | None]):
    """A one-line question (a time to go to, a robot, an event filter)."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "Cancel")]
    DEFAULT_CSS = """
    AskScreen { align: center middle; }
    #ask { width: 60; height: auto; border: round $accent; background: $panel; padding: 0 1; }
    """

    def __init__(self, prompt: str, value: str = "") -> None:
        super().__init__()
        self.prompt, self.value = prompt, value

    def compose(self) -> ComposeResult:
        yield Vertical(Static(self.prompt), Input(value=self.value, id="answer"), id="ask")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(event.value)

    def action_cancel(self) -> None:
        self.dismiss(None)


class QuitScreen(ModalScreen[str | None]):
    """Quitting while a live run is still going."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("s", "choose('stop')", "Stop the run"),
        Binding("c", "choose('headless')", "Go on headless"),
        Binding("escape", "choose('')", "Back"),
    ]
    DEFAULT_CSS = """
    QuitScreen { align: center middle; }
    #quit { width: 64; height: auto; border: round $warning; background: $panel; padding: 1 2; }
    """

    def compose(self) -> ComposeResult:
        yield Static("The run is not over.\n\n[b]s[/b]  stop it now (the log and summary are "
                     "kept)\n[b]c[/b]  close the dashboard and let it run to the end\n"
                     "[b]esc[/b] back to the dashboard", id="quit")

    def action_choose(self, what: str) -> None:
        self.dismiss(what or None)


class ResultsScreen(ModalScreen[None]):
    BINDINGS: ClassVar[list[BindingType]] = [Binding("q", "app.quit_now", "Quit"),
                                             Binding("escape", "close", "Back")]
    DEFAULT_CSS = """
    ResultsScreen { align: center middle; }
    #results { width: 70; height: auto; max-height: 90%; border: round $success;
               background: $panel; padding: 1 2; }
    """

    def __init__(self, summary: dict[str, Any] | None, log: str | None,
                 error: str | None) -> None:
        super().__init__()
        self.summary, self.log_path, self.error = summary, log, error

    def compose(self) -> ComposeResult:
        table = Table(show_header=False, box=None)
        table.add_column(style="bold")
        table.add_column(justify="right")
        for k in SUMMARY_KEYS:
            if self.summary is not None and k in self.summary:
                v = self.summary[k]
                table.add_row(k, f"{v:,.3f}" if isinstance(v, float) else str(v))
        parts: list[Any] = [Static(Text("Run finished — summary", style="bold"))]
        if self.error:
            parts.append(Static(Text(f"error: {self.error}", style="bold red")))
        if self.summary is None:
            parts.append(Static("no summary (the run did not finish, or the log was cut short)"))
        else:
            parts.append(Static(table))
        if self.summary is not None and self.summary.get("gridlock_report"):
            parts.append(Static(Text(self.summary["gridlock_report"], style="red")))
        parts.append(Static(f"log: {self.log_path}" if self.log_path else "log: none"))
        parts.append(Static(Text("q quit · esc back to the dashboard", style="dim")))
        yield Vertical(*parts, id="results")

    def action_close(self) -> None:
        self.dismiss(None)


__all__ = ["SUMMARY_KEYS", "AskScreen", "HelpScreen", "QuitScreen", "ResultsScreen"]
