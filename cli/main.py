"""``cameta-des``: the entry point. The commands live by family beside it (runs, checks, logs,
lab, sweeps, benches); here, user errors become one line and exit 2, signals their exit
codes, and nothing prints a traceback."""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import sys
import traceback
from typing import Any, NoReturn

import typer

from cameta_des.outputs import FULL

from . import benches, checks, lab, logs, runs, sweeps  # noqa: F401  (they add their commands)
from .common import EXIT_INTERNAL, EXIT_USER, app, stop_signals


def _signalled(code: int) -> NoReturn:
    """Exit at once after a signal stopped a command (its log and summary are written): the
    exit handlers run, the interpreter's teardown does not (with PyTorch loaded it takes a
    second or more, and the signal is to take effect within one)."""
    import atexit

    sys.stdout.flush()
    sys.stderr.flush()
    atexit._run_exitfuncs()
    os._exit(code)


MIN_COLUMNS = 60  # the narrowest output is drawn for (a narrower terminal wraps it)


def _width() -> int:
    """The terminal's width as rich takes it: ``COLUMNS``, else the terminal's, else 80."""
    value = os.environ.get("COLUMNS")
    if value is not None:
        return int(value)
    try:
        return os.get_terminal_size(sys.stdout.fileno()).columns or 80
    except (OSError, ValueError):
        return 80


def main() -> None:
    """Entry point: user errors are one line and exit 2; nothing prints a traceback."""
    from rich.console import Console

    from cameta_des.errors import UserError

    Console.on_broken_pipe = _broken_pipe  # type: ignore[method-assign]
    _on_a_terminal()
    for name in ("COLUMNS", "LINES"):  # (0 or junk: rich printed nothing at all)
        value = os.environ.get(name)
        if value is not None and not (value.isdigit() and int(value) > 0):
            del os.environ[name]
    if _width() < MIN_COLUMNS:  # (narrower, rich's tables and help are a letter a line)
        os.environ["COLUMNS"] = str(MIN_COLUMNS)
    for stream in (sys.stdout, sys.stderr):  # (an ASCII terminal: names it cannot show escaped)
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(errors="backslashreplace")
    interrupted: list[int] = []

    def on_interrupt(signum: int, frame: Any) -> None:  # as Python's own, but remembered
        interrupted.append(signum)
        raise KeyboardInterrupt

    # SIGTERM and a hang-up as Ctrl-C (their default ended a command without a word); the
    # commands that stop cleanly replace these; an ignored hang-up stays ignored (nohup)
    for sig in stop_signals():
        if signal.getsignal(sig) in (signal.default_int_handler, signal.SIG_DFL,
                                     signal.SIG_IGN):
            signal.signal(sig, on_interrupt)
    try:
        code = app(prog_name="cameta-des", standalone_mode=False)  # (typer.Exit codes returned)
        if interrupted and code == 130:  # (typer ends a KeyboardInterrupt so, silently)
            _say("cameta-des: stopped by a signal")
            code = 128 + interrupted[0]
        if isinstance(code, int) and code > 128:
            _signalled(code)
        sys.exit(code if isinstance(code, int) else 0)
    except UserError as exc:
        _say(f"cameta-des: {exc}")
        sys.exit(EXIT_USER)
    except typer.Exit as exc:
        if exc.exit_code > 128:
            _signalled(exc.exit_code)
        sys.exit(exc.exit_code)
    except typer.Abort:
        _say("cameta-des: aborted")
        sys.exit(130)
    except KeyboardInterrupt:
        sys.exit(128 + interrupted[0] if interrupted else 130)
    except typer.TyperException as exc:  # usage errors: one line (click's are four), exit 2
        ctx = getattr(exc, "ctx", None)
        where = ctx.command_path if ctx is not None else "cameta-des"
        see = f"; see {where} -h" if ctx is not None else ""
        _say(f"{where}: {exc.format_message().rstrip('.')}{see}")
        sys.exit(exc.exit_code)
    except OSError as exc:  # a path given that cannot be read or written: bad input too
        if exc.errno == errno.EIO and exc.filename is None and _on_a_terminal():
            os._exit(128 + signal.SIGHUP)  # the terminal hung up: nothing to print to
        if exc.errno in FULL and exc.filename is None:  # (a write to an open file)
            _say(f"cameta-des: cannot write the output ({exc.strerror}); free some "
                 "space or write elsewhere")
            sys.exit(EXIT_USER)
        if exc.errno not in _PATH_ERRNOS or exc.filename is None:
            _internal(exc)
        _say(f"cameta-des: {exc.filename}: cannot read or write there ({exc.strerror})")
        sys.exit(EXIT_USER)
    except Exception as exc:
        _internal(exc)


_TERMINAL: list[bool] = []  # whether the command started writing to a terminal


def _on_a_terminal() -> bool:
    """Whether the command writes to a terminal (an I/O error there: it hung up; once it
    has, it is no terminal any more, so this is asked as the command starts)."""
    if not _TERMINAL:
        _TERMINAL.append(any(stream.isatty() for stream in (sys.stdout, sys.stderr)
                             if not stream.closed))
    return _TERMINAL[0]


def _say(text: str) -> None:
    """A line on stderr; one that cannot be written (stderr a full disk, a closed
    terminal) is dropped: the exit code still says what happened."""
    with contextlib.suppress(OSError):
        typer.echo(text, err=True)


def _broken_pipe(self: Any) -> None:
    """Piped into ``head`` (help too): the reader has what it wanted; exit 0 as ``cat`` would
    (rich exits 1)."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    raise SystemExit(0)


_PATH_ERRNOS = {errno.ENOENT, errno.EACCES, errno.EPERM, errno.EISDIR, errno.ENOTDIR,
                errno.EROFS, errno.EEXIST, errno.ENAMETOOLONG, errno.ELOOP, errno.ENXIO,
                *FULL}


def _internal(exc: Exception) -> NoReturn:
    _say(f"cameta-des: internal error: {type(exc).__name__}: {exc}")
    if os.environ.get("CAMETA_DEBUG"):
        traceback.print_exc()  # (called while ``exc`` is being handled)
    else:
        _say("(set CAMETA_DEBUG=1 for the traceback)")
    sys.exit(EXIT_INTERNAL)


if __name__ == "__main__":
    main()
