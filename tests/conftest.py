"""Shared test fixtures.

Real test data lives in ``../shared/data`` (relative to the project root). Tests that
need it use the ``shared_data`` fixture: it skips with a reason when the folder is
missing, except under ``REQUIRE_SHARED_DATA=1`` (set by ``.ci/run``), where a missing
folder is a failure.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from types import ModuleType

import pytest

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"


def shared_path(*parts: str) -> Path:
    """Path inside ../shared/data; skip (or fail under REQUIRE_SHARED_DATA=1) if missing."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        message = f"shared test data not found: {path}"
        if os.environ.get("REQUIRE_SHARED_DATA") == "1":
            pytest.fail(message + " (REQUIRE_SHARED_DATA=1)")
        pytest.skip(message + " (a user's clone has no ../shared/data)")
    return path


@pytest.fixture
def shared_data() -> Path:
    return shared_path()


def load_module(path: Path, name: str) -> ModuleType:
    """Import a tool script that is not in a package (tools/export/*.py and the like) by path."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
