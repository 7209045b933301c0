"""The studio's jobs: fair between tabs, within a CPU budget, computed off the lab's GIL.

Instant runs (~0.1-1.7 s of CPU each) and analyses are the lab's expensive clicks. Issue
29 found that two threads of them, a job per tab, did not bound the CPU they took from
the real-time loop: one tab pressing "simulate" without pause took another tab's scene
from 39 to 17 Hz and five tabs to 6.2 Hz, and clicks refused as "busy" still cost the
test's preparation and a notice each. Now:

* **one job per tab** (:class:`TabJob`, ``MAX_PER_TAB``): a click while the tab's job
  waits or runs is refused by :meth:`FairScheduler.admits` before any work (the panel
  asks first), and told at most once every ``BUSY_NOTICE_S`` (the status line says it
  meanwhile);
* **in turn between tabs**: :class:`FairScheduler` runs its jobs one at a time on one
  thread (``uotcs-studio``), taking the tabs round robin, not the clicks first come
  first served: five busy tabs cannot push a sixth one's run behind all of theirs;
* **a CPU budget per lab process**: the studio may spend ``CPU_BUDGET`` CPU seconds per
  wall second on average (bursts of ``CPU_BURST``): a job's cost (its CPU in the studio's
  process, and the thread time of its part here: the result into the tab's widgets) is
  paid before the next job starts;
* **off the GIL**: a job's computing goes to the studio's own process
  (``app.studio.process``) through the ``compute`` callable it is given; what stays here
  is putting results into widgets.

Waiting work -- a flight's watch, a reload of the operator's controller file -- is not
computing: it goes to a pool of its own (:func:`submit`, :class:`TabWait`), where it holds
no budget and no turn of the computing jobs.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

from ..logs import LOG
from .process import StudioProcess, StudioProcessError

__all__ = [
    "FairScheduler",
    "TabJob",
    "TabWait",
    "BusyError",
    "scheduler",
    "submit",
    "MAX_PER_TAB",
    "CPU_BUDGET",
    "CPU_BURST",
    "BUSY_NOTICE_S",
    "JOB_TIMEOUT_S",
    "StudioProcessError",
]

MAX_PER_TAB = 1  # jobs a tab may have waiting or running: a click meanwhile is refused, not queued
CPU_BUDGET = 0.5  # cores: the studio's CPU seconds per wall second, per lab process, on average
CPU_BURST = 2.0  # CPU seconds the studio may spend at once before the budget paces it (one long run)
BUSY_NOTICE_S = 3.0  # a tab is told "busy" at most this often; refused clicks in between cost nothing
# s of wall time a job may hold the studio's process: a run stops itself after 30 s of CPU, so
# beyond this the machine is far too busy, or the process is stuck (it is then replaced)
JOB_TIMEOUT_S = 180.0
WAIT_WORKERS = 32  # waiting jobs at once (a flight's watch per tab): they sleep, they do not compute


class BusyError(RuntimeError):
    """The tab's previous studio job has not finished."""


@dataclass
class _Job:
    owner: object
    what: str
    fn: Callable
    args: tuple
    charged: bool = True  # paced by the budget and paid for (all but the lab's warm-up)
    future: Future = field(default_factory=Future)


