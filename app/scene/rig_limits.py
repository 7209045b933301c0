"""Which hard limit of the rig a helicopter is on now: a motor's saturation, a joint's stop.

The facts come from what the loop already holds for a rig (``run_state.Rig``): the
commanded thrust ``u_cmd``, the thrust after saturation ``u`` and the joint angles, read
against the session's ``Saturation`` and the rig's ``Stops`` (``uotcs_core.model.limits``).
The scene draws them on the rig (``HelicopterScene.show_limits``) and the run panel's
status line says why it matters, in one line. No viser here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uotcs_core.model.limits import LAB_STOPS, Saturation, Stops
from uotcs_core.signals import AXES

__all__ = ["LimitFacts", "limit_facts", "FREE"]

MOTORS = ("front", "back")
_CLIP_EPS = 1e-9  # N: a command this far beyond a limit is clipped, not rounding noise
_STOP_EPS = 1e-6  # rad: the kernels hold a joint exactly at its stop; this is float slack


@dataclass(frozen=True)
class LimitFacts:
    """The limits one rig sits on.

    Attributes
    ----------
    motors : (str | None, str | None)
        Per motor (front, back): ``"low"`` (the command asks for less than ``f_min``),
        ``"high"`` (more than ``f_max``), or None.
    stops : (int, int, int)
        Per joint (``AXES`` order): -1 on its lower stop, +1 on its upper stop, 0 free.
    f_min, f_max : float
        The saturation's limits, N (for the words).
    stop_deg : tuple of (float, float) or None
        The stops per joint in degrees (for the words), None for a free joint.
    """

    motors: tuple = (None, None)
    stops: tuple = (0, 0, 0)
    f_min: float = 0.0
    f_max: float = 0.0
    stop_deg: tuple = (None, None, None)

    @property
    def any(self) -> bool:
        return any(m is not None for m in self.motors) or any(self.stops)

    @property
    def key(self) -> tuple:
        """What the picture depends on (compare it to send only changes)."""
        return self.motors, self.stops, self.f_max

    def reasons(self) -> list[str]:
        """One short sentence per limit, e.g. ``"front motor at 0 N: cannot pull the beam down"``."""
        out = []
        low = [m for m, s in zip(MOTORS, self.motors) if s == "low"]
        high = [m for m, s in zip(MOTORS, self.motors) if s == "high"]
        if low:  # thrust only pushes: a rotor at 0 N cannot pull its end of the beam down
            who = "both motors" if len(low) == 2 else f"{low[0]} motor"
            out.append(f"{who} at {_newtons(self.f_min)} N: cannot pull the beam down")
        if high:
            who = "both motors" if len(high) == 2 else f"{high[0]} motor"
            out.append(f"{who} at its maximum {_newtons(self.f_max)} N: cannot push any harder")
        for axis, side, deg in zip(AXES, self.stops, self.stop_deg):
            if side and deg is not None:
                where = "lower" if side < 0 else "upper"
                way = {
                    "elevation": ("lower", "higher"),
                    "pitch": ("further", "further"),
                    "travel": ("further", "further"),
                }[axis][0 if side < 0 else 1]
                out.append(
                    f"{'beam' if axis == 'elevation' else axis} on its {where} stop "
                    f"({deg[0 if side < 0 else 1]:+g}°): {axis} cannot go {way}"
                )
        return out

    def line(self) -> str:
        """The reasons as one line ('' if the rig is within every limit)."""
        return "; ".join(self.reasons())


FREE = LimitFacts()


def _newtons(f: float) -> str:
    return f"{f:.3g}"


def limit_facts(u_cmd, u, saturation: Saturation, q, stops: Stops = LAB_STOPS) -> LimitFacts:
    """The limits a rig is on, from its commanded and applied thrust and its angles.

    Parameters
    ----------
    u_cmd, u : array_like, shape (2,)
        (Ff, Fb) as commanded and as applied after saturation, N.
    saturation : Saturation
        The motors' limits the loop applied (disabled: no motor is ever "at" a limit).
    q : array_like, shape (3,)
        (travel, elevation, pitch), rad.
    stops : Stops
        The rig's mechanical stops.
    """
    motors = [None, None]
    if saturation.enabled:
        for i, (cmd, applied) in enumerate(zip(u_cmd, u)):
            if cmd < saturation.f_min - _CLIP_EPS and applied <= saturation.f_min:
                motors[i] = "low"
            elif cmd > saturation.f_max + _CLIP_EPS and applied >= saturation.f_max:
                motors[i] = "high"
    lo, hi = stops.arrays()
    q = np.asarray(q, dtype=float)
    on = tuple(int(-1 if q[i] <= lo[i] + _STOP_EPS else (1 if q[i] >= hi[i] - _STOP_EPS else 0)) for i in range(3))
    deg = tuple(
        None
        if not (math.isfinite(lo[i]) and math.isfinite(hi[i]))
        else (round(math.degrees(lo[i]), 6), round(math.degrees(hi[i]), 6))
        for i in range(3)
    )
    return LimitFacts(tuple(motors), on, float(saturation.f_min), float(saturation.f_max), deg)
