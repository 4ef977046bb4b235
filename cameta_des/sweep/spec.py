"""The sweep spec: a base scenario, a grid of overrides, seeds — expanded into runs.

A spec is YAML (``base``, ``set``, ``grid``, ``seeds``, ``repeats``, ``metrics``,
``keep_logs``) or the same from the command line. Expanding it resolves and validates every
run's scenario up front, so a bad grid value fails before any run starts, with the spec file
and the grid key in the message.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .. import yamlfile
from ..errors import COMMAND_LINE, ScenarioError, did_you_mean, raw
from ..outputs import MAX_NAME
from ..paths import missing, real
from ..scenario import Scenario, read_yaml, scenario_from_dict
from ..summary import FIGURES
from ..validation import expected_of, is_union_tag

DEFAULT_METRICS = ("makespan_s", "sum_of_costs_s", "deadline_misses", "arrived", "conflicts",
                   "deadlocks", "gridlock", "end_reason", "dispatch_ms.p50", "dispatch_ms.p95")


MAX_RUNS = 100_000  # runs of one sweep


class SweepConfig(BaseModel):
    """The spec file as written (paths not yet resolved)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str | None = Field(None, min_length=1, max_length=MAX_NAME)
    base: Path
    set: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any] | dict[str, dict[str, Any]]] = Field(default_factory=dict)
    seeds: int | list[int] = 1
    repeats: int = Field(1, ge=1)
    metrics: list[str] = Field(default_factory=lambda: list(DEFAULT_METRICS))
    keep_logs: bool = False

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: int | list[int]) -> int | list[int]:
        if isinstance(v, int) and v < 1:
            raise ValueError("|a number of seeds >= 1, or a list of seeds|" + str(v))
        if isinstance(v, list) and (not v or len(set(v)) != len(v)):
            raise ValueError("|a non-empty list of distinct seeds|" + str(v))
        return v

    @field_validator("grid")
    @classmethod
    def _grid(cls, v: dict[str, Any]) -> dict[str, Any]:
        for axis, values in v.items():
            if not values:
                raise ValueError(f"{axis}|at least one value|nothing")
            if isinstance(values, list) and len({_canon(_number(x)) for x in values}
                                                ) != len(values):
                raise ValueError(f"{axis}|distinct values|{values}")
        return v

    @field_validator("metrics")
    @classmethod
    def _metrics(cls, v: list[str]) -> list[str]:
        for i, m in enumerate(v):
            if m in v[:i]:
                raise ValueError(f"[{i}]|each figure once|{m!r} again")
            if m not in FIGURES:
                hint = did_you_mean(m, FIGURES)
                raise ValueError(f"[{i}]|one of the summary figures {', '.join(FIGURES)}|{m!r}"
                                 + (f" ({hint})" if hint else ""))
        return v


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its grid values, seed and repeat, and its resolved scenario."""

    run_id: str
    index: int
    values: tuple[tuple[str, str], ...]  # (axis, value label), in grid order
    seed: int
    repeat: int
    scenario: dict[str, Any]  # Scenario.to_data(), paths absolute

    def label(self) -> str:
        """The run's grid values and seed: ``fleet.robots=900, seed 2``."""
        return ", ".join([f"{axis}={value}" for axis, value in self.values]
                         + [f"seed {self.seed}"])


@dataclass(frozen=True)
class Sweep:
    name: str
    source: Path
    base: Path
    axes: tuple[str, ...]
    runs: tuple[Run, ...]
    metrics: tuple[str, ...]
    keep_logs: bool

    def outline(self) -> dict[str, Any]:
        """What the sweep runs, in short: its grid's values per axis, seeds, run count."""
        return {"sweep": self.name, "base": str(self.base),
                "grid": {a: list(dict.fromkeys(dict(r.values)[a] for r in self.runs))
                         for a in self.axes},
                "seeds": sorted({r.seed for r in self.runs}),
                "repeats": max((r.repeat for r in self.runs), default=0) + 1,
                "runs": len(self.runs), "metrics": list(self.metrics)}

    def manifest(self) -> dict[str, Any]:
        return {"name": self.name, "source": str(self.source), "base": str(self.base),
                "axes": list(self.axes), "metrics": list(self.metrics),
                "keep_logs": self.keep_logs,
                "runs": [{"run_id": r.run_id, "values": dict(r.values), "seed": r.seed,
                          "repeat": r.repeat} for r in self.runs]}


