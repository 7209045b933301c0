"""Which pages may open a session, and which names the lab answers to.

**Origin.** A browser sends, with every websocket it opens, the ``Origin`` of the page
that opened it. viser checks none, so any web page open in a browser on the lab's
machine (or its network) could open sessions in the lab. The lab accepts a websocket
only when its Origin names the host the request was sent to (its ``Host`` header: the
lab's own page, also behind jupyter-server-proxy, which ``app.jupyter`` has forward the
lab's own loopback address) or one of the origins given with ``uotcs-lab
--allow-origin``. A client with no Origin is no browser page (a script on the machine,
which could send any header anyway) and is let through.

**Host (DNS rebinding).** Origin against Host alone is not enough: a page at
``http://evil.example:8080`` whose name the attacker then points at 127.0.0.1 (DNS
rebinding) reaches the lab with Origin *and* Host ``evil.example:8080`` -- equal, and
both the attacker's. So every request (the page, its assets and the websocket:
``app.http_door``) must also name the lab in its Host header: :func:`host_refusal`
accepts the names and addresses in a :class:`ServedHosts` --

* loopback: ``localhost``, ``127.0.0.1`` (any 127.x), ``[::1]``;
* the ``--host`` the lab was started with; when that is ``0.0.0.0`` or ``::`` (every
  network), this machine's host name (also ``NAME.local`` and its full name) and the
  addresses of its interfaces;
* the host of every ``--allow-origin`` and every ``--allow-host`` (a reverse proxy's
  public name, an address a NAT forwards).

The port is not compared (except for an ``--allow-host NAME:PORT``): it is the port the
*browser* used, which differs from the lab's behind an SSH tunnel (``ssh -L
9000:localhost:8080``), a container's port map or jupyter-server-proxy; and a rebinding
page cannot choose a name of the lab, only its own. A request without a Host header is
no browser's (HTTP/1.1 browsers always send one) and is let through, as one without an
Origin is.
"""

from __future__ import annotations

import ipaddress
import socket
import threading
from dataclasses import dataclass
from urllib.parse import urlsplit

__all__ = [
    "origin_refusal",
    "normal_origin",
    "ServedHosts",
    "served_hosts",
    "host_refusal",
    "split_host",
    "normal_allowed_host",
]

_DEFAULT_PORTS = {"http": 80, "https": 443, "ws": 80, "wss": 443}


def _netloc(scheme: str, host: str, port: int | None) -> str:
    port = port if port is not None else _DEFAULT_PORTS.get(scheme)
    return f"{host.lower()}:{port}"


def normal_origin(origin: str) -> str | None:
    """``scheme://host:port`` in lower case with the default port spelled out, or None
    if ``origin`` is no http(s) origin (e.g. "null", a file: page)."""
    try:
        parts = urlsplit(origin.strip())
        port = parts.port
    except (ValueError, AttributeError):
        return None
    if parts.scheme not in ("http", "https") or not parts.hostname:
        return None
    return f"{parts.scheme}://{_netloc(parts.scheme, parts.hostname, port)}"


def origin_refusal(origin: str | None, host: str | None, allowed=()) -> str | None:
    """Why a websocket from ``origin`` to ``host`` (its Host header) is refused, or None.

    ``allowed``: further origins (``--allow-origin``), each as ``scheme://host[:port]``.
    """
    if origin is None:
        return None
    mine = normal_origin(origin)
    if mine is not None and mine in {normal_origin(a) for a in allowed}:
        return None
    if mine is not None and host:
        scheme = mine.split("://", 1)[0]
        try:
            target = urlsplit(f"{scheme}://{host.strip()}")
            if target.hostname and _netloc(scheme, target.hostname, target.port) == mine.split("://", 1)[1]:
                return None
        except ValueError:
            pass
    return (
        f"a page at {origin[:100]!r} may not open a session here (the lab's page is at {str(host)[:100]!r}); "
        "allowed: the lab's own page, or origins given with uotcs-lab --allow-origin"
    )


# ------------------------------------------------------------------ Host (DNS rebinding)
_WILDCARDS = ("0.0.0.0", "::", "")
RESOLVE_TIMEOUT_S = 2.0  # the machine's own names: a resolver that never answers must not hold the start


def _name(host: str) -> str:
    """A host name or address for comparison: lower case, no brackets, no final dot."""
    host = host.strip().lower()
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    return host[:-1] if host.endswith(".") and not host.endswith("..") else host


def split_host(value: str) -> tuple[str, int | None] | None:
    """``(name, port)`` of a Host header (``name``, ``name:port``, ``[v6]``, ``[v6]:port``),
    or None if it is none (spaces, an empty name, a port that is no number, a bare IPv6)."""
    value = str(value).strip()
    if not value or any(c.isspace() or not c.isprintable() for c in value) or len(value) > 300:
        return None
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        name, rest = value[1:end], value[end + 1 :]
        if rest and not rest.startswith(":"):
            return None
        port = rest[1:] if rest else None
        try:
            ipaddress.IPv6Address(name.split("%", 1)[0])
        except ValueError:
            return None
    else:
        if value.count(":") > 1:  # an IPv6 address without brackets: no Host a browser sends
            return None
        name, colon, port = value.partition(":")
        if colon and not port:
            return None
        port = port if colon else None
    if not name or "/" in name or "@" in name:
        return None
    if port is not None:
        if not port.isdigit() or not 0 < int(port) < 65536:
            return None
        port = int(port)
    return _name(name), port


