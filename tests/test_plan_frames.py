"""Planning far from the origin and with absurd robot radii (issue 17, class 6).

A map offset by millions of metres (UTM northings are ~5e6 m) plans exactly like the same map at
the origin, moved: ``plan`` works in a local frame, so GEOS never sees coordinates whose
precision is coarser than its tolerances. A robot radius beyond the size of the map is refused
with one ``ValueError`` (one line in the CLI) instead of a GEOS TopologyException.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hecmap.cli import main
from hecmap.io import load_log
from hecmap.io.mapfile import save_map
from hecmap.model import HECKohonen
from hecmap.nodes import Nodes
from hecmap.planning import max_robot_radius, plan


def Shifted(model: HECKohonen, offset: np.ndarray) -> Nodes:
    """The model's nodes (calibration included) moved by ``offset``."""
    nodes = model.nodes_
    return Nodes(
        nodes.means + offset, nodes.covariances, nodes.counts, calibration=nodes.calibration
    )


@pytest.fixture(scope="module")
def room() -> HECKohonen:
    return HECKohonen(random_state=0).fit(load_log("room").points())


POINT = st.tuples(st.floats(-0.5, 8.5), st.floats(-0.5, 7.0))


@settings(max_examples=60, deadline=None)
@given(
    offset=st.tuples(
        st.floats(-6e7, 6e7, allow_subnormal=False), st.floats(-6e7, 6e7, allow_subnormal=False)
    ),
    start=POINT,
    goal=POINT,
    radius=st.sampled_from([0.0, 0.05, 0.2, 0.4]),
    bounds=st.sampled_from([None, "map", "box"]),
)
def test_a_far_map_plans_like_the_same_map_at_the_origin(
    room: HECKohonen,
    offset: tuple[float, float],
    start: tuple[float, float],
    goal: tuple[float, float],
    radius: float,
    bounds: str | None,
) -> None:
    off = np.asarray(offset)
    far = Shifted(room, off)
    box = (-1.0, -1.0, 9.0, 8.0)
    near_bounds = box if bounds == "box" else bounds
    far_bounds = tuple(np.add(box, np.tile(off, 2))) if bounds == "box" else bounds
    near = plan(room, start, goal, robot_radius=radius, bounds=near_bounds)
    got = plan(far, np.add(start, off), np.add(goal, off), robot_radius=radius, bounds=far_bounds)
    assert got.found == near.found, (got.reason, near.reason)
    assert got.confidence == pytest.approx(near.confidence, abs=2e-3)
    if near.found and got.confidence == near.confidence:
        assert got.length == pytest.approx(near.length, rel=1e-6, abs=1e-6)
        assert np.allclose(got.path[[0, -1]] - off, near.path[[0, -1]], atol=1e-6)
    ulp = np.spacing(np.abs(off).max() + 10.0)
    for poly in got.polygons:  # returned in world coordinates
        x0, y0, *_ = poly.bounds
        assert x0 > off[0] - 50 - ulp and y0 > off[1] - 50 - ulp
    if "inside node" in near.reason:  # the explanation names the start/goal as given
        assert f"({start[0] + off[0]:.3f}, {start[1] + off[1]:.3f})" in got.reason or (
            f"({goal[0] + off[0]:.3f}, {goal[1] + off[1]:.3f})" in got.reason
        )


def test_the_reported_offset_with_a_robot_radius(room: HECKohonen) -> None:
    """(5e6, 5e7) with a 0.2 m robot raised GEOS 'side location conflict' before."""
    off = np.array([5e6, 5e7])
    far = Shifted(room, off)
    near = plan(room, (1.0, 1.0), (6.5, 5.0), robot_radius=0.2)
    s, g = np.add(off, (1.0, 1.0)), np.add(off, (6.5, 5.0))
    got = plan(far, s, g, robot_radius=0.2, bounds="map")
    assert got.found and near.found
    assert got.length == pytest.approx(near.length, rel=1e-6)


@pytest.mark.parametrize("radius", [1e300, 1e20, 1e6, float("inf"), float("nan"), -1.0])
def test_absurd_robot_radius_is_one_value_error(room: HECKohonen, radius: float) -> None:
    with pytest.raises(ValueError, match="robot_radius must be between 0 and the size"):
        plan(room, (1.0, 1.0), (6.5, 5.0), robot_radius=radius)


def test_the_largest_accepted_radius_plans_without_geometry_errors(room: HECKohonen) -> None:
    r = plan(room, (1.0, 1.0), (6.5, 5.0), robot_radius=max_robot_radius(room))
    assert not r.found and r.reason


@pytest.mark.parametrize("command", ["plan", "export", "render"])
@pytest.mark.parametrize("radius", ["1e300", "1e9", "1.7e308"])
def test_cli_robot_radius_beyond_the_map_is_one_line(
    room: HECKohonen,
    command: str,
    radius: str,
    tmp_path: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = save_map(room, tmp_path / "room.map")  # type: ignore[operator]
    out = str(tmp_path / "out")  # type: ignore[operator]
    argv = {
        "plan": ["plan", str(path), "--start", "1,1", "--goal", "6.5,5"],
        "export": ["export", str(path), "--geojson", out],
        "render": ["render", str(path), "--svg", out],
    }[command]
    assert main([*argv, "--robot-radius", radius]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "larger than the map" in err[0], err
