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

(An empty file is the exception: the browser marks it uploaded before anything is sent; the
app's rejection replaces that notification about one round trip later.)
"""

from __future__ import annotations

from typing import Any

__all__ = ["quiet_upload_notices", "upload_notification_id"]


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

    def queue_message(message: Any) -> None:
        if not isinstance(message, ack_type):
            send_all(message)
            return
        state = transfers.get(message.transfer_uuid)
        client = resolve(state["client_id"]) if state is not None else None
        if client is None:  # the tab is gone (or the transfer was dropped): nobody to tell
            return
        if message.transferred_bytes >= message.total_bytes:
            client._websock_connection.queue_message(
                remove_type(uuid=upload_notification_id(message.transfer_uuid))
            )
        client._websock_connection.queue_message(message)

    ws.queue_message = queue_message
    return True
