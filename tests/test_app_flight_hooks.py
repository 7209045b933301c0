"""Every standard studio test -- ramps, torque pulses and each fault kind included -- flown
live through the lab's loop (app.flight_hooks) equals its instant run bit for bit, on the
ideal rig and on the bench (rotor lag and encoders), and a rig without hooks is stepped
in the common batch as before."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from test_app_session import run
from uotcs_core.control import ControllerConfig
from uotcs_core.experiments import studio
from uotcs_core.experiments.studio.flights import flight_lesson
from uotcs_core.model.bench import PLANTS
from uotcs_lab.live.flight_hooks import FlightHooks
from uotcs_lab.live.loop import LabLoop
from uotcs_lab.live.session import Session
from uotcs_lab.studio.flight import check_flight

# (test, how much of it) -- long enough for each ramp, pulse and fault to act and settle
HOOKED = {
    "ramp": 24.0,
    "disturbance": 17.0,
    "verification": 54.0,
    "fault_rotor_loss": 9.0,
    "fault_rotor_fade": 12.0,
    "fault_travel_friction": 8.0,
    "fault_encoder_bias": 9.0,
    "fault_encoder_stuck": 11.0,
}
PID = ControllerConfig("pid", "pid")


def _fly(test, cfg, speed=4.0):
    """Fly ``test`` live on a fake-clock loop; the session and its flight's rows."""
    loop = LabLoop()
    s = Session(loop.dt, config=None, seed=3)
    loop.add(s)
    s.inputs.apply_lesson(flight_lesson(test, cfg))
    s.inputs.set_speed(speed)
    run(loop, test.duration_s / speed + 0.2)
    rows = s.run.history.last()
    return s, loop, rows[rows[:, 0] < test.duration_s - 1e-9]


def test_the_standard_tests_all_need_or_skip_hooks_as_their_data_say():
    for name, test in studio.STANDARD_TESTS.items():
        hooks = FlightHooks.of(flight_lesson(test, ControllerConfig()))
        assert (hooks is not None) == (name in HOOKED), name
    assert FlightHooks.of(None) is None


@pytest.mark.parametrize("plant", ["paper", "bench"])
@pytest.mark.parametrize("name", sorted(HOOKED))
def test_a_hooked_test_flies_live_as_its_instant_run(name, plant):
    test = dataclasses.replace(studio.get_test(name), plant=PLANTS[plant], duration_s=HOOKED[name])
    inst = studio.run_test(test, PID)
    s, loop, rows = _fly(test, PID)
    check = check_flight(1, inst, rows, PID)
    assert check.samples == round(test.duration_s / 0.02)
    assert check.identical and check.max_difference == 0.0
    assert [r.value for r in check.flight.results] == [r.value for r in check.instant.results]
    assert s.run.main.hooks is not None
    # the hook acted: the run differs from the same test without its ramps, pulses and faults
    plain = dataclasses.replace(
        test, pulses=(), faults=(), specs=(), changes=tuple(dataclasses.replace(c, ramp_s=0.0) for c in test.changes)
    )
    assert not np.array_equal(studio.run_test(plain, PID).trajectory.x, inst.trajectory.x)


def test_a_ramp_is_recorded_as_the_ramp_and_notes_no_steps():
    test = dataclasses.replace(studio.get_test("ramp"), duration_s=24.0)
    s, _, rows = _fly(test, PID)
    ref = np.degrees(rows[:, 1 + 6 + 1])  # elevation_ref
    t = rows[:, 0]
    assert np.allclose(ref[(t > 2.5) & (t < 8.0)], 2.0 * (t[(t > 2.5) & (t < 8.0)] - 2.0), atol=0.03)
    # the schedule notes the ramp's start as one step (to its end value), the samples none
    assert s.run.steps["elevation"].t == 22.0 and s.run.steps["elevation"].ref_deg == 0.0


def test_the_free_lab_after_a_flight_has_no_hooks_and_keeps_one_batch():
    test = dataclasses.replace(studio.get_test("fault_rotor_loss"), duration_s=6.0)
    s, loop, _ = _fly(test, PID)
    s.inputs.clear_lesson()
    other = Session(loop.dt, config=None, seed=4)
    loop.add(other)
    alone = loop.stats["hooked_calls"]
    t = run(loop, 0.5, t0=test.duration_s / 4.0 + 0.2 + 1.0)
    assert s.run.main.hooks is None and not s.run.main.state.hooked and s.run.t > 0.3
    assert loop.stats["hooked_calls"] == alone  # no rig stepped on its own: one batch for both tabs
    s.inputs.apply_lesson(flight_lesson(test, PID))  # flying again steps it on its own again
    run(loop, 0.2, t0=t)
    assert s.run.main.state.hooked and loop.stats["hooked_calls"] > alone
