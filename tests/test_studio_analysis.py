"""Linear analysis of the studio's loops, checked against python-control (built here
independently from the same gains) and against the nonlinear simulation of a small step."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy import signal

from uotcs_core.control import ControllerConfig, build_controller
from uotcs_core.control.flc import LinearSurface
from uotcs_core.control.lqr import lqr_gain
from uotcs_core.experiments.studio.analysis import analyze, margins, operating_point
from uotcs_core.experiments.studio.run import run_test
from uotcs_core.experiments.studio.tests import SetpointChange, StudioTest, get_test
from uotcs_core.model.equilibrium import trim_thrust
from uotcs_core.model.linearization import linearize

W = np.logspace(-2, 2, 37)


def _channels(test):
    """The rig's decoupled elevation and pitch channels from c = (Ff+Fb)/2 and d = (Fb−Ff)/2,
    as python-control systems (ε, ε̇) and (θ, θ̇)."""
    rig = test.rig()
    e, p = (math.radians(v) for v in operating_point(test))
    F0 = max(0.0, trim_thrust(rig, e, p))
    A, B = linearize(rig, np.array([0, e, p, 0, 0, 0.0]), np.array([F0, F0]), friction=test.total_friction())
    B = B @ np.array([[1.0, -1.0], [1.0, 1.0]])
    # at zero pitch the two channels do not touch each other (the analysis relies on nothing of the kind)
    assert np.max(np.abs(A[np.ix_([1, 4], [2, 5])])) < 1e-12 and np.max(np.abs(A[np.ix_([2, 5], [1, 4])])) < 1e-12
    assert abs(B[4, 1]) < 1e-12 and abs(B[5, 0]) < 1e-12
    ge = control.ss(A[np.ix_([1, 4], [1, 4])], B[[1, 4], :1], [[1, 0]], 0)
    gp = control.ss(A[np.ix_([2, 5], [2, 5])], B[[2, 5], 1:], [[1, 0]], 0)
    return ge, gp


def _pid_tf(axis):
    s = control.tf("s")
    C = axis.kp + axis.kd * s / (axis.tf * s + 1)
    return C + axis.ki / s if axis.ki > 0 else C


def _flc_tf(axis):
    s = control.tf("s")
    twin = axis.rulebase if isinstance(axis.rulebase, LinearSurface) else LinearSurface(axis.rulebase)
    return axis.scale * axis.ko * (1 + axis.ki / s) * (twin.a * axis.ke + twin.b * axis.kde * s)


def _resp(sys, w):
    return np.asarray(control.frequency_response(sys, w).complex).reshape(-1)


def _control_margins(L):
    """python-control's margins, without the "phase crossovers" it reports at the rig's
    undamped poles on the jω axis (|L| = ∞ there, GM ≈ 1e-16: not a margin), then its own
    choice: the gain margin closest to 1, the phase margin smallest in size."""
    GM, PM, _, W180, WC, _ = control.stability_margins(L, returnall=True)
    ok = GM > 1e-9
    GM, W180 = GM[ok], W180[ok]
    k = int(np.argmin(np.abs(np.log(GM)))) if len(GM) else None
    j = int(np.argmin(np.abs(PM))) if len(PM) else None
    return (
        GM[k] if k is not None else math.inf,
        PM[j] if j is not None else math.inf,
        W180[k] if k is not None else math.nan,
        WC[j] if j is not None else math.nan,
    )


def _check_against_control(analysis, loops):
    """Our loops and margins against python-control's, and the closed-loop poles."""
    poles = []
    for name, L in loops.items():
        ours = analysis.bode[name]
        w = W
        mine = np.polyval(analysis.loop_tf[name][0], 1j * w) / np.polyval(analysis.loop_tf[name][1], 1j * w)
        np.testing.assert_allclose(mine, _resp(L, w), rtol=1e-6)
        gm, pm, wg, wp = _control_margins(L)
        m = analysis.loops[name]
        assert m.gain == pytest.approx(gm, rel=1e-5) and m.phase_deg == pytest.approx(pm, abs=1e-4)
        if math.isfinite(gm):
            assert m.w_gain == pytest.approx(wg, rel=1e-5)
        assert m.w_phase == pytest.approx(wp, rel=1e-5)
        poles += list(control.feedback(L, 1).poles())
        assert ours[0][0] == pytest.approx(1e-3)
    np.testing.assert_allclose(np.sort_complex(np.array(poles)), np.sort_complex(analysis.poles), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("kind", ["pid", "pd", "pid2dof"])
def test_pid_loops_are_the_textbook_loops(kind):
    test = get_test("step_m30_0")
    ctrl = build_controller(test.rig(), ControllerConfig(kind, kind), saturation=test.saturation)
    ge, gp = _channels(test)
    share = ctrl.mixer.share
    loops = {
        "elevation": control.minreal(share * _pid_tf(ctrl.elevation) * control.tf(ge), verbose=False),
        "pitch": control.minreal(share * _pid_tf(ctrl.pitch) * control.tf(gp), verbose=False),
    }
    _check_against_control(analyze(test, kind), loops)


@pytest.mark.parametrize("kind", ["flc", "flc-linear"])
def test_the_flc_is_analysed_through_its_linear_twin(kind):
    test = get_test("step_m30_0")
    ctrl = build_controller(test.rig(), ControllerConfig(kind, kind), saturation=test.saturation)
    ge, gp = _channels(test)
    loops = {
        "elevation": control.minreal(0.5 * _flc_tf(ctrl.elevation) * control.tf(ge), verbose=False),
        "pitch": control.minreal(0.5 * _flc_tf(ctrl.pitch) * control.tf(gp), verbose=False),
    }
    a = analyze(test, kind)
    _check_against_control(a, loops)
    if kind == "flc":  # where the twin stops being the FLC
        text = " ".join(a.notes)
        assert "elevation FLC = its linear twin within 10 % for |e| <= 3.21°" in text
        assert "the test's first 30° step is beyond it" in text and "[0, 0.5] N" in text


def test_flc_and_flc_linear_have_the_same_analysis():
    a, b = analyze("step_m30_0", "flc"), analyze("step_m30_0", "flc-linear")
    np.testing.assert_array_equal(a.poles, b.poles)
    assert a.loops == b.loops


def test_lqr_poles_are_its_designs_own_and_its_loops_match_an_independent_build():
    test = get_test("step_m30_0")
    rig = test.rig()
    e = math.radians(operating_point(test)[0])
    ctrl = build_controller(rig, ControllerConfig("lqr", "lqr"))
    K, F0 = lqr_gain(rig, e, ctrl.gains[0], travel=False)
    A, B = linearize(rig, np.array([0, e, 0, 0, 0, 0.0]), np.array([F0, F0]))
    keep = [1, 2, 4, 5]
    Aa = np.zeros((6, 6))
    Aa[:4, :4] = A[np.ix_(keep, keep)]
    Aa[4, 0] = Aa[5, 1] = 1.0
    Ba = np.vstack([B[keep], np.zeros((2, 2))])
    a = analyze(test, "lqr")
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Aa - Ba @ K)), np.sort_complex(a.poles), rtol=1e-9)
    # the loop at the collective, the differential closed: built with python-control
    plant = control.ss(A[np.ix_(keep, keep)], B[keep] @ np.array([[1.0, -1.0], [1.0, 1.0]]), np.eye(4), 0)
    integ = control.ss(np.zeros((2, 2)), np.array([[1, 0, 0, 0], [0, 1, 0, 0.0]]), np.eye(2), 0)
    to_cd = np.array([[0.5, 0.5], [-0.5, 0.5]])
    Kx, Kz = to_cd @ K[:, :4], to_cd @ K[:, 4:]
    ctl = control.parallel(control.ss([], [], [], Kx), Kz * integ)  # x -> (c, d) = K x + Kz ∫(ε, θ)
    Lmat = control.series(plant, ctl)  # (c, d) in -> controller's (c, d) out; u = −that
    Lw = np.asarray(control.frequency_response(Lmat, W).complex)  # (2, 2, n)
    for j, name in enumerate(("elevation", "pitch")):
        o = 1 - j
        Lj = Lw[j, j] - Lw[j, o] * Lw[o, j] / (1 + Lw[o, o])
        num, den = a.loop_tf[name]
        np.testing.assert_allclose(np.polyval(num, 1j * W) / np.polyval(den, 1j * W), Lj, rtol=1e-6)
        gm, pm, wg, wp = _control_margins(control.tf(num, den))
        assert a.loops[name].gain == pytest.approx(gm, rel=1e-5) and a.loops[name].phase_deg == pytest.approx(
            pm, abs=1e-4
        )
        assert a.loops[name].w_phase == pytest.approx(wp, rel=1e-5)


