"""The inspector's *Tracking* folder without a server: track the log, pace it, learn changes.

Built on the fakes of :mod:`app_fakes` (a panel, a recording canvas, a ``post`` that runs at
once); the tracker is the real :func:`hecmap.tracking.iter_track` on the bundled room's map.
The playback clock is moved by hand (its anchors), so no test sleeps.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from app_fakes import built

from app import draw, style
from app.features.tracking import IDLE_TEXT, SPEEDS
from app.session import MapChange

TRACK_LAYERS = {
    "track_trail": style.TRACK_TRAIL,
    "odometry_trail": style.ODOMETRY_TRAIL,
    "track_pose": style.TRACKED,
    "odometry_pose": style.ODOMETRY,
    "track_scan": style.TRACK_SCAN,
    "novelty": style.NOVELTY,
    "unmatched": style.UNMATCHED,
    "changes_added": style.CHANGE_ADDED,
    "changes_removed": style.CHANGE_REMOVED,
}


def trained(source: str = "room", epochs: int = 30) -> tuple[Any, Any, Any]:
    """The features on ``source`` with a finished map (fewer epochs than the default: faster)."""
    f, rec, gui = built(source)
    gui["Epochs"].set(epochs)
    gui["Run"].click("Reset")
    f.training.run_to_end()
    assert f.session.fitted
    return f, rec, gui


def play_out(f: Any, limit: int = 100_000) -> int:
    """Tick the worker's idle hook until the run stops playing; returns the ticks."""
    n = 0
    while f.tracking.state.playing:
        f.session.tick()
        n += 1
        assert n < limit
    return n


def test_the_button_waits_for_a_map_and_the_folder_reads_back() -> None:
    f, _, gui = built("room")
    assert "Tracking" in gui.folders
    assert gui["Track the log"].disabled and f.tracking.status.content == IDLE_TEXT
    assert gui["Track speed"].props["options"] == tuple(SPEEDS)
    assert gui["Playback"].props["options"] == ("Play track", "Pause track")
    assert f.tracking.source_text.content == "Log to track: **room** (the loaded log)"
    with pytest.raises(ValueError, match="no map yet"):
        gui["Track the log"].click()  # (a real page cannot: the button is disabled)
    gui["Epochs"].set(10)
    gui["Run"].click("Reset")
    f.training.run_to_end()
    assert not gui["Track the log"].disabled
    assert f.tracking.status.content == "Press *Track the log*."
    assert any(t == style.TRACK_LEGEND for t in gui.texts())


def test_track_at_max_speed_draws_both_robots_their_trails_and_the_novelty() -> None:
    f, rec, gui = trained()
    gui["Track speed"].set("max")
    gui["Track the log"].click(client_id=3)
    st = f.tracking.state
    n = st.n_windows
    assert n > 5 and st.playing and st.tracker is not None
    play_out(f)
    assert st.finished and not st.playing and st.shown == n
    share = st.matched / n
    assert share > 0.8  # the room's own log through its own map
    assert f.tracking.status.content.startswith(
        draw.format_track_status(n, n, share, len(st.changes))
    )
    assert f.tracking.status.content.endswith("· done")
    assert rec.notes[-1][0] == "Tracking done" and f"Window {n}/{n}" in rec.notes[-1][1]
    # Two robots and their trails (one segment per step), in their styles at their heights.
    assert rec.count("track_trail") == rec.count("odometry_trail") == n - 1
    np.testing.assert_allclose(
        rec.nodes["track_pose"],
        draw.robot_segments(st.last.pose, style.ROBOT_RADIUS, style.TRACKED.z),
    )
    np.testing.assert_allclose(
        rec.nodes["odometry_pose"],
        draw.robot_segments(st.last.odometry, style.ROBOT_RADIUS, style.ODOMETRY.z),
    )
    trail = rec.nodes["track_trail"]
    np.testing.assert_allclose(trail[:, 0, :2], np.asarray(st.poses)[:-1, :2], atol=1e-5)
    for name, paint in TRACK_LAYERS.items():
        assert rec.paints[name] is paint, name
        if rec.count(name):
            np.testing.assert_allclose(rec.nodes[name][..., 2], np.float32(paint.z), err_msg=name)
    # The last window's points: the explained ones teal, the novelty magenta (kept for a while).
    last = st.last
    assert rec.count("track_scan") == int((~last.novelty).sum())
    kept = sum(int(w.sum()) for w in [last.novelty]) <= rec.count("novelty")
    assert kept and rec.count("novelty") == sum(a.shape[0] for a in st.novelty)
    assert rec.count("changes_added") == 4 * sum(c.kind == "added" for c in st.changes)
    assert rec.count("unmatched") == 2 * (n - st.matched)


