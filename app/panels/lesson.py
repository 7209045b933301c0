"""The lesson panel of one tab: pick a lesson, read it, follow its schedule and outcomes.

The "Lesson" folder at the top of the controls holds the picker (``lesson_picker``: a
group, then a lesson of it by title, with a preview; the file is read afresh when "load
lesson" is pressed, so an edited file is picked up), the lesson's title, a progress bar and the schedule, and the expected outcomes, ticked
off while the run goes on: ○ waiting for their window, ◔ measuring (the value so far),
✔ passed or ✘ failed with the measured value. The lesson's text (intro, tasks,
questions) fills the "Lesson" tab; the browser tab's title names the running lesson.
The loop's tick also leaves a :class:`~app.class_overview.Progress` in ``report`` for
the instructor's class overview.

A lesson that does not load (or cannot be installed) shows an error card with the
``LessonError`` message and leaves the session as it was; nothing is raised further, so
a broken file never takes the server down.

Threads. "load lesson" runs in viser's callback pool, an instructor's push in the
instructor's callback thread; :meth:`LessonPanel.push` runs in the loop thread at
``LabLoop.lesson_hz``. ``ui_lock`` keeps an install and a push from interleaving; the
loop only tries it and skips a beat while an install runs.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from uotcs_core.experiments.lessons import LESSON_DIR, METRICS, LessonError, evaluate_outcomes, load_lesson, run_lesson
from uotcs_core.signals import AXES

from .. import viser_compat
from ..live.history import RECORD_PERIOD, History
from ..studio.jobs import BusyError, TabJob
from ..live.limits import ControlLocked, RefusedChange, control_list
from ..logs import LOG
from ..notify import for_students, notify
from ..safe_markdown import safe_markdown
from ..live.session import Session
from ..live.typed_numbers import SETTLE
from ..classroom.overview import Progress
from .common import guarded
from .lesson_controls import Follower, apply_controls, control_states
from .lesson_picker import FREE_LAB, LessonPicker

__all__ = [
    "LessonPanel",
    "FREE_LAB",
    "outcomes_markdown",
    "schedule_markdown",
    "lesson_text",
    "error_card",
    "page_title",
    "lock_lines",
    "lock_hint",
]

PICKER_FOLDER = "choose a lesson"  # folded unless the tab starts with a lesson
NO_LESSON = f"*No lesson loaded: the lab is free. Open **{PICKER_FOLDER}** above to pick one.*"
NO_LESSON_LOCKED = "*No lesson loaded. Pick a lesson and press **load lesson**.*"  # while something is locked
NO_LESSON_TEXT = "*No lesson loaded. Pick one in the **Lesson** folder above and press **load lesson**.*"
_OUTCOMES_EVERY = 2  # pushes per progress/outcome update: 1 Hz at the loop's 2 Hz lesson rate
_COLS = {name: i for i, name in enumerate(History.COLUMNS)}
_X = [_COLS[a] for a in AXES]
_U = [_COLS["Ff"], _COLS["Fb"]]
_GX = [_COLS[f"ghost_{a}"] for a in AXES]
_GU = [_COLS["ghost_Ff"], _COLS["ghost_Fb"]]


# --------------------------------------------------------------------------- text
def _deg(v: float) -> str:
    return f"{v:g}°".replace("-", "−")


def schedule_markdown(lesson, k: int, t: float) -> str:
    """Where the run stands: ``k`` schedule entries applied at lesson time ``t`` [s]."""
    n = len(lesson.schedule)
    if t >= lesson.duration_s:
        head = f"**Finished** at {lesson.duration_s:g} s: the outcomes are final. **Reset** runs it again."
    elif n == 0:
        head = f"t = {t:.1f} s of {lesson.duration_s:g} s (no setpoint schedule)"
    else:
        where = "before the first step" if k <= 0 else f"step {min(k, n)} of {n}"
        head = f"**{where[0].upper() + where[1:]}** · t = {t:.1f} s of {lesson.duration_s:g} s"
    lines = [head]
    for i, e in enumerate(lesson.schedule):
        moves = [
            f"{a} → {_deg(getattr(e, f'{a}_deg'))}"
            for a in ("elevation", "pitch", "travel")
            if getattr(e, f"{a}_deg") is not None
        ]
        mark = ICONS["step"] if i == k - 1 else (ICONS["passed"] if i < k else ICONS["waiting"])
        text = f"{mark} {e.t_s:g} s: {', '.join(moves)}"
        lines.append(f"- **{text}**" if i == k - 1 else f"- {text}")
    return "\n".join(lines)


def _value(status) -> str:
    v, unit = status.value, METRICS[status.outcome.metric][0]
    if math.isnan(v):
        return "not measurable"
    if math.isinf(v):
        return "never"
    return f"{v:.3g} {unit}"


# Geometric shapes and dingbats that DejaVu Sans has (Debian's default font, and chromium's
# dependency): emoji such as ⏳ or ✅ showed as empty boxes where no emoji font is installed.
ICONS = {"waiting": "○", "measuring": "◔", "passed": "✔", "failed": "✘", "step": "▶"}


def outcomes_markdown(statuses, note: str = "") -> str:
    """The expected outcomes, one line each, ticked off as their windows close."""
    if not statuses:
        return "*This lesson lists no expected outcomes.*"
    done = [s for s in statuses if s.state == "done"]
    passed = sum(1 for s in done if s.passed)
    head = f"**Expected outcomes** — {passed} of {len(statuses)} passed" if done else "**Expected outcomes**"
    lines = [head + (f" {note}" if note else "")]
    for s in statuses:
        what = safe_markdown(s.outcome.describe())  # a lesson's own label, maybe
        # The words say it too: a browser without an emoji font still reads right.
        if s.state == "waiting":
            lines.append(f"- {ICONS['waiting']} *waiting* · {what} (from t = {s.t_start:g} s)")
        elif s.state == "measuring":
            now = "not yet" if math.isinf(s.value) else f"{_value(s)} so far"  # e.g. not settled yet
            lines.append(f"- {ICONS['measuring']} *measuring* · {what}: {now}")
        else:
            lines.append(
                f"- {ICONS['passed'] + ' **passed**' if s.passed else ICONS['failed'] + ' **failed**'} · {what}: **{_value(s)}**"
            )
    return "\n".join(lines)


def lesson_text(lesson) -> str:
    """Title, intro, tasks and questions as markdown (the "Lesson" tab)."""
    parts = [f"### {safe_markdown(lesson.title)}"]  # hardening: no HTML, image or script link from a lesson's text
    if lesson.intro.strip():
        parts.append(safe_markdown(lesson.intro.strip()))
    for title, items in (("Tasks", lesson.tasks), ("Questions", lesson.questions)):
        if items:
            parts.append(
                f"**{title}**\n\n" + "\n".join(f"{i}. {safe_markdown(item)}" for i, item in enumerate(items, 1))
            )
    return "\n\n".join(parts)


def _by(name: str, overrides: dict) -> str:
    # Who holds a lock: the instructor's override, or the lesson.
    return "instructor" if overrides.get(name) == "locked" else "lesson"


def lock_lines(states: dict, overrides: dict, reasons: dict) -> list[str]:
    """What is locked, by whom and why, as markdown lines: "**Locked by the instructor:**
    elevation setpoint, pitch setpoint — <reason>" (one line per reason), then "*Locked by
    the lesson:* …". Controls hidden from the tab are not listed (it cannot see them)."""
    locked = [n for n, (shown, lock) in states.items() if shown and lock]
    groups: dict[str, list[str]] = {}
    for n in (n for n in locked if _by(n, overrides) == "instructor"):
        groups.setdefault(reasons.get(n, ""), []).append(n)
    lines = [
        f"**Locked by the instructor:** {control_list(names)}" + (f" — {safe_markdown(why)}" if why else "")
        for why, names in groups.items()
    ]
    by_lesson = [n for n in locked if _by(n, overrides) == "lesson"]
    if by_lesson:
        lines.append(f"*Locked by the lesson:* {control_list(by_lesson)}")
    return lines


