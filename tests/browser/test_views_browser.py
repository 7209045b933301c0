"""Views and limits in a real browser, at 1280x720 and 1600x1000.

For every preset view the rig's (and the ghost's) bounding points are projected through
the camera the page itself reports (its last camera message: orientation, position,
field of view) onto the canvas's on-screen box, and the page is asked what lies at each
of those pixels: it must be the 3D canvas, not a panel and not outside the window.
Then the limits: balanced at 0° with no thrust, a step to -30° asks the motors to pull;
the status line says why nothing happens and the rig shows "0 N" at the motors (seen in
the picture: the labels are WebGL text), gone once the limit is.
Screenshots go to $UOTCS_SHOTS (default: the test's tmp folder).
"""

from __future__ import annotations

import io
import math
import os
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
import viser.transforms as vtf

from lab_page import close_toasts, open_tab, wait_until
from uotcs_lab.scene import framing
from uotcs_lab.scene.meshes import PROP_Z
from uotcs_core.model.kinematics import frames

pytestmark = pytest.mark.browser

SIZES = ((1280, 720), (1600, 1000))
MARGIN_PX = 3.0

# The 3D canvas: the <canvas> with the largest drawing buffer (uPlot charts are canvases
# too, and viser keeps a second, empty one over the same box).
_CANVAS_JS = """() => {
  const cs = Array.from(document.querySelectorAll('canvas'));
  let best = null, area = 0;
  for (const c of cs) { if (c.width * c.height > area) { area = c.width * c.height; best = c; } }
  const r = best.getBoundingClientRect();
  return [r.x, r.y, r.width, r.height];
}"""
# What the page draws at each pixel: true where it is the 3D canvas itself.
_HITS_JS = """(pts) => {
  const cs = Array.from(document.querySelectorAll('canvas'));
  let best = null, area = 0;
  for (const c of cs) { if (c.width * c.height > area) { area = c.width * c.height; best = c; } }
  return pts.map(([x, y]) => { const e = document.elementFromPoint(x, y); return e === best; });
}"""


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> Path:
    out = Path(os.environ.get("UOTCS_SHOTS") or tmp_path_factory.mktemp("views"))
    out.mkdir(parents=True, exist_ok=True)
    return out


@pytest.fixture(scope="module")
def tab(browser, lab):
    page, s = open_tab(browser, lab)
    return page, s


def _canvas(page) -> tuple[float, float, float, float]:
    return tuple(page.evaluate(_CANVAS_JS))


def _settled(page, s, name=None) -> None:
    """Wait until the page's camera stands where the view's last preset put it, for the
    canvas the page shows now."""

    def ok() -> bool:
        framed = s.view._framed
        x, y, w, h = _canvas(page)
        cam = s.client.camera
        # The page's own report (viser sets the camera it sends locally at once), showing
        # the whole pose: where the camera stands and what it looks at.
        return (
            framed is not None
            and (name is None or framed[0] == name)
            and cam.update_timestamp > s.view._sent_at
            and abs(cam.aspect / (w / h) - 1) < 0.01
            and abs(framed[1] / (w / h) - 1) < 0.02
            and np.linalg.norm(np.subtract(cam.position, framed[2].position)) < 2e-3
            and np.linalg.norm(np.subtract(cam.look_at, framed[2].look_at)) < 2e-3
        )

    try:
        wait_until(ok, 15, page, f"the camera of preset {name or '(any)'} for this canvas")
    except AssertionError:
        framed, cam = s.view._framed, s.client.camera
        raise AssertionError(
            f"canvas {_canvas(page)}, camera aspect {cam.aspect:.3f} at {cam.position}, "
            f"framed {framed and (framed[0], framed[1], framed[2].position)}"
        ) from None


def _pixels(points, cam, canvas) -> np.ndarray:
    """Page pixels of world points through the page's own camera (viser's convention:
    camera-to-world wxyz with x right, y down, z forward; vertical fov)."""
    x0, y0, w, h = canvas
    R = vtf.SO3(np.asarray(cam.wxyz)).as_matrix()
    c = (np.asarray(points) - np.asarray(cam.position)) @ R
    assert np.all(c[:, 2] > 0.05), "part of the rig is behind the camera"
    f = (h / 2) / math.tan(cam.fov / 2)
    return np.column_stack([x0 + w / 2 + f * c[:, 0] / c[:, 2], y0 + h / 2 + f * c[:, 1] / c[:, 2]])


