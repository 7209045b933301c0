"""``uotcs-lab --workers N``: one port, N lab processes, so that a classroom uses every core.

One lab process is bound by Python's GIL to about one core: on the 2-core development
machine it serves ~30 tabs at 30 Hz and no more. With workers the lab is

* a **parent** (this module's :class:`WorkerPool`): it binds the public port, keeps the
  :class:`app.class_hub.ClassHub` (places, queue, instructor actions, the class, the
  wrong-token record) and serves it to the workers over a Unix socket
  (``multiprocessing.managers``, random authkey), accepts every TCP connection and hands
  it, as a file descriptor over a Unix socket pair (``SCM_RIGHTS``), to the worker with
  the fewest open connections. It does no simulation and moves no bytes of a tab.
* **N workers** (``python -m uotcs_lab.server.worker_process``): each a whole ``Lab`` (viser server,
  real-time loop, sessions) whose viser serves the connections it is handed exactly as
  the ones its own listener accepts (``viser_compat.connection_adopter``). That
  listener stays open (websockets refuses handshakes once its server stops serving) on
  a loopback port nobody is told; a tab that found it anyway gets every check a tab
  gets, and a place only from the hub. A worker tells its parent "ready" once
  its kernels are warm, and "closed" for every connection that closes, so the parent
  always knows each worker's open connections (a tab is one websocket; page loads
  are short HTTP connections).

The socket pair is ``SOCK_SEQPACKET`` (each message one datagram, a descriptor with
its own): the parent sends ``C<id>`` with a connection, ``B<n>`` (a beat) and ``Q``
(stopping); a worker answers ``R`` (ready), ``c<id>`` (that connection closed),
``b<n>`` (the beat, answered from its server's event loop, the one that serves its
connections) and ``X<reason>``.

* **Health.** Every :data:`BEAT_S` the parent beats each worker; one whose oldest beat is
  unanswered after :data:`BEAT_TIMEOUT_S` (stopped, or its event loop stuck) is handed
  no new connection until it answers again (issue 29: a worker stopped for 10 s kept
  getting half of the new connections, which waited with it). A worker whose channel
  is full is passed over the same way (the send never blocks the acceptor). The
  connections it got before the timeout wait for it: they are its own by then.
* **Per address** (``app.connections``): the parent counts each address's open
  connections -- it knows which connection a worker's ``c<id>`` closes -- and answers one
  beyond ``--max-connections-per-address`` with 503 before any worker sees it.
* **Ends.** A worker that dies is reaped at once (no zombie while the lab runs), said
  with its exit code or signal, left out of the hand-out, and its places and its
  connections' counts go back. A worker whose parent goes away without ``Q`` (killed:
  its socket pair reaches end of file) removes the parent's hub folder, which nobody
  else will, and stops quietly (``app.worker_process``).
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

__all__ = ["WorkerPool", "bind_listener", "MAX_WORKERS", "BEAT_S", "BEAT_TIMEOUT_S"]

MAX_WORKERS = 16  # uotcs-lab --workers
BEAT_S = 0.5  # the parent's health beat to each worker
# A worker that has not answered a beat for this long gets no new connection: long for a
# worker's event loop at work (its callbacks are milliseconds; a whole tab's session is
# built on the pool, not on the loop), short for a tab waiting for its page.
BEAT_TIMEOUT_S = 2.0


def bind_listener(host: str, port: int, tries: int = 1000) -> socket.socket:
    """A listening TCP socket on ``host``:``port`` -- or, as viser does, the next free port
    if it is taken (port 0: any free port)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    last = None
    for attempt in range(port, port + tries) if port else (0,):
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, attempt))
        except OSError as exc:
            sock.close()
            last = exc
            continue
        sock.listen(1024)
        return sock
    raise OSError(f"no free port from {port} to {port + tries - 1} on {host}: {last}")


class _Worker:
    def __init__(self, number: int, proc: subprocess.Popen, channel: socket.socket):
        self.number, self.proc, self.channel = number, proc, channel
        self.open = 0  # connections handed to it and not closed yet
        self.conns: dict[int, str] = {}  # those connections: id -> address
        self.ready = threading.Event()
        self.alive = True
        self.error: str | None = None
        self.send_lock = threading.Lock()
        self.responsive = True  # answers its beats (else passed over)
        self.pending: tuple[int, float] | None = None  # its oldest unanswered beat: (number, sent)
        self.silent_since = 0.0  # when it was passed over (for the line that says it answers again)
        self.said_silent = False  # that line is owed


