"""Specifications: pass/fail limits on a studio test's measured metrics, and their sheet.

A :class:`Spec` says "``metric`` of ``axis`` ≤ ``max``", either at one event of the test
(``event = k``, 1-based, in time order) or at every event where the metric is measured
(``event = None``: the worst value counts). Every metric is "smaller is better", so one
upper limit is all a spec needs.

=======================  =====  ===========  ===================================================
metric                   unit   where        definition
=======================  =====  ===========  ===================================================
overshoot_pct            %      step, ramp   excursion past the new setpoint, % of the change
settling_time_s          s      step, ramp   from the event until the angle stays within 2 % of
                                             the change (of the setpoint) to the window's end
rise_time_s              s      step, ramp   10 % → 90 % of the change
steady_state_error_deg   deg    any event    |setpoint − final value| at the window's end
max_deviation_deg        deg    hold         largest |setpoint − angle| in the window of an event
                                             that leaves this axis' setpoint alone (a push, a
                                             fault, another axis' step)
recovery_time_s          s      hold         from the event until |setpoint − angle| stays
                                             ≤ 0.5° to the window's end (0: never left the band)
tracking_error_deg       deg    ramp         largest |setpoint − angle| while the ramp runs
peak_thrust_N            N      run          largest applied thrust of either motor (axis "motors")
time_on_stop_s           s      run          time a joint sits on a mechanical stop (axis "any"
                                             or one joint)
=======================  =====  ===========  ===================================================

A value that cannot be measured (never settled, never recovered) is ∞ and fails.
Specs come from the test (``[[specs]]`` in its TOML file, or the standard test's) or
from a file of their own (``uotcs test --spec FILE``), which replaces the test's.
"""

from __future__ import annotations

import csv
import io
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ...signals import AXES
from ..lessons.schema import Key, LessonError, check_table, metric_label, quantity

__all__ = [
    "Spec",
    "SpecResult",
    "SPEC_METRICS",
    "SPEC_KEYS",
    "parse_specs",
    "load_specs",
    "check_specs",
    "evaluate_specs",
    "spec_sheet_rows",
    "spec_sheet_csv",
    "spec_sheet_markdown",
    "RECOVERY_BAND_DEG",
]

RECOVERY_BAND_DEG = 0.5

#: metric -> (unit, where it is measured, meaning). "where": "step" = events that step or
#: ramp this axis, "ramp" = ramps only, "hold" = events that leave this axis' setpoint
#: alone, "any" = every event where the axis has a setpoint, "run" = the whole run.
SPEC_METRICS: dict[str, tuple[str, str, str]] = {
    "overshoot_pct": ("%", "step", "excursion past the new setpoint, % of the change"),
    "settling_time_s": ("s", "step", "time until the angle stays within 2 % of the change"),
    "rise_time_s": ("s", "step", "10 % -> 90 % of the change"),
    "steady_state_error_deg": ("deg", "any", "|setpoint - final value| at the end of the event's window"),
    "max_deviation_deg": ("deg", "hold", "largest |setpoint - angle| while the setpoint holds (push, fault)"),
    "recovery_time_s": ("s", "hold", f"time until |setpoint - angle| stays within {RECOVERY_BAND_DEG:g} deg"),
    "tracking_error_deg": ("deg", "ramp", "largest |setpoint - angle| while the ramp runs"),
    "peak_thrust_N": ("N", "run", "largest applied thrust of either motor"),
    "time_on_stop_s": ("s", "run", "time a joint sits on a mechanical stop"),
}


def default_axis(metric: str) -> str:
    return {"peak_thrust_N": "motors", "time_on_stop_s": "any"}.get(metric, "elevation")


def _axes_of(metric: str) -> tuple[str, ...]:
    if metric == "peak_thrust_N":
        return ("motors",)
    if metric == "time_on_stop_s":
        return ("any",) + AXES
    return AXES


