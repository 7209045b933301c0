"""Gradebook import files (``uotcs_lab.classroom.gradebook``): the scores, Moodle's and
Canvas's columns, what is left out, formula-safe cells, and docs/gradebook.md's example
being what ``benchmarks/gradebook_example.py`` prints today."""

from __future__ import annotations

import csv
import io
import subprocess
import sys
from pathlib import Path

import pytest

from uotcs_core.experiments.lessons import Outcome, OutcomeStatus
from uotcs_core.experiments.mystery import Diagnosis, Draw, Score, score
from uotcs_lab.classroom.gradebook import (
    CANVAS_COLUMNS,
    MOODLE_ID_COLUMN,
    MOODLE_NO_GRADE,
    canvas_csv,
    moodle_csv,
    scores,
)
from uotcs_lab.classroom.overview import Progress, Row, RoundResult

ROOT = Path(__file__).resolve().parents[1]
LESSON = "UOTCS Elevation step (elevation_step)"
ROUND = "UOTCS mystery round r1"
OUTCOME = Outcome("elevation", "overshoot_pct", "<=", 5.0)


def _progress(*states, name="elevation_step", title="Elevation step") -> Progress:
    """A lesson run whose outcomes stand at ``states``: "pass", "fail", "waiting" or "measuring"."""
    statuses = tuple(
        OutcomeStatus(
            OUTCOME,
            "done" if s in ("pass", "fail") else s,
            1.0,
            {"pass": True, "fail": False}.get(s, True if s == "measuring" else None),
            0.0,
            10.0,
        )
        for s in states
    )
    return Progress(name, title, 1, 1, 1, 10.0, 10.0, statuses)


def _round(parts=None, round_id="r1") -> RoundResult:
    """A round's result: ``parts`` = (component, kind, onset, size) right or not; None: no diagnosis."""
    if parts is None:
        return RoundResult(round_id)
    s = Score(*parts, correct=all(parts))
    return RoundResult(round_id, Diagnosis.checked("no fault"), s)


def _table(data: bytes) -> list[list[str]]:
    return list(csv.reader(io.StringIO(data.decode("utf-8"))))


# ------------------------------------------------------------------------------------ scores
def test_two_of_three_outcomes_score_66_67_and_undecided_ones_count_as_not_passed():
    rows = [
        Row("tab 1", _progress("pass", "pass", "fail"), name="ann"),
        Row("tab 2", _progress("pass", "measuring", "waiting"), name="bob"),  # "measuring" passing so far
    ]
    items, students, skipped = scores(rows)
    assert items == [LESSON]
    assert students == {"ann": {LESSON: 66.67}, "bob": {LESSON: 33.33}}
    assert skipped == []


@pytest.mark.parametrize(
    "parts, expected",
    [
        ((True, True, True, True), 100.0),
        ((True, True, True, False), 75.0),
        ((True, False, True, False), 50.0),
        ((False, True, False, False), 25.0),
        ((False, False, False, False), 0.0),
        (None, 0.0),  # in the round, no diagnosis submitted
    ],
)
def test_a_mystery_round_scores_25_per_part_right(parts, expected):
    items, students, _ = scores([Row("tab 1", None, name="ann", mystery=_round(parts))])
    assert items == [ROUND]
    assert students == {"ann": {ROUND: expected}}


def test_a_real_diagnosis_scored_by_the_mystery_module():
    truth = Draw("front rotor thrust loss", 12.0, 30.0)
    answer = Diagnosis.checked("front rotor", "thrust loss", 12.4, 45.0)  # size 50 % off
    m = RoundResult("r1", answer, score(truth, answer), truth)
    assert scores([Row("tab 1", None, name="ann", mystery=m)])[1] == {"ann": {ROUND: 75.0}}


def test_the_best_of_two_tabs_counts():
    rows = [
        Row("tab 1", _progress("pass", "fail", "fail"), name="ann", mystery=_round((True, True, True, True))),
        Row("tab 2", _progress("pass", "pass", "pass"), name="ann", mystery=_round(None)),
        Row("tab 3", _progress("fail", "fail", "fail"), name="ann"),
    ]
    assert scores(rows)[1] == {"ann": {LESSON: 100.0, ROUND: 100.0}}


def test_a_nameless_row_is_skipped_by_its_tab_and_nothing_gradable_adds_nobody():
    rows = [
        Row("tab 1", _progress("pass"), name=""),
        Row("tab 2", None, name="cy"),  # free lab: no item, no line
        Row("tab 3", _progress(), name="dee"),  # no outcomes listed: no item
        Row("tab 4", _progress("pass", "fail"), name="ann"),
    ]
    items, students, skipped = scores(rows)
    assert skipped == ["tab 1"]
    assert items == [LESSON]
    assert students == {"ann": {LESSON: 50.0}}
    assert [r[0] for r in _table(moodle_csv(rows))] == [MOODLE_ID_COLUMN, "ann"]


