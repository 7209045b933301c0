"""The instructor tools in a real browser (Debian's Chromium), two tabs at once: without
the token the tools are not in the page, a wrong token is refused, the right one
unlocks them, and a lesson pushed from one tab shows in the other's lesson panel."""

from __future__ import annotations

import pytest

from uotcs_lab.classroom.instructor import PUSH_LABEL, TOKEN_FIELD, UNLOCK_LABEL
from lab_page import close_toasts, lab_with_token, open_tab, text_input, wait_until, widget_uuid

pytestmark = pytest.mark.browser

TOKEN = "browser-test-token-2024"
FIG11_TITLE = "Fig. 11: elevation −30° → 0°, FLC against PID"


@pytest.fixture(scope="module")
def lab(chromium_ready):
    with lab_with_token(TOKEN) as lab:
        yield lab


def _unlock(page, session, token: str) -> None:
    field = text_input(page, widget_uuid(session, TOKEN_FIELD))
    field.fill(token)
    page.wait_for_timeout(300)  # the typed value reaches the server before the click
    page.get_by_role("button", name=UNLOCK_LABEL).click()


def test_instructor_pushes_a_lesson_that_the_other_tab_shows(browser, lab):
    # The instructor's tab alone first (software WebGL: every open page costs cores).
    page_a, sa = open_tab(browser, lab)
    page_b = None
    try:
        assert page_a.get_by_text(PUSH_LABEL).count() == 0  # not hidden: absent
        page_a.get_by_text("Instructor", exact=True).first.click()
        field = text_input(page_a, widget_uuid(sa, TOKEN_FIELD))
        field.wait_for(timeout=10_000)
        # The token field is masked (viser has no password input: CSS does it).
        assert field.evaluate("e => getComputedStyle(e).webkitTextSecurity") == "disc"

        _unlock(page_a, sa, "not-the-right-token")
        page_a.get_by_text("wrong instructor token").first.wait_for(timeout=10_000)
        page_a.wait_for_timeout(300)
        assert not sa.instructor and page_a.get_by_text(PUSH_LABEL).count() == 0
        assert field.input_value() == ""  # cleared after the attempt, right or wrong
        close_toasts(page_a)

        _unlock(page_a, sa, TOKEN)
        push = page_a.get_by_role("button", name=PUSH_LABEL)
        push.wait_for(timeout=10_000)
        assert sa.instructor

        # A student's tab: no tools in its page, whatever the instructor's tab has.
        page_b, sb = open_tab(browser, lab, reuse_first=False)
        assert page_b.get_by_text(PUSH_LABEL).count() == 0 and not sb.instructor
        page_a.get_by_text("2 session(s) connected").wait_for(timeout=10_000)
        page_a.locator(f'[id="{widget_uuid(sa, "lesson to push")}"]').click()
        page_a.get_by_role("option", name="fig11", exact=True).click()
        wait_until(lambda: lab.desk._tools[id(sa)][1].lesson.value == "fig11", 5, page_a, "the choice")
        push.click()
        wait_until(
            lambda: sb.inputs.snapshot().lesson is not None and sb.inputs.snapshot().lesson.name == "fig11",
            15,
            page_b,
            "the push",
        )
        page_a.close()
        page_a = None

        page_b.get_by_text(FIG11_TITLE).first.wait_for(timeout=15_000)
        page_b.get_by_text("Expected outcomes").first.wait_for(timeout=10_000)
        assert page_b.get_by_text(PUSH_LABEL).count() == 0  # the student's tab still has no tools
        slider = page_b.locator("label", has_text="elevation setpoint (deg)").first.get_attribute("for")
        wait_until(
            lambda: (
                page_b.locator(f'[id="{slider}"] [role=slider]').get_attribute("data-disabled") is not None
                or page_b.locator(f'[id="{slider}"]').get_attribute("data-disabled") is not None
            ),
            10,
            page_b,
            "the locked setpoint slider to grey out",
        )
    finally:
        for page in (page_a, page_b):
            if page is not None and not page.is_closed():
                page.close()
