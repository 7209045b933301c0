"""A closed tab's memory goes back, and a tab's run list is bounded (issue 29), on a real
lab with raw websocket tabs.

Six Studio tabs of 20 runs each grew the lab by 28 MB a closed tab in a straight line: a
closed tab's session, panels and widgets point at each other, and only a full pass of
Python's cyclic collector frees them -- rare in a lab (``app.memory``). The tests turn
the automatic collector off while the tabs close (as good as "the lab has not run a full
collection yet") and count what is still alive through weak references: the Studio's
runs must go at the close itself, the sessions (their histories, widgets, callbacks)
within seconds, collected by the lab.
"""

from __future__ import annotations

import gc
import logging
import time
import weakref

import pytest

from _labtools import notified, open_session, wait_until


@pytest.fixture(scope="module")
def lab_options() -> dict:
    return {"max_sessions": 4}


def _simulate(tab, panel, times: int) -> None:
    """Press "simulate" in the tab ``times`` times, each once the previous run is in."""
    button = tab.widget_uuid("simulate")
    first = len(panel.runs.ids()) and panel.runs.ids()[-1]
    for k in range(1, times + 1):
        tab.click(button)
        assert wait_until(lambda: (panel.runs.ids() or [0])[-1] == first + k and not panel.job.busy, 60), (
            f"run {first + k} never came"
        )


@pytest.fixture
def no_automatic_collection():
    """The cyclic collector's automatic passes off (explicit ``gc.collect()`` still works)."""
    was = gc.isenabled()
    gc.disable()
    yield
    if was:
        gc.enable()


def test_closed_studio_tabs_leave_no_session_or_run_behind(lab, raw_tab, no_tabs_left, no_automatic_collection):
    sessions, runs, held = [], [], []
    tabs = []
    for _ in range(3):
        tab, s = open_session(lab, raw_tab)
        panel = s.view.handles["studio"]
        _simulate(tab, panel, 3)
        tabs.append(tab)
        sessions.append(weakref.ref(s))
        runs += [weakref.ref(run) for _, (_, run) in panel.runs]
        held += [weakref.ref(s.run.history), weakref.ref(panel)]
        del s, panel
    assert len(runs) == 9 and all(r() is not None for r in runs)
    for tab in tabs:
        tab.close()
    assert wait_until(lambda: not lab.sessions, 10)
    # The runs (~1.4 MB each) go with the close itself, before any collection.
    assert wait_until(lambda: all(r() is None for r in runs), 5), (
        f"{sum(r() is not None for r in runs)} of 9 runs of closed tabs still alive"
    )
    # The sessions, their histories and panels: the lab collects them within seconds.
    assert wait_until(lambda: all(r() is None for r in sessions + held), 10), (
        f"{sum(r() is not None for r in sessions)} of 3 closed sessions still alive"
    )
    assert wait_until(lambda: lab.reaper.alive() == 0 and lab.reaper.stats["released"] >= 3, 5), lab.reaper.stats


def test_the_run_list_keeps_the_newest_runs_and_says_so(
    lab, raw_tab, no_tabs_left, monkeypatch, no_automatic_collection
):
    from uotcs_lab.panels import studio as studio_panel

    monkeypatch.setattr(studio_panel, "MAX_RUNS", 3)  # the lab keeps 20; 3 shows the same in 5 runs
    tab, s = open_session(lab, raw_tab)
    panel = s.view.handles["studio"]
    _simulate(tab, panel, 3)
    first = weakref.ref(panel.runs[1])
    _simulate(tab, panel, 2)
    assert panel.runs.ids() == [3, 4, 5] and sorted(panel.boxes) == [3, 4, 5] and sorted(panel.designs) == [3, 4, 5]
    assert panel.pick.options == tuple(f"run {k}: {panel.runs[k].label}" for k in (3, 4, 5))
    assert panel.pick.value in panel.pick.options and "run 1:" not in panel.table.content
    assert first() is None  # dropped, not merely hidden
    assert "run 2 dropped from the list (it keeps the newest 3)" in panel.status.content
    note = notified(tab, studio_panel.DROPPED_TITLE)
    assert "keeps the newest 3 runs: run 1 went" in note["props"]["body"]
    time.sleep(0.5)
    # Told once (at most once a minute), not at every run.
    assert (
        sum(
            m.get("type") == "NotificationShowMessage" and m["props"]["title"] == studio_panel.DROPPED_TITLE
            for m in list(tab.messages)
        )
        == 1
    )
    tab.close()


def test_the_reaper_retries_a_session_still_held_then_says_so(caplog):
    from uotcs_lab.server.memory import Reaper

    class Thing:
        pass

    reaper = Reaper(first_delay=0.05, retry_delays=(0.05, 0.05), min_interval=0.0, trim=lambda: False)
    held, gone = Thing(), Thing()
    keep = [held]
    reaper.closed(held)
    reaper.closed(gone)
    del held, gone
    try:
        with caplog.at_level(logging.WARNING, logger="uotcs_lab"):
            assert wait_until(lambda: reaper.stats["held"] == 1, 5)
        assert reaper.stats["released"] == 1 and reaper.stats["collections"] >= 3
        assert any("still in memory" in r.getMessage() for r in caplog.records)
    finally:
        reaper.stop()
    assert keep  # held on purpose until here
