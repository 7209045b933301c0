"""Compare mode as a student meets it, in Chromium at 1280x720: tick "show a ghost
helicopter", step the elevation setpoint, and the page (not the simulation) shows

- the ghost posed by its own simulation on every scene push: the ghost's elevation node
  in the scene messages the page received follows the ghost's flight, not the main rig's
  limits (issue 24: it was posed only while the main rig sat at a limit);
- every chart keeps its curves and y axis from the moment compare is switched on: uPlot's
  y scale is finite and the main and ghost series hold finite points (issue 24: the
  ghost's columns were NaN before it started, uPlot's min/max became NaN and the charts
  went blank until the NaN had left the 30 s window);
- the step table has a main and a ghost row for the step, and the legend that tells the
  lines apart is on screen without scrolling.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import zstandard

from lab_page import close_toasts, open_tab, wait_until

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_lab import decode_frame  # noqa: E402  the lab's own client decodes frames the same way

pytestmark = pytest.mark.browser

SHOTS = Path("/tmp/compare")
GHOST_ELEVATION_NODE = "/ghost/travel/elevation"

# Each chart's series as uPlot holds them (viser registers its charts as testpoints).
CHART_SERIES_JS = """() => Object.values(window.__viserTestpoints?.uplots || {}).map(({chart}) => ({
  title: chart.root.querySelector('.u-title')?.textContent || '',
  ymin: chart.scales.y.min, ymax: chart.scales.y.max,
  series: chart.series.slice(1).map((s, i) => ({label: s.label, dash: s.dash || null, stroke: String(typeof s.stroke === 'function' ? s.stroke(chart, i + 1) : s.stroke), width: s.width,
    finite: Array.from(chart.data[i + 1] || []).filter(v => Number.isFinite(v)).length,
    n: (chart.data[i + 1] || []).length})),
  connected: chart.root.isConnected}))"""


class SceneWire:
    """The elevation the page was told for the ghost, from the websocket frames it received."""

    def __init__(self, page):
        self.dctx = zstandard.ZstdDecompressor()
        self.ghost_elevation: list[float] = []  # deg, in the order the page received them
        page.on("websocket", lambda ws: ws.on("framereceived", self._frame))

    def _frame(self, payload) -> None:
        if isinstance(payload, str) or len(payload) < 16:
            return
        try:
            messages = decode_frame(payload, self.dctx)
        except Exception:  # not a viser frame: nothing to read
            return
        for m in messages:
            if m.get("name") != GHOST_ELEVATION_NODE:
                continue
            wxyz = m.get("wxyz") or (m.get("updates") or {}).get("wxyz")
            if wxyz is not None:  # Ry(-eps): (cos(eps/2), 0, -sin(eps/2), 0)
                self.ghost_elevation.append(math.degrees(-2.0 * math.atan2(wxyz[2], wxyz[0])))


def charts(page) -> dict:
    return {c["title"]: c for c in page.evaluate(CHART_SERIES_JS)}


def _blank(got: dict) -> list[str]:
    """What is wrong with the charts: a y scale that is not finite, a series with no point."""
    bad = []
    for title, c in got.items():
        if not (
            isinstance(c["ymin"], (int, float))
            and isinstance(c["ymax"], (int, float))
            and math.isfinite(c["ymin"])
            and math.isfinite(c["ymax"])
        ):
            bad.append(f"{title}: y scale {c['ymin']}..{c['ymax']}")
        for s in c["series"]:
            if s["label"] and s["finite"] < max(2, s["n"] // 2):
                bad.append(f"{title}: {s['label']} has {s['finite']} finite points of {s['n']}")
    return bad


@pytest.fixture(scope="module")
def compare_tab(browser, lab):
    page = browser.new_page()
    page.set_viewport_size({"width": 1280, "height": 720})
    wire = SceneWire(page)
    page, s = open_tab(browser, lab, page=page)
    yield page, s, wire
    page.close()


@pytest.mark.timeout(300)  # a long walk through the page; ~35-70 s at load 5, more when busier
def test_compare_mode_poses_the_ghost_and_keeps_every_curve(compare_tab):
    page, s, wire = compare_tab
    SHOTS.mkdir(exist_ok=True)
    wait_until(lambda: s.run.t > 8.0, 30, page, "a few seconds of run before the ghost")  # history to plot
    page.get_by_role("tab", name="Controller").click()
    close_toasts(page)
    page.get_by_text("show a ghost helicopter").click()
    wait_until(lambda: s.run.ghost is not None and s.view.ghost_scene is not None, 10, page, "the ghost")
    started = s.run.t
    s.inputs.set_setpoint("elevation", 15.0)  # main (FLC) and ghost (PID) climb apart, far from any limit
    wait_until(lambda: s.run.t > started + 3.0, 20, page, "3 s of compare mode")
    page.wait_for_timeout(1500)  # the charts' next refresh has reached the page
    got = charts(page)
    page.screenshot(path=str(SHOTS / "compare_1280x720.png"))
    assert not _blank(got), _blank(got)
    labels = {t: [x["label"] for x in c["series"]] for t, c in got.items()}
    for title in ("elevation (deg)", "pitch (deg)"):
        assert "ghost" in labels[title] and title.split()[0] in labels[title], labels[title]
        styles = {x["label"]: (x["stroke"], x["width"], x["dash"]) for x in got[title]["series"]}
        assert styles["ghost"] != styles[title.split()[0]]  # told apart by colour and line
    assert {"ghost Ff", "ghost Fb", "Ff", "Fb"} <= set(labels["thrust per motor (N)"])
    legend = page.locator(".lab-legend").first.bounding_box()
    assert legend is not None and legend["y"] + legend["height"] <= 720, legend  # read without scrolling

    # The ghost climbed in the page's scene as its own simulation flew it, also once the
    # main rig has left every limit (its motors saturate in the climb's first second).
    wait_until(lambda: s.run.t > started + 9.0, 30, page, "the climb to end")
    page.wait_for_timeout(1000)  # the last pushes have reached the page
    flown = math.degrees(s.run.ghost.x[1])
    seen = np.array(wire.ghost_elevation)
    assert len(seen) > 10 and np.ptp(seen) > 5.0, f"the ghost's drawn elevation spans {np.ptp(seen):.2f} deg"
    assert abs(seen[-1] - flown) < 0.5, f"the page draws the ghost at {seen[-1]:.2f} deg, it flies at {flown:.2f}"

    # The step table has a row for each rig.
    wait_until(
        lambda: page.locator("table").filter(has_text="ghost").filter(has_text="main").count() >= 1,
        10,
        page,
        "the step table's main and ghost rows on the page",
    )


TABS_JS = """() => Array.from(document.querySelectorAll('[role=tablist]')).map(list => {
  const tabs = Array.from(list.querySelectorAll('[role=tab]'));
  return {labels: tabs.map(t => t.textContent), rows: new Set(tabs.map(t => Math.round(t.getBoundingClientRect().top))).size,
          overflow: list.scrollWidth - list.clientWidth};
})"""
TABLES_JS = """() => Array.from(document.querySelectorAll('table.lab-studio')).map(t =>
  ({caption: t.caption ? t.caption.textContent : '', over: t.getBoundingClientRect().right - t.parentElement.getBoundingClientRect().right,
    scroll: t.parentElement.scrollWidth - t.parentElement.clientWidth}))"""


@pytest.mark.parametrize("width, height", [(1280, 720), (1600, 1000)])
def test_a_laptop_screen_shows_the_tabs_on_one_row_and_their_content_in_the_upper_half(compare_tab, width, height):
    """Issue 24: at 1280x720 the lesson and simulation folders took ~400 px, every tab's
    content started at y ≈ 560 and the tab bar wrapped onto two rows; the Studio's run list
    was wider than its panel."""
    page, s, _ = compare_tab
    page.set_viewport_size({"width": width, "height": height})
    page.get_by_role("tab", name="Setpoints").click()
    page.wait_for_timeout(800)
    main = [t for t in page.evaluate(TABS_JS) if "Setpoints" in t["labels"]][0]
    assert main["rows"] == 1 and main["overflow"] <= 2, main
    first = page.get_by_text("elevation setpoint (deg)").first.bounding_box()
    assert first is not None and first["y"] < 0.55 * height, (first, height)  # the upper half, below the header
    page.screenshot(path=str(SHOTS / f"layout_setpoints_{width}x{height}.png"))
    page.get_by_role("tab", name="Studio").click()
    if not s.view.handles["studio"].runs:
        page.get_by_role("button", name="simulate").first.click()
        wait_until(lambda: len(s.view.handles["studio"].runs) >= 1, 30, page, "a studio run")
    page.get_by_text("Run list (the text of the overlay chart)").first.scroll_into_view_if_needed()
    page.wait_for_timeout(800)
    tables = page.evaluate(TABLES_JS)
    assert tables and all(t["over"] <= 1 and t["scroll"] <= 1 for t in tables), tables
    page.screenshot(path=str(SHOTS / f"layout_studio_{width}x{height}.png"))
    page.get_by_role("tab", name="Setpoints").click()


NOTE_JS = """() => Array.from(document.querySelectorAll('.mantine-Notification-root'))
  .filter(n => n.textContent.includes('Software WebGL rendering detected')).length"""


def test_the_software_webgl_notice_shows_once_per_browser_and_closes_itself(compare_tab, lab):
    """viser shows it on every load with no GPU and never closes it (issue 24); the lab
    keeps it for a few seconds the first time a browser opens the lab, then never again."""
    import time

    from uotcs_lab.viser_compat import _WEBGL_NOTE_MS

    page, _, _ = compare_tab
    page.evaluate("() => window.localStorage.removeItem('uotcs-lab.software-webgl-noted')")
    page.reload()
    wait_until(lambda: page.evaluate(NOTE_JS) == 1, 30, page, "viser's notice on a first visit")
    shown = time.monotonic()
    wait_until(lambda: page.evaluate(NOTE_JS) == 0, _WEBGL_NOTE_MS / 1000 + 10, page, "the notice to close itself")
    assert time.monotonic() - shown > _WEBGL_NOTE_MS / 1000 - 3.0  # it was there to be read
    page.reload()
    page.get_by_text("elevation setpoint (deg)").first.wait_for(timeout=30_000)
    seen = []
    for _ in range(20):  # 2 s after the panel is up: closed as it appears, if it appears at all
        seen.append(page.evaluate(NOTE_JS))
        page.wait_for_timeout(100)
    assert seen[-1] == 0 and sum(seen) <= 5, seen
