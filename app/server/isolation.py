"""No tab can hold up another: per-tab callback queues, message budgets, and long work
kept off viser's shared callback pool.

viser runs every widget callback of every tab on one pool of 32 threads. Three tools
keep one tab inside its share of it (plain Python, no viser names; ``viser_compat``
wires them in):

* :class:`TabWorker` -- a tab's callbacks run one at a time, so one tab occupies at most
  one pool thread; a callback still waiting when its widget changes again is replaced
  by the newer one (the latest value wins, nothing piles up);
* :class:`TokenBucket` and :class:`Throttle` -- the budget of a tab's incoming messages
  and "say it once a minute" for the notices and log lines about it;
* :func:`start_long` -- work that may take seconds waiting (a PNG render the browser must
  send, the Diagnose tab's monitor) goes to a small pool of its own, one job per owner, and
  bounds its own wait (``get_render``'s timeout); the callback that asked returns at once.
  Work that computes for seconds goes to the studio's scheduler and process instead
  (``app.studio.jobs``: a headless lesson run too), off the lab's GIL.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Callable

from ..logs import LOG

__all__ = ["TokenBucket", "Throttle", "TabWorker", "start_long", "short", "LONG_WORKERS"]

LONG_WORKERS = 2  # long jobs at once, all tabs together: each may hold a core (headless runs)
_long_pool = ThreadPoolExecutor(max_workers=LONG_WORKERS, thread_name_prefix="uotcs-long")
_long_busy: dict[object, Future] = {}  # owner -> its job while it runs
_long_lock = threading.Lock()


def short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters: a log line or a notice never carries a
    megabyte a page sent."""
    try:
        text = repr(value)
    except Exception:  # a hostile object's __repr__ must not break the refusal
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else f"{text[: limit - 12]}…({len(text)} chars)"


class TokenBucket:
    """``rate`` tokens per second, at most ``burst`` saved; :meth:`take` spends one.

    A student dragging a slider sends tens of messages a second; a flood sends
    thousands. The bucket lets the first through and drops the excess.
    """

    def __init__(self, rate: float, burst: float, clock: Callable[[], float] = time.monotonic):
        self.rate, self.burst, self.clock = float(rate), float(burst), clock
        self._tokens = float(burst)
        self._t = clock()

    def take(self, n: float = 1.0) -> bool:
        """Spend ``n`` tokens if there are that many (else spend none)."""
        now = self.clock()
        self._tokens = min(self.burst, self._tokens + (now - self._t) * self.rate)
        self._t = now
        if self._tokens >= n:
            self._tokens -= n
            return True
        return False


class Throttle:
    """Lets an event through once per ``every`` seconds and counts the ones it held back.

    ``ready()`` returns None while held back, else how many were held back since the
    last one that passed (0 the first time).
    """

    def __init__(self, every: float = 60.0, clock: Callable[[], float] = time.monotonic):
        self.every, self.clock = float(every), clock
        self._next = -float("inf")
        self._held = 0

    def ready(self) -> int | None:
        now = self.clock()
        if now < self._next:
            self._held += 1
            return None
        held, self._held, self._next = self._held, 0, now + self.every
        return held


class TabWorker:
    """One tab's callbacks, one at a time, on a shared pool; the latest per key wins.

    ``submit(key, fn, *args)`` queues ``fn(*args)``. While a job with the same key is
    still waiting, the new one takes its place (and moves to the back of the queue: the
    jobs run in the order of their latest message). At most one job of this tab runs
    at any time, so a tab that floods its widgets holds at most one pool thread.

    Returns a Future that completes when the job ran (or was replaced). A job that
    raises is logged with ``log`` (a session's logger) and its Future still completes
    normally: viser prints the traceback of a failed Future, and a tab's bug goes to the
    lab's log instead.
    """

    def __init__(self, pool, log=LOG):
        self.pool, self.log = pool, log
        self._lock = threading.Lock()
        self._pending: OrderedDict[object, tuple] = OrderedDict()
        self._running = False
        self.ran = 0  # jobs run
        self.merged = 0  # jobs replaced by a newer one of the same key

    def submit(self, key, fn: Callable, *args) -> Future:
        future: Future = Future()
        with self._lock:
            old = self._pending.pop(key, None)
            self._pending[key] = (fn, args, future)
            start = not self._running
            self._running = True
        if old is not None:
            self.merged += 1
            old[2].set_result(None)
        if start:
            try:
                self.pool.submit(self._drain)
            except RuntimeError:  # the pool shut down with the server: nothing runs any more
                with self._lock:
                    self._running = False
                    self._pending.clear()
        return future

    def pending(self) -> int:
        with self._lock:
            return len(self._pending)

    def _drain(self) -> None:
        while True:
            with self._lock:
                if not self._pending:
                    self._running = False
                    return
                _, (fn, args, future) = self._pending.popitem(last=False)
            try:
                fn(*args)
            except Exception:
                self.log.exception("a widget callback failed")
            self.ran += 1
            future.set_result(None)


def start_long(owner, fn: Callable[[], Any]) -> Future | None:
    """Queue ``fn()`` on the long-work pool (``LONG_WORKERS`` threads for the whole lab)
    and return its Future at once; None if ``owner``'s previous job still runs (the
    caller says "busy"). ``fn`` must bound its own waits: a thread cannot be stopped."""
    with _long_lock:
        running = _long_busy.get(owner)
        if running is not None and not running.done():
            return None
        future = _long_pool.submit(_logged, fn)
        _long_busy[owner] = future
    future.add_done_callback(lambda f: _forget(owner, f))
    return future


def _logged(fn: Callable[[], Any]) -> Any:
    try:
        return fn()
    except Exception:  # nobody waits on the Future: the log is where a failure shows
        LOG.exception("a long job failed")
        return None


def _forget(owner, future: Future) -> None:
    with _long_lock:
        if _long_busy.get(owner) is future:
            del _long_busy[owner]
