"""Tests for uotcs_core.experiments.lessons: every shipped lesson meets its own outcomes; every kind of
mistake in a lesson file gives an error naming the file, the key, the value and what is allowed."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from uotcs_core.experiments.lessons.schema import CONTROL_NAMES, METRICS, TOP_KEYS
from uotcs_core.experiments.lessons import (
    LESSON_DIR,
    LessonError,
    list_lessons,
    load_lesson,
    load_lessons,
    outcome_status,
    parse_lesson,
    run_lesson,
)
from uotcs_core.experiments.scenarios import SCENARIOS, run_curve

TEACHING = (
    "meet_the_rig",
    "counterweight_balance",
    "linear_vs_nonlinear",
    "pid_saturation",
    "fuzzy_rules",
    "coupling_under_saturation",
    "fair_fight",
    "travel_control",
    "robustness",
)
DOCS = Path(__file__).resolve().parent.parent / "docs" / "lessons.md"


# -- the shipped lessons ---------------------------------------------------------------


def test_a_preset_per_scenario_and_every_teaching_lesson_ships():
    names = set(list_lessons())
    assert set(SCENARIOS) <= names
    assert set(TEACHING) <= names
    lessons, errors = load_lessons()
    assert errors == {}
    for name in SCENARIOS:
        assert lessons[name].scenario == name


@pytest.mark.parametrize("name", list_lessons())
def test_shipped_lesson_runs_its_schedule_and_meets_its_outcomes(name):
    lesson = load_lesson(name)
    assert lesson.intro.strip() and lesson.tasks and lesson.questions and lesson.outcomes
    run = run_lesson(lesson)
    assert run.trajectory.t[-1] == pytest.approx(lesson.duration_s)
    failed = [r.text() for r in run.results if not (r.state == "done" and r.passed)]
    assert failed == [], f"{name}: {failed}"
    assert (run.compare is None) == (lesson.compare is None)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_figure_preset_is_the_scenario_curve_not_a_copy(name):
    """The preset names the scenario and gets bit-identical trajectories from it."""
    lesson = load_lesson(name)
    scenario = SCENARIOS[name]
    curve = scenario.curve(lesson.curve)
    ours = run_lesson(lesson).trajectory
    theirs = run_curve(scenario, curve).trajectory
    np.testing.assert_array_equal(ours.x, theirs.x)
    np.testing.assert_array_equal(ours.u, theirs.u)
    if lesson.compare is not None:
        ghost = [c for c in scenario.curves if c.config() == lesson.compare.config]
        assert ghost, f"{name}: the ghost is no curve of {name}"


# -- loading ----------------------------------------------------------------------------

GOOD = """
title = "A step"
balance_at_deg = -30
duration_s = 12
[[schedule]]
t_s = 2
elevation_deg = 0
[[outcomes]]
axis = "elevation"
metric = "overshoot_pct"
op = "<="
value = 5
"""


def _write(tmp_path, text, name="my.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_load_by_name_by_path_and_unknown_name(tmp_path):
    assert load_lesson("fig11").name == "fig11"
    assert load_lesson(LESSON_DIR / "fig11.toml").title == load_lesson("fig11").title
    assert load_lesson(_write(tmp_path, GOOD)).name == "my"
    with pytest.raises(LessonError, match=r"unknown lesson.*fig11"):
        load_lesson("no_such_lesson")
    with pytest.raises(LessonError, match="no such lesson file"):
        load_lesson(tmp_path / "missing.toml")


def test_load_lessons_keeps_the_good_ones_and_reports_the_broken_one(tmp_path):
    _write(tmp_path, GOOD, "good.toml")
    _write(tmp_path, (LESSON_DIR / "fig11.toml").read_text(encoding="utf-8"), "fig11.toml")
    broken = _write(tmp_path, GOOD.replace("duration_s = 12", "duration_s = -3"), "broken.toml")
    lessons, errors = load_lessons(tmp_path)
    assert sorted(lessons) == ["fig11", "good"]
    assert list(errors) == ["broken"]
    assert isinstance(errors["broken"], LessonError)
    assert str(broken) in str(errors["broken"]) and errors["broken"].key == "duration_s"


# -- each kind of mistake ---------------------------------------------------------------

STEP = "[[schedule]]\nt_s = 0\nelevation_deg = 0\n"
OUT = '[[outcomes]]\naxis = "elevation"\nmetric = "overshoot_pct"\nop = "<="\nvalue = 5\n'
MISTAKES = {
    "unknown top-level key": ('title = "x"\ntitel = "y"\n', "titel", "'y'", "title"),
    "unknown nested key": ('title = "x"\n[controller]\ngian = 1\n', "controller.gian", "1", "elevation"),
    "unknown key in a schedule entry": (
        'title = "x"\n[[schedule]]\nt_s = 0\nelevation = 5\n',
        "schedule[0].elevation",
        "5",
        "elevation_deg",
    ),
    "wrong type": ('title = "x"\nduration_s = "long"\n', "duration_s", "'long'", "a number"),
    "wrong type of a flag": (
        'title = "x"\n[saturation]\nenabled = "yes"\n',
        "saturation.enabled",
        "'yes'",
        "true or false",
    ),
    "wrong type of a table": ('title = "x"\ncontroller = "flc"\n', "controller", "'flc'", "a table"),
    "out-of-range setpoint": (
        'title = "x"\n' + STEP + "[[schedule]]\nt_s = 1\nelevation_deg = 10\n"
        "[[schedule]]\nt_s = 2\nelevation_deg = 80\n",
        "schedule[2].elevation_deg",
        "80",
        "-45 <= x <= 45 deg",
    ),
    "out-of-range thrust limit": (
        'title = "x"\n[saturation]\nf_max_N = 5\n',
        "saturation.f_max_N",
        "5",
        "0.05 <= x <= 2 N",
    ),
    "out-of-range duration": ('title = "x"\nduration_s = 0\n', "duration_s", "0", "0 < x <= 600 s"),
    "unknown controller kind": (
        'title = "x"\n[controller]\nelevation = "fuzzy"\n',
        "controller.elevation",
        "'fuzzy'",
        "'flc'",
    ),
    "unknown scenario": ('scenario = "fig99"\n', "scenario", "'fig99'", "fig11"),
    "unknown curve": ('scenario = "fig11"\ncurve = "z9"\n', "curve", "'z9'", "a1, a2, a3, b1, b3"),
    "curve without scenario": ('title = "x"\ncurve = "a1"\n', "curve", "'a1'", "scenario"),
    "unknown compare curve": ('scenario = "fig11"\n[compare]\ncurve = "q"\n', "compare.curve", "'q'", "b1"),
    "ghost that cannot share the rig": (
        'scenario = "fig8"\ncurve = "b1"\n[compare]\ncurve = "a1"\n',
        "compare.curve",
        "'a1'",
        "the saturation, model and steps of b1",
    ),
    "unknown control name": (
        'title = "x"\n[controls]\nlocked = ["elevation_setpoint", "warp_drive"]\n',
        "controls.locked[1]",
        "'warp_drive'",
        "elevation_setpoint",
    ),
    "non-increasing schedule times": (
        'title = "x"\n' + STEP + "[[schedule]]\nt_s = 5\nelevation_deg = 10\n"
        "[[schedule]]\nt_s = 3\nelevation_deg = 5\n",
        "schedule[2].t_s",
        "3.0",
        "strictly increasing",
    ),
    "schedule time after the end": (
        'title = "x"\nduration_s = 10\n[[schedule]]\nt_s = 12\nelevation_deg = 0\n',
        "schedule[0].t_s",
        "12.0",
        "t_s < 10",
    ),
    "schedule entry that sets nothing": (
        'title = "x"\n[[schedule]]\nt_s = 1\n',
        "schedule[0]",
        "{'t_s': 1.0}",
        "at least one *_deg",
    ),
    "travel setpoint without a travel controller": (
        'title = "x"\n[[schedule]]\nt_s = 1\ntravel_deg = 30\n',
        "schedule[0].travel_deg",
        "30.0",
        "controller.travel",
    ),
    "bad TOML syntax": ('title = "x"\nduration_s = = 3\n', "line 2", "'duration_s = = 3'", "TOML syntax"),
    "unknown param name": ('title = "x"\n[params]\nLx = 0.3\n', "params.Lx", "0.3", "Laf"),
    "invalid param value": ('title = "x"\n[params]\nmc = -1\n', "params.mc", "-1.0", "> 0 kg"),
    "Lw and balance together": (
        'title = "x"\nbalance_at_deg = -30\n[params]\nLw = 0.2\n',
        "balance_at_deg",
        "-30.0",
        "either params.Lw or balance_at_deg",
    ),
    "unknown gain": (
        'title = "x"\n[controller.gains.elevation]\nkx = 1\n',
        "controller.gains.elevation.kx",
        "1",
        "ke, kde, ko, ki",
    ),
    "gain out of range": (
        'title = "x"\n[controller.gains.pitch]\nke = 500\n',
        "controller.gains.pitch.ke",
        "500",
        "0 <= x <= 100 1/rad",
    ),
    "gain group of an unused controller": (
        'title = "x"\n[controller.gains.travel]\nkp = 1\n',
        "controller.gains.travel",
        "{'kp': 1}",
        "elevation, pitch",
    ),
    "controller period off the step grid": (
        'title = "x"\n[controller]\nperiod_s = 0.015\n',
        "controller.period_s",
        "0.015",
        "multiple of 2 ms",
    ),
    "LQR on one axis": (
        'title = "x"\n[controller]\nelevation = "lqr"\n',
        "controller",
        "{'elevation': 'lqr', 'pitch': 'flc', 'travel': 'off'}",
        "both 'lqr'",
    ),
    "bad outcome metric": (
        'title = "x"\n' + STEP + OUT.replace("overshoot_pct", "overshoot"),
        "outcomes[0].metric",
        "'overshoot'",
        "'overshoot_pct'",
    ),
    "bad outcome op": ('title = "x"\n' + STEP + OUT.replace('"<="', '"=<"'), "outcomes[0].op", "'=<'", "'<='"),
    "missing outcome key": (
        'title = "x"\n' + STEP + OUT.replace('op = "<="\n', ""),
        "outcomes[0].op",
        "(missing)",
        "'between'",
    ),
    "outcome after a step that does not exist": (
        'title = "x"\n' + STEP + OUT + "after_step = 3\n",
        "outcomes[0].after_step",
        "3",
        "0 to 1",
    ),
    "step metric on an axis that does not step": (
        'title = "x"\n' + STEP + OUT.replace('"elevation"', '"pitch"'),
        "outcomes[0].metric",
        "'overshoot_pct'",
        "final_value",
    ),
    "thrust metric on an angle": (
        'title = "x"\n' + STEP + OUT.replace("overshoot_pct", "effort"),
        "outcomes[0].axis",
        "'elevation'",
        "axis = 'motors'",
    ),
    "between with one number": (
        'title = "x"\n' + STEP + OUT.replace('"<="', '"between"'),
        "outcomes[0].value",
        "5.0",
        "[lo, hi]",
    ),
    "outcome of a missing ghost": (
        'title = "x"\n' + STEP + OUT + 'of = "compare"\n',
        "outcomes[0].of",
        "'compare'",
        "add [compare]",
    ),
    "missing title": ("duration_s = 10\n", "title", "(missing)", "a string"),
}


@pytest.mark.parametrize("mistake", list(MISTAKES))
def test_mistake_names_file_key_value_and_what_is_allowed(tmp_path, mistake):
    text, key, value, allowed = MISTAKES[mistake]
    path = _write(tmp_path, text)
    with pytest.raises(LessonError) as info:
        load_lesson(path)
    err = info.value
    message = str(err)
    assert isinstance(err, ValueError)
    assert message.startswith(f"{path}: {key} = {value}: "), message
    assert err.key == key and str(path) == err.file
    assert allowed in err.allowed, message
    assert "Allowed: " in message


def test_error_attributes_for_an_error_card(tmp_path):
    path = _write(tmp_path, 'title = "x"\n[saturation]\nf_max_N = 5\n')
    with pytest.raises(LessonError) as info:
        load_lesson(path)
    e = info.value
    assert (e.file, e.key, e.value, e.problem) == (str(path), "saturation.f_max_N", 5, "out of range")


# -- what the lab uses ------------------------------------------------------------------


def test_defaults_of_a_plain_lesson():
    lesson = parse_lesson('title = "x"\n')
    assert lesson.controller.elevation == "flc" and lesson.compare is None
    assert lesson.saturation.enabled and lesson.saturation.f_max == 0.5
    assert lesson.duration_s == 25.0 and lesson.schedule == () and lesson.outcomes == ()
    assert lesson.initial.elevation_deg == pytest.approx(-15.0, abs=0.01)  # where the default rig rests
    assert all(lesson.controls.is_editable(name) for name in CONTROL_NAMES)


def test_rig_start_and_reference_for_the_lab():
    lesson = parse_lesson(GOOD)
    assert lesson.params.Lw == pytest.approx(0.2218, abs=1e-4)  # eq. (8) at −30°
    assert lesson.initial.elevation_deg == pytest.approx(-30.0)
    np.testing.assert_allclose(lesson.x0(), np.radians([0, -30, 0, 0, 0, 0]))
    assert lesson.initial_thrust() == 0.0
    before, after = lesson.reference(1.99), lesson.reference(2.0)
    assert math.isnan(before[0]) and before[1] == pytest.approx(math.radians(-30)) and after[1] == 0.0
    assert (lesson.progress(0.0), lesson.progress(2.0), lesson.progress(11.0)) == (0, 1, 1)
    assert lesson.window(1) == (2.0, 12.0) and lesson.window(0) == (0.0, 2.0)


def test_held_start_manual_thrust_controls_and_second_model():
    held = load_lesson("fig10")
    assert held.initial.held and held.initial_thrust() == pytest.approx(0.0453, abs=1e-4)
    manual = load_lesson("meet_the_rig")
    assert manual.manual_thrust() == pytest.approx((0.06, 0.06))
    assert load_lesson("fig11").manual_thrust() is None
    assert manual.controls.is_shown("thrust") and not manual.controls.is_shown("gains")
    assert load_lesson("fig11").controls.is_locked("elevation_setpoint")
    with pytest.raises(ValueError, match="unknown control"):
        manual.controls.is_shown("warp_drive")
    second = parse_lesson('title = "x"\nmodel = "second"\nbalance_at_deg = -30\n')
    assert second.params.is_second_model and not second.base_params.is_second_model
    assert second.base_params.second_model() == second.params


def test_overrides_on_top_of_a_scenario():
    lesson = parse_lesson(
        'scenario = "fig11"\ncurve = "b1"\nduration_s = 10\n[controller]\nanti_windup = true\n'
        "[controller.gains.elevation]\nkp = 2.0\n[saturation]\nf_max_N = 0.3\n"
    )
    assert lesson.controller.elevation == "pid" and lesson.controller.anti_windup
    assert lesson.controller.gains == {"elevation": {"kp": 2.0}}
    assert lesson.saturation.f_max == 0.3 and lesson.duration_s == 10
    assert lesson.initial.elevation_deg == -30.0 and lesson.schedule[0].elevation_deg == 0.0
    # Changing the kind drops the inherited gains of the old kind (fig6's linear FLC gains).
    pid = parse_lesson('scenario = "fig6"\n[controller]\nelevation = "pid"\n')
    assert "elevation" not in pid.controller.gains and pid.linear


def test_live_outcome_status_follows_the_run():
    """The lab's view: the same function on a growing record, sampled at 50 Hz."""
    lesson = parse_lesson(GOOD)
    run = run_lesson(lesson)
    t, x, u = run.trajectory.t, run.trajectory.x, run.trajectory.u
    o = lesson.outcomes[0]
    early = t <= 1.5
    assert outcome_status(lesson, o, t[early], x[early], u[early]).state == "waiting"
    mid = t <= 6.0
    status = outcome_status(lesson, o, t[mid], x[mid], u[mid])
    assert status.state == "measuring" and status.passed is not None
    final = outcome_status(lesson, o, t, x, u)
    assert final.state == "done" and final == run.results[0]
    every = slice(None, None, 10)  # the lab's history records at 50 Hz
    coarse = outcome_status(lesson, o, t[every], x[every], u[every])
    assert coarse.state == "done" and coarse.value == pytest.approx(final.value, abs=0.5)
    short = run_lesson(lesson, duration=6.0)
    assert short.results[0].state == "measuring" and not short.passed


