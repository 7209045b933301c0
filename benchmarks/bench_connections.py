"""What sockets can do to a lab: descriptors, idle connections, a stopped worker, a crashed parent.

    python benchmarks/bench_connections.py [--only fd,deaf,stopped,crash,closes] [--addresses 1]

Each scenario starts its own lab on a free loopback port and talks only to 127.0.0.x
(every 127.x.y.z is this machine: each address is another "machine" to the lab). Every
loop is bounded in count and time. The figures of issue 29, items 4, 7 and 8:

* ``fd``: ``uotcs-lab`` (``--workers``, default 1) under a descriptor limit of 1024; raw TCP
  connections from ``--addresses`` addresses that send half a request and nothing more,
  held at ~1,100 for 40 s (a closed one is opened again). Printed: the lab's log (bytes,
  tracebacks), whether a tab from another address got its session meanwhile, how many of
  the attacker's connections were open at the end, and whether the lab serves once they
  close;
* ``deaf``: 20 websockets (one address) that finish the handshake, send the first camera
  message and never read; how long their 20 simulation places stay taken (an instructor
  tab's "N session(s) connected");
* ``stopped``: ``--workers 2`` (a ``WorkerPool`` in this process); worker 1 gets SIGSTOP,
  then 20 tabs open one every 0.5 s: how many were handed to it (no session within 8 s),
  and after SIGCONT which workers the next tabs go to;
* ``crash``: ``uotcs-lab --workers 2`` killed with SIGKILL while three tabs are open: the
  workers' exit (this process is their subreaper, so it sees their exit codes),
  tracebacks on stderr, what is left in the lab's temporary folder; and a worker killed
  with SIGKILL while the parent runs (is it reaped, what does the parent say);
* ``closes``: ``--workers 2`` with 12 places, 20 tabs (8 queued) closed at once, five
  rounds: how long until the hub's places and queue are empty, and what stays;
* ``bytes``: what one tab receives in its first seconds (a pong waits behind it).
"""

from __future__ import annotations

import argparse
import base64
import ctypes
import os
import re
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgspec

if str(Path(__file__).resolve().parent) not in sys.path:  # also when loaded by file (tests/)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
import soak_reliability as R  # noqa: E402  (the lab process, raw tabs)
from bench_lab import child_pids  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOKEN = R.TOKEN


# --------------------------------------------------------------------------- raw sockets
def connect_from(port: int, source: str, timeout: float = 10.0) -> socket.socket:
    """A TCP connection to the lab from ``source`` (127.x.y.z), nothing sent."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.settimeout(timeout)
    s.bind((source, 0))
    s.connect(("127.0.0.1", port))
    return s


def half_request(port: int, source: str) -> socket.socket:
    """A connection that sends the first line of a request and never the rest."""
    s = connect_from(port, source)
    s.sendall(b"GET / HTTP/1.1\r\n")
    return s


def _frame(payload: bytes) -> bytes:
    """One masked binary websocket frame (a client's)."""
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x82]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + n.to_bytes(2, "big"))
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def deaf_tab(port: int, source: str) -> socket.socket:
    """A websocket that completes the handshake, sends the first camera message (the lab
    then builds its session) and never reads again: its receive buffer is made small, so
    the lab's frames pile up on the lab's side."""
    import viser

    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.settimeout(15.0)
    s.bind((source, 0))
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: viser-v{viser.__version__}\r\nOrigin: http://127.0.0.1:{port}\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:  # byte by byte: nothing of the first frames is read
        byte = s.recv(1)
        if not byte:
            raise ConnectionError(f"closed during the handshake: {head[:200]!r}")
        head += byte
    status = head.split(b"\r\n", 1)[0]
    if b" 101 " not in status:
        raise ConnectionError(f"handshake refused: {status!r}")
    s.sendall(_frame(msgspec.msgpack.encode(R.camera_message())))
    return s


def closed_by_lab(s: socket.socket) -> bool:
    """Whether the lab closed ``s`` (end of file or reset; a refusal's text is read past),
    at once: a socket with a timeout would wait it out even for MSG_DONTWAIT."""
    try:
        timeout = s.gettimeout()
        s.setblocking(False)
    except OSError:  # closed here meanwhile
        return True
    try:
        while True:
            if not s.recv(65536):
                return True
    except BlockingIOError:
        return False
    except OSError:
        return True
    finally:
        try:
            s.settimeout(timeout)
        except OSError:
            pass


