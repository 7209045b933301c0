"""Lessons, inputs and the instructor as a person uses them, in Chromium at 1280x720 and
1600x1000: the picker's groups and titles, the tab's title, typed gains (scientific
notation taken or refused with its range, "abc" put back), pushes both ways, a frozen
step row, the instructor's own tab, a broadcast kept until dismissed, the live class
overview and its CSV download. Each part is checked to lie inside the window at both
sizes; with UOTCS_SHOTS=1 it is also photographed into /tmp/lessons/ (a full-page
screenshot of software WebGL costs seconds: the suite runs without them)."""

from __future__ import annotations

import csv
import io
import os
import time

import pytest

from lab_page import close_toasts, lab_with_token, open_lesson_picker, open_tab, text_input, wait_until, widget_uuid
from uotcs_lab.classroom.instructor import (
    BROADCAST_LABEL,
    CSV_LABEL,
    MAX_MESSAGE,
    PUSH_LABEL,
    TOKEN_FIELD,
    UNLOCK_LABEL,
)
from uotcs_lab.panels.messages import DISMISS_LABEL

pytestmark = pytest.mark.browser

TOKEN = "browser-lessons-ux-token"
SIZES = ({"width": 1280, "height": 720}, {"width": 1600, "height": 1000})
SHOTS = "/tmp/lessons"
TAKE_SHOTS = os.environ.get("UOTCS_SHOTS") == "1"
FIG12 = "Fig. 12: pitch-only manoeuvre 0 → 5° at −30°"


@pytest.fixture(scope="module")
def lab(chromium_ready):
    with lab_with_token(TOKEN) as lab:
        yield lab


def _choose(page, session, label: str, option: str) -> None:
    page.locator(f'[id="{widget_uuid(session, label)}"]').click()
    page.get_by_role("option", name=option, exact=True).click()


def _shot(page, name: str) -> None:
    if not TAKE_SHOTS:
        return
    os.makedirs(SHOTS, exist_ok=True)
    size = page.viewport_size
    page.screenshot(path=f"{SHOTS}/{name}_{size['width']}x{size['height']}.png")


def _toast(page, text: str):
    page.locator(".mantine-Notification-root", has_text=text).first.wait_for(timeout=10_000)
    return page.locator(".mantine-Notification-root", has_text=text).first.inner_text()


def _type(page, session, label: str, text: str) -> None:
    field = text_input(page, widget_uuid(session, label))
    field.click()
    field.press("Control+a")
    field.type(text, delay=60)


_T0 = [time.monotonic()]


def _phase(name: str) -> None:
    # Where a slow run spends its time (pytest -s shows it).
    now = time.monotonic()
    print(f"[lessons ux] {name}: {now - _T0[0]:.1f} s")
    _T0[0] = now


def _shots(page, *parts) -> None:
    """(name, locator) pairs: each brought into view, checked to lie inside the window
    at this size, and photographed (with UOTCS_SHOTS=1)."""
    size = page.viewport_size
    for name, locator in parts:
        locator.scroll_into_view_if_needed()
        box = locator.bounding_box()
        assert box is not None and box["width"] > 0, f"{name}: not shown at {size}"
        assert -1 <= box["x"] and box["x"] + box["width"] <= size["width"] + 1, f"{name}: cut off at {size}: {box}"
        assert -1 <= box["y"] and box["y"] + box["height"] <= size["height"] + 1, f"{name}: cut off at {size}: {box}"
        _shot(page, name)


