"""The step metrics table beside the live plots: one row per step and rig.

A row is measured from its step to now, or, once the step is frozen (a push, a parameter
or controller change: ``app.step_events``), to the moment it froze; a frozen row is final,
is marked in its step cell, and a line under the table says what froze it and when.
Runs on the loop thread (it reads the loop-owned history).
"""

from __future__ import annotations

import math

import numpy as np

from uotcs_core.metrics import step_metrics
from uotcs_core.signals import AXES

from ..live.history import RECORD_PERIOD
from ..live.run_state import RunState
from .numbers import to_resolution

__all__ = ["metrics_markdown", "step_row", "NO_STEP", "HEAD"]

NO_STEP = (
    "*Step a setpoint: overshoot, undershoot, settling time and steady-state error appear here "
    "(for the ghost too, in compare mode).*"
)
HEAD = "| step | rig | overshoot | undershoot | settling | error |\n|---|---|---|---|---|---|\n"
_LIVE_S = 60.0  # metrics of a step older than this are final: computed no more
_MIN_ROWS = 3  # samples a step needs before it is frozen to be measured at all


def _fmt(value: float, unit: str, digits: int = 1) -> str:
    """On a grid of ``digits`` decimals: what rounds to zero prints as "0", never "-0.00"."""
    if value is None or not math.isfinite(value):
        return "—"
    return f"{to_resolution(value, 10.0**-digits)} {unit}"


def step_row(label: str, who: str, t: np.ndarray, y: np.ndarray, ev, end: float | None) -> str:
    """One table row: ``y`` (deg) at times ``t`` (s) measured from step ``ev`` up to
    ``end`` (s; None: all of it). "—" where a metric has no value (yet)."""
    keep = np.isfinite(y) & (t >= ev.t - RECORD_PERIOD)
    if end is not None:
        keep &= t <= end + 1e-9
    t, y = t[keep], y[keep]
    blank = f"| {label} | {who} | — | — | — | — |"
    if len(t) < _MIN_ROWS or not t[0] <= ev.t < t[-1]:
        return blank
    try:
        m = step_metrics(t, y, t_step=ev.t, y_final_ref=ev.ref_deg)
    except ValueError:  # e.g. the ghost started after this step
        return blank
    # The steady-state error means something only once the response has settled.
    error = m.steady_state_error if math.isfinite(m.settling_time_s) else math.nan
    return (
        f"| {label} | {who} | {_fmt(m.overshoot_pct, '%')} | {_fmt(m.undershoot_pct, '%')} | "
        f"{_fmt(m.settling_time_s, 's')} | {_fmt(error, '°', 2)} |"
    )


def metrics_markdown(s: RunState, cache: dict | None = None) -> str:
    """A markdown table of the step metrics of every axis that had a step (loop thread).

    Only the rows since the oldest step still being measured are read; a row that is
    final (frozen, or older than ``_LIVE_S``) is kept in ``cache`` (keyed by the event,
    which is replaced when it freezes) and never computed again.
    """
    if not s.steps:
        return NO_STEP
    cache = {} if cache is None else cache
    rigs = ("main", "ghost") if s.ghost is not None else ("main",)
    live = [ev for ev in s.steps.values() if (ev, rigs) not in cache]
    rows = np.empty((0, len(s.history.COLUMNS)))
    if live:
        oldest = min(ev.t for ev in live)
        rows = s.history.last(int((s.t - oldest) / RECORD_PERIOD) + 3)
    cols = s.history.COLUMNS
    t = rows[:, 0]
    lines, notes = [], []
    for axis in AXES:
        ev = s.steps.get(axis)
        if ev is None:
            continue
        frozen = [(who, ev.frozen(who)) for who in rigs if ev.frozen(who) is not None]
        for who, f in frozen:
            notes.append(f"{axis}{'' if who == 'main' else ' (ghost)'} — {f.reason} at {f.t:.1f} s")
        if (ev, rigs) in cache:
            lines.extend(cache[(ev, rigs)])
            continue
        if len(t) < 2 or t[-1] <= ev.t:
            continue  # not one sample after the step yet
        label = f"{axis} {to_resolution(ev.y_initial_deg, 1.0)}→{to_resolution(ev.ref_deg, 1.0)}°"
        mine = []
        for who in rigs:
            name = axis if who == "main" else f"ghost_{axis}"
            f = ev.frozen(who)
            cell = label + (", frozen" if f is not None else "")
            mine.append(step_row(cell, who, t, np.degrees(rows[:, cols.index(name)]), ev, None if f is None else f.t))
            label = ""
        if all(ev.frozen(who) is not None for who in rigs) or s.t - ev.t > _LIVE_S:
            cache[(ev, rigs)] = mine
        lines.extend(mine)
    if not lines:
        return "*Measuring the step…*"
    text = (
        "**Step metrics** — settling: into ±2 % of the step for good; error: steady-state, "
        "mean of the last second (both — until settled)\n\n" + HEAD + "\n".join(lines)
    )
    if notes:
        text += "\n\n*Frozen (measured up to then, so that the row describes one experiment):* " + "; ".join(notes)
    return text
