"""The studio's charts as uPlot data: runs overlaid, the s-plane, Bode plots.

Plain functions of the core's results (no viser widgets): each returns ``(data, series)``
for ``gui.add_uplot``. Every chart is decimated to about the panel's width in pixels
(``POINTS``): viser sends the whole tuple on every change. The numbers behind each chart
are in the studio's tables (``studio_tables``), its text alternative.
"""

from __future__ import annotations

import numpy as np
import viser.uplot as up

from uotcs_core.signals import DEFAULT_DT

__all__ = [
    "POINTS",
    "OVERLAY_SIGNALS",
    "overlay",
    "dominant",
    "s_plane",
    "off_plot",
    "bode",
    "RUN_COLORS",
    "DOMINANT_SPAN",
]

POINTS = 400  # about the width of the control panel in pixels
DOMINANT_SPAN = 10.0  # the s-plane shows the poles decaying at most this many times as fast as the slowest
# label -> (state "x" in rad, shown in deg, or applied thrust "u" in N; its column)
OVERLAY_SIGNALS = {
    "elevation (deg)": ("x", 1),
    "pitch (deg)": ("x", 2),
    "travel (deg)": ("x", 0),
    "front thrust Ff (N)": ("u", 0),
    "back thrust Fb (N)": ("u", 1),
}
# Colour-blind-safe (Okabe-Ito), darker than 3:1 on white for the lines.
RUN_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999933")


