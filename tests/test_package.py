"""The public face: every advertised name resolves, the library never imports viser, and the
wheel ships what the package needs."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import hecmap

ROOT = Path(__file__).resolve().parent.parent


def test_every_exported_name_resolves() -> None:
    for name in hecmap.__all__:
        assert getattr(hecmap, name) is not None, name


def test_no_export_shadows_a_submodule() -> None:
    import pkgutil

    submodules = {m.name for m in pkgutil.iter_modules(hecmap.__path__)}
    assert not submodules & set(hecmap.__all__)


def test_unknown_attribute_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no_such_thing"):
        hecmap.no_such_thing  # noqa: B018


def test_library_never_imports_viser() -> None:
    code = (
        "import sys, hecmap\n"
        "for n in hecmap.__all__: getattr(hecmap, n)\n"
        "import hecmap.cli, hecmap.render, hecmap.metrics, hecmap.compactness\n"
        "print('viser' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_wheel_ships_the_bundled_environments(tmp_path: Path) -> None:
    """A wheel built from the repository holds static_data/, and hecmap.data finds it there."""
    from hecmap.data import bundled

    envs = bundled()
    assert envs, "the checkout has no bundled environments"
    src = tmp_path / "src"
    junk = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("app", "hecmap", "static_data"):
        shutil.copytree(ROOT / name, src / name, ignore=junk)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    out = tmp_path / "dist"
    build = [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation"]
    subprocess.run([*build, "-q", "-w", str(out)], capture_output=True, text=True, check=True)
    (wheel,) = out.glob("hecmap-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        zf.extractall(tmp_path / "site")
    for env in envs:
        for file in ("sonar.log", "plan.geojson", "RECIPE.md"):
            assert f"hecmap/_static_data/{env}/{file}" in names, (env, file)
    assert "hecmap/io/__init__.py" in names and "app/__main__.py" in names
    # Every module of the source tree is in the wheel (the package list is explicit).
    for name in ("app", "hecmap"):
        for module in (ROOT / name).rglob("*.py"):
            assert module.relative_to(ROOT).as_posix() in names, module

    # Installed from the wheel (here: unpacked onto the path), from another folder.
    code = (
        "import hecmap, hecmap.data as d; from hecmap import load_log, load_plan\n"
        "print(hecmap.__file__); print(d.static_data_dir())\n"
        "print(len(load_log('room')), load_plan('floor').name)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "HECMAP_STATIC_DATA"}
    env["PYTHONPATH"] = str(tmp_path / "site")
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path
    )
    assert run.returncode == 0, run.stderr
    module, data, counts = run.stdout.splitlines()
    site = str(tmp_path / "site")
    assert module.startswith(site) and data == str(Path(site) / "hecmap" / "_static_data")
    from hecmap.io import load_log

    assert counts == f"{len(load_log('room'))} floor"
