"""Where the bundled environments live, and names that stand for their files.

The repository keeps them in the top-level ``static_data/`` folder, one folder per environment
(``room``, ``floor``) holding ``sonar.log`` (a native log) and ``plan.geojson`` (its floor plan).
A wheel ships the same folder inside the package as ``hecmap/_static_data`` (``pyproject.toml``
maps it there), so a bundled name works in a checkout, an editable install and a wheel install.
"""

from __future__ import annotations

import os
from pathlib import Path

from hecmap.errors import LogFormatError

__all__ = ["bundled", "bundled_plan", "bundled_plans", "resolve_log", "static_data_dir"]

_PACKAGE = Path(__file__).resolve().parent
#: Where a wheel installs ``static_data/`` (``[tool.setuptools.package-dir]``).
_INSTALLED = _PACKAGE / "_static_data"
#: Where a checkout (or an editable install) has it.
_CHECKOUT = _PACKAGE.parent / "static_data"


def static_data_dir() -> Path:
    """Folder of the bundled environments: ``$HECMAP_STATIC_DATA``, else the copy installed with
    the wheel, else ``<repo>/static_data``."""
    env = os.environ.get("HECMAP_STATIC_DATA")
    if env:
        return Path(env)
    return _INSTALLED if _INSTALLED.is_dir() else _CHECKOUT


def _environments(filename: str) -> dict[str, Path]:
    """Environment name -> its ``filename``, for the environments that have one, sorted."""
    root = static_data_dir()
    if not root.is_dir():
        return {}
    return {
        d.name: d / filename
        for d in sorted(root.iterdir())
        if d.is_dir() and (d / filename).is_file()
    }


def bundled() -> dict[str, Path]:
    """Bundled environment name -> path of its native sonar log (``<name>/sonar.log``), sorted."""
    return _environments("sonar.log")


def bundled_plans() -> dict[str, Path]:
    """Bundled environment name -> path of its floor plan (``<name>/plan.geojson``), sorted."""
    return _environments("plan.geojson")


def bundled_plan(name: str) -> Path | None:
    """Floor plan GeoJSON of bundled environment ``name``; None if it is not bundled or has none."""
    if not name or "/" in name or "\\" in name or name.startswith("."):
        return None
    path = static_data_dir() / name / "plan.geojson"
    return path if path.is_file() else None


def resolve_log(name_or_path: str | os.PathLike[str]) -> Path:
    """The file behind a log argument: an existing file (or ROS 2 bag folder), else a bundled
    environment's log.

    Raises
    ------
    LogFormatError
        If it is neither (the message lists the bundled names).
    """
    path = Path(name_or_path)
    try:
        if path.is_file() or (path / "metadata.yaml").is_file():
            return path  # a file, or a ROS 2 bag folder
        if path.exists() and not path.is_dir():
            return path  # a FIFO or a device too: the reader refuses it, saying what it is
    except OSError:  # a name too long, a symlink loop: the reader reports the OS error
        return path
    envs = bundled()
    key = str(name_or_path)
    if key in envs:
        return envs[key]
    if path.is_dir():
        raise LogFormatError(
            path, "is a folder, not a log file (a ROS 2 bag folder holds a metadata.yaml)"
        )
    names = ", ".join(envs) or "none installed"
    raise LogFormatError(key, f"no such file or bundled log (bundled: {names})")
