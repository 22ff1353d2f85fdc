"""The ``hecmap`` command: thin argparse wiring over the library modules.

Each sub-command is a pair: ``_add_<name>(subparsers)`` declares its arguments (with an example in
the help epilog) and ``_run_<name>(args) -> int`` calls the library and prints the result. Any
expected error (bad file, bad number, bad format) prints one line ``hecmap: error: ...`` and exits
with status 2; tracebacks are for bugs only.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

EXIT_USAGE = 2


class CLIError(Exception):
    """An error to report to the user as one line (exit status 2)."""


def _floats(text: str, count: int, name: str) -> tuple[float, ...]:
    """Parse ``"1.0,2.5"`` into ``count`` finite floats, or raise a CLIError naming ``name``."""
    import math

    parts = text.split(",")
    if len(parts) != count:
        raise CLIError(f"{name} needs {count} comma-separated numbers, got {text!r}")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise CLIError(f"{name} needs numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise CLIError(f"{name} needs finite numbers, got {text!r}")
    return values


def _plan_arg(text: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``--plan X,Y:X,Y`` as (start, goal), or a CLIError."""
    ends = text.split(":")
    if len(ends) != 2:
        raise CLIError(f"--plan needs START:GOAL as X,Y:X,Y, got {text!r}")
    return _floats(ends[0], 2, "--plan"), _floats(ends[1], 2, "--plan")


def _file_identity(path: Any) -> tuple[object, ...]:
    """What makes two names one file: device and inode when it exists, else the real path."""
    import os

    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return ("path", os.path.realpath(path))
    return ("inode", st.st_dev, st.st_ino)


def _is_char_device(path: Any) -> bool:
    import os
    import stat

    try:
        return stat.S_ISCHR(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


def _input_files(arg: Any, bundled: Callable[[str], Any] | None = None) -> list[Any]:
    """The file(s) an input argument may name: itself, and the bundled file of that name."""
    from pathlib import Path

    files: list[Any] = [Path(str(arg))]
    if bundled is not None:
        extra = bundled(str(arg))
        if extra is not None:
            files.append(Path(extra))
    return files


def _bundled_log(name: str) -> Any:
    from hecmap.data import bundled

    return bundled().get(name)


def _bundled_plan(name: str) -> Any:
    from hecmap.data import bundled_plan

    return bundled_plan(name)


def _distinct_outputs(inputs: dict[str, list[Any]], outputs: dict[str, Any]) -> None:
    """Refuse, before any work, an output that cannot be written (:func:`check_target`) or that
    is one of the command's inputs or another output.

    Names are compared as files (symlinks, hard links, ``./`` and ``..`` all see through);
    character devices (``/dev/null``) are exempt: writing one twice harms nothing.
    """
    from hecmap._atomic import check_target
    from hecmap.errors import shown

    for out in outputs.values():  # a folder, FIFO, socket or block device: refused before work
        if out is not None:
            check_target(out)
    seen: dict[tuple[object, ...], str] = {}
    for flag, files in inputs.items():
        for f in files:
            seen.setdefault(_file_identity(f), flag)
    for flag, out in outputs.items():
        if out is None or _is_char_device(out):
            continue
        ident = _file_identity(out)
        if ident in seen:
            other = seen[ident]
            role = "input" if other in inputs else "output"
            raise CLIError(
                f"{flag} {shown(out)} is the same file as the {role} {other}; "
                "refusing to overwrite it (choose another name)"
            )
        seen[ident] = flag


def _say(text: str, **kwargs: Any) -> None:
    """Print one line of human output with file names and file contents escaped
    (:func:`hecmap.errors.shown`): nothing raw from a name or a file reaches the terminal."""
    from hecmap.errors import shown

    print(shown(text), **kwargs)


def _print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=None, separators=(",", ": "))
    sys.stdout.write("\n")


def _formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


def _add_topic_args(p: argparse.ArgumentParser) -> None:
    """``--scan-topic`` / ``--pose-topic``: which topics of a ROS bag to read."""
    p.add_argument(
        "--scan-topic", default=None, metavar="TOPIC", help="ROS bags: the scan topic to read"
    )
    p.add_argument(
        "--pose-topic",
        default=None,
        metavar="TOPIC",
        help="ROS bags: the pose topic (Odometry, PoseStamped, ...; /tf for the TF tree)",
    )


def _topics(args: argparse.Namespace) -> dict[str, Any]:
    return {"scan_topic": args.scan_topic, "pose_topic": args.pose_topic}


def _register(add: Callable[[argparse._SubParsersAction], None]) -> None:
    """Add a sub-command declaration (called once per command at import time)."""
    _COMMANDS.append(add)


# --- sub-commands -------------------------------------------------------------------------------
# Each helper below registers one sub-command. Keep them short: parse, call the library, print.

# Pattern (one block per command, appended above the entry point):
#
#   def _add_points(sub):
#       p = sub.add_parser("points", help="...", formatter_class=_formatter,
#                          epilog="example:\n  hecmap points room --json")
#       p.add_argument("log"); p.set_defaults(run=_run_points)
#
#   def _run_points(args) -> int: ...
#
#   _register(_add_points)


# --- render (owner: SUITE) ---------------------------------------------------------------------


def _add_render(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="draw a map (points, ellipses, path polygons, a plan) as a standalone SVG",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap render room.map --log room --svg room.svg\n"
            "  hecmap render room.map --log room --plan 0.5,0.5:4.5,3.5 --svg room_plan.svg"
        ),
    )
    p.add_argument("map", help="a map file written by `hecmap train`")
    p.add_argument(
        "--log",
        default=None,
        help="also draw this log's points (path or bundled name), carved on their arcs when the "
        "map's returns were",
    )
    p.add_argument(
        "--confidence", type=float, default=0.9, help="p of the drawn contours (default 0.9)"
    )
    p.add_argument(
        "--plan",
        default=None,
        metavar="X,Y:X,Y",
        help="plan from start to goal and draw the path polygons and the path",
    )
    p.add_argument("--polygons", action="store_true", help="draw the path polygons without a plan")
    p.add_argument("--robot-radius", type=float, default=0.0, help="C-space inflation (m)")
    p.add_argument("--walls", default=None, help="floor plan to draw underneath (GeoJSON or name)")
    p.add_argument("--title", default=None, help="caption above the picture")
    p.add_argument("--width", type=int, default=800, help="picture width in pixels")
    p.add_argument("--svg", required=True, help="output SVG file")
    _add_topic_args(p)
    p.set_defaults(run=_run_render)


