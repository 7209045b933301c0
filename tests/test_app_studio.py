"""The lab's Studio tab (app/panels/studio.py) against the headless studio API, on a real
``uotcs-lab`` with raw websocket tabs; the operator's own controller (``--controller``);
the lesson <-> test conversions; the trained policy's controller class.

The numbers the tab shows must be the headless API's: every run is compared value by
value with ``run_test``, every analysis with ``analyze``, and a flight ("fly it") with its
instant run, sample for sample.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _labtools import notified, open_session, wait_until
from uotcs_core.control import ControllerConfig
from uotcs_core.experiments import studio
from uotcs_core.experiments.lessons import load_lesson, run_lesson
from uotcs_core.experiments.studio.flights import flight_lesson, flight_problem, lesson_as_test
from uotcs_core.experiments.studio.run import RunTimeout
from uotcs_core.model.bench import PLANTS
from uotcs_lab.live.limits import RefusedChange
from uotcs_lab.live.own_controller import OwnConfig
from uotcs_lab.studio.charts import POINTS, dominant, off_plot, s_plane

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
PID = ControllerConfig("pid", "pid", gains={"elevation": {"kp": 1.5}})


@pytest.fixture(scope="module")
def own_file(tmp_path_factory) -> Path:
    """A copy of the trained policy's controller and its weights the tests may edit."""
    folder = tmp_path_factory.mktemp("own")
    shutil.copy(EXAMPLES / "policy_controller.py", folder / "policy_controller.py")
    shutil.copy(EXAMPLES / "fig11_policy.json", folder / "fig11_policy.json")
    return folder / "policy_controller.py"


@pytest.fixture(scope="module")
def lab_options(own_file) -> dict:
    return {"max_sessions": 3, "controller": f"{own_file}:TrainedPolicy"}


def _panel(session):
    return session.view.handles["studio"]


def _values(run) -> list[float]:
    return [r.value for r in run.results]


# --------------------------------------------------------------------------- instant runs
def test_simulate_adds_a_row_with_the_headless_numbers(lab, no_tabs_left, tab):
    t, s = tab
    p = _panel(s)
    s.inputs.set_controller(PID)
    k = p.start_run().result(30)
    run = p.runs[k]
    headless = studio.run_test("step_m30_0", PID, plant="paper")
    assert _values(run) == _values(headless) and [r.passed for r in run.results] == [r.passed for r in headless.results]
    assert not run.passed  # the PID overshoots fig. 11's 10 %: a FAIL row as well as PASS cells
    html = p.table.content
    assert "FAIL" in html and "PASS" in html and "elevation kp 1.5" in html
    assert f"{headless.results[0].value:.4g} %" in html  # the overshoot as the headless run measured it
    assert p.designs[k] == PID and f"Run {k}: **FAIL**" in p.status.content
    # a second run while the first one runs is refused, not queued
    p.start_run()
    with pytest.raises(RefusedChange, match="busy"):
        p.start_run()
    assert wait_until(lambda: not p.job.busy, 30)


def test_specs_typed_by_the_student_and_a_bad_value_from_the_page(lab, no_tabs_left, tab):
    t, s = tab
    p = _panel(s)
    n = len(p.specs)
    p.add_spec("largest deviation (deg)", "pitch", 0.5, 1)  # fig11: pitch holds while the elevation steps
    assert p.specs[-1] == studio.Spec("max_deviation_deg", "pitch", 0.5, 1) and len(p.specs) == n + 1
    assert "pitch largest deviation ≤ 0.5° (event 1)" in p.specs_html.content  # words, not identifiers
    with pytest.raises(RefusedChange, match="not measured"):
        p.add_spec("tracking error (deg)", "elevation", 1.0, 0)  # fig11 has no ramp
    # the page sends a string as the limit: a notification naming it, no traceback
    t.set_widget(t.widget_uuid("new spec: limit, at most (the metric's unit)"), "abc")
    assert "not a number" in notified(t, "abc")["props"]["body"]
    # an event the test does not have: refused by the studio, naming what there is
    t.set_widget(t.widget_uuid("new spec: at event (0 = every event)"), 5)
    time.sleep(0.3)
    t.click(t.widget_uuid("specifications"), "add spec")
    assert "the test has 1 event(s)" in notified(t, "spec not added")["props"]["body"]
    assert len(p.specs) == n + 1
    k = p.start_run().result(30)
    assert p.runs[k].results[-1].spec == studio.Spec("max_deviation_deg", "pitch", 0.5, 1)
    assert _values(p.runs[k]) == _values(studio.run_test("step_m30_0", s.inputs.snapshot().config, specs=p.specs))


