"""The public face: every advertised name resolves, and the library never imports viser."""

from __future__ import annotations

import subprocess
import sys

import pytest

import hecmap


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
