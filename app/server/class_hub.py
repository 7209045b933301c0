"""What the lab's processes share: the places, the queue, the instructor's actions and the class.

A lab is one process (``uotcs-lab --workers 1``, and every ``Lab`` made in Python) or a
parent with several worker processes behind one port (``app.workers``). Either way each
``Lab`` asks one :class:`ClassHub` for

* a place for a new tab (``claim``; at most ``max_sessions`` in all processes together,
  and at most ``per_address`` for the tabs of one address: ``--max-sessions-per-address``),
  and for a queue ticket when there is none: tickets are served first come first served
  across the processes (``admit``), a ticket whose address holds its share waiting
  without holding up the tickets of other addresses, and each queued tab is told its
  number and whether its address is what it waits for (``waiting``);
* the instructor's actions (push a lesson, lock a control, broadcast), posted by the
  process whose tab acted and read by the others (``post`` / ``actions``);
* the class overview: each process publishes its tabs' rows and count (``publish``) and
  reads the others' (``others``);
* the wrong-token record (``attempts``, ``app.attempts``): one reservation per attempt
  before the token is compared (``begin_attempt`` / ``end_attempt``), so that guesses in
  several processes at once never pass a tab's or an address's limit;
* the places kept for the instructor (``claim_instructor``): a tab that presents the
  right token while the lab is full gets one of ``INSTRUCTOR_PLACES`` places beyond
  ``max_sessions``, ahead of the queue.

In one process the hub is a plain object. With workers it lives in the parent and the
workers reach it through ``multiprocessing.managers`` proxies (:func:`serve_hub`,
:func:`connect_hub`): every method takes and returns plain picklable values, and none
blocks (a worker calls it from a tab's callback thread or its once-a-few-ticks beat).
A worker holds its proxy in a :class:`HubLink`: once the parent is gone (killed, so it
could not say goodbye), the calls still in flight and those of the worker's own stopping
go to a hub of the worker's own instead of raising in every closing tab's callback.
"""

from __future__ import annotations

import itertools
import os
import secrets
import threading
import time
from collections import Counter, deque
from multiprocessing.managers import BaseManager

from .attempts import AttemptLimiter

__all__ = ["ClassHub", "HubLink", "serve_hub", "connect_hub", "INSTRUCTOR_PLACES"]

_KEPT_ACTIONS = 256  # actions kept for processes that read late (each reads every beat)
INSTRUCTOR_PLACES = 2  # places beyond max_sessions for tabs that entered the token (an instructor, an assistant)


