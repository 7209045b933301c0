"""Replay of a recorded run: a clock over the session's history, apart from the live run.

A :class:`Replay` is written by the tab's GUI callbacks (seek, play, pause, speed, back
to live) under its lock, and advanced and read by the loop thread, which owns the
history it replays: ``advance`` once a scene frame gives the time to show, or None
while the tab shows the live run. Replaying never changes the run: the 3D rig, the ghost
and the plots are drawn from the record, and the simulation stays paused meanwhile.

A replay ends when the run plays again or is reset (the loop sees it; the record it
replayed is gone with a reset), or with "back to live". The *replayed span* is the
earliest to the latest time shown since the replay began: what "download replayed
span" exports. A replay that paused a playing run remembers when (:attr:`Replay.held_at`):
"back to live" plays that run on (``app.panels.replay``), and the status line says so
meanwhile.
"""

from __future__ import annotations

import math
import threading
import time

from uotcs_core.signals import LIMITS

from .limits import RefusedChange

__all__ = ["Replay"]


class Replay:
    """One tab's replay clock (see the module docstring)."""

    def __init__(self, clock=time.monotonic):
        self._lock = threading.Lock()
        self._clock = clock
        self.active = False
        self.playing = False
        self.speed = 1.0
        self._seek: float | None = None
        self._t = 0.0  # the time shown (loop thread)
        self._span: tuple[float, float] | None = None
        self._wall: float | None = None
        self._runs = None  # the run (RunState.runs) the replay belongs to
        self._was_playing = False
        self._rewind = False  # play() was pressed: at the end of the record, start again
        self._held_at: float | None = None  # the live run's t when this replay paused it (it was playing)

    # ------------------------------------------------------------------ GUI threads
    def seek(self, t: float) -> None:
        """Show the record at ``t`` s (clamped to the record by the loop)."""
        t = float(t)
        if not math.isfinite(t):
            raise RefusedChange(f"replay time {t!r} is not a number; allowed: a time of the recorded run, s")
        with self._lock:
            self.active = True
            self._seek = t

    def play(self) -> None:
        """Play on from the time shown; from the start of the record if that is its end
        (a replay begun by "play" starts at the newest sample)."""
        with self._lock:
            self.active = True
            self.playing = True
            self._wall = None
            self._rewind = True

    def pause(self) -> None:
        with self._lock:
            self.playing = False

    def set_speed(self, speed: float) -> None:
        """Replay speed, 0.25 to 4 × real time (the run's own speed range)."""
        speed = LIMITS["speed"].check("replay speed", speed)
        with self._lock:
            self.speed = float(speed)

    def paused_the_run(self, t: float) -> None:
        """This replay paused the live run, which was playing, at ``t`` s of the run (the
        first time counts: a later seek finds the run paused already)."""
        with self._lock:
            if self._held_at is None:
                self._held_at = float(t)

    @property
    def held_at(self) -> float | None:
        """The live run's time when this replay paused it; None if the run was paused before."""
        with self._lock:
            return self._held_at

    def leave(self) -> float | None:
        """Back to the live run. Returns :attr:`held_at` (the caller plays that run on),
        None when the replay found the run paused or has already ended."""
        with self._lock:
            held = self._held_at
            self._stop()
            return held

    def _stop(self) -> None:
        self.active = self.playing = False
        self._seek = None
        self._span = None
        self._wall = None
        self._held_at = None  # a reset or the run played again: nothing left to play on

    @property
    def span(self) -> tuple[float, float] | None:
        """(first, last) time shown since the replay began; None while live."""
        with self._lock:
            return self._span

    # ------------------------------------------------------------------ loop thread
    @property
    def shown(self) -> float | None:
        """The time the last ``advance`` showed, None while live (loop thread)."""
        return self._t if self.active and self._runs is not None else None

    def advance(self, run) -> float | None:
        """The time to show now (s of the run), or None for the live run.

        ``run`` is the session's ``RunState``: a reset or a run that plays again ends the
        replay; a replay that plays on reaches the end of the record and pauses there.
        """
        with self._lock:
            playing_run = bool(run.values.playing)
            started = playing_run and not self._was_playing
            self._was_playing = playing_run
            if self.active and (started or (self._runs is not None and run.runs != self._runs)):
                self._stop()
            if not self.active:
                self._runs = None
                return None
            h = run.history
            end = h.t_last if len(h) else 0.0
            if self._runs is None:  # the replay begins: at the newest sample unless seeking
                self._runs = run.runs
                self._t = end
            now = self._clock()
            if self._seek is not None:
                self._t, self._seek = self._seek, None
            elif self._rewind and self._t >= end:
                self._t = 0.0
            elif self.playing and self._wall is not None:
                self._t += self.speed * (now - self._wall)
            self._rewind = False
            self._wall = now
            self._t = min(max(self._t, 0.0), end)
            if self.playing and self._t >= end:
                self.playing = False
            lo, hi = self._span if self._span is not None else (self._t, self._t)
            self._span = (min(lo, self._t), max(hi, self._t))
            return self._t
