"""``hecmap train`` and ``hecmap info``: summaries, JSON, the written map, one-line errors."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hecmap.arcs import carved_points, fitted_on_carved
from hecmap.cli import main
from hecmap.grid import grid_nbytes
from hecmap.io import load_log
from hecmap.io.mapfile import load_map, read_header
from hecmap.metrics import heldout_loglik, holdout_split
from hecmap.model import HECKohonen


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = int(exc.code) if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


def test_train_json_summary_matches_the_written_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "room.map"
    code, stdout, stderr = _run(
        ["train", "room", "--out", str(out), "--epochs", "8", "--seed", "3", "--json"], capsys
    )
    assert code == 0, stderr
    summary = json.loads(stdout)  # stdout is exactly one JSON object
    assert stdout.count("\n") == 1
    assert "8/8 epochs" in stderr  # the progress bar's final state
    model = load_map(out)
    log = load_log("room")
    points = carved_points(log)  # a sonar log: its returns carved on their arcs by default
    assert summary["returns"] == "carved" and fitted_on_carved(model)
    train, heldout = holdout_split(points, 0.1, seed=3)
    assert summary["points"] == len(points)
    assert summary["train_points"] == len(train) and summary["heldout_points"] == len(heldout)
    assert summary["nodes"] == model.means_.shape[0] and summary["epochs"] == 8
    assert summary["map_bytes"] == out.stat().st_size
    assert summary["grid_bytes_5cm"] == grid_nbytes(log, 0.05)
    assert summary["grid_ratio"] == pytest.approx(summary["grid_bytes_5cm"] / summary["map_bytes"])
    assert summary["heldout_loglik"] == pytest.approx(heldout_loglik(model, heldout))
    assert summary["seconds"] > 0
    head = read_header(out)
    assert head["source"] == "room" and head["params"]["random_state"] == 3
    assert head["extra"]["heldout_points"] == len(heldout)


def test_train_carves_sonar_by_default_and_no_carve_keeps_the_axis(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "room.map"
    argv = ["train", "room", "--out", str(out), "--epochs", "6", "--holdout", "0", "--json"]
    carved = carved_points(load_log("room"))
    want = HECKohonen(random_state=0, epochs=6).fit(carved)
    for flags in ([], ["--carve"]):  # the default for a wide-beam (25 degree) sonar log
        code, stdout, stderr = _run([*argv, *flags], capsys)
        assert code == 0, stderr
        summary = json.loads(stdout)
        assert summary["returns"] == "carved" and read_header(out)["extra"]["returns"] == "carved"
        assert summary["points"] == len(carved)
        np.testing.assert_allclose(load_map(out).means_, want.means_)
        assert fitted_on_carved(load_map(out))
    code, stdout, _ = _run([*argv, "--no-carve"], capsys)  # the opt-out: the beam axis
    assert code == 0 and json.loads(stdout)["returns"] == "axis"
    axis = HECKohonen(random_state=0, epochs=6).fit(load_log("room").points())
    np.testing.assert_allclose(load_map(out).means_, axis.means_)
    assert not fitted_on_carved(load_map(out)) and read_header(out)["extra"]["returns"] == "axis"
    points = tmp_path / "pts.txt"  # no beam: nothing to carve, and the map says so
    np.savetxt(points, load_log("room").points()[::10])
    for flags in ([], ["--carve"]):
        code, stdout, stderr = _run([*argv[:1], str(points), "--out", str(tmp_path / "p.map"),
                                     "--epochs", "3", "--json", *flags], capsys)  # fmt: skip
        assert code == 0, stderr
        assert json.loads(stdout)["returns"] == "axis"


def test_train_keeps_a_laser_log_on_the_axis(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], intel_log: Any
) -> None:
    from hecmap.io.native import save_log

    laser = intel_log.subset(intel_log.scan < intel_log.scan[0] + 30)  # 30 scans, rays
    assert laser.kind == "laser" and laser.beam_width == 0.0
    path = save_log(laser, tmp_path / "laser.log")
    code, stdout, stderr = _run(["train", str(path), "--out", str(tmp_path / "l.map"),
                                 "--epochs", "3", "--holdout", "0", "--json"], capsys)  # fmt: skip
    assert code == 0, stderr
    assert json.loads(stdout)["returns"] == "axis"
    assert not fitted_on_carved(load_map(tmp_path / "l.map"))


def test_a_carved_map_localizes_carved_scans(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hecmap.arcs import localize_window
    from hecmap.io.native import save_log
    from hecmap.localize import localize
    from hecmap.log import scan_from_log

    out = tmp_path / "room.map"  # the default map of a sonar log: its returns carved
    code, _, stderr = _run(["train", "room", "--out", str(out), "--quiet"], capsys)
    assert code == 0, stderr
    log = load_log("room")
    ids = np.unique(log.scan)
    window = log.subset((log.scan >= ids[40]) & (log.scan < ids[52]))
    save_log(window, tmp_path / "scan.log")
    code, stdout, stderr = _run(
        ["localize", str(out), str(tmp_path / "scan.log"), "--json"], capsys
    )
    assert code == 0, stderr
    got = json.loads(stdout)
    scan = scan_from_log(load_log(tmp_path / "scan.log"), 0, 12, carve=True)
    model = load_map(out)
    want = localize_window(model, load_log(tmp_path / "scan.log"), scan.pose)
    np.testing.assert_allclose(got["pose"], want.pose, atol=1e-9)
    assert got["points"] == len(scan)
    one = localize(model, scan, tuple(scan.pose))  # the first of its two climbs
    assert got["evaluations"] > one.evaluations
    assert model.returns_ == "carved"  # the model keeps the record: the tracker carves


def test_track_on_a_carved_map_carves_its_windows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from benchmarks.bench_track import ate, drifted, with_poses
    from hecmap.io.floorplan import load_plan
    from hecmap.io.native import save_log
    from hecmap.simulate import simulate_log
    from hecmap.tracking import track

    out = tmp_path / "room.map"
    code, _, stderr = _run(["train", "room", "--out", str(out), "--carve", "--quiet"], capsys)
    assert code == 0, stderr
    truth = simulate_log(load_plan("room"), seed=3)
    save_log(with_poses(truth, drifted(truth.pose, seed=3)), tmp_path / "run.log")
    start = ",".join(f"{v:.6f}" for v in truth.pose[0])
    argv = ["track", str(out), str(tmp_path / "run.log"), "--start", start]
    code, stdout, stderr = _run([*argv, "--json"], capsys)
    assert code == 0 and stderr == ""  # no warning: the windows are carved like the map
    got = json.loads(stdout)
    assert got["returns"] == "carved"
    poses = np.array([w["pose"] for w in got["windows"]])
    want = track(load_map(out), load_log(tmp_path / "run.log"), start=np.array(
        [float(v) for v in start.split(",")]), carve=True)  # fmt: skip
    np.testing.assert_allclose(poses, want.poses, atol=1e-9)
    assert ate(want, truth.pose)[0] < 0.15 and want.matched_share >= 0.95
    code, stdout, _ = _run(argv, capsys)
    assert code == 0 and "returns carved on their arcs" in stdout


def test_train_is_reproducible_and_text_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, stdout, _ = _run(["train", "room", "--epochs", "4", "--nodes", "6", "--quiet"], capsys)
    assert code == 0
    first = load_map(tmp_path / "room.map")  # default name, in the working folder
    assert "held-out log-likelihood" in stdout and "5 cm certainty grid" in stdout
    assert "room.map" in stdout
    code, _, stderr = _run(
        ["train", "room", "--epochs", "4", "--nodes", "6", "--quiet", "--out", "b.map"], capsys
    )
    assert code == 0 and stderr == ""
    again = load_map(tmp_path / "b.map")
    assert np.array_equal(first.means_, again.means_)
    assert read_header(tmp_path / "b.map")["params"]["n_nodes"] == 6


def test_train_without_holdout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "all.map"
    code, stdout, _ = _run(
        ["train", "room", "--epochs", "2", "--holdout", "0", "--out", str(out), "--json"], capsys
    )
    summary = json.loads(stdout)
    assert code == 0 and summary["heldout_points"] == 0 and summary["heldout_loglik"] is None
    assert summary["train_points"] == summary["points"]


def test_info_describes_the_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "m.map"
    assert _run(["train", "room", "--epochs", "3", "--out", str(out), "--quiet"], capsys)[0] == 0
    code, stdout, _ = _run(["info", str(out), "--json"], capsys)
    info = json.loads(stdout)
    model = load_map(out)
    assert code == 0
    assert info["nodes"] == model.means_.shape[0] and info["dims"] == 2
    assert info["source"] == "room" and info["format"] == "hecmap-map" and info["version"] == 2
    assert [lv["nodes"] for lv in info["levels"]] == [lv.n_nodes for lv in model.levels_]
    assert info["levels"][0]["nodes"] == info["nodes"] and info["levels"][0]["calibrated"]
    assert info["bytes"] == out.stat().st_size and info["epochs"] == 3
    assert info["params"]["epochs"] == 3 and info["date"]
    code, text, _ = _run(["info", str(out)], capsys)
    assert code == 0 and f"{info['nodes']} nodes in 2-D" in text and "params" in text


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train", "no-such-log"], "no-such-log"),
        (["train", "room", "--epochs", "0"], "--epochs"),
        (["train", "room", "--nodes", "0"], "--nodes"),
        (["train", "room", "--seed", "-1"], "--seed"),
        (["train", "room", "--holdout", "nan"], "--holdout"),
        (["train", "room", "--holdout", "1.5"], "--holdout"),
        (["train", "room", "--epochs", "many"], "--epochs"),
        (["train", "room", "--out", "{tmp}"], "folder"),
        (["train", "room", "--out", "{tmp}/no/such/m.map"], "does not exist"),
        (["info", "{tmp}/missing.map"], "missing.map"),
        (["info", "{tmp}"], "folder"),
    ],
)
def test_errors_are_one_line_exit_2(
    argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, stdout, stderr = _run(argv, capsys)
    lines = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith(("usage", " "))]
    assert code == 2 and stdout == ""
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in stderr
    assert os.listdir(tmp_path) == []  # nothing written on error


def test_info_of_a_log_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "x.log"
    log.write_text("a log, not a map\n")
    code, _, stderr = _run(["info", str(log)], capsys)
    assert code == 2 and "not a hecmap map file" in stderr and str(log) in stderr
