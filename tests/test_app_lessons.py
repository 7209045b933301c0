"""Lessons in the lab, without a browser: the loop plays the schedule on the session's
clock, the panel ticks the outcomes off as the headless run does, locked and hidden
controls are refused whatever a page sends, widgets follow changes made by code, and a
broken lesson shows its card while the server goes on serving every tab."""

from __future__ import annotations

import os

import math
import time

import numpy as np
import pytest

from uotcs_lab import viser_compat
from uotcs_lab.live.history import History
from uotcs_core.controls import CONTROL_LABELS
from uotcs_lab.live.limits import ControlLocked, RefusedChange
from uotcs_lab.live.loop import LabLoop
from uotcs_lab.main import parse_args
from uotcs_lab.classroom.lesson_catalog import OWN_GROUP
from uotcs_lab.panels.lesson import FREE_LAB, ICONS, error_card, outcomes_markdown, schedule_markdown
from uotcs_lab.panels.lesson_picker import FREE_GROUP
from uotcs_lab.panels.lesson_controls import USER_GRACE_S, Follower, control_states
from uotcs_lab.live.session import Session
from uotcs_core.experiments.lessons.schema import CONTROL_NAMES
from uotcs_core.experiments.lessons import LessonError, evaluate_outcomes, load_lesson, parse_lesson, run_lesson

from test_app_session import run
from _labtools import markdowns as _markdowns
from _labtools import wait_until as _wait

# A short lesson: rests at -30 deg, steps to -20 deg at 0.5 s and to -25 deg at 1.5 s.
SHORT = """
title = "Short steps"
balance_at_deg = -30
duration_s = 4
[initial]
elevation_deg = -30
[controls]
locked = ["elevation_setpoint", "frames"]
shown = ["elevation_setpoint", "pitch_setpoint", "travel_setpoint", "controller", "gains", "run", "frames",
         "compare", "saturation", "counterweight", "model", "friction", "disturbance", "export", "thrust"]
[[schedule]]
t_s = 0.5
elevation_deg = -20
[[schedule]]
t_s = 1.5
elevation_deg = -25
[[outcomes]]
axis = "elevation"
metric = "max_abs_error"
op = "<="
value = 0.5
after_step = 0
[[outcomes]]
axis = "elevation"
metric = "final_value"
op = "between"
value = [-28, -23]
[[outcomes]]
axis = "elevation"
metric = "settling_time_s"
op = "<="
value = 0.05
after_step = 2
label = "settles within 50 ms (it cannot: this one fails)"
"""


def short_lesson(tmp_path=None):
    if tmp_path is None:
        return parse_lesson(SHORT, name="short")
    path = tmp_path / "short.toml"
    path.write_text(SHORT, encoding="utf-8")
    return load_lesson(path)


# --------------------------------------------------------------------------- the loop plays it
def test_the_loop_plays_the_schedule_at_the_scheduled_controller_sample():
    lesson = short_lesson()
    loop = LabLoop()
    s = Session(loop.dt, seed=1)
    s.inputs.apply_lesson(lesson)
    loop.add(s)
    run(loop, 2.0)
    rows = s.run.history.last()
    t, ref = rows[:, 0], np.degrees(rows[:, History.COLUMNS.index("elevation_ref")])
    assert t[np.argmax(ref > -29.0)] == pytest.approx(0.5, abs=1e-9)  # first sample with the new setpoint
    assert t[np.argmax(np.isclose(ref, -25.0))] == pytest.approx(1.5, abs=1e-9)
    assert ref[0] == pytest.approx(-30.0) and s.run.lesson_step == 2
    assert math.degrees(s.inputs.snapshot().ref[1]) == pytest.approx(-25.0)  # what the sliders follow
    assert s.run.steps["elevation"].t == pytest.approx(1.5)  # the step metrics start there too


def test_a_step_moves_only_the_axes_it_names():
    loop = LabLoop()
    s = Session(loop.dt, seed=1)
    s.inputs.apply_lesson(short_lesson())
    loop.add(s)
    t = run(loop, 1.0)
    s.inputs.set_setpoint("pitch", 4.0)  # free in this lesson; the next step names elevation only
    run(loop, 1.0, t0=t)
    assert math.degrees(s.inputs.snapshot().ref[1]) == pytest.approx(-25.0) and math.degrees(
        s.inputs.snapshot().ref[2]
    ) == pytest.approx(4.0)


