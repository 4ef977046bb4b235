"""The dashboard's side panels as text: the fleet's figures, the selected robot, the latest
decision and dispatches, and the event log's filter."""

from __future__ import annotations

import math

from ..types import STATE_NAMES
from .state import DashState, Event


def fleet_lines(st: DashState, lifelong: bool) -> list[str]:
    """The fleet panel: robots by state, the run's figures so far, a gridlock."""
    c, f = st.counts(), st.figures()
    lines = [
        f"moving {c['moving']:>5}  waiting {c['waiting']:>5}  forced {c['forced']:>4}",
        f"late   {c['late']:>5}  arrived {c['arrived']:>5}  idle   {c['idle']:>4}",
        f"conflicts {f['conflicts']:>7,}   deadlocks {f['deadlocks']:>6,}",
        f"deadline misses {f['deadline_misses']:>5,}",
    ]
    if lifelong:
        rate = f["on_time_rate"]
        lines.append(f"tasks {f['tasks_done']:,}/{f['tasks_created']:,} done · on time "
                     f"{'-' if rate is None else f'{100 * rate:.1f} %'}")
        lines.append(f"throughput {f['throughput_per_h']:,.1f} /h")
    else:
        lines.append(f"makespan so far {f['makespan_s']:,.1f} s")
        lines.append(f"sum of costs {f['sum_of_costs_s']:,.1f} s")
    eta = st.tally.eta.all
    if eta.n:
        e = eta.figures()
        mape = "-" if e["mape"] is None else f"{e['mape']:.1f} %"
        lines.append(f"ETA error {mape} over {e['n']:,} (bias {e['bias_s']:+.1f} s)")
    if st.gridlock:
        lines.append(f"GRIDLOCK: {st.gridlock[:80]}")
    return lines


def robot_text(st: DashState, r: int | None) -> str:
    """The selected robot ``r``: where it is, its route, its ETAs and deadline, its waits."""
    if r is None:
        return "none selected: press [ ] or r, or click one"
    s = st.stories[r]
    f = st.fleet
    cell = f.cell[r]
    state = STATE_NAMES[f.state(r)]
    where = f"#{r} {state} at {list(cell) if cell else '-'}"
    if math.isnan(s.dispatched_s):  # no route yet: nothing planned to show
        return "\n".join([f"{where}, no task yet",
                          f"waits {s.waits} ({s.wait_s:.1f} s), conflicts {s.conflicts}"])
    eta = s.dispatched_s + s.naive_eta_s
    left = ""
    if cell is not None and s.path and cell in s.path:
        left = f" ({len(s.path) - 1 - s.path.index(cell)} to go)"
    arrival = (f"arrived {s.arrival_s:.1f} s" if s.arrival_s is not None
               else "not arrived yet")
    predicted = ("" if math.isnan(s.predicted_eta_s) or s.predicted_eta_s == eta
                 else f", predicted {s.predicted_eta_s:.1f} s")
    if predicted and s.arrival_s is not None:
        predicted += f" ({s.predicted_eta_s - s.arrival_s:+.1f})"
    deadline = f"{s.deadline_s:.1f} s" if math.isfinite(s.deadline_s) else "none"
    return "\n".join([
        f"{where}, goal {list(s.goal) if s.goal else '-'}",
        f"route {len(s.path)} cells{left}, priority {s.priority:.1f}",
        f"naive ETA {eta:.1f} s{predicted}, {arrival}, TC {deadline}",
        f"waits {s.waits} ({s.wait_s:.1f} s), conflicts {s.conflicts}, "
        f"reroutes {s.reroutes}",
        _delayed_by(st, r),
    ])


def _delayed_by(st: DashState, r: int) -> str:
    """Who held what robot ``r`` asked for, longest first (the summary's ``delayed_by``)."""
    top = st.tally.delays.delayers(r)
    if not top:
        return "delayed by nobody yet"
    return "delayed by " + ", ".join(f"#{h} {s:.0f} s" for h, s in top)


def dispatch_text(st: DashState) -> str:
    """The latest decision among candidates (each: length, predicted ETA of the robot,
    robots late, cost; the choice marked), then the latest dispatches."""
    out = []
    decisions = st.decisions
    if decisions:
        dec = decisions[-1]
        out.append(f"{dec.t:6.1f} #{dec.robot} {dec.planner}, {len(dec.routes)} routes "
                   f"× {dec.fleet + 1} robots, {dec.latency_ms:.0f} ms")
        for c in range(len(dec.routes)):
            mark = "→" if c == dec.chosen else " "
            ok = "ok" if dec.valid[c] else f"{dec.late[c]} late"
            out.append(f" {mark}{c + 1} {dec.path_cost[c]:5.0f} cells ETA "
                       f"{dec.eta_s[c]:6.1f} cost {dec.cost[c]:.6g} {ok}")
    recent = list(st.dispatches)[-(2 if decisions else 4):]
    if not recent and not out:
        return "-"
    for d in reversed(recent):
        dl = f"{d.deadline_s:.0f}" if math.isfinite(d.deadline_s) else "∞"
        out.append(f"{d.t:6.1f} #{d.robot:<4} {list(d.goal)!s:<10} "
                   f"ETA {d.t + d.naive_eta_s:6.1f} TC {dl}")
    return "\n".join(out)


def matches(filter_text: str, e: Event) -> bool:
    """Whether event ``e`` passes the filter (words: a robot id, ``robot:N``, a kind or
    ``kind:K``; all must hold)."""
    text = filter_text.strip().lower()
    if not text:
        return True
    for word in text.split():
        key, _, value = word.partition(":")
        if not value:
            key, value = ("robot", key) if key.isdigit() else ("kind", key)
        if key == "robot" and (not value.isdigit() or int(value) not in e.robots):
            return False
        if key == "kind" and value not in e.kind:
            return False
    return True


__all__ = ["dispatch_text", "fleet_lines", "matches", "robot_text"]
