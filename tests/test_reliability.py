"""Hostile tabs against a real ``uotcs-lab`` process (issue 12), over raw websockets.

The scenarios are ``benchmarks/soak_reliability.py``'s, shorter: every widget gets
values no such widget sends; one tab floods while another's scene rate and answers
are measured; malformed frames, foreign props and kinds; uploads; a foreign origin;
churn; reconnect-and-guess the instructor token (last: it locks 127.0.0.1 out, and the
instructor still gets in). The
server's stderr must hold no traceback at the end of any of them.
"""

from __future__ import annotations

import importlib.util
import math
import re
import time
from pathlib import Path

import pytest

from uotcs_lab.server.message_guard import NOTICE_BURST, NOTICE_RATE

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("soak_reliability", ROOT / "benchmarks" / "soak_reliability.py")
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

# One lab process, the tests in order (the `timing` ones too: tests/conftest.py leaves a
# module's own group as it is; they hold beside a page, measured against their own baseline).
pytestmark = pytest.mark.xdist_group("reliability")


@pytest.fixture(scope="module")
def lab():
    lab = R.LabProcess(max_sessions=8)
    yield lab
    lab.stop()


def _pace(tab, speed: str) -> float:
    """This machine's answer time now, as busy as it is: the slowest of three speed changes of
    a tab nobody attacks (s), once a first change showed that its session answers at all (a
    new tab's first seconds carry its whole GUI and meshes). The timing asserts compare with
    it, not with a fixed number."""
    assert math.isfinite(R.answer_time(tab, speed, 1.25, timeout=20.0)), "the new tab never answered"
    return max(R.answer_time(tab, speed, v) for v in (1.0, 1.25, 1.0))


def _within(answer: float, base: float, factor: float = 3.0, slack: float = 1.5) -> bool:
    """``answer`` is at most ``factor`` times the baseline plus ``slack`` seconds: a busy
    machine's scheduling (baselines 0.04-0.13 s at load 5-12; answers under attack 0.05-0.8 s
    at load 5-9, up to 1.8 s at load 12). A change lost (inf, also in the baseline) or stuck
    behind a hostile tab's work is never within."""
    return math.isfinite(base) and answer <= factor * base + slack