class TabFrom(R.Tab):
    """A raw viser tab whose connection comes from ``source``."""

    def __init__(self, port: int, source: str = "127.0.0.1", open_timeout: float = 15.0):
        import viser
        import zstandard
        from websockets.sync.client import connect

        self.ws = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            compression=None,
            open_timeout=open_timeout,
            source_address=(source, 0),
        )
        self.messages, self.pose_times = [], []
        self.lock = threading.Lock()
        self.close_code = None
        self._dctx = zstandard.ZstdDecompressor()
        threading.Thread(target=self._read, daemon=True).start()
        self.send(R.camera_message())

    def has_session(self, timeout: float) -> bool:
        return (
            self.wait_for(lambda m: m.get("type") == "GuiSliderMessage" and m["props"].get("label") == R.SPEED, timeout)
            is not None
        )


def served(port: int, source: str, timeout: float = 20.0) -> bool:
    """A tab from ``source`` gets its session within ``timeout`` s."""
    try:
        tab = TabFrom(port, source, open_timeout=timeout)
    except Exception:
        return False
    try:
        return tab.has_session(timeout)
    finally:
        tab.close()


# --------------------------------------------------------------------------- a lab process
class Lab(R.LabProcess):
    """``uotcs-lab`` as ``soak_reliability.LabProcess`` starts it, with a descriptor limit
    and a temporary folder of its own if asked."""

    def __init__(
        self, max_sessions: int = 8, extra=(), nofile: int | None = None, tmpdir: str | None = None, launcher=None
    ):
        self.err = tempfile.NamedTemporaryFile("w+", prefix="uotcs-lab-stderr-", suffix=".txt", delete=False)
        env = dict(os.environ, **({"TMPDIR": tmpdir} if tmpdir else {}))

        def limit() -> None:
            if nofile is not None:
                resource.setrlimit(resource.RLIMIT_NOFILE, (nofile, nofile))

        cmd = [
            sys.executable,
            "-u",
            "-m",
            "uotcs_lab.main",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--max-sessions",
            str(max_sessions),
            "--instructor-token",
            TOKEN,
            "--lighting",
            "plain",
            *extra,
        ]
        self.proc = subprocess.Popen(
            cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=self.err, text=True, preexec_fn=limit, env=env
        )
        deadline = time.monotonic() + 120
        for line in self.proc.stdout:
            found = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
            if found and "ready" in line:
                self.port = int(found.group(1))
                break
            if time.monotonic() > deadline:
                break
        else:
            raise RuntimeError(f"uotcs-lab exited before serving: {self.stderr()[-2000:]}")
        threading.Thread(target=lambda: [None for _ in self.proc.stdout], daemon=True).start()


class InstructorCount:
    """An unlocked instructor tab: the lab's session count as its tools show it, live."""

    def __init__(self, port: int, source: str = "127.0.0.1"):
        self.tab = TabFrom(port, source)
        field, unlock = self.tab.uuid("instructor token"), self.tab.uuid("unlock instructor tools")
        self.tab.set(field, TOKEN)
        self.tab.set(unlock, True)

    def sessions(self) -> int | None:
        """Sessions other than this tab's, as last shown (None before the tools came)."""
        texts = (R.wire_markdown(m) or "" for _, m in self.tab.find(lambda m: True))
        seen = [int(c.group(1)) for t in texts if (c := re.search(r"(\d+) session\(s\) connected", t))]
        return seen[-1] - 1 if seen else None

    def close(self) -> None:
        self.tab.close()


def load() -> str:
    return " ".join(open("/proc/loadavg").read().split()[:3])


