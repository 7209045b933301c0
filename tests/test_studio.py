"""The design studio's headless core: hooks in the simulation, tests as data, specs, runs.

Linear analysis is in test_studio_analysis.py, the command line in test_cli.py.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from uotcs_core import Params
from uotcs_core.control import ControllerConfig, build_controller
from uotcs_core.experiments.lessons.schema import LessonError
from uotcs_core.experiments.scenarios import get_scenario, run_curve
from uotcs_core.experiments.studio.faults import (
    Disturbance,
    EncoderBias,
    EncoderStuck,
    ExtraFriction,
    Faults,
    ThrustLoss,
    TorquePulse,
)
from uotcs_core.experiments.studio.files import load_test, parse_test
from uotcs_core.experiments.studio.run import RunList, run_test
from uotcs_core.experiments.studio.specs import (
    Spec,
    check_specs,
    evaluate_specs,
    load_specs,
    spec_sheet_csv,
    spec_sheet_markdown,
)
from uotcs_core.experiments.studio.tests import STANDARD_TESTS, SetpointChange, StudioTest, get_test
from uotcs_core.metrics import step_metrics
from uotcs_core.model.bench import PLANTS
from uotcs_core.model.limits import LAB_STOPS
from uotcs_core.simulation import simulate

P = Params()


# ---------------------------------------------------------------------------- the simulation's hooks
class _NoFault:
    def measure(self, t, x):
        return x

    def thrust(self, t, u):
        return u

    def friction(self, t, fr):
        return fr


@pytest.mark.parametrize("plant", ["paper", "bench"])
def test_hooks_that_do_nothing_change_nothing_bit_for_bit(plant):
    pl = PLANTS[plant]
    kw = dict(reference=(math.nan, 0.3, 0.05), stops=LAB_STOPS, actuators=pl.actuators, sensors=pl.sensors)
    plain = simulate(P, [0, -0.3, 0], 6.0, controller=build_controller(P, ControllerConfig()), **kw)
    for hooks in (
        {"disturbance": lambda t: (0.0, 0.0, 0.0)},
        {"fault": _NoFault()},
        {"disturbance": Disturbance(()), "fault": Faults(())},
    ):
        hooked = simulate(P, [0, -0.3, 0], 6.0, controller=build_controller(P, ControllerConfig()), **kw, **hooks)
        for name in ("x", "u", "u_cmd", "ref"):
            assert np.array_equal(getattr(plain, name), getattr(hooked, name), equal_nan=True), (hooks, name)


def test_an_elevation_torque_is_the_same_as_the_collective_thrust_that_makes_it():
    F = 0.1  # at zero pitch both motors at F give Q_ε = 2 Laf F and nothing else
    thrust = simulate(P, [0.2, -0.3, 0.0], 5.0, inputs=(F, F))
    torque = simulate(P, [0.2, -0.3, 0.0], 5.0, disturbance=lambda t: (0.0, 2 * P.Laf * F, 0.0))
    assert np.array_equal(thrust.x, torque.x)


def test_a_pulse_acts_from_its_start_for_its_duration_at_step_resolution():
    pulse = Disturbance([TorquePulse("pitch", 1.0, 0.5, 0.02)])
    t = np.arange(1500) * 0.002
    tau = pulse.samples(t)
    on = np.flatnonzero(tau[:, 2])
    assert t[on[0]] == pytest.approx(1.0) and len(on) == 250 and np.all(tau[:, :2] == 0)
    assert np.array_equal(pulse(1.2), [0.0, 0.0, 0.02]) and np.array_equal(pulse(1.5), [0.0, 0.0, 0.0])
    # the vectorised samples and the scalar call are the same hook
    a = simulate(P, [0, -0.3, 0], 3.0, disturbance=pulse)
    b = simulate(P, [0, -0.3, 0], 3.0, disturbance=lambda s: pulse(s))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.meta["torque"], tau)


def test_a_bad_hook_is_refused():
    with pytest.raises(TypeError, match="fault needs a method measure"):
        simulate(P, [0, -0.3, 0], 1.0, fault=object())
    with pytest.raises(ValueError, match="disturbance must give 3 finite torques"):
        simulate(P, [0, -0.3, 0], 1.0, disturbance=lambda t: (0.0, math.nan, 0.0))


def test_thrust_loss_scales_one_rotor_abruptly_or_gradually():
    assert ThrustLoss("front", 0.3, 2.0).factor(1.999) == 1.0 and ThrustLoss("front", 0.3, 2.0).factor(2.0) == 0.7
    fade = ThrustLoss("back", 0.5, 2.0, 4.0)
    assert fade.factor(4.0) == pytest.approx(0.75) and fade.factor(10.0) == pytest.approx(0.5)
    traj = simulate(P, [0, 0.0, 0], 8.0, inputs=(0.2, 0.2), fault=Faults([fade]))
    k = np.searchsorted(traj.t, 4.0)
    assert traj.u[k, 0] == 0.2 and traj.u[k, 1] == pytest.approx(0.2 * 0.75, rel=1e-3)
    assert traj.u[-2, 1] == pytest.approx(0.1) and np.all(traj.u_cmd == 0.2)


def test_extra_friction_starts_at_its_time():
    free = simulate(P, [0, -0.26, 0, 1.0, 0, 0], 3.0)
    dry = simulate(P, [0, -0.26, 0, 1.0, 0, 0], 3.0, fault=Faults([ExtraFriction(0.2, 1.0)]))
    k = np.searchsorted(free.t, 1.0)
    assert np.array_equal(free.x[: k + 1], dry.x[: k + 1])
    assert dry.x[-1, 3] < 0.5 * free.x[-1, 3]


class _Recorder:
    """A PD hold that records what it saw."""

    period = 0.01

    def reset(self):
        self.seen = []

    def update(self, t, x, ref):
        self.seen.append((t, x.copy()))
        c = 0.0975 + 1.0 * (ref[1] - x[1]) - 1.5 * x[4] + 0.2 * sum(ref[1] - s[1][1] for s in self.seen) * 0.01
        d = 1.2 * (0.0 - x[2]) - 0.7 * x[5]
        return c - d, c + d


def test_a_biased_encoder_makes_the_loop_hold_the_wrong_angle():
    test = replace(get_test("fault_encoder_bias"), specs=())
    run = run_test(test, "pid")
    assert np.degrees(run.trajectory.x[-1, 1]) == pytest.approx(-2.0, abs=0.05)
    rec = _Recorder()
    traj = simulate(
        test.rig(),
        test.x0(),
        8.0,
        controller=rec,
        reference=test.reference,
        fault=Faults([EncoderBias("elevation", 2.0, 5.0)]),
    )
    ((t, seen),) = [(t, x) for t, x in rec.seen if abs(t - 6.0) < 1e-9]
    k = np.searchsorted(traj.t, 6.0)
    assert seen[1] == pytest.approx(traj.x[k, 1] + math.radians(2.0)) and seen[4] == traj.x[k, 4]


def test_a_stuck_encoder_keeps_its_angle_and_gives_no_rate():
    rec = _Recorder()
    test = get_test("fault_encoder_stuck")
    simulate(
        test.rig(),
        test.x0(),
        12.0,
        controller=rec,
        reference=test.reference,
        fault=Faults([EncoderStuck("elevation", 5.0)]),
    )
    after = np.array([x for t, x in rec.seen if t >= 5.0 - 1e-9])
    assert np.all(after[:, 1] == after[0, 1]) and np.all(after[:, 4] == 0.0)


def test_a_fresh_fault_hook_per_run_makes_runs_repeatable():
    a, b = run_test("fault_encoder_stuck", "flc"), run_test("fault_encoder_stuck", "flc")
    assert np.array_equal(a.trajectory.x, b.trajectory.x)
    assert a.run_metrics["any"]["time_on_stop_s"] > 10  # the loop wound the rig up to the stop


# ---------------------------------------------------------------------------- tests as data
def test_the_standard_tests_cover_the_issue():
    names = set(STANDARD_TESTS)
    assert {"takeoff", "step_m30_0", "step_m15_20", "travel90", "ramp", "disturbance", "verification"} <= names
    assert not {"fig11", "fig8"} & names  # the paper's figures' names mean the paper's runs (anti-windup off)
    assert {
        "fault_rotor_loss",
        "fault_rotor_fade",
        "fault_travel_friction",
        "fault_encoder_bias",
        "fault_encoder_stuck",
    } <= names
    kinds = {e.kind for t in STANDARD_TESTS.values() for e in t.events()}
    assert kinds == {"step", "ramp", "disturbance", "thrust_loss", "travel_friction", "encoder_bias", "encoder_stuck"}
    for t in STANDARD_TESTS.values():
        assert t.specs and t.title
        events = t.events()
        assert [e.index for e in events] == list(range(1, len(events) + 1))
        assert all(e.t_s < e.end_s <= t.duration_s for e in events)
        assert events[-1].end_s == t.duration_s


def test_the_paper_tests_start_where_the_paper_does():
    fig11, fig8 = get_test("step_m30_0"), get_test("step_m15_20")
    assert fig11.start_deg() == pytest.approx((0.0, -30.0, 0.0), abs=1e-9) and not fig11.held
    assert fig8.start_deg()[1] == pytest.approx(-15.0, abs=0.1) and fig8.rig().Lw == 0.2235
    takeoff = get_test("takeoff")
    assert takeoff.start_deg()[1] == -45.0  # on the stop: the rig would rest at −50°
    assert get_test("disturbance").initial_thrust() > 0


@pytest.mark.parametrize("label", ["a1", "b1"])
def test_the_studio_fig11_is_the_papers_fig11_bit_for_bit(label):
    scenario = get_scenario("fig11")
    curve = scenario.curve(label)
    paper = run_curve(scenario, curve)
    studio = run_test("step_m30_0", curve.config(), specs=())
    assert np.array_equal(paper.trajectory.x, studio.trajectory.x)
    m = paper.metrics["elevation"]
    got = studio.event_metrics[0]["elevation"]
    assert got["overshoot_pct"] == m.overshoot_pct and got["settling_time_s"] == m.settling_time_s


def test_setpoints_step_and_ramp():
    t = get_test("ramp")
    assert t.setpoint("elevation", 1.999) == 0.0
    assert math.degrees(t.setpoint("elevation", 7.0)) == pytest.approx(10.0)
    assert math.degrees(t.setpoint("elevation", 12.0)) == pytest.approx(20.0)
    assert math.degrees(t.setpoint("elevation", 27.0)) == pytest.approx(10.0)
    assert math.degrees(t.setpoint("elevation", 35.0)) == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(t.setpoint("travel", 5.0)) and t.setpoint("pitch", 5.0) == 0.0
    travel = get_test("travel90")
    assert math.isnan(travel.setpoint("pitch", 5.0)) and math.degrees(travel.setpoint("travel", 5.0)) == 90.0


def test_a_test_refuses_what_cannot_happen():
    with pytest.raises(ValueError, match="starts before the ramp before it ends"):
        StudioTest("x", "x", changes=(SetpointChange("elevation", 1.0, 10.0, 5.0), SetpointChange("elevation", 3.0, 0)))
    with pytest.raises(ValueError, match="travel loop sets it"):
        StudioTest("x", "x", changes=(SetpointChange("travel", 1.0, 10.0), SetpointChange("pitch", 3.0, 5.0)))
    with pytest.raises(ValueError, match="not before the end"):
        StudioTest("x", "x", duration_s=5.0, pulses=(TorquePulse("elevation", 6.0, 0.5, 0.1),))
    with pytest.raises(ValueError, match="unknown test 'nope'"):
        get_test("nope")
    for bad in (
        lambda: ThrustLoss("left", 0.3, 1.0),
        lambda: ThrustLoss("front", 1.5, 1.0),
        lambda: TorquePulse("roll", 1.0, 1.0, 0.1),
        lambda: EncoderBias("pitch", 90.0),
    ):
        with pytest.raises(ValueError):
            bad()


# ---------------------------------------------------------------------------- test files
EXAMPLE = """
title = "Climb on the bench with a weak rotor"
duration_s = 40
balance_at_deg = -30
plant = "bench"

