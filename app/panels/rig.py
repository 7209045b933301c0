"""The rig's physics inputs: model, rig (paper/bench), counterweight, saturation, friction, noise, pushes."""

from __future__ import annotations

import math

from uotcs_core.model.bench import PLANTS
from uotcs_core.signals import AXES

from ..notify import NOT_APPLIED, notify
from ..live.session import Session
from .common import bind, guarded, slider_range

__all__ = ["build_rig_panel", "PUSHES", "MODELS", "RIGS"]

MODELS = {"first (full model)": "first", "second (massless beam and link)": "second"}
#: The rigs a session can fly (``uotcs_core.model.bench.PLANTS``), as the dropdown names them.
RIGS = {plant.label: name for name, plant in PLANTS.items()}
# Rate kicks in deg/s per axis, both ways: what a hand flicking the beam would give.
# axis -> {button label: rate}; inputs.push takes them as (elevation, pitch, travel).
PUSHES = {
    "elevation": {"−30°/s": -30.0, "+30°/s": 30.0},
    "pitch": {"−60°/s": -60.0, "+60°/s": 60.0},
    "travel": {"−30°/s": -30.0, "+30°/s": 30.0},
}
_PUSH_ARGS = {"elevation": "elevation_rate_deg_s", "pitch": "pitch_rate_deg_s", "travel": "travel_rate_deg_s"}


def _model_label(model: str) -> str:
    return next(k for k, v in MODELS.items() if v == model)


def _rig_label(plant: str) -> str:
    return next(k for k, v in RIGS.items() if v == plant)


def build_rig_panel(gui, session: Session, view) -> dict:
    """Build the rig folder; ``view.params_changed()`` is told about new parameters."""
    h = _geometry(gui, session, view)
    h.update(_actuators(gui, session))
    h.update(_disturbances(gui, session))
    return h


def _geometry(gui, session: Session, view) -> dict:
    """The model and the counterweight (both change the geometry the view draws)."""
    client, inputs = session.client, session.inputs
    now = inputs.snapshot()
    model = gui.add_dropdown(
        "model",
        tuple(MODELS),
        initial_value=_model_label(now.model),
        hint="The second model (the paper's ref. [1]) drops the beam and link masses",
    )

    def set_model(label: str) -> None:
        inputs.set_model(MODELS[label])
        view.params_changed()

    bind(client, model, set_model, lambda: _model_label(inputs.snapshot().model))
    plant = gui.add_dropdown(
        "rig",
        tuple(RIGS),
        initial_value=_rig_label(now.plant),
        hint="; ".join(f"{name}: {p.description}" for name, p in PLANTS.items()),
    )
    # An unknown label (a doctored message) reaches set_plant as it is and is refused there.
    bind(
        client,
        plant,
        lambda label: inputs.set_plant(RIGS.get(label, label)),
        lambda: _rig_label(inputs.snapshot().plant),
    )
    lo, hi = slider_range("Lw")
    lw = gui.add_slider("counterweight Lw (m)", lo, hi, 0.0005, round(now.base_params.Lw, 4))

    def set_lw(value: float) -> None:
        inputs.set_params(Lw=value)
        view.params_changed()

    bind(client, lw, set_lw, lambda: inputs.snapshot().base_params.Lw)
    balance = gui.add_button(
        "balance at the elevation setpoint (eq. 8)",
        hint="Moves Lw so that the rig rests at the setpoint with both motors off",
    )

    def do_balance() -> None:
        new_lw = inputs.balance_at_setpoint()
        view.params_changed()
        if not lo <= new_lw <= hi:  # pragma: no cover - set_params already refused it
            return
        lw.value = round(new_lw, 4)
        notify(
            client,
            "Counterweight moved",
            f"Lw = {new_lw:.4f} m balances {math.degrees(inputs.snapshot().ref[1]):.1f}° with zero thrust (eq. 8)",
            color=None,
            seconds=5.0,
        )

    balance.on_click(guarded(client, do_balance))
    return {"model": model, "plant": plant, "lw": lw, "balance": balance}


def _actuators(gui, session: Session) -> dict:
    """Saturation and the joints' friction."""
    client, inputs = session.client, session.inputs
    now = inputs.snapshot()
    h = {"saturation": gui.add_checkbox("saturation 0 ≤ F ≤ Fmax", now.saturation.enabled)}
    bind(
        client,
        h["saturation"],
        lambda v: inputs.set_saturation(enabled=v),
        lambda: inputs.snapshot().saturation.enabled,
    )
    lo, hi = slider_range("f_max")
    h["f_max"] = gui.add_slider("Fmax per motor (N)", lo, hi, 0.01, now.saturation.f_max)
    bind(client, h["f_max"], lambda v: inputs.set_saturation(f_max=v), lambda: inputs.snapshot().saturation.f_max)
    lo, hi = slider_range("friction")
    for i, axis in enumerate(AXES):
        fr = gui.add_slider(f"{axis} friction (N·m·s/rad)", lo, hi, 0.005, float(now.friction[i]))
        bind(
            client,
            fr,
            lambda v, a=axis: inputs.set_friction(**{a: v}),
            lambda i=i: float(inputs.snapshot().friction[i]),
        )
        h[f"friction_{axis}"] = fr
    return h


def _disturbances(gui, session: Session) -> dict:
    """Sensor noise and the push buttons."""
    client, inputs = session.client, session.inputs
    lo, hi = slider_range("noise")
    noise = gui.add_slider(
        "sensor noise σ (deg)",
        lo,
        hi,
        0.05,
        math.degrees(inputs.snapshot().noise_rad),
        hint="Gaussian noise on the measured angles the controller sees",
    )
    bind(client, noise, inputs.set_noise, lambda: math.degrees(inputs.snapshot().noise_rad))
    out = {"noise": noise}
    for axis, kicks in PUSHES.items():
        push = gui.add_button_group(
            f"push {axis} (disturbance)",
            tuple(kicks),
            hint=f"A sudden change of the {axis} rate, as a hand flicking the beam",
        )

        def kick(event, axis=axis, kicks=kicks) -> None:
            label = event.target.value
            if label not in kicks:  # a hand-made message: say what exists
                notify(client, NOT_APPLIED, f"push {label!r} is not offered; allowed: {', '.join(kicks)}")
                return
            try:
                inputs.push(**{"elevation_rate_deg_s": 0.0, _PUSH_ARGS[axis]: kicks[label]})
            except ValueError as exc:
                notify(client, NOT_APPLIED, exc)

        push.on_click(kick)
        out[f"push_{axis}"] = push
    return out
