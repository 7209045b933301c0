"""Controllers for the UOTCS helicopter: the paper's FLC, PID/PD, LQR, travel cascade.

``build_controller(params, ControllerConfig(...))`` is the one entry point the scenarios,
the CLI and the browser lab use; every controller has ``period``, ``reset()`` and
``update(t, x, ref) -> (Ff, Fb)`` [N] before the saturation block.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..model.params import Params
from ..signals import DEFAULT_FMAX, TRAVEL_PITCH_LIMIT_DEG
from ..model.limits import Saturation
from .base import GainSpec, check_gains, stack_rows
from .flc import ACTUATOR_SCALE, FLC_SPECS, PAPER_GAINS, FuzzyAxis, LinearSurface, fuzzy_linear_block, rule_base
from .helicopter import HelicopterController, ManualAxis, Mixer, TravelCascade
from .kinds import AXIS_KINDS, KIND_TITLES, AxisKind, kind, register, rows_or_one
from .lqr import LQR_SPECS, LQRController
from .pid import PID, PID2DOF, TRACKING_OFF, pid2dof_specs, pid_linear_block, pid_specs
from .tuning import DEFAULT_OMEGA, pole_placement_pid

__all__ = [
    "ControllerConfig",
    "build_controller",
    "gain_specs",
    "AXIS_KINDS",
    "TRAVEL_KINDS",
    "GainSpec",
    "FuzzyAxis",
    "PID",
    "LQRController",
    "HelicopterController",
    "Mixer",
    "ManualAxis",
    "TravelCascade",
    "ACTUATOR_SCALE",
    "PAPER_GAINS",
    "KIND_TITLES",
    "PID2DOF",
    "LinearSurface",
    "DEFAULT_FMAX",
    "AxisKind",
    "register",
    "kind",
]

# AXIS_KINDS and KIND_TITLES (what a student reads for each kind) are live views of the
# registry in kinds.py; the built-in kinds are registered at the end of this module.
TRAVEL_KINDS = ("off", "flc", "pid", "lqr")
TRAVEL_PITCH_LIMIT = math.radians(TRAVEL_PITCH_LIMIT_DEG)


@lru_cache(maxsize=None)
def _design_channels():
    """The calibrated rig's linear channels at −30° (PID/PD design point) and the travel
    lever at level flight (cascade design point)."""
    from ..model.dynamics import generalized_forces, mass_matrix
    from ..model.equilibrium import trim_thrust
    from ..model.linearization import channels, linearize, operating_point

    p, x0, u0 = operating_point(Params(), math.radians(-30.0))
    ch = channels(*linearize(p, x0, u0))
    # Travel lever with the pitch loop closed (quasi-static): tilting by θ at level hover
    # gives λ̈ ≈ −b θ with b = −∂Q_λ/∂θ / D_λλ = Laf ΣF / D_λλ.
    F0 = trim_thrust(Params(), 0.0)
    dq = np.array([0.0, 0.0, 1e-6])
    dQ = (generalized_forces(Params(), dq, [F0, F0]) - generalized_forces(Params(), -dq, [F0, F0]))[0] / 2e-6
    b = -dQ / mass_matrix(Params(), np.zeros(3))[0, 0]
    return ch, float(b)


@lru_cache(maxsize=None)
def _specs(kind_name: str, axis: str) -> dict[str, GainSpec]:
    if axis not in ("elevation", "pitch", "travel"):
        raise ValueError(f"unknown axis {axis!r}; valid: elevation, pitch, travel")
    if kind_name in ("lqr", "manual"):  # the same table on every axis
        return dict(kind(kind_name).specs(axis))
    if axis == "travel":
        ch, b = _design_channels()
        w = 0.5  # rad/s: well below the pitch loop
        if kind_name == "pid":
            return pid_specs(w**2 / b, 0.0, 2 * w / b)
        if kind_name == "flc":
            # chosen by a small sweep (30° travel step, FLC inner loops): 0 % / 19 s
            return {
                "ke": GainSpec(3.0, 0.0, 100.0, "1/rad", "travel error normalising gain"),
                "kde": GainSpec(20.0, 0.0, 200.0, "s/rad", "travel rate normalising gain"),
                "ko": GainSpec(1.0, 0.0, 2.0, "-", "output gain, times the 15° pitch limit"),
                "ki": GainSpec(0.0, 0.0, 10.0, "1/s", "integral of the fuzzy output"),
            }
        raise ValueError(f"unknown travel controller {kind_name!r}; valid: {list(TRAVEL_KINDS)}")
    return dict(kind(kind_name).specs(axis))


def _pid_gains(axis: str) -> dict:
    """The pole-placement PID of ``axis`` on the calibrated rig's channel at −30°."""
    ch, _ = _design_channels()
    c = ch[axis]
    return pole_placement_pid(abs(c.K), c.T, DEFAULT_OMEGA[axis])


