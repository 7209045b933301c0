"""The instructor is never locked out (issue 29, item 5), against a real ``uotcs-lab --workers 2``.

The wrong-token record lives in the parent's hub (``app.class_hub``, ``app.attempts``):
every attempt is reserved there before the token is compared, per tab and per address,
nothing lab-wide. Raw websocket tabs come from several loopback addresses (127.0.0.x,
each a different "machine"), so the per-address record is exercised for real:

* wrong tokens from other addresses and other tabs never keep the instructor out: the
  right token works from another address at once, and from the guessers' own address
  in a tab opened since, once it has been open ``FRESH_WAIT_S`` (before: 20 wrong
  tokens anywhere locked every address out, the right token refused);
* a full lab queues the instructor's tab, whose notice carries the token field: the
  right token gives it a place and the tools (before: no field, no tools);
* tabs of one address guessing at once through both workers never get more tokens
  compared than the limits the refusals name (before: check and count were two calls).
"""

from __future__ import annotations

import importlib.util
import math
import re
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("soak_reliability", ROOT / "benchmarks" / "soak_reliability.py")
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

pytestmark = pytest.mark.xdist_group("instructor_access")  # one lab (three processes), the tests in order

PLACES = 6
FIELD, UNLOCK, QUEUED_UNLOCK = "instructor token", "unlock instructor tools", "instructor: enter the lab now"
FRESH_WAIT_S = 10.0  # app.instructor.FRESH_WAIT_S, written out: the test must run (and fail) on the lab before it


@pytest.fixture(scope="module")
def lab():
    lab = R.LabProcess(max_sessions=PLACES, extra=("--workers", "2"))
    yield lab
    lab.stop()


@pytest.fixture
def clean(lab):
    places_back()  # the previous test's tabs gave their places back
    before = lab.tracebacks()
    yield
    assert lab.proc.poll() is None, "uotcs-lab died"
    assert lab.tracebacks() == before, lab.stderr()[-3000:]


class TabFrom(R.Tab):
    """A raw tab whose connection comes from ``source`` (any 127.x.y.z is this machine)."""

    def __init__(self, port: int, source: str):
        import viser
        from websockets.sync.client import connect

        self.ws = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            compression=None,
            open_timeout=30,
            source_address=(source, 0),
        )
        self.messages, self.pose_times = [], []
        self.lock = threading.Lock()
        self.close_code = None
        import zstandard

        self._dctx = zstandard.ZstdDecompressor()
        threading.Thread(target=self._read, daemon=True).start()
        self.send(R.camera_message())

    def button(self, timeout: float = 30.0) -> str:
        """The uuid of the tab's unlock button: its Instructor tab's, or its queue notice's."""
        found = self.wait_for(
            lambda m: m.get("type") == "GuiButtonMessage" and m["props"].get("label") in (UNLOCK, QUEUED_UNLOCK),
            timeout,
        )
        assert found is not None, "no instructor button (neither a session's nor a queued tab's)"
        return found[1]["uuid"]

    def field(self, timeout: float = 30.0) -> str:
        found = self.wait_for(lambda m: m.get("type") == "GuiTextMessage" and m["props"].get("label") == FIELD, timeout)
        assert found is not None, f"no widget {FIELD!r}"
        return found[1]["uuid"]

    def enter(self, token: str, timeout: float = 15.0) -> str:
        """Type ``token`` into the instructor field and press the button; the notice's title: body."""
        field, button = self.field(), self.button()
        t0 = time.monotonic()
        self.set(field, token)
        self.set(button, True)
        found = self.wait_for(
            lambda m: m.get("type") == "NotificationShowMessage" and m["props"]["title"] != "Controls changed",
            timeout,
            since=t0,
        )
        return "" if found is None else f"{found[1]['props']['title']}: {found[1]['props']['body']}"

    def has_session(self, timeout: float = 60.0) -> bool:
        return (
            self.wait_for(lambda m: m.get("type") == "GuiSliderMessage" and m["props"].get("label") == R.SPEED, timeout)
            is not None
        )

    def has_tools(self, timeout: float = 30.0) -> bool:
        return (
            self.wait_for(
                lambda m: (
                    m.get("type") == "GuiButtonMessage" and m["props"].get("label") == "push lesson to every session"
                ),
                timeout,
            )
            is not None
        )


def guesses(tab: TabFrom, n: int, tag: str) -> list[str]:
    return [tab.enter(f"wrong-{tag}-{i:03d}-xxxxxxxxxxxx") for i in range(n)]


