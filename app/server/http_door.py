"""The door of every HTTP request, before viser reads it: the page, its assets, the websocket.

viser 1.1.1 serves its page and assets from websockets' ``process_request`` hook and
accepts every websocket handshake that reaches it. :class:`HttpDoor` stands in front of
that hook (``install`` wraps the websockets server viser started, recorded by
``viser_compat.recording_servers``), so every request is checked before viser sees it:

* its ``Host`` header must name the lab (``origins.host_refusal``): a page of another
  site whose name was pointed at this machine (DNS rebinding) gets ``403 Forbidden`` for
  the page, each asset and the websocket, whatever its Origin says;
* its path (before ``?``) has at most :data:`MAX_PATH` characters, else ``414 URI Too
  Long``. viser looks every path up as a file, and a path segment longer than a file
  name may be (255 bytes) made ``Path.is_file`` raise ``OSError: File name too long``:
  websockets answered 500 and logged nothing (viser filters its "opening handshake
  failed" records) -- every path of 257 to ~8,000 characters. No path of the lab is longer
  than ``/index.html``;
* anything else viser's handler raises is answered 500 with one log line naming the
  error, not a traceback.

A request websockets cannot even read (a request line over its 8,192-byte limit, bytes
that are no HTTP) gets no answer from websockets, which logged it as "opening handshake
failed" with three chained tracebacks on stderr until viser's filter was in place (the
first request a lab saw). :func:`quiet_handshake_failures` replaces those records by one
line (a connection that closes before sending anything, a port probe, by none).

The door also owns each connection's life (``app.connections``), through the
``create_connection`` class websockets lets a server make its connections with
(:meth:`HttpDoor.serve_options`, given to viser's ``serve`` by
``viser_compat.recording_servers``):

* a connection beyond its address's ``--max-connections-per-address`` is answered
  ``503`` and closed as it is accepted, before websockets reads a byte of it;
* the request must arrive within ``HANDSHAKE_TIMEOUT_S`` (websockets' ``open_timeout``);
* a websocket is pinged every ``PING_INTERVAL_S`` and closed when the pong is not back
  within ``PONG_TIMEOUT_S`` *counted from the ping's queueing*: websockets' own keepalive
  started its timeout only once the ping was written, which never happens while the
  write buffer of a socket that reads nothing stays full;
* a connection whose descriptor eats into the process's reserve
  (``connections.DESCRIPTOR_RESERVE``) is answered 503 and closed likewise; running out
  anyway, which asyncio's accept loop logged with a traceback for each connection it could
  not accept (up to 100 a round, a round a second), is one line a minute
  (:func:`quiet_accept_errors`).

A refusal is one short log line (lab-wide at most one a minute per kind, with the number
held back since), never a traceback; the client gets the status and one line of text.
Connections handed over by ``app.workers`` are served by the same websockets server,
so the door covers ``--workers N`` too.
"""

from __future__ import annotations

import asyncio
import http
import logging

from .connections import (
    BUSY_RESPONSE,
    HANDSHAKE_TIMEOUT_S,
    PING_INTERVAL_S,
    PONG_TIMEOUT_S,
    AddressCounter,
    descriptors_low,
    log_out_of_descriptors,
    out_of_descriptors,
)
from .isolation import Throttle, short
from ..logs import LOG
from .origins import ServedHosts, host_refusal

__all__ = ["HttpDoor", "MAX_PATH", "quiet_handshake_failures", "quiet_accept_errors"]

MAX_PATH = 256  # characters of a path before "?": "/" and a file name of 255 bytes; longer names no file of viser's


