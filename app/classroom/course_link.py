"""A student's lab on JupyterHub, joined to the course's class service (``app.classroom.course_service``).

On a hub every student's lab is a process of its own (jupyter-server-proxy starts it in
the student's server), so the instructor's desk cannot be a tab of it: it is the class
service, a JupyterHub-managed service. The hub gives each student's server (and so the
lab it starts) the service's address in ``UOTCS_CLASS_URL`` (``c.Spawner.environment``,
docs/jupyterhub.md), the student's own token in ``JUPYTERHUB_API_TOKEN`` and the name in
``JUPYTERHUB_USER``. :meth:`CourseLink.from_environment` reads them.

The link speaks the protocol the ``--workers`` processes speak with their parent's
``ClassHub`` -- publish this lab's overview rows, read the instructor's actions numbered
after the last one carried out -- as one HTTP exchange a second (``POST {url}api/lab``,
``Authorization: token …``), from a thread of its own: the desk's beat only leaves the
rows and picks up the actions (:meth:`publish`, :meth:`take_actions`) and never waits on
the network. The rows travel as checked JSON (``app.classroom.wire``); the service files
them under the user its hub says the token belongs to, whatever the lab claims, and
answers with actions only -- never another student's rows.

A service that does not answer (not configured on this hub, down, a token it refuses)
leaves the lab running alone: :attr:`state` says so, ``on_change`` tells the lab's tabs
once, and the link keeps trying every ``RETRY_S`` seconds, so a service that comes back
finds the lab again.
"""

from __future__ import annotations

import json
import os
import secrets
import threading
import urllib.error
import urllib.request
from collections.abc import Callable

from ..logs import LOG
from .wire import rows_to_json

__all__ = ["CourseLink", "URL_ENV", "CONNECTED", "UNREACHABLE", "CONNECTING"]

URL_ENV = "UOTCS_CLASS_URL"  # the class service's address, as the hub's spawner sets it
CONNECTING, CONNECTED, UNREACHABLE = "connecting", "connected", "unreachable"
MAX_ACTIONS = 256  # kept for the desk's next beat; a burst beyond it keeps the newest


def _tuples(v):
    """JSON's lists back as the tuples the desk's actions are (``InstructorDesk._carry_out``),
    also inside a round's fields (its size ranges: ``Assignment.checked`` takes tuples)."""
    if isinstance(v, list):
        return tuple(_tuples(x) for x in v)
    if isinstance(v, dict):
        return {k: _tuples(x) for k, x in v.items()}
    return v


