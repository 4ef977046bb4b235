"""The exception hierarchy: one base, each error builds its own message."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path

MAX_FOUND = 120  # characters of a found value quoted in a message
COMMAND_LINE = "<command line>"  # the source named for what flags and --set give


class CametaError(Exception):
    """Base of every error the library raises on purpose."""


class UserError(CametaError):
    """Bad input from the user: the CLI prints the message and exits with code 2."""


class ScenarioError(UserError):
    """A scenario (or override) that does not validate.

    The message names the file, the YAML path, what was expected and what was found.
    """

    def __init__(
        self,
        source: str | Path | None,
        path: str,
        expected: str,
        found: object = None,
        hint: str = "",
    ) -> None:
        self.source = str(source) if source is not None else "<scenario>"
        self.path = path or "<root>"
        self.expected = expected
        self.found = found
        self.hint = hint
        msg = f"{self.source}: {self.path}: expected {expected}"
        if found is not None:
            text = f"{found!r}" if not isinstance(found, _Raw) else f"{found}"
            if len(text) > MAX_FOUND:  # one line, whatever was given (its own length)
                size = len(found) if isinstance(found, str) else len(text)
                text = f"{text[:MAX_FOUND]}… ({size:,} characters)"
            msg += f", got {' '.join(text.split())}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:
        # rebuilt from its parts (a worker process hands it back pickled)
        return type(self), (self.source, self.path, self.expected, self.found, self.hint)


class _Raw(str):
    """A 'found' value printed as is (not repr'd)."""


def raw(text: str) -> _Raw:
    """Mark a found-value to be printed without quotes."""
    return _Raw(text)


class MapError(UserError):
    """A map or scenario (.map/.scen/image) file that cannot be used."""

    def __init__(self, source: str | Path, problem: str, line: int | None = None) -> None:
        self.source = str(source)
        self.line = line
        self.problem = problem
        where = f"{self.source}:{line}" if line is not None else self.source
        super().__init__(f"{where}: {problem}")

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:
        return type(self), (self.source, self.problem, self.line)


class TaskError(UserError):
    """Tasks that cannot be run on the map (unreachable goals, starts on walls, ...)."""


class KeyedTaskError(TaskError):
    """Tasks that cannot be run, named by the scenario's keys (the CLI adds the scenario
    file's name)."""


class PlacementError(KeyedTaskError):
    """More robots than the floor holds at once."""


def quoted(text: str, limit: int = 80) -> str:
    """``text`` as a message quotes what it found: its repr, cut after ``limit`` characters
    (a file's one line may be megabytes)."""
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text):,} characters)"


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """A "did you mean ...?" hint for ``word`` among ``choices`` (empty if nothing is close)."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}?" if close else ""


__all__ = [
    "COMMAND_LINE",
    "CametaError",
    "KeyedTaskError",
    "MapError",
    "PlacementError",
    "ScenarioError",
    "TaskError",
    "UserError",
    "did_you_mean",
    "quoted",
    "raw",
]