def _wait_for(done, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while not done():
        if time.monotonic() > end:
            return False
        time.sleep(0.05)
    return True


@pytest.fixture
def clean(lab):
    """No traceback from what the test's tabs sent, and the lab still serves."""
    before = lab.tracebacks()
    yield
    assert lab.proc.poll() is None, "uotcs-lab died"
    assert lab.tracebacks() == before, lab.stderr()[-3000:]


@pytest.mark.timing
def test_every_widget_refuses_values_it_cannot_send(lab, clean):
    tab = R.Tab(lab.port)
    try:
        base = _pace(tab, tab.uuid(R.SPEED))
        out = R.widget_battery(tab)
        assert out["widgets"] >= 40 and out["sent"] >= 300
        assert out["changed"] == []  # every widget shows (and holds) the value it had
        assert out["notices"] >= 40  # the notice budget's burst, at least
        # The battery spent the tab's notice budget, so which of its refusals were shown
        # depends on this machine's pace (CI once showed none for the speed slider). The
        # wording is checked on two refusals sent once the budget is full again.
        time.sleep(NOTICE_BURST / NOTICE_RATE + 0.5)
        t0 = time.monotonic()
        speed = tab.uuid(R.SPEED)
        for value in ("abc", "x" * 20000):
            tab.set(speed, value)
        assert _wait_for(lambda: len(tab.notices("for “speed (x real time)”", since=t0)) >= 2)
        body, long = tab.notices("for “speed (x real time)”", since=t0)
        assert "is not a number; allowed a number from 0.25 to 4" in body
        assert "20002 chars" in long and len(long) < 1000  # a 20 kB value is never echoed whole
        answer = R.answer_time(tab, tab.uuid(R.SPEED), 2.0)
        assert _within(answer, base), (answer, base)  # the tab still works, nothing piled up
    finally:
        tab.close()
    assert lab.log_bytes() < 200_000  # the log says it once, short, not 390 tracebacks


@pytest.mark.timing
def test_props_kinds_and_broken_frames_are_refused(lab, clean):
    tab = R.Tab(lab.port)
    try:
        speed = tab.uuid(R.SPEED)
        dropdown = tab.uuid("elevation controller")
        base = _pace(tab, speed)
        t0 = time.monotonic()
        for message in (
            {"type": "GuiUpdateMessage", "uuid": dropdown, "updates": ["value", "x"]},
            {"type": "GuiUpdateMessage", "uuid": dropdown, "updates": None},
            {"type": "GuiUpdateMessage", "uuid": dropdown, "updates": {"options": ["evil"]}},
            {"type": "GuiUpdateMessage", "uuid": speed, "updates": {"value": 2.0, "disabled": True}},
            {"type": "GuiUpdateMessage", "uuid": speed, "updates": {"update_cb": "x", "sync_cb": "y"}},
            {"type": "GuiUpdateMessage", "uuid": "not-a-widget", "updates": {"value": 1}},
            {"type": "RunJavascriptMessage", "source": "alert(1)"},
            {"type": "NoSuchMessage"},
            {"type": "ViewerCameraMessage", "wxyz": "abc"},
            {**R.camera_message(), "image_height": "tall"},
            {"type": "GuiUpdateMessage"},
            [1, 2, 3],
        ):
            tab.send(message)
        tab.ws.send(b"\xc1\xff not msgpack")
        tab.ws.send("a text frame")
        time.sleep(1.0)
        notes = tab.notices("", since=t0)
        assert any("a page may change only a control's value" in n and "options" in n for n in notes)
        assert any("RunJavascriptMessage" in n for n in notes) and any("unreadable frame" in n for n in notes)
        assert any("camera field image_height" in n for n in notes)
        # Nothing of it reached the session: the speed is what it was, and a real change works.
        assert not tab.find(lambda m: R.status_shows(m, "at 2×"), since=t0)
        answers = [R.answer_time(tab, speed, 1.5), R.answer_time(tab, speed, 1.0)]
        assert all(_within(a, base) for a in answers), (answers, base)
    finally:
        tab.close()


@pytest.mark.timing
def test_a_flood_from_one_tab_leaves_the_others_served(lab, clean):
    f = R.flood_figures(lab, rate=2000, seconds=3.0)
    assert f["sent"] >= 3600, f  # ~2,000 messages a second went out (less when this machine is busy)
    # The other tab's scene rate against its own just before. The flood's own work (its sender
    # shares this process; the lab's guard drops 2,000 frames a second, ~0.3 cores) competes with
    # the machine's other load: 0.42-1.17 of the rate before at load 5-9, 0.25-0.50 at load 10-12.
    assert f["during_hz"] >= 0.35 * f["base_hz"] > 0, f
    assert all(math.isfinite(a) for a in f["answers_s"] + f["base_answers_s"]), f  # no valid change lost
    # The changes during the flood against the same tab's changes just before it (0.5 s is the target).
    base, answers = max(f["base_answers_s"]), sorted(f["answers_s"])
    assert _within(answers[-1], base) and _within(answers[len(answers) // 2], base, 2.0, 0.5), f
    assert f["flood_notices"] == 1  # one notice a minute, however many were dropped


def test_another_tabs_widgets_are_out_of_reach(lab, clean):
    a, b = R.Tab(lab.port), R.Tab(lab.port)
    try:
        speed_a = a.uuid(R.SPEED)
        b.uuid(R.SPEED)
        t0 = time.monotonic()
        b.set(speed_a, 2.0)  # B aims at A's slider
        time.sleep(1.0)
        assert not a.find(lambda m: R.status_shows(m, "at 2×"), since=t0)
    finally:
        a.close()
        b.close()


@pytest.mark.timing
def test_uploads_are_refused_and_cost_no_memory(lab, clean):
    tab = R.Tab(lab.port)
    try:
        slider = tab.uuid(R.SPEED)
        base = _pace(tab, slider)
        rss = lab.rss_mb()
        R.upload(tab, slider, 40, 1 << 20)
        time.sleep(1.0)
        assert lab.rss_mb() - rss < 20.0
        assert len(tab.notices("Uploads are refused")) == 1
        answer = R.answer_time(tab, slider, 2.0)
        assert _within(answer, base), (answer, base)  # the slider is unharmed
    finally:
        tab.close()


def test_a_page_of_another_origin_gets_no_session(lab, clean):
    evil = R.Tab(lab.port, origin="http://evil.example")
    friend = R.Tab(lab.port, origin=R.FRIEND)  # uotcs-lab --allow-origin
    own = R.Tab(lab.port, origin=f"http://127.0.0.1:{lab.port}")  # the lab's own page
    try:
        assert own.uuid(R.SPEED) and friend.uuid(R.SPEED)
        deadline = time.monotonic() + 5
        while evil.close_code is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert evil.close_code == 1008 and not evil.messages
    finally:
        for t in (evil, friend, own):
            t.close()
    assert "refused a websocket: a page at 'http://evil.example'" in lab.stderr()


def test_churn_leaves_no_session_behind(lab, clean):
    R.churn(lab, 4)
    time.sleep(1.0)
    rss = lab.rss_mb()
    assert R.churn(lab, 12, seconds=25.0) == 12
    time.sleep(2.0)
    assert R.sessions_now(lab) == 0
    assert lab.rss_mb() - rss < 20.0


def test_guessing_the_token_by_reconnecting_is_limited(lab, clean):
    from uotcs_lab.classroom.instructor import ADDRESS_ATTEMPTS, FRESH_WAIT_S, MAX_ATTEMPTS

    # Each reconnect is a new tab with MAX_ATTEMPTS of its own: the address's record (it
    # outlives each tab) is what stops the guessing, after ADDRESS_ATTEMPTS.
    notes = R.guess_tokens(lab, ADDRESS_ATTEMPTS + 2)
    compared = [n for n in notes if n.startswith("wrong instructor token;")]
    refused = [n for n in notes if "too many wrong instructor tokens from this address" in n]
    assert MAX_ATTEMPTS < ADDRESS_ATTEMPTS and len(compared) == ADDRESS_ATTEMPTS and len(refused) == 2, notes
    assert all("a tab opened since then may try once" in n for n in refused), refused  # no try at once
    # Locked out, the address still lets the instructor in: a tab opened since gets its one try
    # once it has been open FRESH_WAIT_S -- a try no other tab's guesses can spend, nor its own
    # try too early: that is refused with the seconds left, and the try is still there after them.
    t_open = time.monotonic()
    tab = R.Tab(lab.port)
    try:
        field = tab.wait_for(
            lambda m: m.get("type") == "GuiTextMessage" and m["props"].get("label") == "instructor token", 30
        )
        assert field is not None, "no widget 'instructor token' within 30 s"

        def enter_token() -> tuple[float, list[str]]:
            t0 = time.monotonic()
            tab.set(field[1]["uuid"], R.TOKEN)
            tab.set(tab.uuid("unlock instructor tools"), True)
            assert tab.wait_for(lambda m: m.get("type") == "NotificationShowMessage", 10, since=t0)
            return t0 - t_open, tab.notices(since=t0)

        open_s, notes = enter_token()
        left = re.search(r"a tab opened since then may try once, .*this tab may try in (\d+) s", notes[0])
        if open_s < FRESH_WAIT_S:  # (a tab built slower than that may have waited long enough already)
            assert left and not tab.notices("Instructor tools unlocked"), notes
        if left:
            time.sleep(int(left.group(1)) + 0.5)  # the lab's own count of this tab's seconds, rounded up
            _, notes = enter_token()
        assert any(n.startswith("Instructor tools unlocked") for n in notes), notes
    finally:
        tab.close()


# --------------------------------------------------------------------------- the parts, in process
class _Clock:
    def __init__(self, t: float = 100.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_a_tab_worker_runs_one_job_at_a_time_and_the_latest_wins():
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from uotcs_lab.server.isolation import TabWorker

    pool = ThreadPoolExecutor(8)
    running, peak, ran = [0], [0], []
    lock, gate = threading.Lock(), threading.Event()

    def job(tag):
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        gate.wait(2.0)
        with lock:
            running[0] -= 1
            ran.append(tag)

    tab, other = TabWorker(pool), TabWorker(pool)
    futures = [tab.submit("slider", job, v) for v in range(50)] + [tab.submit("button", job, "b")]
    other.submit("slider", job, "other")  # another tab runs beside it, not behind it
    time.sleep(0.2)
    assert running[0] == 2  # one job of each tab
    gate.set()
    for f in futures:
        f.result(5.0)
    time.sleep(0.1)
    assert ran.count("other") == 1 and [r for r in ran if r != "other"] == [0, 49, "b"]
    assert peak[0] == 2 and tab.merged == 48
    pool.shutdown()


def test_a_failing_callback_is_logged_not_printed(caplog):
    from concurrent.futures import ThreadPoolExecutor

    from uotcs_lab.server.isolation import TabWorker

    pool = ThreadPoolExecutor(1)
    future = TabWorker(pool).submit("k", lambda: 1 / 0)
    assert future.result(5.0) is None  # viser's done-callback would print a failed Future's traceback
    assert any("a widget callback failed" in r.getMessage() for r in caplog.records)
    pool.shutdown()


def test_origins():
    from uotcs_lab.server.origins import origin_refusal

    assert origin_refusal("http://127.0.0.1:8080", "127.0.0.1:8080") is None
    assert origin_refusal("http://Lab.Example", "lab.example:80") is None  # default ports, any case
    assert origin_refusal("https://hub.example/", "hub.example") is None  # behind a proxy: Host forwarded
    assert origin_refusal(None, "127.0.0.1:8080") is None  # no browser page
    for origin in (
        "http://evil.example",
        "http://127.0.0.1:9999",
        "null",
        "file://",
        "http://127.0.0.1.evil.example:8080",
    ):
        assert "allowed: the lab's own page" in origin_refusal(origin, "127.0.0.1:8080"), origin
    assert origin_refusal("http://friend.example:8000", "x", ["http://FRIEND.example:8000/"]) is None


def test_token_attempts_per_tab_and_per_address_with_backoff_never_lab_wide():
    from uotcs_lab.server.attempts import AttemptLimiter

    clock = _Clock()
    lim = AttemptLimiter(per_tab=5, per_address=20, window=60.0, fresh_wait=10.0, clock=clock)

    def guess(address, tab, age=1e9, ok=False):
        ticket, out = lim.begin(address, tab, age)
        if out is None:
            lim.end(ticket, ok)
        return out

    for _ in range(5):
        assert guess("10.0.0.1", "a") is None
    out = guess("10.0.0.1", "a")
    assert out.who == "this tab" and out.seconds == 60.0
    assert guess("10.0.0.1", "b") is None  # another tab of the address has five of its own
    clock.t += 60.0
    for _ in range(5):
        guess("10.0.0.1", "a")
    assert guess("10.0.0.1", "a").seconds == 120.0  # the tab's second lockout doubles
    # Reserved attempts count at once: 25 in flight from one address, 20 get compared.
    begun = [lim.begin("10.0.0.3", f"p{i}") for i in range(25)]
    assert sum(t is not None for t, _ in begun) == 20 and all(o.busy for t, o in begun if t is None)
    for t, _ in begun:
        if t is not None:
            lim.end(t, False)
    out = guess("10.0.0.3", "p0")
    assert out.who == "this address" and out.seconds == 60.0
    # Nothing is lab-wide: 100 wrong tokens from 25 other addresses lock none but those.
    for i in range(25):
        for _ in range(4):
            guess(f"10.0.1.{i}", f"q{i}")
    assert guess("10.0.9.9", "z", ok=True) is None
    # The locked address: its tabs that guessed wait; a tab opened since tries once, after 10 s.
    clock.t += 5.0
    assert guess("10.0.0.3", "p1").who == "this address"
    young = guess("10.0.0.3", "new", age=3.0)
    assert young.young and young.seconds == 7.0
    clock.t += 7.0
    assert guess("10.0.0.3", "new", age=10.0, ok=True) is None  # the instructor's right token
    assert guess("10.0.0.3", "late", age=12.0) is None  # a wrong one try: that tab waits, the others keep theirs
    assert guess("10.0.0.3", "late", age=13.0).who == "this tab"
    assert guess("10.0.0.3", "later", age=11.0, ok=True) is None


def test_students_see_no_server_paths_and_no_file_lines(tmp_path):
    from uotcs_core.experiments.lessons import load_lesson
    from uotcs_lab.notify import for_students, no_html
    from uotcs_lab.panels.lesson import error_card

    secret = tmp_path / "shadow"
    secret.write_text("root:$6$secret-hash:19000:0:99999:7:::\n", encoding="utf-8")
    (tmp_path / "evil.toml").symlink_to(secret)
    with pytest.raises(ValueError) as info:
        load_lesson(tmp_path / "evil.toml")
    card = error_card("evil", info.value)
    assert str(tmp_path) in str(info.value)  # the operator's message has it all ...
    assert str(tmp_path) not in card and "secret-hash" not in card and "root:" not in card  # ... the card not
    assert "evil.toml: line 1" in card and "not valid TOML" in card
    assert for_students(OSError("[Errno 13] Permission denied: '/srv/lab/x.toml'")).endswith("'x.toml'")
    assert no_html('<img src=x onerror="alert(1)"> & **bold**') == '&lt;img src=x onerror="alert(1)"> &amp; **bold**'


def test_an_lqr_that_cannot_be_designed_is_refused_when_set():
    from uotcs_core.control import ControllerConfig
    from uotcs_lab.live.limits import RefusedChange
    from uotcs_lab.live.session import Session

    s = Session(0.002)
    before = s.inputs.snapshot()
    bad = ControllerConfig(elevation="lqr", pitch="lqr", travel="lqr", gains={"lqr": {"q_travel": 0.0, "q_int": 0.0}})
    with pytest.raises(
        RefusedChange, match=r"no stabilising design .* q_int = 0, q_travel = 0|q_int = 0, q_travel = 0 has no"
    ):
        s.inputs.set_controller(bad)
    assert s.inputs.snapshot() is before  # nothing published
    s.inputs.set_controller(
        ControllerConfig(elevation="lqr", pitch="lqr", travel="lqr", gains={"lqr": {"q_travel": 0.0}})
    )


def test_a_runaway_pauses_the_session_and_reset_recovers():
    import numpy as np

    from uotcs_lab.server.guards import runaway_bounds
    from uotcs_lab.live.loop import LabLoop
    from uotcs_lab.live.session import Session

    clock = _Clock()
    loop, s = LabLoop(clock=clock), Session(0.002)
    loop.add(s)
    loop.tick()
    bound = runaway_bounds(s.inputs.snapshot().params)
    assert 600 < np.degrees(bound[0]) < 700  # 5 m/s at Laf = 0.441 m
    s.run.main.x = s.run.main.x.copy()
    s.run.main.x[3] = 2.0 * bound[0]  # travel spinning twice as fast as a rig can
    clock.t += 0.025
    loop.tick()
    assert not s.inputs.snapshot().playing
    s.inputs.request_reset()
    s.inputs.set_playing(True)
    for _ in range(40):  # a second at rest: it stays playing
        clock.t += 0.025
        loop.tick()
    assert s.inputs.snapshot().playing and s.run.t > 0.5 and abs(s.run.main.x[3]) < bound[0]


def test_the_status_line_says_when_the_lab_falls_behind_real_time():
    from uotcs_lab.live.loop import LabLoop
    from uotcs_lab.panels.run import status_text
    from uotcs_lab.live.session import Session

    clock = _Clock()
    loop, s = LabLoop(clock=clock), Session(0.002)
    loop.add(s)
    for _ in range(40):  # on time: nothing said
        clock.t += 0.025
        loop.tick()
    assert s.realtime_note is None and "Overloaded" not in status_text(s)
    for _ in range(10):  # ticks 0.3 s apart: the loop keeps 0.1 s of each
        clock.t += 0.3
        loop.tick()
    assert 0.3 < loop.realtime.factor < 0.4
    assert "**Overloaded:** running at 0.33× real time" in status_text(s)