# --------------------------------------------------------------------------- scenarios
def fd_attack(
    addresses: int = 1, hold: int = 1100, seconds: float = 40.0, nofile: int = 1024, workers: int = 1
) -> dict:
    lab = Lab(max_sessions=8, nofile=nofile, extra=("--workers", str(workers)) if workers > 1 else ())
    socks: list[socket.socket] = []
    sources = [f"127.0.1.{10 + k}" for k in range(addresses)]
    stop = threading.Event()
    counts = {"opened": 0, "closed_by_lab": 0}
    lock = threading.Lock()

    def attack() -> None:  # keeps ~``hold`` connections open: one the lab closes is opened again
        k = 0
        while not stop.is_set():
            with lock:
                for s in [s for s in socks if closed_by_lab(s)]:
                    socks.remove(s)
                    s.close()
                    counts["closed_by_lab"] += 1
                short = hold - len(socks)
            for _ in range(short):
                if stop.is_set():
                    break
                try:
                    s = half_request(lab.port, sources[k % len(sources)])
                except OSError:
                    break  # the backlog is full: try again in the next round
                with lock:
                    socks.append(s)
                counts["opened"] += 1
                k += 1
            time.sleep(0.2)

    attacker = threading.Thread(target=attack, daemon=True)
    try:
        log0 = lab.log_bytes()
        t0 = time.monotonic()
        attacker.start()
        probes = []
        while time.monotonic() - t0 < seconds:
            time.sleep(5.0)
            probes.append(served(lab.port, "127.0.2.1", timeout=8.0))
        stop.set()
        attacker.join(30)
        with lock:
            held = sum(1 for s in socks if not closed_by_lab(s))
            for s in socks:
                s.close()
            socks.clear()
        t1 = time.monotonic()
        after = served(lab.port, "127.0.2.2", timeout=30.0)
        err = lab.stderr()
        return {
            **counts,
            "held_at_end": held,
            "probes": probes,
            "served_after": after,
            "served_after_s": time.monotonic() - t1,
            "log_bytes": lab.log_bytes() - log0,
            "tracebacks": err.count("Traceback"),
            "lines": len(err.splitlines()),
            "first_lines": err.splitlines()[:3],
        }
    finally:
        stop.set()
        with lock:
            for s in socks:
                s.close()
        lab.stop()


def deaf_places(n: int = 20, seconds: float = 75.0) -> dict:
    lab = Lab(max_sessions=25)
    socks = []
    try:
        count = InstructorCount(lab.port)
        deadline = time.monotonic() + 30
        while count.sessions() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        socks = [deaf_tab(lab.port, "127.0.3.1") for _ in range(n)]
        t0 = time.monotonic()
        trace, peak, freed = [], 0, None
        while time.monotonic() - t0 < seconds:
            now = count.sessions() or 0
            peak = max(peak, now)
            trace.append((round(time.monotonic() - t0, 1), now))
            if peak >= 1 and now == 0:
                freed = time.monotonic() - t0
                break
            time.sleep(0.5)
        count.close()
        return {"deaf": n, "peak_places": peak, "freed_after_s": freed, "trace": trace[::4]}
    finally:
        for s in socks:
            s.close()
        lab.stop()


class OpeningTab:
    """A tab opened in the background (a handshake with a stopped worker waits for it)."""

    def __init__(self, port: int, source: str, open_timeout: float = 60.0):
        self.t0, self.tab, self.error = time.monotonic(), None, None
        self._done = threading.Event()

        def run() -> None:
            try:
                self.tab = TabFrom(port, source, open_timeout=open_timeout)
            except Exception as exc:  # counted as not served
                self.error = exc
            self._done.set()

        threading.Thread(target=run, daemon=True).start()

    def has_session(self, within: float) -> bool:
        """A session within ``within`` s of this tab's opening (or of now, if later)."""
        deadline = max(self.t0 + within, time.monotonic())
        if not self._done.wait(max(0.0, deadline - time.monotonic())) or self.tab is None:
            return False
        return self.tab.has_session(max(0.0, deadline - time.monotonic()))

    def close(self) -> None:
        self._done.wait(65.0)
        if self.tab is not None:
            self.tab.close()


