"""Controller choice per axis with editable gains, manual thrust, and compare mode.

Every edit builds a new ``ControllerConfig`` and hands it to the session, which builds
the controller before anything changes; a refused edit (unknown combination, a gain out
of its range) puts the widget back and says why. The gain widgets of an axis are
rebuilt whenever its controller kind changes, from ``gain_specs`` (defaults, ranges,
units and labels live in the core, not here).
"""

from __future__ import annotations

from collections.abc import Mapping

import dataclasses
import threading

from uotcs_core.control import AXIS_KINDS, KIND_TITLES, TRAVEL_KINDS, ControllerConfig, gain_specs

from ..live.drivers import is_manual
from ..live.limits import RefusedChange
from ..notify import NOT_APPLIED, notify
from ..live.own_controller import OwnConfig
from ..live.session import Session
from ..live.typed_numbers import add_typed_number
from .common import bind, slider_range

__all__ = ["ControllerPanel", "COMPARE_PRESETS", "ghost_config"]


class _KindLabels(Mapping):
    """One title per kind, read from the core's registry at each use (control.kinds): a
    kind registered after this module was imported is in the next tab's dropdown too."""

    def __getitem__(self, name):
        if name not in AXIS_KINDS:
            raise KeyError(name)
        return KIND_TITLES[name]

    def __iter__(self):
        return iter(AXIS_KINDS)

    def __len__(self) -> int:
        return len(AXIS_KINDS)


KIND_LABELS = _KindLabels()
TRAVEL_LABELS = {"off": "off (travel free)", "flc": "FLC cascade", "pid": "PID cascade", "lqr": "LQR"}
SHARES = {"½ (each motor gets half)": 0.5, "1 (each motor gets all)": 1.0}
TABLES = {"MacVicar-Whelan": "mvw", "paper (Table 3)": "paper"}
CUSTOM_TABLE = "custom (edited in the Inside tab)"
# The ghost of compare mode: (elevation, pitch) kinds, with their default gains.
COMPARE_PRESETS = {
    "PID / PID (fig. 11 b)": ("pid", "pid"),
    "FLC / FLC": ("flc", "flc"),
    "FLC / PD (fig. 14)": ("flc", "pd"),
    "PD / PD": ("pd", "pd"),
    "LQR": ("lqr", "lqr"),
}


def _key(mapping: dict, value) -> str:
    return next(k for k, v in mapping.items() if v == value)


def _table_label(rule_table) -> str:
    """Dropdown label of a config's rule table; an edited 7×7 table shows as custom."""
    return _key(TABLES, rule_table) if isinstance(rule_table, str) else CUSTOM_TABLE


def _apply_table_choice(panel, label: str) -> None:
    # "custom" is shown, not chosen: the table itself is edited in the Inside tab.
    if label in TABLES:
        panel._apply(rule_table=TABLES[label])


def ghost_config(main: ControllerConfig, preset: str) -> ControllerConfig:
    """The compare-mode controller: the preset's kinds with default gains, otherwise the
    main controller's settings (share, feedforward, rule table, period, travel loop)."""
    e, p = COMPARE_PRESETS[preset]
    if isinstance(main, OwnConfig):  # the ghost flies a built-in kind beside the operator's class
        main = ControllerConfig()
    travel = main.travel
    if e == "lqr":
        travel = "off" if travel == "off" else "lqr"
    elif travel == "lqr":
        travel = "pid"
    gains = {"travel": main.gains["travel"]} if travel == main.travel and "travel" in main.gains else {}
    return dataclasses.replace(main, elevation=e, pitch=p, travel=travel, gains=gains)


def _groups(cfg: ControllerConfig) -> list[tuple[str, str]]:
    """(gain group, kind) pairs whose gains the student can edit."""
    if isinstance(cfg, OwnConfig):  # the operator's class has its gains in its file
        return []
    if cfg.elevation == "lqr":
        return [("lqr", "lqr")]
    out = [] if is_manual(cfg) else [("elevation", cfg.elevation), ("pitch", cfg.pitch)]
    if cfg.travel != "off":
        out.append(("travel", cfg.travel))
    return out


