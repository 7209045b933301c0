"""The health monitor while a run goes on (issue 27, item 3): ``experiments.monitor`` and the lab's log.

* the observer continued chunk by chunk is the observer on the whole log, bit for bit, and a
  log that starts late warms up from its own first row;
* the lab's log of a flown run is the headless rig log of the same run, bit for bit, and the
  live monitor, fed once a second, says what ``diagnose`` says on that log at every moment:
  "no fault detected" before its first event (``diagnose`` agrees on the log so far), then
  ``diagnose``'s own report;
* the log restarts at a reset and when the rig the monitor models changes, saying why;
* in a real lab tab: with the switch on the verdict names the fault, the chart is sent and the
  faulty rotor is marked on the rig; the instructor's hiding takes all of it away.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from _labtools import open_session, wait_until
from test_app_session import run
from uotcs_core.control import ControllerConfig
from uotcs_core.experiments import diagnosis as dg
from uotcs_core.experiments.monitor import MAX_ROWS, LiveMonitor, LogRecorder, log_of
from uotcs_core.experiments.studio.faults import ThrustLoss
from uotcs_core.experiments.studio.flights import flight_lesson
from uotcs_core.experiments.studio.tests import get_test
from uotcs_core.model.bench import PLANTS
from uotcs_lab.live.loop import LabLoop
from uotcs_lab.viser_compat import widget_uuid
from uotcs_lab.panels.diagnose import HIDDEN_BY_INSTRUCTOR, MONITOR_LABEL
from uotcs_lab.live.session import Session

PID = ControllerConfig("pid", "pid")
TOKEN = "a-token-for-the-monitor-tests"


def _log(log, n: int) -> dg.RigLog:
    return dg.RigLog(log.t[:n], log.q[:n], log.u_cmd[:n])


def _rows(log) -> np.ndarray:
    return np.column_stack([log.t, log.q, log.u_cmd])


# ---------------------------------------------------------------------------- the observer, chunk by chunk
def test_the_observer_continued_chunk_by_chunk_is_the_whole_logs_bit_for_bit():
    _, log = dg.fly("fault_rotor_loss", "pid", plant="bench", noise_counts=0.5, seed=2, duration=8.0)
    model = dg.Model.of_test("fault_rotor_loss", "bench")
    whole = dg.residuals(model, log.t, log.q, log.u_cmd)
    cuts = [0, 2, 3, 4, 57, 100, 101, 433, 600, len(log.t)]  # chunks of one row and of hundreds
    state, parts = None, []
    for a, b in zip(cuts[:-1], cuts[1:]):
        res = dg.residuals(model, log.t[a:b], log.q[a:b], log.u_cmd[a:b], state=state)
        state = res.state
        parts.append(res.rf)
    assert np.array_equal(np.concatenate(parts), whole.rf)
    assert state.rows == len(log.t) and np.array_equal(state.rf, whole.rf[-1])


def test_a_log_that_starts_later_warms_up_from_its_own_first_row():
    _, log = dg.fly("fault_rotor_loss", "pid", plant="bench", noise_counts=0.5, seed=2, duration=9.0)
    model = dg.Model.of_test("fault_rotor_loss", "bench")
    late = dg.RigLog(log.t + 100.0, log.q, log.u_cmd)  # the same run, its clock 100 s on
    found, there = dg.diagnose(late, model).faults, dg.diagnose(log, model).faults
    assert (
        [(f.component, f.kind) for f in found]
        == [(f.component, f.kind) for f in there]
        == [("front rotor", "thrust loss")]
    )
    assert found[0].t_s - 100.0 == pytest.approx(there[0].t_s) and found[0].size == pytest.approx(there[0].size)
    valid = dg._stop_valid(model, late.t, late.q, 0.01)
    assert not valid[late.t < 101.99].any() and valid[late.t > 102.01].all()


# ---------------------------------------------------------------------------- live = headless
def _fly_live(test, seconds):
    loop = LabLoop()
    s = Session(loop.dt, config=None, seed=3)
    loop.add(s)
    s.inputs.apply_lesson(flight_lesson(test, PID))
    s.inputs.set_speed(4.0)
    run(loop, seconds / 4.0 + 0.2)
    return s


@pytest.mark.parametrize("name, seconds", [("fault_rotor_loss", 11.0), ("fault_encoder_bias", 10.0)])
def test_the_live_monitor_says_what_diagnose_says_on_the_same_run(name, seconds):
    test = dataclasses.replace(get_test(name), plant=PLANTS["bench"], duration_s=seconds)
    s = _fly_live(test, seconds)
    segment, rows = s.run.log.read()
    _, head = dg.fly(test, "pid", plant="bench", noise_counts=0, duration=seconds)
    n = len(head.t)
    assert len(rows) >= n and np.array_equal(rows[:n], _rows(head))  # what the lab logged is the rig log
    assert segment.model == dg.Model.of_test(test, "bench") and segment.reason == ""
    rows = rows[:n]
    monitor = LiveMonitor(segment)
    seen = []
    for k in range(100, n + 1, 100):  # once a second of run, as the Diagnose tab follows it
        monitor.feed(rows[k - 100 : k])
        if monitor.due():
            monitor.run(log_of(segment, rows[:k]))
        if monitor.report is not None:  # diagnose's report on the log to when it ran
            upto = int(round((monitor.as_of - head.t[0]) / 0.01)) + 1
            assert monitor.lines() == dg.diagnose(_log(head, upto), segment.model).lines(), f"at {monitor.as_of} s"
        elif monitor.lines():  # nothing could make diagnose report: it does not, on the log so far
            assert monitor.lines() == dg.diagnose(_log(head, k), segment.model).lines() == ["no fault detected"]
        seen.append(monitor.state)
    onset = test.faults[0].t_s
    assert "watching" in seen and "isolating" in seen and seen[-1] == "reported"
    assert onset - 1e-9 <= monitor.first_event <= onset + 1.0
    assert monitor.report.faults and monitor.report.faults[0].component == dg.expected_faults(test)[0]["component"]
    assert monitor.trace.shape == (n, 3) and np.array_equal(monitor.t_trace, head.t)
    whole = dg.residuals(segment.model, head.t, head.q, head.u_cmd)
    assert np.allclose(monitor.trace, (whole.rf / (6.0 * np.asarray(dg.Thresholds().sigma))).astype(np.float32))


def test_the_log_restarts_at_a_reset_and_when_the_modelled_rig_changes():
    loop = LabLoop()
    s = Session(loop.dt, config=None, seed=3)
    loop.add(s)
    t = run(loop, 0.5)
    first = s.run.log.segment
    assert first.reason == "" and len(s.run.log) > 10
    s.inputs.set_friction(travel=0.05)
    t = run(loop, 0.5, t0=t)
    second = s.run.log.segment
    assert second.number == first.number + 1 and second.reason == "the friction changed"
    assert second.model.friction == (0.05, 0.0, 0.0) and second.t0 > 0.3
    s.inputs.set_speed(2.0)  # not the rig: the same segment goes on
    t = run(loop, 0.3, t0=t)
    assert s.run.log.segment is second
    s.inputs.set_params(Lw=0.25)
    t = run(loop, 0.3, t0=t)
    assert s.run.log.segment.reason == "the rig's parameters changed"
    s.inputs.request_reset()
    run(loop, 0.3, t0=t)
    seg, rows = s.run.log.read()
    assert seg.reason == "" and rows[0, 0] == 0.0 and seg.model.params.Lw == 0.25


def test_the_log_keeps_ten_minutes_and_says_when_it_is_full():
    rec = LogRecorder()
    rec.restart(dg.Model(), 0.01, 0.0)
    q, u = np.zeros(3), np.zeros(2)
    for k in range(MAX_ROWS + 5):
        rec.append(k * 0.01, q, u)
    segment, rows = rec.read(MAX_ROWS - 2)
    assert len(rec) == MAX_ROWS and rec.full and rows[-1, 0] == pytest.approx((MAX_ROWS - 1) * 0.01)
    rec.restart(dg.Model(), 0.002, 1.0, "the controller's period changed")  # 2 ms: the rows, not the minutes, bind
    assert len(rec) == 0 and not rec.full and rec.segment.number == segment.number + 1
    for k in range(MAX_ROWS + 1):
        rec.append(1.0 + k * 0.002, q, u)
    assert len(rec) == MAX_ROWS and rec.full  # 2 minutes at 500 Hz


# ---------------------------------------------------------------------------- in a tab of a real lab
@pytest.fixture(scope="module")
def lab_options():
    return {"max_sessions": 3, "instructor_token": TOKEN}


def _scene_names(tab) -> set:
    return {m.get("name") for m in list(tab.messages) if isinstance(m.get("name"), str)}


def test_the_tabs_monitor_shows_the_fault_marks_the_rotor_and_the_instructor_can_hide_it(lab, raw_tab, no_tabs_left):
    teacher_tab, teacher = open_session(lab, raw_tab)
    tab, s = open_session(lab, raw_tab)
    assert lab.desk.check_token(teacher, TOKEN)
    panel = s.view.handles["diagnose"]
    # the back rotor loses 30 % from 4 s (as a flown test's fault would), at 4x speed
    s.inputs.set_setpoint("elevation", 0.0)  # flying: a rotor at rest loses nothing
    s.inputs.set_hidden_faults((ThrustLoss("back", 0.3, 4.0),))
    s.inputs.set_speed(4.0)
    tab.set_widget(tab.widget_uuid(MONITOR_LABEL), True)
    assert wait_until(lambda: "back rotor thrust loss" in panel.verdict.content, 60), panel.verdict.content
    assert "**Fault:**" in panel.verdict.content and panel.chart.visible
    assert wait_until(lambda: s.view.scene.marks.keys() == {"back rotor"}, 5)  # drawn just after the verdict
    mark = s.view.scene.link_path("back_motor") + "/fault_mark_1"
    assert wait_until(lambda: {mark, mark + "/text"} <= _scene_names(tab), 5)  # sent to the tab
    chart = widget_uuid(panel.chart)
    sent = [
        m["updates"]["data"]
        for m in list(tab.messages)
        if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == chart and "data" in m.get("updates", {})
    ]
    assert sent and len(sent[-1]) == 7  # time, the range helper, three joints, the two thresholds
    assert panel.jobs > 0 and panel.cpu_s / panel.jobs < 0.5  # (the cost is bench_monitor.py's to measure)
    # the instructor hides it: the switch goes, the verdict, the chart and the mark too
    lab.desk.diagnosis.set_monitor_hidden(teacher, True)
    assert wait_until(lambda: not panel.switch.visible and not panel.verdict.visible and not s.view.scene.marks, 5)
    assert panel.note.content == HIDDEN_BY_INSTRUCTOR and panel.note.visible
    assert wait_until(
        lambda: any(m.get("type") == "RemoveSceneNodeMessage" and m.get("name") == mark for m in list(tab.messages)), 5
    )
    lab.desk.diagnosis.set_monitor_hidden(teacher, False)
    assert wait_until(lambda: panel.switch.visible and "back rotor" in s.view.scene.marks, 10)
    assert not math.isnan(panel.monitor.t_end)
