"""The first start says what it does: a line at once, "preparing the simulator" while
the kernels compile (a cold numba cache, simulated here by a slow warm-up), "ready" only
once the page is served; a tab opened meanwhile shows a notice and gets its session by
itself. Bad hosts and lesson folders fail at once with one line and status 2.

In-process (``main(argv)`` with Ctrl+C simulated); the one real process is in
test_app_server.py."""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest

import uotcs_lab.main as lab_main
from uotcs_lab.main import PREPARING_MESSAGE, Lab, main, parse_args
from uotcs_lab.viser_compat import wire_markdown
from _labtools import wait_until as _wait

NOTICE = "Preparing the simulator, first run only — this page starts by itself in a few seconds"
MY_LESSON = 'title = "My own lesson"\n[controls]\nlocked = ["noise"]\n'


def _interrupt():
    raise KeyboardInterrupt  # what Ctrl+C does to the serving loop


@pytest.fixture
def cold(monkeypatch):
    """A warm-up that lasts until the test opens the gate: numba compiling, as on a
    first run (the tests never wait on a clock for it)."""
    gate = threading.Event()
    monkeypatch.setattr(lab_main, "warm_up", lambda dt: gate.wait(60) and 0.0)
    yield gate
    gate.set()


def _notice(tab):
    return tab.wait_for(lambda m: m.get("type") == "GuiMarkdownMessage" and NOTICE in wire_markdown(m))


# --------------------------------------------------------------------------- tabs while preparing
def test_a_tab_opened_while_preparing_sees_the_notice_then_its_session(cold, raw_tab):
    assert NOTICE in PREPARING_MESSAGE
    lab = Lab("127.0.0.1", 0, max_sessions=2)
    try:
        tab = raw_tab(lab.port)
        notice = _notice(tab)
        assert not lab.ready.is_set() and list(lab.sessions.values()) == [None]  # its place is held
        assert not [m for m in list(tab.messages) if m.get("props", {}).get("label") == "pitch setpoint (deg)"]
        cold.set()  # the kernels are ready
        pitch = tab.widget_uuid("pitch setpoint (deg)")  # built by itself, no reload
        tab.wait_for(lambda m: m.get("type") == "GuiRemoveMessage" and m["uuid"] == notice["uuid"])
        assert lab.ready.is_set() and _wait(lambda: len(lab.live_sessions()) == 1)
        s = lab.live_sessions()[0]
        assert _wait(lambda: s.run.k > 0)  # the loop runs it
        tab.set_widget(pitch, -3.0)
        assert _wait(lambda: math.isclose(math.degrees(s.inputs.snapshot().ref[2]), -3.0))
    finally:
        lab.stop()


def test_a_tab_closed_while_preparing_gets_no_session(cold, raw_tab):
    lab = Lab("127.0.0.1", 0, max_sessions=1)
    try:
        tab = raw_tab(lab.port)
        _notice(tab)
        tab.close()
        assert _wait(lambda: not lab.sessions)  # the place comes free at once
        cold.set()
        assert lab.ready.wait(30)
        other = raw_tab(lab.port)  # after it, tabs get their session straight away
        other.widget_uuid("pitch setpoint (deg)")
        assert not [
            m for m in list(other.messages) if m.get("type") == "GuiMarkdownMessage" and NOTICE in wire_markdown(m)
        ]
        assert _wait(lambda: len(lab.live_sessions()) == 1)
    finally:
        lab.stop()


def test_a_lab_stopped_while_preparing_starts_no_loop(cold):
    lab = Lab("127.0.0.1", 0, max_sessions=1)
    lab.stop()
    cold.set()
    lab.warm_thread.join(10)
    assert not lab.warm_thread.is_alive() and not lab.ready.is_set() and lab.loop._thread is None


