"""The paper's fuzzy logic controllers (fig. 4) for elevation and pitch — our reading.

Fig. 4 calls the controller "proportional plus integral", but a purely incremental PI-type
fuzzy controller (du/dt = F(e, ė)) cannot stabilise the undamped K/(T s² + 1) channels
(SPEC §4: the closed loop has no s² term). The reading that reproduces the paper's fig. 11
with the paper's gains (docs/controllers.md gives the search and the rejected readings):

    U = F(ke1 · e, ke2 · ė)                    fuzzy PD surface on normalised inputs
    u = S · ko · (U + ki ∫ U dt)               "PI on the fuzzy output"

* e = r − y and ė = −ẏ (the measured rate; equal to ė for a constant setpoint and free of
  the derivative kick at a step), both in **radians** and rad/s.
* F: Mamdani min/min/max/centroid over ``fuzzy.MACVICAR_WHELAN``; elevation uses
  ``ELEVATION_CENTERS``, pitch ``PITCH_CENTERS``. The printed Table 3 ships too
  (``rule_table="paper"``) but drives the thrust like a relay (docs/controllers.md).
* S = ``ACTUATOR_SCALE`` = 0.18 N per controller unit: ONE global constant, shared by both
  axes, turning the paper's output gains (koe = 18, kop = 17) into newtons.
* ki = 0.5 1/s integrates the fuzzy output and removes the gravity offset.
* Anti-windup: the integral stops while the saturation has clipped the axis output in the
  direction the integral would grow (conditional integration).

The output is the collective (elevation) or differential (pitch) command in N, mixed to
the motors by ``helicopter.Mixer``.
"""

from __future__ import annotations

import numpy as np

from .fuzzy import ELEVATION_CENTERS, MACVICAR_WHELAN, PAPER_TABLE, PITCH_CENTERS, RuleBase
from .base import GainSpec, check_gain_rows, select

__all__ = ["FuzzyAxis", "LinearSurface", "ACTUATOR_SCALE", "FLC_SPECS", "PAPER_GAINS", "rule_base"]

ACTUATOR_SCALE = 0.18  # N per unit of controller output (the one global scale)

#: The paper's gains: (ke1, ke2, koe) / (kp1, kp2, kop).
PAPER_GAINS = {
    "elevation_linear": {"ke": 0.3, "kde": 0.07, "ko": 15.0},
    "elevation": {"ke": 0.5, "kde": 0.64, "ko": 18.0},
    "pitch": {"ke": 0.46, "kde": 0.04, "ko": 17.0},
}


def _specs(ke, kde, ko):
    return {
        "ke": GainSpec(ke, 0.0, 100.0, "1/rad", "error normalising gain (ke1 / kp1)"),
        "kde": GainSpec(kde, 0.0, 100.0, "s/rad", "change-of-error normalising gain (ke2 / kp2)"),
        "ko": GainSpec(ko, 0.0, 200.0, "-", "output gain (koe / kop), times S = 0.18 N"),
        "ki": GainSpec(0.5, 0.0, 10.0, "1/s", "integral of the fuzzy output"),
    }


FLC_SPECS = {axis: _specs(**g) for axis, g in PAPER_GAINS.items() if axis != "elevation_linear"}

_TABLES = {"mvw": MACVICAR_WHELAN, "paper": PAPER_TABLE}
_CENTERS = {"elevation": ELEVATION_CENTERS, "pitch": PITCH_CENTERS}


def rule_base(axis: str, rule_table="mvw") -> RuleBase:
    """The rule base of one axis: table "mvw", "paper" or a 7×7 array; the axis' centres."""
    if axis not in _CENTERS:
        raise ValueError(f"unknown fuzzy axis {axis!r}; valid: {list(_CENTERS)}")
    if isinstance(rule_table, str):
        if rule_table not in _TABLES:
            raise ValueError(f"unknown rule table {rule_table!r}; valid: {list(_TABLES)} or a 7x7 array")
        rule_table = _TABLES[rule_table]
    return RuleBase(rule_table, _CENTERS[axis])


