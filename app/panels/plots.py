"""The charts (elevation, pitch, travel, thrust) and the step metrics beside them.

Each chart is one ``add_uplot``. viser resends its whole data tuple on every update, raw
(8 bytes a point), so what a chart costs is what it shows: min/max columns of 0.32 s
(about 3 px of the panel) from ``app.chart_data``, the series the student needs (a
setpoint only for an axis a controller tracks, the ghost only in compare mode), and a
byte budget (``PLOT_BYTES_PER_S``) that refreshes the stalest chart first whenever it
has room. A paused run sends nothing; a replay shows the window ending at its time.

Two windows: the last 30 s, or the whole run (from the history's archive, so any
length). The y axis of each chart is a nice range with 3 to 6 labelled ticks that holds
still while the data fits it (``AxisRange``). ``push`` runs on the loop thread (it reads the loop-owned history).
"""

from __future__ import annotations

import contextlib
import time

import numpy as np
import viser.uplot as up

from ..assets_files import read_asset
from ..live.chart_data import AxisRange, column_width, without_gaps
from ..live.history import RECORD_PERIOD
from ..notify import NOT_APPLIED, notify
from ..live.session import Session
from .step_table import NO_STEP, metrics_markdown  # the table has its own module

__all__ = ["LivePlots", "WINDOW_S", "WINDOWS", "PLOT_BYTES_PER_S", "tracked_axes", "chart_layout"]

WINDOW_S = 30.0
WINDOWS = ("last 30 s", "whole run")
COLUMNS = 100  # at most this many min/max columns a chart (the panel's plot area is ~300 px)
LIVE_WIDTH = column_width(WINDOW_S, COLUMNS)  # 0.32 s
# The charts' share of a tab's traffic: 0.24 Mbit/s of the 0.5 allowed; the 3D scene
# (~0.1 Mbit/s) and the text widgets take the rest.
PLOT_BYTES_PER_S = 30_000
_BURST_S = 0.5  # unused budget is kept this long (a full refresh after a pause or a switch)
_METRICS_EVERY = 5  # plot pushes per metrics update (2 Hz): the numbers must stay readable
_MIN_SPAN = {"elevation": 10.0, "pitch": 10.0, "travel": 20.0, "thrust": 0.2}
# The legend under the charts (assets/plots_legend.html) shows these in lab.css's lab-c-* classes.
_COLORS = {"main": "#1f6fb4", "ref": "#d62728", "ghost": "#9cc3e6", "Fb": "#2ca02c", "ghost_Fb": "#b5dfb0"}
_FB_DASH = (8.0, 4.0)  # Fb dashed, Ff solid: told apart without colour, and Ff never hidden under Fb
_REF_DASH = (3.0, 3.0)
_GHOST_DASH = (6.0, 3.0)  # the ghost's angles long-dashed: told apart from the main rig without colour
LEGEND_ASSET = "plots_legend.html"
TITLES = {
    "elevation": "elevation (deg)",
    "pitch": "pitch (deg)",
    "travel": "travel (deg)",
    "thrust": "thrust per motor (N)",
}

# The series a ghost series was forked from (its gaps are filled from it: app.chart_data.without_gaps).
_FORKED_FROM = {"ghost": "measured", "ghost Ff": "Ff", "ghost Fb": "Fb"}
# Series key -> (history column, style); angles are drawn in degrees.
_SERIES = {
    "ghost": ("ghost_{axis}", {"stroke": _COLORS["ghost"], "width": 2.0, "dash": _GHOST_DASH}),
    "setpoint": ("{axis}_ref", {"stroke": _COLORS["ref"], "width": 1.5, "dash": _REF_DASH}),
    "measured": ("{axis}", {"stroke": _COLORS["main"], "width": 2.0}),
    "ghost Ff": ("ghost_Ff", {"stroke": _COLORS["ghost"], "width": 1.5}),
    "ghost Fb": ("ghost_Fb", {"stroke": _COLORS["ghost_Fb"], "width": 1.5, "dash": _FB_DASH}),
    "Ff": ("Ff", {"stroke": _COLORS["main"], "width": 2.0}),
    "Fb": ("Fb", {"stroke": _COLORS["Fb"], "width": 2.0, "dash": _FB_DASH}),
}
_X_AXIS: up.Axis = {
    "label": "time (s)",
    "size": 26,
    "labelSize": 16,
    "labelGap": 0,
    "space": 44,
    "font": "11px sans-serif",
    "labelFont": "11px sans-serif",
}


