"""The controls, driven through viser's GUI messages from a raw websocket tab: step
buttons, the eq. (8) balance button, controller choice (LQR couples the axes), gains
refused out of range, compare mode. Each refusal must leave the session unchanged."""

from __future__ import annotations

import math
import time

from uotcs_core.control import gain_specs
from uotcs_core.model.equilibrium import counterweight_length
from _labtools import notified as _notified
from _labtools import wait_until as _wait


def test_step_button_sets_the_setpoint(tab):
    t, s = tab
    t.click(t.widget_uuid("step elevation to (deg)"), "20")
    assert _wait(lambda: math.isclose(math.degrees(s.inputs.snapshot().ref[1]), 20.0))


def test_balance_button_applies_eq8_at_the_setpoint(tab):
    t, s = tab
    t.set_widget(t.widget_uuid("elevation setpoint (deg)"), -30.0)
    assert _wait(lambda: math.isclose(math.degrees(s.inputs.snapshot().ref[1]), -30.0))
    t.click(t.widget_uuid("balance at the elevation setpoint (eq. 8)"))
    want = counterweight_length(s.inputs.snapshot().params, math.radians(-30.0))
    assert _wait(lambda: math.isclose(s.inputs.snapshot().base_params.Lw, want, rel_tol=1e-9))


def test_choosing_lqr_on_one_axis_moves_the_other(tab):
    t, s = tab
    t.set_widget(t.widget_uuid("elevation controller"), "LQR (both axes)")
    assert _wait(lambda: s.inputs.snapshot().config.elevation == "lqr" and s.inputs.snapshot().config.pitch == "lqr")
    # the panel moves the pitch dropdown after the config: wait for it before the next choice
    pitch_dd = s.view.handles["controller"].kinds["pitch"]
    assert _wait(lambda: pitch_dd.value == "LQR (both axes)")
    t.set_widget(t.widget_uuid("pitch controller"), "PID")
    assert _wait(lambda: s.inputs.snapshot().config.elevation == "pid" and s.inputs.snapshot().config.pitch == "pid")


def test_a_gain_out_of_range_is_refused_and_nothing_changes(tab):
    t, s = tab
    before = s.inputs.snapshot().config
    hi = gain_specs("flc", "elevation")["ko"].hi
    t.set_widget(t.widget_uuid("ko (-)"), f"{hi * 10:g}")  # typed text; the first 'ko' widget: elevation's
    note = _notified(t, "ko")
    assert "out of range" in note["props"]["body"] and f"{hi:g}" in note["props"]["body"]
    time.sleep(0.2)
    assert s.inputs.snapshot().config == before


def test_a_gain_in_range_rebuilds_the_controller(tab):
    t, s = tab
    old = s.run.main.controller
    t.set_widget(t.widget_uuid("ko (-)"), "1.2e1")  # typed text, scientific notation
    assert _wait(lambda: s.inputs.snapshot().config.gains.get("elevation", {}).get("ko") == 12.0)
    assert _wait(lambda: s.run.main.controller is not old)


def test_compare_mode_runs_a_ghost_with_the_chosen_controller(tab):
    t, s = tab
    t.set_widget(t.widget_uuid("show a ghost helicopter"), True)
    assert _wait(lambda: s.run.ghost is not None and s.view.ghost_scene is not None)
    assert s.inputs.snapshot().compare_config.elevation == "pid"
    t.set_widget(t.widget_uuid("ghost controller (elevation / pitch)"), "FLC / PD (fig. 14)")
    assert _wait(lambda: s.inputs.snapshot().compare_config.pitch == "pd")
    t.set_widget(t.widget_uuid("show a ghost helicopter"), False)
    assert _wait(lambda: s.run.ghost is None and s.view.ghost_scene is None)


