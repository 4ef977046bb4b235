"""YAML within limits: aliases, nesting, string length, size and duplicate keys."""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import pytest

from cameta_des.errors import ScenarioError
from cameta_des.scenario import load_scenario
from cameta_des.yamlfile import MAX_BYTES, load_text

HEAD = "map: {generator: warehouse}\n"


def _refused(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    t0 = time.monotonic()
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)
    assert time.monotonic() - t0 < 5.0  # refused, not worked through


def test_an_alias_bomb_is_refused_before_it_is_expanded(tmp_path: Path) -> None:
    text = HEAD + "x0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n"
    for i in range(1, 12):  # 9 ** 12 values once expanded
        text += f"x{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n"
    _refused(tmp_path, text, "line 8: expected at most 1,000,000 values with its aliases")


def test_aliases_within_the_limit_still_work(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("map: &m {generator: warehouse, width: 40}\nfleet: {robots: 4}\n"
                    "name: &n alias\n")
    assert load_scenario(path).map.width == 40
    assert load_text("a: &x [1, 2]\nb: *x\n", None) == {"a": [1, 2], "b": [1, 2]}


def test_a_recursive_alias_is_refused(tmp_path: Path) -> None:
    _refused(tmp_path, HEAD + "x: &a [*a]\n", "line 2: expected no alias inside its own anchor")


def test_deep_nesting_is_refused(tmp_path: Path) -> None:
    _refused(tmp_path, HEAD + "x: " + "[" * 5000 + "]" * 5000 + "\n",
             "line 2: expected nesting at most 64 deep")


def test_a_key_given_twice_is_refused(tmp_path: Path) -> None:
    _refused(tmp_path, HEAD + "fleet: {robots: 3}\nfleet: {robots: 5}\n",
             "line 3: expected each key once in a mapping, got 'fleet' given twice")
    _refused(tmp_path, HEAD + "fleet: {robots: 3, robots: 5}\n", "'robots' given twice")


def test_an_integer_with_a_leading_zero_is_refused_not_read_as_octal(tmp_path: Path) -> None:
    _refused(tmp_path, HEAD + "fleet: {robots: 017}\n", "line 2: expected a number without a "
             r"leading 0, got 017 \(YAML reads it as the octal number 15")
    assert load_text("a: [0, 10, 0x1f, '017', 0.5, 09.5, -0, '1:30', a:b]", None) == {
        "a": [0, 10, 31, "017", 0.5, 9.5, 0, "1:30", "a:b"]}
    _refused(tmp_path, HEAD + "fleet: {robots: 1:30}\n", "line 2: expected a number without "
             r"':', got 1:30 \(YAML reads it as 90, in base 60")
    _refused(tmp_path, HEAD + "noise: {forced_wait_prob: 1:0.5}\n", "base 60")


def test_a_limit_met_in_a_set_value_names_the_set_not_a_line(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(HEAD)
    for item, message in (("fleet={robots: 1, robots: 2}", "'robots' given twice"),
                          ("fleet.robots=017", "octal"), ("name=&a [*a]", "recursive")):
        with pytest.raises(ScenarioError, match=message) as err:
            load_scenario(path, [item])
        assert err.value.path == f"{item.partition('=')[0]} (--set)"


def test_a_very_long_value_is_refused_in_one_short_line(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(HEAD + "name: " + "x" * 200_000 + "\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert "expected a value of at most 100,000 characters, got 200,000" in str(err.value)
    path.write_text(HEAD + "name: " + "x" * 5000 + "\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert "name: expected a string of at most 100 characters" in message
    assert len(message) < 400 and "(5,000 characters)" in message  # the name's own
    path.write_text(HEAD + "k" * 100_000 + ": 1\n")  # a key past YAML's limit for one
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert "a line of 100,003 characters: a key is at most 1,024 long" in str(err.value)


def test_a_huge_file_or_one_that_is_not_a_file_is_refused_unread(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(MAX_BYTES + 1)  # sparse: nothing to read is written
    with pytest.raises(ScenarioError, match="expected a scenario file of at most 10 MiB"):
        load_scenario(big)
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # reading it would block for ever
    with pytest.raises(ScenarioError, match="a folder or special file"):
        load_scenario(fifo)
    with pytest.raises(ScenarioError, match=re.escape("<file>: expected an existing scenario")):
        load_scenario(tmp_path)