@pytest.mark.parametrize(
    "kind", ["pid", "flc", "flc-linear", "lqr", "pid2dof", ControllerConfig("pid", "pd", feedforward=True)]
)
def test_the_linear_closed_loop_predicts_a_small_step_of_the_nonlinear_rig(kind):
    step = 0.2  # deg: inside the FLC twin's range
    test = StudioTest(
        "small",
        "small step",
        duration_s=16.0,
        initial=(0.0, 0.0, 0.0),
        held=True,
        stops=None,
        changes=(SetpointChange("elevation", 1.0, step), SetpointChange("pitch", 1.0, step)),
        specs=(),
    )
    run = run_test(test, kind)
    a = analyze(test, kind)
    t = run.trajectory.t
    after = t >= 1.0 - 1e-9
    for j, name in ((1, "elevation"), (2, "pitch")):
        num, den = a.closed_tf[name]
        _, y_lin = signal.step(signal.TransferFunction(num, den), T=t[after] - 1.0)
        y_sim = np.degrees(run.trajectory.x[after, j]) - np.degrees(run.trajectory.x[0, j])
        error = np.max(np.abs(y_sim - step * y_lin)) / step
        if kind == "flc" and name == "pitch":
            # the pitch rules are a cone at the origin, not the twin's plane: the note says so
            assert error > 0.1 and any("pitch FLC near zero" in n for n in a.notes)
        else:
            assert error < 0.03, (kind, name, error)


