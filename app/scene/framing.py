"""Cameras that frame the whole rig: the preset views, the PNG export, the Inside tab's surface.

A view is a direction to look in; where the camera stands follows from what must be seen.
The rig is a cloud of points (the corners of every part's box, posed at a state, see
:func:`rig_points`); :func:`fit` puts a camera that looks along a given direction at the
nearest place from which every point projects inside the canvas, less a margin, for the
canvas's own aspect and field of view (the ones the tab's camera message reports: viser
sizes the canvas to the space between the docked panels, so a panel never hides part of
it). The projection is the pinhole of three.js: vertical field of view, the aspect of
the canvas, the screen's up the part of ``up`` square to the line of sight.

A preset frames the rig over the joints' whole mechanical range (elevation and pitch from
stop to stop, and for "top" every travel angle), so that a step after the click stays in
view, plus the rigs as they stand now (the main one and the compare-mode ghost).

Pure numpy (and ``viser.transforms`` for one quaternion); no scene or client here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import viser.transforms as vtf

from uotcs_core.model.limits import LAB_STOPS, Stops
from uotcs_core.model.params import Params

from .meshes import PROP_Z, build_parts, propeller_radius
from .rig import ARROW_LIFT, ARROW_MAX, link_poses  # the scene's own definition of each node's pose

__all__ = [
    "CameraPose",
    "VIEWS",
    "fit",
    "project",
    "rig_points",
    "sweep_points",
    "preset_pose",
    "export_pose",
    "surface_layout",
    "MARGIN",
]

MARGIN = 0.08  # of the canvas's half-width and half-height kept free around the rig

# Preset directions of sight (from the camera toward the rig) in the travel frame (x along
# the beam toward the rotors, z up), and the up vector. Each shows one joint best:
# front = across the beam, from 10° above (elevation); side = along the beam from the
# rotors, a little to the front (pitch); top = from above, 2° off the orbit's pole
# (travel); overview = three-quarter view, the picture of a new tab.
VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "overview": ((-0.6, 1.02, -0.42), (0.0, 0.0, 1.0)),
    "front": ((0.0, 1.0, -math.tan(math.radians(10.0))), (0.0, 0.0, 1.0)),
    "side": ((-0.8, 0.22, -0.18), (0.0, 0.0, 1.0)),
    "top": ((0.0, math.tan(math.radians(2.0)), -1.0), (0.0, 0.0, 1.0)),
}
_SWEEP_N = 5  # angles per joint between its stops (the ends and three between)
_TRAVEL_N = 16  # travel angles around the circle for the "top" view
_SCENERY = {"table", "table_legs"}  # framed views may crop the table: it is not the rig


@dataclass(frozen=True)
class CameraPose:
    """Where a camera stands and what it looks at (world frame, m), and its up vector."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float]

    @property
    def direction(self) -> np.ndarray:
        d = np.subtract(self.look_at, self.position)
        return d / np.linalg.norm(d)

    def wxyz(self) -> tuple[float, float, float, float]:
        """The camera's orientation in viser's convention (OpenCV: x right, y down, z forward)."""
        right, screen_up, d = _axes(self.direction, self.up)
        R = np.column_stack([right, -screen_up, d])
        return tuple(float(v) for v in vtf.SO3.from_matrix(R).wxyz)


def _axes(direction, up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, screen up, forward) unit vectors of a camera looking along ``direction``."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    u = np.asarray(up, dtype=float)
    u = u - np.dot(u, d) * d
    n = np.linalg.norm(u)
    if n < 1e-9:
        raise ValueError(f"the direction of sight {tuple(direction)} is parallel to up {tuple(up)}")
    u = u / n
    return np.cross(d, u), u, d


