"""The wheel is complete, the CLI is installed under the package, lint and types are clean."""

from __future__ import annotations

import importlib
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

from helpers import ROOT


def test_every_package_folder_is_listed() -> None:
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(conf["tool"]["setuptools"]["packages"])
    # folders of package data only (the models, the schemas): listed, with their files named
    data = {p for p in listed if not (ROOT / p.replace(".", "/") / "__init__.py").exists()
            and p not in conf["tool"]["setuptools"]["package-dir"]}
    for name in data:
        patterns = conf["tool"]["setuptools"]["package-data"][name]
        folder = ROOT / name.replace(".", "/")
        assert all(any(folder.glob(pat)) for pat in patterns), name
    listed -= data
    mapped = conf["tool"]["setuptools"]["package-dir"]
    found = set()
    for init in (ROOT / "cameta_des").rglob("__init__.py"):
        rel = init.parent.relative_to(ROOT)
        found.add(".".join(rel.parts))
    for name, folder in mapped.items():
        assert (ROOT / folder / "__init__.py").is_file()
        found.add(name)
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            if rel.parts:
                found.add(".".join((name, *rel.parts)))
    assert found == listed, f"not listed: {found - listed}; listed but missing: {listed - found}"


def test_a_build_prints_no_setuptools_warning(tmp_path: Path) -> None:
    """The package's configuration is one setuptools takes without a warning (a licence as a
    TOML table is deprecated; a data folder left out of ``packages`` is ambiguous). Built
    from a copy of the sources, as Python only, to be quick."""
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, tmp_path / name)
    for folder in ("cameta_des", "cli"):
        shutil.copytree(ROOT / folder, tmp_path / folder,
                        ignore=shutil.ignore_patterns("*.so", "__pycache__"))
    env = dict(os.environ, CAMETA_DES_PURE_PYTHON="1")
    p = subprocess.run([sys.executable, "-c", "from setuptools import build_meta as b; "
                        "print(b.build_wheel('dist'))"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "Warning" not in p.stderr + p.stdout, p.stderr
    wheel = tmp_path / "dist" / p.stdout.split()[-1]
    names = zipfile.ZipFile(wheel).namelist()
    assert "cameta_des/models/dms.pt" in names and "cameta_des/schemas/Grid.json" in names
    assert any(n.endswith("licenses/LICENSE") for n in names)


def test_cli_is_a_subpackage_never_a_bare_module(tmp_path: Path) -> None:
    """The installation maps ``cli/`` onto ``cameta_des.cli`` and puts no top-level ``cli``
    on the path. (Asked of a fresh interpreter outside the checkout: ``python -m pytest``
    puts the checkout itself, ``cli/`` folder and all, on this one's path.)"""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = ("import importlib.util as u; "
            "print(u.find_spec('cameta_des.cli') is not None, u.find_spec('cli') is None)")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["True", "True"]


def test_ci_runs_the_readme_test_command() -> None:
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    command = next(line.strip() for line in readme.splitlines() if "pytest" in line
                   and "pip install" in line)
    assert command in ci


def test_ruff_is_clean() -> None:
    ruff = shutil.which("ruff") or "ruff"
    p = subprocess.run([ruff, "check", "cameta_des", "cli", "tests"], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def test_mypy_is_clean() -> None:
    p = subprocess.run([sys.executable, "-m", "mypy", "cameta_des", "cli"], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def test_the_compiled_modules_are_built_from_the_current_source() -> None:
    """setup.py compiles exactly the listed hot modules, and a compiled module (which Python
    imports in preference to its source) is not older than the source it was built from; the
    C kernels are built, from their current sources."""
    import cameta_des

    listed = re.search(r"COMPILED = \(([^)]*)\)", (ROOT / "setup.py").read_text())
    assert listed is not None
    assert tuple(re.findall(r'"([\w.]+)"', listed.group(1))) == cameta_des.COMPILED_MODULES
    for name in cameta_des.COMPILED_MODULES:
        built = Path(str(importlib.import_module(name).__file__))
        source = ROOT / (name.replace(".", "/") + ".py")
        assert built == source or built.stat().st_mtime >= source.stat().st_mtime, (
            f"{built.name} is older than {source.name}: run `pip install -e .` again")
    if os.environ.get("CAMETA_DES_PURE_PYTHON"):
        return  # (nothing compiled: the decoder's recurrence runs as PyTorch operations)
    kernels = [(f"eta.{k}", (f"eta/{k}.c", "eta/vec.h")) for k in ("gru", "heat", "network")]
    kernels += [("gridsearch", ("gridsearch.c", "heap.h")),
                ("engine.spacetime", ("engine/spacetime.c", "heap.h"))]
    for kernel, sources in kernels:  # the ETA model's, the detour search, LaCAM's: in C
        built = Path(str(importlib.import_module(f"cameta_des.{kernel}").__file__))
        for source in (ROOT / "cameta_des" / name for name in sources):
            assert built.stat().st_mtime >= source.stat().st_mtime, (
                f"{built.name} is older than {source.name}: run `pip install -e .` again")