def _grid(t_end: float, n: int = POINTS) -> np.ndarray:
    """``n`` + 1 sample times on the simulator's step grid from 0 to ``t_end``."""
    steps = int(round(t_end / DEFAULT_DT))
    return np.arange(0, steps + 1, max(1, -(-steps // n))) * DEFAULT_DT  # a whole stride, rounded up


def overlay(runs, signal: str):
    """Runs (``[(id, TestRun)]``) overlaid on one signal, with the first run's setpoint.

    Samples at most ``POINTS`` + 1 times, taken from each trajectory (no interpolation),
    up to the end of the shortest run.
    """
    kind, col = OVERLAY_SIGNALS[signal]
    # uPlot takes NaN for a number, not a gap: the chart spans the time all runs share
    t_end = min(r.trajectory.t[-1] for _, r in runs)
    t = _grid(t_end)
    data, series = [t], [up.Series(label="t (s)")]
    for i, (k, r) in enumerate(runs):
        tr = r.trajectory
        idx = np.round(t / DEFAULT_DT).astype(int)
        data.append(np.degrees(tr.x[idx, col]) if kind == "x" else tr.u[idx, col])
        series.append({"label": f"run {k}: {r.label}", "stroke": RUN_COLORS[i % len(RUN_COLORS)], "width": 2.0})
    if kind == "x":
        first = runs[0][1].trajectory
        ref = np.degrees(first.ref[np.round(t / DEFAULT_DT).astype(int), col])
        data.append(np.where(np.isfinite(ref), ref, data[1]))  # no setpoint on the axis: under the first run
        series.append({"label": f"setpoint (run {runs[0][0]})", "stroke": "#444444", "width": 1.5, "dash": (6, 4)})
    return tuple(data), tuple(series)


def dominant(poles, span: float = DOMINANT_SPAN) -> np.ndarray:
    """Which ``poles`` the s-plane shows (a boolean mask): those decaying at most ``span``
    times as fast as the slowest pole's |s| (its natural frequency; a pole on or right of
    the jω axis is always shown). The others (a derivative filter at −47 1/s, a rotor
    lag, a sensor's rate filter) are listed beside the plot (:func:`off_plot`): at their
    scale the poles that set the response were squashed against the plot's edge (issue 24)."""
    p = np.asarray(poles)
    size = np.abs(p)
    if not (size > 1e-9).any():
        return np.ones(len(p), dtype=bool)
    return -p.real <= span * size[size > 1e-9].min()


def s_plane(analysis):
    """The dominant closed-loop poles (:func:`dominant`) on the s-plane: real part on x,
    imaginary part on y, one point per pole (a series of points without lines). Returns
    ``(data, series, scales)``: the scales frame those poles and the jω axis."""
    p = np.asarray(analysis.poles)
    p = p[dominant(p)]
    p = p[np.lexsort((p.imag, p.real))]
    x = p.real.astype(float)
    # uPlot needs increasing x: poles with the same real part (a complex pair) are nudged
    # apart by a hair
    for i in range(1, len(x)):
        if x[i] <= x[i - 1]:
            x[i] = np.nextafter(x[i - 1], np.inf)
    series = (
        up.Series(label="Re s (1/s)"),
        {
            "label": "pole: Im s (rad/s)",
            "stroke": "#b00020",
            "width": 0.0,
            "points": {"show": True, "size": 10.0, "width": 2.0, "stroke": "#b00020", "fill": "#b00020"},
        },
    )
    # the farthest shown pole from the jω axis (poles on it: a tenth of their frequency)
    reach = max(float(np.max(np.abs(x))), 0.1 * float(np.max(np.abs(p))), 1e-3)
    lo, hi = min(-1.15 * reach, 1.15 * float(x.min())), max(0.15 * reach, 1.15 * float(x.max()))
    top = float(np.max(np.abs(p.imag)))
    top = 1.15 * top if top > 1e-9 else 0.5 * (hi - lo)
    scales = {"x": up.Scale(time=False, auto=False, range=(lo, hi)), "y": up.Scale(auto=False, range=(-top, top))}
    return (x, p.imag.astype(float)), series, scales


def off_plot(analysis, span: float = DOMINANT_SPAN) -> str:
    """The poles :func:`s_plane` leaves out, fastest first, with what each belongs to when
    the analysis knows (``LoopAnalysis.origins``); "" when every pole is on the plot."""
    p = np.asarray(analysis.poles)
    origins = tuple(analysis.origins) if len(getattr(analysis, "origins", ())) == len(p) else ("",) * len(p)
    shown, items = dominant(p, span), []
    for i in np.argsort(p.real):
        pole = p[i]
        if shown[i] or pole.imag < -1e-12:  # on the plot, or the lower half of a pair
            continue
        text = f"{pole.real:.3g}" + (f" ± {abs(pole.imag):.3g}j" if abs(pole.imag) > 1e-9 else "")
        items.append(text.replace("-", "−") + (f" ({origins[i]})" if origins[i] else ""))
    if not items:
        return ""
    return f"Off the plot, decaying over {span:g}× faster than the slowest pole's |s| (1/s): " + ", ".join(items)


def bode(analysis, loop: str, n: int = 200):
    """|L|, |T| [dB] and ∠L, ∠T [deg] of one loop over ω [rad/s] (log axis): two charts'
    data and series, ``(mag_data, mag_series), (phase_data, phase_series)``."""
    d = analysis.bode_db(loop)
    w = np.asarray(d["w_rad_s"])
    keep = np.unique(np.linspace(0, len(w) - 1, min(n, len(w))).round().astype(int))

    def col(name):
        return np.array([np.nan if v is None else v for v in d[name]], dtype=float)[keep]

    x = w[keep]
    mag = (x, col("loop_db"), col("closed_db"))
    phase = (x, col("loop_deg"), col("closed_deg"))
    # uPlot reads NaN as a number: a lone non-finite point (|L| infinite on an undamped pole
    # of the rig) takes its neighbours' value; a closed loop with none (the pitch setpoint
    # under a travel loop has no path to the pitch) is left out
    closed = bool(np.isfinite(mag[2]).any())
    mag, phase = (tuple(_filled(c) for c in cols[: 3 if closed else 2]) for cols in (mag, phase))
    head = up.Series(label="ω (rad/s)")
    mag_s = (
        head,
        {"label": f"loop L(jω), {loop} [dB]", "stroke": "#0072B2", "width": 2.0},
        {"label": f"closed loop T(jω), {loop} [dB]", "stroke": "#D55E00", "width": 2.0, "dash": (6, 3)},
    )
    phase_s = (
        head,
        {"label": f"loop ∠L, {loop} [deg]", "stroke": "#0072B2", "width": 2.0},
        {"label": f"closed loop ∠T, {loop} [deg]", "stroke": "#D55E00", "width": 2.0, "dash": (6, 3)},
    )
    return (mag, mag_s[: len(mag)]), (phase, phase_s[: len(phase)])


def _filled(y: np.ndarray) -> np.ndarray:
    ok = np.isfinite(y)
    if ok.all() or not ok.any():
        return y
    i = np.arange(len(y))
    return np.where(ok, y, np.interp(i, i[ok], y[ok]))
