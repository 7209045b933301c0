"""The 3D helicopter in viser, posed from the DH frames of ``uotcs_core.model.kinematics``.

The node tree mirrors the paper's VRML scene (section 4): three Transform nodes named
travel, elevation and pitch, each a child of the previous one::

    {prefix}                               fixed parts (table, base, post, slip ring), DH O0
    {prefix}/travel                        yoke, DH O1
    {prefix}/travel/elevation              beam, pitch bearing, DH O2 O3 O7
    {prefix}/travel/elevation/counterweight        at O7 (moved by Lw)
    {prefix}/travel/elevation/pitch        pitch shaft, thrust arrows, DH O4 O5 O6
    {prefix}/travel/elevation/pitch/body           at O4: pendulum link, rotor bar
    {prefix}/travel/elevation/pitch/front_motor    at O5; .../front_motor/propeller spins
    {prefix}/travel/elevation/pitch/back_motor     at O6; .../back_motor/propeller spins

Meshes are sent once; :meth:`HelicopterScene.set_state` only changes the poses of the
three joint nodes, the propeller spin and the thrust arrows. The joint nodes are posed in
closed form (:func:`joint_poses`, three axis rotations); the fixed offsets
(counterweight, motors, DH frames) are taken from ``kinematics.frames(params, q)``
whenever the parameters change. The tests check that each node composes to the DH frame
it stands for.

A ``HelicopterScene`` works on ``server.scene`` (shared) or on ``client.scene`` (one tab).
Call ``set_state`` inside ``client.atomic()`` / ``server.atomic()`` so that a tab never
draws half a tick. Methods may be called from any thread (an internal lock serialises them).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Literal

import numpy as np
import viser
import viser.transforms as vtf

from uotcs_core.model.kinematics import frames
from uotcs_core.model.params import Params

from .meshes import PROP_Z, Part, build_parts, fault_ring, propeller_radius

__all__ = ["HelicopterScene", "joint_poses", "link_poses", "LIMIT_COLOR", "ARROW_MAX", "ARROW_LIFT", "MARK_PLACES"]

_OMEGA_MAX = 25.0  # rad/s of the drawn propeller at f_max: below 4 rev/s a 30 Hz view does not alias
_MAX_DT = 0.1  # s; a longer gap between calls (paused loop) does not jump the propellers
ARROW_MAX = 0.3  # m, thrust arrow length at f_max
ARROW_LIFT = PROP_Z + 0.012  # m up the motor's z axis where its arrow starts (above the hub)
_ARROW_MIN = 0.02  # fraction of f_max below which no arrow is drawn (the head alone would mislead)
_ARROW_COLORS = {"main": (255, 140, 0), "ghost": (170, 200, 235)}
LIMIT_COLOR = (215, 25, 28)  # a thrust arrow at the motor's maximum (and the limit labels' meaning)
_GHOST_TINT = np.array([150.0, 190.0, 235.0])

# Scene paths of the links, relative to the prefix.
_LINK_PATHS = {
    "world": "",
    "travel": "/travel",
    "elevation": "/travel/elevation",
    "counterweight": "/travel/elevation/counterweight",
    "pitch": "/travel/elevation/pitch",
    "body": "/travel/elevation/pitch/body",
    "front_motor": "/travel/elevation/pitch/front_motor",
    "back_motor": "/travel/elevation/pitch/back_motor",
    "front_propeller": "/travel/elevation/pitch/front_motor/propeller",
    "back_propeller": "/travel/elevation/pitch/back_motor/propeller",
}
# Link nodes whose pose relative to their parent link is a fixed offset taken from a DH
# frame: (parent link, DH frame).
_FIXED_LINKS = {
    "counterweight": ("elevation", "O7"),
    "body": ("pitch", "O4"),
    "front_motor": ("pitch", "O5"),
    "back_motor": ("pitch", "O6"),
}
# The link that carries each DH frame and its axis length (m). Each label sits just past
# the tip of its frame's z axis (in DH, the joint axis; see DH_LABEL_AXIS): O0, O1 and O2 share an origin,
# but their z axes are square to one another (travel axis up, elevation axis across,
# beam axis along), so no view of the rig draws two of the three labels in one place.
_DH_FRAMES = {
    "O0": ("world", 0.17),
    "O1": ("travel", 0.13),
    "O2": ("elevation", 0.12),
    "O3": ("elevation", 0.07),
    "O4": ("pitch", 0.06),
    "O5": ("pitch", 0.12),
    "O6": ("pitch", 0.12),
    "O7": ("elevation", 0.1),
}
DH_LABEL_REACH = 1.25  # label position along its axis, in axis lengths
# The axis (0 x, 1 y, 2 z) a label sits on, where z would put two labels in one place in
# some preset: O7's z (up) over O0's in the side view, O3's z (along the beam) over O2's,
# O4's over O5's and O6's (chosen by projecting all eight in every preset view).
DH_LABEL_AXIS = {"O3": 1, "O4": 0, "O5": 1, "O6": 1, "O7": 1}

# Where each limit label hangs: (link, position in the link's frame, m). The motors'
# outboard of their propellers, clear of the thrust arrows; the elevation stop's at the yoke (the joint the beam turns on),
# the pitch stop's above the pitch bearing, the travel stop's on the post.
_LIMIT_LINKS = {
    "front_motor": ("front_motor", (0.12, 0.0, PROP_Z)),  # x5 points outboard, x6 inboard
    "back_motor": ("back_motor", (-0.12, 0.0, PROP_Z)),
    "elevation": ("travel", (0.0, 0.0, 0.07)),
    "pitch": ("pitch", (0.0, 0.0, 0.06)),
    "travel": ("world", (0.0, 0.0, -0.2)),
}

# Where the health monitor marks a faulty component (its diagnosis' words): (link, ring
# radius [m] or None for the propeller's guard, the ring's axis, its centre, the label's
# position), in the link's frame. A rotor's guard rings its propeller; an encoder's ring
# sits on its joint's axle; the travel bearing's around the slip ring.
MARK_PLACES = {
    "front rotor": ("front_motor", None, "z", (0.0, 0.0, PROP_Z), (0.0, 0.0, PROP_Z + 0.05)),
    "back rotor": ("back_motor", None, "z", (0.0, 0.0, PROP_Z), (0.0, 0.0, PROP_Z + 0.05)),
    "travel bearing": ("world", 0.055, "z", (0.0, 0.0, -0.09), (0.0, 0.0, -0.15)),
    "travel encoder": ("world", 0.05, "z", (0.0, 0.0, -0.066), (0.0, 0.0, -0.15)),
    "elevation encoder": ("travel", 0.032, "y", (0.0, 0.0, 0.0), (0.0, 0.0, 0.1)),
    "pitch encoder": ("pitch", 0.03, "x", (-0.012, 0.0, 0.0), (0.0, 0.0, 0.1)),
}
_GUARD_MARGIN = 0.012  # m between a propeller's tip and its guard ring

# World pose of the link frames from the DH frames: the links use "x along the beam,
# z up at rest" axes, the DH frames their own (x2 up, z2 along the beam). These constant
# rotations rename the axes; the tests check that q = 0 gives the identity.
_A_TRAVEL = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])  # O1 -> travel
_A_BEAM = np.array([[0.0, 0, 1, 0], [0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])  # O2/O4 -> elevation/pitch


def _inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _quaternions(transforms) -> list[tuple[float, float, float, float]]:
    """(w, x, y, z) of each 4x4 transform's rotation, in one viser.transforms call (a
    call costs ~50 us whatever the batch: one per frame, not one per node)."""
    wxyz = vtf.SO3.from_matrix(np.stack([T[:3, :3] for T in transforms])).wxyz
    return [tuple(q) for q in wxyz.tolist()]


def joint_poses(params: Params, q) -> dict[str, tuple[tuple, tuple]]:
    """(wxyz, position) of the travel, elevation and pitch nodes, each relative to its
    parent node, at joint angles ``q``: the same poses as :func:`link_poses`, in closed form.

    In the link frames (x along the beam, z up at rest) the three joints are plain axis
    rotations: travel = Rz(λ) at the pivot, elevation = Ry(-ε) at the pivot (ε > 0 raises
    the rotors), pitch = Rx(θ) at the pitch bearing, Laf along the beam. Their
    quaternions take a few sines instead of ``frames()`` and a matrix-to-quaternion call
    (tests/test_scene.py checks them against the DH frames at random states).
    """
    try:
        lam, eps, th = (float(v) for v in q)
    except (TypeError, ValueError):
        raise ValueError(f"q must be 3 numbers (travel, elevation, pitch) in rad, got {q!r}") from None
    if not (math.isfinite(lam) and math.isfinite(eps) and math.isfinite(th)):
        raise ValueError(f"q must be finite, got {[lam, eps, th]}")
    origin = (0.0, 0.0, 0.0)
    return {
        "travel": ((math.cos(lam / 2), 0.0, 0.0, math.sin(lam / 2)), origin),
        "elevation": ((math.cos(eps / 2), 0.0, -math.sin(eps / 2), 0.0), origin),
        "pitch": ((math.cos(th / 2), math.sin(th / 2), 0.0, 0.0), (float(params.Laf), 0.0, 0.0)),
    }


def link_poses(params: Params, q) -> dict[str, np.ndarray]:
    """World poses (4x4) of the travel, elevation and pitch nodes at joint angles ``q``.

    travel = O1 and elevation = O2 with the axes renamed; pitch = O4 moved back up the
    pendulum link by ``h`` (row 4 of Table 1 has a = -h), i.e. onto the beam axis.
    """
    F = frames(params, q)
    up_h = np.eye(4)
    up_h[0, 3] = params.h
    return {
        "world": np.eye(4),
        "travel": F["O1"] @ _A_TRAVEL,
        "elevation": F["O2"] @ _A_BEAM,
        "pitch": F["O4"] @ up_h @ _A_BEAM,
        **F,
    }


class HelicopterScene:
    """A UOTCS helicopter in a viser scene, built once and posed per tick.

    Parameters
    ----------
    scene : viser.SceneApi
        ``server.scene`` (every tab) or ``client.scene`` (one tab).
    params : Params
        Geometry source: Laf, Lc, Lw, Lh and h shape and place the parts.
    prefix : str
        Scene path of the helicopter's root node; use distinct prefixes for several.
    opacity : float
        In (0, 1]; below 1 every part is drawn translucent (the compare-mode ghost).
    color_scheme : {"main", "ghost"}
        ``"ghost"`` pales every colour toward light blue.
    show_fixed : bool
        Draw the table, base, post and slip ring (leave them out for a ghost).
    """

    def __init__(
        self,
        scene: viser.SceneApi,
        params: Params,
        *,
        prefix: str = "/heli",
        opacity: float = 1.0,
        color_scheme: Literal["main", "ghost"] = "main",
        show_fixed: bool = True,
    ) -> None:
        if color_scheme not in _ARROW_COLORS:
            raise ValueError(f"color_scheme must be one of {sorted(_ARROW_COLORS)}, got {color_scheme!r}")
        if not (isinstance(opacity, (int, float)) and 0.0 < opacity <= 1.0):
            raise ValueError(f"opacity must be in (0, 1], got {opacity!r}")
        if not isinstance(prefix, str) or not prefix.startswith("/") or prefix.rstrip("/") == "":
            raise ValueError(f"prefix must be a scene path like '/heli', got {prefix!r}")
        self._scene = scene
        self._prefix = prefix.rstrip("/")
        self._opacity = None if opacity >= 1.0 else float(opacity)  # None: opaque render pass
        self._scheme = color_scheme
        self._show_fixed = bool(show_fixed)
        self._lock = threading.RLock()
        self._removed = False
        self._q = np.zeros(3)
        self._thrust = (0.0, 0.0)
        self._f_max = 1.0
        self._phase = [0.0, 0.0]  # propeller angles (front, back), rad
        self._last_time: float | None = None
        self._sent: dict[str, tuple] = {}  # last pose sent per node: skip unchanged updates
        self._dh: dict[str, viser.FrameHandle] = {}
        self._parts: dict[tuple[str, str], Part] = {}
        self._meshes: dict[tuple[str, str], viser.MeshHandle] = {}

        self._links = {link: scene.add_frame(self._path(link), show_axes=False) for link in _LINK_PATHS}
        self._arrows = scene.add_arrows(
            self._path("pitch") + "/thrust",
            np.zeros((0, 2, 3), np.float32),
            _ARROW_COLORS[color_scheme],
            shaft_radius=0.005,
            head_radius=0.013,
            head_length=0.035,
            visible=False,
        )
        self._arrows_key: tuple = ()
        self._motor_limits: tuple = (None, None)
        self._arrow_colors: tuple = ()  # the colours last sent, one per drawn arrow
        self._limit_labels: dict = {}  # created on the first limit reached, then shown or hidden
        self._marks: dict[str, tuple] = {}  # component -> (ring, label, text): the monitor's marks
        self._params = params
        self._update_parts(params)
        self._place_fixed_links()
        self.set_state(self._q)

    # -- properties -------------------------------------------------------------------------
    params = property(lambda self: self._params, doc="The parameters the geometry was built from.")
    q = property(lambda self: self._q.copy(), doc="Joint angles of the last ``set_state``, rad.")
    prefix = property(lambda self: self._prefix, doc="Scene path of the root node.")

    @property
    def propeller_phase(self) -> tuple[float, float]:
        """Drawn propeller angles (front, back) in rad, wrapped to [0, 2π)."""
        return (self._phase[0], self._phase[1])

    @property
    def frames_visible(self) -> bool:
        """Whether the DH frames O0-O7 are shown."""
        return bool(self._dh) and self._dh["O0"].visible

    def link_path(self, link: str) -> str:
        """Scene path of a link node, e.g. ``link_path("pitch")``; names as in ``uotcs_lab.scene.meshes``."""
        if link not in _LINK_PATHS:
            raise ValueError(f"unknown link {link!r}; valid links are {list(_LINK_PATHS)}")
        return self._path(link)

    # -- per tick ---------------------------------------------------------------------------
    def set_state(self, q, thrust=(0.0, 0.0), *, f_max: float = 1.0, now: float | None = None) -> None:
        """Pose the helicopter: joint nodes, propeller spin and thrust arrows.

        Parameters
        ----------
        q : array_like, shape (3,)
            (travel, elevation, pitch) in rad.
        thrust : (float, float)
            (Ff, Fb) in N; the arrows' lengths are proportional to them.
        f_max : float
            Thrust in N drawn as the longest arrow and the fastest propeller (the
            actuator's saturation limit is a good choice).
        now : float, optional
            Time in s (any clock); defaults to ``time.monotonic()``. The propellers turn
            by (speed x time since the previous call).
        """
        try:
            Ff, Fb = (float(v) for v in thrust)
        except (TypeError, ValueError):
            Ff = Fb = math.nan
        if not (math.isfinite(Ff) and math.isfinite(Fb)):
            raise ValueError(f"thrust must be two finite forces (Ff, Fb) in N, got {thrust!r}")
        if not (math.isfinite(f_max) and f_max > 0.0):
            raise ValueError(f"f_max must be a positive force in N, got {f_max!r}")
        now = time.monotonic() if now is None else float(now)
        with self._lock:
            self._check_alive()
            poses = joint_poses(self._params, q)  # validates q
            self._q = np.asarray(q, dtype=float).copy()
            self._thrust, self._f_max = (Ff, Fb), float(f_max)
            for link, (wxyz, position) in poses.items():
                self._set_pose(link, wxyz=wxyz, position=position)
            self._spin(now)
            self._draw_arrows()

    def _spin(self, now: float) -> None:
        dt = 0.0 if self._last_time is None else min(max(now - self._last_time, 0.0), _MAX_DT)
        self._last_time = now
        spinning = []
        for i, (force, sense) in enumerate(zip(self._thrust, (1.0, -1.0))):
            # Thrust grows with the square of rotor speed (F = b w^2), so the drawn speed
            # grows with sqrt(F). The back rotor turns the other way, as on the rig, where
            # the two drag torques cancel. Negative thrust is drawn as no spin.
            omega = _OMEGA_MAX * math.sqrt(min(max(force / self._f_max, 0.0), 1.0))
            if omega == 0.0 or dt == 0.0:
                continue
            self._phase[i] = (self._phase[i] + sense * omega * dt) % (2.0 * math.pi)
            spinning.append(i)
        for i in spinning:  # about the propeller's z axis: Rz(φ) is (cos φ/2, 0, 0, sin φ/2)
            half = 0.5 * self._phase[i]
            self._set_pose(("front_propeller", "back_propeller")[i], wxyz=(math.cos(half), 0.0, 0.0, math.sin(half)))

    def _draw_arrows(self) -> None:
        # One ArrowsHandle for both motors, in the pitch frame: a thrust change is then a
        # single small `points` update (~40 us), cheaper than moving and scaling two
        # meshes per arrow. Nothing is sent while the drawn lengths stay the same.
        fracs = tuple(round(min(max(f / self._f_max, -1.0), 1.0), 4) for f in self._thrust)
        key = fracs + self._motor_limits
        if key == self._arrows_key:
            return
        self._arrows_key = key
        drawn = [
            (start, start + axis * (ARROW_MAX * frac), limit)
            for frac, (start, axis), limit in zip(fracs, self._arrow_bases, self._motor_limits)
            if abs(frac) >= _ARROW_MIN
        ]
        segments = [(a, b) for a, b, _ in drawn]
        if segments:
            # A motor at its maximum draws its arrow in LIMIT_COLOR. Colours per arrow
            # go with the points they belong to, in one update of each.
            colors = tuple(LIMIT_COLOR if limit == "high" else _ARROW_COLORS[self._scheme] for _, _, limit in drawn)
            if colors != self._arrow_colors:  # most ticks change the lengths only
                self._arrows.colors = np.array(colors, dtype=np.uint8)
                self._arrow_colors = colors
            self._arrows.points = np.asarray(segments, dtype=np.float32)
        if self._arrows.visible != bool(segments):
            self._arrows.visible = bool(segments)

    def show_limits(self, facts) -> None:
        """Draw the limits the rig is on (``app.rig_limits.LimitFacts``): a motor at its
        maximum gets a red arrow and a label "max", a motor held at its minimum (no arrow
        to see) a label "0 N"; a joint on a mechanical stop a label "stop" at the joint.
        Only changes are sent; call it inside the same ``atomic()`` as ``set_state``."""
        with self._lock:
            self._check_alive()
            self._motor_limits = tuple(facts.motors)
            texts = {}
            for motor, state in zip(("front_motor", "back_motor"), facts.motors):
                if state is not None:
                    texts[motor] = f"{facts.f_min:.3g} N" if state == "low" else f"max {facts.f_max:.3g} N"
            for joint, side, deg in zip(("travel", "elevation", "pitch"), facts.stops, facts.stop_deg):
                if side and deg is not None:
                    texts[joint] = f"{joint} stop {deg[0 if side < 0 else 1]:+g}°".replace("-", "−")
            for where, text in texts.items():
                label = self._limit_labels.get(where)
                if label is None:
                    self._limit_labels[where] = self._scene.add_label(
                        f"{self._path(_LIMIT_LINKS[where][0])}/limit_{where}",
                        text,
                        position=_LIMIT_LINKS[where][1],
                        anchor="bottom-center",
                    )
                else:
                    if label.text != text:
                        label.text = text
                    if not label.visible:
                        label.visible = True
            for where, label in self._limit_labels.items():
                if where not in texts and label.visible:
                    label.visible = False
            self._draw_arrows()

    def show_marks(self, marks: dict[str, str]) -> None:
        """Mark the components the health monitor found faulty, ``{component: text}`` (the
        keys of ``MARK_PLACES``; others are left out): a red ring (a rotor's guard, an
        encoder's axle, the travel bearing) and a label with the text. Marks not in
        ``marks`` are removed; unchanged ones send nothing. Nodes exist only while marked."""
        with self._lock:
            self._check_alive()
            for component in [c for c in self._marks if c not in marks]:
                ring, _, _ = self._marks.pop(component)
                ring.remove()  # its label, a child, goes with it
            for component, text in marks.items():
                place = MARK_PLACES.get(component)
                if place is None:
                    continue
                old = self._marks.get(component)
                if old is not None:
                    if old[2] != text:
                        old[1].text = text
                        self._marks[component] = (old[0], old[1], text)
                    continue
                link, radius, axis, centre, at = place
                radius = propeller_radius(self._params) + _GUARD_MARGIN if radius is None else radius
                mesh = fault_ring(round(radius, 4), axis)
                base = f"{self._path(link)}/fault_mark_{list(MARK_PLACES).index(component)}"
                ring = self._scene.add_mesh_simple(
                    base,
                    mesh.vertices.astype(np.float32),
                    mesh.faces.astype(np.uint32),
                    color=LIMIT_COLOR,
                    position=centre,
                    cast_shadow=False,
                    receive_shadow=False,
                )
                label = self._scene.add_label(
                    f"{base}/text", text, position=tuple(np.subtract(at, centre)), anchor="bottom-center"
                )
                self._marks[component] = (ring, label, text)

    @property
    def marks(self) -> dict[str, str]:
        """The components marked now and their labels' text."""
        return {c: text for c, (_, _, text) in self._marks.items()}

    # -- parameters -------------------------------------------------------------------------
    def set_params(self, params: Params) -> None:
        """Rebuild for new parameters: only meshes whose geometry changed are sent again.

        Lw and Lc alone move nodes only (the counterweight, the DH frames); Laf resends the
        beam; Lh the rotor bar and propellers; h the pendulum link.
        """
        if not isinstance(params, Params):
            raise TypeError(f"params must be a uotcs_core.Params, got {type(params).__name__}")
        with self._lock:
            self._check_alive()
            self._update_parts(params)
            self._params = params
            self._place_fixed_links()
            self._arrows_key = ()
            self.set_state(self._q, self._thrust, f_max=self._f_max, now=self._last_time)

    def _update_parts(self, params: Params) -> None:
        for part in build_parts(params, fixed=self._show_fixed):
            key = (part.link, part.name)
            old = self._parts.get(key)
            if old is not None and (
                old.mesh is part.mesh
                or (
                    old.mesh.vertices.shape == part.mesh.vertices.shape
                    and np.array_equal(old.mesh.vertices, part.mesh.vertices)
                )
            ):
                continue
            self._parts[key] = part
            # Split vertices at sharp edges: viser smooths normals over shared vertices,
            # which would round off every box edge.
            shaded = part.mesh.smooth_shaded
            ghost = self._scheme == "ghost"
            # Same name: viser replaces the node in place (children and pose untouched).
            self._meshes[key] = self._scene.add_mesh_simple(
                f"{self._path(part.link)}/{part.name}",
                shaded.vertices.astype(np.float32),
                shaded.faces.astype(np.uint32),
                color=self._color(part.color),
                opacity=self._opacity,
                cast_shadow=not ghost,
                receive_shadow=not ghost,
            )

    def _place_fixed_links(self) -> None:
        poses = link_poses(self._params, np.zeros(3))  # any q: these offsets do not depend on it
        self._set_poses({link: _inv(poses[parent]) @ poses[frame] for link, (parent, frame) in _FIXED_LINKS.items()})
        self._set_pose("front_propeller", position=(0.0, 0.0, PROP_Z))
        self._set_pose("back_propeller", position=(0.0, 0.0, PROP_Z))
        # Thrust arrows start just above each propeller hub and point along z5 / z6.
        self._arrow_bases = []
        for frame in ("O5", "O6"):
            T = _inv(poses["pitch"]) @ poses[frame]
            self._arrow_bases.append((T[:3, 3] + T[:3, 2] * ARROW_LIFT, T[:3, 2].copy()))
        if self._dh:
            local = {name: _inv(poses[_DH_FRAMES[name][0]]) @ poses[name] for name in self._dh}
            for (name, T), q in zip(local.items(), _quaternions(local.values())):
                self._dh[name].wxyz, self._dh[name].position = q, tuple(T[:3, 3])

    # -- display ----------------------------------------------------------------------------
    def show_frames(self, visible: bool = True) -> None:
        """Show or hide the DH frames O0-O7 of fig. 2 (x, y, z = red, green, blue) with labels.

        Each frame hangs from the link it is fixed to, at the offset ``frames()`` gives,
        so it follows the joints with no per-tick cost.
        """
        with self._lock:
            self._check_alive()
            if visible and not self._dh:
                for name, (link, length) in _DH_FRAMES.items():
                    path = f"{self._path(link)}/dh_{name}"
                    self._dh[name] = self._scene.add_frame(
                        path, axes_length=length, axes_radius=0.0035, origin_radius=0.007
                    )
                    tip = np.zeros(3)
                    tip[DH_LABEL_AXIS.get(name, 2)] = DH_LABEL_REACH * length
                    self._scene.add_label(
                        f"{path}/label", name, anchor="center-center", font_screen_scale=0.9, position=tuple(tip)
                    )
                self._place_fixed_links()
            for handle in self._dh.values():
                handle.visible = bool(visible)

    def set_visible(self, visible: bool) -> None:
        """Show or hide the whole helicopter (one message)."""
        with self._lock:
            self._check_alive()
            self._links["world"].visible = bool(visible)

    def remove(self) -> None:
        """Remove every node of this helicopter from the scene; the object is then spent."""
        with self._lock:
            if not self._removed:
                self._links["world"].remove()  # viser removes the descendants with it
                self._removed = True

    # -- helpers ----------------------------------------------------------------------------
    def _path(self, link: str) -> str:
        return self._prefix + _LINK_PATHS[link]

    def _check_alive(self) -> None:
        if self._removed:
            raise RuntimeError(f"HelicopterScene {self._prefix!r} was removed; create a new one")

    def _color(self, rgb) -> tuple[int, int, int]:
        if self._scheme == "main":
            return tuple(int(c) for c in rgb)  # type: ignore[return-value]
        return tuple(int(round(c)) for c in 0.35 * np.asarray(rgb) + 0.65 * _GHOST_TINT)  # type: ignore

    def _set_poses(self, transforms: dict[str, np.ndarray]) -> None:
        """Send the poses of link nodes (4x4 transforms by link) that changed."""
        for (link, T), wxyz in zip(transforms.items(), _quaternions(transforms.values())):
            self._set_pose(link, wxyz=wxyz, position=(float(T[0, 3]), float(T[1, 3]), float(T[2, 3])))

    def _set_pose(self, link: str, *, wxyz=None, position=None) -> None:
        """Send a link node's pose (or the part of it given) if it changed."""
        handle = self._links[link]
        last_wxyz, last_pos = self._sent.get(link, (None, None))
        if wxyz is not None and wxyz != last_wxyz:
            handle.wxyz = wxyz
            last_wxyz = wxyz
        if position is not None and position != last_pos:
            handle.position = position
            last_pos = position
        self._sent[link] = (last_wxyz, last_pos)
