"""A studio test's ramps, torque pulses and faults, played live on one rig of a tab.

"Fly it" installs the test as a lesson (``studio_lessons.flight_lesson``, which carries
the test as ``Lesson.flight``). The loop plays the lesson's setpoint steps like any
lesson's. What a schedule cannot say:

* the test's **faults and torque pulses** ride on the rig's plant side, a
  ``uotcs_core.stepper.RigState`` (``Rig.fly_test``): the same object, asked at the same
  samples and steps, that ``simulate`` steps the instant run with, so the live flight is the
  instant run bit for bit;
* the test's **ramps** are setpoints sample by sample: ``reference(t)``, asked by the loop
  at every controller sample, as ``simulate`` asks ``reference=test.reference``.

A mystery fault round's hidden faults (``InputValues.hidden_faults``, ``app.mystery_round``)
ride the same way: the rig gets hooks whose fault is the test's faults and the hidden ones
together (or the hidden ones alone, in any lesson or the free lab).

Each rig has its own :class:`FlightHooks`: a stuck encoder remembers the angle that rig read.
"""

from __future__ import annotations

import numpy as np

from uotcs_core.experiments.studio.faults import Faults

__all__ = ["FlightHooks"]


class FlightHooks:
    """The live side of ``test``'s disturbance, faults and ramps (see the module doc), with
    ``hidden`` faults beside them (``test`` None: those alone)."""

    def __init__(self, test, hidden=()):
        self.test = test
        self.disturbance = test.disturbance() if test is not None else None
        faults = tuple(test.faults) if test is not None else ()
        if hidden:  # a fresh hook either way: its stuck encoders read afresh
            self.fault = Faults(faults + tuple(hidden))
        else:
            self.fault = test.fault_hook() if test is not None else None
        self.ramps = test is not None and any(c.ramp_s > 0 for c in test.changes)

    @classmethod
    def of(cls, lesson, hidden=()) -> "FlightHooks | None":
        """Hooks for a rig flying ``lesson`` with ``hidden`` faults; None unless it flies a
        test that needs them or has hidden faults."""
        test = getattr(lesson, "flight", None)
        hooks = None if test is None and not hidden else cls(test, hidden)
        return hooks if hooks is not None and (hooks.disturbance or hooks.fault or hooks.ramps) else None

    def reference(self, t: float, held: np.ndarray) -> np.ndarray:
        """The test's setpoints at ``t``; where it has none, the lab's own (which no
        controller reads there: ``record_trajectory`` writes NaN for them)."""
        r = self.test.reference(t)
        return np.where(np.isnan(r), held, r)
