"""What sockets can do to a lab (issue 29, items 4, 7, 8), against a real ``uotcs-lab --workers 2``.

Raw sockets and raw websocket tabs come from several loopback addresses (127.0.x.y, each
a different "machine" to the lab). The lab is started by a small launcher that is its
subreaper: when the lab's parent is killed, its workers become the launcher's children,
which records their exit codes. In order:

* connections beyond ``--max-connections-per-address`` get 503 and are closed, another
  address is served meanwhile (before: accepted without limit);
* the tabs of one address hold at most ``--max-sessions-per-address`` places, its next
  tab waits with a notice saying why, other addresses' tabs go ahead of it (before: no
  such limit);
* a connection that never sends its request is closed after ``HANDSHAKE_TIMEOUT_S``, and
  websockets that never read lose their places after a ping unanswered for
  ``PONG_TIMEOUT_S`` (before: 10 s, and ~45-50 s);
* a stopped worker (SIGSTOP) gets no new connection once it has not answered the
  parent's beat for ``BEAT_TIMEOUT_S``, and gets them again once it answers (before:
  half of the new connections waited with it);
* a worker killed while the lab runs is reaped at once and said with its signal (before:
  a zombie, "exit None"); then the parent is killed: the workers exit with code 0, no
  traceback, the hub's folder removed (before: 6-8 tracebacks, the folder left).

And, apart: a lab (one process) whose descriptors run out logs one line, no traceback,
and serves again once they close (before: a traceback for each connection it could not
accept, 4.2 MB in 40 s); a tab closing while a place frees for it leaves no place taken.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from _labtools import wait_until

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("bench_connections", ROOT / "benchmarks" / "bench_connections.py")
B = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(B)

pytestmark = pytest.mark.xdist_group("connections")  # one lab (three processes), the tests in order

PLACES, PER_ADDRESS, CONNECTIONS = 8, 3, 8
NOFILE = 256  # the lab's descriptors (each of its processes'): ~10 used, so that a test can run out of them
# app.connections' and app.workers' timeouts, written out: the tests must run (and fail) on
# the lab before them too; test_the_timeouts_are_the_labs checks that they are the lab's.
HANDSHAKE_TIMEOUT_S, PING_INTERVAL_S, PONG_TIMEOUT_S, BEAT_TIMEOUT_S = 5.0, 5.0, 10.0, 2.0

# The launcher: the lab's subreaper (Linux's PR_SET_CHILD_SUBREAPER), so that the workers of
# a killed parent become its children; it writes every exit it reaps, one JSON line each.
LAUNCHER = r"""
import ctypes, json, os, subprocess, sys
if ctypes.CDLL(None).prctl(36, 1, 0, 0, 0) != 0:
    sys.exit("prctl(PR_SET_CHILD_SUBREAPER) failed")
lab = subprocess.Popen(sys.argv[2:])
with open(sys.argv[1], "w") as out:
    out.write(json.dumps({"lab": lab.pid}) + "\n"); out.flush()
    while True:
        try:
            pid, status = os.wait()
        except ChildProcessError:
            break
        out.write(json.dumps({"pid": pid, "code": os.waitstatus_to_exitcode(status)}) + "\n"); out.flush()
