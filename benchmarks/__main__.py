"""Run every benchmark: ``python -m benchmarks [--quick] [--json OUT] [--data DIR] [--only NAME]``.

The suite discovers the modules ``benchmarks/bench_*.py`` and runs each one's
``run(quick, data)`` in its own subprocess (``python -m benchmarks.bench_<name> --json ...``), so a
module that raises, crashes the interpreter or runs past its time limit becomes one *failed* table
carrying its error, and the suite goes on with the next. The tables of all modules are then printed
as markdown under one machine/versions/date line (:func:`benchmarks._common.emit`) and, with
``--json``, written to one JSON file, followed by a table of how long each module took.

A module may opt out of the quick suite by defining ``IN_QUICK_SUITE = False`` (the soak test
does: it is a minute of wall time by design); ``--only`` runs it anyway.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from benchmarks._common import DEFAULT_DATA, ROOT, Table, emit

HERE = Path(__file__).resolve().parent

#: Wall-time limit per module (seconds): generous, a limit only catches hangs.
QUICK_TIMEOUT = 240.0
FULL_TIMEOUT = 3 * 3600.0


@dataclass(frozen=True)
class Outcome:
    """What one module produced: its tables (or a failed table), wall seconds and status."""

    name: str
    tables: list[Table]
    seconds: float
    status: str  # "ok", "failed", "timeout", "skipped"


def discover(folder: Path = HERE) -> list[str]:
    """Names (``"model"`` for ``bench_model.py``) of the benchmark modules in ``folder``, sorted."""
    return sorted(p.stem.removeprefix("bench_") for p in folder.glob("bench_*.py"))


def in_quick_suite(name: str, folder: Path = HERE) -> bool:
    """False when ``bench_<name>.py`` sets ``IN_QUICK_SUITE = False`` at module level.

    Read from the source (no import), so discovering the suite never runs a module's imports.
    """
    try:
        tree = ast.parse((folder / f"bench_{name}.py").read_text(encoding="utf-8"))
    except (OSError, SyntaxError):
        return True  # let the run itself report the problem
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "IN_QUICK_SUITE" for t in node.targets
        ):
            value = node.value
            return not (isinstance(value, ast.Constant) and value.value is False)
    return True


def _failed(name: str, status: str, message: str, detail: str = "") -> Table:
    table = Table(
        title=f"bench_{name}: {status.upper()}",
        columns=["module", "status", "error"],
        rows=[[f"bench_{name}", status, message]],
    )
    if detail:
        table.notes.append(detail)
    return table


def _last_lines(text: str, n: int = 6) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return " / ".join(lines[-n:])


def run_module(name: str, quick: bool, data: Path, timeout: float) -> Outcome:
    """Run ``benchmarks.bench_<name>`` in a subprocess and collect its tables.

    Its stdout (the module's own markdown) is discarded in favour of its JSON; its stderr is
    passed through on failure only, as the failed table's note.
    """
    with tempfile.TemporaryDirectory(prefix="hecmap-bench-") as tmp:
        out = Path(tmp) / "tables.json"
        cmd = [sys.executable, "-m", f"benchmarks.bench_{name}", "--json", str(out)]
        cmd += ["--data", str(data)]
        if quick:
            cmd.append("--quick")
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(
                cmd,
                cwd=ROOT,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                timeout=timeout,
            )
        except subprocess.TimeoutExpired as exc:
            seconds = time.perf_counter() - t0
            stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else ""
            msg = f"did not finish within {timeout:.0f} s"
            return Outcome(
                name, [_failed(name, "timeout", msg, _last_lines(stderr))], seconds, "timeout"
            )
        seconds = time.perf_counter() - t0
        if proc.returncode != 0 or not out.is_file():
            lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
            message = lines[-1] if lines else f"exit status {proc.returncode}"
            return Outcome(
                name,
                [_failed(name, "failed", message, _last_lines(proc.stderr))],
                seconds,
                "failed",
            )
        try:
            payload = json.loads(out.read_text(encoding="utf-8"))
            tables = [Table(**t) for t in payload["tables"]]
        except (ValueError, KeyError, TypeError) as exc:
            msg = f"unreadable JSON: {exc}"
            return Outcome(name, [_failed(name, "failed", msg)], seconds, "failed")
    return Outcome(name, tables, seconds, "ok")


def suite_table(outcomes: Sequence[Outcome], quick: bool) -> Table:
    """How long each module took, and whether it succeeded."""
    table = Table(
        title=f"Benchmark suite ({'quick' if quick else 'full'} run): modules and wall time",
        columns=["module", "status", "tables", "seconds"],
    )
    for o in outcomes:
        n = 0 if o.status != "ok" else len(o.tables)
        table.add(f"bench_{o.name}", o.status, n, round(o.seconds, 1))
    total = sum(o.seconds for o in outcomes)
    table.add(
        "total", "", sum(len(o.tables) for o in outcomes if o.status == "ok"), round(total, 1)
    )
    return table


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Run the hecmap benchmark suite and print one markdown table per question.",
    )
    parser.add_argument("--quick", action="store_true", help="CI-sized run (under 2 minutes)")
    parser.add_argument("--json", type=Path, default=None, help="also write all tables as JSON")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the real logs folder")
    parser.add_argument(
        "--only",
        action="append",
        default=None,
        metavar="NAME",
        help="run only this module (e.g. 'peers' or 'bench_peers'); repeatable",
    )
    parser.add_argument("--list", action="store_true", help="list the modules and exit")
    parser.add_argument(
        "--timeout", type=float, default=None, help="seconds per module before it counts as hung"
    )
    args = parser.parse_args(argv)

    names = discover()
    if args.list:
        for name in names:
            quick = "" if in_quick_suite(name) else "  (not in --quick)"
            print(f"bench_{name}{quick}")
        return 0
    if args.only:
        wanted = [w.removeprefix("bench_").removesuffix(".py") for w in args.only]
        unknown = [w for w in wanted if w not in names]
        if unknown:
            parser.error(f"unknown module(s) {', '.join(unknown)}; known: {', '.join(names)}")
        selected = wanted
    else:
        selected = [n for n in names if not args.quick or in_quick_suite(n)]
    timeout = args.timeout or (QUICK_TIMEOUT if args.quick else FULL_TIMEOUT)

    outcomes = []
    for name in selected:
        print(f"[benchmarks] bench_{name} ...", file=sys.stderr, flush=True)
        outcome = run_module(name, args.quick, args.data, timeout)
        print(
            f"[benchmarks] bench_{name}: {outcome.status} in {outcome.seconds:.1f} s",
            file=sys.stderr,
            flush=True,
        )
        outcomes.append(outcome)
    skipped = [n for n in names if n not in selected]
    tables = [t for o in outcomes for t in o.tables]
    summary = suite_table(outcomes, args.quick)
    if skipped:
        summary.notes.append(f"not run: {', '.join('bench_' + n for n in skipped)}")
    emit([*tables, summary], args.json)
    return 0 if all(o.status == "ok" for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
