"""What a tab may change, and how far: input ranges, refusals and locked controls.

Every GUI-facing setter of ``app.inputs.StudentInputs`` validates through here, so a doctored
message gets the same answer as a widget: :class:`RefusedChange` (a ``ValueError``)
naming the value and what is allowed, and nothing applied. The ranges themselves are
the core's ``LIMITS`` (``uotcs_core.signals``). A lesson (or the instructor)
can lock any of the controls of the registry ``uotcs_core.controls`` (``CONTROL_NAMES``;
what a reader sees of each, ``CONTROL_LABELS``: the words of the control's widget labels,
never the identifier); a locked control's setter raises :class:`ControlLocked`, whatever
the page sends.
"""

from __future__ import annotations

from uotcs_core.controls import CONTROL_LABELS, CONTROL_NAMES
from uotcs_core.signals import OutOfRange

__all__ = ["RefusedChange", "ControlLocked", "is_plural", "control_list", "check_control_names"]


#: A requested change is refused (out of range, unknown, locked); nothing of it was
#: applied. The core's ``OutOfRange`` itself, so that a range check of ``LIMITS`` (the
#: core's) and the lab's own refusals are caught by one ``except``.
RefusedChange = OutOfRange


class ControlLocked(RefusedChange):
    """A requested change belongs to a control the lesson or the instructor has locked.

    ``why``: who locked it and why, e.g. "locked by the instructor — wait for the demo"
    (default: the lesson or the instructor)."""

    def __init__(self, name: str, what: str = "", why: str = ""):
        self.control = name
        label = CONTROL_LABELS[name]
        super().__init__(
            f"The {label} {'are' if is_plural(label) else 'is'} locked: {what or 'the change'} was "
            f"not applied ({why or 'locked by the lesson or the instructor'}); allowed: the controls "
            "that are not greyed out."
        )


def is_plural(label: str) -> bool:
    """Whether a label names several things ("gains", "model and rig")."""
    head = label.split(" (")[0]
    return " and " in label or head.endswith("s")


def control_list(names) -> str:
    """Control names as a reader lists them: "elevation setpoint, pitch setpoint"."""
    return ", ".join(CONTROL_LABELS[n] for n in names)


def check_control_names(names) -> frozenset:
    """``names`` as a frozenset, or RefusedChange naming the first unknown one."""
    out = frozenset(names)
    unknown = sorted(out - set(CONTROL_NAMES))
    if unknown:
        raise RefusedChange(f"unknown control {unknown[0]!r}; allowed: {', '.join(CONTROL_NAMES)}")
    return out