def normal_allowed_host(value: str) -> str | None:
    """``--allow-host`` as the lab keeps it (``name`` or ``name:port``, lower case), or
    None if it is no host name or address (with an optional port)."""
    parts = split_host(value)
    if parts is None:
        return None
    name, port = parts
    shown = f"[{name}]" if ":" in name else name
    return shown if port is None else f"{shown}:{port}"


@dataclass(frozen=True)
class ServedHosts:
    """The names and addresses the lab answers to (see the module docstring).

    ``names``: lower-case names and addresses (no brackets), any port; ``pinned``:
    ``(name, port)`` pairs (``--allow-host NAME:PORT``); ``shown``: what a refusal lists.
    """

    names: frozenset
    pinned: frozenset = frozenset()
    shown: tuple = ()


def _is_loopback(name: str) -> bool:
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def _in_thread(fn, timeout: float):
    """``fn()`` in a daemon thread, or None if it raises or takes longer than ``timeout``."""
    out: list = []

    def run() -> None:
        try:
            out.append(fn())
        except (OSError, UnicodeError, ValueError):
            pass

    t = threading.Thread(target=run, name="uotcs-own-names", daemon=True)
    t.start()
    t.join(timeout)
    return out[0] if out else None


def _interface_addresses() -> set[str]:
    """The addresses of this machine's interfaces (Linux: IPv4 by ioctl, IPv6 from /proc);
    elsewhere what the host name resolves to and the address of the default route."""
    found: set[str] = set()
    try:
        import fcntl
        import struct

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _, iface in socket.if_nameindex():
                try:
                    packed = fcntl.ioctl(s.fileno(), 0x8915, struct.pack("256s", iface.encode()[:15]))  # SIOCGIFADDR
                    found.add(socket.inet_ntoa(packed[20:24]))
                except OSError:  # no IPv4 address on it
                    pass
    except (ImportError, OSError, AttributeError):
        pass
    try:
        with open("/proc/net/if_inet6", encoding="ascii") as f:
            for line in f:
                raw = line.split()[0]
                found.add(str(ipaddress.IPv6Address(int(raw, 16))))
    except (OSError, ValueError, IndexError):
        pass
    for family, probe in ((socket.AF_INET, "192.0.2.1"), (socket.AF_INET6, "2001:db8::1")):
        try:  # a datagram socket "connected" to a documentation address sends nothing: its own address is the route's
            with socket.socket(family, socket.SOCK_DGRAM) as s:
                s.connect((probe, 9))
                found.add(s.getsockname()[0])
        except OSError:
            pass
    return found


def _machine_names(timeout: float) -> set[str]:
    hostname = socket.gethostname()
    names = {hostname, f"{hostname}.local"} if hostname else set()
    fqdn = _in_thread(socket.getfqdn, timeout)
    if fqdn:
        names.add(fqdn)
    infos = (
        _in_thread(lambda: socket.getaddrinfo(hostname, None, type=socket.SOCK_STREAM), timeout) if hostname else None
    )
    names.update(str(info[4][0]) for info in infos or ())
    return names | _interface_addresses()


def served_hosts(host: str, allow_origins=(), allow_hosts=(), *, timeout: float = RESOLVE_TIMEOUT_S) -> ServedHosts:
    """What a lab started with ``--host host`` (and the given ``--allow-origin`` and
    ``--allow-host`` values) answers to."""
    names = {"localhost", "127.0.0.1", "::1"}
    shown = ["localhost", "127.0.0.1", "[::1]"]
    wildcard = host.strip() in _WILDCARDS
    if wildcard:
        machine = _machine_names(timeout)
        names |= {_name(n) for n in machine}
        shown.append("this machine's names and addresses")
    elif _name(host) not in names:
        names.add(_name(host))
        shown.append(host)
    for origin in allow_origins:
        normal = normal_origin(origin)
        if normal is not None:
            name = _name(urlsplit(normal).hostname or "")
            if name and name not in names:
                names.add(name)
                shown.append(name)
    pinned = set()
    for value in allow_hosts:
        parts = split_host(value)
        if parts is None:
            continue
        if parts[1] is None:
            names.add(parts[0])
        else:
            pinned.add(parts)
        shown.append(normal_allowed_host(value))
    return ServedHosts(frozenset(n for n in names if n), frozenset(pinned), tuple(shown))


def host_refusal(value: str | None, served: ServedHosts) -> str | None:
    """Why a request whose Host header is ``value`` is refused, or None.

    Accepted: no Host at all (no browser), a loopback name or address, and every name in
    ``served`` (see the module docstring)."""
    if value is None:
        return None
    parts = split_host(value)
    if parts is not None:
        name, port = parts
        if name in served.names or _is_loopback(name) or (name, port) in served.pinned:
            return None
    what = f"Host {str(value)[:100]!r}"
    return (
        f"{what} is not a name of this lab (a page of another site whose name points here, DNS rebinding, is "
        f"refused); allowed: {', '.join(served.shown)}, or a name given with uotcs-lab --allow-host NAME"
    )
