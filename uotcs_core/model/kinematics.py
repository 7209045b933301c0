"""Denavit-Hartenberg kinematics of the UOTCS helicopter (paper Table 1, fig. 2).

Every frame is ``T_parent · T_i`` with the classic DH link transform
``T_i = Rz(theta_i) · Tz(d_i) · Tx(a_i) · Rx(alpha_i)``.

The table below is *data*: each entry is a function of a namespace ``s`` that carries the
joint angles (``s.travel``, ``s.elevation``, ``s.pitch``), the parameters (``s.Laf`` ...)
and ``s.pi``. The same rows therefore drive the numeric ``frames`` used by the simulator
and the 3D scene, and the symbolic derivation in ``uotcs_core.derivation``.

Row 3 of the printed table is ambiguous (it would put the beam's centre of mass on the
elevation axis, sideways). We follow SPEC section 1: O3 is O2 moved ``Lc`` along z2, so
the beam's centre of mass lies on the beam axis, ``Lc`` from the pivot toward the rotors.

Resulting layout at q = 0 (x0 along the beam toward the rotors, z0 up):
counterweight (-Lw, 0, 0); beam COM (Lc, 0, 0); rotor body (Laf, 0, -h);
front motor (Laf, -Lh, -h); back motor (Laf, +Lh, -h); thrust along +z0.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Callable

import numpy as np

from ..signals import AXES
from .params import PARAM_NAMES, Params

__all__ = ["DHRow", "DH_TABLE", "Body", "BODIES", "JOINT_NAMES", "FRAME_NAMES", "dh_transform", "frames"]

JOINT_NAMES = AXES  # the order of q


@dataclass(frozen=True)
class DHRow:
    """One row of Table 1: frame ``name`` = ``parent`` · T(a, alpha, d, theta)."""

    name: str
    parent: str
    link: str
    a: Callable
    alpha: Callable
    d: Callable
    theta: Callable


# Table 1 as the model uses it. Rows 5 and 6 are the fixed motor mounts; row 7 hangs the
# counterweight from O1 with the elevation angle plus pi (it sits on the far side).
DH_TABLE: tuple[DHRow, ...] = (
    DHRow("O1", "O0", "travel joint", lambda s: 0, lambda s: s.pi / 2, lambda s: 0, lambda s: s.travel),
    DHRow(
        "O2", "O1", "elevation joint", lambda s: 0, lambda s: s.pi / 2, lambda s: 0, lambda s: s.elevation + s.pi / 2
    ),
    # Row 3, interpreted (SPEC section 1): the main beam's centre of mass on the beam axis.
    DHRow("O3", "O2", "main beam COM", lambda s: 0, lambda s: 0, lambda s: s.Lc, lambda s: 0),
    DHRow("O4", "O2", "arm (pitch)", lambda s: -s.h, lambda s: 0, lambda s: s.Laf, lambda s: s.pitch),
    DHRow("O5", "O4", "front motor", lambda s: s.Lh, lambda s: s.pi / 2, lambda s: 0, lambda s: s.pi / 2),
    DHRow("O6", "O4", "back motor", lambda s: -s.Lh, lambda s: s.pi / 2, lambda s: 0, lambda s: s.pi / 2),
    DHRow("O7", "O1", "counterweight", lambda s: s.Lw, lambda s: s.pi / 2, lambda s: 0, lambda s: s.elevation + s.pi),
)

FRAME_NAMES = ("O0",) + tuple(row.name for row in DH_TABLE)


@dataclass(frozen=True)
class Body:
    """A rigid body of the model: its mass and diagonal inertia sit in ``frame``.

    ``inertia`` names the three diagonal entries (about the frame's x, y, z axes).
    """

    name: str
    frame: str
    mass: str
    inertia: tuple[str, str, str]


# SPEC section 2. The counterweight's x7 axis lies along the beam; the motors' z axes
# point along their thrust.
BODIES: tuple[Body, ...] = (
    Body("counterweight", "O7", "mc", ("Ixc", "Izc", "Izc")),
    Body("main beam", "O3", "ma", ("Ixa", "Iya", "Iza")),
    Body("helicopter body", "O4", "mh", ("Ixh", "Iyh", "Izh")),
    Body("front motor", "O5", "mp", ("Ixp", "Ixp", "Izp")),
    Body("back motor", "O6", "mp", ("Ixp", "Ixp", "Izp")),
)

# The two thrusts: (input name, frame it acts in, along that frame's z axis).
THRUSTS: tuple[tuple[str, str], ...] = (("Ff", "O5"), ("Fb", "O6"))


def dh_transform(a, alpha, d, theta, lib=np):
    """``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` as a 4x4 matrix (numpy, or sympy via ``lib``)."""
    ct, st = lib.cos(theta), lib.sin(theta)
    ca, sa = lib.cos(alpha), lib.sin(alpha)
    rows = [
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0, sa, ca, d],
        [0, 0, 0, 1],
    ]
    if lib is np:
        return np.array(rows, dtype=float)
    return lib.Matrix(rows)


def _namespace(params: Params, q) -> SimpleNamespace:
    values = {name: getattr(params, name) for name in PARAM_NAMES}
    values.update(zip(JOINT_NAMES, (float(v) for v in q)))
    return SimpleNamespace(pi=np.pi, **values)


def frames(params: Params, q) -> dict[str, np.ndarray]:
    """World poses of frames O0..O7 as 4x4 homogeneous transforms.

    Parameters
    ----------
    params : Params
    q : array_like, shape (3,)
        Joint angles (travel, elevation, pitch) in rad.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (3,):
        raise ValueError(f"q must have shape (3,) = (travel, elevation, pitch) in rad, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"q must be finite, got {q.tolist()}")
    s = _namespace(params, q)
    out = {"O0": np.eye(4)}
    for row in DH_TABLE:
        link = dh_transform(row.a(s), row.alpha(s), row.d(s), row.theta(s))
        out[row.name] = out[row.parent] @ link
    return out