def gain_specs(kind: str, axis: str = "elevation") -> dict[str, GainSpec]:
    """Editable gains of a controller kind on an axis (defaults, ranges, units, labels)."""
    return dict(_specs(kind, axis))


# ---------------------------------------------------------------------------- the built-in kinds
def _fuzzy(linear: bool):
    def build(g, anti, axis, rule_table, rows):
        surface = rule_base(axis, rule_table)
        return FuzzyAxis(
            LinearSurface(surface) if linear else surface,
            g["ke"],
            g["kde"],
            g["ko"],
            g["ki"],
            anti_windup=anti,
            name=f"{axis} {'flc-linear' if linear else 'flc'}",
        )

    return build


def _build_pid(g, anti, axis, rule_table, rows):
    return PID(g["kp"], g["ki"], g["kd"], g["tf"], rows_or_one(anti, rows, g["tt"], TRACKING_OFF), name=f"{axis} pid")


def _build_pid2dof(g, anti, axis, rule_table, rows):
    return PID2DOF(
        g["kp"],
        g["ki"],
        g["kd"],
        g["tf"],
        rows_or_one(anti, rows, g["tt"], TRACKING_OFF),
        g["b"],
        g["c"],
        name=f"{axis} pid2dof",
    )


def _manual_block(axis, period):
    return np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((1, 0)), np.zeros((1, 3)), ()


for _entry in (
    AxisKind("flc", "FLC (fuzzy)", lambda axis: FLC_SPECS[axis], _fuzzy(False), fuzzy_linear_block),
    # the rule surface's slope at the origin (flc.py: LinearSurface)
    AxisKind("flc-linear", "FLC's linear twin", lambda axis: FLC_SPECS[axis], _fuzzy(True), fuzzy_linear_block),
    AxisKind("pid", "PID", lambda axis: pid_specs(**_pid_gains(axis)), _build_pid, pid_linear_block),
    # the paper's PD is its PID without the integral: the same kp, kd (tuning.py)
    AxisKind(
        "pd",
        "PD",
        lambda axis: pid_specs(_pid_gains(axis)["kp"], 0.0, _pid_gains(axis)["kd"], with_integral=False),
        lambda g, anti, axis, rule_table, rows: PID(g["kp"], 0.0, g["kd"], g["tf"], name=f"{axis} pd"),
        pid_linear_block,
    ),
    # the same loop gains as the PID; only the setpoint weights differ
    AxisKind("pid2dof", "2-DOF PID", lambda axis: pid2dof_specs(**_pid_gains(axis)), _build_pid2dof, pid_linear_block),
    AxisKind("lqr", "LQR (both axes)", lambda axis: LQR_SPECS),  # built from both axes by build_controller
    AxisKind(
        "manual",
        "manual",
        lambda axis: {"u": GainSpec(0.0, -2.0, 2.0, "N", f"{axis} command (collective or differential)")},
        lambda g, anti, axis, rule_table, rows: ManualAxis(g["u"]),
        _manual_block,
    ),
):
    register(_entry)


@dataclass(frozen=True)
class ControllerConfig:
    """What to build. ``gains`` maps an axis ("elevation", "pitch", "travel", or "lqr")
    to its gain overrides; missing gains take their defaults.

    ``share``: the paper's "gain ½ / gain 1" (Mixer); ``feedforward``: add the eq. (8)
    trim thrust at the elevation setpoint; ``rule_table``: "mvw", "paper" or a 7×7 table
    of output-set indices (as nested tuples, so that configs compare equal) for the FLCs;
    ``anti_windup``: FLC conditional integration and PID back-calculation (the paper's
    fig. 3b has neither; the scenarios that reproduce it turn it off).
    """

    elevation: str = "flc"
    pitch: str = "flc"
    travel: str = "off"
    gains: dict = field(default_factory=dict)
    share: float = 0.5
    feedforward: bool = False
    period: float = 0.01
    rule_table: str = "mvw"
    anti_windup: bool = True

    def __post_init__(self):
        for axis, kind, valid in (
            ("elevation", self.elevation, AXIS_KINDS),
            ("pitch", self.pitch, AXIS_KINDS),
            ("travel", self.travel, TRAVEL_KINDS),
        ):
            if kind not in valid:
                raise ValueError(f"unknown {axis} controller {kind!r}; valid: {list(valid)}")
        if (self.elevation == "lqr") != (self.pitch == "lqr"):
            raise ValueError("LQR is a multivariable controller: choose it for both elevation and pitch")
        if self.travel == "lqr" and self.elevation != "lqr":
            raise ValueError("travel 'lqr' needs elevation and pitch 'lqr' (one state-feedback law)")
        if isinstance(self.rule_table, str):
            if self.rule_table not in ("mvw", "paper"):
                raise ValueError(f"unknown rule table {self.rule_table!r}; valid: 'mvw', 'paper' or a 7x7 table")
        else:
            table = np.asarray(self.rule_table)
            if (
                table.shape != (7, 7)
                or not np.issubdtype(table.dtype, np.integer)
                or table.min() < -1
                or table.max() > 6
            ):
                raise ValueError(
                    "a custom rule table must be 7x7 integers in -1..6 (-1 = no rule), "
                    f"got {np.asarray(self.rule_table).tolist()!r}"
                )
        unknown = sorted(set(self.gains) - {"elevation", "pitch", "travel", "lqr"})
        if unknown:
            raise ValueError(f"unknown gain group(s) {unknown}; valid: elevation, pitch, travel, lqr")


