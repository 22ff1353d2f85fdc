"""CI cannot go green by skipping: the flags `.ci/run` sets turn missing prerequisites into
failures, and it runs hypothesis derandomized."""

from __future__ import annotations

import os
import subprocess
import sys

from conftest import ROOT


def test_ci_script_requires_the_data_and_the_browser_and_derandomizes() -> None:
    script = (ROOT / ".ci" / "run").read_text()
    for line in ("export CI=1", "export HECMAP_REQUIRE_DATA=1", "export HECMAP_REQUIRE_BROWSER=1"):
        assert line in script.splitlines(), line


def test_missing_real_logs_fail_when_the_data_is_required(tmp_path) -> None:
    env = {**os.environ, "HECMAP_SHARED_DATA": os.fspath(tmp_path / "absent")}
    env.pop("HECMAP_REQUIRE_DATA", None)
    test = "tests/test_logs.py::test_intel_lab_counts"
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs", test]
    skipped = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert skipped.returncode == 0 and "1 skipped" in skipped.stdout, skipped.stdout
    env["HECMAP_REQUIRE_DATA"] = "1"
    failed = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert failed.returncode == 1 and "1 failed" in failed.stdout, failed.stdout
    assert "HECMAP_REQUIRE_DATA is set" in failed.stdout
