"""The wheel is complete, the CLI is installed under the package, lint and types are clean."""

from __future__ import annotations

import importlib
import os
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


def test_the_imports_keep_the_designs_arrows() -> None:
    """The contracts in pyproject.toml ([tool.importlinter]): no circle between packages, and
    none of the forbidden arrows (function-level and TYPE_CHECKING imports counted)."""
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or "lint-imports"
    p = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0 and "0 broken" in p.stdout, p.stdout + p.stderr


def test_the_compiled_modules_are_built_from_the_current_source() -> None:
    """What is built is built from the sources as they are (a stale build is not run, and
    this install has none), and the hot modules and the C kernels are built."""
    import cameta_des
    from cameta_des import buildinfo

    assert buildinfo.stale() == [] and cameta_des.STALE == []
    if os.environ.get("CAMETA_DES_PURE_PYTHON"):
        return  # (nothing compiled: the decoder's recurrence runs as PyTorch operations)
    assert cameta_des.compiled()
    for kernel in buildinfo.KERNELS:  # the ETA model's, the detour search, LaCAM's: in C
        built = Path(str(importlib.import_module(kernel).__file__))
        assert built.suffix in (".so", ".pyd"), kernel


def test_a_build_older_than_its_source_is_not_run(tmp_path: Path) -> None:
    """A copy of the package whose builds are garbage: as long as their sources are those
    recorded, Python imports the builds (and fails); once a source is edited, its source runs
    (all the mypyc modules, as one build) and a stale kernel is not loaded."""
    from importlib.machinery import EXTENSION_SUFFIXES

    from cameta_des import buildinfo

    pkg = tmp_path / "cameta_des"
    shutil.copytree(ROOT / "cameta_des", pkg,
                    ignore=shutil.ignore_patterns("*.so", "*.pyd", "models", "__pycache__"))
    for module in ("cameta_des.summary", "cameta_des.fleet", "cameta_des.gridsearch"):
        stem = pkg / module.removeprefix("cameta_des.").replace(".", "/")
        stem.with_name(stem.name + EXTENSION_SUFFIXES[0]).write_bytes(b"not a build")
    buildinfo.record(pkg)

    def imports(code: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              cwd=tmp_path, env={**{k: v for k, v in os.environ.items()
                                                    if k != "CAMETA_DES_PURE_PYTHON"},
                                                 "PYTHONPATH": str(tmp_path)})

    fleet = "import cameta_des.fleet as m; print(m.__file__)"
    assert "ImportError" in imports(fleet).stderr  # (the garbage build, as recorded)
    with open(pkg / "summary.py", "a") as f:
        f.write("# edited\n")
    p = imports(fleet)  # another module of the one mypyc build: its source runs too
    assert p.returncode == 0 and p.stdout.split()[0] == str(pkg / "fleet.py"), p.stderr
    assert "summary.py changed since compiled" in p.stderr and "pip install -e ." in p.stderr
    with open(pkg / "heap.h", "a") as f:
        f.write("/* edited */\n")
    p = imports("import cameta_des.gridsearch")
    assert "its build is older than its sources" in p.stderr, p.stderr
    p = imports("import cameta_des.routing as r; print(r.avoiding_in_c)")
    assert p.returncode == 0 and p.stdout.strip() == "None", p.stderr  # (Python runs it)
