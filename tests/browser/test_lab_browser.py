"""The lab in a real browser (Debian's Chromium, software WebGL): the page connects and
renders, the elevation slider moves the simulated and the drawn helicopter, two tabs are
isolated, the CSV download arrives, compare mode draws the ghost. Then, at 1280x720, what
the page shows is what the lab does (issue 24, item 5): a slider's box keeps what was
typed and refuses it naming the range (app.slider_boxes), the PNG of the view is the view
on screen (app.panels.export), a cold page draws the rig opaque and says while its
lighting loads (assets/lab.css)."""

from __future__ import annotations

import csv
import io
import math
import os

import numpy as np
import pytest

from lab_page import close_toasts, open_tab, slider_thumb, view_picture, wait_until
from uotcs_core.simulation import CSV_COLUMNS

pytestmark = pytest.mark.browser
SHOTS = os.environ.get("UOTCS_HONESTY_SHOTS", "/tmp/honesty")  # screenshots of the issue-24 checks
ELEVATION = "elevation setpoint (deg)"


@pytest.fixture(scope="module")
def first(browser, lab):
    page, session = open_tab(browser, lab)
    return page, session


def test_page_loads_and_client_connects(first, lab):
    page, session = first
    assert len(lab.server.get_clients()) >= 1  # counted after its first camera message
    assert page.locator("canvas").count() >= 1
    assert session.client is not None and session.view is not None


def test_elevation_slider_moves_the_rig_and_the_picture(first):
    page, s = first
    wait_until(lambda: s.run.t > 1.0, 20, page, "the simulation to run")
    rest = math.degrees(s.run.main.x[1])
    before = view_picture(page)
    thumb = slider_thumb(page, "elevation setpoint (deg)")
    thumb.focus()
    for _ in range(40):  # 0.5 deg per key: +20 deg
        thumb.press("ArrowRight")
    wait_until(lambda: math.degrees(s.inputs.snapshot().ref[1]) > rest + 19.0, 10, page, "the setpoint to arrive")
    wait_until(lambda: math.degrees(s.run.main.x[1]) > rest + 10.0, 20, page, "the rig to climb")
    page.wait_for_timeout(500)
    after = view_picture(page)
    changed = np.mean(np.abs(after - before) > 30.0)
    assert changed > 0.002, f"only {changed:.2%} of the view's pixels changed"


def test_two_tabs_are_isolated(first, browser, lab):
    page1, s1 = first
    page2, s2 = open_tab(browser, lab, reuse_first=False)
    try:
        assert s1 is not s2 and s1.client.client_id != s2.client.client_id
        ref1 = s1.inputs.snapshot().ref.copy()
        thumb = slider_thumb(page2, "pitch setpoint (deg)")
        thumb.focus()
        for _ in range(10):
            thumb.press("ArrowLeft")
        wait_until(lambda: math.degrees(s2.inputs.snapshot().ref[2]) < -4.5, 10, page2, "tab 2's setpoint")
        page1.wait_for_timeout(300)
        assert np.array_equal(s1.inputs.snapshot().ref, ref1)
        assert slider_thumb(page1, "pitch setpoint (deg)").get_attribute("aria-valuenow") == "0"
    finally:
        page2.close()
    wait_until(lambda: s2 not in lab.loop.sessions(), 10, page1, "the closed tab's session to go")


def test_csv_download_arrives_and_parses(first):
    page, s = first
    page.get_by_role("tab", name="View").click()
    with page.expect_download(timeout=20_000) as info:
        page.get_by_role("button", name="download run as CSV").click()
    rig, text = open(info.value.path(), encoding="utf-8").read().split("\n", 1)
    assert rig.startswith("# uotcs rig: ") and '"source": "uotcs-lab"' in rig  # the rig it flew on (uotcs identify)
    rows = list(csv.reader(io.StringIO(text)))
    assert tuple(rows[0][: len(CSV_COLUMNS)]) == CSV_COLUMNS
    data = np.array([[float(v) if v else np.nan for v in r[: len(CSV_COLUMNS)]] for r in rows[1:]])
    assert len(data) > 50 and np.all(np.diff(data[:, 0]) > 0)
    assert np.nanmax(data[:, CSV_COLUMNS.index("elevation_deg")]) > np.nanmin(data[:, 2]) + 5.0


def test_compare_mode_draws_the_ghost(first):
    page, s = first
    page.get_by_role("tab", name="Controller").click()
    close_toasts(page)
    before = view_picture(page)
    page.get_by_text("show a ghost helicopter").click()
    wait_until(lambda: s.run.ghost is not None and s.view.ghost_scene is not None, 10, page, "the ghost")
    page.wait_for_timeout(800)
    after = view_picture(page)
    assert np.mean(np.abs(after - before) > 20.0) > 0.002
    wait_until(
        lambda: np.isfinite(s.run.history.last(1)[0, s.run.history.COLUMNS.index("ghost_elevation")]),
        5,
        page,
        "the ghost's trace",
    )


def _box(page, label: str):
    """The number box beside the slider labelled ``label``."""
    uuid = page.locator("label", has_text=label).first.get_attribute("for")
    return page.locator(f'div:has(> [id="{uuid}"]) .mantine-NumberInput-root input').first


