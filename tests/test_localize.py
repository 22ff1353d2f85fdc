"""Localization: the hill climb converges, never goes down, knows when it is lost, and the three
map kinds (HEC model, certainty grid, raw points) share one interface."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hecmap.io.floorplan import load_plan
from hecmap.localize import (
    Climb,
    ClimbStep,
    GlobalResult,
    HECScorer,
    LocalizeResult,
    PointMap,
    as_scan_points,
    global_localize,
    iter_localize,
    localize,
    make_scorer,
)
from hecmap.nodes import Nodes
from hecmap.se2 import robot_to_world
from hecmap.simulate import simulate_log, simulate_scan

TRUE = np.array([2.5, 2.0, 0.4])


def segment_map(segments: np.ndarray, chunk: float = 0.5, thickness: float = 0.03) -> Nodes:
    """A map like a fitted HEC model's: one thin Gaussian per ``chunk`` of each wall.

    Built straight from the floor plan so these tests do not depend on training a model.
    """
    means, covs, counts = [], [], []
    for x0, y0, x1, y1 in segments:
        length = math.hypot(x1 - x0, y1 - y0)
        n = max(1, round(length / chunk))
        u = np.array([x1 - x0, y1 - y0]) / max(length, 1e-12)
        v = np.array([-u[1], u[0]])
        part = length / n
        for i in range(n):
            t = (i + 0.5) / n
            means.append([x0 + t * (x1 - x0), y0 + t * (y1 - y0)])
            covs.append(part**2 / 12 * np.outer(u, u) + thickness**2 * np.outer(v, v))
            counts.append(max(1, round(part * 100)))
    return Nodes(np.array(means), np.array(covs), np.array(counts))


@pytest.fixture(scope="module")
def room() -> SimpleNamespace:
    plan = load_plan("room")
    return SimpleNamespace(plan=plan, map=segment_map(plan.segments()))


@pytest.fixture(scope="module")
def scan(room: SimpleNamespace):
    """A narrow-beam scan (a laser-like ring): its points lie on the walls the map was made of.

    Sonar scans (25° cones) place points on the beam axis, off the walls; they are matched against
    maps learnt from sonar (``test_converges_with_a_trained_hec_model`` and the benchmark)."""
    return simulate_scan(room.plan, TRUE, turns=4, transducers=32, beam_width_deg=2.0, seed=3)


def pose_error(pose: np.ndarray, true: np.ndarray) -> tuple[float, float]:
    dxy = float(np.hypot(*(pose[:2] - true[:2])))
    dth = abs((pose[2] - true[2] + math.pi) % (2 * math.pi) - math.pi)
    return dxy, math.degrees(dth)


def offset_guess(true: np.ndarray, dist: float, deg: float, angle: float) -> np.ndarray:
    return true + np.array([dist * math.cos(angle), dist * math.sin(angle), math.radians(deg)])


@pytest.mark.parametrize("angle", [0.0, 1.3, 2.9, 4.4])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_converges_from_03m_5deg(room, scan, angle, sign) -> None:
    guess = offset_guess(TRUE, 0.3, 5.0 * sign, angle)
    r = localize(room.map, scan, guess)
    dxy, dth = pose_error(r.pose, TRUE)
    assert dxy < 0.05 and dth < 1.0, (dxy, dth)
    assert r.converged and r.moves >= 5
    assert r.confidence > 0.7


def test_converges_with_a_trained_hec_model(room) -> None:
    """Sonar against an HEC model learnt from sonar, on the benchmark's protocol: the map from the
    even ring readings of a simulated drive, scans from windows of 8 odd readings, each climb
    started 0.3 m / 5° off. Sonar arcs and a map of a dozen nodes blur the optimum, so the final
    error is not tiny, but every climb must cut both errors, heading included, to at most 0.6 of
    the start (0.18 m, 3°), and the median to 0.4 of it in position (0.12 m) and half in heading
    (2.5°): measured (seeded, deterministic) 0.17 m / 2.6° worst, 0.08 m / 1.9° median. The
    benchmark's success rates at (0.25 m, 5°) and (0.10 m, 2°) are measured there."""
    from hecmap import model as model_mod
    from hecmap.log import scan_from_log

    log = simulate_log(room.plan, seed=1)
    even, odd = log.subset(log.scan % 2 == 0), log.subset(log.scan % 2 == 1)
    model = model_mod.HECKohonen(random_state=0).fit(even.points())
    scorer = make_scorer(model)
    start_xy, start_deg = 0.3, 5.0
    errors = []
    for start in (10, 40, 70):
        scan = scan_from_log(odd, start, 8)
        for k, angle in enumerate((0.4, 2.0, 3.7, 5.1)):
            guess = offset_guess(scan.pose, start_xy, start_deg if k % 2 else -start_deg, angle)
            assert pose_error(guess, scan.pose) == pytest.approx((start_xy, start_deg))
            r = localize(scorer, scan, guess)
            dxy, dth = pose_error(r.pose, scan.pose)
            assert dxy <= 0.6 * start_xy and dth <= 0.6 * start_deg, (start, angle, dxy, dth)
            assert r.confidence > 0.5
            errors.append((dxy, dth))
    median_xy, median_deg = np.median(errors, axis=0)
    assert median_xy <= 0.4 * start_xy and median_deg <= 0.5 * start_deg, (median_xy, median_deg)