def test_runs_overlaid_are_decimated_samples_of_their_trajectories(lab, no_tabs_left, tab):
    t, s = tab
    p = _panel(s)
    k1 = p.start_run().result(30)
    s.inputs.set_controller(PID)
    k2 = p.start_run().result(30)
    chart = p._overlay
    assert chart is not None
    data = chart.data
    assert len(data) == 4 and len(data[0]) <= POINTS + 1  # t, two runs, the setpoint
    idx = np.round(data[0] / 0.002).astype(int)
    for y, k in zip(data[1:3], (k1, k2)):
        assert np.array_equal(y, np.degrees(p.runs[k].trajectory.x[idx, 1]))
    p.boxes[k1].value = False  # unchecked: the chart shows the other one only
    p.redraw_overlay()
    assert len(p._overlay.data) == 3


def test_reload_export_and_remove(lab, no_tabs_left, tab):
    t, s = tab
    p = _panel(s)
    s.inputs.set_controller(PID)
    k = p.start_run().result(30)
    s.inputs.set_controller(ControllerConfig())
    p.pick.value = f"run {k}: {p.runs[k].label}"
    p._run_action("reload its design")
    assert s.inputs.snapshot().config == PID
    assert any("kp" in getattr(h, "label", "") for h in s.view.handles["controller"].gain_handles)
    p.download("CSV")
    assert _downloaded(t, "uotcs_runs.csv") == p.runs.to_csv()
    assert studio.RunList.designs_from_json(p.runs.to_json()) == {k: PID}
    p._run_action("remove")
    assert k not in p.runs.ids() and k not in p.boxes and "No runs yet" in p.table.content


def test_the_specification_sheet_downloads_as_csv_and_markdown(lab, no_tabs_left, tab):
    t, s = tab
    p = _panel(s)
    p.use_test_specs()
    p.add_spec("peak thrust (N)", "motors", 0.45, 0)
    specs = list(p.specs)
    p.download_specs("CSV")
    assert _downloaded(t, "uotcs_specs.csv") == studio.spec_sheet_csv(specs)
    p.download_specs("markdown")
    sheet = _downloaded(t, "uotcs_specs.md")
    assert sheet == studio.spec_sheet_markdown(specs) and "≤ 0.45 N" in sheet
    with pytest.raises(RefusedChange, match="allowed: CSV, markdown"):
        p.download_specs("xlsx")
    with p._lock:
        p.specs.clear()
    with pytest.raises(RefusedChange, match="no specifications"):
        p.download_specs("CSV")


def _downloaded(t, filename: str) -> str:
    """The text of the file download ``filename`` the tab received (all its parts)."""
    start = t.wait_for(lambda m: m.get("type") == "FileTransferStartDownload" and m["filename"] == filename)

    def parts():
        return sorted(
            (
                m
                for m in list(t.messages)
                if m.get("type") == "FileTransferPart" and m["transfer_uuid"] == start["transfer_uuid"]
            ),
            key=lambda m: m["part_index"],
        )

    assert wait_until(lambda: len(parts()) == start["part_count"], 5)
    return b"".join(m["content"] for m in parts()).decode()


# --------------------------------------------------------------------------- fly it
def test_fly_it_gives_the_instant_runs_numbers(lab, no_tabs_left, tab):
    t, s = tab
    p = _panel(s)
    s.inputs.set_controller(PID)
    short = dataclasses.replace(studio.get_test("step_m30_0"), duration_s=8.0)  # the climb and its overshoot
    with p._lock:  # a run of a test of its own, as "simulate" adds one
        k = p.runs.add(studio.run_test(short, PID))
        p.designs[k] = PID
    s.inputs.set_speed(4.0)  # 8 s of the test in 2 s
    check = p.fly(k).result(60)
    assert check.identical and check.max_difference == 0.0 and check.samples == 400
    assert _values(check.flight) == _values(check.instant)  # every spec, measured on either
    assert [r.passed for r in check.flight.results] == [r.passed for r in check.instant.results]
    assert "identical" in p.flown[k] and "identical" in p.flight_html.content
    assert s.inputs.snapshot().lesson.name == "studio-flight"
    # a test with a fault flies too (the loop plays simulate's hooks), here 7 s of it
    pulses = dataclasses.replace(studio.get_test("fault_rotor_loss"), duration_s=7.0)
    with p._lock:
        k2 = p.runs.add(studio.run_test(pulses, PID))
        p.designs[k2] = PID
    check = p.fly(k2).result(60)
    assert check.identical and check.samples == 350 and "identical" in p.flown[k2]
    # a test the live lab cannot fly exactly is refused with the reason
    with p._lock:
        k3 = p.runs.add(studio.run_test(dataclasses.replace(short, stops=None), PID))
        p.designs[k3] = PID
    with pytest.raises(RefusedChange, match="mechanical stops"):
        p.fly(k3)