def tracked_axes(config) -> frozenset:
    """The axes whose setpoint a controller follows (none in manual thrust, ``config`` None)."""
    if config is None:
        return frozenset()
    out = {a for a in ("elevation", "pitch") if getattr(config, a) != "manual"}
    if config.travel != "off":
        out.add("travel")
    return frozenset(out)


def chart_layout(axis: str, compare: bool, tracked: frozenset) -> tuple[str, ...]:
    """The series keys of a chart, drawn in this order (the last on top)."""
    if axis == "thrust":
        return (("ghost Ff", "ghost Fb") if compare else ()) + ("Ff", "Fb")
    return (("ghost",) if compare else ()) + (("setpoint",) if axis in tracked else ()) + ("measured",)


def _series(axis: str, layout) -> tuple:
    out = [up.Series(label="t (s)"), _HELPER]
    for key in layout:
        label = axis if key == "measured" else key
        out.append({"label": label, "points": {"show": False}, **_SERIES[key][1]})
    return tuple(out)


# A chart's options never change once it exists: viser 1.1.1 rebuilds a uPlot whose
# options change and then, now and then, stops following new x data. So the y range is
# set through the data: an invisible helper series alternates between the range's two
# ends, and uPlot's range (no padding) and tick steps (1, 2, 5 x 10^k, at least
# _TICK_SPACE px apart) then give exactly the ticks of app.chart_data.nice_ticks, or
# finer ones of the same family, on a plot area of ~110 px (the panel's fixed width).
_HELPER: up.Series = {"label": "", "stroke": "rgba(0,0,0,0)", "width": 0.0, "points": {"show": False}}
_TICK_SPACE = 16.0  # px; 5 intervals need 80 px of plot height
_INCRS = tuple(m * 10.0**k for k in range(-4, 6) for m in (1.0, 2.0, 5.0))
_Y_AXIS: up.Axis = {"incrs": _INCRS, "space": _TICK_SPACE, "size": 42, "font": "11px sans-serif"}
_SCALES = {
    "x": up.Scale(time=False, auto=True),
    "y": {"auto": True, "range": {"min": {"pad": 0.0, "mode": 0}, "max": {"pad": 0.0, "mode": 0}}},
}


def _helper(n: int, bottom: float, top: float) -> np.ndarray:
    """``n`` points alternating between (just inside) ``bottom`` and ``top``: any stretch
    of x holds both, and uPlot's rounding of the range lands back on them."""
    eps = 1e-9 * (top - bottom)
    out = np.full(n, bottom + eps)
    out[1::2] = top - eps
    return out


class _Chart:
    def __init__(self, axis: str, handle, layout):
        self.axis, self.handle, self.layout = axis, handle, layout
        self.ranges = {w: AxisRange(_MIN_SPAN[axis]) for w in WINDOWS}
        self.sent = None  # what the chart shows now (a key of push's state)


