"""The jupyter-server-proxy entry point (the browser test behind a real server is in tests/browser)."""

from __future__ import annotations

import gzip
from importlib.metadata import entry_points
from types import SimpleNamespace

import pytest

from uotcs_lab.jupyter import name_the_websocket, setup_uotcs_lab

PAGE = b"<!doctype html><html><head><meta charset='utf-8'></head><body>viser</body></html>"


def test_the_entry_point_names_the_lab_and_a_port_placeholder():
    (ep,) = [e for e in entry_points(group="jupyter_serverproxy_servers") if e.name == "uotcs-lab"]
    config = ep.load()()
    assert config == setup_uotcs_lab()
    assert "{port}" in config["command"] and "127.0.0.1" in config["command"]
    assert config["launcher_entry"]["title"] == "UOTCS Lab"
    assert config["launcher_entry"]["icon_path"].endswith("logo.svg")


def _response(body, encoding=None):
    headers = {"Content-Type": "text/html"}
    if encoding:
        headers["Content-Encoding"] = encoding
    return SimpleNamespace(headers=headers, body=body)


def test_the_page_names_its_websocket_with_the_slash_kept():
    for encoding, body in ((None, PAGE), ("gzip", gzip.compress(PAGE))):
        r = _response(body, encoding)
        name_the_websocket(r, "/")
        html = gzip.decompress(r.body) if encoding else r.body
        assert html.startswith(b"<!doctype html><html><head><script>") and b'searchParams.set("websocket"' in html
        assert r.headers["Content-Length"] == str(len(r.body))


def test_other_answers_pass_untouched():
    for path, kind in (("/assets/x.js", "text/html"), ("/", "application/json")):
        r = _response(PAGE)
        r.headers["Content-Type"] = kind
        name_the_websocket(r, path)
        assert r.body == PAGE


def test_the_proxy_sends_the_labs_own_address_as_host_and_origin():
    # The lab answers only to its own names (DNS rebinding, app.origins); the proxy forwards
    # the hub's Host and the browser's Origin unless told otherwise.
    override = setup_uotcs_lab()["request_headers_override"]
    assert override == {"Host": "127.0.0.1:{port}", "Origin": "http://127.0.0.1:{port}"}
    from uotcs_lab.server.origins import host_refusal, served_hosts

    served = served_hosts("127.0.0.1")  # the command line the proxy runs
    assert host_refusal(override["Host"].format(port=43210), served) is None
    assert host_refusal("hub.example.edu", served) is not None  # what it would forward otherwise


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_hub_with_its_own_name_reaches_the_lab_through_a_real_proxy(tmp_path):
    """A real ``jupyter server`` with jupyter-server-proxy, reached as ``hub.example`` (as a
    hub's users reach it, by its name): the lab's page and its websocket come through."""
    pytest.importorskip("jupyter_server_proxy")
    import os
    import secrets
    import socket
    import subprocess
    import sys
    import time

    import msgspec
    import viser
    import zstandard
    from websockets.sync.client import connect

    from _labtools import camera_message

    port, token = _free_port(), secrets.token_hex(16)
    env = {
        **os.environ,
        "UOTCS_LAB_LIGHTING": "plain",
        "JUPYTER_CONFIG_DIR": str(tmp_path / "config"),
        "JUPYTER_DATA_DIR": str(tmp_path / "data"),
        "JUPYTER_RUNTIME_DIR": str(tmp_path / "runtime"),
        "HOME": str(tmp_path),
    }
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "jupyter_server",
            "--no-browser",
            "--ServerApp.ip=127.0.0.1",
            f"--ServerApp.port={port}",
            f"--IdentityProvider.token={token}",
            "--allow-root",
            "--ServerApp.port_retries=0",
            f"--ServerApp.root_dir={tmp_path}",
            "--ServerApp.allow_remote_access=True",
        ],  # a hub's server answers to its name
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    hub = f"hub.example:{port}"

    def get(path: str) -> tuple[int, bytes]:
        with socket.create_connection(("127.0.0.1", port), timeout=150) as c:
            c.sendall(f"GET {path} HTTP/1.1\r\nHost: {hub}\r\nConnection: close\r\n\r\n".encode())
            data = b""
            while chunk := c.recv(65536):
                data += chunk
        return int(data.split(b" ", 2)[1]), data.partition(b"\r\n\r\n")[2]

    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if get(f"/api/status?token={token}")[0] == 200:
                    break
            except (OSError, IndexError, ValueError):
                pass
            assert proc.poll() is None and time.monotonic() < deadline, "jupyter server did not start"
            time.sleep(0.3)
        status, body = get(f"/uotcs-lab/?token={token}")  # the proxy starts the lab first
        assert status == 200 and b"<html" in body.lower(), (status, body[:300])
        sock = socket.create_connection(("127.0.0.1", port), timeout=30)
        ws = connect(
            f"ws://{hub}/uotcs-lab/?token={token}",
            sock=sock,
            origin=f"http://{hub}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            compression=None,
            open_timeout=30,
        )
        try:
            ws.send(msgspec.msgpack.encode(camera_message()))
            sliders, dctx = 0, zstandard.ZstdDecompressor()
            deadline = time.monotonic() + 30
            while sliders < 3 and time.monotonic() < deadline:
                raw = ws.recv(timeout=30)
                n_inner, n_comp = int.from_bytes(raw[0:8], "little"), int.from_bytes(raw[8:16], "little")
                batch = msgspec.msgpack.decode(dctx.decompress(raw[16 : 16 + n_comp], max_output_size=n_inner))
                sliders += sum(1 for m in batch["messages"] if m.get("type") == "GuiSliderMessage")
            assert sliders >= 3  # the lab's controls: a session, through the proxy
        finally:
            ws.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
