"""What one address may hold, and the descriptors every connection costs (no viser here).

A TCP connection costs the lab a file descriptor for as long as it is open, and a tab a
simulation place for as long as its websocket is. Issue 29 found both unbounded: one
client holding ~1,100 connections that never finished their request ran a lab with the
usual limit of 1,024 descriptors out of them (13,010 tracebacks, 5.3 MB of log in 40 s),
and 20 websockets that never read held 20 places for ~45 s. So:

* **per address** (an IPv6 one counted as its /64: :func:`address_key`), at most ``--max-connections-per-address`` open connections (the page,
  the websocket, a reload's overlap: :class:`AddressCounter`; a connection beyond it is
  answered ``503`` in one line and closed at once, before it costs more than its
  accept), and at most ``--max-sessions-per-address`` places (``app.class_hub``: a tab
  beyond it waits, as a tab of a full lab waits, and other addresses' tabs go ahead);
* a connection must send its request within :data:`HANDSHAKE_TIMEOUT_S`, and a websocket
  must answer a ping -- sent every :data:`PING_INTERVAL_S` -- within
  :data:`PONG_TIMEOUT_S`, the time to send what was queued before the ping included: one
  that reads nothing is closed (``app.http_door``), its place freed;
* a process keeps :data:`DESCRIPTOR_RESERVE` descriptors for its own work: a connection
  whose descriptor would eat into them is closed at once (:func:`descriptors_low`), so that
  a session's lazy import, a file or a hub connection never finds none left (a worker whose
  import of the Studio panel failed so could build no session again); running out is one
  log line a minute (:data:`DESCRIPTOR_LOG`), never a traceback per connection, and the lab
  serves again as soon as connections close; a process raises its soft descriptor limit to
  the hard one at start (:func:`raise_descriptor_limit`), as servers usually do.

The defaults never break a class behind one address: behind a NAT, a reverse proxy or
JupyterHub's (whose connections all come from 127.0.0.1) the whole class is one address,
so its defaults are the whole lab's -- every place (``--max-sessions``) and
:data:`CONNECTIONS_PER_PLACE` connections a place (at least :data:`DEFAULT_CONNECTIONS_FLOOR`). The operator of a lab whose students
each have their own address sets them lower (docs/design.md, "Connections").
"""

from __future__ import annotations

import errno
import ipaddress
import resource
import threading

from .isolation import Throttle
from ..logs import LOG

__all__ = [
    "AddressCounter",
    "address_key",
    "HANDSHAKE_TIMEOUT_S",
    "PING_INTERVAL_S",
    "PONG_TIMEOUT_S",
    "CONNECTIONS_PER_PLACE",
    "DEFAULT_CONNECTIONS_FLOOR",
    "MIN_CONNECTIONS_PER_ADDRESS",
    "MAX_CONNECTIONS_PER_ADDRESS",
    "default_connections_per_address",
    "refusal_response",
    "raise_descriptor_limit",
    "descriptor_limit",
    "descriptors_low",
    "DESCRIPTOR_RESERVE",
    "BUSY_RESPONSE",
    "out_of_descriptors",
    "log_out_of_descriptors",
    "DESCRIPTOR_LOG",
]

# A browser sends its request as soon as TCP connects; 5 s still covers two lost packets
# (Linux resends after 1 s, then 2 s). websockets' own default was 10 s.
HANDSHAKE_TIMEOUT_S = 5.0
# A tab receives 39-44 kB/s, 135-191 kB in its first 5 s (`python benchmarks/bench_connections.py
# --only bytes`, docs/measurements.md): the pong to a ping waits behind what was queued before
# it, and 10 s lets a tab's first 5 s of traffic through a link of ~20 kB/s, half what a tab
# needs to keep up.
# A websocket that reads nothing is closed within PING_INTERVAL_S + PONG_TIMEOUT_S of
# opening (was websockets' 20 + 20 s, and its ping could wait unbounded behind a full buffer).
PING_INTERVAL_S = 5.0
PONG_TIMEOUT_S = 10.0
# One place is a tab's websocket, its page's request, a reload's overlap (the old websocket
# closing while the new page loads) and one queued tab's websocket: 4 a place.
CONNECTIONS_PER_PLACE = 4
# The default's floor: a lab of a few places still takes a room's page loads and reloads at
# once (and a test's tabs, whose closes the lab counts a moment later), far below any
# descriptor limit.
DEFAULT_CONNECTIONS_FLOOR = 64
MIN_CONNECTIONS_PER_ADDRESS = 4  # a page and its websocket, with a reload's overlap
MAX_CONNECTIONS_PER_ADDRESS = 65536


def address_key(address: str | None) -> str | None:
    """What counts as one address: itself, an IPv4-mapped IPv6 address as its IPv4 one, and
    any other IPv6 address as its /64 -- the block one machine (one home, one phone) gets,
    whose 2^64 addresses would otherwise each be a new "machine" with limits of its own."""
    if not address:
        return address
    try:
        ip = ipaddress.ip_address(address.split("%", 1)[0])
    except ValueError:
        return address
    if ip.version == 6:
        if ip.ipv4_mapped is not None:
            return str(ip.ipv4_mapped)
        if not ip.is_loopback:
            return str(ipaddress.ip_network(f"{ip}/64", strict=False))
    return str(ip)