def _run_render(args: argparse.Namespace) -> int:
    import math

    from hecmap.io.mapfile import load_map
    from hecmap.render import render_svg, save_svg

    if not (math.isfinite(args.confidence) and 0.0 < args.confidence < 1.0):
        raise CLIError(f"--confidence must be in (0, 1), got {args.confidence}")
    if not (math.isfinite(args.robot_radius) and args.robot_radius >= 0.0):
        raise CLIError(f"--robot-radius must be a non-negative number, got {args.robot_radius}")
    if not 64 <= args.width <= 20000:
        raise CLIError(f"--width must be between 64 and 20000 pixels, got {args.width}")
    start = goal = None
    if args.plan is not None:
        start, goal = _plan_arg(args.plan)

        ends = args.plan.split(":")
        if len(ends) != 2:
            raise CLIError(f"--plan needs START:GOAL as X,Y:X,Y, got {args.plan!r}")
        start, goal = (_floats(e, 2, "--plan") for e in ends)
    _distinct_outputs(
        {
            "MAP": _input_files(args.map),
            "--log": _input_files(args.log, _bundled_log) if args.log else [],
            "--walls": _input_files(args.walls, _bundled_plan) if args.walls else [],
        },
        {"--svg": args.svg},
    )
    model = load_map(args.map)
    _check_robot_radius(args.robot_radius, model)
    points = None
    if args.log is not None:
        from hecmap.arcs import fitted_on_carved, training_points
        from hecmap.io import load_log

        # the log's returns as the map learned them: carved on their arcs on a carved map
        log = load_log(args.log, **_topics(args))
        points = training_points(log, fitted_on_carved(model))[0]
    walls = None
    if args.walls is not None:
        from hecmap.io.floorplan import load_plan

        walls = load_plan(args.walls).walls
    path = None
    polygons: bool | list[object] = bool(args.polygons)
    caption = args.title
    if start is not None and goal is not None:
        from hecmap.planning import plan

        result = plan(model, start, goal, p=args.confidence, robot_radius=args.robot_radius)
        polygons = list(result.polygons) if result.polygons is not None else True
        if result.found:
            path = result.path
            note = f"path {result.length:.2f} m at p = {result.confidence:.3g}"
        else:
            note = f"no path: {result.reason}"
        _say(f"hecmap: {note}", file=sys.stderr)
        caption = caption or note
    svg = render_svg(
        model,
        points,
        confidence=args.confidence,
        polygons=polygons,
        robot_radius=args.robot_radius,
        path=path,
        walls=walls,
        title=caption,
        width=args.width,
    )
    out = save_svg(svg, args.svg)
    _say(f"wrote {out} ({len(svg.encode()):,} bytes, {len(model.means_)} nodes)")
    return 0


_register(_add_render)


# --- simulate (owner: SIM) -----------------------------------------------------------------------


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="drive a simulated sonar ring along a floor plan's path and write a native log",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap simulate static_data/room/plan.geojson --seed 0 --out room.log\n"
            "  hecmap simulate floor --spacing 0.2 --beam-width 30 --out floor.log"
        ),
    )
    p.add_argument("plan", help="floor plan GeoJSON (roles outline/obstacle/path) or bundled name")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--transducers", type=int, default=16, help="ring size (default 16)")
    p.add_argument(
        "--beam-width", type=float, default=25.0, help="full cone angle, degrees (default 25)"
    )
    p.add_argument("--max-range", type=float, default=6.0, help="no-return range, m (default 6)")
    p.add_argument(
        "--spacing", type=float, default=0.1, help="metres of path per ring reading (default 0.1)"
    )
    p.add_argument(
        "--critical-angle",
        type=float,
        default=65.0,
        help="incidence beyond which surfaces reflect away, degrees (default 65)",
    )
    p.add_argument(
        "--noise", default="0.01,0.01", metavar="A,B", help="range sigma A + B*r, m (0.01,0.01)"
    )
    p.add_argument("--dropout", type=float, default=0.01, help="lost-reading rate (default 0.01)")
    p.add_argument(
        "--heading-jitter", type=float, default=1.0, help="true-heading wobble, deg (default 1)"
    )
    p.add_argument(
        "--odometry-drift", type=float, default=0.0, help="logged-pose drift per metre (default 0)"
    )
    p.add_argument("--out", required=True, help="output native log file")
    p.set_defaults(run=_run_simulate)


def _run_simulate(args: argparse.Namespace) -> int:
    import math

    from hecmap.io import save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    floats = ("beam_width", "max_range", "spacing", "critical_angle", "dropout", "odometry_drift")
    for name in (*floats, "heading_jitter"):
        if not math.isfinite(getattr(args, name)):
            raise CLIError(f"--{name.replace('_', '-')} must be a finite number")
    if not 0 <= args.seed < 2**63:
        raise CLIError(f"--seed must be an integer in [0, 2**63), got {args.seed}")
    if not 1 <= args.transducers <= 1024:
        raise CLIError(f"--transducers must be between 1 and 1024, got {args.transducers}")
    noise = _floats(args.noise, 2, "--noise")
    _distinct_outputs({"PLAN": _input_files(args.plan, _bundled_plan)}, {"--out": args.out})
    plan = load_plan(args.plan)
    log = simulate_log(
        plan,
        transducers=args.transducers,
        beam_width_deg=args.beam_width,
        max_range=args.max_range,
        spacing=args.spacing,
        noise=(noise[0], noise[1]),
        critical_angle_deg=args.critical_angle,
        dropout=args.dropout,
        heading_jitter_deg=args.heading_jitter,
        odometry_drift=args.odometry_drift,
        seed=args.seed,
    )
    out = save_log(log, args.out)
    pts = log.points()
    _say(
        f"wrote {out}: {len(log)} readings in {log.n_scans} ring readings, "
        f"{len(pts)} valid points, plan {plan.name!r}"
    )
    return 0


_register(_add_simulate)


# --- points, convert (owner: LOGS) ---------------------------------------------------------------


def _add_points(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "points",
        help="count a log's readings and valid points, with their bounding box",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap points room --json\n"
            "  hecmap points ../shared/data/intel-lab/intel-corrected.log"
        ),
    )
    p.add_argument("log", help="a log file (native, CARMEN, ROS bag, point file) or bundled name")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _add_topic_args(p)
    p.set_defaults(run=_run_points)


