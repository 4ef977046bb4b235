"""The scenario file: YAML parsed once into frozen, typed config (pydantic).

Every error names the file, the YAML path, what was expected and what was found, and suggests
the nearest key for a typo. Relative paths resolve against the scenario file's folder.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, get_args

import yaml
from pydantic import BaseModel, ConfigDict, Field, StrictInt, ValidationError, model_validator

from . import yamlfile
from .errors import ScenarioError, did_you_mean, raw
from .outputs import MAX_NAME
from .paths import missing, real
from .types import PLANNERS
from .validation import scenario_error

STEPS_WATCHED = 5  # moves a robot can make within run.watchdog_s and run.stall_s, at least
MAX_WAIT_S = 86_400.0  # a forced wait (noise.wait_s): a day at most
MAX_SEED = 2**32 - 1  # seeds are unsigned 32-bit numbers (each robot's stream is derived)
MAPF_PLANNERS: tuple[str, ...] = ("pibt", "cbs", "lacam")  # one joint plan at cell level
MAX_TASKS = 1_000_000  # tasks of a lifelong run (rate_per_s x duration_s)


class _Frozen(BaseModel):
    # inf and nan are no sizes, speeds or times (an infinite speed made every makespan 0)
    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True,
                              allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bool_as_number(cls, data: Any) -> Any:
        """true / false is no number (pydantic would read them as 1 / 0)."""
        if isinstance(data, dict):
            for key, value in data.items():
                field = cls.model_fields.get(str(key))
                if (isinstance(value, bool) and field is not None and field.annotation is not bool
                        and bool not in get_args(field.annotation)):
                    what = "a string" if field.annotation is str else "a number"
                    raise ValueError(f"{key}|{what}, not true or false (YAML reads on, off, yes "
                                     f"and no so: quote it)|{str(value).lower()}")
        return data


class MapConfig(_Frozen):
    """Where the occupancy grid comes from: exactly one of ``generator``, ``file``, ``image``."""

    generator: Literal["warehouse"] | None = None
    file: Path | None = None
    image: Path | None = None
    connectivity: Literal[4, 8] = 4
    cell_size_m: float = Field(1.0, gt=0)
    # image
    threshold: float = Field(0.5, ge=0, le=1)
    negate: bool = False
    # warehouse generator
    width: int = Field(100, ge=8, le=4096)
    height: int = Field(100, ge=8, le=4096)
    shelf_length: int = Field(10, ge=1)
    shelf_depth: int = Field(2, ge=1)
    aisle_width: int = Field(2, ge=1)
    cross_aisle_width: int = Field(2, ge=1)
    border: int = Field(3, ge=1)
    bottlenecks: int = Field(2, ge=0)
    doors: int = Field(3, ge=1)
    door_width: int = Field(2, ge=1)
    open_areas: int = Field(1, ge=0)
    stations: int = Field(8, ge=0)
    seed: int | None = Field(None, ge=0, le=MAX_SEED)

    @model_validator(mode="after")
    def _one_source(self) -> MapConfig:
        given = [k for k in ("generator", "file", "image") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("|exactly one of generator, file, image"
                             f"|{', '.join(given) or 'none of them'}")
        if self.generator is None:
            gen_keys = set(GENERATOR_KEYS) & self.model_fields_set
            if gen_keys:
                raise ValueError(f"{sorted(gen_keys)[0]}|no generator parameter with "
                                 f"map.{given[0]}|{', '.join(sorted(gen_keys))}")
        if self.generator is not None:
            self._room_for_shelves()
        image_keys = {"threshold", "negate"} & self.model_fields_set
        if self.image is None and image_keys:  # (they would be ignored)
            raise ValueError(f"{sorted(image_keys)[0]}|no image parameter with "
                             f"map.{given[0]}|{', '.join(sorted(image_keys))}")
        return self

    def _room_for_shelves(self) -> None:
        """The generator's floor holds one shelf block at least inside its wall and border
        (else the border or the shelf takes it all and the warehouse has no shelves). The
        key blamed is the one the scenario set; of both, the border while one of 1 leaves
        room."""
        for side, size, shelf in (("width", self.width, "shelf_length"),
                                  ("height", self.height, "shelf_depth")):
            long = getattr(self, shelf)
            if long + 2 * self.border + 2 <= size:
                continue
            if shelf in self.model_fields_set and "border" not in self.model_fields_set:
                raise ValueError(f"{shelf}|at most {size - 2 - 2 * self.border}: the {side} "
                                 f"of {size} less the wall and a border of {self.border} "
                                 f"on both sides|{long}")
            if long + 4 > size:
                raise ValueError(f"{shelf}|at most {size - 4}: the {side} of {size} less the "
                                 f"wall and a border of 1 on both sides|{long}")
            raise ValueError(f"border|at most {(size - 2 - long) // 2} for a {side} of {size} "
                             f"with a {shelf} of {long} (the wall and the border on both "
                             f"sides)|{self.border}")


GENERATOR_KEYS = ("width", "height", "shelf_length", "shelf_depth", "aisle_width",
                  "cross_aisle_width", "border", "bottlenecks", "doors", "door_width",
                  "open_areas", "stations", "seed")


class CellsPerRobot(_Frozen):
    cells_per_robot: float = Field(ge=1e-3, le=1e6)


MAX_CAPACITY = 1_000_000  # robots a node (a tile of 64 x 64 holds 4,096 cells)


class TilesConfig(_Frozen):
    size: int = Field(1, ge=1, le=64)
    # one robot per free cell: at tiles.size 1 one robot a cell (MAPF's rule)
    capacity: int | CellsPerRobot = Field(
        default_factory=lambda: CellsPerRobot(cells_per_robot=1))

    @model_validator(mode="after")
    def _positive(self) -> TilesConfig:
        if isinstance(self.capacity, int) and not 1 <= self.capacity <= MAX_CAPACITY:
            raise ValueError(f"capacity|from 1 to {MAX_CAPACITY:,} robots, or "
                             f"{{cells_per_robot: N}}|{self.capacity}")
        return self

    def describe(self) -> str:
        """What each floor node admits, in words."""
        cap = self.capacity
        if isinstance(cap, int):
            return f"{cap} robot{'s' if cap != 1 else ''} a node"
        per = cap.cells_per_robot
        return ("1 robot per free cell" if per == 1 else f"1 robot per {per:g} free cells")


class FleetConfig(_Frozen):
    robots: int = Field(10, ge=1, le=100_000)
    speed_cells_s: float = Field(1.0, gt=0, le=1000)
    lookahead: int = Field(1, ge=1, le=16)
    # one-shot runs: a robot at its goal leaves the floor, or stays on it (MAPF's rule);
    # None: stay under the MAPF planners, leave under the others
    at_goal: Literal["leave", "stay"] | None = None


class TasksConfig(_Frozen):
    kind: Literal["one_shot", "lifelong"] = "one_shot"
    scen: Path | None = None
    agents: int | None = Field(None, ge=1)
    deadline_s: float | None = Field(None, gt=0)
    deadline_slack: float | None = Field(None, ge=1)
    # lifelong
    rate_per_s: float = Field(0.5, gt=0)
    stations: Literal["map", "random"] | list[tuple[StrictInt, StrictInt]] = "map"
    duration_s: float = Field(600.0, gt=0)
    service_s: float = Field(0.0, ge=0)
    seed: int | None = Field(None, ge=0, le=MAX_SEED)

    @model_validator(mode="after")
    def _consistent(self) -> TasksConfig:
        if self.deadline_s is not None and self.deadline_slack is not None:
            raise ValueError("deadline_slack|either deadline_s or deadline_slack, not both"
                             "|both")
        if self.kind == "lifelong" and self.scen is not None:
            raise ValueError("scen|no scen file with kind: lifelong|a scen file")
        if self.agents is not None and self.scen is None:
            raise ValueError("agents|agents only with a scen file (else use fleet.robots)"
                             f"|agents: {self.agents}")
        tasks = self.rate_per_s * self.duration_s
        if self.kind == "lifelong" and tasks > MAX_TASKS:  # each task is kept: memory
            raise ValueError(f"rate_per_s|at most {MAX_TASKS:,} tasks in duration_s "
                             f"(rate_per_s x duration_s)|{self.rate_per_s:g} a second x "
                             f"{self.duration_s:g} s = {tasks:.3g} tasks")
        return self


class NoiseConfig(_Frozen):
    forced_wait_prob: float = Field(0.0, ge=0, le=1)
    wait_s: float | None = Field(None, gt=0, le=MAX_WAIT_S)


class PlannerConfig(_Frozen):
    kind: str = "astar"
    candidates: int = Field(4, ge=1, le=16)
    checkpoint: Path | None = None
    detour_penalty: float = Field(1.0, gt=0)
    lateness_tolerance_s: float = Field(0.5, ge=0)
    # cameta, oracle: how a valid candidate is costed (planner/selection.py): the paper's
    # deadline-aware squared cost, or the summed arrival times (the fleet's sum of costs);
    # with the sum, the default route is kept unless another is this much cheaper
    cost: Literal["deadline", "sum"] = "deadline"
    sum_tolerance_s: float = Field(0.1, ge=0)
    # with the sum: a second of the predicted makespan (latest arrival) counts this many more
    makespan_weight: float = Field(0.0, ge=0)
    congestion_weight: float = Field(2.0, ge=0)
    # cameta, oracle: the congestion planner's route weighed among the candidates too
    congestion_route: bool = False
    time_limit_s: float = Field(30.0, gt=0)
    # also ask the planner for a robot's new route when the local planner reroutes it around
    # a deadlock (its candidates avoid the deadlocked nodes); off: the local planner's detour
    replan: bool = False

    @model_validator(mode="after")
    def _known(self) -> PlannerConfig:
        if self.kind not in PLANNERS:
            hint = did_you_mean(self.kind, PLANNERS)
            raise ValueError(f"kind|one of {', '.join(PLANNERS)}|{self.kind!r}"
                             + (f" ({hint})" if hint else ""))
        if self.makespan_weight and self.cost != "sum":
            raise ValueError(f"makespan_weight|0 unless cost is sum (it weighs the summed "
                             f"arrivals' latest)|{self.makespan_weight:g} with cost "
                             f"{self.cost!r}")
        return self

    @property
    def replans(self) -> bool:
        """``replan``, for the planners that route one robot at a time (a MAPF planner's
        plan is one joint plan, made at the start)."""
        return self.replan and self.kind not in MAPF_PLANNERS


class RunConfig(_Frozen):
    until_s: float = Field(36_000.0, gt=0)
    watchdog_s: float = Field(120.0, gt=0)
    stall_s: float = Field(600.0, gt=0)
    metrics_every_s: float = Field(10.0, ge=0.1)  # (finer: a record a step, a huge log)


class ChangeConfig(_Frozen):
    """A change during the run, at ``at_s``: the floor nodes holding the cells ``close``
    close (no robot enters them again; those inside leave, the routes through them go
    round), and/or the fleet becomes ``robots`` robots (those taken off the floor are the
    highest-numbered on it; those added join at free cells, with tasks of their own)."""

    at_s: float = Field(ge=0)
    close: list[tuple[int, int]] = []
    robots: int | None = Field(None, ge=0, le=100_000)

    @model_validator(mode="after")
    def _says_what_changes(self) -> ChangeConfig:
        if not self.close and self.robots is None:
            raise ValueError("|close (cells) or robots (a fleet size)|neither")
        return self


class Scenario(_Frozen):
    """A whole scenario; ``source`` is the file it came from (for messages and paths)."""

    name: str = Field("scenario", min_length=1, max_length=MAX_NAME)
    seed: int = Field(0, ge=0, le=MAX_SEED)
    map: MapConfig
    tiles: TilesConfig = TilesConfig()
    fleet: FleetConfig = FleetConfig()
    tasks: TasksConfig = TasksConfig()
    noise: NoiseConfig = NoiseConfig()
    planner: PlannerConfig = PlannerConfig()
    run: RunConfig = RunConfig()
    changes: list[ChangeConfig] = []  # in time order

    @model_validator(mode="after")
    def _printable_name(self) -> Scenario:  # (it is shown on terminals and in file names)
        bad = next((c for c in self.name if not c.isprintable()), None)
        if bad is not None:
            raise ValueError(f"name|printable characters (no control character)|"
                             f"{self.name[:40]!r}, with {bad!r}")
        return self

    @model_validator(mode="after")
    def _clocks_fit_the_speed(self) -> Scenario:
        """The watchdog's clocks must give a robot a few moves: slower, every run would be
        called a gridlock or livelock."""
        step = 1.0 / self.fleet.speed_cells_s
        for key in ("watchdog_s", "stall_s"):
            value = getattr(self.run, key)
            if value < STEPS_WATCHED * step:
                raise ValueError(f"run.{key}|at least {STEPS_WATCHED} moves' time at "
                                 f"fleet.speed_cells_s {self.fleet.speed_cells_s:g} "
                                 f"({STEPS_WATCHED * step:,.6g} s; raise run.{key} or the "
                                 f"speed)|{value:g}")
        return self

    @model_validator(mode="after")
    def _changes_in_order(self) -> Scenario:
        for i, (a, b) in enumerate(itertools.pairwise(self.changes)):
            if b.at_s < a.at_s:
                raise ValueError(f"changes[{i + 1}].at_s|a time not before changes[{i}]'s "
                                 f"({a.at_s:g} s)|{b.at_s:g}")
        if self.changes and self.planner.kind in MAPF_PLANNERS:
            raise ValueError(f"changes|none for planner.kind {self.planner.kind} (one joint "
                             "plan made at the start, on the floor as it is then)|"
                             f"{len(self.changes)} change(s)")
        return self

    @model_validator(mode="after")
    def _mapf_at_cell_level(self) -> Scenario:
        kind = self.planner.kind
        if self.fleet.at_goal is not None and self.tasks.kind != "one_shot":
            raise ValueError(f"fleet.at_goal|no setting for tasks.kind {self.tasks.kind} (a "
                             f"lifelong robot idles where its task ends)|{self.fleet.at_goal}")
        if kind not in MAPF_PLANNERS:
            return self
        why = f"for planner.kind {kind} (MAPF: one joint plan at cell level)"
        if self.fleet.at_goal == "leave":
            raise ValueError(f"fleet.at_goal|stay {why}|leave")
        if self.tasks.kind != "one_shot":
            raise ValueError(f"tasks.kind|one_shot {why}|{self.tasks.kind}")
        if self.tiles.size != 1:
            raise ValueError(f"tiles.size|1 {why}|{self.tiles.size}")
        cap = self.tiles.capacity  # one cell a node: one robot each
        if cap != 1 if isinstance(cap, int) else cap.cells_per_robot <= 0.5:
            raise ValueError(f"tiles.capacity|1 {why}|{self.tiles.capacity}")
        if self.map.connectivity != 4:
            raise ValueError(f"map.connectivity|4 {why}|{self.map.connectivity}")
        return self

    @property
    def robots(self) -> int:
        """The fleet: ``tasks.agents`` of a ``.scen`` file, else ``fleet.robots``."""
        agents = self.tasks.agents
        return agents if agents is not None and self.tasks.scen is not None else self.fleet.robots

    @property
    def at_goal(self) -> str:
        """What a one-shot robot does at its goal: ``leave`` the floor or ``stay`` on it."""
        if self.fleet.at_goal is not None:
            return self.fleet.at_goal
        return "stay" if self.planner.kind in MAPF_PLANNERS else "leave"

    @property
    def wait_s(self) -> float:
        """Length of one forced wait: ``noise.wait_s``, or one straight move."""
        if self.noise.wait_s is not None:
            return self.noise.wait_s
        return 1.0 / self.fleet.speed_cells_s

    def to_data(self) -> dict[str, Any]:
        """The resolved scenario as plain data, only the keys that apply to its map source (a
        map file's scenario with the generator's keys would not validate again)."""
        data = self.model_dump(mode="json", exclude_none=True)
        if self.map.generator is None:
            for key in GENERATOR_KEYS:
                data["map"].pop(key, None)
        if self.map.image is None:
            data["map"].pop("threshold", None)
            data["map"].pop("negate", None)
        return data

    def to_yaml(self) -> str:
        """The resolved scenario as YAML (:meth:`to_data`)."""
        return yaml.safe_dump(self.to_data(), sort_keys=False)


# -- loading ---------------------------------------------------------------------------------

_PATH_KEYS = (("map", "file"), ("map", "image"), ("tasks", "scen"),
              ("planner", "checkpoint"))


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read, override (``key.path=value``), validate and resolve a scenario file."""
    path = Path(path)
    return scenario_from_dict(read_yaml(path, "scenario"), source=path, overrides=overrides)


