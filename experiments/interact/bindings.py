"""What the mouse and the keys do: the app's input, turned into calls of the session.

The session (:class:`rhddp.interact.InteractionSession`) knows nothing of buttons or key
names; :class:`Bindings` gives them their meaning. The view passes its toolkit's events on
in world coordinates (m); tests call the same methods with synthetic events.

- ``press(x, y)`` puts the target at the world point ``(x, y)`` and starts a drag;
  ``drag(x, y)`` moves it while the button is held; ``release()`` ends the drag. ``None``
  coordinates (the pointer is outside the axes) keep the last target.
- ``key(k)`` runs the action bound to key ``k`` in :data:`KEYS` (pause, reset, faster,
  slower, limits, mode, clear, quit).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rhddp.interact import InteractionSession

#: Speed-up factors (simulated seconds per wall-clock second) the ``faster``/``slower`` keys
#: step through.
SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)

#: Key (as matplotlib names it) -> action.
KEYS: dict[str, str] = {
    " ": "pause", "p": "pause",
    "r": "reset",
    "+": "faster", "=": "faster", "up": "faster",
    "-": "slower", "down": "slower",
    "l": "limits",
    "m": "mode",
    "c": "clear",
    "q": "quit", "escape": "quit",
}


def faster(speed: float) -> float:
    """The next speed-up factor of :data:`SPEEDS` above ``speed`` (the highest at the top)."""
    return next((s for s in SPEEDS if s > speed), SPEEDS[-1])


def slower(speed: float) -> float:
    """The next speed-up factor of :data:`SPEEDS` below ``speed`` (the lowest at the bottom)."""
    return next((s for s in reversed(SPEEDS) if s < speed), SPEEDS[0])


class Bindings:
    """The mouse and keys of one session; see the module docstring.

    dragging: the button is down (the target follows the pointer); quit_requested: the quit
    key was pressed (the view closes the window).
    """

    def __init__(self, session: InteractionSession) -> None:
        self.session = session
        self.dragging = False
        self.quit_requested = False

    # ------------------------------------------------------------------ mouse
    def press(self, x: float | None, y: float | None) -> None:
        """Button down at the world point ``(x, y)``: the target jumps there; a drag starts."""
        self.dragging = True
        self._move(x, y)

    def drag(self, x: float | None, y: float | None) -> bool:
        """Pointer moved to ``(x, y)``: moves the target while dragging. Returns whether it did."""
        return self.dragging and self._move(x, y)

    def release(self) -> None:
        self.dragging = False

    def _move(self, x: float | None, y: float | None) -> bool:
        if x is None or y is None:
            return False  # outside the axes: keep the last target
        return self.session.set_target(x, y)

    # ------------------------------------------------------------------ keys
    def key(self, k: str | None) -> str | None:
        """Run the action bound to key ``k`` (see :data:`KEYS`); return its name, or None."""
        action = KEYS.get(k or "")
        s = self.session
        if action == "pause":
            s.toggle_pause()
        elif action == "reset":
            s.reset()
        elif action == "faster":
            s.set_speed(faster(s.speed))
        elif action == "slower":
            s.set_speed(slower(s.speed))
        elif action == "limits":
            s.toggle_limits()
        elif action == "mode":
            s.next_mode()
        elif action == "clear":
            s.clear_trail()
        elif action == "quit":
            self.quit_requested = True
        return action
