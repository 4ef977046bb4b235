"""The Textual dashboard: one app for a live run and for a replay (it is given a source and
never asks which kind). A timer advances a playback clock at the chosen speed, takes the
source's records up to it, folds them into a :class:`DashState` and redraws.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from typing import ClassVar

from rich.text import Text
from textual import events
from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widgets import Footer, RichLog, Sparkline, Static

from .mapview import ZOOMS, MapPainter, MapView, Minimap, View
from .panels import dispatch_text, fleet_lines, matches, robot_text
from .screens import AskScreen, HelpScreen, QuitScreen, ResultsScreen
from .source import Source
from .state import DashState

SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0, math.inf)
FPS = 20
MIN_SIZE = (80, 24)



def speed_label(speed: float) -> str:
    return "max" if math.isinf(speed) else f"×{speed:g}"


def zoom_label(zoom: str | float) -> str:
    """As the help names the levels: fit, 1:1 (a cell a pixel), ×2, ×4."""
    if zoom == "fit":
        return "fit"
    return "1:1" if zoom == 1.0 else f"×{zoom:g}"


class Dashboard(App[str]):
    """Watch a run or a replay. Returns how it ended: "done", "quit", "stopped",
    "headless"."""

    TITLE = "cameta-des"
    CSS = """
    Screen { layout: vertical; }
    #top { height: 1; background: $boost; }
    #timeline { height: 1; }
    #main { height: 1fr; }
    #side { width: 50; }
    #side Static { margin: 0 0 0 1; }
    .panel-title { color: $accent; text-style: bold; }
    #events { height: 7; border-top: solid $primary-darken-2; }
    Sparkline { height: 1; margin: 0 1; }
    #minimap { height: 9; }
    #small { display: none; height: 100%; content-align: center middle; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("space", "pause", "Pause/run"),
        Binding("plus,equals_sign", "faster", "Faster"),
        Binding("minus", "slower", "Slower"),
        Binding("full_stop", "step", "Step"),
        Binding("h", "heat", "Heat"),
        Binding("o", "goals", "Goals", show=False),
        Binding("f", "follow", "Follow"),
        Binding("z", "zoom", "Zoom"),
        Binding("slash", "filter", "Filter"),
        Binding("r", "pick", "Robot", show=False),
        Binding("left_square_bracket", "select(-1)", "Prev robot", show=False),
        Binding("right_square_bracket", "select(1)", "Next robot", show=False),
        Binding("w", "pan(0,-1)", "Pan", show=False),
        Binding("a", "pan(-1,0)", show=False),
        Binding("s", "pan(0,1)", show=False),
        Binding("d", "pan(1,0)", show=False),
        Binding("left", "seek(-1)", "-1 s", show=False),
        Binding("right", "seek(1)", "+1 s", show=False),
        Binding("shift+left", "seek(-10)", show=False),
        Binding("shift+right", "seek(10)", show=False),
        Binding("home", "seek_to('start')", show=False),
        Binding("end", "seek_to('end')", show=False),
        Binding("g", "goto", "Go to", show=False),
        Binding("n", "mark(1)", "Next mark", show=False),
        Binding("N", "mark(-1)", "Prev mark", show=False),
        Binding("x", "headless", "Headless", show=False),
        Binding("question_mark", "help", "Help"),
        Binding("q", "quit_dashboard", "Quit"),
        # The terminal is raw while the app runs: Ctrl-C is a key, not SIGINT.
        Binding("ctrl+c", "interrupt", show=False, priority=True),
    ]

    def __init__(self, source: Source, speed: float = 1.0, paused: bool = False,
                 wall_clock: bool = True, start_s: float = 0.0,
                 on_interrupt: Callable[[], None] | None = None) -> None:
        super().__init__()
        self.source = source
        self.on_interrupt = on_interrupt
        self.start_s = start_s
        scene = source.scene
        self.painter = MapPainter(scene)
        self.view = View()
        self.state = DashState(scene.robots, scene.tiles.n_nodes, scene.lifelong)
        self.clock = 0.0
        self.speed = speed
        self.paused = paused
        self.filter_text = ""
        self.results_shown = False
        self.outcome = "quit"
        self.wall_clock = wall_clock  # tests drive the clock with .tick(dt) instead
        self._last = time.monotonic()
        self._events_seen = 0

    # -- layout ------------------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Static(id="top")
        yield Static(id="timeline")
        with Horizontal(id="main"):
            yield MapView(self.painter, self.view, id="map")
            with Vertical(id="side"):
                yield Static(classes="panel-title", id="t-fleet")
                yield Static(id="fleet")
                yield Static(id="t-plot", classes="panel-title")
                yield Sparkline([0], id="spark-arrived", max_color="#3ddc5a")
                yield Sparkline([0], id="spark-waiting", max_color="#ff9f1a")
                yield Static("robot", classes="panel-title", id="t-robot")
                yield Static(id="robot")
                yield Static("latest dispatches", classes="panel-title")
                yield Static(id="dispatch")
                yield Minimap(self.painter, id="minimap")
        events_log = RichLog(id="events", max_lines=500, wrap=False, markup=False)
        events_log.can_focus = False  # the keys belong to the dashboard
        yield events_log
        yield Static(id="small")
        yield Footer()

    def on_mount(self) -> None:
        self.set_interval(1 / FPS, self._on_timer)
        if self.start_s > 0:
            self.seek(self.start_s)
        self._check_size()
        self._redraw()

    def on_resize(self, event: events.Resize) -> None:
        self._check_size()

    def _check_size(self) -> None:
        w, h = self.size.width, self.size.height
        small = w < MIN_SIZE[0] or h < MIN_SIZE[1]
        box = self.query_one("#small", Static)
        box.display = small
        for wid in ("#top", "#main", "#events"):
            self.query_one(wid).display = not small
        if small:
            box.update(f"The terminal is too small for the dashboard: it needs at least "
                       f"{MIN_SIZE[0]} × {MIN_SIZE[1]}, this one is {w} × {h}.\n"
                       "Make it larger, or press q to quit.")

    # -- the clock ---------------------------------------------------------------------------------
    def _on_timer(self) -> None:
        now = time.monotonic()
        dt, self._last = now - self._last, now
        if self.wall_clock:
            self.tick(dt)

    @property
    def _end_time(self) -> float:
        return self.source.end_time()

    def tick(self, dt: float) -> None:
        """Advance the playback clock by ``dt`` wall seconds at the current speed."""
        src = self.source
        if not self.paused and not self.results_shown:
            target = src.available() if math.isinf(self.speed) else self.clock + dt * self.speed
            self._play_to(min(target, src.available(), self._end_time))
        src.playhead(self.clock)
        if not self.results_shown and self._at_end():
            self.results_shown = True
            self.outcome = "done"
            self.push_screen(ResultsScreen(src.summary(), self._log_path(), src.error()))
        self._redraw()

    def _play_to(self, t: float) -> None:
        self.state.apply(self.source.take(t))
        if math.isinf(t):  # everything that is left: the clock goes to the last record
            self.clock = max(self.clock, self.state.t)
        else:
            self.clock = max(self.clock, t)
        self.state.advance(self.clock)

    def _at_end(self) -> bool:
        src = self.source
        if not src.finished():
            return False
        return (self.clock >= src.end_time() and self.state.ended is not None) \
            or src.error() is not None

    def _log_path(self) -> str | None:
        p = self.source.scene.log_path
        return str(p) if p is not None else None

    # -- drawing -----------------------------------------------------------------------------------
    def _redraw(self) -> None:
        if self.query_one("#small").display:
            return
        st = self.state
        mapw = self.query_one(MapView)
        mapw.redraw(st)
        scene = self.source.scene
        status = ("finished", "bold") if self.results_shown else (
            ("PAUSED", "bold yellow") if self.paused else ("playing", "green"))
        err = self.source.error()
        zoom = zoom_label(self.view.zoom)
        top = Text.assemble(
            ("cameta-des ", "bold"), (scene.label, "cyan"),
            f"   t = {self.clock:.1f} s   {speed_label(self.speed)}   ", status,
            f"   zoom {zoom}", ("   heat" if self.view.heat else ""),
            (f"   following #{self.view.follow}" if self.view.follow is not None else ""),
            (f"   error: {err}" if err else "", "bold red"))
        self.query_one("#top", Static).update(top)
        end = self._end_time if math.isfinite(self._end_time) else self.clock
        self.query_one("#timeline", Static).update(self.source.marks.timeline(
            self.clock, end, self.size.width, lambda e: matches(self.filter_text, e)))
        self.query_one("#t-fleet", Static).update(
            f"fleet: {st.robots - len(st.fleet.gone)} robots · {st.records:,} records")
        lines = fleet_lines(st, scene.lifelong)
        self.query_one("#fleet", Static).update("\n".join(lines))
        done = "tasks done" if scene.lifelong else "arrived"
        self.query_one("#t-plot", Static).update(
            f"{done} (green) and waiting (orange) over time")
        hist = st.history[-120:] or [(0.0, 0, 0)]
        self.query_one("#spark-arrived", Sparkline).data = [h[1] for h in hist]
        self.query_one("#spark-waiting", Sparkline).data = [h[2] for h in hist]
        self.query_one("#robot", Static).update(robot_text(st, self.view.selected))
        self.query_one("#dispatch", Static).update(dispatch_text(st))
        mini = self.query_one(Minimap)
        z = self.painter.scale(self.view, mapw.size.width, mapw.size.height)
        larger = (self.painter.width * z > mapw.size.width
                  or self.painter.height * z > 2 * mapw.size.height)
        mini.display = larger
        if larger:
            mini.draw(st, self.view, mapw.size.width, mapw.size.height)
        self._update_events()

    def _update_events(self, rebuild: bool = False) -> None:
        log = self.query_one("#events", RichLog)
        st = self.state
        new = st.events_total - self._events_seen
        if rebuild or new < 0:
            log.clear()
            new = len(st.events)
        fresh = list(itertools.islice(st.events, max(0, len(st.events) - new), None))
        for e in fresh:
            if matches(self.filter_text, e):
                who = ",".join(map(str, e.robots[:4])) + ("…" if len(e.robots) > 4 else "")
                log.write(Text.assemble((f"{e.t:9.1f} ", "dim"), (f"{e.kind:<12}", "cyan"),
                                        (f"{who:<16} ", "bold"), e.text))
        self._events_seen = st.events_total

    # -- actions -----------------------------------------------------------------------------
    def action_pause(self) -> None:
        self.paused = not self.paused
        self._redraw()

    def action_faster(self) -> None:
        i = SPEEDS.index(self.speed) if self.speed in SPEEDS else 2
        self.speed = SPEEDS[min(i + 1, len(SPEEDS) - 1)]
        self._redraw()

    def action_slower(self) -> None:
        i = SPEEDS.index(self.speed) if self.speed in SPEEDS else 2
        self.speed = SPEEDS[max(i - 1, 0)]
        self._redraw()

    def action_step(self) -> None:
        if self.paused:
            self._play_to(min(self.clock + 1.0, self.source.available(), self._end_time))
            self._redraw()

    def action_heat(self) -> None:
        self.view.heat = not self.view.heat
        self._redraw()

    def action_goals(self) -> None:
        self.view.goals = not self.view.goals
        self._redraw()

    def action_zoom(self) -> None:
        i = ZOOMS.index(self.view.zoom) if self.view.zoom in ZOOMS else 0
        self.view.zoom = ZOOMS[(i + 1) % len(ZOOMS)]
        self._redraw()

    def action_pan(self, dx: int, dy: int) -> None:
        m = self.query_one(MapView)
        z = self.painter.scale(self.view, m.size.width, m.size.height)
        self.view.follow = None
        self.view.x0 += dx * m.size.width / z / 4
        self.view.y0 += dy * 2 * m.size.height / z / 4
        self._redraw()

    def action_follow(self) -> None:
        v = self.view
        if v.follow is not None:
            v.follow = None
        elif v.selected is not None:
            v.follow = v.selected
            if v.zoom == "fit":  # in far enough that the view can move with the robot
                m = self.query_one(MapView)
                fit = self.painter.scale(v, m.size.width, m.size.height)
                v.zoom = next((z for z in ZOOMS[1:] if isinstance(z, float) and z > fit),
                              "fit")
        else:
            self.notify("select a robot first ([ ] r or click)")
        self._redraw()

    def action_select(self, step: int) -> None:
        n = self.state.robots  # (the run's robots so far: some may have joined)
        if n == 0:
            return
        r = self.view.selected
        self.view.selected = (0 if step > 0 else n - 1) if r is None else (r + step) % n
        if self.view.follow is not None:
            self.view.follow = self.view.selected
        self._redraw()

    def on_map_view_clicked(self, message: MapView.Clicked) -> None:
        self.select_near(message.cell)

    def select_near(self, cell: tuple[int, int]) -> None:
        best, dist = None, 3.0
        for r, c in enumerate(self.state.fleet.cell):
            if c is not None:
                d = abs(c[0] - cell[0]) + abs(c[1] - cell[1])
                if d < dist:
                    best, dist = r, d
        if best is not None:
            self.view.selected = best
            self._redraw()

    def action_pick(self) -> None:
        def chosen(value: str | None) -> None:
            if value and value.strip().isdigit() and int(value) < self.state.robots:
                self.view.selected = int(value)
            elif value:
                self.notify(f"no robot {value!r} (0 … {self.state.robots - 1})",
                            severity="warning")
            self._redraw()
        self.push_screen(AskScreen("robot id:"), chosen)

    def action_filter(self) -> None:
        def chosen(value: str | None) -> None:
            if value is not None:
                self.filter_text = value
                self._update_events(rebuild=True)
        self.push_screen(AskScreen("filter events: a kind (conflict, deadlock, arrive, …) "
                                   "and/or a robot id; empty: all", self.filter_text), chosen)

    def action_seek(self, delta: float) -> None:
        self.seek(self.clock + delta)

    def action_seek_to(self, where: str) -> None:
        self.seek(0.0 if where == "start" else self._end_time)

    def seek(self, t: float) -> None:
        if not self.source.seekable:
            return
        t = min(max(t, 0.0), self._end_time)
        self.state = self.source.seek(t)
        self.clock = t
        if t < self._end_time:
            self.results_shown = False
        self._update_events(rebuild=True)
        self._redraw()

    def action_mark(self, step: int) -> None:
        """Go to the next (``step`` 1) or previous (-1) bookmark the event filter lets
        through, its robot selected."""
        if not self.source.seekable:
            self.notify("a live run cannot seek: replay its log to jump between marks")
            return
        mark = self.source.marks.after(self.clock, step,
                                       lambda e: matches(self.filter_text, e))
        if mark is None:
            self.notify(f"no {'later' if step > 0 else 'earlier'} mark"
                        + (f" matching {self.filter_text!r}" if self.filter_text.strip() else ""))
            return
        self.paused = True
        if mark.robots:
            self.view.selected = mark.robots[0]
        self.seek(mark.t)
        self.notify(f"t = {mark.t:.1f} s: {mark.text}"
                    + (f", robot {mark.robots[0]}" if mark.robots else ""))

    def action_goto(self) -> None:
        if not self.source.seekable:
            return

        def chosen(value: str | None) -> None:
            if value is None:
                return
            try:
                self.seek(float(value))
            except ValueError:
                self.notify(f"not a time in seconds: {value!r}", severity="warning")
        self.push_screen(AskScreen(f"go to time (0 … {self._end_time:g} s):"), chosen)

    def action_help(self) -> None:
        self.push_screen(HelpScreen(self.source.seekable))

    def action_headless(self) -> None:
        if not self.source.seekable and not self.source.finished():
            self.outcome = "headless"
            self.exit("headless")

    def action_quit_dashboard(self) -> None:
        if self.source.seekable or self.source.finished():
            self.exit(self.outcome)
            return

        def chosen(what: str | None) -> None:
            if what == "stop":
                self.source.stop()
                self.exit("stopped")
            elif what == "headless":
                self.exit("headless")
        self.push_screen(QuitScreen(), chosen)

    def action_quit_now(self) -> None:
        self.exit(self.outcome)

    def action_interrupt(self) -> None:
        """Ctrl-C: a live run stops as on SIGINT (``on_interrupt``, else at once, keeping the
        log and summary); a replay closes."""
        if self.source.seekable or self.source.finished():
            self.exit(self.outcome)
        elif self.on_interrupt is not None:
            self.on_interrupt()
        else:
            self.source.stop()
            self.exit("stopped")


def make_dashboard(source: Source, speed: float = 1.0, paused: bool = False,
                   wall_clock: bool = True, start_s: float = 0.0,
                   on_interrupt: Callable[[], None] | None = None) -> Dashboard:
    """The dashboard app for ``source`` (a live run or a log; a log from ``start_s``).
    ``on_interrupt`` is what Ctrl-C does to a live run (the CLI raises SIGINT)."""
    return Dashboard(source, speed, paused, wall_clock, start_s, on_interrupt)


__all__ = ["SPEEDS", "Dashboard", "make_dashboard"]
