"""A studio test's ramps, torque pulses and faults, played live on one rig of a tab.

"Fly it" installs the test as a lesson (``studio_lessons.flight_lesson``, which carries
the test as ``Lesson.flight``). The loop plays the lesson's setpoint steps like any
lesson's; what a schedule cannot say comes from here, asked exactly where and with the
arguments ``uotcs_core.simulation.simulate`` asks its hooks, so the live flight is the
instant run bit for bit:

=====================  ==========================================  ==========================
hook                   asked                                       in ``simulate``
=====================  ==========================================  ==========================
``reference(t)``       every controller sample, when the test      ``reference=test.reference``
                       ramps (otherwise the schedule's steps)
``measure(t, x)``      every controller sample, before the         ``fault.measure``
                       bench's encoders
``thrust(t, u)``       ideal rig: at the sample, held over the     ``fault.thrust``
                       period; bench: every step, after the lag
``friction(t, fr)``    every controller sample                     ``fault.friction``
``torques(k, n, dt)``  for every step ``k … k+n-1``                ``disturbance``
=====================  ==========================================  ==========================

A rig with hooks is stepped on its own (``simulation.step_with_torque``, the kernel of a
disturbed headless run), one per tab flying such a test. Each rig has its own
:class:`FlightHooks`: a stuck encoder remembers the angle that rig read.
"""

from __future__ import annotations

import numpy as np

from uotcs_core.simulation import disturbance_torques

__all__ = ["FlightHooks"]


class FlightHooks:
    """The live side of ``test``'s disturbance, faults and ramps (see the module doc)."""

    def __init__(self, test):
        self.test = test
        self.disturbance = test.disturbance()
        self.fault = test.fault_hook()  # a fresh one: its stuck encoders read afresh
        self.ramps = any(c.ramp_s > 0 for c in test.changes)
        self.friction_now: np.ndarray | None = None  # the friction in force since the last sample

    @classmethod
    def of(cls, lesson) -> "FlightHooks | None":
        """Hooks for a rig flying ``lesson``; None unless it flies a test that needs them."""
        test = getattr(lesson, "flight", None)
        hooks = None if test is None else cls(test)
        return hooks if hooks is not None and (hooks.disturbance or hooks.fault or hooks.ramps) else None

    def reference(self, t: float, held: np.ndarray) -> np.ndarray:
        """The test's setpoints at ``t``; where it has none, the lab's own (which no
        controller reads there: ``record_trajectory`` writes NaN for them)."""
        r = self.test.reference(t)
        return np.where(np.isnan(r), held, r)

    def measure(self, t: float, x: np.ndarray) -> np.ndarray:
        return x if self.fault is None else np.asarray(self.fault.measure(t, x), dtype=float)

    def thrust(self, t: float, u: np.ndarray) -> np.ndarray:
        return u if self.fault is None else np.asarray(self.fault.thrust(t, u), dtype=float).reshape(2)

    def friction(self, t: float, fr) -> np.ndarray:
        fr = np.asarray(fr, dtype=float)
        self.friction_now = fr if self.fault is None else np.asarray(self.fault.friction(t, fr),
                                                                      dtype=float).reshape(3)
        return self.friction_now

    def torques(self, k: int, n: int, dt: float) -> np.ndarray:
        """(n, 3) torques [N m] of the steps ``k … k+n-1`` (their start times ``j·dt``, the
        same floats as ``simulate``'s ``arange(N)·dt``)."""
        return disturbance_torques(self.disturbance, (k + np.arange(n)) * dt)
