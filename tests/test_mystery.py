"""Mystery fault rounds (issue 27, item 4): draws, diagnoses, scores, and a round in the lab.

* the scoring rules: the right component, the onset within ±1 s, the size within ±30 % (a
  bias's sign counts); "no fault" for a tab that has none;
* each tab's draw follows from the seed and its name, the same in another process, within the
  set and its ranges; bad assignments, diagnoses and ``[mystery]`` tables are refused in words;
* in a real lab: the hidden fault rides on the student's rig but reaches its page in no
  message -- no text, widget value, hint or scene node, not even with a doctored "monitor on"
  -- until it submits; then the truth, the score, the monitor and its mark are there, and the
  instructor's overview and CSV score it. A bad diagnosis from the page is refused in words;
* a round across ``uotcs-lab --workers 2``: the instructor hands out in one process, the
  students of both submit, the overview scores each against its own draw.
"""

from __future__ import annotations

import csv
import io
import math
import re
import subprocess
import sys
import time

import pytest

from _labtools import markdowns, notified, open_session, wait_until
from uotcs_core.experiments.lessons import LessonError, load_lesson, parse_lesson
from uotcs_core.experiments.mystery import FAULT_NAMES, NO_FAULT, Assignment, Diagnosis, Draw, MysteryError, score
from uotcs_lab.classroom.overview import ROUND_CSV_COLUMNS, round_csv
from uotcs_lab.classroom.diagnosis_desk import HAND_OUT_LABEL, SEED_FIELD
from uotcs_lab.classroom.instructor import TOKEN_FIELD, UNLOCK_LABEL
from uotcs_lab.panels.diagnose import (
    COMPONENT_FIELD,
    HIDDEN_UNTIL_REVEALED,
    KIND_FIELD,
    MONITOR_LABEL,
    ONSET_FIELD,
    SIZE_FIELD,
    SUBMIT_LABEL,
)
from uotcs_lab.viser_compat import input_widgets

TOKEN = "a-token-for-the-mystery-tests"
LOSS = Draw("front rotor thrust loss", 12.0, 30.0)
BIAS = Draw("elevation encoder bias", 8.0, -2.0)


# ---------------------------------------------------------------------------- the rules
@pytest.mark.parametrize(
    "truth, answer, correct, parts",
    [
        (LOSS, ("front rotor", "thrust loss", 12.0, 30.0), True, (True, True, True, True)),
        (LOSS, ("front rotor", "thrust loss", 13.0, 39.0), True, (True, True, True, True)),  # ±1 s and ±30 % included
        (LOSS, ("front rotor", "thrust loss", 10.99, 30.0), False, (True, True, False, True)),
        (LOSS, ("front rotor", "thrust loss", 12.0, 39.1), False, (True, True, True, False)),
        (LOSS, ("front rotor", "bias", 12.0, 30.0), True, (True, False, True, True)),  # the component decides
        (LOSS, ("back rotor", "thrust loss", 12.0, 30.0), False, (False, True, False, False)),
        (LOSS, (NO_FAULT,), False, (False, False, False, False)),
        (BIAS, ("elevation encoder", "bias", 8.4, -1.5), True, (True, True, True, True)),
        (BIAS, ("elevation encoder", "bias", 8.0, 2.0), False, (True, True, True, False)),  # the wrong sign
        (Draw("none"), (NO_FAULT,), True, (True, True, True, True)),
        (Draw("none"), ("pitch encoder", "bias", 5.0, 1.0), False, (False, False, False, False)),
    ],
)
def test_the_scoring_rules(truth, answer, correct, parts):
    s = score(truth, Diagnosis.checked(*answer))
    assert s.correct is correct and (s.component, s.kind, s.onset, s.size) == parts


