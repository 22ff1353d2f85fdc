"""The odometry's bias in the tracker's Kalman state (``Tracker(bias_state=True)``):
the joint propagation (hecmap.tracking.propagate with a bias Jacobian), the bias's share of a
pose update (hecmap.tracking.condition), and tracking with it on simulated runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fakes import drifting_room, look_alike_run

from benchmarks.bench_track import HEADING_PER_M, SCALE, ate, with_poses
from hecmap import se2
from hecmap.odometry import OdometryBias, OdometryCalibrator, end_jacobian
from hecmap.tracking import Tracker, condition, fuse, iter_track, propagate, track

TARGET_ATE = 0.15  # m, the target


@pytest.fixture(scope="module")
def room_runs():
    """A new run of the room (seed 3): its drifting odometry (5 %, 2°/m, noise) and its truth."""
    return drifting_room()


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return a @ a.T + n * np.eye(n) * 0.1


def test_condition_is_the_augmented_kalman_update() -> None:
    """fuse on the pose, then condition for the bias, equals the Kalman update of the 5-D state
    (pose and bias) by a measurement of the pose (H = [I 0])."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        joint, match = _spd(rng, 5) * 0.01, _spd(rng, 3) * 0.01
        pred = np.array([1.0, -2.0, 0.4])
        innovation = rng.normal(scale=0.1, size=3)
        pose, pose_cov, _ = fuse(pred, joint[:3, :3], se2.compose(pred, innovation), match)
        delta, after = condition(joint, se2.between(pred, pose), pose_cov)
        h = np.hstack((np.eye(3), np.zeros((3, 2))))
        gain = joint @ h.T @ np.linalg.inv(h @ joint @ h.T + match)
        assert np.allclose(se2.between(pred, pose), (gain @ innovation)[:3])
        assert np.allclose(delta, (gain @ innovation)[3:])
        assert np.allclose(after, (np.eye(5) - gain @ h) @ joint, atol=1e-12)
    # the prediction kept: nothing moves
    delta, after = condition(joint, np.zeros(3), joint[:3, :3])
    assert np.allclose(delta, 0.0) and np.allclose(after, joint)


def test_the_bias_jacobian_and_its_propagation() -> None:
    """A straight 10 m drive: heading_per_m turns its end by -L / (1 + scale) per unit; the joint
    propagation carries the bias's variance into the end's heading and correlates the two."""
    inc = np.tile([0.5, 0.0, 0.0], (20, 1))
    end, jac = end_jacobian(inc, OdometryBias(0.05, 0.0))
    assert np.allclose(end, [10.0 / 1.05, 0.0, 0.0])
    assert math.isclose(jac[2, 1], -10.0 / 1.05, rel_tol=1e-3)
    assert math.isclose(jac[0, 0], -10.0 / 1.05**2, rel_tol=1e-3)
    joint = np.zeros((5, 5))
    joint[4, 4] = math.radians(1.0) ** 2  # a 1°/m heading bias uncertainty, nothing else
    after = propagate(joint, end, np.zeros((3, 3)), jac)
    assert math.isclose(math.sqrt(after[2, 2]), math.radians(10.0 / 1.05), rel_tol=1e-3)
    assert after[2, 4] < 0 and math.isclose(after[4, 4], joint[4, 4])
    # the pose block without a bias is propagate's 3 x 3 result
    pose_only = np.diag([0.01, 0.02, 0.003])
    joint = np.zeros((5, 5))
    joint[:3, :3] = pose_only
    noise = np.diag([1e-3, 2e-3, 1e-4])
    assert np.allclose(propagate(joint, end, noise, jac)[:3, :3], propagate(pose_only, end, noise))


def test_the_bias_state_learns_a_simulated_drift(room_model, room_runs) -> None:
    """A drifting run of the room (5 %, 2°/m): the filter's bias ends within a percent and a
    third of a degree per metre of the truth, its covariance far below the prior, and the
    prediction's heading variance below what a tracker that never learns the bias carries."""
    run, truth = room_runs
    tracker = iter_track(room_model, run, start=truth.pose[0], bias_state=True)
    fixed = iter_track(room_model, run, start=truth.pose[0], calibrate=False)
    ours, theirs = [], []
    for _ in tracker:
        ours.append(tracker.predicted_covariance[2, 2])
    for _ in fixed:
        theirs.append(fixed.predicted_covariance[2, 2])
    r = tracker.result()
    assert tracker.calibrator is None  # the segments' Gauss-Newton does not run
    assert abs(tracker.bias.scale - SCALE) < 0.015, tracker.bias
    assert abs(tracker.bias.heading_per_m - HEADING_PER_M) < math.radians(0.35), tracker.bias
    sd = np.sqrt(np.diag(tracker.bias_covariance))
    assert np.all(sd < OdometryCalibrator().prior / 3), sd
    late = np.sqrt(np.array(ours[-5:]) / np.array(theirs[-5:]))
    assert np.all(late < 0.8), late
    assert ate(r, truth.pose)[0] < TARGET_ATE and r.matched_share == 1.0


def test_the_bias_state_keeps_true_odometry_true(room_model, room_runs) -> None:
    """The room run on its true odometry: no bias is learnt and tracking is as good as the
    default tracker's."""
    _, truth = room_runs
    exact = with_poses(truth, truth.pose)
    tracker = iter_track(room_model, exact, start=truth.pose[0], bias_state=True)
    r = tracker.result()
    assert abs(tracker.bias.scale) < 0.01 and abs(tracker.bias.heading_per_m) < math.radians(0.3)
    base = ate(track(room_model, exact, start=truth.pose[0]), truth.pose)[0]
    assert ate(r, truth.pose)[0] < max(TARGET_ATE / 3, base + 0.01)


def test_a_look_alike_window_is_still_gated(room_model) -> None:
    phantom, truth = look_alike_run((0.6, 0.0))
    r = track(room_model, phantom, start=truth[0], window=12, bias_state=True)
    w = r.windows[8]
    assert not w.matched and w.reason.startswith("implausible")
    assert ate(r, truth)[0] < TARGET_ATE


def test_the_bias_state_needs_the_kalman_update_and_calibration(room_model, room_runs) -> None:
    run, _ = room_runs
    for opts in ({"fuse": False}, {"calibrate": False}):
        with pytest.raises(ValueError, match="bias_state"):
            Tracker(room_model, run, bias_state=True, **opts)
    plain = Tracker(room_model, run)
    assert plain.bias == OdometryBias() and plain.bias_covariance.shape == (2, 2)