@dataclass(frozen=True)
class Spec:
    """``metric`` of ``axis`` must be at most ``max`` (unit of the metric), at ``event``
    (1-based) or, with None, at every event where it is measured."""

    metric: str
    axis: str = "elevation"
    max: float = math.inf
    event: int | None = None
    label: str = ""

    def __post_init__(self):
        if self.metric not in SPEC_METRICS:
            raise ValueError(f"unknown spec metric {self.metric!r}; valid: {', '.join(SPEC_METRICS)}")
        if self.axis not in _axes_of(self.metric):
            raise ValueError(
                f"{self.metric} is not measured on {self.axis!r}; valid: {', '.join(_axes_of(self.metric))}"
            )
        if isinstance(self.max, bool) or not isinstance(self.max, (int, float)) or math.isnan(self.max):
            raise ValueError(f"spec limit max must be a number, got {self.max!r}")
        if self.event is not None and (
            isinstance(self.event, bool) or not isinstance(self.event, int) or self.event < 1
        ):
            raise ValueError(f"spec event must be a whole number >= 1 (or None for every event), got {self.event!r}")
        if self.event is not None and self.where == "run":
            raise ValueError(f"{self.metric} is measured over the whole run: it takes no event")

    @property
    def unit(self) -> str:
        return SPEC_METRICS[self.metric][0]

    @property
    def where(self) -> str:
        return SPEC_METRICS[self.metric][1]

    def describe(self) -> str:
        """e.g. 'elevation overshoot_pct <= 10 % (every step/ramp)'."""
        if self.label:
            return self.label
        scope = (
            {
                "run": "whole run",
                "step": "every step/ramp",
                "ramp": "every ramp",
                "hold": "every hold",
                "any": "every event",
            }[self.where]
            if self.event is None
            else f"event {self.event}"
        )
        return f"{self.axis} {self.metric} <= {self.max:g} {self.unit} ({scope})"

    def words(self) -> str:
        """What the Studio tab shows: :meth:`describe` in words (``lesson_schema.METRIC_LABELS``),
        e.g. 'elevation overshoot ≤ 10 % (every step/ramp)'; the command line keeps the
        identifiers of ``describe`` (its output is read by scripts)."""
        if self.label:
            return self.label
        scope = (
            {
                "run": "whole run",
                "step": "every step/ramp",
                "ramp": "every ramp",
                "hold": "every hold",
                "any": "every event",
            }[self.where]
            if self.event is None
            else f"event {self.event}"
        )
        what = {"motors": metric_label(self.metric), "any": f"{metric_label(self.metric)} (any joint)"}.get(
            self.axis, f"{self.axis} {metric_label(self.metric)}"
        )
        return f"{what} ≤ {quantity(self.max, self.unit)} ({scope})"


@dataclass(frozen=True)
class SpecResult:
    """A spec measured on a run: the worst ``value`` (at ``event``, None for the run) and
    whether it passed."""

    spec: Spec
    value: float
    event: int | None
    passed: bool

    def line(self) -> str:
        """One line of ``uotcs test``: PASS/FAIL, the spec, the measured value."""
        where = "" if self.event is None else f" at event {self.event}"
        value = "not measurable" if math.isnan(self.value) else f"{self.value:.4g} {self.spec.unit}"
        return f"{'PASS' if self.passed else 'FAIL'}  {self.spec.describe()}: measured {value}{where}"


# ---------------------------------------------------------------------------- checking, evaluating
def _applies(spec: Spec, event_metrics) -> bool:
    """Whether ``event_metrics`` (one event's {axis: {metric: value}}) measure ``spec``."""
    return spec.metric in event_metrics.get(spec.axis, {})


def check_specs(specs, test, events=None) -> None:
    """ValueError if a spec names an event the test does not have, or measures nothing.

    ``test``: the StudioTest; ``events``: its events (default ``test.events()``).
    """
    events = test.events() if events is None else events
    for s in specs:
        if s.where == "run":
            continue
        if s.event is not None and s.event > len(events):
            raise ValueError(f"spec '{s.describe()}': the test has {len(events)} event(s)")
        chosen = [events[s.event - 1]] if s.event is not None else events
        if not any(s.metric in test.measured_metrics(e).get(s.axis, ()) for e in chosen):
            where = f"event {s.event} ({chosen[0].description})" if s.event is not None else "any event of the test"
            raise ValueError(
                f"spec '{s.describe()}': {s.metric} of {s.axis} is not measured at {where} "
                f"(it needs: {SPEC_METRICS[s.metric][1]})"
            )


