"""Trimesh geometry of the UOTCS rig, built from :class:`~uotcs_core.Params`.

Pure geometry: no viser here, so the meshes can be checked (and reused, e.g. exported)
without a server. :func:`build_parts` returns every part in the LOCAL frame of the scene
node it hangs from; ``uotcs_lab.scene`` places those nodes from ``kinematics.frames``.

Local frames (metres; the pivot O0 is where the travel and elevation axes meet), by the
``link`` name a part carries:

- ``world``: O0, z up. The table top lies :data:`POST_HEIGHT` below the pivot.
- ``travel``: the world turned by the travel angle about z (the yoke carrying the beam).
- ``elevation``: origin at the pivot, +x along the beam toward the rotors, +z up at ε = 0.
- ``counterweight``: O7 (x7 along the beam, pointing away from the pivot).
- ``pitch``: origin at the pitch bearing (Laf along the beam), x along the beam, z the
  rotor body's "up"; the elevation frame turned by the pitch angle about x.
- ``body``: the pitch frame moved to O4, i.e. ``h`` below the beam axis.
- ``front_motor`` / ``back_motor``: O5 / O6, z along the thrust, origin on the rotor bar.
- ``front_propeller`` / ``back_propeller``: the motor frame moved :data:`PROP_Z` up its
  z axis and spun about it.

The counterweight and motor meshes do not depend on any length: Lw, Lh and h only move
their nodes. The beam's rear end is a fixed threaded rod (:data:`REAR_MIN`) unless the
counterweight slides beyond it, so changing Lw normally moves one node and sends no mesh.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh

from uotcs_core.model.params import Params

__all__ = [
    "Part",
    "build_parts",
    "COLORS",
    "POST_HEIGHT",
    "PROP_Z",
    "REAR_MIN",
    "propeller_radius",
    "rear_length",
    "fault_ring",
]

POST_HEIGHT = 0.35  # m, table top -> pivot (paper fig. 1: a table-top rig)
PROP_Z = 0.078  # m, propeller plane above the motor frame origin (on the rotor bar)
REAR_MIN = 0.32  # m, length of the counterweight rod behind the pivot
_REAR_MARGIN = 0.045  # m of rod left beyond the counterweight's centre
_BEAM_W = 0.022  # m, square section of the main beam
_BAR_W = 0.018  # m, square section of the rotor bar
_BAR_MARGIN = 0.03  # m of rotor bar beyond each motor axis
_BEARING_GAP = 0.012  # m, clearance between the beam's bearing and the rotor bar

# Main colour scheme (RGB 0-255). Front motor red / back motor blue, so that Ff and Fb
# can be told apart in every view (the pitch moment is Lh (Fb - Ff)).
COLORS: dict[str, tuple[int, int, int]] = {
    "table": (184, 146, 104),
    "table_leg": (120, 92, 64),
    "base": (58, 60, 66),
    "post": (168, 172, 178),
    "slip_ring": (70, 72, 80),
    "slip_ring_band": (205, 160, 70),
    "yoke": (52, 54, 60),
    "beam": (196, 200, 206),
    "bearing": (60, 62, 70),
    "counterweight": (92, 94, 104),
    "link": (150, 154, 160),
    "rotor_bar": (70, 74, 82),
    "front_motor": (205, 55, 45),
    "back_motor": (45, 95, 205),
    "propeller": (36, 36, 40),
}


@dataclass(frozen=True)
class Part:
    """One rigid, single-coloured mesh of the rig.

    Attributes
    ----------
    name : str
        Node name, unique within the part's link.
    link : str
        Scene node the part hangs from (see the module docstring's table).
    mesh : trimesh.Trimesh
        Geometry in the link's local frame, metres.
    color : tuple of int
        RGB colour of the main scheme.
    """

    name: str
    link: str
    mesh: trimesh.Trimesh
    color: tuple[int, int, int]


# -- primitives ---------------------------------------------------------------------------
def _box(lo, hi) -> trimesh.Trimesh:
    """Axis-aligned box between corners ``lo`` and ``hi``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def _cylinder(radius: float, p0, p1, sections: int = 32) -> trimesh.Trimesh:
    """Closed cylinder of ``radius`` from point ``p0`` to point ``p1``."""
    return trimesh.creation.cylinder(radius=radius, segment=np.array([p0, p1], dtype=float), sections=sections)


def _concat(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    # Closed pieces side by side stay closed: no boolean union needed (and none is
    # available without an extra engine).
    return trimesh.util.concatenate(list(meshes))


def rear_length(params: Params) -> float:
    """Length of the beam behind the pivot, m: the fixed rod, or longer if Lw needs it."""
    return max(REAR_MIN, params.Lw + _REAR_MARGIN)


def propeller_radius(params: Params) -> float:
    """Propeller radius, m: 0.1 m, shrunk for short rotor bars so the discs never touch."""
    return float(np.clip(0.55 * params.Lh, 0.03, 0.10))


# -- the parts ----------------------------------------------------------------------------
# The builders below are cached on the few numbers they depend on: a parameter change
# then rebuilds only what it affects, and every per-tab scene shares one set of meshes
# (treat them as read-only).
@lru_cache(maxsize=1)
def _table() -> tuple[Part, ...]:
    top_z = -POST_HEIGHT
    top = _box((-0.45, -0.4, top_z - 0.035), (0.75, 0.4, top_z))
    legs = [
        _box((x - 0.025, y - 0.025, top_z - 0.75), (x + 0.025, y + 0.025, top_z - 0.035))
        for x in (-0.39, 0.69)
        for y in (-0.34, 0.34)
    ]
    return (
        Part("table", "world", top, COLORS["table"]),
        Part("table_legs", "world", _concat(*legs), COLORS["table_leg"]),
    )


@lru_cache(maxsize=1)
def _base_and_post() -> tuple[Part, ...]:
    z0 = -POST_HEIGHT
    base = _box((-0.11, -0.11, z0), (0.11, 0.11, z0 + 0.025))
    post = _cylinder(0.018, (0, 0, z0 + 0.025), (0, 0, -0.12))
    ring = _cylinder(0.04, (0, 0, -0.12), (0, 0, -0.062))
    bands = [_cylinder(0.0415, (0, 0, z), (0, 0, z + 0.006)) for z in (-0.112, -0.098, -0.084)]
    return (
        Part("base", "world", base, COLORS["base"]),
        Part("post", "world", post, COLORS["post"]),
        Part("slip_ring", "world", ring, COLORS["slip_ring"]),
        Part("slip_ring_bands", "world", _concat(*bands), COLORS["slip_ring_band"]),
    )


@lru_cache(maxsize=1)
def _yoke() -> Part:
    # A fork on the slip ring's rotor that carries the elevation axle (along y).
    plates = [_box((-0.025, s * 0.034 - 0.004, -0.062), (0.025, s * 0.034 + 0.004, 0.028)) for s in (-1, 1)]
    floor = _box((-0.025, -0.038, -0.062), (0.025, 0.038, -0.052))
    axle = _cylinder(0.006, (0, -0.045, 0), (0, 0.045, 0), sections=16)
    return Part("yoke", "travel", _concat(*plates, floor, axle), COLORS["yoke"])


@lru_cache(maxsize=16)
def _beam(Laf: float, rear: float) -> tuple[Part, ...]:
    half = _BEAM_W / 2
    bearing_end = Laf - _BEARING_GAP
    tube = _box((-rear, -half, -half), (bearing_end - 0.04, half, half))
    hub = _cylinder(0.02, (0, -0.028, 0), (0, 0.028, 0))  # turns on the yoke's axle
    bearing = _cylinder(0.02, (bearing_end - 0.05, 0, 0), (bearing_end, 0, 0))
    return (
        Part("beam", "elevation", _concat(tube, hub), COLORS["beam"]),
        Part("pitch_bearing", "elevation", bearing, COLORS["bearing"]),
    )


@lru_cache(maxsize=1)
def _counterweight() -> Part:
    # ~2.9 kg of steel (the default mc): r = 45 mm, 60 mm long, on the beam axis x7.
    return Part("weight", "counterweight", _cylinder(0.045, (-0.03, 0, 0), (0.03, 0, 0)), COLORS["counterweight"])


@lru_cache(maxsize=16)
def _rotor_body(h: float, Lh: float) -> tuple[Part, ...]:
    # Pitch shaft out of the bearing, then the pendulum link down h to the rotor bar.
    shaft = _cylinder(0.008, (-0.03, 0, 0), (0.004, 0, 0), sections=16)
    link = _box((-0.005, -0.014, -0.002), (0.005, 0.014, h + 0.012))
    half_bar = Lh + _BAR_MARGIN
    bar = _box((-_BAR_W / 2, -half_bar, -_BAR_W / 2), (_BAR_W / 2, half_bar, _BAR_W / 2))
    return (
        Part("pitch_shaft", "pitch", shaft, COLORS["link"]),
        Part("link", "body", link, COLORS["link"]),
        Part("rotor_bar", "body", bar, COLORS["rotor_bar"]),
    )


@lru_cache(maxsize=1)
def _motor() -> trimesh.Trimesh:
    can = _cylinder(0.022, (0, 0, _BAR_W / 2), (0, 0, PROP_Z - 0.016))
    shaft = _cylinder(0.004, (0, 0, PROP_Z - 0.016), (0, 0, PROP_Z), sections=12)
    return _concat(can, shaft)


@lru_cache(maxsize=16)
def _propeller(radius: float) -> trimesh.Trimesh:
    """Two blades with a 12 degree pitch and a hub, centred on the spin axis (z)."""
    hub = _cylinder(0.009, (0, 0, -0.006), (0, 0, 0.006), sections=16)
    blades = []
    for turn in (0.0, np.pi):
        blade = _box((0.006, -0.011, -0.0015), (radius, 0.011, 0.0015))
        blade.apply_transform(trimesh.transformations.rotation_matrix(np.radians(12), (1, 0, 0)))
        blade.apply_transform(trimesh.transformations.rotation_matrix(turn, (0, 0, 1)))
        blades.append(blade)
    return _concat(hub, *blades)


@lru_cache(maxsize=16)
def fault_ring(radius: float, axis: str) -> trimesh.Trimesh:
    """A ring of ``radius`` [m] around the ``axis`` ("x", "y" or "z") through the origin:
    the health monitor's mark of a faulty part (a rotor's guard, a joint's encoder)."""
    ring = trimesh.creation.torus(radius, 0.007, major_sections=48, minor_sections=10)
    if axis != "z":  # the torus lies around z: turn its axis onto x or y
        turn = (0, 1, 0) if axis == "x" else (1, 0, 0)
        ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, turn))
    return ring


def build_parts(params: Params, *, fixed: bool = True) -> list[Part]:
    """Every mesh of the rig for ``params``, each in its link's local frame.

    Parameters
    ----------
    params : Params
        Lengths Laf, Lw, Lh and h shape the beam, rotor bar, pendulum link and
        propellers; the node poses (``uotcs_lab.scene``) take care of the rest.
    fixed : bool
        Include the parts that never move (table, base, post, slip ring).

    Returns
    -------
    list of Part
        In drawing order; ``(link, name)`` pairs are unique. The meshes are shared
        (cached) between calls: do not modify them in place.
    """
    parts: list[Part] = []
    if fixed:
        parts += _table() + _base_and_post()
    parts.append(_yoke())
    parts += _beam(params.Laf, rear_length(params))
    parts.append(_counterweight())
    parts += _rotor_body(params.h, params.Lh)
    for side in ("front", "back"):
        parts.append(Part("can", f"{side}_motor", _motor(), COLORS[f"{side}_motor"]))
        parts.append(Part("blades", f"{side}_propeller", _propeller(propeller_radius(params)), COLORS["propeller"]))
    return parts