def _log_summary(log: Any) -> dict[str, Any]:
    import numpy as np

    valid = log.valid()
    pts = log.points()
    bbox = [float(v) for v in (*pts.min(axis=0), *pts.max(axis=0))] if len(pts) else None
    size = int(log.transducer.max()) + 1 if len(log) else 0
    readings = np.bincount(log.transducer, minlength=size)
    kept = np.bincount(log.transducer[valid], minlength=size)
    return {
        "source": log.source,
        "kind": log.kind,
        "points": len(pts),
        "readings": len(log),
        "scans": int(log.n_scans),
        "bbox": bbox,
        "max_range": float(log.max_range),
        "min_range": float(log.min_range),
        "per_transducer": [
            {"transducer": k, "readings": int(readings[k]), "points": int(kept[k])}
            for k in range(size)
            if readings[k]
        ],
    }


def _run_points(args: argparse.Namespace) -> int:
    from hecmap.io import load_log

    summary = _log_summary(load_log(args.log, **_topics(args)))
    if args.json:
        _print_json(summary)
        return 0
    _say(f"{args.log}: {summary['kind']} log (source {summary['source']})")
    _say(f"  scans     {summary['scans']:,}")
    _say(f"  readings  {summary['readings']:,}")
    _say(
        f"  points    {summary['points']:,} "
        f"({summary['min_range']:g} < r < {summary['max_range']:g} m)"
    )
    if summary["bbox"] is not None:
        x0, y0, x1, y1 = summary["bbox"]
        _say(f"  bbox      x [{x0:.3f}, {x1:.3f}]  y [{y0:.3f}, {y1:.3f}] m")
    per = summary["per_transducer"]
    if per and len(per) <= 32:
        cells = " ".join(f"{t['transducer']}:{t['points']}/{t['readings']}" for t in per)
        _say(f"  per transducer (points/readings)  {cells}")
    elif per:
        _say(f"  {len(per)} transducers/beams (use --json for the per-beam counts)")
    return 0


_register(_add_points)


def _add_convert(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="write a log in the native format, optionally emulating a sonar ring from a laser",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap convert ../shared/data/intel-lab/intel-corrected.log --to-sonar "
            "--max-range 6 --out intel-sonar.log\n"
            "  hecmap convert ../shared/data/crazyflie-multiranger/rice.bag --out rice.log"
        ),
    )
    p.add_argument("log", help="a log file (native, CARMEN, ROS bag, point file) or bundled name")
    p.add_argument(
        "--to-sonar",
        action="store_true",
        help="emulate a sonar ring: per transducer, the nearest laser return inside its cone",
    )
    p.add_argument("--transducers", type=int, default=16, help="ring size (default 16)")
    p.add_argument(
        "--beam-width", type=float, default=25.0, help="full cone angle, degrees (default 25)"
    )
    p.add_argument(
        "--max-range",
        type=float,
        default=None,
        help="sonar no-return range, m (default: the input log's max range)",
    )
    p.add_argument("--out", required=True, help="output native log file")
    _add_topic_args(p)
    p.set_defaults(run=_run_convert)


def _run_convert(args: argparse.Namespace) -> int:
    import math

    from hecmap.io import load_log, save_log
    from hecmap.sonar import emulate_sonar

    if args.transducers < 1:
        raise CLIError(f"--transducers must be at least 1, got {args.transducers}")
    if not (math.isfinite(args.beam_width) and 0.0 < args.beam_width <= 360.0):
        raise CLIError(f"--beam-width must be in (0, 360] degrees, got {args.beam_width}")
    if args.max_range is not None and not (math.isfinite(args.max_range) and args.max_range > 0):
        raise CLIError(f"--max-range must be a positive number of metres, got {args.max_range}")
    if not args.to_sonar and (args.max_range is not None):
        raise CLIError("--max-range applies to --to-sonar only")
    log = load_log(args.log, **_topics(args))

    _distinct_outputs({"LOG": _input_files(args.log, _bundled_log)}, {"--out": args.out})
    log = load_log(args.log)
    if args.to_sonar:
        log = emulate_sonar(
            log,
            transducers=args.transducers,
            beam_width_deg=args.beam_width,
            max_range=args.max_range,
        )
    out = save_log(log, args.out)
    _say(
        f"wrote {out}: {log.kind} log, {len(log):,} readings in {log.n_scans:,} scans, "
        f"{len(log.points()):,} valid points"
    )
    return 0


_register(_add_convert)


# --- localize (owner: LOC) -----------------------------------------------------------------------


