"""build.py keeps the twins together: a model changed on one side only fails the build.

The build runs on a copy of the tree with its FMUs already built (so only what the change touches
is built again); the change is a physically plausible edit of the Python plant alone, the kind of
change whose native twin would otherwise have kept the old physics without a word.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tree_copy(target: Path) -> Path:
    for name in ("build.py", "models", "fmi_export", "pysrc", "fmus", "build"):
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, target / name, ignore=shutil.ignore_patterns("__pycache__"))
        elif source.exists():
            shutil.copy2(source, target / name)
    return target


@pytest.mark.slow
def test_a_python_model_changed_alone_fails_the_build_naming_it(fmu_dir, tmp_path):
    tree = _tree_copy(tmp_path / "tree")
    plant = tree / "models" / "two_mass_plant.py"
    text = plant.read_text()
    changed = text.replace("B = np.array([0.0, M / m1, 0.0, 0.0])", "B = np.array([0.0, 1.01 * M / m1, 0.0, 0.0])")
    assert changed != text, "the plant's input matrix is no longer written as this test expects"
    plant.write_text(changed)
    done = subprocess.run([sys.executable, "build.py"], cwd=tree, capture_output=True, text=True, timeout=1800)
    assert done.returncode != 0, done.stdout[-2000:]
    assert "build.py: TwoMassPlant: the native FMU's x1 = " in done.stderr, done.stderr[-3000:]
    assert "differs from the Python model's" in done.stderr
    assert not (tree / "fmus" / "native" / "TwoMassPlant.fmu").exists()  # not shipped, built again next time