def stopped_worker(tabs: int = 20, every: float = 0.5, wait: float = 8.0) -> dict:
    from uotcs_lab.server.workers import WorkerPool

    pool = WorkerPool(
        ["--max-sessions", "40", "--lighting", "plain"], "127.0.0.1", 0, workers=2, max_sessions=40, token=TOKEN
    )
    opened = []
    try:
        assert pool.wait_ready(120)
        pool.start()
        stopped = pool.workers[1].proc.pid
        os.kill(stopped, signal.SIGSTOP)
        t0 = time.monotonic()
        for k in range(tabs):
            opened.append(OpeningTab(pool.port, f"127.0.4.{k + 1}"))
            time.sleep(every)
        waiting = [t for t in opened if not t.has_session(wait)]
        per_stopped = dict(pool.hub.status()["per_worker"])
        os.kill(stopped, signal.SIGCONT)
        resumed_served = sum(t.has_session(30.0) for t in waiting)
        time.sleep(3.0)
        before = dict(pool.hub.status()["per_worker"])
        later = [OpeningTab(pool.port, f"127.0.5.{k + 1}") for k in range(6)]
        opened += later
        for t in later:
            t.has_session(30.0)
        after = dict(pool.hub.status()["per_worker"])
        return {
            "tabs": tabs,
            "over_s": round(time.monotonic() - t0, 1),
            "handed_to_stopped": len(waiting),
            "places_while_stopped": per_stopped,
            "served_after_sigcont": resumed_served,
            "next_6_tabs_per_worker": {w: after.get(w, 0) - before.get(w, 0) for w in after},
        }
    finally:
        try:
            os.kill(pool.workers[1].proc.pid, signal.SIGCONT)
        except ProcessLookupError:
            pass
        for t in opened:
            t.close()
        pool.stop()