"""


class LaunchedLab:
    """``uotcs-lab --workers 2`` under the launcher, with its own temporary folder."""

    def __init__(self, folder: Path, extra=()):
        self.folder = folder
        self.tmp = folder / "tmp"
        self.tmp.mkdir()
        self.exits_file = folder / "exits.jsonl"
        self.err = open(folder / "stderr.txt", "w+")
        cmd = [
            sys.executable,
            "-c",
            LAUNCHER,
            str(self.exits_file),
            sys.executable,
            "-u",
            "-m",
            "uotcs_lab.main",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--workers",
            "2",
            "--max-sessions",
            str(PLACES),
            "--max-sessions-per-address",
            str(PER_ADDRESS),
            "--max-connections-per-address",
            str(CONNECTIONS),
            "--instructor-token",
            B.TOKEN,
            "--lighting",
            "plain",
            *extra,
        ]
        self.launcher = subprocess.Popen(
            cmd,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=self.err,
            text=True,
            env=dict(os.environ, TMPDIR=str(self.tmp)),
            preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (NOFILE, NOFILE)),
        )
        self.port = None
        deadline = time.monotonic() + 120
        for line in self.launcher.stdout:
            found = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
            if found and "ready" in line:
                self.port = int(found.group(1))
                break
            if time.monotonic() > deadline:
                break
        assert self.port, f"uotcs-lab did not start: {self.stderr()[-2000:]}"
        threading.Thread(target=lambda: [None for _ in self.launcher.stdout], daemon=True).start()
        self.pid = self.exits()[0]["lab"]
        self.workers = B.child_pids(self.pid)
        assert len(self.workers) == 2, self.workers

    def exits(self) -> list[dict]:
        return [json.loads(line) for line in self.exits_file.read_text().splitlines() if line.strip()]

    def exit_of(self, pid: int):
        return next((e["code"] for e in self.exits() if e.get("pid") == pid), None)

    def stderr(self) -> str:
        self.err.flush()
        return (self.folder / "stderr.txt").read_text(errors="replace")

    def stop(self) -> None:
        try:
            os.kill(self.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        for pid in self.workers:  # a worker left over by a failed test
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
        try:
            self.launcher.wait(30)
        except subprocess.TimeoutExpired:
            for pid in [self.pid, *self.workers]:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            self.launcher.kill()
            self.launcher.wait()
        self.err.close()


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    lab = LaunchedLab(tmp_path_factory.mktemp("connections"))
    yield lab
    lab.stop()


@pytest.fixture
def clean(lab):
    before = lab.stderr().count("Traceback")
    yield
    assert lab.stderr().count("Traceback") == before, lab.stderr()[-3000:]


def _tabs(port: int, sources) -> list:
    return [B.OpeningTab(port, source) for source in sources]


def _close(tabs) -> None:
    for t in tabs:
        t.close()


# --------------------------------------------------------------------------- item 4: per address
def test_connections_beyond_an_addresss_limit_are_refused_while_another_address_is_served(lab, clean):
    other = B.OpeningTab(lab.port, "127.0.8.2")
    socks = []
    try:
        socks = [B.connect_from(lab.port, "127.0.8.1") for _ in range(CONNECTIONS)]
        extra = B.connect_from(lab.port, "127.0.8.1")
        extra.settimeout(4.0)
        answer = extra.recv(4096)  # the lab answers at once (a connection it keeps says nothing)
        assert answer.startswith(b"HTTP/1.1 503"), answer
        assert b"--max-connections-per-address" in answer
        assert wait_until(lambda: B.closed_by_lab(extra), 3)
        assert not any(B.closed_by_lab(s) for s in socks)  # the ones within the limit are kept
        assert other.has_session(30)  # another address is served meanwhile
        for s in socks:
            s.close()
        socks = []
        time.sleep(0.5)  # their closes reach the lab
        assert B.served(lab.port, "127.0.8.1", timeout=30)  # the address is welcome again
    finally:
        for s in socks:
            s.close()
        other.close()
    assert "refused a connection from 127.0.8.1: it has 8 open" in lab.stderr()


def test_an_address_holds_at_most_its_places_and_other_addresses_go_ahead(lab, clean):
    from uotcs_lab.viser_compat import wire_markdown

    mine = _tabs(lab.port, ["127.0.8.3"] * PER_ADDRESS)
    waiting = other = None
    try:
        assert all(t.has_session(30) for t in mine)
        waiting = B.OpeningTab(lab.port, "127.0.8.3")
        assert not waiting.has_session(3)
        said = waiting.tab.wait_for(lambda m: "holds its share" in (wire_markdown(m) or ""), 10)
        assert said is not None and f"**{PER_ADDRESS}** simulation places" in wire_markdown(said[1])
        other = B.OpeningTab(lab.port, "127.0.8.4")
        assert other.has_session(30)  # not queued behind the address that holds its share
        mine[0].close()
        assert waiting.has_session(30)  # one of its address's places freed: in, by itself
    finally:
        _close(mine + [t for t in (waiting, other) if t is not None])


@pytest.mark.timing
def test_idle_connections_are_closed_early(lab, clean):
    # One that sends nothing, one that sends half a request; three websockets that read
    # nothing fill their address's places, and a fourth tab of theirs waits for one.
    silent, half = B.connect_from(lab.port, "127.0.8.5"), B.half_request(lab.port, "127.0.8.5")
    t0 = time.monotonic()
    deaf = [B.deaf_tab(lab.port, "127.0.8.6") for _ in range(PER_ADDRESS)]
    t_deaf = time.monotonic()
    waiting = None
    try:
        assert wait_until(lambda: B.closed_by_lab(silent) and B.closed_by_lab(half), HANDSHAKE_TIMEOUT_S + 3)
        handshake_s = time.monotonic() - t0
        assert handshake_s >= HANDSHAKE_TIMEOUT_S - 0.5  # not before its time either
        waiting = B.OpeningTab(lab.port, "127.0.8.6")
        assert not waiting.has_session(2)  # the deaf ones hold the address's places
        # Closed within a ping's interval and its timeout (websockets alone: 20 + 20 s, and a
        # ping waited behind the full buffer); a loaded machine gets 10 s more.
        assert waiting.has_session(PING_INTERVAL_S + PONG_TIMEOUT_S + 10), "the deaf tabs kept their places"
        freed_s = time.monotonic() - t_deaf
        assert freed_s <= PING_INTERVAL_S + PONG_TIMEOUT_S + 10, freed_s
    finally:
        for s in [silent, half, *deaf]:
            s.close()
        if waiting is not None:
            waiting.close()
    assert "closed a websocket from 127.0.8.6 that read nothing" in lab.stderr()


# --------------------------------------------------------------------------- item 7: a stopped worker
@pytest.mark.timing
def test_a_stopped_worker_gets_no_new_connections_until_it_answers_again(lab, clean):
    a, b = lab.workers
    for k, (stop, go) in enumerate(((a, b), (b, a))):  # then the other way round: the first one serves again
        silent, back = lab.stderr().count("has not answered for"), lab.stderr().count("answers again")
        os.kill(stop, signal.SIGSTOP)
        try:
            # it has missed its beats by now: the parent says so once it passes it over
            wait_until(lambda: lab.stderr().count("has not answered for") > silent, BEAT_TIMEOUT_S + 10)
            tabs = _tabs(lab.port, [f"127.0.9.{10 * k + j}" for j in range(4)])
            try:
                served = [t.has_session(30) for t in tabs]
            finally:
                os.kill(stop, signal.SIGCONT)
                _close(tabs)
            assert all(served), f"worker {stop} stopped: {served.count(False)} of 4 tabs handed to it"
        finally:
            os.kill(stop, signal.SIGCONT)
        wait_until(lambda: lab.stderr().count("answers again") > back, 10)  # it answers its beats again
    lines = lab.stderr()
    assert lines.count("has not answered for") >= 2 and lines.count("answers again") >= 2, lines[-2000:]


def test_workers_out_of_descriptors_say_it_in_a_line_and_serve_again(lab, clean):
    before = lab.stderr().count("out of file descriptors")
    socks = []
    try:
        # 2 x 256 descriptors, 128 of each the worker's reserve; 8 connections from each of 60
        # addresses (their limit), half a request each
        for k in range(60):
            for _ in range(CONNECTIONS):
                socks.append(B.half_request(lab.port, f"127.0.12.{k + 1}"))
        assert wait_until(lambda: lab.stderr().count("out of file descriptors") > before, 10), lab.stderr()[-2000:]
        probe = B.OpeningTab(lab.port, "127.0.13.1", open_timeout=15)  # while they are held: dropped or waiting
        time.sleep(2.0)
    finally:
        for s in socks:
            s.close()
    probe.close()
    assert wait_until(lambda: _descriptors_back(lab.workers), 30), [_open_fds(w) for w in lab.workers]
    _served_after(lab, "127.0.13.2")
    lines = [line for line in lab.stderr().splitlines() if "out of file descriptors" in line]
    assert len(lines) - before <= 2, lines  # one a minute in each worker at most


def _open_fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def _descriptors_back(pids) -> bool:
    """The processes hold fewer descriptors than their limit less the reserve again (while
    they do not, a new connection is answered 503: the lab's own work keeps its descriptors)."""
    from uotcs_lab.server.connections import DESCRIPTOR_RESERVE

    return all(_open_fds(pid) < NOFILE - DESCRIPTOR_RESERVE for pid in pids)


def _served_after(lab, source: str) -> None:
    """A tab from ``source`` gets its session (within a minute: a loaded machine), or the
    failure says what it got and what the lab said."""
    tab = B.TabFrom(lab.port, source, open_timeout=60)
    try:
        assert tab.has_session(60), (tab.state(), lab.stderr()[-2000:])
    finally:
        tab.close()


# --------------------------------------------------------------------------- item 8: deaths
def test_a_killed_worker_is_reaped_and_said_with_its_signal(lab, clean):
    victim = lab.workers[1]
    os.kill(victim, signal.SIGKILL)
    assert wait_until(lambda: not os.path.exists(f"/proc/{victim}"), 10), B._state(victim)  # reaped: no zombie
    assert wait_until(lambda: re.search(r"worker \d stopped \(killed by SIGKILL\)", lab.stderr()), 10), lab.stderr()[
        -1000:
    ]
    assert B.served(lab.port, "127.0.8.7", timeout=30)  # the other serves on


def test_a_killed_parents_workers_exit_quietly_and_remove_its_folder(lab, clean):
    survivor = lab.workers[0]
    assert [p.name for p in lab.tmp.iterdir()], "the hub's folder is where TMPDIR says"
    tab = B.TabFrom(lab.port, "127.0.8.8")
    try:
        assert tab.has_session(30)  # a tab open when it happens: its close goes to the gone hub
        os.kill(lab.pid, signal.SIGKILL)
        assert wait_until(lambda: lab.exit_of(survivor) is not None, 20), lab.exits()
    finally:
        tab.close()
    assert lab.exit_of(survivor) == 0 and lab.exit_of(lab.pid) == -signal.SIGKILL
    assert list(lab.tmp.iterdir()) == []  # the hub's folder and socket removed
    err = lab.stderr()
    assert "Traceback" not in err and "the parent process is gone" in err, err[-3000:]


# --------------------------------------------------------------------------- out of descriptors
def test_out_of_descriptors_is_one_line_and_the_lab_serves_again():
    lab = B.Lab(max_sessions=4, nofile=256, extra=("--max-connections-per-address", "64"))
    socks = []
    try:
        # 240 connections that send half a request, from 4 addresses: 256 descriptors, 128 of them
        # the lab's reserve, and a backlog of 100 (connecting never waits)
        for k in range(4):
            for _ in range(60):
                socks.append(B.half_request(lab.port, f"127.0.10.{k + 1}"))
        assert wait_until(lambda: "out of file descriptors" in lab.stderr(), 10), lab.stderr()[-2000:]
        time.sleep(2.5)  # asyncio tries its accepts again every second meanwhile
        for s in socks:
            s.close()
        socks = []
        assert wait_until(lambda: _descriptors_back([lab.proc.pid]), 30), _open_fds(lab.proc.pid)
        _served_after(lab, "127.0.10.99")
        err = lab.stderr()
        assert "Traceback" not in err and err.count("out of file descriptors") == 1, err[-3000:]
        assert len(err.splitlines()) <= 3, err[-3000:]
    finally:
        for s in socks:
            s.close()
        lab.stop()


# --------------------------------------------------------------------------- the parts
def test_the_timeouts_are_the_labs():
    from uotcs_lab.server import connections, workers

    assert (
        connections.HANDSHAKE_TIMEOUT_S,
        connections.PING_INTERVAL_S,
        connections.PONG_TIMEOUT_S,
        workers.BEAT_TIMEOUT_S,
    ) == (HANDSHAKE_TIMEOUT_S, PING_INTERVAL_S, PONG_TIMEOUT_S, BEAT_TIMEOUT_S)


def test_a_tab_closing_while_a_place_frees_for_it_leaves_no_place_taken(raw_tab):
    """A queued tab's close and another tab's close that admits it, interleaved at every
    point where the closing tab's thread lets go of the lab's lock (issue 29: a place that
    stayed taken after a mass close)."""
    from uotcs_lab.main import Lab
    from _labtools import markdowns, open_session

    lab = Lab("127.0.0.1", 0, warm=False, max_sessions=1)
    try:
        open_session(lab, raw_tab)
        queued = raw_tab(lab.port)
        assert wait_until(lambda: markdowns(queued, "number **1** in the queue"))
        clients = lab.server.get_clients()
        holder = next(c for cid, c in clients.items() if cid in lab.sessions)
        waiter = next(c for cid, c in clients.items() if cid not in lab.sessions)

        class Preempting:
            """The lab's lock; the first time the waiter's close lets go of it, the holder
            closes (in that gap: it frees the place, and the lab admits whoever still queues)."""

            def __init__(self, inner):
                self.inner, self.fire = inner, True

            def __enter__(self):
                self.inner.acquire()

            def __exit__(self, *exc):
                self.inner.release()
                if self.fire and threading.current_thread().name == "waiter":
                    self.fire = False
                    lab._disconnect(holder)

        lab._lock = Preempting(lab._lock)
        closing = threading.Thread(target=lab._disconnect, args=(waiter,), name="waiter")
        closing.start()
        closing.join(30)
        lab._lock = lab._lock.inner
        status = lab.hub.status()
        assert (status["sessions"], status["queued"]) == (0, 0) and not lab.sessions, (status, lab.sessions)
    finally:
        lab.stop()


def test_places_per_address_in_the_hub():
    from uotcs_lab.server.class_hub import ClassHub, INSTRUCTOR_PLACES

    hub = ClassHub(4, per_address=2)
    assert hub.claim(0, "a") and hub.claim(1, "a") and not hub.claim(0, "a")  # its share, over both workers
    ta = hub.enqueue(0, "a")
    assert hub.claim(1, "b")  # a's ticket waits for its own address, not in b's way
    assert hub.waiting([ta]) == [(1, True)]  # places are free: it waits for its address
    tb = hub.enqueue(1, "b")
    assert hub.admit_first([tb]) == tb and hub.status()["per_address"] == {"a": 2, "b": 2}  # a's ticket first, but held
    assert hub.admit_first([ta]) is None and hub.waiting([ta]) == [(1, False)]  # now it waits for the full lab
    hub.release(0, "a")
    assert hub.admit_first([ta]) == ta and hub.status()["per_address"] == {"a": 2, "b": 2}
    assert all(hub.claim_instructor(0, "a") for _ in range(INSTRUCTOR_PLACES))  # the token is not held back
    assert hub.status()["per_address"]["a"] == 2 + INSTRUCTOR_PLACES
    hub.forget(1)
    assert hub.status()["per_address"] == {"a": 2 + INSTRUCTOR_PLACES - 1}  # worker 1 held one of a's, both of b's


def test_a_hub_link_turns_to_its_own_hub_only_once_the_parent_is_gone():
    from uotcs_lab.server.class_hub import HubLink

    class Gone:
        def claim(self, worker, address=None):
            raise EOFError("the parent closed the connection")

    alive = HubLink(Gone(), 3, wait=0.2)  # this process's parent is alive: the error is raised
    with pytest.raises(EOFError):
        alive.claim(0, "a")
    orphan = HubLink(Gone(), 3, parent=os.getppid() + 100_000)  # as if given another parent since
    assert orphan.claim(0, "a") is True and orphan.detached  # on a hub of its own, quietly
    assert orphan.status()["sessions"] == 1


def test_connections_per_address_are_counted_and_ipv6_counts_its_64():
    from uotcs_lab.server.connections import AddressCounter, address_key

    logged = []

    class Log:
        def warning(self, msg, *args):
            logged.append(msg % args)

    now = [0.0]
    counter = AddressCounter(4, log=Log(), clock=lambda: now[0])
    assert all(counter.admit(f"2001:db8:1:2::{k}") for k in range(4))
    assert not counter.admit("2001:db8:1:2:ffff::9")  # the same /64: one machine's block
    assert counter.admit("2001:db8:1:3::1") and counter.admit("::ffff:10.0.0.1")
    assert address_key("::ffff:10.0.0.1") == "10.0.0.1" and counter.open("10.0.0.1") == 1
    for _ in range(50):
        counter.admit("2001:db8:1:2::7")
    assert len(logged) == 1 and "2001:db8:1:2::/64" in logged[0]  # one line a minute
    now[0] = 61.0
    assert not counter.admit("2001:db8:1:2::7") and "(50 more refused since the last line)" in logged[1]
    counter.release("2001:db8:1:2::0")
    assert counter.admit("2001:db8:1:2::8")
    with pytest.raises(ValueError, match="allowed 4 to 65536"):
        AddressCounter(2)


def test_the_limits_are_options_with_defaults_that_fit_a_class_behind_one_address(capsys):
    from uotcs_lab.command_line import parse_args

    one, two = parse_args([]), parse_args(["--workers", "2"])
    assert (one.max_sessions_per_address, one.max_connections_per_address) == (25, 100)  # every place; 4 a place
    assert (two.max_sessions_per_address, two.max_connections_per_address) == (50, 200)
    assert parse_args(["--max-sessions", "4"]).max_connections_per_address == 64  # the floor
    set_ = parse_args(["--max-sessions-per-address", "2", "--max-connections-per-address", "16"])
    assert (set_.max_sessions_per_address, set_.max_connections_per_address) == (2, 16)
    for option, bad, why in (
        ("--max-sessions-per-address", "0", "0 is out of range; allowed 1 to 500"),
        ("--max-connections-per-address", "3", "3 is out of range; allowed 4 to 65536"),
        ("--max-connections-per-address", "many", "'many' is not a whole number"),
    ):
        with pytest.raises(SystemExit) as info:
            parse_args([option, bad])
        assert info.value.code == 2 and why in capsys.readouterr().err
    helped = subprocess.run(
        [sys.executable, "-m", "uotcs_lab.main", "--help"], capture_output=True, text=True, timeout=60, cwd=ROOT
    ).stdout
    assert "JupyterHub (whose proxy connects from 127.0.0.1)" in " ".join(helped.split())


def test_a_refused_connection_is_answered_in_one_line_before_it_is_closed():
    from uotcs_lab.server.connections import refusal_response

    head, _, body = refusal_response(8).partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 503 ") and b"Content-Length: %d" % len(body) in head
    assert body.count(b"\n") == 1 and b"allows 8 at once from one address" in body
