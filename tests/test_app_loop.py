"""The real-time loop: simulated time follows wall time (times the speed), controllers are
sampled at their period, lag is dropped rather than chased, commands act at the next tick."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from uotcs_lab.live.loop import LabLoop
from uotcs_lab.live.inputs import SINGLE_STEP, rest_state
from uotcs_lab.live.session import Session
from uotcs_core.simulation import DEFAULT_DT

from test_app_session import run


class Recorder:
    """A controller stand-in that records when and what it was asked."""

    def __init__(self, u=(0.0, 0.0)):
        self.calls: list[tuple[float, np.ndarray]] = []
        self.u = np.array(u, dtype=float)

    def reset(self):
        self.calls.clear()

    def update(self, t, x, ref):  # the one controller interface
        self.calls.append((t, x.copy()))
        return self.u.copy()


def session_with(loop: LabLoop, controller=None) -> Session:
    s = Session(loop.dt, config=None, seed=3)
    if controller is not None:
        s.run.main.controller = controller
    loop.add(s)
    return s


def test_simulated_time_follows_wall_time():
    loop = LabLoop()
    s = session_with(loop)
    run(loop, 2.0)
    assert s.run.t == pytest.approx(2.0, abs=s.run.n_ctrl * loop.dt + 1e-9)


@pytest.mark.parametrize("speed", [0.25, 2.0, 4.0])
def test_speed_scales_the_number_of_fixed_steps(speed):
    loop = LabLoop()
    s = session_with(loop)
    s.inputs.set_speed(speed)
    run(loop, 2.0)
    assert s.run.t == pytest.approx(2.0 * speed, abs=s.run.n_ctrl * loop.dt + 1e-9)
    assert loop.dt == DEFAULT_DT  # the step never changes, only how many


def test_pause_holds_and_single_step_advances_a_fixed_amount():
    loop = LabLoop()
    s = session_with(loop)
    t = run(loop, 0.5)
    s.inputs.set_playing(False)
    t = run(loop, 0.2, t0=t)
    held = s.run.t
    t = run(loop, 0.5, t0=t)
    assert s.run.t == held
    s.inputs.request_single_step()
    run(loop, 0.1, t0=t)
    assert s.run.t == pytest.approx(held + SINGLE_STEP)


def test_a_stall_is_dropped_not_chased():
    loop = LabLoop(max_lag=0.1)
    s = session_with(loop)
    t = run(loop, 1.0)
    loop.tick(t + 5.0)  # the machine froze for 5 s
    assert s.run.t == pytest.approx(1.1, abs=0.011)
    assert loop.stats["dropped_s"] == pytest.approx(4.9, abs=1e-6)


def test_controller_is_sampled_at_its_period_and_held():
    loop = LabLoop()
    rec = Recorder(u=(0.2, 0.25))
    s = session_with(loop, rec)
    run(loop, 1.0)
    times = np.array([c[0] for c in rec.calls])
    assert np.allclose(np.diff(times), s.run.n_ctrl * loop.dt)
    assert np.allclose(s.run.main.u, (0.2, 0.25))  # held between samples, after saturation


def test_saturation_clips_what_reaches_the_plant():
    loop = LabLoop()
    s = session_with(loop)
    s.inputs._publish(s.inputs.snapshot(), manual_u=np.array([-0.3, 2.0]))  # beyond the sliders' range on purpose
    s.inputs.set_saturation(f_max=0.6)
    run(loop, 0.1)
    assert np.allclose(s.run.main.u, (0.0, 0.6)) and np.allclose(s.run.main.u_cmd, (-0.3, 2.0))
    s.inputs.set_saturation(enabled=False)
    run(loop, 0.1, t0=1.0)
    assert np.allclose(s.run.main.u, (-0.3, 2.0))


def test_noise_reaches_the_controller_not_the_plant():
    loop = LabLoop()
    rec = Recorder()
    s = session_with(loop, rec)
    s.inputs.set_noise(1.0)
    run(loop, 1.0)
    seen = np.array([c[1][1] for c in rec.calls])
    true = s.run.history.last()[:, 2]  # elevation, recorded on the same grid every 2nd sample
    assert 0.5 < math.degrees(np.std(seen - np.median(true))) < 1.5
    assert np.ptp(true) < 1e-9  # the rig itself did not move


def test_push_kicks_the_rates_once():
    loop = LabLoop()
    s = session_with(loop)
    s.inputs.set_setpoint("elevation", 0.0)
    run(loop, 0.2)
    s.inputs.push(30.0, 60.0)
    loop.tick(0.2 + 1 / 60)
    assert abs(s.run.main.x[2]) > 0.0 or abs(s.run.main.x[5]) > 0.5  # pitch moving
    assert s.run.main.x[4] != 0.0


def test_setpoint_change_becomes_a_step_event_in_simulated_time():
    loop = LabLoop()
    s = session_with(loop)
    t = run(loop, 0.5)
    s.inputs.set_setpoint("elevation", 20.0)
    run(loop, 0.1, t0=t)
    ev = s.run.steps["elevation"]
    assert ev.ref_deg == pytest.approx(20.0) and 0.45 <= ev.t <= 0.55
    assert ev.y_initial_deg == pytest.approx(math.degrees(rest_state(s.inputs.snapshot().params)[1]), abs=1e-6)


def test_reset_returns_to_rest_and_clears_the_run():
    loop = LabLoop()
    s = session_with(loop)
    s.inputs.set_manual_thrust(0.3, 0.3)
    t = run(loop, 1.0)
    s.inputs.request_reset()
    s.inputs.set_manual_thrust(0.0, 0.0)
    run(loop, 1 / 60, t0=t)
    assert s.run.t <= 0.02 and len(s.run.history) <= 1
    assert np.allclose(s.run.main.x, rest_state(s.inputs.snapshot().params), atol=1e-6)


def test_one_batch_call_steps_every_session():
    loop = LabLoop()
    sessions = [session_with(loop) for _ in range(12)]
    for i, s in enumerate(sessions):
        s.inputs.set_manual_thrust(0.1 + 0.01 * i, 0.1)
    run(loop, 0.5)
    calls_per_tick = loop.stats["batch_calls"] / loop.ticks
    assert calls_per_tick <= 2.0  # 1.67 controller periods per tick at 60 Hz, all aligned
    assert len({round(float(s.run.main.x[1]), 9) for s in sessions}) == 12


@pytest.mark.timing
def test_the_thread_keeps_real_time():
    loop = LabLoop()
    s = session_with(loop)
    loop.start()
    try:
        t0 = time.perf_counter()
        time.sleep(1.0)
        elapsed, sim, dropped = time.perf_counter() - t0, s.run.t, loop.stats["dropped_s"]
    finally:
        loop.stop()
    # Simulated time is wall time, less what a stalled machine made the loop drop (counted,
    # never raced back); on a loaded CI machine the scheduler may stall the thread a little.
    assert sim + dropped == pytest.approx(elapsed, abs=0.1)
    assert dropped < 0.3


def test_a_failing_controller_pauses_only_its_session():
    class Broken(Recorder):
        def update(self, *a):
            raise RuntimeError("bug")

    loop = LabLoop()
    bad, good = session_with(loop, Broken()), session_with(loop)
    run(loop, 0.5)
    assert (
        not bad.inputs.snapshot().playing
        and good.inputs.snapshot().playing
        and good.run.t == pytest.approx(0.5, abs=0.011)
    )


def test_a_diverging_session_is_reset_and_paused_alone():
    loop = LabLoop()
    bad, good = session_with(loop), session_with(loop)
    t = run(loop, 0.2)
    bad.run.main.x = np.full(6, np.nan)  # what a blown-up integration leaves behind
    t = run(loop, 0.2, t0=t)
    assert not bad.inputs.snapshot().playing and np.all(np.isfinite(bad.run.main.x)) and bad.run.t == 0.0
    assert good.inputs.snapshot().playing and good.run.t == pytest.approx(0.4, abs=0.011)


# --------------------------------------------------------------------------- the bench rig
def _hover(loop, plant="paper", thrust=(0.3, 0.3)):
    s = session_with(loop)
    s.inputs.set_manual_thrust(*thrust)
    if plant != "paper":
        s.inputs.set_plant(plant)
    return s


def test_the_rig_choice_is_checked_versioned_and_locked_with_model():
    from uotcs_lab.live.limits import ControlLocked, RefusedChange

    s = Session(DEFAULT_DT)
    v = s.inputs.version
    s.inputs.set_plant("bench")
    assert s.inputs.snapshot().plant == "bench" and s.inputs.version == v + 1
    for bad in ("Bench", "", None, 3, "bench (rotor lag, encoders)"):
        with pytest.raises(RefusedChange):
            s.inputs.set_plant(bad)
    assert s.inputs.snapshot().plant == "bench"
    s.inputs.set_locks({"model"})
    with pytest.raises(ControlLocked, match="rig"):
        s.inputs.set_plant("paper")
    s.inputs.set_locks(())
    s.inputs.clear_lesson()
    assert s.inputs.snapshot().plant == "paper"


def test_a_bench_session_lags_its_thrust_and_reads_encoders_while_ideal_ones_keep_their_batch():
    from uotcs_core.model.bench import PLANTS

    loop, alone = LabLoop(), LabLoop()
    ideal = _hover(loop)
    bench = _hover(loop, "bench")
    recorder = Recorder((0.3, 0.3))
    bench.run.main.controller = recorder
    reference = _hover(alone)  # the same ideal session in a loop of its own
    run(loop, 1.0)
    run(alone, 1.0)
    # the ideal path is untouched by a bench session beside it: bit for bit
    assert np.array_equal(ideal.run.main.x, reference.run.main.x)
    assert bench.run.plant is PLANTS["bench"] and ideal.run.main.rotors is None
    # the controller read quantised angles: whole encoder counts
    step = 2 * np.pi / np.array(PLANTS["bench"].sensors.counts_per_rev)
    _, x_seen = recorder.calls[-1]
    assert np.allclose(x_seen[:3] / step, np.round(x_seen[:3] / step), atol=1e-9)
    # from rest the rotors spin up with their 50 ms lag (the mean thrust of the first step < the command)
    rows = bench.run.history.head(3)
    tau, dt = PLANTS["bench"].actuators.rotor_tau_s, loop.dt
    assert rows[0, 10] == pytest.approx(0.3 * (1 - tau / dt * (1 - math.exp(-dt / tau))))
    assert rows[1, 10] == pytest.approx(0.3 * (1 - tau / dt * math.exp(-0.02 / tau) * (1 - math.exp(-dt / tau))))
    assert np.allclose(rows[:, 12], 0.3)  # the command did not lag
    assert not np.allclose(bench.run.main.x, ideal.run.main.x)


def test_switching_rigs_starts_the_rotors_from_the_thrust_they_give_now():
    loop = LabLoop()
    s = _hover(loop, thrust=(0.25, 0.25))
    t = run(loop, 0.5)
    s.inputs.set_manual_thrust(0.4, 0.4)
    s.inputs.set_plant("bench")
    t = run(loop, 0.3, t0=t)
    rows = s.run.history.last()
    ff, cmd = rows[:, 10], rows[:, 12]
    at = np.argmax(cmd > 0.3)  # the first sample with the new command, on the bench
    assert ff[at - 1] == pytest.approx(0.25) and 0.25 < ff[at] < 0.3  # no jump: it lags from 0.25 N
    assert np.all(np.diff(ff[at:]) > 0) and ff[-1] == pytest.approx(0.4, abs=1e-3)
    s.inputs.set_plant("paper")
    run(loop, 0.1, t0=t)
    assert s.run.main.rotors is None and s.run.history.last(1)[0, 10] == pytest.approx(0.4)