def test_saturation_and_model_controls(tab):
    t, s = tab
    t.set_widget(t.widget_uuid("Fmax per motor (N)"), 0.8)
    assert _wait(lambda: s.inputs.snapshot().saturation.f_max == 0.8)
    t.set_widget(t.widget_uuid("saturation 0 ≤ F ≤ Fmax"), False)
    assert _wait(lambda: not s.inputs.snapshot().saturation.enabled)
    t.set_widget(t.widget_uuid("model"), "second (massless beam and link)")
    assert _wait(lambda: s.inputs.snapshot().params.is_second_model)


def test_the_rig_dropdown_flies_the_bench_and_refuses_a_doctored_rig(tab):
    t, s = tab
    t.set_widget(t.widget_uuid("rig"), "bench (rotor lag, encoders)")
    assert _wait(lambda: s.inputs.snapshot().plant == "bench")
    assert _wait(lambda: s.run.plant.name == "bench" and s.run.main.rotors is not None)  # the loop took it
    version = s.inputs.version
    t.set_widget(t.widget_uuid("rig"), "a rig of my own")
    assert _notified(t, "is not allowed")
    assert s.inputs.snapshot().plant == "bench" and s.inputs.version == version
    t.set_widget(t.widget_uuid("rig"), "paper (ideal)")
    assert _wait(lambda: s.run.plant.name == "paper" and s.run.main.rotors is None)


def test_typing_through_an_out_of_range_prefix_into_a_sliders_box_is_not_refused(tab):
    """ "0.3" typed into the Lw box (range 0.05 to 0.5) sends "0" first: the door waits
    for the typing to pause before it refuses, and the valid value that follows wins."""
    t, s = tab
    lw = t.widget_uuid("counterweight Lw (m)")
    t.set_widget(lw, 0.0)
    t.set_widget(lw, 0.3)
    assert _wait(lambda: abs(s.inputs.snapshot().base_params.Lw - 0.3) < 1e-12)
    time.sleep(1.2)  # past the pause: the refusal of 0.0 was cancelled
    assert not [
        m
        for m in list(t.messages)
        if m.get("type") == "NotificationShowMessage" and "counterweight" in m["props"]["body"]
    ]
    t.set_widget(lw, 0.0)  # ... and a value left out of range is refused once typing stops
    assert "out of range" in _notified(t, "counterweight", timeout=5.0)["props"]["body"]
    assert abs(s.inputs.snapshot().base_params.Lw - 0.3) < 1e-12


def test_text_a_setpoint_box_refuses_is_named_with_the_range_as_a_doctored_number_is(tab):
    """Issue 24: "abc" typed into a setpoint's box emptied it with no message, "-1e9" became
    −19°. The page's script (app.slider_boxes) keeps the text as typed and hands what the
    box cannot take to the tab's hidden channel: refused naming the text and the range,
    as the message guard refuses a doctored page's out-of-range number; nothing changes."""
    import json

    from uotcs_lab.panels.slider_boxes import CHANNEL_LABEL

    t, s = tab
    before = s.inputs.snapshot().ref.copy()
    channel = t.widget_uuid(CHANNEL_LABEL)
    t.set_widget(channel, json.dumps([1, "elevation setpoint (deg)", -45, 45, "abc"]))
    body = _notified(t, "'abc'")["props"]["body"]
    assert body.startswith("elevation setpoint = 'abc' is not a number") and "from -45 to 45 deg" in body
    t.set_widget(channel, json.dumps([2, "elevation setpoint (deg)", -45, 45, "-1e9"]))
    assert "= '-1e9' is out of range; allowed -45 to 45 deg" in _notified(t, "'-1e9'")["props"]["body"]
    t.set_widget(channel, "{not json")  # a doctored channel message: said, never a traceback
    assert "is no text typed into a slider's box" in _notified(t, "slider's box")["props"]["body"]
    t.set_widget(t.widget_uuid("elevation setpoint (deg)"), -1e9)  # the number itself, by hand
    doctored = _notified(t, "for “elevation setpoint (deg)”", timeout=5.0)["props"]["body"]
    assert "is out of range; allowed -45 to 45" in doctored
    assert (s.inputs.snapshot().ref == before).all()
