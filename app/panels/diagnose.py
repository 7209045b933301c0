"""The tab's "Diagnose" tab: the health monitor, and a mystery fault round's diagnosis form.

**The monitor** (``uotcs_core.experiments.monitor``): a switch; when it is on, a chart of the
three joints' residuals in units of their alarm threshold (beyond ±1 is an alarm), the
verdict in ``diagnose``'s words, and the faulty part marked red on the 3D rig
(``HelicopterScene.show_marks``). It reads the run's log (``RunState.log``: what the
controller read and sent at each sample) and follows it once a second: the loop's lesson
beat calls :meth:`DiagnosePanel.tick`, which only decides and hands the work to the
long-work pool (``isolation.start_long``): the observer on the new rows (a few ms), and
``diagnose`` on the whole log when it is due (a fraction of a second, after an alarm).

It is not offered while the instructor hides it (``DiagnosisDesk.monitor_hidden``) or while
the tab's mystery fault is not yet revealed: its verdict would give the answer away.

**A mystery fault round** (``app.diagnosis_desk``): the round's set and onset range (what
every tab may have, never what this one has), a form -- component, kind, onset, size --
and, once submitted or revealed, the truth and the score. A lesson with a ``[mystery]``
table offers a practice round of the tab's own when no class round runs.
"""

from __future__ import annotations

import math
import secrets
import threading
import time

import numpy as np
import viser.uplot as up

from uotcs_core.experiments.monitor import LiveMonitor, log_of
from uotcs_core.experiments.mystery import COMPONENTS, KINDS, NO_FAULT, Assignment, Diagnosis, MysteryError

from ..live.chart_data import AxisRange, column_width, minmax_columns
from ..server.isolation import start_long
from ..live.limits import RefusedChange
from ..notify import notify
from ..safe_markdown import safe_markdown
from ..live.session import Session
from .common import guarded

__all__ = [
    "DiagnosePanel",
    "MONITOR_LABEL",
    "SUBMIT_LABEL",
    "PRACTICE_LABEL",
    "COMPONENT_FIELD",
    "KIND_FIELD",
    "ONSET_FIELD",
    "SIZE_FIELD",
    "CHART_TITLE",
    "HIDDEN_BY_INSTRUCTOR",
    "HIDDEN_UNTIL_REVEALED",
]

MONITOR_LABEL = "show the health monitor"
SUBMIT_LABEL = "submit my diagnosis"
PRACTICE_LABEL = "draw a practice mystery fault"
COMPONENT_FIELD = "faulty component"
KIND_FIELD = "kind of fault"
ONSET_FIELD = "onset (s into the run)"
SIZE_FIELD = "size (% thrust lost · N m s/rad friction · deg bias)"
CHART_TITLE = "residuals ÷ alarm threshold"
HIDDEN_BY_INSTRUCTOR = "*The health monitor is hidden by your instructor: diagnose from the plots first.*"
HIDDEN_UNTIL_REVEALED = (
    "*The health monitor is off until your mystery fault is revealed (submit your diagnosis, "
    "or wait for your instructor): its verdict would give the answer away.*"
)
INTRO = (
    "A model-based **health monitor** compares what the rig does with what its model says it should, "
    "joint by joint: the *residual* is the torque the model cannot explain. Beyond its threshold it raises "
    "an alarm, then names the faulty part, when it started and how big it is (docs/diagnosis.md)."
)
LEGEND = "*travel* purple, *elevation* blue, *pitch* green; dashed red: the alarm threshold (±1)"
COLUMNS = 80  # min/max columns of the chart (one every ~3 px of the panel)
_MIN_SPAN = 2.4  # the chart shows at least ±1.2 thresholds
_SERIES_STYLE = {"travel": "#9467bd", "elevation": "#1f6fb4", "pitch": "#2ca02c"}
_LIMIT_STYLE = {"stroke": "#d62728", "width": 1.0, "dash": (4.0, 4.0), "points": {"show": False}}
_HELPER: up.Series = {"label": "", "stroke": "rgba(0,0,0,0)", "width": 0.0, "points": {"show": False}}
_SCALES = {
    "x": up.Scale(time=False, auto=True),
    "y": {"auto": True, "range": {"min": {"pad": 0.0, "mode": 0}, "max": {"pad": 0.0, "mode": 0}}},
}
_AXES = (
    {
        "label": "time (s)",
        "size": 26,
        "labelSize": 16,
        "labelGap": 0,
        "font": "11px sans-serif",
        "labelFont": "11px sans-serif",
    },
    {"size": 36, "font": "11px sans-serif"},
)