class LinearSurface:
    """The fuzzy surface replaced by its slope at the origin: U = a·ê + b·dê (no clipping).

    ``flc-linear`` flies this in place of the rule base, all else equal (gains, the
    integral of U, anti-windup): the FLC's *linear twin*. What it does like the FLC comes
    from the controller's structure, what it does differently from the fuzzy rules.
    ``a`` and ``b`` are central differences of the exact surface at (0, 0), step ``h``.
    """

    def __init__(self, rulebase: RuleBase, h: float = 1e-4):
        self.rulebase = rulebase

        def slope(step):
            return (
                (rulebase.evaluate(step, 0.0) - rulebase.evaluate(-step, 0.0)) / (2 * step),
                (rulebase.evaluate(0.0, step) - rulebase.evaluate(0.0, -step)) / (2 * step),
            )

        (self.a, self.b), coarse = slope(h), slope(10 * h)
        # A table with a gap at ZR/ZR (the paper's "none") jumps at the origin, like a
        # relay: its difference quotients grow as the step shrinks, and there is no slope.
        if not all(abs(f - c) <= 0.05 * abs(c) for f, c in zip((self.a, self.b), coarse)):
            raise ValueError(
                "this rule table's surface has no slope at the origin (it jumps there, as the "
                "paper's table with 'none' at ZR/ZR does), so it has no linear twin; use a table "
                "without that gap, e.g. 'mvw'"
            )

    def evaluate(self, e, de):
        return self.a * e + self.b * de

    def __repr__(self) -> str:
        return f"LinearSurface(a={self.a:.4g}, b={self.b:.4g})"


class FuzzyAxis:
    """Fuzzy controller for one axis (the interface of ``pid.PID``; gains, inputs and
    state floats or arrays of rows, one rule base for all rows)."""

    def __init__(
        self, rulebase, ke, kde, ko, ki=0.5, *, scale: float = ACTUATOR_SCALE, anti_windup=True, name: str = "flc"
    ):
        g = check_gain_rows(name, {"ke": ke, "kde": kde, "ko": ko, "ki": ki}, _specs(0, 0, 0))
        if not scale > 0:
            raise ValueError(f"actuator scale must be > 0 N, got {scale!r}")
        self.rulebase = rulebase
        self.anti_windup = np.asarray(anti_windup, dtype=bool) if np.ndim(anti_windup) else bool(anti_windup)
        self.ke, self.kde, self.ko, self.ki, self.scale = g["ke"], g["kde"], g["ko"], g["ki"], float(scale)
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros_like(self.ki, dtype=float) if np.ndim(self.ki) else 0.0
        self._U = self._u = 0.0

    def surface(self, e, de):
        """The fuzzy PD surface U at error e [rad] and change of error de [rad/s]."""
        return self.rulebase.evaluate(self.ke * e, self.kde * de)

    def update(self, ref, y, y_rate, dt: float):
        self._U = self.surface(ref - y, -y_rate)
        self._u = self.scale * self.ko * (self._U + self.ki * self.integral)
        return self._u

    def track(self, u_achieved, dt: float) -> None:
        clipped = u_achieved - self._u
        # integrate unless the saturation already clips the output in that direction
        # & and | (never ~: on a Python bool it is an integer not) work on bools and arrays alike
        held = ((clipped < -1e-12) & (self._U > 0)) | ((clipped > 1e-12) & (self._U < 0))
        frozen = self.anti_windup & held
        self.integral = select(frozen, self.integral, self.integral + dt * self._U)

    def preset(self, u, rows=True) -> None:
        """Start with output ``u`` [N] at zero error (bumpless start from a held state);
        ``rows`` (bool or mask) says which rows start held."""
        ok = np.logical_and(rows, np.logical_and(self.ki > 0, self.ko > 0))
        self.integral = select(ok, u / select(ok, self.scale * self.ko * self.ki, 1.0), self.integral)


def fuzzy_linear_block(axis: "FuzzyAxis", period: float):
    """The FLC axis as a linear system (its rule surface's tangent plane at the origin:
    exact for ``flc-linear``, for ``flc`` only for small errors): inputs (r, y, ẏ),
    output u [N]; (A, B, C, D, state names). İ = U, u = S ko (U + ki I)."""
    surface = axis.rulebase if isinstance(axis.rulebase, LinearSurface) else LinearSurface(axis.rulebase)
    g = axis.scale * axis.ko
    U = np.array([surface.a * axis.ke, -surface.a * axis.ke, -surface.b * axis.kde])  # U = row · (r, y, ẏ)
    if axis.ki > 0:
        return np.zeros((1, 1)), U[None, :], np.array([[g * axis.ki]]), g * U[None, :], ("integrator",)
    return np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((1, 0)), g * U[None, :], ()
