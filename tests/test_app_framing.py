"""Framing and limits in sight, without a browser: the cameras of the preset views, the PNG
export and the Inside tab's surface keep the whole rig on the canvas (projected through an
independent pinhole in viser's camera convention), the DH labels stay apart, and the
facts of a saturated motor or a joint on its stop, with their words."""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
import pytest
import viser.transforms as vtf

from uotcs_lab.scene import framing
from uotcs_lab.panels.inside import SURFACE_HALF_EXTENTS
from uotcs_lab.scene.rig_limits import FREE, limit_facts
from uotcs_lab.scene.rig import DH_LABEL_AXIS, DH_LABEL_REACH, _DH_FRAMES
from uotcs_core.model.kinematics import frames
from uotcs_core.model.limits import Saturation
from uotcs_core.model.params import Params

P = Params()
FOV = math.radians(75.0)  # viser's default vertical field of view
# Canvas (CSS px) between the docked panels at 1280x720 and 1600x1000, a wide one (plots
# panel collapsed) and a narrow one.
CANVASES = {"1280x720": (498, 672), "1600x1000": (818, 953), "wide": (1206, 672), "narrow": (318, 712)}
RNG = np.random.default_rng(3)
STATES = [
    np.zeros(3),
    np.radians([0.0, -45.0, 0.0]),
    np.radians([30.0, 45.0, 60.0]),
    *RNG.uniform(np.radians([-180, -45, -60]), np.radians([180, 45, 60]), size=(4, 3)),
]


def pixels(points, pose: framing.CameraPose, width: int, height: int) -> np.ndarray:
    """Canvas pixels (x right, y down) and depth of world points, through the camera's
    viser orientation (OpenCV axes: x right, y down, z forward) -- not framing.project."""
    R = vtf.SO3(np.asarray(pose.wxyz())).as_matrix()
    cam = (np.asarray(points) - np.asarray(pose.position)) @ R  # = R^T (p - t), row by row
    f = (height / 2.0) / math.tan(FOV / 2.0)
    return np.column_stack(
        [width / 2.0 + f * cam[:, 0] / cam[:, 2], height / 2.0 + f * cam[:, 1] / cam[:, 2], cam[:, 2]]
    )


def assert_inside(points, pose, width, height, margin_px=4.0, what="the rig"):
    px = pixels(points, pose, width, height)
    assert np.all(px[:, 2] > 0.05), f"{what} is behind the camera"
    lo, hi = px[:, :2].min(axis=0), px[:, :2].max(axis=0)
    assert lo[0] >= margin_px and lo[1] >= margin_px and hi[0] <= width - margin_px and hi[1] <= height - margin_px, (
        f"{what} spans x {lo[0]:.0f}..{hi[0]:.0f}, y {lo[1]:.0f}..{hi[1]:.0f} on a {width}x{height} canvas"
    )
    return lo, hi


# ------------------------------------------------------------------ the fit itself
@pytest.mark.parametrize("seed", range(6))
def test_fit_sees_every_point_and_is_tight(seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(200, 3)) * rng.uniform(0.1, 1.0, 3) + rng.normal(size=3)
    d = rng.normal(size=3)
    d[2] = -abs(d[2]) * 0.5
    aspect, margin = rng.uniform(0.4, 2.0), 0.08
    pose = framing.fit(pts, d, (0, 0, 1), FOV, aspect, margin)
    ndc = framing.project(pts, pose.position, pose.look_at, pose.up, FOV, aspect)
    assert np.all(ndc[:, 2] > 0) and np.all(np.abs(ndc[:, :2]) <= 1 - margin + 1e-9)
    # Nearest: one axis touches the margin on both sides (no closer camera would do).
    spans = [(ndc[:, k].min(), ndc[:, k].max()) for k in (0, 1)]
    assert any(abs(lo + (1 - margin)) < 1e-6 and abs(hi - (1 - margin)) < 1e-6 for lo, hi in spans), spans
    np.testing.assert_allclose(pose.direction, d / np.linalg.norm(d), atol=1e-9)