def _add_localize(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "localize",
        help="find the pose of a scan in a map by hill climbing (or globally, over several maps)",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap localize room.map scan.txt --guess 2.5,2.0,0.4\n"
            "  hecmap localize room.map scan.txt --global --also floor.map --json\n"
            "SCAN is a point file (robot-frame x y per line) or any log (its pose is the default\n"
            "guess). THETA is in radians. Map files come from `hecmap train`."
        ),
    )
    p.add_argument("map", help="a map file")
    p.add_argument("scan", help="a point file or log of the scan (robot frame)")
    p.add_argument("--guess", default=None, metavar="X,Y,THETA", help="starting pose (m, m, rad)")
    p.add_argument(
        "--global",
        dest="global_",
        action="store_true",
        help="search the whole map (and the --also maps) from a coarse lattice of poses",
    )
    p.add_argument(
        "--also", action="append", default=[], metavar="MAP", help="another map for --global"
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    _add_topic_args(p)
    p.set_defaults(run=_run_localize)


def _run_localize(args: argparse.Namespace) -> int:
    import math
    from pathlib import Path

    from hecmap.arcs import fitted_on_carved
    from hecmap.explored import explored_space
    from hecmap.io import load_log, log_as_scan
    from hecmap.io.mapfile import load_map
    from hecmap.localize import global_localize, localize

    if args.also and not args.global_:
        raise CLIError("--also only makes sense with --global")
    if args.global_ and args.guess is not None:
        raise CLIError("give either --guess or --global, not both")
    # A map of carved returns (its record, or train --carve's note in older files: load_map sets
    # it) is matched by a carved scan (README, Q4: "Arc carving").
    model = load_map(args.map)
    carved = fitted_on_carved(model)
    readings = load_log(args.scan, **_topics(args))  # read once: the scan and its readings
    scan = log_as_scan(readings, args.scan, carve=carved)
    if args.global_:
        maps = {}
        for i, path in enumerate([args.map, *args.also]):
            name = Path(path).stem
            if name in maps:
                name = str(path)
            maps[name] = model if i == 0 else load_map(path)
        g = global_localize(maps, scan)
        out = g.to_dict()
        result = g.result
    else:
        if args.guess is not None:
            guess = _floats(args.guess, 3, "--guess")
        elif scan.points.size and all(math.isfinite(v) for v in scan.pose):
            guess = tuple(float(v) for v in scan.pose)
        else:
            raise CLIError(
                "this scan has no pose to start from: give --guess X,Y,THETA or --global"
            )
        if carved and explored_space(model) is not None and math.isfinite(scan.pose[0]):
            from hecmap.arcs import localize_window

            # the scan's readings, carved again against the map's explored space (two climbs)
            result = localize_window(model, readings, guess)
        else:
            result = localize(model, scan, guess)
        out = result.to_dict()
        out["guess"] = list(guess)
    out["points"] = int(scan.points.shape[0])
    if args.json:
        _print_json(out)
        return 0
    x, y, th = (float(v) for v in result.pose)
    where = f" in {out['map']}" if args.global_ else ""
    _say(f"pose{where}: x={x:.3f} m  y={y:.3f} m  theta={th:.4f} rad ({math.degrees(th):.2f} deg)")
    _say(
        f"score {result.score:.4f}  confidence {result.confidence:.2f}  moves {result.moves}  "
        f"evaluations {result.evaluations}  {1e3 * result.seconds:.1f} ms"
    )
    if args.global_:
        runner = out["runner_up_map"] or "-"
        _say(
            f"margin over runner-up {g.margin:.4f} (runner-up in {runner}; "
            f"{'another map' if g.runner_up_other_map else 'same map'}), {g.climbs} climbs from "
            f"{g.candidates} candidates, {g.seconds:.2f} s"
        )
    return 0


_register(_add_localize)


# --- train, info (owner: GRIDMAP) ---------------------------------------------------------------


def _add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train a HEC map from a log and save it (with a progress bar and a summary)",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap train room --out room.map\n"
            "  hecmap train ../shared/data/intel-lab/intel-corrected.log --epochs 50 --json"
        ),
    )
    p.add_argument("log", help="a log file (native, CARMEN, ROS bag, point file) or bundled name")
    p.add_argument("--out", default=None, help="map file to write (default: <log name>.map here)")
    p.add_argument(
        "--epochs", type=int, default=None, help="training epochs (default: the model's, 100)"
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of nodes (random_state) and split (default 0)"
    )
    p.add_argument(
        "--nodes", type=int, default=None, help="initial nodes, n_nodes (default: the model's)"
    )
    p.add_argument(
        "--holdout",
        type=float,
        default=0.1,
        help="fraction of points held out for the log-likelihood (default 0.1; 0 for none)",
    )
    p.add_argument(
        "--carve",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="place each sonar return on its arc where the other readings leave its echo "
        "possible (hecmap.arcs), not on the beam axis: wall nodes on the walls (the map file "
        "says so; `hecmap localize` and `hecmap track` then carve their scans too). Default: "
        "carve logs of wide beams (>= 5 deg: sonar, emulated sonar, ranger rings), keep laser "
        "logs and point files on the axis; --no-carve keeps every return on its beam axis",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    _add_topic_args(p)
    p.set_defaults(run=_run_train)


class _ProgressBar:
    """``[#####.....] 45/100 epochs  23 nodes`` redrawn in place on a terminal's stderr.

    When stderr is not a terminal only the final state is written, as one line.
    """

    def __init__(self, total: int, enabled: bool = True, width: int = 30) -> None:
        self.total = max(total, 1)
        self.enabled = enabled
        self.width = width
        self.tty = enabled and sys.stderr.isatty()
        self.last = 0.0
        self.text = ""
        self.drawn = ""

    def update(self, done: int, nodes: int, seconds: float) -> None:
        import time

        fill = round(self.width * done / self.total)
        self.text = (
            f"training [{'#' * fill}{'.' * (self.width - fill)}] {done}/{self.total} epochs"
            f"  {nodes} nodes  {seconds:.2f} s"
        )
        now = time.perf_counter()
        if self.tty and (now - self.last > 0.05 or done == self.total):
            self.last = now
            self.drawn = self.text
            sys.stderr.write("\r" + self.text)
            sys.stderr.flush()

    def close(self) -> None:
        if not self.enabled or not self.text:
            return
        if not self.tty:
            sys.stderr.write(self.text + "\n")
        else:
            sys.stderr.write(("" if self.drawn == self.text else "\r" + self.text) + "\n")
        sys.stderr.flush()


def _train_out(args: argparse.Namespace) -> Any:
    """The map path ``train`` writes (a ``pathlib.Path``), checked before training starts."""
    from pathlib import Path

    from hecmap.io.mapfile import MAP_SUFFIX

    if args.out is not None:
        out = Path(args.out)
    else:
        out = Path(Path(str(args.log)).name.split(".")[0] or "map").with_suffix(MAP_SUFFIX)
    if out.is_dir():
        raise CLIError(f"--out {out} is a folder; give a file name for the map")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise CLIError(f"--out {out}: folder {parent} does not exist")
    return out


def _run_train(args: argparse.Namespace) -> int:
    import math
    import time

    from hecmap.arcs import record_returns, training_points
    from hecmap.explored import attach
    from hecmap.grid import grid_nbytes
    from hecmap.io import load_log
    from hecmap.io.mapfile import encode_map, save_map
    from hecmap.metrics import heldout_loglik, holdout_split
    from hecmap.model import HECKohonen

    # The model checks its own parameters; each flag's error names the flag and the model's rule.
    params: dict[str, Any] = {}
    for flag, name, value in (
        ("--epochs", "epochs", args.epochs),
        ("--nodes", "n_nodes", args.nodes),
        ("--seed", "random_state", args.seed),
    ):
        if value is not None:
            try:
                HECKohonen().set_params(**{name: value}).validate()
            except ValueError as exc:
                raise CLIError(f"{flag}: {exc}") from None
            params[name] = value
    model = HECKohonen(**params)
    if not (math.isfinite(args.holdout) and 0.0 <= args.holdout <= 0.9):
        raise CLIError(f"--holdout must be a fraction in [0, 0.9], got {args.holdout}")
    out = _train_out(args)
    _distinct_outputs({"LOG": _input_files(args.log, _bundled_log)}, {"--out": out})
    log = load_log(args.log, **_topics(args))
    # wide-beam returns carved on their arcs by default; laser logs and point files as they are
    points, carve = training_points(log, args.carve)
    if points.shape[0] < 2:
        raise CLIError(f"{args.log}: only {points.shape[0]} valid points; need at least 2")
    train, heldout = holdout_split(points, args.holdout, seed=args.seed)
    if model.n_nodes > train.shape[0]:
        raise CLIError(
            f"--nodes {model.n_nodes} is more than the {train.shape[0]:,} training points of "
            f"{args.log}; a node needs at least one point to start from"
        )
    bar = _ProgressBar(model.epochs, enabled=not args.quiet)
    seconds = 0.0
    done = 0
    steps = model.iter_fit(train)
    try:
        while True:
            t0 = time.perf_counter()
            try:
                stats = next(steps)
            except StopIteration:
                break
            except ValueError as exc:  # the model refused the data (e.g. a span too large)
                raise CLIError(f"{args.log}: {exc}") from None
            seconds += time.perf_counter() - t0
            done += 1
            bar.update(done, stats.n_nodes, seconds)
    finally:
        bar.close()
    attach(model, log)  # the explored space, from the same log
    record_returns(model, carve)  # hecmap.arcs.fitted_on_carved: localize and track carve too
    loglik = heldout_loglik(model, heldout) if heldout.shape[0] else None
    if loglik is not None and not math.isfinite(loglik):  # JSON has no -inf; report "none"
        loglik = None
    try:
        grid_bytes: int | None = grid_nbytes(log, 0.05)
    except (ValueError, OverflowError):  # all points in one spot, or a span beyond any grid
        grid_bytes = None
    summary: dict[str, Any] = {
        "log": str(args.log),
        "out": str(out),
        "points": int(points.shape[0]),
        "train_points": int(train.shape[0]),
        "heldout_points": int(heldout.shape[0]),
        "nodes": int(model.means_.shape[0]),
        "epochs": int(model.n_epochs_),
        "seconds": seconds,
        "seed": args.seed,
        "heldout_loglik": loglik,
        "grid_bytes_5cm": grid_bytes,
        "explored_m2": None if model.explored_ is None else float(model.explored_.area),
        "returns": "carved" if carve else "axis",
    }
    extra = {
        k: summary[k] for k in ("points", "heldout_points", "seconds", "heldout_loglik", "returns")
    }
    source, extra = log.source or str(args.log), {**extra, "seed": args.seed}
    save_map(model, out, source=source, extra=extra)
    summary["map_bytes"] = len(encode_map(model, source=source, extra=extra))  # out: /dev/null?
    summary["grid_ratio"] = None if grid_bytes is None else grid_bytes / summary["map_bytes"]
    if args.json:
        _print_json(summary)
        return 0
    held = f" ({summary['heldout_points']:,} held out)" if summary["heldout_points"] else ""
    _say(
        f"{args.log}: {summary['train_points']:,} training points{held}, "
        f"{summary['epochs']} epochs in {seconds:.2f} s"
    )
    _say(f"  nodes                    {summary['nodes']}")
    _say(f"  map file                 {out}  {summary['map_bytes']:,} bytes")
    if grid_bytes is not None:
        _say(
            f"  5 cm certainty grid      {grid_bytes:,} bytes "
            f"({summary['grid_ratio']:.1f}x the map file)"
        )
    if loglik is not None:
        _say(f"  held-out log-likelihood  {loglik:.3f} per point")
    return 0


_register(_add_train)


def _add_info(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "info",
        help="describe a map file: nodes, dimension, provenance, format version, parameters",
        formatter_class=_formatter,
        epilog="examples:\n  hecmap info room.map\n  hecmap info room.map --json",
    )
    p.add_argument("map", help="a map file written by `hecmap train`")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=_run_info)