def test_each_tabs_draw_follows_from_the_seed_and_its_name_in_any_process():
    lesson = load_lesson("mystery_fault")
    a = Assignment.checked(list(lesson.mystery.faults), lesson.mystery.onset_s, lesson.mystery.sizes, 42)
    draws = {f"tab 0.{k}": a.draw(f"tab 0.{k}") for k in range(300)}
    other = Assignment.checked(list(a.faults), a.onset_s, a.sizes, 43)
    assert a.draw("tab 0.7") == draws["tab 0.7"] and sum(other.draw(t) != d for t, d in draws.items()) > 200
    assert {d.name for d in draws.values()} == set(FAULT_NAMES)  # each fault of the set, and none
    for d in draws.values():
        if d.choice is None:
            continue
        assert a.onset_s[0] <= d.t_s <= a.onset_s[1]
        lo, hi = a.size_range(d.choice.sizes)
        assert lo <= abs(d.size) <= hi
    assert {math.copysign(1, d.size) for d in draws.values() if d.name == "elevation encoder bias"} == {-1.0, 1.0}
    code = (
        "from uotcs_core.experiments.mystery import Assignment; import sys; "
        f"a = Assignment.checked({list(a.faults)!r}, {a.onset_s!r}, {a.sizes!r}, 42); "
        "print(repr(a.draw('tab 0.7')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == repr(draws["tab 0.7"]), out.stderr  # not Python's salted hash
    assert Assignment.checked(list(reversed(a.faults)), a.onset_s, a.sizes, 42).draw("tab 0.7") == draws["tab 0.7"]


@pytest.mark.parametrize(
    "args, words",
    [
        (
            dict(faults=["front rotor stuck"], onset_s=(5, 10)),
            "fault 'front rotor stuck' is not one of the faults; allowed",
        ),
        (dict(faults=[], onset_s=(5, 10)), "a non-empty list of"),
        (dict(faults=["none"], onset_s=(10, 5)), "onset_s [10, 5] is empty"),
        (dict(faults=["none"], onset_s=(5, math.nan)), "onset_s nan is out of range; allowed: 0 to 600 s"),
        (dict(faults=["none"], onset_s=(5, 10), sizes={"loss_pct": (5, 200)}), "loss_pct 200.0 is out of range"),
        (dict(faults=["none"], onset_s=(5, 10), sizes={"stuck_deg": (1, 2)}), "size range 'stuck_deg' is unknown"),
        (dict(faults=["none"], onset_s=(5, 10), seed=-1), "seed -1; allowed: a whole number"),
        (dict(faults=["none"], onset_s=(5, 10), seed=1.5), "seed 1.5"),
    ],
)
def test_a_bad_assignment_is_refused_in_words(args, words):
    with pytest.raises(MysteryError, match=re.escape(words)):
        Assignment.checked(**args)


@pytest.mark.parametrize(
    "args, words",
    [
        (("rotor",), "component 'rotor' is unknown; allowed: no fault, front rotor"),
        (("front rotor", "wobble"), "kind 'wobble' is unknown; allowed: thrust loss, friction, bias"),
        (("front rotor", "thrust loss", math.nan, 10.0), "onset nan is out of range; allowed: 0 to 600 s"),
        (("front rotor", "thrust loss", "5", 10.0), "onset '5' is not a number"),
        (
            ("front rotor", "thrust loss", 5.0, 1e300),
            "size of a thrust loss 1e+300 is out of range; allowed: 0 to 100 %",
        ),
        (("pitch encoder", "bias", 5.0, -50.0), "size of a bias -50.0 is out of range; allowed: -30 to 30 deg"),
    ],
)
def test_a_bad_diagnosis_is_refused_in_words(args, words):
    with pytest.raises(MysteryError, match=re.escape(words)):
        Diagnosis.checked(*args)


@pytest.mark.parametrize(
    "table, words",
    [
        ('faults = ["none", "x"]\nonset_s = [1, 5]', "mystery.faults[1] = 'x': unknown name"),
        ('faults = ["none"]\nonset_s = [5, 1]', "mystery.onset_s = [5, 1]: empty range"),
        ('faults = ["none"]\nonset_s = [5, 25]', "mystery.onset_s = [5.0, 25.0]: ends after the run"),
        ('faults = ["none"]\nonset_s = 5', "mystery.onset_s = 5: wrong type"),
        ('faults = ["none"]\nonset_s = [1, 5]\nbias_deg = [0, 2]', "mystery.bias_deg = [0, 2]: out of range"),
        ('faults = ["none"]', "mystery.onset_s = (missing): required key is missing"),
    ],
)
def test_a_lessons_mystery_table_is_checked(table, words):
    with pytest.raises(LessonError, match=re.escape(words)):
        parse_lesson(f'title = "x"\nduration_s = 20\n[mystery]\n{table}\n', "x.toml", "x")


# ---------------------------------------------------------------------------- in a real lab
@pytest.fixture(scope="module")
def lab_options():
    return {"max_sessions": 3, "instructor_token": TOKEN}


@pytest.fixture(autouse=True)
def _no_round_left(request):
    """Each test starts without a class round (the module's lab outlives a test's tabs)."""
    yield
    if "lab" in request.fixturenames:
        desk = request.getfixturevalue("lab").desk.diagnosis
        if desk.assignment is not None:
            desk._end_here(desk.assignment.round)  # the instructor's tab of that test is gone


def _strings(messages) -> list[str]:
    """Every text in ``messages`` (props, updates, names, notifications, at any depth)."""
    out: list[str] = []

    def walk(v) -> None:
        if isinstance(v, str):
            out.append(v)
        elif isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, (list, tuple)):
            for x in v:
                walk(x)

    for m in list(messages):
        walk(m)
    return out