def test_window_metrics_and_thrust_metrics():
    lesson = parse_lesson(
        GOOD + '[[outcomes]]\naxis = "motors"\nmetric = "max_thrust_N"\nop = "<="\nvalue = 0.5\n'
        '[[outcomes]]\naxis = "elevation"\nmetric = "final_value"\nop = "between"\n'
        "value = [-31, -29]\nafter_step = 0\n"
    )
    run = run_lesson(lesson)
    thrust, resting = run.results[1], run.results[2]
    assert thrust.passed and 0.0 < thrust.value <= 0.5
    assert resting.passed and resting.value == pytest.approx(-30.0, abs=0.01)


# -- the command line and the authoring guide -----------------------------------------


def test_cli_check_passes_fails_and_reports_errors(tmp_path, capsys):
    from uotcs_core.cli import main as uotcs

    def main(argv):
        return uotcs(["lesson", *argv])

    assert main(["check", "fig11"]) == 0
    assert "PASS" in capsys.readouterr().out
    failing = _write(tmp_path, GOOD.replace("value = 5", "value = -1"), "failing.toml")
    assert main(["check", str(failing)]) == 1
    assert "FAIL" in capsys.readouterr().out
    broken = _write(tmp_path, 'title = "x"\nduration_s = "long"\n', "broken.toml")
    assert main(["check", str(broken)]) == 1
    assert f"ERROR {broken}: duration_s" in capsys.readouterr().out


