"""A real JupyterHub course on loopback, for the hub test and the capacity measurement.

``HubCourse`` starts JupyterHub (from PyPI) with configurable-http-proxy (npm's
``configurable-http-proxy``, the hub's default proxy), the dummy authenticator (one shared
password) and the simple local process spawner (every user's server a process of this
user, in a home folder of its own under the course's folder), and adds the class service
exactly as docs/jupyterhub/uotcs_class.py configures it -- that file is exec'ed into the
generated config, so the test runs what the docs show. Users: ``STUDENTS`` and
``INSTRUCTOR`` (in the ``instructors`` group). A ``test-admin`` service token lets the test
make tokens and read servers through the hub's REST API.

Used by tests/browser/test_jupyterhub_browser.py and benchmarks/bench_jupyterhub.py.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SNIPPET = ROOT / "docs" / "jupyterhub" / "uotcs_class.py"
STUDENTS = ("alice", "bob")
INSTRUCTOR = "teacher"
PASSWORD = "uotcs-course-test"
SERVICE = "uotcs-class"


def missing() -> str | None:
    """Why a hub cannot run here (None: it can)."""
    try:
        import jupyterhub  # noqa: F401
    except ImportError:
        return "jupyterhub is not installed (pip install -e '.[jupyterhub]')"
    if shutil.which("configurable-http-proxy") is None:
        return "configurable-http-proxy is not on PATH (npm install -g configurable-http-proxy)"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_CONFIG = """\
