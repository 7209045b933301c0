"""The instructor's desk: one token per lab, and tools only a tab that entered it gets.

``uotcs-lab`` prints an instructor token when it starts (``secrets.token_urlsafe(16)``,
or the one given with ``--instructor-token``). Every tab has a small "Instructor"
folder holding a token field and an "unlock" button, nothing else. A tab that enters
the right token gets the tools, created only then:

* how many sessions are connected (updated on every connect and disconnect);
* push a lesson to every session (each tab installs it as its own "load lesson" would);
* lock or unlock a control for every session (any of the lesson format's
  ``CONTROL_NAMES``, listed by their words, ``CONTROL_LABELS``: ``uotcs_core.controls``), with a reason
  the students read (optional), or give it back to what each session's lesson says. A
  lock and its reason reach every tab, also those opened later: the lesson panel says
  "Locked by the instructor: <controls> — <reason>", and the locked widgets' hints too;
* require a name: each student may type a display name (``app.panels.name``); with the
  requirement on, tabs without one see a notice and their rows say "(no name)";
* broadcast a short message (at most ``MAX_MESSAGE`` characters), shown as a
  notification in every tab and kept in its message area until dismissed;
* the class overview: one row per connected tab (the student's name and the tab id,
  its lesson, progress through the
  schedule, outcomes passed and failed), refreshed once a second by the loop's beat
  of the instructor's tab, and the class's results as a CSV download
  (``app.class_overview``);
* fault diagnosis (``app.diagnosis_desk``): hide the health monitor from the students,
  hand out mystery faults (each tab a hidden fault drawn from a lesson's ``[mystery]``
  set), reveal them, end the round; the overview then scores each tab's diagnosis.

The lessons on offer are the shipped ones and the lab's ``--lessons`` folder
(``app.lesson_catalog``); "lesson to push" starts at the lesson the instructor's tab runs.

Why this is safe enough for a classroom without logins:

* the tools do not exist in a tab before it unlocks (no hidden widgets a hand-made
  message could reach), and every action re-checks ``Session.instructor`` on the
  server, so a message for another tab's widget is refused as well;
* the token is compared with ``hmac.compare_digest`` (constant time), wrong tokens are
  limited to ``MAX_ATTEMPTS`` per ``ATTEMPT_WINDOW_S`` per tab and ``ADDRESS_ATTEMPTS``
  per client address (the record survives reconnects, lockouts double; a tab opened
  while its address is locked out gets one try after ``FRESH_WAIT_S``, so guesses of
  other tabs never lock the instructor out, and nothing is lab-wide: ``app.attempts``;
  with worker processes the parent's hub keeps the one record and reserves each attempt
  before it is compared), tokens are at least ``MIN_TOKEN_CHARS`` long, and it is never
  sent to any tab: the field is cleared after every attempt and no message (nor the log)
  quotes it;
* the field is masked in the page with CSS (viser has no password input).

A full lab does not keep the instructor out either: a queued tab ("the lab is full")
has the token field too, and the right token gives it a place at once, one of
``class_hub.INSTRUCTOR_PLACES`` kept beyond ``--max-sessions`` if need be, with the
tools unlocked (``InstructorDesk.build_queue_folder``; ``Lab`` admits it).
"""

from __future__ import annotations

import hmac
import math
import secrets
import threading
import time

from uotcs_core.controls import CONTROL_LABELS, CONTROL_NAMES
from uotcs_core.experiments.lessons import LESSON_DIR, LessonError, load_lesson

from .. import viser_compat
from ..server.attempts import AttemptLimiter
from .diagnosis_desk import DiagnosisDesk, DiagnosisTools
from .overview import Row, overview_markdown, results_csv, round_markdown
from .lesson_catalog import catalog, same_folder
from ..live.limits import RefusedChange
from ..logs import LOG
from ..notify import NOT_APPLIED, for_students, notify
from ..safe_markdown import safe_markdown
from ..panels.common import guarded
from ..panels.lesson import error_card
from ..panels.messages import Inbox
from ..panels.name import NameField

__all__ = [
    "InstructorDesk",
    "NotInstructor",
    "new_token",
    "check_token_format",
    "MAX_MESSAGE",
    "MAX_ATTEMPTS",
    "ATTEMPT_WINDOW_S",
    "TOKEN_FIELD",
    "UNLOCK_LABEL",
    "PUSH_LABEL",
    "LOCK_LABEL",
    "BROADCAST_LABEL",
    "CONTROL_FIELD",
    "REASON_FIELD",
    "REQUIRE_NAME_LABEL",
    "MAX_REASON",
    "check_reason",
    "check_message",
    "ADDRESS_ATTEMPTS",
    "FRESH_WAIT_S",
    "lockout_words",
    "new_attempt_limiter",
    "QUEUE_UNLOCK_LABEL",
    "GRADEBOOK_LABEL",
    "GRADEBOOKS",
]

