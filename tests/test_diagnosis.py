"""Fault diagnosis (issue 27): the health monitor (``experiments.diagnosis``) and ``uotcs diagnose``.

The monitor sees what a rig logs: encoder readings and commanded thrusts. It is checked

* against the model, independently of any fault: on exact angles its residual is the
  model's rounding; on a bench log without noise it stays inside the bound the encoder's
  quantisation gives; a known torque pulse comes back as itself, through the known filters;
* on every Studio fault on the bench plant, with angle noise in the loop (0.5 counts):
  detected, isolated (component and kind) and sized within the tolerances below;
* on fault-free runs (several tests, both controllers, pushes included): nothing reported;
* through the command line: a CSV written by ``simulate``, a rig's log, bad inputs.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from _cli import run_uotcs
from uotcs_core.experiments import diagnosis as dg
from uotcs_core.experiments.studio.run import run_test
from uotcs_core.experiments.studio.tests import get_test
from uotcs_core.simulation import disturbance_torques

NOISE = 0.5  # counts (standard deviation) of angle noise before the encoders, in the loop

_runs: dict = {}


def flown(name, controller, duration=None, noise=NOISE, seed=1):
    """A bench run of a studio test and its log, flown once per session."""
    key = (name, controller, duration, noise, seed)
    if key not in _runs:
        _runs[key] = dg.fly(name, controller, plant="bench", noise_counts=noise, seed=seed, duration=duration)
    return _runs[key]


# ---------------------------------------------------------------------------- every Studio fault
# (test, controller, duration [s], alarm within [s after onset], onset error [s], size tolerance)
FAULTS = [
    ("fault_rotor_loss", "flc", 12.0, 0.5, 0.1, 2.0),  # %
    ("fault_rotor_fade", "pid", 14.0, 1.5, 0.3, 2.0),  # % (the 45 % reached at 14 s)
    ("fault_travel_friction", "pid", 12.0, 5.0, None, 0.005),  # N m s/rad; on from 0 s, the travel moves at 1 s
    ("fault_encoder_bias", "flc", 10.0, 1.0, 0.02, 0.1),  # deg
    ("fault_encoder_stuck", "pid", 14.0, 4.0, 0.2, 0.15),  # deg; seen once the setpoint steps at 8 s
]


@pytest.mark.parametrize("name, controller, duration, alarm_s, onset_s, size_tol", FAULTS, ids=[f[0] for f in FAULTS])
def test_every_studio_fault_is_detected_isolated_and_sized(name, controller, duration, alarm_s, onset_s, size_tol):
    traj, log = flown(name, controller, duration)
    test = get_test(name)
    report = dg.diagnose(log, dg.Model.of_test(test, "bench"))
    (expected,) = dg.expected_faults(test, traj)
    result = dg.score(report, [expected])
    (row,) = result["rows"]
    assert row["found"], (expected, report.lines())
    assert not result["false_alarms"], report.lines()
    fault = row["fault"]
    assert 0.0 <= row["alarm_delay_s"] <= alarm_s, fault
    assert row["isolation_delay_s"] <= alarm_s + dg.FIT_S + 0.01, fault
    if onset_s is not None:
        assert abs(row["onset_error_s"]) <= onset_s, fault
    assert abs(row["size_error"]) <= size_tol, (fault, expected)
    line = fault.line()
    assert re.fullmatch(r"fault: [a-z ]+ at \d+\.\d\d s, size -?[\d.]+ \S+( \S+)*", line), line


def test_the_two_rotors_are_told_apart_by_the_sign_of_pitch():
    """The same loss on the other rotor: the elevation residual is the same, pitch's opposite."""
    from dataclasses import replace

    from uotcs_core.experiments.studio.faults import ThrustLoss

    test = replace(get_test("fault_rotor_loss"), name="back_loss", faults=(ThrustLoss("back", 0.3, 5.0),))
    traj, log = dg.fly(test, "pid", noise_counts=NOISE, seed=4, duration=10.0)
    report = dg.diagnose(log, dg.Model.of_test(test, "bench"))
    assert [(f.component, f.kind) for f in report.faults] == [("back rotor", "thrust loss")], report.lines()
    assert abs(report.faults[0].size - 30.0) < 2.0
    front = dg.diagnose(flown("fault_rotor_loss", "flc", 12.0)[1], dg.Model.of_test(test, "bench"))
    k = np.searchsorted(log.t, 7.0)
    r_back, r_front = report.residuals.rf[k], front.residuals.rf[k]
    assert np.sign(r_back[1]) == np.sign(r_front[1]) == -1  # both rotors lift: less thrust pulls elevation down
    assert np.sign(r_back[2]) == -np.sign(r_front[2])


