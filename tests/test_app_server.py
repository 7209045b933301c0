"""The lab's server without a browser: raw websocket tabs (tests/conftest.py) against a
real ``Lab`` on a free loopback port -- capacity limit, share refusal, per-tab
isolation through the GUI messages, the command line, and one real ``uotcs-lab``
process that says "ready" only when it serves its page. (The viser internals and their
fallback: test_viser_compat.py; the first start and its messages: test_first_start.py.)"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from uotcs_lab import viser_compat
from uotcs_lab.main import FULL_MESSAGE, Lab, is_loopback, parse_args
from _labtools import wait_until as _wait

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def lab_options():
    return {"max_sessions": 2}


@pytest.fixture(autouse=True)
def _no_tabs_left(no_tabs_left):
    """Every test starts with the tabs of the previous one gone (places are limited)."""


from _labtools import markdowns  # noqa: E402  (new or updated markdown)


def _markdown(tab, text):
    return tab.wait_for(lambda m: m.get("type") == "GuiMarkdownMessage" and text in viser_compat.wire_markdown(m))


def test_tabs_get_isolated_sessions_and_the_third_is_turned_away(lab, raw_tab):
    a, b = raw_tab(lab.port), raw_tab(lab.port)
    assert _wait(lambda: len([s for s in lab.sessions.values() if s is not None and s.view]) == 2)
    sa, sb = (lab.sessions[c] for c in sorted(lab.sessions))
    uuid_a = a.widget_uuid("elevation setpoint (deg)")
    uuid_b = b.widget_uuid("elevation setpoint (deg)")
    assert uuid_a != uuid_b  # each tab its own widgets (client.gui)
    a.set_widget(uuid_a, 10.0)
    assert _wait(lambda: math.isclose(math.degrees(sa.inputs.snapshot().ref[1]), 10.0))
    time.sleep(0.2)
    assert not math.isclose(math.degrees(sb.inputs.snapshot().ref[1]), 10.0)
    b.set_widget(uuid_a, 30.0)  # tab b using tab a's widget id: nothing happens
    time.sleep(0.3)
    assert math.isclose(math.degrees(sa.inputs.snapshot().ref[1]), 10.0) and not math.isclose(
        math.degrees(sb.inputs.snapshot().ref[1]), 30.0
    )

    c = raw_tab(lab.port)
    _markdown(c, "The lab is full")
    assert _wait(lambda: markdowns(c, "number **1** in the queue"))
    d = raw_tab(lab.port)
    assert _wait(lambda: markdowns(d, "number **2** in the queue"))
    assert len(lab.sessions) == 2 and lab.turned_away >= 2
    a.close()  # a place frees: the first in the queue gets it by itself, no reload
    c.widget_uuid("elevation setpoint (deg)")
    assert _wait(lambda: markdowns(d, "number **1** in the queue"))  # ... and the next moves up
    c.close()
    d.widget_uuid("elevation setpoint (deg)")
    assert _wait(lambda: len(lab.sessions) == 2 and all(v is not None for v in lab.sessions.values()))


def test_out_of_range_value_from_a_tab_is_refused_with_a_notification(lab, raw_tab):
    tab = raw_tab(lab.port)
    uuid = tab.widget_uuid("speed (x real time)")
    session = _session_of_newest(lab)
    tab.set_widget(uuid, 50.0)  # a doctored message: the slider itself stops at 4
    note = tab.wait_for(lambda m: m.get("type") == "NotificationShowMessage" and "speed" in m["props"]["body"])
    assert "allowed 0.25 to 4" in note["props"]["body"]
    assert session.inputs.snapshot().speed == 1.0


def _session_of_newest(lab):
    assert _wait(lambda: lab.sessions and lab.sessions[max(lab.sessions)] is not None)
    return lab.sessions[max(lab.sessions)]


def test_share_requests_are_refused(lab, raw_tab):
    tab = raw_tab(lab.port)
    tab.widget_uuid("elevation setpoint (deg)")
    theme = tab.wait_for(lambda m: m.get("type") == "ThemeConfigurationMessage")
    assert theme["show_share_button"] is False
    tab.send({"type": "ShareUrlRequest"})
    tab.wait_for(lambda m: m.get("type") == "NotificationShowMessage" and "Sharing is disabled" in m["props"]["title"])
    assert viser_compat.share_tunnel_open(lab.server) is False
    assert lab.server.request_share_url() is None


def test_full_message_is_friendly():
    assert "full" in FULL_MESSAGE and "{n}" in FULL_MESSAGE and "{k}" in FULL_MESSAGE
    assert "by itself" in FULL_MESSAGE  # it says when to retry: never, the page does


def test_command_line_defaults_to_loopback():
    args = parse_args([])
    assert (args.host, args.port, args.max_sessions, args.lesson) == ("127.0.0.1", 8080, 25, None)
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")


def test_a_lesson_sets_every_new_session(raw_tab):
    from uotcs_core.experiments.lessons import load_lesson

    lesson = parse_args(["--lesson", "fig11"]).lesson
    assert lesson.name == load_lesson("fig11").name
    lab = Lab("127.0.0.1", 0, max_sessions=1, lesson=lesson)
    try:
        tab = raw_tab(lab.port)
        tab.widget_uuid("show a ghost helicopter")
        assert _wait(lambda: lab.sessions and next(iter(lab.sessions.values())) is not None)
        s = next(iter(lab.sessions.values()))
        assert _wait(lambda: s.run.ghost is not None)  # made by the loop's next tick
        assert s.inputs.snapshot().lesson is lesson and s.inputs.snapshot().compare_on
        assert s.inputs.snapshot().params == lesson.params and s.inputs.snapshot().config == lesson.controller
        # the loop plays the schedule: fig. 11's one step (at t = 0) to level
        assert _wait(lambda: math.isclose(s.inputs.snapshot().ref[1], lesson.setpoints(1)[1], abs_tol=1e-12))
        assert s.view.ghost_scene is not None
    finally:
        lab.stop()


def _environment_maps(tab) -> list[dict]:
    tab.widget_uuid("show a ghost helicopter")  # the session is built: the scene's settings came first
    return [m for m in list(tab.messages) if m.get("type") == "EnvironmentMapMessage"]


def test_plain_lighting_drops_the_environment_map_for_every_tab(lab, raw_tab):
    assert parse_args([]).lighting == "full" and parse_args(["--lighting", "plain"]).lighting == "plain"
    assert _environment_maps(raw_tab(lab.port)) == []  # full: viser's default map, nothing sent
    plain = Lab("127.0.0.1", 0, max_sessions=1, lighting="plain", warm=False)
    try:
        (sent,) = _environment_maps(raw_tab(plain.port))
        assert sent["hdri_data"] is None
    finally:
        plain.stop()
    with pytest.raises(ValueError, match="lighting 'dark' is not one of full, plain"):
        Lab("127.0.0.1", 0, lighting="dark", warm=False)


def test_the_environment_sets_the_default_lighting(monkeypatch, capsys):
    monkeypatch.setenv("UOTCS_LAB_LIGHTING", "plain")  # what a hub's administrator sets
    assert parse_args([]).lighting == "plain"
    assert parse_args(["--lighting", "full"]).lighting == "full"  # the flag wins
    monkeypatch.setenv("UOTCS_LAB_LIGHTING", "dim")
    with pytest.raises(SystemExit) as stop:
        parse_args([])
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "uotcs-lab: error: UOTCS_LAB_LIGHTING='dim' is not allowed; allowed: full or plain"
    ]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--max-sessions", "0"], "out of range"),
        (["--lighting", "dark"], "invalid choice: 'dark'"),
        (["--port", "70000"], "out of range"),
        (["--lesson", "no-such-lesson"], "unknown lesson"),
    ],
)
def test_command_line_errors_name_the_problem(argv, message, capsys):
    with pytest.raises(SystemExit):
        parse_args(argv)
    assert message in capsys.readouterr().err


def test_uotcs_lab_says_ready_only_when_its_page_is_served():
    """The one real process: its lines, in order, until "ready"; then the page it names
    answers. (How long this takes is measured in benchmarks/, not asserted here.)"""
    import re
    import urllib.request

    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "uotcs_lab.main", "--port", "0", "--host", "0.0.0.0", "--lesson", "fig11"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = []
    try:
        while not lines or "ready" not in lines[-1]:
            line = proc.stdout.readline()
            assert line, f"uotcs-lab exited before it was ready: {lines}"
            lines.append(line)
        lines.append(proc.stdout.readline())  # the token follows "ready"
        url = re.search(r"open (http://\S+/)", lines[-2]).group(1)
        opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
        with opener.open(url, timeout=10) as reply:
            assert reply.status == 200 and b"<html" in reply.read(4096).lower()
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert lines[0].startswith("uotcs-lab: starting the server") and "fig11" in lines[0]
    assert all("preparing" in line for line in lines[1:-2])  # a cold numba cache adds this line
    assert url.startswith("http://127.0.0.1:") and not url.endswith(":0/")
    assert "lesson fig11" in lines[-2] and "Instructor token: " in lines[-1]
    assert "NO login" in err  # a non-loopback bind warns
    assert "Traceback" not in err
