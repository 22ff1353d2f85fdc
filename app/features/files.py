"""Files: what the map learns from and what leaves the inspector (the *Files* folder).

Loading the log to learn from (a bundled environment or any log :func:`hecmap.io.load_log`
reads, optionally with a saved map to start from), also from the page: a bundled environment
from the *Environment* list, or an upload that trains a new map; uploads, either added to the
map, localized as one scan or tracked through the map (handed to *Tracking*); downloads of the
map file and of the path polygons as GeoJSON.

An upload is parsed off the server process (:class:`app.upload.UploadParser`) and only then
applied on the worker, so a bad file never touches the map, and a large one never stalls the
page. Its size is checked as soon as the browser announces it, before any part is buffered.
A loaded log's explored space, and a wide-beam log's returns carved on their arcs (what its map
learns, as ``hecmap train``), are computed after its first epoch is drawn, in another process
(:mod:`app.background`), when the feature is built with ``background=True`` (the running
inspector); otherwise (the unit tests) at once, on the worker. A map trained to its end gets
the log's explored space again, its fans stopped at the map's grazing surfaces.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np
import viser

from app.background import ExploredJob, explored_of
from app.features.localize import Localize
from app.features.planning import Planning
from app.features.tracking import Tracking
from app.features.training import Training
from app.session import LoadedData, MapChange, Post, Session, client_of, show_text
from app.upload import (
    ACTIONS,
    MAX_UPLOAD_BYTES,
    ParsedUpload,
    ParseOutcome,
    UploadParser,
    safe_display_name,
)
from app.upload_notices import quiet_upload_notices
from hecmap.model import UpdateStats

__all__ = ["Files"]

_LIMIT_MB = MAX_UPLOAD_BYTES // (1024 * 1024)
#: The *Environment* list's first entry: no environment chosen (the list is a command).
NO_ENVIRONMENT = "(choose one)"


class Files:
    """The *Files* folder, loading and uploads. Commands run on the worker, after :meth:`build`;
    :meth:`upload` runs on a viser thread and posts its result."""

    def __init__(
        self,
        session: Session,
        training: Training,
        planning: Planning,
        localize: Localize,
        tracking: Tracking,
        background: bool = False,
    ) -> None:
        self.session = session
        self.training = training
        self.planning = planning
        self.localize = localize
        self.tracking = tracking
        self.parser = UploadParser()  # its process starts with the first upload
        self._post: Post | None = None
        self.emulate = True  # turn a laser log into sonar (as the server was started)
        self._stopped_for: Any = None  # the trained map the explored space's fans stop at
        # The loaded log's explored space, computed in a child process (None: at once).
        self.explored_job = ExploredJob(self._explored_done) if background else None
        session.map_changed.connect(self._on_map)
        if self.explored_job is not None:
            session.add_ticker(self.explored_job.tick)

    # -- the panel -----------------------------------------------------------------------------
    def build(self, gui: Any, post: Post) -> None:
        self._post = post
        from hecmap.data import bundled

        with gui.add_folder("Files"):
            names = tuple(sorted(bundled()))
            self.environment = gui.add_dropdown(
                "Environment", (NO_ENVIRONMENT, *names), hint="a bundled log: a new map from it"
            )
            self.upload_action = gui.add_dropdown("Upload does", ACTIONS)
            self.upload_button = gui.add_upload_button(
                f"Upload log or scan (≤ {_LIMIT_MB} MB)",
                icon=viser.Icon.UPLOAD,
                hint="CARMEN/ROS/native logs or point files; parsed by hecmap.io",
            )
            self.save_map = gui.add_button("Download map", icon=viser.Icon.DOWNLOAD)
            self.save_geojson = gui.add_button(
                "Download polygons (GeoJSON)", icon=viser.Icon.DOWNLOAD
            )

        @self.environment.on_update
        def _(event: viser.GuiEvent) -> None:
            name, cid = str(self.environment.value), client_of(event)
            if name in names:
                post(lambda: self.open_log(name, cid), "open environment", cid)

        @self.upload_button.on_upload
        def _(event: viser.GuiEvent) -> None:
            f = self.upload_button.value
            self.upload(f.name, f.content, str(self.upload_action.value), client_of(event))

        @self.save_map.on_click
        def _(event: viser.GuiEvent) -> None:
            cid = client_of(event)
            post(lambda: self.download_map(cid), "download map", cid)

        @self.save_geojson.on_click
        def _(event: viser.GuiEvent) -> None:
            cid = client_of(event)
            post(lambda: self.download_polygons(cid), "download polygons", cid)

        self._guard_uploads(gui)
        quiet_upload_notices(gui)

    def _guard_uploads(self, gui: Any) -> None:
        """Refuse an oversized upload as soon as its size is announced, before it is buffered.

        viser keeps every part of an upload in memory until the last one arrives; it announces
        the size first (``FileTransferStartUpload``). A handler registered after viser's own drops
        the transfer's buffer right away when the size is over the limit, so the parts that follow
        are discarded on arrival. This uses viser internals; if they change, the size is still
        checked after the upload completes (:meth:`upload`). An upload within the limit starts
        the parser process if it is not running yet.
        """
        try:
            from viser import _messages

            ws = gui._websock_interface
            uploads = gui._current_file_upload_states
        except AttributeError:
            return

        def guard(client_id: int, message: Any) -> None:
            if message.size_bytes <= MAX_UPLOAD_BYTES:
                self.parser.warm()  # start the parser process while the parts arrive
                return
            uploads.pop(message.transfer_uuid, None)
            self.session.canvas.notify(
                "Upload refused",
                f"{message.size_bytes / 1e6:.1f} MB is over the {_LIMIT_MB} MB limit; "
                "the map is unchanged.",
                client_id,
                True,
            )

        ws.register_handler(_messages.FileTransferStartUpload, guard)

    # -- loading -------------------------------------------------------------------------------
    def load(self, source: str = "room", map_path: str | None = None, emulate: bool = True) -> None:
        """Load a log (bundled name or path) and, optionally, a saved map to start from;
        without one, a fresh model waits for Step or Play. A laser log is turned into sonar
        readings unless ``emulate`` is False."""
        from hecmap.data import bundled
        from hecmap.io import load_log

        self.emulate = emulate
        model = None
        if map_path is not None:
            from hecmap.io.mapfile import load_map

            model = load_map(map_path)
        explored = None if model is None else model.explored_  # a version-2 file's own
        carve = None
        if model is not None:
            from hecmap.arcs import fitted_on_carved

            carve = fitted_on_carved(model)  # the log's returns as the map learned them
        self._show_log(source, load_log(source), source in bundled(), explored, carve=carve)
        if model is not None:
            self.training.start_from(model)
        else:
            self.training.reset()

    def open_log(
        self, source: str, client_id: int | None = None, log: Any = None, emulated: bool = False
    ) -> None:
        """A new map from a log: a bundled environment's name, or an uploaded ``log`` (parsed;
        ``emulated``: sonar the parser emulated from a laser log).
        The data are replaced, training starts over and every tab is re-framed on the new log;
        a log that cannot be read raises and changes nothing."""
        from hecmap.data import bundled
        from hecmap.io import load_log

        if log is None:
            self._show_log(source, load_log(source), source in bundled())
        else:
            self._show_log(source, log, False, emulated=emulated)
        self.training.reset()
        if self.environment.value != NO_ENVIRONMENT:
            self.environment.value = NO_ENVIRONMENT  # so that choosing it again reloads it
        self.session.canvas.notify(
            "New map", f"{safe_display_name(source)}: press Play or Step to train", client_id, False
        )

    def _show_log(
        self,
        source: str,
        log: Any,
        plan: bool,
        explored: Any = None,
        emulated: bool = False,
        carve: bool | None = None,
    ) -> None:
        """Check ``log`` and make it the session's data (framed, drawn), with the bundled
        environment's floor plan when ``plan`` and the explored space ``explored`` (default: the
        space the log's beams swept); a laser log is turned into sonar (``emulated``: it was,
        by the parser); raises before any change when it has nothing to learn from.

        The map learns the returns carved on their arcs when ``carve`` (default: a wide-beam
        log, :func:`hecmap.arcs.carves`, as ``hecmap train``); in the running
        inspector the carving comes from the child process (until then the axis returns).
        """
        from hecmap.arcs import carves
        from hecmap.sonar import emulate_sonar

        job = self.explored_job
        if log.kind == "laser" and self.emulate:
            log, emulated = emulate_sonar(log), True
        carve = carves(log, carve)
        floor = None
        if plan:
            from hecmap.io.floorplan import load_plan

            floor = load_plan(source)
        points = log.points()
        if points.shape[0] == 0:
            raise ValueError(f"{source}: no valid readings to learn from")
        first = np.unique(log.scan, return_index=True)[1]
        lo, hi = points.min(axis=0), points.max(axis=0)
        if floor is not None:
            fb = np.asarray(floor.bounds, dtype=np.float64)
            lo, hi = np.minimum(lo, fb[:2]), np.maximum(hi, fb[2:])
        later = explored is None and job is not None
        returns = "carving" if carve else "axis"
        if job is None and (explored is None or carve):
            space = explored_of(log, carve)  # at once, on the worker (the unit tests)
            explored = space.explored if explored is None else explored
            if space.carved is not None:
                points, returns = space.carved, "carved"
            elif carve:
                returns = "axis"  # nothing to carve against: the returns stay on their axes
        data = LoadedData(
            source=source,
            log=log,
            emulated=emulated,
            points=points,
            scan_poses=log.pose[first],
            floor=floor,
            bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
            explored=explored,
            explored_pending=later,
            returns=returns,
        )
        self._stopped_for = None
        self.session.canvas.frame(data.bounds)
        self.session.set_data(data)
        if job is not None and (later or returns == "carving"):
            job.expect(log, carve=returns == "carving")
        elif job is not None:
            job.forget()

    # -- the explored space and the carved returns, computed after the first epoch -------------
    def _on_map(self, change: MapChange) -> None:
        """The first drawn epoch starts the waiting job; a map trained to its end gets its
        explored space again, the fans stopped at its grazing surfaces (as ``hecmap train``)."""
        if change.kind == "epoch" and self.explored_job is not None:
            self.explored_job.start()
        if change.kind == "settled":
            self._stop_fans()

    def _stop_fans(self) -> None:
        """Once training has finished on the log's final returns, compute the log's explored
        space with its fans stopped at the trained map's grazing surfaces
        (:func:`hecmap.explored.attach`'s rule), once per trained map."""
        s, t = self.session, self.training
        d = s.data
        if not (t.state.finished and s.fitted and t.state.trained_on is d.points):
            return  # not trained (or a loaded map file: its own explored space came with it)
        if d.log is None or d.returns == "carving" or self._stopped_for is s.model:
            return
        self._stopped_for = s.model
        surfaces = s.model.nodes_
        job = self.explored_job
        if job is None:
            self._explored_arrived(d.log, explored_of(d.log, surfaces=surfaces), "")
            return
        s.data = dataclasses.replace(d, explored_pending=True)  # the uncut one stays meanwhile
        show_text(s.source_text, s.data.describe())
        job.expect(d.log, 0.0, surfaces=surfaces)
        job.start()

    def _explored_done(self, log: Any, space: Any, message: str) -> None:
        """The child process is done (on a thread of its pool): apply it on the worker."""
        assert self._post is not None, "build() comes before any load"
        self._post(lambda: self._explored_arrived(log, space, message), "explored space")

    def _explored_arrived(self, log: Any, space: Any, message: str) -> None:
        """Show the explored space of ``log`` if it is still the loaded one, with whatever the
        uploads added to it meanwhile; planning replans inside it. Carved returns replace the
        axis ones the map was learning from, and training starts again on them."""
        from hecmap.explored import grow

        s = self.session
        if s.data.log is not log:
            return  # another log was loaded meanwhile
        if message:
            s.canvas.notify(
                "No explored space",
                f"{message}: planning treats unknown space as free",
                None,
                True,
            )
        region = None if space is None else space.explored
        if s.data.returns == "carving" and not (space is not None and space.stopped):
            self._carved_arrived(None if space is None else space.carved)
        if s.data.explored_pending or (space is not None and space.stopped):
            s.set_explored(grow(region, s.data.added_explored), message)

    def _carved_arrived(self, carved: Any) -> None:
        """The log's returns carved on their arcs (None: carving failed, the axis ones stay):
        the map learns them instead, training starting again: at once if it was playing or had
        finished, else paused at epoch 0 (a map stepped by hand is not played on its own)."""
        s, t = self.session, self.training
        d = s.data
        if carved is None:
            s.data = dataclasses.replace(d, returns="axis")
            show_text(s.source_text, s.data.describe())
            return
        was = t.state.trained_on is d.points
        new = np.concatenate((carved, d.points[d.points.shape[0] - d.uploaded_points :]))
        s.set_data(dataclasses.replace(d, points=new, returns="carved"))
        if was:  # the map was learning the axis returns: it learns the carved ones instead
            playing, stepped = t.state.playing or t.state.finished, t.state.epoch > 0
            t.reset()
            if playing:  # a map was being trained or shown: it is trained again at once
                t.set_playing(True)
            if playing or stepped:
                again = "trained again on them" if playing else "starts again on them: Step or Play"
                s.canvas.notify(
                    "Returns carved",
                    f"{safe_display_name(d.source)}: the returns are placed on their arcs; "
                    f"the map {again}",
                    None,
                    False,
                )

    # -- uploads -------------------------------------------------------------------------------
    def upload(self, name: str, content: bytes, action: str, client_id: int | None) -> None:
        """Parse an upload in the parser process, then apply it on the worker.

        Runs on a viser callback thread and returns at once: the bytes are written to a private
        file and parsed by :class:`app.upload.UploadParser`, so the page keeps updating for every
        client meanwhile. A refused or rejected file leaves the map and the scene untouched.
        """
        notify = self.session.canvas.notify
        if len(content) > MAX_UPLOAD_BYTES:
            notify(
                "Upload refused",
                f"{safe_display_name(name)}: {len(content) / 1e6:.1f} MB is over the "
                f"{_LIMIT_MB} MB limit; the map is unchanged.",
                client_id,
                True,
            )
            return

        def done(outcome: ParseOutcome) -> None:
            parsed = outcome.parsed
            if parsed is None:
                if outcome.bug:  # a parser bug, not the file's fault: keep its traceback
                    print(outcome.bug, file=sys.stderr)
                notify(
                    "Upload rejected", f"{outcome.message} (the map is unchanged)", client_id, True
                )
                return
            assert self._post is not None, "build() wires the upload button"
            self._post(lambda: self.apply(parsed, client_id), "upload", client_id)

        # an added log's explored space stops at the map's grazing surfaces, as the log's own
        s = self.session
        surfaces = s.model.nodes_ if action == "add to map" and s.fitted else None
        try:
            self.parser.submit(name, content, action, done, self.emulate, surfaces)
        except ValueError as exc:  # empty, unknown action, cannot be stored
            notify("Upload rejected", f"{exc} (the map is unchanged)", client_id, True)

    def apply(self, parsed: ParsedUpload, client_id: int | None = None) -> None:
        """Use a parsed upload: add its points to the map, localize it as a scan, or track it."""
        s = self.session
        if parsed.action == "train a new map from this log":
            self.open_log(parsed.name, client_id, parsed.log, parsed.emulated)
            return
        if parsed.action == "track this log through the map":
            if not s.fitted:
                raise ValueError("no map yet: train one before tracking a log through it")
            from hecmap.sonar import emulate_sonar

            log = parsed.log
            if log.kind == "laser" and self.emulate:  # as the map's own log was
                log = emulate_sonar(log)
            self.tracking.track_log(parsed.name, log)  # raises, nothing changed, if untrackable
            s.canvas.notify(
                "Tracking", f"{parsed.name}: {self.tracking.state.n_windows} windows", client_id,
                False,
            )  # fmt: skip
            return
        if parsed.action == "localize this scan":
            if s.nodes is None:
                raise ValueError("no map yet: train one before localizing a scan")
            truth = np.asarray(parsed.scan.pose, dtype=np.float64)
            self.localize.localize_scan(parsed.scan, truth, client_id, parsed.log)
            s.canvas.notify("Scan localized", f"{parsed.name}", client_id, False)
            return
        from hecmap.arcs import fitted_on_carved
        from hecmap.explored import grow

        new = np.asarray(parsed.points, dtype=np.float64)  # carved, for a wide-beam log
        if parsed.axis_points is not None and not fitted_on_carved(s.model):
            new = np.asarray(parsed.axis_points, dtype=np.float64)  # as the map's returns
        before, after = self.training.add_points(new)  # raises, map untouched, if refused
        d = s.data
        s.set_data(
            dataclasses.replace(
                d,
                points=np.concatenate((d.points, new), axis=0),
                uploads=d.uploads + 1,
                uploaded_points=d.uploaded_points + new.shape[0],
                explored=grow(d.explored, parsed.explored),
                added_explored=grow(d.added_explored, parsed.explored),
            )
        )
        s.canvas.notify(
            "Map updated",
            f"{parsed.name}: {new.shape[0]} points added; {before} -> {after} nodes"
            + _growth(getattr(s.model, "last_update_", None)),
            client_id,
            False,
        )

    # -- downloads -----------------------------------------------------------------------------
    def download_map(self, client_id: int | None = None) -> bytes:
        """The current map as a map file (:func:`hecmap.io.mapfile.encode_map`), sent to the
        client that asked."""
        from hecmap.io.mapfile import MAP_SUFFIX, encode_map

        s, t = self.session, self.training.state
        if not s.fitted:
            raise ValueError("no map yet: press Step or Play to train one first")
        if s.data.explored_pending:
            raise ValueError(
                "the log's explored space is still being computed (see the source line): "
                "download the map again in a few seconds"
            )
        name = safe_display_name(s.data.source)
        s.model.explored_ = s.data.explored  # the log's (and uploads') explored space
        from hecmap.arcs import fitted_on_carved

        returns = "carved" if fitted_on_carved(s.model) else "axis"  # as hecmap train notes it
        extra = {"epoch": t.epoch, "finished": t.finished, "returns": returns}
        content = encode_map(s.model, source=name, extra=extra)
        s.canvas.download(client_id, f"{Path(name).stem}{MAP_SUFFIX}", content)
        return content

    def download_polygons(self, client_id: int | None = None) -> bytes:
        """The current path polygons as GeoJSON, sent to the client that asked."""
        filename, content = self.planning.polygons_file()
        self.session.canvas.download(client_id, filename, content)
        return content

    def close(self) -> None:
        """Stop the parser process and the explored space's."""
        self.parser.close()
        if self.explored_job is not None:
            self.explored_job.close()


def _growth(stats: UpdateStats | None) -> str:
    """What the update did with the points, for the notice: " (12 near the map, 2947 far ones
    seeded new nodes, 3 sparse far ones not learned)"."""
    if stats is None:
        return ""
    parts = [f"{stats.near} near the map"] if stats.near else []
    if stats.seeded:
        parts.append(f"{stats.seeded} far ones seeded new nodes")
    if stats.ignored:
        parts.append(f"{stats.ignored} sparse far ones not learned")
    return f" ({', '.join(parts)})" if parts else ""
