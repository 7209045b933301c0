"""The class's scores as gradebook import files for Moodle and Canvas.

Why: the class overview's results CSV (``overview.results_csv``) lists every outcome of
every tab -- what an instructor reads, not what a learning management system (LMS) can
take in. An LMS gradebook imports one row per student and one column per grade item, the
student named by a field it can match to an account. This module turns the overview's
rows (:class:`~uotcs_lab.classroom.overview.Row`) into that: :func:`scores` computes the
grade items and each student's score on each, :func:`moodle_csv` and :func:`canvas_csv`
write them in each system's import format. Pure functions, no viser: the instructor desk
calls them on the rows it already collects for the overview.

Who is who. The student is ``Row.name``, the name the tab's student gave. In a JupyterHub
course whose hub logs in through the LMS (LTI) the name to give is the hub user name,
which is then the student's LMS login; the import matches a student only if the name is
exactly that login. A row without a name cannot be matched by any gradebook: it is left
out and its tab listed in ``skipped``.

Scores (0 to 100, rounded to 2 decimals):

* one item per lesson seen, ``UOTCS <lesson title> (<lesson name>)``: 100 x outcomes
  passed / the lesson's outcomes (``Progress.statuses``); an outcome not yet decided
  ("waiting" or "measuring") counts as not passed. A row whose progress lists no outcomes
  (a lesson without any, or a run not yet ticked) adds no item and no score;
* one item per mystery fault round seen, ``UOTCS mystery round <round id>``: 25 for each
  part of the diagnosis that is right of the four ``Score`` judges (component, kind,
  onset, size); a tab in the round that has submitted no diagnosis scores 0;
* a student with several rows for one item (two tabs) gets the best of them.

Every text cell a student or a lesson file wrote (names, lesson titles, round ids) goes
through :func:`~uotcs_lab.classroom.names.csv_cell` (formula-safe), and an item name is
one line (runs of white space made one space).

Moodle -- "Grade import", https://docs.moodle.org/311/en/Grade_import (the current
page's text as of 4.5 is in its revision history,
https://docs.moodle.org/405/en/index.php?diff=141743&oldid=32696&title=Grade_import):
grades may be imported from a CSV file; after the upload the teacher previews it and
"choose[s] the column mapping" -- "Map from" (a column of the file) and "Map to" (a user
field; the page names userid, useremail and useridnumber) identify the user, and each
other column is mapped to a grade item; a grade above 100 % is refused unless the site's
'unlimitedgrades' setting allows it. Moodle's importer
(https://github.com/moodle/moodle/blob/0289d8c7665458f8ffc47e34527598e15523f104/grade/import/csv/classes/load_data.php)
also maps to ``username``, creates a "new grade item" named by the column's header when
the teacher picks that, and reads "-" as no grade (an empty cell too, but only for an
existing item). So :func:`moodle_csv` writes a ``Username`` column, then one column per
grade item headed by its name, "-" where a student has no score; UTF-8, comma separated
(the import form's defaults).

Canvas -- Instructure's Instructor Guide "How do I import grades in the Gradebook?",
https://community.canvaslms.com/t5/Instructor-Guide/How-do-I-import-grades-in-the-Gradebook/ta-p/807.
The search tool this module was written with could NOT retrieve that page's text. What is
used instead, and said here as what it is: a quotation of the guide's column list in
ucfopen/Materia issue 1071 (https://github.com/ucfopen/Materia/issues/1071: "Student
Name, Student ID, SIS User ID (only required if you use SIS), SIS Login ID (only
required if you use SIS), Section, Assignment"), and Canvas's importer itself
(https://github.com/instructure/canvas-lms/blob/01c4c24f77f95af2c76ca21f552e43d2d8ec98b6/lib/gradebook_importer.rb).
The importer requires the header to begin ``Student``, ``ID``, then ``SIS User ID``,
``SIS Login ID`` and ``Section`` as the last student column; it finds a student by
``ID`` (Canvas's own user id), else by ``SIS User ID``, else by ``SIS Login ID`` (the
login's unique id), else by the name in ``Student``; it reads a row whose first cell
holds "Points Possible" as each assignment's points (not a student); it takes a header
``title (digits)`` as the assignment with that Canvas id (``Assignment.title_and_id`` in
Canvas's assignment model), any other header as the assignment of that title, or a new
one. So :func:`canvas_csv` writes ``Student`` (the name, for the import's preview),
``ID`` empty (Canvas's internal user id: the lab cannot know it), ``SIS User ID`` empty
(the institution's student number: the lab does not know it either), ``SIS Login ID`` =
the name (the hub user name, i.e. the login, which Canvas matches), ``Section`` empty
(the header is required, the value is not used to match), then one column per item and a
"Points Possible" row of 100 under each item. An item name that would end in
``(digits)`` gets ``(#digits)`` so that Canvas never reads it as an assignment id; a
name holding "Points Possible" is left out of the ``Student`` cell (its login still
matches) so that the row is not read as the points row.
"""

