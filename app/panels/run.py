"""Run controls (play, pause, single step, reset, speed) and the three setpoints."""

from __future__ import annotations

import math

from uotcs_core.signals import AXES

from ..live.inputs import SINGLE_STEP
from ..live.limits import RefusedChange
from ..notify import NOT_APPLIED, notify
from ..live.session import Session
from .common import bind, slider_range

__all__ = ["build_run_panel", "build_setpoint_panel", "STEP_TARGETS_DEG"]

# One click re-creates the paper's manoeuvres: elevation -30 -> 0 (fig. 11), -15 -> 20
# (figs 8-10), -10 -> 30 (fig. 7b); pitch 0 -> +-5 (figs 7a, 12-16).
STEP_TARGETS_DEG = {
    "elevation": ("-30", "-15", "0", "20", "30"),
    "pitch": ("-5", "0", "5"),
    "travel": ("-90", "0", "90"),
}


def build_run_panel(gui, session: Session) -> dict:
    """Play/pause/step/reset buttons, speed slider and a status line; returns the handles."""
    client, inputs = session.client, session.inputs
    run = gui.add_button_group(
        "run",
        ("Play", "Pause", f"Step {SINGLE_STEP:g} s", "Reset"),
        hint="Single step advances a paused run; reset returns to rest at t = 0",
    )

    @run.on_click
    def _(event) -> None:
        choice = event.target.value
        if choice == "Play":
            inputs.set_playing(True)
        elif choice == "Pause":
            inputs.set_playing(False)
        elif choice.startswith("Step"):
            inputs.request_single_step()
        else:
            inputs.request_reset()

    lo, hi = slider_range("speed")
    speed = gui.add_slider(
        "speed (x real time)",
        lo,
        hi,
        0.25,
        inputs.snapshot().speed,
        marks=((0.25, "¼"), (1.0, "1"), (2.0, "2"), (4.0, "4")),
    )
    bind(client, speed, inputs.set_speed, lambda: inputs.snapshot().speed)
    status = gui.add_markdown(status_text(session))
    return {"run": run, "speed": speed, "status": status}


def status_text(session: Session, limits=None) -> str:
    """The status under the run buttons: simulated time, state, speed, model; while a
    replay is on, what it did to the live run; and when the rig is on a limit
    (``app.rig_limits.LimitFacts``), one more line saying which and what it stops, e.g.
    "front motor at 0 N: cannot pull the beam down"."""
    now = session.inputs.snapshot()
    state = "running" if now.playing else "paused"
    text = f"t = {session.run.t:6.1f} s · {state} at {now.speed:g}× · {now.model} model"
    replay = getattr(
        getattr(session, "view", None), "replay", None
    )  # app.panels.replay.ReplayPanel, once the tab is built
    line = replay.status_line() if replay is not None else None
    if line:  # what the replay did to the live run (issue 24: "paused" with no reason)
        text += "  \n" + line
    if limits is not None and limits.any:
        # Markdown: a hard line break, then the reason (minus signs typeset as such).
        text += "  \n**At a limit:** " + limits.line().replace("(-", "(−")
    if session.realtime_note:  # hardening: honest status under overload (app.guards)
        text += "  \n" + session.realtime_note
    return text


def build_setpoint_panel(gui, session: Session) -> dict:
    """Setpoint sliders (deg) with one-click steps; returns the slider handles by axis and
    the step button groups as ``"<axis>_steps"`` (a lesson locks both together)."""
    client, inputs = session.client, session.inputs
    sliders = {}
    for axis in ("elevation", "pitch", "travel"):
        index = AXES.index(axis)
        lo, hi = slider_range(axis)
        initial = round(math.degrees(inputs.snapshot().ref[index]) * 2) / 2  # the slider's 0.5 deg grid
        slider = gui.add_slider(f"{axis} setpoint (deg)", lo, hi, 0.5, min(max(initial, lo), hi))
        bind(
            client,
            slider,
            lambda v, a=axis: inputs.set_setpoint(a, v),
            lambda a=index: math.degrees(inputs.snapshot().ref[a]),
        )
        steps = gui.add_button_group(f"step {axis} to (deg)", STEP_TARGETS_DEG[axis])

        def _step(event, axis=axis, slider=slider) -> None:
            target = float(event.target.value)
            try:
                inputs.set_setpoint(axis, target)
            except RefusedChange as exc:
                notify(client, NOT_APPLIED, exc)
                return
            slider.value = target  # fires on_update with client None: ignored by bind

        steps.on_click(_step)
        sliders[axis] = slider
        sliders[f"{axis}_steps"] = steps
    return sliders