class FairScheduler:
    """Jobs of many owners (tabs), one at a time on one thread, owners in turn, within a
    CPU budget.

    Parameters
    ----------
    process : object with ``call(kind, *args, timeout) -> (value, cpu_s)``, optional
        Where jobs compute (default: a :class:`~app.studio.process.StudioProcess`).
    budget : float
        CPU seconds per wall second the jobs may spend on average [cores].
    burst : float
        CPU seconds they may spend at once before the budget paces them [s].
    per_owner : int
        Jobs an owner may have waiting or running.
    """

    def __init__(
        self,
        process=None,
        *,
        budget: float = CPU_BUDGET,
        burst: float = CPU_BURST,
        per_owner: int = MAX_PER_TAB,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not budget > 0 or not burst >= 0 or per_owner < 1:
            raise ValueError(f"budget {budget!r} (> 0 cores), burst {burst!r} (>= 0 s), per_owner {per_owner!r} (>= 1)")
        self.process = process if process is not None else StudioProcess()
        self.budget, self.burst, self.per_owner, self.clock = float(budget), float(burst), int(per_owner), clock
        self._cond = threading.Condition()
        self._waiting: dict[object, deque] = {}  # owner -> its waiting jobs, in order of coming
        self._turns: dict[object, int] = {}  # owner -> when it was last served (until it is forgotten)
        self._served = 0
        self._count: dict[object, int] = {}  # owner -> jobs waiting or running
        self._running: _Job | None = None
        self._tokens, self._t = self.burst, clock()
        self._thread: threading.Thread | None = None
        self._warm: Future | None = None
        self.stats = {"admitted": 0, "refused": 0, "started": 0, "finished": 0, "cpu_s": 0.0, "paced_s": 0.0}

    # ------------------------------------------------------------------ owners' side
    def admits(self, owner) -> bool:
        """Whether ``owner`` may submit a job now: the cheap check before any work."""
        with self._cond:
            return self._count.get(owner, 0) < self.per_owner

    def busy(self, owner) -> bool:
        with self._cond:
            return self._count.get(owner, 0) > 0

    def ahead(self, owner) -> int:
        """Jobs of other owners that run before a job ``owner`` submits now: the one running,
        and the first job of each owner waiting that was served less recently (at most one
        each: by then ``owner``'s turn has come)."""
        with self._cond:
            mine = self._turns.get(owner, -1)
            first = sum(
                1 for o, jobs in self._waiting.items() if o is not owner and jobs and self._turns.get(o, -1) <= mine
            )  # ties: those already waiting come first
            return first + (self._running is not None and self._running.owner is not owner)

    def submit(self, owner, what: str, fn: Callable, *args) -> Future:
        """Queue ``fn(compute, *args)`` for ``owner``; BusyError if it has ``per_owner`` jobs.

        ``compute(kind, *args)`` runs job ``kind`` of ``app.studio.process.JOBS`` in the
        studio's process and returns its value (its exception raised as it is). The
        Future holds what ``fn`` returns; an exception of ``fn`` is logged and kept there.
        """
        return self._queue(_Job(owner, what, fn, args))

    def _queue(self, job: _Job) -> Future:
        owner = job.owner
        with self._cond:
            if self._count.get(owner, 0) >= self.per_owner:
                self.stats["refused"] += 1
                raise BusyError(job.what)
            self._count[owner] = self._count.get(owner, 0) + 1
            self._waiting.setdefault(owner, deque()).append(job)
            self.stats["admitted"] += 1
            self._start_thread()
            self._cond.notify_all()
        return job.future

    def forget(self, owner) -> int:
        """Drop ``owner``'s waiting jobs (its tab closed); their Futures get None. Returns how many."""
        with self._cond:
            jobs = self._waiting.pop(owner, deque())
            self._turns.pop(owner, None)
            left = self._count.get(owner, 0) - len(jobs)
            if left > 0:
                self._count[owner] = left
            else:
                self._count.pop(owner, None)
        for job in jobs:
            job.future.set_result(None)
        return len(jobs)

    def warm(self) -> Future:
        """Start the studio's process and warm it (imports, kernels) on the scheduler's
        thread, ahead of any job; once per scheduler. Not charged to the budget: it is the
        lab's start, not a tab's click."""
        with self._cond:
            if self._warm is None:
                self._warm = self._queue(_Job(self, "the warm-up", self._warm_up, (), charged=False))
            return self._warm

    def _warm_up(self, _compute) -> float:
        value, _cpu = self.process.call("warm", timeout=JOB_TIMEOUT_S)
        return value

    # ------------------------------------------------------------------ the thread
    def _start_thread(self) -> None:  # caller holds the condition
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name="uotcs-studio", daemon=True)
            self._thread.start()

    def _next(self) -> _Job:
        """The first waiting job of the owner served least recently (caller holds the
        condition): round robin that holds while owners come and go -- a tab whose job just
        ran and clicks again waits for every tab that waited meanwhile."""
        while True:
            waiting = [owner for owner, jobs in self._waiting.items() if jobs]
            if waiting:
                owner = min(waiting, key=lambda o: self._turns.get(o, -1))  # ties: the first to come
                jobs = self._waiting[owner]
                job = jobs.popleft()
                if not jobs:
                    del self._waiting[owner]
                self._turns[owner] = self._served
                self._served += 1
                return job
            self._cond.wait()

    def _pace(self) -> None:
        """Wait until the budget has paid for the jobs before (caller holds the condition)."""
        while True:
            now = self.clock()
            self._tokens = min(self.burst, self._tokens + (now - self._t) * self.budget)
            self._t = now
            if self._tokens >= 0.0:
                return
            wait = -self._tokens / self.budget
            self.stats["paced_s"] += wait
            self._cond.wait(wait)

    def _serve(self) -> None:
        while True:
            with self._cond:
                job = self._next()
                if job.charged:
                    self._pace()
                self._running = job
                self.stats["started"] += 1
            spent = [0.0]

            def compute(kind: str, *args):
                value, cpu = self.process.call(kind, *args, timeout=JOB_TIMEOUT_S)
                spent[0] += cpu
                return value

            t0 = time.thread_time()
            try:
                result = job.fn(compute, *job.args)
            except Exception as exc:
                LOG.exception("a studio job (%s) failed", job.what)
                job.future.set_exception(exc)
            else:
                job.future.set_result(result)
            cost = spent[0] + time.thread_time() - t0
            with self._cond:
                if job.charged:
                    self._tokens -= cost
                    self.stats["cpu_s"] += cost
                self.stats["finished"] += 1
                self._running = None
                left = self._count.get(job.owner, 0) - 1
                if left > 0:
                    self._count[job.owner] = left
                else:
                    self._count.pop(job.owner, None)
                self._cond.notify_all()
            # Nothing of the job outlives it here: a closed tab's panel and runs must not wait
            # for the next job to let go (app.memory finds a closed tab's runs dead at once).
            job = result = compute = None


