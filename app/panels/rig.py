"""The rig's physics inputs: model, counterweight, saturation, friction, noise, pushes."""

from __future__ import annotations

import math

from ..session import AXES, Session
from .common import bind, guarded, refuse, slider_range

__all__ = ["build_rig_panel", "PUSHES"]

MODELS = {"first (full model)": "first", "second (massless beam and link)": "second"}
# (elevation rate, pitch rate) kicks in deg/s: what a hand flicking the beam would give.
PUSHES = {"elevation +30°/s": (30.0, 0.0), "elevation −30°/s": (-30.0, 0.0), "pitch +60°/s": (0.0, 60.0)}


def _model_label(model: str) -> str:
    return next(k for k, v in MODELS.items() if v == model)


def build_rig_panel(gui, session: Session, view) -> dict:
    """Build the rig folder; ``view.params_changed()`` is told about new parameters."""
    client = session.client
    h = {}

    model = gui.add_dropdown("model", tuple(MODELS), initial_value=_model_label(session.model),
                             hint="The second model (the paper's ref. [1]) drops the beam and link masses")

    def set_model(label: str) -> None:
        session.set_model(MODELS[label])
        view.params_changed()

    bind(client, model, set_model, lambda: _model_label(session.model))
    h["model"] = model

    lo, hi = slider_range("Lw")
    lw = gui.add_slider("counterweight Lw (m)", lo, hi, 0.0005, round(session.base_params.Lw, 4))

    def set_lw(value: float) -> None:
        session.set_params(Lw=value)
        view.params_changed()

    bind(client, lw, set_lw, lambda: session.base_params.Lw)
    balance = gui.add_button("balance at the elevation setpoint (eq. 8)",
                             hint="Moves Lw so that the rig rests at the setpoint with both motors off")

    def do_balance() -> None:
        new_lw = session.balance_at_setpoint()
        view.params_changed()
        if not lo <= new_lw <= hi:  # pragma: no cover - set_params already refused it
            return
        lw.value = round(new_lw, 4)
        if client is not None:
            client.add_notification("Counterweight moved", f"Lw = {new_lw:.4f} m balances "
                                    f"{math.degrees(session.ref[1]):.1f}° with zero thrust (eq. 8)",
                                    auto_close_seconds=5.0)

    balance.on_click(guarded(client, do_balance))
    h.update(lw=lw, balance=balance)

    sat = gui.add_checkbox("saturation 0 ≤ F ≤ Fmax", session.saturation.enabled)
    bind(client, sat, lambda v: session.set_saturation(enabled=v), lambda: session.saturation.enabled)
    lo, hi = slider_range("f_max")
    fmax = gui.add_slider("Fmax per motor (N)", lo, hi, 0.01, session.saturation.f_max)
    bind(client, fmax, lambda v: session.set_saturation(f_max=v), lambda: session.saturation.f_max)
    h.update(saturation=sat, f_max=fmax)

    lo, hi = slider_range("friction")
    for i, axis in enumerate(AXES):
        fr = gui.add_slider(f"{axis} friction (N·m·s/rad)", lo, hi, 0.005, float(session.friction[i]))
        bind(client, fr, lambda v, a=axis: session.set_friction(**{a: v}),
             lambda i=i: float(session.friction[i]))
        h[f"friction_{axis}"] = fr

    lo, hi = slider_range("noise")
    noise = gui.add_slider("sensor noise σ (deg)", lo, hi, 0.05, math.degrees(session.noise_rad),
                           hint="Gaussian noise on the measured angles the controller sees")
    bind(client, noise, session.set_noise, lambda: math.degrees(session.noise_rad))
    push = gui.add_button_group("push (disturbance)", tuple(PUSHES))

    @push.on_click
    def _(event) -> None:
        try:
            session.push(*PUSHES[event.target.value])
        except ValueError as exc:
            refuse(client, exc)

    h.update(noise=noise, push=push)
    return h
