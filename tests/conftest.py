"""Shared fixtures: the built FMUs, and the models' plain functions importable without FMI."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "models"))
sys.path.insert(0, str(ROOT))


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: takes more than a few seconds (valgrind and the like)")


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    """The fmus/ directory with every FMU built from models/, the loop FMUs and the native FMUs in
    fmus/native/ (built if anything changed)."""
    import build

    build.build()
    build.build_loops()
    build.build_native()
    return build.FMUS
