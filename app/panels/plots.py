"""Live uPlot charts of the last 30 s and the step metrics beside them.

Each chart is one ``add_uplot`` whose whole data tuple is replaced at the plot rate
(10 Hz by the loop). The 50 Hz history is thinned to every ``STRIDE``-th sample, counted
from the start of the run so that the kept samples do not shift (flicker) between
pushes; 500 points cover the panel's width several times over.
"""

from __future__ import annotations

import math

import numpy as np
import viser.uplot as up

from uotcs_core.metrics import step_metrics

from ..session import AXES, RECORD_PERIOD, Session

__all__ = ["LivePlots", "WINDOW_S"]

WINDOW_S = 30.0
STRIDE = 3
_METRICS_EVERY = 5  # plot pushes per metrics update (2 Hz): the numbers must stay readable
# y ranges are chosen here, not by uPlot: its auto range of a flat line is 0..100, and a
# new range rebuilds the chart in the browser, so ranges move in coarse steps only.
_Y_QUANTUM = {"elevation": 5.0, "pitch": 5.0, "travel": 10.0, "thrust": 0.1}
_Y_MIN_SPAN = {"elevation": 10.0, "pitch": 10.0, "travel": 20.0, "thrust": 0.2}
_COLORS = {"main": "#1f6fb4", "ref": "#d62728", "ghost": "#8fb8de", "Fb": "#2ca02c", "ghost_Fb": "#a6d8a0"}


def _series(label: str, color: str, *, dash=None, width: float = 2.0) -> up.Series:
    s: up.Series = {"label": label, "stroke": color, "width": width}
    if dash:
        s["dash"] = dash
    return s


class LivePlots:
    """Elevation, pitch, travel (each against its setpoint) and thrust charts, with metrics.

    ``push`` runs on the loop thread (it reads the loop-owned history); the GUI is built
    on the thread that creates the object.
    """

    def __init__(self, gui, session: Session):
        self.session = session
        self._gui = gui
        self._ghost = False
        self._pushes = 0
        self._key = None
        empty = (np.zeros(1), np.zeros(1))
        self.charts = {}
        self._ranges: dict[str, tuple[float, float] | None] = {}
        self._metrics_cache: dict = {}
        for axis in ("elevation", "pitch", "travel"):
            self.charts[axis] = gui.add_uplot(empty + (np.zeros(1),), self._angle_series(axis, False),
                                              title=f"{axis} (deg)", scales=self._scales(), aspect=2.0,
                                              legend={"show": True, "live": False})
        self.charts["thrust"] = gui.add_uplot(empty + (np.zeros(1),), self._thrust_series(False),
                                              title="thrust (N)", scales=self._scales(), aspect=2.0,
                                              legend={"show": True, "live": False})
        self.metrics = gui.add_markdown("*Step a setpoint to see overshoot, settling time and "
                                        "steady-state error here.*")

    @staticmethod
    def _scales(y_range: tuple[float, float] | None = None) -> dict:
        scales = {"x": up.Scale(time=False, auto=True)}
        if y_range is not None:
            scales["y"] = up.Scale(auto=False, range=y_range)
        return scales

    @staticmethod
    def _angle_series(axis: str, ghost: bool) -> tuple:
        s = (up.Series(label="t (s)"), _series(axis, _COLORS["main"]),
             _series("setpoint", _COLORS["ref"], dash=(6, 4), width=1.5))
        return s + ((_series("ghost", _COLORS["ghost"]),) if ghost else ())

    @staticmethod
    def _thrust_series(ghost: bool) -> tuple:
        s = (up.Series(label="t (s)"), _series("Ff", _COLORS["main"]), _series("Fb", _COLORS["Fb"]))
        if ghost:
            s += (_series("ghost Ff", _COLORS["ghost"], dash=(3, 3)),
                  _series("ghost Fb", _COLORS["ghost_Fb"], dash=(3, 3)))
        return s

    # ------------------------------------------------------------------ loop thread
    def push(self) -> None:
        """Send the newest window to the charts (skipped when nothing changed)."""
        s = self.session
        h = s.history
        key = (h.total, s.ghost is not None)
        if key == self._key:
            return
        self._key = key
        n_window = int(round(WINDOW_S / RECORD_PERIOD))
        rows = h.last(n_window + STRIDE)
        if len(rows) < 2:
            return
        first = h.total - len(rows)  # run-wide index of rows[0]
        rows = rows[(-first) % STRIDE::STRIDE]
        ghost = s.ghost is not None
        col = {name: rows[:, i] for i, name in enumerate(h.COLUMNS)}
        t = col["t"]
        for axis in ("elevation", "pitch", "travel"):
            data = (t, np.degrees(col[axis]), np.degrees(col[f"{axis}_ref"]))
            if ghost:
                data += (np.degrees(col[f"ghost_{axis}"]),)
            self._set(axis, data, self._angle_series(axis, ghost), ghost)
        data = (t, col["Ff"], col["Fb"])
        if ghost:
            data += (col["ghost_Ff"], col["ghost_Fb"])
        self._set("thrust", data, self._thrust_series(ghost), ghost)
        self._ghost = ghost
        self._pushes += 1
        if self._pushes % _METRICS_EVERY == 1:
            self.metrics.content = metrics_markdown(s, self._metrics_cache)

    def _set(self, name: str, data: tuple, series: tuple, ghost: bool) -> None:
        chart = self.charts[name]
        if ghost != self._ghost:  # the series list changes with compare mode
            chart.series = series
        y_range = y_range_for(np.concatenate(data[1:]), _Y_QUANTUM[name], _Y_MIN_SPAN[name],
                              self._ranges.get(name))
        if y_range != self._ranges.get(name):
            self._ranges[name] = y_range
            chart.scales = self._scales(y_range)
        chart.data = data


