"""How the inspector draws: every colour, line width, point size and height in one table.

Each scene layer has one style. Heights (``z``, metres above the floor) only order the layers
for the top-down camera: the higher layer is drawn over the lower one. Line widths and point
sizes are in metres too (viser scales them with the view). The legend in the *View* folder
names these colours, so it lives here as well: change a colour, change its word.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "BORN",
    "BORN_RADIUS",
    "BORN_VERTICES",
    "CHANGE_ADDED",
    "CHANGE_MARGIN",
    "CHANGE_REMOVED",
    "ELLIPSES",
    "ELLIPSE_MIN_VERTICES",
    "ELLIPSE_SEGMENTS",
    "ELLIPSE_VERTICES",
    "EXPLORED",
    "GHOST",
    "GOAL",
    "GRID",
    "GRID_MINOR",
    "HIDDEN_Z",
    "LABEL_FONT",
    "LABEL_OFFSET",
    "LEGEND",
    "MARKER_SCALE",
    "MAX_DRAWN_POINTS",
    "MAX_PATH_SEGMENTS",
    "NOVELTY",
    "ODOMETRY",
    "ODOMETRY_TRAIL",
    "PATH",
    "PLOT_ERROR",
    "PLOT_NODES",
    "POINTS",
    "POLYGONS",
    "PROGRESS",
    "PRUNED",
    "PRUNED_SIZE",
    "ROBOT",
    "ROBOT_PATH",
    "ROBOT_RADIUS",
    "SCAN",
    "START",
    "TRACKED",
    "TRACK_LEGEND",
    "TRACK_SCAN",
    "TRACK_TRAIL",
    "UNMATCHED",
    "UNMATCHED_SIZE",
    "WALLS",
    "Dots",
    "Fill",
    "Lines",
]

RGB = tuple[int, int, int]


@dataclass(frozen=True)
class Lines:
    """A layer of line segments (one scene node: a mesh of strips ``width`` metres wide)."""

    color: RGB
    width: float
    z: float


@dataclass(frozen=True)
class Dots:
    """A layer of points (one ``add_point_cloud`` node); ``color`` unless coloured per point.

    ``round``: drawn as discs. Square points are the cheaper default for layers of many small
    points (a disc costs each of its pixels a distance test and a discard in software WebGL,
    and at a few pixels across the two look alike); the few large dots (start, goal, a scan)
    stay round."""

    color: RGB
    size: float
    z: float
    round: bool = False


@dataclass(frozen=True)
class Fill:
    """A layer of filled, see-through triangles (one ``add_mesh_simple`` node)."""

    color: RGB
    opacity: float
    z: float


# fmt: off
# layer        kind   colour              width/size/opacity  z (bottom to top)
GRID_MINOR   = Lines((232, 232, 232),   0.008,             -0.002)   # 0.5 m lines
GRID         = Lines((200, 200, 200),   0.012,             -0.002)   # whole metres
POINTS       = Dots((40, 40, 40),       0.035,              0.0)     # the sonar returns
POLYGONS     = Fill((235, 110, 70),     0.3,                0.0005)  # path polygons
WALLS        = Lines((150, 150, 150),   0.03,               0.001)   # the floor plan
EXPLORED     = Lines((60, 170, 90),     0.02,               0.0015)  # where plans stay
ROBOT_PATH   = Lines((60, 140, 230),    0.015,              0.002)   # the log's poses
ELLIPSES     = Lines((200, 60, 40),     0.02,               0.003)   # node contours
BORN         = Lines((20, 170, 60),     0.035,              0.004)   # rings: born this epoch
PRUNED       = Lines((90, 90, 90),      0.035,              0.004)   # crosses: pruned
GHOST        = Lines((230, 120, 0),     0.03,               0.006)   # the climbing estimate
SCAN         = Dots((230, 120, 0),      0.06,               0.007, round=True)  # its scan
PATH         = Lines((20, 90, 220),     0.06,               0.008)   # the planned path
START        = Dots((20, 170, 60),      0.18,               0.01, round=True)
GOAL         = Dots((220, 40, 40),      0.18,               0.01, round=True)
ROBOT        = Lines((30, 30, 30),      0.03,               0.01)    # the draggable robot
SELECTED     = Lines((140, 40, 200),    0.045,              0.005)   # the inspected node
SELECTED_POINTS = Dots((140, 40, 200),  0.05,               0.0015)  # its points
# Tracking a log (the *Tracking* folder): above the map, below the dropped robot.
TRACK_SCAN   = Dots((0, 150, 150),      0.045,              0.0052)  # window points, explained
NOVELTY      = Dots((220, 0, 150),      0.08,               0.0054, round=True)  # ... not explained
CHANGE_ADDED = Lines((220, 0, 150),     0.05,               0.0056)  # boxes: changes found
CHANGE_REMOVED = Lines((110, 110, 110), 0.05,               0.0056)
ODOMETRY_TRAIL = Lines((185, 150, 0),   0.025,              0.0058)  # odometry only
ODOMETRY     = Lines((185, 150, 0),     0.04,               0.006)
TRACK_TRAIL  = Lines((0, 130, 130),     0.03,               0.0062)  # the tracked poses
TRACKED      = Lines((0, 130, 130),     0.05,               0.0064)
UNMATCHED    = Lines((200, 30, 30),     0.035,              0.0066)  # crosses: not matched
# fmt: on

#: A point put here is out of sight (below everything the camera frames): a hidden goal dot.
HIDDEN_Z = -1e3

#: Glyph sizes (m) and how finely a node's ellipse is drawn.
ROBOT_RADIUS = 0.2
BORN_RADIUS = 0.25
BORN_VERTICES = 20
PRUNED_SIZE = 0.2
ELLIPSE_VERTICES = 32
#: All the ellipses together get about this many segments: a map of more than 125 nodes draws
#: each with fewer vertices (never fewer than ELLIPSE_MIN_VERTICES). Software WebGL spends
#: ~50 µs of every frame on each line segment (fr079's 412 nodes x 32: ~0.7 s a frame).
ELLIPSE_SEGMENTS = 4000
ELLIPSE_MIN_VERTICES = 12
#: The log's robot path is drawn with at most this many segments (every k-th scan's pose).
MAX_PATH_SEGMENTS = 2000
#: The scene shows at most this many of a log's points (an even subsample beyond; the map
#: learns from all of them): software WebGL spends ~7 µs of every frame on each point (fr079's
#: 43,000: 0.3 s), and a slow frame delays every redraw of the page (a step, a slider move, an
#: upload's parts).
MAX_DRAWN_POINTS = 25_000
#: A cross at an unmatched window's pose (half-width, m); a change's box is drawn this much
#: outside the points it holds (m).
UNMATCHED_SIZE = 0.12
CHANGE_MARGIN = 0.1
#: The draggable robot's gizmo size (viser's scale units) and the metre labels' font.
MARKER_SCALE = 0.8
LABEL_OFFSET = 0.12
LABEL_FONT = 0.8

#: The training plot's series colours and the progress bar's (panel colours, CSS names).
PLOT_ERROR = "#c0392b"
PLOT_NODES = "#2471a3"
PROGRESS = "teal"

LEGEND = (
    "*red: node ellipses at the confidence · peach: path polygons · "
    "green ○ born / grey × pruned this epoch · thin blue: robot path (log) · "
    "grey: floor plan · green/red dots: start/goal · thick blue: planned path · "
    "black: the dropped robot (drag it) · orange: its scan and the estimate · "
    "purple: the selected node and its points*"
)

#: The *Tracking* folder's own legend (its layers only show while a log is tracked).
TRACK_LEGEND = (
    "*teal: tracked pose and trail · gold: odometry only · small teal dots: the window's points "
    "the map explains · magenta dots: novelty (it does not) · magenta / grey boxes: changes "
    "found (added / removed) · red ×: windows not matched*"
)
