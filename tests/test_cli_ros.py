"""The CLI on ROS bags: topic flags, one-line errors, and the Nav2 / MCAP exports."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hecmap.cli import main


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_points_of_a_bag_folder_and_the_topic_flags(
    capsys, intel_tf_cloud: Path, tmp_path: Path
) -> None:
    code, _, err = _run(capsys, "points", str(intel_tf_cloud))
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("hecmap: error: ") and "--pose-topic" in err and "/amcl_pose" in err
    code, out, _ = _run(capsys, "points", str(intel_tf_cloud), "--pose-topic", "/tf", "--json")
    assert code == 0 and json.loads(out)["kind"] == "laser"
    # train reads the log once, with the flags (it used to read it again without them)
    out_map = tmp_path / "tf.map"
    argv = ["train", str(intel_tf_cloud), "--pose-topic", "/tf", "--out", str(out_map)]
    code, _, err = _run(capsys, *argv, "--epochs", "2", "--quiet")
    assert code == 0 and out_map.is_file(), err
    code, _, err = _run(capsys, "points", "room", "--scan-topic", "/scan")
    assert code == 2 and "ROS bags only" in err


def test_train_and_export_nav2_and_mcap_from_a_bag(capsys, intel_mcap: Path, tmp_path) -> None:
    out_map = tmp_path / "intel.map"
    code, _, _ = _run(
        capsys, "train", str(intel_mcap), "--out", str(out_map), "--epochs", "5", "--quiet"
    )
    assert code == 0 and out_map.is_file()
    nav2 = tmp_path / "intel.yaml"
    args = ["export", str(out_map), "--nav2", str(nav2), "--log", str(intel_mcap), "--keepout"]
    code, out, _ = _run(capsys, *args, "--resolution", "0.1")
    assert code == 0 and "occupied" in out
    for name in ("intel.yaml", "intel.pgm", "intel_keepout.yaml", "intel_keepout.pgm"):
        assert (tmp_path / name).is_file(), name
    assert "resolution: 0.1\n" in nav2.read_text()
    mcap = tmp_path / "intel.mcap"
    code, out, _ = _run(
        capsys, "export", str(out_map), "--mcap", str(mcap), "--log", str(intel_mcap)
    )
    assert code == 0 and mcap.is_file()
    from hecmap.io import load_log

    np.testing.assert_allclose(
        load_log(mcap).points(), load_log(intel_mcap).points(), rtol=0, atol=2e-5
    )


def test_export_refusals_are_one_line(capsys, tmp_path: Path) -> None:
    code, _, _ = _run(
        capsys, "train", "room", "--out", str(tmp_path / "r.map"), "--quiet", "--epochs", "3"
    )
    assert code == 0
    m = str(tmp_path / "r.map")
    for argv, needle in (
        (["--nav2", str(tmp_path / "r.png"), "--log", "room"], "needs a .yaml"),
        (["--mcap", str(tmp_path / "r.bag")], "needs a .mcap"),
        (["--glb", str(tmp_path / "r.glb"), "--keepout"], "--keepout goes with --nav2"),
        (["--nav2", str(tmp_path / "r.yaml"), "--log", "room", "--resolution", "0"], "resolution"),
    ):
        code, _, err = _run(capsys, "export", m, *argv)
        assert code == 2 and needle in err and err.count("\n") == 1, (argv, err)
    # Without a log or an explored space there are no free cells, and the command says so
    # (`train` stores the log's explored space: take it out, as in a version-1 map).
    from hecmap.io.mapfile import load_map, save_map

    bare = load_map(m)
    bare.explored_ = None
    m = str(save_map(bare, tmp_path / "bare.map"))
    code, out, err = _run(capsys, "export", m, "--mcap", str(tmp_path / "r.mcap"))
    assert code == 0 and "no free cells" in err and " 0 free" in out
