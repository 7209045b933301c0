"""Keys pressed on a widget move the widget, never the 3D camera (issue 24), in Chromium at
1280x720.

viser's camera controls orbit on arrow keys heard anywhere in the document but in a text
field; a student stepping the pitch setpoint slider (or the replay timeline) from the
keyboard lost the front view (``viser_compat.keep_widget_keys_from_the_camera``). With the
run paused and the front view set, the keys must change the setpoint (and the replay time)
while the camera the page reports stays where it was and the 3D view's pixels stay as they
were. A drag on the canvas, by mouse and by touch, still orbits (the control: the camera
can move, and the test would see it). Screenshots go to $UOTCS_SHOTS (default /tmp/keys).
"""

from __future__ import annotations

import math
import os

import imageio.v3 as iio
import numpy as np
import pytest

from lab_page import close_toasts, open_tab, slider_thumb, wait_until
from uotcs_lab.panels.replay import TIMELINE_LABEL

pytestmark = pytest.mark.browser

SHOTS = os.environ.get("UOTCS_SHOTS", "/tmp/keys")
PIXEL_LEVELS = 30.0  # a pixel "changed": some channel moved by more than this
MAX_CHANGED = 0.005  # share of the view's pixels: the rig (paused) and the setpoint alone
MAX_MOVE_M = 1e-4  # camera position / look-at displacement, metres
# viser moves the camera in its frame loop while a key is held; the tests draw 5 frames a
# second (conftest.spare_the_software_gpu), so each key is held over at least one frame.
HOLD_MS = 300

# The part of the window where the 3D canvas shows (the canvas spans the window, the two
# panels lie over it): the span of x, along the window's middle line, where the page hits
# the <canvas> with the largest drawing buffer; and that line's y.
_VIEW_JS = """() => {
  let best = null, area = 0;
  for (const c of document.querySelectorAll('canvas')) {
    if (c.width * c.height > area) { area = c.width * c.height; best = c; }
  }
  const y = window.innerHeight / 2, xs = [];
  for (let x = 0; x < window.innerWidth; x += 2) { if (document.elementFromPoint(x, y) === best) xs.push(x); }
  const r = best.getBoundingClientRect();
  return [Math.min(...xs), Math.max(...xs), r.top, r.bottom];
}"""


def _view_box(page) -> dict:
    left, right, top, bottom = page.evaluate(_VIEW_JS)
    return {"x": left + 4, "y": top + 60, "width": right - left - 8, "height": bottom - top - 120}


def _picture(page, clip: dict) -> np.ndarray:
    """The 3D view between the two panels, as RGB (lab_page.view_picture's fixed box is
    made for 1100x760: at 1280x720 it would take in the charts' panel)."""
    return iio.imread(page.screenshot(clip=clip))[..., :3].astype(float)


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean(np.max(np.abs(a - b), axis=-1) > PIXEL_LEVELS))


def _pose(s) -> np.ndarray:
    cam = s.client.camera
    return np.concatenate([np.asarray(cam.position, float), np.asarray(cam.look_at, float)])


def _still_camera(page, s, quiet_ms: int = 500) -> np.ndarray:
    """The camera the page last reported, once no report came for ``quiet_ms``."""
    last = [s.client.camera.update_timestamp]
    page.wait_for_timeout(quiet_ms)
    for _ in range(20):
        now = s.client.camera.update_timestamp
        if now == last[0]:
            break
        last[0] = now
        page.wait_for_timeout(quiet_ms)
    return _pose(s)


def _moved(a: np.ndarray, b: np.ndarray) -> float:
    return float(max(np.linalg.norm(a[:3] - b[:3]), np.linalg.norm(a[3:] - b[3:])))


@pytest.fixture(scope="module")
def tab(browser, lab):
    page, s = open_tab(browser, lab)
    os.makedirs(SHOTS, exist_ok=True)
    page.set_viewport_size({"width": 1280, "height": 720})
    wait_until(lambda: s.run.t > 1.5, 20, page, "1.5 s of run: a record to replay")
    page.get_by_role("button", name="Pause", exact=True).click()  # a still rig
    wait_until(lambda: not s.inputs.snapshot().playing, 10, page, "the run to pause")
    page.get_by_role("tab", name="View").click()
    page.get_by_role("button", name="front", exact=True).click()
    wait_until(
        lambda: (
            s.view.camera_pose is not None
            and s.client.camera.update_timestamp > s.view._sent_at
            and np.linalg.norm(np.subtract(s.client.camera.position, s.view.camera_pose.position)) < 2e-3
        ),
        15,
        page,
        "the front view",
    )
    page.mouse.move(640, 715)  # no tooltip over the picture
    return page, s


class _Watch:
    """The camera the page reports and the 3D view's pixels, before and after some keys."""

    def __init__(self, page, s, name: str):
        self.page, self.s, self.name = page, s, name
        close_toasts(page)
        self.box = _view_box(page)
        self.pose = _still_camera(page, s)
        self.picture = _picture(page, self.box)

    def result(self) -> tuple[float, float]:
        """(share of the view's pixels changed, camera displacement in m) since the start."""
        pose = _still_camera(self.page, self.s)
        close_toasts(self.page)
        picture = _picture(self.page, self.box)
        self.page.screenshot(path=f"{SHOTS}/keys_{self.name}_1280x720.png")
        changed, moved = _changed(self.picture, picture), _moved(self.pose, pose)
        print(f"\n{self.name}: {100 * changed:.2f} % of the view's pixels changed, camera moved {moved:.4f} m")
        return changed, moved