def read_yaml(path: Path, what: str) -> dict[str, Any]:
    """A YAML file holding a mapping (an empty file: an empty one), or a clear error."""
    text = yamlfile.read_text(path, what)
    data = yamlfile.load(text, path, _movingai_hint(path, text))
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(path, "<root>", "a mapping of keys", raw(type(data).__name__),
                            _movingai_hint(path, text))
    return data


def _movingai_hint(path: Path, text: str) -> str:
    """What to do with a MovingAI file given where a scenario was expected."""
    if path.suffix == ".map" or text.startswith("type "):
        return "a MovingAI map: give it as --map FILE"
    if path.suffix == ".scen" or text.startswith("version "):
        return "a MovingAI scenario: give it as --scen FILE, with its map as --map FILE"
    return ""


def scenario_from_dict(data: Mapping[str, Any], source: str | Path | None = None,
                       overrides: Sequence[str] = ()) -> Scenario:
    """Validate a scenario given as a mapping (paths resolve against ``source``'s folder;
    paths in ``overrides``, from the command line, against the working directory)."""
    tree = _deep_copy(data)
    keys = [item.partition("=")[0].strip() for item in overrides]
    for i, key in enumerate(keys):  # a later key that replaces the mapping an earlier one is in
        lost = next((k for k in keys[:i] if k.startswith(key + ".")), None)
        if lost is not None:
            raise ScenarioError(source, key, f"a key that keeps {lost} set before it (it "
                                f"sets all of {key}: set {lost} after it, or inside it)",
                                raw(f"{key} after {lost}"))
    for item in overrides:
        apply_override(tree, item, source)
        dotted = item.partition("=")[0].strip()
        for section, key in _PATH_KEYS:  # a path given on the command line: from the cwd
            sec = tree.get(section)
            if (dotted == f"{section}.{key}" and isinstance(sec, dict)
                    and isinstance(sec.get(key), str)):
                sec[key] = str(real(sec[key]))
    base = Path(source).parent if source is not None else Path.cwd()
    for section, key in _PATH_KEYS:
        sec = tree.get(section)
        if isinstance(sec, dict) and isinstance(sec.get(key), str):
            p = Path(sec[key]).expanduser()
            sec[key] = str(p if p.is_absolute() else real(base / p))
    try:
        scen = Scenario.model_validate(tree)
    except ValidationError as exc:
        raise scenario_error(exc, source, Scenario) from None
    for section, key in _PATH_KEYS:
        p = getattr(getattr(scen, section), key)
        if p is not None and not p.is_file():
            why = missing(p, "does not exist")
            why = why if why == "does not exist" else f"is {why}"
            raise ScenarioError(source, f"{section}.{key}", "an existing file",
                                raw(f"{p} {why}"))
    return scen