def test_flight_lessons_fly_headless_as_the_instant_run():
    """The conversion itself, without the loop: run_lesson = run_test, bit for bit."""
    for name, cfg, plant, T in (
        ("travel90", ControllerConfig("pid", "pid"), "paper", 8.0),
        ("step_m15_20", ControllerConfig("flc", "pd"), "bench", 8.0),
        ("ramp", ControllerConfig("flc", "pd"), "paper", 24.0),
        ("fault_encoder_stuck", ControllerConfig("pid", "pid"), "bench", 10.0),
    ):
        test = dataclasses.replace(studio.get_test(name), plant=PLANTS[plant], duration_s=T)
        a = studio.run_test(test, cfg).trajectory
        b = run_lesson(flight_lesson(test, cfg)).trajectory
        assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)
    for name in studio.STANDARD_TESTS:  # ramps, pulses and faults included
        assert flight_problem(studio.get_test(name), ControllerConfig()) is None, name
    no_stops = dataclasses.replace(studio.get_test("step_m30_0"), stops=None)
    assert "mechanical stops" in flight_problem(no_stops, ControllerConfig())
    assert "travel loop" in flight_problem(studio.get_test("step_m30_0"), ControllerConfig(travel="pid"))


def test_a_lessons_test_has_its_outcomes_as_specs():
    lesson = load_lesson("trained_policy")
    test = lesson_as_test(lesson)
    assert [(s.metric, s.max, s.event) for s in test.specs] == [
        ("overshoot_pct", 15.0, 1),
        ("settling_time_s", 10.0, 1),
    ]
    run = studio.run_test(test, lesson.controller)
    headless = run_lesson(lesson)
    assert np.array_equal(run.trajectory.x, headless.trajectory.x)  # the same rig, start and steps
    assert [r.passed for r in run.results] == [r.passed for r in headless.results] == [True, True]
    with pytest.raises(ValueError, match="linearised"):
        lesson_as_test(load_lesson("fig6"))


def test_a_run_that_takes_too_long_is_stopped():
    with pytest.raises(RunTimeout, match="longer than"):
        studio.run_test("verification", "lqr", timeout_s=1e-4)


# --------------------------------------------------------------------------- linear analysis
def test_the_s_plane_frames_the_dominant_poles_and_lists_the_fast_ones_beside_it():
    """Issue 24: the PID's derivative filters (−47 and −41 1/s) set the s-plane's scale and
    squashed the poles that set the response (−0.57 ± 0.26j) against its edge. The plot
    now spans the poles decaying at most 10× as fast as the slowest pole's |s| and the jω
    axis; the others are named below it."""
    a = studio.analyze("step_m30_0", PID, plant="paper")
    (x, im), _, scales = s_plane(a)
    lo, hi = scales["x"]["range"]
    slowest = min(abs(p) for p in a.poles)
    assert -10 * slowest * 1.2 < lo < x.min() and x.max() < 0 < hi  # the jω axis in sight
    assert lo > -10.0 and min(a.poles.real) < -40.0  # the derivative filters are not
    bottom, top = scales["y"]["range"]
    assert bottom < im.min() and im.max() < top
    assert len(x) == sum(-p.real <= 10 * slowest for p in a.poles)
    note = off_plot(a)
    for p, origin in zip(a.poles, a.origins):
        if -p.real > 10 * slowest:
            assert f"{p.real:.3g} ({origin})".replace("-", "−") in note
    assert "derivative filter" in note and off_plot(studio.analyze("step_m30_0", "flc", plant="paper")) == ""


def test_the_analysis_shows_the_headless_analysis(lab, no_tabs_left, tab):
    t, s = tab
    p = _panel(s)
    s.inputs.set_controller(PID)
    a = p.start_analysis().result(30)
    headless = studio.analyze("step_m30_0", PID, plant="paper")
    assert np.array_equal(np.sort_complex(a.poles), np.sort_complex(headless.poles))
    # repr: exact for floats, and NaN equals NaN (the analysis crossed the studio's process:
    # its NaN is another object than the headless one's, and == compared them by identity)
    assert repr(a.loops) == repr(headless.loops)
    for pole, wn, zeta in headless.pole_rows():
        assert f"{wn:.4g}" in p.poles_html.content and f"{zeta:.3g}" in p.poles_html.content
    m = headless.loops["elevation"]
    assert f"{m.phase_deg:.2f}°" in p.margins_html.content
    assert set(p._charts) == {"s", "mag", "phase"}
    x, im = p._charts["s"].data
    shown = headless.poles[dominant(headless.poles)]
    assert 0 < len(x) == len(shown) < len(headless.poles) and np.all(np.diff(x) > 0)
    assert np.allclose(np.sort_complex(x + 1j * im), np.sort_complex(shown), rtol=1e-12, atol=1e-12)
    assert p._off_plot.content == f"*{off_plot(headless)}*" and "derivative filter" in p._off_plot.content
    # uPlot reads NaN as a number (no axis, no line): every chart's data is finite
    for chart in p._charts.values():
        assert all(np.isfinite(np.asarray(c)).all() for c in chart.data)
    s.inputs.set_controller(ControllerConfig())  # the FLC through its twin, with the note
    p.start_analysis().result(30)
    assert "twin" in p.notes_html.content and "linear twin within 10 %" in p.notes_html.content


