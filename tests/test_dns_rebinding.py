"""DNS rebinding (issue 29, item 6) against a real ``uotcs-lab`` process, ``--workers 1`` and ``2``.

A page at ``http://evil.example:PORT`` whose name the attacker points at 127.0.0.1 sends
Origin *and* Host ``evil.example:PORT``: equal, so the Origin check alone let it open a
session. Here raw sockets to 127.0.0.1 send exactly what that browser would (the
websocket through ``websockets``' client on a socket of our own, so the Host is the
foreign name): the page (every path) and the websocket must be refused (403, one log line,
no traceback), while the lab's own names, loopback with any port (an SSH tunnel), the
host of ``--allow-origin`` and an ``--allow-host`` are still served.
"""

from __future__ import annotations

import importlib.util
import socket
import time
from pathlib import Path

import msgspec
import pytest
import zstandard

from uotcs_lab.server.origins import host_refusal, normal_allowed_host, served_hosts, split_host

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("soak_reliability", ROOT / "benchmarks" / "soak_reliability.py")
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

PROXY = "lab.example.org"  # given with --allow-host (a reverse proxy's public name)
EVIL = "evil.example"


@pytest.fixture(scope="module", params=[1, 2], ids=["workers1", "workers2"])
def lab(request):
    lab = R.LabProcess(
        max_sessions=4, extra=("--workers", str(request.param), "--allow-host", PROXY, "--lighting", "plain")
    )
    lab.workers = request.param
    yield lab
    lab.stop()


