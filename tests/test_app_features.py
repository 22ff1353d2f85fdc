"""Each inspector feature on its own: its folder, its controls, its commands, without a server.

The features are built on a :class:`~app_fakes.FakeGui` with a ``post`` that runs commands at
once, and draw on a :class:`~app_fakes.Recorder`; a test presses a button or types into a box
the way a user would, and reads the panel and the scene back. Also: the app's import graph.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest
from app_fakes import FakeGui, Recorder, built, model_refuses, run_now

from app import style
from app.features import Features
from app.features.replay import LIVE_ONLY
from app.features.training import FINISHED_HINT, PARAMETERS
from app.session import Session
from hecmap.nodes import Nodes

APP = Path(__file__).resolve().parent.parent / "app"


# --- one folder per feature --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("feature", "folders"),
    [
        ("training", ["Training", "Parameters (applied on Reset)"]),
        ("planning", ["Confidence & planning"]),
        ("localize", ["Localize"]),
        ("tracking", ["Tracking"]),
        ("view", ["View"]),
        ("files", ["Files"]),
    ],
)
def test_each_feature_builds_its_own_folder(feature: str, folders: list[str]) -> None:
    f = Features(Recorder())
    gui = FakeGui()
    getattr(f, feature).build(gui, run_now)
    assert gui.folders == folders
    assert gui.handles and all(h.folder == folders[0] for h in gui.handles)


def test_the_page_keeps_its_labels_and_order() -> None:
    _, _, gui = built(None)
    assert gui.folders == [
        "Training",
        "Parameters (applied on Reset)",
        "Replay",
        "Confidence & planning",
        "Localize",
        "Tracking",
        "View",
        "Node",
        "Files",
        "Pictures",
    ]
    assert gui["Run"].props["options"] == ("Play", "Pause", "Step", "Reset")
    for label in ("Confidence", "Pick start & goal", "Drop robot", "Upload log or scan (≤ 20 MB)"):
        assert gui[label].label == label
    texts = gui.texts()
    assert texts[0].startswith("**hecmap inspector**")


# --- training ----------------------------------------------------------------------------------


def test_training_starts_from_the_models_defaults_and_lets_the_model_validate() -> None:
    from hecmap.model import HECKohonen

    f, _, gui = built("room")
    defaults = HECKohonen().get_params()
    for p in PARAMETERS:
        box = gui[p.label]
        if p.name != "random_state":
            assert box.value == defaults[p.name] == f.training.state.params[p.name]
            assert box.props["min"] is None  # the model's rule, not the page's
        assert box.props["max"] == p.high
    assert f.training.state.params["random_state"] == 0  # a reproducible Reset
    # A value the model refuses: its own message, and nothing changes.
    gui["Initial nodes"].set(0)
    with pytest.raises(ValueError, match=f"^{re.escape(model_refuses(n_nodes=0))}$"):
        gui["Run"].click("Reset")
    gui["KS alpha"].set(1.5)
    gui["Initial nodes"].set(5)
    with pytest.raises(ValueError, match=f"^{re.escape(model_refuses(alpha=1.5))}$"):
        gui["Run"].click("Reset")
    assert f.training.state.params["n_nodes"] == defaults["n_nodes"]
    gui["KS alpha"].set(0.05)
    gui["Epochs"].set(3)
    gui["Run"].click("Reset")
    assert f.training.state.params == {"n_nodes": 5, "epochs": 3, "alpha": 0.05, "random_state": 0}
    assert f.training.status.content == "Epoch 0/3 · rho 1.00 · 0 nodes"


def test_training_buttons_step_play_and_finish() -> None:
    f, rec, gui = built("room")
    t = f.training
    gui["Epochs"].set(3)
    gui["Run"].click("Reset")
    gui["Run"].click("Step")
    k = f.session.n_nodes
    assert t.status.content == f"Epoch 1/3 · rho {t.state.rho:.2f} · {k} nodes"
    assert t.progress.value == pytest.approx(100 / 3)
    assert [len(a) for a in t.plot.data] == [1, 1, 1] and t.plot.data[2][0] == k
    assert isinstance(f.session.nodes, Nodes) and rec.count("ellipses") == 32 * k
    gui["Run"].click("Play")
    assert t.state.playing
    while t.state.playing:
        t.state.next_epoch_at = 0.0
        f.session.tick()
    assert t.status.content.startswith("Epoch 3/3") and t.status.content.endswith("done")
    gui["Run"].click("Step")
    assert t.hint.content == FINISHED_HINT
    gui["Epochs / s"].set(12)
    assert t.state.epochs_per_second == 12


def test_training_plot_shows_the_fit_per_point_not_the_rho_scaled_total() -> None:
    from app.features.training import FIT_LABEL, fit_per_point, fit_sample

    f, _, gui = built("room")
    t = f.training
    for _ in range(4):
        gui["Run"].click("Step")
    sample = fit_sample(f.session.data.points)
    assert sample.shape[0] == min(2000, f.session.data.points.shape[0])
    # Each point's squared Mahalanobis distance to its nearest node, averaged: the plot's curve.
    d2 = f.session.nodes.mahalanobis(sample).min(axis=1)
    assert t.plot.data[1][-1] == pytest.approx(d2.mean())
    assert fit_per_point(f.session.nodes, sample) == pytest.approx(d2.mean())
    assert "σ²" in FIT_LABEL
    t.run_to_end()
    fit = np.asarray(t.plot.data[1])
    # Comparable across epochs: a trained map fits its points about as its Gaussians say (~2),
    # and the curve never jumps by the orders of magnitude the rho-scaled total did.
    assert np.all(np.isfinite(fit)) and 0.5 < fit[-1] < 10.0
    assert fit.max() / fit[-1] < 100.0
    big = np.random.default_rng(1).normal(size=(50_000, 2))
    assert fit_sample(big).shape == (2000, 2) and np.array_equal(fit_sample(big), fit_sample(big))


# --- keys --------------------------------------------------------------------------------------


def test_keys_run_the_buttons_commands_and_help_lists_every_key() -> None:
    from app.features.keys import KEYS, MOUSE

    f, _, gui = built("room")
    t = f.training
    assert [gui.command(k.hotkey).label for k in KEYS] == [k.label for k in KEYS]
    assert gui.command("?").props["modifier"] == "shift"  # "?" is Shift+/ on the keyboard
    gui.command("S").trigger()
    assert t.state.epoch == 1 and not t.state.playing
    gui.command("space").trigger()
    assert t.state.playing and t.status.content.endswith("playing")
    gui.command("space").trigger()
    assert not t.state.playing and t.state.epoch == 1
    gui["Epochs"].set(7)
    gui.command("R").trigger()  # Reset takes the boxes' parameters, as the Run button does
    assert t.state.epoch == 0 and t.state.params["epochs"] == 7
    gui.command("G").trigger()
    assert f.session.pick_mode == "start"
    gui.command("P").trigger()
    assert f.session.pick_mode == "robot"
    modals = len([h for h in gui.handles if h.kind == "modal"])
    gui.command("?").trigger()
    gui["Keys & mouse (?)"].click()
    dialogs = [h for h in gui.handles if h.kind == "modal"]
    assert len(dialogs) == modals + 2 and dialogs[-1].label == "Keys and mouse"
    text = gui.texts()[-1]
    for k in KEYS:
        assert f"`{k.shown}` | {k.label}" in text
    for what, does in MOUSE:
        assert f"{what} | {does}" in text
    [*_, close] = [h for h in gui.handles if h.label == "Close"]
    close.click()
    assert dialogs[-1].closed


# --- planning ----------------------------------------------------------------------------------


def test_planning_slider_redraws_ellipses_and_polygons(tmp_path: Path) -> None:
    f, rec, gui = built("room")
    f.training.run_to_end()
    rings90 = rec.nodes["ellipses"].copy()
    gui["Confidence"].set(0.6)
    assert f.session.confidence == 0.6
    # The training feature follows the confidence: smaller rings, same count.
    assert rec.nodes["ellipses"].shape == rings90.shape
    assert np.ptp(rec.nodes["ellipses"][..., 0]) < np.ptp(rings90[..., 0])
    assert f.planning.map_text.content.endswith("path polygons at p 0.60")
    gui["Robot radius (m)"].set(0.2)
    assert f.planning.state.robot_radius == 0.2


def test_planning_pick_start_and_goal() -> None:
    f, rec, gui = built("room")
    f.training.run_to_end()
    pl = f.planning
    gui["Pick start & goal"].click()
    assert f.session.pick_text.content == "Click the start on the map"
    assert pl.plan_text.content == "Click the **start** on the map."
    f.session.click([1.3, 1.3])
    assert pl.plan_text.content == "Click the **goal** on the map."
    assert rec.count("start") == 1 and rec.count("goal") == 0  # the goal dot is out of sight
    f.session.click([5.2, 4.6])
    assert f.session.pick_text.content == "" and pl.state.plan.found
    assert pl.plan_text.content.startswith("Path ") and rec.count("path") >= 1
    f.session.click([3.0, 3.0])  # nothing armed: nothing happens
    assert np.allclose(pl.state.goal, [5.2, 4.6])
    with pytest.raises(ValueError, match="unknown pick mode"):
        f.session.pick("treasure")
    # Points added to this log keep start, goal and plan; a new log clears them.
    f.session.set_data(f.session.data)
    assert pl.state.plan.found and rec.count("start") == 1
    gui["Environment"].set("floor")
    assert pl.state.start is None and pl.state.goal is None and pl.state.plan is None
    assert rec.count("start") == rec.count("goal") == rec.count("path") == 0
    assert pl.plan_text.content == "No path yet: press *Pick start & goal*."


# --- localize ----------------------------------------------------------------------------------


def test_localize_drop_button_click_and_marker_release() -> None:
    f, rec, gui = built("room")
    f.training.run_to_end()
    loc = f.localize
    gui["Guess offset (m)"].set(0.2)
    gui["Guess offset (°)"].set(3.0)
    assert (loc.state.offset_xy, loc.state.offset_deg) == (0.2, 3.0)
    gui["Drop robot"].click()
    assert f.session.pick_mode == "robot"
    assert loc.text.content == "Click where to drop the robot on the map."
    f.session.click([5.0, 1.5])
    assert f.session.pick_mode is None and loc.text.content.startswith("Error ")
    assert "0.20 m / 3.0° off" in loc.text.content
    np.testing.assert_allclose(rec.robot_pose, [5.0, 1.5, 0.0])
    # Dragging the marker and letting go localizes at its pose (posted for the worker).
    assert rec.release_robot is not None
    rec.release_robot(np.array([2.0, 1.5, 0.4]), 5)
    assert abs(loc.state.truth[2] - 0.4) < 1e-9
    assert np.hypot(*(loc.state.estimate.pose[:2] - loc.state.truth[:2])) < 0.1
    gui["Global search"].set(True)
    f.session.pick("robot")
    f.session.click([5.0, 1.5])
    assert "global search" in loc.text.content


def test_the_rooms_map_learns_carved_returns_and_localizes_in_two_climbs() -> None:
    """A wide-beam log's map learns its returns carved on their arcs (as ``hecmap train``); a
    robot dropped on it is localized by :func:`hecmap.arcs.localize_window`'s two climbs; the
    trained map's explored space has its fans stopped at the map's grazing surfaces."""
    from hecmap.arcs import carved_points, carved_scan, fitted_on_carved, localize_window
    from hecmap.explored import swept_area
    from hecmap.io import load_log
    from hecmap.simulate import simulate_window

    f, rec, _ = built("room")
    s, log = f.session, load_log("room")
    assert s.data.returns == "carved" and s.source_text.content.endswith("· returns carved")
    np.testing.assert_allclose(s.data.points, carved_points(log), atol=1e-9)
    assert fitted_on_carved(s.model)  # recorded on Reset: the map file says so too
    assert s.data.explored.symmetric_difference(swept_area(log)).area < 1e-9  # uncut, at first
    f.training.run_to_end()
    stopped = swept_area(log, surfaces=s.model.nodes_)
    assert s.data.explored.symmetric_difference(stopped).area < 1e-6 * stopped.area
    assert not stopped.equals(swept_area(log))  # some fans did stop
    loc = f.localize
    loc.drop_robot([5.0, 1.5, 0.3])
    assert "carved, two climbs" in loc.text.content and loc.text.content.startswith("Error ")
    window = simulate_window(s.data.floor, [5.0, 1.5, 0.3], seed=loc.state.seed + 1)
    want = localize_window(loc._map(), window, loc._guess(window.pose[0]), seen=stopped)
    np.testing.assert_allclose(loc.state.estimate.pose, want.pose, atol=1e-9)
    assert np.hypot(*(loc.state.estimate.pose[:2] - window.pose[0, :2])) < 0.1
    drawn = carved_scan(window, stopped, want.pose).world_points()  # as the last climb placed it
    assert rec.count("scan") == drawn.shape[0]
    # the map file the page downloads records the carved returns


def test_the_downloaded_map_of_carved_returns_says_so(tmp_path) -> None:
    from hecmap.arcs import fitted_on_carved
    from hecmap.io.mapfile import load_map, read_header

    f, _, _ = built("room")
    f.training.run_to_end()
    path = tmp_path / "room.map"
    path.write_bytes(f.files.download_map())
    assert read_header(path)["extra"]["returns"] == "carved"
    assert fitted_on_carved(load_map(path))
    again, _, _ = built("room", map_path=str(path))  # loaded with its log: the same returns
    assert again.session.data.returns == "carved" and fitted_on_carved(again.session.model)


def test_a_laser_log_without_emulation_stays_on_the_axis(intel_log) -> None:
    """No beam width, no arcs: the map learns the axis returns and localizes in one climb."""
    from hecmap.arcs import fitted_on_carved

    f, _, _ = built(None)
    f.files.emulate = False
    laser = intel_log.subset(intel_log.scan < intel_log.scan[0] + 60)
    f.files._show_log("laser", laser, False)
    f.training.reset()
    assert f.session.data.returns == "axis" and "returns" not in f.session.source_text.content
    np.testing.assert_array_equal(f.session.data.points, laser.points())
    assert not fitted_on_carved(f.session.model)


def test_localize_needs_a_map() -> None:
    f, _, _ = built("room")
    with pytest.raises(ValueError, match="no map yet"):
        f.localize.drop_robot([5.0, 1.5, 0.0])


# --- view --------------------------------------------------------------------------------------


def test_view_toggles_layers_and_colours_points_as_the_map_changes() -> None:
    f, rec, gui = built("room")
    gui["Path polygons"].set(False)
    assert rec.visible["polygons"] is False
    gui["Colour points by node"].set(True)
    assert len(np.unique(rec.nodes["points.colors"].reshape(-1, 3), axis=0)) == 1  # no map yet
    f.training.step()
    first = rec.nodes["points.colors"].copy()
    assert first.shape == (f.session.data.points.shape[0], 3)
    f.training.run_to_end()
    after = rec.nodes["points.colors"]
    assert len(np.unique(after, axis=0)) > len(np.unique(first, axis=0))
    gui["Run"].click("Reset")  # no map: grey again
    assert len(np.unique(rec.nodes["points.colors"].reshape(-1, 3), axis=0)) == 1


def test_view_disables_the_floor_plan_for_a_log_without_one(tmp_path: Path) -> None:
    from hecmap.io import save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    log = simulate_log(load_plan("room"), np.array([[1.5, 4.8], [6.5, 4.8]]), seed=2)
    path = save_log(log, tmp_path / "walk.log")
    f, rec, gui = built(str(path))
    assert gui["Floor plan"].value is False and gui["Floor plan"].disabled
    assert rec.visible["walls"] is False and rec.count("walls") == 0
    assert "no floor plan" in f.session.source_text.content


# --- replay ------------------------------------------------------------------------------------


def test_replay_slider_draws_any_past_epoch_and_live_returns() -> None:
    from app.features.replay import MAX_EPOCHS

    f, rec, gui = built("room")
    r, t = f.replay, f.training
    gui["Epochs"].set(30)
    gui["Run"].click("Reset")
    seen: list = []
    f.session.epoch_done.connect(seen.append)
    gui["Run"].click("Play")
    while t.state.playing:  # drawn at most 30 times a second, every epoch recorded
        t.state.next_epoch_at = 0.0
        f.session.tick()
    assert [s.epoch for s in r.history] == list(range(1, 31)) and len(seen) == 30
    assert gui["Epoch shown"].max == 30 and gui["Epoch shown"].value == 30
    assert not gui["Epoch shown"].disabled
    gui["Epoch shown"].set(5)
    fifth = seen[4]
    assert r.shown == 5 and rec.count("ellipses") == 32 * fifth.means.shape[0]
    assert np.ptp(rec.nodes["ellipses"][..., 0]) > 0
    assert r.text.content.startswith("Showing epoch **5** of 30")
    np.testing.assert_array_equal(r.history[4].nodes.means, fifth.means)
    # The live map's path polygons and path are kept out of sight while epoch 5 is shown.
    assert all(rec.held[name] for name in LIVE_ONLY)
    live = f.session.n_nodes
    gui["Live"].click()
    assert r.shown is None and rec.count("ellipses") == 32 * live
    assert not any(rec.held[name] for name in LIVE_ONLY)
    assert r.text.content.startswith("Live: epoch 30 · 30 epochs kept")
    assert 0 < r.nbytes < 30 * 56 * max(s.means.shape[0] for s in seen) + 30 * 8 * 64
    # Scrubbing pauses training; the next epoch brings the live map back.
    gui["Epochs"].set(40)
    gui["Run"].click("Reset")
    assert r.history == [] and r.text.content == "No epochs yet."
    with pytest.raises(ValueError, match="no epochs"):
        r.show_epoch(1)
    for _ in range(3):
        gui["Run"].click("Step")
    gui["Run"].click("Play")
    gui["Epoch shown"].set(1)
    assert not t.state.playing and r.shown == 1
    with pytest.raises(ValueError, match="not kept"):
        r.show_epoch(9)
    gui["Run"].click("Step")
    assert r.shown is None and gui["Epoch shown"].value == 4
    assert MAX_EPOCHS >= 1000


def test_replay_builds_stills_while_idle_and_shows_epochs_by_visibility(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Once an epoch is asked for, the idle worker builds every past epoch's still (ellipses
    and births, newest first, a few a turn); an epoch with a still is then shown in place of
    the live layers, which are not redrawn; a new confidence or Reset drops them."""
    from app.features import replay
    from app.features.replay import EPOCH_LAYERS, STILLS_PER_TICK

    f, rec, gui = built("room")
    r, t = f.replay, f.training
    epochs = lambda: {n: v for n, v in rec.stills.items() if n.startswith("epoch")}  # noqa: E731

    def idle() -> None:  # the worker's idle turns, until the stills are all built
        for _ in range(40):
            f.session.tick()

    gui["Epochs"].set(12)
    gui["Run"].click("Reset")
    t.run_to_end()
    idle()
    assert epochs() == {}  # nothing asked for: nothing built
    gui["Epoch shown"].set(10)  # no still yet: drawn in place, over the live layer
    tenth = r.history[9]
    assert rec.still_shown is None and rec.count("ellipses") == 32 * tenth.nodes.n_nodes
    # Not right behind the move: the slider must rest STILLS_DELAY first.
    wait = f.session.tick()
    assert epochs() == {} and wait is not None and 0 < wait <= replay.STILLS_DELAY
    monkeypatch.setattr(replay, "STILLS_DELAY", 0.0)
    f.session.tick()
    assert set(epochs()) == {f"epoch{e}" for e in range(11, 11 - STILLS_PER_TICK, -1)}
    idle()
    assert set(epochs()) == {f"epoch{e}" for e in range(1, 12)}  # 12 is the live map
    fifth = r.history[4]
    still = rec.stills["epoch5"]
    assert still["ellipses"].shape[0] == 32 * fifth.nodes.n_nodes
    assert still["born"].shape[0] == style.BORN_VERTICES * fifth.born.size
    before = rec.nodes["ellipses"].copy()
    gui["Epoch shown"].set(5)
    assert r.shown == 5 and rec.still_shown == "epoch5"
    assert all(rec.held[name] for name in EPOCH_LAYERS + replay.LIVE_ONLY)
    np.testing.assert_array_equal(rec.nodes["ellipses"], before)  # not redrawn
    assert r.text.content.startswith("Showing epoch **5** of 12")
    gui["Live"].click()  # epoch 10 was drawn over the live layer: redrawn
    assert rec.still_shown is None and not any(rec.held[n] for n in EPOCH_LAYERS)
    live = rec.nodes["ellipses"].copy()
    assert live.shape[0] == 32 * f.session.n_nodes
    gui["Epoch shown"].set(3)
    gui["Live"].click()  # only a still was shown: the live layers just come back
    assert rec.still_shown is None and rec.nodes["ellipses"] is not None
    np.testing.assert_array_equal(rec.nodes["ellipses"], live)
    assert not any(rec.held[n] for n in EPOCH_LAYERS + replay.LIVE_ONLY)
    # Another confidence: the stills (drawn at the old one) go, and are built again.
    gui["Epoch shown"].set(4)
    f.planning.set_confidence(0.7)
    assert epochs() == {} and r.shown == 4 and rec.still_shown is None
    assert all(rec.held[name] for name in replay.LIVE_ONLY)
    idle()
    assert len(epochs()) == 11
    gui["Run"].click("Reset")
    idle()
    assert epochs() == {}
    # A budget of line segments: the newest epochs get stills, the rest are drawn in place.
    t.run_to_end()
    monkeypatch.setattr(replay, "STILL_SEGMENTS", 3 * 32 * f.session.n_nodes)
    gui["Epoch shown"].set(2)
    idle()
    assert 1 <= len(epochs()) <= 3 and "epoch11" in epochs()


