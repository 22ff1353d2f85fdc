"""Shared test fixtures: where the real robot logs live, and a skip when they are absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = Path(os.environ.get("HECMAP_SHARED_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real logs (``../shared/data``); skips the test when it is not there."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real logs not found at {SHARED_DATA} (set HECMAP_SHARED_DATA)")
    return SHARED_DATA


def shared_file(relative: str) -> Path:
    """Path of one real log under ``../shared/data``; skips when it is missing."""
    path = SHARED_DATA / relative
    if not path.is_file():
        pytest.skip(f"real log {relative} not found under {SHARED_DATA}")
    return path