class HttpDoor:
    """``process_request`` for viser's websockets server (see the module docstring)."""

    def __init__(self, served: ServedHosts, log=LOG, clock=None, connections_per_address: int | None = None):
        kw = {} if clock is None else {"clock": clock}
        self.served, self.log = served, log
        self._host_log = Throttle(60.0, **kw)
        self._path_log = Throttle(60.0, **kw)
        self._error_log = Throttle(60.0, **kw)
        self._deaf_log = Throttle(60.0, **kw)
        self.refused = 0
        self.deaf = 0  # websockets closed for reading nothing
        self.connections = (
            None if connections_per_address is None else AddressCounter(connections_per_address, log=log, clock=clock)
        )

    def serve_options(self) -> dict:
        """Keyword arguments for websockets' ``serve`` (``viser_compat.recording_servers``):
        the connection class that counts, refuses and pings (see the module docstring)."""
        return {
            "create_connection": _connection_class(self),
            "open_timeout": HANDSHAKE_TIMEOUT_S,
            "ping_interval": PING_INTERVAL_S,
            "ping_timeout": PONG_TIMEOUT_S,
        }

    def _closed_deaf(self, address: str) -> None:
        self.deaf += 1
        held = self._deaf_log.ready()
        if held is not None:
            more = f" ({held} more since the last line)" if held else ""
            self.log.warning(
                "closed a websocket from %s that read nothing: no answer to a ping within %g s%s",
                address,
                PONG_TIMEOUT_S,
                more,
            )

    def install(self, ws_server) -> bool:
        """Put the door in front of ``ws_server``'s (a websockets ``Server``) hook.
        False, and nothing changed, for an object without one."""
        if ws_server is None or not hasattr(ws_server, "process_request"):
            return False
        inner = ws_server.process_request

        def process_request(connection, request):
            refused = self.check(connection, request)
            if refused is not None:
                return refused
            if inner is None:
                return None
            try:
                return inner(connection, request)
            except Exception as exc:  # viser could not serve it: one line, not websockets' silent 500
                if out_of_descriptors(exc):
                    log_out_of_descriptors(f"{short(request.path, 40)} answered 500")
                    return connection.respond(
                        http.HTTPStatus.SERVICE_UNAVAILABLE,
                        "Service Unavailable: the lab is busy; reload in a moment.\n",
                    )
                held = self._error_log.ready()
                if held is not None:
                    more = f" ({held} more since the last line)" if held else ""
                    self.log.warning(
                        "could not serve %s to %s (%s: %s); answered 500%s",
                        short(request.path, 80),
                        _peer(connection),
                        type(exc).__name__,
                        short(str(exc), 120),
                        more,
                    )
                return connection.respond(
                    http.HTTPStatus.INTERNAL_SERVER_ERROR, "Internal Server Error: the lab could not serve this path.\n"
                )

        ws_server.process_request = process_request
        quiet_handshake_failures(getattr(ws_server, "logger", None))
        quiet_accept_errors(getattr(ws_server, "loop", None))
        return True

    def check(self, connection, request):
        """The response refusing ``request``, or None to hand it on to viser."""
        path = request.path.partition("?")[0]
        if len(path) > MAX_PATH:
            self.refused += 1
            held = self._path_log.ready()
            if held is not None:
                more = f" ({held} more refused since the last line)" if held else ""
                self.log.warning(
                    "refused a request for a path of %d characters from %s (414: this lab's paths have at most %d)%s",
                    len(path),
                    _peer(connection),
                    MAX_PATH,
                    more,
                )
            return connection.respond(
                http.HTTPStatus.REQUEST_URI_TOO_LONG,
                f"URI Too Long: a path of {len(path)} characters; this lab has no page at a "
                f"path longer than {MAX_PATH} characters.\n",
            )
        hosts = request.headers.get_all("Host")
        host = hosts[0] if len(hosts) == 1 else (None if not hosts else " ".join(hosts))
        why = host_refusal(host, self.served)
        if why is None:
            return None
        self.refused += 1
        held = self._host_log.ready()
        if held is not None:
            more = f" ({held} more refused since the last line)" if held else ""
            self.log.warning(
                "refused %s %s from %s: %s%s",
                "a websocket at" if _upgrade(request) else "a request for",
                short(request.path, 80),
                _peer(connection),
                why,
                more,
            )
        return connection.respond(
            http.HTTPStatus.FORBIDDEN, f"Forbidden: {why}. Open the lab at the address uotcs-lab printed.\n"
        )


def _upgrade(request) -> bool:
    return request.headers.get("Upgrade", "").lower() == "websocket"


def _peer(connection) -> str:
    try:
        address = connection.remote_address
        return str(address[0]) if address else "?"
    except Exception:  # a connection that closed meanwhile
        return "?"