def _hold(page, element, *keys) -> None:
    """Focus ``element`` and press ``keys``, each held over at least one of the view's
    frames, as a finger does (``press()`` is over within one instant)."""
    element.scroll_into_view_if_needed()
    element.focus()
    for key in keys:
        page.keyboard.down(key)
        page.wait_for_timeout(HOLD_MS)
        page.keyboard.up(key)


def test_keys_on_the_setpoint_slider_move_the_setpoint_not_the_camera(tab):
    page, s = tab
    page.get_by_role("tab", name="Setpoints").click()
    s.inputs.set_setpoint("pitch", 0.0)
    pitch = lambda: math.degrees(s.inputs.snapshot().ref[2])  # noqa: E731  (q: travel, elevation, pitch)
    thumb = slider_thumb(page, "pitch setpoint (deg)")
    wait_until(lambda: thumb.get_attribute("aria-valuenow") in ("0", "0.0"), 5, page, "the slider at 0")
    lo, hi = float(thumb.get_attribute("aria-valuemin")), float(thumb.get_attribute("aria-valuemax"))
    watch = _Watch(page, s, "pitch_slider")
    _hold(page, thumb, *("ArrowRight",) * 4)
    wait_until(lambda: abs(pitch() - 2.0) < 1e-6, 10, page, "the pitch setpoint at +2 deg (4 x 0.5)")
    _hold(page, thumb, "Home")
    wait_until(lambda: abs(pitch() - lo) < 1e-6, 10, page, f"the pitch setpoint at its minimum {lo}")
    _hold(page, thumb, "End", "PageUp")
    wait_until(lambda: abs(pitch() - hi) < 1e-6, 10, page, f"the pitch setpoint at its maximum {hi}")
    _hold(page, thumb, "PageDown", "ArrowLeft", "ArrowDown", "ArrowUp")
    wait_until(lambda: lo < pitch() < hi, 10, page, "the pitch setpoint below its maximum")
    # A button of the panel (Pause, the run is paused already): the keys reach nothing.
    _hold(page, page.get_by_role("button", name="Pause", exact=True), "ArrowRight", "ArrowUp", "End")
    changed, moved = watch.result()
    assert moved < MAX_MOVE_M, f"keys on the slider and a button moved the camera by {moved:.4f} m"
    assert changed < MAX_CHANGED, f"keys on the slider and a button changed {100 * changed:.2f} % of the 3D view"


def test_keys_on_the_replay_timeline_move_the_replay_not_the_camera(tab):
    page, s = tab
    replay = s.view.replay.replay
    thumb = slider_thumb(page, TIMELINE_LABEL)
    watch = _Watch(page, s, "replay_timeline")
    _hold(page, thumb, "Home")  # the record's start: the replay begins (the run stays paused)
    wait_until(lambda: replay.shown == 0.0, 10, page, "the replay at the record's start")
    _hold(page, thumb, *("ArrowRight",) * 4, "ArrowUp", "ArrowLeft")  # +0.4 s, +0.1 s, -0.1 s
    wait_until(lambda: replay.shown is not None and abs(replay.shown - 0.4) < 0.051, 10, page, "the replay at 0.4 s")
    _, moved = watch.result()  # the rig moves with the replay: the camera alone is compared
    assert moved < MAX_MOVE_M, f"keys on the replay timeline moved the camera by {moved:.4f} m"
    page.get_by_role("button", name="back to live").click()
    wait_until(lambda: replay.shown is None, 10, page, "back to live")


def test_the_camera_still_moves_by_mouse_touch_and_unfocused_keys(tab):
    page, s = tab
    x, y = 640, 360  # the middle of the window: the 3D view between the panels
    assert page.evaluate("([x, y]) => document.elementFromPoint(x, y).tagName", [x, y]) == "CANVAS"
    watch = _Watch(page, s, "mouse_drag")
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 120, y + 20, steps=8)
    page.mouse.up()
    changed, moved = watch.result()
    assert moved > 0.05 and changed > 0.02, f"a mouse drag moved the camera by {moved:.4f} m ({100 * changed:.2f} %)"
    # One finger (Chromium's own touch events, through the DevTools protocol).
    cdp = page.context.new_cdp_session(page)
    watch = _Watch(page, s, "touch_drag")
    cdp.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": x, "y": y}]})
    for i in range(1, 9):
        cdp.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": [{"x": x - 15 * i, "y": y}]})
        page.wait_for_timeout(30)
    cdp.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
    cdp.detach()
    changed, moved = watch.result()
    assert moved > 0.05 and changed > 0.02, f"a touch drag moved the camera by {moved:.4f} m ({100 * changed:.2f} %)"
    # With no widget focused the keys still fly the camera, as viser means them to.
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    watch = _Watch(page, s, "keys_on_the_page")
    page.keyboard.down("ArrowLeft")
    page.wait_for_timeout(HOLD_MS)
    page.keyboard.up("ArrowLeft")
    _, moved = watch.result()
    assert moved > 0.05, f"ArrowLeft with nothing focused moved the camera by {moved:.4f} m"
