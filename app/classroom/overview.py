"""The instructor's class overview: one row per connected tab, and the class's results as CSV.

Each tab's lesson panel leaves a :class:`Progress` in ``LessonPanel.report`` at its 1 Hz
tick (the loop thread; replaced whole, so any thread may read it). The desk reads them
for :func:`overview_markdown` (live, ≤ 1 Hz) and :func:`results_csv` (the download).
Each row carries the student's display name (``app.names``: escaped in the table,
formula-safe in the CSV) beside the tab id, which tells two equal names apart. A tab in a
mystery fault round (``app.diagnosis_desk``) also carries its :class:`RoundResult`: the
diagnosis it submitted, scored, and the truth once revealed (never before), shown by
:func:`round_markdown` and downloaded by :func:`round_csv`. No viser here.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

from uotcs_core.experiments.lessons import METRICS
from uotcs_core.experiments.mystery import NO_FAULT, ONSET_TOLERANCE_S, SIZE_TOLERANCE, UNITS, Diagnosis, Draw, Score

from .names import NO_NAME, csv_cell, name_markdown
from ..safe_markdown import safe_markdown

__all__ = [
    "Progress",
    "Row",
    "RoundResult",
    "overview_markdown",
    "where_text",
    "results_csv",
    "CSV_COLUMNS",
    "round_markdown",
    "round_csv",
    "ROUND_CSV_COLUMNS",
]

CSV_COLUMNS = (
    "tab",
    "name",
    "lesson",
    "title",
    "run",
    "t_s",
    "duration_s",
    "step",
    "steps",
    "outcome",
    "of",
    "state",
    "result",
    "value",
    "unit",
)


@dataclass(frozen=True)
class Progress:
    """Where one tab's lesson run stands: lesson time ``t`` (s) of ``duration``, schedule
    entries applied ``step`` of ``steps``, and its outcome statuses (``OutcomeStatus``)."""

    name: str
    title: str
    run: int
    step: int
    steps: int
    t: float
    duration: float
    statuses: tuple

    @classmethod
    def start(cls, lesson, run: int) -> "Progress":
        return cls(lesson.name, lesson.title, run, 0, len(lesson.schedule), 0.0, lesson.duration_s, ())

    @classmethod
    def now(cls, lesson, run: int, step: int, t: float, statuses) -> "Progress":
        return cls(
            lesson.name,
            lesson.title,
            run,
            min(step, len(lesson.schedule)),
            len(lesson.schedule),
            min(t, lesson.duration_s),
            lesson.duration_s,
            tuple(statuses),
        )

    def counts(self) -> tuple[int, int, int]:
        """(passed, failed, not yet decided) outcomes."""
        done = [s for s in self.statuses if s.state == "done"]
        passed = sum(1 for s in done if s.passed)
        return passed, len(done) - passed, len(self.statuses) - len(done)

    @property
    def finished(self) -> bool:
        return self.t >= self.duration


@dataclass(frozen=True)
class RoundResult:
    """One tab's part in a mystery fault round: the round's id, the diagnosis submitted
    (None: not yet), its score, and the truth -- None until it is revealed to the tab."""

    round: str
    answer: Diagnosis | None = None
    score: Score | None = None
    truth: Draw | None = None
    ended: bool = False

    @property
    def status(self) -> str:
        if self.answer is not None:
            return "submitted"
        return "revealed, no diagnosis" if self.truth is not None else ("ended" if self.ended else "flying")


@dataclass(frozen=True)
class Row:
    """One connected tab: its id in the overview, its progress (None: free lab) and the
    display name its student typed ("" : none; checked by ``app.names.check_name``), and
    its mystery fault round (None: none)."""

    tab: str
    progress: Progress | None
    you: bool = False
    name: str = ""
    mystery: RoundResult | None = None


def _name(r: Row, required: bool, blank: str) -> str:
    return r.name if r.name else (NO_NAME if required else blank)


def _cell(text: str) -> str:
    # A cell of a markdown table: no pipe, one line, and no HTML, image or script link (a lesson's title).
    return " ".join(safe_markdown(str(text).replace("|", "/")).split())


def where_text(p: Progress) -> str:
    """Where a lesson run stands, in words: "step 1 of 2 · 14 of 25 s", "finished (25 s)"."""
    if p.finished:
        return f"finished ({p.duration:g} s)"
    steps = f"step {p.step} of {p.steps} · " if p.steps else ""
    return f"{steps}{p.t:.0f} of {p.duration:g} s"


def overview_markdown(rows: list[Row], name_required: bool = False) -> str:
    """The overview table: name, tab, lesson, where it stands, outcomes passed / failed.
    A tab without a name shows "(no name)" while the instructor requires one, else "—"."""
    if not rows:
        return "*No tab is connected.*"
    lines = ["| name | tab | lesson | progress | outcomes |", "|---|---|---|---|---|"]
    for r in rows:
        name = name_markdown(r.name) if r.name else (f"*{NO_NAME}*" if name_required else "—")
        tab = _cell(r.tab) + (" (you)" if r.you else "")
        p = r.progress
        if p is None:
            lines.append(f"| {name} | {tab} | *free lab* | — | — |")
            continue
        passed, failed, open_ = p.counts()
        if not p.statuses:
            outcomes = "none listed" if p.t > 0 or p.finished else "—"
        else:
            outcomes = f"{passed} passed, {failed} failed" + (f", {open_} to come" if open_ else "")
        lines.append(f"| {name} | {tab} | `{_cell(p.name)}` {_cell(p.title)} | {where_text(p)} | {outcomes} |")
    return "\n".join(lines)


def _value(status) -> str:
    v = status.value
    return "" if v is None or math.isnan(v) else ("inf" if math.isinf(v) else f"{v:.6g}")


def results_csv(rows: list[Row], name_required: bool = False) -> bytes:
    """The class's results: one line per tab and expected outcome (one line for a tab
    with no lesson or no outcomes), UTF-8 with a header of ``CSV_COLUMNS``. Text a
    student or a lesson file wrote is formula-safe (``app.names.csv_cell``)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        who = [csv_cell(r.tab), csv_cell(_name(r, name_required, ""))]
        p = r.progress
        if p is None:
            w.writerow(who + ["", "", "", "", "", "", "", "", "", "free lab", "", "", ""])
            continue
        head = who + [csv_cell(p.name), csv_cell(p.title), p.run, f"{p.t:.2f}", f"{p.duration:g}", p.step, p.steps]
        if not p.statuses:
            w.writerow(head + ["", "", "finished" if p.finished else "running", "", "", ""])
        for s in p.statuses:
            result = ("passed" if s.passed else "failed") if s.state == "done" else ""
            w.writerow(
                head
                + [
                    csv_cell(s.outcome.describe()),
                    s.outcome.of,
                    s.state,
                    result,
                    _value(s),
                    METRICS[s.outcome.metric][0],
                ]
            )
    return out.getvalue().encode("utf-8")


