"""``hecmap track``: the table, JSON, the TUM file, ``--update --out-map``, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString

from benchmarks.bench_track import drifted, with_poses
from hecmap import load_log, load_plan
from hecmap.cli import main
from hecmap.explored import attach
from hecmap.io.mapfile import load_map, save_map
from hecmap.io.native import save_log
from hecmap.io.tum import read_tum
from hecmap.model import HECKohonen
from hecmap.simulate import changed_world, simulate_log


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = int(exc.code) if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def room_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, np.ndarray]:
    folder = tmp_path_factory.mktemp("track-room")
    save_map(HECKohonen(random_state=0).fit(load_log("room").points()), folder / "room.map")
    truth = simulate_log(load_plan("room"), seed=3)
    save_log(with_poses(truth, drifted(truth.pose, seed=3)), folder / "run.log")
    return folder / "room.map", folder / "run.log", truth.pose.copy()


def test_track_prints_a_table_and_writes_tum(room_files, tmp_path, capsys) -> None:
    map_path, log_path, truth = room_files
    tum = tmp_path / "tracked.txt"
    start = ",".join(f"{v:.6f}" for v in truth[0])
    code, out, err = _run(
        ["track", str(map_path), str(log_path), "--start", start, "--tum", str(tum)], capsys
    )
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("16 windows of 12 readings, 16 matched (100%)")
    assert lines[1].split()[:3] == ["window", "t", "(s)"]
    assert sum(line.rstrip().endswith("matched") for line in lines) == 16
    assert "no changes found" in out and f"wrote {tum}" in out
    times, poses = read_tum(tum)
    assert times.shape == (16,) and poses.shape == (16, 3)
    assert np.all(np.diff(times) > 0)


def test_track_json_is_one_object(room_files, capsys) -> None:
    map_path, log_path, truth = room_files
    start = ",".join(f"{v:.6f}" for v in truth[0])
    code, out, err = _run(
        ["track", str(map_path), str(log_path), "--start", start, "--window", "8", "--json"],
        capsys,
    )
    assert code == 0, err
    assert out.count("\n") == 1
    run = json.loads(out)
    assert run["window"] == 8 and run["matched_share"] == 1.0 and run["changes"] == []
    assert len(run["windows"]) > 16 and {"pose", "odometry", "reason"} <= set(run["windows"][0])


def test_track_learn_maps_only_where_the_map_is_silent(room_files, capsys) -> None:
    map_path, log_path, truth = room_files
    start = ",".join(f"{v:.6f}" for v in truth[0])
    code, out, err = _run(
        ["track", str(map_path), str(log_path), "--start", start, "--learn", "--json"], capsys
    )
    assert code == 0, err
    run = json.loads(out)
    assert run["learned"] == 0 and run["matched_share"] == 1.0  # the map covers the whole run
    code, out, err = _run(
        ["track", str(map_path), str(log_path), "--start", "40,40,0", "--learn", "--json"], capsys
    )
    assert code == 0, err
    run = json.loads(out)  # 40 m away the map is silent: the run maps its own returns
    assert run["learned"] > 100 and all(w["known"] < 0.7 for w in run["windows"][:1])


def test_track_recarve_climbs_twice_on_a_carved_map(room_files, tmp_path, capsys) -> None:
    """``--recarve`` reaches the tracker (the JSON records it) and, on the map `hecmap train`
    makes (carved returns, explored space), follows the run as closely as one climb does."""
    _, log_path, truth = room_files
    carved = tmp_path / "room-carved.map"
    code, out, err = _run(["train", "room", "--out", str(carved)], capsys)
    assert code == 0, err
    start = ",".join(f"{v:.6f}" for v in truth[0])
    errors = {}
    for extra in ([], ["--recarve"]):
        code, out, err = _run(
            ["track", str(carved), str(log_path), "--start", start, "--json", *extra], capsys
        )
        assert code == 0, err
        run = json.loads(out)
        assert run["returns"] == "carved" and run["options"]["recarve"] == bool(extra)
        poses = np.array([w["pose"] for w in run["windows"]])
        refs = np.array([w["ref"] for w in run["windows"]])
        errors[bool(extra)] = float(
            np.sqrt(np.mean(np.sum((poses[:, :2] - truth[refs, :2]) ** 2, 1)))
        )
        assert run["matched_share"] > 0.9
    assert errors[True] < 0.15 and errors[True] <= errors[False] + 0.05, errors


def test_track_options_bias_state_void_free_space(room_files, tmp_path, capsys) -> None:
    """The tracker's measured options reach it from the command line (the JSON records them)
    and follow the room run; free space on a map without an explored space is a one-line
    error naming the map."""
    map_path, log_path, truth = room_files
    carved = tmp_path / "room-carved.map"
    assert _run(["train", "room", "--out", str(carved)], capsys)[0] == 0
    start = ",".join(f"{v:.6f}" for v in truth[0])
    flags = ["--bias-state", "--void", "--free-space"]
    code, out, err = _run(["track", str(carved), str(log_path), "--start", start, "--json", *flags],
                          capsys)  # fmt: skip
    assert code == 0, err
    run = json.loads(out)
    assert all(run["options"][k] for k in ("bias_state", "void", "free_space"))
    poses = np.array([w["pose"] for w in run["windows"]])
    refs = np.array([w["ref"] for w in run["windows"]])
    assert float(np.sqrt(np.mean(np.sum((poses[:, :2] - truth[refs, :2]) ** 2, 1)))) < 0.15
    code, out, err = _run(["track", str(map_path), str(log_path), "--free-space"], capsys)
    assert code != 0 and str(map_path) in err and err.count("\n") == 1


def test_update_leaves_a_map_that_loads_and_plans(tmp_path, capsys) -> None:
    world = changed_world()
    added = world.added[0]
    floor = world.log
    model = attach(HECKohonen(random_state=0).fit(floor.points()), floor)  # as `hecmap train`
    save_map(model, tmp_path / "floor.map")
    truth = world.new_log
    save_log(with_poses(truth, drifted(truth.pose, seed=1)), tmp_path / "changed.log")
    start = ",".join(f"{v:.6f}" for v in truth.pose[0])
    new_map = tmp_path / "floor-new.map"
    code, out, err = _run(
        ["track", str(tmp_path / "floor.map"), str(tmp_path / "changed.log"), "--start", start,
         "--update", "--out-map", str(new_map)],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    assert "added at (7." in out and "removed at" in out and f"wrote {new_map}" in out
    model = load_map(new_map)
    assert model.nodes_.n_nodes > 0
    code, out, err = _run(
        ["plan", str(new_map), "--start", "6.0,13.0", "--goal", "8.0,11.0", "--json"], capsys
    )
    assert code == 0, out + err
    path = np.array(json.loads(out)["path"], dtype=float)
    assert path.shape[0] >= 2
    assert not LineString(path).intersects(added)  # the plan goes round the learned box


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--update"], "--update needs --out-map"),
        (["--window", "0"], "--window must be"),
        (["--start", "1,2"], "--start needs 3"),
    ],
)
def test_track_errors_are_one_line(room_files, capsys, extra, message) -> None:
    map_path, log_path, _ = room_files
    code, out, err = _run(["track", str(map_path), str(log_path), *extra], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("hecmap: error: ") and message in err


def test_track_refuses_to_overwrite_its_input(room_files, capsys) -> None:
    map_path, log_path, _ = room_files
    before = map_path.read_bytes()
    code, _, err = _run(
        ["track", str(map_path), str(log_path), "--update", "--out-map", str(map_path)], capsys
    )
    assert code == 2 and "is the same file as the input MAP" in err
    assert map_path.read_bytes() == before
