"""Two threads at once on one session: the student's and the instructor's callbacks (or
the loop), 500 times each. Whatever the interleaving, no exception escapes, the state ends
consistent and the gains panel shows the controller the session has. Also: the inputs'
version, and failures logged once with the session named."""

from __future__ import annotations

import dataclasses
import logging
import threading
import time

import numpy as np
import pytest
import viser

from uotcs_core import Params
from uotcs_core.control import ControllerConfig, gain_specs
from uotcs_lab import viser_compat
from uotcs_lab.live.inputs import rest_state
from uotcs_lab.live.limits import ControlLocked, RefusedChange
from uotcs_lab.live.loop import LabLoop
from uotcs_lab.panels.common import guarded
from uotcs_lab.panels.controller import ControllerPanel, _groups
from uotcs_lab.live.session import Session

from test_app_lessons import short_lesson

N = 500
FLC = ControllerConfig(elevation="flc", pitch="flc", travel="off")
PID = ControllerConfig(elevation="pid", pitch="pid", travel="off")


def hammer(*actions, n: int = N) -> None:
    """Run each action ``n`` times, each on its own thread, all at once; re-raise the
    first exception any of them raised."""
    errors: list[BaseException] = []
    start = threading.Barrier(len(actions))

    def worker(action) -> None:
        start.wait()
        try:
            for i in range(n):
                action(i)
        except BaseException as exc:  # reported below, on the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(a,)) for a in actions]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not any(t.is_alive() for t in threads), "a thread hung"
    if errors:
        raise errors[0]


# --------------------------------------------------------------------------- race 1: the gain fields
class _Recording:
    """The panel's gui, keeping every widget it makes (to find orphans afterwards)."""

    def __init__(self, gui):
        self._gui, self.made = gui, []

    def add_number(self, *args, **kwargs):
        self.made.append(self._gui.add_number(*args, **kwargs))
        return self.made[-1]

    def add_markdown(self, *args, **kwargs):
        self.made.append(self._gui.add_markdown(*args, **kwargs))
        return self.made[-1]

    def add_text(self, *args, **kwargs):  # the gain fields are typed text (app.typed_numbers)
        self.made.append(self._gui.add_text(*args, **kwargs))
        return self.made[-1]


@pytest.fixture(scope="module")
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def test_gain_fields_rebuilt_from_two_threads_match_the_controller(server):
    s = Session(0.002, seed=1)
    panel = ControllerPanel(server.gui, s, view=None)
    panel.gui = rec = _Recording(server.gui)

    def student(i: int) -> None:  # a kind changed in the Controller tab
        panel._apply(elevation=("pid", "flc")[i % 2], pitch=("pid", "flc")[i % 2], gains={})

    def instructor(i: int) -> None:  # a lesson pushed: LessonPanel._resync
        panel.rebuild_gains()

    hammer(student, instructor)
    panel.rebuild_gains()  # what any later call starts from
    cfg = s.inputs.snapshot().config
    shown = [h.label for h in panel.gain_handles if hasattr(h, "label")]
    want = [f"{name} ({spec.unit})" for group, kind in _groups(cfg) for name, spec in gain_specs(kind, group).items()]
    assert shown == want
    kept = {id(h) for h in panel.gain_handles}
    assert all(viser_compat.is_removed(h) != (id(h) in kept) for h in rec.made), "an orphaned or lost gain field"


def test_gain_fields_of_the_final_state_without_a_last_rebuild(server):
    # The last call of either thread leaves the fields of the config it read under the lock.
    s = Session(0.002, seed=1)
    panel = ControllerPanel(server.gui, s, view=None)
    hammer(lambda i: panel._apply(elevation="pid", pitch="pid", gains={}), lambda i: panel.rebuild_gains(), n=50)
    assert [h.label for h in panel.gain_handles if hasattr(h, "label")][:1] == ["kp (N/rad)"]


# --------------------------------------------------------------------------- race 2: reset vs a lesson
def test_a_reset_never_mixes_two_lessons(monkeypatch):
    lesson = short_lesson()
    s = Session(0.002, seed=1)
    loop = LabLoop()
    loop.add(s)
    free_x0 = rest_state(Params())
    seen = []
    real_reset = s.run.reset

    def checked_reset(x0, which):  # what the loop resets to must belong to one state
        want = lesson.x0() if which is lesson else free_x0
        seen.append(which is lesson and np.allclose(x0, want) or which is None and np.allclose(x0, want))
        real_reset(x0, which)

    monkeypatch.setattr(s.run, "reset", checked_reset)

    def student(i: int) -> None:
        s.inputs.request_reset()

    def instructor(i: int) -> None:
        s.inputs.apply_lesson(lesson) if i % 2 == 0 else s.inputs.clear_lesson()

    stop = threading.Event()
    ticks = threading.Thread(target=lambda: [loop.tick(k / 60) for k in range(10**6) if not stop.is_set()])
    ticks.start()
    try:
        hammer(student, instructor)
    finally:
        stop.set()
        ticks.join(30)
    loop.tick(1e6)
    v = s.inputs.snapshot()
    assert seen and all(seen)
    assert s.run.values is v and s.run.clock_lesson is v.lesson is None  # the last was clear_lesson
    assert v.base_params == Params() and not v.locked


