"""The lab behind a real Jupyter server and jupyter-server-proxy, in Chromium.

What a JupyterHub user gets: ``jupyter server`` on loopback with a token, the package's
``jupyter_serverproxy_servers`` entry point, and the lab opened at ``/uotcs-lab/``. The
proxy starts the lab itself and forwards the page and its websocket under the prefix;
moving a slider must change the simulated elevation (read back from the lab's own CSV)
and the picture.
"""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from lab_page import TEST_LIGHTING, close_toasts, raise_elevation_setpoint

pytestmark = pytest.mark.browser


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def jupyter(chromium_ready, tmp_path_factory):
    pytest.importorskip("jupyter_server_proxy")
    home = tmp_path_factory.mktemp("jupyter")
    port, token = _free_port(), secrets.token_hex(16)
    # The tests' lighting, set as a hub's administrator would (uotcs-lab reads it as --lighting's default)
    env = {
        **os.environ,
        "UOTCS_LAB_LIGHTING": TEST_LIGHTING,
        "JUPYTER_CONFIG_DIR": str(home / "config"),
        "JUPYTER_DATA_DIR": str(home / "data"),
        "JUPYTER_RUNTIME_DIR": str(home / "runtime"),
        "HOME": str(home),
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
            f"--ServerApp.root_dir={home}",
        ],
        cwd=home,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2):
                    break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError("jupyter server did not start: " + (proc.stderr.read() or "")[-2000:])
                time.sleep(0.3)
        yield base, token
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_the_lab_runs_behind_jupyter_server_proxy(jupyter, browser):
    base, token = jupyter
    page = browser.new_page()
    try:
        page.goto(f"{base}/uotcs-lab/?token={token}", timeout=150_000)  # the proxy starts the lab first
        page.get_by_text("elevation setpoint (deg)").first.wait_for(timeout=150_000)
        assert "/uotcs-lab/" in page.url
        close_toasts(page)
        page.wait_for_timeout(2000)
        start, climbed, changed = raise_elevation_setpoint(page, 6000)
        assert climbed > start + 8.0, f"the simulated elevation went from {start:.1f}° to {climbed:.1f}°"
        assert changed > 0.002, f"only {changed:.2%} of the view's pixels changed"
    finally:
        page.close()