def test_pid2dof_has_the_pid_loops_but_another_setpoint_path():
    a, b = analyze("step_m30_0", "pid"), analyze("step_m30_0", "pid2dof")
    np.testing.assert_allclose(np.sort_complex(a.poles), np.sort_complex(b.poles), rtol=1e-9)
    assert a.loops["elevation"].phase_deg == pytest.approx(b.loops["elevation"].phase_deg, abs=1e-9)
    ta, tb = a.bode["elevation"][2], b.bode["elevation"][2]
    assert np.max(np.abs(ta - tb)) > 0.1


def test_margins_agree_with_python_control_on_loops_with_several_crossings():
    s = control.tf("s")
    for L in (
        4 / (s * (s + 1) * (s + 2)),
        0.5 * (s + 0.3) ** 2 / (s**3 * (0.05 * s + 1)),
        10 * (s + 1) / (s * (0.2 * s**2 + 1)),
        3 * (2 * s + 1) / (s**2 + 0.2 * s + 4),
    ):
        num, den = L.num[0][0], L.den[0][0]
        m = margins(num, den)
        gm, pm, wg, wp = _control_margins(L)
        assert m.gain == pytest.approx(gm, rel=1e-6) and m.phase_deg == pytest.approx(pm, abs=1e-5), L


def test_every_kind_and_plant_can_be_analysed():
    for kind in ("flc", "flc-linear", "pid", "pd", "pid2dof", "lqr", "pid,pd"):
        a = analyze("step_m30_0", kind)
        assert a.stable and set(a.loops) == {"elevation", "pitch"}
        assert all(0 <= z <= 1 for _, _, z in a.pole_rows())
        assert any("ω" in n for n in a.notes)
    manual = analyze("step_m30_0", "manual")
    assert not manual.stable and np.allclose(manual.poles.real, 0.0)
    assert "NOT stable" in "\n".join(manual.lines())
    paper, bench = analyze("step_m30_0", "pid"), analyze("step_m30_0", "pid", plant="bench")
    assert len(bench.poles) == len(paper.poles) + 4  # two rotor lags, the rate filters of ε and θ
    assert bench.loops["pitch"].phase_deg < paper.loops["pitch"].phase_deg
    assert any(abs(p + 1 / 0.05) < 10 for p in bench.poles)
    for kind in ("flc", "pid", "lqr"):
        travel = analyze("travel90", kind)
        assert travel.stable and len(travel.poles) > len(paper.poles) - 3
    with pytest.raises(ValueError, match="needs a built-in controller kind"):
        analyze("step_m30_0", int)  # a class: a student's own controller


