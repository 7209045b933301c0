"""Issue 24, item 4 "Names": students' display names in the class overview and its CSV
(checked, escaped, formula-safe; the instructor may require one), a lock's reason in
every tab (also those opened after it), and the instructor's lock list in words.
The labels and the lessons' tasks: ``test_app_labels.py``."""

from __future__ import annotations

import csv
import io
import re
import time

import pytest

from uotcs_core.experiments.lessons import load_lesson
from uotcs_lab.classroom.overview import CSV_COLUMNS, Progress, Row, overview_markdown, results_csv
from uotcs_lab.classroom.instructor import (
    CONTROL_FIELD,
    LOCK_LABEL,
    REASON_FIELD,
    REQUIRE_NAME_LABEL,
    TOKEN_FIELD,
    UNLOCK_LABEL,
    InstructorDesk,
)
from uotcs_core.controls import CONTROL_LABELS
from uotcs_lab.live.limits import RefusedChange
from uotcs_lab.classroom.names import MAX_NAME, NO_NAME, check_name, csv_cell, name_markdown
from uotcs_lab.panels.lesson import NO_LESSON
from uotcs_lab.panels.name import ASK_NAME, NAME_LABEL
from _labtools import markdowns, notified, open_session, wait_until

TOKEN = "names-test-token-0123456789"


# --------------------------------------------------------------------------- names, no server
@pytest.mark.parametrize(
    "typed, kept",
    [
        ("  Ann   Lee ", "Ann Lee"),
        ("Zoë Ñ 李", "Zoë Ñ 李"),
        ("", ""),
        ("   ", ""),
        ("Bob\n", "Bob"),
        ("x" * MAX_NAME, "x" * MAX_NAME),
    ],
)
def test_a_name_is_trimmed_and_kept(typed, kept):
    assert check_name(typed) == kept


@pytest.mark.parametrize(
    "typed, why",
    [
        ("x" * (MAX_NAME + 1), "41 characters"),
        ("a\u200bb", "U+200B"),
        ("a\nb", "U+000A"),
        ("tab\there", "U+0009"),
        ("\x1b[31mred", "U+001B"),
        (42, "must be text"),
        ("y" * 5000, "5000 characters"),
    ],
)
def test_a_name_that_is_not_printable_or_too_long_is_refused(typed, why):
    with pytest.raises(RefusedChange, match=re.escape(why)):
        check_name(typed)


def test_a_name_shows_as_typed_never_as_markup():
    shown = name_markdown("**Bob** | <img src=x onerror=alert(1)> & [x](http://e.vil) `c`")
    assert "<" not in shown and "&lt;img" in shown and "&amp;" in shown
    assert (
        "\\*\\*Bob\\*\\*" in shown and "\\|" in shown and "\\[x\\]\\(http://e\\.vil\\)" in shown and "\\`c\\`" in shown
    )
    for formula in ('=HYPERLINK("http://e.vil")', "+1", "-1+2", "@SUM(A1)", "\tx"):
        assert csv_cell(formula) == "'" + formula
    assert csv_cell("Ann") == "Ann" and csv_cell("O'Brien") == "O'Brien"


def test_the_overview_and_its_csv_show_names_beside_the_tab_ids():
    lesson = load_lesson("fig11")
    p = Progress.start(lesson, 1)
    rows = [
        Row("tab 0", p, you=True, name="Ann"),
        Row("tab 1", p, name="Ann"),
        Row("tab 2", None),
        Row("tab 3", p, name="=cmd|' /C calc'!A0"),
        Row("tab 4", None, name="<b>x</b> | y"),
    ]
    md = overview_markdown(rows)
    lines = md.splitlines()
    assert lines[0] == "| name | tab | lesson | progress | outcomes |"
    assert lines[2].startswith("| Ann | tab 0 (you) |") and lines[3].startswith("| Ann | tab 1 |")  # told apart
    assert lines[4].startswith("| — | tab 2 |")  # no name, none required
    assert "<b>" not in md and "&lt;b&gt;" not in md and "&lt;b\\>x&lt;/b\\> \\| y" in lines[6]
    assert all(line.count(" | ") == 4 for line in lines[2:])  # a | in a name makes no extra cell
    assert overview_markdown(rows, name_required=True).splitlines()[4].startswith(f"| *{NO_NAME}* | tab 2 |")
    table = list(csv.reader(io.StringIO(results_csv(rows, name_required=True).decode("utf-8"))))
    assert table[0][:3] == ["tab", "name", "lesson"] and tuple(table[0]) == CSV_COLUMNS
    by_tab = {r[0]: r[1] for r in table[1:]}
    assert by_tab == {
        "tab 0": "Ann",
        "tab 1": "Ann",
        "tab 2": NO_NAME,
        "tab 3": "'=cmd|' /C calc'!A0",
        "tab 4": "<b>x</b> | y",
    }  # a CSV cell is text: quoted by the writer, formulas neutralised