MAX_MESSAGE = 200  # characters of a broadcast: a notification, not a letter
MAX_REASON = 120  # characters of a lock's reason: one line of the lesson panel and a hint
MAX_ATTEMPTS = 5  # wrong tokens per tab ...
ATTEMPT_WINDOW_S = 60.0  # ... per this many seconds
ADDRESS_ATTEMPTS = 20  # wrong tokens of all the tabs of one address (a proxy carries a class) per ATTEMPT_WINDOW_S
FRESH_WAIT_S = 10.0  # a tab opened while its address is locked out tries once, this long after it opened
MAX_TOKEN_CHARS = 128
MIN_TOKEN_CHARS = 16  # hardening: ~95 bits at least in URL-safe text; the made-up ones have 22
TOKEN_FIELD = "instructor token"
UNLOCK_LABEL = "unlock instructor tools"
QUEUE_UNLOCK_LABEL = "instructor: enter the lab now"  # a queued tab's button (the lab is full)
PUSH_LABEL = "push lesson to every session"
LOCK_LABEL = "for every session"
CONTROL_FIELD = "control"
REASON_FIELD = f"reason the students read (optional, ≤ {MAX_REASON} characters)"
REQUIRE_NAME_LABEL = "require a name from every student"
BROADCAST_LABEL = "broadcast message"
CSV_LABEL = "download the class's results (CSV)"
CSV_NAME = "class_results.csv"
GRADEBOOK_LABEL = "the scores as a gradebook file"
GRADEBOOKS = {"Moodle": "moodle_csv", "Canvas": "canvas_csv"}  # button -> app.classroom.gradebook's writer
LOCK_CHOICES = {"lock": "locked", "unlock": "unlocked", "as the lesson says": None}


def control_choices() -> dict[str, str]:
    """The lock dropdown's words -> the control (the registry read now: a control added later is listed)."""
    return {CONTROL_LABELS[n]: n for n in CONTROL_NAMES}


class NotInstructor(RefusedChange):
    """An instructor action from a tab that has not entered the token."""

    def __init__(self, action: str):
        super().__init__(
            f"{action} refused: this tab has not entered the instructor token. "
            "Allowed: the instructor tools of a tab that unlocked them"
        )


def new_token() -> str:
    """A fresh token, 128 random bits in URL-safe text (22 characters)."""
    return secrets.token_urlsafe(16)


def check_token_format(token: str) -> str:
    """``token`` if it can serve as an instructor token, else ValueError saying why."""
    if (
        not isinstance(token, str)
        or not MIN_TOKEN_CHARS <= len(token) <= MAX_TOKEN_CHARS
        or any(c.isspace() for c in token)
    ):
        raise ValueError(
            f"instructor token of {len(token) if isinstance(token, str) else '?'} characters is not "
            f"allowed; use {MIN_TOKEN_CHARS} to {MAX_TOKEN_CHARS} characters without spaces (or leave it out: "
            "uotcs-lab then makes one)"
        )
    return token


def check_reason(text) -> str:
    """A lock's reason as the students read it: one line, at most ``MAX_REASON``
    characters, printable ("" = none); RefusedChange saying why otherwise."""
    reason = " ".join(str(text if text is not None else "").split())  # one line
    if len(reason) > MAX_REASON:
        raise RefusedChange(f"the reason has {len(reason)} characters; allowed: at most {MAX_REASON}")
    if not reason.isprintable():
        raise RefusedChange("the reason holds a character that cannot be shown; allowed: one line of text")
    return reason


def check_message(text) -> str:
    """A broadcast as every tab shows it: one line (a notification has no room for layout),
    1 to ``MAX_MESSAGE`` characters; RefusedChange saying why otherwise."""
    message = " ".join(str(text if text is not None else "").split())
    if not message:
        raise RefusedChange(f"the message is empty; allowed: 1 to {MAX_MESSAGE} characters")
    if len(message) > MAX_MESSAGE:
        raise RefusedChange(f"the message has {len(message)} characters; allowed: at most {MAX_MESSAGE}")
    return message


def new_attempt_limiter(clock=time.monotonic) -> AttemptLimiter:
    """The lab's wrong-token record with the desk's limits (``app.attempts``)."""
    return AttemptLimiter(MAX_ATTEMPTS, ADDRESS_ATTEMPTS, ATTEMPT_WINDOW_S, fresh_wait=FRESH_WAIT_S, clock=clock)


