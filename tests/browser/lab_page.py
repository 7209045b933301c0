"""Helpers for driving the lab's page in Chromium (viser's DOM: Mantine widgets)."""

from __future__ import annotations

import contextlib
import io
import os
import re
import time

import numpy as np


# The tests' labs light the rig without viser's environment map (uotcs-lab --lighting plain):
# filtering the HDRI in software WebGL took ~4 core-seconds of every page opening. The
# map is viser's own default, drawn by none of our code; the lab serves it by default and
# the docs' screenshots show it. UOTCS_TEST_LIGHTING=full brings it back.
TEST_LIGHTING = os.environ.get("UOTCS_TEST_LIGHTING", "plain")


def open_tab(browser, lab, *, reuse_first: bool = True, timeout: float = 45.0, page=None):
    """Open the lab in a page (``page``, or one of ``browser``'s); return (page, session)
    once the server has its session."""
    before = set(lab.sessions)
    if page is None:
        page = (
            browser.pages[0]
            if reuse_first and browser.pages and browser.pages[0].url == "about:blank"
            else browser.new_page()
        )
    page.goto(f"http://127.0.0.1:{lab.port}/")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        new = [cid for cid, s in lab.sessions.items() if cid not in before and s is not None]
        if new and lab.sessions[new[0]].view is not None:
            page.get_by_text("elevation setpoint (deg)").first.wait_for(timeout=20_000)
            close_toasts(page)
            return page, lab.sessions[new[0]]
        page.wait_for_timeout(200)
    raise AssertionError(f"no session for the new tab within {timeout} s (clients: {lab.server.get_clients()})")


def close_toasts(page) -> None:
    """Close viser's notifications (e.g. 'Software WebGL rendering detected')."""
    for button in page.locator(".mantine-Notification-closeButton").all():
        try:
            button.click(timeout=1000)
        except Exception:
            pass


def open_lesson_picker(page) -> None:
    """Unfold the lesson picker (folded in a tab that starts without a lesson), as a student does."""
    from uotcs_lab.panels.lesson import PICKER_FOLDER

    if not page.get_by_role("button", name="load lesson").is_visible():
        page.get_by_text(PICKER_FOLDER, exact=True).first.click()
        page.get_by_role("button", name="load lesson").wait_for(timeout=10_000)


def slider_thumb(page, label: str):
    """The Mantine slider thumb that belongs to ``label`` (aria-label is empty)."""
    target = page.locator("label", has_text=label).first.get_attribute("for")
    return page.locator(f'[id="{target}"] [role=slider]')


def control(page, label: str):
    """The input whose label is exactly ``label`` (Mantine ties them by ``for``/``id``)."""
    exact = page.locator("label").filter(has_text=re.compile(rf"^{re.escape(label)}$")).first
    return page.locator(f'[id="{exact.get_attribute("for")}"]')


def choose(page, label: str, option: str) -> None:
    """Pick ``option`` (its text, from the start) in the dropdown labelled ``label``, as a
    student does: open the list, click the entry."""
    box = control(page, label)
    box.scroll_into_view_if_needed()
    box.click()
    page.get_by_role("option").filter(has_text=re.compile(rf"^{re.escape(option)}")).first.click()


def view_picture(page) -> np.ndarray:
    """The 3D view (left of the control panel) as an RGB array."""
    import imageio.v3 as iio

    png = page.screenshot(clip={"x": 200, "y": 120, "width": 420, "height": 520})
    return iio.imread(io.BytesIO(png))[..., :3].astype(float)


def wait_until(predicate, timeout: float, page=None, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        if page is not None:
            page.wait_for_timeout(100)
        else:
            time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@contextlib.contextmanager
def lab_with_token(token: str):
    """A lab on a free loopback port with a known instructor token (conftest's ``lab`` has
    a random one), stopped afterwards."""
    from uotcs_lab.main import Lab

    lab = Lab("127.0.0.1", 0, max_sessions=4, instructor_token=token, lighting=TEST_LIGHTING)
    try:
        assert lab.ready.wait(30), "the lab's loop did not start"
        yield lab
    finally:
        lab.stop()


def widget_uuid(session, label: str) -> str:
    """The uuid of this tab's widget labelled ``label`` (server side)."""
    from uotcs_lab import viser_compat

    for h in viser_compat.input_widgets(session.client):
        if getattr(h, "label", None) == label:
            return viser_compat.widget_uuid(h)
    raise AssertionError(f"no widget {label!r} in this tab")


def elevation_series(page) -> np.ndarray:
    """The simulated elevation (deg) of the page's run so far, from the lab's own CSV
    download (the View tab's "download run as CSV"): what a page shows, with no server access."""
    import csv

    page.get_by_role("tab", name="View").click()
    with page.expect_download(timeout=30_000) as info:
        page.get_by_role("button", name="download run as CSV").click()
    with open(info.value.path(), encoding="utf-8") as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))  # the rig line first
    col = rows[0].index("elevation_deg")
    return np.array([float(r[col]) for r in rows[1:]])


def raise_elevation_setpoint(page, settle_ms: int) -> tuple[float, float, float]:
    """Press the elevation setpoint slider up 20 degrees from the keyboard, as a student can,
    and wait ``settle_ms``; returns (simulated elevation before, after, in deg -- the lab's CSV --
    and the fraction of the view's pixels that changed by more than 30 levels)."""
    start = elevation_series(page)[-1]
    page.get_by_role("tab", name="Setpoints").click()
    before = view_picture(page)
    thumb = slider_thumb(page, "elevation setpoint (deg)")
    thumb.focus()
    for _ in range(40):  # 0.5 deg per key: +20 deg
        thumb.press("ArrowRight")
    page.wait_for_timeout(settle_ms)
    after = view_picture(page)
    return start, elevation_series(page)[-1], float(np.mean(np.abs(after - before) > 30.0))


def field_by_label(page, label: str):
    """The <input> of viser's text field labelled ``label``, found in the page alone."""
    return text_input(page, page.locator("label", has_text=label).first.get_attribute("for"))


def text_input(page, uuid: str):
    """The <input> of viser's text field ``uuid``: it has no id, its row holds <label for=uuid>."""
    return page.locator(f'div:has(> div > p > label[for="{uuid}"]) input')
