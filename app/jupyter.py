"""UOTCS Lab behind jupyter-server-proxy: every JupyterHub user gets their own lab.

The package registers this under the ``jupyter_serverproxy_servers`` entry point, so on
any Jupyter server with jupyter-server-proxy installed the launcher shows "UOTCS Lab",
and ``/user/NAME/uotcs-lab/`` (or ``/uotcs-lab/`` on a single server) starts this user's
lab on a free loopback port and proxies to it — websocket included. The proxy strips its
prefix before forwarding, and viser's page derives its websocket URL from the page's own
URL, so the lab needs no prefix option — with one catch, handled by ``name_the_websocket``:
viser drops the path's trailing slash when it builds that URL (``/uotcs-lab``), and the
proxy answers the bare path with a redirect to ``/uotcs-lab/``, which a websocket cannot
follow. Scaling to a course is then the hub's job.

The proxy forwards the browser's headers as they are, ``Host`` and ``Origin`` included:
the hub's name (``hub.example.edu``), which the lab refuses -- it answers only to its own
names (``app.origins``: a foreign name in Host is what a DNS-rebinding page sends). So the
proxy is told to send the lab's own loopback address as Host and Origin instead
(``request_headers_override``): to the lab every proxied request is then one of its own
page's. The browser's Origin has been checked by then: the Jupyter server checks it against
its own Host before it proxies a websocket, and lets only its logged-in user through.
"""

from __future__ import annotations

import gzip
import sys
from importlib.resources import files

__all__ = ["setup_uotcs_lab", "name_the_websocket"]

# Runs before viser's own (deferred, module) script: name the websocket, slash kept, in the
# ?websocket= parameter viser reads first, unless the page already names one.
_SCRIPT = (
    b'<script>(function(){var u=new URL(location.href);if(!u.searchParams.has("websocket")){'
    b'var p=u.pathname.endsWith("/")?u.pathname:u.pathname+"/";'
    b'u.searchParams.set("websocket",(u.protocol==="https:"?"wss://":"ws://")+u.host+p);'
    b'history.replaceState(null,"",u.toString());}})();</script>'
)


def name_the_websocket(response, path):
    """jupyter-server-proxy ``rewrite_response``: add ``_SCRIPT`` to the lab's page (which
    viser sends gzip-compressed)."""
    if path not in ("", "/") or "text/html" not in response.headers.get("Content-Type", ""):
        return
    gzipped = response.headers.get("Content-Encoding", "") == "gzip"
    html = gzip.decompress(response.body) if gzipped else response.body
    if b"<head>" not in html:
        return
    html = html.replace(b"<head>", b"<head>" + _SCRIPT, 1)
    response.body = gzip.compress(html, mtime=0) if gzipped else html
    response.headers["Content-Length"] = str(len(response.body))


def setup_uotcs_lab() -> dict:
    """The server process jupyter-server-proxy starts (``{port}`` is its free port)."""
    return {
        "command": [sys.executable, "-m", "uotcs_lab.main", "--host", "127.0.0.1", "--port", "{port}"],
        # the first start compiles the simulator's kernels (10-20 s on a cold cache)
        "timeout": 120,
        "new_browser_tab": True,
        "rewrite_response": name_the_websocket,
        # The lab's own address, not the hub's (see the module docstring); {port} is the lab's.
        "request_headers_override": {"Host": "127.0.0.1:{port}", "Origin": "http://127.0.0.1:{port}"},
        "launcher_entry": {"title": "UOTCS Lab", "icon_path": str(files("uotcs_lab.assets") / "logo.svg")},
    }
