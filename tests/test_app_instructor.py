"""The instructor desk: the token (printed, constant-time compared, rate-limited, never
sent to a tab), tools that exist only in a tab that unlocked them, actions refused
without the flag, and push / lock / broadcast reaching every session."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import pytest

import uotcs_lab.classroom.instructor as instructor
from uotcs_lab.classroom.instructor import (
    ATTEMPT_WINDOW_S,
    BROADCAST_LABEL,
    LOCK_LABEL,
    MAX_ATTEMPTS,
    MAX_MESSAGE,
    PUSH_LABEL,
    TOKEN_FIELD,
    UNLOCK_LABEL,
    InstructorDesk,
    NotInstructor,
    check_token_format,
)
from uotcs_core.controls import CONTROL_LABELS
from uotcs_lab.live.limits import RefusedChange
from uotcs_lab.main import parse_args
from uotcs_lab.live.session import Session
from _labtools import notified, open_session
from _labtools import wait_until as _wait

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "class-token-for-tests-0123"


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def desk_with(sessions=(), clients=None, clock=None):
    return InstructorDesk(TOKEN, sessions=lambda: list(sessions), clients=lambda: clients or {}, clock=clock or Clock())


# --------------------------------------------------------------------------- token
def test_the_token_is_compared_with_hmac_compare_digest(monkeypatch):
    calls = []
    real = instructor.hmac.compare_digest

    def spy(a, b):
        calls.append((type(a), type(b)))
        return real(a, b)

    monkeypatch.setattr(instructor.hmac, "compare_digest", spy)
    desk, s = desk_with(), Session(0.002)
    assert not desk.check_token(s, "guess") and not s.instructor
    assert desk.check_token(s, TOKEN) and s.instructor
    assert calls == [(bytes, bytes)] * 2  # every comparison, right or wrong, goes through it


def test_wrong_tokens_are_limited_per_tab_and_the_limit_passes():
    clock = Clock()
    desk, s, other = desk_with(clock=clock), Session(0.002), Session(0.002)
    for _ in range(MAX_ATTEMPTS):
        assert not desk.check_token(s, "wrong")
    with pytest.raises(RefusedChange, match=r"too many wrong instructor tokens .* allowed again in 60 s"):
        desk.check_token(s, TOKEN)  # not even compared now
    assert not s.instructor and desk.check_token(other, TOKEN)  # per tab
    clock.now += ATTEMPT_WINDOW_S
    assert desk.check_token(s, TOKEN)


def test_odd_input_never_unlocks():
    desk, s = desk_with(), Session(0.002)
    for entered in ("", None, 42, TOKEN + " ", TOKEN[:-1], "é" * 30, TOKEN * 10):
        assert not desk.check_token(s, entered)
        desk.attempts.forget_tab(f"headless {id(s)}")  # a fresh record: the limit is not what this test is about
    assert not s.instructor


@pytest.mark.parametrize("token", ["short", "fifteen-chars15", "has a space in it", "x" * 200])
def test_a_bad_instructor_token_on_the_command_line_exits_2(token, capsys):
    with pytest.raises(SystemExit) as info:
        parse_args(["--instructor-token", token])
    assert info.value.code == 2 and "16 to 128 characters" in capsys.readouterr().err
    with pytest.raises(ValueError):
        check_token_format(token)


def test_uotcs_lab_prints_a_fresh_token_or_the_given_one():
    for extra, want in (([], None), (["--instructor-token", TOKEN], TOKEN)):
        proc = subprocess.Popen(
            [sys.executable, "-u", "-m", "uotcs_lab.main", "--port", "0", *extra],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            line = ""
            while not line.startswith("Instructor token:"):
                line = proc.stdout.readline()
                assert line, "uotcs-lab exited before printing the token"
        finally:
            proc.terminate()
            proc.communicate(timeout=10)
        token = line.split()[2]
        assert token == want if want else len(token) == 22  # secrets.token_urlsafe(16)


# --------------------------------------------------------------------------- refused without the flag
def test_every_action_is_refused_without_the_instructor_flag():
    s = Session(0.002)
    desk = desk_with([s])
    with pytest.raises(NotInstructor, match="pushing a lesson refused"):
        desk.push_lesson(s, "fig11")
    with pytest.raises(NotInstructor):
        desk.set_control(s, "run", "locked")
    with pytest.raises(NotInstructor):
        desk.broadcast(s, "hello")
    assert s.inputs.snapshot().lesson is None and desk.overrides_now() == {}


def test_broadcast_length_and_names_are_checked():
    s = Session(0.002)
    s.instructor = True
    desk = desk_with([s])
    with pytest.raises(RefusedChange, match=f"201 characters; allowed: at most {MAX_MESSAGE}"):
        desk.broadcast(s, "x" * 201)
    with pytest.raises(RefusedChange, match="empty"):
        desk.broadcast(s, "   \n ")
    with pytest.raises(RefusedChange, match="unknown control 'everything'"):
        desk.set_control(s, "everything", "locked")
    with pytest.raises(RefusedChange, match=r"'/etc/hostname' is not in the lesson folder; allowed: .*fig11"):
        desk.push_lesson(s, "/etc/hostname")  # a name, never a path


def test_a_broken_lesson_is_pushed_to_nobody(tmp_path):
    (tmp_path / "broken.toml").write_text('title = "x"\nduration_s = -1\n', encoding="utf-8")
    s = Session(0.002)
    s.instructor = True
    desk = InstructorDesk(TOKEN, sessions=lambda: [s], clients=dict, clock=Clock(), lesson_dir=tmp_path)
    with pytest.raises(RefusedChange, match=r"not pushed, no session changed: .*duration_s = -1"):
        desk.push_lesson(s, "broken")
    assert s.inputs.snapshot().lesson is None
    # The lab's own folder first, then the shipped lessons; nothing else.
    with pytest.raises(RefusedChange, match=r"'nosuch' is not in the lesson folder; allowed: broken, fig6, .*fig11"):
        desk.push_lesson(s, "nosuch")


def test_broadcast_reaches_every_client_also_those_turned_away():
    class Client:
        def __init__(self):
            self.notes = []

        def add_notification(self, title, body, **_):
            self.notes.append((title, body))

    s = Session(0.002)
    s.instructor = True
    clients = {1: Client(), 2: Client(), 3: Client()}  # 3: a tab that found the lab full (no session)
    desk = desk_with([s], clients)
    assert desk.broadcast(s, "  Pause   now\n please ") == 3
    assert all(c.notes == [("Message from your instructor", "Pause now please")] for c in clients.values())


# --------------------------------------------------------------------------- in served tabs
@pytest.fixture(scope="module")
def lab_options():
    return {"max_sessions": 3, "instructor_token": TOKEN}


@pytest.fixture(autouse=True)
def _no_tabs_left(request):
    if "lab" in request.fixturenames:
        request.getfixturevalue("no_tabs_left")


def _tab(lab, raw_tab):
    return open_session(lab, raw_tab)


def _unlock(t, token):
    t.set_widget(t.widget_uuid(TOKEN_FIELD), token)
    time.sleep(0.1)  # the field's value arrives before the click, as typing does
    t.click(t.widget_uuid(UNLOCK_LABEL))


def _labels(t):
    return {m.get("props", {}).get("label") for m in list(t.messages)}


_note = notified


def test_without_the_token_no_instructor_tool_exists(lab, raw_tab):
    t, s = _tab(lab, raw_tab)
    time.sleep(0.3)
    assert {PUSH_LABEL, LOCK_LABEL, BROADCAST_LABEL}.isdisjoint(_labels(t))
    server_side = {getattr(h._impl.props, "label", None) for h in s.client.gui._gui_input_handle_from_uuid.values()}
    assert {PUSH_LABEL, LOCK_LABEL, BROADCAST_LABEL}.isdisjoint(server_side)  # not hidden: not there at all
    _unlock(t, "not-the-token")
    assert "wrong instructor token" in _note(t, "wrong instructor token")["props"]["body"]
    time.sleep(0.3)
    assert not s.instructor and PUSH_LABEL not in _labels(t)


def test_the_instructor_pushes_locks_and_broadcasts_to_every_tab(lab, raw_tab):
    (a, sa), (b, sb) = _tab(lab, raw_tab), _tab(lab, raw_tab)
    _unlock(a, TOKEN)
    push = a.widget_uuid(PUSH_LABEL)
    assert sa.instructor and not sb.instructor
    assert PUSH_LABEL not in _labels(b)
    count = a.wait_for(
        lambda m: (
            "2 session(s) connected" in str(m.get("props", {}).get("_markdown", ""))
            or "2 session(s) connected" in str(m.get("updates", {}).get("_markdown", ""))
        )
    )
    assert count
    # Push: every session starts fig11, the other tab shows it and is told.
    a.set_widget(a.widget_uuid("lesson to push"), "fig11")
    time.sleep(0.1)
    a.click(push)
    assert _wait(
        lambda: all(
            s.inputs.snapshot().lesson is not None and s.inputs.snapshot().lesson.name == "fig11" for s in (sa, sb)
        ),
        15,
    )
    _note(b, "Your instructor started")
    assert _wait(lambda: "Fig. 11" in sb.view.lesson.title.content)
    assert _wait(lambda: sb.view.handles["setpoints"]["elevation"].disabled)
    # The other tab's widgets follow what the push installed: the ghost, its checkbox, Lw.
    cp = sb.view.handles["controller"]
    assert cp.compare.value is True and sb.view.ghost_scene is not None  # at once, not a beat later
    assert sb.view.handles["rig"]["lw"].value == pytest.approx(round(sb.inputs.snapshot().base_params.Lw, 4))
    # Lock "run" for everybody, then hand it back to the lesson.
    a.set_widget(a.widget_uuid("control"), CONTROL_LABELS["run"])  # listed by its words
    time.sleep(0.1)
    a.click(a.widget_uuid(LOCK_LABEL), "lock")
    assert _wait(lambda: all("run" in s.inputs.snapshot().locked for s in (sa, sb)))
    assert _wait(lambda: sb.view.handles["run"]["speed"].disabled)
    with pytest.raises(RefusedChange, match="locked"):
        sb.inputs.set_speed(2.0)
    a.click(a.widget_uuid(LOCK_LABEL), "as the lesson says")
    assert _wait(lambda: not any("run" in s.inputs.snapshot().locked for s in (sa, sb)))
    # Broadcast reaches every tab; a long one is refused with its length.
    a.set_widget(a.widget_uuid(f"message (≤ {MAX_MESSAGE} characters)"), "Look at the overshoot now")
    time.sleep(0.1)
    a.click(a.widget_uuid(BROADCAST_LABEL))
    for t in (a, b):
        assert _note(t, "Look at the overshoot now")["props"]["title"] == "Message from your instructor"
    a.set_widget(a.widget_uuid(f"message (≤ {MAX_MESSAGE} characters)"), "y" * 300)
    time.sleep(0.1)
    a.click(a.widget_uuid(BROADCAST_LABEL))
    assert "300 characters" in _note(a, "300 characters")["props"]["body"]
    # A hand-made message from the other tab for the instructor's push button does nothing.
    sb.view.lesson.install(None)
    b.click(push)
    time.sleep(0.5)
    assert sb.inputs.snapshot().lesson is None
    # And the token never went to any tab.
    for t in (a, b):
        assert TOKEN not in msgspec.json.encode(t.messages).decode("utf-8", "replace")


def test_the_instructor_overrides_hold_for_tabs_that_come_later(lab, raw_tab):
    a, sa = _tab(lab, raw_tab)
    _unlock(a, TOKEN)
    a.widget_uuid(PUSH_LABEL)
    lab.desk.set_control(sa, "noise", "locked")
    try:
        b, sb = _tab(lab, raw_tab)
        assert _wait(lambda: "noise" in sb.inputs.snapshot().locked and sb.view.handles["rig"]["noise"].disabled)
        with pytest.raises(RefusedChange):
            sb.inputs.set_noise(1.0)
        assert math.isclose(sb.inputs.snapshot().noise_rad, 0.0)
    finally:
        lab.desk.set_control(sa, "noise", None)