# What every row of one controller must share (the rest — gains, share, anti-windup —
# may differ per row).
_SHARED = ("elevation", "pitch", "travel", "feedforward", "period", "rule_table")


def _axis(kind_name: str, axis: str, configs, rule_table):
    group = [c.gains.get(axis, {}) for c in configs]
    g = stack_rows([check_gains(f"{axis} {kind_name}", gains, _specs(kind_name, axis)) for gains in group])
    anti = np.array([c.anti_windup for c in configs]) if len(configs) > 1 else configs[0].anti_windup
    built = kind(kind_name).build(g, anti, axis, rule_table, len(configs))
    built.kind = kind_name  # the studio's linear analysis finds the kind's block by it
    return built


def _rows(params, config):
    params = [params] if isinstance(params, Params) else list(params)
    configs = [config] if isinstance(config, ControllerConfig) else list(config)
    if not configs or not all(isinstance(c, ControllerConfig) for c in configs):
        raise TypeError("config must be a ControllerConfig or a non-empty sequence of them")
    if not params or not all(isinstance(p, Params) for p in params):
        raise TypeError("params must be a Params or a non-empty sequence of them")
    n = max(len(params), len(configs))
    if {len(params), len(configs)} - {1, n}:
        raise ValueError(f"{len(params)} rigs and {len(configs)} configs: give one of each, or n of both")
    for attr in _SHARED:
        if len({repr(getattr(c, attr)) for c in configs}) > 1:
            raise ValueError(f"all rows of one controller need the same {attr}; got several")
    return params * (n // len(params)), configs * (n // len(configs))


def build_controller(
    params, config: ControllerConfig = ControllerConfig(), *, saturation: Saturation | None = None, initial_thrust=0.0
):
    """The controller ``config`` describes, for the rig ``params``.

    ``params`` and ``config`` may also be sequences of n rigs and configs (or one of them
    a single item): the controller then flies n rows at once (``update`` takes (n, 6)
    states), each row equal to its own scalar controller. ``initial_thrust`` [N per
    motor, float or one per row]: start from a held state (the paper's "initial thrust
    force" runs) — the integrators are preset so the first command holds it.
    """
    saturation = saturation if saturation is not None else Saturation(f_max=DEFAULT_FMAX)
    rigs, configs = _rows(params, config)
    c0 = configs[0]
    if c0.elevation == "lqr":
        return LQRController(
            rigs if len(rigs) > 1 else rigs[0],
            [c.gains.get("lqr", {}) for c in configs],
            travel=c0.travel == "lqr",
            saturation=saturation,
            period=c0.period,
        )
    elevation = _axis(c0.elevation, "elevation", configs, c0.rule_table)
    pitch = _axis(c0.pitch, "pitch", configs, c0.rule_table)
    travel = None
    if c0.travel != "off":
        tg = stack_rows(
            [
                check_gains(f"travel {c0.travel}", c.gains.get("travel", {}), _specs(c0.travel, "travel"))
                for c in configs
            ]
        )
        if c0.travel == "flc":
            axis = FuzzyAxis(
                rule_base("elevation", c0.rule_table),
                tg["ke"],
                tg["kde"],
                tg["ko"],
                tg["ki"],
                scale=TRAVEL_PITCH_LIMIT,
                name="travel flc",
            )
        else:
            axis = PID(tg["kp"], tg["ki"], tg["kd"], tg["tf"], tg["tt"], name="travel pid")
        axis.kind = c0.travel
        travel = TravelCascade(axis, TRAVEL_PITCH_LIMIT)
    share = np.array([c.share for c in configs]) if len(configs) > 1 else c0.share
    return HelicopterController(
        elevation,
        pitch,
        travel=travel,
        mixer=Mixer(share),
        saturation=saturation,
        feedforward=rigs if c0.feedforward else None,
        period=c0.period,
        initial_thrust=initial_thrust,
    )