def _run_info(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hecmap.io.mapfile import load_map, read_header
    from hecmap.levels import describe_levels

    model = load_map(args.map)  # validates the whole file, not just the header
    head = read_header(args.map)
    info: dict[str, Any] = {
        "path": str(args.map),
        "bytes": Path(args.map).stat().st_size,
        "format": head["format"],
        "version": head["version"],
        "hecmap": head.get("hecmap"),
        "date": head.get("date"),
        "source": head["source"],
        "model": head["model"],
        "nodes": int(model.means_.shape[0]),
        "dims": int(model.means_.shape[1]),
        "epochs": int(getattr(model, "n_epochs_", 0)),
        "points": int(model.counts_.sum()),
        "retained_points": int(getattr(model, "retained_points_", model.means_[:0]).shape[0]),
        "explored_m2": None if model.explored_ is None else round(float(model.explored_.area), 3),
        "params": head["params"],
        "extra": head.get("extra", {}),
        "levels": describe_levels(model.levels_),
    }
    if args.json:
        _print_json(info)
        return 0
    _say(
        f"{info['path']}: {info['bytes']:,} bytes, {info['format']} v{info['version']} "
        f"(hecmap {info['hecmap']}, {info['date']})"
    )
    _say(
        f"  model     {info['model']}: {info['nodes']} nodes in {info['dims']}-D, "
        f"{info['epochs']} epochs, {info['points']:,} points"
    )
    _say(f"  source    {info['source'] or '(unknown)'}")
    for lv in info["levels"]:
        cal = "calibrated" if lv["calibrated"] else "chi-square"
        _say(
            f"  level {lv['level']}   {lv['nodes']} nodes, {lv['points_per_node']:.0f} "
            f"points/node, {cal} contours (r0.9 = {lv['radius_90']:.3f})"
        )
    _say(f"  retained  {info['retained_points']:,} points")
    explored = info["explored_m2"]
    none = "none (plans treat unknown space as free)"
    _say(f"  explored  {none if explored is None else f'{explored:g} m²'}")
    _say("  params    " + " ".join(f"{k}={v}" for k, v in info["params"].items()))
    if info["extra"]:
        extra = " ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in info["extra"].items()
        )
        _say("  extra     " + extra)
    return 0


_register(_add_info)


# --- plan, export (owner: PLAN) ------------------------------------------------------------------


def _check_robot_radius(value: float, model: Any) -> None:
    """``--robot-radius`` bounded by the map's size (a larger robot fits nowhere)."""
    from hecmap.planning import max_robot_radius

    limit = max_robot_radius(model)
    if value > limit:
        raise CLIError(
            f"--robot-radius {value:g} m is larger than the map ({limit:.4g} m across); "
            "a robot that size fits nowhere"
        )


def _confidence_arg(value: float, name: str = "--confidence") -> float:
    import math

    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise CLIError(f"{name} must be in (0, 1), got {value}")
    return value