from __future__ import annotations

import csv
import io
import re

from .names import csv_cell
from .overview import Row

__all__ = [
    "scores",
    "moodle_csv",
    "canvas_csv",
    "MOODLE_ID_COLUMN",
    "MOODLE_NO_GRADE",
    "CANVAS_COLUMNS",
    "POINTS_POSSIBLE",
    "POINTS_POSSIBLE_LABEL",
    "PARTS",
]

MOODLE_ID_COLUMN = "Username"  # the teacher maps it to the user field "username"
MOODLE_NO_GRADE = "-"  # what Moodle's importer reads as no grade (for new and existing items)
CANVAS_COLUMNS = ("Student", "ID", "SIS User ID", "SIS Login ID", "Section")  # in this order
POINTS_POSSIBLE = 100  # every item is scored out of 100
POINTS_POSSIBLE_LABEL = "Points Possible"  # the first cell of Canvas's points row
PARTS = ("component", "kind", "onset", "size")  # the parts of a diagnosis Score judges, 25 each
_CANVAS_ID = re.compile(r"\s\((\d+)\)$")  # Canvas's Assignment.title_and_id: "title (id)"


def _item(text: str) -> str:
    """An item name: one line, never "... (digits)" (Canvas reads that as an assignment id)."""
    name = " ".join(str(text).split())
    return _CANVAS_ID.sub(r" (#\1)", name)


def _lesson_item(p) -> str:
    return _item(f"UOTCS {p.title} ({p.name})")


def _round_item(round_id: str) -> str:
    return _item(f"UOTCS mystery round {round_id}")


def _lesson_score(p) -> float:
    passed, _failed, _undecided = p.counts()
    return round(100.0 * passed / len(p.statuses), 2)


def _round_score(m) -> float:
    s = m.score
    if s is None:  # no diagnosis submitted
        return 0.0
    return round(100.0 / len(PARTS) * sum(bool(getattr(s, part)) for part in PARTS), 2)


def scores(rows: list[Row]) -> tuple[list[str], dict[str, dict[str, float]], list[str]]:
    """The grade items, each student's scores and the tabs left out (module docstring).

    Returns ``(items, students, skipped)``: the item names in the order first seen (the
    lessons' before the rounds'), ``{student name: {item name: score}}`` (students in
    name order; an item a student has no score on is absent) and the tabs of the rows
    without a name."""
    lessons: list[str] = []
    rounds: list[str] = []
    students: dict[str, dict[str, float]] = {}
    skipped: list[str] = []
    for r in rows:
        if not isinstance(r, Row):
            raise TypeError(f"a gradebook row must be an overview Row, not {type(r).__name__}")
        if not r.name.strip():
            skipped.append(r.tab)
            continue
        got: list[tuple[str, float]] = []
        p = r.progress
        if p is not None and p.statuses:
            item = _lesson_item(p)
            if item not in lessons:
                lessons.append(item)
            got.append((item, _lesson_score(p)))
        m = r.mystery
        if m is not None:
            item = _round_item(m.round)
            if item not in rounds:
                rounds.append(item)
            got.append((item, _round_score(m)))
        if not got:
            continue
        mine = students.setdefault(r.name, {})
        for item, value in got:
            mine[item] = max(value, mine.get(item, value))
    return lessons + rounds, {name: students[name] for name in sorted(students)}, skipped


def _number(value: float) -> str:
    return f"{value:.2f}".rstrip("0").rstrip(".")


def moodle_csv(rows: list[Row]) -> bytes:
    """Moodle's "Import grades from CSV file": ``Username``, then one column per item
    (header = the item's name), one line per student, "-" for no score; UTF-8, commas."""
    items, students, _skipped = scores(rows)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow([MOODLE_ID_COLUMN, *(csv_cell(i) for i in items)])
    for name, mine in students.items():
        w.writerow([csv_cell(name), *(_number(mine[i]) if i in mine else MOODLE_NO_GRADE for i in items)])
    return out.getvalue().encode("utf-8")


def canvas_csv(rows: list[Row]) -> bytes:
    """Canvas's Gradebook import: ``Student, ID, SIS User ID, SIS Login ID, Section``, one
    column per item, a "Points Possible" row (100 each), one line per student with the
    name as its SIS Login ID; ``ID``, ``SIS User ID`` and ``Section`` empty (module
    docstring), an empty cell for no score; UTF-8, commas."""
    items, students, _skipped = scores(rows)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow([*CANVAS_COLUMNS, *(csv_cell(i) for i in items)])
    w.writerow([POINTS_POSSIBLE_LABEL, "", "", "", "", *(str(POINTS_POSSIBLE) for _ in items)])
    for name, mine in students.items():
        login = csv_cell(name)
        shown = "" if POINTS_POSSIBLE_LABEL in login else login
        w.writerow([shown, "", "", login, "", *(_number(mine[i]) if i in mine else "" for i in items)])
    return out.getvalue().encode("utf-8")
