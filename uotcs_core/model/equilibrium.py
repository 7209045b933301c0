"""Equilibria of the rig: the counterweight balance of eq. (8), trim thrust, resting angle.

Angles in rad, lengths in m, thrusts in N (per motor unless stated).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .dynamics import gravity, thrust_matrix
from .params import Params

__all__ = ["counterweight_length", "trim_thrust", "resting_elevation", "balanced"]

_LIMIT = math.radians(89.0)


def _check_elevation(elevation: float) -> float:
    elevation = float(elevation)
    if not math.isfinite(elevation) or abs(elevation) > _LIMIT:
        raise ValueError(
            f"elevation must be finite and within ±89° (±{_LIMIT:.4f} rad), "
            f"got {elevation!r} rad ({math.degrees(elevation):.1f}°)"
        )
    return elevation


def counterweight_length(params: Params, elevation: float, Ff: float = 0.0, Fb: float = 0.0) -> float:
    """Paper eq. (8): the Lw that holds the rig at ``elevation`` (zero pitch, at rest).

    Lw = [h (2mp + mh) tan ε + (2mp + mh) Laf + ma Lc − Laf (Ff + Fb) / (g cos ε)] / mc

    Raises ``ValueError`` if no positive Lw exists (the thrust alone would lift the rig).
    """
    e = _check_elevation(elevation)
    for name, value in (("Ff", Ff), ("Fb", Fb)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
    p = params
    m_rotor = 2.0 * p.mp + p.mh
    lw = (p.h * m_rotor * math.tan(e) + m_rotor * p.Laf + p.ma * p.Lc - p.Laf * (Ff + Fb) / (p.g * math.cos(e))) / p.mc
    if lw <= 0.0:
        raise ValueError(
            f"no counterweight position balances {math.degrees(e):.2f}° with Ff + Fb = {Ff + Fb} N "
            f"(eq. 8 gives Lw = {lw:.4f} m <= 0): reduce the thrust"
        )
    return lw


def balanced(params: Params, elevation: float, Ff: float = 0.0, Fb: float = 0.0) -> Params:
    """``params`` with Lw set by eq. (8) for this operating point."""
    return params.replace(Lw=counterweight_length(params, elevation, Ff, Fb))


def trim_thrust(params: Params, elevation: float, pitch: float = 0.0) -> float:
    """Equal per-motor thrust that holds ``elevation`` with the given counterweight.

    From the elevation row of eq. (3) at rest: g_ε(q) = B_ε(q)·(F, F). A negative value
    means the counterweight is too heavy to hold that angle with upward thrust.
    """
    e = _check_elevation(elevation)
    q = np.array([0.0, e, float(pitch)])
    lever = thrust_matrix(params, q)[1].sum()  # ∂τ_ε/∂F with both motors at F
    if abs(lever) < 1e-12:
        raise ValueError(f"the thrust has no elevation lever at pitch {pitch!r} rad")
    return float(gravity(params, q)[1] / lever)


def resting_elevation(params: Params) -> float:
    """Elevation where the rig comes to rest with the motors off (zero pitch) [rad].

    The root of the elevation gravity torque in (−90°, 90°); it is unique and stable
    because the rotor body hangs h below the beam axis.
    """

    def torque(e: float) -> float:
        return float(gravity(params, np.array([0.0, e, 0.0]))[1])

    lo, hi = -math.pi / 2 + 1e-9, math.pi / 2 - 1e-9
    if torque(lo) * torque(hi) > 0:  # pragma: no cover - impossible for valid Params (h > 0)
        raise ValueError("the gravity torque has no zero in (-90°, 90°)")
    return brentq(torque, lo, hi, xtol=1e-14, rtol=1e-14)