def test_iter_localize_never_decreases_and_matches_localize(room, scan) -> None:
    guess = offset_guess(TRUE, 0.45, -9.0, 2.0)
    steps = list(iter_localize(room.map, scan, guess))
    assert all(isinstance(s, ClimbStep) for s in steps)
    np.testing.assert_allclose(steps[0].pose, guess)  # the first yield is the guess itself
    scores = np.array([s.score for s in steps])
    assert np.all(np.diff(scores) > 0)
    # Steps only halve, from the paper's 1 ft / 1 deg towards 1/8 ft / 1/8 deg.
    sx = np.array([s.step_xy for s in steps])
    assert sx[0] == pytest.approx(0.3048) and np.all(np.diff(sx) <= 0)
    assert np.all(np.diff([s.evaluations for s in steps]) > 0)
    r = localize(room.map, scan, guess)
    # Every batch scores the 6 moves; each of the 4 step sizes ends with a batch that fails.
    assert (r.evaluations - 1) % 6 == 0
    assert r.evaluations >= 1 + 6 * (r.moves + 4)
    np.testing.assert_allclose(r.pose, steps[-1].pose)
    assert r.score == pytest.approx(steps[-1].score)
    assert r.moves == len(steps) - 1 and r.path.shape == (r.moves + 1, 3)
    np.testing.assert_allclose(r.path[-1], r.pose)
    # Each accepted move changes one coordinate by the step in force.
    d = np.abs(np.diff(r.path, axis=0))
    assert np.all(np.count_nonzero(d > 1e-12, axis=1) == 1)


def test_score_is_highest_near_the_true_pose(room, scan) -> None:
    scorer = make_scorer(room.map)
    prepared = scorer.prepare(as_scan_points(scan))
    poses = TRUE + np.array([[0, 0, 0], [0.3, 0, 0], [0, -0.3, 0], [0, 0, 0.15]])
    s = scorer.score(prepared, poses)
    assert s[0] == s.max()


def test_focus_cache_equals_full_score(room, scan) -> None:
    rng = np.random.default_rng(0)
    for soft in (False, True):
        scorer = HECScorer(room.map, soft=soft)
        prepared = scorer.prepare(as_scan_points(scan))
        focus = scorer.focus(prepared, TRUE, slack=0.5)
        reach = np.hypot(*scan.points.T).max()
        # Poses that move no point more than the slack: shift + reach * turn <= 0.5.
        shift = rng.uniform(0, 0.25, 40)
        turn = rng.uniform(-1, 1, 40) * 0.24 / reach
        ang = rng.uniform(0, 2 * np.pi, 40)
        poses = TRUE + np.column_stack((shift * np.cos(ang), shift * np.sin(ang), turn))
        tol = 1e-4 if soft else 1e-10  # soft: nodes below e^-12 of the best are left out
        np.testing.assert_allclose(
            focus.score(poses), scorer.score(prepared, poses), rtol=tol, atol=tol
        )


def test_focus_scores_samples_no_node_reaches_at_the_floor(room, scan) -> None:
    """Samples 50 m away reach no node: the focus pairs them with nothing but still scores
    them, at the outlier floor, exactly as the full score does (both score modes)."""
    far = np.vstack((as_scan_points(scan), [[50.0, 50.0], [-60.0, 40.0]]))
    poses = TRUE + np.array([[0.0, 0.0, 0.0], [0.05, -0.05, 0.01]])
    for soft in (False, True):
        scorer = HECScorer(room.map, soft=soft)
        prepared = scorer.prepare(far)
        focus = scorer.focus(prepared, TRUE, slack=0.5)
        values = focus.values(poses)
        np.testing.assert_allclose(values[:, -2:], scorer._log_out, rtol=1e-9)
        tol = 1e-4 if soft else 1e-10
        np.testing.assert_allclose(
            focus.score(poses), scorer.score(prepared, poses), rtol=tol, atol=tol
        )


