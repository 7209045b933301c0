"""What the loop watches besides the physics: runaways, and whether it keeps real time.

**Runaways.** The model has no air drag, so a rig driven hard (FLC gains at their
maximum, saturation off, Lw at 0.05 m) can spin its travel up without bound -- 1.44e3
rad/s was seen, for minutes, with no word. No table-top rig moves like that: the
bound here is a speed of the rotor body, ``RUNAWAY_TIP_SPEED`` = 5 m/s (18 km/h), which
is far beyond what two motors of at most 2 N can hold against the air drag of a rotor
body, and far beyond every manoeuvre of the paper (rates of tens of °/s). With the
calibrated rig the bound is 5 m/s / Laf = 11 rad/s (650 °/s) for travel and elevation,
and 5 m/s / Lh = 38 rad/s (2,200 °/s) for pitch (the motors turn on the arm Lh about
the pitch axis). Beyond it the loop pauses the session and says why; Reset puts the
rig back at rest.

**Real time.** The loop drops wall time it cannot catch up (``LabLoop.max_lag``), so
under overload the simulation runs slower than it says. :class:`RealTimeMeter` keeps
the simulated-over-wall factor of the last ``window`` s and, below ``SHOW_BELOW``, the
reason: the loop's own work (too many sessions for one core) or a busy machine (the
loop thread waited for the CPU while its own work was small).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from uotcs_core.signals import AXES

__all__ = ["RUNAWAY_TIP_SPEED", "runaway_bounds", "runaway_problem", "RealTimeMeter", "SHOW_BELOW"]

RUNAWAY_TIP_SPEED = 5.0  # m/s of the rotor body (see the module docstring)
SHOW_BELOW = 0.98  # the status line shows the real-time factor below this


def runaway_bounds(params) -> np.ndarray:
    """The largest believable joint rates (travel, elevation, pitch) of ``params``'s rig, rad/s."""
    arm = max(params.Laf, 1e-3)
    return np.array([RUNAWAY_TIP_SPEED / arm, RUNAWAY_TIP_SPEED / arm, RUNAWAY_TIP_SPEED / max(params.Lh, 1e-3)])


def runaway_problem(x: np.ndarray, bounds: np.ndarray) -> str | None:
    """What runs away in state ``x`` (6,), in words, or None."""
    rates = np.abs(np.asarray(x, dtype=float)[3:6])
    over = np.flatnonzero(~(rates <= bounds))  # NaN counts as over
    if over.size == 0:
        return None
    i = int(over[0])
    return (
        f"the {AXES[i]} rate reached {math.degrees(rates[i]):.3g} °/s, beyond the {math.degrees(bounds[i]):.0f} °/s "
        f"a table-top rig can reach (its rotor body at {RUNAWAY_TIP_SPEED:g} m/s)"
    )


class RealTimeMeter:
    """Simulated wall time over elapsed wall time, over the last ``window`` s of ticks."""

    def __init__(self, window: float = 2.0):
        self.window = float(window)
        self._ticks: deque = deque()  # (wall s, dropped s, loop CPU s)
        self._sums = [0.0, 0.0, 0.0]

    def note(self, wall: float, dropped: float, cpu: float) -> None:
        self._ticks.append((wall, dropped, cpu))
        for k, v in enumerate((wall, dropped, cpu)):
            self._sums[k] += v
        while self._ticks and self._sums[0] - self._ticks[0][0] >= self.window:
            old = self._ticks.popleft()
            for k, v in enumerate(old):
                self._sums[k] -= v

    @property
    def factor(self) -> float:
        wall = self._sums[0]
        return 1.0 if wall < 0.25 * self.window else max(0.0, 1.0 - self._sums[1] / wall)

    def note_text(self) -> str | None:
        """The status line's note while the factor is below ``SHOW_BELOW``, else None."""
        f = self.factor
        if f >= SHOW_BELOW:
            return None
        busy = self._sums[2] / max(self._sums[0], 1e-9)
        why = (
            "the loop's own work needs more than a core (too many sessions)"
            if busy > 0.6
            else "the server machine is busy (the loop waited for the CPU)"
        )
        return f"**Overloaded:** running at {f:.2f}× real time — {why}"
