"""``uotcs-lab``: serve the browser lab, one isolated simulation per tab.

    uotcs-lab [--host 127.0.0.1] [--port 8080] [--workers 1] [--max-sessions 25] [--lessons DIR]
              [--lesson NAME] [--instructor-token TOKEN] [--controller FILE.py:ClassName]
              [--allow-origin ORIGIN ...] [--allow-host NAME[:PORT] ...]
              [--max-sessions-per-address N] [--max-connections-per-address N]

The server binds loopback by default. viser has no login: binding any other address
opens every session's controls to the network, so it is done only when asked and with a
printed warning. The share button (a public tunnel through share.viser.studio) is hidden
and share requests are refused on the server, whatever a page sends.

Start-up says what it does: a line at once, "preparing the simulator" while numba
compiles its kernels (first run only, ~10-20 s), and "ready" only once the kernels are
warm, the loop runs and the page comes back over HTTP. A tab opened meanwhile shows a
notice and gets its session by itself when the lab is ready.

The instructor token (printed at start, or given with ``--instructor-token``) unlocks
the instructor tools in a tab that enters it (``uotcs_lab.classroom.instructor``).

``--workers N`` (N > 1) makes this process the parent of N lab processes behind the one
port (``uotcs_lab.server.workers``): a classroom then uses every core.
"""

from __future__ import annotations

import contextlib
import io
import ipaddress
import logging
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

from .command_line import DEFAULT_MAX_SESSIONS, LIGHTINGS, parse_args

__all__ = [
    "Lab",
    "main",
    "parse_args",
    "warm_up",
    "announce",
    "FULL_MESSAGE",
    "ADDRESS_FULL_MESSAGE",
    "PREPARING_MESSAGE",
    "DEFAULT_MAX_SESSIONS",
]

_T_START = time.perf_counter()
PREPARING_AFTER_S = 0.5  # a warm-up longer than this is announced in the terminal

FULL_MESSAGE = (
    "## The lab is full\n\nAll {n} simulation places are taken. This page is number "
    "**{k}** in the queue and starts its session by itself as soon as a place frees (a "
    "tab closes): no need to reload. Closing an unused tab of your own frees one; an "
    "instructor can start the lab with a larger `--max-sessions`, or enter the instructor token "
    "under **Instructor** below to take a place kept for the instructor."
)
# A tab whose address holds its share of the places (uotcs-lab --max-sessions-per-address).
ADDRESS_FULL_MESSAGE = (
    "## Your address holds its share of the lab\n\nTabs from this page's network address "
    "already hold **{n}** simulation places, the most one address may hold. This page starts "
    "its session by itself as soon as one of them closes (number **{k}** in the queue): no "
    "need to reload. Closing an unused tab of your own frees one. A class behind one shared "
    "address (a proxy, a NAT) needs the lab started with a larger "
    "`--max-sessions-per-address`; an instructor can enter the instructor token under "
    "**Instructor** below to take a place kept for the instructor."
)
PREPARING_MESSAGE = (
    "**Preparing the simulator, first run only — this page starts by itself in a few "
    "seconds.**\n\nIts numerical kernels are being compiled; later starts skip this."
)


def _shipped_lessons() -> Path:
    from uotcs_core.experiments.lessons import LESSON_DIR

    return Path(LESSON_DIR)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def warm_up(dt: float) -> float:
    """Run the batch kernel and the default (fuzzy) controller once, so that numba
    compiles them (or loads its cache) now rather than in the first student's first
    tick, where it would stall every tab. Returns the time it took, s."""
    import numpy as np

    from uotcs_core import Params
    from uotcs_core.simulation import step_batch

    from uotcs_core.model.limits import LAB_STOPS

    from .live.drivers import build_driver, default_config

    t0 = time.perf_counter()
    step_batch(
        Params().as_array()[None, :], np.zeros((1, 6)), np.zeros((1, 2)), dt, 1, np.zeros((1, 3)), stops=LAB_STOPS
    )
    build_driver(Params(), default_config()).update(0.0, np.zeros(6), np.zeros(3))
    return time.perf_counter() - t0