def test_replay_live_returns_to_the_detail_level_shown() -> None:
    """*Live* after a past epoch draws the map at the *Detail level* the slider picks (it used
    to draw level 0); a confidence change while a past epoch is shown keeps that epoch."""
    from app import draw, style

    def segments(k: int) -> int:  # a ring per node, fewer vertices each on a fine level
        n = draw.ring_vertices(
            k, style.ELLIPSE_VERTICES, style.ELLIPSE_SEGMENTS, style.ELLIPSE_MIN_VERTICES
        )
        return k * n

    f, rec, gui = built("room")
    r, t = f.replay, f.training
    t.run_to_end()
    gui["Detail level"].set(2)
    levels, shown = t.shown_levels()
    fine = levels[shown].n_nodes
    assert shown == 2 and fine > levels[0].n_nodes and rec.count("ellipses") == segments(fine)
    gui["Epoch shown"].set(10)
    tenth = r.history[9].nodes.n_nodes
    assert r.shown == 10 and rec.count("ellipses") == segments(tenth) == 32 * tenth
    f.planning.set_confidence(0.7)
    assert r.shown == 10 and rec.count("ellipses") == segments(tenth)
    gui["Live"].click()
    assert r.shown is None and rec.count("ellipses") == segments(fine)
    assert rec.count("born") == 0
    # A map of many nodes draws each ring with fewer vertices, about ELLIPSE_SEGMENTS in all.
    assert segments(26) == 32 * 26 and segments(412) == 12 * 412 and segments(170) == 23 * 170