def in_parallel(jobs) -> list:
    out = [None] * len(jobs)

    def run(k, job):
        out[k] = job()

    threads = [threading.Thread(target=run, args=(k, job)) for k, job in enumerate(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(180)
    return out


PLACES_BACK_S = 2.0  # after its tabs close, a test's places are back in the lab by then
_closed_at = [-1e9]


def closed_all(tabs) -> None:
    for t in tabs:
        t.close()
    _closed_at[0] = time.monotonic()


def places_back() -> None:
    """Wait until PLACES_BACK_S have passed since the last tabs closed (the next tabs count
    on their places): at the start of what needs them, not after every close."""
    time.sleep(max(0.0, PLACES_BACK_S - (time.monotonic() - _closed_at[0])))


def compared(notes) -> int:
    return sum(n.startswith("Not applied: wrong instructor token;") for n in notes)


def test_a_full_lab_lets_the_instructor_in_with_tools(lab, clean):
    students = [TabFrom(lab.port, "127.0.0.10") for _ in range(PLACES)]
    try:
        for s in students:
            assert s.has_session()  # every place taken, in both workers
        teacher = TabFrom(lab.port, "127.0.0.11")
        students.append(teacher)
        assert teacher.wait_for(lambda m: "The lab is full" in (R.wire_markdown(m) or ""), 30)
        note = teacher.enter(R.TOKEN)
        assert note.startswith("Instructor tools unlocked"), note
        assert teacher.has_session() and teacher.has_tools()  # a session of its own, and the tools
        late = TabFrom(lab.port, "127.0.0.12")  # students still queue behind the full lab
        students.append(late)
        assert late.wait_for(lambda m: "The lab is full" in (R.wire_markdown(m) or ""), 30)
    finally:
        closed_all(students)


def test_wrong_tokens_of_other_addresses_and_tabs_never_lock_the_instructor_out(lab, clean):
    tabs = []
    try:
        # 25 wrong tokens from five other machines (more than the old lab-wide 20), in parallel ...
        guessers = [TabFrom(lab.port, f"127.0.0.{20 + k}") for k in range(5)]
        tabs += guessers
        far = sum(in_parallel([lambda g=g, k=k: guesses(g, 5, f"a{k}") for k, g in enumerate(guessers)]), [])
        closed_all(guessers)
        places_back()
        # ... and 20 from four tabs of one proxy's address, until that address is locked out.
        proxy = [TabFrom(lab.port, "127.0.0.30") for _ in range(4)]
        tabs += proxy
        near = sum(in_parallel([lambda p=p, k=k: guesses(p, 5, f"p{k}") for k, p in enumerate(proxy)]), [])
        # The instructor's machine: the right token at once.
        teacher = TabFrom(lab.port, "127.0.0.31")
        tabs.append(teacher)
        note = teacher.enter(R.TOKEN)
        assert note.startswith("Instructor tools unlocked") and teacher.has_tools(), note
        assert compared(far) == 25 and compared(near) == 20, (far, near)  # each tab's five, each address its own
        assert "too many wrong instructor tokens from this tab" in proxy[0].enter("wrong-again-xxxxxxxxxxxx")
        # Behind the proxy itself: a tab opened since gets its one try once it has been open 10 s.
        behind = TabFrom(lab.port, "127.0.0.30")
        tabs.append(behind)
        t_open = time.monotonic()
        note = behind.enter(R.TOKEN)
        if time.monotonic() - t_open < FRESH_WAIT_S:  # (a tab built slower than that has waited already)
            assert "from this address" in note and "a tab opened since then may try once" in note, note
            time.sleep(max(0.0, FRESH_WAIT_S + 3.0 - (time.monotonic() - t_open)))
            note = behind.enter(R.TOKEN)
        assert note.startswith("Instructor tools unlocked") and behind.has_tools(), note
    finally:
        closed_all(tabs)


def test_guesses_at_once_through_both_workers_never_pass_the_limits(lab, clean):
    tabs = [TabFrom(lab.port, "127.0.0.40") for _ in range(PLACES)]
    start = threading.Barrier(len(tabs))

    def burst(tab: TabFrom, k: int) -> list[str]:
        """Seven wrong tokens as fast as a page sends them, all tabs at the same moment."""
        field, button, speed = tab.field(), tab.button(), tab.uuid(R.SPEED)
        start.wait(120)
        t0 = time.monotonic()
        for i in range(7):
            tab.set(field, f"wrong-x{k}-{i:03d}-xxxxxxxxxxxx")
            tab.set(button, True)
            time.sleep(0.05)
        # Every answer is in once a change sent after the clicks shows: a tab's callbacks run
        # one at a time in the order their messages came (app.server.isolation.TabWorker), and
        # its status line says the new speed after every notice the clicks sent.
        assert math.isfinite(R.answer_time(tab, speed, 1.25, timeout=60.0)), "the tab never answered"
        return tab.notices("instructor token", since=t0)

    try:
        notes = in_parallel([lambda t=t, k=k: burst(t, k) for k, t in enumerate(tabs)])
        per_tab = [compared(n) for n in notes]
        refusals = [n for tab_notes in notes for n in tab_notes if "too many wrong instructor tokens" in n]
        limits = {who: int(n) for who, n in (re.search(r"from (\w+ \w+) \((\d+) in", r).groups() for r in refusals)}
        assert refusals and "this address" in limits, notes
        # More guesses than the address allows went out at once; never more were compared.
        assert sum(per_tab) <= limits["this address"], (per_tab, limits)
        assert all(k <= limits.get("this tab", limits["this address"]) for k in per_tab), (per_tab, limits)
        assert "every address" not in limits, limits  # nothing is lab-wide
    finally:
        closed_all(tabs)
