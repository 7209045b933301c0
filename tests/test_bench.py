"""The bench rig (issue 10): rotor lag, dead zone, encoders and the rate a bench estimates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uotcs_core import Params
from uotcs_core.control import ControllerConfig, build_controller
from uotcs_core.experiments import fairfight as ff
from uotcs_core.model.bench import PLANTS, Actuators, Sensors, plant
from uotcs_core.simulation import Saturation, simulate

X0 = [0.0, math.radians(-30.0), 0.0]
REF = (math.nan, 0.0, math.radians(5.0))


def test_the_rotor_lag_is_first_order_with_its_time_constant():
    a = Actuators(rotor_tau_s=0.05).start([0.0, 0.0])
    dt, n = 0.001, 50  # one time constant
    mean = [a.step(np.array([0.2, 0.1]), dt) for _ in range(n)]
    assert a.thrust == pytest.approx(np.array([0.2, 0.1]) * (1 - math.exp(-1)), rel=1e-12)
    # the mean over a step lies between the thrust at its ends
    assert 0.0 < mean[0][0] < 0.2 * (1 - math.exp(-dt / 0.05))


def test_the_dead_zone_gives_no_thrust_below_it():
    a = Actuators(dead_zone_N=0.02).start([0.0, 0.0])
    assert a.step(np.array([0.019, 0.03]), 0.002).tolist() == [0.0, 0.03]


def test_encoders_quantise_and_the_rate_is_a_filtered_difference():
    s = Sensors(counts_per_rev=(8192, 4096, 4096), rate_filter_s=0.0).start()
    step = 2 * math.pi / 4096
    seen = s.measure(np.array([0.0, 0.3 * step, 1.6 * step, 0, 0, 0]), 0.01)
    assert seen[:3].tolist() == [0.0, 0.0, 2 * step]
    assert seen[3:].tolist() == [0.0, 0.0, 0.0]  # the first sample has nothing to difference
    w = 0.5  # rad/s, a steady turn
    for k in range(1, 200):
        seen = s.measure(np.array([0.0, w * k * 0.01, 0.0, 0.0, 0.0, 0.0]), 0.01)
    assert seen[4] == pytest.approx(w, abs=step / 0.01)  # one count per sample at most


@pytest.mark.parametrize("bad", [{"rotor_tau_s": -0.1}, {"rotor_tau_s": float("nan")}, {"dead_zone_N": 2.0}])
def test_bad_actuators_are_refused_naming_the_field(bad):
    with pytest.raises(ValueError, match=f"actuators.{next(iter(bad))}"):
        Actuators(**bad)


def test_bad_sensors_are_refused():
    with pytest.raises(ValueError, match="counts_per_rev"):
        Sensors(counts_per_rev=(4096, -1, 4096))
    with pytest.raises(ValueError, match="unknown plant 'lab'; allowed: paper, bench"):
        plant("lab")


def test_the_paper_plant_is_the_ideal_rig_bit_for_bit():
    p, sat = Params(), Saturation()
    a = simulate(p, X0, 5.0, controller=build_controller(p), reference=REF, saturation=sat)
    b = simulate(
        p,
        X0,
        5.0,
        controller=build_controller(p),
        reference=REF,
        saturation=sat,
        actuators=PLANTS["paper"].actuators,
        sensors=PLANTS["paper"].sensors,
    )
    assert np.array_equal(a.x, b.x)


def test_the_bench_changes_the_run_and_a_batch_equals_single_runs():
    bench, p, sat = PLANTS["bench"], Params(), Saturation()
    configs = [ControllerConfig("flc", "flc"), ControllerConfig("pid", "pid")]
    T = 5.0
    batch = [
        ff.batch_closed_loop(p, c, np.array([*X0, 0, 0, 0]), np.array(REF), T, saturation=sat, plant=bench)
        for c in configs
    ]
    for c, run in zip(configs, batch):
        single = simulate(
            p,
            X0,
            T,
            controller=build_controller(p, c, saturation=sat),
            reference=REF,
            saturation=sat,
            actuators=bench.actuators,
            sensors=bench.sensors,
        )
        assert np.array_equal(run.x[0], single.x[::5])
        ideal = simulate(p, X0, T, controller=build_controller(p, c, saturation=sat), reference=REF, saturation=sat)
        assert np.max(np.abs(single.x[:, 1] - ideal.x[:, 1])) > math.radians(0.05)


# ------------------------------------------------------------------ voltage → thrust map
def test_the_voltage_map_meets_the_calibration_at_its_ends_and_sags_between():
    quad, mixed = Actuators(thrust_curve=1.0, full_scale_N=0.5), Actuators(thrust_curve=0.4, full_scale_N=0.5)
    np.testing.assert_allclose(quad.target([0.0, 0.25, 0.5]), [0.0, 0.125, 0.5])  # half voltage: a quarter
    np.testing.assert_allclose(mixed.target(0.25), 0.5 * (0.6 * 0.5 + 0.4 * 0.25))
    assert Actuators().target(0.3) == 0.3 and Actuators().ideal and not quad.ideal
    assert quad.target(-0.25) == -0.125  # a reversed command pulls the other way
    for a in (quad, mixed):
        for f in (0.0, 0.05, 0.21, 0.5):
            assert a.target(a.command_for(f)) == pytest.approx(f, abs=1e-15)
        h = 1e-6
        assert a.slope(0.2) == pytest.approx((a.target(0.2 + h) - a.target(0.2 - h)) / (2 * h), rel=1e-8)


def test_a_rig_with_the_map_flies_what_the_map_gives_and_the_integral_makes_up_for_it():
    p, sat, LEVEL = Params(), Saturation(), (math.nan, 0.0, 0.0)  # −30° to level, as fig. 11
    a = Actuators(thrust_curve=1.0, full_scale_N=sat.f_max)
    ctrl = build_controller(p, ControllerConfig("pid", "pid"), saturation=sat)
    run = simulate(p, X0, 25.0, controller=ctrl, reference=LEVEL, saturation=sat, actuators=a)
    commanded = sat.apply(run.u_cmd)
    np.testing.assert_array_equal(run.u[:-1], a.target(commanded)[:-1])  # the plant held the map's thrust
    ideal = simulate(
        p,
        X0,
        25.0,
        controller=build_controller(p, ControllerConfig("pid", "pid"), saturation=sat),
        reference=LEVEL,
        saturation=sat,
    )
    assert np.max(np.abs(run.x[:, 1] - ideal.x[:, 1])) > math.radians(0.5)  # the map changes the flight
    assert abs(run.x[-1, 1]) < math.radians(0.05)  # ... and the integral still takes it home:
    assert run.u_cmd[-1, 0] > 3 * run.u[-1, 0]  # it commands 3x the thrust the calibration promises


def test_the_map_travels_through_a_parameter_files_bench_table():
    from uotcs_core.model.bench import Plant, bench_of

    rig = Plant("x", "", Actuators(rotor_tau_s=0.02, thrust_curve=0.7, full_scale_N=0.6))
    back = bench_of(rig.as_table())
    assert back.actuators == rig.actuators
    with pytest.raises(ValueError, match="actuators.thrust_curve must be a number from 0 to 1"):
        bench_of({"thrust_curve": 2.0})


def test_a_rate_filter_without_encoders_filters_from_its_second_sample_in_every_loop():
    """The rate estimate keeps what it is given: the stepper hands it a copy, so the state
    the kernel steps in place cannot alias its history (simulate handed it the live state,
    and the second sample's estimate was the raw rate, unfiltered; the lab's was filtered)."""
    from uotcs_core.stepper import RigState, advance

    sensors = Sensors(rate_filter_s=0.05)
    seen = []

    class Spy:
        period = 0.01

        def reset(self):
            seen.clear()

        def update(self, t, x, ref):
            seen.append(np.array(x))
            return np.array([0.3, 0.1])

    x0 = [0.0, -0.4, 0.1, 0.2, -0.3, 0.5]
    tr = simulate(Params(), x0, 0.05, controller=Spy(), sensors=sensors, saturation=Saturation())
    k = 0.01 / (0.05 + 0.01)
    first, raw = np.array(x0[3:]), tr.x[5, 3:]
    np.testing.assert_allclose(seen[1][3:], first + k * (raw - first), rtol=1e-12)
    assert not np.allclose(seen[1][3:], raw)
    # the same readings through a batch of the stepper (the fair fight's and the lab's way)
    rig = RigState(Params(), [x0, x0], dt=0.002, sensors=sensors, saturation=Saturation())
    readings = []
    for j in range(3):
        readings.append(rig.read(j * 0.01, 0.01))
        rig.hold(np.tile([0.3, 0.1], (2, 1)))
        advance([rig], 5)
    for j in range(3):
        np.testing.assert_array_equal(readings[j][0], seen[j])


def test_a_thrust_asymmetry_reaches_every_loop_through_the_stepper():
    """A plant effect added in one place (``Actuators.target``) is flown by simulate, the
    fair fight's batch, a studio test's [rig] table and the linear analysis alike."""
    from uotcs_core.experiments.studio import analysis as studio_analysis, files as studio_files, run as studio_run
    from uotcs_core.model.bench import Plant, bench_of

    a = Actuators(thrust_asymmetry=0.1)
    assert not a.ideal and np.allclose(a.target([0.2, 0.2]), [0.22, 0.18])
    with pytest.raises(ValueError, match="thrust_asymmetry must be a number from -0.5 to 0.5"):
        Actuators(thrust_asymmetry=0.7)
    # the open loop: equal commands, unequal thrust, so the beam pitches (front up: pitch > 0 turns…)
    even = simulate(Params(), [0, 0, 0], 1.0, inputs=(0.2, 0.2), actuators=Actuators())
    odd = simulate(Params(), [0, 0, 0], 1.0, inputs=(0.2, 0.2), actuators=a)
    assert np.allclose(odd.u[-1], [0.22, 0.18]) and abs(odd.x[-1, 2]) > 10 * abs(even.x[-1, 2]) + 1e-3
    # the fair fight's batch flies it as the scalar run does
    skew = Plant("skew", "a rig whose front motor pulls 10 % more", a)
    cfg = ControllerConfig()
    batch = ff.run_manoeuvre(cfg, plant=skew)
    params, x0, ref, duration = ff.manoeuvre()
    single = simulate(
        params,
        x0,
        duration,
        controller=build_controller(params, cfg),
        reference=ref,
        saturation=Saturation(f_max=0.5),
        actuators=a,
    )
    np.testing.assert_array_equal(batch.x[0], single.x[::5])
    # a parameter file's [bench] table and a test's [rig] carry it
    assert bench_of({"thrust_asymmetry": -0.05}).actuators.thrust_asymmetry == -0.05
    test = studio_files.parse_test(
        'title = "a skewed rig"\nduration_s = 8.0\ninitial = {elevation_deg = -30.0}\n'
        '[[reference]]\naxis = "elevation"\nt_s = 0.0\nto_deg = 0.0\n'
        "[rig]\nthrust_asymmetry = 0.1\n",
        "skew.toml",
        "skew",
    )
    assert test.plant.actuators.thrust_asymmetry == 0.1
    run = studio_run.run_test(test, cfg)
    assert run.trajectory.u[-1, 0] != pytest.approx(run.trajectory.u[-1, 1], rel=1e-3)
    analysis = studio_analysis.analyze(test, cfg)
    assert any("front rotor gives 1.1" in n for n in analysis.notes)