# ---------------------------------------------------------------------------- no false alarm
CLEAN = [("step_m30_0", "flc"), ("takeoff", "pid"), ("disturbance", "flc"), ("step_m15_20", "pid")]


@pytest.mark.parametrize("name, controller", CLEAN, ids=[f"{n}-{c}" for n, c in CLEAN])
def test_no_false_alarm_on_fault_free_runs(name, controller):
    traj, log = flown(name, controller)
    report = dg.diagnose(log, dg.Model.of_test(name, "bench"))
    assert report.lines() == ["no fault detected"], report.lines()
    if name == "disturbance":  # the pushes are seen, and passed as transients
        seen = {(axis, round(t)) for axis, t, _ in report.disturbances}
        assert {("elevation", 5), ("pitch", 15)} <= seen, report.disturbances


def test_thresholds_match_the_fault_free_statistics():
    """The thresholds' sigma is what fault-free runs give (the calibration's runs were
    others), the residual is Gaussian enough for Rice's formula at 3 sigma, and the design
    is under 0.01 alarms per hour."""
    th = dg.Thresholds()
    logs = []
    for name, controller in CLEAN:
        _, log = flown(name, controller)
        test = get_test(name)
        logs.append((log, dg.Model.of_test(test, "bench"), [(p.t_s, p.t_s + p.duration_s + 5.0) for p in test.pulses]))
    calibrated, stats = dg.calibrate(logs)
    assert np.all(np.abs(np.log(np.array(calibrated.sigma) / th.sigma)) < math.log(1.5)), calibrated.sigma
    _, stats = dg.calibrate(logs, sigma=th.sigma)
    expected = stats.designed_rate(3.0) * stats.hours
    assert 0.4 * expected <= stats.crossings[3.0] <= 2.5 * expected, (stats.crossings, expected)
    assert stats.crossings[th.h] == 0 and stats.peak < th.h
    assert stats.designed_rate(th.h) < 0.01
    assert stats.jump_peak_counts < th.jump_counts


# ---------------------------------------------------------------------------- the observer against the model
def _exact(name, controller, plant):
    run = run_test(name, controller, plant=plant)
    model = dg.Model.of_test(name, plant)
    log = dg.trajectory_log(run.trajectory)
    return (
        run.trajectory,
        model,
        dg.residuals(model, log.t, log.q, log.u_cmd),
        dg._stop_valid(model, log.t, log.q, log.t[1] - log.t[0]),
    )


@pytest.mark.parametrize("name, controller, plant", [("takeoff", "pid", "paper"), ("step_m30_0", "pid", "bench")])
def test_on_exact_angles_the_fault_free_residual_is_rounding(name, controller, plant):
    """A simulate trajectory (true angles, 2 ms, the thrust through saturation, dead zone
    and lag as modelled): what is left is the integration's rounding, 1e-4 of the noise."""
    _, _, res, valid = _exact(name, controller, plant)
    assert np.abs(res.rf[valid]).max() < 1e-7
    assert np.abs(res.r[valid]).max() < 1e-7


