"""What the charts draw, in numbers: min/max columns and nice y axes (no viser here).

viser sends every array of a uPlot chart raw (8 bytes a point, uncompressed) and
resends the whole tuple on each update, so a chart costs what its points cost. The
charts therefore get one column per few pixels, each column the min and the max of the
samples in it (a spike stays visible), on a grid of column widths that only ever
doubles (``column_width``): the columns stay put between updates, so nothing flickers.

The y axis is chosen here too (``AxisRange``): a range made of a nice step (1, 2 or 5
× 10^k) with 3 to 6 labelled ticks, kept while the data fits it well, so the
axis does not twitch with every update and every change of it is worth sending.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["nice_ticks", "AxisRange", "column_width", "minmax_columns", "merge_columns", "without_gaps", "BASE_WIDTH"]

BASE_WIDTH = 0.02  # s: column widths are BASE_WIDTH * 2**k (the history's record period)
# No 2.5: uPlot rounds a range's ends to a tenth of its magnitude, which a multiple of
# 2.5 x 10^k is not always (-7.5 would become -8).
_STEPS = (1.0, 2.0, 5.0)
MIN_TICKS, MAX_TICKS = 3, 6


def nice_ticks(lo: float, hi: float, min_span: float) -> tuple[float, float, list[float]]:
    """A y range holding ``[lo, hi]`` (at least ``min_span`` wide, centred on the data)
    split by a nice step into ``MIN_TICKS``..``MAX_TICKS`` ticks: (bottom, top, ticks)."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        lo = hi = 0.0
    lo, hi = min(lo, hi), max(lo, hi)
    if hi - lo < min_span:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * min_span, mid + 0.5 * min_span
    span = hi - lo
    exp = math.floor(math.log10(span / MAX_TICKS))
    for k in (exp - 1, exp, exp + 1, exp + 2):
        for m in _STEPS:
            step = m * 10.0**k
            bottom, top = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
            if top - bottom + 1 <= MAX_TICKS:
                ticks = [round(i * step, 10) for i in range(bottom, top + 1)]
                return ticks[0], ticks[-1], ticks
    raise AssertionError("unreachable: a step of 10^(exp+2) always gives few ticks")  # pragma: no cover


class AxisRange:
    """A chart's y range that changes only when the data leaves it or fills it poorly.

    ``update(lo, hi)`` returns the new ``(bottom, top, ticks)`` when it changed, else None.
    """

    PAD = 0.05  # of the data's span, so a line never runs along the frame
    LOOSE = 0.3  # the range is refitted once the (padded) data fills less than this of it

    def __init__(self, min_span: float):
        self.min_span = float(min_span)
        self.current: tuple[float, float, list[float]] | None = None

    def update(self, lo: float, hi: float):
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return None
        pad = self.PAD * max(hi - lo, self.min_span)
        lo, hi = lo - pad, hi + pad
        if self.current is not None:
            bottom, top, _ = self.current
            fits = bottom <= lo and hi <= top
            snug = (hi - lo) >= self.LOOSE * (top - bottom) or (top - bottom) <= self.min_span * 1.5
            if fits and snug:
                return None
        self.current = nice_ticks(lo, hi, self.min_span)
        return self.current


def column_width(span_s: float, max_columns: int) -> float:
    """The smallest ``BASE_WIDTH * 2**k`` s that cuts ``span_s`` into at most ``max_columns``."""
    k = max(0, math.ceil(math.log2(max(span_s, BASE_WIDTH) / (max_columns * BASE_WIDTH)) - 1e-9))
    return BASE_WIDTH * 2.0**k


def _pairs(width: float, index: np.ndarray, lo: np.ndarray, hi: np.ndarray, rising: np.ndarray):
    """Two points per column, at its first and third quarter: min then max where the
    signal rises through the column, max then min where it falls."""
    x = np.empty(2 * len(index))
    x[0::2] = (index + 0.25) * width
    x[1::2] = (index + 0.75) * width
    ys = np.empty((lo.shape[0], 2 * len(index)))
    ys[:, 0::2] = np.where(rising, lo, hi)
    ys[:, 1::2] = np.where(rising, hi, lo)
    return x, ys


def minmax_columns(t: np.ndarray, values: np.ndarray, width: float):
    """Samples ``values`` (series x samples) at times ``t`` (ascending) -> two points a
    column of ``width`` s, columns aligned on multiples of ``width``: (x, ys)."""
    values = np.atleast_2d(values)
    if len(t) == 0:
        return np.empty(0), np.empty((values.shape[0], 0))
    col = np.floor(t / width + 1e-9).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])
    ends = np.r_[starts[1:], len(t)] - 1
    with np.errstate(invalid="ignore"):
        lo = np.fmin.reduceat(values, starts, axis=1)
        hi = np.fmax.reduceat(values, starts, axis=1)
    rising = ~(values[:, starts] > values[:, ends])
    return _pairs(width, col[starts], lo, hi, rising)


def merge_columns(width: float, bin_width: float, first_bin: int, lo: np.ndarray, hi: np.ndarray, last: np.ndarray):
    """Archived bins (series x bins of ``bin_width`` s from bin ``first_bin``: their min,
    max and last sample) merged into columns of ``width`` s (a multiple of ``bin_width``)."""
    k = max(1, int(round(width / bin_width)))
    width = k * bin_width  # a column is whole bins
    n = lo.shape[1]
    if n == 0:
        return np.empty(0), np.empty((lo.shape[0], 0))
    index = (first_bin + np.arange(n)) // k
    starts = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])
    with np.errstate(invalid="ignore"):
        clo = np.fmin.reduceat(lo, starts, axis=1)
        chi = np.fmax.reduceat(hi, starts, axis=1)
    ends = np.r_[starts[1:], n] - 1
    # A column rises if its last sample is above the one before it.
    before = np.concatenate([last[:, :1], last[:, ends[:-1]]], axis=1)
    rising = ~(before > last[:, ends])
    keep = np.isfinite(clo).any(axis=0)
    return _pairs(width, index[starts][keep], clo[:, keep], chi[:, keep], rising[:, keep])


def without_gaps(ys: np.ndarray, partners) -> np.ndarray:
    """``ys`` (series x points) with no NaN or infinity left, for uPlot.

    uPlot takes a chart's y range from ``Math.min``/``Math.max`` over every series, and
    one NaN makes that range NaN: the whole chart goes blank, axis and all, until the NaN
    has left the window (issue 24: the ghost's columns before compare mode was switched
    on). So a series' gap is filled from ``partners[i]`` (the row of the series it was
    forked from, or None): the ghost starts from the main rig's state, so before it
    started its past *is* the main rig's, drawn under the main line. What is left is held
    from the finite point before it (after it, at the start); a series with none is drawn at 0.
    """
    out = np.array(ys, dtype=float, copy=True)
    for i, j in enumerate(partners):
        if j is not None:
            gap = ~np.isfinite(out[i])
            out[i, gap] = out[j, gap]
    for row in out:
        ok = np.isfinite(row)
        if ok.all():
            continue
        if not ok.any():
            row[:] = 0.0
            continue
        idx = np.flatnonzero(ok)  # the last finite point at or before each point (the first one before it)
        held = idx[np.clip(np.searchsorted(idx, np.arange(len(row)), side="right") - 1, 0, None)]
        row[~ok] = row[held[~ok]]
    return out
