"""The design studio's tests as data: what the rig does, and when (issue 15).

A :class:`StudioTest` fixes the rig (parameters, model, eq. (8) balance, the bench's
actuators and sensors, saturation, friction, mechanical stops), the start, the setpoint
changes per axis (steps and ramps), disturbance torques, faults and the specifications
the run is judged by. ``STANDARD_TESTS`` are the shipped ones, defined here in Python (a
data folder inside ``uotcs_core.experiments`` would not be in the wheel); custom tests
come from TOML files in the lesson format's style (``studio_files.load_test``).

The test is split into **events**: every setpoint change, torque pulse and fault onset.
Each event is measured over its window, from its time to the next event's (or the end),
on every axis that has a setpoint (``studio_run``).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

from ...model.bench import Plant, plant as bench_plant
from ...model.equilibrium import counterweight_length, resting_elevation, trim_thrust
from ...model.limits import LAB_STOPS, Saturation, Stops
from ...model.params import Params
from ...signals import AXES, DEFAULT_FMAX
from .. import identify_design
from .faults import Disturbance, EncoderBias, EncoderStuck, ExtraFriction, Faults, ThrustLoss, TorquePulse
from .specs import Spec

__all__ = ["SetpointChange", "Event", "StudioTest", "STANDARD_TESTS", "get_test"]

EPS = 1e-9  # s: two times closer than this are the same


@dataclass(frozen=True)
class SetpointChange:
    """From ``t_s`` the ``axis`` setpoint goes to ``to_deg``: at once (``ramp_s = 0``) or
    along a ramp of ``ramp_s`` seconds from where the setpoint was."""

    axis: str
    t_s: float
    to_deg: float
    ramp_s: float = 0.0

    @property
    def kind(self) -> str:
        return "ramp" if self.ramp_s > 0 else "step"


@dataclass(frozen=True)
class Event:
    """One thing that happens in a test: ``kind`` "step", "ramp", "disturbance" or a fault
    kind; ``axis`` the one it acts on (None: the whole rig); measured over [t_s, end_s)."""

    index: int  # 1, 2, … in time order
    kind: str
    t_s: float
    end_s: float
    axis: str | None
    item: object
    description: str


@dataclass(frozen=True)
class StudioTest:
    """A test; every field in the units of the files (deg, s, N, SI parameters).

    ``initial``: (travel, elevation, pitch) [deg], ``elevation`` None = where the rig rests
    with the motors off; ``held``: held there by the trim thrust. ``balance_at_deg``: Lw by
    eq. (8) for this resting angle (None: keep ``params.Lw``). ``stops``: the rig's
    mechanical stops (``LAB_STOPS``) or None.
    """

    name: str
    title: str
    summary: str = ""
    duration_s: float = 25.0
    params: Params = field(default_factory=Params)
    model: str = "first"
    balance_at_deg: float | None = None
    initial: tuple = (0.0, None, 0.0)
    held: bool = False
    plant: Plant = field(default_factory=lambda: bench_plant("paper"))
    saturation: Saturation = field(default_factory=lambda: Saturation(True, DEFAULT_FMAX))
    friction: tuple = (0.0, 0.0, 0.0)
    stops: Stops | None = LAB_STOPS
    changes: tuple = ()
    pulses: tuple = ()
    faults: tuple = ()
    specs: tuple = ()

    def __post_init__(self):
        if self.model not in ("first", "second"):
            raise ValueError(f"model must be 'first' or 'second', got {self.model!r}")
        last = {}
        for c in sorted(self.changes, key=lambda c: c.t_s):
            if c.axis not in AXES:
                raise ValueError(f"unknown axis {c.axis!r} in a setpoint change; valid: {', '.join(AXES)}")
            if c.axis in last and c.t_s < last[c.axis] - EPS:
                raise ValueError(
                    f"{c.axis} setpoint change at {c.t_s:g} s starts before the ramp before it ends "
                    f"({last[c.axis]:g} s)"
                )
            last[c.axis] = c.t_s + c.ramp_s
        if self.travel and any(c.axis == "pitch" for c in self.changes):
            raise ValueError("a test that moves the travel cannot set the pitch too: the travel loop sets it")
        for item in (*self.changes, *self.pulses, *self.faults):
            if item.t_s >= self.duration_s:
                raise ValueError(
                    f"{item.kind} at {item.t_s:g} s is not before the end of the test ({self.duration_s:g} s)"
                )
        # Cached: the simulator asks for the setpoints every controller period.
        object.__setattr__(self, "_segments", {a: self._axis_segments(a) for a in AXES})

    # ------------------------------------------------------------------ the rig and the start
    @property
    def travel(self) -> bool:
        """Whether the test moves the travel (then the controller needs a travel loop)."""
        return any(c.axis == "travel" for c in self.changes)

    def rig(self) -> Params:
        """The parameters the test runs with: the model, then eq. (8) at ``balance_at_deg``."""
        params = self.params.second_model() if self.model == "second" else self.params
        if self.balance_at_deg is not None:
            params = params.replace(Lw=counterweight_length(params, math.radians(self.balance_at_deg)))
        return params

    def start_deg(self) -> tuple[float, float, float]:
        """The start angles [deg], the rest angle filled in (on the stops if it is beyond them)."""
        travel, elevation, pitch = self.initial
        if elevation is None:
            elevation = math.degrees(resting_elevation(self.rig()))
            if self.stops is not None and self.stops.elevation is not None:
                lo, hi = (math.degrees(v) for v in self.stops.elevation)
                elevation = min(max(elevation, lo), hi)
        return float(travel), float(elevation), float(pitch)

    def x0(self) -> np.ndarray:
        """Start state (rad, rad/s), at rest."""
        return np.concatenate([np.radians(self.start_deg()), np.zeros(3)])

    def initial_thrust(self) -> float:
        """Per-motor thrust [N] of a held start, 0 at rest."""
        if not self.held:
            return 0.0
        _, e, p = np.radians(self.start_deg())
        return max(0.0, trim_thrust(self.rig(), e, p))

    def total_friction(self) -> np.ndarray:
        """The test's viscous friction plus the plant's [N m s/rad]."""
        return np.asarray(self.friction, dtype=float) + np.asarray(self.plant.friction, dtype=float)

    def disturbance(self) -> Disturbance | None:
        return Disturbance(self.pulses) if self.pulses else None

    def fault_hook(self) -> Faults | None:
        """A fresh fault hook for one run (a stuck encoder remembers its angle)."""
        return Faults(self.faults) if self.faults else None

    # ------------------------------------------------------------------ setpoints
    def _axis_segments(self, axis: str):
        """(times, start values, end values, ramp lengths) of the axis' setpoint [rad]."""
        j = AXES.index(axis)
        has_setpoint = (axis == "travel") == self.travel or axis == "elevation"
        if not has_setpoint:
            return None
        value = math.radians(self.start_deg()[j])
        times, starts, ends, ramps = [0.0], [value], [value], [0.0]
        for c in sorted((c for c in self.changes if c.axis == axis), key=lambda c: c.t_s):
            times.append(c.t_s)
            starts.append(value)
            value = math.radians(c.to_deg)
            ends.append(value)
            ramps.append(c.ramp_s)
        return times, starts, ends, ramps

    def setpoint(self, axis: str, t: float) -> float:
        """The ``axis`` setpoint [rad] at time ``t`` [s]; NaN when the axis has none
        (travel in a test that does not move it, pitch when the travel loop sets it)."""
        seg = self._segments[axis]
        if seg is None:
            return math.nan
        times, starts, ends, ramps = seg
        k = bisect_right(times, t + EPS) - 1
        if ramps[k] == 0.0 or t >= times[k] + ramps[k]:
            return ends[k]
        return starts[k] + (ends[k] - starts[k]) * (t - times[k]) / ramps[k]

    def reference(self, t: float) -> np.ndarray:
        """Setpoints (travel, elevation, pitch) [rad] at ``t``: the simulator's reference."""
        return np.array([self.setpoint("travel", t), self.setpoint("elevation", t), self.setpoint("pitch", t)])

    # ------------------------------------------------------------------ events
    def moving(self, axis: str, t0: float, t1: float) -> bool:
        """Whether the axis' setpoint changes in [t0, t1): a change starts there (another event
        at the same time) or a ramp runs through it."""
        return any(c.axis == axis and c.t_s < t1 - 1e-9 and c.t_s + c.ramp_s > t0 - 1e-9 for c in self.changes)

    def measured_metrics(self, event: Event) -> dict[str, tuple[str, ...]]:
        """The metric names an event measures per axis (before running: for checking specs)."""
        out = {}
        for axis in AXES:
            if math.isnan(self.setpoint(axis, event.t_s)):
                continue
            if isinstance(event.item, SetpointChange) and event.item.axis == axis:
                out[axis] = ("overshoot_pct", "settling_time_s", "rise_time_s", "steady_state_error_deg") + (
                    ("tracking_error_deg",) if event.kind == "ramp" else ()
                )
            elif not self.moving(axis, event.t_s, event.end_s):
                out[axis] = ("steady_state_error_deg", "max_deviation_deg", "recovery_time_s")
        return out

    def events(self) -> tuple[Event, ...]:
        """Every setpoint change, pulse and fault onset in time order, each with its window."""
        items = sorted((*self.changes, *self.pulses, *self.faults), key=lambda i: i.t_s)
        times = sorted({round(i.t_s, 9) for i in items})
        out = []
        for k, item in enumerate(items, start=1):
            later = [t for t in times if t > item.t_s + EPS]
            end = later[0] if later else self.duration_s
            out.append(
                Event(k, item.kind, float(item.t_s), float(end), getattr(item, "axis", None), item, describe_item(item))
            )
        return tuple(out)


