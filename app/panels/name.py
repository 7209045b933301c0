"""A student's display name: one text field at the top of the controls, and a notice
while the instructor requires a name and this tab has none.

viser sends a text field's value at every keystroke: the name is taken once the typing
has paused (``typed_numbers.SETTLE``, the lab's one timer), checked by
``app.names.check_name`` and kept in ``Session.display_name``, which the instructor's
class overview reads. A refused name is a notification and the field shows the name
kept before.
"""

from __future__ import annotations

from ..live.limits import RefusedChange
from ..classroom.names import MAX_NAME, check_name
from ..notify import NOT_APPLIED, notify
from ..live.typed_numbers import SETTLE, SETTLE_S

__all__ = ["NameField", "NAME_LABEL", "ASK_NAME"]

NAME_LABEL = "your name"
ASK_NAME = (
    "**Your instructor asks for your name.** Type it in **your name** above (1 to "
    f"{MAX_NAME} characters): the class overview shows it beside your results."
)


class NameField:
    """The name field of one tab (built where the caller's container is).

    ``required``: returns whether the instructor requires a name now (the desk's flag).
    """

    def __init__(self, gui, session, required=lambda: False, settler=SETTLE):
        self.session, self.required, self.settler = session, required, settler
        self.field = gui.add_text(
            NAME_LABEL,
            session.display_name,
            hint=f"Shown to your instructor in the class overview, 1 to {MAX_NAME} characters",
        )
        self.notice = gui.add_markdown(ASK_NAME, visible=self.missing())

        @self.field.on_update
        def _(event) -> None:
            if event.client is None:
                return  # set from Python (the trimmed name, a restore): nothing typed
            text = self.field.value
            self.settler.later(("name", id(self.field)), SETTLE_S, lambda: self.take(text))

    def missing(self) -> bool:
        """The instructor requires a name and this tab has none."""
        return bool(self.required()) and not self.session.display_name

    def take(self, text) -> None:
        """Keep ``text`` as the tab's name if it passes ``check_name``; else say why."""
        try:
            name = check_name(text)
        except RefusedChange as exc:
            notify(self.session.client, NOT_APPLIED, exc)
            name = self.session.display_name
        else:
            self.session.display_name = name
        try:
            if self.field.value != name:
                self.field.value = name  # the name as kept: trimmed, or the one before
        except RuntimeError:  # the tab closed meanwhile
            return
        self.refresh()

    def refresh(self) -> None:
        """Show or hide the notice (the requirement or the name changed)."""
        try:
            if self.notice.visible != self.missing():
                self.notice.visible = self.missing()
        except RuntimeError:  # the tab closed meanwhile
            pass
