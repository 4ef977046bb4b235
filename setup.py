"""Builds the engine's hot modules to C with mypyc where it can (pure Python otherwise)."""

from __future__ import annotations

import os
import sys

from setuptools import setup
from setuptools.command.build_ext import build_ext

# cameta_des.engine.COMPILED_MODULES
METADATA_ONLY = {"egg_info", "dist_info", "sdist"}
ENGINE = [f"cameta_des/engine/{m}.py" for m in ("robot", "world", "localplanner")]


class OptionalBuildExt(build_ext):
    def run(self) -> None:
        try:
            super().run()
        except Exception as err:  # no compiler: the same modules run as Python
            print(f"cameta-des: engine not compiled ({err}); it runs as pure Python",
                  file=sys.stderr)


def ext_modules() -> list:
    if os.environ.get("CAMETA_DES_PURE_PYTHON"):
        return []
    try:
        from mypyc.build import mypycify
    except ImportError:
        return []
    if METADATA_ONLY & set(sys.argv[1:]):
        return []  # pip asks for the metadata first: nothing to compile for that
    # typed against the source tree alone (whatever is installed beside it: the same build)
    return mypycify(["--config-file=", "--no-site-packages", "--ignore-missing-imports",
                     *ENGINE], opt_level="3")


setup(ext_modules=ext_modules(), cmdclass={"build_ext": OptionalBuildExt})