def _documented_keys(keys, prefix=""):
    for name, key in keys.items():
        yield prefix + name
        if key.sub:
            yield from _documented_keys(key.sub, f"{prefix}{name}.")


def test_authoring_guide_documents_every_key_name_and_metric():
    text = DOCS.read_text(encoding="utf-8")
    for key in _documented_keys(TOP_KEYS):
        leaf = key.split(".")[-1]
        forms = (f"`{leaf}`", f"`{key}`", f"`[{leaf}]`", f"`[[{leaf}]]`")
        assert any(form in text for form in forms), f"docs/lessons.md does not document {key}"
    for name in (*CONTROL_NAMES, *METRICS):
        assert f"`{name}`" in text, f"docs/lessons.md does not list {name}"


def test_authoring_guide_example_loads_and_meets_its_outcomes(tmp_path):
    text = DOCS.read_text(encoding="utf-8")
    example = re.search(r"<!-- example -->\s*```toml\n(.*?)```", text, re.S)
    assert example, "docs/lessons.md has no marked worked example"
    run = run_lesson(load_lesson(_write(tmp_path, example.group(1), "my_first_lesson.toml")))
    assert run.results and run.passed, [r.text() for r in run.results]


# -- bounds against broken or hostile files (issue 12) ---------------------------------------