def test_speed_changes_the_wall_time_not_the_lesson_time():
    lesson = short_lesson()
    loop = LabLoop()
    s = Session(loop.dt, seed=1)
    s.inputs.apply_lesson(lesson)
    s.inputs.set_speed(4.0)
    loop.add(s)
    run(loop, 0.5)  # 2 s of lesson time
    rows = s.run.history.last()
    ref = np.degrees(rows[:, History.COLUMNS.index("elevation_ref")])
    assert rows[np.argmax(ref > -29.0), 0] == pytest.approx(0.5, abs=1e-9)


def test_reset_restarts_the_lesson_clock_and_its_setpoints():
    loop = LabLoop()
    s = Session(loop.dt, seed=1)
    s.inputs.apply_lesson(short_lesson())
    loop.add(s)
    t = run(loop, 2.0)
    s.inputs.request_reset()
    t = run(loop, 0.2, t0=t)
    assert s.run.t < 0.3 and s.run.lesson_step == 0 and math.degrees(s.inputs.snapshot().ref[1]) == pytest.approx(-30.0)
    run(loop, 0.5, t0=t)
    assert s.run.lesson_step == 1 and math.degrees(s.inputs.snapshot().ref[1]) == pytest.approx(-20.0)


def test_a_session_without_a_lesson_keeps_its_setpoints():
    loop = LabLoop()
    s = Session(loop.dt, seed=1)
    loop.add(s)
    s.inputs.set_setpoint("elevation", 10.0)
    run(loop, 1.0)
    assert s.run.clock_lesson is None and math.degrees(s.inputs.snapshot().ref[1]) == pytest.approx(10.0)


def test_the_live_record_gives_the_headless_outcomes():
    """The panel measures on the 50 Hz history what ``run_lesson`` measures headless."""
    lesson = short_lesson()
    loop = LabLoop()
    s = Session(loop.dt, seed=1)
    s.inputs.apply_lesson(lesson)
    loop.add(s)
    run(loop, lesson.duration_s + 0.2)
    rows = s.run.history.head(int(lesson.duration_s / 0.02) + 2)
    rows = rows[rows[:, 0] <= lesson.duration_s + 1e-9]
    cols = [History.COLUMNS.index(c) for c in ("travel", "elevation", "pitch")]
    live = evaluate_outcomes(lesson, rows[:, 0], rows[:, cols], rows[:, [10, 11]], t_now=s.run.t)
    headless = run_lesson(lesson).results
    assert [r.passed for r in live] == [r.passed for r in headless] == [True, True, False]
    for a, b in zip(live, headless):
        assert a.state == b.state == "done"
        assert a.value == pytest.approx(b.value, rel=0.02, abs=0.02)


def test_a_bench_lesson_flies_live_what_run_lesson_flies_headless():
    """plant = "bench": the live record (state, lagged thrust, command) is the headless
    run's, sample for sample, and so are the outcomes."""
    lesson = parse_lesson('plant = "bench"\n' + SHORT, name="bench")
    loop = LabLoop()
    s = Session(loop.dt, seed=1)
    s.inputs.apply_lesson(lesson)
    loop.add(s)
    assert s.inputs.snapshot().plant == "bench"
    run(loop, lesson.duration_s + 0.2)
    assert s.run.plant.name == "bench" and s.run.main.rotors is not None and s.run.main.sensors is not None
    rows = s.run.history.head(int(lesson.duration_s / 0.02) + 2)
    rows = rows[rows[:, 0] < lesson.duration_s - 1e-9]  # the headless last row repeats its held input
    headless = run_lesson(lesson)
    tr = headless.trajectory
    k = np.round(rows[:, 0] / loop.dt).astype(int)
    assert np.array_equal(rows[:, 1:7], tr.x[k])
    assert np.array_equal(rows[:, 10:12], tr.u[k]) and np.array_equal(rows[:, 12:14], tr.u_cmd[k])
    paper = run_lesson(short_lesson()).trajectory
    assert not np.allclose(tr.x, paper.x)  # the bench is another rig
    live = evaluate_outcomes(lesson, rows[:, 0], rows[:, 1:4], rows[:, [10, 11]], t_now=s.run.t)
    assert [r.passed for r in live] == [r.passed for r in headless.results]