class CourseLink:
    """This lab's part in a course (see the module docstring); thread-safe.

    Parameters
    ----------
    url : str
        The class service's base address, ending in ``/`` (e.g.
        ``http://127.0.0.1:10101/services/uotcs-class/``).
    token, user : str
        The student's hub token and hub user name.
    on_change : callable(state, words), optional
        Called from the link's thread when :attr:`state` changes.
    """

    PERIOD_S = 1.0  # one exchange a second: the overview refreshes at 1 Hz
    RETRY_S = 5.0  # while the service does not answer
    TIMEOUT_S = 5.0

    def __init__(self, url: str, token: str, user: str, *, on_change: Callable[[str, str], None] | None = None):
        if not url.startswith(("http://", "https://")):
            raise ValueError(f"{URL_ENV}={url!r} is not an address; allowed: http(s)://host[:port]/path/")
        self.url = url if url.endswith("/") else url + "/"
        self.token, self.user, self.on_change = token, user, on_change
        self.lab_id = secrets.token_hex(8)  # this process among the user's labs (named servers, workers)
        self._lock = threading.Lock()
        self._rows: list = []
        self._tabs = 0
        self._seq = 0  # the last action received
        self._epoch = ""  # of the service that numbered it
        self._actions: list[tuple] = []
        self.state, self.reason = CONNECTING, ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @classmethod
    def from_environment(cls, env=None, **kw) -> "CourseLink | None":
        """The link the hub's environment describes, or None when ``UOTCS_CLASS_URL`` is not
        set (a lab outside a course). A URL without the hub's token and user is a
        misconfigured hub: said in the log, and the lab runs alone."""
        env = os.environ if env is None else env
        url = env.get(URL_ENV, "").strip()
        if not url:
            return None
        token, user = env.get("JUPYTERHUB_API_TOKEN", ""), env.get("JUPYTERHUB_USER", "")
        if not token or not user:
            LOG.warning(
                "%s is set but JUPYTERHUB_API_TOKEN or JUPYTERHUB_USER is not (not started by JupyterHub?): "
                "this lab runs alone, outside the class",
                URL_ENV,
            )
            return None
        try:
            return cls(url, token, user, **kw)
        except ValueError as exc:
            LOG.warning("%s; this lab runs alone, outside the class", exc)
            return None

    # ------------------------------------------------------------------ the desk's side
    def publish(self, rows, tabs: int) -> None:
        """This lab's overview rows and tab count, sent with the next exchange."""
        encoded = rows_to_json(rows)
        with self._lock:
            self._rows, self._tabs = encoded, int(tabs)

    def take_actions(self) -> list[tuple]:
        """The instructor's actions received since the last call, oldest first."""
        with self._lock:
            actions, self._actions = self._actions, []
        return actions

    def words(self) -> str:
        """What the link is doing, for a student."""
        if self.state == CONNECTED:
            return f"Connected to your class as {self.user}."
        if self.state == UNREACHABLE:
            return (
                f"The class service does not answer ({self.reason}): this lab runs alone -- your "
                "instructor does not see it and cannot push lessons to it. It keeps trying."
            )
        return "Connecting to your class …"

    # ------------------------------------------------------------------ the link's thread
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="uotcs-lab-course", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.TIMEOUT_S + 1.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.exchange()
                self._set_state(CONNECTED, "")
                wait = self.PERIOD_S
            except Exception as exc:  # the network, the service, its answer: the lab runs on alone
                self._set_state(UNREACHABLE, _why(exc))
                wait = self.RETRY_S
            self._stop.wait(wait)

    def _set_state(self, state: str, reason: str) -> None:
        if state == self.state and reason == self.reason:
            return
        self.state, self.reason = state, reason
        (LOG.info if state == CONNECTED else LOG.warning)("class service at %s: %s", self.url, self.words())
        if self.on_change is not None:
            try:
                self.on_change(state, self.words())
            except Exception:
                LOG.exception("telling the tabs about the class service failed")

    def exchange(self) -> None:
        """One exchange: send the rows, receive the actions after the last one (raises on failure)."""
        with self._lock:
            body = {
                "lab": self.lab_id,
                "rows": self._rows,
                "tabs": self._tabs,
                "after": self._seq,
                "epoch": self._epoch,
            }
        request = urllib.request.Request(
            self.url + "api/lab",
            data=json.dumps(body).encode("utf-8"),
            headers={"Authorization": f"token {self.token}", "Content-Type": "application/json"},
            method="POST",
        )
        with urllib.request.urlopen(request, timeout=self.TIMEOUT_S) as response:
            answer = json.loads(response.read(1_000_000))
        seq, actions = int(answer["seq"]), [_tuples(a) for a in answer["actions"]]
        with self._lock:
            # The service's epoch: a service started again numbers from 1 and, seeing this
            # lab name an old epoch, answers with the class's standing state.
            self._seq, self._epoch = seq, str(answer.get("epoch", ""))
            self._actions = (self._actions + actions)[-MAX_ACTIONS:]


def _why(exc: Exception) -> str:
    if isinstance(exc, urllib.error.HTTPError):
        return {403: "it refused this lab's token", 404: "nothing at that address"}.get(exc.code, f"HTTP {exc.code}")
    if isinstance(exc, urllib.error.URLError):
        return f"cannot reach it: {exc.reason}"
    return f"{type(exc).__name__}: {exc}"[:200]