def describe_item(item) -> str:
    """One line for an event, e.g. 'elevation step to 0° at 0 s'."""
    if isinstance(item, SetpointChange):
        how = f"ramp to {item.to_deg:g}° over {item.ramp_s:g} s" if item.ramp_s else f"step to {item.to_deg:g}°"
        return f"{item.axis} {how} at {item.t_s:g} s"
    if isinstance(item, TorquePulse):
        return f"{item.torque_Nm:+g} N m on {item.axis} for {item.duration_s:g} s at {item.t_s:g} s"
    if isinstance(item, ThrustLoss):
        how = f"over {item.ramp_s:g} s" if item.ramp_s else "at once"
        return f"{item.rotor} rotor loses {100 * item.loss:g} % of its thrust {how} from {item.t_s:g} s"
    if isinstance(item, ExtraFriction):
        return f"{item.axis} friction +{item.friction:g} N m s/rad from {item.t_s:g} s"
    if isinstance(item, EncoderBias):
        return f"{item.axis} encoder reads {item.bias_deg:+g}° from {item.t_s:g} s"
    if isinstance(item, EncoderStuck):
        return f"{item.axis} encoder stuck from {item.t_s:g} s"
    raise TypeError(f"not a test item: {item!r}")


# ---------------------------------------------------------------------------- the standard tests
def _specs(*items) -> tuple[Spec, ...]:
    return tuple(Spec(metric, axis, limit) for metric, axis, limit in items)


