"""A tab's message area: the instructor's broadcasts stay here until the student dismisses them.

A notification disappears after a few seconds, so a message read late would be lost;
the area at the top of the controls keeps the newest :data:`KEEP` messages with the
wall-clock time they came (the classroom's clock, not the simulation's), and one
"dismiss" button that empties it. Hidden while empty.

Threads: ``add`` runs in the instructor's callback thread, ``dismiss`` in the student's;
one lock keeps the list and the widgets in step.
"""

from __future__ import annotations

import threading
import time

from ..safe_markdown import safe_markdown

__all__ = ["Inbox", "KEEP", "DISMISS_LABEL"]

KEEP = 5  # messages shown at most (the oldest go first)
DISMISS_LABEL = "dismiss messages"


class Inbox:
    """The message area of one tab (built where the caller's container is)."""

    def __init__(self, gui, clock=time.localtime):
        self._lock = threading.Lock()
        self._clock = clock
        self.messages: list[tuple[str, str]] = []  # (hh:mm, text), oldest first
        self.area = gui.add_markdown("", visible=False)
        self.dismiss_button = gui.add_button(
            DISMISS_LABEL, visible=False, color="gray", hint="The messages stay here until you dismiss them"
        )
        self.dismiss_button.on_click(lambda _event: self.dismiss())

    def add(self, text: str) -> None:
        """Show ``text`` (one line, checked by the desk) on top of the older ones."""
        with self._lock:
            self.messages = (self.messages + [(time.strftime("%H:%M", self._clock()), text)])[-KEEP:]
            self._show()

    def dismiss(self) -> None:
        with self._lock:
            self.messages = []
            self._show()

    def _show(self) -> None:
        on = bool(self.messages)
        lines = [f"- **{when}** {safe_markdown(text)}" for when, text in reversed(self.messages)]
        try:
            head = "**Message from your instructor**" if len(lines) == 1 else "**Messages from your instructor**"
            self.area.content = head + "\n\n" + "\n".join(lines) if on else ""
            self.area.visible = on
            self.dismiss_button.visible = on
        except RuntimeError:  # the tab closed meanwhile
            pass
