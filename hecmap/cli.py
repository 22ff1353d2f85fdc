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
from typing import Any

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


def _print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=None, separators=(",", ": "))
    sys.stdout.write("\n")


def _formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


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


# --- entry point --------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hecmap",
        description="Self-organizing geometric certainty maps from sonar.",
        formatter_class=_formatter,
        epilog="example:\n  hecmap points room --json",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 user error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from hecmap.errors import USER_ERRORS

    try:
        return int(args.run(args) or 0)
    except CLIError as exc:
        print(f"hecmap: error: {exc}", file=sys.stderr)
    except USER_ERRORS as exc:
        print(f"hecmap: error: {exc}", file=sys.stderr)
    except KeyboardInterrupt:
        print("hecmap: interrupted", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