def test_a_long_schedule_gives_every_setpoint():
    """(The time it takes is benchmarks/bench_lessons.py's: linear, 50k entries in about a second.)"""
    n = 16000
    sched = "".join(f"[[schedule]]\nt_s = {i * 0.01:.2f}\nelevation_deg = {(i % 20) - 10}\n" for i in range(n))
    big = parse_lesson(f'title = "long"\nduration_s = {n * 0.01 + 1:.1f}\n' + sched, "<lesson>", "x")
    assert len(big.schedule) == n and big.reference(80.005)[1] == pytest.approx(math.radians(-10.0))
    assert big.setpoints(2000)[1] == pytest.approx(math.radians(9.0))
    assert big.setpoints(0)[1] == pytest.approx(math.radians(big.initial.elevation_deg))


@pytest.mark.parametrize(
    "text, words",
    [
        ('title = "x"\nduration_s = 10\nintro = "' + "a" * 20_001 + '"\n', ["intro", "too long", "20000 characters"]),
        ('title = "x"\nduration_s = 10\ntasks = [' + ", ".join(['"t"'] * 101) + "]\n", ["tasks", "too many"]),
        ("title = 'x'\na = " + "[" * 3000 + "]" * 3000 + "\n", ["nested too deeply"]),
    ],
)
def test_bounded_text_lists_and_nesting(text, words):
    with pytest.raises(LessonError) as info:
        parse_lesson(text, "<lesson>", "x")
    assert all(w in str(info.value) for w in words), str(info.value)
    assert len(str(info.value)) < 600  # one readable line, not the value pasted back