def test_each_fast_pole_is_named_by_the_state_it_belongs_to():
    """Participation factors (unit-free) name a pole's state: the PID's two fast poles are
    its derivative filters, the bench's fastest are the sensor's rate filters and its
    rotor lags (near −1/τ = −20 1/s); the slow poles of the rig's motion are shared by
    several states and stay unnamed. The s-plane lists the fast ones by these names."""
    pid = analyze("step_m30_0", "pid")
    assert len(pid.origins) == len(pid.poles)
    fast = {o: p for p, o in zip(pid.poles, pid.origins) if p.real < -20}
    assert set(fast) == {"elevation derivative filter", "pitch derivative filter"}
    slowest = min(pid.poles, key=abs)
    assert pid.origins[list(pid.poles).index(slowest)] == ""
    bench = analyze("step_m30_0", "pid", plant="bench")
    names = set(bench.origins)
    assert {"sensor's elevation-rate filter", "sensor's pitch-rate filter"} <= names
    lag = [p for p, o in zip(bench.poles, bench.origins) if o.startswith("rotor lag")]
    assert lag and all(abs(p + 1 / 0.05) < 10 for p in lag)
    manual = analyze("step_m30_0", "manual")  # undamped: no pole in a state of its own
    assert len(manual.origins) == len(manual.poles)


def test_the_printed_table():
    lines = analyze("step_m30_0", "pid").lines()
    assert lines[0].startswith("step_m30_0: pid on the paper rig, linearised at elevation 0°")
    assert any("ωn [rad/s]" in l for l in lines) and any(l.strip().startswith("elevation gain margin") for l in lines)
    assert sum("phase margin" in l for l in lines) == 2


def test_the_analysis_as_data_for_the_ui():
    import json

    a = analyze("step_m30_0", "pid")
    d = json.loads(json.dumps(a.to_dict(), allow_nan=False))
    assert d["stable"] and len(d["poles"]) == len(a.pole_rows()) and d["margins"]["elevation"]["gain"] is None
    assert d["margins"]["pitch"]["phase_deg"] == pytest.approx(a.loops["pitch"].phase_deg)
    b = a.bode_db("elevation")
    w, L, T = a.bode["elevation"]
    assert b["w_rad_s"] == w.tolist() and b["loop_db"][0] == pytest.approx(20 * np.log10(abs(L[0])))
    assert b["closed_db"][0] == pytest.approx(0.0, abs=1e-3)  # integral action: T(0) = 1
    travel = analyze("travel90", "pid").bode_db("pitch")
    assert set(travel["closed_db"]) == {None}  # no pitch setpoint under travel control


# (a travel "flc" loop flies the fuzzy rules even under flc-linear: left out, as the pitch FLC above)
@pytest.mark.parametrize("kind", ["pid", ControllerConfig("flc-linear", "flc-linear", travel="pid"), "lqr"])
def test_the_travel_cascade_predicts_a_small_travel_step(kind):
    step = 1.0  # deg: the cascade's ±15° pitch limit stays far
    test = StudioTest(
        "turn",
        "small turn",
        duration_s=40.0,
        initial=(0.0, 0.0, 0.0),
        held=True,
        stops=None,
        changes=(SetpointChange("travel", 1.0, step),),
        specs=(),
    )
    run = run_test(test, kind)
    a = analyze(test, kind)
    t = run.trajectory.t
    after = t >= 1.0 - 1e-9
    _, y_lin = signal.step(signal.TransferFunction(*a.closed_tf["travel"]), T=t[after] - 1.0)
    y_sim = np.degrees(run.trajectory.x[after, 0])
    assert y_sim[-1] == pytest.approx(step, rel=0.05)
    assert np.max(np.abs(y_sim - step * y_lin)) < 0.03 * step, kind


def test_a_voltage_map_enters_the_loop_by_its_slope_at_the_trim_command():
    from uotcs_core.model.bench import Actuators, Plant

    a = Actuators(thrust_curve=1.0)
    paper, mapped = analyze("step_m30_0", "pid"), analyze("step_m30_0", "pid", plant=Plant("map", "", a))
    k = a.slope(a.command_for(paper.thrust_N))
    assert k == pytest.approx(2 * (paper.thrust_N / 0.5) ** 0.5)  # quadratic: 2·s at s = √(F0/Fmax)
    for loop in ("elevation", "pitch"):
        w, L, _ = paper.bode[loop]
        w2, L2, _ = mapped.bode[loop]
        np.testing.assert_allclose(w2, w)
        np.testing.assert_allclose(L2, k * L, rtol=1e-9)  # the loop gain, scaled by the slope
    assert any("voltage→thrust map" in n for n in mapped.notes)
