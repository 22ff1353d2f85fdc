"""What every benchmark shares: timing with medians, the machine line, markdown/JSON tables.

A benchmark module exposes ``run(quick: bool, data: Path) -> list[Table]`` and a ``__main__``
block calling :func:`main_for`, so each runs alone (``python -m benchmarks.bench_x``) or in the
suite.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from datetime import date
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_DATA = Path(os.environ.get("HECMAP_SHARED_DATA", ROOT.parent / "shared" / "data"))


@dataclass
class Table:
    """One question's answer: a titled table of rows, plus notes (what falls short, and why)."""

    title: str
    columns: list[str]
    rows: list[list[Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add(self, *row: Any) -> None:
        self.rows.append(list(row))

    def markdown(self) -> str:
        def cell(v: Any) -> str:
            if isinstance(v, float):
                return f"{v:.4g}"
            return str(v)

        lines = [f"### {self.title}", "", "| " + " | ".join(self.columns) + " |"]
        lines.append("|" + "|".join("---" for _ in self.columns) + "|")
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        lines += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(lines).rstrip() + "\n"


def machine() -> dict[str, Any]:
    """The machine, versions and date a table was measured on."""
    import numpy
    import scipy

    return {
        "date": date.today().isoformat(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "system": platform.platform(),
    }


def median_time(fn: Callable[[], Any], repeats: int = 5, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def peak_memory(fn: Callable[[], Any]) -> tuple[Any, int]:
    """Run ``fn`` under tracemalloc; returns its result and the peak traced bytes."""
    tracemalloc.start()
    try:
        result = fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return result, peak


def emit(tables: Sequence[Table], json_out: Path | None = None) -> None:
    """Print tables as markdown with the machine line, and optionally write them as JSON."""
    info = machine()
    print(
        f"_{info['date']} · Python {info['python']} · numpy {info['numpy']} · "
        f"{info['cores']} cores · {info['system']}_\n"
    )
    for t in tables:
        print(t.markdown())
    if json_out is not None:
        json_out.write_text(
            json.dumps(
                {"machine": info, "tables": [asdict(t) for t in tables]}, indent=2, default=str
            )
        )


def main_for(run: Callable[[bool, Path], list[Table]], argv: Sequence[str] | None = None) -> None:
    """Command-line entry for one benchmark module."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="CI-sized run")
    parser.add_argument("--json", type=Path, default=None, help="also write the tables as JSON")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the real logs folder")
    args = parser.parse_args(argv)
    emit(run(args.quick, args.data), args.json)
    sys.stdout.flush()
