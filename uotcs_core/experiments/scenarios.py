"""The paper's experiments (figs. 6–16) as data, and the runner that reproduces them.

Each ``Scenario`` fixes the rig (model variant, counterweight), the start (at rest, or held
by an initial thrust), the setpoint steps and the curves the paper draws (labels a1, b2 …),
each with its controller, saturation and mixer share. SPEC §5 and the paper's text are the
source; where the text is silent the choice is written in ``notes``.
Shared with the lessons (``lessons/*.toml`` name a scenario instead of repeating it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..control import DEFAULT_FMAX, ControllerConfig, PAPER_GAINS, build_controller
from ..model.bench import plant as bench_plant
from ..model.equilibrium import counterweight_length, trim_thrust
from ..model.linearization import linearize
from ..metrics import step_metrics
from ..model.params import Params
from ..simulation import Saturation, Trajectory, simulate, simulate_linear

__all__ = ["Curve", "Scenario", "SCENARIOS", "get_scenario", "run_scenario", "CurveResult"]

# The paper's fig. 3b has no anti-windup: the reproductions run without it.
FLC = ControllerConfig("flc", "flc", anti_windup=False)
PID = ControllerConfig("pid", "pid", anti_windup=False)
PID_PD = ControllerConfig("pid", "pd", anti_windup=False)
FLC_LINEAR = ControllerConfig(
    "flc", "flc", anti_windup=False, gains={"elevation": dict(PAPER_GAINS["elevation_linear"])}
)


@dataclass(frozen=True)
class Curve:
    label: str
    description: str
    controller: ControllerConfig = FLC
    saturation: bool = True
    share: float = 0.5
    model: str = "first"  # "first" or "second" (reference [1]: massless beam and pendulum link)
    style: str = "-"  # the paper's line style: "-" continuous, ":" dotted
    pitch_step: bool = True  # False: the pitch setpoint stays 0 (fig 8/10 a-curves)

    def config(self) -> ControllerConfig:
        return replace(self.controller, share=self.share)


@dataclass(frozen=True)
class Scenario:
    """One figure: start, steps [deg], duration [s], curves and the numbers the paper reports."""

    name: str
    title: str
    start_elevation: float  # deg
    elevation_ref: float  # deg (held if equal to the start)
    pitch_ref: float = 0.0  # deg
    balance_at: float | None = None  # deg: Lw from eq. (8) there; None = the default Lw (rests at −15°)
    held_start: bool = False  # an initial thrust holds the start (the paper's "group two")
    duration: float = 25.0
    measure: tuple[str, ...] = ("elevation",)
    curves: tuple[Curve, ...] = ()
    linear: bool = False  # fig 6: the linearised model at (0, −30°, 0)
    paper: dict = field(default_factory=dict)  # label -> {"overshoot_pct": .., "settling_time_s": ..}
    notes: str = ""

    def curve(self, label: str) -> Curve:
        for c in self.curves:
            if c.label == label:
                return c
        raise KeyError(f"{self.name} has no curve {label!r}; curves: {[c.label for c in self.curves]}")


def _four(controller, prefix, what, pitch_step):
    return tuple(
        Curve(
            f"{prefix}{i}",
            f"{what}, {'saturation' if sat else 'no saturation'}, gain {g}",
            controller,
            sat,
            share,
            pitch_step=pitch_step,
        )
        for i, (sat, share, g) in enumerate(
            ((True, 0.5, "½"), (True, 1.0, "1"), (False, 0.5, "½"), (False, 1.0, "1")), start=1
        )
    )


_GROUP = _four(FLC, "a", "FLC, elevation step only", False) + _four(FLC, "b", "FLC, elevation and pitch steps", True)


_COUPLED = (
    Curve("a1", "FLC, saturation", FLC, True),
    Curve("a2", "FLC, no saturation", FLC, False),
    Curve("b1", "PID, saturation", PID, True),
    Curve("b2", "PID, no saturation", PID, False),
    Curve("a1_second", "FLC, saturation, second model", FLC, True, model="second", style=":"),
    Curve("b1_second", "PID, saturation, second model", PID, True, model="second", style=":"),
)

_SCENARIOS = (
    Scenario(
        "fig6",
        "Unit steps on the linearised model at (0, −30°, 0), linear-tuned FLC gains",
        start_elevation=-30.0,
        elevation_ref=-30.0 + math.degrees(1.0),
        pitch_ref=math.degrees(1.0),
        balance_at=-30.0,
        duration=20.0,
        linear=True,
        measure=("elevation", "pitch"),
        curves=(
            Curve(
                "a",
                "FLC (0.3, 0.07, 15) elevation, (0.46, 0.04, 17) pitch, unit (1 rad) steps",
                FLC_LINEAR,
                saturation=False,
            ),
        ),
        notes="Both unit steps (1 rad) are applied together on the linear model; elevation and pitch "
        "decouple there, so this equals the paper's two separate runs.",
    ),
    Scenario(
        "fig7a",
        "Pitch step 0 → −5° after nonlinear tuning",
        start_elevation=0.0,
        elevation_ref=0.0,
        pitch_ref=-5.0,
        held_start=True,
        duration=15.0,
        measure=("pitch",),
        curves=(Curve("a", "FLC, saturation", FLC, True),),
        notes="Started level, held by the trim thrust (default Lw): at −30° with zero thrust a zero "
        "lower thrust limit leaves no authority for a negative pitch.",
    ),
    Scenario(
        "fig7b",
        "Elevation step −10° → 30° after nonlinear tuning",
        start_elevation=-10.0,
        elevation_ref=30.0,
        balance_at=-10.0,
        duration=20.0,
        curves=(Curve("b", "FLC, saturation", FLC, True),),
    ),
    Scenario(
        "fig8",
        "Group one: −15° (zero thrust, Lw = 0.2235 m) → 20°, with and without pitching (elevation)",
        start_elevation=-15.0,
        elevation_ref=20.0,
        pitch_ref=5.0,
        duration=25.0,
        curves=_GROUP,
        paper={
            "b1": {"overshoot_pct": 28.5, "settling_time_s": 11.0},
            "b2": {"overshoot_pct": 30.0, "settling_time_s": 11.0},
            "a1": {"settling_time_s": 8.5},
        },
        notes="a-curves step elevation only; b-curves also step pitch 0 → 5° (the size is not printed).",
    ),
    Scenario(
        "fig9",
        "Group one: pitch responses of the fig. 8 runs",
        start_elevation=-15.0,
        elevation_ref=20.0,
        pitch_ref=5.0,
        duration=25.0,
        measure=("pitch",),
        curves=_GROUP[4:],
    ),
    Scenario(
        "fig10",
        "Group two: level start held by an initial thrust → 20°",
        start_elevation=0.0,
        elevation_ref=20.0,
        pitch_ref=5.0,
        held_start=True,
        duration=25.0,
        curves=_GROUP,
    ),
    Scenario(
        "fig11",
        "Elevation −30° → 0°: FLC vs PID with and without saturation",
        start_elevation=-30.0,
        elevation_ref=0.0,
        balance_at=-30.0,
        duration=25.0,
        curves=(
            Curve("a1", "FLC, saturation, gain ½", FLC, True, 0.5),
            Curve("a2", "FLC, saturation, gain 1", FLC, True, 1.0),
            Curve("a3", "FLC, no saturation", FLC, False, 0.5),
            Curve("b1", "PID, saturation", PID, True, 0.5),
            Curve("b3", "PID, no saturation", PID, False, 0.5),
        ),
        paper={
            "a1": {"overshoot_pct": 0.0, "settling_time_s": 8.0},
            "a3": {"overshoot_pct": 0.0, "settling_time_s": 8.0},
            "b1": {"overshoot_pct": 25.8, "settling_time_s": 10.0},
            "b3": {"overshoot_pct": 8.3, "settling_time_s": 9.5},
        },
    ),
    Scenario(
        "fig12",
        "Pitch-only manoeuvre 0 → 5° at −30°: FLC vs PID vs PD, gains ½ and 1",
        start_elevation=-30.0,
        elevation_ref=-30.0,
        pitch_ref=5.0,
        balance_at=-30.0,
        duration=20.0,
        measure=("pitch",),
        curves=(
            Curve("a1", "FLC, gain ½", FLC, True, 0.5),
            Curve("a2", "FLC, gain 1", FLC, True, 1.0),
            Curve("b1", "PD pitch, gain ½", PID_PD, True, 0.5),
            Curve("b3", "PD pitch, gain 1", PID_PD, True, 1.0),
            Curve("b2", "PID pitch, gain ½", PID, True, 0.5),
            Curve("b4", "PID pitch, gain 1", PID, True, 1.0),
        ),
        paper={"b1": {"steady_state_error": "non-zero"}, "b3": {"steady_state_error": "non-zero"}},
    ),
    Scenario(
        "fig13",
        "Elevation −30° → 0° with pitch 0 → 5°: FLC vs PID, first and second model",
        start_elevation=-30.0,
        elevation_ref=0.0,
        pitch_ref=5.0,
        balance_at=-30.0,
        duration=25.0,
        curves=_COUPLED,
        paper={
            "a1": {"overshoot_pct": 33.0, "settling_time_s": 9.5},
            "b1": {"overshoot_pct": 53.0, "settling_time_s": 13.5},
        },
    ),
    Scenario(
        "fig14",
        "As fig. 13 with a PD pitch controller",
        start_elevation=-30.0,
        elevation_ref=0.0,
        pitch_ref=5.0,
        balance_at=-30.0,
        duration=25.0,
        curves=(
            Curve("a1", "FLC, saturation", FLC, True),
            Curve("b1", "PID elevation + PD pitch, saturation", PID_PD, True),
            Curve("b2", "PID elevation + PD pitch, no saturation", PID_PD, False),
        ),
        paper={"b1": {"overshoot_pct": 37.0, "settling_time_s": 11.0}},
    ),
    Scenario(
        "fig15",
        "Pitch 0 → −5° with elevation −30° → 0°, PD pitch controller",
        start_elevation=-30.0,
        elevation_ref=0.0,
        pitch_ref=-5.0,
        balance_at=-30.0,
        duration=25.0,
        measure=("pitch",),
        curves=(
            Curve("a1", "FLC, saturation", FLC, True),
            Curve("b1", "PID elevation + PD pitch, saturation", PID_PD, True),
            Curve("a1_second", "FLC, second model", FLC, True, model="second", style=":"),
            Curve("b1_second", "PD pitch, second model", PID_PD, True, model="second", style=":"),
        ),
        paper={"b1": {"steady_state_error": "non-zero"}},
    ),
    Scenario(
        "fig16",
        "Pitch 0 → −5° with elevation −30° → 0°, PID pitch controller",
        start_elevation=-30.0,
        elevation_ref=0.0,
        pitch_ref=-5.0,
        balance_at=-30.0,
        duration=25.0,
        measure=("pitch",),
        curves=(
            Curve("a1", "FLC, saturation", FLC, True),
            Curve("b1", "PID, saturation", PID, True),
            Curve("a1_second", "FLC, second model", FLC, True, model="second", style=":"),
            Curve("b1_second", "PID, second model", PID, True, model="second", style=":"),
        ),
        paper={"b1": {"steady_state_error": "≈ 0 (the PID removes it)"}},
    ),
)

SCENARIOS: dict[str, Scenario] = {s.name: s for s in _SCENARIOS}


def get_scenario(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; valid names: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


@dataclass
class CurveResult:
    curve: Curve
    trajectory: Trajectory
    metrics: dict  # axis -> StepMetrics


def rig(scenario: Scenario, model: str = "first", base: Params | None = None) -> Params:
    """The parameters a scenario runs with: model variant, then Lw by eq. (8) if asked."""
    params = base or Params()
    if model == "second":
        params = params.second_model()
    if scenario.balance_at is not None:
        params = params.replace(Lw=counterweight_length(params, math.radians(scenario.balance_at)))
    return params


def _reference(scenario: Scenario, curve: Curve) -> tuple[float, float, float]:
    pitch = scenario.pitch_ref if curve.pitch_step else 0.0
    return (math.nan, math.radians(scenario.elevation_ref), math.radians(pitch))


def run_curve(
    scenario: Scenario,
    curve: Curve,
    *,
    duration: float | None = None,
    base: Params | None = None,
    plant="paper",
    controller=None,
) -> CurveResult:
    """Run one curve on the ``plant`` rig ("paper": the ideal rig; "bench": rotor lag and
    encoders; or a ``model.bench.Plant``). ``controller``: fly this (unbuilt: ``controller(params, saturation, F0)``)
    instead of the curve's own, all else equal."""
    rig_plant = bench_plant(plant)
    params = rig(scenario, curve.model, base)
    e0 = math.radians(scenario.start_elevation)
    F0 = max(0.0, trim_thrust(params, e0)) if scenario.held_start else 0.0
    sat = Saturation(enabled=curve.saturation, f_max=DEFAULT_FMAX)
    controller = (
        build_controller(params, curve.config(), saturation=sat, initial_thrust=F0)
        if controller is None
        else controller(params, sat, F0)
    )
    ref = _reference(scenario, curve)
    T = duration or scenario.duration
    if scenario.linear:
        x_op = np.array([0.0, e0, 0.0, 0.0, 0.0, 0.0])
        A, B = linearize(params, x_op, np.zeros(2))
        traj = simulate_linear(A, B, x_op, np.zeros(2), x_op, T, controller=controller, reference=ref)
    else:
        traj = simulate(
            params,
            [0.0, e0, 0.0],
            T,
            controller=controller,
            reference=ref,
            saturation=sat,
            actuators=rig_plant.actuators,
            sensors=rig_plant.sensors,
            rotor_start=(F0, F0),
            friction=rig_plant.friction,
        )
    metrics = {}
    for axis, idx in (("elevation", 1), ("pitch", 2)):
        start = traj.x[0, idx]
        if abs(ref[idx] - start) > 1e-9:
            metrics[axis] = step_metrics(
                traj.t,
                np.degrees(traj.x[:, idx]),
                t_step=0.0,
                y_final_ref=math.degrees(ref[idx]),
                u=traj.u if not scenario.linear else None,
            )
    traj.meta.update(scenario=scenario.name, curve=curve.label)
    return CurveResult(curve, traj, metrics)


def run_scenario(
    name: str, *, duration: float | None = None, base: Params | None = None, progress=None, plant="paper"
) -> dict[str, CurveResult]:
    """Run every curve of a scenario; ``progress(i, n, label)`` is called before each."""
    scenario = get_scenario(name)
    results = {}
    for i, curve in enumerate(scenario.curves):
        if progress is not None:
            progress(i, len(scenario.curves), curve.label)
        results[curve.label] = run_curve(scenario, curve, duration=duration, base=base, plant=plant)
    return results