def lock_hint(name: str, overrides: dict, reasons: dict) -> str:
    """The hint a locked widget shows instead of its own: who locked it and why."""
    if _by(name, overrides) == "lesson":
        return "Locked by the lesson"
    why = reasons.get(name, "")
    return "Locked by the instructor" + (f" — {why}" if why else "")


def _lower_first(text: str) -> str:
    return text[:1].lower() + text[1:]


def _title(lesson, states: dict, overrides: dict | None = None, reasons: dict | None = None) -> str:
    """The lesson panel's head: the lesson's title and what is locked; without a lesson,
    "the lab is free" only while nothing is locked."""
    locks = lock_lines(states, overrides or {}, reasons or {})
    if lesson is None:
        return "\n\n".join([NO_LESSON_LOCKED, *locks]) if locks else NO_LESSON
    lines = [f"**{safe_markdown(lesson.title)}**"]
    if lesson.summary:
        lines.append(safe_markdown(lesson.summary))
    if lesson.compare is not None:
        lines.append(f"*Ghost:* {safe_markdown(lesson.compare.label)}")
    lines += locks
    if lesson.linear:
        lines.append(
            "*This figure runs on the linearised model: the live rig is nonlinear and its "
            "setpoints stop at ±45°; the outcomes below are those of the headless run.*"
        )
    return "\n\n".join(lines)