def test_no_overlap_gives_low_confidence(room, scan) -> None:
    good = localize(room.map, scan, TRUE)
    assert good.confidence > 0.8
    # A scan of another building (the bundled floor's corridor end) climbed in the room...
    floor = load_plan("floor")
    other = simulate_scan(
        floor, [1.0, 7.5, 0.3], turns=4, transducers=32, beam_width_deg=2.0, seed=3
    )
    # ... and a scan of pure clutter: neither is explained, whatever pose the climb ends at.
    clutter = np.random.default_rng(0).uniform(-3.0, 3.0, (80, 2))
    for alien in (other, clutter):
        r = localize(room.map, alien, TRUE)
        assert r.confidence < 0.3, r.confidence
        assert r.score < good.score - 1.0
    # A scan placed far outside the map: nothing explained, no move improves the floor score.
    far = localize(room.map, scan, TRUE + np.array([40.0, 40.0, 0.0]))
    assert far.confidence == 0.0 and far.moves == 0


def test_three_map_kinds_share_one_interface(room, scan) -> None:
    from hecmap import grid as grid_mod

    log = simulate_log(room.plan, seed=1)
    maps = {
        "hec": room.map,
        "grid": grid_mod.CertaintyGrid.from_log(log, resolution=0.05),
        "points": PointMap(log.points()),
    }
    guess = offset_guess(TRUE, 0.25, 4.0, 0.7)
    for kind, m in maps.items():
        r = localize(m, scan, guess)
        assert isinstance(r, LocalizeResult) and r.kind == kind
        dxy, dth = pose_error(r.pose, TRUE)
        assert dxy < 0.15 and dth < 3.0, (kind, dxy, dth)
        assert 0.0 <= r.confidence <= 1.0 and r.evaluations > 6 * r.moves
        steps = list(iter_localize(m, scan, guess))
        assert np.all(np.diff([s.score for s in steps]) > 0)
        # A prebuilt scorer gives the same answer as the map itself.
        again = localize(make_scorer(m), scan, guess)
        np.testing.assert_allclose(again.pose, r.pose)
        assert set(r.to_dict()) >= {"pose", "score", "moves", "evaluations", "confidence"}


def test_global_localize_finds_the_room_and_the_pose(room) -> None:
    floor = load_plan("floor")
    maps = {"room": room.map, "floor": segment_map(floor.segments())}
    truth = np.array([5.0, 1.5, -2.0])
    scan = simulate_scan(room.plan, truth, turns=4, transducers=32, beam_width_deg=2.0, seed=7)
    g = global_localize(maps, scan)
    assert isinstance(g, GlobalResult)
    assert g.map == "room"
    dxy, dth = pose_error(g.pose, truth)
    assert dxy < 0.1 and dth < 2.0, (dxy, dth)
    assert g.margin > 0 and g.runner_up_score < g.score
    assert set(g.per_map) == {"room", "floor"}
    assert g.candidates > 100 and g.climbs >= 2
    d = g.to_dict()
    assert d["map"] == "room" and len(d["pose"]) == 3
    # A single unnamed map (or scorer) works too, with its own scorer options and climb.
    scorer = make_scorer(room.map, spread=0.12, soft=False)
    single = global_localize(scorer, scan, climb=Climb(min_step_xy=0.02))
    assert single.map == "" and single.margin >= 0
    assert pose_error(single.pose, truth)[0] < 0.1