def test_a_linear_lesson_plays_within_the_lab_range_and_shows_its_headless_outcomes():
    from uotcs_lab.panels.lesson import _headless

    lesson = load_lesson("fig6")
    loop = LabLoop()
    s = Session(loop.dt, seed=1)
    s.inputs.apply_lesson(lesson)
    loop.add(s)
    run(loop, 0.2)
    assert s.run.lesson_step >= 1 and np.all(np.abs(np.degrees(s.inputs.snapshot().ref[1:])) <= 45.0 + 1e-9)
    from uotcs_lab.studio.jobs import scheduler

    jobs = scheduler()
    finished = jobs.stats["finished"]
    _headless(lesson)
    assert _wait(lambda: _headless(lesson) is not None, 60)
    assert [r.passed for r in _headless(lesson)] == [r.passed for r in run_lesson(lesson).results]
    # Computed as a Studio run is: a job of the lab's fair scheduler, in the studio's own process
    # (off the lab's GIL), charged to the lab's CPU budget.
    assert jobs.stats["finished"] > finished and jobs.process.pid not in (None, os.getpid())


# --------------------------------------------------------------------------- text
def test_outcome_lines_show_state_and_value():
    lesson = short_lesson()
    assert "○" in outcomes_markdown(evaluate_outcomes(lesson, [], np.empty((0, 3))))
    t = np.arange(0.0, 4.01, 0.02)
    x = np.zeros((len(t), 3))
    x[:, 1] = np.radians(np.where(t <= 0.5, -30.0, -25.0))
    text = outcomes_markdown(evaluate_outcomes(lesson, t[:60], x[:60], t_now=t[59]))
    assert "✔" in text and "◔" in text and "measuring" in text and "○" in text
    final = outcomes_markdown(evaluate_outcomes(lesson, t, x, t_now=4.0))
    assert "2 of 3 passed" in final and "✘" in final and "✔" in final
    assert "Step 1 of 2" in schedule_markdown(lesson, 1, 1.0) and "Finished" in schedule_markdown(lesson, 2, 4.0)


def test_error_card_holds_the_whole_message():
    exc = LessonError("lessons/x.toml", "schedule[0].elevation_deg", 80, "out of range", "-45 <= x <= 45 deg")
    card = error_card("x", exc)
    assert "schedule[0].elevation_deg = 80" in card and "could not be loaded" in card and "docs/lessons.md" in card


def test_every_control_has_a_label_and_states_combine_lesson_and_instructor():
    assert set(CONTROL_LABELS) == set(CONTROL_NAMES)
    lesson = short_lesson()
    states = control_states(lesson, {"run": "locked", "noise": "unlocked"})
    assert states["elevation_setpoint"] == (True, True) and states["pitch_setpoint"] == (True, False)
    assert states["run"] == (True, True)
    assert states["noise"] == (True, False)  # hidden by the lesson, brought back by the instructor
    assert control_states(lesson, {})["noise"] == (False, False)
    assert all(v == (True, False) for v in control_states(None, {}).values())


# --------------------------------------------------------------------------- locks, headless
def test_locked_controls_are_refused_by_the_session_itself():
    s = Session(0.002, seed=1)
    s.inputs.apply_lesson(short_lesson())
    assert {"elevation_setpoint", "frames", "noise"} <= s.inputs.snapshot().locked  # hidden counts as locked
    version = s.inputs.snapshot().version
    with pytest.raises(ControlLocked, match=r"elevation setpoint is locked: elevation setpoint = 5.0 deg"):
        s.inputs.set_setpoint("elevation", 5.0)
    with pytest.raises(ControlLocked, match="sensor noise"):
        s.inputs.set_noise(1.0)
    assert s.inputs.snapshot().version == version and s.inputs.snapshot().noise_rad == 0.0
    s.inputs.set_setpoint("pitch", 3.0)  # shown and free
    s.inputs.set_locks({"gains"})
    cfg = s.inputs.snapshot().config
    import dataclasses

    s.inputs.set_controller(dataclasses.replace(cfg, anti_windup=not cfg.anti_windup))  # an option: "controller"
    with pytest.raises(ControlLocked, match="gains"):
        s.inputs.set_controller(dataclasses.replace(s.inputs.snapshot().config, gains={"elevation": {"ko": 12.0}}))
    with pytest.raises(RefusedChange, match="unknown control 'nope'"):
        s.inputs.set_locks({"nope"})


def test_the_loop_may_still_pause_and_reset_a_locked_session():
    s = Session(0.002, seed=1)
    s.inputs.set_locks({"run"})
    with pytest.raises(ControlLocked):
        s.inputs.set_playing(False)
    s.inputs.set_playing(False, override=True)
    s.inputs.request_reset(override=True)
    assert not s.inputs.snapshot().playing