def is_sweep_file(path: Path) -> bool:
    """A sweep spec names a ``base`` scenario; anything else is taken for a scenario."""
    try:
        data = yamlfile.load_text(yamlfile.read_text(path, "sweep"), path)
    except (OSError, yaml.YAMLError, ScenarioError):
        return False  # (read again as a scenario, which says what is wrong)
    return isinstance(data, dict) and "base" in data


def load_sweep(path: Path, grid: Sequence[str] = (), seeds: int | None = None,
               sets: Sequence[str] = ()) -> Sweep:
    """A sweep spec file, with command-line grid axes, seeds and overrides on top."""
    data = read_yaml(path, "sweep")
    return _build(data, path, grid, seeds, sets)


def sweep_of_scenario(path: Path, grid: Sequence[str] = (), seeds: int | None = None,
                      sets: Sequence[str] = ()) -> Sweep:
    """A sweep given on the command line over one scenario file."""
    read_yaml(path, "scenario")  # a missing or unreadable file: named as the user gave it
    return _build({"base": str(real(path))}, Path(COMMAND_LINE), grid, seeds,
                  sets)


def _build(data: dict[str, Any], source: Path, grid_args: Sequence[str], seeds: int | None,
           set_args: Sequence[str]) -> Sweep:
    data = dict(data)
    cli = Path(COMMAND_LINE)
    for key in ("grid", "set"):  # (the command line's are added to them)
        if not isinstance(data.get(key) or {}, dict):
            raise ScenarioError(source, key, "a mapping of scenario keys to values",
                                raw(str(data[key])[:80]))
    data["grid"] = dict(data.get("grid") or {})
    for item in grid_args:
        key, given = _grid_arg(item)
        data["grid"][key] = given
    data["set"] = dict(data.get("set") or {})
    from_cli: set[str] = set()  # the keys --set gave (its errors are the command line's)
    for item in set_args:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(cli, f"--set {item}", "an override KEY.PATH=VALUE", raw(item))
        data["set"][key.strip()] = _yaml_value(text)
        from_cli.add(key.strip())
    if seeds is not None:
        data["seeds"] = seeds
    try:
        cfg = SweepConfig.model_validate(data)
    except ValidationError as exc:
        raise _convert(exc, source) from None
    base = cfg.base if cfg.base.is_absolute() else real(source.parent / cfg.base)
    if not base.is_file():
        why = missing(base, "does not exist")
        why = why if why == "does not exist" else f"is {why}"
        raise ScenarioError(source, "base", "an existing scenario file", raw(f"{base} {why}"))
    if real(base) == real(source) or is_sweep_file(base):
        raise ScenarioError(source, "base", "a scenario file (not a sweep spec)",
                            raw(f"{base}, a sweep spec" + (" (this one)" if real(base)
                                                            == real(source) else "")))
    base_text = base.read_text(encoding="utf-8")
    base_data = read_yaml(base, "scenario")
    base_scn = scenario_from_dict(base_data, source=base)
    axes = list(cfg.grid)
    choices = [_axis_choices(axis, cfg.grid[axis]) for axis in axes]
    _check_keys(source, cfg, choices, from_cli)
    sizes = [*(len(c) for c in choices),
             cfg.seeds if isinstance(cfg.seeds, int) else len(cfg.seeds), cfg.repeats]
    if math.prod(sizes) > MAX_RUNS:  # checked before any run is resolved (a second each)
        raise ScenarioError(source, "grid", f"at most {MAX_RUNS:,} runs (each axis's values "
                            "x seeds x repeats)",
                            raw(f"{' x '.join(map(str, sizes))} = {math.prod(sizes):,}"))
    seed_list = (list(range(base_scn.seed, base_scn.seed + cfg.seeds))
                 if isinstance(cfg.seeds, int) else list(cfg.seeds))
    fixed = [(f"--set {k}" if k in from_cli else f"set.{k}", f"{k}={_dump(v)}")
             for k, v in cfg.set.items()]
    runs: list[Run] = []
    made: dict[str, str] = {}  # each run's resolved scenario -> its grid values (once each)
    for combo in itertools.product(*choices) if choices else [()]:
        overrides = list(fixed)
        for _label, items in combo:
            overrides.extend(items)
        values = tuple((axes[i], label) for i, (label, _) in enumerate(combo))
        for seed in seed_list:
            items = [*overrides, ("seeds", f"seed={seed}")]
            where = ", ".join([*(f"{a}={v}" for a, v in values), f"seed={seed}"])
            dump = _resolve(base, base_data, source, items, where).to_data()
            key = _canon(dump)
            if key in made:  # (10 and 10.0 are one fleet size: n=2 of one run)
                raise ScenarioError(source, "grid", "grid values that give different runs",
                                    raw(f"{made[key]} and {where} resolve to the same "
                                        "scenario"))
            made[key] = where
            for rep in range(cfg.repeats):
                runs.append(Run(_run_id(base_text, [o for _, o in items], rep), len(runs),
                                values, seed, rep, dump))
    name = cfg.name or base_scn.name
    return Sweep(name, source, base, tuple(axes), tuple(runs), tuple(cfg.metrics),
                 cfg.keep_logs)