class LivePlots:
    """The four charts, their window, and the step metrics (see the module docstring).

    ``replay`` is the tab's ``app.replay.Replay`` (None: no replay); ``replay_panel`` is
    pushed with the charts once set (``app.panels.replay.ReplayPanel``).
    """

    def __init__(self, gui, session: Session, replay=None, container=None, clock=time.monotonic):
        self.session = session
        self._gui = gui
        self._container = container  # where a chart is rebuilt (its series changed); None: in place
        self.replay = replay
        self.replay_panel = None
        self._clock = clock
        self._pushes = 0
        self._metrics_cache: dict = {}
        self._metrics_text = NO_STEP
        self._tokens = PLOT_BYTES_PER_S * _BURST_S
        self._wall = clock()
        self._turn = 0
        self.window = WINDOWS[0]
        self.bytes_sent = 0  # data bytes handed to viser so far (tests, benchmarks)
        self.metrics = gui.add_markdown(NO_STEP)
        v = session.inputs.snapshot()
        tracked = tracked_axes(v.config)
        gui.add_html(read_asset(LEGEND_ASSET))  # above the charts: read without scrolling at 1280x720
        self.charts: dict[str, _Chart] = {}
        for axis in ("elevation", "pitch", "travel", "thrust"):
            layout = chart_layout(axis, v.compare_on, tracked)
            self.charts[axis] = _Chart(axis, self._add_chart(axis, layout), layout)
        self.window_menu = gui.add_dropdown(
            "plots show",
            WINDOWS,
            initial_value=WINDOWS[0],
            hint="The last 30 s, live; or the whole run since the last reset",
        )

        @self.window_menu.on_update
        def _(event) -> None:
            value = self.window_menu.value
            if value not in WINDOWS:  # a doctored page: say so, keep what was shown
                notify(session.client, NOT_APPLIED, f"plot window {value!r}; allowed: {', '.join(WINDOWS)}")
                return
            self.window = value

    def _add_chart(self, axis: str, layout, order=None):
        bottom, top, _ = AxisRange(_MIN_SPAN[axis]).update(0.0, 0.0)
        t0 = np.array([0.0, RECORD_PERIOD])  # two samples with a span: viser keeps x relative to it
        data = (t0, _helper(2, bottom, top)) + (np.zeros(2),) * len(layout)
        return self._gui.add_uplot(
            data,
            _series(axis, layout),
            title=TITLES[axis],
            scales=_SCALES,
            axes=(_X_AXIS, _Y_AXIS),
            aspect=2.3,
            legend={"show": False},
            padding=(10, 14, 0, 0),
            order=order,
        )

    # ------------------------------------------------------------------ loop thread
    def push(self) -> None:
        """Refresh what changed, stalest chart first, within the byte budget."""
        run = self.session.run
        now = self._clock()
        self._tokens = min(self._tokens + PLOT_BYTES_PER_S * (now - self._wall), PLOT_BYTES_PER_S * _BURST_S)
        self._wall = now
        self._pushes += 1
        if self._pushes % _METRICS_EVERY == 1:
            text = metrics_markdown(run, self._metrics_cache)
            if text != self._metrics_text:  # a widget is sent only when its text changes
                self._metrics_text = text
                self.metrics.content = text
        if self.replay_panel is not None:
            self.replay_panel.push()
        h = run.history
        if not len(h):
            return
        shown = self.replay.shown if self.replay is not None else None
        end = h.t_last if shown is None else shown
        window = self.window
        v = run.values
        tracked = tracked_axes(v.config)
        whole = window == WINDOWS[1]
        width = column_width(end, COLUMNS) if whole else LIVE_WIDTH
        t0 = 0.0 if whole else end - WINDOW_S
        # The whole run changes by one column at a time: refresh every quarter column.
        moment = round(end / (0.25 * width)) if whole else end
        order = list(self.charts.values())
        order = order[self._turn :] + order[: self._turn]
        for chart in order:
            layout = chart_layout(chart.axis, v.compare_on, tracked)
            key = (run.runs, window, moment, layout)
            if key == chart.sent:
                continue
            if self._tokens <= 0:
                break
            self._tokens -= self._send(chart, layout, window, t0, end, width)
            chart.sent = key
            self._turn = (list(self.charts).index(chart.axis) + 1) % len(self.charts)

    def _send(self, chart: _Chart, layout, window: str, t0: float, t1: float, width: float) -> int:
        """Columns of ``[t0, t1]`` to ``chart``; returns the bytes of its data."""
        h = self.session.run.history
        names = [_SERIES[k][0].format(axis=chart.axis) for k in layout]
        x, ys = h.columns(t0, t1, names, width)
        if chart.axis != "thrust":
            ys = np.degrees(ys)
        if len(x) < 2:  # viser keeps the x range relative to the data's: never a single point
            x = np.array([t0, t1 if t1 > t0 else t0 + RECORD_PERIOD])
            ys = np.full((len(layout), 2), np.nan)
        finite = ys[np.isfinite(ys)]
        ys = without_gaps(
            ys, [layout.index(_FORKED_FROM[k]) if _FORKED_FROM.get(k) in layout else None for k in layout]
        )
        axis_range = chart.ranges[window]
        if finite.size:
            axis_range.update(float(finite.min()), float(finite.max()))
        bottom, top, _ = axis_range.current or AxisRange(_MIN_SPAN[chart.axis]).update(0.0, 0.0)
        if layout != chart.layout:
            self._rebuild(chart, layout)
        chart.handle.data = (x, _helper(len(x), bottom, top)) + tuple(ys)
        nbytes = 8 * len(x) * (len(layout) + 2)
        self.bytes_sent += nbytes
        return nbytes

    def _rebuild(self, chart: _Chart, layout) -> None:
        """A chart with other series: a new chart in the old one's place."""
        old = chart.handle
        with self._container if self._container is not None else contextlib.nullcontext():
            chart.handle = self._add_chart(chart.axis, layout, order=old.order)
        old.remove()
        chart.layout = layout
