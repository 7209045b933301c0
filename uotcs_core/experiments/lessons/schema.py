"""The format of lesson files (``lessons/*.toml``): vocabulary, keys, value types, checks.

Every key a lesson file may hold is declared here once, as a :class:`Key` with its type,
unit, allowed range and default; :func:`check_table` validates a parsed TOML table
against such a declaration and raises :class:`LessonError` naming the file, the dotted
key, the value and what is allowed. The checks that involve several keys (gains against
the controller kind, schedule times, outcomes against the schedule, a scenario's
defaults) follow. ``uotcs_core.lessons`` builds a ``Lesson`` from the checked values;
``docs/lessons.md`` documents the same table (a test keeps the two in step).

Ranges mirror the browser lab's input limits (the rig's mechanical stops bound the
setpoints), so a lesson that loads here can always be applied in the lab.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace

from ...control import AXIS_KINDS, DEFAULT_FMAX, TRAVEL_KINDS, ControllerConfig, gain_specs
from ...model.bench import PLANTS
from ...model.equilibrium import counterweight_length
from ...model.params import PARAM_NAMES, PARAM_UNITS, Params
from ...signals import AXES as SIGNAL_AXES, LIMITS
from ...controls import CONTROL_NAMES
from ..mystery import FAULT_NAMES, MAX_ONSET_S, SIZE_KEYS
from ..scenarios import SCENARIOS

_ELEV, _PITCH = LIMITS["elevation"], LIMITS["pitch"]  # setpoint and start ranges [deg]

__all__ = [
    "LessonError",
    "Key",
    "CONTROL_NAMES",
    "METRICS",
    "METRIC_LABELS",
    "metric_label",
    "unit_text",
    "quantity",
    "OP_TEXT",
    "STEP_METRICS",
    "WINDOW_METRICS",
    "THRUST_METRICS",
    "OPS",
    "AXES",
    "OUTCOME_AXES",
    "TOP_KEYS",
    "MISSING",
    "ScheduleEntry",
    "InitialState",
    "Outcome",
    "Controls",
    "Compare",
    "check_table",
    "check_value",
    "describe_allowed",
    "controller_config",
    "schedule_entries",
    "checked_outcomes",
    "rig_params",
    "inherited_defaults",
    "compare_config",
]

# The lab's controls a lesson can show, hide or lock: the registry ``uotcs_core.controls``
# (a live view: a control registered later is a valid lesson key too).
#: Metrics an outcome may check: name -> (unit, meaning). The step metrics are those of
#: ``uotcs_core.metrics.step_metrics`` (angles in degrees) and need a setpoint change of
#: the outcome's axis at its step; the others are measured over any window.
STEP_METRICS: dict[str, tuple[str, str]] = {
    "overshoot_pct": ("%", "excursion past the setpoint, % of the step"),
    "peak": ("deg", "extreme angle in the step direction"),
    "peak_time_s": ("s", "time of the peak after the step"),
    "rise_time_s": ("s", "10 % -> 90 % of the step"),
    "settling_time_s": ("s", "time after the step from which the angle stays within 2 % of the step"),
    "steady_state_error": ("deg", "setpoint minus final value"),
    "iae": ("deg s", "integral of |error|"),
    "itae": ("deg s^2", "integral of time x |error|"),
    "step_size": ("deg", "setpoint minus the angle at the step"),
}
WINDOW_METRICS: dict[str, tuple[str, str]] = {
    "final_value": ("deg", "mean angle over the last min(1 s, 5 %) of the window"),
    "max_value": ("deg", "largest angle in the window"),
    "min_value": ("deg", "smallest angle in the window"),
    "max_abs_error": ("deg", "largest |setpoint - angle| in the window"),
}
THRUST_METRICS: dict[str, tuple[str, str]] = {
    "effort": ("N^2 s", "integral of Ff^2 + Fb^2 (applied thrust)"),
    "max_thrust_N": ("N", "largest applied motor thrust"),
    "saturated_pct": ("%", "% of the window with a motor at a thrust limit (0 or f_max_N), saturation on"),
}
METRICS: dict[str, tuple[str, str]] = {**STEP_METRICS, **WINDOW_METRICS, **THRUST_METRICS}
#: What a student or instructor reads for a metric: words, never the identifier. One table
#: for the lessons' metrics and the studio's specification metrics
#: (``studio_specs.SPEC_METRICS``), which share some names; a test keeps both covered.
METRIC_LABELS: dict[str, str] = {
    "overshoot_pct": "overshoot",
    "peak": "peak angle",
    "peak_time_s": "peak time",
    "rise_time_s": "rise time",
    "settling_time_s": "settling time",
    "steady_state_error": "steady-state error",
    "iae": "integral of |error| (IAE)",
    "itae": "integral of time × |error| (ITAE)",
    "step_size": "step size",
    "final_value": "final angle",
    "max_value": "largest angle",
    "min_value": "smallest angle",
    "max_abs_error": "largest |error|",
    "effort": "thrust effort ∫(Ff² + Fb²) dt",
    "max_thrust_N": "largest thrust",
    "saturated_pct": "time at a thrust limit",
    # the studio's specification metrics
    "steady_state_error_deg": "steady-state error",
    "max_deviation_deg": "largest deviation",
    "recovery_time_s": "recovery time",
    "tracking_error_deg": "tracking error",
    "peak_thrust_N": "peak thrust",
    "time_on_stop_s": "time on a stop",
}
#: Units as they are printed for a reader (the tables above keep the ASCII names).
_UNIT_TEXT = {"deg": "°", "deg s": "°·s", "deg s^2": "°·s²", "N^2 s": "N²·s"}
#: Comparisons as a reader writes them.
OP_TEXT = {"<": "<", "<=": "≤", ">": ">", ">=": "≥"}


def metric_label(metric: str) -> str:
    """The words for ``metric`` (the identifier itself only for a metric no table knows)."""
    return METRIC_LABELS.get(metric, metric.replace("_", " "))


def unit_text(unit: str) -> str:
    """``unit`` as a reader sees it: "deg" -> "°", "N^2 s" -> "N²·s"."""
    return _UNIT_TEXT.get(unit, unit)


def quantity(value: float, unit: str) -> str:
    """``value`` with its unit: "5 %", "2°", "0.2 N"."""
    u = unit_text(unit)
    return f"{value:g}{u}" if u == "°" else f"{value:g} {u}".rstrip()


OPS: tuple[str, ...] = ("<", "<=", ">", ">=", "between")
AXES: tuple[str, ...] = SIGNAL_AXES  # the order of q
#: "motors" goes with the thrust metrics, an angle axis with the others.
OUTCOME_AXES: tuple[str, ...] = ("elevation", "pitch", "travel", "motors")

MAX_DURATION = 600.0  # s: ten minutes is a long lab exercise; the lab keeps 30 min of history
LW_RANGE = (0.05, 0.6)  # m: the lab's counterweight slider
DT = 0.002  # s: the simulator step; controller periods must be whole multiples of it
EPS = 1e-9  # s or rad: below this two times or setpoints are the same


class LessonError(ValueError):
    """A lesson file is not valid. The message names the file, the dotted key (e.g.
    ``schedule[2].elevation_deg``), the value and what is allowed; the parts are kept as
    attributes ``file``, ``key``, ``value``, ``allowed`` for an error card."""

    def __init__(self, file, key: str, value, problem: str, allowed: str):
        self.file, self.key, self.value, self.problem, self.allowed = str(file), key, value, problem, allowed
        super().__init__(f"{self.file}: {key} = {_show(value)}: {problem}. Allowed: {allowed}")


def _show(value) -> str:
    text = "(missing)" if value is MISSING else repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


MISSING = object()


@dataclass(frozen=True)
class Key:
    """One key of a lesson table.

    ``kind``: "str", "float", "int", "bool", "str_list", "table" (``sub`` = its keys, or
    None for a free-form table checked elsewhere), "table_list" (``sub`` = each item's
    keys), "number_or_pair" or "pair" ([from, to], from < to). ``lo``/``hi`` bound numbers (``open_lo``: lo excluded);
    ``choices`` lists the allowed strings.
    """

    kind: str
    doc: str
    default: object = None
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    choices: tuple | None = None
    required: bool = False
    sub: dict | None = field(default=None, compare=False)


def describe_allowed(key: Key) -> str:
    """What a key accepts, in words (used in messages and in the docs)."""
    if key.choices is not None:
        return "one of " + ", ".join(repr(c) for c in key.choices)
    if key.kind == "str":
        return "a string"
    if key.kind == "bool":
        return "true or false"
    if key.kind == "str_list":
        return "a list of strings"
    if key.kind in ("table", "table_list"):
        what = "a table" if key.kind == "table" else "an array of tables ([[...]])"
        return what + (" with keys " + ", ".join(key.sub) if key.sub else "")
    unit = f" {key.unit}" if key.unit else ""
    if key.lo is None and key.hi is None:
        rng = "any finite number"
    elif key.hi is None:
        rng = f"{'>' if key.open_lo else '>='} {key.lo:g}"
    else:
        rng = f"{key.lo:g} {'<' if key.open_lo else '<='} x <= {key.hi:g}"
    kind = "a whole number" if key.kind == "int" else "a number"
    if key.kind == "number_or_pair":
        kind = "a number (or [lo, hi] with op = 'between')"
    if key.kind == "pair":
        kind = "a range [from, to] with from < to, each"
    return f"{kind}, {rng}{unit}"


def _type_ok(key: Key, value) -> bool:
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    return {
        "str": isinstance(value, str),
        "float": number,
        "int": isinstance(value, int) and not isinstance(value, bool),
        "bool": isinstance(value, bool),
        "str_list": isinstance(value, list) and all(isinstance(v, str) for v in value),
        "table": isinstance(value, dict),
        "table_list": isinstance(value, list) and all(isinstance(v, dict) for v in value),
        "number_or_pair": number or _pair_ok(value),
        "pair": _pair_ok(value),
    }[key.kind]


def _pair_ok(value) -> bool:
    return (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )


#: Bounds that keep a hostile or broken file from tying up the server (issue 12).
MAX_LESSON_CHARS = 4_000_000  # ~80,000 schedule entries
MAX_TEXT_CHARS = 20_000  # one text (intro, a task, a label)
MAX_LIST_ITEMS = 100  # tasks, questions, names in a list


def check_value(file, path: str, key: Key, value):
    """``value`` converted (ints to floats, lists to tuples) if ``key`` allows it, else LessonError."""
    if not _type_ok(key, value):
        raise LessonError(file, path, _short(value), f"wrong type ({type(value).__name__})", describe_allowed(key))
    texts = [value] if key.kind == "str" else value if key.kind == "str_list" else []
    if key.kind == "str_list" and len(value) > MAX_LIST_ITEMS:
        raise LessonError(file, path, f"{len(value)} items", "too many", f"at most {MAX_LIST_ITEMS} items")
    for i, text in enumerate(texts):
        if len(text) > MAX_TEXT_CHARS:
            where = path if key.kind == "str" else f"{path}[{i}]"
            raise LessonError(
                file, where, f"{len(text)} characters", "too long", f"at most {MAX_TEXT_CHARS} characters"
            )
    if key.kind == "table_list":
        return tuple(check_table(file, f"{path}[{i}]", item, key.sub) for i, item in enumerate(value))
    if key.kind == "table":
        return check_table(file, path, value, key.sub) if key.sub is not None else value
    if key.kind == "str_list":
        if key.choices is not None:
            for i, item in enumerate(value):
                if item not in key.choices:
                    raise LessonError(file, f"{path}[{i}]", item, "unknown name", describe_allowed(key))
        return tuple(value)
    if key.choices is not None and value not in key.choices:
        raise LessonError(file, path, value, "not one of the allowed values", describe_allowed(key))
    if key.kind == "pair" and not float(value[0]) < float(value[1]):
        raise LessonError(file, path, value, "empty range", describe_allowed(key))
    if key.kind in ("float", "int", "number_or_pair", "pair"):
        numbers = value if isinstance(value, list) else [value]
        for v in numbers:
            v = float(v)
            below = key.lo is not None and (v <= key.lo if key.open_lo else v < key.lo)
            if not math.isfinite(v) or below or (key.hi is not None and v > key.hi):
                raise LessonError(file, path, value, "out of range", describe_allowed(key))
        if key.kind == "int":
            return int(value)
        return tuple(float(v) for v in value) if isinstance(value, list) else float(value)
    return value


def _short(value):
    """A value as an error message may quote it: long ones cut (a message is one line)."""
    text = repr(value)
    return value if len(text) <= 80 else text[:77] + "..."


def check_table(file, path: str, table: dict, keys: dict[str, Key]) -> dict:
    """Check every entry of ``table`` against ``keys``; returns only the keys given
    (converted), so that the caller can tell "set" from "left to its default"."""
    prefix = f"{path}." if path else ""
    out = {}
    for name, value in table.items():
        if name not in keys:
            raise LessonError(
                file, prefix + name, value, "unknown key", ("keys " + ", ".join(keys)) if keys else "no keys here"
            )
        out[name] = check_value(file, prefix + name, keys[name], value)
    for name, key in keys.items():
        if key.required and name not in table:
            raise LessonError(file, prefix + name, MISSING, "required key is missing", describe_allowed(key))
    return out


# ---------------------------------------------------------------------------- the key table
def _deg(doc, lo, hi, default=None, **kw):
    return Key("float", doc, default, "deg", lo, hi, **kw)


_CONTROLLER = {
    "elevation": Key("str", "elevation controller", "flc", choices=AXIS_KINDS),
    "pitch": Key("str", "pitch controller", "flc", choices=AXIS_KINDS),
    "travel": Key("str", "travel controller (a cascade that sets the pitch setpoint)", "off", choices=TRAVEL_KINDS),
    "share": Key(
        "float", "the paper's 'gain': share of the controller output per motor", 0.5, "", 0.0, 2.0, open_lo=True
    ),
    "feedforward": Key("bool", "add the eq. (8) trim thrust at the elevation setpoint", False),
    "anti_windup": Key("bool", "FLC conditional integration / PID back-calculation", True),
    "rule_table": Key(
        "str", "fuzzy rule table: MacVicar-Whelan or the paper's printed Table 3", "mvw", choices=("mvw", "paper")
    ),
    "period_s": Key("float", "controller sample period (a multiple of the 2 ms simulator step)", 0.01, "s", DT, 0.1),
    # Which gain names exist depends on the controller kind: lessons.py checks them.
    "gains": Key("table", "gain overrides per group: [controller.gains.elevation|pitch|travel|lqr]", {}, sub=None),
}

TOP_KEYS: dict[str, Key] = {
    "title": Key("str", "title shown in the lesson picker (required unless a scenario gives it)"),
    "summary": Key("str", "one line for the picker", ""),
    "group": Key("str", "heading the picker lists the lesson under", "Lessons"),
    "intro": Key("str", "markdown shown first in the lesson panel", ""),
    "tasks": Key("str_list", "markdown, one item per task", ()),
    "questions": Key("str_list", "markdown, one item per question", ()),
    "scenario": Key("str", "take the rig, start, steps and controller from this scenario (uotcs list)"),
    "curve": Key("str", "the scenario's curve label (a1, b1 ...); default its first curve"),
    "model": Key(
        "str", "'second' = massless main beam and pendulum link (reference [1])", "first", choices=("first", "second")
    ),
    "plant": Key(
        "str",
        "the rig flown: 'paper' = ideal, 'bench' = rotor lag, dead zone and encoders (uotcs_core.model.bench)",
        "paper",
        choices=tuple(PLANTS),
    ),
    "balance_at_deg": _deg("set Lw by eq. (8) so that the rig rests here with the motors off", _ELEV.lo, _ELEV.hi),
    "duration_s": Key("float", "length of the run", 25.0, "s", 0.0, MAX_DURATION, open_lo=True),
    "params": Key(
        "table",
        "parameter overrides, Params field names, SI units",
        {},
        sub={n: Key("float", f"Params.{n}", None, PARAM_UNITS[n]) for n in PARAM_NAMES},
    ),
    "initial": Key(
        "table",
        "start state",
        {},
        sub={
            "travel_deg": _deg("travel angle", -180.0, 180.0, 0.0),
            "elevation_deg": _deg("elevation angle (default: where the rig rests)", _ELEV.lo, _ELEV.hi),
            "pitch_deg": _deg("pitch angle", _PITCH.lo, _PITCH.hi, 0.0),
            "held": Key("bool", "start held by the trim thrust (the paper's 'initial thrust force')", False),
        },
    ),
    "controller": Key("table", "the main helicopter's controller", {}, sub=_CONTROLLER),
    "compare": Key(
        "table",
        "a second controller for the lab's ghost helicopter",
        None,
        sub={
            **_CONTROLLER,
            "curve": Key("str", "start from this curve of the lesson's scenario"),
            "label": Key("str", "legend of the ghost", "compare"),
        },
    ),
    "saturation": Key(
        "table",
        "per-motor thrust limits [0, f_max_N]",
        {},
        sub={
            "enabled": Key("bool", "clip each motor's thrust", True),
            "f_max_N": Key("float", "upper thrust limit per motor", DEFAULT_FMAX, "N", 0.05, 2.0),
        },
    ),
    "friction": Key(
        "table",
        "viscous joint friction (the paper's model has none)",
        {},
        sub={
            a: Key("float", f"{a} joint", 0.0, "N m s/rad", LIMITS["friction"].lo, LIMITS["friction"].hi) for a in AXES
        },
    ),
    "schedule": Key(
        "table_list",
        "time-tagged setpoint changes; a field left out keeps its value",
        (),
        sub={
            "t_s": Key(
                "float",
                "time of the change (strictly increasing, < duration_s)",
                None,
                "s",
                0.0,
                MAX_DURATION,
                required=True,
            ),
            "elevation_deg": _deg("elevation setpoint", _ELEV.lo, _ELEV.hi),
            "pitch_deg": _deg("pitch setpoint (not with a travel controller)", _PITCH.lo, _PITCH.hi),
            "travel_deg": _deg("travel setpoint (needs a travel controller)", -180.0, 180.0),
        },
    ),
    "controls": Key(
        "table",
        "which of the lab's controls are shown and which are locked",
        {},
        sub={
            "shown": Key("str_list", "controls shown (default: all)", CONTROL_NAMES, choices=CONTROL_NAMES),
            "locked": Key("str_list", "controls shown but not editable", (), choices=CONTROL_NAMES),
        },
    ),
    "mystery": Key(
        "table",
        "a hidden fault for each tab, drawn from this set (docs/diagnosis.md)",
        None,
        sub={
            "faults": Key(
                "str_list", "the faults a tab may get ('none': no fault)", None, choices=FAULT_NAMES, required=True
            ),
            "onset_s": Key(
                "pair",
                "when the fault starts, drawn in this range (before duration_s)",
                None,
                "s",
                0.0,
                MAX_ONSET_S,
                required=True,
            ),
            **{
                k: Key("pair", f"the size of a {what}, drawn in this range", default, unit, *allowed)
                for (k, (allowed, default, unit, _)), what in zip(
                    SIZE_KEYS.items(),
                    ("rotor's thrust loss", "bearing's extra friction", "encoder's bias (either sign)"),
                )
            },
        },
    ),
    "outcomes": Key(
        "table_list",
        "expected outcomes the student checks",
        (),
        sub={
            "axis": Key(
                "str", "angle axis, or 'motors' for the thrust metrics", None, choices=OUTCOME_AXES, required=True
            ),
            "metric": Key("str", "what is measured", None, choices=tuple(METRICS), required=True),
            "op": Key("str", "comparison", None, choices=OPS, required=True),
            "value": Key(
                "number_or_pair", "threshold in the metric's unit ([lo, hi] for 'between')", None, required=True
            ),
            "after_step": Key("int", "1 = the first schedule entry's window, 0 = from the start to it", 1, "", 0, 1000),
            "of": Key(
                "str", "which helicopter: the main one or the compare ghost", "main", choices=("main", "compare")
            ),
            "label": Key("str", "text shown to the student (default: generated)", ""),
        },
    ),
}


# ---------------------------------------------------------------------------- value types
@dataclass(frozen=True)
class ScheduleEntry:
    """At ``t_s`` [s] set these setpoints [deg]; ``None`` keeps the previous one."""

    t_s: float
    elevation_deg: float | None = None
    pitch_deg: float | None = None
    travel_deg: float | None = None


@dataclass(frozen=True)
class InitialState:
    """Start of the run [deg]; ``held``: held there by the trim thrust (else at rest)."""

    travel_deg: float = 0.0
    elevation_deg: float = 0.0
    pitch_deg: float = 0.0
    held: bool = False


@dataclass(frozen=True)
class Outcome:
    """``metric`` of ``axis`` ``op`` ``value``, measured in the window of step
    ``after_step`` (1 = from the first schedule entry to the next one or the end; 0 =
    from the start to the first entry), on the main helicopter or the ``compare`` ghost."""

    axis: str
    metric: str
    op: str
    value: float | tuple[float, float]
    after_step: int = 1
    of: str = "main"
    label: str = ""

    def describe(self) -> str:
        """The text the lesson panel shows, in words, e.g. 'elevation overshoot ≤ 5 % (step 1)'
        (the ghost's: "ghost's elevation settling time ≤ 10 s (step 1)")."""
        if self.label:
            return self.label
        unit = METRICS[self.metric][0]
        if self.op == "between":
            condition = f"between {quantity(self.value[0], unit)} and {quantity(self.value[1], unit)}"
        else:
            condition = f"{OP_TEXT[self.op]} {quantity(self.value, unit)}"
        where = "from the start" if self.after_step == 0 else f"step {self.after_step}"
        ghost = "ghost's " if self.of == "compare" else ""
        what = metric_label(self.metric) if self.axis == "motors" else f"{self.axis} {metric_label(self.metric)}"
        return f"{ghost}{what} {condition} ({where})"


@dataclass(frozen=True)
class Controls:
    """Which of the lab's controls (``CONTROL_NAMES``) are shown, and which are locked."""

    shown: frozenset = field(default_factory=lambda: frozenset(CONTROL_NAMES))  # read when made: a live registry
    locked: frozenset = frozenset()

    def is_shown(self, name: str) -> bool:
        return _control(name) in self.shown

    def is_locked(self, name: str) -> bool:
        return _control(name) in self.locked

    def is_editable(self, name: str) -> bool:
        return self.is_shown(name) and not self.is_locked(name)


def _control(name: str) -> str:
    if name not in CONTROL_NAMES:
        raise ValueError(f"unknown control {name!r}; valid names: {', '.join(CONTROL_NAMES)}")
    return name


@dataclass(frozen=True)
class Compare:
    """The ghost: its controller (same rig, saturation and setpoints) and its legend."""

    config: ControllerConfig
    label: str = "compare"


# ---------------------------------------------------------------------------- cross-key checks
def _gains(file, path, kinds: dict, given: dict, inherited: dict) -> dict:
    """Gain groups checked against the specs of the chosen controller kinds."""
    groups = {
        "lqr": "lqr" if kinds["elevation"] == "lqr" else None,
        "elevation": None if kinds["elevation"] == "lqr" else kinds["elevation"],
        "pitch": None if kinds["pitch"] == "lqr" else kinds["pitch"],
        "travel": kinds["travel"] if kinds["travel"] not in ("off", "lqr") else None,
    }
    valid = [g for g, k in groups.items() if k]
    out = {g: dict(v) for g, v in inherited.items() if groups.get(g)}
    for group, table in given.items():
        gpath = f"{path}.{group}"
        if group not in valid or not isinstance(table, dict):
            raise LessonError(
                file,
                gpath,
                table,
                "no such gain group for these controllers",
                f"a table for one of {', '.join(valid) or '(none)'}",
            )
        specs = gain_specs(groups[group], "elevation" if group == "lqr" else group)
        for name, value in table.items():
            spec = specs.get(name)
            if spec is None:
                raise LessonError(
                    file,
                    f"{gpath}.{name}",
                    value,
                    f"unknown gain of a {groups[group]} controller",
                    "gains " + ", ".join(specs),
                )
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not ok or not (math.isfinite(value) and spec.lo <= value <= spec.hi):
                raise LessonError(
                    file,
                    f"{gpath}.{name}",
                    value,
                    "wrong type" if not ok else "out of range",
                    f"a number, {spec.lo:g} <= x <= {spec.hi:g} {spec.unit} ({spec.label})",
                )
            out.setdefault(group, {})[name] = float(value)
    return out


def controller_config(file, path: str, given: dict, base: ControllerConfig) -> ControllerConfig:
    """``base`` with the checked keys of the ``[controller]``-like table ``given`` applied."""
    kinds = {a: given.get(a, getattr(base, a)) for a in ("elevation", "pitch", "travel")}
    # A gain set belongs to one controller kind: drop inherited gains of a replaced kind.
    kept = {g: v for g, v in base.gains.items() if g == "lqr" or kinds.get(g) == getattr(base, g)}
    gains = _gains(file, f"{path}.gains", kinds, given.get("gains", {}), kept)
    period = given.get("period_s", base.period)
    if abs(period / DT - round(period / DT)) > 1e-6:
        raise LessonError(
            file,
            f"{path}.period_s",
            period,
            "not a whole number of simulator steps",
            f"a multiple of {DT * 1000:g} ms, e.g. 0.01",
        )
    try:
        return replace(
            base,
            **kinds,
            gains=gains,
            period=period,
            **{k: given[k] for k in ("share", "feedforward", "anti_windup", "rule_table") if k in given},
        )
    except ValueError as exc:  # e.g. LQR on one axis only
        raise LessonError(file, path, kinds, str(exc), "elevation and pitch both 'lqr', or neither") from None


def schedule_entries(file, entries, duration: float, config: ControllerConfig) -> tuple[ScheduleEntry, ...]:
    """The checked ``[[schedule]]`` items: times increasing and inside the run, each axis controllable."""
    out, last = [], -math.inf
    for i, e in enumerate(entries):
        p = f"schedule[{i}]"
        if len(e) == 1:
            raise LessonError(file, p, e, "the entry changes no setpoint", "t_s plus at least one *_deg key")
        if e["t_s"] <= last:
            raise LessonError(
                file, f"{p}.t_s", e["t_s"], f"not after schedule[{i - 1}].t_s = {last:g}", "strictly increasing times"
            )
        if e["t_s"] >= duration:
            raise LessonError(
                file,
                f"{p}.t_s",
                e["t_s"],
                f"not before the end (duration_s = {duration:g})",
                f"0 <= t_s < {duration:g} s",
            )
        if "travel_deg" in e and config.travel == "off":
            raise LessonError(
                file,
                f"{p}.travel_deg",
                e["travel_deg"],
                "no travel controller to follow it",
                "travel_deg with controller.travel = 'flc', 'pid' or 'lqr'",
            )
        if "pitch_deg" in e and config.travel != "off":
            raise LessonError(
                file,
                f"{p}.pitch_deg",
                e["pitch_deg"],
                "the travel controller sets the pitch setpoint",
                "pitch_deg only with controller.travel = 'off'",
            )
        last = e["t_s"]
        out.append(ScheduleEntry(**e))
    return tuple(out)


def checked_outcomes(file, items, lesson) -> tuple[Outcome, ...]:
    """The ``[[outcomes]]`` items, checked against the built ``lesson`` (its schedule and ghost)."""
    out = []
    n = len(lesson.schedule)
    for i, o in enumerate(items):
        p = f"outcomes[{i}]"
        o = Outcome(**o)
        if o.after_step > n:
            raise LessonError(
                file,
                f"{p}.after_step",
                o.after_step,
                f"the schedule has {n} entries",
                f"0 to {n} (1 = the window of schedule[0])",
            )
        if (o.axis == "motors") != (o.metric in THRUST_METRICS):
            raise LessonError(
                file,
                f"{p}.axis",
                o.axis,
                f"does not go with metric {o.metric!r}",
                "axis = 'motors' exactly for " + ", ".join(THRUST_METRICS),
            )
        if o.op == "between" and not (isinstance(o.value, tuple) and o.value[0] < o.value[1]):
            raise LessonError(file, f"{p}.value", o.value, "op 'between' needs two numbers", "[lo, hi] with lo < hi")
        if o.op != "between" and isinstance(o.value, tuple):
            raise LessonError(file, f"{p}.value", list(o.value), f"op {o.op!r} needs one number", "a number")
        if o.of == "compare" and lesson.compare is None:
            raise LessonError(file, f"{p}.of", o.of, "the lesson has no [compare] ghost", "'main' or add [compare]")
        start, end = lesson.window(o.after_step)
        if end <= start:
            raise LessonError(file, f"{p}.after_step", 0, "schedule[0] is at t_s = 0: no time before it", f"1 to {n}")
        if o.axis != "motors":
            j = AXES.index(o.axis)
            before, after = lesson.setpoints(max(o.after_step - 1, 0))[j], lesson.setpoints(o.after_step)[j]
            if o.metric in STEP_METRICS and not (o.after_step and abs(after - before) > EPS):
                raise LessonError(
                    file,
                    f"{p}.metric",
                    o.metric,
                    f"the {o.axis} setpoint does not change at step {o.after_step}",
                    "a step metric where that axis steps, or final_value, max_value, min_value, max_abs_error",
                )
            if o.metric == "max_abs_error" and not math.isfinite(after):
                raise LessonError(
                    file,
                    f"{p}.metric",
                    o.metric,
                    f"the {o.axis} axis has no setpoint here",
                    "final_value, max_value or min_value",
                )
        out.append(o)
    return tuple(out)


# ---------------------------------------------------------------------------- rig and inheritance
def rig_params(file, top: dict, model: str, balance: float | None) -> tuple[Params, Params]:
    """(first-model base, params of ``model``): overrides, then the model, then eq. (8) at ``balance``."""
    overrides = top.get("params", {})
    try:
        base = Params().replace(**overrides)
    except (TypeError, ValueError):
        for name, value in overrides.items():  # find the field Params refused
            try:
                Params().replace(**{name: value})
            except (TypeError, ValueError) as exc:
                rule = re.search(r"must be (.*?), got", str(exc))
                raise LessonError(
                    file, f"params.{name}", value, "not a valid parameter value", rule.group(1) if rule else str(exc)
                ) from None
        raise
    params = base.second_model() if model == "second" else base
    if balance is not None:
        try:
            base = base.replace(Lw=counterweight_length(params, math.radians(balance)))
        except ValueError as exc:
            raise LessonError(file, "balance_at_deg", balance, str(exc), "an angle eq. (8) can balance") from None
        params = base.second_model() if model == "second" else base
    if not LW_RANGE[0] <= base.Lw <= LW_RANGE[1]:
        key, value = ("balance_at_deg", balance) if balance is not None else ("params.Lw", base.Lw)
        raise LessonError(
            file,
            key,
            value,
            f"gives Lw = {base.Lw:.4f} m, outside the lab's counterweight range",
            f"Lw from {LW_RANGE[0]} to {LW_RANGE[1]} m",
        )
    return base, params


def inherited_defaults(file, top: dict) -> dict:
    """Defaults of a lesson: plain ones, or those of the named scenario curve."""
    if "curve" in top and "scenario" not in top:
        raise LessonError(file, "curve", top["curve"], "a curve needs a scenario", "scenario = 'fig11' and curve")
    if "scenario" not in top:
        return dict(
            model="first",
            balance=None,
            initial={},
            controller=ControllerConfig(),
            saturation=(True, DEFAULT_FMAX),
            schedule=(),
            duration=25.0,
            linear=False,
            title=None,
            curve=None,
            summary="",
            intro="",
        )
    name = top["scenario"]
    if name not in SCENARIOS:
        raise LessonError(file, "scenario", name, "unknown scenario", "one of " + ", ".join(SCENARIOS))
    sc = SCENARIOS[name]
    labels = [c.label for c in sc.curves]
    label = top.get("curve", labels[0])
    if label not in labels:
        raise LessonError(file, "curve", label, f"{name} has no such curve", "one of " + ", ".join(labels))
    c = sc.curve(label)
    step = ScheduleEntry(0.0, sc.elevation_ref, sc.pitch_ref if c.pitch_step else 0.0)
    return dict(
        model=c.model,
        balance=sc.balance_at,
        controller=c.config(),
        saturation=(c.saturation, DEFAULT_FMAX),
        initial={"elevation_deg": sc.start_elevation, "held": sc.held_start},
        schedule=(step,),
        duration=sc.duration,
        linear=sc.linear,
        title=f"{sc.name}: {sc.title}",
        curve=c,
        summary=f"curve {c.label}: {c.description}",
        intro=sc.notes,
    )


def compare_config(file, top: dict, inh: dict, main: ControllerConfig) -> Compare | None:
    """The ghost: the main controller (or ``compare.curve`` of the scenario) with overrides."""
    if "compare" not in top:
        return None
    given = dict(top["compare"])
    base, label = main, given.pop("label", None)
    if "curve" in given:
        if inh["curve"] is None:
            raise LessonError(file, "compare.curve", given["curve"], "needs a scenario", "scenario = 'fig11'")
        sc, main_curve = SCENARIOS[top["scenario"]], inh["curve"]
        labels = [c.label for c in sc.curves]
        if given["curve"] not in labels:
            raise LessonError(
                file, "compare.curve", given["curve"], f"{sc.name} has no such curve", "one of " + ", ".join(labels)
            )
        c = sc.curve(given.pop("curve"))
        # The lab's ghost shares the main helicopter's rig, saturation and setpoints.
        if (c.saturation, c.model, c.pitch_step) != (main_curve.saturation, main_curve.model, main_curve.pitch_step):
            raise LessonError(
                file,
                "compare.curve",
                c.label,
                "the ghost shares the rig, saturation and setpoints",
                f"a curve of {sc.name} with the saturation, model and steps of {main_curve.label}",
            )
        base, label = c.config(), label or c.description
    return Compare(controller_config(file, "compare", given, base), label or "compare")
