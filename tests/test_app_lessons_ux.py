"""The lab as students and instructors use it, without a browser: step rows frozen when a
later disturbance would contaminate them, typed numbers parsed or refused with their
range, pushes both ways on every axis, the lesson catalogue (groups, titles), the
instructor's defaults, message area and class overview."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uotcs_lab.live.loop import LabLoop
from uotcs_lab.panels.step_table import metrics_markdown
from uotcs_lab.classroom.instructor import NotInstructor
from uotcs_lab.live.limits import RefusedChange
from uotcs_lab.live.session import Session
from uotcs_lab.live.step_events import StepEvent, input_changes

from test_app_session import run


def _flc_session(loop: LabLoop) -> Session:
    s = Session(loop.dt, seed=2)
    loop.add(s)
    return s


def _main_row(md: str, axis: str = "elevation") -> list[str]:
    line = next(line for line in md.splitlines() if line.startswith(f"| {axis} "))
    return [c.strip() for c in line.strip("|").split("|")]


# --------------------------------------------------------------------------- step rows
def test_a_push_freezes_the_step_row_and_later_samples_do_not_change_it():
    loop = LabLoop()
    s = _flc_session(loop)
    t = run(loop, 0.2)
    s.inputs.set_setpoint("elevation", -10.0)
    t = run(loop, 3.0, t0=t)
    s.inputs.push(60.0)
    t = run(loop, 0.2, t0=t)
    ev = s.run.steps["elevation"]
    assert ev.frozen("main") is not None and ev.frozen("main").reason == "push"
    assert ev.frozen("main").t == pytest.approx(3.2, abs=0.1)
    cache: dict = {}
    frozen_md = metrics_markdown(s.run, cache)
    row = _main_row(frozen_md)
    assert row[0].endswith(", frozen") and "elevation — push at 3.2 s" in frozen_md
    # Measured up to the push only: the same numbers as the record cut there.
    from uotcs_core.metrics import step_metrics

    h = s.run.history.last()
    cut = h[:, 0] <= ev.frozen("main").t + 1e-9
    m = step_metrics(h[cut, 0], np.degrees(h[cut, 2]), t_step=ev.t, y_final_ref=ev.ref_deg)
    shown = lambda v: "0" if round(v, 1) == 0 else f"{v:.1f}"  # noqa: E731 — no "0.0", no "-0.0"
    assert row[2] == f"{shown(m.overshoot_pct)} %" and row[3] == f"{shown(m.undershoot_pct)} %"
    # The push threw the beam far past the setpoint; the frozen row does not know it.
    s.inputs.push(120.0)
    run(loop, 4.0, t0=t)
    assert _main_row(metrics_markdown(s.run, cache)) == row
    assert _main_row(metrics_markdown(s.run, {})) == row  # not only the cache: the data is cut


def test_parameter_and_controller_changes_freeze_and_a_new_step_measures_again():
    loop = LabLoop()
    s = _flc_session(loop)
    t = run(loop, 0.2)
    s.inputs.set_setpoint("elevation", -10.0)
    t = run(loop, 1.0, t0=t)
    s.inputs.set_params(Lw=0.25)
    t = run(loop, 0.2, t0=t)
    assert s.run.steps["elevation"].frozen("main").reason == "Lw change"
    s.inputs.set_setpoint("elevation", 0.0)  # a new step: a fresh, live row
    t = run(loop, 0.5, t0=t)
    ev = s.run.steps["elevation"]
    assert ev.frozen("main") is None and ev.ref_deg == pytest.approx(0.0)
    assert ", frozen" not in _main_row(metrics_markdown(s.run))[0]
    cfg = s.inputs.snapshot().config
    s.inputs.set_controller(cfg.__class__(**{**cfg.__dict__, "gains": {"elevation": {"ko": 12.0}}}))
    run(loop, 0.2, t0=t)
    assert s.run.steps["elevation"].frozen("main").reason == "gain change"


def test_which_changes_freeze_which_rig():
    s = Session(0.002)
    old = s.inputs.snapshot()
    s.inputs.set_speed(2.0)
    s.inputs.set_setpoint("pitch", 5.0)
    assert input_changes(old, s.inputs.snapshot()) == []  # speed and setpoints are the experiment itself
    s.inputs.set_saturation(f_max=0.4)
    s.inputs.set_noise(0.5)
    s.inputs.set_friction(travel=0.1)
    s.inputs.set_plant("bench")
    reasons = dict(input_changes(old, s.inputs.snapshot()))
    assert reasons == {
        "saturation change": ("main", "ghost"),
        "sensor noise change": ("main", "ghost"),
        "friction change": ("main", "ghost"),
        "rig change": ("main", "ghost"),
    }
    ev = StepEvent(1.0, -30.0, 0.0).freeze(("main",), 2.0, "controller change")
    assert ev.frozen("ghost") is None and ev.freeze(("main", "ghost"), 3.0, "push").frozen("main").t == 2.0


def test_pushes_both_ways_on_every_axis_kick_the_rates():
    from uotcs_lab.panels.rig import PUSHES

    assert {a: sorted(k.values()) for a, k in PUSHES.items()} == {
        "elevation": [-30.0, 30.0],
        "pitch": [-60.0, 60.0],
        "travel": [-30.0, 30.0],
    }
    loop = LabLoop()
    s = _flc_session(loop)
    t = run(loop, 0.1)
    for kw, i in (("travel_rate_deg_s", 3), ("pitch_rate_deg_s", 5), ("elevation_rate_deg_s", 4)):
        for sign in (-1.0, 1.0):
            before = s.run.main.x[i]
            s.inputs.push(**{"elevation_rate_deg_s": 0.0, kw: sign * 30.0})
            loop.tick(t + 1e-4)  # takes the command, steps almost nothing
            t += 1e-4
            assert math.degrees(s.run.main.x[i] - before) == pytest.approx(sign * 30.0, abs=3.0), (kw, sign)
            t = run(loop, 0.5, t0=t)


# --------------------------------------------------------------------------- typed numbers
@pytest.mark.parametrize(
    "text, value",
    [
        ("1e6", 1e6),
        ("0.5", 0.5),
        ("5e-1", 0.5),
        ("-2", -2.0),
        ("−2", -2.0),
        (" .25 ", 0.25),
        ("1E3", 1000.0),
        ("+3", 3.0),
    ],
)
def test_typed_numbers_are_read_as_written(text, value):
    from uotcs_lab.live.typed_numbers import parse_number

    assert parse_number(text, "kp", -1e7, 1e7, "N/rad") == value


@pytest.mark.parametrize(
    "text, why",
    [
        ("abc", "is not a number"),
        ("1,5", "decimal point as '.'"),
        ("1_000", "is not a number"),
        ("0x10", "is not a number"),
        ("nan", "is not a number"),
        ("inf", "is not a number"),
        ("1e", "is not a number"),
        ("", "is not a number"),
        ("1e6", "out of range; allowed 0 to 100 1/rad"),
        ("1e400", "out of range"),
    ],
)
def test_anything_else_is_refused_naming_the_text_and_the_range(text, why):
    from uotcs_lab.live.limits import RefusedChange
    from uotcs_lab.live.typed_numbers import parse_number

    with pytest.raises(RefusedChange) as info:
        parse_number(text, "ke", 0.0, 100.0, "1/rad")
    msg = str(info.value)
    assert why in msg and f"ke = {text!r}" in msg and "0 to 100 1/rad" in msg


def test_the_settler_takes_only_the_last_value_after_the_pause_and_a_valid_one_cancels_a_refusal():
    from uotcs_lab.live.typed_numbers import Settler

    now = [0.0]
    s = Settler(clock=lambda: now[0])
    ran = []
    for text in ("1", "1e", "1e6"):  # keystrokes 0.1 s apart: only the last one counts
        s.later("ke", 0.8, lambda text=text: ran.append(text))
        now[0] += 0.1
        assert s.run_due() == 0
    now[0] += 0.8
    assert s.run_due() == 1 and ran == ["1e6"]
    s.later(("refuse", 1), 0.8, lambda: ran.append("refused"))
    s.cancel(("refuse", 1))  # the typing went on to a valid value
    now[0] += 1.0
    assert s.run_due() == 0 and ran == ["1e6"]
    s.later("bad", 0.0, lambda: 1 / 0)
    s.later("good", 0.0, lambda: ran.append("after a failing one"))
    assert s.run_due() == 2 and ran[-1] == "after a failing one"


# --------------------------------------------------------------------------- lessons on offer
def _own_folder(tmp_path):
    from test_app_lessons import SHORT

    (tmp_path / "mine.toml").write_text(SHORT.replace("Short steps", "My lesson"), encoding="utf-8")
    (tmp_path / "course.toml").write_text(
        SHORT.replace('title = "Short steps"', 'title = "Week 2"\ngroup = "My course"'), encoding="utf-8"
    )
    (tmp_path / "fig11.toml").write_text(SHORT.replace("Short steps", "Our fig. 11"), encoding="utf-8")
    (tmp_path / "broken.toml").write_text('title = "x"\nduration_s = -1\n', encoding="utf-8")


def test_the_catalogue_groups_own_lessons_first_then_the_papers_figures_and_teaching(tmp_path):
    from uotcs_lab.classroom.lesson_catalog import OWN_GROUP, catalog, groups

    _own_folder(tmp_path)
    entries = catalog(tmp_path)
    assert groups(entries)[:4] == [OWN_GROUP, "My course", "Paper figures", "Teaching"]
    by_name = {e.name: e for e in entries}
    assert by_name["mine"].label == "My lesson" and by_name["course"].group == "My course"
    assert by_name["fig11"].title == "Our fig. 11" and by_name["fig11"].own  # the own file takes the name
    assert [e.name for e in entries].count("fig11") == 1
    assert by_name["broken"].lesson is None and "duration_s" in by_name["broken"].problem
    assert by_name["fig12"].label.startswith("Fig. 12") and by_name["meet_the_rig"].group == "Teaching"
    shipped = catalog(None)
    assert groups(shipped)[:2] == ["Paper figures", "Teaching"] and not any(e.own for e in shipped)
    assert [e.name for e in shipped if e.group == "Paper figures"][:3] == ["fig6", "fig7a", "fig7b"]


def test_the_page_title_names_the_running_lesson():
    from uotcs_core.experiments.lessons import load_lesson
    from uotcs_lab.panels.lesson import page_title

    assert page_title(load_lesson("fig11")).startswith("Fig. 11: elevation")
    assert page_title(None) == "UOTCS Lab"


def test_the_startup_line_names_the_lesson(monkeypatch, capsys):
    import uotcs_lab.main as lab_main

    def no_server(*_args, **_kwargs):  # the line is printed before the server starts
        raise KeyboardInterrupt

    monkeypatch.setattr(lab_main, "Lab", no_server)
    assert lab_main.main(["--port", "0", "--lesson", "fig11"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert (
        first.startswith("uotcs-lab: starting the server")
        and "with lesson fig11 “Fig. 11: elevation −30° → 0°, FLC against PID”" in first
    ), first


# --------------------------------------------------------------------------- the instructor's desk
class _Client:
    client_id = 7

    def __init__(self):
        self.notes, self.files = [], []

    def add_notification(self, title, body, **_):
        self.notes.append((title, body))

    def send_file_download(self, name, data, **_):
        self.files.append((name, data))


def test_the_class_overview_and_its_csv_follow_each_tabs_progress():
    import csv
    import io

    from uotcs_core.experiments.lessons import evaluate_outcomes, load_lesson
    from uotcs_lab.classroom.overview import CSV_COLUMNS, Progress, Row, overview_markdown, results_csv

    lesson = load_lesson("fig11")
    t = np.linspace(0.0, 25.0, 1251)
    x = np.zeros((t.size, 3))
    x[:, 1] = np.radians(-30.0 * np.exp(-t))  # a quick, clean rise to 0 deg: no overshoot, settled
    u = np.full((t.size, 2), 0.2)
    done = evaluate_outcomes(lesson, t, x, u, compare=(x, u), t_now=25.0)  # the ghost flew the same
    rows = [
        Row("tab 1", Progress.now(lesson, 1, 1, 25.0, done), you=True),
        Row("tab 2", None),
        Row("tab 3", Progress.now(lesson, 1, 1, 3.0, evaluate_outcomes(lesson, t[:151], x[:151], t_now=3.0))),
    ]
    md = overview_markdown(rows)
    lines = md.splitlines()
    assert lines[2].startswith("| — | tab 1 (you) | `fig11` Fig. 11") and "finished (25 s)" in lines[2]  # no name
    passed = sum(1 for s in done if s.state == "done" and s.passed)
    assert 0 < passed < len(done) and f"{passed} passed, {len(done) - passed} failed |" in lines[2]
    assert "*free lab*" in lines[3] and "step 1 of 1 · 3 of 25 s" in lines[4] and "to come" in lines[4]
    table = list(csv.DictReader(io.StringIO(results_csv(rows).decode("utf-8"))))
    assert list(table[0]) == list(CSV_COLUMNS)
    mine = [r for r in table if r["tab"] == "tab 1"]
    assert len(mine) == len(lesson.outcomes) and {r["result"] for r in mine} <= {"passed", "failed"}
    assert [r["state"] for r in table if r["tab"] == "tab 2"] == ["free lab"]
    assert all(r["result"] == "" for r in table if r["tab"] == "tab 3" and r["state"] != "done")


def test_broadcasts_stay_in_the_message_area_until_dismissed_and_push_defaults_to_the_running_lesson():
    import viser

    from uotcs_core.experiments.lessons import load_lesson
    from uotcs_lab.classroom.instructor import InstructorDesk

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        a, b = Session(0.002), Session(0.002)
        a.client, b.client = _Client(), _Client()
        a.instructor = True
        desk = InstructorDesk("a-token-of-22-chars-xx", sessions=lambda: [a, b], clients=lambda: {1: a.client})
        inbox = desk.build_inbox(server.gui, b)
        assert not inbox.area.visible and not inbox.dismiss_button.visible
        desk.broadcast(a, "Look at the overshoot")
        desk.broadcast(a, "Now press reset")
        assert inbox.area.visible and inbox.dismiss_button.visible
        assert inbox.area.content.index("Now press reset") < inbox.area.content.index("Look at the overshoot")
        inbox.dismiss()
        assert not inbox.area.visible and inbox.messages == []
        a.inputs.apply_lesson(load_lesson("fig12"))
        assert desk.default_lesson(a) == "fig12" and "Fig. 12" in desk.title_of("fig12")
        assert desk.send_results(a) > 0 and a.client.files[0][0] == "class_results.csv"
        assert a.client.files[0][1].decode().splitlines()[0].startswith("tab,name,lesson,title")
        # The same rows as gradebook files (the class service offers them too).
        assert desk.send_gradebook(a, "Moodle") > 0 and a.client.files[1][0] == "class_moodle_gradebook.csv"
        moodle = a.client.files[1][1].decode().splitlines()
        assert moodle == ["Username"]  # no lesson panel here, so no score: the students with one are test_gradebook's
        desk.send_gradebook(a, "Canvas")
        assert a.client.files[2][1].decode().startswith("Student,ID,SIS User ID,SIS Login ID,Section")
        with pytest.raises(RefusedChange, match="allowed: Moodle, Canvas"):
            desk.send_gradebook(a, "Blackboard")
        with pytest.raises(NotInstructor):
            desk.send_gradebook(b, "Moodle")
    finally:
        server.stop()


def test_the_picker_shows_titles_by_group_previews_and_names_only_what_it_offers():
    import types

    import viser

    from uotcs_core.experiments.lessons import load_lesson
    from uotcs_lab.panels.lesson_picker import FREE_GROUP, FREE_LAB, LessonPicker

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        p = LessonPicker(server.gui, None, None)
        assert p.group.options == ("Paper figures", "Teaching", FREE_GROUP)
        assert p.lesson.options[0].startswith("Fig. 6:") and "fig12" not in p.lesson.options  # titles, not files
        assert p.preview.visible and "`fig6`" in p.preview.content and p.picked() == "fig6"
        student = types.SimpleNamespace(client=object())
        p.group.value = "Teaching"
        p._group_changed(student)
        assert p.lesson.value == p.lesson.options[0] and p.entry(p.picked()).group == "Teaching"
        p.show(load_lesson("fig11"))  # loaded: the lesson's own card shows it, no preview
        assert (p.group.value, p.picked(), p.preview.visible) == ("Paper figures", "fig11", False)
        p.lesson.value = "Fig. 12: pitch-only manoeuvre 0 → 5° at −30°"
        p._lesson_changed(student)
        assert p.preview.visible and "`fig12`" in p.preview.content
        p.lesson.value = "a title nobody offers"
        assert p.picked() is None
        p.show(None)
        assert (p.group.value, p.lesson.value, p.picked()) == (FREE_GROUP, FREE_LAB, FREE_LAB)
    finally:
        server.stop()


def test_lesson_to_push_follows_the_instructors_running_lesson():
    import viser

    from uotcs_core.experiments.lessons import load_lesson
    from uotcs_lab.classroom.instructor import InstructorDesk, _Tools

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        a = Session(0.002)
        a.client, a.instructor = _Client(), True
        a.inputs.apply_lesson(load_lesson("fig11"))
        desk = InstructorDesk("a-token-of-22-chars-xx", sessions=lambda: [a], clients=dict)
        tools = _Tools(desk, server.gui, a)
        assert tools.lesson.value == "fig11"
        tools.lesson.value = "fig13"  # the instructor's own choice stands ...
        desk._refresh_overview(a, tools)
        assert tools.lesson.value == "fig13"
        a.inputs.apply_lesson(load_lesson("meet_the_rig"))  # ... until the tab runs another lesson
        desk._refresh_overview(a, tools)
        assert tools.lesson.value == "meet_the_rig" and "Meet the rig" in tools.lesson_title.content
    finally:
        server.stop()
