"""Odd HTTP requests against a real ``uotcs-lab`` process (issue 29, item 8): long paths,
requests that are no HTTP, connections that send nothing.

viser looks every path up as a file: a segment longer than a file name may be (255 bytes)
raised ``OSError: File name too long`` inside websockets' handshake, which answered 500
and logged nothing (viser filters those records) -- every path of 257 to ~8,000
characters. Now: 414 with one log line. A request websockets cannot read (a line over
8,192 bytes, bytes that are no HTTP) or a connection that closes at once used to put
three chained tracebacks on stderr when it was a worker's first connection; now one line,
or none for a port probe.
"""

from __future__ import annotations

import importlib.util
import socket
import time
from pathlib import Path

import pytest

from uotcs_lab.server.http_door import MAX_PATH

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("soak_reliability", ROOT / "benchmarks" / "soak_reliability.py")
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)


@pytest.fixture
def lab():
    # Two workers: the parent's "is the page served" request reaches worker 0 only, so worker 1
    # sees a test's first requests as its very first ones (before viser's own log filter is in place).
    lab = R.LabProcess(max_sessions=4, extra=("--workers", "2", "--lighting", "plain"))
    yield lab
    lab.stop()


def _raw(port: int, data: bytes, timeout: float = 10.0) -> bytes:
    """What the lab answers to ``data`` (b"" if it closes without a word)."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as c:
        c.sendall(data)
        out = b""
        try:
            while chunk := c.recv(65536):
                out += chunk
        except (socket.timeout, ConnectionResetError):
            pass
    return out


def _get(port: int, path: str) -> int:
    reply = _raw(port, f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n".encode())
    return int(reply.split(b" ", 2)[1])


def test_long_paths_are_414_with_one_log_line(lab):
    port, before = lab.port, lab.tracebacks()
    statuses = {n: _get(port, "/" + "a" * (n - 1)) for n in (255, 256, 257, 300, 1000, 4000, 8000)}
    statuses["segments"] = _get(port, "/" + "/".join(["b" * 200] * 20))  # 4,020 characters in short segments
    statuses["encoded"] = _get(port, "/" + "%61" * 100)  # 301 characters, a 100-byte name
    statuses["query"] = _get(port, "/?" + "q=" + "x" * 4000)  # the query is no path: the page
    assert statuses == {
        255: 404,
        256: 404,
        257: 414,
        300: 414,
        1000: 414,
        4000: 414,
        8000: 414,
        "segments": 414,
        "encoded": 414,
        "query": 200,
    }, statuses
    assert MAX_PATH == 256 and _get(port, "/" + "a" * (MAX_PATH - 1)) == 404
    reply = _raw(port, f"GET /{'a' * 3000} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
    assert b"URI Too Long: a path of 3001 characters" in reply
    assert _get(port, "/") == 200  # the lab serves on
    time.sleep(0.5)
    lines = [line for line in lab.stderr().splitlines() if "path of" in line]
    assert 1 <= len(lines) <= 2, lines  # one a minute per worker process, however many
    assert "414" in lines[0] and "at most 256" in lines[0]
    assert lab.tracebacks() == before, lab.stderr()[-3000:]


def test_requests_that_are_no_http_leave_one_line_and_no_traceback(lab):
    port, before = lab.port, lab.tracebacks()
    # Hold one connection open: the parent hands the next ones to the other worker, which has
    # served nothing yet.
    holder = socket.create_connection(("127.0.0.1", port), timeout=10)
    try:
        time.sleep(0.3)
        for _ in range(3):  # port probes: connect, close
            socket.create_connection(("127.0.0.1", port), timeout=10).close()
        assert _raw(port, b"\x16\x03\x01\x00\xa5 a TLS hello to a plain-HTTP port\r\n\r\n") == b""
        assert _raw(port, b"GET /" + b"c" * 9000 + b" HTTP/1.1\r\n\r\n") == b""  # beyond websockets' 8,192
        time.sleep(1.0)
    finally:
        holder.close()
    log = lab.stderr()
    assert lab.tracebacks() == before, log[-3000:]
    assert "opening handshake failed" not in log
    lines = [line for line in log.splitlines() if "sent no request this lab can read" in line]
    assert 1 <= len(lines) <= 2, lines  # one a minute per worker (the probes: none)
    assert _get(port, "/") == 200