def _subreaper() -> None:
    """Orphans of this process's children come to it (Linux), so their exit codes are seen here."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(36, 1, 0, 0, 0) != 0:  # PR_SET_CHILD_SUBREAPER
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_CHILD_SUBREAPER)")


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "gone"


def parent_crash() -> dict:
    _subreaper()
    out = {}
    with tempfile.TemporaryDirectory(prefix="bench-connections-") as tmp:
        lab = Lab(max_sessions=6, extra=("--workers", "2"), tmpdir=tmp)
        tabs = []
        try:
            tabs = [TabFrom(lab.port, f"127.0.6.{k + 1}") for k in range(3)]
            for t in tabs:
                t.has_session(30.0)
            workers = child_pids(lab.proc.pid)
            made = sorted(os.listdir(tmp))
            os.kill(lab.proc.pid, signal.SIGKILL)
            lab.proc.wait()
            t0, exits = time.monotonic(), {}
            while len(exits) < len(workers) and time.monotonic() - t0 < 30:
                for pid in workers:
                    if pid not in exits:
                        try:
                            got, status = os.waitpid(pid, os.WNOHANG)
                        except ChildProcessError:
                            exits[pid] = ("not ours", None)
                            continue
                        if got:
                            exits[pid] = (os.waitstatus_to_exitcode(status), round(time.monotonic() - t0, 1))
                time.sleep(0.05)
            time.sleep(0.5)
            err = lab.stderr()
            out.update(
                workers=len(workers),
                exits=list(exits.values()),
                tracebacks=err.count("Traceback"),
                left_in_tmp={
                    d: os.listdir(os.path.join(tmp, d)) if os.path.isdir(os.path.join(tmp, d)) else []
                    for d in os.listdir(tmp)
                },
                made_in_tmp=made,
                tail=err[-800:],
            )
        finally:
            for t in tabs:
                t.close()
            if lab.proc.poll() is None:
                lab.stop()
            os.unlink(lab.err.name)
        # A worker killed while its parent runs.
        lab = Lab(max_sessions=6, extra=("--workers", "2"), tmpdir=tmp)
        try:
            victim = child_pids(lab.proc.pid)[0]
            os.kill(victim, signal.SIGKILL)
            time.sleep(3.0)
            out.update(
                killed_worker_state=_state(victim),
                parent_said=[line for line in lab.stderr().splitlines() if "worker" in line][-2:],
            )
        finally:
            lab.stop()
    return out


def mass_closes(rounds: int = 5, places: int = 12, tabs: int = 20) -> dict:
    from uotcs_lab.server.workers import WorkerPool

    pool = WorkerPool(
        ["--max-sessions", str(places), "--lighting", "plain"],
        "127.0.0.1",
        0,
        workers=2,
        max_sessions=places,
        token=TOKEN,
    )
    results = []
    try:
        assert pool.wait_ready(120)
        pool.start()
        for r in range(rounds):
            opened = [TabFrom(pool.port, f"127.0.7.{k + 1}") for k in range(tabs)]
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                s = pool.hub.status()
                if s["sessions"] == places and s["queued"] == tabs - places:
                    break
                time.sleep(0.1)
            time.sleep(1.0 + r)  # closes at different moments of the sessions' building
            t0 = time.monotonic()
            closers = [threading.Thread(target=t.close) for t in opened]
            for c in closers:
                c.start()
            for c in closers:
                c.join()
            while time.monotonic() - t0 < 40:
                s = pool.hub.status()
                if s["sessions"] == 0 and s["queued"] == 0:
                    break
                time.sleep(0.1)
            results.append((round(time.monotonic() - t0, 1), s["sessions"], s["queued"]))
            if s["sessions"] or s["queued"]:
                break  # places that never come back: the next rounds would start short
    finally:
        pool.stop()
    return {"rounds": results}


def tab_bytes(seconds: float = 10.0) -> dict:
    """Bytes one tab receives in its first 1, 5 and ``seconds`` s (what a pong waits behind)."""
    import viser
    from websockets.sync.client import connect

    lab = Lab(max_sessions=4)
    try:
        tab = connect(
            f"ws://127.0.0.1:{lab.port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            compression=None,
            source_address=("127.0.11.1", 0),
        )
        tab.send(msgspec.msgpack.encode(R.camera_message()))
        t0, got, marks = time.monotonic(), 0, {}
        while (now := time.monotonic() - t0) < seconds:
            try:
                got += len(tab.recv(timeout=0.2))
            except TimeoutError:
                pass
            for mark in (1.0, 5.0, seconds):
                if now < mark:
                    marks[mark] = got
        tab.close()
        return {"bytes": marks, "steady_kB_s": (marks[seconds] - marks[5.0]) / (seconds - 5.0) / 1000}
    finally:
        lab.stop()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", default="fd,deaf,stopped,crash,closes,bytes")
    p.add_argument("--addresses", type=int, default=1, help="addresses of the fd attack (127.0.1.10 ...)")
    p.add_argument("--workers", type=int, default=1, help="uotcs-lab --workers of the fd attack")
    args = p.parse_args(argv)
    only = args.only.split(",")
    print(f"load average {load()}")
    if "fd" in only:
        f = fd_attack(addresses=args.addresses, workers=args.workers)
        print(
            f"fd: --workers {args.workers}, ~1,100 half-open connections from {args.addresses} address(es) for 40 s "
            "under a limit of 1024 "
            f"descriptors: {f['opened']} opened, {f['closed_by_lab']} closed by the lab, {f['held_at_end']} open at "
            f"the end; a tab from another address served (every 5 s): {''.join('y' if x else 'n' for x in f['probes'])}; log {f['log_bytes'] / 1024:.0f} kB, "
            f"{f['lines']} lines, {f['tracebacks']} tracebacks; served after they closed: {f['served_after']} "
            f"({f['served_after_s']:.1f} s); the log began {f['first_lines']}"
        )
    if "deaf" in only:
        d = deaf_places()
        print(
            f"deaf: {d['deaf']} websockets that never read held {d['peak_places']} places; freed after "
            f"{d['freed_after_s'] if d['freed_after_s'] is None else round(d['freed_after_s'], 1)} s "
            f"(t, places: {d['trace']})"
        )
    if "stopped" in only:
        s = stopped_worker()
        print(
            f"stopped: worker 1 stopped, {s['tabs']} tabs over {s['over_s']} s: {s['handed_to_stopped']} handed to it "
            f"(no session in 8 s; places {s['places_while_stopped']}), {s['served_after_sigcont']} served after "
            f"SIGCONT; the next 6 tabs per worker {s['next_6_tabs_per_worker']}"
        )
    if "crash" in only:
        c = parent_crash()
        print(
            f"crash: parent killed (SIGKILL): {c['workers']} workers exited (code, s) {c['exits']}, "
            f"{c['tracebacks']} tracebacks; left in the lab's temporary folder {c['left_in_tmp']} (made "
            f"{c['made_in_tmp']}); a worker killed: its state 3 s later {c['killed_worker_state']!r}, the parent "
            f"said {c['parent_said']}"
        )
    if "closes" in only:
        m = mass_closes()
        print(
            f"closes: 20 tabs (12 places, 8 queued) closed at once, per round (s until empty, places left, queued "
            f"left): {m['rounds']}"
        )
    if "bytes" in only:
        b = tab_bytes()
        print(
            f"bytes: a tab received {', '.join(f'{v / 1000:.0f} kB in {k:g} s' for k, v in b['bytes'].items())} "
            f"({b['steady_kB_s']:.0f} kB/s after its first 5 s)"
        )
    print(f"load average {load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