def _titlebar():
    """viser's title bar with the lab's logo (a data: URI: viser serves no files of ours);
    None (no title bar) on a viser without these public types."""
    try:
        from viser.theme import TitlebarConfig, TitlebarImage
    except ImportError:
        return None
    from .assets_files import data_uri

    return TitlebarConfig(
        buttons=None,
        image=TitlebarImage(
            image_url_light=data_uri("logo.svg"), image_url_dark=None, image_alt="UOTCS Lab", href=None
        ),
    )


class Lab:
    """The running lab: a viser server, the real-time loop and one session per tab.

    Parameters
    ----------
    host, port : str, int
        Where to listen (port 0 = any free port).
    max_sessions : int
        Tabs beyond this many wait in a queue ("lab is full", their number) and start
        when a place frees (default :data:`DEFAULT_MAX_SESSIONS`, measured).
    lesson : optional
        A loaded lesson whose settings start every session (``uotcs_core.experiments.lessons``).
    instructor_token : str, optional
        The token of the instructor tools (default: a fresh one; read it from
        ``lab.desk.token``).
    lesson_dir : path, optional
        The folder the lesson picker and the instructor's push offer (default: the
        shipped lessons).
    allow_origins : sequence of str
        Origins besides the lab's own page whose websockets are accepted (``app.origins``).
    allow_hosts : sequence of str
        Names (``NAME`` or ``NAME:PORT``) besides its own that requests may give the lab in
        their Host header (``uotcs-lab --allow-host``; ``app.origins``, ``app.http_door``).
    public_host : str, optional
        The ``--host`` the lab is reached at when that is not ``host`` (a worker process
        binds loopback; its parent, ``--host``): the names the Host check accepts follow it.
    lighting : {"full", "plain"}
        ``"plain"`` drops viser's environment map (``uotcs-lab --lighting plain``): the
        browser tests' pages, and classrooms of laptops without a graphics card.
    warm : bool
        Compile (or load) the numba kernels in a background thread before the loop runs;
        tabs that connect meanwhile see :data:`PREPARING_MESSAGE` until then.
    hub, worker : optional
        A worker process of ``uotcs-lab --workers N`` (``app.workers``): the parent's
        ``app.class_hub.ClassHub`` (a proxy) and this worker's number. The places, the
        queue and the instructor's class then span every worker. Default: this process is
        the whole lab (its own hub, ``max_sessions`` places).
    freeze : bool
        The lab owns its process (``uotcs-lab``, each worker process): once ready, what
        exists is moved out of the garbage collector's way (``app.memory.freeze_startup``),
        so that collecting closed tabs costs milliseconds. Off for a ``Lab`` made in Python.
    connections_per_address : int, optional
        Open connections one address may have (``--max-connections-per-address``; default
        ``connections.CONNECTIONS_PER_PLACE`` per place, at least 64).
    sessions_per_address : int, optional
        Places the tabs of one address may hold (``--max-sessions-per-address``; default
        all). With ``hub`` the hub's own limit holds (the parent's).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        max_sessions: int = DEFAULT_MAX_SESSIONS,
        lesson=None,
        instructor_token: str | None = None,
        lesson_dir=None,
        warm: bool = True,
        verbose: bool = False,
        controller: str | None = None,
        allow_origins=(),
        allow_hosts=(),
        public_host: str | None = None,
        lighting: str = "full",
        hub=None,
        worker: int = 0,
        freeze: bool = False,
        connections_per_address: int | None = None,
        sessions_per_address: int | None = None,
        course=None,
    ):
        if lighting not in LIGHTINGS:
            raise ValueError(f"lighting {lighting!r} is not one of {', '.join(LIGHTINGS)}")
        import viser

        from . import viser_compat
        from .classroom.instructor import InstructorDesk
        from .live.loop import LabLoop

        viser_compat.speed_up()
        # A tab that closes mid-frame gets one last pose update; viser warns, nothing is wrong.
        warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection")
        self.max_sessions = int(max_sessions)
        self.lesson = lesson
        self.lesson_dir = Path(lesson_dir) if lesson_dir is not None else _shipped_lessons()
        from .server.connections import default_connections_per_address
        from .server.http_door import HttpDoor
        from .server.origins import served_hosts

        # Before viser starts its server: the door also makes its connections (per-address
        # limit, handshake and ping timeouts: app.connections).
        self.http_door = HttpDoor(
            served_hosts(host if public_host is None else public_host, allow_origins, allow_hosts),
            connections_per_address=connections_per_address
            if connections_per_address is not None
            else default_connections_per_address(self.max_sessions),
        )
        # viser prints its own address box at once, before the lab is ready (and "localhost"
        # for 0.0.0.0); uotcs-lab prints the address when the page is served instead.
        with (
            contextlib.nullcontext() if verbose else contextlib.redirect_stdout(io.StringIO()),
            viser_compat.recording_servers(**self.http_door.serve_options()) as recorded,
        ):
            self.server = viser.ViserServer(host=host, port=port, verbose=verbose)
        installed = bool(recorded) and self.http_door.install(getattr(recorded[-1], "server", None))
        if not installed and viser_compat.internals_usable():  # (on public viser alone its fallback line says so)
            logging.getLogger("uotcs_lab").warning(
                "viser %s: no HTTP door -- requests naming another site in their Host header (DNS rebinding) "
                "are not refused, connections not limited per address, idle ones closed only after "
                "websockets' own timeouts",
                getattr(viser, "__version__", "?"),
            )
        self.server.gui.configure_theme(show_share_button=False, control_width="large", titlebar_content=_titlebar())
        viser_compat.refuse_share_requests(self.server)
        from .server.message_guard import GuardPolicy  # hardening: every frame a tab sends passes one door

        viser_compat.guard_messages(self.server, GuardPolicy(allowed_origins=tuple(allow_origins)))
        self.server.scene.set_up_direction("+z")
        if lighting == "plain":
            # Sent once to the server's scene, so every tab that opens gets it too. Software
            # WebGL filters the HDRI into its mip chain (PMREM) on every page load: ~4 of the
            # ~9 core-seconds an opening costs (benchmarks/bench_browser_cpu.py).
            self.server.scene.configure_environment_map(None)
        self.server.initial_camera.position = (0.72, -1.02, 0.36)
        self.server.initial_camera.look_at = (0.12, 0.0, -0.06)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        self.loop = LabLoop()
        from .server.memory import Reaper

        self.freeze = bool(freeze)
        self.reaper = Reaper()  # issue 29: closed tabs' sessions are collected soon after they close
        self.sessions: dict[int, object] = {}  # client_id -> Session (None while built): the places taken here
        self._addresses: dict[int, str | None] = {}  # client_id -> the tab's address (its place is counted there)
        from .server.class_hub import ClassHub

        self.shared = hub is not None  # one of several worker processes (app.workers)
        self.hub = hub if hub is not None else ClassHub(self.max_sessions, per_address=sessions_per_address)
        self.worker = int(worker)
        self._lock = threading.Lock()
        self._started = False  # under _lock: from here on tabs get their session at once
        self._stopped = False
        # Tabs turned away, in order of arrival: client_id -> (client, notice, ticket); the
        # hub serves the tickets first come first served (across the worker processes).
        self._queue: dict[int, tuple] = {}
        self._queue_tools: dict[int, object] = {}  # client_id -> a queued tab's instructor folder (desk)
        self._granted: set[int] = set()  # client_ids admitted by the instructor token: tools on when built
        self._waiting: dict[int, tuple] = {}  # client_id -> (client, notice) of tabs opened before
        self.ready = threading.Event()  # set once the kernels are warm and the loop runs
        self.desk = InstructorDesk(
            instructor_token,
            sessions=self.live_sessions,
            clients=self.server.get_clients,
            turned_away=lambda: self.turned_away,
            lesson_dir=self.lesson_dir,
            hub=hub,
            worker=self.worker,
            course=course,
        )
        # On JupyterHub (app.classroom.course_link): the course's class service, or alone, said so.
        self.course = course
        if course is not None:
            course.on_change = self._course_changed
        from .live.own_controller import OwnController

        # uotcs-lab --controller: the operator's class; a file that does not load is logged
        # and told to the tabs, and the lab serves on without it.
        self.own = OwnController(controller, notify=self._tell_tabs) if controller else None
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self.warm_thread = None
        self._beat_thread = None
        if self.shared or course is not None:  # the other workers' (or the class's) tabs and actions, twice a second
            if course is not None:
                course.start()
            self._beat_thread = threading.Thread(target=self._class_beat, name="uotcs-lab-class", daemon=True)
            self._beat_thread.start()
        if warm:
            self.warm_thread = threading.Thread(target=self._warm_and_start, name="uotcs-lab-warmup", daemon=True)
            self.warm_thread.start()
        else:
            self._start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def turned_away(self) -> int:
        """How many tabs found the lab full so far (in every worker process)."""
        return self.hub.status()["turned_away"]

    CLASS_BEAT_S = 0.5

    def _class_beat(self) -> None:
        while not self._stopped:
            try:
                self.desk.beat()
                if self._queue:
                    self._admit_queued()  # a place another worker freed
                    self._show_queue()
            except (EOFError, ConnectionError, BrokenPipeError):
                return  # the parent is gone: app.workers stops this process
            except Exception:
                logging.getLogger("uotcs_lab").exception("the class beat of worker %d failed", self.worker)
            time.sleep(self.CLASS_BEAT_S)

    def _course_changed(self, state: str, words: str) -> None:
        from .classroom.course_link import CONNECTING

        if state != CONNECTING:
            self._tell_tabs("Your class", words)

    def _tell_tabs(self, title: str, body: str) -> None:
        from .notify import notify

        for client in list(self.server.get_clients().values()):
            notify(client, title, body, color="yellow", seconds=12.0)

    def live_sessions(self) -> list:
        """The sessions of the connected tabs that are fully built."""
        with self._lock:
            return [s for s in self.sessions.values() if s is not None]

    def _warm_and_start(self) -> None:
        try:
            warm_up(self.loop.dt)
        except Exception:  # the first tick compiles instead: slower, not broken
            logging.getLogger("uotcs_lab").exception("warming up the kernels failed")
        self._start()

    def _start(self) -> None:
        """Run the loop, then build the sessions of the tabs that waited for it."""
        if self.freeze:  # before the loop and the tabs' sessions: only what the lab made so far
            from .server.memory import freeze_startup

            freeze_startup()
        with self._lock:
            if self._stopped:  # stopped while warming up: nothing to start
                return
            self.loop.start()
            self._started = True
            waiting, self._waiting = list(self._waiting.values()), {}
        self.ready.set()
        for client, notice in waiting:
            try:
                notice.remove()
            except Exception:  # the tab closed meanwhile: its notice went with it
                pass
            self._build(client)

    def _connect(self, client) -> None:
        from . import viser_compat
        from .server.connections import address_key
        from .logs import session_log

        viser_compat.isolate_callbacks(client, session_log(client))  # hardening: one tab, one pool thread
        viser_compat.keep_widget_keys_from_the_camera(client)  # issue 24: a slider's arrow keys orbited the view
        viser_compat.quiet_software_webgl_notice(client)  # issue 24: a permanent toast over every GPU-less view
        self.desk.tab_opened(client)
        # A proxy's or a NAT's address carries many tabs; an IPv6 one counts as its /64.
        address = address_key(viser_compat.client_address(client))
        with self._lock:
            self._addresses[client.client_id] = address
            full = not self.hub.claim(self.worker, address)
            if not full:
                self.sessions[client.client_id] = None  # claim the place before building
        if full:
            notice = client.gui.add_markdown(FULL_MESSAGE.format(n=self.max_sessions, k="…"))
            with self._lock:
                self._queue[client.client_id] = (client, notice, self.hub.enqueue(self.worker, address))
            if viser_compat.client_is_connected(client) is False and self._drop_queued(client.client_id):
                # It closed before it was queued (its disconnect found nothing to take back): a
                # ticket nobody holds would stand first in the queue for ever.
                with self._lock:
                    self._addresses.pop(client.client_id, None)
                self._admit_queued()
                return
            self._add_queue_tools(client)
            self._show_queue()
            self._admit_queued()  # a place may have freed while the notice was being added
            self.desk.sessions_changed()
            return
        if viser_compat.client_is_connected(client) is False:  # closed before its place was taken
            self._disconnect(client)
            return
        if not self.ready.is_set():
            notice = client.gui.add_markdown(PREPARING_MESSAGE)
            with self._lock:
                if not self._started:  # _start() builds this tab's session when the lab is ready
                    self._waiting[client.client_id] = (client, notice)
                    return
            notice.remove()  # ready while the notice was being added
        self._build(client)

    def _add_queue_tools(self, client) -> None:
        """The instructor's way in under a queued tab's notice (``desk.build_queue_folder``)."""
        try:
            folder = self.desk.build_queue_folder(client, lambda: self._admit_instructor(client))
        except Exception:  # the tab closed meanwhile: its widgets went with it
            return
        with self._lock:
            queued = client.client_id in self._queue
            if queued:
                self._queue_tools[client.client_id] = folder
        if not queued:  # admitted (or closed) while it was being added
            self._remove_quietly(folder)

    @staticmethod
    def _remove_quietly(handle) -> None:
        try:
            if handle is not None:
                handle.remove()
        except Exception:  # the tab closed meanwhile: its widgets went with it
            pass

    def _admit_instructor(self, client) -> str | None:
        """A queued tab entered the right instructor token: a place now, ahead of the queue
        (beyond ``max_sessions`` if need be: ``class_hub.INSTRUCTOR_PLACES``), and its
        session starts with the tools unlocked. Returns None, or why not in words."""
        from .server.class_hub import INSTRUCTOR_PLACES

        cid = client.client_id
        with self._lock:
            if self._stopped:
                return "the lab is stopping"
            if cid in self.sessions:  # a place freed for it meanwhile: its session gets the tools
                session = self.sessions[cid]
                if session is None:
                    self._granted.add(cid)
                    return None
            else:
                session = None
                entry = self._queue.get(cid)
                if entry is None:
                    return "this tab is no longer waiting for a place"
                if not self.hub.claim_instructor(self.worker, self._addresses.get(cid)):
                    return (
                        f"the lab is full, and its {INSTRUCTOR_PLACES} places kept for the instructor are taken "
                        "too: close another tab that entered the token, or start the lab with a larger "
                        "--max-sessions"
                    )
                del self._queue[cid]
                self.sessions[cid] = None  # the place is claimed: build it
                self._granted.add(cid)
                folder = self._queue_tools.pop(cid, None)
        if session is not None:
            self.desk.grant(session)
            return None
        self.hub.leave(entry[2])
        self._remove_quietly(entry[1])
        self._remove_quietly(folder)
        if not self.ready.is_set():  # still preparing: as in _connect, _start() builds it
            prep = client.gui.add_markdown(PREPARING_MESSAGE)
            with self._lock:
                if not self._started:
                    self._waiting[cid] = (client, prep)
                    return None
            prep.remove()
        self._build(client)
        self._show_queue()  # the tabs behind it keep their numbers, told afresh
        return None

    def _build(self, client) -> None:
        from .live.limits import RefusedChange
        from .logs import session_log
        from .notify import notify
        from .panels import build_session_ui
        from .live.session import Session

        with self._lock:
            if client.client_id not in self.sessions:  # the tab closed while it waited
                return
        try:
            session = Session(self.loop.dt, client=client)
            refused = None
            lesson = self.desk.lesson_for_new_tab() or self.lesson
            if lesson is not None:
                try:
                    session.inputs.apply_lesson(lesson)
                except RefusedChange as exc:  # the tab starts free and shows why
                    refused = exc
            session.view = build_session_ui(client, session, desk=self.desk, lesson_dir=self.lesson_dir, own=self.own)
            if self.own is not None and self.own.error is not None:
                notify(client, f"Controller file not loaded: {self.own.name}", self.own.error, color="yellow")
            if self.course is not None:  # in a course or alone, and why: the student knows which
                from .classroom.course_link import CONNECTED

                ok = self.course.state == CONNECTED
                notify(client, "Your class", self.course.words(), color="green" if ok else "yellow", seconds=10.0)
            if refused is not None:
                session.view.lesson.show_error(lesson.name, refused)
        except Exception as exc:
            with self._lock:
                placed = client.client_id in self.sessions
                self.sessions.pop(client.client_id, None)
                address = self._addresses.get(client.client_id)
            if placed:
                self.hub.release(self.worker, address)
            from .server.connections import log_out_of_descriptors, out_of_descriptors

            if out_of_descriptors(exc):  # many connections at once: one line a minute, not a traceback a tab
                log_out_of_descriptors("a new tab's session could not be built")
                notify(
                    client,
                    "Could not start your session",
                    "The lab is busy: reload this page in a moment.",
                    seconds=None,
                )
                return
            session_log(client).exception("could not build the session of a new tab")
            notify(client, "Could not start your session", "See the server log.", seconds=None)
            return
        with self._lock:
            closed = client.client_id not in self.sessions  # the tab closed while we were building
            if not closed:
                self.sessions[client.client_id] = session
                # In the loop under the same lock: a disconnect between the two found it listed
                # but not yet in the loop, and the loop then stepped a closed tab for ever.
                self.loop.add(session)
            granted = client.client_id in self._granted
            self._granted.discard(client.client_id)
        if closed:
            session.close()  # nobody will: its Studio, its instructor tools (if unlocked meanwhile) let go
            self.reaper.closed(session)
            return
        if granted:  # it entered the token while it waited: no second asking
            self.desk.grant(session)
        self.desk.sessions_changed()

    def _disconnect(self, client) -> None:
        with self._lock:
            placed = client.client_id in self.sessions
            session = self.sessions.pop(client.client_id, None)
            self._waiting.pop(client.client_id, None)
            self._granted.discard(client.client_id)
            address = self._addresses.pop(client.client_id, None)
            # Out of the queue under the same lock: between two holds, _admit_queued (another
            # tab's close, the class beat) gave the closing tab a place, which nobody released
            # again (issue 29: places that stayed taken after a mass close).
            entry = self._queue.pop(client.client_id, None)
            self._queue_tools.pop(client.client_id, None)
        queued = entry is not None
        if queued:
            self.hub.leave(entry[2])
        self.desk.tab_closed(client)
        if placed:
            self.hub.release(self.worker, address)
        if session is not None:
            session.close()  # the loop stops drawing the closed tab at once; its Studio runs go now
            self.loop.remove(session)
        if placed or queued:
            self._admit_queued()
            self._show_queue()
        self.desk.sessions_changed()
        if session is not None:
            self.reaper.closed(session)  # the rest (widgets, callbacks: a cycle) a second from now

    def _drop_queued(self, client_id: int) -> bool:
        """Take a queued tab out of the queue (here and in the hub); False if it was not queued."""
        with self._lock:
            entry = self._queue.pop(client_id, None)
            self._queue_tools.pop(client_id, None)
        if entry is not None:
            self.hub.leave(entry[2])
        return entry is not None

    def _admit_queued(self) -> None:
        """Give free places to the queued tabs, first come first served (a tab whose
        address holds its share lets the tabs behind it go first)."""
        while True:
            with self._lock:
                if not self._queue or self._stopped:
                    return
                by_ticket = {entry[2]: cid for cid, entry in self._queue.items()}
                ticket = self.hub.admit_first(list(by_ticket))  # None: no free place, or an earlier tab first
                if ticket is None:
                    return
                client_id = by_ticket[ticket]
                client, notice, _ = self._queue.pop(client_id)
                self.sessions[client_id] = None  # claim the place before building
                folder = self._queue_tools.pop(client_id, None)
            try:
                notice.remove()
            except Exception:  # the tab closed meanwhile: _build sees it gone
                pass
            self._remove_quietly(folder)
            if not self.ready.is_set():  # still preparing: as in _connect, _start() builds it
                prep = client.gui.add_markdown(PREPARING_MESSAGE)
                with self._lock:
                    if not self._started:
                        self._waiting[client_id] = (client, prep)
                        continue
                prep.remove()
            self._build(client)

    def _show_queue(self) -> None:
        """Each queued tab's notice shows its place in the queue."""
        with self._lock:
            queued = list(self._queue.values())
        if not queued:
            return
        states = self.hub.waiting([ticket for _, _, ticket in queued])
        per_address = self.hub.status()["per_address_limit"] if any(own for _, own in states) else None
        for (k, own), (_client, notice, _ticket) in zip(states, queued):
            if k == 0:  # admitted meanwhile
                continue
            try:
                notice.content = (
                    ADDRESS_FULL_MESSAGE.format(n=per_address, k=k)
                    if own
                    else FULL_MESSAGE.format(n=self.max_sessions, k=k)
                )
            except Exception:  # closed meanwhile
                pass

    def stop(self) -> None:
        with self._lock:
            self._stopped = True
        self.loop.stop()
        self.reaper.stop()
        if self.course is not None:
            self.course.stop()
        self.server.stop()