# --- node inspector ----------------------------------------------------------------------------


def test_a_settled_map_sorts_its_points_by_node_before_the_first_click(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Once the map has rested (here: trained to the end), the idle worker sorts the log's
    points by node (one pass of the points over the nodes), so the first click only draws: it
    makes no pass of its own. Nothing is sorted while training plays."""
    from app.features import node_info

    f, _, gui = built("room")
    s, node, t = f.session, f.node, f.training
    gui["Epochs"].set(6)
    gui["Run"].click("Reset")
    t.set_playing(True)
    t.step()
    for _ in range(5):
        s.tick()
    assert node._members is None  # playing: the map changes every epoch
    t.run_to_end()
    s.tick()
    assert node._members is None  # not rested yet
    monkeypatch.setattr(node_info, "HIGHLIGHT_DELAY", 0.0)
    s.tick()
    assert node._members is not None and node._members[0] is s.nodes
    passes: list[int] = []
    predict = s.model.predict
    monkeypatch.setattr(s.model, "predict", lambda x: passes.append(len(x)) or predict(x))
    k = int(np.argmax(s.nodes.counts))
    s.click(s.nodes.means[k])
    assert node.selected == k and node.info.n_points > 0 and passes == []


def test_node_highlights_are_built_hidden_when_settled_and_shown_by_visibility(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Once the map is settled and a node has been selected, the idle worker builds every
    node's highlight (its points and contour) as a hidden still, the largest nodes first, when
    the clicks rest; selecting a node then shows its still in place of the in-place layers.
    A new map, confidence, detail level or Reset drops them (the selection is drawn in place
    until they are built again); none are built while training plays; a budget of points
    leaves the smallest nodes drawn in place."""
    from app.features import node_info
    from app.features.node_info import HIGHLIGHT_LAYERS, level_points

    f, rec, gui = built("room")
    s, node, t = f.session, f.node, f.training
    nodes_of = lambda: {n for n in rec.stills if n.startswith("node")}  # noqa: E731
    in_place = lambda n: rec.count(n) if n in rec.nodes else 0  # noqa: E731

    def idle() -> None:
        for _ in range(40):
            s.tick()

    gui["Epochs"].set(12)
    gui["Run"].click("Reset")
    t.set_playing(True)
    for _ in range(3):
        t.step()
    idle()  # playing: the map changes every epoch, nothing is built
    assert nodes_of() == set() and node.highlights == ()
    t.run_to_end()
    idle()
    assert nodes_of() == set()  # no node selected yet: none built
    k = int(np.argmax(s.nodes.counts))
    s.click(s.nodes.means[k])  # drawn in place; the highlights follow once the clicks rest
    assert node.selected == k and in_place("selected_points") == node.info.n_points > 0
    wait = s.tick()
    assert nodes_of() == set() and wait is not None and 0 < wait <= node_info.HIGHLIGHT_DELAY
    monkeypatch.setattr(node_info, "HIGHLIGHT_DELAY", 0.0)
    s.tick()
    assert len(nodes_of()) == min(s.n_nodes, node_info.HIGHLIGHTS_PER_TICK)
    idle()
    labels = np.asarray(s.model.predict(s.data.points))
    have = [k for k in range(s.n_nodes) if np.any(labels == k)]
    assert node.highlights == tuple(have) and node.highlights_pending == 0
    still = rec.stills[f"node{k}"]
    mine = level_points((s.nodes,), 0, k, s.data.points, labels)
    np.testing.assert_allclose(still["selected_points"][:, :2], mine, atol=1e-6)
    assert still["selected"].shape[0] == 32 and rec.still_group[f"node{k}"] == "node"
    # Selecting shows its still (the in-place layers held out of sight), no new geometry.
    s.click(s.nodes.means[k])
    assert node.selected == k and rec.shown_stills["node"] == f"node{k}"
    assert all(rec.held[n] for n in HIGHLIGHT_LAYERS) and in_place("selected_points") == 0
    assert rec.showing("selected_points") == node.info.n_points == mine.shape[0]
    # Another confidence: the highlights go, the selection is drawn in place, then rebuilt.
    f.planning.set_confidence(0.7)
    assert nodes_of() == set() and "node" not in rec.shown_stills
    assert in_place("selected_points") == node.info.n_points and in_place("selected") == 32
    idle()
    assert node.highlights == tuple(have)
    s.click(s.nodes.means[k])
    assert rec.shown_stills["node"] == f"node{k}" and in_place("selected_points") == 0
    # The drawn level changes: the finer level's nodes get theirs.
    gui["Detail level"].set(2)
    s.tick()  # the next idle turn drops them; the level-0 selection is drawn in place
    assert "node" not in rec.shown_stills and len(nodes_of()) <= node_info.HIGHLIGHTS_PER_TICK
    assert node.selected == k and in_place("selected_points") == node.info.n_points
    idle()
    fine = t.shown_levels()[0][2]
    assert 0 < len(node.highlights) <= fine.n_nodes and max(node.highlights) < fine.n_nodes
    # Reset: all gone (also with no selection), the next map waits for a selection again.
    gui["Detail level"].set(0)
    idle()
    assert len(nodes_of()) == len(have)
    gui["Clear selection"].click()
    gui["Run"].click("Reset")
    assert node.selected is None and rec.shown_stills == {}
    idle()
    assert nodes_of() == set()
    # A budget of points: the largest nodes only; a small node is drawn in place.
    budget = s.data.points.shape[0] // 3
    monkeypatch.setattr(node_info, "HIGHLIGHT_POINTS", budget)
    t.run_to_end()
    idle()
    assert nodes_of() == set()
    counts = np.bincount(np.asarray(s.model.predict(s.data.points)), minlength=s.n_nodes)
    big, small = int(np.argmax(counts)), int(np.argmin(np.where(counts > 0, counts, 10**9)))
    s.click(s.nodes.means[big])
    idle()
    assert big in node.highlights and small not in node.highlights
    assert counts[list(node.highlights)].sum() <= budget
    s.click(s.nodes.means[small])
    if node.selected == small:
        assert "node" not in rec.shown_stills and in_place("selected_points") == counts[small]
    # A map that keeps changing (a tracking run learning changes) gets none.
    s.model.update(s.data.points[:200] + 0.01)
    t.show_model(s.model, playing=True)  # as a run shows each window's update
    idle()
    assert node.highlights == () and nodes_of() == set()
    t.show_model(s.model)  # the run paused: settled
    idle()
    assert node.highlights and not node.highlights_pending
    big = int(np.argmax(np.bincount(s.model.predict(s.data.points), minlength=s.n_nodes)))
    assert big in node.highlights
    # A new map (an upload added to it) drops them; the selection follows, drawn in place.
    s.click(s.nodes.means[big])
    assert rec.shown_stills["node"] == f"node{big}"
    t.add_points(s.data.points[:300] + 0.02)  # the map changes (as an upload added to it)
    assert nodes_of() == set() and "node" not in rec.shown_stills
    assert node.selected is not None and in_place("selected_points") > 0


def test_node_click_shows_its_points_axes_ks_and_age_and_follows_epochs() -> None:
    from app.features.node_info import MAX_IDS, NO_SELECTION, level_points
    from hecmap.compactness import ks_compactness

    f, rec, gui = built("room")
    s, node = f.session, f.node
    for _ in range(30):
        gui["Run"].click("Step")
    k = int(np.argmax(s.nodes.counts))
    centre = s.nodes.means[k]
    s.click(centre)  # nothing armed: the click selects
    assert node.selected == k
    info = node.info
    mine = s.data.points[s.model.predict(s.data.points) == k]
    ks = ks_compactness(mine, s.model.alpha, eps=s.model.eps)
    assert info.n_points == mine.shape[0] > 0 and rec.showing("selected_points") == mine.shape[0]
    assert info.ks_statistic == pytest.approx(ks.statistic)
    assert info.ks_critical == pytest.approx(ks.critical)
    assert info.axes_m == pytest.approx(tuple(s.nodes.sigmas[k]))
    assert info.age == s.model._age[k] and info.level == 0
    assert -90.0 <= info.heading_deg < 90.0
    assert node.text.content.startswith(f"**Node {k}** · level 0 · {mine.shape[0]} points")
    assert rec.showing("selected") == 32
    # The selection survives the next epochs while the node lives.
    for _ in range(3):
        gui["Run"].click("Step")
    if node.selected is not None:
        assert np.hypot(*(s.nodes.means[node.selected] - centre)) < 1.0
        assert node.text.content.startswith(f"**Node {node.selected}**")
    else:
        assert "pruned or divided" in node.text.content
    # A click where no contour reaches clears it; so does Reset.
    s.click([100.0, 100.0])
    assert node.selected is None and node.text.content.startswith("No node at")
    assert rec.showing("selected_points") == 0 and rec.showing("selected") == 0
    s.click(s.nodes.means[0])
    assert node.selected == 0
    # The selected node's id is written beside it; Node ids labels every node of the level.
    assert [t for t, _ in rec.nodes["labels:selected_id"]] == ["node 0"]
    gui["Node ids"].set(True)
    assert [t for t, _ in rec.nodes["labels:node_ids"]] == [str(i) for i in range(s.n_nodes)]
    gui["Run"].click("Reset")
    assert node.selected is None and node.text.content == NO_SELECTION
    assert rec.nodes["labels:selected_id"] == []
    # After training: the family in the levels of detail, and finer levels can be selected.
    f.training.run_to_end()
    levels = s.model.levels_
    assert len(levels) == 3
    s.click(s.nodes.means[0])
    kids = tuple(int(c) for c in np.flatnonzero(levels[1].parents == 0))
    assert node.info.parent is None and node.info.children == kids
    assert f"{len(kids)} child" in node.text.content and "no parent (level 0)" in node.text.content
    gui["Detail level"].set(2)
    f.session.tick()  # the ids follow the drawn level
    assert len(rec.nodes["labels:node_ids"]) == min(levels[2].n_nodes, MAX_IDS)
    k2 = int(np.argmax(levels[2].counts))
    s.click(levels[2].means[k2])
    assert node.selected == k2 and node.level == 2 and node.info.children is None
    parent = int(levels[2].parents[k2])
    assert node.info.parent == parent and f"parent node {parent} (level 1)" in node.text.content
    assert node.text.content.startswith(f"**Node {k2}** · level 2 ·")
    # Its points: those of its level-0 ancestor, nearest (Mahalanobis) among siblings below.
    lab0 = s.model.predict(s.data.points)
    pts = level_points(levels, 2, k2, s.data.points, lab0)
    assert pts.shape[0] == node.info.n_points == rec.showing("selected_points") > 0
    member = np.zeros(levels[2].n_nodes, int)
    for j in range(levels[2].n_nodes):
        member[j] = level_points(levels, 2, j, s.data.points, lab0).shape[0]
    assert member.sum() == s.data.points.shape[0]  # every point in exactly one finest node
    gui["Node ids"].set(False)
    assert rec.nodes["labels:node_ids"] == []
    gui["Detail level"].set(0)
    # An armed click goes to its mode, not to the inspector.
    gui["Pick start & goal"].click()
    s.click(s.nodes.means[0])
    assert node.level == 2 and f.planning.state.start is not None


# --- files -------------------------------------------------------------------------------------


def test_files_download_buttons() -> None:
    f, rec, gui = built("room")
    with pytest.raises(ValueError, match="no map yet"):
        gui["Download map"].click()
    with pytest.raises(ValueError, match="no polygons yet"):
        gui["Download polygons (GeoJSON)"].click()
    f.training.run_to_end()
    gui["Download map"].click(client_id=9)
    gui["Download polygons (GeoJSON)"].click(client_id=9)
    assert [(cid, name) for cid, name, _ in rec.downloads] == [
        (9, "room.map"),
        (9, "room-p90.geojson"),
    ]


def test_files_open_a_bundled_environment_or_an_uploaded_log_as_a_new_map(
    tmp_path: Path,
) -> None:
    from app.features.files import NO_ENVIRONMENT
    from app.upload import parse_upload
    from hecmap.io import save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    f, rec, gui = built("room")
    s, t = f.session, f.training
    t.run_to_end()
    assert gui["Environment"].props["options"] == (NO_ENVIRONMENT, "floor", "room")
    gui["Environment"].set("floor")
    # A new map from the floor: its data and plan, training from scratch, the view re-framed.
    assert s.data.source == "floor" and s.data.floor is not None and s.nodes is None
    assert t.state.epoch == 0 and not t.state.finished and rec.count("ellipses") == 0
    assert rec.bounds == s.data.bounds and "**floor**" in s.source_text.content
    assert gui["Environment"].value == NO_ENVIRONMENT and rec.notes[-1][0] == "New map"
    gui["Run"].click("Step")
    assert t.state.epoch == 1 and s.n_nodes > 0
    # An uploaded log: parsed whole (in the parser process in the app), then the same.
    log = simulate_log(load_plan("room"), np.array([[1.5, 4.8], [6.5, 4.8]]), seed=3)
    content = Path(save_log(log, tmp_path / "mine.log")).read_bytes()
    bad = "../x/evil.log", b"\x00\xff not a log" * 40, "train a new map from this log"
    with pytest.raises(ValueError, match=r"^evil\.log"):
        parse_upload(*bad)
    assert s.data.source == "floor" and t.state.epoch == 1  # a bad file changes nothing
    f.files.apply(parse_upload("mine.log", content, "train a new map from this log"), 4)
    assert s.data.source == "mine.log" and s.data.floor is None
    assert gui["Floor plan"].disabled and rec.visible["walls"] is False
    assert s.data.points.shape[0] == log.points().shape[0] and t.state.epoch == 0
    assert rec.notes[-1][:3] == ("New map", "mine.log: press Play or Step to train", 4)
    t.run_to_end()
    assert t.state.finished and s.fitted
    gui["Environment"].set("room")  # back to a log with a floor plan: its walls show again
    assert not gui["Floor plan"].disabled and gui["Floor plan"].value
    assert rec.visible["walls"] is True and rec.count("walls") > 10


def test_pictures_save_png_from_the_tabs_render_and_a_snapshot() -> None:
    import imageio.v3 as iio

    from app.features.pictures import png_bytes

    f, rec, gui = built("room")
    image = np.zeros((72, 120, 4), np.uint8)
    image[10:20, 30:60] = (200, 60, 40, 255)

    class Tab:
        camera = type("Camera", (), {"image_height": 72, "image_width": 120})()
        asked: tuple = ()

        def get_render(self, height: int, width: int, **kw: object) -> np.ndarray:
            self.asked = (height, width, kw["transport_format"])
            return image

    tab = Tab()
    content = f.pictures.save_png(tab, 3)
    assert tab.asked == (72, 120, "png")
    assert rec.downloads[-1][:2] == (3, "room.png") and content.startswith(b"\x89PNG")
    np.testing.assert_array_equal(iio.imread(content), image)
    with pytest.raises(ValueError, match="no tab"):
        f.pictures.save_png(None, None)
    with pytest.raises(ValueError, match="image"):
        png_bytes(np.zeros((3, 4)))
    gui["Save PNG"].click(client_id=5)  # no tab behind a fake event: the tab is told
    assert rec.notes[-1][:3] == ("Save PNG failed", "no tab to render from", 5)
    gui["Save snapshot (.viser)"].click(client_id=5)
    assert rec.downloads[-1][:2] == (5, "room.viser") and b"points" in rec.downloads[-1][2]
    assert rec.timeline == []  # no epochs yet: the scene alone
    for _ in range(7):
        gui["Run"].click("Step")
    gui["Save snapshot (.viser)"].click(client_id=5)
    kept = [h.nodes.n_nodes for h in f.replay.history]
    assert [len(fr["ellipses"]) for fr in rec.timeline] == [32 * k for k in kept]
    # A long training is spread over at most SNAPSHOT_EPOCHS frames, the last epoch included.
    three = f.replay.timeline(most=3)
    assert [len(fr["ellipses"]) for fr in three] == [32 * kept[i] for i in (0, 3, 6)]


# --- styles ------------------------------------------------------------------------------------


def test_every_layer_is_drawn_in_its_style_at_its_height() -> None:
    f, rec, _ = built("room")
    f.training.run_to_end()
    f.session.pick("start")
    f.session.click([1.3, 1.3])
    f.session.click([5.2, 4.6])
    f.localize.drop_robot([5.0, 1.5, 0.0])
    f.session.tick()
    layers = {
        "points": style.POINTS,
        "robot_path": style.ROBOT_PATH,
        "walls": style.WALLS,
        "ellipses": style.ELLIPSES,
        "path": style.PATH,
        "start": style.START,
        "goal": style.GOAL,
        "scan": style.SCAN,
        "ghost": style.GHOST,
        "polygons": style.POLYGONS,
    }
    for name, paint in layers.items():
        assert rec.paints[name] is paint, name
        if name != "polygons":  # (the recorder keeps a mesh's faces only)
            z = rec.nodes[name][..., 2]
            np.testing.assert_allclose(z, np.float32(paint.z), err_msg=name)


# --- the house ---------------------------------------------------------------------------------


def _app_imports() -> dict[str, set[str]]:
    """For every module under ``app/``: the ``app`` modules it imports by name, anywhere in it
    (module level, inside functions, under ``TYPE_CHECKING``). ``from app import draw`` names
    the module ``app.draw``; a package's own ``__init__`` running first is not counted."""
    modules = {
        ".".join(p.relative_to(APP.parent).with_suffix("").parts).removesuffix(".__init__"): p
        for p in APP.rglob("*.py")
    }
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found: set[str] = set()
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parent = package.rsplit(".", node.level - 1)[0]
                    base = f"{parent}.{base}" if base else parent
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    found.add(sub if sub in modules else base)
        graph[name] = found
    return graph


def test_app_imports_have_no_cycle() -> None:
    graph = _app_imports()
    assert {"app.server", "app.session", "app.features.training"} <= set(graph)
    inside = {m: {d for d in deps if d in graph and d != m} for m, deps in graph.items()}
    done: set[str] = set()

    def visit(m: str, path: list[str]) -> None:
        if m in path:
            cycle = [*path[path.index(m) :], m]
            raise AssertionError("import cycle: " + " -> ".join(cycle))
        if m in done:
            return
        for d in sorted(inside[m]):
            visit(d, [*path, m])
        done.add(m)

    for m in sorted(inside):
        visit(m, [])


def test_app_never_imports_test_or_benchmark_code() -> None:
    for module, deps in _app_imports().items():
        bad = {d for d in deps if d.split(".")[0] in ("tests", "benchmarks", "playwright")}
        assert not bad, f"{module} imports {sorted(bad)}"


def test_the_pure_modules_stay_free_of_viser() -> None:
    """Drawing, styles, the shared session, the worker and the upload parser (which runs in a
    child process) can be imported and tested without viser."""
    graph = _app_imports()

    def reach(m: str, seen: set[str]) -> set[str]:
        for d in graph.get(m, set()):
            if d not in seen:
                seen.add(d)
                reach(d, seen)
        return seen

    for m in ("app.draw", "app.style", "app.session", "app.worker", "app.upload"):
        assert not {d for d in reach(m, set()) if d.split(".")[0] == "viser"}, m


def test_session_signals_reach_followers_in_order() -> None:
    s = Session(Recorder())
    heard: list[str] = []
    s.map_changed.connect(lambda c: heard.append(f"a:{c.kind}"))
    s.map_changed.connect(lambda c: heard.append(f"b:{c.kind}"))
    from app.session import MapChange

    s.map_changed.emit(MapChange("settled"))
    assert heard == ["a:settled", "b:settled"]
    s.add_ticker(lambda: 0.5)
    s.add_ticker(lambda: None)
    s.add_ticker(lambda: 0.2)
    assert s.tick() == 0.2
