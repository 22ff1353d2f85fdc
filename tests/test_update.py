"""HECKohonen.update grows where the points are new, keeps what they do not touch, and removes
only the nodes it is told are gone (issue 15, item 3)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from hecmap.io import load_log
from hecmap.io.mapfile import decode_map, encode_map, load_map, save_map
from hecmap.levels import check_levels
from hecmap.model import FAR_LEVEL, HECKohonen, UpdateStats

SHIFT = np.array([1000.0, 0.0])  # the same room again, 1 km east


@pytest.fixture(scope="module")
def room_points() -> np.ndarray:
    return load_log("room").points()


@pytest.fixture(scope="module")
def room_map(room_points: np.ndarray) -> HECKohonen:
    return HECKohonen(random_state=0).fit(room_points)


@pytest.fixture(scope="module")
def shifted(room_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The shifted room split in two: points to learn, and held-out points to score."""
    X = room_points + SHIFT
    order = np.random.default_rng(0).permutation(X.shape[0])
    return X[order[::2]], X[order[1::2]]


@pytest.fixture(scope="module")
def updated(room_map: HECKohonen, shifted: tuple[np.ndarray, np.ndarray]) -> HECKohonen:
    return copy.deepcopy(room_map).update(shifted[0])


def _in_new_room(model: HECKohonen) -> np.ndarray:
    return np.flatnonzero(model.means_[:, 0] > 500.0)


def test_shifted_room_gets_its_own_nodes(
    room_map: HECKohonen, updated: HECKohonen, shifted: tuple[np.ndarray, np.ndarray]
) -> None:
    learn, held_out = shifted
    k = room_map.nodes_.n_nodes
    new = _in_new_room(updated)
    assert new.size >= 5 and set(new) == set(range(k, updated.nodes_.n_nodes))
    # no node is stretched between the rooms (the old update made one 2.58 m sigma node)
    assert np.sqrt(updated.nodes_.eigenvalues[:, 0]).max() < 2.0
    # the new room's nodes model it as well as a fresh fit on the same points (0.1 nats/point)
    fresh = HECKohonen(random_state=0).fit(learn)
    ll_fresh = fresh.score(held_out)
    ll_updated = float(np.mean(updated.nodes_.subset(new).log_density(held_out)))
    assert ll_updated > ll_fresh - 0.1, (ll_updated, ll_fresh)
    stats = updated.last_update_
    assert isinstance(stats, UpdateStats)
    assert stats.points == learn.shape[0] == stats.far and stats.near == 0
    assert stats.seeded > 0.95 * learn.shape[0] and stats.seeded + stats.ignored == stats.far
    assert stats.nodes_before == k and stats.nodes_after == updated.nodes_.n_nodes
    assert stats.added == new.size and stats.removed == 0


def test_shifted_room_leaves_the_old_room_in_place(
    room_map: HECKohonen, updated: HECKohonen, room_points: np.ndarray
) -> None:
    k = room_map.nodes_.n_nodes
    moved = np.linalg.norm(updated.means_[:k] - room_map.means_, axis=1)
    assert moved.max() < 0.01  # the 1 cm; in fact to rounding
    np.testing.assert_allclose(updated.covariances_[:k], room_map.covariances_, rtol=1e-9)
    np.testing.assert_array_equal(updated.counts_[:k], room_map.counts_)
    old = updated.nodes_.subset(np.arange(k))
    before = room_map.nodes_.log_density(room_points)
    np.testing.assert_allclose(old.log_density(room_points), before)


def test_one_point_or_a_handful_changes_no_node_count(
    room_map: HECKohonen, room_points: np.ndarray
) -> None:
    k = room_map.nodes_.n_nodes
    for X in (room_points[:1], room_points[100:105]):
        m = copy.deepcopy(room_map).update(X)
        assert m.nodes_.n_nodes == k
        moved = np.linalg.norm(m.means_ - room_map.means_, axis=1)
        assert moved.max() < 0.01  # a few points among hundreds move a node by millimetres
        assert int(m.counts_.sum()) == int(room_map.counts_.sum()) + X.shape[0]
        assert m.last_update_.near == X.shape[0]


