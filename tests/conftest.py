"""Shared test fixtures: where the real robot logs live, and a skip when they are absent.

The repository root goes on ``sys.path``: tests import ``benchmarks`` (the soak, the browser
helpers in ``benchmarks._browser``), which is not an installed package.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # the benchmarks package (and its browser helpers) lives there
    sys.path.insert(0, str(ROOT))
SHARED_DATA = Path(os.environ.get("HECMAP_SHARED_DATA", ROOT.parent / "shared" / "data"))


def skip_unless_required(message: str, flag: str) -> None:
    """Skip with ``message``; but when the environment variable ``flag`` is set (``.ci/run`` sets
    ``HECMAP_REQUIRE_DATA`` and ``HECMAP_REQUIRE_BROWSER``), fail instead: in CI a missing
    prerequisite is an error, never a silently green run."""
    if os.environ.get(flag):
        pytest.fail(f"{message}; {flag} is set", pytrace=False)
    pytest.skip(message)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real logs (``../shared/data``); skips the test when it is not there."""
    if not SHARED_DATA.is_dir():
        skip_unless_required(
            f"real logs not found at {SHARED_DATA} (set HECMAP_SHARED_DATA)", "HECMAP_REQUIRE_DATA"
        )
    return SHARED_DATA


def shared_file(relative: str) -> Path:
    """Path of one real log under ``../shared/data``; skips when it is missing (fails when
    ``HECMAP_REQUIRE_DATA`` is set)."""
    path = SHARED_DATA / relative
    if not path.is_file():
        skip_unless_required(
            f"real log {relative} not found under {SHARED_DATA} (set HECMAP_SHARED_DATA)",
            "HECMAP_REQUIRE_DATA",
        )
    return path


CHROMIUM = Path("/usr/bin/chromium")


def skip_without_chromium() -> None:
    """Skip a browser test when Debian's chromium is missing (fails when
    ``HECMAP_REQUIRE_BROWSER`` is set)."""
    if not CHROMIUM.exists():
        skip_unless_required(
            f"Debian chromium not installed at {CHROMIUM} (apt-get install chromium)",
            "HECMAP_REQUIRE_BROWSER",
        )


@pytest.fixture(scope="module")
def inspector() -> Iterator[Any]:
    """A live inspector on the bundled room (127.0.0.1, a free port), one per browser test
    module; skips (or fails, see :func:`skip_without_chromium`) without the browser."""
    skip_without_chromium()
    from app.server import Inspector
    from benchmarks._browser import free_port

    app = Inspector("room", host="127.0.0.1", port=free_port())
    # the room's returns are carved in a child process a moment after it is shown, and a map
    # trained before they arrive is trained again on them: the tests start from the carved log
    from benchmarks._browser import wait_for

    try:
        wait_for(lambda: app.features.session.data.returns != "carving", timeout=120)
        yield app
    finally:
        app.close()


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


@pytest.fixture(scope="session")
def room_model() -> Any:
    """The bundled room's log fitted with ``HECKohonen(random_state=0)`` (the tracking tests'
    map; a module may define its own ``room_model``)."""
    from hecmap.io import load_log
    from hecmap.model import HECKohonen

    return HECKohonen(random_state=0).fit(load_log("room").points())