def test_free_lab_clears_the_lesson_and_its_locks():
    s = Session(0.002, seed=1)
    s.inputs.apply_lesson(load_lesson("fig11"))
    s.inputs.clear_lesson()
    assert (
        s.inputs.snapshot().lesson is None
        and not s.inputs.snapshot().locked
        and not s.inputs.snapshot().compare_on
        and s.inputs.snapshot().params.Lw == pytest.approx(0.2235)
    )


# --------------------------------------------------------------------------- in a served tab
@pytest.fixture(scope="module")
def lab_options(tmp_path_factory):
    return {"max_sessions": 3, "lesson": short_lesson(tmp_path_factory.mktemp("lessons"))}


@pytest.fixture
def lesson_lab(lab):
    return lab


@pytest.fixture
def lesson_tab(tab):
    return tab


def test_a_lesson_tab_shows_the_panel_and_ticks_the_outcomes(lesson_tab):
    t, s = lesson_tab
    assert _wait(lambda: _markdowns(t, "Short steps"))
    assert _wait(lambda: _markdowns(t, "○") or _markdowns(t, "◔"))
    s.inputs.set_speed(4.0)
    assert _wait(lambda: [m for m in _markdowns(t, "2 of 3 passed") if "✘" in m], 15), _markdowns(t, "outcomes")[-1:]
    final = [m for m in _markdowns(t, "2 of 3 passed") if "✘" in m][-1]
    assert final.count("✔") == 2 and final.count("✘") == 1 and "never" in final
    assert _wait(lambda: _markdowns(t, "Finished"), 5)


def test_locked_and_hidden_widgets_are_greyed_hidden_and_refused(lesson_tab):
    t, s = lesson_tab
    uuid = t.widget_uuid("elevation setpoint (deg)")
    t.wait_for(
        lambda m: (
            m.get("uuid") == uuid
            and (m.get("updates", {}).get("disabled") is True or m.get("props", {}).get("disabled") is True)
        )
    )
    assert not s.view.handles["setpoints"]["elevation_steps"].visible  # a button group cannot be greyed
    assert not s.view.handles["rig"]["noise"].visible
    before = s.inputs.snapshot().ref.copy()
    t.set_widget(t.widget_uuid("elevation setpoint (deg)"), 10.0)  # a hand-made message
    note = t.wait_for(lambda m: m.get("type") == "NotificationShowMessage" and "locked" in m["props"]["body"])
    assert "10.0" in note["props"]["body"] and "greyed out" in note["props"]["body"]
    t.click(t.widget_uuid("step elevation to (deg)"), "20")
    t.set_widget(t.widget_uuid("sensor noise σ (deg)"), 2.0)
    t.set_widget(t.widget_uuid("show DH frames O0–O7"), True)  # no session state: only the gate stops it
    time.sleep(0.4)
    assert s.inputs.snapshot().noise_rad == 0.0 and not s.view._frames and not s.view.handles["display"]["frames"].value
    assert (
        abs(math.degrees(s.inputs.snapshot().ref[1]) - 10.0) > 1.0
        and abs(math.degrees(s.inputs.snapshot().ref[1]) - 20.0) > 1.0
    )
    assert s.inputs.snapshot().ref[1] in (before[1], *np.radians([-30.0, -20.0, -25.0]))  # only the schedule moved it
    t.set_widget(t.widget_uuid("pitch setpoint (deg)"), 4.0)  # not locked
    assert _wait(lambda: math.isclose(math.degrees(s.inputs.snapshot().ref[2]), 4.0))


def test_sliders_follow_the_schedule_without_counting_as_input(lesson_tab):
    t, s = lesson_tab
    slider = s.view.handles["setpoints"]["elevation"]
    uuid = viser_compat.widget_uuid(slider)
    assert _wait(lambda: slider.value == -20.0 or slider.value == -25.0, 5)
    assert _wait(
        lambda: any(
            m.get("type") == "GuiUpdateMessage" and m["uuid"] == uuid and m["updates"].get("value") in (-20.0, -25.0)
            for m in list(t.messages)
        ),
        5,
    )
    time.sleep(0.3)
    assert not [
        m for m in list(t.messages) if m.get("type") == "NotificationShowMessage" and "locked" in m["props"]["body"]
    ]  # the follower never posed as the student


