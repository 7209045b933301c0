"""What ``uotcs-lab`` checks before it starts viser, and how it knows the page is served.

viser cannot be asked these things: given a host it cannot bind it waits forever (an
address of no interface, e.g. 192.0.2.1) or gives up only after trying a thousand ports,
and it prints nothing useful about either. So the host is resolved and bound here with
plain sockets first (:func:`host_problem`), and "ready" is printed only once the page
really comes back over HTTP (:func:`page_served`).
"""

from __future__ import annotations

import errno
import socket
import threading
import time
import urllib.request

__all__ = ["host_problem", "page_url", "shown_url", "page_served", "HOSTS_ALLOWED"]

HOSTS_ALLOWED = (
    "allowed: 127.0.0.1 (the default, this machine only), localhost, 0.0.0.0 (every network "
    "of this machine) or a name or address of one of its interfaces"
)
RESOLVE_TIMEOUT_S = 3.0  # a resolver that never answers must not hold the start for long


def _resolve(host: str, timeout: float):
    """getaddrinfo in a daemon thread: it has no timeout of its own."""
    out: dict = {}

    def run() -> None:
        try:
            out["infos"] = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
        except (socket.gaierror, UnicodeError, OSError) as exc:
            out["error"] = exc

    t = threading.Thread(target=run, name="uotcs-resolve", daemon=True)
    t.start()
    t.join(timeout)
    return out.get("infos"), out.get("error"), t.is_alive()


def host_problem(host: str, timeout: float = RESOLVE_TIMEOUT_S) -> str | None:
    """Why the lab cannot listen on ``host`` (one line naming --host and what is
    allowed), or None if it can.

    Binds each address the name resolves to on a free port, as the server will: like
    asyncio, an address that does not exist here (EADDRNOTAVAIL, e.g. IPv6 turned off)
    is skipped as long as another one binds.
    """
    if not host or host != host.strip():
        return f"--host {host!r} is empty or has spaces; {HOSTS_ALLOWED}"
    infos, error, pending = _resolve(host, timeout)
    if pending:
        return f"--host {host}: the name did not resolve within {timeout:g} s; {HOSTS_ALLOWED}"
    if error is not None or not infos:
        why = getattr(error, "strerror", None) or str(error or "no address")
        return f"--host {host}: no such host or address ({why}); {HOSTS_ALLOWED}"
    bound, errors = 0, []
    for family, kind, proto, _, sockaddr in infos:
        try:
            with socket.socket(family, kind, proto) as s:
                s.bind((sockaddr[0], 0, *sockaddr[2:]))
            bound += 1
        except OSError as exc:
            errors.append((sockaddr[0], exc))
    hard = [e for e in errors if e[1].errno != errno.EADDRNOTAVAIL]
    if bound and not hard:
        return None
    address, exc = (hard or errors)[0]
    return f"--host {host}: this machine cannot listen on {address} ({exc.strerror or exc}); {HOSTS_ALLOWED}"


def _url(host: str, port: int) -> str:
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{port}/"


def shown_url(host: str, port: int) -> str:
    """The address to print: a wildcard bind is opened as loopback on this machine."""
    return _url("127.0.0.1" if host in ("0.0.0.0", "::", "") else host, port)


def page_url(host: str, port: int) -> str:
    """Where this process fetches its own page (the wildcard's loopback of its family)."""
    return _url({"0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host), port)


def page_served(url: str, timeout: float = 10.0) -> bool:
    """Whether ``url`` answers with viser's page (HTTP 200, HTML) within ``timeout`` s.

    No proxy: an ``http_proxy`` in the environment must not stand between the lab and
    its own port.
    """
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
    deadline = time.monotonic() + timeout
    while True:
        try:
            with opener.open(url, timeout=2.0) as reply:
                if reply.status == 200 and b"<html" in reply.read(4096).lower():
                    return True
        except OSError:
            pass
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.1)
