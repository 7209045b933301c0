"""A lesson's control names mapped onto one tab's widgets: shown, locked, and following.

A lesson (and the instructor, class-wide) decides which of ``CONTROL_NAMES`` a student
sees and may change. For one tab this module

* finds the widgets of each name (:func:`widgets_of`; the gain fields are looked up
  afresh each time, since the Controller tab rebuilds them when a kind changes);
* works out what holds now (:func:`control_states`: the lesson's ``[controls]``, with
  the instructor's "locked"/"unlocked" overrides on top) and applies it
  (:func:`apply_controls`): ``visible``/``disabled`` on the widgets (a locked button
  group is hidden: viser 1.1.1 cannot grey one out), and
  ``StudentInputs.set_locks`` so that the session's setters refuse a locked change whatever
  message arrives;
* drops GUI messages aimed at a locked widget before viser runs its callbacks
  (``viser_compat.install_gate``), which also covers the widgets that change no session
  state (the DH-frames toggle, the PNG download); where viser's internals differ there is
  no gate and the session's locks alone refuse;
* makes the widgets follow changes made by code -- the schedule moving a setpoint, a
  lesson being loaded or pushed (:class:`Follower`). viser runs ``on_update`` when
  Python assigns ``handle.value``; the lab's callbacks ignore such calls
  (``event.client is None``), and the follower assigns only values that differ, and
  never to a widget the student touched in the last ``USER_GRACE_S``, so it cannot
  fight a slider being dragged.
"""

from __future__ import annotations

import math
import time

from viser import GuiButtonGroupHandle

from uotcs_core.experiments.lessons.schema import CONTROL_NAMES
from uotcs_core.signals import AXES, LIMITS

from .. import viser_compat
from ..live.drivers import is_manual
from ..live.session import Session
from .controller import CUSTOM_TABLE, KIND_LABELS, SHARES, TABLES, TRAVEL_LABELS
from .rig import MODELS, RIGS

__all__ = ["widgets_of", "control_states", "apply_controls", "Follower", "USER_GRACE_S"]

USER_GRACE_S = 1.0  # s after a student's own change during which the follower leaves a widget alone


def widgets_of(handles: dict, name: str) -> list:
    """The input widgets of control ``name`` in a tab built by ``build_session_ui``."""
    sp, cp, rig, run = handles["setpoints"], handles["controller"], handles["rig"], handles["run"]
    if name.endswith("_setpoint"):
        axis = name[: -len("_setpoint")]
        return [sp[axis], sp[f"{axis}_steps"]]
    table = {
        "controller": lambda: [*cp.kinds.values(), cp.travel, cp.share, cp.table, cp.ff, cp.aw],
        "gains": lambda: [h for h in cp.gain_handles if hasattr(h, "disabled")],  # not the titles
        "thrust": lambda: list(cp.manual.values()),
        "saturation": lambda: [rig["saturation"], rig["f_max"]],
        "counterweight": lambda: [rig["lw"], rig["balance"]],
        "model": lambda: [rig["model"], rig["plant"]],
        "friction": lambda: [rig[f"friction_{a}"] for a in AXES],
        "disturbance": lambda: [rig[f"push_{a}"] for a in ("elevation", "pitch", "travel")],
        "noise": lambda: [rig["noise"]],
        "compare": lambda: [cp.compare, cp.preset],
        "run": lambda: [run["run"], run["speed"]],
        "frames": lambda: [handles["display"]["frames"]],
        "export": lambda: [handles["export"]["csv"], handles["export"]["png"]],
    }
    if name in table:
        return table[name]()
    # a control registered elsewhere (uotcs_core.controls): its own panel code lists its widgets here
    return list(handles.get("controls", {}).get(name, ()))


def control_states(lesson, overrides: dict) -> dict[str, tuple[bool, bool]]:
    """name -> (shown, locked) for every control.

    ``lesson``: the session's lesson (None: everything shown and free); ``overrides``:
    the instructor's ``{name: "locked" | "unlocked"}``. "unlocked" also shows a control
    the lesson hides: the instructor means the class to use it.
    """
    out = {}
    for name in CONTROL_NAMES:
        shown = lesson is None or lesson.controls.is_shown(name)
        locked = lesson is not None and lesson.controls.is_locked(name)
        state = overrides.get(name)
        if state == "locked":
            locked = True
        elif state == "unlocked":
            shown, locked = True, False
        out[name] = (shown, locked)
    return out


def _set(handle, prop: str, value) -> None:
    # viser compares before it sends, so re-applying an unchanged state costs no message.
    if handle is None or viser_compat.is_removed(handle) or not hasattr(handle, prop):
        return
    if getattr(handle, prop) != value:
        try:
            setattr(handle, prop, value)
        except RuntimeError:  # removed meanwhile (its tab closed): nothing left to show
            pass


def _hint(handle, text, saved: dict) -> None:
    """Show ``text`` as ``handle``'s hint (its own hint kept in ``saved``), or, with None,
    give it its own hint back."""
    if not hasattr(handle, "hint") or viser_compat.is_removed(handle):
        return
    entry = saved.get(id(handle))
    if entry is not None and entry[0] is not handle:  # a removed widget's id, reused
        saved.pop(id(handle))
        entry = None
    if text is not None:
        if entry is None:
            saved[id(handle)] = (handle, handle.hint)
        _set(handle, "hint", text)
    elif entry is not None:
        _set(handle, "hint", saved.pop(id(handle))[1])