def evaluate_specs(specs, run_metrics: dict, event_metrics: list[dict]) -> tuple[SpecResult, ...]:
    """Each spec against the measured metrics: ``run_metrics`` {axis: {metric: value}} of
    the whole run, ``event_metrics`` one such dict per event (in order)."""
    out = []
    for s in specs:
        if s.where == "run":
            value, event = run_metrics.get(s.axis, {}).get(s.metric, math.nan), None
        else:
            found = [
                (m[s.axis][s.metric], k)
                for k, m in enumerate(event_metrics, start=1)
                if (s.event is None or s.event == k) and _applies(s, m)
            ]
            # the worst event decides; NaN (not measurable) is worse than anything
            value, event = (
                max(found, key=lambda vk: math.inf if math.isnan(vk[0]) else vk[0]) if found else (math.nan, s.event)
            )
        out.append(SpecResult(s, float(value), event, bool(value <= s.max)))
    return tuple(out)


# ---------------------------------------------------------------------------- files
SPEC_KEYS: dict[str, Key] = {
    "metric": Key("str", "what is measured", None, choices=tuple(SPEC_METRICS), required=True),
    "axis": Key(
        "str",
        "the axis ('motors' for peak_thrust_N, 'any' or a joint for time_on_stop_s)",
        None,
        choices=AXES + ("motors", "any"),
    ),
    "max": Key("float", "upper limit, in the metric's unit", None, required=True),
    "event": Key("int", "only at this event (1 = the first, in time order); default every event", None, "", 1, 1000),
    "label": Key("str", "text shown instead of the generated one", ""),
}


def parse_specs(items, file="<specs>", path: str = "specs") -> tuple[Spec, ...]:
    """Specs from the checked ``[[specs]]`` tables of a TOML file; LessonError naming the key."""
    out = []
    for i, item in enumerate(items):
        p = f"{path}[{i}]"
        if not isinstance(item, dict):
            raise LessonError(file, p, item, "not a table", "[[specs]] tables")
        given = check_table(file, p, item, SPEC_KEYS)
        axis = given.get("axis", default_axis(given["metric"]))
        try:
            out.append(Spec(given["metric"], axis, given["max"], given.get("event"), given.get("label", "")))
        except ValueError as exc:
            raise LessonError(file, p, item, str(exc), "see docs/studio.md, 'Specifications'") from None
    return tuple(out)


def load_specs(path) -> tuple[Spec, ...]:
    """The ``[[specs]]`` of a spec file (nothing else in it); LessonError if it is not valid."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise LessonError(path, "(file)", "", f"not valid TOML ({exc})", "[[specs]] tables") from None
    check_table(path, "", data, {"specs": Key("table_list", "the specifications", (), sub=SPEC_KEYS)})
    if not data.get("specs"):
        raise LessonError(
            path, "specs", data.get("specs"), "no specification in the file", "one or more [[specs]] tables"
        )
    return parse_specs(data["specs"], path)


# ---------------------------------------------------------------------------- the sheet
SHEET_COLUMNS = ("spec", "metric", "axis", "event", "max", "unit", "measured", "at_event", "result")


def spec_sheet_rows(specs, results=None) -> list[dict]:
    """One row per spec; with ``results`` (SpecResult, same order) the measured columns too."""
    rows = []
    for k, s in enumerate(specs):
        r = results[k] if results is not None else None
        rows.append(
            {
                "spec": s.describe(),
                "metric": s.metric,
                "axis": s.axis,
                "event": "all" if s.event is None else s.event,
                "max": s.max,
                "unit": s.unit,
                "measured": "" if r is None else r.value,
                "at_event": "" if r is None or r.event is None else r.event,
                "result": "" if r is None else ("PASS" if r.passed else "FAIL"),
            }
        )
    return rows


def spec_sheet_csv(specs, results=None) -> str:
    """The spec sheet as CSV text (``SHEET_COLUMNS``)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, SHEET_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in spec_sheet_rows(specs, results):
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def spec_sheet_markdown(specs, results=None) -> str:
    """The spec sheet as a markdown table (measured and result columns with ``results``)."""
    cols = ["spec", "limit"] + (["measured", "result"] if results is not None else [])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in spec_sheet_rows(specs, results):
        cells = [row["spec"], f"≤ {row['max']:g} {row['unit']}"]
        if results is not None:
            m = row["measured"]
            cells += [
                ("n/a" if math.isnan(m) else f"{m:.4g} {row['unit']}")
                + (f" (event {row['at_event']})" if row["at_event"] != "" else ""),
                f"**{row['result']}**",
            ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"