def test_global_localize_around_a_pose_searches_only_near_it(room) -> None:
    """The tracker's re-localization: a search over a disc of poses about a rough guess."""
    truth = np.array([5.0, 1.5, -2.0])
    scan = simulate_scan(room.plan, truth, turns=4, transducers=32, beam_width_deg=2.0, seed=7)
    guess = truth + np.array([1.2, -0.6, math.radians(20)])
    near = global_localize(room.map, scan, around=guess, radius=(2.0, math.radians(40)))
    dxy, dth = pose_error(near.pose, truth)
    assert dxy < 0.1 and dth < 2.0, (dxy, dth)
    whole = global_localize(room.map, scan)
    assert near.candidates < whole.candidates
    # a disc of radius 0 and no heading range is the guess alone
    assert global_localize(room.map, scan, around=guess, radius=(0.0, 0.0)).candidates == 1
    with pytest.raises(ValueError, match="radius"):
        global_localize(room.map, scan, around=guess, radius=(-1.0, 0.1))
    with pytest.raises(ValueError, match="around"):
        global_localize(room.map, scan, around=(0.0, math.nan, 0.0))


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.zeros((0, 2)), "at least 3"),
        (np.array([[0.0, 1.0], [np.nan, 2.0], [1.0, 1.0], [2.0, 2.0]]), "NaN"),
        (np.array([[0.0, 1.0], [np.inf, 2.0], [1.0, 1.0]]), "NaN or infinite"),
        (np.zeros((5, 3)), r"shape \(N, 2\)"),
        (np.zeros(6), r"shape \(N, 2\)"),
        ([["a", "b"]], "must be numbers"),
    ],
)
def test_bad_scans_raise_clear_errors(room, bad, match) -> None:
    with pytest.raises(ValueError, match=match):
        localize(room.map, bad, TRUE)
    with pytest.raises(ValueError, match=match):
        global_localize(room.map, bad)


def test_bad_guess_map_and_steps(room, scan) -> None:
    with pytest.raises(ValueError, match="guess"):
        localize(room.map, scan, [1.0, 2.0])
    with pytest.raises(ValueError, match="guess"):
        localize(room.map, scan, [1.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="cannot localize against a dict"):
        localize({"a": 1}, scan, TRUE)
    with pytest.raises(ValueError, match="steps must be > 0"):
        localize(room.map, scan, TRUE, climb=Climb(step_xy=0.0))
    with pytest.raises(ValueError, match="steps must be > 0"):
        Climb(step_theta=float("nan"))
    with pytest.raises(ValueError, match="smallest steps"):
        localize(room.map, scan, TRUE, climb=Climb(min_step_xy=1.0))
    with pytest.raises(ValueError, match="max_moves"):
        Climb(max_moves=2.5)  # type: ignore[arg-type]
    three_d = Nodes(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), np.ones(2))
    with pytest.raises(ValueError, match="2-D map"):
        localize(three_d, scan, TRUE)
    with pytest.raises(ValueError, match=r"unknown option 'sprad' for HECScorer.*spread, outlier"):
        make_scorer(room.map, sprad=0.2)
    with pytest.raises(ValueError, match="already-built scorer"):
        make_scorer(make_scorer(room.map), spread=0.2)
    with pytest.raises(ValueError, match="PointMap"):
        PointMap(np.zeros((0, 2)))


def test_climb_defaults_are_the_papers_steps(room, scan) -> None:
    c = Climb()
    assert c.step_xy == pytest.approx(0.3048) and c.min_step_xy == pytest.approx(0.3048 / 8)
    assert c.step_theta == pytest.approx(math.radians(1)) and c.min_step_theta == pytest.approx(
        math.radians(1 / 8)
    )
    guess = offset_guess(TRUE, 0.25, 4.0, 0.7)
    default = localize(room.map, scan, guess)
    assert np.array_equal(localize(room.map, scan, guess, climb=Climb()).pose, default.pose)
    capped = localize(room.map, scan, guess, climb=Climb(max_moves=2))
    assert capped.moves == 2 and not capped.converged and default.converged
    no_halving = Climb(min_step_xy=0.3048, min_step_theta=math.radians(1.0))
    coarse = localize(room.map, scan, guess, climb=no_halving)
    assert coarse.evaluations < default.evaluations  # no halving below the first steps
    steps = list(iter_localize(room.map, scan, guess, climb=Climb(step_xy=0.1, min_step_xy=0.1)))
    assert all(s.step_xy == 0.1 for s in steps)


def test_scan_points_move_to_the_world_rigidly() -> None:
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(20, 2))
    poses = np.array([[1.0, -2.0, 0.7], [0.0, 0.0, 0.0]])
    out = robot_to_world(pts, poses)
    assert out.shape == (2, 20, 2)
    np.testing.assert_allclose(out[1], pts)
    d0 = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    d1 = np.linalg.norm(out[0][:, None] - out[0][None], axis=-1)
    np.testing.assert_allclose(d0, d1, atol=1e-12)
    np.testing.assert_allclose(
        out[0][0],
        [1.0, -2.0]
        + np.array([[math.cos(0.7), -math.sin(0.7)], [math.sin(0.7), math.cos(0.7)]]) @ pts[0],
    )
    np.testing.assert_allclose(robot_to_world(pts, poses[0]), out[0])