class ClassHub:
    """The shared state of one lab (see the module docstring); thread-safe.

    Parameters
    ----------
    max_sessions : int
        Places in all processes together.
    attempts : AttemptLimiter, optional
        The wrong-token record (default: the instructor desk's limits).
    per_address : int, optional
        Places the tabs of one address may hold together (default: all of them). The
        instructor's places (``claim_instructor``) are not held back by it.
    """

    def __init__(self, max_sessions: int, attempts: AttemptLimiter | None = None, per_address: int | None = None):
        if attempts is None:
            from ..classroom.instructor import new_attempt_limiter

            attempts = new_attempt_limiter()
        self.max_sessions = int(max_sessions)
        self.per_address = self.max_sessions if per_address is None else int(per_address)
        self._attempts = attempts
        self._lock = threading.Lock()
        self._places: dict[int, Counter] = {}  # worker -> address -> places taken
        self._by_address: Counter = Counter()  # address -> places taken, in every worker
        self._queue: deque = deque()  # (ticket, worker, address), first come first
        self._tickets = itertools.count(1)
        self._turned_away = 0
        self._actions: deque = deque(maxlen=_KEPT_ACTIONS)  # (seq, worker, action)
        self._seq = 0
        self._published: dict[int, tuple] = {}  # worker -> (rows, tabs)

    # ------------------------------------------------------------------ places (under _lock)
    def _taken(self) -> int:
        return sum(self._by_address.values())

    def _may_hold(self, address) -> bool:
        return self._by_address[address] < self.per_address

    def _take(self, worker: int, address) -> None:
        self._places.setdefault(worker, Counter())[address] += 1
        self._by_address[address] += 1

    def _first_eligible(self):
        """The first queued (ticket, worker, address) whose address may take a place."""
        return next((e for e in self._queue if self._may_hold(e[2])), None)

    # ------------------------------------------------------------------ places
    def claim(self, worker: int, address=None) -> bool:
        """Take a place for a new tab of ``worker`` (from ``address``) if one is free, its
        address holds less than its share and no tab that may take it queues."""
        with self._lock:
            if self._taken() >= self.max_sessions or not self._may_hold(address) or self._first_eligible():
                return False
            self._take(worker, address)
            return True

    def claim_instructor(self, worker: int, address=None) -> bool:
        """Take a place for a tab of ``worker`` that entered the instructor token: a free
        one, ahead of the queue, or one of the ``INSTRUCTOR_PLACES`` beyond ``max_sessions``,
        whatever its address holds."""
        with self._lock:
            if self._taken() >= self.max_sessions + INSTRUCTOR_PLACES:
                return False
            self._take(worker, address)
            return True

    def release(self, worker: int, address=None) -> None:
        """A tab of ``worker`` (from ``address``) that held a place closed."""
        with self._lock:
            held = self._places.get(worker)
            if held is None or held[address] <= 0:
                return
            held[address] -= 1
            self._by_address[address] -= 1
            if held[address] == 0:
                del held[address]
            if self._by_address[address] <= 0:
                del self._by_address[address]

    def enqueue(self, worker: int, address=None) -> int:
        """A tab of ``worker`` (from ``address``) found no place: its ticket in the queue."""
        with self._lock:
            ticket = next(self._tickets)
            self._queue.append((ticket, worker, address))
            self._turned_away += 1
            return ticket

    def leave(self, ticket: int) -> None:
        """A queued tab closed."""
        with self._lock:
            self._queue = deque(e for e in self._queue if e[0] != ticket)

    def admit(self, ticket: int) -> bool:
        """Give ``ticket`` a place if it is the first in the queue that may take one and a
        place is free."""
        return self.admit_first([ticket]) == ticket

    def admit_first(self, tickets: list[int]):
        """Give a free place to the first queued ticket that may take one, if it is one of
        ``tickets`` (a worker's, in its order); returns that ticket, or None."""
        with self._lock:
            first = self._first_eligible()
            if first is None or first[0] not in tickets or self._taken() >= self.max_sessions:
                return None
            self._queue.remove(first)
            self._take(first[1], first[2])
            return first[0]

    def positions(self, tickets: list[int]) -> list[int]:
        """Each ticket's number in the queue (1 = next), 0 for one no longer queued."""
        return [k for k, _ in self.waiting(tickets)]

    def waiting(self, tickets: list[int]) -> list[tuple[int, bool]]:
        """Each ticket's (number in the queue, 0 for one no longer queued; whether it waits
        for its address rather than for the lab: places are free, but its address holds its
        share of them)."""
        with self._lock:
            free = self._taken() < self.max_sessions
            where = {t: (k, free and not self._may_hold(a)) for k, (t, _, a) in enumerate(self._queue, start=1)}
        return [where.get(t, (0, False)) for t in tickets]

    def forget(self, worker: int) -> None:
        """A worker process stopped: its places, queued tabs and rows go."""
        with self._lock:
            self._by_address.subtract(self._places.pop(worker, Counter()))
            self._by_address = +self._by_address  # drops the addresses left with none
            self._queue = deque(e for e in self._queue if e[1] != worker)
            self._published.pop(worker, None)

    def status(self) -> dict:
        """Places taken (in all, per worker and per address), tabs queued, and tabs that
        ever found no place."""
        with self._lock:
            return {
                "sessions": self._taken(),
                "per_worker": {w: sum(c.values()) for w, c in self._places.items()},
                "per_address": dict(self._by_address),
                "queued": len(self._queue),
                "turned_away": self._turned_away,
                "max_sessions": self.max_sessions,
                "per_address_limit": self.per_address,
            }

    # ------------------------------------------------------------------ the instructor
    def post(self, worker: int, action: tuple) -> int:
        """An instructor action done in ``worker``; the others carry it out. Returns its number."""
        with self._lock:
            self._seq += 1
            self._actions.append((self._seq, worker, action))
            return self._seq

    def actions(self, worker: int, after: int) -> tuple[int, list]:
        """(the newest number, the actions of other workers numbered above ``after``)."""
        with self._lock:
            return self._seq, [a for seq, w, a in self._actions if seq > after and w != worker]

    def publish(self, worker: int, rows: list, tabs: int) -> None:
        """``worker``'s overview rows (``class_overview.Row``) and how many tabs it serves."""
        with self._lock:
            self._published[worker] = (list(rows), int(tabs))

    def others(self, worker: int) -> tuple[list, int]:
        """(the rows, the tab count) of every worker but ``worker``, in worker order."""
        with self._lock:
            rows, tabs = [], 0
            for w in sorted(self._published):
                if w != worker:
                    rows.extend(self._published[w][0])
                    tabs += self._published[w][1]
            return rows, tabs

    # The wrong-token record (``app.attempts``), one for all the processes: the reservation
    # and the count are one call under the limiter's lock, whichever process asks.
    def begin_attempt(self, address, tab, age: float = float("inf")):
        return self._attempts.begin(address, tab, age)

    def end_attempt(self, ticket, ok: bool) -> None:
        self._attempts.end(ticket, ok)

    def forget_tab(self, tab) -> None:
        self._attempts.forget_tab(tab)

    def attempts_left(self, address, tab) -> tuple[int, int]:
        return self._attempts.left(address, tab)