def test_real_time_shows_a_window_when_the_logs_clock_reaches_it() -> None:
    f, rec, gui = trained()
    tr, st = f.tracking, f.tracking.state
    gui["Track the log"].click()  # x1 (real time) by default: the clock starts at the log's start
    assert st.speed == 1.0 and st.clock_log == float(st.log.time[0])
    wait = tr.tick()  # matches the first window ahead, and waits for its time
    assert st.pending is not None and st.shown == 0
    due = st.clock_wall + float(st.pending.time) - float(st.log.time[0])
    assert wait is not None and 0.0 < wait == pytest.approx(due - time.perf_counter(), abs=0.05)
    st.clock_wall -= wait  # time passes
    assert tr.tick() == 0.0 and st.shown == 1 and rec.count("track_pose") > 0
    assert tr.status.content.startswith(f"Window 1/{st.n_windows}")
    t0 = time.perf_counter()
    wait = tr.tick()  # the second window, matched ahead
    gap = float(st.pending.time) - float(st.last.time)
    assert gap > 0 and wait == pytest.approx(gap - (time.perf_counter() - t0), abs=0.05)
    gui["Track speed"].set("x4")  # four times faster, from where the clock stands
    wait = tr.tick()
    assert wait == pytest.approx(gap / 4 - (time.perf_counter() - t0) / 4, abs=0.1)
    # A run that falls far behind its clock goes on from the window it shows (no rush).
    st.clock_wall -= 100.0
    tr.tick()
    assert st.shown == 2 and st.clock_log == float(st.last.time)


def test_pause_resume_the_key_and_training_pausing_the_run() -> None:
    f, _, gui = trained()
    tr, st = f.tracking, f.tracking.state
    gui["Track speed"].set("max")
    gui.command("T").trigger()  # T with no run: track the log
    assert st.playing and st.tracker is not None
    for _ in range(3):
        f.session.tick()
    shown = st.shown
    gui["Playback"].click("Pause track")
    assert not st.playing and tr.status.content.endswith("· paused")
    assert tr.tick() is None and st.shown == shown
    gui.command("T").trigger()  # resume
    assert st.playing
    f.session.tick()
    assert st.shown > shown
    # Training moving the map on pauses the run (it matches against the map it started on).
    f.session.map_changed.emit(MapChange("epoch", playing=True))
    assert not st.playing and st.tracker is not None
    gui["Playback"].click("Play track")
    play_out(f)
    assert st.finished
    gui["Playback"].click("Play track")  # after the end: a new run from the start
    assert st.playing and st.shown == 0
    # Reset (no map) ends the run and clears its layers; the button waits for a map again.
    gui["Run"].click("Reset")
    assert st.tracker is None and not st.playing and gui["Track the log"].disabled


def test_a_new_log_is_the_one_to_track_and_clears_the_run(tmp_path: Path) -> None:
    from app.upload import parse_upload
    from hecmap.io import save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    f, rec, gui = trained()
    st = f.tracking.state
    gui["Track speed"].set("max")
    gui["Track the log"].click()
    for _ in range(4):
        f.session.tick()
    assert rec.count("track_trail") > 0
    log = simulate_log(load_plan("room"), np.array([[1.5, 4.8], [6.5, 4.8]]), seed=2)
    content = Path(save_log(log, tmp_path / "hall.log")).read_bytes()
    f.files.apply(parse_upload("hall.log", content, "train a new map from this log"))
    assert st.source == "hall.log" and st.log is f.session.data.log and st.tracker is None
    assert all(rec.count(name) == 0 for name in TRACK_LAYERS)
    assert gui["Track the log"].disabled  # the new log has no map yet
    assert f.tracking.source_text.content == "Log to track: **hall.log** (the loaded log)"