def _check_keys(source: Path, cfg: SweepConfig,
                choices: list[list[tuple[str, list[tuple[str, str]]]]],
                from_cli: Collection[str] = ()) -> None:
    """No axis or ``set`` sets the seed (``seeds`` does: the table records those), and no two
    axes set the same key (the table would record one value and the run use the other).
    (``from_cli``: the set keys ``--set`` gave, said of the command line.)"""
    if "seed" in cfg.set:
        where = (Path(COMMAND_LINE), "--set seed") if "seed" in from_cli \
            else (source, "set.seed")
        raise ScenarioError(*where, "no seed here (--seeds N or a spec's seeds: sets the runs' "
                            "seeds)", raw(str(cfg.set["seed"])))
    owner: dict[str, str] = {}
    for axis, axis_choices in zip(cfg.grid, choices, strict=True):
        keys = {o.partition("=")[0] for _, items in axis_choices for _, o in items}
        everywhere = set.intersection(*({o.partition("=")[0] for _, o in items}
                                        for _, items in axis_choices))
        for key in sorted(keys):
            if key == "seed":
                raise ScenarioError(source, f"grid.{axis}", "an axis that does not set the "
                                    "seed (seeds: N or a list sets the runs' seeds)",
                                    raw("seed"))
            # a key and one inside it (noise, noise.wait_s) are the same key: the one set
            # last would win, whatever the table says
            other = next((k for k in owner if owner[k] != axis and _overlap(k, key)), None)
            if other is not None:
                raise ScenarioError(source, f"grid.{axis}", f"an axis that sets no key another "
                                    f"axis sets ({key}: grid.{owner[other]} sets {other})",
                                    raw(key))
            owner.setdefault(key, axis)
            if key in cfg.set and key in everywhere:  # (the axis's value wins in every
                where = (Path(COMMAND_LINE), f"--set {key}") if key in from_cli \
                    else (source, f"set.{key}")       # run: the set one would be ignored)
                raise ScenarioError(*where, f"a key no grid axis sets (grid.{axis} sets "
                                    f"{key} in every run)", raw(str(cfg.set[key])))
            lost = next((k for k in cfg.set if k.startswith(key + ".")), None)
            if lost is not None:  # (the axis replaces the mapping the set key is in)
                raise ScenarioError(source, f"grid.{axis}", f"an axis that keeps set.{lost} "
                                    f"(it sets all of {key}: give {lost} in each value, or "
                                    f"set only keys inside {key})", raw(key))


def _overlap(a: str, b: str) -> bool:
    """Whether two key paths set the same value (one is the other, or inside it)."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _axis_choices(axis: str, values: list[Any] | dict[str, dict[str, Any]]
                  ) -> list[tuple[str, list[tuple[str, str]]]]:
    """(label, [(where, override)]) per value: a key path's values, or named override sets."""
    if isinstance(values, dict):
        return [(str(label), [(f"grid.{axis}.{label}.{k}", f"{k}={_dump(v)}")
                              for k, v in (items or {}).items()])
                for label, items in values.items()]
    return [(_label(v), [(f"grid.{axis}[{i}]", f"{axis}={_dump(v)}")])
            for i, v in enumerate(_number(x) for x in values)]


def _resolve(base: Path, data: dict[str, Any], source: Path, overrides: list[tuple[str, str]],
             run: str) -> Scenario:
    """The base scenario with the overrides; an error names the spec key it came from (or,
    when the values only clash together, the run)."""
    try:
        return scenario_from_dict(data, source=base, overrides=[o for _, o in overrides])
    except ScenarioError as exc:
        for where, item in overrides:
            key = item.partition("=")[0]
            if exc.path == key or exc.path.startswith(key + ".") or (
                    exc.source == str(base) and key.startswith(exc.path + ".")):
                raise ScenarioError(Path(COMMAND_LINE) if where.startswith("--") else source,
                                    where, f"{exc.expected} (at {exc.path})", exc.found,
                                    exc.hint) from None
        raise ScenarioError(source, f"the run {run}", f"{exc.expected} (at {exc.path})",
                            exc.found, exc.hint) from None