def page_title(lesson) -> str:
    """The browser tab's title: the running lesson first (a tab shows ~25 characters)."""
    return "UOTCS Lab" if lesson is None else f"{lesson.title} · UOTCS Lab"


def error_card(name: str, exc: Exception) -> str:
    """The card a broken lesson shows: its message, and what to do.

    hardening: the message as a student may read it (``notify.for_students``: no server
    paths, no lines of the file); the operator's log has it whole (``show_error``)."""
    body = "\n".join(
        "    " + line for line in for_students(exc).splitlines() or [""]
    )  # a code block, whatever it holds
    return (
        f"**⚠ The lesson `{safe_markdown(name)}` could not be loaded**\n\n{body}\n\nNothing in your session changed. "
        "Fix the file (see `docs/lessons.md`; `python -m uotcs_core.experiments.lessons check` shows every "
        "problem) and press **load lesson** again."
    )


# --------------------------------------------------------------------------- headless runs
_HEADLESS: dict[int, tuple] = {}  # id(lesson) -> (lesson, statuses or None while running)
_HEADLESS_LOCK = threading.Lock()
_STARTED: dict[int, float] = {}  # id(lesson) -> when its headless run was queued
_HEADLESS_KEEP = 8
HEADLESS_TIMEOUT_S = 60.0  # hardening: a run not done by then is reported as such
HEADLESS_CPU_S = 30.0  # and the studio's process stops one after this much CPU (a studio run's budget)
HEADLESS_LATE = f"**Expected outcomes** — *the headless run did not finish within {HEADLESS_TIMEOUT_S:g} s*"


_NO_TAB = TabJob()  # the owner of a run asked for outside a tab (tests, scripts)


