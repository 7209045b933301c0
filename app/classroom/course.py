"""The class of a JupyterHub course, as its class service keeps it (``app.classroom.course_service``).

:class:`Course` is the service's state, with no web code in it: every student's lab that
reports (``app.classroom.course_link``) and its rows, and the instructor's actions in the
form the ``--workers`` processes already carry out (``InstructorDesk._carry_out``):
``("push", lesson)``, ``("control", name, state, reason)``, ``("require_name", on)``,
``("broadcast", text)`` and ``("diagnosis", …)``. Each action is checked here as the
lab's own desk checks it, numbered, kept (the last ``KEPT_ACTIONS``) and handed to every
lab with the next exchange.

A lab that joins late (a student who starts the server after the lock, a server started
again after culling) asks from action 0: it gets the class's **standing** state instead
of the whole history -- the lesson pushed last, the locks, the name rule, the monitor's
visibility and the mystery round under way -- not the broadcasts it missed. A service that
restarted numbers from 1 again under a new ``epoch``; a lab that names an old one starts
from 0.

Labs are filed under the hub user their token belongs to, never under a name they send.
A lab not heard from for ``GONE_AFTER_S`` (its server stopped or was culled) stays in the
results with its last rows, marked gone, so no outcome a student reached is lost to the
instructor's CSV or gradebook.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass, replace

from uotcs_core.controls import CONTROL_NAMES
from uotcs_core.experiments.lessons import LessonError, load_lesson
from uotcs_core.experiments.mystery import Assignment, MysteryError

from ..server.isolation import TokenBucket
from .lesson_catalog import catalog
from .overview import Row
from .wire import rows_from_json

__all__ = [
    "Course",
    "CourseError",
    "LabEntry",
    "KEPT_ACTIONS",
    "GONE_AFTER_S",
    "LABS_PER_USER",
    "MAX_LABS",
    "REPORT_RATE",
    "REPORT_BURST",
]

KEPT_ACTIONS = 256
GONE_AFTER_S = 15.0  # a lab exchanges every second; 15 missed exchanges: its server is gone
LABS_PER_USER = 8  # a student's labs at once (named servers, --workers): more drops the oldest
# Reports per user: a lab sends one a second (a few labs, a restart's burst fit); a student's
# script sending more is refused before any work, so the service stays everyone's.
REPORT_RATE, REPORT_BURST = 4.0, 20.0
MAX_LABS = 5000  # in all: what a large course holds, and a bound for a token that floods


class CourseError(ValueError):
    """An action or report the course refuses: the value and what is allowed."""


@dataclass
class LabEntry:
    user: str
    lab: str
    rows: list
    tabs: int
    first_seen: float
    last_seen: float


class Course:
    """The class service's state (see the module docstring); thread-safe."""

    def __init__(self, lesson_dir=None, clock=time.monotonic):
        from uotcs_core.experiments.lessons import LESSON_DIR

        self.own_dir = lesson_dir  # None: the shipped lessons only
        self.lesson_dir = lesson_dir if lesson_dir is not None else LESSON_DIR
        self.clock = clock
        self.epoch = secrets.token_hex(6)
        self._lock = threading.Lock()
        self._labs: dict[tuple[str, str], LabEntry] = {}
        self._budgets: dict[str, TokenBucket] = {}  # user -> their reports' budget
        self._actions: deque = deque(maxlen=KEPT_ACTIONS)  # (seq, action)
        self._seq = 0
        # the standing state a late lab gets
        self._lesson: str | None = None
        self._controls: dict[str, tuple] = {}  # name -> ("control", name, state, reason)
        self._name_required = False
        self._monitor_hidden = False
        self._round: dict | None = None  # the running round's fields
        self._revealed = False

    # ------------------------------------------------------------------ the labs
    def may_report(self, user: str) -> bool:
        """Whether ``user``'s next report is within their budget (``REPORT_RATE`` a second);
        asked before the report is read."""
        with self._lock:
            bucket = self._budgets.get(user)
            if bucket is None:
                if len(self._budgets) >= MAX_LABS:
                    self._budgets.clear()  # a new budget for everyone: at worst a burst each
                bucket = self._budgets[user] = TokenBucket(REPORT_RATE, REPORT_BURST, clock=self.clock)
            return bucket.take()

    def report(self, user: str, lab, rows, tabs, after, epoch=None) -> dict:
        """A lab's exchange: keep its rows (checked, ``app.classroom.wire``) under ``user``
        and answer ``{"seq", "epoch", "actions"}`` -- the actions after ``after`` (the
        standing state for a lab heard from for the first time, one behind the kept actions,
        or one numbering from another epoch)."""
        if not isinstance(lab, str) or not 1 <= len(lab) <= 40 or not lab.isalnum():
            raise CourseError(f"lab {str(lab)[:40]!r}; allowed: 1 to 40 letters and digits")
        if isinstance(tabs, bool) or not isinstance(tabs, int) or not 0 <= tabs <= 10_000:
            raise CourseError(f"tabs {str(tabs)[:20]!r}; allowed: a whole number from 0 to 10000")
        if isinstance(after, bool) or not isinstance(after, int) or after < 0:
            raise CourseError(f"after {str(after)[:20]!r}; allowed: a whole number from 0")
        checked = [replace(r, name=user) for r in rows_from_json(rows)]  # the hub's name, not the lab's
        now = self.clock()
        with self._lock:
            key = (user, lab)
            entry = self._labs.get(key)
            new = entry is None
            if new:
                self._make_room(user)
                entry = self._labs[key] = LabEntry(user, lab, checked, tabs, now, now)
            entry.rows, entry.tabs, entry.last_seen = checked, tabs, now
            oldest = self._actions[0][0] if self._actions else self._seq + 1
            if new or epoch != self.epoch or after < oldest - 1 or after > self._seq:
                actions = self._standing()
            else:
                actions = [a for seq, a in self._actions if seq > after]
            return {"seq": self._seq, "epoch": self.epoch, "actions": [list(a) for a in actions]}

    def _make_room(self, user: str) -> None:
        own = sorted((e for e in self._labs.values() if e.user == user), key=lambda e: e.last_seen)
        for e in own[: max(0, len(own) - LABS_PER_USER + 1)]:
            del self._labs[(e.user, e.lab)]
        if len(self._labs) >= MAX_LABS:
            oldest = min(self._labs.values(), key=lambda e: e.last_seen)
            del self._labs[(oldest.user, oldest.lab)]

    def labs(self) -> list[LabEntry]:
        """Every lab heard from, by user and first report."""
        with self._lock:
            return sorted(self._labs.values(), key=lambda e: (e.user, e.first_seen))

    def is_gone(self, entry: LabEntry) -> bool:
        return self.clock() - entry.last_seen > GONE_AFTER_S

    def rows(self) -> list[Row]:
        """Every lab's rows, students in name order; a gone lab's marked in its tab id."""
        out = []
        for e in self.labs():
            gone = self.is_gone(e)
            out.extend(replace(r, tab=f"{r.tab} (server gone)") if gone else r for r in e.rows)
        return out

    def students(self) -> dict[str, tuple[int, bool]]:
        """user -> (tabs open now, whether any of their labs reports)."""
        out: dict[str, tuple[int, bool]] = {}
        for e in self.labs():
            tabs, live = out.get(e.user, (0, False))
            here = not self.is_gone(e)
            out[e.user] = (tabs + (e.tabs if here else 0), live or here)
        return out

    # ------------------------------------------------------------------ actions
    def _post(self, action: tuple) -> int:
        with self._lock:
            self._seq += 1
            self._actions.append((self._seq, action))
            return self._seq

    def _standing(self) -> list[tuple]:
        out = [("push", self._lesson)] if self._lesson else []
        out += list(self._controls.values())
        if self._name_required:
            out.append(("require_name", True))
        if self._monitor_hidden:
            out.append(("diagnosis", "monitor", True))
        if self._round is not None:
            out.append(("diagnosis", "start", self._round))
            if self._revealed:
                out.append(("diagnosis", "reveal", self._round["round"]))
        return out

    def lessons(self) -> list:
        """The lesson catalog the labs share (``lesson_catalog.Entry``)."""
        return catalog(self.own_dir)

    def _load(self, name):
        entry = next((e for e in self.lessons() if e.name == name), None)
        if entry is None:
            names = ", ".join(e.name for e in self.lessons())
            raise CourseError(f"lesson {str(name)[:60]!r} is not in the lesson folder; allowed: {names}")
        try:
            return load_lesson(entry.path, self.lesson_dir)
        except LessonError as exc:
            raise CourseError(f"lesson {name!r} does not load, nothing was pushed: {exc}") from None

    def push(self, name) -> int:
        lesson = self._load(name)
        with self._lock:
            self._lesson = lesson.name
        return self._post(("push", lesson.name))

    @property
    def pushed(self) -> str | None:
        """The lesson pushed last (None: none yet)."""
        return self._lesson

    def set_control(self, name, state, reason="") -> int:
        from ..live.limits import RefusedChange
        from .instructor import check_reason

        if name not in CONTROL_NAMES:
            raise CourseError(f"unknown control {str(name)[:40]!r}; allowed: {', '.join(CONTROL_NAMES)}")
        if state not in ("locked", "unlocked", None):
            raise CourseError(f"lock state {str(state)[:20]!r}; allowed: locked, unlocked or none (as the lesson says)")
        try:
            reason = check_reason(reason) if state == "locked" else ""
        except RefusedChange as exc:
            raise CourseError(str(exc)) from None
        action = ("control", name, state, reason)
        with self._lock:
            if state is None:
                self._controls.pop(name, None)
            else:
                self._controls[name] = action
        return self._post(action)

    def controls(self) -> dict[str, tuple]:
        with self._lock:
            return dict(self._controls)

    def require_name(self, on: bool) -> int:
        with self._lock:
            self._name_required = bool(on)
        return self._post(("require_name", bool(on)))

    @property
    def name_required(self) -> bool:
        return self._name_required

    def broadcast(self, text) -> int:
        from ..live.limits import RefusedChange
        from .instructor import check_message

        try:
            message = check_message(text)  # the lab's own desk's rule
        except RefusedChange as exc:
            raise CourseError(str(exc)) from None
        return self._post(("broadcast", message))

    # ------------------------------------------------------------------ mystery fault rounds
    def offered_rounds(self) -> dict[str, Assignment]:
        """The lessons with a ``[mystery]`` table: name -> its set."""
        out = {}
        for e in self.lessons():
            try:
                lesson = load_lesson(e.path, self.lesson_dir)
            except LessonError:
                continue
            if lesson.mystery is not None:
                out[e.name] = lesson.mystery
        return out

    def start_round(self, lesson, faults=None, onset_s=None, seed=0) -> str:
        base = self.offered_rounds().get(lesson)
        if base is None:
            raise CourseError(
                f"lesson {str(lesson)[:60]!r} has no [mystery] table; allowed: {', '.join(self.offered_rounds()) or 'none'}"
            )
        round_id = f"{time.strftime('%H:%M:%S')} #{secrets.token_hex(2)}"
        try:
            a = Assignment.checked(
                list(faults or base.faults), tuple(onset_s or base.onset_s), base.sizes, seed, lesson, round_id
            )
        except MysteryError as exc:
            raise CourseError(str(exc)) from None
        fields = {"faults": list(a.faults), "onset_s": list(a.onset_s), "sizes": a.sizes, "seed": a.seed}
        fields.update(lesson=a.lesson, round=a.round)
        with self._lock:
            self._round, self._revealed = fields, False
        self._post(("diagnosis", "start", fields))
        return round_id

    def _current_round(self, what: str) -> str:
        with self._lock:
            if self._round is None:
                raise CourseError(f"no mystery fault round to {what}; allowed: hand one out first")
            return self._round["round"]

    def reveal_round(self) -> int:
        round_id = self._current_round("reveal")
        with self._lock:
            self._revealed = True
        return self._post(("diagnosis", "reveal", round_id))

    def end_round(self) -> int:
        round_id = self._current_round("end")
        with self._lock:
            self._round, self._revealed = None, False
        return self._post(("diagnosis", "end", round_id))

    @property
    def round(self) -> dict | None:
        return self._round

    def hide_monitor(self, hidden: bool) -> int:
        with self._lock:
            self._monitor_hidden = bool(hidden)
        return self._post(("diagnosis", "monitor", bool(hidden)))

    @property
    def monitor_hidden(self) -> bool:
        return self._monitor_hidden
