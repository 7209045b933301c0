"""The charts and the replay in Chromium, at 1280x720 and 1600x1000: every y axis has at
least three labelled ticks, the x axes say "time (s)", Fb is dashed, setpoints only where
a controller tracks; scrubbing the timeline pauses the run and replays rig and plots from
the record, "play replay" moves on, the replayed span downloads as CSV."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from lab_page import close_toasts, open_tab, slider_thumb, wait_until
from uotcs_lab.panels.replay import REPLAY_BUTTONS, TIMELINE_LABEL

pytestmark = pytest.mark.browser

SHOTS = "/tmp/plots"
# What uPlot made of each chart (viser registers them as testpoints).
CHARTS_JS = """() => Object.values(window.__viserTestpoints?.uplots || {}).map(({chart}) => {
  const r = chart.root.getBoundingClientRect();
  return {title: chart.root.querySelector('.u-title')?.textContent || '', splits: chart.axes[1]._splits || [],
          values: chart.axes[1]._values || [], xlabel: chart.axes[0].label, ymin: chart.scales.y.min,
          ymax: chart.scales.y.max, xmin: chart.scales.x.min, xmax: chart.scales.x.max,
          series: chart.series.slice(1).map(s => ({label: s.label, dash: s.dash || null, show: s.show})),
          connected: chart.root.isConnected, left: r.left, right: r.right, top: r.top, bottom: r.bottom, height: chart.bbox.height};
})"""


def charts(page) -> dict:
    return {c["title"]: c for c in page.evaluate(CHARTS_JS)}


@pytest.fixture(scope="module")
def tab(browser, lab):
    return open_tab(browser, lab)


@pytest.mark.parametrize("width, height", [(1280, 720), (1600, 1000)])
def test_every_chart_has_labelled_ticks_a_time_axis_and_styled_lines(tab, width, height):
    page, s = tab
    page.set_viewport_size({"width": width, "height": height})
    s.inputs.set_setpoint("elevation", 20.0)  # a step: the elevation axis spans −30 … +20
    wait_until(lambda: s.run.t > 6.0 and math.degrees(s.run.main.x[1]) > 0.0, 30, page, "the rig to climb")
    close_toasts(page)
    # The charts have caught up with the run (a loaded machine's browser can lag seconds).
    wait_until(lambda: all(c["xmax"] > s.run.t - 3.0 for c in charts(page).values()), 30, page, "fresh charts")

    def _spanned() -> bool:  # the chart's window holds the climb (a late page may show an earlier one)
        e = charts(page)["elevation (deg)"]
        rows = s.run.history.between(e["xmin"], e["xmax"])
        return len(rows) > 0 and np.ptp(np.degrees(rows[:, 2])) > 10.0

    wait_until(_spanned, 30, page, "the elevation chart to show the climb")
    got = charts(page)
    page.screenshot(path=f"{SHOTS}/plots_{width}x{height}.png")
    assert set(got) == {"elevation (deg)", "pitch (deg)", "travel (deg)", "thrust per motor (N)"}, list(got)
    for title, c in got.items():
        inside = [v for v in c["splits"] if c["ymin"] - 1e-9 <= v <= c["ymax"] + 1e-9]
        labels = [v for v in c["values"] if v not in (None, "")]
        assert len(inside) >= 3 and len(labels) >= 3, (title, c["splits"], c["values"])
        assert c["xlabel"] == "time (s)", title
        assert 0 <= c["left"] and c["right"] <= width, (title, c["left"], c["right"])
        assert c["height"] > 40, title  # a plot area, not a sliver
    # The elevation step's span, several ticks over it (the issue showed a lone "0").
    e = got["elevation (deg)"]
    rows = s.run.history.between(e["xmin"], e["xmax"])
    shown = np.degrees(rows[:, [2, 8]])
    assert e["ymin"] <= shown.min() and e["ymax"] >= shown.max() and np.ptp(shown) > 10.0, (e, shown.min(), shown.max())
    assert len(e["splits"]) >= 4
    labels = {t: [x["label"] for x in c["series"]] for t, c in got.items()}
    assert "setpoint" in labels["elevation (deg)"] and "setpoint" in labels["pitch (deg)"]
    assert "setpoint" not in labels["travel (deg)"]  # travel is free under the default FLC
    thrust = {x["label"]: x["dash"] for x in got["thrust per motor (N)"]["series"]}
    assert thrust["Ff"] is None and thrust["Fb"], thrust


def test_scrubbing_replays_the_rig_and_the_plots_and_exports_the_span(tab):
    page, s = tab
    page.set_viewport_size({"width": 1280, "height": 720})
    wait_until(lambda: s.run.t > 8.0, 30, page, "8 s of run")
    view = s.view
    thumb = slider_thumb(page, TIMELINE_LABEL)
    replay = view.replay.replay

    def near_two_seconds() -> bool:
        # Keys merge into fewer updates on a loaded machine: the replay is where the timeline says.
        return (
            replay.shown is not None
            and 0.5 < replay.shown < 3.5
            and abs(replay.shown - view.replay.timeline.value) < 0.05
        )

    for attempt in range(3):  # a key lost while the page was busy: press again, as a student would
        thumb.scroll_into_view_if_needed()
        thumb.focus()
        thumb.press("Home")  # the start of the record: the rig at rest, far from where it is now
        try:
            # Shown before stepping on, as a student sees it: merged with the first arrow
            # key, 0 s was never shown and the span began at 0.1 s (failed once in CI).
            wait_until(lambda: replay.shown == 0.0, 10, page, "the replay at the record's start")
            for _ in range(20):
                thumb.press("ArrowRight")  # 0.1 s each
            wait_until(near_two_seconds, 10, page, "the replay near 2 s")
            break
        except AssertionError:
            if attempt == 2:
                raise
    wait_until(lambda: not s.inputs.snapshot().playing, 10, page, "the run to pause")
    page.wait_for_timeout(600)
    t_r = replay.shown
    row = s.run.history.state_at(t_r)
    assert np.allclose(view.scene.q, row[1:4], atol=1e-9)  # the rig drawn is the record's, not the run's
    assert abs(math.degrees(view.scene.q[1] - s.run.main.x[1])) > 5.0
    elevation = charts(page)["elevation (deg)"]
    assert elevation["xmax"] == pytest.approx(t_r, abs=0.4)  # the plots' window ends at the replayed time
    page.screenshot(path=f"{SHOTS}/replay_1280x720.png")

    page.get_by_role("button", name=REPLAY_BUTTONS[0]).click()
    wait_until(lambda: replay.shown > t_r + 1.0, 20, page, "the replay to play on")
    page.get_by_role("button", name=REPLAY_BUTTONS[1]).click()
    span = replay.span
    assert span[0] == 0.0 and span[1] > t_r + 1.0  # from Home (0 s) to where the replay played
    with page.expect_download(timeout=15_000) as dl:
        page.get_by_role("button", name="download replayed span (CSV)").click()
    text = open(dl.value.path()).read()
    assert text.startswith("# uotcs rig: {")  # the rig it was flown on, as the run's CSV says it (`uotcs identify`)
    rows = list(csv.DictReader(io.StringIO(text.split("\n", 1)[1])))
    t = [float(r["t_s"]) for r in rows]
    lo, hi = replay.span
    assert t[0] == pytest.approx(lo, abs=0.03) and t[-1] == pytest.approx(hi, abs=0.03) and len(t) > 40

    page.get_by_role("button", name=REPLAY_BUTTONS[2]).click()
    wait_until(lambda: replay.shown is None, 10, page, "back to live")
    wait_until(lambda: s.inputs.snapshot().playing, 10, page, "the run the replay paused playing on")
    # The run moves on between a drawn frame and the next step: near, not equal.
    wait_until(lambda: np.allclose(view.scene.q, s.run.main.x[:3], atol=5e-3), 10, page, "the live pose again")