@pytest.mark.timeout(300)  # a long walk through the page; ~35-70 s at load 5, more when busier
def test_student_and_instructor_at_two_window_sizes(browser, lab, raw_tab):
    # One page, two window sizes (a resize re-renders the software WebGL view: two only).
    # The student's part at 1280x720, then 1600x1000 for its pictures and the instructor's
    # part, then 1280x720 again for the instructor's pictures.
    _T0[0] = time.monotonic()
    page, s = open_tab(browser, lab)
    _phase("page loaded")
    try:
        small, big = SIZES
        page.set_viewport_size(small)
        close_toasts(page)
        # --- the picker: groups, titles, a preview
        assert not page.get_by_role("button", name="load lesson").is_visible()  # folded: room for the tabs
        open_lesson_picker(page)
        assert s.view.lesson.picker.group.value == "Paper figures"  # the first group; the others in its list
        assert page.locator(f'[id="{widget_uuid(s, "lesson group")}"]').input_value() == "Paper figures"
        _choose(page, s, "lesson", FIG12)
        preview = page.get_by_text("fig12", exact=True).first  # the preview names the file
        preview.wait_for(timeout=10_000)
        _shots(page, ("picker", preview))
        _phase("picker")
        # --- typed gains, pushes both ways, a frozen row (in the free lab)
        _gains_pushes_and_a_frozen_row(page, s)
        _phase("gains, pushes, frozen row")
        page.set_viewport_size(big)
        page.wait_for_timeout(200)
        _shots(
            page,
            ("frozen_row", page.get_by_text("pitch — push at").first),
            ("picker", page.get_by_text("fig12", exact=True).first),
        )
        _refuse_abc(page, s)  # the refusal at this size too
        # --- the lesson loads; the tab's title names it
        page.get_by_role("button", name="load lesson").click()
        wait_until(
            lambda: s.inputs.snapshot().lesson is not None and s.inputs.snapshot().lesson.name == "fig12",
            15,
            page,
            "the lesson to load",
        )
        wait_until(lambda: page.title().startswith("Fig. 12"), 10, page, "the tab's title")
        page.get_by_text("Expected outcomes").first.wait_for(timeout=10_000)
        _phase("lesson loaded")
        # --- the instructor: its own tab, one click; a second tab runs fig11
        page.get_by_role("tab", name="Instructor").click()
        text_input(page, widget_uuid(s, TOKEN_FIELD)).fill(TOKEN)
        page.wait_for_timeout(300)
        page.get_by_role("button", name=UNLOCK_LABEL).click()
        page.get_by_role("button", name=PUSH_LABEL).wait_for(timeout=10_000)
        raw_tab(lab.port)
        wait_until(
            lambda: len(lab.live_sessions()) == 2 and all(x.view for x in lab.live_sessions()),
            15,
            page,
            "the second tab",
        )
        so = next(x for x in lab.live_sessions() if x is not s)
        so.view.lesson.load_named("fig11")
        tools = lab.desk._tools[id(s)][1]
        assert tools.lesson.value == "fig12"  # "lesson to push" starts at the running lesson
        wait_until(
            lambda: (
                "(you)" in tools.overview.content
                and "`fig11`" in tools.overview.content
                and "`fig12`" in tools.overview.content
            ),
            10,
            page,
            "both tabs in the overview",
        )
        first = tools.overview.content
        wait_until(lambda: tools.overview.content != first, 5, page, "the overview to move on (live)")
        page.get_by_text("(you)").first.wait_for(timeout=5_000)
        close_toasts(page)
        _phase("overview")
        with page.expect_download(timeout=15_000) as download:
            page.get_by_role("button", name=CSV_LABEL).click()
        rows = list(csv.DictReader(io.StringIO(open(download.value.path(), encoding="utf-8").read())))
        assert {r["lesson"] for r in rows} == {"fig11", "fig12"} and all(r["tab"].startswith("tab ") for r in rows)
        _phase("csv")
        # --- a broadcast stays in the message area until dismissed
        message = "Look at the pitch now"
        text_input(page, widget_uuid(s, f"message (≤ {MAX_MESSAGE} characters)")).fill(message)
        page.wait_for_timeout(300)
        page.get_by_role("button", name=BROADCAST_LABEL).click()
        _toast(page, message)
        toast = page.locator(".mantine-Notification-root", has_text=message)
        toast.first.locator(".mantine-Notification-closeButton").click(timeout=10_000)
        kept = page.locator("li", has_text=message)  # the area's list, not the toast
        kept.first.wait_for(timeout=10_000)
        wait_until(lambda: toast.count() == 0, 10, page, "the toast to go")
        assert so.inbox.messages[-1][1] == message
        overview = page.get_by_text("Class overview").first
        _shots(page, ("instructor", overview), ("message_area", kept.first))
        page.set_viewport_size(small)
        page.wait_for_timeout(200)
        _shots(page, ("instructor", overview), ("message_area", kept.first))
        assert kept.first.is_visible()  # the toast is gone, the message is not
        page.get_by_role("button", name=DISMISS_LABEL).click()
        wait_until(lambda: kept.count() == 0, 10, page, "the dismissed message to go")
        _phase("broadcast")
        assert not s.inbox.messages and so.inbox.messages  # each tab dismisses its own
    finally:
        page.close()


def _gains_pushes_and_a_frozen_row(page, s) -> None:
    page.get_by_role("tab", name="Controller").click()
    label = "ke (1/rad)"
    field = text_input(page, widget_uuid(s, label))
    field.wait_for(timeout=10_000)
    before = s.inputs.snapshot().config
    _type(page, s, label, "1e6")  # keystroke by keystroke: the "1" on the way must not be applied
    assert "ke = '1e6' is out of range; allowed 0 to" in _toast(page, "1e6")
    wait_until(lambda: field.input_value() == "0.5", 5, page, "the field to show the last valid value")
    assert s.inputs.snapshot().config == before  # nothing applied
    _shots(page, ("gain_refused", field))
    close_toasts(page)
    field.fill("2.5e-1")
    wait_until(
        lambda: s.inputs.snapshot().config.gains.get("elevation", {}).get("ke") == 0.25, 5, page, "2.5e-1 taken as 0.25"
    )
    # A step, then a push the other way round: its row is frozen and says why.
    s.inputs.set_setpoint("pitch", 5.0)
    wait_until(lambda: "pitch" in s.run.steps and s.run.t - s.run.steps["pitch"].t > 0.5, 10, page, "the step")
    page.get_by_role("tab", name="Rig").click()
    for axis in ("elevation", "pitch", "travel"):
        page.get_by_text(f"push {axis} (disturbance)").first.wait_for(timeout=5_000)
    page.get_by_role("button", name="−60°/s").click()  # pitch's (elevation and travel kick ±30°/s)
    wait_until(lambda: s.run.steps["pitch"].frozen("main") is not None, 5, page, "the push to freeze the row")
    assert s.run.steps["pitch"].frozen("main").reason == "push"
    note = page.get_by_text("pitch — push at").first
    note.wait_for(timeout=10_000)
    page.get_by_text("0→5°, frozen").first.wait_for(timeout=5_000)
    _shots(page, ("frozen_row", note))


def _refuse_abc(page, s) -> None:
    page.get_by_role("tab", name="Controller").click()
    field = text_input(page, widget_uuid(s, "ke (1/rad)"))
    field.fill("abc")
    assert "is not a number" in _toast(page, "abc")
    wait_until(lambda: field.input_value() == "0.25", 5, page, "the field to come back after abc")
    _shots(page, ("gain_refused", field))
    close_toasts(page)
