"""Small helpers every panel uses: bind a widget to an inputs setter, report refusals."""

from __future__ import annotations

from typing import Any, Callable

from uotcs_core.signals import LIMITS

from ..live import typed_numbers
from .. import viser_compat
from ..live.limits import RefusedChange
from ..logs import session_log
from ..notify import NOT_APPLIED, notify

__all__ = ["bind", "guarded", "slider_range"]


def bind(client, handle, apply: Callable[[Any], None], current: Callable[[], Any]) -> None:
    """Send a widget's new value to ``apply`` (an inputs setter); if it is refused,
    notify and put the widget back to ``current()``.

    The value applied is the one the student sent (``viser_compat.sent_value``), not
    ``handle.value`` when the callback runs: code may have put the widget back in
    between (the lesson follower does, after a second), and that must not turn the
    student's change into a revert. Programmatic changes (``handle.value = ...`` from
    Python, ``event.client is None``) are ignored: the code that made them has already
    told the session.
    """

    @handle.on_update
    def _(event) -> None:
        if event.client is None:
            return
        try:
            apply(viser_compat.sent_value(event, handle))
        except RefusedChange as exc:
            # A slider's box sends every prefix ("0" on the way to "0.3"): a refusal of a
            # typed widget waits for the typing to pause (app.typed_numbers).
            typed_numbers.refuse(client, handle, exc, current)
        else:
            typed_numbers.settled(handle)


def guarded(client, action: Callable[[], None]) -> Callable[[Any], None]:
    """A button callback running ``action``; a refusal becomes a notification."""

    def _(_event) -> None:
        try:
            action()
        except RefusedChange as exc:
            notify(client, NOT_APPLIED, exc)
        except Exception as exc:  # a bug in one tab's action must not pass silently
            session_log(client).exception("a button's action failed")
            notify(client, NOT_APPLIED, exc)

    return _


def slider_range(name: str) -> tuple[float, float]:
    """(min, max) of the slider for ``LIMITS[name]``: the GUI offers exactly what is allowed."""
    r = LIMITS[name]
    return r.lo, r.hi
