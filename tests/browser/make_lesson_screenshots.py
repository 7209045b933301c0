"""Take docs/img/lab_lesson.png and docs/img/lab_instructor.png (run by hand:
python tests/browser/make_lesson_screenshots.py).

Drives the real page as a student and an instructor would: the student picks the
fair-fight lesson and loads it; the picture is taken in its third step, with the first
two steps' outcomes ticked off. Then the instructor (a second tab) unlocks the tools,
pushes fig. 11 to every session, locks the run controls and broadcasts a message.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path[:0] = [str(ROOT), str(HERE)]

from conftest import CHROMIUM, FLAGS  # noqa: E402
from lab_page import open_lesson_picker, open_tab, wait_until  # noqa: E402
from test_lessons_browser import _text_input, _uuid  # noqa: E402

OUT = ROOT / "docs" / "img"
TOKEN = "screenshot-token-0001"


def no_toasts(page, keep: str | None = None) -> None:
    """Close the notifications (but the one holding ``keep``), until none is left."""
    for _ in range(20):
        toasts = [
            t for t in page.locator(".mantine-Notification-root").all() if keep is None or keep not in t.inner_text()
        ]
        if not toasts:
            return
        for t in toasts:
            try:
                t.locator(".mantine-Notification-closeButton").click(timeout=500)
            except Exception:
                pass
        page.wait_for_timeout(300)


def main() -> None:
    from playwright.sync_api import sync_playwright

    from uotcs_lab.classroom.instructor import PUSH_LABEL, TOKEN_FIELD, UNLOCK_LABEL
    from uotcs_core.controls import CONTROL_LABELS
    from uotcs_lab.main import Lab

    lab = Lab("127.0.0.1", 0, instructor_token=TOKEN)
    lab.ready.wait(30)
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            tempfile.mkdtemp(),
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1440, "height": 900},
        )
        page, s = open_tab(ctx, lab)
        # The student loads a lesson from the picker.
        open_lesson_picker(page)
        page.locator(f'[id="{_uuid(s, "lesson")}"]').click()
        page.get_by_role("option", name="fair_fight", exact=True).click()
        page.get_by_role("button", name="load lesson").click()
        wait_until(
            lambda: s.inputs.snapshot().lesson is not None and s.inputs.snapshot().lesson.name == "fair_fight",
            20,
            page,
            "the lesson",
        )
        s.inputs.set_speed(4.0)  # 45 s of lesson in about 11 s
        wait_until(lambda: s.run.t > 37.0, 60, page, "the third step")
        s.inputs.set_playing(False)
        page.wait_for_timeout(2500)  # the 1 Hz outcome update and the last plot push
        page.mouse.move(700, 850)
        no_toasts(page)
        page.wait_for_timeout(1000)
        no_toasts(page)
        page.screenshot(path=str(OUT / "lab_lesson.png"))

        # The instructor, in a second tab.
        teacher, ts = open_tab(ctx, lab, reuse_first=False)
        teacher.get_by_text("Instructor", exact=True).first.click()
        _text_input(teacher, _uuid(ts, TOKEN_FIELD)).fill(TOKEN)
        teacher.wait_for_timeout(300)
        teacher.get_by_role("button", name=UNLOCK_LABEL).click()
        push = teacher.get_by_role("button", name=PUSH_LABEL)
        push.wait_for(timeout=10_000)
        teacher.locator(f'[id="{_uuid(ts, "lesson to push")}"]').click()
        teacher.get_by_role("option", name="fig11", exact=True).click()
        teacher.wait_for_timeout(300)
        push.click()
        wait_until(
            lambda: all(
                x.inputs.snapshot().lesson is not None and x.inputs.snapshot().lesson.name == "fig11" for x in (s, ts)
            ),
            20,
            teacher,
            "the push",
        )
        teacher.locator(f'[id="{_uuid(ts, "control")}"]').click()
        teacher.get_by_role("option", name=CONTROL_LABELS["run"], exact=True).click()  # listed in words
        teacher.wait_for_timeout(300)
        teacher.get_by_role("button", name="lock", exact=True).click()
        wait_until(
            lambda: "run" in s.inputs.snapshot().locked and "run" in ts.inputs.snapshot().locked,
            10,
            teacher,
            "the lock",
        )
        message = _uuid(ts, "message (≤ 200 characters)")
        _text_input(teacher, message).fill("Watch the PID ghost overshoot: note its peak.")
        teacher.wait_for_timeout(300)
        no_toasts(teacher)
        teacher.get_by_role("button", name="broadcast message").click()
        teacher.get_by_text("Message from your instructor").first.wait_for(timeout=10_000)
        teacher.mouse.move(700, 850)
        teacher.wait_for_timeout(1000)
        no_toasts(teacher, keep="Watch the PID")
        teacher.screenshot(path=str(OUT / "lab_instructor.png"))
        ctx.close()
    lab.stop()
    print(
        "wrote",
        sorted(str(p.relative_to(ROOT)) for p in OUT.glob("lab_lesson*.png")),
        sorted(str(p.relative_to(ROOT)) for p in OUT.glob("lab_instructor*.png")),
    )


if __name__ == "__main__":
    main()
