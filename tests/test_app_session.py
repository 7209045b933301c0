"""Sessions: validation of every input (refused whole, never half-applied), isolation,
the history ring. No browser, no server: sessions are plain objects stepped by a loop
driven with a fake clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uotcs_lab.live.loop import LabLoop
from uotcs_lab.live.history import History
from uotcs_lab.live.limits import RefusedChange
from uotcs_lab.live.session import Session
from uotcs_core.signals import LIMITS
from uotcs_core import Params
from uotcs_core.model.equilibrium import counterweight_length, resting_elevation
from uotcs_core.simulation import DEFAULT_DT


def run(loop: LabLoop, seconds: float, hz: float = 60.0, t0: float = 0.0) -> float:
    """Tick ``loop`` for ``seconds`` of fake wall time; returns the end time."""
    n = int(round(seconds * hz))
    t = t0
    if loop._last is None:
        loop.tick(t)
    for _ in range(n):
        t += 1.0 / hz
        loop.tick(t)
    return t


@pytest.fixture
def manual():
    """A session with manual thrust (no controller) in its own loop."""
    loop = LabLoop()
    s = Session(DEFAULT_DT, config=None, seed=1)
    loop.add(s)
    return loop, s


@pytest.mark.parametrize(
    "axis, value",
    [
        ("elevation", 46.0),
        ("elevation", -90),
        ("pitch", 45.5),
        ("travel", 181.0),
        ("elevation", float("nan")),
        ("pitch", "x"),
    ],
)
def test_setpoint_out_of_range_is_refused_and_nothing_changes(axis, value):
    s = Session(DEFAULT_DT, config=None)
    before, version = s.inputs.snapshot().ref.copy(), s.inputs.snapshot().version
    with pytest.raises(RefusedChange) as info:
        s.inputs.set_setpoint(axis, value)
    assert np.array_equal(s.inputs.snapshot().ref, before) and s.inputs.snapshot().version == version
    assert axis in str(info.value) and ("deg" in str(info.value))


def test_refusal_message_names_value_and_range():
    s = Session(DEFAULT_DT, config=None)
    with pytest.raises(RefusedChange, match=r"speed = 8.0 .*allowed 0.25 to 4 x real time"):
        s.inputs.set_speed(8.0)


def test_saturation_change_is_all_or_nothing():
    s = Session(DEFAULT_DT, config=None)
    with pytest.raises(RefusedChange, match="Fmax"):
        s.inputs.set_saturation(enabled=False, f_max=99.0)
    assert s.inputs.snapshot().saturation.enabled is True and s.inputs.snapshot().saturation.f_max == 0.5
    s.inputs.set_saturation(enabled=False, f_max=0.8)
    assert (s.inputs.snapshot().saturation.enabled, s.inputs.snapshot().saturation.f_max) == (False, 0.8)


def test_bad_parameters_leave_params_controllers_and_queue_untouched():
    s = Session(DEFAULT_DT, config=None)
    params, queued = s.inputs.snapshot().params, list(s.inputs._commands)
    for changes in ({"Lw": 0.01}, {"Lw": 0.3, "mp": -1.0}, {"Lw": 0.3, "nonsense": 1.0}):
        with pytest.raises(RefusedChange):
            s.inputs.set_params(**changes)
        assert s.inputs.snapshot().params is params and s.inputs._commands == queued
    with pytest.raises(RefusedChange, match="first.*second"):
        s.inputs.set_model("third")
    assert s.inputs.snapshot().model == "first"


def test_friction_change_naming_a_bad_joint_applies_no_joint():
    s = Session(DEFAULT_DT, config=None)
    with pytest.raises(RefusedChange):
        s.inputs.set_friction(elevation=0.1, yaw=0.1)
    with pytest.raises(RefusedChange):
        s.inputs.set_friction(elevation=0.1, pitch=9.0)
    assert np.all(s.inputs.snapshot().friction == 0.0)


def test_second_model_keeps_the_first_models_values_for_later():
    s = Session(DEFAULT_DT, config=None)
    s.inputs.set_model("second")
    assert s.inputs.snapshot().params.is_second_model and s.inputs.snapshot().params.mp == Params().mp
    s.inputs.set_params(Lw=0.25)
    s.inputs.set_model("first")
    assert s.inputs.snapshot().params.Lw == 0.25 and s.inputs.snapshot().params.ma == Params().ma


def test_balance_puts_the_rest_angle_at_the_setpoint(manual):
    loop, s = manual
    s.inputs.set_setpoint("elevation", 5.0)
    lw = s.inputs.balance_at_setpoint()
    assert lw == pytest.approx(counterweight_length(s.inputs.snapshot().params, math.radians(5.0)))
    assert math.degrees(resting_elevation(s.inputs.snapshot().params)) == pytest.approx(5.0, abs=1e-6)
    s.inputs.request_reset()
    run(loop, 2.0)
    assert math.degrees(s.run.main.x[1]) == pytest.approx(5.0, abs=0.01)  # at rest there, motors off


def test_sessions_are_isolated():
    loop = LabLoop()
    a, b = Session(DEFAULT_DT, config=None), Session(DEFAULT_DT, config=None)
    loop.add(a)
    loop.add(b)
    rest = b.run.main.x.copy()
    a.inputs.set_manual_thrust(0.3, 0.3)
    a.inputs.set_setpoint("pitch", 10.0)
    a.inputs.set_params(Lw=0.23)  # a lighter rotor end: climbs faster
    run(loop, 1.0)
    assert a.run.main.x[1] > rest[1] + 0.05  # a climbs on its thrust
    assert (
        np.allclose(b.run.main.x, rest)
        and b.inputs.snapshot().ref[2] == 0.0
        and b.inputs.snapshot().params.Lw == Params().Lw
        and a.inputs.snapshot().params.Lw == 0.23
    )
    shared = [
        n for n in ("ref", "friction", "manual_u") if getattr(a.inputs.snapshot(), n) is getattr(b.inputs.snapshot(), n)
    ]
    assert not shared and a.run.history is not b.run.history and a.run.main is not b.run.main


def test_history_grows_then_keeps_the_newest_rows_in_order():
    h = History(capacity=5000)
    for i in range(7000):
        h.append(np.full(len(History.COLUMNS), float(i)))
    rows = h.last()
    assert len(h) == 5000 and h.dropped == 2000 and h.total == 7000
    assert rows[0, 0] == 2000.0 and rows[-1, 0] == 6999.0 and np.all(np.diff(rows[:, 0]) == 1.0)
    assert np.array_equal(h.last(3)[:, 0], [6997.0, 6998.0, 6999.0])
    h.clear()
    assert len(h) == 0 and h.last().shape == (0, len(History.COLUMNS))


def test_limits_cover_every_gui_slider():
    for name in ("travel", "elevation", "pitch", "speed", "f_max", "thrust", "friction", "noise", "Lw"):
        r = LIMITS[name]
        assert r.lo < r.hi and r.unit
