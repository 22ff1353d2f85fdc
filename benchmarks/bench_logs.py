"""How fast the real logs load, emulate sonar and round-trip through the native format.

Run: ``python -m benchmarks.bench_logs`` (``--quick`` for one timing per row).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._common import Table, main_for, median_time, peak_memory
from hecmap.io import load_log, save_log
from hecmap.log import SonarLog
from hecmap.sonar import emulate_sonar

REAL_LOGS = (
    ("intel-lab", "intel-lab/intel-corrected.log", "CARMEN FLASER"),
    ("fr079", "fr079/freiburg-079-corrected.log", "CARMEN FLASER"),
    ("crazyflie rice", "crazyflie-multiranger/rice.bag", "ROS 1 bag"),
)


def _naive_flaser_points(path: Path) -> int:
    """Reference: a plain-Python per-token FLASER reader (what a throwaway script does)."""
    count = 0
    with path.open() as fh:
        for line in fh:
            parts = line.split()
            if not parts or parts[0] != "FLASER":
                continue
            n = int(parts[1])
            ranges = [float(v) for v in parts[2 : 2 + n]]
            x, y, th = (float(v) for v in parts[2 + n : 5 + n])
            for i, r in enumerate(ranges):
                if 0.05 < r < 40.0:
                    b = th - math.pi / 2 + i * math.pi / n
                    _ = (x + r * math.cos(b), y + r * math.sin(b))
                    count += 1
    return count


def _bag_formats(log: SonarLog, tmp: Path) -> list[tuple[str, Path]]:
    """The log written as ROS 2 MCAP, ROS 2 sqlite3 and ROS 1 bags (LaserScan, Odometry, TF)."""
    from rosbags.typesys import Stores, get_typestore

    from hecmap.io.mcap import MessageBuilder, log_messages, write_bag

    ros2 = sorted(log_messages(log), key=lambda m: m[2])
    ros1 = sorted(
        log_messages(log, MessageBuilder(get_typestore(Stores.ROS1_NOETIC))), key=lambda m: m[2]
    )
    noetic = MessageBuilder(get_typestore(Stores.ROS1_NOETIC)).store
    return [
        ("ROS 2 MCAP", write_bag(tmp / "mcap", ros2, "mcap")),
        ("ROS 2 sqlite3 (.db3)", write_bag(tmp / "db3", ros2, "sqlite3")),
        ("ROS 1 .bag", write_bag(tmp / "intel.bag", ros1, "ros1", noetic)),
    ]


def _size(path: Path) -> int:
    return (
        sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
        if path.is_dir()
        else (path.stat().st_size)
    )


def bag_speed(data: Path, repeats: int) -> Table:
    """Reading the intel-lab log from its CARMEN text and from ROS 1 and ROS 2 bags of it."""
    table = Table(
        "Reading speed by format: intel-lab (910 scans, 163,800 readings)",
        ["format", "MB", "load s", "cpu s", "cpu vs CARMEN", "points", "same points"],
    )
    carmen = data / "intel-lab/intel-corrected.log"
    if not carmen.is_file():
        table.notes.append(f"{carmen} not found, skipped")
        return table
    source = load_log(carmen)
    order = np.argsort(source.time[source.valid()], kind="stable")
    want = source.points()[order]  # a bag holds its messages in time order
    with tempfile.TemporaryDirectory() as tmp:
        rows: list[tuple[str, Path]] = [("CARMEN text", carmen), *_bag_formats(source, Path(tmp))]
        base = None
        for name, path in rows:
            seconds = median_time(lambda p=path: load_log(p).points(), repeats=repeats)
            cpus = []
            for _ in range(repeats):
                cpu0 = time.process_time()
                pts = load_log(path).points()
                cpus.append(time.process_time() - cpu0)
            cpu = min(cpus)
            base = base or cpu
            same = pts.shape == want.shape and bool(
                np.allclose(pts, source.points() if name == "CARMEN text" else want, atol=2e-5)
            )
            table.add(name, _size(path) / 1e6, seconds, cpu, cpu / base, len(pts), same)
    table.notes.append(
        "bags written by hecmap.io.mcap.log_messages + write_bag (rosbags' writers): /scan "
        "LaserScan, /odom Odometry, /tf, /tf_static; read by load_log (rosbags AnyReader, "
        "struct decoders for LaserScan and Odometry). same points: within 2e-5 m (float32 ranges "
        "and angles in the messages). Targets: ROS 2 no slower than ROS 1, within 2x of CARMEN; "
        "compared on CPU time (the least of the repeats), which a shared machine disturbs least."
    )
    return table


def run(quick: bool, data: Path) -> list[Table]:
    repeats = 1 if quick else 5
    load = Table(
        "Loading the real logs (load_log, then points())",
        [
            "log",
            "format",
            "MB",
            "scans",
            "readings",
            "points",
            "load s",
            "cpu s",
            "MB/s",
            "peak MB",
        ],
    )
    emulate = Table(
        "Sonar emulation from laser (emulate_sonar: 16 transducers, 25 deg, max 6 m)",
        ["log", "laser readings", "sonar readings", "sonar points", "seconds"],
    )
    native = Table(
        "Native text format round trip (save_log / load_log)",
        ["log", "readings", "file MB", "save s", "load s", "exact"],
    )
    loaded = {}
    for name, rel, fmt in REAL_LOGS:
        path = data / rel
        if not path.is_file():
            load.notes.append(f"{name}: {path} not found, skipped")
            continue
        mb = path.stat().st_size / 1e6
        seconds = median_time(lambda p=path: load_log(p).points(), repeats=repeats)
        cpu0 = time.process_time()
        load_log(path).points()
        cpu = time.process_time() - cpu0
        log, peak = peak_memory(lambda p=path: load_log(p))
        pts = log.points()
        loaded[name] = log
        load.add(name, fmt, round(mb, 2), log.n_scans, len(log), len(pts), seconds, cpu,
                 mb / seconds, peak / 1e6)  # fmt: skip
    fr079 = data / "fr079/freiburg-079-corrected.log"
    if fr079.is_file():
        naive = median_time(lambda: _naive_flaser_points(fr079), repeats=1, warmup=0)
        load.notes.append(
            f"reference: a plain-Python per-token FLASER reader takes {naive:.2f} s on fr079 "
            "(points only, no arrays)"
        )
    load.notes.append(
        "load s: median wall time of load_log + points(); cpu s: process CPU time of one such "
        "call (the honest figure when the machine is shared)"
    )
    load.notes.append(
        "CARMEN laser logs: max_range 40 m by default (drops the 80.99/81.83 m no-return codes), "
        "min_range 0.05 m; the crazyflie bag: 0.05 < r < 3.5 m. Counts equal the data READMEs'."
    )
    for name in ("intel-lab", "fr079"):
        if name not in loaded:
            continue
        laser = loaded[name]
        seconds = median_time(lambda lg=laser: emulate_sonar(lg, max_range=6.0), repeats=repeats)
        sonar = emulate_sonar(laser, max_range=6.0)
        emulate.add(name, len(laser), len(sonar), len(sonar.points()), seconds)
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("intel-lab", "crazyflie rice"):
            if name not in loaded:
                continue
            log = loaded[name]
            target = Path(tmp) / "log.txt"
            save_s = median_time(lambda lg=log, t=target: save_log(lg, t), repeats=repeats)
            load_s = median_time(lambda t=target: load_log(t), repeats=repeats)
            back = load_log(target)
            exact = all(
                np.array_equal(getattr(back, f), getattr(log, f))
                for f in ("time", "scan", "transducer", "pose", "range", "bearing", "offset")
            )
            native.add(name, len(log), target.stat().st_size / 1e6, save_s, load_s, exact)
    if hasattr(os, "getloadavg"):
        load.notes.append(f"1-minute load average at the end: {os.getloadavg()[0]:.1f}")
    return [load, bag_speed(data, 5 if quick else 15), emulate, native]


if __name__ == "__main__":
    main_for(run)
