"""The one home of the rig's signal names, units and allowed ranges.

Everything that names an axis, prints a unit or refuses a value out of range imports it
from here: the CLI, the lab's widgets and the lesson files all give the same answer.

==============  ===========  ==========================================================
name            unit         allowed (why)
==============  ===========  ==========================================================
travel          deg          −180 … 180 (one turn either way for a setpoint)
elevation       deg          −45 … 45 (the rig's mechanical stops, ``Stops``)
pitch           deg          −45 … 45 setpoint; the pitch stops are at ±60°
thrust          N            0 … 2 per motor (a motor pushes, it cannot pull)
f_max           N            0.05 … 2 per motor (saturation limit)
Lw              m            0.05 … 0.6 (counterweight arm of a table-top rig)
speed           × real time  0.25 … 4
friction        N m s/rad    0 … 0.5 viscous, per joint
noise           deg          0 … 5 standard deviation of the angle sensors
push            deg/s        −120 … 120 (an impulse on one joint's rate)
==============  ===========  ==========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "AXES",
    "CONTROLLED_AXES",
    "TRAVEL_PITCH_LIMIT_DEG",
    "STATE_NAMES",
    "INPUT_NAMES",
    "CSV_COLUMNS",
    "DEFAULT_DT",
    "DEFAULT_FMAX",
    "OutOfRange",
    "Range",
    "LIMITS",
    "PITCH_STOP_DEG",
    "ELEVATION_STOP_DEG",
]

#: The joints in the order of ``q = (λ, ε, θ)``.
AXES: tuple[str, str, str] = ("travel", "elevation", "pitch")
#: The axes the elevation and pitch controllers track (travel is the optional cascade's).
CONTROLLED_AXES: tuple[str, str] = ("elevation", "pitch")
#: The state ``x = (λ, ε, θ, λ̇, ε̇, θ̇)`` [rad, rad/s] and the input ``u = (Ff, Fb)`` [N].
STATE_NAMES = AXES + tuple(f"{a}_rate" for a in AXES)
INPUT_NAMES = ("Ff", "Fb")
#: What a CSV of a run holds (SPEC §6 names the first nine), degrees at the edges.
CSV_COLUMNS = (
    "t_s",
    "travel_deg",
    "elevation_deg",
    "pitch_deg",
    "travel_ref_deg",
    "elevation_ref_deg",
    "pitch_ref_deg",
    "Ff_N",
    "Fb_N",
    "travel_rate_deg_s",
    "elevation_rate_deg_s",
    "pitch_rate_deg_s",
    "Ff_cmd_N",
    "Fb_cmd_N",
)

#: The travel cascade tilts the rotors by at most this much to turn the rig [deg].
TRAVEL_PITCH_LIMIT_DEG = 15.0

#: RK4 step of every simulation [s].
DEFAULT_DT = 0.002
#: Saturation limit of each motor in the paper's experiments [N]. The paper gives none;
#: for scale, the trim thrust that holds the calibrated rig level is 0.045 N per motor
#: (Table 2) and 0.10 N at +20°. The value is the first wave's choice (docs/controllers.md).
DEFAULT_FMAX = 0.5

#: Where the mechanical stops are (the default ``simulation.Stops``), deg.
ELEVATION_STOP_DEG = 45.0
PITCH_STOP_DEG = 60.0


class OutOfRange(ValueError):
    """A value is not a number or lies outside its allowed range; nothing was applied."""


@dataclass(frozen=True)
class Range:
    """Allowed closed interval of one input, with its unit for the error message."""

    lo: float
    hi: float
    unit: str

    def check(self, label: str, value) -> float:
        """``value`` as a float, or :class:`OutOfRange` naming ``label``, the value and the range."""
        if isinstance(value, bool):
            raise OutOfRange(f"{label} must be a number in {self.unit}, got {value!r}")
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            raise OutOfRange(f"{label} must be a number in {self.unit}, got {value!r}") from None
        if not math.isfinite(v) or not (self.lo <= v <= self.hi):
            raise OutOfRange(
                f"{label} = {value!r} {self.unit} is out of range; allowed {self.lo:g} to {self.hi:g} {self.unit}"
            )
        return v

    def describe(self) -> str:
        """``"0 to 2 N"``: the range as a help text reads it."""
        return f"{self.lo:g} to {self.hi:g} {self.unit}"


# The rig's mechanical range bounds the setpoints; the rest are teaching ranges wide
# enough to show the effect and narrow enough to stay sane.
LIMITS: dict[str, Range] = {
    "travel": Range(-180.0, 180.0, "deg"),
    "elevation": Range(-ELEVATION_STOP_DEG, ELEVATION_STOP_DEG, "deg"),
    "pitch": Range(-45.0, 45.0, "deg"),
    "speed": Range(0.25, 4.0, "x real time"),
    "f_max": Range(0.05, 2.0, "N"),
    "thrust": Range(0.0, 2.0, "N"),
    "friction": Range(0.0, 0.5, "N m s/rad"),
    "noise": Range(0.0, 5.0, "deg"),
    "push": Range(-120.0, 120.0, "deg/s"),
    "Lw": Range(0.05, 0.6, "m"),
}
