"""The hecmap inspector: a viser web page to watch a map learn from sonar, then use it.

Run ``hecmap-inspector`` (or ``python -m app``) and open the printed URL. The package is thin,
and all maths is in ``hecmap``:

- :mod:`app.features`: one module per panel folder (training, planning, localize, view, files),
  each with its state, its controls and its commands; a new control goes there;
- :mod:`app.session`: what the features share (the log, the map, the confidence, the armed
  click) and the signals they talk through;
- :mod:`app.draw` (pure drawing functions) and :mod:`app.style` (every colour, width, height);
- :mod:`app.canvas` (the viser scene), :mod:`app.worker` (the one thread that runs every
  command), :mod:`app.upload` (uploads parsed in their own process) and :mod:`app.server`
  (the :class:`Inspector` that ties a viser server, the worker and the features together).
"""

from __future__ import annotations

__all__ = ["Inspector"]


def __getattr__(name: str):  # lazy: importing app.draw must not start viser
    if name == "Inspector":
        from app.server import Inspector

        return Inspector
    raise AttributeError(name)