def test_project_agrees_with_viser_camera_convention():
    pose = framing.fit(framing.rig_points(P, STATES[2]), (0.3, 1.0, -0.4), (0, 0, 1), FOV, 0.8)
    pts = framing.rig_points(P, STATES[2])
    ndc = framing.project(pts, pose.position, pose.look_at, pose.up, FOV, 0.8)
    px = pixels(pts, pose, 800, 1000)
    np.testing.assert_allclose(px[:, 0], 400 * (1 + ndc[:, 0]), atol=1e-6)
    np.testing.assert_allclose(px[:, 1], 500 * (1 - ndc[:, 1]), atol=1e-6)


def test_fit_refuses_nonsense():
    with pytest.raises(ValueError, match="fov"):
        framing.fit(np.zeros((2, 3)), (0, 1, 0), (0, 0, 1), 0.0, 1.0)
    with pytest.raises(ValueError, match="parallel"):
        framing.fit(np.zeros((2, 3)), (0, 0, -1), (0, 0, 1), FOV, 1.0)


# ------------------------------------------------------------------ the rig's points
def test_rig_points_hold_every_part_and_follow_the_joints():
    q = np.radians([40.0, 30.0, -20.0])
    pts = framing.rig_points(P, q)
    F = frames(P, q)
    for name in ("O4", "O5", "O6", "O7"):  # each body's origin lies inside the cloud's box
        assert np.all(F[name][:3, 3] >= pts.min(axis=0) - 1e-9) and np.all(F[name][:3, 3] <= pts.max(axis=0) + 1e-9)
    assert pts[:, 2].min() < -0.3  # the base on the table is part of the rig
    assert pts[:, 2].min() > -0.4  # the table is not (its legs reach 0.75 m lower)
    # The propeller discs' reach: the rotor bar's span plus a propeller on each side.
    span = np.ptp(framing.rig_points(P, np.zeros(3))[:, 1])
    assert span >= 2 * (P.Lh + 0.05)


def test_sweep_covers_every_state_between_the_stops():
    sweep = framing.sweep_points(P, 0.3)
    lo, hi = sweep.min(axis=0), sweep.max(axis=0)
    for q in RNG.uniform(
        np.radians([0.3 * 180 / math.pi, -45, -60]), np.radians([0.3 * 180 / math.pi, 45, 60]), size=(20, 3)
    ):
        q[0] = 0.3
        pts = framing.rig_points(P, q)
        assert np.all(pts >= lo - 0.02) and np.all(pts <= hi + 0.02)


# ------------------------------------------------------------------ presets
@pytest.mark.parametrize("canvas", CANVASES)
@pytest.mark.parametrize("name", framing.VIEWS)
def test_every_preset_frames_the_rig_and_the_ghost(name, canvas):
    width, height = CANVASES[canvas]
    for main, ghost in zip(STATES, STATES[1:] + STATES[:1]):
        pose = framing.preset_pose(name, P, [main, ghost], fov=FOV, aspect=width / height)
        for q, who in ((main, "the rig"), (ghost, "the ghost")):
            lo, hi = assert_inside(framing.rig_points(P, q), pose, width, height, what=f"{who} ({name}, {canvas})")
        # ... and over the whole range of motion (so a step after the click stays in view)
        travel = None if name == "top" else main[0]
        assert_inside(framing.sweep_points(P, travel), pose, width, height, what=f"the sweep ({name})")
        # Not lost in the middle either: what was framed fills most of the canvas one way.
        everything = np.vstack(
            [framing.sweep_points(P, travel), framing.rig_points(P, main), framing.rig_points(P, ghost)]
        )
        lo, hi = assert_inside(everything, pose, width, height)
        assert max((hi[0] - lo[0]) / width, (hi[1] - lo[1]) / height) > 0.8


def test_presets_turn_with_the_travel_angle():
    for travel in (0.0, 1.2, -2.5):
        d, _ = framing.view_direction("front", travel)
        beam = np.array([math.cos(travel), math.sin(travel), 0.0])
        assert abs(np.dot(d, beam)) < 1e-9  # across the beam, whatever the travel
        d, _ = framing.view_direction("side", travel)
        assert np.dot(d, beam) < -0.9  # along the beam, from the rotors