def _headless(lesson, owner: TabJob | None = None):
    """The outcomes of the headless run of a ``linear`` lesson (None until computed).

    hardening: the run is computed as the Studio's are -- a job on the lab's fair scheduler
    (``app.studio.jobs``: one per ``owner``, the tab, at a time; the lab's CPU budget) done in
    the studio's process (``app.studio.process``, job "lesson"), off the lab's GIL and
    stopped after ``HEADLESS_CPU_S`` of CPU -- never on a thread of the lab. ``owner`` is
    the tab's ``LessonPanel.headless``, whose close drops a run still waiting."""
    with _HEADLESS_LOCK:
        entry = _HEADLESS.get(id(lesson))
        if entry is not None and entry[0] is lesson:
            if entry[1] is None and time.monotonic() - _STARTED.get(id(lesson), 0.0) > HEADLESS_TIMEOUT_S:
                return HEADLESS_LATE
            return entry[1]
        while len(_HEADLESS) >= _HEADLESS_KEEP:  # every load is a new Lesson: keep the newest few
            oldest = next(iter(_HEADLESS))
            _HEADLESS.pop(oldest)
            _STARTED.pop(oldest, None)
        _HEADLESS[id(lesson)] = (lesson, None)

    def work(compute, lesson) -> None:
        try:
            results = compute("lesson", lesson, HEADLESS_CPU_S)
        except Exception as exc:  # shown as "not measurable" rather than never
            LOG.warning("the headless run of lesson %r failed: %s", lesson.name, exc)
            results = ()
        with _HEADLESS_LOCK:
            _HEADLESS[id(lesson)] = (lesson, tuple(results))

    _STARTED[id(lesson)] = time.monotonic()
    try:
        (owner if owner is not None else _NO_TAB).start(f"the headless run of {lesson.name}", work, lesson)
    except BusyError:
        LOG.info("the headless run of lesson %r waits: the tab's previous one still runs", lesson.name)
        with _HEADLESS_LOCK:
            _HEADLESS.pop(id(lesson), None)  # asked again at the next tick
    return None


