"""Tests for uotcs_core.metrics: hand-computed cases and python-control's step_info."""

import functools
import json
import math

import numpy as np
import pytest

from uotcs_core.metrics import StepMetrics, step_metrics

control = pytest.importorskip("control")

ZETAS = (0.2, 0.5, 0.7, 1.0, 2.0)
WN = 2.0  # rad/s
T = np.linspace(0.0, 30.0, 15001)  # dt = 2 ms, long enough for zeta = 0.2 and 2.0 to settle
DT = T[1] - T[0]


@functools.cache
def _second_order(zeta, gain=1.0):
    sys = control.tf([gain * WN**2], [1.0, 2.0 * zeta * WN, WN**2])
    y = control.step_response(sys, T).outputs
    y.flags.writeable = False  # shared between tests
    return y


# -- hand-computed cases ---------------------------------------------------------------


def test_first_order_rise_settling_and_integrals():
    tau, t_step = 0.5, 1.0
    t = np.linspace(0.0, 10.0, 20001)
    y = np.where(t < t_step, 0.0, 1.0 - np.exp(-(t - t_step) / tau))
    m = step_metrics(t, y, t_step=t_step, y_final_ref=1.0)
    assert m.step_size == 1.0 and m.overshoot_pct == 0.0
    assert m.rise_time_s == pytest.approx(tau * math.log(9.0), abs=1e-5)
    assert m.settling_time_s == pytest.approx(-tau * math.log(0.02), abs=1e-5)
    # 5 % band: -tau ln 0.05
    m5 = step_metrics(t, y, t_step=t_step, y_final_ref=1.0, settling_band=0.05)
    assert m5.settling_time_s == pytest.approx(-tau * math.log(0.05), abs=1e-5)
    span = 9.0
    assert m.iae == pytest.approx(tau * (1 - math.exp(-span / tau)), rel=1e-6)
    assert m.itae == pytest.approx(tau**2, rel=1e-5)  # int t e^{-t/tau} dt, tail negligible
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-7)
    assert m.peak == pytest.approx(1.0, abs=1e-7) and m.peak_time_s == pytest.approx(span)


def test_held_ramp_with_offset_step_time_and_initial_value():
    # y = 5 until t = 2, ramps by 1/s to 15 at t = 12, then holds; setpoint 5 -> 15 at t = 2
    t = np.linspace(0.0, 20.0, 2001)
    y = 5.0 + np.clip(t - 2.0, 0.0, 10.0)
    u = np.full_like(t, 2.0)
    m = step_metrics(t, y, t_step=2.0, y_final_ref=15.0, u=u)
    assert m.step_size == 10.0 and m.overshoot_pct == 0.0
    assert m.rise_time_s == pytest.approx(8.0)  # 6 -> 14
    assert m.settling_time_s == pytest.approx(9.8)  # within 0.2 of 15
    assert m.peak == pytest.approx(15.0) and m.peak_time_s == pytest.approx(10.0)
    assert m.iae == pytest.approx(50.0)
    assert m.itae == pytest.approx(500.0 / 3.0, rel=1e-4)
    assert m.steady_state_error == pytest.approx(0.0)
    assert m.effort == pytest.approx(4.0 * 18.0)  # from t_step only
    # two inputs: the squared inputs add up
    m2 = step_metrics(t, y, t_step=2.0, y_final_ref=15.0, u=np.column_stack([u, -u]))
    assert m2.effort == pytest.approx(8.0 * 18.0)


def test_unheld_ramp_tail_mean_gives_steady_state_error():
    t = np.linspace(0.0, 10.0, 1001)
    m = step_metrics(t, t.copy(), t_step=0.0, y_final_ref=10.0)
    # default tail = min(1 s, 5 % of 10 s) = 0.5 s -> mean of y over [9.5, 10] = 9.75
    assert m.final_value == pytest.approx(9.75) and m.steady_state_error == pytest.approx(0.25)
    assert step_metrics(t, t, t_step=0.0, y_final_ref=10.0, tail=2.0).final_value == pytest.approx(9.0)
    assert step_metrics(t, t, t_step=0.0, y_final_ref=10.0, tail=0.0).final_value == pytest.approx(10.0)


