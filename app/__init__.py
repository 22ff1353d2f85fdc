"""The hecmap inspector: a viser web page to watch a map learn from sonar, then use it.

Run ``hecmap-inspector`` (or ``python -m app``) and open the printed URL. The package is thin:
:mod:`app.draw` (pure drawing functions), :mod:`app.state` and :mod:`app.session` (what the app
knows and does, one command at a time), :mod:`app.worker` (the one thread that runs them),
:mod:`app.gui` (the panel) and :mod:`app.server` (the viser wiring). All maths is in ``hecmap``.
"""

from __future__ import annotations

__all__ = ["Inspector"]


def __getattr__(name: str):  # lazy: importing app.draw must not start viser
    if name == "Inspector":
        from app.server import Inspector

        return Inspector
    raise AttributeError(name)
