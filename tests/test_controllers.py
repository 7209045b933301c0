"""Tests for uotcs_core.control: PID/PD, pole placement, mixer, FLC, LQR, travel cascade,
trim feedforward, configuration and gain validation, divergence handling.

Every oracle is rebuilt here independently of the code under test: the rule base is
evaluated directly, the LQR gain comes from python-control on a system rebuilt from
``linearize``, the pole locations from python-control's closed loop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

control = pytest.importorskip("control")  # test-only dependency (python-control)

from uotcs_core import Params  # noqa: E402
from uotcs_core.control import (
    ACTUATOR_SCALE,
    AXIS_KINDS,
    PAPER_GAINS,
    PID,
    PID2DOF,
    TRAVEL_KINDS,
    ControllerConfig,
    FuzzyAxis,
    HelicopterController,
    LQRController,
    ManualAxis,
    Mixer,
    TravelCascade,
    build_controller,
    gain_specs,
)
from uotcs_core.control.flc import rule_base  # noqa: E402
from uotcs_core.control.lqr import LQR_SPECS, lqr_gain  # noqa: E402
from uotcs_core.control.tuning import DEFAULT_OMEGA, pole_placement_pd, pole_placement_pid  # noqa: E402
from uotcs_core.model.equilibrium import counterweight_length, trim_thrust  # noqa: E402
from uotcs_core.control.fuzzy import ELEVATION_CENTERS, MACVICAR_WHELAN, PITCH_CENTERS, RuleBase  # noqa: E402
from uotcs_core.model.linearization import linearize  # noqa: E402
from uotcs_core.metrics import step_metrics  # noqa: E402
from uotcs_core.simulation import Saturation, SimulationDiverged, simulate, simulate_linear  # noqa: E402

P = Params()
DEG = math.radians
NO_REF = math.nan
E30 = DEG(-30.0)
P30 = P.replace(Lw=counterweight_length(P, E30))  # the paper's fig. 11 rig: rests at −30° with the motors off
DT = 0.01


def _rest(elevation=0.0, pitch=0.0):
    return np.array([0.0, elevation, pitch, 0.0, 0.0, 0.0])


class _Recorder:
    """Wraps a controller and records a quantity after every sample (for bounded-state checks)."""

    def __init__(self, controller, probe):
        self.c, self.probe, self.period, self.values = controller, probe, controller.period, []

    def reset(self):
        self.c.reset()
        self.values = []

    def update(self, t, x, ref):
        u = self.c.update(t, x, ref)
        self.values.append(self.probe(self.c))
        return u


# ---------------------------------------------------------------------------------------- PID / PD


def test_pid_setpoint_step_gives_no_derivative_kick():
    pid = PID(kp=1.5, ki=0.5, kd=2.4, tf=0.02)
    pid.update(0.0, 0.0, 0.0, DT)
    pid.track(0.0, DT)
    u = pid.update(1.0, 0.0, 0.0, DT)  # the setpoint jumps by 1 rad, the rig has not moved
    assert u == pytest.approx(pid.kp * 1.0 + pid.integral, abs=1e-12)
    assert abs(u) < 10 * pid.kp  # a derivative on the error would add kd / dt = 240 N


def test_pid_first_rig_command_after_a_step_is_kp_times_error():
    ctrl = build_controller(P30, ControllerConfig("pid", "pid"))
    ctrl.reset()
    Ff, Fb = ctrl.update(0.0, _rest(E30), (NO_REF, 0.0, 0.0))
    kp = gain_specs("pid", "elevation")["kp"].default
    # share ½: each motor gets half the collective kp·e (I = 0 at the first sample)
    assert Ff == pytest.approx(0.5 * kp * DEG(30.0), rel=1e-12)
    assert Fb == pytest.approx(Ff, rel=1e-12)


@pytest.mark.parametrize("tf", [0.1, 0.5])
def test_pid_derivative_filter_is_first_order_with_time_constant_tf(tf):
    pid = PID(kp=0.0, ki=0.0, kd=1.0, tf=tf)
    pid.update(0.0, 0.0, 0.0, DT)  # filter initialised at rate 0
    n = int(round(3 * tf / DT))
    u = np.array([pid.update(0.0, 0.0, 1.0, DT) for _ in range(n)])  # unit step in the measured rate
    t = DT * np.arange(1, n + 1)
    filtered = -u / pid.kd
    assert np.max(np.abs(filtered - (1.0 - np.exp(-t / tf)))) < 0.04  # backward Euler of 1/(tf s + 1)
    k = int(round(tf / DT)) - 1  # at t = tf the output is 1 − 1/e
    assert filtered[k] == pytest.approx(1 - math.exp(-1), abs=0.02)


def test_pid_without_filter_passes_the_rate_through():
    pid = PID(kp=0.0, ki=0.0, kd=2.0, tf=0.0)
    pid.update(0.0, 0.0, 0.0, DT)
    assert pid.update(0.0, 0.0, 1.0, DT) == pytest.approx(-2.0)


def test_pid_back_calculation_follows_aastrom_haegglund():
    pid = PID(kp=1.0, ki=2.0, kd=0.0, tt=0.5)
    u = pid.update(1.0, 0.0, 0.0, DT)  # e = 1
    pid.track(u - 0.3, DT)  # the saturation removed 0.3
    assert pid.integral == pytest.approx(DT * (2.0 * 1.0 - 0.3 / 0.5))


def _pid_climb(anti_windup: bool, f_max: float = 0.102):
    """−30° → 0° on the fig. 11 rig with a motor limit just above the 0° trim (0.098 N):
    the climb saturates for a long time."""
    sat = Saturation(f_max=f_max)
    ctrl = _Recorder(
        build_controller(P30, ControllerConfig("pid", "pid", anti_windup=anti_windup), saturation=sat),
        lambda c: c.elevation.integral,
    )
    traj = simulate(P30, [0.0, E30, 0.0], 40.0, controller=ctrl, reference=(NO_REF, 0.0, 0.0), saturation=sat)
    m = step_metrics(traj.t, np.degrees(traj.x[:, 1]), t_step=0.0, y_final_ref=0.0)
    saturated = np.mean(traj.u[:, 0] >= f_max - 1e-12)
    return m, np.max(np.abs(ctrl.values)), saturated


def test_pid_back_calculation_bounds_the_integral_and_the_overshoot():
    f_max = 0.102
    assert trim_thrust(P30, 0.0) < f_max  # 0° is reachable, barely
    with_aw, i_aw, _ = _pid_climb(True, f_max)
    without, i_free, sat_free = _pid_climb(False, f_max)
    assert sat_free > 0.1  # the run without anti-windup sits at the limit for seconds
    # the largest collective the motors can deliver at share ½ is 2·f_max
    assert i_aw < 1.25 * 2 * f_max < i_free
    assert with_aw.overshoot_pct < without.overshoot_pct - 10.0
    assert with_aw.settling_time_s < without.settling_time_s


def test_pd_has_no_integral():
    specs = gain_specs("pd", "pitch")
    assert "ki" not in specs and "tt" not in specs
    pid = gain_specs("pid", "pitch")
    assert specs["kp"].default == pid["kp"].default and specs["kd"].default == pid["kd"].default
    ctrl = build_controller(P30, ControllerConfig("pid", "pd"))
    pd = ctrl.pitch
    assert pd.ki == 0.0
    for _ in range(100):
        pd.update(0.1, 0.0, 0.0, DT)
        pd.track(0.0, DT)  # even a large saturation mismatch does not create an integral
    assert pd.integral == 0.0
    with pytest.raises(ValueError, match="ki"):
        build_controller(P30, ControllerConfig("pid", "pd", gains={"pitch": {"ki": 1.0}}))


def test_pid_preset_gives_that_command_at_zero_error():
    pid = PID(kp=1.0, ki=0.5, kd=1.0)
    pid.preset(0.3)
    assert pid.update(0.2, 0.2, 0.0, DT) == pytest.approx(0.3)


# ---------------------------------------------------------------------------------- pole placement


@pytest.mark.parametrize("K, T, omega", [(2.56, 2.56, 0.8), (1.0, 0.18, 2.5), (2.95, 2.22, 1.3), (0.87, 0.16, 4.0)])
def test_pole_placement_pid_puts_three_poles_at_minus_omega(K, T, omega):
    g = pole_placement_pid(K, T, omega)
    plant = control.tf([K], [T, 0.0, 1.0])
    # derivative on the measurement: u = (kp + ki/s) e − kd s y; the poles are those of
    # 1 + G (kd s² + kp s + ki) / s, the same as for a PID on the error
    loop = plant * control.tf([g["kd"], g["kp"], g["ki"]], [1.0, 0.0])
    poles = control.poles(control.feedback(loop, 1))
    assert len(poles) == 3
    assert np.max(np.abs(poles + omega)) < 1e-3 * omega  # a triple root: numerically ~ eps^(1/3)
    # and exactly: T s³ + K kd s² + (1 + K kp) s + K ki = T (s + ω)³
    char = [T, K * g["kd"], 1 + K * g["kp"], K * g["ki"]]
    assert np.allclose(char, T * np.poly([-omega] * 3), rtol=1e-12)


@pytest.mark.parametrize("K, T, omega", [(2.56, 2.56, 0.8), (1.0, 0.18, 2.5), (2.95, 2.22, 1.3)])
def test_pole_placement_pd_puts_two_poles_at_minus_omega(K, T, omega):
    g = pole_placement_pd(K, T, omega)
    loop = control.tf([K], [T, 0.0, 1.0]) * control.tf([g["kd"], g["kp"]], [1.0])
    poles = control.poles(control.feedback(loop, 1))
    assert np.max(np.abs(poles + omega)) < 1e-5 * omega


def test_default_pid_places_the_poles_on_the_rigs_linear_elevation_model():
    """The default elevation PID, on the linearised rig at −30° (independent of ``channels``)."""
    A, B = linearize(P30, _rest(E30), np.zeros(2))
    idx = [1, 4]  # elevation and its rate decouple from pitch and travel at zero pitch
    b_e = 0.5 * (B[idx, 0] + B[idx, 1])  # collective u_e at share ½
    g = {k: s.default for k, s in gain_specs("pid", "elevation").items()}
    # state (ε, ε̇, z = ∫e) with r = 0: u = −kp ε + ki z − kd ε̇, ż = −ε
    Acl = np.zeros((3, 3))
    Acl[:2, :2] = A[np.ix_(idx, idx)]
    Acl[:2, :] += np.outer(b_e, [-g["kp"], -g["kd"], g["ki"]])
    Acl[2, 0] = -1.0
    poles = np.linalg.eigvals(Acl)
    omega = DEFAULT_OMEGA["elevation"]
    assert np.max(np.abs(poles + omega)) < 0.02 * omega


def test_pole_placement_rejects_bad_plants():
    for K, T, w in [(0.0, 1.0, 1.0), (1.0, -1.0, 1.0), (1.0, 1.0, math.nan)]:
        with pytest.raises(ValueError, match="positive finite"):
            pole_placement_pid(K, T, w)


# -------------------------------------------------------------------------------------------- mixer


@pytest.mark.parametrize("share", [0.5, 1.0])
def test_mixer_round_trip(share):
    mixer = Mixer(share)
    for u_e, u_p in [(0.3, 0.05), (-0.1, 0.2), (0.0, -0.4)]:
        assert mixer.unmix(*mixer.mix(u_e, u_p)) == pytest.approx((u_e, u_p))


def test_mixer_share_half_delivers_the_controller_outputs():
    Ff, Fb = Mixer(0.5).mix(0.3, 0.08)
    assert Ff + Fb == pytest.approx(0.3)
    assert Fb - Ff == pytest.approx(0.08)  # positive pitch needs Fb > Ff


def test_mixer_share_one_doubles_the_collective():
    Ff, Fb = Mixer(1.0).mix(0.3, 0.08)
    assert Ff + Fb == pytest.approx(0.6)
    assert Fb - Ff == pytest.approx(0.16)


@pytest.mark.parametrize("share", [0.0, -0.5, 2.5, math.nan, math.inf])
def test_mixer_rejects_bad_share(share):
    with pytest.raises(ValueError, match="share"):
        Mixer(share)
    with pytest.raises(ValueError, match="share"):
        build_controller(P, ControllerConfig(share=share))


# ---------------------------------------------------------------------------------------------- FLC


def test_one_global_actuator_scale():
    assert ACTUATOR_SCALE == 0.18
    ctrl = build_controller(P, ControllerConfig("flc", "flc"))
    assert ctrl.elevation.scale == ctrl.pitch.scale == 0.18
    for axis in ("elevation", "pitch"):
        specs = gain_specs("flc", axis)
        assert {k: specs[k].default for k in ("ke", "kde", "ko")} == PAPER_GAINS[axis]
        assert specs["ki"].default == 0.5


@pytest.mark.parametrize("axis, centers", [("elevation", ELEVATION_CENTERS), ("pitch", PITCH_CENTERS)])
def test_flc_output_is_S_ko_times_U_plus_ki_integral_of_U(axis, centers):
    g = PAPER_GAINS[axis]
    rb = RuleBase(MACVICAR_WHELAN, centers)  # the oracle's own rule base
    flc = FuzzyAxis(rule_base(axis), g["ke"], g["kde"], g["ko"], ki=0.5, anti_windup=True)
    rng = np.random.default_rng(7)
    integral = 0.0
    for _ in range(200):
        ref, y, y_rate = rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(-2.0, 2.0)  # rad, rad/s
        U = rb.evaluate(g["ke"] * (ref - y), g["kde"] * (-y_rate))  # e in rad, ė = −ẏ in rad/s
        expected = 0.18 * g["ko"] * (U + 0.5 * integral)
        u = flc.update(ref, y, y_rate, DT)
        assert u == pytest.approx(expected, rel=1e-12, abs=1e-15)
        flc.track(u, DT)  # nothing clipped: the fuzzy output is integrated
        integral += DT * U
    assert flc.integral == pytest.approx(integral, rel=1e-12)


def test_flc_works_in_radians_not_degrees():
    g = PAPER_GAINS["elevation"]
    flc = FuzzyAxis(rule_base("elevation"), g["ke"], g["kde"], g["ko"])
    rb = RuleBase(MACVICAR_WHELAN, ELEVATION_CENTERS)
    u = flc.update(DEG(10.0), 0.0, 0.0, DT)
    assert u == pytest.approx(0.18 * g["ko"] * rb.evaluate(g["ke"] * DEG(10.0), 0.0))
    assert u < 0.18 * g["ko"] * rb.evaluate(1.0, 0.0) - 0.5  # 10° read as 10 would saturate the input


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_flc_anti_windup_stops_only_when_clipped_in_the_integrating_direction(sign):
    g = PAPER_GAINS["elevation"]
    flc = FuzzyAxis(rule_base("elevation"), g["ke"], g["kde"], g["ko"], anti_windup=True)
    u = flc.update(sign * 0.3, 0.0, 0.0, DT)
    U = flc.surface(sign * 0.3, 0.0)
    assert np.sign(U) == sign
    flc.track(u - sign * 0.1, DT)  # clipped in the direction the integral grows: frozen
    assert flc.integral == 0.0
    flc.track(u + sign * 0.1, DT)  # clipped the other way (e.g. the zero lower limit): integrates
    assert flc.integral == pytest.approx(DT * U)
    flc.track(u, DT)  # not clipped
    assert flc.integral == pytest.approx(2 * DT * U)

    free = FuzzyAxis(rule_base("elevation"), g["ke"], g["kde"], g["ko"], anti_windup=False)
    u = free.update(sign * 0.3, 0.0, 0.0, DT)
    free.track(u - sign * 0.1, DT)
    assert free.integral == pytest.approx(DT * U)


def test_flc_preset_gives_that_command_at_zero_error():
    g = PAPER_GAINS["elevation"]
    flc = FuzzyAxis(rule_base("elevation"), g["ke"], g["kde"], g["ko"])
    flc.preset(0.09)
    assert flc.update(0.1, 0.1, 0.0, DT) == pytest.approx(0.09)


@pytest.mark.parametrize("kind", ["flc", "pid"])
def test_initial_thrust_is_held_by_the_first_command(kind):
    F0 = trim_thrust(P, 0.0)
    for share in (0.5, 1.0):
        ctrl = build_controller(P, ControllerConfig(kind, kind, share=share), initial_thrust=F0)
        ctrl.reset()
        assert ctrl.update(0.0, _rest(), (NO_REF, 0.0, 0.0)) == pytest.approx([F0, F0], rel=1e-12)


# ---------------------------------------------------------------------------------------------- LQR


def _augmented(params, elevation, g, travel):
    """(Aa, Ba, Q, R) rebuilt from the linearisation, as lqr.py documents it."""
    F0 = max(0.0, trim_thrust(params, elevation))
    A, B = linearize(params, _rest(elevation), np.array([F0, F0]))
    keep = [0, 1, 2, 3, 4, 5] if travel else [1, 2, 4, 5]
    integrated = [1, 2] + ([0] if travel else [])
    n, m = len(keep), len(integrated)
    Aa = np.zeros((n + m, n + m))
    Aa[:n, :n] = A[np.ix_(keep, keep)]
    for row, state in enumerate(integrated):
        Aa[n + row, keep.index(state)] = 1.0
    Ba = np.vstack([B[keep], np.zeros((m, 2))])
    weight = {0: g["q_travel"], 1: g["q_angle"], 2: g["q_angle"], 3: g["q_rate"], 4: g["q_rate"], 5: g["q_rate"]}
    Q = np.diag([weight[k] for k in keep] + [g["q_int"]] * m)
    R = g["r"] * np.eye(2)
    return Aa, Ba, Q, R, F0


@pytest.mark.parametrize("params", [P, P30], ids=["default_Lw", "balanced_at_-30"])
@pytest.mark.parametrize(
    "elevation_deg, overrides",
    [(0.0, {}), (-10.0, {"q_angle": 200.0, "r": 10.0}), (15.0, {"q_rate": 5.0, "q_int": 1.0})],
)
def test_lqr_gain_matches_python_control_and_is_stabilising(params, elevation_deg, overrides):
    g = {k: s.default for k, s in LQR_SPECS.items()} | overrides
    e = DEG(elevation_deg)
    K, F0 = lqr_gain(params, e, overrides, travel=False)
    Aa, Ba, Q, R, F0_ref = _augmented(params, e, g, travel=False)
    K_ref, _, _ = control.lqr(Aa, Ba, Q, R)
    assert F0 == pytest.approx(F0_ref)
    assert np.allclose(K, K_ref, rtol=1e-6, atol=1e-8)
    assert np.max(np.linalg.eigvals(Aa - Ba @ K).real) < -1e-3


def test_lqr_with_travel_reaches_a_travel_setpoint():
    F0 = trim_thrust(P, 0.0)
    K, _ = lqr_gain(P, 0.0, {}, travel=True)  # level hover: the lab's default operating point
    assert np.all(np.isfinite(K))
    ctrl = build_controller(P, ControllerConfig("lqr", "lqr", travel="lqr"), initial_thrust=F0)
    traj = simulate(P, [0.0, 0.0, 0.0], 40.0, controller=ctrl, reference=(DEG(30.0), 0.0, 0.0))
    m = step_metrics(traj.t, np.degrees(traj.x[:, 0]), t_step=0.0, y_final_ref=30.0)
    assert m.settling_time_s < 30.0
    assert abs(m.steady_state_error) < 0.1
    assert abs(np.degrees(traj.x[-1, 1])) < 0.1


def _lqr_step(plant, design):
    ctrl = build_controller(design, ControllerConfig("lqr", "lqr"))
    traj = simulate(plant, [0.0, E30, 0.0], 30.0, controller=ctrl, reference=(NO_REF, 0.0, 0.0))
    m = step_metrics(traj.t, np.degrees(traj.x[:, 1]), t_step=0.0, y_final_ref=0.0)
    return m, traj, ctrl


def test_lqr_nonlinear_step_settles_without_steady_state_error():
    m, traj, _ = _lqr_step(P30, P30)
    assert m.settling_time_s < 15.0
    assert abs(m.steady_state_error) < 0.02  # deg
    assert abs(np.degrees(traj.x[-1, 2])) < 0.02


def test_lqr_integral_removes_a_model_error():
    plant = P30.replace(Lw=P30.Lw - 0.002)  # the real counterweight sits 2 mm closer: the 0° trim is 1.6x
    m, _, ctrl = _lqr_step(plant, P30)
    assert m.settling_time_s < 15.0
    assert abs(m.steady_state_error) < 0.02
    assert abs(ctrl.z[0]) > 0.1  # the elevation integral carries the missing trim

    class Proportional(LQRController):  # the same law with the integral frozen at zero
        def update(self, t, x, ref):
            u = super().update(t, x, ref)
            self.z[:] = 0.0
            return u

    prop = Proportional(P30, travel=False, saturation=Saturation(f_max=0.5))
    traj = simulate(plant, [0.0, E30, 0.0], 30.0, controller=prop, reference=(NO_REF, 0.0, 0.0))
    assert abs(np.degrees(traj.x[-1, 1])) > 0.2  # without it a visible offset stays


def test_lqr_integral_removes_a_larger_model_error():
    plant = P30.replace(Lw=P30.Lw - 0.005)  # the 0° trim is 2.6x the design's: still well inside 0.5 N
    assert trim_thrust(plant, 0.0) < 0.5
    m, _, _ = _lqr_step(plant, P30)
    assert abs(m.steady_state_error) < 0.05


# ---------------------------------------------------------------------------------- travel cascade


def test_travel_cascade_sign_and_limit():
    limit = DEG(15.0)
    cascade = TravelCascade(PID(kp=1.0, ki=0.0, kd=0.0, tf=0.0), limit)
    # Q_λ = −Laf cos ε sin θ ΣF: to travel toward +λ the rotors tilt to negative pitch
    assert cascade.pitch_reference(DEG(5.0), 0.0, 0.0, DT) == pytest.approx(-DEG(5.0))
    assert cascade.pitch_reference(DEG(60.0), 0.0, 0.0, DT) == pytest.approx(-limit)
    assert cascade.pitch_reference(-DEG(60.0), 0.0, 0.0, DT) == pytest.approx(limit)
    with pytest.raises(ValueError, match="pitch_limit"):
        TravelCascade(PID(1.0), DEG(95.0))


def test_travel_cascade_sign_on_the_plant():
    """The sign the cascade relies on: negative pitch with thrust drives travel positive."""
    F = 0.2
    traj = simulate(P, [0.0, 0.0, DEG(-10.0)], 0.5, inputs=(F, F))
    assert traj.x[-1, 0] > 0.0


def test_travel_step_reaches_the_setpoint():
    F0 = trim_thrust(P, 0.0)
    ctrl = _Recorder(
        build_controller(P, ControllerConfig("pid", "pid", travel="pid"), initial_thrust=F0), lambda c: c.pitch_ref
    )
    traj = simulate(P, [0.0, 0.0, 0.0], 40.0, controller=ctrl, reference=(DEG(30.0), 0.0, NO_REF))
    m = step_metrics(traj.t, np.degrees(traj.x[:, 0]), t_step=0.0, y_final_ref=30.0)
    assert m.settling_time_s < 30.0
    assert abs(m.steady_state_error) < 0.1
    assert np.max(np.abs(ctrl.values)) <= DEG(15.0) + 1e-12  # the pitch setpoint respects ±15°
    assert min(ctrl.values) == pytest.approx(-DEG(15.0))  # and starts at the negative limit
    assert abs(np.degrees(traj.x[-1, 1])) < 0.1  # elevation back at level


# ------------------------------------------------------------------------------------- feedforward


@pytest.mark.parametrize("kind", ["flc", "pid"])
@pytest.mark.parametrize("elevation_deg", [0.0, 10.0])
def test_feedforward_first_command_at_zero_error_is_the_trim(kind, elevation_deg):
    e = DEG(elevation_deg)
    ctrl = build_controller(P, ControllerConfig(kind, kind, feedforward=True))
    ctrl.reset()
    F = trim_thrust(P, e)
    assert F > 0
    assert ctrl.update(0.0, _rest(e), (NO_REF, e, 0.0)) == pytest.approx([F, F], rel=1e-12)
    plain = build_controller(P, ControllerConfig(kind, kind))
    plain.reset()
    assert plain.update(0.0, _rest(e), (NO_REF, e, 0.0)) == pytest.approx([0.0, 0.0], abs=1e-12)


@pytest.mark.parametrize("kind", ["flc", "pid"])
def test_feedforward_with_initial_thrust_holds_the_thrust(kind):
    F0 = trim_thrust(P, 0.0)
    ctrl = build_controller(P, ControllerConfig(kind, kind, feedforward=True), initial_thrust=F0)
    ctrl.reset()
    assert ctrl.update(0.0, _rest(), (NO_REF, 0.0, 0.0)) == pytest.approx([F0, F0], rel=1e-9)


# --------------------------------------------------------------------------- configuration, gains


@pytest.mark.parametrize("field", ["elevation", "pitch"])
def test_unknown_axis_kind_lists_the_valid_ones(field):
    with pytest.raises(ValueError, match=f"unknown {field} controller 'nope'") as info:
        ControllerConfig(**{field: "nope"})
    for kind in AXIS_KINDS:
        assert kind in str(info.value)


def test_unknown_travel_kind_lists_the_valid_ones():
    with pytest.raises(ValueError) as info:
        ControllerConfig(travel="pd")
    for kind in TRAVEL_KINDS:
        assert repr(kind) in str(info.value)


def test_gain_specs_unknown_kind_and_axis():
    with pytest.raises(ValueError, match="valid") as info:
        gain_specs("nope")
    assert all(k in str(info.value) for k in AXIS_KINDS)
    with pytest.raises(ValueError, match="unknown axis"):
        gain_specs("pid", "yaw")


@pytest.mark.parametrize("elevation, pitch", [("lqr", "flc"), ("pid", "lqr")])
def test_lqr_only_for_both_axes(elevation, pitch):
    with pytest.raises(ValueError, match="both elevation and pitch"):
        ControllerConfig(elevation, pitch)
    with pytest.raises(ValueError, match="lqr"):
        ControllerConfig("pid", "pid", travel="lqr")


@pytest.mark.parametrize(
    "value, why",
    [(math.nan, "finite"), (math.inf, "finite"), (-1.0, "out of range"), (1e6, "out of range"), ("3", "number")],
)
def test_bad_gain_value_names_the_gain(value, why):
    with pytest.raises(ValueError, match=f"elevation pid gain kp.*{why}"):
        build_controller(P, ControllerConfig("pid", "pid", gains={"elevation": {"kp": value}}))


@pytest.mark.parametrize("kind, axis, gain", [("flc", "pitch", "ko"), ("pd", "pitch", "kd"), ("pid", "travel", "kd")])
def test_bad_gain_value_names_axis_kind_and_gain(kind, axis, gain):
    cfg = {
        "flc": ControllerConfig("flc", "flc"),
        "pd": ControllerConfig("pid", "pd"),
        "pid": ControllerConfig("flc", "flc", travel="pid"),
    }[kind]
    cfg = ControllerConfig(cfg.elevation, cfg.pitch, travel=cfg.travel, gains={axis: {gain: math.nan}})
    with pytest.raises(ValueError, match=f"{axis} {kind} gain {gain} must be finite"):
        build_controller(P, cfg)


def test_lqr_bad_weight_is_refused():
    with pytest.raises(ValueError, match="lqr gain r .*out of range"):
        build_controller(P, ControllerConfig("lqr", "lqr", gains={"lqr": {"r": 0.0}}))


def test_unknown_gain_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown gain") as info:
        build_controller(P, ControllerConfig("flc", "flc", gains={"elevation": {"kp": 1.0}}))
    for name in ("ke", "kde", "ko", "ki"):
        assert repr(name) in str(info.value)
    with pytest.raises(ValueError, match="unknown gain group"):
        ControllerConfig(gains={"yaw": {}})


def test_gain_specs_are_copies_with_consistent_ranges():
    for kind in ("flc", "pid", "pd"):
        for axis in ("elevation", "pitch"):
            specs = gain_specs(kind, axis)
            for name, s in specs.items():
                assert s.lo <= s.default <= s.hi, (kind, axis, name)
            specs.clear()
            assert gain_specs(kind, axis)  # the cached table is not mutated through the copy


def test_overrides_reach_the_controller():
    ctrl = build_controller(P, ControllerConfig("pid", "flc", gains={"elevation": {"kp": 3.0}, "pitch": {"ko": 5.0}}))
    assert ctrl.elevation.kp == 3.0 and ctrl.pitch.ko == 5.0
    assert ctrl.pitch.ke == PAPER_GAINS["pitch"]["ke"]


# ------------------------------------------------------------------------------------- divergence


class _PositiveFeedback:
    """An axis controller that pushes away from the setpoint (huge negative gains, which
    the gain tables refuse, written by hand)."""

    def reset(self):
        pass

    def update(self, ref, y, y_rate, dt):
        return 50.0 * (y - ref) + 50.0 * y_rate

    def track(self, u, dt):
        pass


def test_unstable_controller_ends_with_simulation_diverged():
    sat = Saturation(enabled=False)
    ctrl = HelicopterController(ManualAxis(0.2), _PositiveFeedback(), saturation=sat)
    with pytest.raises(SimulationDiverged, match=r"diverged at t = \d+\.\d+ s"):
        simulate(P, [0.0, 0.0, 0.01], 30.0, controller=ctrl, reference=(NO_REF, 0.0, 0.0), saturation=sat)


def test_unstable_controller_on_the_linear_model_ends_with_simulation_diverged():
    A, B = linearize(P30, _rest(E30), np.zeros(2))
    ctrl = HelicopterController(_PositiveFeedback(), _PositiveFeedback(), saturation=Saturation(enabled=False))
    with pytest.raises(SimulationDiverged, match="diverged at t = "):
        simulate_linear(
            A,
            B,
            _rest(E30),
            np.zeros(2),
            _rest(E30) + [0, 0.01, 0, 0, 0, 0],
            60.0,
            controller=ctrl,
            reference=(NO_REF, E30, 0.0),
        )


def test_huge_negative_gains_are_refused_before_running():
    with pytest.raises(ValueError, match="out of range"):
        PID(kp=-1e3)
    with pytest.raises(ValueError, match="out of range"):
        FuzzyAxis(rule_base("elevation"), 0.5, 0.64, -1e3)


def test_config_accepts_a_custom_rule_table_and_refuses_a_bad_one():
    from uotcs_core.control.fuzzy import MACVICAR_WHELAN

    table = tuple(tuple(int(v) for v in row) for row in MACVICAR_WHELAN)
    cfg = ControllerConfig(rule_table=table)
    assert cfg == ControllerConfig(rule_table=table)
    with pytest.raises(ValueError, match="unknown rule table 'mw'"):
        ControllerConfig(rule_table="mw")
    with pytest.raises(ValueError, match="7x7 integers in -1..6"):
        ControllerConfig(rule_table=((0,) * 7,) * 6)


@pytest.mark.parametrize(
    "config",
    [
        ControllerConfig("flc", "flc"),
        ControllerConfig("pid", "pd"),
        ControllerConfig("pd", "flc", share=1.0),
        ControllerConfig("flc", "flc", travel="flc", feedforward=True),
        ControllerConfig("pid", "pid", travel="pid"),
        ControllerConfig("lqr", "lqr"),
        ControllerConfig("lqr", "lqr", travel="lqr"),
        ControllerConfig("flc-linear", "pid2dof"),
        ControllerConfig("pid2dof", "flc-linear", travel="pid"),
    ],
    ids=lambda c: f"{c.elevation}-{c.pitch}-{c.travel}{'-ff' if c.feedforward else ''}",
)
def test_n_rows_equal_n_single_controllers_bit_for_bit(config):
    """One law, written once: the rows of a batch controller are the scalar controllers."""
    import dataclasses

    rng = np.random.default_rng(7)
    rigs = [Params(), Params().replace(mc=2.9), Params().replace(Lw=0.21)]
    if config.elevation == "lqr":
        gains = [{"lqr": {"r": r}} for r in (30.0, 10.0, 60.0)]
    else:
        scale = {"flc": "ke", "flc-linear": "ke", "pid": "kp", "pd": "kp", "pid2dof": "kp"}
        gains = [
            {
                axis: {scale[kind]: v * gain_specs(kind, axis)[scale[kind]].default}
                for axis, kind in (("elevation", config.elevation), ("pitch", config.pitch))
            }
            for v in (1.0, 0.7, 1.3)
        ]
    configs = [dataclasses.replace(config, gains=g, anti_windup=k != 1) for k, g in enumerate(gains)]
    held = np.array([0.0, 0.12, 0.2])
    batch = build_controller(rigs, configs, initial_thrust=held)
    singles = [build_controller(p, c, initial_thrust=h) for p, c, h in zip(rigs, configs, held)]
    ref = np.array([0.3, 0.0, math.radians(5.0)])
    x = np.zeros((3, 6))
    x[:, 1] = math.radians(-30.0)
    for k in range(300):
        x = x + rng.normal(0.0, 0.01, x.shape)  # any trajectory will do: the laws see the same states
        rows = batch.update(k * 0.01, x, ref)
        for i, c in enumerate(singles):
            assert np.array_equal(rows[i], c.update(k * 0.01, x[i], ref)), (k, i)


# -- the FLC's linear twins (issue 10): flc-linear and the 2-DOF PID ---------------------------


def test_the_linear_twin_is_the_fuzzy_surfaces_slope_at_the_origin():
    from uotcs_core.control import LinearSurface

    for axis in ("elevation", "pitch"):
        rb = rule_base(axis)
        twin = LinearSurface(rb)
        for e, de in ((1e-5, 0.0), (0.0, 1e-5), (-2e-5, 1e-5)):
            assert twin.evaluate(e, de) == pytest.approx(rb.evaluate(e, de), rel=1e-2)
        assert twin.evaluate(0.9, 0.9) != pytest.approx(rb.evaluate(0.9, 0.9), rel=0.05)  # the rules bend it


def test_a_table_that_jumps_at_the_origin_has_no_linear_twin():
    with pytest.raises(ValueError, match="no slope at the origin"):
        build_controller(Params(), ControllerConfig("flc-linear", "flc-linear", rule_table="paper"))


def test_pid2dof_with_b_1_c_0_is_the_pid_bit_for_bit():
    import dataclasses

    specs = gain_specs("pid2dof", "elevation")
    plain = build_controller(Params(), ControllerConfig("pid", "pid"))
    gains = {a: {"b": 1.0, "c": 0.0} for a in ("elevation", "pitch")}
    twin = build_controller(Params(), dataclasses.replace(ControllerConfig("pid2dof", "pid2dof"), gains=gains))
    assert specs["b"].default == 0.5 and specs["kp"].default == gain_specs("pid", "elevation")["kp"].default
    rng = np.random.default_rng(3)
    x = np.array([0.0, math.radians(-30.0), 0.0, 0.0, 0.0, 0.0])
    for k in range(200):
        x = x + rng.normal(0.0, 0.01, 6)
        ref = np.array([np.nan, 0.0 if k < 100 else 0.2, 0.05])
        assert np.array_equal(plain.update(k * 0.01, x, ref), twin.update(k * 0.01, x, ref))


def test_pid2dof_does_not_depend_on_where_zero_degrees_is():
    a = PID2DOF(1.5, 0.5, 2.4, b=0.5, c=0.3)
    b = PID2DOF(1.5, 0.5, 2.4, b=0.5, c=0.3)
    shift = 0.4
    for k in range(50):
        y, r = -0.5 + 0.01 * k, 0.0 if k < 10 else 0.1
        ua = a.update(r, y, 0.01, DT)
        ub = b.update(r + shift, y + shift, 0.01, DT)
        assert ua == pytest.approx(ub, abs=1e-12)
        a.track(ua, DT)
        b.track(ub, DT)


def test_setpoint_weight_halves_the_proportional_kick():
    full, half = PID2DOF(2.0, 0.0, 0.0, b=1.0), PID2DOF(2.0, 0.0, 0.0, b=0.5)
    assert full.update(0.0, -0.5, 0.0, DT) == pytest.approx(1.0)
    assert half.update(0.0, -0.5, 0.0, DT) == pytest.approx(0.5)
