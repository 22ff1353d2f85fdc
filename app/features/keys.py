"""Keys: the shortcuts robotics tools share, and a help dialog listing them and the mouse.

Space plays / pauses training (Gazebo), ``s`` steps, ``r`` resets, ``g`` arms *Pick start &
goal* and ``p`` *Drop robot* (rviz's goal and pose tools), ``t`` tracks the log (or pauses /
resumes the run); ``?`` (or the *Keys & mouse* button) opens the help. The keys are viser
commands (``gui.add_command(hotkey=...)``), so they also show in viser's command palette
(Ctrl+K); viser ignores them while a text box has focus.
Each key posts the same command as its button.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import viser

from app.features.tracking import Tracking
from app.features.training import Training
from app.session import Post, Session, client_of

__all__ = ["KEYS", "MOUSE", "Key", "Keys"]


class Key(NamedTuple):
    """One shortcut: viser's hotkey name, the modifier it needs, how the help shows it, what
    it does (the command palette's label)."""

    hotkey: str
    modifier: str | None
    shown: str
    label: str


KEYS = (
    Key("space", None, "Space", "Play / pause training"),
    Key("S", None, "S", "Step one epoch"),
    Key("R", None, "R", "Reset training (with the parameters)"),
    Key("G", None, "G", "Pick start & goal (then click twice)"),
    Key("P", None, "P", "Drop robot (then click)"),
    Key("T", None, "T", "Track the log / pause / resume the run"),
    Key("?", "shift", "?", "Keys & mouse (this help)"),
)

#: What the mouse does on the scene (viser's orbit camera and the app's clicks).
MOUSE = (
    ("Left drag", "orbit the camera"),
    ("Right drag, or Shift + left drag", "pan"),
    ("Wheel", "zoom"),
    ("Click the floor", "after G: the start, then the goal; after P: where the robot drops"),
    ("Click a node (nothing armed)", "select it: the Node folder shows what it is"),
    ("Drag the robot's arrows / ring", "move or turn it; it localizes when released"),
)


def help_markdown() -> str:
    """The help dialog's text: a table of keys, then one of mouse actions."""
    keys = "\n".join(f"| `{k.shown}` | {k.label} |" for k in KEYS)
    mouse = "\n".join(f"| {what} | {does} |" for what, does in MOUSE)
    return (
        "| Key | Does |\n|---|---|\n"
        f"{keys}\n\n"
        "| Mouse | Does |\n|---|---|\n"
        f"{mouse}\n\n"
        "Ctrl+K lists the commands. Keys do nothing while a text box has focus."
    )


class Keys:
    """The shortcuts (viser commands) and the help dialog; they post the panel's own commands."""

    def __init__(self, session: Session, training: Training, tracking: Tracking) -> None:
        self.session = session
        self.training = training
        self.tracking = tracking
        self.commands: dict[str, Any] = {}

    def build(self, gui: Any, post: Post) -> None:
        self.help_button = gui.add_button("Keys & mouse (?)", icon=viser.Icon.KEYBOARD)
        self.help_button.on_click(lambda event: self.show_help(event, gui))
        t, s = self.training, self.session
        actions: dict[str, Callable[[int | None], None]] = {
            "space": lambda cid: post(self.toggle_play, "play / pause", cid),
            "S": lambda cid: post(t.step_once, "step", cid),
            "R": lambda cid: self._reset(post, cid),
            "G": lambda cid: post(lambda: s.pick("start"), "plan", cid),
            "P": lambda cid: post(lambda: s.pick("robot"), "drop robot", cid),
            "T": lambda cid: post(self.tracking.toggle, "track the log", cid),
        }
        for key in KEYS:
            handle = gui.add_command(
                key.label,
                description=f"key {key.shown}",
                hotkey=key.hotkey,
                modifier=key.modifier,
            )
            self.commands[key.hotkey] = handle
            if key.hotkey in actions:
                act = actions[key.hotkey]
                handle.on_trigger(lambda event, act=act: act(client_of(event)))
            else:
                handle.on_trigger(lambda event: self.show_help(event, gui))

    def _reset(self, post: Post, client_id: int | None) -> None:
        params = self.training.panel_params()
        post(lambda: self.training.reset(params), "reset", client_id)

    # -- commands ------------------------------------------------------------------------------
    def toggle_play(self) -> None:
        """Space: pause when playing, otherwise play (worker thread)."""
        self.training.set_playing(not self.training.state.playing)

    def show_help(self, event: Any, gui: Any) -> Any:
        """The help dialog, in the tab that asked only (the server's ``gui`` if none did)."""
        client = getattr(event, "client", None)
        target = client.gui if client is not None else gui
        with target.add_modal("Keys and mouse") as modal:
            target.add_markdown(help_markdown())
            target.add_button("Close").on_click(lambda _event: modal.close())
        return modal
