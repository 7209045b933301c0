"""Issue 24, item 4 "Names" in a real browser at 1280x720: the instructor locks a control
with a reason, a student's tab opened after the lock reads who locked what and why, the
student types a name, and the instructor's class overview shows it (as typed, no markup).
Screenshots go to /tmp/names/."""

from __future__ import annotations

from pathlib import Path

import pytest

from uotcs_lab.classroom.instructor import CONTROL_FIELD, LOCK_LABEL, REASON_FIELD, TOKEN_FIELD, UNLOCK_LABEL
from uotcs_lab.panels.name import NAME_LABEL
from lab_page import choose, close_toasts, lab_with_token, open_tab, text_input, wait_until, widget_uuid

pytestmark = pytest.mark.browser

TOKEN = "browser-names-token-2024"
SHOTS = Path("/tmp/names")
SIZE = {"width": 1280, "height": 720}  # the trial's screen
NAME = "Ann O'Brien <b>"
REASON = "watch the demo first"


@pytest.fixture(scope="module")
def lab(chromium_ready):
    with lab_with_token(TOKEN) as lab:
        yield lab


def test_a_name_reaches_the_overview_and_a_lock_its_reason_in_a_tab_opened_later(browser, lab):
    SHOTS.mkdir(parents=True, exist_ok=True)
    teacher = browser.new_page()
    teacher.set_viewport_size(SIZE)
    student = None
    try:
        teacher, st = open_tab(browser, lab, page=teacher)
        teacher.get_by_text("Instructor", exact=True).first.click()
        text_input(teacher, widget_uuid(st, TOKEN_FIELD)).fill(TOKEN)
        teacher.wait_for_timeout(300)  # the typed token reaches the server before the click
        teacher.get_by_role("button", name=UNLOCK_LABEL).click()
        teacher.get_by_text("Class overview").first.wait_for(timeout=10_000)
        # Lock the elevation setpoint, with a reason, before the student's tab exists.
        choose(teacher, CONTROL_FIELD, "elevation setpoint")
        text_input(teacher, widget_uuid(st, REASON_FIELD)).fill(REASON)
        teacher.wait_for_timeout(300)
        teacher.get_by_role("button", name="lock", exact=True).click()
        wait_until(lambda: lab.desk.lock_reasons() == {"elevation_setpoint": REASON}, 5, teacher, "the lock")

        student = browser.new_page()
        student.set_viewport_size(SIZE)
        student, ss = open_tab(browser, lab, page=student)
        # Who locked what and why, in the lesson panel of a tab opened after the lock.
        notice = student.get_by_text(f"elevation setpoint — {REASON}").first
        notice.wait_for(timeout=10_000)
        assert notice.is_visible()
        assert student.get_by_text("Locked by the instructor:").first.is_visible()
        assert student.get_by_text("the lab is free").count() == 0
        slider = student.locator("label", has_text="elevation setpoint (deg)").first.get_attribute("for")
        wait_until(
            lambda: (
                student.locator(f'[id="{slider}"]').get_attribute("data-disabled") is not None
                or student.locator(f'[id="{slider}"] [role=slider]').get_attribute("data-disabled") is not None
            ),
            10,
            student,
            "the locked slider to grey out",
        )
        assert ss.view.handles["setpoints"]["elevation"].hint == f"Locked by the instructor — {REASON}"
        # The student types a name; it is taken once the typing pauses.
        field = text_input(student, widget_uuid(ss, NAME_LABEL))
        assert field.is_visible()  # at the top of the controls, at 1280x720
        field.fill(NAME)
        wait_until(lambda: ss.display_name == NAME, 10, student, "the name to reach the server")
        close_toasts(student)
        student.screenshot(path=str(SHOTS / "student_after_lock.png"))

        # The instructor's overview shows it as typed (escaped: no bold, no tag).
        cell = teacher.get_by_role("cell", name=NAME, exact=True)
        cell.wait_for(timeout=10_000)
        cell.scroll_into_view_if_needed()
        assert cell.is_visible() and teacher.locator("td b").count() == 0
        row = teacher.get_by_role("row").filter(has=cell)
        assert f"tab {ss.client.client_id}" in row.inner_text()  # the tab id beside the name
        close_toasts(teacher)
        teacher.screenshot(path=str(SHOTS / "instructor_overview.png"))
    finally:
        lab.desk._set_control_here("elevation_setpoint", None)
        for page in (teacher, student):
            if page is not None and not page.is_closed():
                page.close()
