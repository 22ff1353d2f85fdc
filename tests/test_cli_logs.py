"""Tests of the log commands of the CLI: ``hecmap points`` and ``hecmap convert``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from fakes import assert_same, random_log, scan_log, write

from hecmap import cli
from hecmap.io import load_log, save_log


def test_cli_points_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = random_log(80, seed=1)
    path = save_log(log, tmp_path / "c.log")
    assert cli.main(["points", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    pts = log.points()
    assert out["points"] == len(pts) and out["readings"] == 80 and out["scans"] == log.n_scans
    np.testing.assert_allclose(out["bbox"], [*pts.min(axis=0), *pts.max(axis=0)])
    per = {p["transducer"]: p for p in out["per_transducer"]}
    assert sum(p["readings"] for p in per.values()) == 80
    assert sum(p["points"] for p in per.values()) == len(pts)
    assert cli.main(["points", str(path)]) == 0
    text = capsys.readouterr().out
    assert f"points    {len(pts):,}" in text and "bbox" in text


def test_cli_convert_to_sonar(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bearings = np.radians(np.arange(360) - 180.0)
    laser = scan_log(np.full(360, 3.0), bearings, beam_deg=0.0, max_range=40.0)
    src = save_log(laser, tmp_path / "laser.log")
    out = tmp_path / "sonar.log"
    args = ["convert", str(src), "--to-sonar", "--transducers", "8", "--beam-width", "30"]
    assert cli.main([*args, "--max-range", "5", "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    sonar = load_log(out)
    assert (sonar.kind, len(sonar), sonar.max_range) == ("sonar", 8, 5.0)
    np.testing.assert_allclose(sonar.range, 3.0)
    assert sonar.beam_width == pytest.approx(math.radians(30))
    plain = tmp_path / "copy.log"
    assert cli.main(["convert", str(src), "--out", str(plain)]) == 0
    assert_same(load_log(plain), laser)


@pytest.mark.parametrize(
    "argv",
    [
        ["points", "no-such-log"],
        ["convert", "no-such-log", "--out", "x.log"],
        ["convert", "LOG", "--to-sonar", "--transducers", "0", "--out", "x.log"],
        ["convert", "LOG", "--to-sonar", "--beam-width", "nan", "--out", "x.log"],
        ["convert", "LOG", "--to-sonar", "--max-range", "-2", "--out", "x.log"],
        ["points", "BAD"],
    ],
)
def test_cli_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    good = save_log(random_log(8), tmp_path / "good.log")
    bad = write(tmp_path / "bad.log", "FLASER 2 1\n")
    argv = [str(good) if a == "LOG" else str(bad) if a == "BAD" else a for a in argv]
    argv = [str(tmp_path / a) if a == "x.log" else a for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("hecmap: error: ") and err.count("\n") == 1
    assert "Traceback" not in err
    assert not (tmp_path / "x.log").exists()


@pytest.mark.parametrize("command", ["points", "convert"])
def test_cli_help_has_example(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main([command, "--help"])
    assert info.value.code == 0
    assert f"hecmap {command} " in capsys.readouterr().out


def test_cli_points_on_a_bundled_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["points", "room", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["points"] == len(load_log("room").points())
