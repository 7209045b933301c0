"""Disturbances and faults of the design studio's tests, as the simulation's hooks.

``simulate(..., disturbance=, fault=)`` asks a disturbance for joint torques and a fault
for what the sensors see, what thrust the rotors really give and the joint friction in
force (``simulation.simulate``). This module builds both from the test's data:

==================  ============================================================================
item                effect
==================  ============================================================================
TorquePulse         a constant torque [N m] on one joint from ``t_s`` for ``duration_s``
ThrustLoss          one rotor ("front" or "back") gives ``1 − loss`` of its thrust from ``t_s``;
                    abrupt (``ramp_s = 0``) or fading linearly over ``ramp_s``
ExtraFriction       viscous friction [N m s/rad] added to one joint (travel by default) from ``t_s``
EncoderBias         one encoder reads ``bias_deg`` too much from ``t_s`` (its rate is unchanged)
EncoderStuck        one encoder holds the angle it read at ``t_s``; the rate derived from it is 0
==================  ============================================================================

Angles in degrees and times in seconds, as in the test files; the hooks work in rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...signals import AXES

__all__ = [
    "TorquePulse",
    "ThrustLoss",
    "ExtraFriction",
    "EncoderBias",
    "EncoderStuck",
    "FAULT_KINDS",
    "Disturbance",
    "Faults",
]

ROTORS = ("front", "back")  # front = Ff (index 0), back = Fb (index 1)


def _axis_index(axis: str) -> int:
    if axis not in AXES:
        raise ValueError(f"unknown axis {axis!r}; valid: {', '.join(AXES)}")
    return AXES.index(axis)


def _check(name, value, lo, hi, unit, *, open_lo=False):
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value < lo
        or value > hi
        or (open_lo and value == lo)
    ):
        raise ValueError(
            f"{name} must be a number from {lo:g}{' (excluded)' if open_lo else ''} to {hi:g} {unit}, got {value!r}"
        )


@dataclass(frozen=True)
class TorquePulse:
    """``torque_Nm`` on the ``axis`` joint during [t_s, t_s + duration_s)."""

    axis: str
    t_s: float
    duration_s: float
    torque_Nm: float

    def __post_init__(self):
        _axis_index(self.axis)
        _check("t_s", self.t_s, 0.0, 600.0, "s")
        _check("duration_s", self.duration_s, 0.0, 60.0, "s", open_lo=True)
        _check("torque_Nm", self.torque_Nm, -2.0, 2.0, "N m")

    kind = "disturbance"


@dataclass(frozen=True)
class ThrustLoss:
    """One rotor loses ``loss`` (0–1) of its thrust from ``t_s``, over ``ramp_s`` (0 = at once)."""

    rotor: str
    loss: float
    t_s: float
    ramp_s: float = 0.0

    def __post_init__(self):
        if self.rotor not in ROTORS:
            raise ValueError(f"unknown rotor {self.rotor!r}; valid: {', '.join(ROTORS)}")
        _check("loss", self.loss, 0.0, 1.0, "(fraction of the thrust)")
        _check("t_s", self.t_s, 0.0, 600.0, "s")
        _check("ramp_s", self.ramp_s, 0.0, 600.0, "s")

    kind = "thrust_loss"

    def factor(self, t: float) -> float:
        if t < self.t_s:
            return 1.0
        if self.ramp_s == 0.0:
            return 1.0 - self.loss
        return 1.0 - self.loss * min(1.0, (t - self.t_s) / self.ramp_s)


@dataclass(frozen=True)
class ExtraFriction:
    """``friction`` [N m s/rad] added to the ``axis`` joint from ``t_s`` (a dry bearing)."""

    friction: float
    t_s: float = 0.0
    axis: str = "travel"

    def __post_init__(self):
        _axis_index(self.axis)
        _check("friction", self.friction, 0.0, 0.5, "N m s/rad")
        _check("t_s", self.t_s, 0.0, 600.0, "s")

    kind = "travel_friction"


@dataclass(frozen=True)
class EncoderBias:
    """The ``axis`` encoder reads ``bias_deg`` too much from ``t_s``."""

    axis: str
    bias_deg: float
    t_s: float = 0.0

    def __post_init__(self):
        _axis_index(self.axis)
        _check("bias_deg", self.bias_deg, -30.0, 30.0, "deg")
        _check("t_s", self.t_s, 0.0, 600.0, "s")

    kind = "encoder_bias"


@dataclass(frozen=True)
class EncoderStuck:
    """The ``axis`` encoder stops counting at ``t_s``: it keeps the angle of that moment."""

    axis: str
    t_s: float = 0.0

    def __post_init__(self):
        _axis_index(self.axis)
        _check("t_s", self.t_s, 0.0, 600.0, "s")

    kind = "encoder_stuck"


#: Fault kinds of a test file's ``[[faults]]`` table -> class.
FAULT_KINDS = {
    "thrust_loss": ThrustLoss,
    "travel_friction": ExtraFriction,
    "encoder_bias": EncoderBias,
    "encoder_stuck": EncoderStuck,
}


class Disturbance:
    """The sum of the torque pulses, as ``simulate``'s ``disturbance`` hook."""

    def __init__(self, pulses):
        self.pulses = tuple(pulses)

    def __call__(self, t: float) -> np.ndarray:
        return self.samples(np.array([float(t)]))[0]

    def samples(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        tau = np.zeros((t.size, 3))
        for p in self.pulses:
            # a small tolerance: step times are k·dt in floating point
            on = (t >= p.t_s - 1e-9) & (t < p.t_s + p.duration_s - 1e-9)
            tau[on, _axis_index(p.axis)] += p.torque_Nm
        return tau


class Faults:
    """Several faults as ``simulate``'s ``fault`` hook. One object per run: a stuck
    encoder remembers what it read (``reset()`` forgets it)."""

    def __init__(self, faults):
        self.faults = tuple(faults)
        self.reset()

    def reset(self) -> None:
        self._stuck: dict[int, float] = {}

    def measure(self, t: float, x: np.ndarray) -> np.ndarray:
        for f in self.faults:
            if isinstance(f, EncoderBias) and t >= f.t_s - 1e-9:
                x[_axis_index(f.axis)] += math.radians(f.bias_deg)
            elif isinstance(f, EncoderStuck) and t >= f.t_s - 1e-9:
                j = _axis_index(f.axis)
                x[j] = self._stuck.setdefault(j, float(x[j]))
                x[j + 3] = 0.0  # an encoder that does not count gives no rate either
        return x

    def thrust(self, t: float, u) -> np.ndarray:
        u = np.array(u, dtype=float)
        for f in self.faults:
            if isinstance(f, ThrustLoss):
                u[ROTORS.index(f.rotor)] *= f.factor(t)
        return u

    def friction(self, t: float, fr) -> np.ndarray:
        fr = np.array(fr, dtype=float)
        for f in self.faults:
            if isinstance(f, ExtraFriction) and t >= f.t_s - 1e-9:
                fr[_axis_index(f.axis)] += f.friction
        return fr