# --------------------------------------------------------------------------- the panel
class LessonPanel:
    """Picker, title, progress and outcomes of one tab (see the module docstring).

    Parameters
    ----------
    gui : viser GuiApi
        The tab's ``client.gui``; the folder goes where the caller builds it.
    session : Session
    view : SessionView
        For the geometry (``params_changed``) and the ghost (``show_ghost``).
    overrides : callable, optional
        Returns the instructor's class-wide ``{control: "locked" | "unlocked"}``.
    reasons : callable, optional
        Returns the reasons of the instructor's locks, ``{control: text}``.
    directory : path, optional
        Where the picker's lessons live (default: the shipped ``lessons/``; ``uotcs-lab
        --lessons DIR`` gives the instructor's own).
    """

    def __init__(self, gui, session: Session, view, *, overrides=None, reasons=None, directory=LESSON_DIR):
        self.session, self.view, self.client = session, view, session.client
        self.directory = directory
        self.overrides = overrides or dict
        self.reasons = reasons or dict
        self._hints: dict = {}  # the widgets' own hints while a lock's hint replaces them (lesson_controls)
        self.ui_lock = threading.RLock()
        self.handles: dict | None = None
        self.follower: Follower | None = None
        self.text = None
        self._uuids: dict[str, str] = {}
        self._final = None  # (run, lesson id) whose outcomes are all final: nothing left to measure
        self.headless = TabJob()  # this tab's headless lesson runs on the studio's scheduler (one at a time)
        self._applied = None  # what apply_controls last applied (see there)
        self._pushes = 0
        self.report: Progress | None = None  # where the run stands, for the class overview (loop thread)
        self.every_second: list = []  # callables the loop runs at 1 Hz with the outcomes (the class overview)
        lesson = session.inputs.snapshot().lesson
        # At 1280x720 the picker took ~260 of the panel's 640 px before any tab (issue 24): it
        # is folded away unless the tab starts with a lesson; the lesson's title, progress and
        # outcomes stay in sight under it (one line while no lesson is loaded).
        with gui.add_folder(PICKER_FOLDER, expand_by_default=lesson is not None):
            self.picker = LessonPicker(gui, directory, lesson)
            self.load = gui.add_button(
                "load lesson", hint="Starts the lesson from t = 0: rig, controllers, schedule, locked controls"
            )
            self.error = gui.add_markdown("", visible=False)
        self.title = gui.add_markdown(NO_LESSON)
        self.bar = gui.add_progress_bar(0.0, visible=False, color="teal")
        self.progress = gui.add_markdown("", visible=False)
        self.outcomes = gui.add_markdown("", visible=False)
        self.load.on_click(guarded(self.client, self._load_picked))

    def build_text(self, gui) -> None:
        """The lesson's text, in the container the caller opened (the "Lesson" tab)."""
        self.text = gui.add_markdown(NO_LESSON_TEXT)

    def attach(self, handles: dict) -> None:
        """Take over this tab's widgets (``build_session_ui``'s handles) once they exist."""
        with self.ui_lock:
            self.handles = handles
            self.follower = Follower(self.session, handles)
            if self.client is not None:
                viser_compat.install_gate(self.client, self.refusal)
            self.apply_controls()
            self._show(self.session.inputs.snapshot().lesson)

    # ------------------------------------------------------------------ loading
    def _load_picked(self) -> None:
        name = self.picker.picked()
        if name is None:
            raise RefusedChange(
                f"lesson {self.picker.lesson.value!r} is not offered in "
                f"{self.picker.group.value!r}; allowed: " + ", ".join(self.picker.offered())
            )
        self.load_named(name)

    def load_named(self, name: str) -> bool:
        """Load lesson ``name`` (one of the picker's) from disk, freshly so that edits are
        picked up, and install it. Any other name is refused: a page must not make the
        server read a file of its choosing (an error card quotes the file's lines)."""
        if name == FREE_LAB:
            return self.install(None)
        entry = self.picker.entry(name) if isinstance(name, str) else None
        if entry is None:
            raise RefusedChange(f"lesson {name!r} is not offered here; allowed: " + ", ".join(self.picker.offered()))
        try:
            lesson = load_lesson(entry.path, self.directory)
        except LessonError as exc:
            self.show_error(name, exc)
            return False
        except Exception as exc:  # a bug in the loader must give a card too, never a dead tab
            self.session.log.exception("loading lesson %r failed", name)
            self.show_error(name, RuntimeError(f"{type(exc).__name__}: {exc}"))
            return False
        return self.install(lesson)

    def install(self, lesson) -> bool:
        """Start the session from ``lesson`` (None: the free lab) and bring every widget
        in line; returns False (and shows the card) if the session refused it."""
        with self.ui_lock:
            try:
                if lesson is None:
                    self.session.inputs.clear_lesson()
                else:
                    self.session.inputs.apply_lesson(lesson)
            except RefusedChange as exc:
                self.show_error(lesson.name, exc)
                return False
            self.error.visible = False
            self._final = None
            if self.handles is not None:
                self._resync()
            self._show(lesson)
            self.picker.show(lesson)
        return True

    def show_error(self, name: str, exc: Exception) -> None:
        self.error.content = error_card(name, exc)
        self.error.visible = True
        self.session.log.warning("lesson %r not loaded: %s", name, exc)  # hardening: paths for the operator only
        notify(self.client, "Lesson not loaded", f"{name}: {for_students(exc)}", seconds=10.0)

    def _resync(self) -> None:
        # The controller tab builds its gain fields per kind; the rest follows by value.
        view, cp = self.view, self.handles["controller"]
        view.params_changed()
        cp.rebuild_gains()
        self.follower.follow()
        view.show_ghost(self.session.inputs.snapshot().compare_on)
        self.apply_controls()

    def _show(self, lesson) -> None:
        on = lesson is not None
        for h in (self.bar, self.progress, self.outcomes):
            h.visible = on
        if self.text is not None:
            self.text.content = lesson_text(lesson) if on else NO_LESSON_TEXT
        viser_compat.set_page_title(self.client, page_title(lesson))
        self.report = None if lesson is None else Progress.start(lesson, self.session.run.runs)
        overrides = self.overrides()
        self.title.content = _title(lesson, control_states(lesson, overrides), overrides, self.reasons())
        if not on:
            return
        self.bar.value = 0.0
        self.progress.content = schedule_markdown(lesson, 0, 0.0)
        self.outcomes.content = outcomes_markdown(evaluate_outcomes(lesson, [], np.empty((0, 3))))
        if lesson.linear:
            _headless(lesson, self.headless)

    # ------------------------------------------------------------------ locks
    def apply_controls(self, *, if_changed: bool = False) -> None:
        """Lesson locks with the instructor's overrides on top, onto widgets and session.

        ``if_changed``: skip when nothing they depend on changed since the last time
        (the loop's 2 Hz check: the lesson, the overrides, the gain fields, manual mode).
        """
        with self.ui_lock:
            s, cp = self.session.inputs.snapshot(), self.handles["controller"]
            overrides, reasons = self.overrides(), self.reasons()
            key = (
                id(s.lesson),
                tuple(sorted(overrides.items())),
                s.locked,
                s.config,
                tuple(id(h) for h in cp.gain_handles),
                tuple(sorted(reasons.items())),
            )
            if if_changed and key == self._applied:
                return
            states = control_states(s.lesson, overrides)
            hints = {n: lock_hint(n, overrides, reasons) for n, (shown, lock) in states.items() if shown and lock}
            self._uuids = apply_controls(self.session, self.handles, states, hints=hints, saved=self._hints)
            self.title.content = _title(s.lesson, states, overrides, reasons)
            now = self.session.inputs.snapshot()  # with the locks just applied
            self._applied = (id(now.lesson), key[1], now.locked, now.config, key[4], key[5])

    def refusal(self, uuid: str, value=None) -> str | None:
        """The gate's question: may a message setting widget ``uuid`` to ``value`` pass?
        None if so, else the notification (runs on viser's event loop: a lookup only)."""
        name = self._uuids.get(uuid)
        if name is None or name not in self.session.inputs.snapshot().locked:
            return None
        return str(
            ControlLocked(
                name,
                "the click" if isinstance(value, bool) else f"the value {value!r}",
                _lower_first(lock_hint(name, self.overrides(), self.reasons())),
            )
        )

    # ------------------------------------------------------------------ loop thread
    def push(self) -> None:
        """Follow the session, re-apply the locks, tick the progress and the outcomes;
        take the typed values that are due (``typed_numbers``: the loop is their clock)
        and run the once-a-second hooks (the instructor's class overview)."""
        SETTLE.run_due()
        if self.handles is None or not self.ui_lock.acquire(blocking=False):
            return  # an install is running: it brings everything up to date itself
        try:
            self.follower.follow()
            self.apply_controls(if_changed=True)  # e.g. the controller tab rebuilt its gain fields
            self._pushes += 1
            if self._pushes % _OUTCOMES_EVERY == 0:
                self._tick()
                for hook in list(self.every_second):
                    hook()
        finally:
            self.ui_lock.release()

    def _tick(self) -> None:
        s = self.session.run
        lesson = s.clock_lesson
        if lesson is None or lesson is not self.session.inputs.snapshot().lesson:
            return  # no lesson, or a new one not yet started by the loop
        key = (s.runs, id(lesson))
        if self._final == key:
            return
        t = s.t
        step = max(s.lesson_step, 0)
        self.bar.value = round(100.0 * min(t / lesson.duration_s, 1.0), 1)
        self.progress.content = schedule_markdown(lesson, max(s.lesson_step, 0), t)
        if lesson.linear:
            results = _headless(lesson, self.headless)
            if results is HEADLESS_LATE:
                self.outcomes.content = results
                return
            self.outcomes.content = (
                outcomes_markdown(results, "(headless run)")
                if results is not None
                else "**Expected outcomes** — *running the headless model…*"
            )
            self.report = Progress.now(lesson, s.runs, step, t, results or ())
            if results is not None and t >= lesson.duration_s:
                self._final = key
            return
        statuses = self._measure(lesson, t)
        self.outcomes.content = outcomes_markdown(statuses)
        self.report = Progress.now(lesson, s.runs, step, t, statuses)
        if t >= lesson.duration_s and all(st.state == "done" for st in statuses):
            self._final = key

    def _measure(self, lesson, t: float):
        # Only the rows of the lesson's duration count; they are the oldest of the run.
        h = self.session.run.history
        rows = h.head(int(min(t, lesson.duration_s) / RECORD_PERIOD) + 2)
        rows = rows[rows[:, 0] <= lesson.duration_s + 1e-9]
        compare = None
        if lesson.compare is not None and len(rows) and np.isfinite(rows[:, _GX[1]]).all():
            compare = (rows[:, _GX], rows[:, _GU])  # the ghost ran the whole time: its outcomes count
        return evaluate_outcomes(lesson, rows[:, 0], rows[:, _X], rows[:, _U], compare=compare, t_now=t)