def test_an_uploaded_log_is_tracked_and_a_bad_one_changes_nothing(tmp_path: Path) -> None:
    from app.upload import parse_upload
    from hecmap.io import save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    action = "track this log through the map"
    f, rec, gui = built("room")
    st = f.tracking.state
    run = simulate_log(load_plan("room"), np.array([[1.5, 1.2], [6.5, 1.2], [6.5, 4.8]]), seed=5)
    content = Path(save_log(run, tmp_path / "run2.log")).read_bytes()
    with pytest.raises(ValueError, match="no map yet"):
        f.files.apply(parse_upload("run2.log", content, action), 2)
    assert st.log is f.session.data.log and not st.uploaded
    gui["Epochs"].set(30)
    gui["Run"].click("Reset")
    f.training.run_to_end()
    means = f.session.nodes.means.copy()
    gui["Track speed"].set("max")
    gui["Track the log"].click()  # a run of the loaded log in progress
    for _ in range(3):
        f.session.tick()
    tracker, shown = st.tracker, st.shown
    # Bad files: refused by the parser, or by the tracker's check; the map and the run stay.
    with pytest.raises(ValueError, match=r"^evil\.log"):
        parse_upload("../x/evil.log", b"\x00\xff not a log" * 40, action)
    points = tmp_path / "flat.xy"
    points.write_text("".join(f"{x} {x / 2}\n" for x in range(50)))
    with pytest.raises(ValueError, match="no robot poses"):
        f.files.apply(parse_upload("flat.xy", points.read_bytes(), action), 2)
    assert st.log is f.session.data.log and st.source == "room" and not st.uploaded
    assert st.tracker is tracker and st.shown == shown and st.playing
    assert np.array_equal(f.session.nodes.means, means)
    # A good one: tracked at once, through the map (which does not change).
    f.files.apply(parse_upload("run2.log", content, action), 2)
    assert st.uploaded and st.source == "run2.log" and st.playing
    assert f.tracking.source_text.content == "Log to track: **run2.log** (uploaded to track)"
    assert rec.notes[-1][:3] == ("Tracking", f"run2.log: {st.n_windows} windows", 2)
    play_out(f)
    assert st.finished and st.shown == st.n_windows and st.matched / st.shown > 0.8
    truth = run.pose[st.last.ref]  # the run's own poses are exact
    assert np.hypot(*(st.last.pose[:2] - truth[:2])) < 0.3
    assert np.array_equal(f.session.nodes.means, means) and f.session.data.points.shape[0] > 0
    # Points added to the map keep the uploaded log as the one to track.
    f.files.apply(parse_upload("run2.log", content, "add to map"), 2)
    assert st.uploaded and st.source == "run2.log"


def test_a_tracker_error_stops_the_run_and_is_reported_once() -> None:
    f, _, gui = trained()
    st = f.tracking.state
    gui["Track the log"].click()

    class Broken:
        def __next__(self) -> Any:
            raise ValueError("window 0: broken on purpose")

    st.tracker = Broken()
    with pytest.raises(ValueError, match="broken on purpose"):
        f.tracking.tick()  # the worker makes it one notification
    assert not st.playing and f.tracking.tick() is None  # and does not hear it again


def changed_room() -> Any:
    """The bundled room with a box added between the table and the pillar (a changed world)."""
    import json

    from hecmap.data import bundled_plan
    from hecmap.io.floorplan import plan_from_geojson

    doc = json.loads(Path(str(bundled_plan("room"))).read_text(encoding="utf-8"))
    ring = [[4.2, 1.9], [5.0, 1.9], [5.0, 2.5], [4.2, 2.5], [4.2, 1.9]]
    doc["features"].append(
        {
            "type": "Feature",
            "properties": {"role": "obstacle", "label": "new box"},
            "geometry": {"type": "Polygon", "coordinates": [ring]},
        }
    )
    return plan_from_geojson(json.dumps(doc))


def test_learn_changes_outlines_the_new_box_and_redraws_the_map_it_learns() -> None:
    from shapely.geometry import box

    from hecmap.simulate import simulate_log

    f, rec, gui = trained()
    s, st = f.session, f.tracking.state
    before = s.model
    means = before.means_.copy()
    run = simulate_log(changed_room(), seed=4)
    heard: list[MapChange] = []
    s.map_changed.connect(heard.append)
    gui["Track speed"].set("max")
    gui["Learn changes"].set(True)
    f.tracking.track_log("changed.log", run)
    play_out(f)
    added = [c for c in st.changes if c.kind == "added"]
    assert added, st.changes
    new_box = box(4.2, 1.9, 5.0, 2.5)
    from shapely.geometry import Point

    assert min(new_box.distance(Point(*c.center)) for c in added) < 0.5
    assert rec.count("changes_added") == 4 * len(added)
    # The map learned: the tracker's updated copy is the session's map, drawn and settled.
    assert st.map_updates >= 1 and s.model is st.tracker.map and s.model is not before
    assert np.array_equal(before.means_, means)  # the model it started from is untouched
    assert rec.count("ellipses") == style.ELLIPSE_VERTICES * s.n_nodes
    assert [c.kind for c in heard][-1] == "settled" and "epoch" in [c.kind for c in heard]
    assert "map learned" in f.tracking.status.content
    # Without learning, the same run leaves the map as it is.
    gui["Learn changes"].set(False)
    learned = s.model
    gui["Track the log"].click()
    play_out(f)
    assert s.model is learned and st.map_updates == 0
    assert not f.tracking.status.content.count("map learned")


