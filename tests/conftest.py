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


# --- ROS bags written from the real logs (tests/ros_bags.py), once per session ---------------


@pytest.fixture(scope="session")
def intel_log():
    from hecmap.io import load_log

    return load_log(shared_file("intel-lab/intel-corrected.log"))


@pytest.fixture(scope="session")
def rice_log():
    from hecmap.io import load_log

    return load_log(shared_file("crazyflie-multiranger/rice.bag"))


@pytest.fixture(scope="session")
def ros_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("ros-bags")


@pytest.fixture(scope="session")
def intel_mcap(intel_log, ros_dir: Path) -> Path:
    from ros_bags import intel_bag

    return intel_bag(intel_log, ros_dir / "intel_mcap", "mcap")


@pytest.fixture(scope="session")
def intel_db3(intel_log, ros_dir: Path) -> Path:
    from ros_bags import intel_bag

    return intel_bag(intel_log, ros_dir / "intel_db3", "sqlite3")


@pytest.fixture(scope="session")
def intel_ros1(intel_log, ros_dir: Path) -> Path:
    from ros_bags import intel_bag

    return intel_bag(intel_log, ros_dir / "intel.bag", "ros1")


@pytest.fixture(scope="session")
def intel_tf_cloud(intel_log, ros_dir: Path) -> Path:
    from ros_bags import intel_tf_cloud_bag

    return intel_tf_cloud_bag(intel_log, ros_dir / "intel_tf_cloud")


@pytest.fixture(scope="session")
def crazyswarm(rice_log, ros_dir: Path) -> Path:
    from ros_bags import crazyswarm_bag

    return crazyswarm_bag(rice_log, ros_dir / "crazyswarm")


@pytest.fixture(scope="session")
def crazyflie_ranges(rice_log, ros_dir: Path) -> Path:
    from ros_bags import crazyflie_ranges_bag

    return crazyflie_ranges_bag(rice_log, ros_dir / "crazyflie_ranges")


@pytest.fixture(scope="session")
def rice_converted(ros_dir: Path) -> Path:
    from ros_bags import converted_rice

    return converted_rice(shared_file("crazyflie-multiranger/rice.bag"), ros_dir / "rice2")
