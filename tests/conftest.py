"""Shared test fixtures: where the real robot logs live, and a skip when they are absent.

The repository root goes on ``sys.path``: tests import ``benchmarks`` (the soak, the browser
helpers in ``benchmarks._browser``), which is not an installed package.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # the benchmarks package (and its browser helpers) lives there
    sys.path.insert(0, str(ROOT))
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


CHROMIUM = Path("/usr/bin/chromium")


def skip_without_chromium() -> None:
    """Skip a browser test when Debian's chromium is missing, unless CI demands the browser.

    ``.ci/run`` sets ``HECMAP_REQUIRE_BROWSER=1``: there a missing browser is a failure, never a
    silent skip.
    """
    if CHROMIUM.exists():
        return
    message = f"Debian chromium not installed at {CHROMIUM} (apt-get install chromium)"
    if os.environ.get("HECMAP_REQUIRE_BROWSER"):
        pytest.fail(message + "; HECMAP_REQUIRE_BROWSER is set", pytrace=False)
    pytest.skip(message)


# CI runs property tests derandomized, so a green run is reproducible; locally they explore.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