def _series() -> tuple:
    return (
        up.Series(label="t (s)"),
        _HELPER,
        *(
            {"label": axis, "stroke": color, "width": 1.5, "points": {"show": False}}
            for axis, color in _SERIES_STYLE.items()
        ),
        {"label": "+ threshold", **_LIMIT_STYLE},
        {"label": "− threshold", **_LIMIT_STYLE},
    )


def _mark_text(fault) -> str:
    return f"{fault.component}: {fault.kind} {fault.size:.3g} {fault.unit}"


class DiagnosePanel:
    """One tab's Diagnose tab (see the module docstring). ``desk``: the lab's
    ``InstructorDesk`` (None: no class rounds, the monitor never hidden)."""

    def __init__(self, gui, session: Session, view, desk=None):
        self.session, self.view, self.client = session, view, session.client
        self.ddesk = getattr(desk, "diagnosis", None)
        self._lock = threading.Lock()  # the monitor: one job at a time reads and writes it
        self.monitor: LiveMonitor | None = None
        self._read = 0  # rows of the monitor's segment it has been fed
        self._on = False  # whether the monitor is shown now (the tick's decision)
        self._note = None
        self._round_key = None
        self._form_lock = threading.Lock()  # the form: the loop's tick and a submit's callback
        self._range = AxisRange(_MIN_SPAN)
        self.cpu_s = 0.0  # CPU seconds the monitor's jobs took (benchmarks, tests)
        self.jobs = 0
        gui.add_markdown(INTRO)
        self.switch = gui.add_checkbox(
            MONITOR_LABEL, False, hint="Residuals, the verdict, and the faulty part marked red on the rig"
        )
        self.note = gui.add_markdown("", visible=False)
        self.verdict = gui.add_markdown("", visible=False)
        t0 = np.array([0.0, 0.02])
        self.chart = gui.add_uplot(
            (t0, np.array([-1.2, 1.2]), *(np.zeros(2),) * 3, np.ones(2), -np.ones(2)),
            _series(),
            title=CHART_TITLE,
            scales=_SCALES,
            axes=_AXES,
            aspect=1.8,
            legend={"show": False},
            padding=(10, 14, 0, 0),
            visible=False,
        )
        self.legend = gui.add_markdown(LEGEND, visible=False)
        with gui.add_folder("Mystery fault", visible=False) as self.round_folder:
            self.round_text = gui.add_markdown("")
            self.component = gui.add_dropdown(COMPONENT_FIELD, COMPONENTS, initial_value=NO_FAULT)
            self.kind = gui.add_dropdown(KIND_FIELD, KINDS)
            self.onset = gui.add_number(ONSET_FIELD, 0.0, min=0.0, max=600.0, step=0.1)
            self.size = gui.add_number(SIZE_FIELD, 0.0, min=-100.0, max=100.0, step=0.01)
            self.submit = gui.add_button(SUBMIT_LABEL, hint="One diagnosis per round; the truth is shown then")
            self.result = gui.add_markdown("", visible=False)
        self.practice = gui.add_button(
            PRACTICE_LABEL, visible=False, hint="A hidden fault of this lesson's set on your own rig (the run restarts)"
        )
        self.submit.on_click(guarded(self.client, self._submit))
        self.practice.on_click(guarded(self.client, self._start_practice))

    def release(self) -> None:
        """The tab closed (``Session.close``): the monitor's trace goes now, not with the cycle."""
        with self._lock:
            self.monitor = None

    # ------------------------------------------------------------------ what is allowed
    def hidden_because(self) -> str | None:
        """Why the monitor is not offered now, or None."""
        r = getattr(self.session, "mystery", None)
        if r is not None and r.truth is None:
            return HIDDEN_UNTIL_REVEALED
        if self.ddesk is not None and self.ddesk.monitor_hidden and not self.session.instructor:
            return HIDDEN_BY_INSTRUCTOR if r is None else None  # a revealed tab may check its answer
        return None

    # ------------------------------------------------------------------ loop thread, 1 Hz
    def tick(self) -> None:
        """Bring the form and the switch up to date; hand the monitor's work to the long pool."""
        self._show_round()
        why = self.hidden_because()
        if why != self._note:
            self._note = why
            self.note.content = why or ""
            self.note.visible = why is not None
            self.switch.visible = why is None
        on = why is None and bool(self.switch.value)
        if on or self._on:
            start_long(self, lambda: self._refresh(on))

    # ------------------------------------------------------------------ the monitor (long-work pool)
    def _refresh(self, on: bool) -> None:
        if self.session.closed:  # the tab went while the job waited for a thread
            return
        c0 = time.thread_time()
        with self._lock:
            if not on:
                self._off()
            else:
                self._follow()
                self._draw()
                self._on = True
            self.cpu_s += time.thread_time() - c0
            self.jobs += 1

    def _off(self) -> None:
        self._on = False
        self.verdict.visible = self.chart.visible = self.legend.visible = False
        self.view.scene.show_marks({})

    def _follow(self) -> None:
        """Feed the monitor the log's new rows (a new monitor for a new segment); run
        ``diagnose`` when it is due."""
        log = self.session.run.log
        segment, rows = log.read(self._read)
        if segment is None:
            return
        if self.monitor is None or self.monitor.segment is not segment:
            self.monitor, self._read = LiveMonitor(segment), 0
            segment, rows = log.read(0)
            if self.monitor.segment is not segment:  # restarted again meanwhile: next second
                self.monitor = None
                return
        self.monitor.feed(rows)
        self._read += len(rows)
        if self.monitor.due():
            _, whole = log.read(0)
            if len(whole) >= self._read:
                self.monitor.run(log_of(segment, whole[: self._read]))

    def _draw(self) -> None:
        m = self.monitor
        text = self._verdict_text(m)
        if self.verdict.content != text:
            self.verdict.content = text
        self.verdict.visible = True
        if m is not None and m.rows >= 2:
            t, z = m.t_trace, m.trace.astype(float)
            width = column_width(max(t[-1] - t[0], 1.0), COLUMNS)
            x, ys = minmax_columns(t, z.T, width)
            if len(x) >= 2:
                finite = ys[np.isfinite(ys)]
                self._range.update(min(float(finite.min()), -1.0), max(float(finite.max()), 1.0))
                bottom, top, _ = self._range.current or AxisRange(_MIN_SPAN).update(-1.0, 1.0)
                helper = np.full(len(x), bottom)
                helper[1::2] = top
                self.chart.data = (x, helper, *ys, np.ones(len(x)), -np.ones(len(x)))
        self.chart.visible = self.legend.visible = True
        faults = m.report.faults if m is not None and m.report is not None else []
        self.view.scene.show_marks({f.component: _mark_text(f) for f in faults})

    def _verdict_text(self, m: LiveMonitor | None) -> str:
        if m is None or m.rows == 0:
            return "**Health monitor:** waiting for the run's first samples."
        seg = m.segment
        since = f" Its log restarted at {seg.t0:.1f} s: {safe_markdown(seg.reason)}." if seg.reason else ""
        full = (
            " It monitors the first 10 min of a run (at 100 Hz; less at a faster controller): reset to monitor again."
            if self.session.run.log.full
            else ""
        )
        state = m.state
        if state == "warming up":
            head = "**Health monitor:** warming up (its filters settle over the log's first 2 s)."
        elif state == "watching":
            head = f"**No fault detected** — watched from {m.t_first:.1f} to {m.t_end:.1f} s."
        elif state == "isolating":
            where = "an encoder's reading jumped" if m.event_axis == "encoder" else f"on the {m.event_axis} joint"
            head = f"**Alarm** at {m.first_event:.2f} s ({where}): isolating (2 s of log after it)…"
        else:
            lines = [f.line().removeprefix("fault: ") for f in m.report.faults]
            head = (
                "**Fault:** " + "; ".join(lines) if lines else "**No fault detected**"
            ) + f" — diagnosed on the log to {m.as_of:.1f} s."
            if m.report.disturbances:
                head += (
                    " Passed as transients (a push?): "
                    + ", ".join(f"{axis} at {t:.1f} s" for axis, t, _ in m.report.disturbances[:4])
                    + "."
                )
        noise = self.session.inputs.snapshot().noise_rad
        caveat = (
            f" Sensor noise is on ({math.degrees(noise):.2g}°): the thresholds were set for the bench's "
            "encoders with 0.5 counts of noise, so expect false alarms."
            if noise > 0
            else ""
        )
        return head + since + full + caveat

    # ------------------------------------------------------------------ a mystery fault round
    def _show_round(self) -> None:
        with self._form_lock:
            self._show_round_now()

    def _show_round_now(self) -> None:
        r = getattr(self.session, "mystery", None)
        lesson = self.session.inputs.snapshot().lesson
        practice = getattr(lesson, "mystery", None) is not None and (r is None or r.ended or r.source == "practice")
        key = (id(r), None if r is None else (r.answer, r.revealed, r.ended), practice)
        if key == self._round_key:
            return
        self._round_key = key
        self.practice.visible = practice
        self.round_folder.visible = r is not None
        if r is None:
            return
        a = r.assignment
        who = "Your instructor's round" if r.source == "class" else "A practice round"
        if r.ended:
            head = f"**{who} has ended.**"
        else:
            head = (
                f"**{who}:** your rig may have one hidden fault of these — {safe_markdown(', '.join(a.faults))} — "
                f"from some moment between {a.onset_s[0]:g} and {a.onset_s[1]:g} s of every run (a reset "
                "plays it again), or none. Fly it, read the plots, then give your diagnosis."
            )
        self.round_text.content = head
        done = r.answer is not None or r.ended or r.revealed
        self.submit.disabled = done
        for h in (self.component, self.kind, self.onset, self.size):
            h.disabled = done
        parts = []
        if r.answer is not None:
            parts.append(f"**Your diagnosis:** {safe_markdown(r.answer.words())}.")
        if r.truth is not None:
            parts.append(f"**The truth:** {safe_markdown(r.truth.words())}.")
        if r.score is not None:
            parts.append(("**Correct**" if r.score.correct else "**Not correct**") + f" — {r.score.words()}.")
        self.result.content = "\n\n".join(parts)
        self.result.visible = bool(parts)

    def _submit(self) -> None:
        r = getattr(self.session, "mystery", None)
        if r is None:
            raise RefusedChange("no mystery fault round runs in this tab; allowed: a diagnosis during a round")
        try:
            answer = Diagnosis.checked(self.component.value, self.kind.value, self.onset.value, self.size.value)
        except MysteryError as exc:
            raise RefusedChange(str(exc)) from None
        result = r.submit(answer)
        with self._form_lock:
            self._round_key = None
        self._show_round()
        notify(
            self.client,
            "Diagnosis submitted",
            ("Correct! " if result.correct else "Not quite. ") + "The truth is shown in the Diagnose tab.",
            color="green" if result.correct else "yellow",
            seconds=8.0,
        )

    def _start_practice(self) -> None:
        from ..classroom.diagnosis_desk import TabRound

        lesson = self.session.inputs.snapshot().lesson
        base = getattr(lesson, "mystery", None)
        if base is None:
            raise RefusedChange(
                "this lesson has no [mystery] table; allowed: a practice round in a lesson that has one"
            )
        r = getattr(self.session, "mystery", None)
        if r is not None and r.source == "class" and not r.ended:
            raise RefusedChange("your instructor's mystery fault round runs; allowed: a practice round once it ended")
        a = Assignment.checked(
            list(base.faults),
            base.onset_s,
            base.sizes,
            secrets.randbelow(2**32),
            lesson.name,
            "practice " + time.strftime("%H:%M:%S"),
        )
        self.session.mystery = TabRound(a, a.draw("practice"), "practice")
        self.session.inputs.set_hidden_faults(self.session.mystery.hidden_faults())
        with self._form_lock:
            self._round_key = None
        self._show_round()
        notify(
            self.client,
            "A practice mystery fault",
            "Your rig may now have a hidden fault (or none): the run "
            "restarted. Give your diagnosis below when you have one.",
            color="blue",
            seconds=10.0,
        )