def test_unknown_viewpoint_names_the_valid_ones():
    with pytest.raises(ValueError, match="front.*side.*top"):
        framing.view_direction("iso", 0.0)


# ------------------------------------------------------------------ the PNG export
def test_export_keeps_a_view_that_shows_everything_and_pulls_back_a_clipped_one():
    width, height = CANVASES["1280x720"]
    pts = framing.rig_points(P, STATES[1])
    good = framing.preset_pose("front", P, [STATES[1]], fov=FOV, aspect=width / height)
    assert framing.export_pose(good, pts, fov=FOV, aspect=width / height) == good
    # Zoomed in on the rotors: half the rig is off the picture, the export shows it all.
    d = good.direction
    close = framing.CameraPose(
        tuple(np.add(good.look_at, -0.25 * d) + (0.3, 0, 0)), tuple(np.add(good.look_at, (0.3, 0, 0))), good.up
    )
    with pytest.raises(AssertionError):
        assert_inside(pts, close, 1280, 720)
    for w, h in ((1280, 720), (width, height), (640, 900)):
        out = framing.export_pose(close, pts, fov=FOV, aspect=w / h)
        assert_inside(pts, out, w, h, what=f"the exported rig at {w}x{h}")
        np.testing.assert_allclose(out.direction, close.direction, atol=1e-9)  # the same view, pulled back


# ------------------------------------------------------------------ the Inside tab's surface
@pytest.mark.parametrize("canvas", ["1280x720", "1600x1000", "wide"])
@pytest.mark.parametrize("name", framing.VIEWS)
def test_the_surface_sits_beside_the_rig_never_over_it(name, canvas):
    width, height = CANVASES[canvas]
    q = STATES[1]
    rig = np.vstack([framing.sweep_points(P, None if name == "top" else q[0]), framing.rig_points(P, q)])
    d, up = framing.view_direction(name, q[0])
    everywhere = framing.sweep_points(P, None)  # the rig at every travel angle
    centre, axes, pose = framing.surface_layout(
        rig, SURFACE_HALF_EXTENTS, d, up, fov=FOV, aspect=width / height, clear_of=everywhere
    )
    np.testing.assert_allclose(axes.T @ axes, np.eye(3), atol=1e-9)
    assert np.linalg.det(axes) > 0.99
    hx, hy, hz = SURFACE_HALF_EXTENTS
    surface = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]) @ axes.T + centre
    a_lo, a_hi = assert_inside(rig, pose, width, height, what="the rig")
    b_lo, b_hi = assert_inside(surface, pose, width, height, what="the surface")
    apart = a_hi[0] < b_lo[0] or b_hi[0] < a_lo[0] or a_hi[1] < b_lo[1] or b_hi[1] < a_lo[1]
    assert apart, f"rig {a_lo}..{a_hi} and surface {b_lo}..{b_hi} overlap on the canvas"
    # In 3D too: a plane square to the screen's right or up separates the surface from
    # the rig at every travel angle, so no later travel swings the beam through it.
    R = vtf.SO3(np.asarray(pose.wxyz())).as_matrix()
    assert any(np.min(surface @ n) > np.max(everywhere @ n) for n in (R[:, 0], -R[:, 1]))


# ------------------------------------------------------------------ DH labels
@pytest.mark.parametrize("canvas", ["1280x720", "1600x1000"])
@pytest.mark.parametrize("name", framing.VIEWS)
def test_dh_labels_never_share_a_place_on_the_canvas(name, canvas):
    width, height = CANVASES[canvas]
    for q in STATES[:4]:
        pose = framing.preset_pose(name, P, [q], fov=FOV, aspect=width / height)
        F = frames(P, q)
        at = {
            n: F[n][:3, 3] + F[n][:3, DH_LABEL_AXIS.get(n, 2)] * DH_LABEL_REACH * _DH_FRAMES[n][1] for n in _DH_FRAMES
        }
        px = dict(zip(at, pixels(np.array(list(at.values())), pose, width, height)[:, :2]))
        for a, b in combinations(px, 2):
            dx, dy = np.abs(px[a] - px[b])
            # a label is ~20 x 14 px at the scene's font scale: apart on one axis at least
            assert dx > 24 or dy > 16, f"{a} and {b} {dx:.0f} x {dy:.0f} px apart in '{name}' at q={q}"