def test_negative_step_mirrors_positive_step():
    t = np.linspace(0.0, 20.0, 2001)
    y = 5.0 + np.clip(t - 2.0, 0.0, 10.0) * (1.0 + 0.3 * np.sin(t))
    up = step_metrics(t, y, t_step=2.0, y_final_ref=15.0)
    down = step_metrics(t, -y, t_step=2.0, y_final_ref=-15.0)
    assert down.step_size == -up.step_size and down.peak == -up.peak
    assert down.steady_state_error == pytest.approx(-up.steady_state_error)
    for name in ("overshoot_pct", "peak_time_s", "rise_time_s", "settling_time_s", "iae", "itae"):
        assert getattr(down, name) == pytest.approx(getattr(up, name)), name


def test_overshoot_is_past_the_target_in_the_step_direction():
    # step down 30 -> 0 deg that dips to -6 deg: 20 % overshoot (below the target)
    t = np.linspace(0.0, 10.0, 10001)
    y = 30.0 * np.exp(-t) - 6.0 * np.sin(np.pi * t / 10.0) ** 8
    m = step_metrics(t, y, t_step=0.0, y_final_ref=0.0)
    assert m.step_size == -30.0
    assert m.peak == pytest.approx(y.min()) and m.peak < 0
    assert m.overshoot_pct == pytest.approx(-100.0 * y.min() / 30.0)
    # an up-step response that stays below its target has no overshoot
    assert step_metrics(t, -y + 30.0, t_step=0.0, y_initial=0.0, y_final_ref=40.0).overshoot_pct == 0.0


def test_never_settling_sine():
    t = np.linspace(0.0, 10.0, 10001)
    m = step_metrics(t, np.sin(t), t_step=0.0, y_final_ref=1.0)  # sin(10) = -0.54
    assert m.settling_time_s == math.inf
    assert m.overshoot_pct == pytest.approx(0.0, abs=1e-6)
    assert m.iae == pytest.approx(9.0 + math.cos(10.0), rel=1e-6)  # int_0^10 (1 - sin t) dt
    never = step_metrics(t, np.sin(t), t_step=0.0, y_final_ref=2.0)  # 90 % = 1.8 never reached
    assert never.rise_time_s == math.inf and never.settling_time_s == math.inf
    d = never.as_dict()
    assert d["rise_time_s"] is None and d["settling_time_s"] is None and d["effort"] is None
    assert isinstance(d["iae"], float)
    json.dumps(d, allow_nan=False)


def test_as_dict_keys_and_frozen():
    t = np.linspace(0.0, 1.0, 11)
    m = step_metrics(t, t, t_step=0.0, y_final_ref=1.0)
    assert isinstance(m, StepMetrics)
    assert list(m.as_dict()) == [
        "overshoot_pct",
        "peak",
        "peak_time_s",
        "rise_time_s",
        "settling_time_s",
        "steady_state_error",
        "iae",
        "itae",
        "effort",
        "final_value",
        "step_size",
        "undershoot_pct",
    ]
    with pytest.raises(AttributeError):
        m.peak = 0.0


# -- python-control comparisons --------------------------------------------------------


def _assert_matches(m, info, peak=None):
    assert m.overshoot_pct == pytest.approx(info["Overshoot"], abs=0.1)
    # step_info reports sample times; ours are interpolated between samples
    assert m.rise_time_s == pytest.approx(info["RiseTime"], abs=2 * DT)
    assert m.settling_time_s == pytest.approx(info["SettlingTime"], abs=2 * DT)
    assert m.peak_time_s == pytest.approx(info["PeakTime"], abs=2 * DT)
    if peak is not None:
        assert abs(m.peak) == pytest.approx(peak, rel=1e-9)


@pytest.mark.parametrize("relative_to", ["reference", "final"])
@pytest.mark.parametrize("zeta", ZETAS)
def test_unit_step_matches_step_info(zeta, relative_to):
    y = _second_order(zeta)
    info = control.step_info(y, T, final_output=1.0)
    m = step_metrics(T, y, t_step=0.0, y_final_ref=1.0, relative_to=relative_to)
    _assert_matches(m, info, info["Peak"])
    if zeta == 0.2:  # textbook overshoot exp(-pi zeta / sqrt(1 - zeta^2))
        assert m.overshoot_pct == pytest.approx(100 * math.exp(-math.pi * 0.2 / math.sqrt(0.96)), abs=0.01)