def default_connections_per_address(max_sessions: int) -> int:
    """``--max-connections-per-address``'s default: :data:`CONNECTIONS_PER_PLACE` a place,
    at least :data:`DEFAULT_CONNECTIONS_FLOOR`."""
    return max(DEFAULT_CONNECTIONS_FLOOR, CONNECTIONS_PER_PLACE * int(max_sessions))


def refusal_response(limit: int) -> bytes:
    """The whole answer to a connection beyond its address's limit (HTTP, then closed)."""
    body = (
        f"Too many connections from your address: this lab allows {limit} at once from one address "
        "(uotcs-lab --max-connections-per-address). Close some of its tabs, then reload.\n"
    ).encode()
    return (
        b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\nConnection: close\r\n"
        b"Retry-After: 10\r\nContent-Length: " + str(len(body)).encode() + b"\r\n\r\n" + body
    )


class AddressCounter:
    """Open connections per address, at most ``limit`` each; thread-safe.

    :meth:`admit` counts a new connection (False, nothing counted, beyond the limit);
    :meth:`release` once it closed. A refusal is logged at most once a minute, with the
    number held back since.
    """

    def __init__(self, limit: int, log=LOG, clock=None):
        if not MIN_CONNECTIONS_PER_ADDRESS <= int(limit) <= MAX_CONNECTIONS_PER_ADDRESS:
            raise ValueError(
                f"connections per address = {limit!r}; allowed {MIN_CONNECTIONS_PER_ADDRESS} to "
                f"{MAX_CONNECTIONS_PER_ADDRESS}"
            )
        self.limit, self.log = int(limit), log
        self._open: dict[str, int] = {}
        self._lock = threading.Lock()
        self._throttle = Throttle(60.0) if clock is None else Throttle(60.0, clock=clock)
        self.refused = 0
        self.response = refusal_response(self.limit)

    def admit(self, address: str) -> bool:
        address = address_key(address)
        with self._lock:
            n = self._open.get(address, 0)
            if n >= self.limit:
                self.refused += 1
                refused = True
            else:
                self._open[address] = n + 1
                refused = False
        if refused:
            held = self._throttle.ready()
            if held is not None:
                more = f" ({held} more refused since the last line)" if held else ""
                self.log.warning(
                    "refused a connection from %s: it has %d open, the most one address may have "
                    "(--max-connections-per-address)%s",
                    address,
                    self.limit,
                    more,
                )
        return not refused

    def release(self, address: str) -> None:
        address = address_key(address)
        with self._lock:
            n = self._open.get(address, 0)
            if n <= 1:
                self._open.pop(address, None)
            else:
                self._open[address] = n - 1

    def open(self, address: str | None = None) -> int:
        """Open connections of ``address`` (None: of every address)."""
        with self._lock:
            return sum(self._open.values()) if address is None else self._open.get(address_key(address), 0)


# ------------------------------------------------------------------ descriptors
_OUT_OF = {errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM}
DESCRIPTOR_LOG = Throttle(60.0)  # the process's one line a minute about it, wherever it is noticed
# Kept for the process's own work: asyncio accepts up to 100 connections in a row before the
# first is looked at, and a worker's own needs are a hub connection per callback thread (32)
# and a file or two.
DESCRIPTOR_RESERVE = 128
_limit: list[int] = []  # the soft limit, read once (only raise_descriptor_limit changes it)


def out_of_descriptors(exc: BaseException) -> bool:
    """Whether ``exc`` says the process (or the system) has no descriptor (or buffer) left."""
    return isinstance(exc, OSError) and exc.errno in _OUT_OF


def descriptor_limit() -> int:
    """This process's soft limit of open file descriptors."""
    if not _limit:
        _limit.append(resource.getrlimit(resource.RLIMIT_NOFILE)[0])
    return _limit[0]


def descriptors_low(fd: int) -> bool:
    """Whether a connection's descriptor ``fd`` eats into :data:`DESCRIPTOR_RESERVE`: Linux
    gives the lowest free number, so ``fd`` is at least how many are open."""
    return fd >= descriptor_limit() - DESCRIPTOR_RESERVE


_BUSY = b"The lab holds as many connections as it can just now; reload in a moment.\n"
BUSY_RESPONSE = (
    b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\n"
    b"Connection: close\r\nRetry-After: 10\r\nContent-Length: " + str(len(_BUSY)).encode() + b"\r\n\r\n" + _BUSY
)


def log_out_of_descriptors(where: str, log=LOG) -> None:
    """One line a minute at most (:data:`DESCRIPTOR_LOG`): what waits, and the limit."""
    held = DESCRIPTOR_LOG.ready()
    if held is not None:
        more = f" ({held} more times since the last line)" if held else ""
        log.warning(
            "out of file descriptors (this process may hold %d): %s; the lab serves again as soon as "
            "connections close%s",
            descriptor_limit(),
            where,
            more,
        )


def raise_descriptor_limit() -> int:
    """Raise the soft limit of open descriptors to the hard one (the usual 1,024 is a few
    hundred tabs' worth of page loads); returns the soft limit now in force."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    # No hard limit: the kernel still caps descriptors (fs.nr_open, 2^20 by default).
    target = 1 << 20 if hard == resource.RLIM_INFINITY else hard
    if target > soft:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):  # above fs.nr_open, or a sandbox forbids it: the soft limit stays
            pass
    _limit[:] = [soft]
    return soft