_scheduler: FairScheduler | None = None
_scheduler_lock = threading.Lock()


def scheduler() -> FairScheduler:
    """The lab process's one scheduler (and so one studio process and one budget)."""
    global _scheduler
    with _scheduler_lock:
        if _scheduler is None:
            _scheduler = FairScheduler()
        return _scheduler


class TabJob:
    """One tab's computing jobs on the scheduler: one at a time (``MAX_PER_TAB``)."""

    def __init__(self, jobs: FairScheduler | None = None):
        self._jobs = jobs
        self.what = ""

    @property
    def jobs(self) -> FairScheduler:
        return self._jobs if self._jobs is not None else scheduler()

    @property
    def busy(self) -> bool:
        return self.jobs.busy(self)

    def admits(self) -> bool:
        return self.jobs.admits(self)

    def ahead(self) -> int:
        return self.jobs.ahead(self)

    def start(self, what: str, fn: Callable, *args) -> Future:
        """Queue ``fn(compute, *args)`` (see :meth:`FairScheduler.submit`); BusyError naming
        the job still waiting or running."""
        try:
            future = self.jobs.submit(self, what, fn, *args)
        except BusyError:
            raise BusyError(
                f"the studio is still busy with {self.what} of this tab; allowed: one job per tab at "
                "a time -- wait for it to finish"
            ) from None
        self.what = what
        return future

    def cancel_waiting(self) -> None:
        """The tab closed: its job still waiting will not run."""
        self.jobs.forget(self)


# ------------------------------------------------------------------ waiting work
_waits = ThreadPoolExecutor(max_workers=WAIT_WORKERS, thread_name_prefix="uotcs-studio-wait")


def submit(fn: Callable, *args) -> Future:
    """Run ``fn(*args)`` on the pool of waiting work; an exception it raises is logged (and kept in the future)."""

    def run() -> Any:
        try:
            return fn(*args)
        except Exception:
            LOG.exception("a studio job failed")
            raise

    return _waits.submit(run)


class TabWait:
    """One waiting job at a time for one tab (a flight's watch): ``start`` refuses while
    the last one runs."""

    def __init__(self):
        self._lock = threading.Lock()
        self._future: Future | None = None
        self.what = ""

    @property
    def busy(self) -> bool:
        f = self._future
        return f is not None and not f.done()

    def start(self, what: str, fn: Callable, *args) -> Future:
        with self._lock:
            if self.busy:
                raise BusyError(f"the studio is still busy with {self.what}; wait for it to finish")
            self.what = what
            self._future = submit(fn, *args)
            return self._future
