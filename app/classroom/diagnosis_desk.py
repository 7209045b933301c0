"""The instructor's side of fault diagnosis (issue 27, items 3-4): the monitor, and mystery fault rounds.

:class:`DiagnosisDesk` (one per lab process: ``InstructorDesk.diagnosis``) holds

* whether the health monitor is **hidden** from the students (class-wide, so that they
  diagnose from the plots first; tabs opened later too);
* the class's **mystery fault round**: an ``Assignment`` (``uotcs_core.experiments.mystery``)
  handed out by an instructor's tab. Each student's tab draws its own hidden fault from it
  (seeded by the round's seed and the tab's name, the overview's "tab W.N"), installs the
  assignment's lesson and flies the fault hidden on its rig (``StudentInputs.set_hidden_faults``:
  a studio fault on the rig's ``RigState``, as a flown test's); a tab that opens later joins.
  The truth is revealed to a tab when it submits its diagnosis, or to all by the instructor.

Each tab's part is a :class:`TabRound` (``Session.mystery``): the draw stays in it, on the
server -- no widget, hint, markdown, notification or scene node holds it before it is
revealed (``TabRound.truth`` is None until then, and only ``hidden_faults`` goes to the
rig). Its :class:`~app.class_overview.RoundResult` travels in the tab's overview row, so
the class overview and its CSV score every tab, in every worker process.

With ``uotcs-lab --workers N`` the instructor's actions reach the other processes as the
desk's other actions do (``ClassHub.post``): ``("diagnosis", "monitor", hidden)``,
``("diagnosis", "start", fields)``, ``("diagnosis", "reveal", round)`` and
``("diagnosis", "end", round)``, each checked again where it is carried out.
"""

from __future__ import annotations

import secrets
import threading
import time

from uotcs_core.experiments.lessons import LessonError, load_lesson
from uotcs_core.experiments.mystery import FAULT_NAMES, Assignment, Diagnosis, MysteryError, score

from .overview import RoundResult, round_csv, round_markdown
from .lesson_catalog import catalog
from ..live.limits import RefusedChange
from ..logs import LOG
from ..notify import NOT_APPLIED, notify
from ..panels.common import guarded
from ..safe_markdown import safe_markdown

__all__ = [
    "DiagnosisDesk",
    "DiagnosisTools",
    "TabRound",
    "HIDE_MONITOR_LABEL",
    "HAND_OUT_LABEL",
    "REVEAL_LABEL",
    "END_LABEL",
    "ROUND_CSV_LABEL",
    "ROUND_CSV_NAME",
    "ROUND_LESSON_FIELD",
    "SEED_FIELD",
    "ONSET_FIELDS",
]

HIDE_MONITOR_LABEL = "hide the health monitor from students"
HAND_OUT_LABEL = "hand out mystery faults"
REVEAL_LABEL = "reveal the truth in every tab"
END_LABEL = "end the round"
ROUND_CSV_LABEL = "download the round's diagnoses (CSV)"
ROUND_CSV_NAME = "mystery_round.csv"
ROUND_LESSON_FIELD = "mystery lesson"
SEED_FIELD = "seed (each tab's draw follows from it)"
ONSET_FIELDS = ("onset from (s)", "onset to (s)")
NO_MYSTERY_LESSON = "(no lesson with a [mystery] table)"


class TabRound:
    """One tab's part in a round: the assignment, the tab's hidden draw, the diagnosis it
    submits and its score. Thread-safe; the draw leaves only through ``hidden_faults``
    (to the rig) and, once revealed, ``truth``."""

    def __init__(self, assignment: Assignment, draw, source: str = "class"):
        self.assignment, self.source = assignment, source
        self._draw = draw
        self._lock = threading.Lock()
        self.answer: Diagnosis | None = None
        self.score = None
        self.revealed = False
        self.ended = False

    @property
    def round(self) -> str:
        return self.assignment.round

    def hidden_faults(self) -> tuple:
        """The studio faults the rig flies (for ``StudentInputs.set_hidden_faults`` only)."""
        return self._draw.faults()

    @property
    def truth(self):
        """The draw once revealed, else None."""
        return self._draw if self.revealed else None

    def submit(self, answer: Diagnosis):
        """Score ``answer`` and reveal the truth; one diagnosis per tab and round."""
        with self._lock:
            if self.ended:
                raise RefusedChange("this mystery fault round has ended; allowed: a diagnosis while a round runs")
            if self.answer is not None:
                raise RefusedChange(
                    f"this tab has submitted its diagnosis already ({self.answer.words()}); "
                    "allowed: one diagnosis per round"
                )
            if self.revealed:
                raise RefusedChange("the truth of this round has been revealed; allowed: a diagnosis before the reveal")
            self.answer, self.score = answer, score(self._draw, answer)
            self.revealed = True
            return self.score

    def reveal(self) -> None:
        self.revealed = True

    def result(self) -> RoundResult:
        with self._lock:
            return RoundResult(self.round, self.answer, self.score, self.truth, self.ended)