class _HubAttempts:
    """The hub's wrong-token record (``app.class_hub``, a proxy with worker processes) as an
    ``AttemptLimiter``."""

    def __init__(self, hub):
        self.hub = hub

    def begin(self, address, tab, age: float = float("inf")):
        return self.hub.begin_attempt(address, tab, age)

    def end(self, ticket, ok: bool) -> None:
        self.hub.end_attempt(ticket, ok)

    def forget_tab(self, tab) -> None:
        self.hub.forget_tab(tab)

    def left(self, address, tab) -> tuple[int, int]:
        return tuple(self.hub.attempts_left(address, tab))


def lockout_words(out) -> str:
    """A refusal of ``app.attempts`` in the students' words (it never quotes a token)."""
    if out.busy:
        return (
            f"other instructor tokens from {out.who} are being checked right now; try again in a moment "
            f"(allowed: {out.attempts} wrong tokens in {out.window:g} s)"
        )
    head = f"too many wrong instructor tokens from {out.who} ({out.attempts} in {out.window:g} s)"
    wait = math.ceil(out.seconds)
    if out.who != "this address":
        return f"{head}; allowed again in {wait:.0f} s"
    if out.young:
        return (
            f"{head}: a tab opened since then may try once, {out.fresh_wait:g} s after it opened; this tab "
            f"may try in {wait:.0f} s"
        )
    return (
        f"{head}; allowed again in {wait:.0f} s. A tab opened from now on may try once, "
        f"{out.fresh_wait:g} s after it opened"
    )


def _mask_css(handle) -> str:
    """CSS that masks ``handle``'s input; empty where its uuid cannot be known (the
    token then shows as typed: it is still cleared after every attempt)."""
    # viser labels an input with <label for=uuid> inside its row: mask the row's input.
    uuid = viser_compat.widget_uuid(handle)
    if uuid is None:
        return ""
    return (
        f'<style>div:has(> div > p > label[for="{uuid}"]) input '
        "{-webkit-text-security: disc; text-security: disc;}</style>"
    )


class _Tools:
    """The instructor widgets of one unlocked tab."""

    def __init__(self, desk: "InstructorDesk", gui, session):
        client = session.client
        self.count = gui.add_markdown(desk.count_text())
        self.overview = gui.add_markdown(desk.overview_text(session))
        self.require_name = gui.add_checkbox(
            REQUIRE_NAME_LABEL,
            desk.name_required(),
            hint="Tabs without a name then see a notice; their rows say (no name)",
        )
        self.csv = gui.add_button(CSV_LABEL, hint="One line per tab and expected outcome")
        self.gradebook = gui.add_button_group(GRADEBOOK_LABEL, tuple(GRADEBOOKS))
        offered = desk.offered() or ["(no lessons)"]
        running = desk.default_lesson(session)
        self.lesson = gui.add_dropdown(
            "lesson to push", offered, initial_value=running if running in offered else offered[0]
        )
        self.lesson_title = gui.add_markdown(desk.title_of(self.lesson.value))
        self.running = running  # the lesson the tab ran at the last overview refresh
        self.push = gui.add_button(PUSH_LABEL, hint="Every tab starts this lesson from t = 0")
        self.result = gui.add_markdown("", visible=False)
        self.control = gui.add_dropdown(CONTROL_FIELD, tuple(control_choices()))
        self.reason = gui.add_text(
            REASON_FIELD, "", hint="Shown with the lock in every tab, e.g. “watch the demo first”"
        )
        self.lock = gui.add_button_group(LOCK_LABEL, tuple(LOCK_CHOICES))
        self.overrides = gui.add_markdown(desk.overrides_text())
        self.message = gui.add_text(f"message (≤ {MAX_MESSAGE} characters)", "")
        self.send = gui.add_button(BROADCAST_LABEL)
        self.push.on_click(guarded(client, lambda: desk.push_lesson(session, self.lesson.value)))
        self.csv.on_click(guarded(client, lambda: desk.send_results(session)))
        self.gradebook.on_click(
            lambda event: guarded(client, lambda: desk.send_gradebook(session, event.target.value))(event)
        )
        self.lesson.on_update(lambda _event: setattr(self.lesson_title, "content", desk.title_of(self.lesson.value)))
        self.lock.on_click(
            lambda event: guarded(
                client,
                lambda: desk.set_control(
                    session,
                    control_choices().get(self.control.value, self.control.value),
                    LOCK_CHOICES.get(event.target.value, "?"),
                    self.reason.value,
                ),
            )(event)
        )

        @self.require_name.on_update
        def _(event) -> None:
            if event.client is None:
                return  # set from Python: another instructor's tab changed it
            try:
                desk.set_name_required(session, bool(self.require_name.value))
            except RefusedChange as exc:
                notify(client, NOT_APPLIED, exc)
                self.require_name.value = desk.name_required()

        self.send.on_click(guarded(client, lambda: self._send(desk, session)))
        # last: the tools above work while these are built (they read the lesson files)
        with gui.add_folder("Fault diagnosis: the monitor, mystery faults", expand_by_default=False):
            self.diagnosis = DiagnosisTools(desk.diagnosis, gui, session)

    def _send(self, desk, session) -> None:
        n = desk.broadcast(session, self.message.value)
        self.message.value = ""
        notify(session.client, "Message sent", f"to {n} tab(s)", color=None, seconds=4.0)


