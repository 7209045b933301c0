"""Step-response metrics: overshoot, rise, settling, steady-state error, IAE/ITAE, effort.

Every metric is measured on the part of the record from the step, ``t >= t_step``; the
value at ``t_step`` is linearly interpolated when it falls between samples. Times are in
seconds *after the step*; ``y`` may be in any unit (degrees for the lab's angles).

Definitions, with step size ``D = y_final_ref - y_initial``, direction ``s = sign(D)``,
error ``e = y_final_ref - y`` and target ``r`` (``y_final_ref``, or the measured final
value with ``relative_to="final"``, in which case also ``D = final_value - y_initial``):

===================  ======================================================================
metric               definition
===================  ======================================================================
overshoot_pct        ``100 * max(0, max s*(y - r)) / |D|`` -- excursion past r, step direction
undershoot_pct       ``100 * max(0, max -s*(y - y_initial)) / |D|`` -- the wrong way first
peak, peak_time_s    extreme of ``y`` in the step direction and its first time
rise_time_s          first crossing of ``y_initial + hi*D`` minus first of ``y_initial + lo*D``
settling_time_s      after it, ``|y - r| <= band*|D|`` to the end of the record
steady_state_error   ``y_final_ref - final_value``
final_value          time average of ``y`` over the last ``tail`` seconds
iae, itae            ``int |e| dt``, ``int (t - t_step) |e| dt`` from t_step (trapezoid)
effort               ``int sum_j u_j(t)**2 dt`` from t_step, in (unit of u)^2 s
===================  ======================================================================

Crossing times are linearly interpolated between samples. A level never reached gives
``rise_time_s = math.inf``; a response still outside the band at the last sample gives
``settling_time_s = math.inf``. ``StepMetrics.as_dict()`` maps inf and NaN to ``None``.

Differences from ``control.step_info`` (python-control 0.10.2), which assumes the step
starts from 0 at ``T[0]``: its band and rise levels are fractions of the final value (= our
``D`` only when ``y_initial = 0``), so a step *to* 0 cannot be measured; it always uses
the final value (``dcgain`` or the last sample), never the reference; its times are
sample times (the first sample past a level, the first sample after the last one outside
the band), so they differ from ours by up to one sample interval; it counts
``|y - r| = band`` as outside, we count it inside; its ``Peak`` is ``max |y|``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["StepMetrics", "step_metrics"]


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step response; definitions in the module docstring.

    Attributes
    ----------
    overshoot_pct : float
        Overshoot past the target in the step direction, % of ``|step_size|``.
    peak, peak_time_s : float
        Extreme value of y in the step direction (unit of y); its time after the step, s.
    rise_time_s, settling_time_s : float
        Rise time (lo -> hi of the step) and settling time after the step, s; may be inf.
    steady_state_error : float
        ``y_final_ref - final_value`` (unit of y).
    iae : float
        Integral of absolute error, (unit of y) s.
    itae : float
        Integral of time-weighted absolute error, (unit of y) s^2.
    effort : float
        Integral of the summed squared inputs, (unit of u)^2 s; NaN when no u is given.
    final_value, step_size : float
        Tail mean of y and ``y_final_ref - y_initial`` (unit of y).
    undershoot_pct : float
        Excursion against the step direction from the start, % of ``|step_size|``.
    """

    overshoot_pct: float
    peak: float
    peak_time_s: float
    rise_time_s: float
    settling_time_s: float
    steady_state_error: float
    iae: float
    itae: float
    effort: float
    final_value: float
    step_size: float
    undershoot_pct: float = 0.0

    def as_dict(self) -> dict[str, float | None]:
        """Plain floats for JSON; inf and NaN (never reached, no input) become ``None``."""
        return {k: (float(v) if math.isfinite(v) else None) for k, v in dataclasses.asdict(self).items()}