def _http(port: int, path: str, host: str | None) -> tuple[int, bytes]:
    """(status, body) of a GET of ``path`` sent to 127.0.0.1:port naming ``host``."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as c:
        head = (
            f"GET {path} HTTP/1.1\r\n" + (f"Host: {host}\r\n" if host is not None else "") + "Connection: close\r\n\r\n"
        )
        c.sendall(head.encode())
        data = b""
        while chunk := c.recv(65536):
            data += chunk
    status = int(data.split(b" ", 2)[1])
    return status, data.partition(b"\r\n\r\n")[2]


def _websocket(port: int, host: str, origin: str | None, seconds: float = 15.0):
    """Open viser's websocket at 127.0.0.1:port as a page at ``origin`` that believes the
    lab is ``host``: ("refused", HTTP status) or ("session", number of widgets it got)."""
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    try:
        ws = connect(
            f"ws://{host}/",
            sock=sock,
            origin=origin,
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            compression=None,
            open_timeout=10,
        )
    except InvalidStatus as exc:
        sock.close()
        return "refused", exc.response.status_code
    widgets, dctx = 0, zstandard.ZstdDecompressor()
    try:
        ws.send(msgspec.msgpack.encode(R.camera_message()))
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and widgets < 5:
            try:
                raw = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            except TimeoutError:
                break
            except Exception:  # closed by the lab: whatever arrived so far counts
                break
            n_inner, n_comp = int.from_bytes(raw[0:8], "little"), int.from_bytes(raw[8:16], "little")
            batch = msgspec.msgpack.decode(dctx.decompress(raw[16 : 16 + n_comp], max_output_size=n_inner))
            widgets += sum(1 for m in batch["messages"] if m.get("type") in R.INPUT_KINDS)
    finally:
        ws.close()
    return "session", widgets


def test_a_foreign_name_in_host_and_origin_gets_no_page_and_no_session(lab):
    port, before = lab.port, lab.tracebacks()
    evil = f"{EVIL}:{port}"
    # viser 1.1.1's page is one file (its scripts inlined), also served as /index.html; any
    # other path is a 404 -- to the lab's own names: a foreign one learns nothing of either.
    for path in ("/", "/index.html", "/assets/index.js", "/?websocket=ws://x/"):
        status, body = _http(port, path, evil)
        assert status == 403, (path, status, body[:200])
        assert b"not a name of this lab" in body and b"DNS rebinding" in body
    assert _websocket(port, evil, f"http://{evil}") == ("refused", 403)
    assert _websocket(port, evil, None) == ("refused", 403)  # no Origin changes nothing: the Host decides
    # The same page at the lab's own address is served, its assets too, and gets its session.
    assert [_http(port, path, f"127.0.0.1:{port}")[0] for path in ("/", "/index.html", "/assets/index.js")] == [
        200,
        200,
        404,
    ]
    kind, widgets = _websocket(port, f"127.0.0.1:{port}", f"http://127.0.0.1:{port}")
    assert kind == "session" and widgets >= 5
    time.sleep(0.5)
    log = lab.stderr()
    lines = [line for line in log.splitlines() if "refused" in line and EVIL in line]
    assert 1 <= len(lines) <= lab.workers, lines  # one line a minute per lab process, however many tries
    assert "allowed: localhost, 127.0.0.1, [::1]" in lines[0] and "--allow-host" in lines[0]
    assert lab.tracebacks() == before, log[-3000:]


def test_the_labs_own_names_loopback_tunnels_and_allowed_hosts_are_served(lab):
    port = lab.port
    for host in (
        f"127.0.0.1:{port}",
        f"localhost:{port}",
        f"LOCALHOST:{port}",
        f"[::1]:{port}",
        "127.0.0.1:9000",
        "localhost:9000",  # ssh -L 9000:localhost:PORT
        PROXY,
        f"{PROXY}:443",  # --allow-host, behind a reverse proxy on the default port
        "friend.example:8000",  # the host of --allow-origin
        None,
    ):  # no Host header: no browser
        assert _http(port, "/", host)[0] == 200, host
    kind, widgets = _websocket(port, PROXY, f"https://{PROXY}")
    assert (kind, widgets >= 5) == ("session", True)
    for host in (f"{EVIL}:{port}", f"127.0.0.1.{EVIL}:{port}", f"localhost.{EVIL}", f"{PROXY}.{EVIL}", ""):
        assert _http(port, "/", host)[0] == 403, host


# --------------------------------------------------------------------------- the rule alone
def test_host_names_are_parsed_and_compared_as_a_browser_sends_them():
    assert split_host("Lab.Example.org.:8080") == ("lab.example.org", 8080)
    assert split_host("[::1]:80") == ("::1", 80) and split_host("[::1]") == ("::1", None)
    for bad in ("", " ", "a b", "::1", "[::1", "[::1]x", "x:", "x:abc", "x:0", "x:70000", "u@x", "x/y"):
        assert split_host(bad) is None, bad
    served = served_hosts("127.0.0.1", ["https://friend.example"], ["nat.example:9000", "proxy.example"])
    ok = (
        "127.0.0.1:8080",
        "127.0.0.5:1",
        "localhost",
        "localhost.:8080",
        "[::1]:8080",
        "friend.example:443",
        "proxy.example:8443",
        "nat.example:9000",
        None,
    )
    for host in ok:
        assert host_refusal(host, served) is None, host
    for host in ("evil.example:8080", "nat.example:9001", "10.0.0.1:8080", "localhost.evil.example", "[::2]:8080"):
        assert "allowed: localhost, 127.0.0.1, [::1], friend.example" in host_refusal(host, served), host
    assert host_refusal("lab.local:8080", served_hosts("lab.local")) is None  # --host itself
    assert normal_allowed_host("Proxy.Example:443") == "proxy.example:443" and normal_allowed_host("a b") is None


def test_every_address_of_this_machine_is_served_when_the_lab_binds_them_all():
    served = served_hosts("0.0.0.0")
    hostname = socket.gethostname()
    assert hostname.lower() in served.names and f"{hostname.lower()}.local" in served.names
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))
            own = s.getsockname()[0]
        except OSError:
            own = None
    if own:
        assert host_refusal(f"{own}:8080", served) is None
    assert host_refusal(f"{EVIL}:8080", served) is not None
    assert host_refusal("192.168.77.77:8080", served_hosts("127.0.0.1")) is not None  # loopback only: no LAN address


def test_allow_host_is_checked_on_the_command_line(capsys):
    from uotcs_lab.main import parse_args

    assert parse_args(["--allow-host", "lab.example.org", "--allow-host", "[::1]:80"]).allow_host == [
        "lab.example.org",
        "[::1]:80",
    ]
    for bad in ("a b", "x:abc", "http://x"):
        with pytest.raises(SystemExit) as info:
            parse_args(["--allow-host", bad])
        assert info.value.code == 2
        assert "--allow-host" in capsys.readouterr().err
