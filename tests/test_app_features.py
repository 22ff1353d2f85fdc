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
        "Confidence & planning",
        "Localize",
        "View",
        "Files",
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
