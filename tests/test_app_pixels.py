"""What the page drew: pixel checks on screenshots of the inspector in headless chromium.

The other browser tests read the panel's text and the server's scene handles; these look at the
pixels. Each test sets up, through the inspector's worker, everything it draws (a trained map, a
plan, a dropped robot), so they pass in any order, alone or together. Each expected place is
computed here from the library's numbers (node axes, the planned path, the dropped pose) and
projected through the browser's camera; each check has a control that the colour is absent where
nothing of that kind is drawn.
"""

from __future__ import annotations

import io
import itertools
import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from PIL import Image
from test_app_browser import ARTIFACTS, world_to_screen

from app import style
from app.canvas import PANEL_PX
from benchmarks._browser import VIEWPORT, launch, open_inspector, wait_for

pytestmark = pytest.mark.browser

ELLIPSE_RGB = style.ELLIPSES.color  # the nodes' confidence ellipses
PATH_RGB = style.PATH.color  # the planned path
GIZMO_RGB = ((249, 45, 104), (120, 216, 155))  # the robot marker's x (red) and y (green) arrows
TOLERANCE = 30  # per channel: shading and anti-aliasing move a line's colour by up to ~15
P = 0.9  # the confidence the ellipses are drawn at
R_09 = math.sqrt(-2.0 * math.log(1.0 - P))  # the chi-square 0.9 contour's whitened radius, 2.146


@pytest.fixture(scope="module")
def page(inspector: Any) -> Iterator[Any]:
    from playwright import sync_api  # in the test extra

    ARTIFACTS.mkdir(exist_ok=True)
    with sync_api.sync_playwright() as p:
        browser = launch(p)
        pg = open_inspector(browser, inspector.server.get_port(), settle=2.5)
        yield pg
        pg.close()
        browser.close()


# --- reading the screenshot -------------------------------------------------------------------


def screenshot(page: Any, name: str) -> np.ndarray:
    """The page as an (H, W, 3) int array; also saved to ``test-artifacts/``."""
    png = page.screenshot(path=str(ARTIFACTS / f"pixels-{name}.png"))
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int64)


def mask_of(img: np.ndarray, rgb: tuple[int, int, int]) -> np.ndarray:
    """Pixels within :data:`TOLERANCE` of ``rgb`` in every channel, left of the panel."""
    mask = np.all(np.abs(img - np.asarray(rgb)) <= TOLERANCE, axis=-1)
    mask[:, VIEWPORT["width"] - PANEL_PX :] = False
    return mask


def hits(mask: np.ndarray, uv: tuple[float, float], radius: float) -> int:
    """How many pixels of ``mask`` lie within ``radius`` px of the screen point ``uv``."""
    u, v = uv
    h, w = mask.shape
    u0, u1 = max(0, int(u - radius)), min(w, int(u + radius) + 1)
    v0, v1 = max(0, int(v - radius)), min(h, int(v + radius) + 1)
    if u0 >= u1 or v0 >= v1:
        return 0
    vv, uu = np.mgrid[v0:v1, u0:u1]
    near = (uu - u) ** 2 + (vv - v) ** 2 <= radius**2
    return int(mask[v0:v1, u0:u1][near].sum())


def px_per_m(inspector: Any, at: tuple[float, float]) -> float:
    a = np.array(world_to_screen(inspector, at))
    b = np.array(world_to_screen(inspector, (at[0] + 1.0, at[1])))
    return float(np.linalg.norm(b - a))


def until(page: Any, name: str, ok: Callable[[np.ndarray], bool], timeout: float = 30) -> Any:
    """Screenshots until ``ok`` holds for one (the browser draws asynchronously); returns it."""
    found: list[np.ndarray] = []

    def check() -> bool:
        img = screenshot(page, name)
        found[:] = [img]
        return ok(img)

    try:
        wait_for(check, timeout=timeout, every=0.3)
    except TimeoutError:
        pass  # assert on the last screenshot below, with its numbers
    return found[0]


# --- setting up what each test draws ------------------------------------------------------------


def trained(inspector: Any) -> Any:
    """The room's map trained to the end, drawn at confidence 0.9; returns the features."""
    f = inspector.features

    def setup() -> None:
        if not f.training.state.finished:
            f.training.run_to_end()
        if abs(f.session.confidence - P) > 1e-12:
            f.planning.set_confidence(P)

    inspector.worker.call(setup, timeout=300)
    return f


def plan_between(inspector: Any, start: tuple[float, float], goal: tuple[float, float]) -> Any:
    s = trained(inspector).session
    inspector.worker.call(lambda: (s.pick("start"), s.click(start), s.click(goal)))
    plan = inspector.worker.call(lambda: inspector.features.planning.state.plan)
    assert plan is not None and plan.found
    return np.asarray(plan.path, dtype=float)


def along(path: np.ndarray, step: float, keep_off: list[np.ndarray]) -> np.ndarray:
    """Points every ``step`` m along a polyline, without those within 0.3 m of ``keep_off``
    (the start and goal discs are drawn over the path's ends)."""
    out = []
    for a, b in itertools.pairwise(path):
        n = max(1, int(np.linalg.norm(b - a) / step))
        out += [a + (b - a) * t for t in np.arange(n) / n]
    pts = np.array(out)
    for q in keep_off:
        pts = pts[np.linalg.norm(pts - q, axis=1) > 0.3]
    return pts


def distance_to_polyline(q: np.ndarray, path: np.ndarray) -> float:
    best = math.inf
    for a, b in itertools.pairwise(path):
        t = float(np.clip(np.dot(q - a, b - a) / max(np.dot(b - a, b - a), 1e-12), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(q - (a + t * (b - a)))))
    return best