class DiagnosisDesk:
    """The monitor switch and the mystery fault round of one lab process (module docstring).

    ``desk``: the lab's ``InstructorDesk`` (its sessions, tab names, hub, lesson folders)."""

    def __init__(self, desk):
        self.desk = desk
        self._lock = threading.Lock()
        self.monitor_hidden = False
        self.assignment: Assignment | None = None  # the class round running now
        self._lesson = None  # the round's lesson, loaded once per round
        self._tools: list = []  # DiagnosisTools of this process's unlocked tabs

    # ------------------------------------------------------------------ the monitor
    def set_monitor_hidden(self, session, hidden: bool) -> None:
        self.desk._require(session, "hiding the health monitor")
        self._monitor_here(bool(hidden))
        self.desk._share(("diagnosis", "monitor", bool(hidden)))

    def _monitor_here(self, hidden: bool) -> None:
        with self._lock:
            changed, self.monitor_hidden = self.monitor_hidden != hidden, hidden
        if not changed:
            return
        words = (
            "has hidden the health monitor: diagnose from the plots first"
            if hidden
            else "shows the health monitor again (Diagnose tab)"
        )
        for s in self._students():
            notify(s.client, "Health monitor", f"Your instructor {words}.", color="blue", seconds=8.0)
        self._refresh_tools()

    # ------------------------------------------------------------------ a round
    def offered_lessons(self) -> dict[str, Assignment]:
        """The lessons of the lab's folders with a ``[mystery]`` table: name -> its set."""
        out = {}
        for entry in catalog(self.desk.own_dir):
            lesson = self._load(entry.name)
            if lesson is not None and lesson.mystery is not None:
                out[entry.name] = lesson.mystery
        return out

    def _load(self, name):
        """Lesson ``name`` of the lab's folders, or None (not there, or it does not load)."""
        entry = next((e for e in catalog(self.desk.own_dir) if e.name == name), None)
        if entry is None:
            return None
        try:
            return load_lesson(entry.path, self.desk.lesson_dir)
        except LessonError:
            return None

    def hand_out(self, session, lesson: str, faults, onset_s, seed) -> int:
        """Start a round from ``lesson``'s ``[mystery]`` set, narrowed to ``faults``, with
        onsets in ``onset_s`` and ``seed``; returns how many tabs of this process got a
        draw. Every value is checked (RefusedChange naming it and what is allowed)."""
        self.desk._require(session, "handing out mystery faults")
        found = self._load(lesson) if isinstance(lesson, str) else None
        if found is None or found.mystery is None:
            offered = self.offered_lessons()
            raise RefusedChange(
                f"lesson {lesson!r} has no [mystery] table here; allowed: "
                f"{', '.join(offered) or 'none (add a [mystery] table to a lesson)'}"
            )
        base = found.mystery
        if isinstance(seed, float) and seed.is_integer():
            seed = int(seed)
        try:
            assignment = Assignment.checked(
                list(faults),
                tuple(onset_s),
                base.sizes,
                seed,
                lesson,
                f"{time.strftime('%H:%M:%S')} #{secrets.token_hex(2)}",
            )
        except MysteryError as exc:
            raise RefusedChange(str(exc)) from None
        n = self._start_here(assignment)
        self.desk._share(("diagnosis", "start", _fields(assignment)))
        return n

    def _start_here(self, assignment: Assignment) -> int:
        lesson = self._load(assignment.lesson)
        if lesson is None:  # another worker's folders are the same: a file changed meanwhile
            LOG.warning(
                "the mystery round's lesson %r does not load here; the round goes on without it", assignment.lesson
            )
        with self._lock:
            self.assignment, self._lesson = assignment, lesson
        n = sum(self._give(s, assignment, lesson) for s in self._students())
        self._refresh_tools()
        return n

    def _give(self, s, assignment: Assignment, lesson) -> bool:
        """Give session ``s`` its draw of ``assignment`` (once); True if it got one now."""
        current = getattr(s, "mystery", None)
        if current is not None and current.source == "class" and current.round == assignment.round:
            return False
        draw = assignment.draw(self.desk.tab_name(s))
        s.mystery = TabRound(assignment, draw)
        panel = getattr(s.view, "lesson", None) if s.view is not None else None
        if lesson is not None and panel is not None:
            panel.install(lesson)
        s.inputs.set_hidden_faults(s.mystery.hidden_faults())
        notify(
            s.client,
            "A mystery fault round",
            "Your instructor handed out mystery faults: from now on your rig may "
            "have one hidden fault (or none). Fly it, read the plots, then give your diagnosis in the Diagnose tab.",
            color="blue",
            seconds=15.0,
        )
        return True

    def join(self) -> None:
        """Tabs built since the round started get their draw; closed tabs' tools go
        (``InstructorDesk.sessions_changed``)."""
        with self._lock:
            self._tools = [t for t in self._tools if not getattr(t.session, "closed", False)]
            assignment, lesson = self.assignment, self._lesson
        if assignment is None:
            return
        for s in self._students():
            self._give(s, assignment, lesson)

    def reveal(self, session) -> None:
        self.desk._require(session, "revealing the mystery faults")
        round_ = self._current("reveal")
        self._reveal_here(round_)
        self.desk._share(("diagnosis", "reveal", round_))

    def _reveal_here(self, round_: str) -> None:
        for s in self._in_round(round_):
            s.mystery.reveal()
            notify(
                s.client,
                "The mystery fault is revealed",
                "Your instructor revealed what your rig had: see the Diagnose tab.",
                color="blue",
                seconds=10.0,
            )
        self._refresh_tools()

    def end(self, session) -> None:
        self.desk._require(session, "ending the mystery fault round")
        round_ = self._current("end")
        self._end_here(round_)
        self.desk._share(("diagnosis", "end", round_))

    def _end_here(self, round_: str) -> None:
        with self._lock:
            if self.assignment is not None and self.assignment.round == round_:
                self.assignment, self._lesson = None, None
        for s in self._in_round(round_):
            s.mystery.ended = True
            s.mystery.reveal()
            s.inputs.set_hidden_faults(())
            notify(
                s.client,
                "The mystery fault round ended",
                "Your rig has no hidden fault any more.",
                color="blue",
                seconds=8.0,
            )
        self._refresh_tools()

    def _current(self, what: str) -> str:
        with self._lock:
            if self.assignment is None:
                raise RefusedChange(
                    f"no mystery fault round runs, nothing to {what}; allowed: “{HAND_OUT_LABEL}” first"
                )
            return self.assignment.round

    def _in_round(self, round_: str) -> list:
        return [
            s
            for s in self.desk.sessions()
            if getattr(s, "mystery", None) is not None and s.mystery.source == "class" and s.mystery.round == round_
        ]

    def _students(self) -> list:
        return [s for s in self.desk.sessions() if not getattr(s, "instructor", False)]

    # ------------------------------------------------------------------ what the overview reads
    @staticmethod
    def result_of(session) -> RoundResult | None:
        r = getattr(session, "mystery", None)
        return None if r is None or r.source != "class" else r.result()

    def send_results(self, session) -> int:
        """The round's diagnoses (``class_overview.round_csv``) to the instructor's tab."""
        self.desk._require(session, "downloading the round's diagnoses")
        data = round_csv(self.desk.class_rows(session), self.desk.name_required())
        if session.client is not None:
            session.client.send_file_download(ROUND_CSV_NAME, data, save_immediately=True)
        return len(data)

    def status_text(self) -> str:
        with self._lock:
            a, hidden = self.assignment, self.monitor_hidden
        monitor = "hidden from the students" if hidden else "shown to the students who turn it on"
        if a is None:
            return f"*No mystery fault round runs.* Health monitor: {monitor}."
        return (
            f"**Round {safe_markdown(a.round)}** from `{safe_markdown(a.lesson or '')}`: "
            f"{safe_markdown(a.words())}, seed {a.seed}. Health monitor: {monitor}."
        )

    # ------------------------------------------------------------------ other processes
    def carry_out(self, action: tuple) -> None:
        """An action another worker's instructor did (``InstructorDesk.beat``), checked again here."""
        what = action[0]
        if what == "monitor":
            self._monitor_here(bool(action[1]))
        elif what == "start":
            f = dict(action[1])
            self._start_here(
                Assignment.checked(f["faults"], f["onset_s"], f["sizes"], f["seed"], f["lesson"], f["round"])
            )
        elif what == "reveal" and isinstance(action[1], str):
            self._reveal_here(action[1])
        elif what == "end" and isinstance(action[1], str):
            self._end_here(action[1])

    # ------------------------------------------------------------------ the instructor's widgets
    def add_tools(self, tools) -> None:
        with self._lock:
            self._tools.append(tools)

    def _refresh_tools(self) -> None:
        with self._lock:
            tools = list(self._tools)
        text = self.status_text()
        for t in tools:
            t.refresh(text, self.monitor_hidden)


