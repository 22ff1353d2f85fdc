"""The running inspector: a viser server, the one worker thread, and the features on them.

Everything the page shows is shared by all connected tabs (server-level scene and GUI), and
every change goes through the one worker, so two tabs see the same map and never race.
"""

from __future__ import annotations

import sys
import traceback
from concurrent.futures import Future
from typing import Any

import viser

from app import draw
from app.canvas import ViserCanvas
from app.features import Features
from app.worker import Command, Worker
from hecmap.errors import USER_ERRORS

__all__ = ["Inspector"]


class Inspector:
    """A running inspector: viser server + worker + features.

    Parameters
    ----------
    source : str
        A bundled environment name (``"room"``, ``"floor"``) or a log path.
    map_path : str, optional
        A saved map to start from instead of training from scratch.
    host, port : str, int
        Where to listen; loopback by default (anyone who can reach the port controls the app).
    emulate : bool
        Turn a laser log into sonar readings (a 16-transducer ring), as the map expects.

    Notes
    -----
    Uploads are parsed in a spawned child process (:class:`app.upload.UploadParser`). As with
    any ``multiprocessing`` spawn, a script that starts an inspector must do so under
    ``if __name__ == "__main__":``: the child imports the script's main module (``python -m
    app``, ``hecmap-inspector`` and pytest are fine); without the guard the child runs the
    script's code again.
    """

    def __init__(
        self,
        source: str = "room",
        map_path: str | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        emulate: bool = True,
        verbose: bool = False,
    ) -> None:
        self.server = viser.ViserServer(host=host, port=port, label="hecmap", verbose=verbose)
        self.server.scene.set_up_direction("+z")
        self.canvas = ViserCanvas(self.server)
        self.features = Features(self.canvas, background=True)
        self.worker = Worker(self._on_error, idle=self.features.session.tick)
        self.features.build(self.server.gui, self.post)

        @self.server.scene.on_click()
        def _(event: viser.SceneClickEvent) -> None:
            xy = draw.ray_ground_point(event.ray_origin, event.ray_direction)
            if xy is None:
                return
            cid = event.client_id
            self.post(lambda: self.features.session.click(xy, cid), "click", cid)

        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self.canvas.forget_client)
        self.worker.start()
        try:
            self.worker.call(
                lambda: self.features.files.load(source, map_path, emulate), timeout=300
            )
        except BaseException:
            self.close()  # a bad log or map: stop the server before reporting it
            raise

    @property
    def url(self) -> str:
        host = self.server.get_host()
        shown = "localhost" if host in ("127.0.0.1", "::1", "localhost") else host
        return f"http://{shown}:{self.server.get_port()}"

    def close(self) -> None:
        self.worker.stop()
        self.features.close()
        self.server.stop()

    def post(
        self,
        fn: Any,
        label: str,
        client_id: int | None = None,
        key: str | None = None,
    ) -> Future[Any]:
        """Run ``fn`` on the worker; errors become a notification to ``client_id``."""
        return self.worker.post(fn, label, client_id=client_id, key=key)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        # viser reports a client connected on its first camera message, so the window size is
        # known here; the watcher re-frames once the browser has applied the initial camera.
        self.canvas.watch_camera(client)
        self.canvas.frame_client(client)

    def _on_error(self, exc: BaseException, cmd: Command | None) -> None:
        label = cmd.label if cmd is not None else "background task"
        client_id = cmd.client_id if cmd is not None else None
        if not isinstance(exc, USER_ERRORS):
            traceback.print_exception(exc, file=sys.stderr)
        message = str(exc) or type(exc).__name__
        self.canvas.notify(f"{label.capitalize()} failed", message, client_id, True)