_STEP = (
    ("overshoot_pct", "elevation", 10.0),
    ("settling_time_s", "elevation", 10.0),
    ("steady_state_error_deg", "elevation", 0.5),
    ("peak_thrust_N", "motors", 0.5),
    ("time_on_stop_s", "any", 0.0),
)
_HELD = dict(initial=(0.0, 0.0, 0.0), held=True)

_STANDARD = (
    StudioTest(
        "takeoff",
        "Take-off from the ground",
        "the rig sits on its lower stop (−45°, motors off; the counterweight would let it rest at −50°) "
        "and lifts to level flight",
        balance_at_deg=-50.0,
        changes=(SetpointChange("elevation", 0.0, 0.0),),
        specs=_specs(
            ("time_on_stop_s", "any", 2.0),
            ("overshoot_pct", "elevation", 10.0),
            ("settling_time_s", "elevation", 12.0),
            ("steady_state_error_deg", "elevation", 0.5),
            ("peak_thrust_N", "motors", 0.5),
        ),
    ),
    # The manoeuvres of paper figs 11 and 8, flown by *your* design (anti-windup as the design says,
    # on by default): named apart from the figures (`uotcs run fig11`, the fig11 lesson), which fly
    # the paper's controllers without anti-windup, so one name never gives two answers (issue 23).
    StudioTest(
        "step_m30_0",
        "Elevation step −30° → 0° (the manoeuvre of paper fig. 11)",
        "from rest at −30° (Lw by eq. 8) to level flight; the paper's FLC (anti-windup off, "
        "`uotcs run fig11`): no overshoot, level in 8 s",
        balance_at_deg=-30.0,
        initial=(0.0, -30.0, 0.0),
        changes=(SetpointChange("elevation", 0.0, 0.0),),
        specs=_specs(*_STEP),
    ),
    StudioTest(
        "step_m15_20",
        "Elevation step −15° → 20° (the manoeuvre of paper fig. 8)",
        "from rest at −15° (Lw = 0.2235 m, the paper's group one) to 20°; the paper (anti-windup off, "
        "`uotcs run fig8`): 28.5 % and 8.5–11 s",
        initial=(0.0, -15.0, 0.0),
        changes=(SetpointChange("elevation", 0.0, 20.0),),
        specs=_specs(("overshoot_pct", "elevation", 30.0), ("settling_time_s", "elevation", 12.0), *_STEP[2:]),
    ),
    StudioTest(
        "travel90",
        "Travel step 0° → 90°",
        "level flight held by the trim thrust; the travel loop turns the rig a quarter turn",
        duration_s=40.0,
        **_HELD,
        changes=(SetpointChange("travel", 1.0, 90.0),),
        specs=_specs(
            ("overshoot_pct", "travel", 10.0),
            ("settling_time_s", "travel", 30.0),
            ("steady_state_error_deg", "travel", 1.0),
            ("max_deviation_deg", "elevation", 5.0),
            ("peak_thrust_N", "motors", 0.5),
        ),
    ),
    StudioTest(
        "ramp",
        "Elevation ramps 0° → 20° → 0°",
        "level flight, then the setpoint climbs at 2°/s to 20°, holds, and comes back down",
        duration_s=40.0,
        **_HELD,
        changes=(SetpointChange("elevation", 2.0, 20.0, 10.0), SetpointChange("elevation", 22.0, 0.0, 10.0)),
        specs=_specs(
            ("tracking_error_deg", "elevation", 3.0),
            ("overshoot_pct", "elevation", 10.0),
            ("steady_state_error_deg", "elevation", 0.5),
            ("peak_thrust_N", "motors", 0.5),
        ),
    ),
    StudioTest(
        "disturbance",
        "Disturbance rejection: torque pulses",
        "level flight; the beam is pushed down (−0.1 N m for 0.5 s on elevation), then the rotor bar "
        "is twisted (+0.02 N m for 0.2 s on pitch)",
        **_HELD,
        pulses=(TorquePulse("elevation", 5.0, 0.5, -0.1), TorquePulse("pitch", 15.0, 0.2, 0.02)),
        specs=_specs(
            ("max_deviation_deg", "elevation", 3.0),
            ("recovery_time_s", "elevation", 5.0),
            ("max_deviation_deg", "pitch", 3.0),
            ("steady_state_error_deg", "elevation", 0.5),
            ("time_on_stop_s", "any", 0.0),
        ),
    ),
    StudioTest(
        "verification",
        "Verification sequence (60 s)",
        "the acceptance run: take off from −30° to 0°, climb to 20°, pitch 5° and back, descend to "
        "−10°, and a push at the end",
        duration_s=60.0,
        balance_at_deg=-30.0,
        initial=(0.0, -30.0, 0.0),
        changes=(
            SetpointChange("elevation", 0.0, 0.0),
            SetpointChange("elevation", 15.0, 20.0),
            SetpointChange("pitch", 27.0, 5.0),
            SetpointChange("pitch", 35.0, 0.0),
            SetpointChange("elevation", 40.0, -10.0),
        ),
        pulses=(TorquePulse("elevation", 52.0, 0.5, -0.1),),
        specs=_specs(
            ("overshoot_pct", "elevation", 15.0),
            ("settling_time_s", "elevation", 12.0),
            ("overshoot_pct", "pitch", 15.0),
            ("steady_state_error_deg", "elevation", 0.5),
            ("max_deviation_deg", "elevation", 3.0),
            ("peak_thrust_N", "motors", 0.5),
            ("time_on_stop_s", "any", 0.0),
        ),
    ),
    # The experiment `uotcs identify` is designed for (identify_design: what it excites, and why).
    StudioTest(
        "identification",
        f"Identification experiment ({identify_design.DURATION_S:g} s)",
        "level flight held; 60 s of PRBS setpoint steps (elevation ±12° about −12°, 0°, 12°; pitch ±8°) "
        "excite what `uotcs identify` fits, then 20 s of the verification's steps to predict; export the "
        "run and fit it (docs/identification.md)",
        duration_s=identify_design.DURATION_S,
        **_HELD,
        changes=tuple(SetpointChange(axis, t, deg) for axis, t, deg in identify_design.changes()),
        specs=_specs(("time_on_stop_s", "any", 0.0), ("peak_thrust_N", "motors", 0.5)),
    ),
    StudioTest(
        "fault_rotor_loss",
        "Fault: the front rotor loses 30 % at once",
        "level flight; at 5 s the front rotor's thrust drops to 70 % (a chipped propeller)",
        **_HELD,
        faults=(ThrustLoss("front", 0.3, 5.0),),
        specs=_specs(
            ("max_deviation_deg", "elevation", 3.0),
            ("max_deviation_deg", "pitch", 5.0),
            ("steady_state_error_deg", "elevation", 0.5),
            ("steady_state_error_deg", "pitch", 0.5),
        ),
    ),
    StudioTest(
        "fault_rotor_fade",
        "Fault: the back rotor fades to half its thrust",
        "level flight; from 5 s the back rotor loses thrust gradually, 50 % after 10 s (a weak battery)",
        **_HELD,
        faults=(ThrustLoss("back", 0.5, 5.0, 10.0),),
        specs=_specs(
            ("max_deviation_deg", "elevation", 2.0),
            ("max_deviation_deg", "pitch", 2.0),
            ("steady_state_error_deg", "elevation", 0.5),
        ),
    ),
    StudioTest(
        "fault_travel_friction",
        "Fault: a dry travel bearing during a 90° turn",
        "the travel step of travel90 with 0.05 N m s/rad of extra travel friction",
        duration_s=40.0,
        **_HELD,
        changes=(SetpointChange("travel", 1.0, 90.0),),
        faults=(ExtraFriction(0.05, 0.0),),
        specs=_specs(
            ("settling_time_s", "travel", 30.0),
            ("steady_state_error_deg", "travel", 1.0),
            ("max_deviation_deg", "elevation", 5.0),
        ),
    ),
    StudioTest(
        "fault_encoder_bias",
        "Fault: the elevation encoder reads 2° high",
        "level flight; from 5 s the elevation encoder adds 2°: the loop holds what it sees, so the rig "
        "flies 2° low (no feedback can see a sensor's bias: the steady-state spec fails by design)",
        **_HELD,
        faults=(EncoderBias("elevation", 2.0, 5.0),),
        specs=_specs(("steady_state_error_deg", "elevation", 0.5), ("max_deviation_deg", "pitch", 1.0)),
    ),
    StudioTest(
        "fault_encoder_stuck",
        "Fault: the elevation encoder sticks before a step",
        "level flight; at 5 s the elevation encoder stops counting, at 8 s the setpoint steps to 10°: the "
        "loop never sees the rig move and winds it up to the stop",
        **_HELD,
        changes=(SetpointChange("elevation", 8.0, 10.0),),
        faults=(EncoderStuck("elevation", 5.0),),
        specs=_specs(("overshoot_pct", "elevation", 20.0), ("time_on_stop_s", "any", 0.0)),
    ),
)

#: The shipped tests by name (``uotcs test --list``).
STANDARD_TESTS: dict[str, StudioTest] = {t.name: t for t in _STANDARD}


def get_test(name: str) -> StudioTest:
    """A standard test by name; ValueError naming the valid ones."""
    if name not in STANDARD_TESTS:
        hint = {"fig11": "step_m30_0", "fig8": "step_m15_20"}.get(name)
        hint = (
            (
                f" ({name} is a paper figure: `uotcs run {name}` flies the paper's controllers, anti-windup off; "
                f"the test of its manoeuvre for your design is {hint})"
            )
            if hint
            else ""
        )
        raise ValueError(f"unknown test {name!r}{hint}; standard tests: {', '.join(STANDARD_TESTS)}")
    return STANDARD_TESTS[name]
