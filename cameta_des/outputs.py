"""Output files: names made safe, outputs checked against the inputs and each other before
anything is written, a log locked while a run writes it, summaries replaced atomically."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import stat
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO

from .errors import UserError

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; a second writer is not refused there
    fcntl = None  # type: ignore[assignment]

MAX_NAME = 100  # characters of a name used in a file name (file systems allow 255 bytes)
_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+|\.{2,}")


def file_name(name: str, default: str = "scenario") -> str:
    """``name`` as one file name: letters, digits and ``._+-`` kept, anything else (a
    separator, ``..``) one ``_``; no leading dot or ``_``; at most 100 characters."""
    safe = re.sub("_+", "_", _UNSAFE.sub("_", name)).strip("._")[:MAX_NAME].rstrip("._")
    return safe or default


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (links and ``..`` resolved)."""
    return _identity(a) == _identity(b)


def _identity(path: Path) -> tuple[object, ...]:
    """The same for two paths to one file (links, ``..``, hard links). A path through a
    folder not made yet (``new/../run.yaml``) is the file it will reach once it is made."""
    real = os.path.realpath(path)
    for p in (path, real):
        try:
            st = os.stat(p)
        except (OSError, ValueError):
            continue
        return ("inode", st.st_dev, st.st_ino)
    return ("path", real)


def check_outputs(outputs: Mapping[str, Path | None], inputs: Iterable[Path | None]) -> None:
    """Refuse, before anything is opened, an output that is a folder or a special file, is
    one of the run's inputs, or is the same file as another output. ``outputs`` maps how
    each output was given (``--out``, ``--summary``, ...) to its path."""
    given = {_identity(p): p for p in inputs if p is not None}
    seen: dict[tuple[object, ...], str] = {}
    for flag, path in outputs.items():
        if path is None:
            continue
        check_place(flag, path)
        try:
            mode = path.stat().st_mode
        except OSError:
            mode = None
        if mode is not None and stat.S_ISDIR(mode):
            raise UserError(f"{flag} {path}: expected a file to write, found a folder")
        if mode is not None and not stat.S_ISREG(mode):
            raise UserError(f"{flag} {path}: expected a regular file to write, found a "
                            "device, FIFO or socket")
        if mode is not None and not os.access(path, os.W_OK):  # (replaced whole, it would be)
            raise UserError(f"{flag} {path}: a file its permissions keep from being written; "
                            "give another path")
        key = _identity(path)
        if key in given:
            raise UserError(f"{flag} {path}: that is an input of this run ({given[key]}); "
                            "give another path")
        if key in seen:
            raise UserError(f"{flag} {path}: the same file as {seen[key]}; give another path")
        seen[key] = f"{flag} {path}" if not flag.startswith("the ") else flag


# a file's hidden companions (".NAME.lock", ".NAME.<12 hex>.tmp") must fit the name limit too
_COMPANION = len(".") + len(".000000000000.tmp")


def check_place(flag: str, path: Path) -> None:
    """Refuse an output whose folders cannot be made (a file stands where one would be) or
    whose name is longer than the file system takes (with room for its hidden companions)."""
    limit = 255
    with contextlib.suppress(OSError, AttributeError, ValueError):
        limit = os.pathconf(next((p for p in path.absolute().parents if p.is_dir()), "/"),
                            "PC_NAME_MAX")
    parts = [(p, limit) for p in path.parent.parts] + [(path.name, limit - _COMPANION)]
    for part, most in parts:
        if len(os.fsencode(part)) > most:
            raise UserError(f"{flag} {path}: the name {part[:40]}… is "
                            f"{len(os.fsencode(part))} bytes long; this file system takes "
                            f"at most {most} there")
    for folder in reversed(path.parents):
        if folder.exists() and not folder.is_dir():
            raise UserError(f"{flag} {path}: {folder} is a file, not a folder; give another "
                            "path")


def check_replaceable(flag: str, path: Path | None, magic: bytes, what: str) -> None:
    """Refuse an existing file at ``path`` that does not start with ``magic`` (is not
    ``what``, the kind of file the output is): the user's other file is never replaced."""
    if path is None or not path.is_file():
        return
    with open(path, "rb") as f:
        head = f.read(len(magic))
    if head and head != magic:
        raise UserError(f"{flag} {path}: an existing file that is not {what}; give another "
                        "path, or remove it first")


def check_folder(flag: str, path: Path, inputs: Iterable[Path | None] = ()) -> None:
    """Refuse, before anything is written, an output folder that is a file (an input or any
    other), a device, FIFO or socket, or one of ``inputs``."""
    check_place(flag, path)
    try:
        mode = path.stat().st_mode
    except OSError:
        return  # made when written (a file in its way is named then)
    if stat.S_ISDIR(mode):
        given = {_identity(p): p for p in inputs if p is not None}
        if _identity(path) in given:
            raise UserError(f"{flag} {path}: that is an input of this run "
                            f"({given[_identity(path)]}); give another folder")
        return
    found = "a file" if stat.S_ISREG(mode) else "a device, FIFO or socket"
    raise UserError(f"{flag} {path}: expected a folder to write into, found {found}")


LOCK = ".lock"  # the file in a folder that a writer of the folder holds locked


