"""``uotcs-lab --workers 2`` in Chromium: two pages on one port, served by two processes, one class.

The parent runs in this process (its hub tells which worker has which page); the
workers are real processes, so everything is read from the pages themselves: the second
page's slider lifts its helicopter (the lab's CSV) and changes its picture, and the
instructor in the first page broadcasts a message that the second page -- in the other
process -- shows, with both tabs in the class overview.
"""

from __future__ import annotations

import pytest

from lab_page import TEST_LIGHTING, close_toasts, field_by_label, raise_elevation_setpoint, wait_until
from uotcs_lab.classroom.instructor import BROADCAST_LABEL, MAX_MESSAGE, TOKEN_FIELD, UNLOCK_LABEL

pytestmark = pytest.mark.browser
TOKEN = "workers-browser-test-token"


@pytest.fixture(scope="module")
def pool(chromium_ready):
    from uotcs_lab.server.workers import WorkerPool

    pool = WorkerPool(["--lighting", TEST_LIGHTING], "127.0.0.1", 0, workers=2, max_sessions=4, token=TOKEN)
    try:
        assert pool.wait_ready(120), "the workers did not get ready"
        pool.start()
        yield pool
    finally:
        pool.stop()


def _open(browser, pool):
    page = browser.new_page()
    page.goto(f"http://127.0.0.1:{pool.port}/")
    page.get_by_text("elevation setpoint (deg)").first.wait_for(timeout=45_000)
    close_toasts(page)
    return page


def test_two_pages_on_two_workers_are_one_class(browser, pool):
    page_a = _open(browser, pool)
    page_b = _open(browser, pool)
    try:
        wait_until(lambda: pool.hub.status()["per_worker"] == {0: 1, 1: 1}, 10, page_a, "a page in each worker")

        # The second page: its slider lifts its own helicopter, and its picture changes.
        page_b.wait_for_timeout(1500)
        start, climbed, changed = raise_elevation_setpoint(page_b, 5000)
        assert climbed > start + 8.0, f"the simulated elevation went from {start:.1f}° to {climbed:.1f}°"
        assert changed > 0.002, "the view did not change"

        # The first page unlocks the instructor tools and broadcasts; the other process's page shows it.
        page_a.get_by_role("tab", name="Instructor").click()
        field_by_label(page_a, TOKEN_FIELD).fill(TOKEN)
        page_a.wait_for_timeout(300)  # the typed value reaches the server before the click
        page_a.get_by_role("button", name=UNLOCK_LABEL).click()
        page_a.get_by_role("button", name=BROADCAST_LABEL).wait_for(timeout=10_000)
        page_a.get_by_text("2 session(s) connected").first.wait_for(timeout=10_000)
        page_a.get_by_text("tab 1.").first.wait_for(timeout=10_000)  # the other worker's tab, in the overview
        message = "Both workers hear this"
        field_by_label(page_a, f"message (≤ {MAX_MESSAGE} characters)").fill(message)
        page_a.wait_for_timeout(300)
        page_a.get_by_role("button", name=BROADCAST_LABEL).click()
        page_b.locator(".mantine-Notification-root", has_text=message).first.wait_for(timeout=10_000)
        page_a.get_by_text("to 2 tab(s)").first.wait_for(timeout=10_000)
    finally:
        page_a.close()
        page_b.close()
