"""Pictures: the view as a PNG, and the scene as a ``.viser`` snapshot (the *Pictures* folder).

*Save PNG* asks the tab that pressed it to render its current view (viser's ``get_render``,
lossless RGBA at the window's size) and sends it back as a download. *Save snapshot* sends
the scene (every layer) as a ``.viser`` file with the training in it: the map of each kept epoch
(:meth:`app.features.replay.Replay.timeline`, at most ``SNAPSHOT_EPOCHS`` of them,
``SNAPSHOT_SECONDS`` apart), ending on the scene as it is. viser's static viewer plays it on
its timeline (its client page with ``?playbackPath=`` the file). The render waits on the
browser, so it runs on the button's thread, never on the worker.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from app.features.replay import SNAPSHOT_SECONDS, Replay
from app.session import Post, Session, client_of
from app.upload import safe_display_name

__all__ = ["RENDER_TIMEOUT", "Pictures", "png_bytes"]

#: How long (s) a tab may take to render the PNG before the save fails.
RENDER_TIMEOUT = 20.0


def png_bytes(image: Any) -> bytes:
    """An (H, W, 3|4) uint8 image as PNG file bytes."""
    import imageio.v3 as iio

    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4) or arr.size == 0:
        raise ValueError(f"a render must be an (H, W, 3|4) image, got shape {arr.shape}")
    buf = io.BytesIO()
    iio.imwrite(buf, arr.astype(np.uint8, copy=False), extension=".png")
    return buf.getvalue()


class Pictures:
    """The *Pictures* folder: Save PNG (button thread) and Save snapshot (worker)."""

    def __init__(self, session: Session, replay: Replay) -> None:
        self.session = session
        self.replay = replay

    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("Pictures", expand_by_default=False):
            self.png_button = gui.add_button("Save PNG")
            self.snapshot_button = gui.add_button("Save snapshot (.viser)")

        @self.png_button.on_click
        def _(event: Any) -> None:
            try:
                self.save_png(getattr(event, "client", None), client_of(event))
            except Exception as exc:  # a render that failed or timed out: say so in that tab
                self.session.canvas.notify("Save PNG failed", str(exc), client_of(event), True)

        self.snapshot_button.on_click(
            lambda event: post(
                lambda: self.save_snapshot(client_of(event)), "snapshot", client_of(event)
            )
        )

    def _stem(self) -> str:
        return Path(safe_display_name(self.session.data.source or "hecmap")).stem

    def save_png(self, client: Any, client_id: int | None) -> bytes:
        """Render ``client``'s view and send it to that tab as ``<log>.png``."""
        if client is None:
            raise ValueError("no tab to render from")
        cam = client.camera
        height, width = int(cam.image_height), int(cam.image_width)
        image = client.get_render(height, width, transport_format="png", timeout=RENDER_TIMEOUT)
        content = png_bytes(image)
        self.session.canvas.download(client_id, f"{self._stem()}.png", content)
        return content

    def save_snapshot(self, client_id: int | None) -> bytes:
        """Send the scene, training replayable, as a ``.viser`` file to the tab that asked."""
        content = self.session.canvas.snapshot(self.replay.timeline(), SNAPSHOT_SECONDS)
        self.session.canvas.download(client_id, f"{self._stem()}.viser", content)
        return content