class ControllerPanel:
    """The "Controller" tab of one session."""

    def __init__(self, gui, session: Session, view, own=None):
        self.gui, self.session, self.view = gui, session, view
        self.own = own  # the lab's app.own_controller.OwnController (uotcs-lab --controller), or None
        self.client = session.client
        now = session.inputs.snapshot()
        cfg = now.config or ControllerConfig(elevation="manual", pitch="manual")
        self._build_kinds(cfg)
        # The lesson panel hides these folders with their controls (lesson_controls).
        self.options_folder = gui.add_folder("options", expand_by_default=False)
        with self.options_folder:
            self._build_options(cfg)
        self.gains_folder = gui.add_folder("gains")
        self.gain_handles: list = []
        self._gains_lock = threading.RLock()
        self.manual_folder = gui.add_folder("manual thrust (both axes manual)")
        with self.manual_folder:
            self._build_manual(now.manual_u)
        self.compare_folder = gui.add_folder("compare mode")
        with self.compare_folder:
            self.compare = gui.add_checkbox(
                "show a ghost helicopter",
                now.compare_on,
                hint="A translucent second rig with another controller, same setpoints and parameters",
            )
            self.preset = gui.add_dropdown("ghost controller (elevation / pitch)", tuple(COMPARE_PRESETS))
        self.compare.on_update(self._compare_changed)
        self.preset.on_update(self._compare_changed)
        self.rebuild_gains()
        if now.compare_on:  # e.g. a lesson starts with a ghost
            view.show_ghost(True)

    def _build_kinds(self, cfg: ControllerConfig) -> None:
        gui = self.gui
        self.kinds = {}
        for axis in ("elevation", "pitch"):
            own = [self.own.label] if self.own is not None else []
            dd = gui.add_dropdown(
                f"{axis} controller",
                [KIND_LABELS[k] for k in AXIS_KINDS] + own,
                initial_value=self.kind_label(cfg, axis),
            )
            dd.on_update(self._kind_changed(axis, dd))
            self.kinds[axis] = dd
        self.travel = gui.add_dropdown(
            "travel controller",
            [TRAVEL_LABELS[k] for k in TRAVEL_KINDS],
            initial_value=TRAVEL_LABELS[cfg.travel],
            hint="A cascade: the travel loop sets the pitch setpoint",
        )
        bind(
            self.client,
            self.travel,
            lambda v: self._apply(travel=_key(TRAVEL_LABELS, v)),
            lambda: TRAVEL_LABELS[self._cfg().travel],
        )

    def _build_options(self, cfg: ControllerConfig) -> None:
        gui, client = self.gui, self.client
        self.share = gui.add_dropdown(
            "controller output per motor (gain)",
            tuple(SHARES),
            initial_value=_key(SHARES, cfg.share),
            hint="The paper's 'gain ½' and 'gain 1' curves",
        )
        bind(client, self.share, lambda v: self._apply(share=SHARES[v]), lambda: _key(SHARES, self._cfg().share))
        self.table = gui.add_dropdown(
            "fuzzy rule table", tuple(TABLES) + (CUSTOM_TABLE,), initial_value=_table_label(cfg.rule_table)
        )
        bind(client, self.table, lambda v: _apply_table_choice(self, v), lambda: _table_label(self._cfg().rule_table))
        self.ff = gui.add_checkbox(
            "trim feedforward (eq. 8)", cfg.feedforward, hint="Adds the thrust that holds the elevation setpoint"
        )
        bind(client, self.ff, lambda v: self._apply(feedforward=bool(v)), lambda: self._cfg().feedforward)
        self.aw = gui.add_checkbox(
            "anti-windup", cfg.anti_windup, hint="The paper's fig. 3b has none; the reproduced figures turn it off"
        )
        bind(client, self.aw, lambda v: self._apply(anti_windup=bool(v)), lambda: self._cfg().anti_windup)

    def _build_manual(self, manual_u) -> None:
        inputs = self.session.inputs
        lo, hi = slider_range("thrust")
        self.manual = {}
        for i, name in enumerate(("Ff", "Fb")):
            motor = "front" if name == "Ff" else "back"
            h = self.gui.add_slider(f"{name} {motor} motor (N)", lo, hi, 0.005, float(manual_u[i]))
            bind(
                self.client,
                h,
                lambda v, n=name: inputs.set_manual_thrust(**{n: v}),
                lambda i=i: float(inputs.snapshot().manual_u[i]),
            )
            self.manual[name] = h

    def kind_label(self, cfg, axis: str) -> str:
        """The axis' dropdown label for ``cfg`` ("own: Class" for the operator's class)."""
        return self.own.label if isinstance(cfg, OwnConfig) else KIND_LABELS[getattr(cfg, axis)]

    def _cfg(self) -> ControllerConfig:
        return self.session.inputs.snapshot().config or ControllerConfig(elevation="manual", pitch="manual")

    # ------------------------------------------------------------------ edits
    def _apply(self, **changes) -> None:
        if isinstance(self._cfg(), OwnConfig) and not {"elevation", "pitch"} & set(changes):
            raise RefusedChange(
                f"{self.own.label} has no options here: its file sets everything; choose a built-in kind to use them"
            )
        base = self._cfg()
        base = ControllerConfig() if isinstance(base, OwnConfig) else base  # leaving the operator's class
        try:
            new = dataclasses.replace(base, **changes)
        except (TypeError, ValueError) as exc:
            raise RefusedChange(str(exc)) from None
        self.session.inputs.set_controller(new)
        if {"elevation", "pitch", "travel"} & set(changes):
            self.rebuild_gains()
        if self.compare.value:
            self._compare_changed(None)

    def _kind_changed(self, axis: str, dd):
        other = "pitch" if axis == "elevation" else "elevation"

        def _(event) -> None:
            if event.client is None:
                return
            if self.own is not None and dd.value == self.own.label:
                self._choose_own()
                return
            kind = _key(KIND_LABELS, dd.value)
            cfg = self._cfg()
            if isinstance(cfg, OwnConfig):  # leaving the operator's class: from the default design
                cfg = ControllerConfig()
            changes = {axis: kind}
            # LQR is one law for both axes: choosing it (or leaving it) on one moves the other.
            if kind == "lqr" or getattr(cfg, other) == "lqr":
                changes[other] = kind
            if kind != "lqr" and cfg.travel == "lqr":
                changes["travel"] = "off"
            if kind == "lqr" and cfg.travel not in ("off", "lqr"):
                changes["travel"] = "lqr"
            # A new kind starts from its default gains; the other groups keep theirs.
            changed = {a for a, k in changes.items() if k != getattr(cfg, a)}
            drop = changed | ({"lqr"} if changed & {"elevation", "pitch"} else set())
            changes["gains"] = {g: v for g, v in cfg.gains.items() if g not in drop}
            try:
                self._apply(**changes)
            except RefusedChange as exc:
                notify(self.client, NOT_APPLIED, exc)
            self._sync_dropdowns()

        return _

    def _choose_own(self) -> None:
        """Fly the operator's class (reloaded if its file changed); a file that does not
        load is a notification, the controller stays."""
        try:
            self.session.inputs.set_controller(self.own.config())
        except (RefusedChange, ValueError) as exc:
            notify(self.client, NOT_APPLIED, exc)
        self.rebuild_gains()
        self._sync_dropdowns()
        if self.compare.value:
            self._compare_changed(None)

    def _sync_dropdowns(self) -> None:
        cfg = self._cfg()
        for axis, dd in self.kinds.items():
            if dd.value != self.kind_label(cfg, axis):
                dd.value = self.kind_label(cfg, axis)
        if self.travel.value != TRAVEL_LABELS[cfg.travel]:
            self.travel.value = TRAVEL_LABELS[cfg.travel]

    def rebuild_gains(self) -> None:
        """Gain fields for the controller the session has now. The student's thread (a kind
        changed here) and another's (a lesson installed or pushed) may both call it: the
        lock makes one rebuild finish before the next reads the config and starts."""
        with self._gains_lock:
            for h in self.gain_handles:
                h.remove()
            cfg = self._cfg()
            self.manual_folder.visible = is_manual(cfg)
            self.gain_handles = self._gain_fields(cfg)  # whole: other threads read the list

    def _gain_fields(self, cfg: ControllerConfig) -> list:
        out = []
        with self.gains_folder:
            if isinstance(cfg, OwnConfig):
                out.append(
                    self.gui.add_markdown(
                        f"**{self.own.label}** from `{self.own.path.name}`, sampled every "
                        f"{cfg.period * 1000:g} ms: its gains are in its file, which is "
                        "loaded again when it changes."
                    )
                )
            for group, kind in _groups(cfg):
                title = "LQR weights" if group == "lqr" else f"{group} {KIND_LABELS[kind]}"
                out.append(self.gui.add_markdown(f"**{title}**"))
                specs = gain_specs(kind, "elevation" if group == "lqr" else group)
                current = cfg.gains.get(group, {})
                for name, spec in specs.items():
                    value = float(current.get(name, spec.default))
                    # A text field, parsed on the server: a number box would turn "1e6" into 16.
                    h = add_typed_number(
                        self.gui,
                        self.client,
                        f"{name} ({spec.unit})",
                        value,
                        lo=spec.lo,
                        hi=spec.hi,
                        unit=spec.unit,
                        hint=spec.label,
                        apply=lambda v, g=group, n=name: self._set_gain(g, n, v),
                        current=lambda g=group, n=name, d=spec.default: self._cfg().gains.get(g, {}).get(n, d),
                    )
                    out.append(h)
        return out

    def _set_gain(self, group: str, name: str, value: float) -> None:
        cfg = self._cfg()
        gains = {g: dict(v) for g, v in cfg.gains.items()}
        gains.setdefault(group, {})[name] = float(value)
        self._apply(gains=gains)

    def _compare_changed(self, event) -> None:
        if event is not None and event.client is None:
            return
        try:
            on = bool(self.compare.value) and not is_manual(self.session.inputs.snapshot().config)
            if self.compare.value and not on:
                raise RefusedChange("compare mode needs a controller on the main rig, not manual thrust")
            self.session.inputs.set_compare(on, ghost_config(self._cfg(), self.preset.value) if on else None)
            self.view.show_ghost(on)
        except RefusedChange as exc:
            notify(self.client, NOT_APPLIED, exc)
            self.compare.value = self.session.inputs.snapshot().compare_on
