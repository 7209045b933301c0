"""What the loop records of a session's run: the history, snapshots of it, step events.

A :class:`History` has two tiers with a fixed memory budget (``HISTORY_BUDGET_BYTES``):

* the **recent** rows, every sample (50 Hz) of the last ``HISTORY_SECONDS`` (10 min, the
  longest lesson a lesson file may ask for, so its outcomes are always measured on every
  sample): the live plots, metrics, lesson outcomes, the CSV download;
* the **whole run** since the last reset in at most ``ARCHIVE_BINS`` time bins, each the
  min, the max and the last sample of every column; when the run outgrows them, pairs of
  bins merge (the bin width doubles), so a run of any length fits: the whole-run plots and
  the replay of times older than the recent rows.

The loop thread is the only writer and the only reader of a :class:`History`; other
threads ask for a copy through a :class:`Snapshot`, which the loop fills at its next tick.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from .chart_data import BASE_WIDTH, merge_columns, minmax_columns

__all__ = [
    "History",
    "Snapshot",
    "StepEvent",
    "RECORD_PERIOD",
    "HISTORY_SECONDS",
    "ARCHIVE_BINS",
    "ARCHIVE_BIN_S",
    "HISTORY_BUDGET_BYTES",
]

RECORD_PERIOD = 0.02  # s: 50 Hz into the history (plots, metrics, CSV, lesson outcomes)
HISTORY_SECONDS = 10 * 60  # every sample of the last 10 min (= lessons' longest duration_s)
ARCHIVE_BINS = 2048  # the whole run in at most this many bins
ARCHIVE_BIN_S = 8 * BASE_WIDTH  # s: the first bin width (0.16 s; 2048 bins = 5.5 min before merging)
_N_COLUMNS = 19
# 8 bytes a value: the recent rows, and three values a column per archived bin.
HISTORY_BUDGET_BYTES = 8 * _N_COLUMNS * (int(HISTORY_SECONDS / RECORD_PERIOD) + 3 * ARCHIVE_BINS)


class _Archive:
    """The whole run in time bins ``[b w, (b + 1) w)`` from t = 0: min, max, last row."""

    def __init__(self, n_columns: int, capacity: int = ARCHIVE_BINS, width: float = ARCHIVE_BIN_S):
        self.capacity = int(capacity)
        self.base_width = float(width)
        self._n_columns = n_columns
        self.clear()

    def clear(self) -> None:
        self.width = self.base_width
        size = min(64, self.capacity)
        self.lo, self.hi, self.last = (np.full((size, self._n_columns), np.nan) for _ in range(3))
        self.n = 0  # bins in use (the last may still be filling)

    @property
    def nbytes(self) -> int:
        return self.lo.nbytes + self.hi.nbytes + self.last.nbytes

    def add(self, row: np.ndarray) -> None:
        b = int(row[0] // self.width)
        while b >= self.capacity:
            self._halve()
            b = int(row[0] // self.width)
        if b >= self.lo.shape[0]:
            size = min(self.capacity, max(2 * self.lo.shape[0], b + 1))
            for name in ("lo", "hi", "last"):
                old = getattr(self, name)
                grown = np.full((size, self._n_columns), np.nan)
                grown[: old.shape[0]] = old
                setattr(self, name, grown)
        np.fmin(self.lo[b], row, out=self.lo[b])
        np.fmax(self.hi[b], row, out=self.hi[b])
        self.last[b] = row
        self.n = max(self.n, b + 1)

    def _halve(self) -> None:
        """Merge bins pairwise: twice the width, half the bins."""
        half = self.lo.shape[0] // 2
        for name, merge in (("lo", np.fmin), ("hi", np.fmax)):
            a = getattr(self, name)
            a[:half] = merge(a[0 : 2 * half : 2], a[1 : 2 * half : 2])
            a[half:] = np.nan
        odd = self.last[1 : 2 * half : 2]
        self.last[:half] = np.where(np.isnan(odd[:, :1]), self.last[0 : 2 * half : 2], odd)
        self.last[half:] = np.nan
        self.n = (self.n + 1) // 2
        self.width *= 2.0

    def span(self, t0: float, t1: float) -> slice:
        return slice(max(0, int(t0 // self.width)), min(self.n, int(t1 // self.width) + 1))


class History:
    """Samples of a run, oldest first: every sample of the recent past (a ring that
    grows on demand up to ``capacity`` rows) and the whole run, binned (``_Archive``).

    Columns are ``COLUMNS`` in core units (s, rad, rad/s, N); ghost columns are NaN while
    compare mode is off.
    """

    COLUMNS = (
        "t",
        "travel",
        "elevation",
        "pitch",
        "travel_rate",
        "elevation_rate",
        "pitch_rate",
        "travel_ref",
        "elevation_ref",
        "pitch_ref",
        "Ff",
        "Fb",
        "Ff_cmd",
        "Fb_cmd",
        "ghost_travel",
        "ghost_elevation",
        "ghost_pitch",
        "ghost_Ff",
        "ghost_Fb",
    )

    def __init__(
        self,
        capacity: int = int(HISTORY_SECONDS / RECORD_PERIOD),
        *,
        archive_bins: int = ARCHIVE_BINS,
        archive_bin_s: float = ARCHIVE_BIN_S,
    ):
        self.capacity = int(capacity)
        # Start small: most sessions never record the full 10 min.
        self._buf = np.empty((min(1024, self.capacity), len(self.COLUMNS)))
        self._count = 0  # rows appended since the last clear
        self.archive = _Archive(len(self.COLUMNS), archive_bins, archive_bin_s)

    def __len__(self) -> int:
        return min(self._count, self.capacity)

    @property
    def total(self) -> int:
        """Rows appended since the last clear (also those that fell off a full ring)."""
        return self._count

    @property
    def dropped(self) -> int:
        """Rows that fell off the start of a run longer than the recent rows hold."""
        return max(0, self._count - self.capacity)

    @property
    def nbytes(self) -> int:
        """Memory held by the samples (both tiers), bytes; at most ``HISTORY_BUDGET_BYTES``."""
        return self._buf.nbytes + self.archive.nbytes

    def clear(self) -> None:
        self._count = 0
        self.archive.clear()

    def append(self, row) -> None:
        n = self._count
        if n < self.capacity and n == self._buf.shape[0]:
            grown = np.empty((min(2 * n, self.capacity), self._buf.shape[1]))
            grown[:n] = self._buf
            self._buf = grown
        slot = self._buf[n % self.capacity]
        slot[:] = row
        self._count = n + 1
        self.archive.add(slot)

    # ------------------------------------------------------------------ the recent rows
    def _rows(self, start: int, stop: int) -> np.ndarray:
        """A copy of the held rows ``start:stop`` (0 = the oldest held), oldest first."""
        if self._count <= self.capacity:
            return self._buf[start:stop].copy()
        first = self._count % self.capacity
        return self._buf[(np.arange(start, stop) + first) % self.capacity]

    def _t(self, i: int) -> float:
        first = 0 if self._count <= self.capacity else self._count % self.capacity
        return float(self._buf[(first + i) % self.capacity, 0])

    def _index(self, t: float) -> int:
        """The first held row with time >= t (binary search on the ring, no copy)."""
        lo, hi = 0, len(self)
        while lo < hi:
            mid = (lo + hi) // 2
            if self._t(mid) < t:
                lo = mid + 1
            else:
                hi = mid
        return lo

    def head(self, n: int) -> np.ndarray:
        """A copy of the oldest ``n`` rows still held, oldest first (the start of the run
        unless it is longer than the recent rows)."""
        return self._rows(0, max(0, min(int(n), len(self))))

    def last(self, n: int | None = None) -> np.ndarray:
        """A copy of the newest ``n`` rows (all rows when ``None``), oldest first."""
        size = len(self)
        n = size if n is None else max(0, min(int(n), size))
        return self._rows(size - n, size)

    @property
    def t_first(self) -> float:
        """Time of the oldest held row (inf when empty)."""
        return self._t(0) if len(self) else float("inf")

    @property
    def t_last(self) -> float:
        """Time of the newest row (nan when empty)."""
        return self._t(len(self) - 1) if len(self) else float("nan")

    # ------------------------------------------------------------------ any time of the run
    def between(self, t0: float, t1: float) -> np.ndarray:
        """Rows with ``t0 <= t <= t1``: every sample where the recent rows hold it, one
        row a bin (its last sample) before that."""
        fine_from = self.t_first
        parts = []
        if t0 < fine_from:
            a = self.archive
            rows = a.last[a.span(t0, min(t1, fine_from))]
            rows = rows[np.isfinite(rows[:, 0])]
            parts.append(rows[(rows[:, 0] >= t0) & (rows[:, 0] <= t1) & (rows[:, 0] < fine_from)])
        if t1 >= fine_from:
            parts.append(self._rows(self._index(t0), self._index(t1 + 1e-9)))
        return np.concatenate(parts) if parts else np.empty((0, len(self.COLUMNS)))

    def state_at(self, t: float) -> np.ndarray | None:
        """The row at time ``t``, interpolated linearly between the samples around it
        (the archived bins' last samples before the recent rows); None when empty."""
        if not len(self):
            return None
        if t >= self.t_first:
            i = self._index(t)
            if i >= len(self):
                return self._rows(len(self) - 1, len(self))[0]
            rows = self._rows(max(0, i - 1), i + 1)
        else:
            rows = self.between(t - 2 * self.archive.width, t + 2 * self.archive.width)
            if len(rows) == 0:
                return self._rows(0, 1)[0]
        k = int(np.searchsorted(rows[:, 0], t))
        if k <= 0:
            return rows[0].copy()
        if k >= len(rows):
            return rows[-1].copy()
        a, b = rows[k - 1], rows[k]
        f = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 1.0
        return a + f * (b - a)

    def columns(self, t0: float, t1: float, names, width: float):
        """Two points (min, max) a column of ``width`` s for the columns ``names`` over
        ``[t0, t1]``: from every sample where held, else from the archive. (x, ys)."""
        idx = [self.COLUMNS.index(n) for n in names]
        if t0 >= self.t_first:
            rows = self._rows(self._index(t0), self._index(t1 + 1e-9))
            return minmax_columns(rows[:, 0], rows[:, idx].T, width)
        a = self.archive
        s = a.span(t0, t1)
        return merge_columns(width, a.width, s.start, a.lo[s, idx].T, a.hi[s, idx].T, a.last[s, idx].T)


class Snapshot:
    """A copy of a session's recent history made by the loop thread (the history's only writer)."""

    def __init__(self):
        self._done = threading.Event()
        self.rows: np.ndarray | None = None

    def fill(self, history: History) -> None:
        self.rows = history.last()
        self._done.set()

    def wait(self, timeout: float = 5.0) -> np.ndarray:
        """The rows, oldest first; raises TimeoutError if the loop is not running."""
        if not self._done.wait(timeout):
            raise TimeoutError(f"the simulation loop did not answer within {timeout} s")
        return self.rows


@dataclass(frozen=True)
class StepEvent:
    """A setpoint change on one axis, in simulated time (the metrics start here)."""

    t: float
    y_initial_deg: float
    ref_deg: float
