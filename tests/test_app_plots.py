"""The charts' numbers and their cost: nice y ticks, min/max columns, the history's memory
budget, replay of the record, and the wire traffic of a real tab (raw websocket)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from uotcs_core.control import ControllerConfig
from uotcs_lab.live.chart_data import AxisRange, column_width, merge_columns, minmax_columns, nice_ticks, without_gaps
from uotcs_lab.live.history import HISTORY_BUDGET_BYTES, HISTORY_SECONDS, RECORD_PERIOD, History
from uotcs_lab.live.loop import LabLoop
from uotcs_lab.panels.plots import COLUMNS, LIVE_WIDTH, chart_layout, tracked_axes
from uotcs_lab.live.replay import Replay
from uotcs_lab.live.session import Session

from test_app_session import run

_NICE = {1.0, 2.0, 5.0}
COL = {name: i for i, name in enumerate(History.COLUMNS)}


# ------------------------------------------------------------------ ticks
@pytest.mark.parametrize(
    "lo, hi, min_span",
    [
        (-30.0, 20.0, 10.0),
        (0.0, 0.0, 10.0),
        (-0.0004966, 0.0, 10.0),
        (0.0, 0.4, 0.2),
        (-2000.0, 1500.0, 20.0),
        (3.85e-17, 3.85e-17, 0.2),
        (-1.0, 179.0, 20.0),
        (0.11, 0.13, 0.2),
    ],
)
def test_every_range_gets_three_to_six_nice_ticks_that_hold_the_data(lo, hi, min_span):
    bottom, top, ticks = nice_ticks(lo, hi, min_span)
    assert 3 <= len(ticks) <= 6
    assert bottom == ticks[0] and top == ticks[-1] and bottom <= min(lo, hi) and top >= max(lo, hi)
    assert top - bottom >= min_span - 1e-9
    steps = np.diff(ticks)
    assert np.allclose(steps, steps[0])
    mantissa = steps[0] / 10 ** math.floor(math.log10(steps[0]))
    assert any(math.isclose(mantissa, m) for m in _NICE), steps[0]


def test_random_ranges_all_get_nice_ticks():
    rng = np.random.default_rng(1)
    for _ in range(2000):
        a, b = rng.normal(0, 10 ** rng.uniform(-3, 3), 2)
        bottom, top, ticks = nice_ticks(a, b, 10 ** rng.uniform(-3, 1))
        assert 3 <= len(ticks) <= 6 and bottom <= min(a, b) and top >= max(a, b)


def test_the_elevation_axis_that_showed_one_tick_now_shows_several():
    # The case: -30 .. +20 deg drew a single "0" tick.
    assert nice_ticks(-30.0, 20.0, 10.0)[2] == [-30.0, -20.0, -10.0, 0.0, 10.0, 20.0]


def test_the_axis_holds_still_while_the_data_fits_and_refits_when_it_leaves_or_shrinks():
    r = AxisRange(10.0)
    first = r.update(-30.0, 20.0)
    assert first is not None
    assert r.update(-25.0, 15.0) is None  # still inside and filling it
    moved = r.update(-25.0, 40.0)  # out at the top
    assert moved is not None and moved[1] >= 40.0
    small = r.update(0.0, 1.0)  # a tenth of the range: refit
    assert small is not None and small[1] - small[0] <= 15.0


# ------------------------------------------------------------------ columns
def test_min_max_columns_keep_a_one_sample_spike_and_follow_the_order_of_the_signal():
    t = np.arange(0.0, 30.0, RECORD_PERIOD)
    y = np.sin(t)
    y[777] = 9.0  # one sample
    x, ys = minmax_columns(t, y[None, :], LIVE_WIDTH)
    assert len(x) <= 2 * (30.0 / LIVE_WIDTH + 1) and len(x) <= 2 * COLUMNS
    assert ys.max() == 9.0 and ys.min() == pytest.approx(y.min())
    # A rising stretch: the min comes first in each column.
    rising = (x > 0.1) & (x < 1.2)
    pairs = ys[0, rising].reshape(-1, 2)
    assert np.all(pairs[:, 0] <= pairs[:, 1])


def test_columns_stay_put_when_the_window_moves_so_nothing_flickers():
    t = np.arange(0.0, 40.0, RECORD_PERIOD)
    y = np.cos(3 * t)[None, :]
    a = t <= 30.0
    b = (t >= 5.0) & (t <= 35.0)
    xa, ya = minmax_columns(t[a], y[:, a], LIVE_WIDTH)
    xb, yb = minmax_columns(t[b], y[:, b], LIVE_WIDTH)
    inner = (xa > 6.0) & (xa < 29.0)
    common = np.isin(xb, xa[inner])
    assert common.sum() == inner.sum()
    assert np.array_equal(yb[:, common], ya[:, inner])


def test_column_widths_double_and_never_exceed_the_count():
    for span in (0.1, 1.0, 29.9, 30.0, 120.0, 3600.0, 36000.0):
        w = column_width(span, COLUMNS)
        k = math.log2(w / 0.02)
        assert k == int(k) and span / w <= COLUMNS + 1e-9


def test_merged_archive_columns_keep_extremes():
    lo = np.array([[0.0, -1.0, 0.5, np.nan, 2.0, 1.0]])
    hi = lo + 1.0
    last = lo + 0.5
    x, ys = merge_columns(0.32, 0.16, 10, lo, hi, last)
    assert ys.min() == -1.0 and ys.max() == 3.0
    assert np.allclose(x[::2], (np.array([5, 6, 7]) + 0.25) * 0.32)


# ------------------------------------------------------------------ history budget
def _fill(h: History, seconds: float, spike_at: float | None = None) -> None:
    row = np.zeros(len(History.COLUMNS))
    for k in range(int(round(seconds / RECORD_PERIOD))):
        t = k * RECORD_PERIOD
        row[0] = t
        row[COL["elevation"]] = math.sin(0.1 * t)
        row[COL["Ff"]] = 5.0 if spike_at is not None and abs(t - spike_at) < 1e-9 else 0.2
        h.append(row)


def test_a_long_run_stays_within_the_budget_and_keeps_the_whole_run():
    h = History()
    _fill(h, 15 * 60.0, spike_at=100.0)  # 15 min: past the recent rows and two archive merges
    assert h.nbytes <= HISTORY_BUDGET_BYTES
    assert h.dropped > 0 and h.t_first == pytest.approx(15 * 60.0 - HISTORY_SECONDS, abs=0.03)
    x, ys = h.columns(0.0, h.t_last, ["elevation", "Ff"], column_width(h.t_last, COLUMNS))
    assert x[0] < 10.0 and x[-1] > 880.0 and len(x) <= 2 * COLUMNS
    assert ys[1].max() == 5.0  # the one-sample spike of minute 1.7 survives in the archive
    old = h.state_at(100.0)  # before the recent rows: interpolated from the archive
    assert old[0] == pytest.approx(100.0, abs=h.archive.width) and abs(old[COL["elevation"]] - math.sin(10.0)) < 0.1
    recent = h.state_at(700.01)
    assert recent[COL["elevation"]] == pytest.approx(math.sin(70.001), abs=1e-4)


def test_the_budget_lets_the_largest_allowed_lab_fit_in_memory():
    # uotcs-lab --max-sessions allows 500 tabs; each history at most HISTORY_BUDGET_BYTES.
    assert HISTORY_BUDGET_BYTES <= 6e6
    assert 500 * HISTORY_BUDGET_BYTES <= 3e9
    h = History()
    _fill(h, 4.0)
    assert h.nbytes < 0.5e6  # a short run holds little: both tiers grow on demand


def test_a_run_of_any_length_fits_the_archive_by_merging_bins():
    h = History(capacity=500, archive_bins=64, archive_bin_s=0.16)
    _fill(h, 2000.0, spike_at=1234.56)
    a = h.archive
    assert a.n <= 64 and a.width >= 2000.0 / 64
    assert np.nanmax(a.hi[:, COL["Ff"]]) == 5.0
    x, ys = h.columns(0.0, h.t_last, ["Ff"], column_width(h.t_last, COLUMNS))
    assert ys.max() == 5.0 and x[-1] > 1900.0
    rows = h.between(0.0, 2000.0)
    assert np.all(np.diff(rows[:, 0]) > 0) and rows[0, 0] < a.width and rows[-1, 0] > 1999.0


# ------------------------------------------------------------------ layouts
def test_setpoints_only_for_tracked_axes_and_ghost_only_in_compare_mode():
    assert tracked_axes(None) == frozenset()
    assert tracked_axes(ControllerConfig()) == {"elevation", "pitch"}
    assert tracked_axes(ControllerConfig(travel="pid")) == {"elevation", "pitch", "travel"}
    assert chart_layout("elevation", False, frozenset()) == ("measured",)
    assert chart_layout("travel", True, frozenset({"elevation"})) == ("ghost", "measured")
    assert chart_layout("thrust", False, frozenset()) == ("Ff", "Fb")


def test_a_gap_is_filled_from_the_series_it_was_forked_from_and_nothing_non_finite_is_left():
    n = np.nan
    ys = np.array([[n, n, 3.0, 4.0, n], [1.0, 2.0, 3.0, 4.0, 5.0], [n] * 5, [n, 1.0, np.inf, 2.0, n]])
    out = without_gaps(ys, [1, None, None, None])
    assert np.array_equal(out[0], [1.0, 2.0, 3.0, 4.0, 5.0])  # the ghost before it started: the main rig
    assert np.array_equal(out[2], np.zeros(5))  # nothing to hold: drawn at 0
    assert np.array_equal(out[3], [1.0, 1.0, 1.0, 2.0, 2.0])  # held from the point before (after, at the start)
    assert np.isnan(ys).sum() == 10  # the input is left alone


def test_switching_compare_on_never_hands_a_chart_a_nan(lab, raw_tab, no_tabs_left):
    """uPlot's y range is NaN once any point is: the chart went blank for 30 s (issue 24)."""
    from _labtools import open_session, wait_until

    tab, s = open_session(lab, raw_tab)
    assert wait_until(lambda: s.run.t > 3.0, 10.0)
    s.inputs.set_compare(True)
    assert wait_until(
        lambda: (
            s.view.plots.charts["elevation"].layout[0] == "ghost"
            and s.view.plots.charts["thrust"].layout[0] == "ghost Ff"
        ),
        5.0,
    )
    t = s.run.t
    assert wait_until(lambda: s.run.t > t + 1.0, 5.0)
    for axis, chart in s.view.plots.charts.items():
        data = np.vstack(chart.handle.data)
        assert np.isfinite(data).all(), (axis, chart.layout, np.isnan(data).sum(axis=1))