def test_the_follower_leaves_a_widget_the_student_just_moved(lesson_tab):
    t, s = lesson_tab
    slider = s.view.handles["setpoints"]["pitch"]
    with s.view.lesson.ui_lock:  # the loop's own follower waits meanwhile
        follower = Follower(s, s.view.handles)
        # What viser does when the student's message arrives, before the callback runs:
        assert viser_compat.receive_value(slider, 7.0)
        follower.follow()
        assert slider.value == 7.0  # the session may still be about to take it
        viser_compat.receive_value(slider, 7.0, at=time.time() - USER_GRACE_S - 0.1)
        follower.follow()
        assert slider.value == round(math.degrees(s.inputs.snapshot().ref[2]) * 2) / 2


def test_picker_loads_a_lesson_and_a_broken_file_only_shows_its_card(lesson_tab, lesson_lab, raw_tab, tmp_path):
    t, s = lesson_tab
    panel = s.view.lesson
    (tmp_path / "mine.toml").write_text(SHORT.replace("Short steps", "My lesson"), encoding="utf-8")
    panel.directory = tmp_path
    panel.picker.set_directory(tmp_path)  # the lab's --lessons folder: its group comes first
    assert panel.picker.group.options[0] == OWN_GROUP and "Paper figures" in panel.picker.group.options
    t.set_widget(viser_compat.widget_uuid(panel.picker.group), OWN_GROUP)
    assert _wait(lambda: panel.picker.lesson.value == "My lesson")  # listed by its title
    assert "`mine`" in panel.picker.preview.content
    t.click(viser_compat.widget_uuid(panel.load))
    assert _wait(lambda: s.inputs.snapshot().lesson is not None and s.inputs.snapshot().lesson.title == "My lesson")
    good = s.inputs.snapshot().lesson
    # The file is edited into a broken one after the lab started: a card, nothing else.
    (tmp_path / "mine.toml").write_text(SHORT.replace("elevation_deg = -20", "elevation_deg = 80"), encoding="utf-8")
    t.click(viser_compat.widget_uuid(panel.load))
    assert _wait(lambda: panel.error.visible)
    assert "schedule[0].elevation_deg = 80" in panel.error.content and s.inputs.snapshot().lesson is good
    t.wait_for(lambda m: m.get("type") == "NotificationShowMessage" and "elevation_deg" in m["props"]["body"])
    # The server goes on serving: this tab's free controls and a new tab.
    t.set_widget(t.widget_uuid("pitch setpoint (deg)"), -3.0)
    assert _wait(lambda: math.isclose(math.degrees(s.inputs.snapshot().ref[2]), -3.0))
    other = raw_tab(lesson_lab.port)
    other.widget_uuid("elevation setpoint (deg)")
    # A name or label the picker does not offer is refused before anything is read.
    with pytest.raises(RefusedChange, match="not offered here; allowed: mine, fig6"):
        panel.load_named("/etc/hostname")
    viser_compat.receive_value(panel.picker.lesson, "/etc/hostname")  # as if a hand-made message got through
    t.click(viser_compat.widget_uuid(panel.load))
    note = t.wait_for(lambda m: m.get("type") == "NotificationShowMessage" and "not offered" in m["props"]["body"])
    assert "allowed: mine" in note["props"]["body"] and s.inputs.snapshot().lesson is good
    # And the free lab is one load away.
    t.set_widget(viser_compat.widget_uuid(panel.picker.group), FREE_GROUP)
    assert _wait(lambda: panel.picker.lesson.value == FREE_LAB)
    t.click(viser_compat.widget_uuid(panel.load))
    assert _wait(
        lambda: s.inputs.snapshot().lesson is None and not s.inputs.snapshot().locked and not panel.error.visible
    )
    assert _wait(lambda: not s.view.handles["setpoints"]["elevation"].disabled)


def test_a_broken_lesson_at_start_exits_with_status_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT.replace('op = "between"', 'op = "about"'), encoding="utf-8")
    with pytest.raises(SystemExit) as info:
        parse_args(["--lesson", str(bad)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "outcomes[1].op" in err and "about" in err


def test_the_outcome_icons_need_no_emoji_font():
    """Each icon is drawn by DejaVu Sans (Debian's default font, pulled in by chromium):
    the emoji used before showed as empty boxes on a machine without an emoji font."""
    import shutil
    import subprocess

    if shutil.which("fc-list") is None:
        pytest.skip("fontconfig's fc-list is not installed")
    for name, icon in ICONS.items():
        fonts = subprocess.run(
            ["fc-list", f":charset={ord(icon):x}", "family"], capture_output=True, text=True, check=True
        ).stdout
        assert "DejaVu Sans" in fonts, f"{name} icon {icon!r} (U+{ord(icon):04X}) is not in DejaVu Sans"
