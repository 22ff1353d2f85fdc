"""CI cannot go green by skipping: the flags `.ci/run` sets turn missing prerequisites into
failures, and it runs hypothesis derandomized."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from conftest import ROOT


def test_ci_script_requires_the_data_and_the_browser_and_derandomizes() -> None:
    script = (ROOT / ".ci" / "run").read_text()
    for line in ("export CI=1", "export HECMAP_REQUIRE_DATA=1", "export HECMAP_REQUIRE_BROWSER=1"):
        assert line in script.splitlines(), line


def test_missing_real_logs_fail_when_the_data_is_required(tmp_path: Path) -> None:
    """A test that reads a real log, run where the logs are absent: skipped, or with
    HECMAP_REQUIRE_DATA set, failed."""
    probe = tmp_path / "test_probe.py"
    probe.write_text(
        "from conftest import shared_file\n\n\n"
        "def test_reads_a_real_log():\n"
        '    assert shared_file("intel-lab/intel-corrected.log").stat().st_size > 0\n'
    )
    env = {
        **os.environ,
        "HECMAP_SHARED_DATA": os.fspath(tmp_path / "absent"),
        "PYTHONPATH": os.fspath(ROOT / "tests"),
    }
    env.pop("HECMAP_REQUIRE_DATA", None)
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs", str(probe)]

    def run() -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
        )

    skipped = run()
    assert skipped.returncode == 0 and "1 skipped" in skipped.stdout, skipped.stdout
    env["HECMAP_REQUIRE_DATA"] = "1"
    failed = run()
    assert failed.returncode == 1 and "1 failed" in failed.stdout, failed.stdout
    assert "HECMAP_REQUIRE_DATA is set" in failed.stdout