def apply_controls(
    session: Session, handles: dict, states: dict, *, hints: dict | None = None, saved: dict | None = None
) -> dict[str, str]:
    """Show, hide, enable and disable this tab's widgets; lock the session's setters.

    ``hints``: ``{control: text}`` shown as the hint of each locked control's widgets (who
    locked it and why: a greyed widget says so); ``saved`` keeps their own hints, given
    back on unlocking (the caller's, one per tab).

    Returns ``{widget uuid: control name}`` for the message gate. Hidden controls are
    locked too: what a student cannot see, a hand-made message must not change.
    """
    session.inputs.set_locks({n for n, (shown, locked) in states.items() if locked or not shown})
    cp = handles["controller"]
    hints = hints or {}
    saved = {} if saved is None else saved
    uuids = {}
    for name, (shown, locked) in states.items():
        for h in widgets_of(handles, name):
            if isinstance(h, GuiButtonGroupHandle):
                _set(h, "visible", shown and not locked)  # viser cannot grey out a button group
            else:
                _set(h, "visible", shown)
                _set(h, "disabled", locked)
                _hint(h, hints.get(name) if locked else None, saved)
            uuid = viser_compat.widget_uuid(h)
            if uuid is not None:  # None: no gate either (see viser_compat)
                uuids[uuid] = name
    # Folders that would stand empty go too.
    _set(cp.gains_folder, "visible", states["gains"][0])
    _set(cp.manual_folder, "visible", states["thrust"][0] and is_manual(session.inputs.snapshot().config))
    _set(cp.compare_folder, "visible", states["compare"][0])
    _set(cp.options_folder, "visible", states["controller"][0])
    return uuids


def _close(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-9)
        except (TypeError, ValueError):
            return False
    return a == b


def _label(mapping: dict, value):
    """The dropdown label of ``value``, or None if the widget cannot show it (e.g. a
    lesson's share of 0.8, an edited rule table): then the widget is left as it is."""
    return next((k for k, v in mapping.items() if v == value), None)


class Follower:
    """Keeps one tab's value widgets equal to its session's values.

    ``follow()`` runs from the loop thread at the lesson-panel rate and from the code
    that installs a lesson; the caller serialises the two (``LessonPanel.ui_lock``).
    """

    def __init__(self, session: Session, handles: dict, clock=time.time):
        self.session, self.handles, self.clock = session, handles, clock
        # id(widget) -> when the follower last assigned it. viser stamps a widget when it
        # is created, too: that is no touch of the student's.
        self._set_at: dict[int, float] = {id(h): h.update_timestamp for h, _ in self.targets()}

    def targets(self) -> list:
        """(handle, value the session says it should show) for every followed widget."""
        s, h = self.session.inputs.snapshot(), self.handles
        sp, cp, rig = h["setpoints"], h["controller"], h["rig"]
        out = []
        for i, axis in enumerate(AXES):
            lim = LIMITS[axis]
            deg = round(math.degrees(float(s.ref[i])) * 2.0) / 2.0  # the slider's 0.5° grid
            out.append((sp[axis], min(max(deg, lim.lo), lim.hi)))
        out += [
            (h["run"]["speed"], s.speed),
            (rig["model"], _label(MODELS, s.model)),
            (rig["plant"], _label(RIGS, s.plant)),
            (rig["lw"], round(s.base_params.Lw, 4)),
            (rig["saturation"], s.saturation.enabled),
            (rig["f_max"], s.saturation.f_max),
            (rig["noise"], math.degrees(s.noise_rad)),
            (cp.manual["Ff"], float(s.manual_u[0])),
            (cp.manual["Fb"], float(s.manual_u[1])),
            (cp.compare, s.compare_on),
        ]
        out += [(rig[f"friction_{a}"], float(s.friction[i])) for i, a in enumerate(AXES)]
        cfg = s.config
        if cfg is not None:
            out += [(cp.kinds[a], cp.kind_label(cfg, a)) for a in ("elevation", "pitch")]
            out += [
                (cp.travel, TRAVEL_LABELS.get(cfg.travel)),
                (cp.share, _label(SHARES, cfg.share)),
                (cp.table, _label(TABLES, cfg.rule_table) if isinstance(cfg.rule_table, str) else CUSTOM_TABLE),
                (cp.ff, cfg.feedforward),
                (cp.aw, cfg.anti_windup),
            ]
        return out

    def follow(self) -> int:
        """Assign every widget whose value differs from the session's; returns how many."""
        now = self.clock()
        changed = 0
        for handle, value in self.targets():
            if value is None or viser_compat.is_removed(handle) or _close(handle.value, value):
                continue
            stamp = handle.update_timestamp
            touched = stamp > self._set_at.get(id(handle), 0.0) + 1e-6
            if touched and now - stamp < USER_GRACE_S:
                continue  # the student's change may still be on its way to the session
            try:
                handle.value = value
            except Exception:  # one odd widget must not stop the others from following
                self.session.log.exception("a widget could not follow its value")
                continue
            self._set_at[id(handle)] = handle.update_timestamp
            changed += 1
        return changed