def _connection_class(door: HttpDoor):
    """websockets' ``ServerConnection`` with the door's rules for a connection's life
    (see the module docstring); one class per door, so that it counts in its door."""
    from websockets.asyncio.server import ServerConnection
    from websockets.exceptions import ConnectionClosed

    counter = door.connections

    class LabConnection(ServerConnection):
        _refused = False
        _address = "?"

        def connection_made(self, transport) -> None:
            peer = transport.get_extra_info("peername")
            self._address = str(peer[0]) if peer else "?"
            sock = transport.get_extra_info("socket")
            if sock is not None and descriptors_low(sock.fileno()):  # the process's own reserve
                log_out_of_descriptors("new connections are answered 503 until others close")
                self._refuse(transport, BUSY_RESPONSE)
            elif counter is not None and not counter.admit(self._address):
                self._refuse(transport, counter.response)
            else:
                super().connection_made(transport)

        def _refuse(self, transport, response: bytes) -> None:
            # Answered and closed here: websockets never sees it (no handler, no timeout
            # task), and the descriptor goes as soon as the answer is out.
            self._refused = True
            transport.write(response)
            transport.close()

        def data_received(self, data) -> None:
            if not self._refused:
                super().data_received(data)

        def eof_received(self):
            return None if self._refused else super().eof_received()

        def connection_lost(self, exc) -> None:
            if self._refused:
                return
            try:
                super().connection_lost(exc)
            finally:
                if counter is not None:
                    counter.release(self._address)

        async def keepalive(self) -> None:
            # The timeout covers the ping's wait to be written too (see the module docstring).
            try:
                while True:
                    await asyncio.sleep(self.ping_interval)
                    try:
                        async with asyncio.timeout(self.ping_timeout):
                            pong = await self.ping()
                            await pong
                    except TimeoutError:
                        door._closed_deaf(self._address)
                        self.transport.abort()  # no close frame: it would wait behind the full buffer too
                        return
            except ConnectionClosed:
                return

    return LabConnection


def quiet_accept_errors(loop) -> bool:
    """On ``loop`` (asyncio), "out of file descriptors" becomes one line a minute
    (``connections.log_out_of_descriptors``): asyncio's accept loop logged a traceback for
    each connection it could not accept, then tries again a second later by itself.
    Everything else goes to the handler that was there. False for no loop."""
    if not isinstance(loop, asyncio.AbstractEventLoop):
        return False
    previous = loop.get_exception_handler()

    def handler(loop_, context) -> None:
        exc = context.get("exception")
        if exc is not None and out_of_descriptors(exc):
            log_out_of_descriptors("new connections wait in the kernel's queue")
            return
        if previous is not None:
            previous(loop_, context)
        else:
            loop_.default_exception_handler(context)

    loop.set_exception_handler(handler)
    return True


# ------------------------------------------------------------------ requests websockets cannot read
class _QuietHandshakes(logging.Filter):
    """On websockets' server logger: an "opening handshake failed" record (a request that
    is no HTTP, or too long to read) becomes one line on the lab's log, at most one a
    minute; a connection closed before it sent a byte (a port probe) none."""

    def __init__(self, log=LOG):
        super().__init__()
        self.log = log
        self.throttle = Throttle(60.0)

    def filter(self, record) -> bool:
        if record.getMessage() != "opening handshake failed" or not record.exc_info:
            return True
        exc = record.exc_info[1]
        causes = []
        while exc is not None and len(causes) < 5:
            causes.append(exc)
            exc = exc.__cause__ or exc.__context__
        if any(isinstance(c, EOFError) and "after 0 bytes" in str(c) for c in causes):
            return False  # nothing was sent: a probe, or a tab that went away at once
        if any(isinstance(c, (TimeoutError, ConnectionError, _ConnectionClosed)) for c in causes):
            return False  # the network, not the request (or a client that gave up waiting)
        if any(out_of_descriptors(c) for c in causes):
            log_out_of_descriptors("a request could not be answered")
            return False
        why = str(causes[1] if len(causes) > 1 else causes[0]) if causes else "?"
        if why == "line too long":
            why = "a line of more than 8192 bytes, the most a request line or header may have"
        held = self.throttle.ready()
        if held is not None:
            more = f" ({held} more since the last line)" if held else ""
            self.log.warning(
                "refused a connection from %s that sent no request this lab can read: %s%s",
                _peer(getattr(record, "websocket", None)),
                short(why, 100),
                more,
            )
        return False


try:
    from websockets.exceptions import ConnectionClosed as _ConnectionClosed
except ImportError:  # websockets is viser's dependency; without it nothing here runs
    _ConnectionClosed = ConnectionError

_QUIET = _QuietHandshakes()


def quiet_handshake_failures(logger=None) -> None:
    """Put the filter on websockets' server logger (``logger``, or "websockets.server"),
    once per process."""
    logger = getattr(logger, "logger", logger)  # a LoggerAdapter's logger
    if not isinstance(logger, logging.Logger):
        logger = logging.getLogger("websockets.server")
    if _QUIET not in logger.filters:
        logger.addFilter(_QUIET)