def make_folder(folder: Path, flag: str | None, given: Path | None = None) -> None:
    """Make ``folder`` (and its parents) for an output; one that cannot be made is said of
    the output and its flag (``given``: the output, when ``folder`` is its parent)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        what = f"{flag} {given or folder}" if flag else str(given or folder)
        why = (": a link that leads nowhere or in a loop is in its way"  # (EEXIST)
               if isinstance(exc, FileExistsError) else f" ({exc.strerror})")
        raise UserError(f"{what}: cannot make the folder {folder}{why}; give another "
                        "path") from None


def _open_beside(companion: Path, path: Path, flag: str | None, flags: int) -> int:
    """Open a hidden companion of ``path`` (its lock, its temporary); a folder it cannot be
    made in is said of ``path`` and its flag, not of the hidden file."""
    try:
        return os.open(companion, flags, 0o666)
    except FileExistsError:
        raise
    except OSError as exc:
        given = f"{flag} {path}" if flag else str(path)
        raise UserError(f"{given}: cannot write there ({exc.strerror})") from None


def lock_folder(folder: Path, flag: str, who: str = "run") -> IO[bytes]:
    """An exclusive lock on ``folder`` (on its ``.lock`` file), held until the file returned is
    closed or the process ends: a second writer is refused with the flag's name; a killed
    writer's lock goes with it (``flock``), so a lock file left behind blocks nothing."""
    make_folder(folder, flag)
    fd = _open_beside(folder / LOCK, folder, flag, os.O_WRONLY | os.O_CREAT)
    if fcntl is not None:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise UserError(f"{flag} {folder}: another {who} is writing into this folder; "
                            f"wait for it to end or give another {flag}") from None
    return os.fdopen(fd, "wb")


def _lock_file(fd: int, path: Path, flag: str) -> None:
    """An exclusive lock on the open file ``fd`` for the writer of ``path``, or the second
    writer is refused with the flag's name."""
    if fcntl is not None:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(f"{flag} {path}: another run is writing this file; wait for it "
                            f"to end or give another {flag}") from None


def being_written(path: Path) -> bool:
    """Whether a run holds ``path`` locked for writing now (a live log)."""
    if fcntl is None:  # (no locks without fcntl)
        return False  # type: ignore[unreachable]
    try:
        with open(path, "rb") as f:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    return False


def open_locked(path: Path, flag: str) -> IO[bytes]:
    """``path`` opened for writing under an exclusive lock, held until the file is closed
    (or the process ends). The file is emptied only once the lock is held: a second run
    given the same path is refused and leaves the first run's file as it is."""
    make_folder(path.parent, flag, path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o666)
    try:
        _lock_file(fd, path, flag)
        os.ftruncate(fd, 0)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "wb")


@contextlib.contextmanager
def locked_target(path: Path, flag: str) -> Iterator[None]:
    """Hold ``path`` for one writer while the block runs (a file written whole at the end, as
    :func:`write_atomic` does, not kept open): a second run given it meanwhile is refused with
    the flag's name. The lock is a hidden file beside it (``.NAME.lock``), removed after; one
    left by a killed run blocks nothing."""
    if not path.parent.is_dir():  # (made by the run's own writes, which say what is wrong)
        yield
        return
    lock = path.parent / f".{path.name}{LOCK}"
    fd = _open_beside(lock, path, flag, os.O_WRONLY | os.O_CREAT)
    try:
        _lock_file(fd, path, flag)
        try:
            yield
        finally:
            lock.unlink(missing_ok=True)
    finally:
        os.close(fd)


FULL = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}  # a full disk or quota: the user's to fix


@contextlib.contextmanager
def writing(path: Path, flag: str | None = None) -> Iterator[None]:
    """Writes to ``path`` in the block; a full disk (or quota) is named with the file and
    the flag that gave it (a :class:`UserError`, exit 2)."""
    try:
        yield
    except OSError as exc:
        if exc.errno not in FULL:
            raise
        what = f"{flag} {path}" if flag else str(path)
        raise UserError(f"{what}: cannot write it ({exc.strerror}); free some space or write "
                        "elsewhere") from None


def followed(path: Path) -> Path:
    """A path the user gave, with its links followed (dangling ones too): written as ``open``
    would write it, the link kept."""
    return Path(os.path.realpath(path))


def save_atomic(path: Path, save: Callable[[Path], object], flag: str | None = None) -> None:
    """``save(temporary)`` writes the file, then it replaces ``path``: a reader, a run killed
    meanwhile or a full disk leaves the old file or the new one, never half of it. A link at
    ``path`` is replaced, never written through (a folder's files, named by the tool, lead
    nowhere else); a link the user names is resolved by the caller (:func:`followed`)."""
    make_folder(path.parent, flag, path)
    while True:  # (made as open() makes files: the umask's permissions, not mkstemp's 0600)
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        with contextlib.suppress(FileExistsError):
            os.close(_open_beside(tmp, path, flag, os.O_WRONLY | os.O_CREAT | os.O_EXCL))
            break
    try:
        with writing(path, flag):
            save(tmp)
            os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: Path, text: str | bytes, flag: str | None = None) -> None:
    """Write ``text`` to ``path`` whole (:func:`save_atomic`)."""
    if isinstance(text, str):
        save_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), flag)
    else:
        save_atomic(path, lambda tmp: tmp.write_bytes(text), flag)


__all__ = [
    "LOCK",
    "MAX_NAME",
    "being_written",
    "check_folder",
    "check_outputs",
    "check_place",
    "check_replaceable",
    "file_name",
    "followed",
    "lock_folder",
    "locked_target",
    "make_folder",
    "open_locked",
    "same_file",
    "save_atomic",
    "write_atomic",
    "writing",
]