import sys
c = get_config()  # noqa: F821
c.JupyterHub.ip = "127.0.0.1"
c.JupyterHub.port = {port}
c.JupyterHub.hub_ip = "127.0.0.1"
c.JupyterHub.hub_port = {hub_port}
c.ConfigurableHTTPProxy.api_url = "http://127.0.0.1:{proxy_api}"
c.JupyterHub.db_url = "sqlite:///{root}/jupyterhub.sqlite"
c.JupyterHub.cookie_secret_file = "{root}/jupyterhub_cookie_secret"
c.JupyterHub.pid_file = "{root}/jupyterhub.pid"
c.JupyterHub.cleanup_servers = True
c.JupyterHub.authenticator_class = "dummy"
c.DummyAuthenticator.password = "{password}"
c.Authenticator.allowed_users = {users!r}
c.JupyterHub.spawner_class = "simple"
c.SimpleLocalProcessSpawner.home_dir_template = "{root}/home/{{username}}"
c.Spawner.cmd = [sys.executable, "-m", "jupyterhub.singleuser"]
c.Spawner.args = ["--allow-root"]
c.Spawner.start_timeout = 180
c.Spawner.http_timeout = 180
c.Spawner.environment = {{"UOTCS_LAB_LIGHTING": "plain"}}
c.JupyterHub.load_groups = {{"instructors": {{"users": ["{instructor}"]}}}}
c.JupyterHub.services = [{{"name": "test-admin", "api_token": "{admin_token}"}}]
c.JupyterHub.load_roles = [
    {{"name": "test-admin", "services": ["test-admin"],
      "scopes": ["admin:users", "admin:servers", "tokens", "read:users", "read:groups"]}},
]
# ---- the class service, as docs/jupyterhub/uotcs_class.py configures it
exec(open("{snippet}").read())
"""


class HubCourse:
    """One hub and its class service (see the module docstring); ``stop()`` ends them."""

    def __init__(self, root: Path, *, lessons: Path | None = None, timeout: float = 90.0):
        self.root = Path(root)
        (self.root / "home").mkdir(parents=True, exist_ok=True)
        self.port, self.service_port = _free_port(), _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.admin_token = secrets.token_hex(16)
        config = _CONFIG.format(
            port=self.port,
            hub_port=_free_port(),
            proxy_api=_free_port(),
            root=self.root,
            password=PASSWORD,
            users={*STUDENTS, INSTRUCTOR},
            instructor=INSTRUCTOR,
            admin_token=self.admin_token,
            snippet=SNIPPET,
        )
        (self.root / "jupyterhub_config.py").write_text(config)
        env = {
            **os.environ,
            "UOTCS_PYTHON": sys.executable,
            "UOTCS_CLASS_PORT": str(self.service_port),
            "UOTCS_LESSONS": str(lessons) if lessons else "",
        }
        self.log_path = self.root / "hub.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "jupyterhub", "-f", str(self.root / "jupyterhub_config.py")],
            cwd=self.root,
            env=env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its proxy, service and users' servers: one group to end
        )
        self.t_start = time.monotonic()
        deadline = time.monotonic() + timeout
        while self.api("GET", "/hub/api/")[0] != 200 or self._service_status() != 403:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError("JupyterHub did not start:\n" + self.log()[-4000:])
            time.sleep(0.3)
        self.ready_s = time.monotonic() - self.t_start

    def _service_status(self) -> int:
        """The service behind the proxy: 403 for a request with no login (it is up)."""
        try:
            urllib.request.urlopen(f"{self.url}/services/{SERVICE}/api/lab", data=b"{}", timeout=3)
            return 200
        except urllib.error.HTTPError as e:
            return e.code
        except OSError:
            return 0

    def api(self, method: str, path: str, body=None, token: str | None = None):
        """(status, parsed JSON or text) of a request to the hub's proxy with a token (the admin's by default)."""
        request = urllib.request.Request(
            self.url + path,
            data=None if body is None else json.dumps(body).encode(),
            method=method,
            headers={"Authorization": f"token {token or self.admin_token}"},
        )
        try:
            with urllib.request.urlopen(request, timeout=10) as r:
                raw, status = r.read(), r.status
        except urllib.error.HTTPError as e:
            raw, status = e.read(), e.code
        except OSError:
            return 0, ""
        try:
            return status, json.loads(raw)
        except ValueError:
            return status, raw.decode("utf-8", "replace")

    def login(self, page, user: str, then: str = "", timeout_ms: float = 60_000) -> None:
        """``user`` logs in on the hub's own page in ``page`` (a Playwright page) and lands on
        ``then`` (the hub's ``next``) or, without it, where the hub sends them (their server,
        started)."""
        from urllib.parse import quote

        page.goto(f"{self.url}/hub/login" + (f"?next={quote(then)}" if then else ""))
        page.locator("#username_input").fill(user)
        page.locator("#password_input").fill(PASSWORD)
        page.locator("#login_submit").click()
        page.wait_for_url(lambda url: "/hub/login" not in url, timeout=timeout_ms)

    def token_for(self, user: str) -> str:
        status, body = self.api("POST", f"/hub/api/users/{user}/tokens", {"note": "the hub test"})
        assert status in (200, 201), (status, body)
        return body["token"]

    def lab_pids(self, user: str) -> list[int]:
        """The pids of ``user``'s lab processes (started by jupyter-server-proxy in their server)."""
        pids = []
        for proc in Path("/proc").iterdir():
            if not proc.name.isdigit():
                continue
            try:
                cmd = (proc / "cmdline").read_bytes().split(b"\0")
                env = (proc / "environ").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"uotcs_lab.main" in cmd and f"JUPYTERHUB_USER={user}".encode() in env:
                pids.append(int(proc.name))
        return pids

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)  # the hub stops its servers and its service
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # whatever is left of the group
        except ProcessLookupError:
            pass
        self._log.close()


def process_usage(pid: int) -> tuple[float, float]:
    """(CPU seconds so far, resident memory in MB) of process ``pid`` (its own; the CPU of
    children it waited for counts, as the kernel adds it)."""
    tick = os.sysconf("SC_CLK_TCK")
    page = os.sysconf("SC_PAGE_SIZE")
    stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    cpu = (int(stat[11]) + int(stat[12]) + int(stat[13]) + int(stat[14])) / tick
    rss = int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * page / 1e6
    return cpu, rss