@pytest.mark.parametrize("plant", ["paper", "bench"])
def test_a_torque_pulse_comes_back_as_itself(plant):
    """The disturbance test's pulses (-0.1 N m on elevation for 0.5 s, +0.02 N m on pitch
    for 0.2 s), on exact angles: r is the pulse through K/(s + K), to 1e-5 of its size."""
    traj, model, res, _ = _exact("disturbance", "pid", plant)
    torque = np.zeros((len(traj.t), 3))
    torque[1:] = disturbance_torques(get_test("disturbance").disturbance(), traj.t[:-1])  # row k: interval k-1 -> k
    expected = res.filtered(torque, observer_only=True)
    assert np.abs(expected[:, 1]).max() > 0.06 and np.abs(expected[:, 2]).max() > 0.006
    assert np.abs(res.r - expected).max() < 1e-5 * 0.1
    assert np.abs(res.rf - res.filtered(torque)).max() < 1e-5 * 0.1
    on = (traj.t > 5.25) & (traj.t < 5.5)  # the plateau of the elevation pulse (the observer has settled 0.4 of it)
    assert np.all(res.r[on, 1] < -0.03)


def test_on_the_bench_log_the_pulse_is_found_within_the_noise():
    """The same pulses on the bench's log (10 ms, encoders, noise): rf is the filtered pulse
    within 6 sigma plus 2 % of the pulse."""
    traj, log = flown("disturbance", "flc")
    model = dg.Model.of_test("disturbance", "bench")
    res = dg.residuals(model, log.t, log.q, log.u_cmd)
    every = int(round((log.t[1] - log.t[0]) / (traj.t[1] - traj.t[0])))
    tau = disturbance_torques(get_test("disturbance").disturbance(), traj.t[:-1]).reshape(-1, every, 3).mean(axis=1)
    torque = np.zeros((len(log.t), 3))
    torque[1:] = tau[: len(log.t) - 1]
    expected = res.filtered(torque)
    sigma = np.array(dg.Thresholds().sigma)
    tol = 6 * sigma + 0.02 * np.abs(expected).max(axis=0)
    assert np.all(np.abs(res.rf - expected)[log.t > dg.WARMUP_S] <= tol)


def test_on_a_quantised_log_the_residual_stays_in_the_quantisation_bound():
    """No noise: the bench's encoders only. The residual is linear in the reading errors,
    so |rf_j| <= sum_i ||g_ji||_1 * step_i / 2 with g the response of rf_j to an error on
    reading i (measured on the log itself) and step_i the encoder's count."""
    traj, log = flown("step_m30_0", "pid", noise=0.0)
    model = dg.Model.of_test("step_m30_0", "bench")
    res = dg.residuals(model, log.t, log.q, log.u_cmd)
    G = np.zeros((3, 3))
    k0, eps = 1000, 1e-7
    for i in range(3):
        q = log.q.copy()
        q[k0, i] += eps
        G[:, i] = np.abs(dg.residuals(model, log.t, q, log.u_cmd).rf - res.rf).sum(axis=0) / eps
    step = 2 * np.pi / np.array(dg.Thresholds().counts_per_rev, dtype=float)  # the bench's encoders
    bound = G @ (step / 2)
    valid = dg._stop_valid(model, log.t, log.q, log.t[1] - log.t[0])
    assert np.all(np.abs(res.rf[valid]).max(axis=0) <= bound), (np.abs(res.rf[valid]).max(axis=0), bound)
    assert np.abs(res.rf[valid, 1]).max() > 0.1 * bound[1]  # the bound is not vacuous: the step does count
    assert dg.diagnose(log, model).lines() == ["no fault detected"]