def _check_rig_visible(page, s, what: str) -> None:
    cam = s.client.camera
    canvas = _canvas(page)
    params = s.inputs.snapshot().params
    rigs = [("rig", s.run.main.x[:3])] + ([("ghost", s.run.ghost.x[:3])] if s.run.ghost is not None else [])
    for who, q in rigs:
        px = _pixels(framing.rig_points(params, np.array(q)), cam, canvas)
        x0, y0, w, h = canvas
        assert px[:, 0].min() >= x0 + MARGIN_PX and px[:, 0].max() <= x0 + w - MARGIN_PX, (
            f"{what}: the {who} spans x {px[:, 0].min():.0f}..{px[:, 0].max():.0f}, canvas {x0:.0f}..{x0 + w:.0f}"
        )
        assert px[:, 1].min() >= y0 + MARGIN_PX and px[:, 1].max() <= y0 + h - MARGIN_PX, (
            f"{what}: the {who} spans y {px[:, 1].min():.0f}..{px[:, 1].max():.0f}, canvas {y0:.0f}..{y0 + h:.0f}"
        )
        hits = page.evaluate(_HITS_JS, px.tolist())
        covered = [tuple(np.round(p)) for p, hit in zip(px, hits) if not hit]
        assert not covered, f"{what}: {len(covered)} points of the {who} lie under something else, e.g. {covered[:3]}"


def test_every_preset_frames_the_rig_and_ghost_at_both_sizes(tab, shots):
    page, s = tab
    page.get_by_role("tab", name="Controller").click()
    page.get_by_text("show a ghost helicopter").click()
    wait_until(lambda: s.run.ghost is not None and s.view.ghost_scene is not None, 10, page, "the ghost")
    s.inputs.set_setpoint("elevation", 25.0)  # main and ghost climb apart (FLC against PID)
    t0 = s.run.t
    wait_until(lambda: s.run.t > t0 + 1.0, 20, page, "the climb")
    s.inputs.set_playing(False)  # a still rig: the points and the picture agree
    page.get_by_role("tab", name="View").click()
    for width, height in SIZES:
        before = _canvas(page)
        page.set_viewport_size({"width": width, "height": height})
        wait_until(lambda: _canvas(page) != before, 10, page, "the canvas to take the new window size")
        for name in ("front", "side", "top", "overview"):
            page.get_by_role("button", name=name, exact=True).click()
            _settled(page, s, name)
            _check_rig_visible(page, s, f"'{name}' at {width}x{height}")
            if name == "front" or (name == "top" and width == 1280):
                page.mouse.move(width / 2, height - 5)  # no tooltip over the picture
                close_toasts(page)
                page.screenshot(path=str(shots / f"view_{name}_{width}x{height}.png"))
    s.inputs.set_playing(True)


def test_the_control_surface_has_a_place_of_its_own(tab, shots):
    page, s = tab
    page.set_viewport_size({"width": 1280, "height": 720})
    page.get_by_role("tab", name="Inside").click()
    page.get_by_text("show the surface in 3D").click()
    panel = s.view.inside
    wait_until(
        lambda: (
            panel.surface_corners() is not None
            and s.view.camera_pose is not None
            and np.linalg.norm(np.subtract(s.client.camera.position, s.view.camera_pose.position)) < 2e-3
        ),
        15,
        page,
        "the surface and the camera that frames it",
    )
    _check_rig_visible(page, s, "beside the surface")
    canvas = _canvas(page)
    surface = _pixels(panel.surface_corners(), s.client.camera, canvas)
    x0, y0, w, h = canvas
    assert (
        surface[:, 0].min() > x0
        and surface[:, 0].max() < x0 + w
        and surface[:, 1].min() > y0
        and surface[:, 1].max() < y0 + h
    ), f"the surface spans {surface.min(axis=0)}..{surface.max(axis=0)}"
    assert all(page.evaluate(_HITS_JS, surface.tolist())), "part of the surface lies under a panel"
    params = s.inputs.snapshot().params
    rig = _pixels(framing.rig_points(params, np.array(s.run.main.x[:3])), s.client.camera, canvas)
    apart = (
        rig[:, 1].min() > surface[:, 1].max()
        or rig[:, 0].min() > surface[:, 0].max()
        or rig[:, 0].max() < surface[:, 0].min()
    )
    assert apart, "the surface's box overlaps the rig's on the screen"
    page.mouse.move(640, 715)
    close_toasts(page)
    page.screenshot(path=str(shots / "inside_surface_1280x720.png"))
    page.get_by_text("show the surface in 3D").click()
    wait_until(lambda: panel.surface_corners() is None, 10, page, "the surface to go")