def test_a_handful_of_far_points_is_not_learned(room_map: HECKohonen) -> None:
    scattered = np.array([[50.0, 0.0], [-40.0, 30.0], [20.0, -60.0], [0.0, 90.0]])
    m = copy.deepcopy(room_map).update(scattered)
    stats = m.last_update_
    assert stats.far == stats.ignored == 4 and stats.seeded == 0
    # nothing stretched toward them (the nodes come back to rounding: 1e-15 m)
    np.testing.assert_allclose(m.means_, room_map.means_, rtol=0, atol=1e-9)
    np.testing.assert_allclose(m.covariances_, room_map.covariances_, rtol=1e-9)


def test_nodes_the_new_points_do_not_reach_keep_their_shape(room_map: HECKohonen) -> None:
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    # a second run of the room, of which only the south-west corner is kept: the nodes there
    # learn, the rest must not move
    run = simulate_log(load_plan("room"), seed=4).points()
    run = run[(run[:, 0] < 3.0) & (run[:, 1] < 2.0)]
    m = copy.deepcopy(room_map).update(run)
    assert m.nodes_.n_nodes >= room_map.nodes_.n_nodes
    k = room_map.nodes_.n_nodes
    gap = np.min(np.linalg.norm(room_map.means_[:, None] - run[None], axis=2), axis=1)
    far = gap > 2.0
    assert far.sum() >= 3
    np.testing.assert_allclose(m.means_[:k][far], room_map.means_[far], rtol=0, atol=1e-9)
    np.testing.assert_allclose(m.covariances_[:k][far], room_map.covariances_[far], rtol=1e-9)
    touched = ~far
    assert not np.allclose(m.means_[:k][touched], room_map.means_[touched])  # they did learn


def test_gone_removes_exactly_those_nodes_and_their_retained_points(
    room_map: HECKohonen, room_points: np.ndarray
) -> None:
    k = room_map.nodes_.n_nodes
    keep = np.setdiff1d(np.arange(k), [2, 5])
    for gone in ([2, 5], np.isin(np.arange(k), [2, 5]), np.array([5, 2, 2])):
        m = copy.deepcopy(room_map).update(np.empty((0, 2)), gone=gone)
        assert m.nodes_.n_nodes == k - 2 and m.last_update_.removed == 2
        np.testing.assert_allclose(m.means_, room_map.means_[keep], atol=1e-9)
        # what stays retained are the kept nodes' own retained points, under their new numbers
        pairs = zip(room_map.retained_points_, room_map.retained_labels_, strict=True)
        old = {tuple(p): lab for p, lab in pairs}
        now = [old.get(tuple(p), -1) for p in m.retained_points_]
        np.testing.assert_array_equal(keep[m.retained_labels_], now)
        check_levels(m.levels_)
    # with new points too: the gone nodes go first, the points are then learned
    m = copy.deepcopy(room_map).update(room_points[:3], gone=[0])
    assert m.nodes_.n_nodes == k - 1 and m.last_update_.near == 3


@pytest.mark.parametrize(
    ("gone", "message"),
    [
        (np.ones(3, dtype=bool), r"a boolean mask needs one entry per node \(\d+\), got shape"),
        ([0, 999], r"gone names node 999, but the map's nodes are 0\.\.\d+"),
        ([-1], r"gone names node -1"),
        ([1.0, 2.0], "gone must be node indices"),
        ("node 3", "gone must be node indices"),
        ([[1, 2]], "gone must be node indices"),
    ],
)
def test_bad_gone_is_refused_and_the_map_unchanged(
    room_map: HECKohonen, gone: object, message: str
) -> None:
    m = copy.deepcopy(room_map)
    with pytest.raises(ValueError, match=message):
        m.update(np.empty((0, 2)), gone=gone)
    np.testing.assert_array_equal(m.means_, room_map.means_)


def test_gone_cannot_empty_the_map(room_map: HECKohonen) -> None:
    m = copy.deepcopy(room_map)
    with pytest.raises(ValueError, match="a map keeps at least one"):
        m.update(np.empty((0, 2)), gone=np.ones(m.nodes_.n_nodes, dtype=bool))
    assert m.nodes_.n_nodes == room_map.nodes_.n_nodes