def project(points, position, look_at, up, fov: float, aspect: float) -> np.ndarray:
    """Normalised device coordinates (x right, y up, both in [-1, 1] on the canvas) and the
    depth of each point, shape (N, 3), for a camera at ``position`` looking at ``look_at``.

    ``fov`` is the vertical field of view in rad, ``aspect`` the canvas's width / height.
    """
    right, screen_up, d = _axes(np.subtract(look_at, position), up)
    rel = np.asarray(points, dtype=float) - np.asarray(position, dtype=float)
    depth = rel @ d
    t = math.tan(fov / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (rel @ right) / (depth * t * aspect)
        y = (rel @ screen_up) / (depth * t)
    return np.column_stack([x, y, depth])


def fit(points, direction, up, fov: float, aspect: float, margin: float = MARGIN) -> CameraPose:
    """The nearest camera looking along ``direction`` that sees every point inside the
    canvas with ``margin`` left free, centred on the points' extent.

    In the camera's axes (right r, screen up u, forward d) a point p is inside when
    |p_r - c_r| <= t_x (p_d - c_d) and |p_u - c_u| <= t_y (p_d - c_d), with t_y =
    tan(fov / 2) (1 - margin) and t_x = aspect t_y: linear in the camera position c. The
    two extreme points of each axis fix c_r (or c_u) and the farthest-forward c_d that
    axis allows; the camera takes the axis that needs it farther back.
    """
    if not (0.0 < fov < math.pi and aspect > 0.0 and 0.0 <= margin < 1.0):
        raise ValueError(f"fit needs 0 < fov < pi, aspect > 0 and 0 <= margin < 1; got {fov}, {aspect}, {margin}")
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    right, screen_up, d = _axes(direction, up)
    pr, pu, pd = P @ right, P @ screen_up, P @ d
    ty = math.tan(fov / 2.0) * (1.0 - margin)
    tx = ty * aspect
    a, b = np.max(pr - tx * pd), np.max(-pr - tx * pd)
    a2, b2 = np.max(pu - ty * pd), np.max(-pu - ty * pd)
    c_r, c_u = (a - b) / 2.0, (a2 - b2) / 2.0
    c_d = min(-(a + b) / (2.0 * tx), -(a2 + b2) / (2.0 * ty))
    position = c_r * right + c_u * screen_up + c_d * d
    # Orbit about a point on the line of sight at the depth of the points' middle.
    look_at = position + d * ((pd.min() + pd.max()) / 2.0 - c_d)
    return CameraPose(
        tuple(float(v) for v in position),
        tuple(float(v) for v in look_at),
        tuple(float(v) for v in np.asarray(up, dtype=float)),
    )


# ---------------------------------------------------------------------------------- the rig
@lru_cache(maxsize=16)
def _local_corners(params: Params) -> dict[str, np.ndarray]:
    """Corners of each link's parts' boxes in the link's frame, by link (no scenery)."""
    out: dict[str, list] = {}
    r = propeller_radius(params)
    for part in build_parts(params, fixed=True):
        if part.name in _SCENERY:
            continue
        lo, hi = part.mesh.bounds
        if part.link.endswith("_propeller"):  # the blades turn: the square around their disc
            lo, hi = np.array([-r, -r, lo[2]]), np.array([r, r, hi[2]])
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        out.setdefault(part.link, []).append(corners)
    for motor in ("front_motor", "back_motor"):  # the thrust arrow at its longest (f_max)
        w = 0.015
        out[motor].append(
            np.array([[x, y, z] for x in (-w, w) for y in (-w, w) for z in (ARROW_LIFT, ARROW_LIFT + ARROW_MAX)])
        )
    return {link: np.vstack(c) for link, c in out.items()}


def _link_worlds(params: Params, q) -> dict[str, np.ndarray]:
    """World pose of every link node at ``q`` (the scene's tree, from the DH frames)."""
    F = link_poses(params, q)
    up = np.eye(4)
    up[2, 3] = PROP_Z
    worlds = {
        "world": F["world"],
        "travel": F["travel"],
        "elevation": F["elevation"],
        "pitch": F["pitch"],
        "counterweight": F["O7"],
        "body": F["O4"],
        "front_motor": F["O5"],
        "back_motor": F["O6"],
    }
    worlds["front_propeller"] = F["O5"] @ up
    worlds["back_propeller"] = F["O6"] @ up
    return worlds


def rig_points(params: Params, q) -> np.ndarray:
    """Box corners of every part of the rig (not the table) and of its thrust arrows at
    their longest, at joint angles ``q``, world, m."""
    worlds = _link_worlds(params, q)
    return np.vstack([c @ worlds[link][:3, :3].T + worlds[link][:3, 3] for link, c in _local_corners(params).items()])


def sweep_points(params: Params, travel: float | None, stops: Stops = LAB_STOPS) -> np.ndarray:
    """:func:`rig_points` over elevation and pitch from stop to stop, at ``travel`` (rad),
    or at every travel angle if ``travel`` is None."""
    pts = _sweep_at_zero_travel(params, stops)
    angles = np.linspace(0.0, 2 * np.pi, _TRAVEL_N, endpoint=False) if travel is None else [float(travel)]
    return np.vstack([pts @ _rz(a).T for a in angles])


@lru_cache(maxsize=8)
def _sweep_at_zero_travel(params: Params, stops: Stops) -> np.ndarray:
    lo, hi = stops.arrays()
    grid = [
        np.linspace(lo[i], hi[i], _SWEEP_N) if np.isfinite(lo[i]) and np.isfinite(hi[i]) else np.zeros(1)
        for i in (1, 2)
    ]
    pts = np.vstack([rig_points(params, (0.0, e, p)) for e in grid[0] for p in grid[1]])
    pts.setflags(write=False)  # shared by every caller
    return pts


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def view_direction(name: str, travel: float) -> tuple[np.ndarray, np.ndarray]:
    """(direction of sight, up) of preset ``name`` with the rig turned to ``travel`` (rad)."""
    if name not in VIEWS:
        raise ValueError(f"unknown viewpoint {name!r}; valid viewpoints are {', '.join(VIEWS)}")
    d, up = VIEWS[name]
    d = _rz(travel) @ np.asarray(d, dtype=float)
    return d / np.linalg.norm(d), np.asarray(up, dtype=float)


def preset_pose(name: str, params: Params, states, *, fov: float, aspect: float, extra=None) -> CameraPose:
    """The camera of preset ``name`` for a canvas of ``aspect`` and vertical ``fov`` (rad).

    ``states``: the joint angles of the rigs on show (the main one first; the ghost's
    too in compare mode); the view turns with the main rig's travel. ``extra``: more
    points to keep in sight (the Inside tab's surface).
    """
    states = [np.asarray(q, dtype=float) for q in states]
    travel = float(states[0][0])
    direction, up = view_direction(name, travel)
    pts = [sweep_points(params, None if name == "top" else travel)] + [rig_points(params, q) for q in states]
    if extra is not None:
        pts.append(np.asarray(extra, dtype=float).reshape(-1, 3))
    return fit(np.vstack(pts), direction, up, fov, aspect)


def inside_canvas(points, pose: CameraPose, fov: float, aspect: float, margin: float = 0.0) -> bool:
    """Whether every point projects in front of the camera and inside the canvas less ``margin``."""
    ndc = project(points, pose.position, pose.look_at, pose.up, fov, aspect)
    return bool(np.all(ndc[:, 2] > 0.0) and np.all(np.abs(ndc[:, :2]) <= 1.0 - margin))


def export_pose(pose: CameraPose, points, *, fov: float, aspect: float) -> CameraPose:
    """The camera for a picture of aspect ``aspect``: ``pose`` itself when every point is
    in it, else the nearest camera looking the same way that shows them all (a student
    who zoomed in on a detail keeps the detail; a clipped rig is never exported)."""
    if inside_canvas(points, pose, fov, aspect, margin=0.01):
        return pose
    return fit(points, pose.direction, pose.up, fov, aspect)


# ---------------------------------------------------------------------------------- the surface
def surface_frame(direction, up) -> np.ndarray:
    """Axes (columns) of the Inside tab's surface for a camera looking along ``direction``:
    e across the screen, ė away from the camera, u up, tilted toward the camera so that
    it is seen from about 40° above its plane."""
    right, _, d = _axes(direction, up)
    z = np.asarray(up, dtype=float) / np.linalg.norm(up)
    forward = d - np.dot(d, z) * z
    forward = forward / np.linalg.norm(forward) if np.linalg.norm(forward) > 1e-9 else np.cross(z, right)
    down = math.degrees(math.asin(min(max(-float(np.dot(d, z)), -1.0), 1.0)))  # camera's look below level
    tilt = math.radians(min(max(40.0 - down, 0.0), 40.0))
    y = math.cos(tilt) * forward + math.sin(tilt) * z
    return np.column_stack([right, y, np.cross(right, y)])


def surface_layout(
    rig, half_extents, direction, up, *, fov: float, aspect: float, clear_of=None, gap: float = 0.05
) -> tuple[np.ndarray, np.ndarray, CameraPose]:
    """Where the surface goes so that it never covers the rig: beside it on the screen
    (above it on a tall canvas, to its right on a wide one), tilted toward the camera.

    Parameters
    ----------
    rig : array (N, 3)
        Points of the rig to keep clear of (e.g. :func:`sweep_points`), world, m.
    half_extents : (float, float, float)
        Half-sizes of the surface's box along its own axes (e, ė, u), m, labels included.
    direction, up : array_like
        The camera's direction of sight and up vector.
    clear_of : array (M, 3), optional
        More points the surface must stay beyond (on the far side of a plane square to
        the screen direction it is moved in) but that need not be framed: e.g. the rig
        at every travel angle, so that no later travel can swing the beam through it.

    Returns
    -------
    (centre, axes, camera) : the surface's centre (3,), its axes (3x3, columns) and the
    camera that frames rig and surface together. On that camera the two never overlap.
    """
    rig = np.asarray(rig, dtype=float).reshape(-1, 3)
    axes = surface_frame(direction, up)
    hx, hy, hz = half_extents
    box = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]) @ axes.T
    right, screen_up, d = _axes(direction, up)
    side = screen_up if aspect < 1.25 else right
    mid = (rig.min(axis=0) + rig.max(axis=0)) / 2.0
    keep_clear = rig if clear_of is None else np.vstack([rig, np.asarray(clear_of, dtype=float).reshape(-1, 3)])
    reach = float(np.max((keep_clear - mid) @ side))
    for _ in range(8):  # perspective can pull the two together: move apart until they are
        centre = mid + side * (reach + gap + float(np.max(box @ side)))
        surface = box + centre
        pose = fit(np.vstack([rig, surface]), direction, up, fov, aspect)
        a = project(rig, pose.position, pose.look_at, pose.up, fov, aspect)
        b = project(surface, pose.position, pose.look_at, pose.up, fov, aspect)
        k = 1 if side is screen_up else 0
        if b[:, k].min() > a[:, k].max() + 0.02:
            break
        gap *= 1.6
    return centre, axes, pose