[initial]
elevation_deg = -30

[rig]
rotor_tau_s = 0.08

[friction]
elevation = 0.01

[[reference]]
axis = "elevation"
t_s = 0
to_deg = 0

[[reference]]
axis = "elevation"
t_s = 15
to_deg = 20
ramp_s = 5

[[disturbance]]
axis = "elevation"
t_s = 28
duration_s = 0.5
torque_Nm = -0.1

[[faults]]
kind = "thrust_loss"
rotor = "back"
loss = 0.2
t_s = 32
ramp_s = 4

[[faults]]
kind = "encoder_bias"
axis = "pitch"
bias_deg = 1
t_s = 36

[[specs]]
metric = "overshoot_pct"
max = 10

[[specs]]
metric = "max_deviation_deg"
max = 3
event = 3

[[specs]]
metric = "peak_thrust_N"
max = 0.5
"""


def test_a_test_file_builds_the_test_it_says():
    t = parse_test(EXAMPLE, "climb.toml", "climb")
    same = StudioTest(
        "climb",
        "Climb on the bench with a weak rotor",
        duration_s=40.0,
        balance_at_deg=-30.0,
        initial=(0.0, -30.0, 0.0),
        friction=(0.0, 0.01, 0.0),
        changes=(SetpointChange("elevation", 0.0, 0.0), SetpointChange("elevation", 15.0, 20.0, 5.0)),
        pulses=(TorquePulse("elevation", 28.0, 0.5, -0.1),),
        faults=(ThrustLoss("back", 0.2, 32.0, 4.0), EncoderBias("pitch", 1.0, 36.0)),
    )
    assert [e.description for e in t.events()] == [e.description for e in same.events()]
    assert t.rig() == same.rig() and t.x0().tolist() == same.x0().tolist()
    assert t.plant.actuators.rotor_tau_s == 0.08 and t.plant.actuators.dead_zone_N == 0.01  # the bench's, one changed
    assert t.plant.sensors == PLANTS["bench"].sensors
    assert [s.metric for s in t.specs] == ["overshoot_pct", "max_deviation_deg", "peak_thrust_N"]
    assert t.specs[0].axis == "elevation" and t.specs[2].axis == "motors" and t.specs[1].event == 3


@pytest.mark.parametrize(
    "text, words",
    [
        ('title = "x"\nspeed = 3\n', ["speed = 3", "unknown key"]),
        ("duration_s = 10\n", ["title", "required key is missing"]),
        (
            'title = "x"\n[[reference]]\naxis = "elevation"\nt_s = 1\nto_deg = 80\n',
            ["reference[0].to_deg = 80", "out of range for elevation", "-45 <= x <= 45"],
        ),
        ('title = "x"\n[[reference]]\naxis = "roll"\nt_s = 1\nto_deg = 8\n', ["reference[0].axis = 'roll'"]),
        ('title = "x"\n[[faults]]\nkind = "thrust_loss"\nrotor = "front"\n', ["faults[0].loss", "needs it"]),
        (
            'title = "x"\n[[faults]]\nkind = "encoder_stuck"\naxis = "pitch"\nloss = 0.2\n',
            ["faults[0].loss = 0.2", "not a key of a encoder_stuck fault"],
        ),
        ('title = "x"\n[[faults]]\nkind = "meltdown"\n', ["faults[0].kind = 'meltdown'", "thrust_loss"]),
        (
            'title = "x"\n[[reference]]\naxis = "elevation"\nt_s = 1\nto_deg = 10\nramp_s = 5\n'
            '[[reference]]\naxis = "elevation"\nt_s = 3\nto_deg = 0\n',
            ["(test)", "before the ramp before it ends"],
        ),
        (
            'title = "x"\n[[specs]]\nmetric = "overshoot_pct"\naxis = "pitch"\nmax = 5\n',
            ["specs", "overshoot_pct of pitch is not measured"],
        ),
        ('title = "x"\n[[specs]]\nmetric = "overshot"\nmax = 5\n', ["specs[0].metric = 'overshot'"]),
        ('title = "x"\n[[specs]]\nmetric = "peak_thrust_N"\nmax = 5\nevent = 1\n', ["takes no event"]),
        ('title = "x"\n[rig]\nrotor_tau_s = 3\n', ["rig.rotor_tau_s = 3", "0 <= x <= 1 s"]),
        ('title = "x"\nbalance_at_deg = -30\n[params]\nLw = 0.3\n', ["balance_at_deg", "conflicts with params.Lw"]),
        ('title = "x\n', ["line 1", "not valid TOML"]),
    ],
)
def test_a_bad_test_file_is_one_message_naming_the_key(text, words):
    with pytest.raises(LessonError) as info:
        parse_test(text, "mine.toml")
    message = str(info.value)
    assert message.startswith("mine.toml: ")
    for w in words:
        assert w in message, (w, message)


def test_another_rig_keeps_the_tests_balance():
    t = parse_test(EXAMPLE, "climb.toml", "climb")
    heavy = replace(t, params=P.replace(mp=0.6))
    from uotcs_core.model.equilibrium import resting_elevation

    assert math.degrees(resting_elevation(heavy.rig())) == pytest.approx(-30.0, abs=1e-6)
    assert heavy.rig().Lw != t.rig().Lw and heavy.rig().mp == 0.6


def test_load_test_takes_a_name_or_a_file(tmp_path):
    assert load_test("step_m30_0") is STANDARD_TESTS["step_m30_0"]
    f = tmp_path / "climb.toml"
    f.write_text(EXAMPLE)
    assert load_test(f).name == "climb"
    with pytest.raises(ValueError, match="unknown test 'fig99'"):
        load_test("fig99")
    with pytest.raises(ValueError, match="no such test file"):
        load_test(tmp_path / "none.toml")


# ---------------------------------------------------------------------------- specifications
def test_the_worst_event_decides_and_what_cannot_be_measured_fails():
    events = [
        {"elevation": {"overshoot_pct": 3.0, "settling_time_s": 4.0}},
        {"elevation": {"overshoot_pct": 7.0, "settling_time_s": math.inf}},
        {"pitch": {"max_deviation_deg": 1.0}},
    ]
    run = {"motors": {"peak_thrust_N": 0.5}, "any": {"time_on_stop_s": 0.0}}
    specs = [
        Spec("overshoot_pct", "elevation", 7.0),
        Spec("overshoot_pct", "elevation", 5.0),
        Spec("overshoot_pct", "elevation", 5.0, event=1),
        Spec("settling_time_s", "elevation", 100.0),
        Spec("peak_thrust_N", "motors", 0.5),
        Spec("time_on_stop_s", "any", 0.0),
        Spec("max_deviation_deg", "pitch", 0.5),
    ]
    res = evaluate_specs(specs, run, events)
    assert [(r.value, r.event, r.passed) for r in res] == [
        (7.0, 2, True),
        (7.0, 2, False),
        (3.0, 1, True),
        (math.inf, 2, False),
        (0.5, None, True),
        (0.0, None, True),
        (1.0, 3, False),
    ]
    assert res[1].line() == "FAIL  elevation overshoot_pct <= 5 % (every step/ramp): measured 7 % at event 2"


def test_a_spec_must_be_measured_by_the_test():
    fig11 = get_test("step_m30_0")
    check_specs([Spec("overshoot_pct"), Spec("max_deviation_deg", "pitch", 1.0)], fig11)
    with pytest.raises(ValueError, match="max_deviation_deg of elevation is not measured"):
        check_specs([Spec("max_deviation_deg", "elevation", 1.0)], fig11)
    with pytest.raises(ValueError, match="the test has 1 event"):
        check_specs([Spec("overshoot_pct", event=2)], fig11)
    # two changes at once: neither axis "holds" in the other's event
    both = StudioTest(
        "both",
        "both",
        initial=(0.0, 0.0, 0.0),
        held=True,
        changes=(SetpointChange("elevation", 1.0, 5.0), SetpointChange("pitch", 1.0, 5.0)),
    )
    with pytest.raises(ValueError, match="max_deviation_deg of pitch is not measured"):
        check_specs([Spec("max_deviation_deg", "pitch", 1.0)], both)
    run = run_test(both, "pid", specs=[Spec("overshoot_pct", "pitch", 50.0)])
    assert set(run.event_metrics[0]) == {"elevation"} and set(run.event_metrics[1]) == {"pitch"}
    with pytest.raises(ValueError, match="not measured on 'elevation'"):
        Spec("peak_thrust_N", "elevation", 1.0)
    with pytest.raises(ValueError, match="pitch overshoot_pct"):
        run_test("step_m30_0", "flc", specs=[Spec("overshoot_pct", "pitch", 1.0, label="pitch overshoot_pct")])


def test_the_spec_sheet_as_csv_and_markdown():
    specs = get_test("step_m30_0").specs
    run = run_test("step_m30_0", "pid")
    rows = list(csv.DictReader(io.StringIO(spec_sheet_csv(specs, run.results))))
    assert [r["metric"] for r in rows] == [s.metric for s in specs]
    assert [r["result"] for r in rows] == ["PASS" if r.passed else "FAIL" for r in run.results]
    assert float(rows[0]["measured"]) == pytest.approx(run.results[0].value, rel=1e-5)
    blank = list(csv.DictReader(io.StringIO(spec_sheet_csv(specs))))
    assert blank[0]["max"] == "10" and blank[0]["measured"] == "" and blank[0]["event"] == "all"
    md = spec_sheet_markdown(specs, run.results).splitlines()
    assert md[0] == "| spec | limit | measured | result |" and len(md) == 2 + len(specs)
    assert "**FAIL**" in md[2] and "≤ 10 %" in md[2]


def test_a_spec_file(tmp_path):
    f = tmp_path / "specs.toml"
    f.write_text(
        '[[specs]]\nmetric = "settling_time_s"\nmax = 8\n\n[[specs]]\nmetric = "time_on_stop_s"\n'
        'axis = "elevation"\nmax = 0\nlabel = "never on the stop"\n'
    )
    specs = load_specs(f)
    assert specs == (
        Spec("settling_time_s", "elevation", 8.0),
        Spec("time_on_stop_s", "elevation", 0.0, label="never on the stop"),
    )
    run = run_test("step_m30_0", "flc", specs=specs)
    assert run.lines()[1] == "PASS  never on the stop: measured 0 s"
    f.write_text('[[spec]]\nmetric = "x"\n')
    with pytest.raises(LessonError, match="spec = .*unknown key"):
        load_specs(f)
    f.write_text("specs = []\n")
    with pytest.raises(LessonError, match="no specification"):
        load_specs(f)


# ---------------------------------------------------------------------------- runs and metrics
def test_event_metrics_are_the_step_metrics_of_each_window():
    run = run_test("verification", "flc")
    t, x = run.trajectory.t, np.degrees(run.trajectory.x)
    ev = run.events[1]  # elevation 0° -> 20° at 15 s, until the pitch step at 27 s
    keep = (t >= ev.t_s - 1e-9) & (t <= ev.end_s + 1e-9)
    m = step_metrics(t[keep], x[keep, 1], t_step=ev.t_s, y_final_ref=20.0)
    got = run.event_metrics[1]["elevation"]
    assert got["overshoot_pct"] == m.overshoot_pct and got["settling_time_s"] == m.settling_time_s
    assert got["steady_state_error_deg"] == pytest.approx(abs(m.steady_state_error), abs=1e-12)
    # the pitch holds 0° through that window: it gets the hold metrics
    assert run.event_metrics[1]["pitch"]["max_deviation_deg"] == pytest.approx(np.max(np.abs(x[keep, 2])))
    push = run.events[-1]
    assert push.kind == "disturbance"
    keep = t >= push.t_s - 1e-9
    assert run.event_metrics[-1]["elevation"]["max_deviation_deg"] == pytest.approx(np.max(np.abs(x[keep, 1] + 10)))


def test_ramp_tracking_and_recovery():
    run = run_test("ramp", "pid")
    t, x, r = run.trajectory.t, np.degrees(run.trajectory.x[:, 1]), np.degrees(run.trajectory.ref[:, 1])
    during = (t >= 2.0 - 1e-9) & (t <= 12.0 + 1e-9)
    assert run.event_metrics[0]["elevation"]["tracking_error_deg"] == pytest.approx(np.max(np.abs(r - x)[during]))
    push = run_test("disturbance", "flc").event_metrics[0]["elevation"]
    assert 0 < push["recovery_time_s"] < 5 and push["max_deviation_deg"] > 0.5


def test_whole_run_metrics_thrust_and_stops():
    run = run_test("takeoff", "flc")
    assert run.run_metrics["motors"]["peak_thrust_N"] == np.max(run.trajectory.u)
    on = np.abs(run.trajectory.x[:-1, 1] - math.radians(-45.0)) <= 1e-9
    assert run.run_metrics["elevation"]["time_on_stop_s"] == pytest.approx(np.count_nonzero(on) * 0.002)
    assert run.run_metrics["any"]["time_on_stop_s"] >= run.run_metrics["elevation"]["time_on_stop_s"] > 0


def test_a_travel_test_adds_a_travel_loop_and_a_plant_can_be_chosen():
    assert run_test("travel90", "flc", duration=5.0, specs=()).design.travel == "flc"
    assert run_test("travel90", "pid", duration=5.0, specs=()).design.travel == "pid"
    assert run_test("travel90", "lqr", duration=5.0, specs=()).design.travel == "lqr"
    paper = run_test("step_m30_0", "flc", duration=5.0)
    bench = run_test("step_m30_0", "flc", duration=5.0, plant="bench")
    assert bench.plant == "bench" and "actuators" in bench.trajectory.meta
    assert not np.array_equal(paper.trajectory.x, bench.trajectory.x)
    heavy = run_test("step_m30_0", "flc", duration=5.0, params=P.replace(mp=0.6))
    assert not np.array_equal(paper.trajectory.x, heavy.trajectory.x)


def test_the_run_list_keeps_exports_and_gives_back_designs(tmp_path):
    runs = RunList()
    designs = {
        "flc": ControllerConfig(),
        "pid": ControllerConfig("pid", "pid", gains={"elevation": {"kp": 2.0}}),
        "lqr": ControllerConfig("lqr", "lqr", share=1.0),
    }
    ids = {k: runs.add(run_test("step_m30_0", c)) for k, c in designs.items()}
    assert list(ids.values()) == [1, 2, 3] and len(runs) == 3
    for k, i in ids.items():
        assert runs.design(i) == designs[k]
    rows = list(csv.DictReader(io.StringIO(runs.to_csv(tmp_path / "runs.csv"))))
    assert len(rows) == 15 and (tmp_path / "runs.csv").read_text().startswith("run,name,test,controller")
    assert {r["result"] for r in rows} <= {"PASS", "FAIL"} and rows[0]["controller"] == "flc"
    text = runs.to_json(tmp_path / "runs.json")
    data = json.loads(text)
    assert [r["id"] for r in data["runs"]] == [1, 2, 3] and data["runs"][0]["passed"] is True
    assert RunList.designs_from_json(text) == {ids[k]: c for k, c in designs.items()}
    runs.remove(2)
    assert runs.ids() == [1, 3] and runs.add(run_test("step_m30_0", "pd")) == 4
    with pytest.raises(KeyError, match="no run 2"):
        runs[2]


def test_every_controller_kind_runs_a_test():
    for kind in ("flc", "flc-linear", "pid", "pd", "pid2dof", "lqr", "manual", "pid,pd"):
        run = run_test("step_m30_0", kind, duration=3.0)
        assert len(run.results) == len(get_test("step_m30_0").specs) and run.elapsed_s > 0


# ---------------------------------------------------------------------------- the docs
DOCS = __import__("pathlib").Path(__file__).resolve().parents[1] / "docs" / "studio.md"


def test_the_studio_docs_name_every_key_metric_fault_and_test():
    from uotcs_core.experiments.studio.faults import FAULT_KINDS
    from uotcs_core.experiments.studio.files import FAULT_KEYS, TEST_KEYS
    from uotcs_core.experiments.studio.specs import SPEC_KEYS, SPEC_METRICS

    text = DOCS.read_text(encoding="utf-8")

    def leaves(keys):
        for name, key in keys.items():
            yield name
            if key.sub and name not in ("params", "initial", "saturation", "friction"):  # the lessons' tables
                yield from leaves(key.sub)

    for name in (
        *leaves(TEST_KEYS),
        *SPEC_KEYS,
        *SPEC_METRICS,
        *FAULT_KINDS,
        *STANDARD_TESTS,
        *(k for ks in FAULT_KEYS.values() for k in ks),
    ):
        assert any(f in text for f in (f"`{name}`", f"`[{name}]`", f"`[[{name}]]`", f"`[rig.{name}]`")), name
    assert "never** run code sent from a browser" in text


def test_the_docs_example_test_file_loads_and_runs():
    import re

    text = DOCS.read_text(encoding="utf-8")
    example = re.search(r"<!-- test example -->\s*```toml\n(.*?)```", text, re.S).group(1)
    test = parse_test(example, "my_test.toml", "my_test")
    assert [e.kind for e in test.events()] == ["step", "ramp", "disturbance", "thrust_loss"]
    assert test.plant.actuators.rotor_tau_s == 0.08 and len(test.specs) == 3
    assert run_test(test, "flc").passed


def test_the_docs_tables_show_todays_numbers():
    text = DOCS.read_text(encoding="utf-8")
    rows = {
        line.split("|")[2].strip(" `"): line
        for line in text.splitlines()
        if line.startswith("| 1 |") or line.startswith("| 2 |") or line.startswith("| 3 |")
    }
    for kind in ("flc", "pid", "lqr"):
        run = run_test("step_m30_0", kind)
        m = run.event_metrics[0]["elevation"]
        assert f"{m['overshoot_pct']:.3g} %" in rows[kind] and f"{m['settling_time_s']:.3g} s" in rows[kind], kind
        assert f"{run.run_metrics['motors']['peak_thrust_N']:.3g} N" in rows[kind]
        assert ("**FAIL**" in rows[kind]) == (not run.passed)
    from uotcs_core.experiments.studio.analysis import analyze

    table = {
        line.split("|")[1].strip(" `").split("`")[0]: line
        for line in text.splitlines()
        if line.startswith("| `flc` (twin)") or line.startswith("| `pid` |") or line.startswith("| `lqr` |")
    }
    for kind in ("flc", "pid", "lqr"):
        a = analyze("step_m30_0", kind)
        for loop in ("elevation", "pitch"):
            assert f"{a.loops[loop].phase_deg:.1f}° at {a.loops[loop].w_phase:.3g} rad/s" in table[kind], (kind, loop)
        slowest = a.pole_rows()[0]
        assert f"{slowest[0].real:.3g}".replace("-", "−") in table[kind]


def test_the_studio_facade_and_json_with_an_open_limit():
    from uotcs_core.experiments import studio

    assert studio.run_test is run_test and studio.STANDARD_TESTS is STANDARD_TESTS
    runs = studio.RunList()
    runs.add(run_test("step_m30_0", "flc", duration=3.0, specs=[Spec("settling_time_s", max=math.inf)]))
    data = json.loads(runs.to_json())
    assert data["runs"][0]["specs"][0]["max"] is None and data["runs"][0]["specs"][0]["passed"] is True


def test_the_benchmark_prints_its_lines(capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_studio.py"
    spec = importlib.util.spec_from_file_location("bench_studio", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    bench.main(["--repeats", "1", "--kinds", "pid"])
    out = capsys.readouterr().out
    assert "load average before:" in out and "load average after:" in out
    assert "  paper pid " in out and "  bench pid " in out and "s per 60 s" in out


def test_one_name_one_answer_the_paper_figure_and_the_manoeuvre_for_a_design_are_named_apart():
    """`uotcs run fig11` a1 (the paper's FLC, anti-windup off) and the Studio's test of that
    manoeuvre (your design, anti-windup on by default) gave 8.86 s and 6.74 s under one name."""
    from dataclasses import replace

    from uotcs_core.control import ControllerConfig
    from uotcs_core.experiments.scenarios import get_scenario, run_curve
    from uotcs_core.experiments.studio.run import anti_windup_words

    with pytest.raises(ValueError, match=r"fig11 is a paper figure: `uotcs run fig11`.*step_m30_0"):
        get_test("fig11")
    sc = get_scenario("fig11")
    paper = run_curve(sc, sc.curve("a1")).metrics["elevation"].settling_time_s
    same = run_test("step_m30_0", replace(ControllerConfig("flc", "flc"), anti_windup=False))
    studio = run_test("step_m30_0", "flc")
    assert same.event_metrics[0]["elevation"]["settling_time_s"] == pytest.approx(paper, abs=0.02)
    assert studio.event_metrics[0]["elevation"]["settling_time_s"] < paper - 1.0  # anti-windup on: the other answer
    assert anti_windup_words(studio.design) == "anti-windup on" and anti_windup_words(same.design) == "anti-windup off"


def test_a_rig_table_the_bench_refuses_is_a_lesson_error_naming_it(monkeypatch):
    """studio_files._plant raised a NameError (an undefined name, found by ruff's F821) where
    a LessonError naming the [rig] table was meant."""
    from uotcs_core.experiments.studio import files as studio_files
    from uotcs_core.experiments.lessons.schema import LessonError

    def refuse(table, source):
        raise ValueError("friction must be 3 numbers from 0 to 0.5 N m s/rad, got [9]")

    monkeypatch.setattr(studio_files, "bench_of", refuse)
    with pytest.raises(LessonError, match="friction must be 3 numbers"):
        studio_files._plant("mine.toml", "bench", {"rotor_tau_s": 0.08})


def test_the_studio_packages_api_is_its_api_module_loaded_at_first_use():
    import uotcs_core.experiments.studio as pkg
    from uotcs_core.experiments.studio import api

    assert all(getattr(pkg, name) is getattr(api, name) for name in pkg.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        _ = pkg.nothing_here