def _tells(draw: Draw) -> list[str]:
    """What would give a draw away in a text: its words, its onset, its size, its fault."""
    f = draw.faults()[0]
    return [draw.words(), f"{draw.t_s:.1f} s", f"{draw.size:.3g} {draw.choice.unit}", repr(f), type(f).__name__]


def _leaks(tab, session, draw) -> list[str]:
    texts = _strings(tab.messages)
    for h in input_widgets(session.client):  # the GUI state the server holds for the page
        texts += [str(getattr(h, a, "")) for a in ("value", "label", "hint")]
    # The run's clock ("t = 6.7 s" in the status line and the lesson panel) passes the onset's
    # reading by itself: that is the time, not the draw (CI once saw the onset's "6.7 s" there).
    texts = [re.sub(r"t =\s*\d+\.\d s", "t = …", x) for x in texts]
    return [t for t in _tells(draw) if any(t in x for x in texts)]


def _seed_for(lesson, tab: str) -> tuple[int, Draw]:
    """A seed whose draw for ``tab`` is a rotor's loss that starts early (the test waits less)."""
    for seed in range(1000):
        d = Assignment.checked(list(lesson.mystery.faults), lesson.mystery.onset_s, lesson.mystery.sizes, seed).draw(
            tab
        )
        if d.name.endswith("rotor thrust loss") and d.t_s < 9.0:
            return seed, d
    raise AssertionError("no seed in 1000 draws a rotor's loss before 9 s")


def test_the_hidden_fault_reaches_the_page_only_once_it_is_revealed(lab, raw_tab, no_tabs_left):
    teacher_tab, teacher = open_session(lab, raw_tab)
    tab, s = open_session(lab, raw_tab)
    assert lab.desk.check_token(teacher, TOKEN)
    lesson = load_lesson("mystery_fault")
    seed, draw = _seed_for(lesson, lab.desk.tab_name(s))
    assert (
        lab.desk.diagnosis.hand_out(teacher, "mystery_fault", list(lesson.mystery.faults), lesson.mystery.onset_s, seed)
        == 1
    )  # the student's tab; not the instructor's
    notified(tab, "A mystery fault round")
    assert wait_until(lambda: s.run.clock_lesson is not None and s.run.main.hooks is not None, 10)
    assert s.run.main.hooks.fault.faults == draw.faults()  # the fault rides on the rig ...
    assert getattr(teacher, "mystery", None) is None
    # ... the student flies it past its onset, and a doctored page turns the hidden monitor on
    tab.set_widget(tab.widget_uuid("speed (x real time)"), 4.0)
    panel = s.view.handles["diagnose"]
    tab.set_widget(tab.widget_uuid(MONITOR_LABEL), True)
    assert wait_until(lambda: s.run.t > draw.t_s + 5.0, 60)
    time.sleep(1.5)  # two of the panel's beats
    assert panel.note.content == HIDDEN_UNTIL_REVEALED and not panel.verdict.visible and not s.view.scene.marks
    assert _leaks(tab, s, draw) == [] and _leaks(teacher_tab, teacher, draw) == []
    assert not any("fault_mark" in n for n in _strings(tab.messages))
    assert "*hidden*" in lab.desk.overview_text(teacher)
    # the student submits: now the truth, the score, the monitor's verdict and its mark arrive
    tab.set_widget(tab.widget_uuid(COMPONENT_FIELD), draw.component)
    tab.set_widget(tab.widget_uuid(KIND_FIELD), "thrust loss")
    tab.set_widget(tab.widget_uuid(ONSET_FIELD), draw.t_s + 0.8)
    tab.set_widget(tab.widget_uuid(SIZE_FIELD), draw.size * 0.8)
    time.sleep(0.3)
    tab.click(tab.widget_uuid(SUBMIT_LABEL))
    assert "Correct!" in notified(tab, "Diagnosis submitted")["props"]["body"]
    assert wait_until(lambda: draw.words() in _leaks(tab, s, draw), 5)
    assert wait_until(lambda: draw.component in s.view.scene.marks and "**Fault:**" in panel.verdict.content, 20)
    assert draw.name in panel.verdict.content
    assert wait_until(lambda: any("fault_mark" in n for n in _strings(tab.messages)), 5)
    # the instructor's overview and its CSV score it
    text = lab.desk.overview_text(teacher)
    assert "1 of 1 tab(s) submitted, 1 correct" in text and draw.words() in text
    rows = list(csv.DictReader(io.StringIO(round_csv(lab.desk.class_rows(teacher)).decode())))
    assert list(rows[0]) == list(ROUND_CSV_COLUMNS) and len(rows) == 1
    r = rows[0]
    assert (r["status"], r["component"], r["true_component"], r["correct"]) == (
        "submitted",
        draw.component,
        draw.component,
        "true",
    )
    assert float(r["true_t_s"]) == draw.t_s and float(r["onset_error_s"]) == pytest.approx(0.8)
    assert float(r["size_error_pct"]) == pytest.approx(-20.0)