def test_a_pinned_motor_is_shown_on_the_rig_and_explained(tab, shots):
    page, s = tab
    page.set_viewport_size({"width": 1280, "height": 720})
    s.inputs.set_compare(False)
    s.view.show_ghost(False)
    s.inputs.set_setpoint("elevation", 0.0)
    s.inputs.balance_at_setpoint()
    s.view.params_changed()
    runs = s.run.runs
    s.inputs.request_reset()
    s.inputs.set_playing(True)
    # The loop takes the reset at its next tick: until then the run before it (maybe past
    # 0.3 s, maybe at a limit) is still the one on show.
    wait_until(lambda: s.run.runs > runs and s.run.t > 0.3, 20, page, "the balanced rig to run")
    assert not s.view.limits.any
    s.inputs.set_setpoint("elevation", -30.0)  # the controller asks for negative thrust
    wait_until(lambda: s.view.limits.motors == ("low", "low"), 10, page, "both motors pinned at 0 N")
    reason = "At a limit: both motors at 0 N: cannot pull the beam down"
    wait_until(
        lambda: (
            page.evaluate(
                "(t) => Array.from(document.querySelectorAll('p')).some("
                "p => p.textContent.replace(/\\s+/g, ' ').includes(t))",
                reason,
            )
            and page.get_by_text("cannot pull the beam down").first.is_visible()
        ),
        5,
        page,
        "the status line's reason",
    )
    # The scene's labels are drawn in WebGL (no DOM text): compare the picture where the
    # two motors' "0 N" labels stand with the same place once the limit is gone.
    assert s.view.limits.motors == ("low", "low")
    # The spots are worked out from the state: let the beam come to rest first (with both
    # motors at 0 N it sinks onto its stop), and the labels be drawn (software WebGL on a
    # loaded machine draws a frame in tens of ms or more).
    wait_until(lambda: np.abs(s.run.main.x[3:]).max() < 0.01, 15, page, "the beam to rest")
    page.wait_for_timeout(500)
    assert s.view.limits.motors == ("low", "low")  # still pinned: it rests below its setpoint's reach
    F = frames(s.inputs.snapshot().params, np.array(s.run.main.x[:3]))
    spots = _pixels(
        np.array(
            [(F[o] @ np.array([*off, 1.0]))[:3] for o, off in (("O5", (0.12, 0, PROP_Z)), ("O6", (-0.12, 0, PROP_Z)))]
        ),
        s.client.camera,
        _canvas(page),
    )
    close_toasts(page)
    at_limit = _patches(page, spots, shots / "limits_motors_at_zero.png")
    s.inputs.set_setpoint("elevation", 0.0)  # balanced there: no thrust wanted, none refused
    wait_until(lambda: not s.view.limits.any, 10, page, "the limit to clear")

    def changed(freed) -> list[float]:
        # The label's dark glyphs on its pale box: a few percent of the spot, none without it.
        return [float(np.mean(np.abs(a - b).max(axis=-1) > 60)) for a, b in zip(at_limit, freed)]

    deadline = time.monotonic() + 10.0  # until the next frames without the labels are drawn
    while True:
        page.wait_for_timeout(300)
        freed = _patches(page, spots)
        if min(changed(freed)) > 0.03 or time.monotonic() > deadline:
            break
    iio.imwrite(
        str(shots / "limits_label_spots.png"),
        np.vstack([np.hstack(at_limit), np.hstack(freed)]).clip(0, 255).astype(np.uint8),
    )
    for share, who in zip(changed(freed), ("front", "back")):
        assert share > 0.03, f"the {who} motor's '0 N' label: only {share:.1%} of its spot changed"
    wait_until(lambda: "At a limit" not in s.view.status.content, 5, page, "the status line to clear")


def _patches(page, spots, path=None) -> list:
    """The picture around (above) each label's anchor, as float RGB arrays (the whole
    screenshot saved to ``path`` if given)."""
    png = page.screenshot()
    if path is not None:
        path.write_bytes(png)
    shot = iio.imread(io.BytesIO(png))[..., :3].astype(float)
    return [shot[int(y) - 26 : int(y) + 2, int(x) - 24 : int(x) + 24] for x, y in spots]
