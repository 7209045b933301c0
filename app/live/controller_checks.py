"""Controller settings that build but cannot fly, refused when they are set.

An LQR is designed lazily, at its first sample, for the setpoint of the moment. Weights
inside their ranges can still leave the Riccati equation without a stabilising
solution (``q_travel = 0`` and ``q_int = 0`` with travel control: the travel mode is
then invisible to the cost and cannot be steered), and the session used to fail at
its first sample and stay failed. :func:`check_flyable` designs the LQR at the ends
of the elevation setpoint range and at the current setpoint before anything is
published, and raises ``RefusedChange`` naming the weights instead.
"""

from __future__ import annotations

import functools
import math

from uotcs_core import Params
from uotcs_core.control.lqr import lqr_gain
from uotcs_core.signals import LIMITS

from .limits import RefusedChange

__all__ = ["check_flyable"]


@functools.lru_cache(maxsize=256)
def _design_problem(params: Params, gains: tuple, travel: bool, elevation: float) -> str | None:
    try:
        lqr_gain(params, elevation, dict(gains), travel=travel)
    except (ValueError, ArithmeticError) as exc:  # numpy's LinAlgError is a ValueError
        return str(exc)
    return None


def check_flyable(params: Params, cfg, elevation_ref: float = 0.0) -> None:
    """Raise RefusedChange if controller ``cfg`` cannot be designed for ``params`` at
    some elevation setpoint the lab allows (``elevation_ref``, rad: the current one)."""
    if cfg is None or getattr(cfg, "elevation", None) != "lqr":
        return
    gains = tuple(sorted(dict(cfg.gains.get("lqr", {})).items()))
    travel = cfg.travel == "lqr"
    lo, hi = LIMITS["elevation"].lo, LIMITS["elevation"].hi
    for deg in sorted({lo, hi, round(math.degrees(elevation_ref), 3)}):
        problem = _design_problem(params, gains, travel, math.radians(deg))
        if problem is not None:
            shown = ", ".join(f"{k} = {v:g}" for k, v in gains) or "the default weights"
            raise RefusedChange(
                f"controller not changed: the LQR with {shown} has no stabilising design at an elevation "
                f"setpoint of {deg:g}° ({problem}). Allowed: weights whose cost sees every mode, e.g. "
                f"q_travel > 0 or q_int > 0{' with travel control' if travel else ''}"
            )