def _trapz(f: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def _from(t: np.ndarray, x: np.ndarray, t_a: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples with ``t >= t_a``, starting with a point interpolated at ``t_a``."""
    keep = t > t_a
    if x.ndim == 1:
        x_a = np.interp(t_a, t, x)
    else:
        x_a = np.array([np.interp(t_a, t, col) for col in x.T])
    return np.concatenate(([t_a], t[keep])), np.concatenate(([x_a], x[keep]))


def _first_crossing(t: np.ndarray, y: np.ndarray, level: float, s: float) -> float:
    """First time ``s*(y - level) >= 0``, interpolated; ``inf`` if never."""
    hit = np.flatnonzero(s * (y - level) >= 0.0)
    if hit.size == 0:
        return math.inf
    k = int(hit[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1]))


def _settling(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """Time after which ``|e| <= band`` to the end, interpolated; ``inf`` if never."""
    outside = np.flatnonzero(np.abs(e) > band)
    if outside.size == 0:
        return float(t[0])
    k = int(outside[-1])
    if k == len(t) - 1:
        return math.inf
    # |e| leaves the band through the edge on the side of e[k]
    level = math.copysign(band, e[k])
    return float(t[k] + (level - e[k]) / (e[k + 1] - e[k]) * (t[k + 1] - t[k]))


def _finite_float(name: str, value: object) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


def step_metrics(
    t,
    y,
    *,
    t_step: float,
    y_initial: float | None = None,
    y_final_ref: float,
    u=None,
    settling_band: float = 0.02,
    rise: tuple[float, float] = (0.1, 0.9),
    tail: float | None = None,
    relative_to: str = "reference",
) -> StepMetrics:
    """Step-response metrics of a sampled response ``y(t)`` to a setpoint step.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing (need not be uniform), n >= 2.
    y : array_like, shape (n,)
        Response, any unit (e.g. degrees); finite.
    t_step : float
        Time of the setpoint step, s, with ``t[0] <= t_step < t[-1]``.
    y_initial : float, optional
        Output before the step; default ``y(t_step)``, linearly interpolated.
    y_final_ref : float
        The new setpoint (unit of y); must differ from ``y_initial``.
    u : array_like, shape (n,) or (n, m), optional
        Control input(s) on the same grid, for ``effort``; without it effort is NaN.
    settling_band : float
        Settling band as a fraction of ``|step size|``, in (0, 1); default 2 %.
    rise : (float, float)
        Rise-time levels as fractions of the step, ``0 <= lo < hi <= 1``; default 10-90 %.
    tail : float, optional
        Length of the end window for ``final_value``, s, ``0 <= tail <= t[-1] - t_step``;
        0 takes the last sample. Default ``min(1 s, 5 % of t[-1] - t_step)``.
    relative_to : {"reference", "final"}
        Target for overshoot, rise and settling: the setpoint ``y_final_ref`` (default,
        what a student compares with) or the measured ``final_value`` (as
        ``control.step_info``). IAE, ITAE and steady-state error always use the setpoint.

    Returns
    -------
    StepMetrics

    Raises
    ------
    ValueError
        Mismatched or too short arrays, non-increasing t, non-finite values, ``t_step``
        outside the record, a zero step, or an option out of its range.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.ndim != 1 or t.size != y.size or t.size < 2:
        raise ValueError(f"t and y must be 1-D of equal length >= 2, got shapes {t.shape} and {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise ValueError("t must be finite and strictly increasing")
    if not np.all(np.isfinite(y)):
        raise ValueError(f"y must be finite; first bad sample is y[{int(np.flatnonzero(~np.isfinite(y))[0])}]")
    t_step = _finite_float("t_step", t_step)
    if not t[0] <= t_step < t[-1]:
        raise ValueError(f"t_step={t_step!r} s must lie in [t[0], t[-1]) = [{float(t[0])!r}, {float(t[-1])!r})")
    y_ref = _finite_float("y_final_ref", y_final_ref)
    y0 = float(np.interp(t_step, t, y)) if y_initial is None else _finite_float("y_initial", y_initial)
    if y_ref == y0:
        raise ValueError(f"zero step: y_final_ref == y_initial == {y0!r}; the step size must be nonzero")
    band = _finite_float("settling_band", settling_band)
    if not 0.0 < band < 1.0:
        raise ValueError(f"settling_band={settling_band!r} must be a fraction in (0, 1), e.g. 0.02")
    try:
        lo, hi = (_finite_float("rise level", r) for r in rise)
    except (TypeError, ValueError):
        raise ValueError(f"rise={rise!r} must be two fractions (lo, hi), e.g. (0.1, 0.9)") from None
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"rise={rise!r} must satisfy 0 <= lo < hi <= 1, e.g. (0.1, 0.9)")
    if relative_to not in ("reference", "final"):
        raise ValueError(f"relative_to={relative_to!r} must be 'reference' or 'final'")
    span = float(t[-1] - t_step)
    tail = min(1.0, 0.05 * span) if tail is None else _finite_float("tail", tail)
    if not 0.0 <= tail <= span:
        raise ValueError(f"tail={tail!r} s must lie in [0, t[-1] - t_step] = [0, {span!r}]")

    tw, yw = _from(t, y, t_step)
    if tail == 0.0:
        y_end = float(y[-1])
    else:
        t_tail, y_tail = _from(t, y, float(t[-1]) - tail)
        y_end = _trapz(y_tail, t_tail) / tail

    target, size = y_ref, y_ref - y0
    if relative_to == "final":
        target, size = y_end, y_end - y0
        if size == 0.0:
            raise ValueError("relative_to='final' needs final_value != y_initial; the response has no net change")
    s = math.copysign(1.0, size)
    i_peak = int(np.argmax(s * yw))
    t_lo = _first_crossing(tw, yw, y0 + lo * size, s)
    t_hi = _first_crossing(tw, yw, y0 + hi * size, s)

    abs_e = np.abs(y_ref - yw)
    effort = math.nan
    if u is not None:
        u = np.asarray(u, dtype=float)
        if u.ndim not in (1, 2) or u.shape[0] != t.size:
            raise ValueError(f"u must have shape ({t.size},) or ({t.size}, m), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError("u must be finite")
        tu, uw = _from(t, u, t_step)
        effort = _trapz(uw**2 if u.ndim == 1 else np.sum(uw**2, axis=1), tu)

    return StepMetrics(
        overshoot_pct=100.0 * max(0.0, float(np.max(s * (yw - target)))) / abs(size),
        peak=float(yw[i_peak]),
        peak_time_s=float(tw[i_peak] - t_step),
        rise_time_s=t_hi - t_lo if math.isfinite(t_hi) else math.inf,
        settling_time_s=_settling(tw, yw - target, band * abs(size)) - t_step,
        steady_state_error=y_ref - y_end,
        iae=_trapz(abs_e, tw),
        itae=_trapz((tw - t_step) * abs_e, tw),
        effort=effort,
        final_value=y_end,
        step_size=y_ref - y0,
        undershoot_pct=100.0 * max(0.0, float(np.max(-s * (yw - y0)))) / abs(size),
    )
