"""Tests of hecmap.data: where the bundled environments are found, and their names."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from fakes import assert_same, random_log

from hecmap.data import bundled, bundled_plan, resolve_log
from hecmap.errors import LogFormatError
from hecmap.io import load_log, save_log


def test_bundled_environments_resolve(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    env = tmp_path / "data"
    (env / "hall").mkdir(parents=True)
    save_log(random_log(8), env / "hall" / "sonar.log")
    (env / "hall" / "plan.geojson").write_text("{}")
    (env / "empty").mkdir()
    monkeypatch.setenv("HECMAP_STATIC_DATA", str(env))
    assert bundled() == {"hall": env / "hall" / "sonar.log"}
    assert bundled_plan("hall") == env / "hall" / "plan.geojson"
    assert bundled_plan("empty") is None and bundled_plan("../hall") is None
    assert resolve_log("hall") == env / "hall" / "sonar.log"
    assert_same(load_log("hall"), random_log(8))
    with pytest.raises(LogFormatError, match=r"bundled: hall"):
        resolve_log("nope")


def test_repository_bundles_room_and_floor() -> None:
    envs = bundled()
    assert "room" in envs, "static_data/room is part of the repository"
    log = load_log("room")
    assert log.kind == "sonar" and len(log.points()) > 1000
    assert "floor" in envs


def test_env_var_is_read_at_call_time(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("HECMAP_STATIC_DATA", os.fspath(tmp_path / "none"))
    assert bundled() == {}