def test_a_bad_diagnosis_from_the_page_is_refused_in_words(lab, raw_tab, no_tabs_left):
    teacher_tab, teacher = open_session(lab, raw_tab)
    tab, s = open_session(lab, raw_tab)
    assert lab.desk.check_token(teacher, TOKEN)
    lesson = load_lesson("mystery_fault")
    lab.desk.diagnosis.hand_out(teacher, "mystery_fault", ["elevation encoder bias"], (6, 10), 1)
    notified(tab, "A mystery fault round")
    for label, value, words in (
        (COMPONENT_FIELD, "the wing", "'the wing' for “faulty component” is not allowed"),
        (ONSET_FIELD, math.nan, "nan for “onset (s into the run)” is not a number"),
        (SIZE_FIELD, 1e300, "1e+300 for “size"),
    ):
        tab.set_widget(tab.widget_uuid(label), value)
        assert words in notified(tab, words.split(" for ")[0], 10)["props"]["body"]
    tab.set_widget(tab.widget_uuid(COMPONENT_FIELD), "elevation encoder")
    tab.set_widget(tab.widget_uuid(KIND_FIELD), "bias")
    tab.set_widget(tab.widget_uuid(SIZE_FIELD), 50.0)  # in the field's range, not a bias's
    time.sleep(0.3)
    tab.click(tab.widget_uuid(SUBMIT_LABEL))
    assert (
        "size of a bias 50.0 is out of range; allowed: -30 to 30 deg"
        in notified(tab, "size of a bias")["props"]["body"]
    )
    assert s.mystery.answer is None and s.mystery.truth is None  # nothing taken, nothing revealed
    tab.set_widget(tab.widget_uuid(SIZE_FIELD), 2.0)
    time.sleep(0.3)
    tab.click(tab.widget_uuid(SUBMIT_LABEL))
    notified(tab, "Diagnosis submitted")
    tab.click(tab.widget_uuid(SUBMIT_LABEL))  # a second one, from a page that ignores the greyed button
    assert "allowed: one diagnosis per round" in notified(tab, "one diagnosis per round")["props"]["body"]
    with pytest.raises(Exception, match="handing out mystery faults refused: this tab has not entered the"):
        lab.desk.diagnosis.hand_out(s, "mystery_fault", ["none"], (6, 10), 1)  # a student is no instructor
    assert lesson.mystery is not None