def test_items_are_lessons_then_rounds_in_the_order_first_seen_and_students_sorted():
    rows = [
        Row("t1", _progress("pass", name="b_lesson", title="B"), name="zed", mystery=_round(None, "r2")),
        Row("t2", _progress("pass", name="a_lesson", title="A"), name="amy", mystery=_round(None, "r1")),
    ]
    items, students, _ = scores(rows)
    assert items == ["UOTCS B (b_lesson)", "UOTCS A (a_lesson)", "UOTCS mystery round r2", "UOTCS mystery round r1"]
    assert list(students) == ["amy", "zed"]


def test_a_row_that_is_not_a_row_is_refused_by_name():
    with pytest.raises(TypeError, match="overview Row, not dict"):
        scores([{"name": "ann"}])


# ------------------------------------------------------------------------------------ Moodle
def test_moodle_file_username_then_one_column_per_item_and_dash_for_no_score():
    rows = [
        Row("tab 1", _progress("pass", "pass", "fail"), name="ann", mystery=_round((True, True, True, False))),
        Row("tab 2", _progress("pass", "pass", "pass"), name="bob"),
    ]
    assert _table(moodle_csv(rows)) == [
        ["Username", LESSON, ROUND],
        ["ann", "66.67", "75"],
        ["bob", "100", "-"],
    ]


# ------------------------------------------------------------------------------------ Canvas
def test_canvas_file_columns_in_canvas_order_points_possible_row_and_login_column():
    rows = [
        Row("tab 1", _progress("pass", "pass", "fail"), name="ann", mystery=_round((True, False, False, False))),
        Row("tab 2", _progress("pass", "fail", "waiting"), name="bob"),
    ]
    table = _table(canvas_csv(rows))
    assert CANVAS_COLUMNS == ("Student", "ID", "SIS User ID", "SIS Login ID", "Section")
    assert table[0] == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section", LESSON, ROUND]
    assert table[1] == ["Points Possible", "", "", "", "", "100", "100"]
    assert table[2] == ["ann", "", "", "ann", "", "66.67", "25"]
    assert table[3] == ["bob", "", "", "bob", "", "33.33", ""]
    assert len(table) == 4


def test_canvas_never_reads_an_item_as_an_assignment_id_nor_a_student_as_the_points_row():
    rows = [
        Row("t1", _progress("pass", name="42", title="Intro"), name="Points Possible fan"),
        Row("t2", None, name="ann", mystery=_round((True, True, True, True), "x (7)")),
    ]
    table = _table(canvas_csv(rows))
    assert table[0][5:] == ["UOTCS Intro (#42)", "UOTCS mystery round x (#7)"]
    points_rows = [r for r in table if "Points Possible" in r[0]]
    assert points_rows == [["Points Possible", "", "", "", "", "100", "100"]]
    assert ["", "", "", "Points Possible fan", "", "100", ""] in table  # matched by its login all the same


# ------------------------------------------------------------------------------- formula-safe
def test_names_titles_and_round_ids_are_formula_safe_in_both_files():
    evil = '=HYPERLINK("http://evil.example","x")'
    rows = [
        Row("t1", _progress("pass", title="+SUM(A1)\nline two", name="-x"), name=evil),
        Row("t2", None, name='@bob, the "builder"', mystery=_round((True, True, True, True), "=1+1")),
    ]
    moodle, canvas = _table(moodle_csv(rows)), _table(canvas_csv(rows))
    assert moodle[0] == ["Username", "UOTCS +SUM(A1) line two (-x)", "UOTCS mystery round =1+1"]
    assert [r[0] for r in moodle[1:]] == ['\'=HYPERLINK("http://evil.example","x")', '\'@bob, the "builder"']
    logins = [r[3] for r in canvas[2:]]
    assert logins == [r[0] for r in moodle[1:]]
    assert [r[0] for r in canvas[2:]] == logins
    for table in (moodle, canvas):
        for row in table:  # Moodle's no-grade "-" alone is the importer's marker, no formula
            assert not any(c.startswith(("=", "+", "-", "@", "\t", "\r")) for c in row if c != MOODLE_NO_GRADE), row


# ---------------------------------------------------------------------------------- the docs
def test_the_docs_show_what_the_example_prints_today():
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "gradebook_example.py")],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        timeout=120,
    ).stdout
    assert "Username," in out and "Points Possible,,,,," in out
    doc = (ROOT / "docs" / "gradebook.md").read_text(encoding="utf-8")
    shown = f"```\n$ python benchmarks/gradebook_example.py\n{out}```\n"
    assert shown in doc, "docs/gradebook.md is stale: paste the output of `python benchmarks/gradebook_example.py`"
