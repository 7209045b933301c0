"""``uotcs-lab --workers N``: several lab processes behind one port that are one class.

The hub (``app.class_hub``) on its own; two labs in this process sharing one hub, as
two workers do (places, queue, the instructor's actions and the class overview span
both); and the real thing, a ``WorkerPool`` with two worker processes on one port.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import urllib.request

import pytest

from uotcs_lab.server.class_hub import ClassHub, connect_hub, serve_hub
from uotcs_lab.classroom.overview import Row
from uotcs_lab.classroom.instructor import ADDRESS_ATTEMPTS, MAX_ATTEMPTS
from uotcs_lab.main import DEFAULT_MAX_SESSIONS, Lab, parse_args
from _labtools import markdowns, notified, open_session, wait_until

TOKEN = "a-token-for-the-worker-tests"


# --------------------------------------------------------------------------- the hub
def test_places_span_the_workers_and_the_queue_is_first_come_first_served():
    hub = ClassHub(3)
    assert hub.claim(0) and hub.claim(1) and hub.claim(1)
    assert not hub.claim(0)  # three places in all, whichever worker asks
    t1, t2 = hub.enqueue(1), hub.enqueue(0)
    assert hub.positions([t2, t1]) == [2, 1]
    hub.release(0)
    assert not hub.claim(0)  # a free place, but tabs queue: they come first
    assert not hub.admit(t2)  # not first in the queue
    assert hub.admit(t1) and hub.positions([t1, t2]) == [0, 1]
    assert hub.status() == {
        "sessions": 3,
        "per_worker": {0: 0, 1: 3},
        "per_address": {None: 3},
        "queued": 1,
        "turned_away": 2,
        "max_sessions": 3,
        "per_address_limit": 3,
    }
    hub.leave(t2)
    hub.forget(1)  # worker 1 stopped: its places go back
    assert hub.status()["sessions"] == 0 and hub.claim(0)


def test_a_workers_actions_and_rows_reach_the_others_not_itself():
    hub = ClassHub(10)
    hub.post(0, ("broadcast", "hello"))
    hub.post(1, ("control", "thrust", "locked"))
    seq, actions = hub.actions(0, 0)
    assert seq == 2 and actions == [("control", "thrust", "locked")]
    assert hub.actions(0, seq) == (2, [])
    hub.publish(0, [Row("tab 0.0", None)], 1)
    hub.publish(1, [Row("tab 1.0", None), Row("tab 1.1", None)], 3)
    assert hub.others(0) == ([Row("tab 1.0", None), Row("tab 1.1", None)], 3)
    assert hub.others(1) == ([Row("tab 0.0", None)], 1)


def test_the_hub_serves_its_methods_to_other_processes(tmp_path):
    hub = ClassHub(2)
    _manager, authkey, _thread = serve_hub(hub, str(tmp_path / "hub"))
    code = (
        "import sys; from uotcs_lab.server.class_hub import connect_hub; "
        f"h = connect_hub({str(tmp_path / 'hub')!r}, bytes.fromhex(sys.argv[1])); "
        "print(h.claim(7), h.claim(7), h.claim(7), h.status()['per_worker'])"
    )
    out = subprocess.run([sys.executable, "-c", code, authkey.hex()], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["True", "True", "False", "{7:", "2}"], out.stderr
    assert hub.status()["sessions"] == 2
    bad = subprocess.run([sys.executable, "-c", code, (b"x" * 32).hex()], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "AuthenticationError" in bad.stderr  # the authkey is the door
    assert connect_hub(str(tmp_path / "hub"), authkey).status()["sessions"] == 2


# --------------------------------------------------------------------------- two labs, one hub
@pytest.fixture
def two_labs():
    hub = ClassHub(2)
    labs = [Lab("127.0.0.1", 0, warm=False, instructor_token=TOKEN, hub=hub, worker=w) for w in (0, 1)]
    yield hub, labs
    for lab in labs:
        lab.stop()


def test_two_labs_sharing_a_hub_are_one_class(two_labs, raw_tab):
    hub, (a, b) = two_labs
    tab_a, sa = open_session(a, raw_tab)
    tab_b, sb = open_session(b, raw_tab)
    assert hub.status()["per_worker"] == {0: 1, 1: 1}
    late = raw_tab(a.port)  # two places in all: the third tab queues, in whichever process
    assert wait_until(lambda: markdowns(late, "number **1** in the queue"))
    assert a.turned_away == b.turned_away == 1

    assert a.desk.check_token(sa, TOKEN)
    a.desk.broadcast(sa, "look at the pitch now")  # in a; b's tab gets it at b's next beat
    assert notified(tab_b, "look at the pitch now")["props"]["title"] == "Message from your instructor"
    a.desk.set_control(sa, "thrust", "locked")
    assert wait_until(lambda: b.desk.overrides_now() == {"thrust": "locked"}, 5)
    assert wait_until(lambda: [r.tab for r in a.desk.class_rows(sa)] == ["tab 0.0", "tab 1.0"], 5)
    assert "2 session(s) connected" in a.desk.count_text()

    tab_b.close()  # a place frees in b: a's queued tab takes it at a's next beat
    late.widget_uuid("elevation setpoint (deg)")
    assert wait_until(lambda: hub.status()["per_worker"] == {0: 2, 1: 0}, 5)
    assert wait_until(lambda: [r.tab[:6] for r in a.desk.class_rows(sa)] == ["tab 0.", "tab 0."], 5)  # b's row gone


def test_wrong_tokens_are_counted_once_for_all_the_workers(two_labs, raw_tab):
    _hub, (a, b) = two_labs
    _tab_a, sa = open_session(a, raw_tab)
    _tab_b, sb = open_session(b, raw_tab)
    for _ in range(3):
        assert not a.desk.check_token(sa, "x" * 20)
    # both tabs come from 127.0.0.1: the address's record is one, whichever process; each tab has its own
    assert a.desk.attempts_left(sa) == MAX_ATTEMPTS - 3 and b.desk.attempts_left(sb) == MAX_ATTEMPTS
    assert a.desk.address_attempts_left(sa) == b.desk.address_attempts_left(sb) == ADDRESS_ATTEMPTS - 3


# --------------------------------------------------------------------------- the real processes
def test_worker_processes_share_one_port_evenly_and_stop_with_their_parent(raw_tab):
    from uotcs_lab.server.workers import WorkerPool

    pool = WorkerPool(
        ["--max-sessions", "3", "--lighting", "plain"], "127.0.0.1", 0, workers=2, max_sessions=3, token=TOKEN
    )
    try:
        assert pool.wait_ready(120)
        pool.start()
        with urllib.request.urlopen(f"http://127.0.0.1:{pool.port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        tabs = [raw_tab(pool.port) for _ in range(3)]
        for t in tabs:
            t.widget_uuid("elevation setpoint (deg)", timeout=30)  # each its own session
        per = pool.hub.status()["per_worker"]
        assert sorted(per.values()) == [1, 2], per  # handed to the worker with fewer open connections
        fourth = raw_tab(pool.port)
        assert wait_until(lambda: markdowns(fourth, "number **1** in the queue"), 10)
        tabs[0].close()
        fourth.widget_uuid("elevation setpoint (deg)", timeout=10)  # admitted by itself
        assert wait_until(lambda: pool.hub.status()["sessions"] == 3 and pool.hub.status()["queued"] == 0, 5)
    finally:
        procs = [w.proc for w in pool.workers]
        pool.stop()
    assert all(p.poll() is not None for p in procs)


def test_workers_is_checked_on_the_command_line(capsys):
    assert (parse_args([]).workers, parse_args([]).max_sessions) == (1, DEFAULT_MAX_SESSIONS)
    two = parse_args(["--workers", "2"])
    assert (two.workers, two.max_sessions) == (2, 2 * DEFAULT_MAX_SESSIONS)  # places per worker
    assert parse_args(["--workers", "2", "--max-sessions", "60"]).max_sessions == 60
    for bad, why in (("0", "0 is out of range; allowed 1 to 16"), ("two", "'two' is not a whole number")):
        with pytest.raises(SystemExit) as info:
            parse_args(["--workers", bad])
        assert info.value.code == 2 and why in capsys.readouterr().err


def test_uotcs_lab_with_workers_prints_ready_and_serves(tmp_path):
    workers: list[int] = []
    proc = subprocess.Popen(
        [
            sys.executable,
            "-u",
            "-m",
            "uotcs_lab.main",
            "--port",
            "0",
            "--workers",
            "2",
            "--instructor-token",
            TOKEN,
            "--lighting",
            "plain",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lines = []
        t0 = time.monotonic()
        while not any(line.startswith("Instructor token:") for line in lines) and time.monotonic() - t0 < 120:
            line = proc.stdout.readline()
            assert line, f"uotcs-lab exited: {proc.stderr.read()}"
            lines.append(line)
        ready = next(line for line in lines if line.startswith("UOTCS Lab ready"))
        assert (
            "starting 2 worker processes" in lines[1]
            and "in 2 worker processes" in ready
            and f"Instructor token: {TOKEN}" in lines[-1]
        )
        url = ready.split("open ", 1)[1].split()[0]
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        workers = _children(proc.pid)
        assert len(workers) == 2
    finally:
        proc.terminate()  # SIGTERM: stopped as Ctrl+C stops it, the workers with it
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0 and "uotcs-lab: stopping" in out, err
    assert wait_until(lambda: not any(os.path.exists(f"/proc/{pid}") for pid in workers), 10)


def _children(pid: int) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        found.append(int(entry))
            except (OSError, IndexError, ValueError):
                pass
    return found


def test_a_tab_that_closed_before_it_was_queued_leaves_no_ticket_behind(raw_tab, monkeypatch):
    from uotcs_lab import viser_compat

    lab = Lab("127.0.0.1", 0, warm=False, max_sessions=1)
    try:
        first, _ = open_session(lab, raw_tab)
        real = viser_compat.client_is_connected
        monkeypatch.setattr(viser_compat, "client_is_connected", lambda client: False)  # gone meanwhile
        raw_tab(lab.port)
        assert wait_until(lambda: lab.turned_away == 1)
        monkeypatch.setattr(viser_compat, "client_is_connected", real)
        assert lab.hub.status()["queued"] == 0  # no ticket that nobody holds
        first.close()
        assert wait_until(lambda: not lab.sessions)
        open_session(lab, raw_tab)  # the next tab gets the place (a ghost ticket would stand first for ever)
    finally:
        lab.stop()


def test_a_tab_that_closed_before_its_place_was_taken_gives_the_place_back(raw_tab, monkeypatch):
    from uotcs_lab import viser_compat

    lab = Lab("127.0.0.1", 0, warm=False, max_sessions=1)
    try:
        real = viser_compat.client_is_connected
        monkeypatch.setattr(viser_compat, "client_is_connected", lambda client: False)  # gone meanwhile
        raw_tab(lab.port)
        assert wait_until(lambda: len(lab.server.get_clients()) == 1)
        time.sleep(0.3)
        monkeypatch.setattr(viser_compat, "client_is_connected", real)
        assert lab.hub.status()["sessions"] == 0 and not lab.sessions and not lab.loop.sessions()
        open_session(lab, raw_tab)  # the one place is free for the next tab
    finally:
        lab.stop()
