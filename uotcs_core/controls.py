"""The registry of the lab's controls: one entry per control a lesson can show, hide or lock.

Each :class:`Control` says, once, everything other modules need to know about it: its
name (the lesson key, the instructor's lock, the refusal), the words a reader sees (lock
messages, the instructor's dropdown, the class overview), the range of its value
(a key of ``signals.LIMITS``) and which changes of the session's inputs made through it
freeze the steps being measured (``app.step_events``). Read by the lesson schema
(``CONTROL_NAMES``: choices of ``[controls]``), the lab's refusals and labels
(``app.limits``), its step events, its widgets' lookup (``app.panels.lesson_controls``:
each control's own widgets) and the instructor's desk.

Adding a control is one ``register(Control(...))`` here plus its own code: the widget, its
setter on ``app.inputs.StudentInputs`` and the line of ``lesson_controls.widgets_of``
that finds its widgets (docs/design.md, "Recipes").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .registry import Attribute, Names
from .signals import LIMITS

__all__ = ["Control", "register", "unregister", "control", "CONTROLS", "CONTROL_NAMES", "CONTROL_LABELS"]


@dataclass(frozen=True)
class Control:
    """One control of the lab.

    ``label``: what a student or instructor reads for it, the words of its widgets' labels
    (a test checks each word against a real tab's labels). ``limit``: the ``LIMITS`` key of
    its value (None: not a number). ``freezes``: ``(InputValues field, reason)`` pairs -- a
    change of that field alters the response, so the steps being measured stop there, with
    the reason ("sensor noise change"). ``meaning``: one line for the docs and the schema.
    """

    name: str
    label: str
    meaning: str
    limit: str | None = None
    freezes: tuple[tuple[str, str], ...] = ()

    def __post_init__(self):
        if not self.name.isidentifier():
            raise ValueError(f"a control's name is one identifier (a lesson key), got {self.name!r}")
        if self.limit is not None and self.limit not in LIMITS:
            raise ValueError(f"control {self.name!r}: unknown limit {self.limit!r}; valid: {list(LIMITS)}")


_CONTROLS: dict[str, Control] = {}


def register(entry: Control) -> Control:
    """Add ``entry`` (a name already taken is refused: a control is one thing everywhere)."""
    if entry.name in _CONTROLS:
        raise ValueError(f"control {entry.name!r} exists already")
    _CONTROLS[entry.name] = entry
    return entry


def unregister(name: str) -> None:
    """Remove control ``name`` (tests add throwaway controls)."""
    _CONTROLS.pop(name)


def control(name: str) -> Control:
    """The entry of control ``name``; ValueError naming the valid ones."""
    try:
        return _CONTROLS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown control {name!r}; valid names: {', '.join(_CONTROLS)}") from None


class _Entries(Mapping):
    """name -> Control, read at each use."""

    def __getitem__(self, name):
        return _CONTROLS[name]

    def __iter__(self):
        return iter(_CONTROLS)

    def __len__(self) -> int:
        return len(_CONTROLS)


#: Live views: each control's entry, the names in registration order, each one's label.
CONTROLS: Mapping = _Entries()
CONTROL_NAMES: Sequence = Names(_CONTROLS)
CONTROL_LABELS: Mapping = Attribute(_CONTROLS, "label")

for _c in (
    Control(
        "elevation_setpoint", "elevation setpoint", "the elevation setpoint slider and its step buttons", "elevation"
    ),
    Control("pitch_setpoint", "pitch setpoint", "the pitch setpoint slider and its step buttons", "pitch"),
    Control("travel_setpoint", "travel setpoint", "the travel setpoint slider and its step buttons", "travel"),
    Control(
        "controller",
        "controllers and options",
        "the controller kind per axis and its options (rule table, anti-windup, feed-forward, travel loop)",
    ),
    Control("gains", "gains", "the controller's gain fields"),
    Control("thrust", "manual thrust", "the manual thrust sliders", "thrust"),
    Control(
        "saturation",
        "saturation and Fmax",
        "saturation on/off and Fmax",
        "f_max",
        (("saturation", "saturation change"),),
    ),
    Control(
        "counterweight", "counterweight Lw and balance", "the counterweight slider and the eq. (8) balance button", "Lw"
    ),
    Control(
        "model",
        "model and rig",
        "the first/second model and the rig (paper, bench)",
        None,
        (("model", "model change"), ("plant", "rig change")),
    ),
    Control("friction", "friction", "the joint friction sliders", "friction", (("friction", "friction change"),)),
    Control("disturbance", "disturbance pushes", "the push buttons", "push"),
    Control("noise", "sensor noise", "the sensor noise slider", "noise", (("noise_rad", "sensor noise change"),)),
    Control("compare", "compare mode", "compare mode (the ghost) and its preset"),
    Control("run", "run (play, pause, step, reset) and speed", "play/pause/step/reset and the speed", "speed"),
    Control("frames", "DH frames", "the DH frames toggle"),
    Control("export", "downloads (CSV and PNG)", "the CSV and PNG downloads"),
):
    register(_c)
del _c
