"""Builds the hot modules to C with mypyc, and the ETA model's inference kernels (C), where
it can (pure Python and PyTorch operations otherwise)."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

METADATA_ONLY = {"egg_info", "dist_info", "sdist"}
# the lists of what is compiled, and the record of the sources built (read without importing
# the package, whose dependencies need not be installed yet)
_spec = importlib.util.spec_from_file_location("buildinfo", "cameta_des/buildinfo.py")
assert _spec is not None and _spec.loader is not None
buildinfo = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(buildinfo)
COMPILED = buildinfo.COMPILED_MODULES


def _kernel(name: str, flags: list[str]) -> Extension:
    files = [f"cameta_des/{f}" for f in buildinfo.KERNELS[name]]
    return Extension(name, files[:1], depends=files[1:], extra_compile_args=flags)


# the ETA model's inference kernels, written in C (cameta_des/eta/gru.c, heat.c, network.c):
# the flags let their loops vectorize (no traps, no errno: as PyTorch is built); the results
# are the same
WIN = sys.platform == "win32"
FLAGS = [] if WIN else ["-O3", "-fno-trapping-math", "-fno-math-errno", "-Wno-psabi"]
KERNELS = (*(_kernel(f"cameta_des.eta.{name}", FLAGS) for name in ("gru", "heat", "network")),
           # the local planner's detour search: plain IEEE arithmetic, as its Python twin's
           _kernel("cameta_des.gridsearch", [] if WIN else ["-O2", "-ffp-contract=off"]),
           # LaCAM's searches (integers only)
           _kernel("cameta_des.engine.spacetime", [] if WIN else ["-O2"]),
           # a signal's prompt exit while nothing is written (POSIX only)
           *(() if WIN else (_kernel("cameta_des.quickexit", []),)))
# what runs instead of a kernel that does not build
INSTEAD = {"cameta_des.gridsearch": "the local planner runs it in Python",
           "cameta_des.engine.spacetime": "LaCAM runs them in Python",
           "cameta_des.quickexit": "a signal while preparing waits for the compiled step "
                                   "in progress"}


class OptionalBuildExt(build_ext):
    def run(self) -> None:
        try:
            super().run()
        except Exception as err:  # no compiler: the same modules run as Python
            print(f"cameta-des: not compiled ({err}); it runs as pure Python",
                  file=sys.stderr)

    def build_extension(self, ext: Extension) -> None:
        try:
            super().build_extension(ext)
        except Exception as err:
            if ext not in KERNELS:  # (a kernel alone may fail: nothing else needs it)
                raise
            instead = INSTEAD.get(ext.name, "the ETA model runs it as PyTorch operations")
            print(f"cameta-des: {ext.sources[0]} not compiled ({err}); {instead}",
                  file=sys.stderr)
            self.extensions = [e for e in self.extensions if e is not ext]  # nothing to copy


def _remove_old_builds() -> None:
    """Compiled modules of an earlier install (in place, beside their sources): were this build
    to fall back to Python, they would still be imported instead of the sources."""
    here = Path(__file__).parent
    for name in (*COMPILED, *(k.name for k in KERNELS)):
        for old in (here / name.replace(".", "/")).parent.glob(f"{name.rsplit('.', 1)[1]}.*.so"):
            old.unlink()
    for old in here.glob("*__mypyc.*.so"):
        old.unlink()


def ext_modules() -> list:
    if METADATA_ONLY & set(sys.argv[1:]):
        return []  # pip asks for the metadata first: nothing to compile for that
    _remove_old_builds()
    if os.environ.get("CAMETA_DES_PURE_PYTHON"):
        return []
    buildinfo.record()  # (the sources built now: a build older than its sources is not run)
    try:
        from mypyc.build import mypycify
    except ImportError:
        return [*KERNELS]
    # typed against the source tree alone (whatever is installed beside it: the same build)
    try:
        return [*mypycify(["--config-file=", "--no-site-packages", "--ignore-missing-imports",
                            *(m.replace(".", "/") + ".py" for m in COMPILED)],
                           opt_level="3"), *KERNELS]
    except (Exception, SystemExit) as err:  # a mypyc that cannot compile them: Python then
        print(f"cameta-des: not compiled (mypyc stopped: {err!r}); it runs as pure Python",
              file=sys.stderr)
        return [*KERNELS]


setup(ext_modules=ext_modules(), cmdclass={"build_ext": OptionalBuildExt})