@pytest.mark.parametrize("zeta", ZETAS)
def test_step_up_to_zero_matches_step_info_on_shifted_data(zeta):
    # -30 -> 0 deg: step_info's band is relative to the final value (0 here), so it can
    # only measure the step after shifting it to start at 0.
    y = -30.0 + 30.0 * _second_order(zeta)
    info = control.step_info(y + 30.0, T, final_output=30.0)
    m = step_metrics(T, y, t_step=0.0, y_final_ref=0.0)
    assert m.step_size == pytest.approx(30.0)
    _assert_matches(m, info)
    assert m.peak == pytest.approx(info["Peak"] - 30.0, abs=1e-9)  # Peak is max |y| of shifted data


@pytest.mark.parametrize("zeta", ZETAS)
def test_step_down_matches_step_info(zeta):
    y = -30.0 * _second_order(zeta)  # 0 -> -30
    info = control.step_info(y, T, final_output=-30.0)
    m = step_metrics(T, y, t_step=0.0, y_final_ref=-30.0)
    assert m.step_size == -30.0
    _assert_matches(m, info, info["Peak"])


def test_relative_to_final_matches_step_info_with_steady_state_error():
    # settles to 0.9 of a unit setpoint (a type-0 loop): step_info measures against 0.9
    y = _second_order(0.5, gain=0.9)
    info = control.step_info(y, T, final_output=0.9)
    final = step_metrics(T, y, t_step=0.0, y_final_ref=1.0, relative_to="final")
    _assert_matches(final, info, info["Peak"])
    ref = step_metrics(T, y, t_step=0.0, y_final_ref=1.0)
    assert ref.steady_state_error == pytest.approx(0.1, abs=1e-6)
    peak = info["Peak"]
    assert ref.overshoot_pct == pytest.approx(max(0.0, 100 * (peak - 1.0)), abs=1e-6)
    assert ref.settling_time_s == math.inf  # 0.9 never gets within 2 % of 1
    assert ref.rise_time_s > final.rise_time_s  # 90 % of 1 is later than 90 % of 0.9


# -- validation ------------------------------------------------------------------------

T5 = np.linspace(0.0, 1.0, 5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(t=T5, y=T5[:4]), "equal length"),
        (dict(t=T5[::-1]), "strictly increasing"),
        (dict(t=np.array([0.0, 0.2, 0.2, 0.6, 1.0])), "strictly increasing"),
        (dict(y=np.array([0.0, np.nan, 0.5, 0.8, 1.0])), r"y\[1\]"),
        (dict(t_step=-0.1), r"t_step=-0.1 .*\[0.0, 1.0\)"),
        (dict(t_step=1.5), "t_step=1.5"),
        (dict(y_final_ref=0.0), "zero step"),
        (dict(y_initial=1.0), "zero step"),
        (dict(settling_band=0.0), "settling_band"),
        (dict(rise=(0.9, 0.1)), "lo < hi"),
        (dict(rise=(0.1,)), "two fractions"),
        (dict(tail=5.0), "tail=5.0"),
        (dict(relative_to="peak"), "'reference' or 'final'"),
        (dict(u=np.ones(4)), r"shape \(5,\)"),
        (dict(y_final_ref=float("nan")), "y_final_ref must be finite"),
        (dict(y=np.zeros(5), relative_to="final"), "no net change"),
    ],
)
def test_bad_input_raises_value_error(kwargs, match):
    args = dict(t=T5, y=T5, t_step=0.0, y_final_ref=1.0) | kwargs
    with pytest.raises(ValueError, match=match):
        step_metrics(args.pop("t"), args.pop("y"), **args)


def test_undershoot_is_the_excursion_the_wrong_way_first():
    t = np.linspace(0.0, 10.0, 1001)
    y = np.where(t < 1.0, -0.9 * np.sin(np.pi * t), 5.0 * (1.0 - np.exp(-(t - 1.0))))  # dips, then rises to 5
    m = step_metrics(t, y, t_step=0.0, y_final_ref=5.0)
    assert m.undershoot_pct == pytest.approx(100 * 0.9 / 5.0, rel=1e-3)
    assert step_metrics(t, -y, t_step=0.0, y_final_ref=-5.0).undershoot_pct == pytest.approx(m.undershoot_pct)
    assert step_metrics(t, np.clip(y, 0, None), t_step=0.0, y_final_ref=5.0).undershoot_pct == 0.0
