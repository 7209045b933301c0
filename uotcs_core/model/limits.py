"""The rig's hard limits: the motors' thrust saturation and the joints' mechanical stops.

Both are parts of the rig, not of a controller: the simulation applies them, and a
controller only *knows* the saturation (for its anti-windup).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..signals import AXES, DEFAULT_FMAX, ELEVATION_STOP_DEG, PITCH_STOP_DEG

__all__ = ["Saturation", "Stops", "LAB_STOPS"]


@dataclass(frozen=True)
class Saturation:
    """Per-motor thrust limits [N]: the paper's "saturation with zero lower limits"."""

    enabled: bool = True
    f_max: float = DEFAULT_FMAX
    f_min: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.f_max) and math.isfinite(self.f_min)) or self.f_max <= self.f_min:
            raise ValueError(
                f"saturation needs finite f_min < f_max [N], got f_min={self.f_min!r}, f_max={self.f_max!r}"
            )

    def apply(self, u):
        u = np.asarray(u, dtype=float)
        # = np.clip, without its wrapper's cost on the lab's two-element calls
        return np.minimum(np.maximum(u, self.f_min), self.f_max) if self.enabled else u


@dataclass(frozen=True)
class Stops:
    """Mechanical stops [rad]: ``(low, high)`` per joint, ``None`` = free. Contact is
    inelastic: the angle is held at the stop and the velocity into it removed."""

    travel: tuple[float, float] | None = None
    elevation: tuple[float, float] | None = (math.radians(-ELEVATION_STOP_DEG), math.radians(ELEVATION_STOP_DEG))
    pitch: tuple[float, float] | None = (math.radians(-PITCH_STOP_DEG), math.radians(PITCH_STOP_DEG))

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
        for i, name in enumerate(AXES):
            limits = getattr(self, name)
            if limits is not None:
                a, b = map(float, limits)
                if not a < b:
                    raise ValueError(f"stop for {name} needs low < high, got {limits!r}")
                lo[i], hi[i] = a, b
        return lo, hi


#: The rig's mechanical range, as the lab and the lessons fly it (the paper's runs have none).
LAB_STOPS = Stops()