def test_a_setpoint_box_keeps_the_text_typed_and_refuses_a_non_number_or_a_number_out_of_range(first):
    """Before: "abc" emptied the box with no message, "-1e9" became −19° (Mantine drops the
    letters and sends every prefix), "-100" was clamped to −45° when the box lost focus."""
    page, s = first
    os.makedirs(SHOTS, exist_ok=True)
    page.set_viewport_size({"width": 1280, "height": 720})  # a laptop's, as the trial's (the tests below too)
    page.get_by_role("tab", name="Setpoints").click()
    close_toasts(page)
    box, thumb = _box(page, ELEVATION), slider_thumb(page, ELEVATION)

    def setpoint() -> float:
        return math.degrees(s.inputs.snapshot().ref[1])

    start = setpoint()
    # "abc" is taken once the typing pauses, "-1e9" when the box loses focus (Tab), where
    # Mantine clamped an out-of-range number to the slider's end.
    for text, words, then in (("abc", "is not a number", None), ("-1e9", "is out of range", "Tab")):
        box.select_text()  # focus, all selected: what is typed replaces the value
        box.type(text, delay=30)
        assert box.input_value() == text  # as typed: nothing dropped, nothing sent yet
        if then:
            box.press(then)
        note = page.locator(".mantine-Notification-root", has_text=f"'{text}'")
        note.first.wait_for(timeout=5_000)
        said = note.first.inner_text()
        assert words in said and "-45 to 45 deg" in said, said
        wait_until(
            lambda: box.input_value() == thumb.get_attribute("aria-valuenow"),
            5,
            page,
            "the value in force back in the box",
        )
        assert setpoint() == pytest.approx(start), f"{text!r} moved the setpoint"
        if text == "-1e9":
            page.screenshot(path=f"{SHOTS}/setpoint_box_refused_1280x720.png")
    box.select_text()
    box.type("2e1", delay=30)  # scientific notation is a number: taken on Enter
    box.press("Enter")
    wait_until(lambda: setpoint() == pytest.approx(20.0), 5, page, "the setpoint at 20°")
    wait_until(lambda: box.input_value() == "20", 5, page, "the box showing 20")


def test_the_png_of_the_view_is_the_view_on_screen_at_the_canvas_resolution(first):
    """Before: the PNG had the canvas's drawing-buffer size from the camera message (viser
    lowers it on a slow GPU: 373x504 for a 498x672 canvas; half in these tests' pages,
    ?fixedDpr=0.5) and was pulled back from the page's camera when part of a rig would
    be cut off, so it was framed otherwise than the screen."""
    import imageio.v3 as iio

    page, s = first
    page.get_by_role("button", name="Pause", exact=True).click()  # a still rig: screen and PNG alike
    wait_until(lambda: not s.run.values.playing, 10, page, "the run to pause")
    page.get_by_role("tab", name="View").click()
    close_toasts(page)
    page.wait_for_timeout(800)
    box = page.evaluate("""() => { const r = document.querySelector("canvas[data-engine]").getBoundingClientRect();
        return {x: r.x, y: r.y, width: r.width, height: r.height, dpr: window.devicePixelRatio}; }""")
    clip = {"x": round(box["x"]), "y": round(box["y"]), "width": round(box["width"]), "height": round(box["height"])}
    screen = iio.imread(io.BytesIO(page.screenshot(clip=clip)))
    with page.expect_download(timeout=30_000) as info:
        page.get_by_role("button", name="download PNG of the view").click()
    png = iio.imread(info.value.path())
    iio.imwrite(f"{SHOTS}/png_of_the_view.png", png)
    iio.imwrite(f"{SHOTS}/png_of_the_view_screen.png", screen)
    assert png.shape[:2] == (round(box["height"] * box["dpr"]), round(box["width"] * box["dpr"])), (png.shape, box)
    h, w = min(png.shape[0], screen.shape[0]), min(png.shape[1], screen.shape[1])  # a fractional canvas edge
    assert abs(png.shape[0] - screen.shape[0]) <= 1 and abs(png.shape[1] - screen.shape[1]) <= 1
    png, screen = png[:h, :w], screen[:h, :w]
    alpha = png[..., 3:4] / 255.0  # transparent where nothing is drawn: the page shows white there
    drawn = png[..., :3] * alpha + 255.0 * (1.0 - alpha)
    differs = np.abs(drawn - screen[..., :3].astype(float)).max(axis=2) > 48.0
    differs[-110:, :110] = False  # the page's orientation gizmo, not part of the scene
    assert differs.mean() < 0.03, f"{100 * differs.mean():.1f} % of the PNG differs from the screen"


_CANVAS_STATE = """() => { const c = document.querySelector("canvas[data-engine]");
    return {inline: c.style.opacity, computed: getComputedStyle(c).opacity,
            label: getComputedStyle(document.body, "::after").content}; }"""


def test_a_cold_page_draws_the_rig_opaque_and_says_so_while_its_lighting_loads(first):
    """Before: viser held the 3D canvas at 5 % opacity until its environment map was
    decoded and filtered (8-20 s in software WebGL, complete after 20-33 s: its
    HDRJPGEnvironment sets the canvas's inline opacity to 0.05, then fades it to 1), the
    rig drawn pale with nothing said. Here that fade is played on the tests' page (plain
    lighting: no map, no fade of its own), as a page with the default lighting gets it;
    benchmarks/bench_cold_page.py times a real cold page."""
    page, _ = first
    canvas = 'document.querySelector("canvas[data-engine]")'
    assert page.evaluate(_CANVAS_STATE)["label"] == "none"
    for step in ("0.05", "0.24", "0.81"):
        page.evaluate(f"() => {{ {canvas}.style.opacity = {step!r}; }}")
        loading = page.evaluate(_CANVAS_STATE)
        assert loading["computed"] == "1" and "loading its lighting" in loading["label"], (step, loading)
    page.screenshot(path=f"{SHOTS}/cold_page_loading_1280x720.png")
    page.evaluate(f"() => {{ {canvas}.style.opacity = '1'; }}")
    done = page.evaluate(_CANVAS_STATE)
    assert done["computed"] == "1" and done["label"] == "none", done