def y_range_for(values: np.ndarray, quantum: float, min_span: float,
                current: tuple[float, float] | None) -> tuple[float, float]:
    """A y range on a ``quantum`` grid holding ``values``; ``current`` is kept while the
    data fit in it and fill at least a third of it (hysteresis: few chart rebuilds)."""
    v = values[np.isfinite(values)]
    if v.size == 0:
        return current or (-min_span / 2, min_span / 2)
    lo, hi = float(v.min()), float(v.max())
    if current is not None and current[0] <= lo and hi <= current[1] \
            and (current[1] - current[0]) <= 3.0 * max(hi - lo + 2 * quantum, min_span):
        return current
    lo_q = math.floor(lo / quantum - 0.5) * quantum
    hi_q = math.ceil(hi / quantum + 0.5) * quantum
    if hi_q - lo_q < min_span:
        mid = 0.5 * (lo_q + hi_q)
        lo_q = math.floor((mid - min_span / 2) / quantum) * quantum
        hi_q = lo_q + math.ceil(min_span / quantum) * quantum
    return (round(lo_q, 9), round(hi_q, 9))


def _fmt(value: float, unit: str, digits: int = 1) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.{digits}f} {unit}"


_LIVE_S = 60.0  # metrics of a step older than this are final: computed no more


def metrics_markdown(s: Session, cache: dict | None = None) -> str:
    """A markdown table of the step metrics of every axis that had a step (loop thread).

    Only the rows since the oldest step still being measured are read; the result for a
    step older than ``_LIVE_S`` is kept in ``cache`` (keyed by the step event).
    """
    if not s.steps:
        return "*Step a setpoint to see overshoot, settling time and steady-state error here.*"
    cache = {} if cache is None else cache
    ghost = s.ghost is not None
    live = [ev for ev in s.steps.values() if (ev, ghost) not in cache]
    rows = np.empty((0, len(s.history.COLUMNS)))
    if live:
        oldest = min(ev.t for ev in live)
        rows = s.history.last(int((s.t - oldest) / RECORD_PERIOD) + 3)
    cols = s.history.COLUMNS
    t = rows[:, 0]
    head = "| step | | overshoot | settling (2 %) | steady-state error |\n|---|---|---|---|---|\n"
    lines = []
    for axis in AXES:
        ev = s.steps.get(axis)
        if ev is None:
            continue
        if (ev, ghost) in cache:
            lines.extend(cache[(ev, ghost)])
            continue
        if len(t) < 3 or not t[0] <= ev.t < t[-1]:
            continue
        label = f"{axis} {ev.y_initial_deg:.1f}→{ev.ref_deg:.1f}°"
        mine = []
        for who, name in (("main", axis), ("ghost", f"ghost_{axis}")) if ghost else (("main", axis),):
            y = np.degrees(rows[:, cols.index(name)])
            ok = np.isfinite(y)
            try:
                m = step_metrics(t[ok], y[ok], t_step=ev.t, y_final_ref=ev.ref_deg)
            except ValueError:  # e.g. the ghost started after this step
                continue
            mine.append(f"| {label} | {who} | {_fmt(m.overshoot_pct, '%')} | "
                        f"{_fmt(m.settling_time_s, 's')} | {_fmt(m.steady_state_error, '°', 2)} |")
            label = ""
        if s.t - ev.t > _LIVE_S:
            cache[(ev, ghost)] = mine
        lines.extend(mine)
    if not lines:
        return "*Measuring the step…*"
    return ("**Step metrics** (live: settling shows — until the response stays in the band)\n\n"
            + head + "\n".join(lines))