def announce(lab: Lab, args, out=None, workers: int = 1) -> bool:
    """Print what the lab is doing until it is ready, then the address and the token.

    "Ready" needs the kernels warm, the loop running and the page served (fetched here
    over HTTP). Returns False (with a line on stderr) if the page never comes back.
    """
    from .server.startup import page_served, page_url, shown_url

    out = out or sys.stdout
    if workers > 1:  # starting Python processes takes seconds by itself: say that, not "compiling"
        print(
            f"uotcs-lab: starting {workers} worker processes (on a first run they also compile the "
            "simulator's kernels) …",
            file=out,
            flush=True,
        )
    elif not lab.ready.wait(PREPARING_AFTER_S):
        print("uotcs-lab: preparing the simulator (compiling its kernels, first run only) …", file=out, flush=True)
    while not lab.ready.wait(0.5):
        pass
    if getattr(lab, "error", None):
        print(f"uotcs-lab: error: {lab.error}; start it with --workers 1", file=sys.stderr, flush=True)
        return False
    if not page_served(page_url(args.host, lab.port)):
        print(
            f"uotcs-lab: error: the lab does not answer at {page_url(args.host, lab.port)}; see the messages above",
            file=sys.stderr,
            flush=True,
        )
        return False
    if args.port not in (0, lab.port):
        print(f"uotcs-lab: port {args.port} is taken; using {lab.port}", file=out, flush=True)
    lesson = f"lesson {_lesson_name(args.lesson)}; " if args.lesson is not None else ""
    processes = f" in {workers} worker processes" if workers > 1 else ""
    print(
        f"UOTCS Lab ready in {time.perf_counter() - _T_START:.1f} s: open {shown_url(args.host, lab.port)} "
        f"({lesson}up to {args.max_sessions} sessions{processes}; Ctrl+C stops)",
        file=out,
        flush=True,
    )
    if lab.own is not None:
        state = f"error: {lab.own.error}" if lab.own.error else f"loaded from {lab.own.path}"
        print(f"Controller kind '{lab.own.label}' ({state}; loaded again when the file changes)", file=out, flush=True)
    # The terminal is the only place the token appears: no tab is ever sent it.
    print(f"Instructor token: {lab.desk.token}  (enter it in the Instructor folder of your tab)", file=out, flush=True)
    return True


