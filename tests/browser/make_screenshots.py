"""Take the lab screenshots in docs/img/ (run by hand: python tests/browser/make_screenshots.py).

Drives the real page like a student would: the fig. 11 manoeuvre (rest at -30 deg, step
to 0 deg) with FLC, then compare mode against PID, the DH frames, a motor pinned at its
limit (lab_limits.png) and the Inside tab's control surface beside the rig (lab_inside.png).
Every view is a preset button's, so the pictures show what a student's clicks give.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path[:0] = [str(ROOT), str(HERE)]

from conftest import CHROMIUM, FLAGS  # noqa: E402
from lab_page import close_toasts, open_tab, wait_until  # noqa: E402

OUT = ROOT / "docs" / "img"


def main() -> None:
    from playwright.sync_api import sync_playwright

    from uotcs_lab.main import Lab

    OUT.mkdir(parents=True, exist_ok=True)
    lab = Lab("127.0.0.1", 0)
    lab.ready.wait(30)
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            tempfile.mkdtemp(),
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1280, "height": 720},
        )  # a classroom laptop
        page, s = open_tab(ctx, lab)
        # fig. 11: rest at -30 deg (Lw by eq. 8), FLC steps to level flight.
        s.inputs.set_setpoint("elevation", -30.0)
        s.inputs.balance_at_setpoint()
        s.view.params_changed()
        s.inputs.request_reset()
        page.wait_for_timeout(1500)
        page.get_by_role("button", name="0", exact=True).first.click()  # "step elevation to 0"
        wait_until(lambda: s.run.t > 12.0 and abs(math.degrees(s.run.main.x[1])) < 1.0, 60, page, "the step")
        page.wait_for_timeout(1200)
        close_toasts(page)
        page.screenshot(path=str(OUT / "lab_overview.png"))

        # Compare mode: the ghost runs PID on the same manoeuvre.
        page.get_by_role("tab", name="Controller").click()
        page.get_by_text("show a ghost helicopter").click()
        wait_until(lambda: s.run.ghost is not None, 10, page, "the ghost")
        s.inputs.set_setpoint("elevation", -30.0)
        s.inputs.request_reset()
        page.wait_for_timeout(1500)
        s.inputs.set_setpoint("elevation", 0.0)
        t0 = time.monotonic()
        wait_until(lambda: time.monotonic() - t0 > 2.5, 10, page, "mid-manoeuvre")
        close_toasts(page)
        page.screenshot(path=str(OUT / "lab_compare_moving.png"))
        wait_until(lambda: s.run.t > 14.0, 40, page, "the end of the step")
        page.get_by_role("tab", name="Setpoints").click()
        close_toasts(page)
        page.screenshot(path=str(OUT / "lab_compare.png"))

        # The DH frames of fig. 2.
        page.get_by_role("tab", name="View").click()
        page.get_by_text("show DH frames O0–O7").click()
        page.get_by_role("button", name="side").click()
        page.mouse.move(700, 600)  # no tooltip in the picture
        page.wait_for_timeout(1500)
        close_toasts(page)
        page.screenshot(path=str(OUT / "lab_frames.png"))
        page.get_by_text("show DH frames O0–O7").click()

        # Limits in sight: balanced at 0 deg with no thrust, a step down asks the rotors to pull.
        page.get_by_role("tab", name="Controller").click()
        page.get_by_text("show a ghost helicopter").click()
        wait_until(lambda: s.view.ghost_scene is None, 10, page, "the ghost to go")
        s.inputs.set_setpoint("elevation", 0.0)
        s.inputs.balance_at_setpoint()
        s.view.params_changed()
        s.inputs.request_reset()
        page.wait_for_timeout(1500)
        page.get_by_role("tab", name="Setpoints").click()
        page.get_by_role("button", name="-30", exact=True).first.click()
        wait_until(lambda: s.view.limits.any, 10, page, "the motors at their limit")
        page.get_by_role("tab", name="View").click()
        page.get_by_role("button", name="front", exact=True).click()
        page.mouse.move(700, 890)
        page.wait_for_timeout(2000)
        close_toasts(page)
        page.screenshot(path=str(OUT / "lab_limits.png"))

        # The Inside tab: the control surface in a place of its own, beside the rig.
        s.inputs.set_setpoint("elevation", -15.0)
        s.inputs.balance_at_setpoint()
        s.view.params_changed()
        s.inputs.request_reset()
        page.get_by_role("tab", name="Inside").click()
        page.get_by_text("show the surface in 3D").click()
        wait_until(lambda: s.view.inside.surface_corners() is not None, 10, page, "the surface")
        page.wait_for_timeout(1500)
        s.inputs.set_setpoint("elevation", 15.0)
        page.wait_for_timeout(3000)
        page.mouse.move(700, 890)
        close_toasts(page)
        page.screenshot(path=str(OUT / "lab_inside.png"))
        ctx.close()
    lab.stop()
    print("wrote", sorted(str(p.relative_to(ROOT)) for p in OUT.glob("lab_*.png")))


if __name__ == "__main__":
    main()