# --- the drawings ---------------------------------------------------------------------------------


def test_ellipses_are_drawn_on_every_nodes_contour(page: Any, inspector: Any) -> None:
    """The ellipse colour at the four ends of each node's 0.9-contour axes (m ± r·sqrt(λ)·e,
    a hand computation from the node's covariance and the map's calibrated 0.9 radius r, about
    the chi-square 2.146: 2.03 on the room's map of carved returns, whose thin wall nodes put
    the 5 % difference ~10 px along a 1 m axis), and nowhere far from every node."""
    f = trained(inspector)
    nodes = inspector.worker.call(lambda: f.session.nodes)
    means, covs = np.asarray(nodes.means), np.asarray(nodes.covariances)
    r09 = float(nodes.radius(P))  # the calibrated contour the map documents (contours.py)
    assert abs(r09 - R_09) < 0.15 * R_09  # calibrated, not some other radius
    ends = []  # (node, screen point)
    for k, (m, c) in enumerate(zip(means, covs, strict=True)):
        lam, vec = np.linalg.eigh(c)
        for i in range(2):
            for sign in (1.0, -1.0):
                ends.append(
                    (k, world_to_screen(inspector, m + sign * r09 * math.sqrt(lam[i]) * vec[:, i]))
                )

    def drawn(img: np.ndarray) -> bool:
        mask = mask_of(img, ELLIPSE_RGB)
        return np.mean([hits(mask, uv, 4) > 0 for _, uv in ends]) >= 0.9

    img = until(page, "ellipses", drawn)
    mask = mask_of(img, ELLIPSE_RGB)
    on = np.array([hits(mask, uv, 4) > 0 for _, uv in ends])
    assert on.mean() >= 0.9, f"{on.mean():.0%} of the contour axis ends show the ellipse colour"
    per_node = np.bincount([k for k, _ in ends], on.astype(float), len(means))
    assert per_node.min() >= 2, per_node  # every node's ellipse is there (others may cover some)
    # Control: every ellipse-coloured pixel is near a node (within its contour's reach + 6 px).
    vs, us = np.nonzero(mask)
    assert us.size > 200
    scale = px_per_m(inspector, tuple(means.mean(axis=0)))
    centres = np.array([world_to_screen(inspector, m) for m in means])
    reach = r09 * np.sqrt(np.linalg.eigvalsh(covs)[:, 1]) * scale + 6.0
    d = np.hypot(us[:, None] - centres[None, :, 0], vs[:, None] - centres[None, :, 1])
    assert np.mean((d <= reach[None, :]).any(axis=1)) >= 0.99


def test_path_is_drawn_along_the_planned_path(page: Any, inspector: Any) -> None:
    """The path colour every 10 cm along the plan; after replanning to another goal, gone from
    the old route where the new one does not pass."""
    start, goal, other = (1.3, 1.3), (5.2, 4.6), (6.3, 1.2)
    path = plan_between(inspector, start, goal)
    samples = along(path, 0.1, [path[0], path[-1]])
    screen = [world_to_screen(inspector, q) for q in samples]
    assert len(screen) >= 20

    def on_path(img: np.ndarray) -> float:
        mask = mask_of(img, PATH_RGB)
        return float(np.mean([hits(mask, uv, 3) > 0 for uv in screen]))

    img = until(page, "path", lambda im: on_path(im) >= 0.95)
    assert on_path(img) >= 0.95, f"{on_path(img):.0%} of the path's samples show its colour"
    # Control: off the path by 0.4 m (either side), the path colour is absent.
    direction = np.gradient(samples, axis=0)
    normal = np.c_[-direction[:, 1], direction[:, 0]]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    mask = mask_of(img, PATH_RGB)
    for side in (1.0, -1.0):
        off = samples + side * 0.4 * normal
        far = [q for q in off if distance_to_polyline(q, path) > 0.3]
        assert np.mean([hits(mask, world_to_screen(inspector, q), 3) > 0 for q in far]) <= 0.05

    new = plan_between(inspector, start, other)
    old_only = [q for q in samples if distance_to_polyline(q, new) > 0.3]
    assert len(old_only) >= 10
    old_screen = [world_to_screen(inspector, q) for q in old_only]
    new_screen = [world_to_screen(inspector, q) for q in along(new, 0.1, [new[0], new[-1]])]

    def replanned(img: np.ndarray) -> bool:
        mask = mask_of(img, PATH_RGB)
        gone = np.mean([hits(mask, uv, 3) == 0 for uv in old_screen])
        drawn = np.mean([hits(mask, uv, 3) > 0 for uv in new_screen])
        return gone >= 0.95 and drawn >= 0.95

    img = until(page, "path-replanned", replanned)
    assert replanned(img)


def test_robot_marker_is_drawn_where_it_was_dropped(page: Any, inspector: Any) -> None:
    """The marker's red and green arrows within 0.6 m of the dropped pose, and not at the place
    it was dropped before."""
    loc = trained(inspector).localize
    first, second = (5.0, 1.5), (2.0, 3.0)

    def marker_at(img: np.ndarray, xy: tuple[float, float]) -> bool:
        uv = world_to_screen(inspector, xy)
        radius = 0.6 * px_per_m(inspector, xy)
        return all(hits(mask_of(img, rgb), uv, radius) >= 20 for rgb in GIZMO_RGB)

    for here, there in ((first, second), (second, first)):
        inspector.worker.call(lambda here=here: loc.drop_robot([here[0], here[1], 0.0]))
        img = until(
            page, "robot", lambda im, h=here, t=there: marker_at(im, h) and not marker_at(im, t)
        )
        assert marker_at(img, here), f"no marker at {here}"
        assert not marker_at(img, there), f"a marker still at {there}"
