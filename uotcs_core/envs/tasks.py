"""The tasks an episode can pose: where the rig starts and which setpoints it must track.

Both tasks fly the rig of the paper's fig. 11 (counterweight balanced by eq. (8) at −30°,
so that it rests there with the motors off) and start from that rest.

==========  ==================================================================================
task        episode
==========  ==================================================================================
fig11       the paper's fig. 11: elevation step −30° → 0°, pitch held at 0°, 25 s; no chance
random      a new setpoint every 5 s for 20 s: elevation uniform in −30…30°, pitch uniform
            in −10…10° (drawn at reset from the episode's random generator)
==========  ==================================================================================
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..experiments.scenarios import get_scenario

__all__ = ["Task", "TASKS", "task"]

_FIG11 = get_scenario("fig11")


@dataclass(frozen=True)
class Task:
    """One task (module table). Angles in degrees here, radians from ``draw`` and ``start``."""

    name: str
    description: str
    duration_s: float
    start_elevation_deg: float
    hold_s: float  # each setpoint is held this long (the last one to the end)
    elevation_deg: tuple[float, float]  # the setpoints' range (lo == hi: a fixed setpoint)
    pitch_deg: tuple[float, float]

    @property
    def n_setpoints(self) -> int:
        return max(1, math.ceil(self.duration_s / self.hold_s - 1e-9))

    def start(self) -> np.ndarray:
        """The state at reset (6,) [rad, rad/s]: at rest."""
        return np.array([0.0, math.radians(self.start_elevation_deg), 0.0, 0.0, 0.0, 0.0])

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """The episode's setpoints (n_setpoints, 2): (elevation, pitch) [rad], in order.

        A task without a range draws nothing, so its episodes do not depend on the seed.
        """
        lo, span = self._range
        if self._fixed:
            return np.broadcast_to(lo, (self.n_setpoints, 2)).copy()
        return lo + span * rng.random((self.n_setpoints, 2))

    # Worked out once: an autoreset of the vector env draws row by row (each row has its own
    # generator, as a single env has), and these small numpy calls were most of the cost.
    @functools.cached_property
    def _range(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.radians([self.elevation_deg[0], self.pitch_deg[0]])
        hi = np.radians([self.elevation_deg[1], self.pitch_deg[1]])
        return lo, hi - lo

    @functools.cached_property
    def _fixed(self) -> bool:
        return bool(np.all(self._range[1] == 0.0))


TASKS: dict[str, Task] = {
    "fig11": Task(
        "fig11",
        "the paper's fig. 11: elevation step −30° → 0° from rest, pitch 0°",
        duration_s=_FIG11.duration,
        start_elevation_deg=_FIG11.start_elevation,
        hold_s=_FIG11.duration,
        elevation_deg=(_FIG11.elevation_ref,) * 2,
        pitch_deg=(_FIG11.pitch_ref,) * 2,
    ),
    "random": Task(
        "random",
        "random setpoints: elevation −30…30°, pitch −10…10°, a new one every 5 s",
        duration_s=20.0,
        start_elevation_deg=_FIG11.start_elevation,
        hold_s=5.0,
        elevation_deg=(-30.0, 30.0),
        pitch_deg=(-10.0, 10.0),
    ),
}


def task(name) -> Task:
    """The task ``name`` (or a Task as it is); ValueError naming the allowed ones."""
    if isinstance(name, Task):
        return name
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; allowed: {', '.join(TASKS)}")
    return TASKS[name]