def test_updated_map_has_consistent_levels_and_round_trips(
    updated: HECKohonen, shifted: tuple[np.ndarray, np.ndarray], tmp_path: Path
) -> None:
    levels = updated.levels_
    assert len(levels) == 3 and all(level.calibration is not None for level in levels)
    assert np.array_equal(levels[0].means, updated.means_)
    check_levels(levels)
    # the finer levels reach the new room too
    assert all((level.means[:, 0] > 500.0).sum() >= _in_new_room(updated).size for level in levels)
    path = save_map(updated, tmp_path / "two-rooms.map")
    loaded = load_map(path)
    np.testing.assert_array_equal(loaded.means_, updated.means_)
    np.testing.assert_array_equal(loaded.retained_labels_, updated.retained_labels_)
    assert [lv.n_nodes for lv in loaded.levels_] == [lv.n_nodes for lv in levels]
    # and keeps updating: the same points again are near now, and grow nothing
    again = decode_map(encode_map(loaded)).update(shifted[0][:200])
    assert again.last_update_.far < 10 and again.nodes_.n_nodes == updated.nodes_.n_nodes


def test_map_without_retained_points_still_keeps_its_nodes(
    room_map: HECKohonen, room_points: np.ndarray
) -> None:
    bare = decode_map(encode_map(room_map, retained=False))
    assert bare.retained_points_.shape[0] == 0
    k = bare.nodes_.n_nodes
    bare.update(room_points[:40])  # the nodes stand in as their sigma points
    assert bare.nodes_.n_nodes == k
    assert np.linalg.norm(bare.means_ - room_map.means_, axis=1).max() < 0.05


def test_far_means_outside_every_calibrated_contour(room_map: HECKohonen) -> None:
    nodes = room_map.nodes_
    assert nodes.calibration is not None
    # along a node's major axis: just inside its calibrated FAR_LEVEL contour is near; far
    # outside the room is far; and the room's own points are almost all near
    k = int(np.argmax(room_map.counts_))
    r = float(nodes.radius(FAR_LEVEL))
    axis = nodes.eigenvectors[k][:, 0] * np.sqrt(nodes.eigenvalues[k, 0])
    inside = room_map.means_[k] + 0.98 * r * axis
    outside = room_map.means_.mean(axis=0) + np.array([[30.0, 0.0], [0.0, -25.0]])
    assert not room_map._far(inside[None])[0] and room_map._far(outside).all()
    assert room_map._far(room_map.retained_points_).mean() < 1.0 - FAR_LEVEL + 0.01


def test_inspector_upload_reports_growth(room_points: np.ndarray, tmp_path: Path) -> None:
    from app_fakes import built

    from app.upload import parse_upload
    from hecmap.io import save_log
    from hecmap.log import points_log

    f, rec, _ = built("room")
    f.training.run_to_end()
    before = f.session.n_nodes
    data = Path(save_log(points_log(room_points + SHIFT), tmp_path / "far.log")).read_bytes()
    f.files.apply(parse_upload("far.log", data, "add to map"), client_id=1)
    title, body = rec.notes[-1][0], rec.notes[-1][1]
    after = f.session.n_nodes
    assert title == "Map updated" and after > before
    assert f"{before} -> {after} nodes" in body and "far ones seeded new nodes" in body, body


def test_far_must_be_a_level(room_map: HECKohonen, room_points: np.ndarray) -> None:
    for bad in (0.0, 1.0, -0.5, "high", float("nan")):
        with pytest.raises(ValueError, match="far must be a contour level"):
            copy.deepcopy(room_map).update(room_points[:5], far=bad)  # type: ignore[arg-type]


def test_changed_floor_novelty_makes_nodes_at_the_new_box_and_drags_no_wall() -> None:
    from hecmap.simulate import changed_world

    world = changed_world()
    m = HECKohonen(random_state=0).fit(world.log.points())
    new = world.new_log.points()
    x0, y0, x1, y1 = world.added[0].buffer(0.1).bounds
    at_box = (new[:, 0] > x0) & (new[:, 0] < x1) & (new[:, 1] > y0) & (new[:, 1] < y1)
    assert (m.confidence(new[at_box]) <= 0.9).mean() < 0.1  # the old map does not explain it
    novel = new[m.confidence(new) > 0.9]  # what a tracker would call novelty at p = 0.9
    u = copy.deepcopy(m).update(novel, far=0.9)
    assert u.last_update_.seeded_nodes >= 1 and u.last_update_.near == 0
    assert (u.confidence(new[at_box]) <= 0.9).mean() > 0.9  # the new box is modelled
    k = m.nodes_.n_nodes
    assert np.linalg.norm(u.means_[:k] - m.means_, axis=1).max() < 1e-6  # no wall moved
    born = u.means_[k:]
    assert np.min(np.linalg.norm(born - world.added_centers, axis=1)) < 0.5


