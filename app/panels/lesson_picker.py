"""The lesson picker of one tab: a group, a lesson of it by title, and a preview.

Two dropdowns, since viser's dropdown has no option groups: "lesson group" (the
instructor's own lessons, "Paper figures", "Teaching" …, "Free lab") and "lesson", the
titles of that group (``app.lesson_catalog``). Under them the picked lesson's title,
file name and summary, before it is loaded (hidden while it is the running one: the
lesson's own card shows it). The page only ever names an entry of the
catalogue; the file read is the catalogue's, never a name or path the page sent.
"""

from __future__ import annotations

import threading
from pathlib import Path

from uotcs_core.experiments.lessons import LESSON_DIR

from ..classroom.lesson_catalog import Entry, catalog, groups, same_folder
from ..safe_markdown import safe_markdown

__all__ = ["LessonPicker", "FREE_LAB", "FREE_GROUP", "STARTED_GROUP"]

FREE_LAB = "(no lesson: free lab)"
FREE_GROUP = "Free lab"
STARTED_GROUP = "This lab's lesson"  # a lesson the lab was started with from a path outside the folders


class LessonPicker:
    """Group and lesson dropdowns with a preview (see the module docstring).

    ``directory``: the lab's ``--lessons`` folder (the shipped folder, or None: no own
    lessons); ``lesson``: the session's lesson now, selected (and offered even if it
    came from a path of its own).
    """

    def __init__(self, gui, directory=None, lesson=None):
        self._lock = threading.RLock()
        self.own_dir = None if directory is None or same_folder(directory, LESSON_DIR) else Path(directory)
        self.entries: list[Entry] = []
        self._extra: list[Entry] = []
        self._running = None if lesson is None else lesson.name  # its card is shown below: no preview of it
        self._load_catalog(lesson)
        group, label = self._place(lesson)
        self.group = gui.add_dropdown(
            "lesson group",
            self._groups(),
            initial_value=group,
            hint="The paper's figures, teaching lessons, or your instructor's own",
        )
        self.lesson = gui.add_dropdown(
            "lesson", self._labels(group), initial_value=label, hint="Read the preview below, then press load lesson"
        )
        self.preview = gui.add_markdown(self._preview(group, label), visible=self._previewed(group, label))
        self.group.on_update(self._group_changed)
        self.lesson.on_update(self._lesson_changed)

    # ------------------------------------------------------------------ the catalogue
    def _load_catalog(self, lesson=None) -> None:
        self.entries = catalog(self.own_dir)
        if lesson is not None and self.entry(lesson.name) is None:
            self._extra = [Entry(lesson.name, lesson.path, lesson.title, STARTED_GROUP, True, lesson.title, lesson)]

    def all_entries(self) -> list[Entry]:
        return self._extra + self.entries

    def entry(self, name: str) -> Entry | None:
        """The catalogue entry of lesson ``name``, or None."""
        return next((e for e in self.all_entries() if e.name == name), None)

    def _groups(self) -> list[str]:
        return groups(self.all_entries()) + [FREE_GROUP]

    def _labels(self, group: str) -> list[str]:
        return [FREE_LAB] if group == FREE_GROUP else [e.label for e in self.all_entries() if e.group == group]

    def _at(self, group: str, label: str) -> Entry | None:
        return next((e for e in self.all_entries() if e.group == group and e.label == label), None)

    def _place(self, lesson) -> tuple[str, str]:
        """(group, label) that shows ``lesson`` (None, or not on offer: the first lesson)."""
        e = self.entry(lesson.name) if lesson is not None else None
        if e is None and self.all_entries():
            e = self.all_entries()[0]
        return (e.group, e.label) if e is not None else (FREE_GROUP, FREE_LAB)

    def _preview(self, group: str, label: str) -> str:
        if group == FREE_GROUP:
            return "*The free lab: the calibrated rig at rest, the default FLC, every control yours.*"
        e = self._at(group, label)
        if e is None:
            return ""
        if e.lesson is None:
            return f"**{safe_markdown(e.name)}** does not load: press **load lesson** to see why."
        head = f"**{safe_markdown(e.title)}** · `{safe_markdown(e.name)}`"
        return head + (f"\n\n{safe_markdown(e.lesson.summary)}" if e.lesson.summary else "")

    def _previewed(self, group: str, label: str) -> bool:
        e = self._at(group, label)
        return not (e is not None and e.name == self._running) and not (group == FREE_GROUP and self._running is None)

    def _set_preview(self, group: str, label: str) -> None:
        self.preview.content = self._preview(group, label)
        self.preview.visible = self._previewed(group, label)

    # ------------------------------------------------------------------ reading
    def picked(self) -> str | None:
        """The name of the lesson the dropdowns show, FREE_LAB, or None if they show
        nothing on offer (a hand-made message)."""
        with self._lock:
            group, label = self.group.value, self.lesson.value
            if group == FREE_GROUP:
                return FREE_LAB if label == FREE_LAB else None
            e = self._at(group, label)
            return None if e is None else e.name

    def offered(self) -> list[str]:
        """Every lesson name on offer (for a refusal's "allowed")."""
        return [e.name for e in self.all_entries()]

    # ------------------------------------------------------------------ changes
    def _group_changed(self, event) -> None:
        if event.client is None:
            return
        with self._lock:
            labels = self._labels(self.group.value)
            if not labels:
                return  # a group that does not exist: a hand-made message, nothing to show
            self.lesson.options = labels
            self.lesson.value = labels[0]
            self._set_preview(self.group.value, labels[0])

    def _lesson_changed(self, event) -> None:
        if event.client is None:
            return
        with self._lock:
            self._set_preview(self.group.value, self.lesson.value)

    def show(self, lesson) -> None:
        """Select ``lesson`` (None: the free lab), reading the folders afresh (an
        instructor may have added a file since)."""
        with self._lock:
            self._running = None if lesson is None else lesson.name
            self._load_catalog(lesson)
            group, label = (FREE_GROUP, FREE_LAB) if lesson is None else self._place(lesson)
            self.group.options = self._groups()
            self.group.value = group
            self.lesson.options = self._labels(group)
            self.lesson.value = label
            self._set_preview(group, label)

    def set_directory(self, directory) -> None:
        """Offer the lessons of ``directory`` as the own ones (tests; a lab keeps its folder)."""
        with self._lock:
            self.own_dir = None if directory is None or same_folder(directory, LESSON_DIR) else Path(directory)
            self._extra = []
            self._load_catalog()
            group, label = self._place(None)
            self.group.options = self._groups()
            self.group.value = group
            self.lesson.options = self._labels(group)
            self.lesson.value = label
            self._set_preview(group, label)