def test_a_drifting_run_shows_odometry_wander_off_while_tracking_holds() -> None:
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    f, rec, gui = trained()
    st = f.tracking.state
    plan = load_plan("room")
    truth = simulate_log(plan, seed=3)
    drifting = simulate_log(plan, odometry_drift=0.05, seed=3)  # the same run, drifting poses
    assert np.allclose(truth.range, drifting.range)
    gui["Track speed"].set("max")
    f.tracking.track_log("drift.log", drifting)
    play_out(f)
    ends = np.array([w.ref for w in st.tracker.windows])
    tracked = np.hypot(*(np.asarray(st.poses)[:, :2] - truth.pose[ends, :2]).T)
    odometry = np.hypot(*(np.asarray(st.odometry)[:, :2] - truth.pose[ends, :2]).T)
    assert odometry.max() > 0.3  # the drift shows ...
    assert np.sqrt(np.mean(tracked**2)) < 0.5 * np.sqrt(np.mean(odometry**2))  # ... corrected
    # The two trails on the scene are these two runs.
    np.testing.assert_allclose(
        rec.nodes["odometry_trail"][:, 1, :2], np.asarray(st.odometry)[1:, :2], atol=1e-5
    )


def test_the_run_never_holds_the_worker() -> None:
    """At max speed one window is matched per worker turn: a command posted mid-run waits at
    most about one window, not the run."""
    from app.worker import Worker

    f, _, gui = trained()
    errors: list[BaseException] = []
    worker = Worker(lambda exc, cmd: errors.append(exc), idle=f.session.tick)
    worker.start()
    try:
        gui["Track speed"].set("max")
        worker.call(f.tracking.start)
        worker.call(lambda: None)
        t0 = time.perf_counter()
        while worker.call(lambda: f.tracking.state.shown) < 3:
            assert time.perf_counter() - t0 < 60
        waits = []
        for _ in range(5):
            t0 = time.perf_counter()
            worker.call(lambda: threading.current_thread().name)
            waits.append(time.perf_counter() - t0)
        state = worker.call(lambda: (f.tracking.state.playing, f.tracking.state.shown))
        assert state[0] or f.tracking.state.finished, state
    finally:
        worker.stop()
    assert not errors
    window_s = max(waits)  # one window's matching at most (plus scheduling)
    assert window_s < 2.0, waits


def test_box_segments_outline_each_change() -> None:
    seg = draw.box_segments([[1.0, 2.0], [5.0, 5.0]], [[2.0, 1.0], [0.5, 0.5]], z=0.3)
    assert seg.shape == (8, 2, 3) and np.all(seg[..., 2] == np.float32(0.3))
    first = seg[:4, 0, :2]
    np.testing.assert_allclose(first, [[0.0, 1.5], [2.0, 1.5], [2.0, 2.5], [0.0, 2.5]])
    np.testing.assert_allclose(seg[:4, 1, :2], np.roll(first, -1, axis=0))
    assert draw.box_segments(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0, 2, 3)
    with pytest.raises(ValueError, match="sizes"):
        draw.box_segments([[0.0, 0.0]], [[1.0, 1.0], [2.0, 2.0]])
    pts = draw.padded(draw.lift([[1.0, 2.0]] * 70, 0.5), hidden_z=-1e3)
    assert pts.shape == (128, 3) and np.all(pts[:70, 2] == 0.5) and np.all(pts[70:, 2] == -1e3)
    assert draw.padded(np.zeros((0, 3))).shape == (64, 3)
    assert draw.format_track_status(3, 40, 0.925, 1) == "Window 3/40 · matched 92% · 1 change"
    assert draw.format_track_status(0, 0, 0.0, 2).endswith("0% · 2 changes")