def _ancestors(levels: tuple, depth: int) -> np.ndarray:
    from hecmap.levels import level_labels

    return level_labels(levels, np.arange(levels[depth].n_nodes), depth)


@pytest.mark.parametrize("case", ["one point", "shifted room"])
def test_unchanged_nodes_keep_their_finer_levels(
    room_map: HECKohonen,
    updated: HECKohonen,
    room_points: np.ndarray,
    case: str,
) -> None:
    m = copy.deepcopy(room_map).update(room_points[:1]) if case == "one point" else updated
    old, new = room_map.levels_, m.levels_
    k = room_map.nodes_.n_nodes
    same = np.flatnonzero(
        np.all(m.means_[:k] == room_map.means_, axis=1)
        & np.all(m.covariances_[:k] == room_map.covariances_, axis=(1, 2))
    )
    assert same.size >= k - 1  # bit for bit: the nodes no point reached got their values back
    for depth in range(1, len(old)):
        mine = np.isin(_ancestors(old, depth), same)
        kept = {tuple(p) for p in new[depth].means}
        assert all(tuple(p) in kept for p in old[depth].means[mine])  # the same finer nodes
        assert np.isin(_ancestors(new, depth), same).sum() == mine.sum()
        if case == "one point":  # the touched node keeps its finer nodes, one grows by it
            assert new[depth].n_nodes == old[depth].n_nodes
            assert new[depth].counts.sum() == old[depth].counts.sum() + 1
    # the calibration moves only by the changed nodes' share
    for a, b in zip(old, new, strict=True):
        assert abs(b.calibration.radius(0.9) - a.calibration.radius(0.9)) < 0.2


def test_blend_mixes_calibrations_by_share() -> None:
    from hecmap.calibration import GRID, Calibration, blend

    a = Calibration(GRID, np.sqrt(-2.0 * np.log1p(-GRID)))  # chi-square in 2-D
    b = Calibration(GRID, 2.0 * a.radii)  # twice as wide
    np.testing.assert_allclose(blend([a, a], [0.3, 0.7]).radii, a.radii, rtol=1e-9)
    mixed = blend([a, b], [0.5, 0.5])
    r = float(mixed.radius(0.6))
    share = 0.5 * a.level(r**2) + 0.5 * b.level(r**2)
    assert abs(float(share) - 0.6) < 1e-3 and a.radius(0.6) < r < b.radius(0.6)
    with pytest.raises(ValueError, match="one non-negative weight per calibration"):
        blend([a, b], [1.0])


def test_many_small_updates_keep_the_levels(room_map: HECKohonen, room_points: np.ndarray) -> None:
    m = copy.deepcopy(room_map)
    for i in range(20):  # a tracker's pattern: a few points per window
        m.update(room_points[3 * i : 3 * i + 3])
    assert [lv.n_nodes for lv in m.levels_] == [lv.n_nodes for lv in room_map.levels_]
    for a, b in zip(room_map.levels_, m.levels_, strict=True):
        assert abs(b.calibration.radius(0.9) / a.calibration.radius(0.9) - 1.0) < 0.05
    assert int(m.levels_[-1].counts.sum()) == int(room_map.levels_[-1].counts.sum()) + 60


def test_a_refused_update_changes_nothing(room_map: HECKohonen) -> None:
    m = copy.deepcopy(room_map)
    with pytest.raises(ValueError, match="X_new with the map spans"):
        m.update(np.full((5, 2), 1e200), gone=[0, 1])  # checked before anything is removed
    np.testing.assert_array_equal(m.means_, room_map.means_)
    assert m.retained_points_.shape == room_map.retained_points_.shape
