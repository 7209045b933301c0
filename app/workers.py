"""``uotcs-lab --workers N``: one port, N lab processes, so that a classroom uses every core.

One lab process is bound by Python's GIL to about one core: on the 2-core development
machine it serves ~30 tabs at 30 Hz and no more. With workers the lab is

* a **parent** (this module's :class:`WorkerPool`): it binds the public port, keeps the
  :class:`app.class_hub.ClassHub` (places, queue, instructor actions, the class, the
  wrong-token record) and serves it to the workers over a Unix socket
  (``multiprocessing.managers``, random authkey), accepts every TCP connection and hands
  it, as a file descriptor over a Unix socket pair (``SCM_RIGHTS``), to the worker with
  the fewest open connections. It does no simulation and moves no bytes of a tab.
* **N workers** (``python -m uotcs_lab.worker_process``): each a whole ``Lab`` (viser server,
  real-time loop, sessions) whose viser serves the connections it is handed exactly as
  the ones its own listener accepts (``viser_compat.connection_adopter``). That
  listener stays open (websockets refuses handshakes once its server stops serving) on
  a loopback port nobody is told; a tab that found it anyway gets every check a tab
  gets, and a place only from the hub. A worker tells its parent "ready" once
  its kernels are warm, and "closed" for every connection that closes, so the parent
  always knows each worker's open connections (a tab is one websocket; page loads
  are short HTTP connections).

A worker whose parent goes away (its socket pair reaches end of file) stops. A worker
that dies is left out of the hand-out, and its places go back to the hub.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time

__all__ = ["WorkerPool", "bind_listener", "MAX_WORKERS"]

MAX_WORKERS = 16  # uotcs-lab --workers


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
        self.ready = threading.Event()
        self.alive = True
        self.error: str | None = None
        self.send_lock = threading.Lock()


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
    """

    def __init__(self, argv, host: str, port: int, *, workers: int, max_sessions: int, token: str,
                 log=sys.stderr):
        from .class_hub import ClassHub, serve_hub

        if not 1 <= workers <= MAX_WORKERS:
            raise ValueError(f"workers = {workers!r}; allowed 1 to {MAX_WORKERS}")
        self.hub = ClassHub(max_sessions)
        self._dir = tempfile.TemporaryDirectory(prefix="uotcs-lab-")
        address = os.path.join(self._dir.name, "hub")
        self._hub_server, authkey, _ = serve_hub(self.hub, address)
        self.listener = bind_listener(host, port)
        self.port = self.listener.getsockname()[1]
        self._log = log
        self._lock = threading.Lock()
        self._stopping = False
        self.workers: list[_Worker] = []
        for number in range(workers):
            parent_end, child_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
            proc = subprocess.Popen(
                [sys.executable, "-m", "uotcs_lab.worker_process", str(child_end.fileno())], stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL, pass_fds=(child_end.fileno(),), text=True)  # viser's own lines: not ours to print
            child_end.close()
            # On stdin, not the command line or the environment: other users' `ps` shows neither.
            proc.stdin.write(json.dumps({"argv": list(argv), "worker": number, "hub": address,
                                         "authkey": authkey.hex(), "token": token}))
            proc.stdin.close()
            worker = _Worker(number, proc, parent_end)
            self.workers.append(worker)
            threading.Thread(target=self._listen_to, args=(worker,), name=f"uotcs-lab-worker-{number}",
                             daemon=True).start()
        self._acceptor = threading.Thread(target=self._accept, name="uotcs-lab-accept", daemon=True)

    # ------------------------------------------------------------------ workers
    def _listen_to(self, worker: _Worker) -> None:
        """Read what a worker says: R (ready), c (a connection closed), X... (it cannot serve)."""
        buf = b""
        while True:
            try:
                data = worker.channel.recv(4096)
            except OSError:
                data = b""
            if not data:
                break
            buf += data
            while buf:
                kind, buf = buf[:1], buf[1:]
                if kind == b"R":
                    worker.ready.set()
                elif kind == b"c":
                    with self._lock:
                        worker.open = max(0, worker.open - 1)
                elif kind == b"X":  # X<reason>\n
                    line, _, buf = buf.partition(b"\n")
                    worker.error = line.decode("utf-8", "replace")
                    worker.ready.set()
        with self._lock:
            worker.alive = False
        worker.ready.set()
        self.hub.forget(worker.number)
        if not self._stopping:
            print(f"uotcs-lab: worker {worker.number} stopped (exit {worker.proc.poll()}); the others serve on",
                  file=self._log, flush=True)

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
        """Hand out connections from now on."""
        self._acceptor.start()

    def _accept(self) -> None:
        while not self._stopping:
            try:
                conn, _addr = self.listener.accept()
            except OSError:
                if self._stopping:
                    return
                time.sleep(0.05)  # e.g. out of file descriptors: try again shortly
                continue
            try:
                self._hand_over(conn)
            finally:
                conn.close()  # the worker holds its own copy now

    def _hand_over(self, conn: socket.socket) -> None:
        while True:
            with self._lock:
                alive = [w for w in self.workers if w.alive]
                if not alive:
                    return  # nobody to serve it: the browser sees the connection close
                worker = min(alive, key=lambda w: (w.open, w.number))
                worker.open += 1
            try:
                with worker.send_lock:
                    socket.send_fds(worker.channel, [b"C"], [conn.fileno()])
                return
            except OSError:
                with self._lock:
                    worker.alive = False
                    worker.open = max(0, worker.open - 1)

    def stop(self, timeout: float = 5.0) -> None:
        self._stopping = True
        try:
            self.listener.close()
        except OSError:
            pass
        for w in self.workers:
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