def test_the_instructor_lists_controls_by_their_words():
    s = type("S", (), {"instructor": True, "view": None, "client": None})()
    desk = InstructorDesk(TOKEN, sessions=lambda: [], clients=dict)
    desk.set_control(s, "elevation_setpoint", "locked", "  watch the\n demo first ")
    desk.set_control(s, "frames", "unlocked")
    text = desk.overrides_text()
    assert "elevation setpoint **locked** — watch the demo first" in text and "DH frames **unlocked**" in text
    assert not re.search(r"\w+_\w+|`frames`", text)
    with pytest.raises(RefusedChange, match="at most 120"):
        desk.set_control(s, "run", "locked", "x" * 121)


# --------------------------------------------------------------------------- in served tabs
@pytest.fixture(scope="module")
def lab_options():
    return {"max_sessions": 4, "instructor_token": TOKEN}


@pytest.fixture(autouse=True)
def _no_tabs_left(request):
    if "lab" in request.fixturenames:
        request.getfixturevalue("no_tabs_left")


def _unlock(t, token=TOKEN):
    t.set_widget(t.widget_uuid(TOKEN_FIELD), token)
    time.sleep(0.1)
    t.click(t.widget_uuid(UNLOCK_LABEL))
    t.widget_uuid(REQUIRE_NAME_LABEL)


def _type_name(t, name: str) -> None:
    t.set_widget(t.widget_uuid(NAME_LABEL), name)


def test_a_student_types_a_name_the_instructor_sees_it_and_may_require_one(lab, raw_tab):
    (a, sa), (b, sb), (c, sc) = open_session(lab, raw_tab), open_session(lab, raw_tab), open_session(lab, raw_tab)
    _unlock(a)
    _type_name(b, "  Ann <b>Lee</b>  ")
    assert wait_until(lambda: sb.display_name == "Ann <b>Lee</b>", 10)
    assert wait_until(lambda: markdowns(a, "Ann &lt;b\\>Lee&lt;/b\\>"), 10)  # escaped in the overview
    rows = lab.desk.class_rows(sa)
    assert [r.name for r in rows] == ["", "Ann <b>Lee</b>", ""] and len({r.tab for r in rows}) == 3
    # A name too long is refused, and the one before stays.
    _type_name(b, "z" * 41)
    assert "41 characters" in notified(b, "41 characters")["props"]["body"] and sb.display_name == "Ann <b>Lee</b>"
    # The instructor requires a name: c (no name) sees a notice, b (a name) does not.
    assert not sc.name_field.notice.visible
    a.set_widget(a.widget_uuid(REQUIRE_NAME_LABEL), True)
    assert notified(c, "asks for your name")
    assert wait_until(lambda: sc.name_field.notice.visible and not sb.name_field.notice.visible, 5)
    assert sc.name_field.notice.content == ASK_NAME
    assert wait_until(lambda: markdowns(a, f"*{NO_NAME}*"), 10)
    _type_name(c, "=1+1")
    assert wait_until(lambda: sc.display_name == "=1+1" and not sc.name_field.notice.visible, 10)
    data = results_csv(lab.desk.class_rows(sa), True).decode()  # what the CSV button sends
    assert lab.desk.send_results(sa) == len(data.encode())
    assert ",'=1+1," in data and f",{NO_NAME}," in data  # a's own row: no name
    # A tab opened now sees the notice at once.
    _d, sd = open_session(lab, raw_tab)
    assert sd.name_field.notice.visible
    a.set_widget(a.widget_uuid(REQUIRE_NAME_LABEL), False)
    assert wait_until(lambda: not lab.desk.name_required(), 5)