def _fields(a: Assignment) -> dict:
    return {
        "faults": list(a.faults),
        "onset_s": list(a.onset_s),
        "sizes": a.sizes,
        "seed": a.seed,
        "lesson": a.lesson,
        "round": a.round,
    }


class DiagnosisTools:
    """The diagnosis widgets of an unlocked instructor tab: the monitor switch, a round's
    hand-out (lesson, faults, onset range, seed), reveal, end, the round's CSV."""

    def __init__(self, ddesk: DiagnosisDesk, gui, session):
        client = session.client
        self.ddesk, self.session = ddesk, session
        self.hide = gui.add_checkbox(
            HIDE_MONITOR_LABEL,
            ddesk.monitor_hidden,
            hint="Students then diagnose from the plots; a revealed tab sees it again",
        )
        self.status = gui.add_markdown(ddesk.status_text())
        self.sets = ddesk.offered_lessons()
        names = list(self.sets) or [NO_MYSTERY_LESSON]
        self.lesson = gui.add_dropdown(
            ROUND_LESSON_FIELD,
            names,
            initial_value=names[0],
            hint="The lesson every tab flies, and its [mystery] table's set and sizes",
        )
        first = self.sets.get(names[0])
        self.faults = {name: gui.add_checkbox(name, first is None or name in first.faults) for name in FAULT_NAMES}
        lo, hi = first.onset_s if first is not None else (5.0, 20.0)
        self.onset = (
            gui.add_number(ONSET_FIELDS[0], lo, min=0.0, max=600.0, step=0.5),
            gui.add_number(ONSET_FIELDS[1], hi, min=0.0, max=600.0, step=0.5),
        )
        self.seed = gui.add_number(SEED_FIELD, secrets.randbelow(10_000), min=0, max=2**32 - 1, step=1)
        self.hand_out = gui.add_button(
            HAND_OUT_LABEL, hint="Every student's tab restarts the lesson with a hidden fault drawn for it (or none)"
        )
        self.reveal = gui.add_button(REVEAL_LABEL)
        self.end = gui.add_button(END_LABEL, hint="The hidden faults go; the results stay until the next round")
        self.csv = gui.add_button(ROUND_CSV_LABEL)

        @self.hide.on_update
        def _(event) -> None:
            if event.client is None:
                return  # set from Python: another instructor's tab changed it
            try:
                ddesk.set_monitor_hidden(session, bool(self.hide.value))
            except RefusedChange as exc:
                notify(client, NOT_APPLIED, exc)
                self.hide.value = ddesk.monitor_hidden

        @self.lesson.on_update
        def _(event) -> None:
            chosen = self.sets.get(self.lesson.value)
            if event.client is None or chosen is None:
                return
            for name, box in self.faults.items():
                box.value = name in chosen.faults
            self.onset[0].value, self.onset[1].value = chosen.onset_s

        self.hand_out.on_click(guarded(client, self._hand_out))
        self.reveal.on_click(guarded(client, lambda: ddesk.reveal(session)))
        self.end.on_click(guarded(client, lambda: ddesk.end(session)))
        self.csv.on_click(guarded(client, lambda: ddesk.send_results(session)))
        ddesk.add_tools(self)

    def _hand_out(self) -> None:
        faults = [name for name, box in self.faults.items() if box.value]
        if not faults:
            raise RefusedChange(f"no fault is ticked; allowed: one or more of {', '.join(FAULT_NAMES)}")
        n = self.ddesk.hand_out(
            self.session, self.lesson.value, faults, (self.onset[0].value, self.onset[1].value), self.seed.value
        )
        others = self.ddesk.desk._others[1]
        notify(
            self.session.client,
            "Mystery faults handed out",
            f"to {n} tab(s) here" + (f" and the lab's other {others} tab(s)" if others else ""),
            color=None,
            seconds=5.0,
        )

    def refresh(self, text: str, hidden: bool) -> None:
        try:
            if self.status.content != text:
                self.status.content = text
            if self.hide.value != hidden:
                self.hide.value = hidden
        except RuntimeError:  # the tab closed meanwhile
            pass