# ------------------------------------------------------------------ replay
class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def _paused_session(seconds: float = 6.0):
    loop = LabLoop()
    s = Session(loop.dt, seed=3)
    loop.add(s)
    t = run(loop, seconds)
    s.inputs.set_playing(False)
    t = run(loop, 0.1, t0=t)
    return loop, s, t


def test_replay_seeks_plays_at_its_speed_and_stops_at_the_end_of_the_record():
    loop, s, _ = _paused_session()
    clock = FakeClock()
    r = Replay(clock)
    assert r.advance(s.run) is None  # live
    r.seek(2.0)
    assert r.advance(s.run) == 2.0
    r.set_speed(2.0)
    r.play()
    r.advance(s.run)
    clock.now += 0.5
    assert r.advance(s.run) == pytest.approx(3.0)
    clock.now += 100.0
    end = r.advance(s.run)
    assert end == pytest.approx(s.run.history.t_last) and not r.playing
    assert r.span == (2.0, end)
    r.play()  # at the end of the record: play starts it again from the beginning
    assert r.advance(s.run) == 0.0 and r.playing
    clock.now += 0.5
    assert r.advance(s.run) == pytest.approx(1.0)  # at 2x
    with pytest.raises(ValueError, match="replay speed"):
        r.set_speed(10.0)


