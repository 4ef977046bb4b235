"""What every command shares: the typer app (help in words), the floor options, the
limits, and how a command fails (one line, exit 2)."""

from __future__ import annotations

import json
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, NoReturn, overload

import typer
from typer.core import TyperCommand, TyperGroup, TyperOption
from typer.models import CommandFunctionType

# help placeholders in words, not Python types (<bool>, <list[str]>): a flag takes none
_PLACEHOLDERS = {"int": "INTEGER", "float": "NUMBER", "str": "TEXT", "path": "PATH"}


def _placeholders(params: list[Any], ctx: Any) -> list[Any]:
    """Options' placeholders INTEGER, NUMBER, TEXT, PATH (or the option's own ``metavar``);
    flags have none, choices are listed."""
    for p in params:
        if isinstance(p, TyperOption) and p.metavar is None:
            if p.is_flag:
                p.metavar = ""
                if p.default is False:  # off unless given: no --no-X to list
                    p.secondary_opts, p.show_default = [], False
            elif not p.type_descriptor.is_choice:
                label = p.display_type(ctx).strip("<>").removesuffix(" range")
                label = label.removeprefix("list[").removesuffix("]")
                p.metavar = _PLACEHOLDERS.get(label, label.upper())
    return params


class _Command(TyperCommand):
    def get_params(self, ctx: Any) -> list[Any]:
        return _placeholders(super().get_params(ctx), ctx)

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)
        except typer.TyperException as exc:  # (the parser's own lack the command: name it)
            if hasattr(exc, "ctx") and exc.ctx is None:
                exc.ctx = ctx
            raise


# the commands in the order a user meets them (help lists them so)
ORDER = ("run", "replay", "why", "dataset", "train", "eval", "validate", "sweep", "report",
         "map", "inspect", "bench")


class _Group(TyperGroup):
    def get_params(self, ctx: Any) -> list[Any]:
        return _placeholders(super().get_params(ctx), ctx)

    def list_commands(self, ctx: Any) -> list[str]:
        names = super().list_commands(ctx)
        return sorted(names, key=lambda n: ORDER.index(n) if n in ORDER else len(ORDER))


class _Typer(typer.Typer):
    """Help placeholders in words on every command; ``-h`` as well as ``--help``."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault("context_settings", {"help_option_names": ["-h", "--help"]})
        super().__init__(cls=_Group, **kwargs)

    def command(self, *args: Any, **kwargs: Any
                ) -> Callable[[CommandFunctionType], CommandFunctionType]:
        kwargs.setdefault("cls", _Command)
        return super().command(*args, **kwargs)


app = _Typer(add_completion=False, no_args_is_help=True,
             help="Discrete-event simulation of warehouse robot fleets (CAMETA).")
bench_app = _Typer(no_args_is_help=True, help="Measure speed and cost.")
app.add_typer(bench_app, name="bench")


def _version(value: bool) -> None:
    if value:
        from cameta_des import __version__

        typer.echo(f"cameta-des {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[bool, typer.Option(
        "--version", is_eager=True, callback=_version,
        help="Print the version and exit.")] = False,
) -> None:
    """Discrete-event simulation of warehouse robot fleets (CAMETA)."""

EXIT_USER, EXIT_GRIDLOCK, EXIT_INTERNAL = 2, 3, 1
MAX_DATASET_MAPS = 100_000
MAX_MAP_SIDE = 4096  # (as gridmap.MAX_SIDE)
MAX_SEED = 2**32 - 1  # (as scenario.MAX_SEED: the CLI imports the library late)


# the floor that dataset and eval simulate on (eta.data.Resolution)
TileSize = Annotated[int, typer.Option(
    "--tile-size", min=1, max=64, help="Tile side in cells (1: cell level).")]
Capacity = Annotated[int | None, typer.Option(
    min=1, help="Robots a floor node admits (default: one a free cell).")]
Connectivity = Annotated[int, typer.Option(help="4 or 8 (diagonal moves).")]


def _resolution(tile_size: int, capacity: int | None, connectivity: int) -> Any:
    from cameta_des.eta.data import Resolution

    if connectivity not in (4, 8):
        _fail(f"--connectivity: expected 4 or 8, got {connectivity}")
    return Resolution(tile_size, capacity, connectivity)


def _fail(message: str, code: int = EXIT_USER) -> NoReturn:
    typer.echo(f"cameta-des: {message}", err=True)
    raise typer.Exit(code)


@overload
def _file_out(flag: str, given: str) -> Path:
    ...


@overload
def _file_out(flag: str, given: str | None) -> Path | None:
    ...


def _file_out(flag: str, given: str | None) -> Path | None:
    """A file output given on the command line; one ending in a separator (a folder) is
    refused (``Path`` would drop the separator and write a file of the folder's name)."""
    if given is None:
        return None
    if not given:
        _fail(f"{flag}: expected a file name, got ''")
    if given.endswith(("/", os.sep)) or not Path(given).name:
        _fail(f"{flag} {given}: expected a file name, got a folder")
    if given == "-":  # (no output goes to stdout: a file named "-" was made)
        _fail(f"{flag} -: expected a file name (this output is a file, not standard output)")
    odd = next((c for c in given if ord(c) < 32 or ord(c) == 127), None)
    if odd is not None:
        _fail(f"{flag} {given!r}: expected a file name without control characters, found "
              f"{odd!r}")
    from cameta_des.paths import reached

    return reached(Path(given))


# the terminal closed (not on Windows): stopped as SIGTERM
_HUP = (signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ()


def stop_signals() -> tuple[int, ...]:
    """The signals that stop a command: SIGINT and SIGTERM always (a script's ``cmd &``
    starts with SIGINT ignored, and a ``kill -INT`` is still meant), a hang-up unless it is
    ignored (``nohup``: the command is to outlive its terminal)."""
    hup = tuple(s for s in _HUP if signal.getsignal(s) is not signal.SIG_IGN)
    return (signal.SIGINT, signal.SIGTERM, *hup)


def _int_list(text: str, name: str) -> list[int]:
    """Distinct positive integers, comma-separated (each names its own runs and files)."""
    items = text.split(",")
    try:
        values = [int(v) for v in items]
    except ValueError:
        _fail(f"{name}: expected comma-separated integers, found {text!r}")
    if not values or any(v <= 0 for v in values):
        _fail(f"{name}: expected positive integers, found {text!r}")
    if len(set(values)) < len(values):
        twice = next(v for v in values if values.count(v) > 1)
        _fail(f"{name}: expected distinct values, found {twice} twice in {text!r}")
    return values


def _warn_caveats(scn: Any) -> None:
    from cameta_des.planner.agent import caveats

    for line in caveats(scn):
        typer.echo(f"cameta-des: warning: {line}", err=True)


def _stderr_console() -> Any:
    from rich.console import Console

    return Console(stderr=True)


def _figures(title: str, figures: dict[str, Any], json_out: bool) -> None:
    if json_out:
        sys.stdout.write(json.dumps(figures, indent=2) + "\n")
    else:
        _print_table(title, figures)


def _print_table(title: str, figures: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title, show_header=False)
    table.add_column("figure", style="bold")
    table.add_column("value", justify="right")
    for k, v in figures.items():
        table.add_row(k, f"{v:,.3f}" if isinstance(v, float) else str(v))
    Console().print(table)