class InstructorDesk:
    """Token, class-wide control overrides, and the instructor actions of one lab.

    Parameters
    ----------
    token : str, optional
        The instructor token (default: :func:`new_token`).
    sessions : callable
        Returns the lab's live sessions (each with ``.client`` and ``.view.lesson``).
    clients : callable
        Returns ``{client_id: ClientHandle}`` of every connected tab (also those turned
        away because the lab is full): the broadcast reaches them all.
    turned_away : callable, optional
        Returns how many tabs found the lab full so far.
    clock : callable
        Monotonic seconds, for the attempt limit (tests pass a fake one).
    lesson_dir : path
        The folder whose lessons may be pushed (the lab's ``--lessons``, default the
        shipped ones).
    """

    def __init__(
        self,
        token: str | None = None,
        *,
        sessions,
        clients,
        turned_away=lambda: 0,
        clock=time.monotonic,
        lesson_dir=LESSON_DIR,
        hub=None,
        worker: int = 0,
        course=None,
    ):
        self._token = check_token_format(token) if token is not None else new_token()
        self.lesson_dir = lesson_dir
        self.sessions, self.clients, self.turned_away, self.clock = sessions, clients, turned_away, clock
        self._lock = threading.Lock()
        self._overrides: dict[str, str] = {}
        self._reasons: dict[str, str] = {}  # control -> the reason of the instructor's lock ("" = none)
        self._name_required = False
        # hardening: wrong tokens per tab and per client address (app.attempts); with worker
        # processes the parent's hub keeps it, one record for them all
        self.attempts = new_attempt_limiter(clock) if hub is None else _HubAttempts(hub)
        self._opened: dict[int, float] = {}  # client_id -> when the tab connected (clock)
        # app.class_hub: the other worker processes of the lab (None: this process is the lab)
        self.hub, self.worker = hub, worker
        # app.classroom.course_link: the course's class service on JupyterHub (None: no course)
        self.course = course
        self.pushed = None  # the lesson another process (or the class desk) pushed last
        self._others: tuple[list, int] = ([], 0)  # their rows and tab count, as of the last beat
        self._seq = 0  # the last action of another worker carried out here
        self._tools: dict[int, tuple] = {}  # id(session) -> (session, _Tools)
        self.own_dir = None if same_folder(lesson_dir, LESSON_DIR) else lesson_dir
        self.diagnosis = DiagnosisDesk(self)  # the health monitor's visibility and mystery fault rounds

    @property
    def token(self) -> str:
        """For the terminal that started the lab only; never sent to a tab."""
        return self._token

    # ------------------------------------------------------------------ token
    def check_token(self, session, entered) -> bool:
        """Compare ``entered`` with the token (constant time); True unlocks ``session``.

        Raises RefusedChange, without comparing, while the tab or its address is locked
        out (``app.attempts``, :func:`lockout_words`).
        """
        if self._compare(session.client, session, entered):
            session.instructor = True
            return True
        return False

    def _keys(self, client, owner) -> tuple:
        """Whose attempts these are: (the tab's address, the tab). The address survives
        reconnects; the tab is the connection (its worker and client id). A headless
        session (tests) is its own address and tab."""
        if client is None:
            return f"headless {id(owner)}", f"headless {id(owner)}"
        return viser_compat.client_address(client) or "an unknown address", self._tab_key(client)

    def _tab_key(self, client) -> str:
        return f"{self.worker}.{client.client_id}"

    def _age(self, client) -> float:
        opened = self._opened.get(getattr(client, "client_id", None))
        return float("inf") if opened is None else self.clock() - opened

    def _compare(self, client, owner, entered) -> bool:
        address, tab = self._keys(client, owner)
        ticket, out = self.attempts.begin(address, tab, self._age(client))
        if out is not None:
            raise RefusedChange(lockout_words(out))
        ok = False
        try:
            text = entered if isinstance(entered, str) else ""
            ok = len(text) <= MAX_TOKEN_CHARS and hmac.compare_digest(text.encode("utf-8"), self._token.encode("utf-8"))
        finally:
            self.attempts.end(ticket, ok)  # reserved before, counted now: parallel guesses stay within the limits
        if not ok:
            LOG.warning("a wrong instructor token from %s (tab %s)", address, tab)
        return ok

    def attempts_left(self, session) -> int:
        """Wrong tokens ``session``'s tab may still enter this minute (its own and its address's limit)."""
        return max(0, min(self.attempts.left(*self._keys(session.client, session))))

    def address_attempts_left(self, session) -> int:
        """Wrong tokens all the tabs of ``session``'s address may still enter this minute."""
        return max(0, self.attempts.left(*self._keys(session.client, session))[1])

    def tab_opened(self, client) -> None:
        """A tab connected (``Lab``): its age decides its one try while its address is locked out."""
        with self._lock:
            self._opened[client.client_id] = self.clock()

    def tab_closed(self, client) -> None:
        """A tab closed: its own record goes (its address keeps its own)."""
        with self._lock:
            self._opened.pop(client.client_id, None)
        self.attempts.forget_tab(self._tab_key(client))

    def _require(self, session, action: str) -> None:
        if not getattr(session, "instructor", False):
            raise NotInstructor(action)

    # ------------------------------------------------------------------ actions
    def push_lesson(self, session, name: str) -> int:
        """Load lesson ``name`` and install it in every session; returns how many took it.

        A lesson that does not load changes nobody: its error card shows in the
        instructor's tab, and RefusedChange says why.
        """
        self._require(session, "pushing a lesson")
        tools = self._tools.get(id(session), (None, None))[1]
        entry = next((e for e in catalog(self.own_dir) if e.name == name), None)
        if entry is None:  # a name, never a path: the server reads only the lesson folders
            raise RefusedChange(f"lesson {name!r} is not in the lesson folder; allowed: {', '.join(self.offered())}")
        try:
            lesson = load_lesson(entry.path, self.lesson_dir)
        except Exception as exc:  # LessonError, or a loader bug: a card either way, never a dead tab
            if not isinstance(exc, LessonError):
                session.log.exception("loading lesson %r to push it failed", name)
            if tools is not None:
                tools.result.content = error_card(name, exc)
                tools.result.visible = True
            raise RefusedChange(f"lesson {name!r} not pushed, no session changed: {for_students(exc)}") from None
        done, failed = self._install_here(lesson)
        self._share(("push", name))
        if tools is not None:
            others = f" here, and sent to the lab's other {self._others[1]} tab(s)" if self._others[1] else ""
            tools.result.content = f"Pushed **{safe_markdown(lesson.name)}** to {done} session(s){others}" + (
                f"; {failed} refused it (their tabs show why)." if failed else "."
            )
            tools.result.visible = True
        return done

    def _install_here(self, lesson) -> tuple[int, int]:
        """Install ``lesson`` in this process's sessions: (how many took it, how many refused)."""
        done, failed = 0, 0
        for s in self.sessions():
            panel = getattr(s.view, "lesson", None) if s.view is not None else None
            if panel is None:
                continue  # a tab still being built starts as the lab was started
            if panel.install(lesson):
                done += 1
                notify(s.client, "New lesson", f"Your instructor started “{lesson.title}”.", color=None)
            else:
                failed += 1
        return done, failed

    def set_control(self, session, name: str, state, reason: str = "") -> None:
        """Lock (``"locked"``), unlock (``"unlocked"``) or release (None) control ``name``
        for every session, now and for every lesson loaded later; a lock carries
        ``reason`` (``check_reason``) to every tab, also those opened later."""
        self._require(session, "locking a control")
        if name not in CONTROL_NAMES:
            raise RefusedChange(f"unknown control {name!r}; allowed: {', '.join(control_choices())}")
        if state not in ("locked", "unlocked", None):
            raise RefusedChange(f"unknown lock state {state!r}; allowed: lock, unlock, as the lesson says")
        reason = check_reason(reason) if state == "locked" else ""
        self._set_control_here(name, state, reason)
        self._share(("control", name, state, reason))

    def _set_control_here(self, name: str, state, reason: str = "") -> None:
        with self._lock:
            if state is None:
                self._overrides.pop(name, None)
            else:
                self._overrides[name] = state
            if state == "locked" and reason:
                self._reasons[name] = reason
            else:
                self._reasons.pop(name, None)
        what = {"locked": "locked", "unlocked": "unlocked", None: "gave back to the lesson"}[state]
        why = f" — {reason}" if reason else ""
        for s in self.sessions():
            panel = getattr(s.view, "lesson", None) if s.view is not None else None
            if panel is not None:
                panel.apply_controls()
                notify(
                    s.client, "Controls changed", f"Your instructor {what}: {CONTROL_LABELS[name]}{why}.", color=None
                )
        self._refresh_tools()

    def set_name_required(self, session, on: bool) -> None:
        """Require (or no longer require) a display name from every student."""
        self._require(session, "requiring names")
        self._require_name_here(bool(on))
        self._share(("require_name", bool(on)))

    def _require_name_here(self, on: bool) -> None:
        with self._lock:
            changed, self._name_required = self._name_required != on, on
        for s in self.sessions():
            field = getattr(s, "name_field", None)
            if field is None:
                continue
            field.refresh()
            if changed and on and not s.display_name:
                notify(
                    s.client,
                    "Your instructor asks for your name",
                    "Type it in “your name” at the top of the controls.",
                    color="blue",
                    seconds=12.0,
                )
        self._refresh_tools()

    def name_required(self) -> bool:
        return self._name_required

    def broadcast(self, session, text) -> int:
        """Show ``text`` (one line, 1 to ``MAX_MESSAGE`` characters) in every tab; returns
        how many tabs it went to."""
        self._require(session, "broadcasting")
        message = check_message(text)
        n = self._broadcast_here(message)
        self._share(("broadcast", message))
        return n + self._others[1]

    def _broadcast_here(self, message: str) -> int:
        clients = list(self.clients().values())
        for client in clients:
            notify(client, "Message from your instructor", message, color="blue", seconds=20.0)
        for s in self.sessions():  # it stays in each tab's message area until dismissed
            inbox = getattr(s, "inbox", None)
            if inbox is not None:
                inbox.add(message)
        return len(clients)

    def send_results(self, session) -> int:
        """Send the class's results (``class_overview.results_csv``) to the instructor's
        tab as a download; returns its size in bytes."""
        self._require(session, "downloading the class's results")
        data = results_csv(self.class_rows(session), self.name_required())
        if session.client is not None:
            session.client.send_file_download(CSV_NAME, data, save_immediately=True)
        return len(data)

    def send_gradebook(self, session, lms: str) -> int:
        """Send the class's scores as ``lms``'s gradebook import file (``app.classroom.gradebook``:
        one line per named student, one column per lesson and mystery round); returns its size."""
        from . import gradebook

        self._require(session, "downloading the gradebook file")
        if lms not in GRADEBOOKS:
            raise RefusedChange(f"gradebook {str(lms)[:40]!r}; allowed: {', '.join(GRADEBOOKS)}")
        data = getattr(gradebook, GRADEBOOKS[lms])(self.class_rows(session))
        if session.client is not None:
            session.client.send_file_download(f"class_{lms.lower()}_gradebook.csv", data, save_immediately=True)
        return len(data)

    # ------------------------------------------------------------------ the class
    def offered(self) -> list[str]:
        """The names of the lessons that may be pushed (the lab's folders, own ones first)."""
        return [e.name for e in catalog(self.own_dir)]

    def title_of(self, name: str) -> str:
        entry = next((e for e in catalog(self.own_dir) if e.name == name), None)
        return "" if entry is None else f"*{safe_markdown(entry.group)}:* {safe_markdown(entry.title)}"

    @staticmethod
    def default_lesson(session) -> str | None:
        """The lesson ``session`` runs now (the instructor pushes it most often)."""
        lesson = session.inputs.snapshot().lesson if session is not None else None
        return None if lesson is None else lesson.name

    def class_rows(self, viewer=None) -> list[Row]:
        """One overview row per connected tab, in the order they connected (this process's
        first, then those of the lab's other worker processes as of the last beat)."""
        return self._rows_here(viewer) + list(self._others[0])

    def tab_name(self, s) -> str:
        """``s``'s id in the overview ("tab 3"; "tab W.N" with worker processes): also the
        name its mystery fault is drawn for."""
        client_id = getattr(s.client, "client_id", None)
        tab = f"tab {client_id}" if client_id is not None else f"session {id(s) % 10000}"
        if self.hub is not None:  # tab numbers start at 0 in every worker process
            tab = f"tab {self.worker}.{client_id}" if client_id is not None else tab
        if self.course is not None:  # one class of many labs: whose tab (and each student's own draw)
            tab = f"{self.course.user} {tab}"
        return tab

    def _rows_here(self, viewer=None) -> list[Row]:
        rows = []
        for s in self.sessions():
            panel = getattr(s.view, "lesson", None) if s.view is not None else None
            rows.append(
                Row(
                    self.tab_name(s),
                    getattr(panel, "report", None),
                    s is viewer,
                    getattr(s, "display_name", ""),
                    self.diagnosis.result_of(s),
                )
            )
        return rows

    def overview_text(self, viewer=None) -> str:
        rows = self.class_rows(viewer)
        mystery = round_markdown(rows, self.name_required())
        return (
            "**Class overview**\n\n"
            + overview_markdown(rows, self.name_required())
            + (f"\n\n{mystery}" if mystery else "")
        )

    def _refresh_overview(self, session, tools) -> None:
        """One refresh of ``session``'s overview: at 1 Hz on the loop thread (a hook of
        its lesson panel), reading every tab's last ``report``; sent only when it changed."""
        try:
            text = self.overview_text(session)
            if tools.overview.content != text:
                tools.overview.content = text
            running = self.default_lesson(session)
            if running != tools.running and running in tools.lesson.options:
                # The instructor's own tab moved to another lesson: "lesson to push" follows
                # (a choice made in the dropdown meanwhile stands until then).
                tools.lesson.value = running
                tools.lesson_title.content = self.title_of(running)
            tools.running = running
        except RuntimeError:  # the tab closed meanwhile; its disconnect forgets it
            pass

    def build_name(self, gui, session) -> NameField:
        """The display-name field of ``session``'s tab, where the caller's container is."""
        session.name_field = NameField(gui, session, required=self.name_required)
        return session.name_field

    def build_inbox(self, gui, session) -> Inbox:
        """The message area of ``session``'s tab, where the caller's container is."""
        session.inbox = Inbox(gui)  # the session carries it: a broadcast finds it there
        return session.inbox

    # ------------------------------------------------------------------ state shown
    def overrides_now(self) -> dict[str, str]:
        """The class-wide ``{control: "locked" | "unlocked"}`` (a copy)."""
        with self._lock:
            return dict(self._overrides)

    def lock_reasons(self) -> dict[str, str]:
        """``{control: reason}`` of the instructor's locks that have one (a copy)."""
        with self._lock:
            return dict(self._reasons)

    def count_text(self) -> str:
        n, away = len(self.sessions()) + len(self._others[0]), self.turned_away()
        full = f" · {away} tab(s) found the lab full" if away else ""
        return f"**{n} session(s) connected**{full}"

    def overrides_text(self) -> str:
        ov, reasons = self.overrides_now(), self.lock_reasons()
        if not ov:
            return "*Every control as each session's lesson says.*"
        return "For every session: " + "; ".join(
            f"{CONTROL_LABELS[name]} **{ov[name]}**" + (f" — {safe_markdown(reasons[name])}" if name in reasons else "")
            for name in CONTROL_NAMES
            if name in ov
        )

    def sessions_changed(self) -> None:
        """A tab connected or left: refresh the counts (and forget closed tabs).

        A tab closed is one whose session was closed (``Session.close``), not one missing
        from ``sessions()``: a tab may unlock its tools while its session is still being
        built, before the lab lists it; forgotten then, its count stayed "0 session(s)"
        for good (``soak_reliability.sessions_now`` waited for it in vain, 1 run in 4)."""
        with self._lock:
            for key in [k for k, (s, _) in self._tools.items() if getattr(s, "closed", False)]:
                del self._tools[key]
        self._refresh_tools()
        self.diagnosis.join()  # a tab built during a mystery fault round gets its draw

    def _refresh_tools(self) -> None:
        count, overrides, required = self.count_text(), self.overrides_text(), self.name_required()
        with self._lock:
            tools = [t for _, t in self._tools.values()]
        for t in tools:
            try:
                t.count.content = count
                t.overrides.content = overrides
                if t.require_name.value != required:  # another instructor's tab changed it
                    t.require_name.value = required
            except RuntimeError:  # the tab closed meanwhile; its disconnect forgets it
                pass

    # ------------------------------------------------------------------ worker processes
    def _share(self, action: tuple) -> None:
        """Hand an action done here to the lab's other worker processes (``app.class_hub``)."""
        if self.hub is not None:
            self.hub.post(self.worker, action)

    def beat(self) -> None:
        """Once a beat of a worker process or a course's lab (``Lab``'s class beat, off the
        loop thread): publish this process's rows, read the others', and carry out the
        actions their instructors' tabs -- or the course's class desk -- did since the last beat."""
        if self.course is None and self.hub is None:
            return
        rows, tabs = self._rows_here(), len(self.clients())
        if self.course is not None:
            self.course.publish(rows, tabs)
            self._carry_out_all(self.course.take_actions(), "the class desk's")
        if self.hub is None:
            return
        self.hub.publish(self.worker, rows, tabs)
        others = self.hub.others(self.worker)
        seq, actions = self.hub.actions(self.worker, self._seq)
        changed = others[1] != self._others[1] or len(others[0]) != len(self._others[0])
        self._others, self._seq = (list(others[0]), int(others[1])), seq
        self._carry_out_all(actions, "another worker's")
        if changed:
            self._refresh_tools()

    def _carry_out_all(self, actions, whose: str) -> None:
        for action in actions:
            try:
                self._carry_out(action)
            except Exception:  # one bad action must not stop the others (or the beat)
                LOG.exception("carrying out %s instructor action %r failed", whose, action[:1])

    def lesson_for_new_tab(self):
        """The lesson a tab built now starts in, beyond the lab's own ``--lesson``: in a course,
        the one the class desk pushed last (a student who opens the lab after the push, or
        whose lab started again, joins the class where it is); None otherwise."""
        return self.pushed if self.course is not None else None

    def _carry_out(self, action: tuple) -> None:
        kind = action[0]
        if kind == "push":
            entry = next((e for e in catalog(self.own_dir) if e.name == action[1]), None)
            if entry is not None:  # the worker that posted it loaded it: the same folders here
                lesson = load_lesson(entry.path, self.lesson_dir)
                self.pushed = lesson
                self._install_here(lesson)
        elif kind == "control" and action[1] in CONTROL_NAMES and action[2] in ("locked", "unlocked", None):
            reason = check_reason(action[3]) if len(action) > 3 and action[2] == "locked" else ""
            self._set_control_here(action[1], action[2], reason)
        elif kind == "require_name":
            self._require_name_here(bool(action[1]))
        elif kind == "broadcast":
            self._broadcast_here(" ".join(str(action[1]).split())[:MAX_MESSAGE])
        elif kind == "diagnosis":
            self.diagnosis.carry_out(action[1:])

    # ------------------------------------------------------------------ per tab
    def build_folder(self, gui, session) -> None:
        """The instructor's folder of one tab (in its "Instructor" tab: one click away): a
        token field and "unlock", nothing more until the token is entered."""
        client = session.client
        with gui.add_folder("Instructor tools") as folder:
            field = gui.add_text(TOKEN_FIELD, "", hint="Printed by uotcs-lab when it started")
            mask = gui.add_html(_mask_css(field))
            unlock = gui.add_button(UNLOCK_LABEL)

        unlocked = threading.Lock()  # the tools are made once, however many clicks (or grants) arrive

        def open_tools() -> None:
            if not unlocked.acquire(blocking=False):
                return
            for h in (field, mask, unlock):
                h.remove()
            with folder:
                tools = _Tools(self, gui, session)
            with self._lock:
                self._tools[id(session)] = (session, tools)
            self._refresh_tools()  # a count drawn before this tab's session was listed is drawn again
            panel = getattr(session.view, "lesson", None) if session.view is not None else None
            if panel is not None:  # the loop's 1 Hz beat of this tab refreshes its overview
                panel.every_second.append(lambda: self._refresh_overview(session, tools))
            notify(
                client,
                "Instructor tools unlocked",
                "This tab can now push lessons, lock controls and broadcast to every session.",
                color="green",
                seconds=5.0,
            )

        def _(_event) -> None:
            if session.instructor:
                return  # a second click on its way while the first one unlocked
            entered = field.value
            field.value = ""  # the token does not stay in the page (or in the server's copy)
            try:
                ok = self.check_token(session, entered)
            except RefusedChange as exc:
                notify(client, NOT_APPLIED, exc)
                return
            if not ok:
                notify(client, NOT_APPLIED, self._wrong_words(session.client, session))
                return
            open_tools()

        session.open_instructor_tools = open_tools  # grant(): a queued tab that entered the token
        unlock.on_click(_)

    def _wrong_words(self, client, owner) -> str:
        left = max(0, min(self.attempts.left(*self._keys(client, owner))))
        return f"wrong instructor token; {left} attempt(s) left in this minute. Allowed: the token uotcs-lab printed"

    def grant(self, session) -> None:
        """Unlock ``session``'s tools without asking again: its tab entered the right token
        while it waited in the queue (``build_queue_folder``)."""
        session.instructor = True
        open_tools = getattr(session, "open_instructor_tools", None)
        if open_tools is not None:
            open_tools()

    def build_queue_folder(self, client, admit):
        """The instructor's way into a full lab, under a queued tab's notice: the token
        field and a button. The right token calls ``admit()`` (``Lab``: a place now, the
        session built with the tools unlocked), which returns None or why it could not;
        the same limits as every tab's field apply. Returns the folder (removed on admission)."""
        gui = client.gui
        with gui.add_folder("Instructor", expand_by_default=False) as folder:
            field = gui.add_text(
                TOKEN_FIELD,
                "",
                hint="Printed by uotcs-lab when it started: the instructor's tab takes a place kept for it",
            )
            gui.add_html(_mask_css(field))
            button = gui.add_button(QUEUE_UNLOCK_LABEL)
        busy = threading.Lock()

        def _(_event) -> None:
            if not busy.acquire(blocking=False):
                return  # a click while the last one is being admitted
            try:
                entered = field.value
                field.value = ""  # the token does not stay in the page (or in the server's copy)
                try:
                    ok = self._compare(client, None, entered)
                except RefusedChange as exc:
                    notify(client, NOT_APPLIED, exc)
                    return
                if not ok:
                    notify(client, NOT_APPLIED, self._wrong_words(client, None))
                    return
                why = admit()
                if why is not None:
                    notify(client, NOT_APPLIED, why)
            finally:
                busy.release()

        button.on_click(_)
        return folder