# --------------------------------------------------------------------------- race 3: a lock vs a change
def test_no_controller_change_passes_a_lock_set_meanwhile(monkeypatch):
    s = Session(0.002, seed=1)
    published = []
    real = s.inputs._publish

    def spy(old, commands=(), **changes):  # runs under the inputs' lock: `old` is what held
        new = real(old, commands, **changes)
        published.append((old.locked, old.config.elevation, new.config.elevation))
        return new

    monkeypatch.setattr(s.inputs, "_publish", spy)
    refused = []

    done = [0]

    def student(i: int) -> None:
        try:
            s.inputs.set_controller((PID, FLC)[i % 2])
        except ControlLocked:
            refused.append(i)
        done[0] = i + 1

    def instructor(i: int) -> None:
        s.inputs.set_locks({"controller"} if i % 3 == 0 else set())
        while done[0] < i and done[0] < N:  # keep pace with the student: the two must overlap
            time.sleep(0)

    hammer(student, instructor)
    changed_while_locked = [p for p in published if "controller" in p[0] and p[1] != p[2]]
    assert changed_while_locked == []
    # Both threads ran interleaved (how often the student met the lock is up to the scheduler:
    # a run where it never did still checks every change against the lock that held).
    assert len(refused) < N and len(published) > N
    assert [p[2] for p in published][-1] == s.inputs.snapshot().config.elevation


def test_a_gain_change_needs_only_gains_unlocked():
    s = Session(0.002, seed=1)
    s.inputs.set_locks({"controller"})
    gains = dataclasses.replace(FLC, gains={"elevation": {"ko": 12.0}})
    s.inputs.set_controller(gains)
    with pytest.raises(ControlLocked, match="controllers and options are locked"):
        s.inputs.set_controller(PID)
    assert s.inputs.snapshot().config == gains


# --------------------------------------------------------------------------- versions
def test_every_accepted_change_bumps_the_version_and_the_loop_takes_only_newer_ones():
    s = Session(0.002, config=None, seed=1)
    loop = LabLoop()
    loop.add(s)
    loop.tick(0.0)
    v0 = s.inputs.version
    assert s.run.values.version == v0 and s.inputs.take(v0) is None  # nothing newer: nothing to take
    with pytest.raises(RefusedChange):
        s.inputs.set_setpoint("elevation", 99.0)
    s.inputs.set_locks(set())  # no change
    assert s.inputs.version == v0
    s.inputs.set_setpoint("elevation", 10.0)
    s.inputs.set_speed(2.0)
    assert s.inputs.version == v0 + 2 and s.run.values.version == v0  # the loop has not looked yet
    old = s.inputs.snapshot()
    loop.tick(1 / 60)
    assert s.run.values is s.inputs.snapshot() and s.run.values.speed == 2.0
    assert old.speed == 2.0 and old.ref[1] == pytest.approx(np.radians(10.0))
    with pytest.raises(ValueError):
        old.ref[1] = 0.0  # a snapshot is shared: it cannot be changed in place


# --------------------------------------------------------------------------- logging
class _Client:
    client_id = 7

    def __init__(self):
        self.notes = []

    def add_notification(self, title, body, **kwargs):
        self.notes.append((title, body))


def test_a_failing_callback_logs_one_record_naming_its_session(caplog):
    client = _Client()

    def broken() -> None:
        raise KeyError("bug")

    with caplog.at_level(logging.ERROR, logger="uotcs_lab"):
        guarded(client, broken)(None)
    records = [r for r in caplog.records if r.name == "uotcs_lab"]
    assert len(records) == 1 and records[0].exc_info is not None
    assert records[0].session == 7 and "session 7" in records[0].getMessage()
    assert client.notes == [("Not applied", "'bug'")]


def test_a_failing_controller_logs_one_record_naming_its_session(caplog):
    class Broken:
        def reset(self):
            pass

        def update(self, *args):
            raise RuntimeError("bug")

    client = _Client()
    s = Session(0.002, config=None, client=client, seed=1)
    s.run.main.controller = Broken()
    loop = LabLoop()
    loop.add(s)
    with caplog.at_level(logging.ERROR, logger="uotcs_lab"):
        loop.tick(0.0)
        loop.tick(0.015)  # one controller sample
    records = [r for r in caplog.records if r.name == "uotcs_lab"]
    assert len(records) == 1 and records[0].session == 7 and "session 7" in records[0].getMessage()
    assert not s.inputs.snapshot().playing and client.notes[0][0] == "Controller error, paused"
