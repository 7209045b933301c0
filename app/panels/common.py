"""Small helpers every panel uses: bind a widget to a session setter, report refusals."""

from __future__ import annotations

import traceback
from typing import Any, Callable

from ..session import LIMITS, RefusedChange

__all__ = ["bind", "guarded", "refuse", "slider_range"]


def refuse(client, exc: Exception) -> None:
    """Tell the student why a change was not applied (the message names value and range)."""
    if client is not None:
        client.add_notification("Not applied", str(exc), color="red", auto_close_seconds=8.0)


def bind(client, handle, apply: Callable[[Any], None], current: Callable[[], Any]) -> None:
    """Send a widget's new value to ``apply`` (a session setter); if it is refused, notify
    and put the widget back to ``current()``.

    Programmatic changes (``handle.value = ...`` from Python, ``event.client is None``)
    are ignored: the code that made them has already told the session.
    """

    @handle.on_update
    def _(event) -> None:
        if event.client is None:
            return
        try:
            apply(handle.value)
        except RefusedChange as exc:
            refuse(client, exc)
            handle.value = current()


def guarded(client, action: Callable[[], None]) -> Callable[[Any], None]:
    """A button callback running ``action``; a refusal becomes a notification."""

    def _(_event) -> None:
        try:
            action()
        except RefusedChange as exc:
            refuse(client, exc)
        except Exception as exc:  # a bug in one tab's action must not pass silently
            traceback.print_exc()
            refuse(client, exc)

    return _


def slider_range(name: str) -> tuple[float, float]:
    """(min, max) of the slider for ``LIMITS[name]``: the GUI offers exactly what is allowed."""
    r = LIMITS[name]
    return r.lo, r.hi