def test_many_node_maps_use_the_neighbour_index(room, scan) -> None:
    # Split every wall finely: > dense_limit nodes switches the scorer to the KD-tree path.
    fine = segment_map(room.plan.segments(), chunk=0.1)
    scorer = make_scorer(fine)
    assert isinstance(scorer, HECScorer) and scorer.n_nodes > 48 and scorer._tree is not None
    dense = make_scorer(fine, dense_limit=10_000)
    prepared = scorer.prepare(as_scan_points(scan))
    np.testing.assert_allclose(
        scorer.score(prepared, TRUE[None]), dense.score(prepared, TRUE[None]), rtol=1e-6
    )
    r = localize(scorer, scan, offset_guess(TRUE, 0.3, 5.0, 1.0))
    dxy, dth = pose_error(r.pose, TRUE)
    assert dxy < 0.05 and dth < 1.0


def test_cli_localize_local_global_and_errors(tmp_path, capsys) -> None:
    import json

    from hecmap.cli import main
    from hecmap.io.mapfile import save_map
    from hecmap.model import HECKohonen

    plan = load_plan("room")
    model = HECKohonen(random_state=0).fit(simulate_log(plan, seed=1).points())
    map_path = tmp_path / "room.map"
    save_map(model, map_path)
    truth = np.array([3.0, 1.2, 0.0])
    scan_path = tmp_path / "scan.txt"
    np.savetxt(scan_path, simulate_scan(plan, truth, turns=12, seed=2).points)

    assert (
        main(["localize", str(map_path), str(scan_path), "--guess", "3.2,1.0,0.08", "--json"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["kind"] == "hec" and out["points"] > 100 and out["guess"] == [3.2, 1.0, 0.08]
    dxy, dth = pose_error(np.array(out["pose"]), truth)
    start_xy, start_deg = pose_error(np.array(out["guess"]), truth)  # 0.28 m, 4.6°
    # The climb cuts the error (measured: to 0.03 m, 2.5°), heading included.
    assert dxy <= start_xy / 3 and dth <= 0.6 * start_deg, (dxy, dth)

    assert main(["localize", str(map_path), str(scan_path), "--global", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["map"] == "room" and out["candidates"] > 0 and "margin" in out

    assert main(["localize", str(map_path), str(scan_path), "--guess", "3.2,1.0,0.08"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("pose: x=") and "confidence" in text

    # A point file has no pose: without --guess or --global that is a one-line user error.
    assert main(["localize", str(map_path), str(scan_path)]) == 2
    assert "give --guess" in capsys.readouterr().err
    assert main(["localize", str(map_path), str(scan_path), "--guess", "1,2"]) == 2
    assert "--guess needs 3" in capsys.readouterr().err
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2\n")
    assert main(["localize", str(map_path), str(bad), "--guess", "0,0,0"]) == 2
    assert "at least 3" in capsys.readouterr().err


def test_focus_through_the_kd_tree_equals_the_dense_focus(room, scan) -> None:
    """A large map's focus pairs each sample only with the nodes whose contour can reach it
    (a KD-tree over the means): it must score like the dense focus, which pairs every sample
    with every node (the same map, dense_limit above and below its node count)."""
    rng = np.random.default_rng(1)
    for soft in (False, True):
        dense = HECScorer(room.map, soft=soft, dense_limit=100_000)
        tree = HECScorer(room.map, soft=soft, dense_limit=4)
        assert dense._tree is None and tree._tree is not None
        prepared = dense.prepare(as_scan_points(scan))
        a, b = dense.focus(prepared, TRUE, slack=0.5), tree.focus(prepared, TRUE, slack=0.5)
        assert b._logc.shape[0] <= a._logc.shape[0]  # never more nodes per sample
        reach = np.hypot(*scan.points.T).max()
        shift = rng.uniform(0, 0.25, 40)
        turn = rng.uniform(-1, 1, 40) * 0.24 / reach
        ang = rng.uniform(0, 2 * np.pi, 40)
        poses = TRUE + np.column_stack((shift * np.cos(ang), shift * np.sin(ang), turn))
        tol = 1e-4 if soft else 1e-10
        np.testing.assert_allclose(b.score(poses), a.score(poses), rtol=tol, atol=tol)