# --------------------------------------------------------------------------- the terminal
def test_the_terminal_says_starting_preparing_then_ready(monkeypatch, capsys):
    monkeypatch.setattr(lab_main, "warm_up", lambda dt: time.sleep(1.5) or 1.5)  # a cold numba cache
    monkeypatch.setattr(lab_main, "_serve_until_interrupted", _interrupt)
    served = []
    from uotcs_lab.server import startup

    real = startup.page_served
    monkeypatch.setattr(startup, "page_served", lambda url: served.append(url) or real(url))
    assert main(["--port", "0", "--lesson", "fig11"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("uotcs-lab: starting the server on 127.0.0.1") and "fig11" in lines[0]
    assert lines[1] == "uotcs-lab: preparing the simulator (compiling its kernels, first run only) …"
    assert lines[2].startswith("UOTCS Lab ready in ") and "lesson fig11" in lines[2]
    port = int(lines[2].split("http://127.0.0.1:")[1].split("/")[0])
    assert served == [f"http://127.0.0.1:{port}/"]  # fetched before "ready" was printed
    assert lines[3].startswith("Instructor token: ") and "uotcs-lab: stopping" in lines


def test_a_warm_start_says_no_preparing(monkeypatch, capsys):
    monkeypatch.setattr(lab_main, "warm_up", lambda dt: 0.0)
    monkeypatch.setattr(lab_main, "_serve_until_interrupted", _interrupt)
    assert main(["--port", "0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("uotcs-lab: starting") and lines[1].startswith("UOTCS Lab ready in ")


def test_no_ready_without_the_page(monkeypatch, capsys):
    from uotcs_lab.server import startup

    monkeypatch.setattr(startup, "page_served", lambda url: False)
    monkeypatch.setattr(lab_main, "_serve_until_interrupted", _interrupt)
    assert main(["--port", "0"]) == 1
    captured = capsys.readouterr()
    assert "ready" not in captured.out
    assert "does not answer at http://127.0.0.1:" in captured.err and "Traceback" not in captured.err


def test_a_taken_port_prints_the_port_bound(monkeypatch, capsys):
    monkeypatch.setattr(lab_main, "_serve_until_interrupted", _interrupt)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["--port", str(port)]) == 0
    out = capsys.readouterr().out
    bound = int(out.split("UOTCS Lab ready")[1].split("http://127.0.0.1:")[1].split("/")[0])
    assert bound != port and f"port {port} is taken; using {bound}" in out


# --------------------------------------------------------------------------- bad values
@pytest.mark.parametrize("host", ["not.a.host", "192.0.2.1"])  # unresolvable; no interface has it
def test_a_host_that_cannot_be_served_is_one_line_and_status_2(host, capsys):
    with pytest.raises(SystemExit) as info:
        main(["--host", host, "--port", "0"])
    assert info.value.code == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "--host" in err[0] and host in err[0] and "allowed" in err[0]
    assert "Traceback" not in captured.err and "starting" not in captured.out


def test_other_command_line_errors_are_one_line_too(capsys):
    for argv in (["--port", "abc"], ["--max-sessions", "0"], ["--bogus"]):
        with pytest.raises(SystemExit) as info:
            parse_args(argv)
        assert info.value.code == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1, argv
    for argv, line in (
        (["--port", "abc"], "argument --port: 'abc' is not a whole number; allowed 0 to 65535"),
        (["--max-sessions", "2.5"], "argument --max-sessions: '2.5' is not a whole number; allowed 1 to 500"),
    ):
        with pytest.raises(SystemExit):
            parse_args(argv)
        assert line in capsys.readouterr().err, argv


def test_lessons_folder_feeds_lesson_and_picker(tmp_path, raw_tab, capsys):
    (tmp_path / "mine.toml").write_text(MY_LESSON, encoding="utf-8")
    args = parse_args(["--lessons", str(tmp_path), "--lesson", "mine"])
    assert args.lesson.title == "My own lesson" and args.lesson_dir == tmp_path
    with pytest.raises(SystemExit):
        parse_args(["--lessons", str(tmp_path), "--lesson", "fig11"])  # only the folder given is looked in
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown lesson" in err[0] and "mine" in err[0]
    lab = Lab("127.0.0.1", 0, max_sessions=1, lesson=args.lesson, lesson_dir=args.lesson_dir, warm=False)
    try:
        tab = raw_tab(lab.port)
        group = tab.wait_for(lambda m: m.get("props", {}).get("label") == "lesson group")
        picker = tab.wait_for(lambda m: m.get("props", {}).get("label") == "lesson")
        assert group["props"]["options"][0] == "Instructor's lessons"  # the folder's lessons come first
        assert list(picker["props"]["options"]) == ["My own lesson"]
        assert lab.desk.lesson_dir == tmp_path
    finally:
        lab.stop()


@pytest.mark.parametrize(
    "make", [lambda p: p / "missing", lambda p: (p / "file.toml").write_text("x") and p / "file.toml"]
)
def test_a_missing_lessons_folder_is_one_line_and_status_2(make, tmp_path, capsys):
    folder = make(tmp_path)
    with pytest.raises(SystemExit) as info:
        parse_args(["--lessons", str(folder)])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--lessons" in err[0] and str(folder) in err[0] and "allowed" in err[0]
