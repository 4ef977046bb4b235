"""Scenario parsing: every error names the file, the YAML path, expected and found."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
from helpers import ROOT

from cameta_des.errors import ScenarioError
from cameta_des.scenario import Scenario, load_scenario, scenario_from_dict

GEN = {"generator": "warehouse", "width": 20, "height": 20}


def err(data: dict, source: str = "s.yaml") -> str:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source=source)
    return str(info.value)


@pytest.mark.parametrize("data, expected", [
    ({"map": GEN, "fleet": {"robtos": 3}},
     "s.yaml: fleet.robtos: expected one of the keys robots, speed_cells_s, lookahead, at_goal, "
     "got unknown key 'robtos' (did you mean 'robots'?)"),
    ({"map": GEN, "fleet": {"robots": -1}}, "s.yaml: fleet.robots: expected >= 1, got -1"),
    ({"map": GEN, "fleet": {"speed_cells_s": "fast"}},
     "s.yaml: fleet.speed_cells_s: expected a number, got 'fast'"),
    ({"map": GEN, "name": "a\nb\x1b[31m"}, "s.yaml: name: expected printable characters"),
    ({"map": GEN, "tiles": {"capacity": 0}},
     "s.yaml: tiles.capacity: expected from 1 to 1,000,000 robots, or {cells_per_robot: N}, "
     "got 0"),
    ({"map": GEN, "tiles": {"capacity": {"cells_per_robot": -2}}},
     "s.yaml: tiles.capacity.cells_per_robot: expected >= 0.001, got -2"),
    ({"map": GEN, "tiles": {"capacity": {"cells_per_robot": 1, "x": 2}}},
     "s.yaml: tiles.capacity.x: expected one of the keys cells_per_robot, got unknown key 'x'"),
    ({"map": {"generator": "warehouse", "file": "a.map"}},
     "s.yaml: map: expected exactly one of generator, file, image, got generator, file"),
    ({"map": {"generator": "warehouse", "threshold": 0.3}},
     "s.yaml: map.threshold: expected no image parameter with map.generator, got threshold"),
    # a border or shelf that leaves no room for a shelf block made a floor without shelves
    ({"map": {**GEN, "border": 9}},
     "s.yaml: map.border: expected at most 4 for a width of 20 with a shelf_length of 10 (the "
     "wall and the border on both sides), got 9"),
    ({"map": {**GEN, "shelf_length": 13}},
     "s.yaml: map.shelf_length: expected at most 12: the width of 20 less the wall and a "
     "border of 3 on both sides, got 13"),
    ({"map": {**GEN, "width": 14}},  # (the defaults: a shelf of 10 fits a border of 1)
     "s.yaml: map.border: expected at most 1 for a width of 14 with a shelf_length of 10"),
    ({"map": {**GEN, "width": 12}},  # (no border leaves room for a shelf of 10)
     "s.yaml: map.shelf_length: expected at most 8: the width of 12 less the wall and a "
     "border of 1 on both sides, got 10"),
    ({"map": {**GEN, "width": 12, "border": 1, "shelf_length": 9}},
     "s.yaml: map.shelf_length: expected at most 8: the width of 12 less the wall and a "
     "border of 1 on both sides, got 9"),
    ({"map": {"generator": "warehous"}},
     "s.yaml: map.generator: expected one of 'warehouse', got 'warehous'"),
    ({"map": GEN, "map2": 1}, "did you mean 'map'?"),
    ({}, "s.yaml: map: expected a value (this key is required), got nothing"),
    ({"mapp": GEN}, "s.yaml: map: expected a value (this key is required), got nothing (the "
     "unknown key 'mapp' beside it: a typo?)"),
    ({"map": {"generatr": "warehouse"}}, "got unknown key 'generatr' (did you mean "
     "'generator'?)"),
    ({"map": {**GEN, "connectivity": 6}}, "s.yaml: map.connectivity: expected one of 4 or 8"),
    ({"map": GEN, "planner": {"kind": "pibt"}, "tiles": {"size": 4}},
     "s.yaml: tiles.size: expected 1 for planner.kind pibt (MAPF: one joint plan at cell "
     "level), got 4"),
    ({"map": GEN, "planner": {"kind": "cbs"}, "tiles": {"size": 1, "capacity": 1},
      "tasks": {"kind": "lifelong"}},
     "s.yaml: tasks.kind: expected one_shot for planner.kind cbs"),
    ({"map": GEN, "planner": {"kind": "astr"}}, "(did you mean 'astar'?)"),
    ({"map": GEN, "tasks": {"kind": "lifelong", "stations": [[1, 2, 3]]}},
     "s.yaml: tasks.stations[0]: expected a list [x, y], got [1, 2, 3]"),
    ({"map": GEN, "tasks": {"kind": "lifelong", "stations": [[1, 2], [2]]}},
     "s.yaml: tasks.stations[1]: expected a list [x, y], got [2]"),
    ({"map": GEN, "tasks": {"kind": "lifelong", "stations": [["1e30", 1]]}},
     "s.yaml: tasks.stations[0][0]: expected an integer, got '1e30'"),
    ({"map": GEN, "tasks": {"deadline_s": 3, "deadline_slack": 2}},
     "s.yaml: tasks.deadline_slack: expected either deadline_s or deadline_slack, not both"),
    ({"map": GEN, "tasks": {"kind": "sometimes"}},
     "s.yaml: tasks.kind: expected one of 'one_shot' or 'lifelong', got 'sometimes'"),
    ({"map": GEN, "noise": {"forced_wait_prob": 2}},
     "s.yaml: noise.forced_wait_prob: expected <= 1, got 2"),
    ({"map": GEN, "noise": {"wait_s": 1e300}},
     "s.yaml: noise.wait_s: expected <= 86400, got 1e+300"),
    ({"map": GEN, "tasks": {"agents": 3}}, "s.yaml: tasks.agents: expected agents only with a "
     "scen file"),
    ({"map": {"file": "x.map", "width": 30}},
     "s.yaml: map.width: expected no generator parameter with map.file, got width"),
])
def test_errors_are_one_clear_message(data: dict, expected: str) -> None:
    assert expected in err(data)


def test_missing_map_file_is_named_with_its_path(tmp_path: Path) -> None:
    msg = err({"map": {"file": "nope.map"}}, source=str(tmp_path / "s.yaml"))
    assert msg.startswith(f"{tmp_path / 's.yaml'}: map.file: expected an existing file")
    assert str(tmp_path / "nope.map") in msg


def test_yaml_syntax_error_names_the_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nmap: {generator: warehouse\nseed: 3\n")
    with pytest.raises(ScenarioError, match=r"bad.yaml: line \d+: expected valid YAML"):
        load_scenario(bad)


def test_not_a_mapping(tmp_path: Path) -> None:
    bad = tmp_path / "list.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError,
                       match=re.escape("list.yaml: <root>: expected a mapping of keys")):
        load_scenario(bad)


def test_relative_paths_resolve_against_the_scenario_folder() -> None:
    scn = load_scenario(ROOT / "scenarios" / "movingai-warehouse.yaml")
    assert scn.map.file == (ROOT / "scenarios" / "maps" / "warehouse-10-20-10-2-1.map")
    assert scn.tasks.scen is not None and scn.tasks.scen.is_file()


def test_overrides_set_any_key_path() -> None:
    scn = load_scenario(ROOT / "scenarios" / "demo.yaml",
                        ["fleet.robots=12", "noise.forced_wait_prob=1e-2", "tiles.size=2"])
    assert (scn.fleet.robots, scn.noise.forced_wait_prob, scn.tiles.size) == (12, 0.01, 2)
    with pytest.raises(ScenarioError, match=re.escape("fleet.robots: expected >= 1, got 0")):
        load_scenario(ROOT / "scenarios" / "demo.yaml", ["fleet.robots=0"])
    # a path of keys only: a list is set whole (an index was read as a key, and the message
    # then named the section: "unknown key 'tasks' (did you mean 'tasks'?)")
    for bad in ("tasks.stations[0]=[1, 2]", "tasks..kind=lifelong"):
        with pytest.raises(ScenarioError, match=re.escape(
                f"{bad.partition('=')[0]}: expected a path of keys (a list is set whole")):
            load_scenario(ROOT / "scenarios" / "lifelong.yaml", [bad])


def test_config_is_frozen() -> None:
    scn = load_scenario(ROOT / "scenarios" / "lifelong.yaml")
    with pytest.raises(Exception):  # noqa: B017 - pydantic's frozen-instance error
        scn.fleet.robots = 3  # type: ignore[misc]


@pytest.mark.parametrize("name", sorted(f.name for f in (ROOT / "scenarios").glob("*.yaml")))
def test_every_scenario_round_trips_through_its_data_and_yaml(tmp_path: Path, name: str) -> None:
    scn = load_scenario(ROOT / "scenarios" / name)  # generated maps, map files, .scen tasks
    assert Scenario.model_validate(scn.to_data()) == scn  # as a sweep hands a run over
    again = tmp_path / "again.yaml"
    again.write_text(scn.to_yaml())
    assert load_scenario(again) == scn


def test_a_path_set_on_the_command_line_is_relative_to_the_working_directory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from cameta_des.scenario import load_scenario

    folder = tmp_path / "scen"
    folder.mkdir()
    (folder / "s.yaml").write_text("map: {generator: warehouse}\n")
    (tmp_path / "model.pt").write_bytes(b"x")
    monkeypatch.chdir(tmp_path)
    scn = load_scenario(folder / "s.yaml", ["planner.checkpoint=model.pt"])
    assert scn.planner.checkpoint == (tmp_path / "model.pt").resolve()


@pytest.mark.parametrize(("override", "message"), [
    ("seed=-1", "seed: expected >= 0, got -1"),  # validate had accepted what run refused
    ("map.seed=-3", "map.seed: expected >= 0, got -3"),
    ("fleet.speed_cells_s=.inf", "fleet.speed_cells_s: expected a finite number, got inf"),
    ("noise.forced_wait_prob=.nan", "noise.forced_wait_prob: expected a finite number"),
    ("fleet.robots=true", "fleet.robots: expected a number, not true or false (YAML reads "
     "on, off, yes and no so: quote it), got true"),
    ("tiles.capacity=false", "tiles.capacity: expected a number, not true or false"),
    ("planner.kind=on", "planner.kind: expected a string, not true or false"),  # (a number?)
    ("name=", "name: expected a string"),
    ("tasks.kind=lifelong", None),
])
def test_values_that_are_no_numbers_or_seeds_are_refused(override: str,
                                                          message: str | None) -> None:
    demo = ROOT / "scenarios" / "demo.yaml"
    if message is None:
        assert load_scenario(demo, [override, "tasks.stations=random"]).tasks.kind == "lifelong"
        return
    with pytest.raises(ScenarioError, match=re.escape(message)):
        load_scenario(demo, [override])


def test_a_lifelong_task_rate_past_what_a_run_can_hold_is_refused() -> None:
    life = ROOT / "scenarios" / "lifelong.yaml"
    with pytest.raises(ScenarioError, match=re.escape(
            "tasks.rate_per_s: expected at most 1,000,000 tasks in duration_s (rate_per_s x "
            "duration_s), got 1e+09 a second x 600 s = 6e+11 tasks")):
        load_scenario(life, ["tasks.rate_per_s=1e9"])
    assert load_scenario(life, ["tasks.rate_per_s=1000"]).tasks.rate_per_s == 1000


def test_a_map_that_is_a_folder_or_a_fifo_is_named_so(tmp_path: Path) -> None:
    fifo = tmp_path / "f.map"
    os.mkfifo(fifo)
    for path, why in [(tmp_path, "is a folder"), (fifo, "is a device, FIFO or socket"),
                      (tmp_path / "none.map", "does not exist")]:
        with pytest.raises(ScenarioError, match=f"map.file: expected an existing file, got "
                                                f".* {why}"):
            scenario_from_dict({"map": {"file": str(path)}})


def test_errors_keep_their_parts_through_a_worker_process() -> None:
    """A worker hands an error back pickled: it comes back whole (before, rebuilding a
    ScenarioError from its message failed in the pool's thread, and the command hung)."""
    import pickle

    from cameta_des.errors import MapError, ScenarioError

    for exc in (ScenarioError("s.yaml", "noise.forced_wait_prob", "<= 1", 5.0),
                MapError("m.map", "a line too short", line=7)):
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is type(exc) and str(back) == str(exc)


def test_an_override_that_replaces_the_mapping_of_an_earlier_one_is_refused() -> None:
    """``--set noise.forced_wait_prob=0.5 --set noise={wait_s: 3}``: the second wiped the
    first without a word (the probability became the default); the other order refines."""
    base = {"name": "o", "map": {"generator": "warehouse", "width": 30, "height": 20}}
    with pytest.raises(ScenarioError, match=r"noise: expected a key that keeps "
                                            r"noise.forced_wait_prob set before it"):
        scenario_from_dict(base, overrides=["noise.forced_wait_prob=0.5", "noise={wait_s: 3}"])
    s = scenario_from_dict(base, overrides=["noise={wait_s: 3}", "noise.forced_wait_prob=0.5"])
    assert s.noise.forced_wait_prob == 0.5 and s.noise.wait_s == 3.0
