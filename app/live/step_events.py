"""Setpoint steps of a run, and what freezes their measurement.

A step on one axis is measured from its setpoint change until the next change on that
axis. Anything else that changes the response meanwhile -- a push, a parameter (Lw, the
model, the rig, saturation, friction, sensor noise), the controller -- would make the
numbers describe a mix of two experiments (a row once went from 35 % / 10 s to 217 % /
140 s after an Lw change and a push). So the step is *frozen* at that moment: measured
on the record up to there, and marked with what froze it. Each rig (the main one and the
compare-mode ghost) is frozen on its own: a new main controller leaves the ghost's row
running.

Pure data and comparisons (no viser): the loop thread owns the events
(``RunState.steps``); the metrics table reads them (``app.panels.step_table``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from uotcs_core.controls import CONTROLS

__all__ = ["StepEvent", "Freeze", "RIGS", "input_changes"]

RIGS = ("main", "ghost")


@dataclass(frozen=True)
class Freeze:
    """Why and when (simulated s) a step's measurement stopped."""

    t: float
    reason: str  # e.g. "push", "Lw change", "controller change"

    def text(self) -> str:
        return f"frozen: {self.reason} at {self.t:.1f} s"


@dataclass(frozen=True)
class StepEvent:
    """A setpoint change on one axis, in simulated time (the metrics start here).

    ``frozen_main`` / ``frozen_ghost``: where the measurement of that rig stops (None:
    it goes on). Replaced whole when frozen, so it can key a cache of final rows.
    """

    t: float
    y_initial_deg: float
    ref_deg: float
    frozen_main: Freeze | None = None
    frozen_ghost: Freeze | None = None

    def frozen(self, rig: str) -> Freeze | None:
        return self.frozen_main if rig == "main" else self.frozen_ghost

    def freeze(self, rigs, t: float, reason: str) -> "StepEvent":
        """This event with ``rigs`` frozen at ``t`` for ``reason``; the first freeze of a
        rig stands (a second disturbance changes nothing more)."""
        changes = {f"frozen_{r}": Freeze(float(t), reason) for r in rigs if self.frozen(r) is None}
        return dataclasses.replace(self, **changes) if changes else self


def _same(a, b) -> bool:
    if a is b:
        return True
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # e.g. an edited 7x7 rule table held as an array
        return np.array_equal(np.asarray(a, dtype=object), np.asarray(b, dtype=object))


def _config_change(old, new) -> str | None:
    """ "controller change", "gain change" or None between two ControllerConfigs."""
    if old is new:
        return None
    if old is None or new is None:
        return "controller change"
    changed = {f.name for f in dataclasses.fields(new) if not _same(getattr(old, f.name), getattr(new, f.name))}
    if not changed:
        return None
    return "gain change" if changed == {"gains"} else "controller change"


def input_changes(old, new) -> list[tuple[str, tuple[str, ...]]]:
    """What changed from inputs ``old`` to ``new`` (``app.inputs.InputValues``) that alters
    a response being measured, as ``(reason, rigs it alters)``; setpoints, speed, play
    and locks are not among them."""
    if old is new:
        return []
    out = []
    both = RIGS
    if old.base_params is not new.base_params:
        names = [
            f.name
            for f in dataclasses.fields(new.base_params)
            if getattr(old.base_params, f.name) != getattr(new.base_params, f.name)
        ]
        if names:
            out.append((f"{', '.join(names)} change", both))
    for control in CONTROLS.values():  # what each control's changes freeze (the registry says)
        for name, reason in control.freezes:
            if not _same(getattr(old, name), getattr(new, name)):
                out.append((reason, both))
    main = _config_change(old.config, new.config)
    if main is not None:
        out.append((main, ("main",)))
    if old.compare_on and new.compare_on:
        ghost = _config_change(old.compare_config, new.compare_config)
        if ghost is not None:
            out.append((f"ghost {ghost}", ("ghost",)))
    return out