def _lesson_name(lesson) -> str:
    return f"{lesson.name} “{lesson.title}”" if getattr(lesson, "title", None) else lesson.name


def _serve_until_interrupted() -> None:
    while True:
        time.sleep(3600)


class _PoolFace:
    """What :func:`announce` reads of a lab, for the parent of worker processes."""

    def __init__(self, pool, token: str, own):
        self.port, self.own = pool.port, own
        self.desk = type("Desk", (), {"token": token})()
        self.ready = threading.Event()
        self.error: str | None = None

        def wait() -> None:
            try:
                pool.wait_ready()
            except RuntimeError as exc:
                self.error = str(exc)
            pool.start()
            self.ready.set()

        threading.Thread(target=wait, name="uotcs-lab-workers-ready", daemon=True).start()


def _main_with_workers(args, argv) -> int:
    """``uotcs-lab --workers N`` (N > 1): the parent of N lab processes (``app.workers``)."""
    from .classroom.instructor import new_token
    from .server.workers import WorkerPool

    token = args.instructor_token or new_token()
    own = None
    if args.controller:  # loaded in every worker; here only to say whether it loads
        from .live.own_controller import OwnController

        own = OwnController(args.controller)
    pool = WorkerPool(
        list(sys.argv[1:] if argv is None else argv),
        args.host,
        args.port,
        workers=args.workers,
        max_sessions=args.max_sessions,
        token=token,
        sessions_per_address=args.max_sessions_per_address,
        connections_per_address=args.max_connections_per_address,
    )
    face = _PoolFace(pool, token, own)

    def _terminate(_signum, _frame):  # `kill`, a service manager, a test's terminate(): stop as Ctrl+C does
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    try:
        if not announce(face, args, workers=args.workers):
            return 1
        _serve_until_interrupted()
    except KeyboardInterrupt:
        print("\nuotcs-lab: stopping")
    finally:
        pool.stop()
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    from .server.connections import raise_descriptor_limit

    raise_descriptor_limit()  # the usual 1,024 is a few hundred tabs' page loads (app.connections)
    if not is_loopback(args.host):
        print(
            f"WARNING: binding {args.host}: the lab has NO login. Anyone who can reach this "
            "address can open a session. Use only on a network you trust.",
            file=sys.stderr,
        )
    lesson = f" with lesson {_lesson_name(args.lesson)}" if args.lesson is not None else ""
    print(f"uotcs-lab: starting the server on {args.host}, port {args.port}{lesson} …", flush=True)
    # viser_compat's fallback notice and refused share requests go to the terminal.
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("uotcs-lab: %(message)s"))
    logger = logging.getLogger("uotcs_lab")
    logger.addHandler(handler)
    if args.workers > 1:
        try:
            return _main_with_workers(args, argv)
        finally:
            logger.removeHandler(handler)
    from .classroom.course_link import CourseLink

    lab = None
    try:
        lab = Lab(
            args.host,
            args.port,
            max_sessions=args.max_sessions,
            lesson=args.lesson,
            instructor_token=args.instructor_token,
            lesson_dir=args.lesson_dir,
            controller=args.controller,
            allow_origins=args.allow_origin,
            allow_hosts=args.allow_host,
            lighting=args.lighting,
            freeze=True,
            sessions_per_address=args.max_sessions_per_address,
            connections_per_address=args.max_connections_per_address,
            course=CourseLink.from_environment(),
        )
        if not announce(lab, args):
            return 1
        _serve_until_interrupted()
    except KeyboardInterrupt:
        print("\nuotcs-lab: stopping")
    finally:
        if lab is not None:
            lab.stop()
        logger.removeHandler(handler)
    return 0


if __name__ == "__main__":
    sys.exit(main())