class HubLink:
    """A worker's way to the parent's hub (a proxy): every method of :class:`ClassHub`,
    forwarded. A call that fails because the parent is gone -- this process has another
    parent now, so nobody serves the hub again -- is made on a hub of this process's own,
    and so is every later call: the worker is stopping (``app.worker_process``), and its
    closing tabs release places, leave the queue and forget their attempts without a
    traceback each. A failure while the parent lives is raised as it was."""

    def __init__(self, proxy, max_sessions: int, parent: int | None = None, wait: float = 2.0):
        self._proxy, self._max_sessions, self._wait = proxy, int(max_sessions), float(wait)
        self._parent = os.getppid() if parent is None else int(parent)
        self._local: ClassHub | None = None
        self._lock = threading.Lock()

    @property
    def detached(self) -> bool:
        return self._local is not None

    def parent_alive(self) -> bool:
        return os.getppid() == self._parent

    def parent_gone(self) -> bool:
        """Whether the parent is gone, waiting up to ``wait`` s to be sure: a dying process
        closes its sockets (its end of every connection to the hub) before its children
        are given another parent, so a call can fail while ``getppid`` still names it."""
        deadline = time.monotonic() + self._wait
        while self.parent_alive():
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)
        return True

    def detach(self) -> ClassHub:
        """From now on the calls go to a hub of this process's own (the parent is gone)."""
        with self._lock:
            if self._local is None:
                self._local = ClassHub(self._max_sessions)
            return self._local

    def __getattr__(self, name: str):
        if name.startswith("_") or not callable(getattr(ClassHub, name, None)):
            raise AttributeError(name)

        def call(*args, **kwargs):
            if self._local is not None:
                return getattr(self._local, name)(*args, **kwargs)
            try:
                return getattr(self._proxy, name)(*args, **kwargs)
            except (EOFError, OSError):  # the proxy's connection: refused, reset, closed
                if not self.parent_gone():
                    raise
                return getattr(self.detach(), name)(*args, **kwargs)

        return call


class _HubClient(BaseManager):  # its own class: registering here must not touch the server's registry
    pass


def serve_hub(hub: ClassHub, address: str):
    """Serve ``hub`` to the workers on the Unix socket ``address``, from a thread of this
    process; returns (server, authkey, thread) (``server.listener.close()`` stops taking
    connections and removes the socket). The authkey is random: only the processes it
    is given to can connect."""
    authkey = secrets.token_bytes(32)

    class _HubServer(BaseManager):  # a class per hub: register() writes into the class's registry
        pass

    _HubServer.register("hub", callable=lambda: hub)
    manager = _HubServer(address=address, authkey=authkey)
    server = manager.get_server()
    thread = threading.Thread(target=server.serve_forever, name="uotcs-lab-hub", daemon=True)
    thread.start()
    return server, authkey, thread


def connect_hub(address: str, authkey: bytes):
    """A proxy of the parent's hub (its methods, called over the socket)."""
    _HubClient.register("hub")
    manager = _HubClient(address=address, authkey=authkey)
    manager.connect()
    return manager.hub()