def test_the_instructor_reveals_every_tab_then_ends_the_round(lab, raw_tab, no_tabs_left):
    teacher_tab, teacher = open_session(lab, raw_tab)
    (ta, a), (tb, b) = open_session(lab, raw_tab), open_session(lab, raw_tab)
    assert lab.desk.check_token(teacher, TOKEN)
    with pytest.raises(Exception, match="no mystery fault round runs, nothing to reveal"):
        lab.desk.diagnosis.reveal(teacher)
    lab.desk.diagnosis.hand_out(teacher, "mystery_fault", ["front rotor thrust loss", "pitch encoder bias"], (6, 12), 5)
    for t in (ta, tb):
        notified(t, "A mystery fault round")
    draws = {s: s.mystery.assignment.draw(lab.desk.tab_name(s)) for s in (a, b)}
    assert all(s.inputs.snapshot().hidden_faults == draws[s].faults() for s in (a, b))
    lab.desk.diagnosis.reveal(teacher)
    for t, s in ((ta, a), (tb, b)):
        notified(t, "The mystery fault is revealed")
        assert wait_until(
            lambda s=s: f"The truth:** {draws[s].words()}" in s.view.handles["diagnose"].result.content, 5
        )
        assert s.view.handles["diagnose"].submit.disabled
    text = lab.desk.overview_text(teacher)
    assert "0 of 2 tab(s) submitted" in text and text.count("*revealed, no diagnosis*") == 2
    assert all(draws[s].words() in text for s in (a, b))
    tb.click(tb.widget_uuid(SUBMIT_LABEL))  # the truth known, a page that ignores the greyed button
    assert "allowed: a diagnosis before the reveal" in notified(tb, "has been revealed")["props"]["body"]
    lab.desk.diagnosis.end(teacher)
    for t, s in ((ta, a), (tb, b)):
        notified(t, "The mystery fault round ended")
        assert wait_until(lambda s=s: s.run.main.hooks is None and s.inputs.snapshot().hidden_faults == (), 10)
    assert lab.desk.diagnosis.assignment is None and "No mystery fault round runs" in lab.desk.diagnosis.status_text()
    assert lab.desk.overview_text(teacher).count("*revealed, no diagnosis*") == 2  # the results stay


# ---------------------------------------------------------------------------- across worker processes
def _overview_rows(text: str) -> dict[str, list[str]]:
    """The round table's rows of an overview markdown: tab -> its cells."""
    rows = {}
    for line in text.split("**Mystery fault round", 1)[1].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[1].startswith("tab "):
            rows[cells[1].removesuffix(" (you)")] = cells
    return rows


def test_a_round_across_two_worker_processes(raw_tab):
    from uotcs_lab.server.workers import WorkerPool

    pool = WorkerPool(
        ["--max-sessions", "4", "--lighting", "plain", "--instructor-token", TOKEN],
        "127.0.0.1",
        0,
        workers=2,
        max_sessions=4,
        token=TOKEN,
    )
    try:
        assert pool.wait_ready(120)
        pool.start()
        teacher = raw_tab(pool.port)
        teacher.widget_uuid("elevation setpoint (deg)", timeout=60)
        students = [raw_tab(pool.port) for _ in range(2)]
        for t in students:
            t.widget_uuid("elevation setpoint (deg)", timeout=60)
        assert sorted(pool.hub.status()["per_worker"].values()) == [1, 2]  # the class spans both processes
        teacher.set_widget(teacher.widget_uuid(TOKEN_FIELD), TOKEN)
        time.sleep(0.1)
        teacher.click(teacher.widget_uuid(UNLOCK_LABEL))
        teacher.set_widget(teacher.widget_uuid(SEED_FIELD, timeout=20), 2024)
        time.sleep(0.3)
        teacher.click(teacher.widget_uuid(HAND_OUT_LABEL))
        for t in students:
            notified(t, "A mystery fault round", 20)
            t.set_widget(t.widget_uuid(COMPONENT_FIELD), NO_FAULT)
            time.sleep(0.3)
            t.click(t.widget_uuid(SUBMIT_LABEL))
            notified(t, "Diagnosis submitted", 20)
        assert wait_until(lambda: any("2 of 2 tab(s) submitted" in m for m in markdowns(teacher, "Mystery fault")), 20)
        text = [m for m in markdowns(teacher, "Mystery fault") if "2 of 2 tab(s) submitted" in m][-1]
    finally:
        pool.stop()
    rows = _overview_rows(text)
    lesson = load_lesson("mystery_fault")
    a = Assignment.checked(list(lesson.mystery.faults), lesson.mystery.onset_s, lesson.mystery.sizes, 2024)
    mine = re.search(r"\| (tab \d+)\.\d+ \(you\)", text).group(1)  # the instructor's worker
    assert len(rows) == 2 and any(not tab.startswith(mine + ".") for tab in rows)  # a student in the other one
    right = 0
    for tab, (name, _, answer, truth, result) in rows.items():
        draw = a.draw(tab)  # each tab's own draw, from the seed and its name, in its own process
        assert answer == NO_FAULT and truth == draw.words(), (tab, truth, draw)
        assert result.startswith("**correct**") == (draw.choice is None)
        right += draw.choice is None
    assert f"{right} correct" in text
