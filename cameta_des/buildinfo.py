"""What is compiled, and whether it is still true to its sources.

Python imports a compiled module in preference to its source, so after an edit the old
build would run. ``setup.py`` records a digest of every source it compiles
(``compiled-sources.json``); at import, a build whose sources changed since is not used:
the mypyc modules then all run as Python (they are one build: one stale, all stale), a
stale C kernel is not loaded (its callers fall back as they do without a compiler), and a
warning says to install again. ``CAMETA_DES_PURE_PYTHON=1`` runs no build at all. No
imports of the package here: ``setup.py`` reads this file.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import json
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

# the hot modules that setup.py compiles to C with mypyc where it can
COMPILED_MODULES = ("cameta_des.engine.robot", "cameta_des.engine.world",
                    "cameta_des.engine.clock", "cameta_des.engine.localplanner",
                    "cameta_des.engine.backoff", "cameta_des.engine.conflicts",
                    "cameta_des.engine.legs", "cameta_des.engine.retries",
                    "cameta_des.engine.rules",
                    "cameta_des.corridors", "cameta_des.engine.jointplan",
                    "cameta_des.summary", "cameta_des.delays", "cameta_des.etaerror",
                    "cameta_des.fleet", "cameta_des.batches",
                    "cameta_des.foxglove", "cameta_des.mcaplog", "cameta_des.mcapfile",
                    "cameta_des.eta.queueing", "cameta_des.eta.detour",
                    "cameta_des.planner.statedb")
# the C kernels and their sources (relative to the package), each with a fallback
KERNELS: dict[str, tuple[str, ...]] = {
    "cameta_des.eta.gru": ("eta/gru.c", "eta/vec.h"),
    "cameta_des.eta.heat": ("eta/heat.c", "eta/vec.h"),
    "cameta_des.eta.network": ("eta/network.c", "eta/vec.h"),
    "cameta_des.gridsearch": ("gridsearch.c", "heap.h"),
    "cameta_des.engine.spacetime": ("engine/spacetime.c", "heap.h"),
    "cameta_des.quickexit": ("quickexit.c",),
}
RECORD = "compiled-sources.json"  # beside this file: module -> digest of its sources
PACKAGE = Path(__file__).parent


def sources(module: str) -> tuple[str, ...]:
    """A built module's sources, relative to the package folder."""
    if module in KERNELS:
        return KERNELS[module]
    return (module.removeprefix("cameta_des.").replace(".", "/") + ".py",)


def digest(module: str, package: Path = PACKAGE) -> str:
    """The digest of a module's sources as they are now."""
    h = hashlib.sha256()
    for name in sources(module):
        h.update(name.encode() + b"\0" + (package / name).read_bytes())
    return h.hexdigest()


def record(package: Path = PACKAGE) -> None:
    """Write what is compiled now, from which sources (``setup.py``, before it builds)."""
    table = {m: digest(m, package) for m in (*COMPILED_MODULES, *KERNELS)}
    (package / RECORD).write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")


def built(module: str, package: Path = PACKAGE) -> Path | None:
    """The compiled file of ``module`` in the package, if there is one."""
    stem = package / module.removeprefix("cameta_des.").replace(".", "/")
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = stem.with_name(stem.name + suffix)
        if path.is_file():
            return path
    return None


def stale(package: Path = PACKAGE) -> list[str]:
    """The built modules whose sources changed since they were built (or with no record)."""
    try:
        table = json.loads((package / RECORD).read_text())
    except (OSError, ValueError):
        table = {}
    return [m for m in (*COMPILED_MODULES, *KERNELS)
            if built(m, package) is not None and table.get(m) != digest(m, package)]


class _NotBuilt(importlib.abc.Loader):
    """A stale kernel: not imported (its callers fall back, as without a compiler)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        raise ImportError(f"{self.name}: its build is older than its sources", name=self.name)

    def exec_module(self, module: ModuleType) -> None:  # (never reached)
        raise ImportError(self.name, name=self.name)


class _Sources(importlib.abc.MetaPathFinder):
    """Imports the given modules from their sources, never from their stale builds."""

    def __init__(self, python: Sequence[str], kernels: Sequence[str], package: Path) -> None:
        self.python, self.kernels, self.package = set(python), set(kernels), package

    def find_spec(self, fullname: str, path: Sequence[str] | None = None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        if fullname in self.kernels:
            return importlib.util.spec_from_loader(fullname, _NotBuilt(fullname))
        if fullname in self.python:
            return importlib.util.spec_from_file_location(
                fullname, self.package / sources(fullname)[0])
        return None


def guard(package: Path = PACKAGE) -> list[str]:
    """Keep stale builds from being imported (see the module's docstring); the stale
    modules, warned about once. With ``CAMETA_DES_PURE_PYTHON`` set, no build is run at all
    (what a machine without a compiler runs, from the same install)."""
    if os.environ.get("CAMETA_DES_PURE_PYTHON"):
        sys.meta_path.insert(0, _Sources(COMPILED_MODULES, list(KERNELS), package))
        return []
    old = stale(package)
    if not old:
        return []
    python = COMPILED_MODULES if set(old) & set(COMPILED_MODULES) else ()
    kernels = [m for m in old if m in KERNELS]
    sys.meta_path.insert(0, _Sources(python, kernels, package))
    names = ", ".join(sources(m)[0] for m in old)
    warnings.warn(f"cameta-des: {names} changed since compiled; running "
                  f"{'the compiled modules as Python' if python else 'without those kernels'}"
                  " until `pip install -e .` builds them again", RuntimeWarning, stacklevel=2)
    return old


__all__ = ["COMPILED_MODULES", "KERNELS", "RECORD", "built", "digest", "guard", "record",
           "sources", "stale"]