# ------------------------------------------------------------------ limits in sight
SAT = Saturation(f_max=0.5)


def test_a_motor_asked_below_zero_is_at_its_limit_with_the_reason():
    f = limit_facts([-0.2, 0.1], [0.0, 0.1], SAT, np.zeros(3))
    assert f.motors == ("low", None) and f.any
    assert f.line() == "front motor at 0 N: cannot pull the beam down"
    f = limit_facts([-0.2, -0.1], [0.0, 0.0], SAT, np.zeros(3))
    assert f.line() == "both motors at 0 N: cannot pull the beam down"


def test_a_motor_asked_beyond_fmax_and_a_beam_on_its_stop():
    f = limit_facts([0.2, 0.9], [0.2, 0.5], SAT, np.radians([0.0, 45.0, 0.0]))
    assert f.motors == (None, "high") and f.stops == (0, 1, 0)
    assert f.reasons() == [
        "back motor at its maximum 0.5 N: cannot push any harder",
        "beam on its upper stop (+45°): elevation cannot go higher",
    ]
    f = limit_facts([0.1, 0.1], [0.1, 0.1], SAT, np.radians([0.0, -45.0, -60.0]))
    assert f.stops == (0, -1, -1) and "lower stop (-45°)" in f.line() and "pitch" in f.line()


def test_no_limit_when_the_command_fits_or_saturation_is_off():
    assert not limit_facts([0.0, 0.5], [0.0, 0.5], SAT, np.radians([0, 44.9, 59.9])).any  # at, not beyond
    off = Saturation(enabled=False)
    assert limit_facts([-1.0, 2.0], [-1.0, 2.0], off, np.zeros(3)).motors == (None, None)
    assert FREE.line() == "" and not FREE.any


# ------------------------------------------------------------------ how numbers print
def test_numbers_print_to_the_digits_that_mean_something():
    from uotcs_lab.panels.numbers import significant, to_resolution

    assert significant(1.524486) == "1.52" and significant(-0.25) == "−0.25"
    assert significant(3.85e-17) == "0" and significant(0.0446312) == "0.0446"
    assert significant(152000.0) == "152000" and significant(1.2e-5) == "1.2×10^−5"
    assert significant(float("nan")) == "?" and significant(float("-inf")) == "−∞"
    assert to_resolution(-0.0004966, 0.01) == "0" and to_resolution(3.85e-17, 0.01) == "0"
    assert to_resolution(-15.0123, 0.01) == "−15.01" and to_resolution(12.345, 0.1) == "12.3"
    assert to_resolution(-0.004, 0.01) == "0"  # never "−0.00"
    with pytest.raises(ValueError, match="resolution"):
        to_resolution(1.0, 0.0)


def test_the_status_line_gives_the_reason_on_one_line_of_its_own():
    import types

    from uotcs_lab.panels.run import status_text

    values = types.SimpleNamespace(playing=True, speed=1.0, model="first")
    session = types.SimpleNamespace(
        inputs=types.SimpleNamespace(snapshot=lambda: values), run=types.SimpleNamespace(t=12.34), realtime_note=""
    )
    assert status_text(session) == "t =   12.3 s · running at 1× · first model"  # bench_lab reads "t = "
    facts = limit_facts([-0.2, 0.1], [0.0, 0.1], SAT, np.radians([0.0, -45.0, 0.0]))
    first, second = status_text(session, facts).split("  \n")
    assert first.startswith("t =   12.3 s")
    assert second == (
        "**At a limit:** front motor at 0 N: cannot pull the beam down; "
        "beam on its lower stop (−45°): elevation cannot go lower"
    )
    assert status_text(session, FREE) == status_text(session)