def test_replay_poses_come_from_the_record():
    loop, s, _ = _paused_session()
    h = s.run.history
    rows = h.last()
    i = int(np.searchsorted(rows[:, 0], 3.0))
    state = h.state_at(rows[i, 0])
    assert np.array_equal(state, rows[i], equal_nan=True)
    mid = h.state_at(0.5 * (rows[i, 0] + rows[i + 1, 0]))
    assert np.allclose(mid, 0.5 * (rows[i] + rows[i + 1]), equal_nan=True)


def test_playing_the_run_or_resetting_ends_the_replay():
    loop, s, t = _paused_session()
    r = Replay(FakeClock())
    r.advance(s.run)
    r.seek(1.0)
    assert r.advance(s.run) == 1.0
    s.inputs.set_playing(True)
    t = run(loop, 0.1, t0=t)
    assert r.advance(s.run) is None and r.span is None
    s.inputs.set_playing(False)
    t = run(loop, 0.1, t0=t)
    r.advance(s.run)
    r.seek(1.0)
    assert r.advance(s.run) == 1.0
    s.inputs.request_reset()
    run(loop, 0.1, t0=t)
    assert r.advance(s.run) is None


def test_back_to_live_plays_on_the_run_the_replay_paused_and_the_status_says_why_it_is_paused(
    lab, raw_tab, no_tabs_left
):
    """Issue 24: after "play replay" and "back to live" the status said "paused at 1×" and
    nothing more. A replay that paused a playing run says so (a notice, the status line)
    and "back to live" plays the run on; a run the student had paused stays paused."""
    from _labtools import markdowns, notified, open_session, wait_until

    tab, s = open_session(lab, raw_tab)
    assert wait_until(lambda: s.run.t > 1.0, 10.0)
    buttons = tab.widget_uuid("replay")
    tab.click(buttons, "play replay")
    assert wait_until(lambda: s.view.replay.replay.shown is not None and not s.run.values.playing, 5.0)
    held = s.run.t
    assert f"paused the live run at t = {held:.1f} s" in notified(tab, "paused the live run")["props"]["body"]
    assert wait_until(lambda: markdowns(tab, f"the replay paused the live run at t = {held:.1f} s"), 5.0)
    tab.click(buttons, "back to live")
    assert wait_until(lambda: s.inputs.snapshot().playing and s.run.t > held + 0.3, 5.0)
    assert s.view.replay.replay.shown is None

    tab.click(tab.widget_uuid("run"), "Pause")  # paused by the student: the replay leaves it so
    assert wait_until(lambda: not s.run.values.playing, 5.0)
    tab.click(buttons, "play replay")
    assert wait_until(lambda: markdowns(tab, "the live run stays paused"), 5.0)
    tab.click(buttons, "back to live")
    assert wait_until(lambda: s.view.replay.replay.shown is None, 5.0)
    time.sleep(0.3)
    assert not s.inputs.snapshot().playing


