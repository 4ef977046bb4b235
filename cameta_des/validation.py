"""Pydantic's validation errors as one clear error: the YAML path, what was expected (in
the messages' words), what was found, and the nearest key for a typo."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, get_args

from pydantic import BaseModel, ValidationError

from .errors import ScenarioError, did_you_mean, raw


def _model_at(root: type[BaseModel], loc: Sequence[object]) -> type[BaseModel]:
    """The section (model) a pydantic error location's last key lies in (union members by
    their tags; a key holding one model, that model)."""
    model = root
    choices: list[type[BaseModel]] = []  # the models the last key may hold
    for part in loc:
        field = model.model_fields.get(part) if isinstance(part, str) else None
        if field is not None:
            choices = _models_in(field.annotation)
            if len(choices) == 1:
                model = choices[0]
        elif is_union_tag(part):
            model = next((m for m in choices if m.__name__ == part), model)
    return model


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The models an annotation holds (itself, a union's or a list's members)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in get_args(annotation) for m in _models_in(a)]


def scenario_error(exc: ValidationError, source: str | Path | None,
                   root: type[BaseModel]) -> ScenarioError:
    """The first pydantic error of validating ``root`` as one clear ScenarioError."""
    errors = exc.errors()
    # prefer the most specific error of a union: one inside the member whose shape the value
    # has (tasks.stations: a list, wrong within), else not a plain type mismatch
    err = min(errors, key=lambda e: (-_inside_member(e["loc"]),
                                     e["type"] in ("int_type", "int_parsing", "model_type"),
                                     -len(e["loc"])))
    loc = [p for p in err["loc"] if not is_union_tag(p)]
    where = _dotted(loc)
    kind, ctx, found = err["type"], err.get("ctx") or {}, err.get("input")
    if kind == "extra_forbidden":
        model = _model_at(root, err["loc"][:-1])
        hint = did_you_mean(str(loc[-1]), model.model_fields)
        known = ", ".join(model.model_fields)
        return ScenarioError(source, where, f"one of the keys {known}",
                             raw(f"unknown key {loc[-1]!r}"), hint)
    if kind == "missing" and loc and isinstance(loc[-1], int):  # a pair given one number
        return ScenarioError(source, _dotted(loc[:-1]), "a list [x, y]", found)
    if kind == "missing":  # (an unknown key beside it may be its typo)
        typos = [str(e["loc"][-1]) for e in errors if e["type"] == "extra_forbidden"
                 and e["loc"][:-1] == err["loc"][:-1]
                 and did_you_mean(str(e["loc"][-1]), [str(loc[-1])])]
        hint = f"the unknown key {typos[0]!r} beside it: a typo?" if typos else ""
        return ScenarioError(source, where, "a value (this key is required)", raw("nothing"),
                             hint)
    if kind == "value_error":
        msg = str(ctx.get("error", err["msg"]))
        sub, _, rest = msg.partition("|")
        expected, _, got = rest.partition("|")
        return ScenarioError(source, _dotted([*loc, sub] if sub else loc), expected,
                             raw(got) if got else None)
    return ScenarioError(source, where, expected_of(kind, ctx, err["msg"]),
                         raw("nothing (null)") if found is None else found)


def _inside_member(loc: Sequence[object]) -> int:
    """How deep an error lies inside the union member its location names (0: none)."""
    tags = [i for i, part in enumerate(loc) if is_union_tag(part)]
    return len(loc) - tags[-1] - 1 if tags else 0


def _dotted(loc: Sequence[object]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def is_union_tag(part: object) -> bool:
    """Whether a pydantic error location's part names a union's member, not a key."""
    return isinstance(part, str) and (part in ("int", "CellsPerRobot") or "[" in part
                                      or part.startswith("function-"))


def _g(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def expected_of(kind: str, ctx: dict[str, Any], msg: str) -> str:
    """What a pydantic error of type ``kind`` expected, in the messages' words."""
    table: dict[str, Callable[[], str]] = {
        "greater_than": lambda: f"> {_g(ctx.get('gt'))}",
        "greater_than_equal": lambda: f">= {_g(ctx.get('ge'))}",
        "less_than": lambda: f"< {_g(ctx.get('lt'))}",
        "less_than_equal": lambda: f"<= {_g(ctx.get('le'))}",
        "int_parsing": lambda: "an integer",
        "int_type": lambda: "an integer",
        "int_from_float": lambda: "an integer",
        "float_parsing": lambda: "a number",
        "float_type": lambda: "a number",
        "bool_parsing": lambda: "true or false",
        "bool_type": lambda: "true or false",
        "string_type": lambda: "a string",
        "literal_error": lambda: f"one of {ctx.get('expected')}",
        "model_type": lambda: "a mapping of keys",
        "dict_type": lambda: "a mapping of keys",
        "list_type": lambda: "a list",
        "tuple_type": lambda: "a list [x, y]",
        "too_short": lambda: "a list [x, y]",
        "too_long": lambda: "a list [x, y]",
        "path_type": lambda: "a file path",
        "finite_number": lambda: "a finite number",
        "string_too_short": lambda: "a non-empty string",
        "string_too_long": lambda: f"a string of at most {ctx.get('max_length')} characters",
    }
    if kind in table:
        return table[kind]()
    return msg.removeprefix("Input should be ").removeprefix("Value error, ")


__all__ = ["expected_of", "is_union_tag", "scenario_error"]
