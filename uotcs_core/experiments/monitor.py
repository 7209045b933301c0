"""The health monitor while a run goes on (issue 27, item 3): ``diagnosis`` on a growing log.

A rig's controller reads its encoders and sends a command at every sample; a
:class:`LogRecorder` keeps those rows (what ``diagnosis.rig_log`` makes of a headless run),
appended by the thread that flies the rig and read by another. A :class:`LiveMonitor`
follows the log as it grows:

* the observer's residual is continued chunk by chunk (``diagnosis.residuals(...,
  state=)``): after any number of chunks it is the residual of the whole log, bit for bit,
  and a chunk costs what its rows cost;
* each new row is checked for what can make ``diagnose`` report a fault -- an alarm (the
  post-filtered residual beyond its threshold, outside the warm-up and the stops: the same
  test ``diagnose`` starts from) and an encoder's jump candidate (its second difference
  beyond the parity limit). While neither has happened, ``diagnose`` on the log would
  report nothing: the verdict is "no fault detected" without running it;
* once one has, ``diagnose`` runs on the whole log (:meth:`LiveMonitor.due` says when:
  ``FIT_S`` after the first event, so that the isolation has its window, then after
  ``REDIAGNOSE_S`` of new log, twice that, ... up to ``MAX_REDIAGNOSE_S``: a run of ten
  minutes is diagnosed a dozen times, not a hundred), and the verdict is its report "as of"
  the log's end it saw.

So the live verdict *is* ``diagnose`` on the same log (tests/test_monitor.py flies a run in
the lab and compares). The log restarts when the rig the monitor models changes (its
parameters, plant, friction, saturation, controller period): a residual of one rig against
the model of another is no evidence of a fault.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from ..signals import AXES
from .diagnosis import (
    FIT_S,
    STOP_GATE_S,
    STOP_MARGIN_DEG,
    WARMUP_S,
    Model,
    Report,
    RigLog,
    Thresholds,
    diagnose,
    residuals,
)

__all__ = [
    "LogRecorder",
    "LogSegment",
    "LiveMonitor",
    "REDIAGNOSE_S",
    "MAX_REDIAGNOSE_S",
    "MONITOR_SECONDS",
    "MAX_ROWS",
]

REDIAGNOSE_S = 5.0  # s of new log before the second diagnosis; the gap doubles each time ...
MAX_REDIAGNOSE_S = 60.0  # ... up to this: a verdict that stands costs less and less to keep
MONITOR_SECONDS = 600.0  # s of log kept per run (a lesson's longest); later rows are not monitored ...
MAX_ROWS = 60_000  # ... nor rows beyond this many (2.9 MB: ten minutes at the default 100 Hz)


@dataclass(frozen=True)
class LogSegment:
    """One stretch of log with one model of the rig: rows since ``t0`` [s] at ``period``."""

    number: int
    model: Model
    period: float
    t0: float
    reason: str  # why it started ("" at a reset)


class LogRecorder:
    """What a rig logs at each controller sample: time, the three readings the controller
    got [rad] and its two commands [N] -- one writer thread, any readers (one lock).

    Rows are kept for ``MONITOR_SECONDS`` of a segment, at most ``MAX_ROWS`` (48 bytes a row:
    2.9 MB, ten minutes at 100 Hz; grown as needed); ``full`` says that later rows were dropped."""

    def __init__(self, capacity_s: float = MONITOR_SECONDS):
        self.capacity_s = float(capacity_s)
        self._lock = threading.Lock()
        self._rows = np.empty((0, 6))
        self._n = 0
        self._capacity = 0
        self.full = False
        self.segment: LogSegment | None = None

    def restart(self, model: Model, period: float, t0: float, reason: str = "") -> None:
        """A new segment from ``t0`` (the rows of the last one go)."""
        number = 0 if self.segment is None else self.segment.number + 1
        with self._lock:
            self.segment = LogSegment(number, model, float(period), float(t0), reason)
            self._n, self.full = 0, False
            self._capacity = min(int(round(self.capacity_s / period)) + 1, MAX_ROWS)
            if len(self._rows) > 4096:  # a long run's memory goes back at a reset
                self._rows = np.empty((0, 6))

    def append(self, t: float, q, u_cmd) -> None:
        with self._lock:
            if self.segment is None:
                return
            n = self._n
            if n >= self._capacity:
                self.full = True
                return
            if n == len(self._rows):
                grown = np.empty((min(max(1024, 2 * n), self._capacity), 6))
                grown[:n] = self._rows[:n]
                self._rows = grown
            row = self._rows[n]
            row[0] = t
            row[1:4] = q[:3]
            row[4:6] = u_cmd
            self._n = n + 1

    def read(self, start: int = 0) -> tuple[LogSegment | None, np.ndarray]:
        """(the segment, a copy of its rows from ``start``)."""
        with self._lock:
            return self.segment, self._rows[start : self._n].copy()

    def __len__(self) -> int:
        return self._n


class LiveMonitor:
    """The monitor on one segment of a log (see the module docstring).

    ``feed(rows)`` takes the rows that came since the last call ((n, 6): t, q, u_cmd);
    ``due()`` says whether ``diagnose`` should run now on the whole log (``run(log)``);
    ``report`` is the last report, ``as_of`` the log's end it saw. ``trace`` holds the
    post-filtered residual in units of its alarm threshold (float32, for a chart)."""

    def __init__(self, segment: LogSegment, thresholds: Thresholds | None = None):
        self.segment = segment
        self.model, self.period, self.t0 = segment.model, segment.period, segment.t0
        self.th = thresholds or Thresholds()
        counts = np.asarray(self.th.counts_per_rev, dtype=float)
        self._count = np.where(counts > 0, 2 * np.pi / np.where(counts > 0, counts, 1.0), 1e-4)
        self._limit = 1.0 / (self.th.h * np.asarray(self.th.sigma, dtype=float))
        self._state = None
        self._head = np.empty((0, 6))  # the first row, until a second one gives the sample period
        self._last2 = np.empty((0, 3))  # the last two readings (the parity check's second difference)
        self._near2 = np.empty((0, 3), dtype=bool)  # ... and whether each was near a stop
        self.t_first = math.nan  # the log's first row [s]: its warm-up runs from there
        self._stopped_at = -math.inf  # the last row near a stop (the alarm waits STOP_GATE_S after it)
        self.rows = 0
        self.t_end = math.nan
        self.trace = np.empty((0, 3), dtype=np.float32)
        self.t_trace = np.empty(0)
        self.first_event: float | None = None  # the first alarm or jump candidate [s]
        self.event_axis: str | None = None
        self.report: Report | None = None
        self.as_of: float | None = None
        self.runs = 0  # diagnoses so far
        self._gap = REDIAGNOSE_S

    # ------------------------------------------------------------------ the observer, row by row
    def feed(self, rows: np.ndarray) -> None:
        rows = np.asarray(rows, dtype=float)
        if not len(rows):
            return
        if self._state is None:
            rows = np.concatenate([self._head, rows])
            if len(rows) < 2:
                self._head = rows
                return
            self._head = np.empty((0, 6))
        t, q, u = rows[:, 0], rows[:, 1:4], rows[:, 4:6]
        res = residuals(self.model, t, q, u, state=self._state)
        self._state = res.state
        z = res.rf * self._limit
        self.trace = np.concatenate([self.trace, z.astype(np.float32)])
        self.t_trace = np.concatenate([self.t_trace, t])
        first = self.rows == 0
        self.rows += len(rows)
        self.t_end = float(t[-1])
        if self.first_event is None:
            self._look_for_events(t, q, z, first)

    def _look_for_events(self, t, q, z, first: bool) -> None:
        # What can make diagnose report a fault (its own rules, row by row): an alarm on a
        # sample it watches, or an encoder's jump candidate away from the stops.
        if first:
            self.t_first = float(t[0])
        valid = t >= self.t_first + WARMUP_S - 1e-9
        near = np.zeros(q.shape, dtype=bool)
        if self.model.stops is not None:
            lo, hi = self.model.stops.arrays()
            m = math.radians(STOP_MARGIN_DEG)
            near = (q <= lo + m) | (q >= hi - m)
            last = np.where(near.any(axis=1), t, -math.inf)
            last = np.maximum(np.maximum.accumulate(last), self._stopped_at)
            self._stopped_at = float(last[-1])
            valid &= np.round((t - last) / self.period) > int(round(STOP_GATE_S / self.period))
        alarm = valid & (np.abs(z).max(axis=1) > 1.0)
        qx = np.concatenate([self._last2, q])
        nx = np.concatenate([self._near2, near])
        self._last2, self._near2 = qx[-2:].copy(), nx[-2:].copy()
        jump = np.zeros(len(t), dtype=bool)
        if len(qx) > 2:
            d2 = np.abs(qx[2:] - 2 * qx[1:-1] + qx[:-2]) / self._count
            calm = ~(nx[2:] | nx[1:-1] | nx[:-2])
            jump[len(t) - len(d2) :] = ((d2 > self.th.jump_counts) & calm).any(axis=1)
        hit = np.flatnonzero(alarm | jump)
        if hit.size:
            k = int(hit[0])
            self.first_event = float(t[k])
            self.event_axis = AXES[int(np.argmax(np.abs(z[k])))] if alarm[k] else "encoder"

    # ------------------------------------------------------------------ the verdict
    def due(self) -> bool:
        """Whether ``diagnose`` should run on the log now."""
        if self.first_event is None or self.t_end < self.first_event + FIT_S - 1e-9:
            return False
        return self.as_of is None or self.t_end >= self.as_of + self._gap - 1e-9

    def run(self, log: RigLog) -> Report:
        """``diagnose`` on the whole segment's log (``log``: the recorder's rows so far)."""
        self.report = diagnose(log, self.model, self.th)
        if self.as_of is not None:
            self._gap = min(2.0 * self._gap, MAX_REDIAGNOSE_S)
        self.as_of = float(log.t[-1])
        self.runs += 1
        return self.report

    @property
    def state(self) -> str:
        """ "warming up", "watching" (no event), "isolating" (an event, no report yet) or "reported"."""
        if self.rows == 0 or self.t_end < self.t_first + WARMUP_S:
            return "warming up"
        if self.first_event is None:
            return "watching"
        return "isolating" if self.report is None else "reported"

    def lines(self) -> list[str]:
        """The verdict in ``diagnose``'s words: its report's lines, or "no fault detected"
        while nothing happened that could make it report one (then it would say just that)."""
        if self.report is not None:
            return self.report.lines()
        return ["no fault detected"] if self.first_event is None else []


def log_of(segment: LogSegment, rows: np.ndarray) -> RigLog:
    """The recorder's rows of a segment as a ``RigLog`` (what ``diagnose`` reads)."""
    return RigLog(
        rows[:, 0].copy(), rows[:, 1:4].copy(), rows[:, 4:6].copy(), None, {"period": segment.period, "t0": segment.t0}
    )


__all__ += ["log_of"]