# --------------------------------------------------------------------------- the operator's own class
def test_the_own_kind_flies_in_the_lab_and_the_studio(lab, own_file, no_tabs_left, tab):
    t, s = tab
    assert lab.own is not None and lab.own.error is None
    dd = s.view.handles["controller"].kinds["elevation"]
    assert "own: TrainedPolicy" in dd.options
    t.set_widget(t.widget_uuid("elevation controller"), "own: TrainedPolicy")
    assert wait_until(lambda: isinstance(s.inputs.snapshot().config, OwnConfig))
    assert wait_until(lambda: type(s.run.main.controller.controller).__name__ == "OwnLive", 5)
    assert s.view.handles["controller"].kinds["pitch"].value == "own: TrainedPolicy"
    p = _panel(s)
    k = p.start_run().result(30)
    assert p.runs[k].label == "own: TrainedPolicy"
    assert _values(p.runs[k]) == _values(studio.run_test("step_m30_0", f"{own_file}:TrainedPolicy"))
    with pytest.raises(RefusedChange, match="no linear model"):
        p.start_analysis()
    # the file changes: the studio's next run loads it again (the policy now pushes harder)
    gen = lab.own.generation
    text = own_file.read_text()
    own_file.write_text(text.replace("return self.W @ observation", "return 1.2 * self.W @ observation"))
    try:
        k2 = p.start_run().result(30)
        assert lab.own.generation == gen + 1 and _values(p.runs[k2]) != _values(p.runs[k])
        # the rig flying it swaps to the new version from the loop's look at the file
        assert wait_until(lambda: s.run.main.controller.controller.generation == gen + 1, 5)
        # a broken file: the tabs are told, the lab serves on with the last good class
        own_file.write_text(text + "\nthis is not python(\n")
        assert lab.own.current() is lab.own.spec is not None  # the last class that loaded
        assert "does not load" in lab.own.error
        notified(t, "Controller file not loaded")
        # the studio's process loads the file as it is: its run says why it cannot
        assert p.start_run().result(60) is None and "Not simulated" in p.status.content
        assert "does not load" in p.status.content
    finally:
        own_file.write_text(text)
    assert lab.own.current() is lab.own.spec and lab.own.error is None  # loads again once mended


def test_the_controller_flag_is_checked_before_the_lab_starts(capsys):
    from uotcs_lab.main import parse_args

    for bad, says in (("nofile.py:C", "no such file"), ("examples/policy_controller.py", "FILE.py:ClassName")):
        with pytest.raises(SystemExit) as exc:
            parse_args(["--controller", bad])
        assert exc.value.code == 2 and says in capsys.readouterr().err
    assert parse_args(["--controller", "examples/policy_controller.py:TrainedPolicy"]).controller


# --------------------------------------------------------------------------- the trained policy's class
def test_the_policy_class_is_the_trained_policy():
    pytest.importorskip("gymnasium")
    sys.path.insert(0, str(EXAMPLES))
    try:
        from policy_controller import TrainedPolicy, observation as obs_here
        from train_fig11 import LinearPolicy
    finally:
        sys.path.remove(str(EXAMPLES))
    from uotcs_core.envs import observation

    rng = np.random.default_rng(1)
    for _ in range(200):
        x, r = rng.normal(size=6) * 4.0, rng.normal(size=2)
        assert np.array_equal(obs_here(x, r[0], r[1]), observation(x, r))
    mine = TrainedPolicy()
    theirs = LinearPolicy(mine.W, mine.b)
    a = studio.run_test("step_m30_0", TrainedPolicy).trajectory
    b = studio.run_test(
        "step_m30_0",
        type(
            "Trained",
            (),
            {
                "period": 0.01,
                "__init__": lambda self: None,
                "reset": lambda self: None,
                "update": lambda self, t, x, ref: theirs.update(t, x, ref),
            },
        ),
    ).trajectory
    assert np.array_equal(a.x, b.x) and math.isfinite(a.x[-1, 1])
