"""A closed tab's memory goes back (issue 29): the lab collects closed sessions itself.

A tab's session, its panels, its widgets and their callbacks point at each other
(``client.gui`` -> handle -> callback -> panel -> session -> client), so when the tab
closes nothing frees them but Python's cyclic garbage collector -- and its full
collections are rare in a lab: a full one runs only once the objects that survived the
younger ones amount to a quarter of the long-lived ones, and the lab starts with
~200 000 (viser, numba, sympy) while a tab adds ~1 500. Six Studio tabs of 20 runs each
grew the lab from 225 to 426 MB, 28 MB a closed tab in a straight line.

Two things fix it:

* :class:`Reaper` -- ``Lab`` tells it of every closed session; a second later (closes
  come in bursts: one collection for them all, after the disconnect's own thread let
  go of the tab) it runs a full collection, checks through weak references that the
  sessions are gone, tries again later (2, 4, … 64 s) for any still held (a Studio run
  of the closed tab still on the pool), and logs one warning for a session still
  alive after that: a leak worth a report. After each collection it hands freed heap
  back to the system (``malloc_trim``, glibc only), so the resident memory shows it.
* :func:`freeze_startup` -- ``uotcs-lab`` (and each ``--workers`` process) moves what
  exists once the lab is ready into the collector's permanent generation
  (``gc.freeze``): a full collection then visits only what was made since, the tabs
  (~7 800 objects each). With six tabs open on the 2-core machine (load average ~10)
  it took 135 ms for 47 000 objects instead of 550 ms for 229 000; the loop absorbs a
  pause up to its ``max_lag`` (0.1 s) without losing simulated time. A ``Lab`` made in
  Python (tests, a notebook) does not freeze its process.

A collection runs only when a closed session is still alive when its turn comes (one
whose cycles refcounting already freed costs nothing), and at most every
``MIN_INTERVAL_S``, so a burst of closes shares one.

The session's own heavy parts (the Studio's runs) are let go at once by
``Session.close``, before any collection.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import threading
import time
import weakref

from ..logs import LOG

__all__ = ["Reaper", "freeze_startup", "trim_heap"]

FIRST_DELAY_S = 1.0  # after a close: the disconnect's thread has let go of the tab
MIN_INTERVAL_S = 2.0  # between two collections: a burst of closes shares one
RETRY_DELAYS_S = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0)  # for sessions still held (a job of the closed tab)

_trim = None
_trim_lock = threading.Lock()


def trim_heap() -> bool:
    """Give freed heap memory back to the system (glibc's ``malloc_trim``); False where
    there is none. Python frees objects into its allocator and the C heap, which keep
    the pages; a closed tab's ~1.4 MB trajectories otherwise stay resident."""
    global _trim
    with _trim_lock:
        if _trim is None:
            try:
                libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
                _trim = libc.malloc_trim
                _trim.argtypes, _trim.restype = [ctypes.c_size_t], ctypes.c_int
            except (OSError, AttributeError):
                _trim = False
    if not _trim:
        return False
    _trim(0)  # ctypes releases the GIL meanwhile: the loop runs on
    return True


def freeze_startup() -> int:
    """Collect once, then move every object alive into the permanent generation (see the
    module docstring); returns how many were frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


class Reaper:
    """Collects closed sessions soon after they close (see the module docstring).

    ``closed(session)`` returns at once; one daemon thread does the collecting.
    ``stats`` counts collections, their time and the sessions found gone.
    """

    def __init__(
        self,
        first_delay: float = FIRST_DELAY_S,
        retry_delays=RETRY_DELAYS_S,
        min_interval: float = MIN_INTERVAL_S,
        collect=gc.collect,
        trim=trim_heap,
    ):
        self.first_delay, self.retry_delays = float(first_delay), tuple(retry_delays)
        self.min_interval = float(min_interval)
        self._last = -float("inf")  # when the latest collection ended
        self._collect, self._trim = collect, trim
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._pending: list = []  # [weakref, tries, due] of closed sessions not yet seen gone
        self._stopped = False
        self._thread: threading.Thread | None = None
        self.stats = {"collections": 0, "collect_s_max": 0.0, "collect_s_total": 0.0, "released": 0, "held": 0}

    def closed(self, session) -> None:
        """``session``'s tab closed: collect it a moment from now."""
        try:
            ref = weakref.ref(session)
        except TypeError:  # not weakly referable (a stand-in in a test): nothing to watch
            return
        due = time.monotonic() + self.first_delay
        with self._lock:
            if self._stopped:
                return
            self._pending.append([ref, 0, due])
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="uotcs-lab-reaper", daemon=True)
                self._thread.start()
            self._wake.notify()

    def alive(self) -> int:
        """Closed sessions not yet seen gone."""
        with self._lock:
            return sum(1 for ref, _, _ in self._pending if ref() is not None)

    def stop(self) -> None:
        with self._lock:
            self._stopped = True
            self._pending.clear()
            self._wake.notify()

    def _run(self) -> None:
        while True:
            with self._lock:
                while not self._stopped:
                    if self._pending:
                        wait = max(min(e[2] for e in self._pending), self._last + self.min_interval) - time.monotonic()
                        if wait <= 0:
                            break
                    else:
                        wait = None
                    self._wake.wait(wait)
                if self._stopped:
                    return
            with self._lock:
                needed = any(ref() is not None for ref, _, _ in self._pending)
            t0 = time.perf_counter()
            if needed:
                try:
                    self._collect()
                except Exception:  # a finalizer's error: the next close collects again
                    LOG.exception("collecting closed tabs failed")
                self._trim()
            took = time.perf_counter() - t0
            now = time.monotonic()
            if needed:
                self._last = now
            with self._lock:
                st = self.stats
                if needed:
                    st["collections"] += 1
                    st["collect_s_total"] += took
                    st["collect_s_max"] = max(st["collect_s_max"], took)
                keep = []
                for entry in self._pending:
                    ref, tries, due = entry
                    if ref() is None:
                        st["released"] += 1
                    elif due > now:
                        keep.append(entry)  # closed meanwhile: its own turn comes
                    elif tries < len(self.retry_delays):
                        keep.append([ref, tries + 1, now + self.retry_delays[tries]])
                    else:
                        st["held"] += 1
                        LOG.warning(
                            "a closed tab's session is still in memory %.0f s after it closed: "
                            "something keeps it (please report this)",
                            self.first_delay + sum(self.retry_delays),
                        )
                self._pending = keep