def test_a_huge_file_is_refused_before_it_is_read(tmp_path):
    from uotcs_core.experiments.lessons.schema import MAX_LESSON_CHARS

    path = tmp_path / "huge.toml"
    with path.open("w") as fh:
        fh.write('title = "x"\n# ' + "x" * (4 * MAX_LESSON_CHARS + 10) + "\n")
    with pytest.raises(LessonError, match="too large"):
        load_lesson(path)


# --------------------------------------------------------------------------- the plant key
def test_the_plant_key_flies_the_bench_rig_headless():
    from uotcs_core.model.bench import PLANTS

    text = 'title = "t"\nduration_s = 1.5\n[[schedule]]\nt_s = 0.2\nelevation_deg = 5\n'
    paper = run_lesson(parse_lesson(text, name="p"))
    bench = run_lesson(parse_lesson('plant = "bench"\n' + text, name="b"))
    assert paper.lesson.plant == "paper" and bench.lesson.plant == "bench"
    assert bench.trajectory.meta["actuators"] == PLANTS["bench"].actuators
    f_max = paper.lesson.saturation.f_max
    assert np.array_equal(
        paper.trajectory.u, np.clip(paper.trajectory.u_cmd, 0.0, f_max)
    )  # the ideal rig: thrust = command
    assert np.abs(bench.trajectory.u - np.clip(bench.trajectory.u_cmd, 0.0, f_max)).max() > 0.01  # the rotors lag
    assert not np.allclose(bench.trajectory.x, paper.trajectory.x)
    with pytest.raises(LessonError, match="plant"):
        parse_lesson('plant = "rig"\n' + text, name="x")
    with pytest.raises(LessonError, match="plant"):
        parse_lesson('scenario = "fig6"\nplant = "bench"\n', name="x")
