"""The controls registry (uotcs_core.controls): one entry per control, read everywhere.

A throwaway control registered here shows in the lesson format, the lab's refusals and
labels, its step events, the instructor's lock dropdown and a tab's control states, with
no other change (issue 25: adding a control is one entry plus its own code)."""

from __future__ import annotations

import dataclasses

import pytest

from uotcs_core import controls
from uotcs_core.controls import CONTROL_LABELS, CONTROL_NAMES, Control
from uotcs_core.experiments.lessons import LessonError, parse_lesson

LESSON = """
title = "With a beacon"
duration_s = 2
[controls]
locked = ["beacon", "frames"]
"""


@pytest.fixture
def beacon():
    entry = controls.register(
        Control("beacon", "beacon light", "a light on the beam", "speed", (("speed", "beacon change"),))
    )
    try:
        yield entry
    finally:
        controls.unregister("beacon")
    assert "beacon" not in CONTROL_NAMES


def test_the_built_in_controls_are_registered_once_with_words_and_limits():
    assert CONTROL_NAMES[:3] == ("elevation_setpoint", "pitch_setpoint", "travel_setpoint")
    assert len(set(CONTROL_NAMES)) == len(CONTROL_NAMES) == 16
    assert CONTROL_LABELS["noise"] == "sensor noise" and controls.control("noise").limit == "noise"
    with pytest.raises(ValueError, match="exists already"):
        controls.register(Control("noise", "noise", "again"))
    with pytest.raises(ValueError, match="unknown limit 'volume'"):
        Control("beacon", "beacon light", "a light", "volume")
    with pytest.raises(ValueError, match="unknown control 'beacon'; valid names: elevation_setpoint"):
        controls.control("beacon")


def test_a_new_control_is_a_lesson_key_only_while_registered(beacon):
    lesson = parse_lesson(LESSON, name="beacon")
    assert lesson.controls.is_locked("beacon") and lesson.controls.is_shown("beacon")
    controls.unregister("beacon")
    try:
        with pytest.raises(LessonError, match="beacon"):
            parse_lesson(LESSON, name="beacon")
    finally:
        controls.register(beacon)


def test_a_new_control_reaches_the_refusals_step_events_desk_and_tab(beacon):
    from uotcs_lab.live.inputs import initial_values
    from uotcs_lab.classroom.instructor import control_choices
    from uotcs_lab.live.limits import ControlLocked, check_control_names
    from uotcs_lab.panels.lesson_controls import control_states, widgets_of
    from uotcs_lab.live.step_events import input_changes

    assert check_control_names(["beacon"]) == {"beacon"}
    assert "The beacon light is locked" in str(ControlLocked("beacon", "0.5 x"))
    old = initial_values()
    assert ("beacon change", ("main", "ghost")) in input_changes(old, dataclasses.replace(old, speed=2.0))
    assert control_choices()["beacon light"] == "beacon"
    states = control_states(parse_lesson(LESSON, name="beacon"), {})
    assert states["beacon"] == (True, True)
    marker = object()
    assert widgets_of(
        {"controls": {"beacon": [marker]}, "setpoints": {}, "controller": None, "rig": {}, "run": {}}, "beacon"
    ) == [marker]