def test_the_log_is_what_the_controller_saw():
    """``fly``'s log: the readings (noise, fault, encoders) and commands the loop had, exactly."""

    class Spy:
        period = 0.01
        seen: list = []

        def reset(self):
            Spy.seen.clear()

        def update(self, t, x, ref):
            Spy.seen.append((float(t), np.array(x[:3]), 0.05 + 0.01 * math.sin(t)))
            return (Spy.seen[-1][2], Spy.seen[-1][2])

    traj, log = dg.fly("fault_encoder_bias", Spy, noise_counts=NOISE, seed=3, duration=6.0)
    assert len(Spy.seen) == len(log.t)
    assert np.array_equal(np.array([s[1] for s in Spy.seen]), log.q)
    assert np.array_equal(np.array([s[2] for s in Spy.seen]), log.u_cmd[:, 0])
    k = np.searchsorted(log.t, 5.5)  # the bias is in the readings, not in the rig
    assert abs(math.degrees(log.q[k, 1] - traj.x[k * 5, 1]) - 2.0) < 0.2


def test_the_residual_is_array_native():
    """Logs stacked on a leading axis give each log's residual (one call, many rigs)."""
    model = dg.Model.of_test("step_m30_0", "bench")
    logs = [flown("step_m30_0", "flc")[1], flown("step_m15_20", "pid")[1]]
    models = [dg.Model.of_test("step_m30_0", "bench")] * 2  # one model: the rows differ by their logs
    both = dg.residuals(model, logs[0].t, np.stack([g.q for g in logs]), np.stack([g.u_cmd for g in logs]))
    for i, g in enumerate(logs):
        one = dg.residuals(models[i], g.t, g.q, g.u_cmd)
        assert np.allclose(both.rf[i], one.rf, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- the command line
LINE = re.compile(r"fault: (?P<what>[a-z ]+) at (?P<t>[\d.]+) s, size (?P<size>-?[\d.]+) (?P<unit>.+)")


def test_cli_on_a_csv_written_by_simulate(tmp_path):
    run = run_test("fault_rotor_loss", "pid")  # the test's own rig (paper): simulate's trajectory
    path = run.trajectory.to_csv(tmp_path / "loss.csv", every=5)
    for extra in ((), ("--test", "fault_rotor_loss"), ("--plant", "paper")):
        res = run_uotcs("diagnose", str(path), *extra)
        assert res.returncode == 0, res.stderr
        (line,) = res.stdout.strip().splitlines()
        m = LINE.fullmatch(line)
        assert m and m["what"] == "front rotor thrust loss" and m["unit"] == "%", line
        assert abs(float(m["t"]) - 5.0) <= 0.1 and abs(float(m["size"]) - 30.0) <= 1.0, line
    clean = run_test("step_m30_0", "pid").trajectory.to_csv(tmp_path / "clean.csv")
    res = run_uotcs("diagnose", str(clean), "--test", "step_m30_0")
    assert (res.returncode, res.stdout) == (0, "no fault detected\n"), res.stderr
    # without the test's counterweight the model is off by gravity: said as a bias, with a hint
    res = run_uotcs("diagnose", str(clean))
    assert res.returncode == 0 and "elevation encoder bias" in res.stdout and "wrong counterweight" in res.stderr


def test_cli_on_a_rig_log_sees_the_encoder(tmp_path):
    """A rig's own log (the encoder readings): the bias the true angles would not show."""
    _, log = flown("fault_encoder_bias", "flc", 10.0)
    path = log.to_csv(tmp_path / "rig.csv")
    res = run_uotcs("diagnose", str(path), "--plant", "bench")
    assert res.returncode == 0, res.stderr
    m = LINE.fullmatch(res.stdout.strip())
    assert m and m["what"] == "elevation encoder bias" and m["unit"] == "deg", res.stdout
    assert abs(float(m["t"]) - 5.0) < 0.02 and abs(float(m["size"]) - 2.0) < 0.1


def _csv(tmp_path, name, header, rows):
    path = tmp_path / name
    path.write_text(",".join(header) + "\n" + "".join(",".join(str(v) for v in r) + "\n" for r in rows))
    return str(path)


@pytest.fixture
def bad(tmp_path):
    cols = ("t_s", "travel_deg", "elevation_deg", "pitch_deg", "Ff_cmd_N", "Fb_cmd_N")
    good = [(round(k * 0.01, 2), 0, 0, 0, 0.045, 0.045) for k in range(600)]
    nan = [list(r) for r in good]
    nan[7][2] = "nan"
    text = [list(r) for r in good]
    text[3][3] = "level"
    uneven = [list(r) for r in good]
    uneven[10][0] = 0.105
    coarse = [(round(k * 0.05, 2), 0, 0, 0, 0.045, 0.045) for k in range(200)]
    (tmp_path / "folder").mkdir()
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81garbage")
    return {
        "missing": str(tmp_path / "none.csv"),
        "folder": str(tmp_path / "folder"),
        "no_commands": _csv(tmp_path, "nocmd.csv", cols[:4], [r[:4] for r in good]),
        "no_travel": _csv(tmp_path, "notravel.csv", cols[:1] + cols[2:], [r[:1] + r[2:] for r in good]),
        "nan": _csv(tmp_path, "nan.csv", cols, nan),
        "text": _csv(tmp_path, "text.csv", cols, text),
        "uneven": _csv(tmp_path, "uneven.csv", cols, uneven),
        "short": _csv(tmp_path, "short.csv", cols, good[:100]),
        "one_row": _csv(tmp_path, "one.csv", cols, good[:1]),
        "coarse": _csv(tmp_path, "coarse.csv", cols, coarse),
        "binary": str(binary),
        "good": _csv(tmp_path, "good.csv", cols, good),
    }


BAD = [
    ("diagnose {missing}", ["RUN.csv", "none.csv", "no such file"]),
    ("diagnose {folder}", ["RUN.csv", "is not a file"]),
    ("diagnose {no_commands}", ["RUN.csv", "no column(s)", "Ff_cmd_N"]),
    ("diagnose {no_travel}", ["RUN.csv", "travel_deg"]),
    ("diagnose {nan}", ["RUN.csv", "must be finite"]),
    ("diagnose {text}", ["RUN.csv", "line 5, column pitch_deg", "'level' is not a number"]),
    ("diagnose {uneven}", ["RUN.csv", "evenly spaced"]),
    ("diagnose {short}", ["RUN.csv", "at least 4 s"]),
    ("diagnose {one_row}", ["RUN.csv", "at least two samples"]),
    ("diagnose {coarse}", ["RUN.csv", "every 50 ms", "20 ms or faster"]),
    ("diagnose {binary}", ["RUN.csv", "binary.csv"]),
    ("diagnose {good} --test nope", ["TEST nope", "unknown test"]),
    ("diagnose {good} --fmax 9", ["--fmax", "9", "allowed 0.05 to 2 N"]),
    ("diagnose {good} --plant lab", ["--plant", "'lab'", "'paper', 'bench'"]),
    ("diagnose", ["required", "RUN.csv"]),
]


@pytest.mark.parametrize("argv, words", BAD, ids=[a for a, _ in BAD])
def test_cli_bad_input_is_one_line_and_exit_2(bad, argv, words):
    res = run_uotcs(*[part.format(**bad) for part in argv.split()])
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert len(lines) == 1 and "Traceback" not in res.stderr + res.stdout, res.stderr
    assert lines[0].startswith("uotcs diagnose: error: "), lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_cli_a_still_rig_has_no_fault_and_every_option_has_help(bad):
    res = run_uotcs("diagnose", bad["good"])
    assert (res.returncode, res.stdout) == (0, "no fault detected\n"), res.stderr
    help_text = run_uotcs("diagnose", "--help")
    assert help_text.returncode == 0
    for option in ("--test", "--plant", "--fmax", "--params", "RUN.csv"):
        assert option in help_text.stdout