def _add_plan(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="shortest path on a map's path polygons (lowers the confidence if it must)",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap plan room.map --start 1.0,1.0 --goal 6.5,5.0\n"
            "  hecmap plan room.map --start 1,1 --goal 6.5,5 --confidence 0.95 --robot-radius 0.2"
            " --json --geojson plan.geojson"
        ),
    )
    p.add_argument("map", help="a map file written by `hecmap train`")
    p.add_argument(
        "--start", required=True, metavar="X,Y", help="start (m); negative: --start=-1,2"
    )
    p.add_argument("--goal", required=True, metavar="X,Y", help="goal position (m)")
    p.add_argument(
        "--confidence", type=float, default=0.9, help="p of the obstacle contours (default 0.9)"
    )
    p.add_argument(
        "--floor", type=float, default=0.5, help="lowest p relaxation may use (default 0.5)"
    )
    p.add_argument(
        "--robot-radius", type=float, default=0.0, help="C-space inflation, m (default 0)"
    )
    p.add_argument(
        "--bounds",
        default=None,
        metavar="XMIN,YMIN,XMAX,YMAX|map",
        help="stay inside this box, or 'map' for the obstacles' bounding box",
    )
    p.add_argument(
        "--convention",
        choices=("circumscribed", "inscribed"),
        default="circumscribed",
        help="node polygon convention (default circumscribed: contains the contour)",
    )
    p.add_argument(
        "--unexplored",
        action="store_true",
        help="let the path leave the map's explored space (default: stay inside it)",
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--geojson", default=None, metavar="OUT", help="write polygons + path here")
    p.set_defaults(run=_run_plan)


def _run_plan(args: argparse.Namespace) -> int:
    import math
    import warnings

    from hecmap.explored import UnexploredWarning, explored_space
    from hecmap.io.exports import polygons_geojson
    from hecmap.io.mapfile import load_map
    from hecmap.planning import plan, plan_summary

    p = _confidence_arg(args.confidence)
    floor = _confidence_arg(args.floor, "--floor")
    if floor > p:
        raise CLIError(f"--floor ({floor}) must not exceed --confidence ({p})")
    if not (math.isfinite(args.robot_radius) and args.robot_radius >= 0.0):
        raise CLIError(f"--robot-radius must be a non-negative number, got {args.robot_radius}")
    start = _floats(args.start, 2, "--start")
    goal = _floats(args.goal, 2, "--goal")
    bounds: object = None
    if args.bounds is not None:
        bounds = "map" if args.bounds == "map" else _floats(args.bounds, 4, "--bounds")
    _distinct_outputs({"MAP": _input_files(args.map)}, {"--geojson": args.geojson})
    model = load_map(args.map)
    _check_robot_radius(args.robot_radius, model)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnexploredWarning)
        result = plan(
            model,
            start,
            goal,
            p=p,
            robot_radius=args.robot_radius,
            bounds=bounds,  # type: ignore[arg-type]
            p_floor=floor,
            convention=args.convention,
            explored=not args.unexplored,
        )
    for w in caught[:1]:
        _say(f"hecmap: note: {w.message}", file=sys.stderr)
    if args.geojson is not None:
        polygons_geojson(
            result.polygons,
            result.path if result.found else None,
            {
                "confidence": result.confidence,
                "found": result.found,
                "length": result.length if result.found else None,
                "explored": result.explored,
            },
            out=args.geojson,
            explored=explored_space(model),
        )
    if args.json:
        _print_json(plan_summary(result))
    elif result.found:
        _say(f"length {result.length:.3f} m at confidence {result.confidence:.4g}", end="")
        _say(f" (relaxed from {p:g})" if result.relaxed else "")
        for x, y in result.path:
            _say(f"{x:.4f},{y:.4f}")
        if result.reason:
            _say(f"hecmap: {result.reason}", file=sys.stderr)
    else:
        _say(f"no path: {result.reason}")
    if args.geojson is not None:
        _say(f"wrote {args.geojson}", file=sys.stderr)
    return 0 if result.found else 1


_register(_add_plan)


def _add_export(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="write a map as GLB, GeoJSON, a Nav2 map (YAML + PGM) or a Foxglove/rviz MCAP",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap export room.map --glb room.glb\n"
            "  hecmap export room.map --geojson room.geojson --confidence 0.95 --robot-radius 0.2\n"
            "  hecmap export room.map --nav2 room.yaml --log room --keepout\n"
            "  hecmap export room.map --mcap room.mcap --log room --plan 1,1:6.5,5"
        ),
    )
    p.add_argument("map", help="a map file written by `hecmap train`")
    p.add_argument("--glb", default=None, metavar="OUT", help="binary glTF of the node contours")
    p.add_argument("--geojson", default=None, metavar="OUT", help="GeoJSON of the path polygons")
    p.add_argument(
        "--nav2",
        default=None,
        metavar="OUT.yaml",
        help="Nav2 map_server files: OUT.yaml and OUT.pgm (trinary occupancy grid)",
    )
    p.add_argument(
        "--mcap", default=None, metavar="OUT.mcap", help="ROS 2 MCAP for Foxglove, rviz, Rerun"
    )
    p.add_argument("--confidence", type=float, default=0.9, help="p of the contours (default 0.9)")
    p.add_argument(
        "--robot-radius", type=float, default=0.0, help="grow the GeoJSON polygons by this (m)"
    )
    p.add_argument(
        "--height", type=float, default=0.1, help="GLB prism height for 2-D nodes, m (0.1)"
    )
    p.add_argument(
        "--resolution", type=float, default=0.05, help="Nav2/MCAP grid cell size, m (0.05)"
    )
    p.add_argument(
        "--log",
        default=None,
        help="the log whose beams give the grid's free space (and, in the MCAP, its scans/poses)",
    )
    p.add_argument(
        "--keepout",
        action="store_true",
        help="with --nav2, also write a keepout mask OUT_keepout.yaml/.pgm from the path polygons",
    )
    p.add_argument(
        "--plan", default=None, metavar="X,Y:X,Y", help="with --mcap, add the plan START:GOAL"
    )
    _add_topic_args(p)
    p.set_defaults(run=_run_export)