# ---------------------------------------------------------------------------- mystery fault rounds
ROUND_CSV_COLUMNS = (
    "tab",
    "name",
    "round",
    "status",
    "component",
    "kind",
    "t_s",
    "size",
    "unit",
    "true_component",
    "true_kind",
    "true_t_s",
    "true_size",
    "true_unit",
    "component_right",
    "kind_right",
    "onset_ok",
    "size_ok",
    "correct",
    "onset_error_s",
    "size_error_pct",
)


def _round_rows(rows: list[Row]) -> tuple[str | None, list[Row]]:
    """The newest round's rows (the round most tabs are in; tabs of an older one left out)."""
    ids = [r.mystery.round for r in rows if r.mystery is not None]
    if not ids:
        return None, []
    current = max(set(ids), key=lambda i: (ids.count(i), i))
    return current, [r for r in rows if r.mystery is not None and r.mystery.round == current]


def _answer(d: Diagnosis | None) -> str:
    return "—" if d is None else _cell(d.words())


def round_markdown(rows: list[Row], name_required: bool = False) -> str:
    """The class's mystery fault round: one row per tab in it -- the diagnosis, the truth
    (once revealed: "hidden" before), the score; "" when no tab is in a round."""
    current, mine = _round_rows(rows)
    if current is None:
        return ""
    done = [r for r in mine if r.mystery.score is not None]
    right = sum(1 for r in done if r.mystery.score.correct)
    lines = [
        f"**Mystery fault round {_cell(current)}**: {len(done)} of {len(mine)} tab(s) submitted, {right} "
        f"correct (the right component, the onset within ±{ONSET_TOLERANCE_S:g} s, the size within "
        f"±{SIZE_TOLERANCE:.0%})",
        "",
        "| name | tab | diagnosis | truth | result |",
        "|---|---|---|---|---|",
    ]
    for r in mine:
        m = r.mystery
        name = name_markdown(r.name) if r.name else (f"*{NO_NAME}*" if name_required else "—")
        truth = "*hidden*" if m.truth is None else _cell(m.truth.words())
        result = (
            f"*{m.status}*"
            if m.score is None
            else (("**correct**" if m.score.correct else "not correct") + f": {_cell(m.score.words())}")
        )
        lines.append(
            f"| {name} | {_cell(r.tab)}{' (you)' if r.you else ''} | {_answer(m.answer)} | {truth} | {result} |"
        )
    return "\n".join(lines)


def _number(v: float | None, fmt: str = ".6g") -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def round_csv(rows: list[Row], name_required: bool = False) -> bytes:
    """The newest round's diagnoses: one line per tab in it (``ROUND_CSV_COLUMNS``), the
    truth only where it was revealed; UTF-8, formula-safe text."""
    current, mine = _round_rows(rows)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(ROUND_CSV_COLUMNS)
    for r in mine:
        m = r.mystery
        a, t, s = m.answer, m.truth, m.score
        answer = (
            ["", "", "", "", ""]
            if a is None
            else (
                [NO_FAULT, "", "", "", ""]
                if a.component == NO_FAULT
                else [a.component, a.kind, _number(a.t_s), _number(a.size), UNITS[a.kind]]
            )
        )
        truth = (
            ["", "", "", "", ""]
            if t is None
            else (
                [NO_FAULT, "", "", "", ""]
                if t.choice is None
                else [t.component, t.choice.kind, _number(t.t_s), _number(t.size), t.choice.unit]
            )
        )
        score = (
            ["", "", "", "", "", "", ""]
            if s is None
            else [
                str(s.component).lower(),
                str(s.kind).lower(),
                str(s.onset).lower(),
                str(s.size).lower(),
                str(s.correct).lower(),
                _number(s.onset_error_s, ".3f"),
                _number(None if math.isnan(s.size_error) else 100.0 * s.size_error, ".2f"),
            ]
        )
        w.writerow(
            [
                csv_cell(r.tab),
                csv_cell(_name(r, name_required, "")),
                csv_cell(current),
                m.status,
                *answer,
                *truth,
                *score,
            ]
        )
    return out.getvalue().encode("utf-8")
