"""The health monitor and a mystery fault round in Chromium (issue 27, items 3-4).

One walk with two pages (a student's and the instructor's) and a raw second student: the
monitor panel (its switch, chart and verdict), the instructor hiding it, a round handed out
from the instructor's page, the student's form, the truth and the score, the monitor's verdict
of the fault and its mark on the 3D rig (a red guard around the back rotor), and the
instructor's overview scoring both students. Set UOTCS_SHOTS=1 to keep the screenshots in
/tmp/monitor_shots.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from lab_page import close_toasts, control, lab_with_token, open_tab, text_input, wait_until, widget_uuid
from uotcs_core.experiments.lessons import load_lesson
from uotcs_core.experiments.mystery import NO_FAULT, Assignment
from uotcs_lab.classroom.diagnosis_desk import HAND_OUT_LABEL, HIDE_MONITOR_LABEL, SEED_FIELD
from uotcs_lab.classroom.instructor import TOKEN_FIELD, UNLOCK_LABEL
from uotcs_lab.panels.diagnose import (
    CHART_TITLE,
    COMPONENT_FIELD,
    HIDDEN_BY_INSTRUCTOR,
    HIDDEN_UNTIL_REVEALED,
    MONITOR_LABEL,
    ONSET_FIELD,
    SIZE_FIELD,
    SUBMIT_LABEL,
)

pytestmark = pytest.mark.browser
TOKEN = "browser-monitor-token-0123"
SHOTS = "/tmp/monitor_shots"
TAKE_SHOTS = os.environ.get("UOTCS_SHOTS") == "1"


def _shot(page, name: str) -> None:
    if TAKE_SHOTS:
        os.makedirs(SHOTS, exist_ok=True)
        page.screenshot(path=f"{SHOTS}/{name}.png")


def _toast(page, text: str) -> str:
    toast = page.locator(".mantine-Notification-root", has_text=text).first
    toast.wait_for(timeout=15_000)
    return toast.inner_text()


def _red(page) -> int:
    """Pixels of the 3D view in the mark's red (LIMIT_COLOR, 215 25 28, shaded): red, little
    green or blue (the front motor's 205 55 45 is not)."""
    import io

    import imageio.v3 as iio

    box = page.locator("canvas").first.bounding_box()
    png = page.screenshot(clip={k: box[k] for k in ("x", "y", "width", "height")})
    picture = iio.imread(io.BytesIO(png))[..., :3].astype(float)
    r, g, b = picture[..., 0], picture[..., 1], picture[..., 2]
    return int(np.count_nonzero((r > 110) & (g < 0.2 * r) & (b < 0.2 * r)))


def _seed(lesson, student: str, other: str) -> int:
    """A seed that gives ``student`` a back rotor's loss starting early and ``other`` a fault too."""
    for seed in range(5000):
        a = Assignment.checked(list(lesson.mystery.faults), lesson.mystery.onset_s, lesson.mystery.sizes, seed)
        d = a.draw(student)
        if d.name == "back rotor thrust loss" and d.t_s < 9.0 and a.draw(other).choice is not None:
            return seed
    raise AssertionError("no seed of 5000 gives the walk its draws")


@pytest.mark.timeout(300)
def test_the_monitor_and_a_mystery_fault_round_in_the_browser(browser, raw_tab):
    t0 = time.monotonic()

    def phase(name: str) -> None:
        print(f"  {time.monotonic() - t0:6.1f} s  {name}")

    with lab_with_token(TOKEN) as lab:
        page, s = open_tab(browser, lab)
        teacher_page, teacher = open_tab(browser, lab, reuse_first=False)
        # --- the instructor unlocks (its own page)
        teacher_page.get_by_role("tab", name="Instructor").click()
        text_input(teacher_page, widget_uuid(teacher, TOKEN_FIELD)).fill(TOKEN)
        teacher_page.wait_for_timeout(300)
        teacher_page.get_by_role("button", name=UNLOCK_LABEL).click()
        teacher_page.get_by_text("Fault diagnosis: the monitor, mystery faults").first.click()
        teacher_page.get_by_role("button", name=HAND_OUT_LABEL).wait_for(timeout=15_000)
        phase("pages open, instructor unlocked")
        # --- the student's monitor: the switch, then the verdict and the chart
        page.bring_to_front()
        page.get_by_role("tab", name="Diagnose").click()
        page.get_by_text(MONITOR_LABEL).first.click()
        page.get_by_text("No fault detected").first.wait_for(timeout=20_000)
        assert page.locator(".u-title", has_text=CHART_TITLE).count() == 1  # uPlot's chart, drawn
        close_toasts(page)
        _shot(page, "1_monitor_on")
        phase("monitor on")
        # --- the instructor hides it: the student sees why, and no switch
        teacher_page.get_by_text(HIDE_MONITOR_LABEL).first.click()
        page.get_by_text(HIDDEN_BY_INSTRUCTOR.strip("*")).first.wait_for(timeout=10_000)
        assert not page.get_by_text(MONITOR_LABEL).first.is_visible()
        assert not page.get_by_text("No fault detected").first.is_visible()
        teacher_page.get_by_text(HIDE_MONITOR_LABEL).first.click()
        page.get_by_text(MONITOR_LABEL).first.wait_for(timeout=10_000)
        phase("hidden and shown again")
        # --- a second student (a raw tab), then the round from the instructor's page
        raw = raw_tab(lab.port)
        wait_until(
            lambda: len(lab.live_sessions()) == 3 and all(x.view for x in lab.live_sessions()),
            20,
            page,
            "the second student's tab",
        )
        s2 = next(x for x in lab.live_sessions() if x is not s and x is not teacher)
        lesson = load_lesson("mystery_fault")
        seed = _seed(lesson, lab.desk.tab_name(s), lab.desk.tab_name(s2))
        box = control(teacher_page, SEED_FIELD)
        box.fill(str(seed))
        box.press("Tab")
        wait_until(lambda: lab.desk._tools[id(teacher)][1].diagnosis.seed.value == seed, 10, teacher_page, "the seed")
        teacher_page.get_by_role("button", name=HAND_OUT_LABEL).click()
        page.bring_to_front()
        _toast(page, "A mystery fault round")
        page.get_by_text(HIDDEN_UNTIL_REVEALED.strip("*")[:60]).first.wait_for(timeout=10_000)
        assert not page.get_by_text("No fault detected").first.is_visible()
        s.inputs.set_speed(4.0)  # (the walk's own hurry: the lesson's routine at 4x)
        draw = s.mystery.assignment.draw(lab.desk.tab_name(s))  # the test knows it; the page must not
        wait_until(lambda: s.run.t > draw.t_s + 2.0, 30, page, "the fault's onset")
        assert draw.words() not in page.content()
        close_toasts(page)
        _shot(page, "2_round_hidden")
        phase("round handed out, fault flying hidden")
        # --- the student's diagnosis, in the form
        page.get_by_text("Mystery fault", exact=True).first.scroll_into_view_if_needed()
        assert s.view.handles["diagnose"].kind.value == "thrust loss"  # the kind's first choice: left as it is
        control(page, COMPONENT_FIELD).click()
        page.get_by_role("option", name="back rotor", exact=True).click()
        for label, value in ((ONSET_FIELD, draw.t_s + 0.5), (SIZE_FIELD, draw.size * 1.2)):
            field = control(page, label)
            field.fill(f"{value:.2f}")
            field.press("Tab")
        wait_until(
            lambda: s.view.handles["diagnose"].size.value == pytest.approx(draw.size * 1.2, abs=0.01),
            10,
            page,
            "the size to arrive",
        )
        before = _red(page)
        page.get_by_role("button", name=SUBMIT_LABEL).click()
        assert "Correct!" in _toast(page, "Diagnosis submitted")
        page.get_by_text(f"The truth: {draw.words()}").first.wait_for(timeout=10_000)
        phase("submitted")
        # --- revealed: the monitor (its switch still on) names the fault and marks the rotor
        page.get_by_text("Fault: back rotor thrust loss").first.wait_for(timeout=30_000)
        wait_until(lambda: "back rotor" in s.view.scene.marks, 10, page, "the mark")
        close_toasts(page)
        # The red guard ring around the back rotor, in the 3D view's pixels: the view draws at
        # 5 fps and half resolution in the tests, so the ring's pixels (68-200 more red ones,
        # seen) arrive over a few frames; without a ring the count stays where it was.
        wait_until(lambda: _red(page) > before + 40, 15, page, "the red ring in the 3D view")
        after = _red(page)
        _shot(page, "3_revealed_and_marked")
        assert after > before + 40, (before, after)
        phase("marked")
        # --- the second student submits; the instructor's overview scores both
        raw.set_widget(raw.widget_uuid(COMPONENT_FIELD), NO_FAULT)
        time.sleep(0.3)
        raw.click(raw.widget_uuid(SUBMIT_LABEL))
        teacher_page.bring_to_front()
        scored = teacher_page.get_by_text("2 of 2 tab(s) submitted, 1 correct").first
        scored.wait_for(timeout=15_000)
        scored.scroll_into_view_if_needed()
        assert teacher_page.get_by_text(s2.mystery.truth.words()).count() >= 1
        close_toasts(teacher_page)
        _shot(teacher_page, "4_overview")
    print(f"\nmonitor browser walk: {time.monotonic() - t0:.1f} s")