def _run_export(args: argparse.Namespace) -> int:
    import math

    from hecmap.contours import path_polygons
    from hecmap.explored import explored_space
    from hecmap.io.exports import export_glb, polygons_geojson
    from hecmap.io.mapfile import load_map

    p = _confidence_arg(args.confidence)
    if args.glb is None and args.geojson is None and args.nav2 is None and args.mcap is None:
        raise CLIError("nothing to do: give --glb, --geojson, --nav2 and/or --mcap OUT")
    if not (math.isfinite(args.robot_radius) and args.robot_radius >= 0.0):
        raise CLIError(f"--robot-radius must be a non-negative number, got {args.robot_radius}")
    if not (math.isfinite(args.height) and args.height > 0.0):
        raise CLIError(f"--height must be a positive number, got {args.height}")
    if not (math.isfinite(args.resolution) and 0.001 <= args.resolution <= 10.0):
        raise CLIError(f"--resolution must be in [0.001, 10] m, got {args.resolution}")
    if args.keepout and args.nav2 is None:
        raise CLIError("--keepout goes with --nav2 OUT.yaml")
    if args.plan is not None and args.mcap is None:
        raise CLIError("--plan goes with --mcap OUT.mcap")
    if args.nav2 is not None and not args.nav2.lower().endswith((".yaml", ".yml")):
        raise CLIError(f"--nav2 needs a .yaml file name, got {args.nav2!r}")
    if args.mcap is not None and not args.mcap.lower().endswith(".mcap"):
        raise CLIError(f"--mcap needs a .mcap file name, got {args.mcap!r}")
    if args.log is None and (args.scan_topic or args.pose_topic):
        raise CLIError("--scan-topic/--pose-topic go with --log")
    ends = None if args.plan is None else _plan_arg(args.plan)
    _distinct_outputs(
        {
            "MAP": _input_files(args.map),
            "--log": _input_files(args.log, _bundled_log) if args.log else [],
        },
        {
            "--glb": args.glb,
            "--geojson": args.geojson,
            "--mcap": args.mcap,
            **_nav2_outputs(args.nav2, args.keepout),
        },
    )
    model = load_map(args.map)
    _check_robot_radius(args.robot_radius, model)
    if args.glb is not None:
        out = export_glb(model, args.glb, p, height=args.height)
        _say(f"wrote {out} ({out.stat().st_size:,} bytes, {len(model.means_)} nodes)")
    if args.geojson is not None:
        if model.means_.shape[1] != 2:
            raise CLIError("--geojson needs a 2-D map")
        polys = path_polygons(model, p, args.robot_radius)
        polygons_geojson(
            polys,
            None,
            {"confidence": p, "robot_radius": args.robot_radius},
            out=args.geojson,
            explored=explored_space(model),
        )
        _say(f"wrote {args.geojson} ({len(polys)} polygons)")
    if args.nav2 is not None or args.mcap is not None:
        _export_ros(args, model, p, ends)
    return 0


def _nav2_outputs(nav2: str | None, keepout: bool) -> dict[str, Any]:
    """The files ``--nav2 OUT.yaml`` writes: the YAML and its image, and the keepout pair."""
    if nav2 is None:
        return {}
    from pathlib import Path

    from hecmap.io.exports import nav2_image_path

    yaml_path = Path(nav2)
    files = {"--nav2": yaml_path, "--nav2 (image)": nav2_image_path(yaml_path)}
    if keepout:
        keep = yaml_path.with_name(f"{yaml_path.stem}_keepout{yaml_path.suffix}")
        files |= {"--keepout": keep, "--keepout (image)": nav2_image_path(keep)}
    return files


def _export_ros(args: argparse.Namespace, model: Any, p: float, ends: Any) -> None:
    """The Nav2 pair and/or the MCAP: one occupancy grid for both."""
    import numpy as np

    from hecmap.io.exports import save_nav2
    from hecmap.occupancy import FREE, OCCUPIED, keepout_grid, occupancy_grid

    if model.means_.shape[1] != 2:
        raise CLIError("--nav2/--mcap need a 2-D map")
    explored = getattr(model, "explored_", None)
    log = None
    if args.log is not None:
        from hecmap.io import load_log

        log = load_log(args.log, **_topics(args))
    if explored is None and log is None:
        _say(
            "hecmap: no free cells: this map stores no explored space and no --log was given, so "
            "every cell outside the polygons is unknown (give --log LOG, the training log)",
            file=sys.stderr,
        )
    grid = occupancy_grid(model, resolution=args.resolution, p=p, explored=explored, log=log)
    counts = {v: int(np.count_nonzero(grid.cells == v)) for v in (OCCUPIED, FREE)}
    h, w = grid.shape
    what = f"{w} x {h} cells at {grid.resolution:g} m: {counts[OCCUPIED]:,} occupied, "
    what += f"{counts[FREE]:,} free, {h * w - counts[OCCUPIED] - counts[FREE]:,} unknown"
    if args.nav2 is not None:
        yaml_path, image = save_nav2(grid, args.nav2)
        _say(f"wrote {yaml_path} and {image} ({what})")
        if args.keepout:
            from pathlib import Path

            target = Path(args.nav2)
            keep = target.with_name(f"{target.stem}_keepout{target.suffix}")
            yaml_path, image = save_nav2(keepout_grid(model, grid, p=p), keep)
            _say(f"wrote {yaml_path} and {image} (keepout mask)")
    if args.mcap is not None:
        from hecmap.io.mcap import log_messages, map_messages, save_mcap

        path = None
        if ends is not None:
            from hecmap.planning import plan

            result = plan(model, ends[0], ends[1], p=p)
            if result.found:
                path = result.path
                _say(f"hecmap: path {result.length:.2f} m at p = {result.confidence:.3g}")
            else:
                _say(f"hecmap: no path: {result.reason}", file=sys.stderr)
        t0 = float(log.time.min()) if log is not None and len(log) else 0.0
        messages = map_messages(grid, model, p, path, t0)
        if log is not None:
            messages += list(log_messages(log))
        out = save_mcap(args.mcap, messages)
        _say(f"wrote {out} ({out.stat().st_size:,} bytes, {len(messages):,} messages; {what})")


_register(_add_export)


# --- track (owner: TRACK) ---------------------------------------------------------------------


#: The tracker's switches `hecmap track` offers, each a ``track()`` option of the same name.
_TRACK_FLAGS = (
    ("learn", "map while tracking: where the map is silent, the returns it does not explain "
     "are matched by the next windows too"),
    ("recarve", "on a map of carved returns, carve each window again against the map's "
     "explored space at the pose found and climb again (slower; keeps a run whose windows' own "
     "fans carve them badly: README, Follow a robot)"),
    ("bias_state", "carry the odometry's bias in the Kalman state, corrected by every fused "
     "match (off by default: README, Follow a robot)"),
    ("void", "do not climb a window with fewer than 8 of its returns in the map's known space "
     "at the prediction"),
    ("free_space", "score returns deep in the map's explored space (where its beams saw free) "
     "as unlikely (needs a map with an explored space)"),
)  # fmt: skip


