"""LQR with integral action, built from the linearised model (beyond the paper).

At the setpoint (ε_r, θ_r, λ_r) the plant is linearised with the trim thrust that holds
ε_r (``linearization.linearize``), augmented with the integrals of the elevation, pitch
(and travel) errors, and the gain solves the continuous algebraic Riccati equation
(``scipy.linalg.solve_continuous_are``). Drake's ``LinearQuadraticRegulator(plant,
context, Q, R)`` in spirit: the controller is made *from* the plant at an operating point.

    u = u_trim − K [x − x_r ; z],   ż = (ε − ε_r, θ − θ_r)  or, with travel, (ε − ε_r, λ − λ_r)

The gain is recomputed (and cached) when the elevation setpoint changes: a scheduled LQR.
Integration pauses while a motor is saturated, and errors are integrated clipped to ±5°
(conditional anti-windup with a bounded integration rate).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_continuous_are

from ..model.equilibrium import trim_thrust
from ..model.linearization import linearize
from ..model.params import Params
from ..model.limits import Saturation
from .base import GainSpec, check_gains

__all__ = ["LQRController", "LQR_SPECS", "lqr_gain"]

INTEGRAL_BAND = np.radians(5.0)  # errors are integrated clipped to ±5° [rad]

LQR_SPECS = {
    # Defaults from a small grid search on the fig 13 manoeuvre (−30° → 0° with pitch 0 → 5°,
    # saturation on): elevation 9 % / 8.2 s, pitch 0 % / 9.3 s.
    "q_angle": GainSpec(10.0, 1e-3, 1e5, "1/rad²", "weight on elevation and pitch error"),
    "q_travel": GainSpec(5.0, 0.0, 1e5, "1/rad²", "weight on travel error"),
    "q_rate": GainSpec(20.0, 0.0, 1e5, "s²/rad²", "weight on the angular rates"),
    "q_int": GainSpec(5.0, 0.0, 1e5, "1/(rad² s²)", "weight on the error integrals"),
    "r": GainSpec(30.0, 1e-3, 1e6, "1/N²", "weight on each motor's thrust deviation"),
}


def lqr_gain(params: Params, elevation: float, gains: dict, *, travel: bool) -> tuple[np.ndarray, float]:
    """(K, trim thrust per motor) at ``elevation`` [rad] for the augmented system."""
    g = check_gains("lqr", gains, LQR_SPECS)
    F0 = max(0.0, trim_thrust(params, elevation))
    A, B = linearize(params, np.array([0.0, elevation, 0.0, 0.0, 0.0, 0.0]), np.array([F0, F0]))
    # states kept: with travel all six; without it, travel and its rate are left out.
    keep = [0, 1, 2, 3, 4, 5] if travel else [1, 2, 4, 5]
    A, B = A[np.ix_(keep, keep)], B[keep]
    n = len(keep)
    # Two inputs can hold at most two integrals at zero: (ε, θ) without travel, (ε, λ) with
    # it — then the pitch is the travel loop's means and settles at 0 by itself.
    integrated = [keep.index(1), keep.index(0)] if travel else [keep.index(1), keep.index(2)]
    m = len(integrated)
    Aa = np.zeros((n + m, n + m))
    Aa[:n, :n] = A
    for row, col in enumerate(integrated):
        Aa[n + row, col] = 1.0
    Ba = np.vstack([B, np.zeros((m, 2))])
    q_state = {0: g["q_travel"], 1: g["q_angle"], 2: g["q_angle"], 3: g["q_rate"], 4: g["q_rate"], 5: g["q_rate"]}
    Q = np.diag([q_state[k] for k in keep] + [g["q_int"]] * m)
    R = np.eye(2) * g["r"]
    P = solve_continuous_are(Aa, Ba, Q, R)
    return np.linalg.solve(R, Ba.T @ P), F0


# State columns the design uses, and the errors integrated (index arrays, made once)
_NO_TRAVEL = np.array([1, 2, 4, 5])
_ERRORS_TRAVEL, _ERRORS_PITCH = np.array([1, 0]), np.array([1, 2])


class LQRController:
    """MIMO state feedback on (λ, ε, θ, rates) with error integrals; sampled every ``period``.

    ``params`` is the design rig, or one rig per row; ``gains`` a dict, or one per row.
    ``update(t, x, ref)`` takes one state (6,) or n rows (n, 6), like ``HelicopterController``.
    """

    def __init__(
        self, params, gains=None, *, travel: bool = True, saturation: Saturation = Saturation(), period: float = 0.01
    ):
        self.params = [params] if isinstance(params, Params) else list(params)
        rows = gains if isinstance(gains, (list, tuple)) else [gains or {}] * len(self.params)
        if len(rows) != len(self.params):
            raise ValueError(f"LQR: {len(rows)} gain rows for {len(self.params)} rigs")
        self.gains = [check_gains("lqr", g or {}, LQR_SPECS) for g in rows]
        self.travel, self.saturation, self.period = travel, saturation, float(period)
        self._cache: dict = {}
        self.reset()

    def reset(self) -> None:
        self.z = np.zeros((2,) if len(self.params) == 1 else (len(self.params), 2))

    def _design(self, elevation: float):
        """(K, F0) for every row at this setpoint; rows with the same rig and gains share one."""
        key = round(elevation, 6)
        if key not in self._cache:
            designs = {}
            for p, g in zip(self.params, self.gains):
                k = (p, tuple(g.values()))
                if k not in designs:
                    designs[k] = lqr_gain(p, elevation, g, travel=self.travel)
            Ks, F0s = zip(*(designs[(p, tuple(g.values()))] for p, g in zip(self.params, self.gains)))
            self._cache[key] = (Ks[0], F0s[0]) if len(Ks) == 1 else (np.stack(Ks), np.array(F0s))
        return self._cache[key]

    def update(self, t: float, x, ref) -> np.ndarray:
        ref_travel, ref_elev, ref_pitch = float(ref[0]), float(ref[1]), float(ref[2])
        if not math.isfinite(ref_elev):
            raise ValueError(f"elevation setpoint must be finite, got {ref_elev!r}")
        # with travel control the pitch is the travel loop's means: its setpoint is level
        ref_pitch = ref_pitch if math.isfinite(ref_pitch) and not self.travel else 0.0
        K, F0 = self._design(ref_elev)
        dx = np.asarray(x, dtype=float) - np.array(
            [ref_travel if math.isfinite(ref_travel) else 0.0, ref_elev, ref_pitch, 0.0, 0.0, 0.0]
        )
        if not math.isfinite(ref_travel):
            dx[..., 0] = 0.0  # no travel setpoint: no travel error
        state = dx if self.travel else dx[..., _NO_TRAVEL]
        z_shape = state.shape[:-1] + (2,)
        z = self.z if self.z.shape == z_shape else np.broadcast_to(self.z, z_shape)
        s = np.concatenate([state, z], axis=-1)
        # Elementwise products summed over the last axis: the same arithmetic for one
        # row or many (a matrix product may sum in a different order per batch size).
        # (Methods and minimum/maximum rather than np.sum/np.all/np.clip: the same ufuncs
        # without their wrappers' cost, at every controller sample.)
        u = np.asarray(F0)[..., None] - (K * s[..., None, :]).sum(axis=-1)
        errors = dx[..., _ERRORS_TRAVEL] if self.travel else dx[..., _ERRORS_PITCH]
        # Conditional integration: not while a motor is saturated, and a large error is
        # integrated at most at the band's rate, so a 30° transient cannot wind the
        # integral up while a lasting offset of any size is still removed.
        free = (self.saturation.apply(u) == u).all(axis=-1)[..., None]
        step = np.minimum(np.maximum(errors, -INTEGRAL_BAND), INTEGRAL_BAND)
        self.z = np.where(free, self.z + self.period * step, self.z)
        return u
