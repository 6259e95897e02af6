"""build.py keeps the twins together: a model changed on one side only fails the build.

The build runs on a copy of the tree with its FMUs already built (so only what the change touches
is built again); the change is a physically plausible edit of the plant's input gain on one side
only, the kind of change after which one flavour would otherwise have kept the old physics
without a word.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tree_copy(target: Path) -> Path:
    target.mkdir(parents=True)
    for name in ("build.py", "models", "fmi_export", "pysrc", "fmus", "build"):
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, target / name, ignore=shutil.ignore_patterns("__pycache__"))
        elif source.exists():
            shutil.copy2(source, target / name)
    return target


@pytest.mark.slow
@pytest.mark.parametrize("model_file, written, changed", [
    ("two_mass_plant.py", "B = np.array([0.0, M / m1, 0.0, 0.0])", "B = np.array([0.0, 1.01 * M / m1, 0.0, 0.0])"),
    ("two_mass_plant.c", "d->b[1] = v->M / v->m1;", "d->b[1] = 1.01 * v->M / v->m1;"),
], ids=["the Python model", "the C twin"])
def test_a_model_changed_on_one_side_fails_the_build_naming_it(fmu_dir, tmp_path, model_file, written, changed):
    tree = _tree_copy(tmp_path / "tree")
    source = tree / "models" / model_file
    text = source.read_text()
    assert written in text, f"{model_file} no longer writes the plant's input matrix as this test expects"
    source.write_text(text.replace(written, changed))
    done = subprocess.run([sys.executable, "build.py"], cwd=tree, capture_output=True, text=True, timeout=1800)
    assert done.returncode != 0, done.stdout[-2000:]
    assert "build.py: TwoMassPlant: the native FMU's x1 = " in done.stderr, done.stderr[-3000:]
    assert "differs from the Python model's" in done.stderr
    assert not (tree / "fmus" / "native" / "TwoMassPlant.fmu").exists()  # not shipped, built again next time
