"""How many wrong instructor tokens the lab listens to: per tab and per address, never lab-wide.

Issue 12 keyed the record by the peer's address, so that reconnecting no longer gave a
fresh five guesses (616 a minute), and added a lab-wide limit. Issue 29 found the price:
20 wrong tokens from anywhere (or 5 from one proxy, which every tab behind it shares)
locked every address out, the instructor's too, and with worker processes the check and
the count were two calls, so two workers compared 7 or 11 guesses against a limit of 5.

The record now has two scopes, and one call reserves an attempt before the token is
compared (:meth:`AttemptLimiter.begin`; :meth:`end` says how it went), so attempts in
flight count and parallel guesses in several processes never pass a limit (with
``--workers`` the parent's hub keeps the one record):

* a **tab** (one connection) gets ``per_tab`` wrong tokens per ``window``; then it waits,
  ``window``, then twice that … up to ``max_lockout``. No other tab is affected;
* an **address** gets ``per_address`` wrong tokens per ``window`` from all its tabs
  together (a proxy carries a class: more than one tab's share); then its tabs that
  guessed wait the same doubling lockout, and reconnecting does not help: a tab opened
  while the address is locked out gets **one** try, once it has been open
  ``fresh_wait`` s. That one try is the instructor's way in that no guess of another
  tab can spend (a wrong one does not extend anybody's wait but its own tab's and the
  address's), and it keeps guessing by reconnecting to one try per new tab every
  ``fresh_wait`` s;
* nothing is lab-wide: wrong tokens from other addresses never lock an address out.

The token (at least 16 URL-safe characters, ~95 bits; the made-up ones 128) is what
keeps it secret: even ten thousand tabs held open, one try each every 10 s, need more
than 10^19 years on average. The limits keep guessing slow and the log quiet.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import deque
from dataclasses import dataclass, field

__all__ = ["AttemptLimiter", "Lockout"]

_FORGET_AFTER = 10_000  # records kept before those quiet for max_lockout are forgotten


@dataclass
class _Record:
    times: deque = field(default_factory=deque)  # wrong tokens within the window
    pending: int = 0  # attempts reserved and not yet answered
    strikes: int = 0  # lockouts so far (each doubles the next)
    since: float = -float("inf")  # the current lockout began
    until: float = -float("inf")  # locked out until
    last: float = -float("inf")  # the latest wrong token
    fresh_try: bool = False  # a tab: it used its one try during its address's lockout


@dataclass(frozen=True)
class Lockout:
    """A refusal (picklable: it crosses from the hub to the workers).

    ``who`` is "this tab" or "this address"; ``attempts`` per ``window`` s is that
    scope's limit; wait ``seconds``. ``fresh`` (address lockouts): whether a tab opened
    from now on gets its one try (``fresh_wait`` s after it opened); ``young``: this tab
    is such a tab, and may try in ``seconds``.
    """

    seconds: float
    who: str
    attempts: int
    window: float
    fresh_wait: float = 0.0
    young: bool = False
    busy: bool = False  # other attempts of the scope are being compared right now


class AttemptLimiter:
    """Wrong-token records per tab and per address (see the module docstring); thread-safe.

    Parameters
    ----------
    per_tab, per_address, window : int, int, float
        Wrong tokens allowed per ``window`` s to one tab and to one address.
    max_lockout : float
        The longest lockout, s; a record quiet that long starts afresh.
    fresh_wait : float
        How long a tab opened during its address's lockout waits before its one try, s.
    """

    def __init__(
        self,
        per_tab: int = 5,
        per_address: int = 20,
        window: float = 60.0,
        max_lockout: float = 3600.0,
        fresh_wait: float = 10.0,
        clock=time.monotonic,
    ):
        self.per_tab, self.per_address, self.window = int(per_tab), int(per_address), float(window)
        self.max_lockout, self.fresh_wait = float(max_lockout), float(fresh_wait)
        self.clock = clock
        self._lock = threading.Lock()
        self._tabs: dict[object, _Record] = {}
        self._addresses: dict[object, _Record] = {}
        self._tickets: dict[int, tuple] = {}  # ticket -> (address, tab, fresh try)
        self._next = itertools.count(1)

    # ------------------------------------------------------------------ the one door
    def begin(self, address, tab, age: float = float("inf")):
        """May ``tab`` (open for ``age`` s) at ``address`` have a token compared now?

        Returns ``(ticket, None)`` with the attempt reserved -- pass the ticket to
        :meth:`end` once compared -- or ``(None, Lockout)``, nothing reserved.
        """
        now = self.clock()
        with self._lock:
            self._forget_quiet(now)
            t = self._tabs.setdefault(tab, _Record())
            a = self._addresses.setdefault(address, _Record())
            self._expire(t, now)
            self._expire(a, now)
            if now < t.until:
                return None, Lockout(t.until - now, "this tab", self.per_tab, self.window)
            fresh = False
            if now < a.until:
                opened = now - age
                if opened < a.since or t.times or t.fresh_try:  # it guessed, or was open before
                    return None, Lockout(a.until - now, "this address", self.per_address, self.window, self.fresh_wait)
                if age < self.fresh_wait:
                    return None, Lockout(
                        self.fresh_wait - age,
                        "this address",
                        self.per_address,
                        self.window,
                        self.fresh_wait,
                        young=True,
                    )
                fresh = True  # its one try
                t.fresh_try = True
            else:
                if len(t.times) + t.pending >= self.per_tab:
                    return None, Lockout(1.0, "this tab", self.per_tab, self.window, busy=True)
                if len(a.times) + a.pending >= self.per_address:
                    return None, Lockout(1.0, "this address", self.per_address, self.window, self.fresh_wait, busy=True)
            t.pending += 1
            a.pending += 1
            ticket = next(self._next)
            self._tickets[ticket] = (address, tab, fresh)
            return ticket, None

    def end(self, ticket, ok: bool) -> None:
        """The reserved attempt ``ticket`` was compared: right (``ok``) or wrong."""
        now = self.clock()
        with self._lock:
            entry = self._tickets.pop(ticket, None)
            if entry is None:
                return
            address, tab, fresh = entry
            t, a = self._tabs.setdefault(tab, _Record()), self._addresses.setdefault(address, _Record())
            t.pending, a.pending = max(0, t.pending - 1), max(0, a.pending - 1)
            if ok:
                self._tabs.pop(tab, None)  # the instructor's tab: its record is done
                return
            self._wrong(t, self.per_tab, now, force=fresh)  # a wrong one try: that tab waits at once
            self._wrong(a, self.per_address, now, force=fresh and now < a.until)

    def forget_tab(self, tab) -> None:
        """``tab`` closed: its record goes (a new tab has one of its own; the address keeps its record)."""
        with self._lock:
            self._tabs.pop(tab, None)

    def left(self, address, tab) -> tuple[int, int]:
        """Wrong tokens (this tab, this address) have before their next lockout."""
        now = self.clock()
        with self._lock:
            out = []
            for rec, limit in ((self._tabs.get(tab), self.per_tab), (self._addresses.get(address), self.per_address)):
                if rec is None:
                    out.append(limit)
                    continue
                self._expire(rec, now)
                out.append(max(0, limit - len(rec.times) - rec.pending))
            return out[0], out[1]

    # ------------------------------------------------------------------ records
    def _expire(self, rec: _Record, now: float) -> None:
        while rec.times and now - rec.times[0] >= self.window:
            rec.times.popleft()
        if now - rec.last > self.max_lockout and now >= rec.until:
            rec.strikes = 0  # quiet long enough: the doubling starts again
        if now >= rec.until:
            rec.fresh_try = False

    def _wrong(self, rec: _Record, limit: int, now: float, force: bool = False) -> None:
        self._expire(rec, now)
        rec.last = now
        rec.times.append(now)
        if force or len(rec.times) >= limit:
            if now >= rec.until:
                rec.since = now
            rec.until = max(rec.until, now + min(self.window * 2**rec.strikes, self.max_lockout))
            rec.strikes += 1
            rec.times.clear()

    def _forget_quiet(self, now: float) -> None:
        for records in (self._tabs, self._addresses):
            if len(records) > _FORGET_AFTER:
                for k in [
                    k
                    for k, r in records.items()
                    if now - r.last > self.max_lockout and now >= r.until and not r.pending
                ]:
                    del records[k]