def _add_track(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "track",
        help="follow a log through a map window by window: corrected poses, changes, updates",
        formatter_class=_formatter,
        epilog=(
            "examples:\n"
            "  hecmap track floor.map run.log --tum tracked.txt\n"
            "  hecmap track floor.map run.log --update --out-map floor-new.map --json\n"
            "Each window of W ring readings is predicted from the log's odometry and climbed on\n"
            "the map; unmatched windows keep the prediction and say why. --tum writes the\n"
            "trajectory for evo (`evo_ape tum truth.txt tracked.txt`). START is the robot's pose\n"
            "in the map at the log's first reading (default: the log's own pose)."
        ),
    )
    p.add_argument("map", help="a map file (from `hecmap train`)")
    p.add_argument("log", help="the run to follow: any log (or a bundled name)")
    p.add_argument(
        "--window", type=int, default=None, metavar="W", help="ring readings per window "
        "(default: about 192 returns' worth)",
    )  # fmt: skip
    p.add_argument("--start", default=None, metavar="X,Y,THETA", help="start pose (m, m, rad)")
    p.add_argument("--tum", default=None, metavar="OUT.txt", help="write the tracked trajectory")
    p.add_argument(
        "--update", action="store_true", help="learn the changes found (needs --out-map)"
    )
    p.add_argument(
        "--out-map", default=None, metavar="NEW.map", help="save the updated map (implies --update)"
    )
    for name, text in _TRACK_FLAGS:
        p.add_argument("--" + name.replace("_", "-"), action="store_true", help=text)
    p.add_argument("--json", action="store_true", help="print the run as one JSON object")
    _add_topic_args(p)
    p.set_defaults(run=_run_track)


def _run_track(args: argparse.Namespace) -> int:
    import math

    from hecmap.io import load_log
    from hecmap.io.mapfile import load_map, save_map
    from hecmap.io.tum import write_tum
    from hecmap.tracking import track

    if args.update and args.out_map is None:
        raise CLIError("--update needs --out-map NEW.map (where to save the updated map)")
    args.update = args.out_map is not None
    if args.window is not None and args.window < 1:
        raise CLIError(f"--window must be a whole number of readings >= 1, got {args.window}")
    start = None if args.start is None else _floats(args.start, 3, "--start")
    _distinct_outputs(
        {"MAP": _input_files(args.map), "LOG": _input_files(args.log, _bundled_log)},
        {"--tum": args.tum, "--out-map": args.out_map},
    )
    model = load_map(args.map)  # a map of carved returns says so: the tracker carves (arcs)
    log = load_log(args.log, **_topics(args))
    options = {name: bool(getattr(args, name)) for name in ("update", *dict(_TRACK_FLAGS))}
    try:
        run = track(model, log, start=start, window=args.window, **options)
    except ValueError as exc:  # an option the map cannot serve (free space without explored space)
        raise CLIError(f"{args.map}: {exc}") from None
    if args.tum is not None:
        write_tum(args.tum, run.times, run.poses, comment=f"hecmap track {args.map} {args.log}")
    if args.update and run.model is not None:
        save_map(run.model, args.out_map, source=log.source or str(args.log))
    from hecmap.arcs import fitted_on_carved

    returns = "carved" if fitted_on_carved(model) else "axis"  # how the windows were placed
    if args.json:
        _print_json({**run.to_dict(), "returns": returns, "options": options})
        return 0
    n = len(run.windows)
    matched = int(run.matched.sum())
    share = f"{100 * matched / n:.0f}%" if n else "n/a"
    _say(
        f"{n} windows of {run.window} readings, {matched} matched ({share}), "
        f"{run.seconds:.2f} s ({run.windows_per_second:.1f} windows/s)"
        + ("; returns carved on their arcs, as the map's were" if returns == "carved" else "")
    )
    _say(f"{'window':>6} {'t (s)':>9} {'x (m)':>9} {'y (m)':>9} {'theta':>8} {'conf':>5} "
         f"{'points':>6} {'novel':>5}  status")  # fmt: skip
    for w in run.windows:
        x, y, th = (float(v) for v in w.pose)
        _say(
            f"{w.index:>6} {w.time:>9.2f} {x:>9.3f} {y:>9.3f} {math.degrees(th):>7.1f}° "
            f"{w.confidence:>5.2f} {w.n_points:>6} {int(w.novelty.sum()):>5}  "
            f"{'matched' if w.matched else w.reason}"
        )
    if not run.changes:
        _say("no changes found")
    for c in run.changes:
        cx, cy = (float(v) for v in c.center)
        sx, sy = (float(v) for v in c.size)
        what = f"nodes {', '.join(map(str, c.nodes))}" if c.nodes else f"{c.n_points} points"
        _say(
            f"{c.kind} at ({cx:.2f}, {cy:.2f}) m, {sx:.2f} x {sy:.2f} m, seen in "
            f"{len(c.windows)} windows; {what}"
        )
    if args.tum is not None:
        _say(f"wrote {args.tum} (TUM: t x y z qx qy qz qw)")
    if args.update and run.model is not None:
        _say(
            f"learned {run.updates} change(s): {model.nodes_.n_nodes} -> "
            f"{run.model.nodes_.n_nodes} nodes; wrote {args.out_map}"
        )
    return 0


_register(_add_track)


# --- entry point --------------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line, like every other hecmap error."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"hecmap: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="hecmap",
        description="Self-organizing geometric certainty maps from sonar.",
        formatter_class=_formatter,
        epilog="example:\n  hecmap points room --json",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    # List the commands in the order the data flows, whatever order they were registered in.
    flow = ["simulate", "points", "convert", "train", "info", "plan", "export", "localize", "track"]
    rank = {f"_add_{name}": i for i, name in enumerate(flow)}
    for add in sorted(_COMMANDS, key=lambda f: rank.get(f.__name__, len(flow))):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 user error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from hecmap.errors import USER_ERRORS

    try:
        return int(args.run(args) or 0)
    except BrokenPipeError:
        # The reader went away (``hecmap points big.log | head``): not an error of ours.
        # Point stdout at /dev/null so the interpreter's final flush does not fail again.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except CLIError as exc:
        _say(f"hecmap: error: {exc}", file=sys.stderr)
    except USER_ERRORS as exc:
        _say(f"hecmap: error: {exc}", file=sys.stderr)
    except KeyboardInterrupt:
        _say("hecmap: interrupted", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