def test_the_recording_survives_a_controller_change():
    loop = LabLoop()
    s = Session(loop.dt, seed=3)
    loop.add(s)
    t = run(loop, 3.0)
    s.inputs.set_controller(ControllerConfig(elevation="pid", pitch="pid"))
    run(loop, 3.0, t0=t)
    rows = s.run.history.last()
    assert rows[0, 0] == 0.0 and rows[-1, 0] > 5.9
    assert np.all(np.diff(rows[:, 0]) > 0)


# ------------------------------------------------------------------ a real tab's traffic
def _count_frames(tab):
    """Record the length and arrival time of every frame the tab receives (the wire bytes)."""
    frames: list[tuple[float, int]] = []
    ws = tab.ws
    original = ws.recv

    def recv(*args, **kwargs):
        raw = original(*args, **kwargs)
        frames.append((time.monotonic(), len(raw)))
        return raw

    ws.recv = recv
    return frames


@pytest.fixture(scope="module")
def lab_options():
    return {"max_sessions": 2}


@pytest.mark.timing  # bytes per wall-clock second: never beside a software-rendered page
def test_a_tab_costs_at_most_half_a_megabit_and_nothing_while_paused(lab, raw_tab, no_tabs_left):
    from _labtools import open_session

    tab, s = open_session(lab, raw_tab)
    frames = _count_frames(tab)
    tab.set_widget(tab.widget_uuid("elevation setpoint (deg)"), 20.0)
    s.inputs.set_compare(True)  # the ghost too: everything the charts can show
    time.sleep(1.5)
    t0 = time.monotonic()
    time.sleep(3.0)
    t1 = time.monotonic()
    sent = sum(n for t, n in frames if t0 <= t < t1)
    mbit_s = sent * 8 / (t1 - t0) / 1e6
    assert 0.05 < mbit_s <= 0.5, mbit_s
    plots = s.view.plots
    assert plots.charts["elevation"].layout == ("ghost", "setpoint", "measured")
    s.inputs.set_playing(False)
    time.sleep(0.8)
    t2 = time.monotonic()
    time.sleep(1.5)
    paused = sum(n for t, n in frames if t2 <= t < time.monotonic()) / 1.5
    assert paused < 2000, paused  # bytes/s: a paused run sends (almost) nothing


def test_the_whole_run_window_shows_the_run_from_its_start_and_a_bogus_window_is_refused(lab, raw_tab, no_tabs_left):
    from _labtools import notified, open_session, wait_until

    tab, s = open_session(lab, raw_tab)
    assert wait_until(lambda: s.run.t > 1.0, 10.0)
    menu = tab.widget_uuid("plots show")
    tab.set_widget(menu, "last 3 hours")
    body = notified(tab, "last 3 hours")["props"]["body"]  # the message guard's, or the panel's own
    assert "whole run" in body
    assert s.view.plots.window == "last 30 s"
    tab.set_widget(menu, "whole run")
    assert wait_until(lambda: s.view.plots.window == "whole run", 5.0)
    elevation = s.view.plots.charts["elevation"]
    assert wait_until(lambda: elevation.sent is not None and elevation.sent[1] == "whole run", 5.0)
    x = elevation.handle.data[0]
    assert x[0] < 0.5 and x[-1] > 0.5 and len(x) <= 2 * COLUMNS
