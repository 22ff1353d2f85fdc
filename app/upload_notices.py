"""Upload progress for the uploading tab only, and the app's word on the file, not viser's.

viser 1.1 acknowledges each part of an upload to *every* tab: the other tabs then show an
"Uploading undefined" notification (they never saw the upload start). And when the last part
arrives, the uploading tab's notification turns into "File uploaded successfully." before the
app has even read the file, let alone rejected it.

:func:`quiet_upload_notices` reroutes viser's part acknowledgements to the tab that uploads,
and just before the last one removes that tab's upload notification (a notification the
browser has already removed is not brought back by the acknowledgement); the app's own
"Map updated" / "Upload rejected" follows. It wraps the ``queue_message`` of the GUI's
websocket interface and reads viser's transfer table, both viser internals: when they are
missing, nothing is changed and the two messages show as before.

It also forwards at most one acknowledgement every :data:`ACK_SECONDS` (and the last one):
each one the browser gets asks it to redraw the 3-D scene for a quarter of a second (viser
does not count it among the panel-only messages), and with software WebGL those frames
starve the page's upload loop. With an acknowledgement for every 512 kB part a 20 MB upload
took 7-12 s on this machine, with none but the last about 1 s (``benchmarks/bench_app.py``,
open-a-log table). A slow upload (a remote tab) still sees its progress move.

(An empty file is the exception: the browser marks it uploaded before anything is sent; the
app's rejection replaces that notification about one round trip later.)
"""

from __future__ import annotations

import time
from typing import Any

__all__ = ["ACK_SECONDS", "quiet_upload_notices", "upload_notification_id"]

#: The uploading tab hears of its progress at most this often (s).
ACK_SECONDS = 2.0


def upload_notification_id(transfer_uuid: str) -> str:
    """The id viser's browser code gives the notification of an upload (UploadButton.tsx)."""
    return f"upload-{transfer_uuid}"


def quiet_upload_notices(gui: Any) -> bool:
    """Send upload acknowledgements to the uploading tab only, without viser's "File uploaded
    successfully."; returns False (and changes nothing) on a viser without these internals."""
    try:
        from viser import _messages

        ws = gui._websock_interface
        transfers = gui._current_file_upload_states
        resolve = gui._resolve_client
        send_all = ws.queue_message
        ack_type = _messages.FileTransferPartAck
        remove_type = _messages.RemoveNotificationMessage
    except AttributeError:
        return False

    told: dict[str, float] = {}  # transfer -> when its tab last heard of its progress

    def queue_message(message: Any) -> None:
        if not isinstance(message, ack_type):
            send_all(message)
            return
        uuid = message.transfer_uuid
        state = transfers.get(uuid)
        client = resolve(state["client_id"]) if state is not None else None
        if client is None:  # the tab is gone (or the transfer was dropped): nobody to tell
            told.pop(uuid, None)
            return
        now = time.monotonic()
        if message.transferred_bytes >= message.total_bytes:
            told.pop(uuid, None)
            client._websock_connection.queue_message(remove_type(uuid=upload_notification_id(uuid)))
        elif now - told.setdefault(uuid, now) < ACK_SECONDS:
            return
        else:
            told[uuid] = now
        client._websock_connection.queue_message(message)

    ws.queue_message = queue_message
    return True
