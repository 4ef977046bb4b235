"""What several test modules share: the import path of the tests' helpers, and the ETA
model's sample and tiny dataset (made once a module)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="module")
def sample() -> object:
    """One simulated sample of the ETA model's data: 120 robots on a generated map."""
    from cameta_des.lab.dataset import plan_specs, simulate_sample

    spec = plan_specs(1, (120,), seed=3, max_size=50)[0]
    return simulate_sample(spec)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny dataset (4 generated maps, 150 robots), made by the command line."""
    folder = tmp_path_factory.mktemp("eta") / "data"
    p = subprocess.run([sys.executable, "-m", "cameta_des.cli.main", "dataset", "--out",
                        str(folder), "--maps", "4", "--robots", "150", "--seed", "5",
                        "--jobs", "1"], capture_output=True, text=True, timeout=300,
                       cwd=Path(__file__).resolve().parent.parent)
    assert p.returncode == 0, p.stderr
    return folder
