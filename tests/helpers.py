"""Shared test helpers: hand-made MovingAI files and checked runs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cameta_des.checker import CheckReport, validate_run
from cameta_des.records import Record
from cameta_des.runner import RunResult, prepare, simulate
from cameta_des.scenario import Scenario, scenario_from_dict
from cameta_des.sinks import ListSink

ROOT = Path(__file__).resolve().parents[1]
MAP_DIR = ROOT / "scenarios" / "maps"  # MovingAI maps and scen files (their README says whence)
SCHEMAS = ROOT / "tests" / "data" / "foxglove-jsonschema"  # Foxglove's published schemas


def write_map(folder: Path, rows: list[str], name: str = "m") -> Path:
    """A MovingAI .map file from rows ('.' free, '@' wall)."""
    path = folder / f"{name}.map"
    text = f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows)
    path.write_text(text + "\n")
    return path


def write_scen(folder: Path, map_path: Path, pairs: list[tuple[tuple[int, int], tuple[int, int]]],
               rows: list[str], name: str = "m") -> Path:
    path = folder / f"{name}.scen"
    lines = ["version 1"]
    for (sx, sy), (gx, gy) in pairs:
        lines.append(f"0\t{map_path.name}\t{len(rows[0])}\t{len(rows)}\t{sx}\t{sy}\t{gx}\t{gy}\t0")
    path.write_text("\n".join(lines) + "\n")
    return path


def instance(folder: Path, rows: list[str], pairs: list[tuple[tuple[int, int], tuple[int, int]]],
             **extra: Any) -> Scenario:
    """A scenario on a hand-made map with the given start/goal pairs (cell level default)."""
    m = write_map(folder, rows)
    s = write_scen(folder, m, pairs, rows)
    data: dict[str, Any] = {
        "name": "hand", "seed": 0,
        "map": {"file": str(m), "connectivity": 4},
        "tiles": {"size": 1, "capacity": 1},
        "tasks": {"scen": str(s), "agents": len(pairs)},
        "run": {"watchdog_s": 30},
    }
    for key, value in extra.items():
        section, _, field = key.partition("__")
        if field:
            data.setdefault(section, {})[field] = value
        elif isinstance(value, dict):
            data.setdefault(section, {}).update(value)
        else:
            data[section] = value
    return scenario_from_dict(data)


def run_checked(scenario: Scenario) -> tuple[RunResult, list[Record], CheckReport]:
    """Run with every record kept, and check the run's invariants (the oracle)."""
    prep = prepare(scenario)
    sink = ListSink()
    result = simulate(scenario, [sink], prepared=prep)
    report = validate_run(sink.records, prep.grid, prep.tiles)
    return result, sink.records, report
