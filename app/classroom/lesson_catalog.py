"""The lessons a lab offers, grouped and titled, for the picker and the instructor's push.

Two folders: the shipped lessons (``uotcs_core``'s, grouped by their ``group`` key:
"Paper figures", "Teaching" ...) and, with ``uotcs-lab --lessons DIR``, the
instructor's own, listed first; an own lesson of the same name as a shipped one takes
its place (as ``--lesson NAME`` finds it first). An own lesson that keeps the default
group is listed under :data:`OWN_GROUP`.

Each file is loaded (so a broken one is known before a student picks it, and shows as
"does not load") and kept until its size or modification time changes: building a
tab's picker costs a few ``stat`` calls. No viser here.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path

from uotcs_core.experiments.lessons import LESSON_DIR, LessonError, list_lessons, load_lesson

__all__ = ["Entry", "catalog", "groups", "same_folder", "OWN_GROUP", "SHIPPED_ORDER", "DEFAULT_GROUP"]

DEFAULT_GROUP = "Lessons"  # the lesson format's default ``group``
OWN_GROUP = "Instructor's lessons"  # where an own lesson with the default group goes
SHIPPED_ORDER = ("Paper figures", "Teaching")  # the shipped groups, in this order; others after them


@dataclass(frozen=True)
class Entry:
    """One lesson on offer. ``label``: what the picker shows (its title, made unique
    within its group); ``lesson``: the loaded lesson, None if it does not load
    (``problem`` says why)."""

    name: str
    path: Path
    title: str
    group: str
    own: bool
    label: str = ""
    lesson: object = None
    problem: str | None = None


_CACHE: dict[Path, tuple[tuple, tuple]] = {}  # path -> ((size, mtime), (lesson, problem))
_CACHE_LOCK = threading.Lock()
_CACHE_MAX = 512


def _load(path: Path) -> tuple[object, str | None]:
    try:
        st = path.stat()
        stamp = (st.st_size, st.st_mtime_ns)
    except OSError as exc:
        return None, f"cannot be read ({exc.strerror})"
    with _CACHE_LOCK:
        hit = _CACHE.get(path)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    try:
        result = (load_lesson(path), None)
    except LessonError as exc:
        result = (None, str(exc))
    except Exception as exc:  # a loader bug: the entry shows it, the lab goes on
        result = (None, f"{type(exc).__name__}: {exc}")
    with _CACHE_LOCK:
        if len(_CACHE) >= _CACHE_MAX:
            _CACHE.clear()
        _CACHE[path] = (stamp, result)
    return result


def _entries(directory: Path, own: bool) -> list[Entry]:
    out = []
    for name in list_lessons(directory):
        path = Path(directory) / f"{name}.toml"
        lesson, problem = _load(path)
        if lesson is None:
            title, group = f"{name} (does not load)", OWN_GROUP if own else DEFAULT_GROUP
        else:
            title, group = lesson.title, lesson.group
            if own and group == DEFAULT_GROUP:
                group = OWN_GROUP
        out.append(Entry(name, path, title, group, own, lesson=lesson, problem=problem))
    return out


def _order(entries: list[Entry]) -> list[str]:
    own = list(dict.fromkeys(e.group for e in entries if e.own))
    shipped = {e.group for e in entries if not e.own} - set(own)
    known = [g for g in SHIPPED_ORDER if g in shipped]
    return own + known + sorted(shipped - set(known))


def catalog(own_dir=None, shipped_dir=LESSON_DIR) -> list[Entry]:
    """Every lesson on offer, grouped (own groups first, then ``SHIPPED_ORDER``), in
    paper order within a group; labels unique within their group."""
    own = _entries(Path(own_dir), True) if own_dir is not None else []
    taken = {e.name for e in own}
    entries = own + [e for e in _entries(Path(shipped_dir), False) if e.name not in taken]
    by_group = {g: [e for e in entries if e.group == g] for g in _order(entries)}
    out = []
    for members in by_group.values():
        titles = [e.title for e in members]
        for e in members:
            label = e.title if titles.count(e.title) == 1 else f"{e.title} ({e.name})"
            out.append(Entry(e.name, e.path, e.title, e.group, e.own, label, e.lesson, e.problem))
    return out


def groups(entries: list[Entry]) -> list[str]:
    """The group headings of ``entries``, in their order."""
    return list(dict.fromkeys(e.group for e in entries))


def same_folder(a, b) -> bool:
    """Whether two folder paths name the same folder (the shipped one given explicitly)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False