def _grid_arg(item: str) -> tuple[str, list[Any]]:
    key, sep, text = item.partition("=")
    if not sep or not key.strip() or not text.strip():
        raise ScenarioError(Path(COMMAND_LINE), f"--grid {item}",
                            "KEY.PATH=VALUE1,VALUE2,...", raw(item))
    return key.strip(), _grid_values(text)


def _grid_values(text: str) -> list[Any]:
    """``V1,V2,...`` read as one YAML flow list, so a comma inside ``[...]`` or quotes stays in
    its value and a quoted value stays a string; what does not read so is split at every
    comma."""
    try:
        values = yamlfile.load_text(f"[{text}]", COMMAND_LINE)
    except (yaml.YAMLError, ScenarioError):
        values = None
    if not isinstance(values, list):
        return [_yaml_value(t) for t in text.split(",")]
    node = yaml.compose(f"[{text}]", Loader=yaml.SafeLoader)  # (within the limits: read above)
    assert isinstance(node, yaml.SequenceNode)
    quoted = [isinstance(n, yaml.ScalarNode) and n.style in ("'", '"') for n in node.value]
    return [v if q else _number(v) for v, q in zip(values, quoted, strict=True)]


def _yaml_value(text: str) -> Any:
    try:
        return _number(yamlfile.load_text(text, COMMAND_LINE)) if text.strip() else None
    except yaml.YAMLError:
        return text


_EXPONENT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _number(value: Any) -> Any:
    """``1e-3`` is a string to YAML 1.1 (it wants ``1.0e-3``): take it for the number (any
    other string stays one)."""
    if isinstance(value, str) and _EXPONENT.fullmatch(value.strip()):
        return float(value)
    return value


def _dump(value: Any) -> str:
    """A value as it goes into an override (flow YAML, read back by the scenario loader): a
    string that YAML would read as another value (``yes``, ``1``, ``a: b``) quoted."""
    if not isinstance(value, str):
        return json.dumps(value)
    try:
        same = yamlfile.load_text(value, COMMAND_LINE) == value
    except (yaml.YAMLError, ScenarioError):
        same = False
    return value if same else json.dumps(value)


def _label(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _canon(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def _run_id(base_text: str, overrides: Sequence[str], repeat: int) -> str:
    """Stable across machines and checkouts: from the base scenario's text, the run's
    overrides and its repeat (an edited base or another value is another run)."""
    text = json.dumps({"base": base_text, "overrides": list(overrides), "repeat": repeat})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _convert(exc: ValidationError, source: Path) -> ScenarioError:
    err = exc.errors()[0]
    parts = [p for p in err["loc"] if not is_union_tag(p)]
    loc = ".".join(str(p) for p in parts)
    if parts and parts[0] == "grid" and len(parts) == 2:  # an axis: its values, or named sets
        return ScenarioError(source, loc, "a list of values, or a mapping of named override "
                             "sets", err.get("input"))
    if err["type"] == "extra_forbidden":
        key = str(err["loc"][-1])
        hint = did_you_mean(key, SweepConfig.model_fields)
        return ScenarioError(source, loc, f"one of the keys {', '.join(SweepConfig.model_fields)}",
                             raw(f"unknown key {key!r}"), hint)
    if err["type"] == "missing":
        return ScenarioError(source, loc, "a value (this key is required)", raw("nothing"))
    if err["type"] == "value_error":
        msg = str((err.get("ctx") or {}).get("error", err["msg"]))
        sub, _, rest = msg.partition("|")
        expected, _, got = rest.partition("|")
        where = loc + (sub if sub.startswith("[") else (f".{sub}" if sub else ""))
        return ScenarioError(source, where, expected, raw(got) if got else None)
    return ScenarioError(source, loc, expected_of(err["type"], err.get("ctx") or {},
                                                  err["msg"]), err.get("input"))


__all__ = ["DEFAULT_METRICS", "Run", "Sweep", "SweepConfig", "is_sweep_file", "load_sweep",
           "sweep_of_scenario"]
