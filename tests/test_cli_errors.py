"""Every ``hecmap`` sub-command, given bad input, exits 2 with one clear line and no traceback.

The cases are generated from the parser itself (:func:`hecmap.cli.build_parser`), so a command
added later is covered without editing this file:

- each positional input replaced by a missing file, a directory, an empty file, random bytes,
  and a file of the *other* kind (a sonar log where a map is expected and vice versa);
- each numeric option (``type=float``/``int``, or an ``X,Y``-style metavar) given text, NaN,
  infinity, or the wrong count of numbers, with every other argument valid.

The commands run in-process through :func:`hecmap.cli.main`, so an exception that escapes the
CLI's error handling fails the test with its traceback.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hecmap.cli import build_parser, main


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


COMMANDS = _subparsers()

#: dest-name fragments of positional/required arguments that are *outputs* (written, not read).
OUTPUT_WORDS = ("out", "svg", "glb", "geojson", "save", "dest", "output")


def _is_output(action: argparse.Action) -> bool:
    name = action.dest.lower()
    return any(w in name for w in OUTPUT_WORDS)


def _positionals(sp: argparse.ArgumentParser) -> list[argparse.Action]:
    return [
        a
        for a in sp._actions
        if not a.option_strings and not isinstance(a, argparse._HelpAction) and a.nargs != 0
    ]


def _required_options(sp: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in sp._actions if a.option_strings and a.required]


def _numeric_options(sp: argparse.ArgumentParser) -> list[argparse.Action]:
    """Options taking numbers: ``type=float/int`` or a comma metavar such as ``X,Y``."""
    found = []
    for a in sp._actions:
        if not a.option_strings or a.nargs == 0 or isinstance(a, argparse._HelpAction):
            continue
        metavar = a.metavar if isinstance(a.metavar, str) else ""
        if a.type in (float, int) or "," in metavar:
            found.append(a)
    return found


@dataclass(frozen=True)
class Inputs:
    """Valid inputs of each kind, and bad files, built once per session."""

    map: Path
    log: Path
    plan: str
    folder: Path


@pytest.fixture(scope="session")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Inputs:
    from hecmap.data import bundled
    from hecmap.io import load_log
    from hecmap.io.mapfile import save_map
    from hecmap.model import HECKohonen

    folder = tmp_path_factory.mktemp("cli-inputs")
    log = bundled()["room"]
    model = HECKohonen(epochs=10, random_state=0).fit(load_log(log).points())
    map_path = folder / "room.map"
    save_map(model, map_path, source="room")
    return Inputs(map=map_path, log=log, plan="room", folder=folder)


def _kind(action: argparse.Action) -> str:
    """What a positional reads: ``map``, ``plan`` (a floor plan) or ``log`` (any log / scan)."""
    name = action.dest.lower()
    if "map" in name:
        return "map"
    if name in ("plan", "floorplan", "floor_plan", "environment", "env"):
        return "plan"
    return "log"


def _valid(action: argparse.Action, inputs: Inputs, tmp: Path) -> str:
    metavar = action.metavar if isinstance(action.metavar, str) else ""
    if "," in metavar:  # a required coordinate option (plan --start/--goal): free-space points
        from hecmap.io.floorplan import load_plan

        waypoints = load_plan(inputs.plan).path
        x, y = waypoints[-1] if action.dest == "goal" else waypoints[0]
        count = metavar.split("|")[0].split(":")[0].count(",") + 1
        return ",".join(f"{v:.3f}" for v in ([x, y, 0.0, 0.0] * 2)[:count])
    if _is_output(action):
        return str(tmp / f"out-{action.dest}.{_output_suffix(action)}")
    kind = _kind(action)
    if kind == "map":
        return str(inputs.map)
    if kind == "plan":
        return inputs.plan
    if action.choices:
        return str(next(iter(action.choices)))
    return str(inputs.log)


def _output_suffix(action: argparse.Action) -> str:
    name = action.dest.lower()
    for ext in ("svg", "glb", "geojson", "json", "map"):
        if ext in name:
            return ext
    return "out"


def _base_argv(command: str, inputs: Inputs, tmp: Path) -> list[str]:
    """A complete, valid command line for ``command`` (what the cases below perturb)."""
    sp = COMMANDS[command]
    argv = [command]
    for a in _positionals(sp):
        argv.append(_valid(a, inputs, tmp))
    for a in _required_options(sp):
        argv += [a.option_strings[-1], _valid(a, inputs, tmp)]
    for a in _optional_outputs(sp):  # e.g. export needs --glb or --geojson to do anything
        argv += [a.option_strings[-1], _valid(a, inputs, tmp)]
    return argv


def _optional_outputs(sp: argparse.ArgumentParser) -> list[argparse.Action]:
    return [
        a
        for a in sp._actions
        if a.option_strings
        and not a.required
        and a.nargs != 0
        and (a.metavar == "OUT" or (_is_output(a) and a.type is None))
    ]


def _run(argv: list[str]) -> int:
    try:
        return int(main(argv) or 0)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code) if isinstance(exc.code, int) else 1


def _assert_one_error_line(code: int, err: str, *, names: str | None = None) -> str:
    assert code == 2, f"exit status {code}, stderr: {err!r}"
    assert "Traceback" not in err, err
    message = [line for line in err.splitlines() if line.strip()]
    # Usage errors too: the parser prints one line, not argparse's usage block.
    assert len(message) == 1, f"expected one error line, got {message!r}"
    assert "error" in message[0], message[0]
    if names is not None:
        assert names in message[0], f"{names!r} not named in {message[0]!r}"
    return message[0]


def _file_cases() -> Iterator[tuple[str, int, str]]:
    for command, sp in sorted(COMMANDS.items()):
        for i, a in enumerate(_positionals(sp)):
            if _is_output(a) or a.choices:
                continue
            for case in ("missing", "directory", "empty", "random-bytes", "other-kind"):
                yield command, i, case


FILE_CASES = list(_file_cases())


@pytest.mark.parametrize(("command", "index", "case"), FILE_CASES)
def test_bad_input_file_exits_2_with_one_line(
    command: str,
    index: int,
    case: str,
    inputs: Inputs,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = _base_argv(command, inputs, tmp_path)
    action = _positionals(COMMANDS[command])[index]
    kind = _kind(action)
    suffix = {"map": ".hecmap", "plan": ".geojson", "log": ".log"}[kind]
    bad: Path
    if case == "missing":
        bad = tmp_path / f"does-not-exist{suffix}"
    elif case == "directory":
        bad = tmp_path / f"a-folder{suffix}"
        bad.mkdir()
    elif case == "empty":
        bad = tmp_path / f"empty{suffix}"
        bad.write_bytes(b"")
    elif case == "random-bytes":
        bad = tmp_path / f"noise{suffix}"
        bad.write_bytes(np.random.default_rng(7).bytes(4096))
    else:  # a file of another kind: a log for a map, a map for a log or a plan
        bad = tmp_path / f"other-kind{suffix}"
        bad.write_bytes((inputs.log if kind == "map" else inputs.map).read_bytes())
    argv[1 + index] = str(bad)
    code = _run(argv)
    err = capsys.readouterr().err
    _assert_one_error_line(code, err, names=bad.name)


def _number_cases() -> Iterator[tuple[str, str, str]]:
    for command, sp in sorted(COMMANDS.items()):
        for a in _numeric_options(sp):
            flag = a.option_strings[-1]
            metavar = a.metavar if isinstance(a.metavar, str) else ""
            if "," in metavar:
                count = metavar.split("|")[0].split(":")[0].count(",") + 1
                good = ",".join(["1"] * count)
                bad = ["abc", good.replace("1", "nan", 1), "1," * count + "1"]
                if ":" in metavar:
                    bad.append(good)  # one end only where START:GOAL is needed
            elif a.type is int:
                bad = ["abc", "1.5", "-1"]
            else:
                bad = ["abc", "nan", "inf"]
            for value in bad:
                yield command, flag, value


NUMBER_CASES = list(_number_cases())


@pytest.mark.parametrize(("command", "flag", "value"), NUMBER_CASES)
def test_bad_number_exits_2_with_one_line(
    command: str,
    flag: str,
    value: str,
    inputs: Inputs,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = [*_base_argv(command, inputs, tmp_path), flag, value]
    code = _run(argv)
    err = capsys.readouterr().err
    _assert_one_error_line(code, err)


def test_every_command_is_covered() -> None:
    """Each registered command has at least one bad-input case (file or number)."""
    covered = {c for c, _, _ in FILE_CASES} | {c for c, _, _ in NUMBER_CASES}
    assert COMMANDS, "no sub-commands registered"
    assert covered == set(COMMANDS), f"not covered: {set(COMMANDS) - covered}"