def apply_override(tree: dict[str, Any], item: str, source: str | Path | None = None) -> None:
    """Apply ``key.path=value`` (value parsed as YAML) to a raw scenario mapping."""
    if "=" not in item:
        raise ScenarioError(source, item, "an override KEY.PATH=VALUE", raw(item))
    key, _, text = item.partition("=")
    try:
        value = yamlfile.load_text(text, source) if text.strip() else None
    except yaml.YAMLError:
        value = text
    except ScenarioError as exc:  # (past a limit: the value's own line is no line of the file)
        raise ScenarioError(source, f"{key.strip()} (--set)", exc.expected, exc.found) from None
    parts = key.strip().split(".")
    if any("[" in p or "]" in p or not p for p in parts):
        raise ScenarioError(source, key.strip(), "a path of keys (a list is set whole: "
                            "tasks.stations=[[1, 2], [5, 6]])", raw(key.strip() or item))
    node = tree
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise ScenarioError(source, ".".join(parts[: i + 1]), "a mapping to set a key in",
                                nxt)
        node = nxt
    node[parts[-1]] = value


def _deep_copy(data: Any) -> Any:
    if isinstance(data, Mapping):
        return {str(k): _deep_copy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deep_copy(v) for v in data]
    return data


__all__ = [
    "FleetConfig",
    "MapConfig",
    "NoiseConfig",
    "PlannerConfig",
    "RunConfig",
    "Scenario",
    "TasksConfig",
    "TilesConfig",
    "apply_override",
    "load_scenario",
    "read_yaml",
    "scenario_from_dict",
]