def test_a_lock_carries_its_reason_to_every_tab_also_one_opened_later(lab, raw_tab):
    a, sa = open_session(lab, raw_tab)
    _unlock(a)
    a.set_widget(a.widget_uuid(CONTROL_FIELD), CONTROL_LABELS["elevation_setpoint"])
    a.set_widget(a.widget_uuid(REASON_FIELD), "watch the demo first")
    time.sleep(0.2)
    a.click(a.widget_uuid(LOCK_LABEL), "lock")
    try:
        assert wait_until(lambda: lab.desk.overrides_now() == {"elevation_setpoint": "locked"}, 5)
        b, sb = open_session(lab, raw_tab)  # opened after the lock, no lesson loaded
        want = "**Locked by the instructor:** elevation setpoint — watch the demo first"
        assert wait_until(lambda: want in sb.view.lesson.title.content, 5)
        assert NO_LESSON not in sb.view.lesson.title.content and "free" not in sb.view.lesson.title.content
        slider = sb.view.handles["setpoints"]["elevation"]
        assert slider.disabled and slider.hint == "Locked by the instructor — watch the demo first"
        assert wait_until(lambda: markdowns(b, want), 10)  # sent to the page (a loaded machine: not at once)
        # A lesson's own locks say so too, beside the instructor's.
        sb.view.lesson.load_named("fig11")
        assert wait_until(
            lambda: (
                "*Locked by the lesson:* pitch setpoint, travel setpoint" in sb.view.lesson.title.content
                and want in sb.view.lesson.title.content
            ),
            5,
        )
        assert sb.view.handles["setpoints"]["pitch"].hint == "Locked by the lesson"
        sb.view.lesson.install(None)
    finally:
        a.click(a.widget_uuid(LOCK_LABEL), "as the lesson says")
    assert wait_until(lambda: sb.view.lesson.title.content == NO_LESSON, 5)
    assert wait_until(
        lambda: (
            sb.view.handles["setpoints"]["elevation"].hint is None
            and not sb.view.handles["setpoints"]["elevation"].disabled
        ),
        5,
    )  # its own hint back


def test_names_the_requirement_and_lock_reasons_cross_the_worker_processes(raw_tab):
    import pickle

    from uotcs_lab.server.class_hub import ClassHub
    from uotcs_lab.main import Lab

    assert pickle.loads(pickle.dumps(Row("tab 1.0", None, name="Bea"))).name == "Bea"  # what the hub's proxy sends
    hub = ClassHub(4)
    labs = [Lab("127.0.0.1", 0, warm=False, instructor_token=TOKEN, hub=hub, worker=w) for w in (0, 1)]
    try:
        (_ta, sa), (tb, sb) = open_session(labs[0], raw_tab), open_session(labs[1], raw_tab)
        assert labs[0].desk.check_token(sa, TOKEN)
        _type_name(tb, "Bea")  # in worker 1; the instructor's tab is in worker 0
        assert wait_until(
            lambda: [(r.tab, r.name) for r in labs[0].desk.class_rows(sa)] == [("tab 0.0", ""), ("tab 1.0", "Bea")], 10
        )
        labs[0].desk.set_name_required(sa, True)
        assert wait_until(lambda: labs[1].desk.name_required(), 5)
        assert f"| *{NO_NAME}* | tab 0.0 (you) |" in labs[0].desk.overview_text(sa)
        labs[0].desk.set_control(sa, "noise", "locked", "we measure without noise")
        want = "**Locked by the instructor:** sensor noise — we measure without noise"
        assert wait_until(lambda: want in sb.view.lesson.title.content, 5)
        _tc, sc = open_session(labs[1], raw_tab)  # opened later, in the other worker
        assert want in sc.view.lesson.title.content and sc.name_field.notice.visible
        assert sc.view.handles["rig"]["noise"].hint == "Locked by the instructor — we measure without noise"
    finally:
        for lab in labs:
            lab.stop()