def _exit_words(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


class WorkerPool:
    """The parent of ``uotcs-lab --workers N`` (see the module docstring).

    Parameters
    ----------
    argv : list of str
        The command line the workers parse again (already checked by the parent).
    host, port : str, int
        The public address (a taken port moves on to the next free one; read ``port``).
    workers : int
        How many lab processes.
    max_sessions : int
        Places in all workers together.
    token : str
        The instructor token, the same in every worker.
    sessions_per_address, connections_per_address : int, optional
        ``--max-sessions-per-address`` (the hub's; default all places) and
        ``--max-connections-per-address`` (counted here; default
        ``connections.CONNECTIONS_PER_PLACE`` per place).
    """

    def __init__(
        self,
        argv,
        host: str,
        port: int,
        *,
        workers: int,
        max_sessions: int,
        token: str,
        log=sys.stderr,
        sessions_per_address: int | None = None,
        connections_per_address: int | None = None,
    ):
        from .class_hub import ClassHub, serve_hub
        from .connections import AddressCounter, default_connections_per_address

        if not 1 <= workers <= MAX_WORKERS:
            raise ValueError(f"workers = {workers!r}; allowed 1 to {MAX_WORKERS}")
        self.hub = ClassHub(max_sessions, per_address=sessions_per_address)
        self.connections = AddressCounter(
            connections_per_address
            if connections_per_address is not None
            else default_connections_per_address(max_sessions)
        )
        self._dir = tempfile.TemporaryDirectory(prefix="uotcs-lab-")
        address = os.path.join(self._dir.name, "hub")
        self._hub_server, authkey, _ = serve_hub(self.hub, address)
        self.listener = bind_listener(host, port)
        self.port = self.listener.getsockname()[1]
        self._log = log
        self._lock = threading.Lock()
        self._stopping = False
        self._stopped = threading.Event()
        self._ids = itertools.count(1)
        self.workers: list[_Worker] = []
        for number in range(workers):
            # SEQPACKET: one message per datagram, each descriptor travelling with its own message.
            parent_end, child_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            proc = subprocess.Popen(
                [sys.executable, "-m", "uotcs_lab.server.worker_process", str(child_end.fileno())],
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                pass_fds=(child_end.fileno(),),
                text=True,
            )  # viser's own lines: not ours to print
            child_end.close()
            # On stdin, not the command line or the environment: other users' `ps` shows neither.
            proc.stdin.write(
                json.dumps(
                    {"argv": list(argv), "worker": number, "hub": address, "authkey": authkey.hex(), "token": token}
                )
            )
            proc.stdin.close()
            worker = _Worker(number, proc, parent_end)
            self.workers.append(worker)
            threading.Thread(
                target=self._listen_to, args=(worker,), name=f"uotcs-lab-worker-{number}", daemon=True
            ).start()
        self._acceptor = threading.Thread(target=self._accept, name="uotcs-lab-accept", daemon=True)
        self._beater = threading.Thread(target=self._beat, name="uotcs-lab-beat", daemon=True)

    # ------------------------------------------------------------------ workers
    def _listen_to(self, worker: _Worker) -> None:
        """Read what a worker says: R (ready), c<id> (a connection closed), b<n> (a beat
        answered), X<reason> (it cannot serve)."""
        while True:
            try:
                data = worker.channel.recv(4096)
            except OSError:
                data = b""
            if not data:
                break
            kind, rest = data[:1], data[1:]
            if kind == b"R":
                worker.ready.set()
            elif kind == b"c":
                self._closed(worker, rest)
            elif kind == b"b":
                self._answered(worker, rest)
            elif kind == b"X":
                worker.error = rest.decode("utf-8", "replace").strip()
                worker.ready.set()
        with self._lock:
            worker.alive = False
            gone, worker.conns = list(worker.conns.values()), {}
            worker.open = 0
        for address in gone:  # its connections closed with it
            self.connections.release(address)
        worker.ready.set()
        self.hub.forget(worker.number)
        try:  # reaped now: a dead worker is no zombie for the rest of the lab's life
            code = worker.proc.wait(10.0)
        except subprocess.TimeoutExpired:  # its channel closed but it runs on: it is of no use any more
            worker.proc.kill()
            code = worker.proc.wait()
        if not self._stopping:
            print(
                f"uotcs-lab: worker {worker.number} stopped ({_exit_words(code)}); the others serve on",
                file=self._log,
                flush=True,
            )

    def _closed(self, worker: _Worker, rest: bytes) -> None:
        try:
            cid = int(rest)
        except ValueError:
            return
        with self._lock:
            address = worker.conns.pop(cid, None)
            if address is not None:
                worker.open = max(0, worker.open - 1)
        if address is not None:
            self.connections.release(address)

    def _answered(self, worker: _Worker, rest: bytes) -> None:
        try:
            n = int(rest)
        except ValueError:
            return
        with self._lock:
            if worker.pending is not None and n >= worker.pending[0]:
                worker.pending = None
            back = worker.pending is None and not worker.responsive
            if back:
                worker.responsive = True
                said, worker.said_silent = worker.said_silent, False
        if back and said:
            print(
                f"uotcs-lab: worker {worker.number} answers again (after {time.monotonic() - worker.silent_since:.1f} "
                "s): it gets new connections again",
                file=self._log,
                flush=True,
            )

    def _beat(self) -> None:
        """Every BEAT_S: a beat to each ready worker, and who has not answered in time."""
        seq = 0
        last = time.monotonic()
        last_said: dict[int, float] = {}
        while not self._stopped.wait(BEAT_S):
            now = time.monotonic()
            # This process itself was not run for a while (a loaded machine): the answers may
            # be waiting unread in the readers' sockets, so nobody is judged this round.
            judge = now - last < BEAT_S + BEAT_TIMEOUT_S / 2
            last = now
            seq += 1
            for worker in self.workers:
                if not worker.alive or not worker.ready.is_set():
                    continue
                with self._lock:  # before the send: its answer may come back before this thread runs on
                    if worker.pending is None:
                        worker.pending = (seq, now)
                try:
                    with worker.send_lock:
                        worker.channel.send(b"B%d" % seq, socket.MSG_DONTWAIT)
                except BlockingIOError:  # its channel is full: it reads nothing
                    pass
                except OSError:  # it is gone: its reader says so
                    continue
                with self._lock:
                    silent = (
                        judge
                        and worker.responsive
                        and worker.pending is not None
                        and now - worker.pending[1] > BEAT_TIMEOUT_S
                    )
                    if silent:
                        worker.responsive = False
                        worker.silent_since = worker.pending[1]
                        # One line a minute at most per worker (a worker at the edge of the
                        # timeout on a loaded machine could come and go every few seconds).
                        worker.said_silent = now - last_said.get(worker.number, -1e9) >= 60.0
                if silent and worker.said_silent:
                    last_said[worker.number] = now
                    print(
                        f"uotcs-lab: worker {worker.number} has not answered for {BEAT_TIMEOUT_S:g} s: new "
                        "connections go to the others until it does",
                        file=self._log,
                        flush=True,
                    )

    def wait_ready(self, timeout: float | None = None) -> bool:
        """True once every worker is ready; raises RuntimeError if one cannot serve."""
        deadline = None if timeout is None else time.monotonic() + timeout
        for w in self.workers:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not w.ready.wait(left):
                return False
            if w.error is not None or not w.alive:
                raise RuntimeError(f"worker {w.number} cannot serve: {w.error or f'it exited ({w.proc.poll()})'}")
        return True

    def start(self) -> None:
        """Hand out connections from now on (and beat the workers)."""
        self._acceptor.start()
        self._beater.start()

    def _accept(self) -> None:
        from .connections import log_out_of_descriptors, out_of_descriptors

        while not self._stopping:
            try:
                conn, addr = self.listener.accept()
            except OSError as exc:
                if self._stopping:
                    return
                if out_of_descriptors(exc):  # the connection waits in the kernel's queue meanwhile
                    log_out_of_descriptors("new connections wait in the kernel's queue")
                time.sleep(0.05)
                continue
            try:
                self._hand_over(conn, str(addr[0]))
            finally:
                conn.close()  # the worker holds its own copy now

    def _hand_over(self, conn: socket.socket, address: str) -> None:
        from .connections import BUSY_RESPONSE, descriptors_low, log_out_of_descriptors

        if descriptors_low(conn.fileno()):  # this process's own reserve (app.connections)
            log_out_of_descriptors("new connections are answered 503 until others close")
            _refuse(conn, BUSY_RESPONSE)
            return
        if not self.connections.admit(address):  # one connection too many from there: 503, closed
            _refuse(conn, self.connections.response)
            return
        cid = next(self._ids)
        passed: set[int] = set()
        while True:
            with self._lock:
                alive = [w for w in self.workers if w.alive and w.number not in passed]
                if not alive:
                    break  # nobody to serve it: the browser sees the connection close
                worker = min([w for w in alive if w.responsive] or alive, key=lambda w: (w.open, w.number))
                worker.open += 1
                worker.conns[cid] = address
            try:
                with worker.send_lock:
                    socket.send_fds(worker.channel, [b"C%d" % cid], [conn.fileno()], socket.MSG_DONTWAIT)
                return
            except OSError as exc:
                with self._lock:
                    worker.open = max(0, worker.open - 1)
                    worker.conns.pop(cid, None)
                    if isinstance(exc, BlockingIOError):  # its channel is full: it reads nothing
                        worker.responsive = False
                    else:
                        worker.alive = False
                passed.add(worker.number)
        self.connections.release(address)

    def stop(self, timeout: float = 5.0) -> None:
        self._stopping = True
        self._stopped.set()
        try:
            self.listener.close()
        except OSError:
            pass
        for w in self.workers:
            try:
                with w.send_lock:
                    w.channel.send(b"Q", socket.MSG_DONTWAIT)  # a stop, not a crash: nothing to clean up
            except OSError:
                pass
            try:
                w.channel.shutdown(socket.SHUT_RDWR)  # the worker reads end of file and stops
            except OSError:
                pass
        deadline = time.monotonic() + timeout
        for w in self.workers:
            try:
                w.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                w.proc.kill()
                w.proc.wait()
            w.channel.close()
        try:
            self._hub_server.listener.close()  # removes its socket (the serving thread is a daemon)
        except OSError:
            pass
        self._dir.cleanup()


def _refuse(conn: socket.socket, response: bytes) -> None:
    """Answer ``response`` and close, never waiting: a connection that reads nothing loses it."""
    try:
        conn.send(response, socket.MSG_DONTWAIT)
        conn.shutdown(socket.SHUT_WR)
        conn.recv(65536, socket.MSG_DONTWAIT)  # what it sent already: unread, close would reset the answer
    except OSError:
        pass
