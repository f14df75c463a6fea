"""Shared test fixtures.

``reference_dir`` is ``../shared/reference`` beside the repository (override with the
``THUMBOPT_REFERENCE`` environment variable). Tests that need it skip with a clear reason when it
is absent: the package itself never needs it.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: fixtures shared by several test modules: ``fake_model`` (the FakeModel in place of the embedded thumb);
#: every lowering checked against the reference lowering (support/lowering_check.py)
pytest_plugins = ["support.fake_model", "support.lowering_check"]


def _reference_dir() -> Path | None:
    env = os.environ.get("THUMBOPT_REFERENCE")
    candidates = [Path(env)] if env else []
    candidates.append(REPO.parent / "shared" / "reference")
    for c in candidates:
        if (c / "model").is_dir():
            return c
    return None


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    ref = _reference_dir()
    if ref is None:
        pytest.skip("../shared/reference is not beside the repository (set THUMBOPT_REFERENCE to its path)")
    return ref


@pytest.fixture(scope="session")
def repo_dir() -> Path:
    return REPO
