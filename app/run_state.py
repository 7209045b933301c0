"""What the loop makes of a session's inputs: its helicopters, clock and recorded run.

A :class:`RunState` belongs to the loop thread: once its session is registered with
the loop, only that thread changes it (the views read it from the same thread when the
loop pushes them). Other threads reach it only through commands queued on the session's
inputs (a reset, a push, a new controller, a history snapshot).

On the bench rig (``InputValues.plant``, ``uotcs_core.model.bench``) each helicopter
also carries its rotors (an ``ActuatorState``: the thrust lags the command) and its
encoders (a ``SensorState``: what the controller reads), as ``simulate`` wires them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uotcs_core.model.bench import PLANTS, Plant
from uotcs_core.signals import AXES

from .drivers import build_driver
from .flight_hooks import FlightHooks
from .history import HISTORY_SECONDS, RECORD_PERIOD, History
from .inputs import InputValues, rest_state
from .step_events import StepEvent, input_changes

__all__ = ["Rig", "RunState", "periods"]

_STEP_EPS_DEG = 0.05  # a setpoint change smaller than this is no step worth measuring


@dataclass
class Rig:
    """One simulated helicopter of a session: the main one or the compare-mode ghost."""

    name: str
    x: np.ndarray
    controller: object  # an app.drivers driver: reset(), update(t, x, ref, manual)
    u: np.ndarray = field(default_factory=lambda: np.zeros(2))  # applied thrust, held (ZOH)
    u_cmd: np.ndarray = field(default_factory=lambda: np.zeros(2))  # before saturation
    rotors: object = None  # the bench's ActuatorState, None on the ideal rig
    sensors: object = None  # the bench's SensorState, None on the ideal rig
    hooks: FlightHooks | None = None  # a studio test's ramps, pulses and faults, while flying one
    _next: np.ndarray | None = None  # the rotors' mean thrust over the coming step, once asked

    def reset(self, x0: np.ndarray, plant: Plant | None = None, thrust: float = 0.0) -> None:
        self.x = x0.copy()
        self.u = np.zeros(2)
        self.u_cmd = np.zeros(2)
        self.controller.reset()
        if plant is not None:
            self.fly(plant, np.full(2, float(thrust)))

    def fly(self, plant: Plant, thrust) -> None:
        """Fly ``plant`` from now on: on the bench, rotors spinning at ``thrust`` (N) and
        encoders read afresh; on the ideal rig neither."""
        self.rotors = None if plant.actuators.ideal else plant.actuators.start(np.array(thrust, dtype=float))
        self.sensors = None if plant.sensors.ideal else plant.sensors.start()
        self._next = None

    def measured(self, period: float, t: float = 0.0) -> np.ndarray:
        """What the controller reads at the sample at ``t``, ``period`` s after the last (a
        copy): the state, through a flown test's faulty encoder, then the bench's encoders."""
        seen = self.x.copy() if self.hooks is None else self.hooks.measure(t, self.x.copy())
        return seen if self.sensors is None else np.array(self.sensors.measure(seen, period))

    def applied(self, dt: float, t: float = 0.0) -> np.ndarray:
        """The thrust the plant gets over the coming ``dt`` step (from ``t``): the held
        command, or on the bench the rotors' mean thrust, after a flown test's thrust loss
        (asked once per step; ``stepped`` moves on)."""
        if self.rotors is None:
            return self.u
        if self._next is None:
            thrust = self.rotors.step(self.u, dt)
            self._next = thrust if self.hooks is None else self.hooks.thrust(t, thrust)
        return self._next

    def stepped(self) -> None:
        self._next = None

    @property
    def thrust(self) -> np.ndarray:
        """The thrust the rotors give now (the scene's thrust arrows)."""
        return self.u if self.rotors is None else self.rotors.thrust


def periods(period_s: float, dt: float) -> tuple[int, int]:
    """Controller period and history period in simulator steps.

    Both are whole numbers of steps and the history period a whole number of controller
    periods, so every session with the same controller period stays phase-aligned and
    the loop steps all of them in one batch call. The ghost is sampled with the main
    controller's period.
    """
    n_ctrl = max(1, round(period_s / dt))
    return n_ctrl, n_ctrl * max(1, round(RECORD_PERIOD / (n_ctrl * dt)))


class RunState:
    """The loop-owned state of one session, started from its first ``values``."""

    def __init__(self, dt: float, values: InputValues, seed: int | None = None):
        self.dt = float(dt)
        self._values = values
        self.rng = np.random.default_rng(seed)  # sensor noise
        self.k = 0  # simulator steps since reset
        self.owed = 0.0  # controller periods owed to real time (fractional)
        self.history = History(capacity=int(HISTORY_SECONDS / RECORD_PERIOD))
        self.steps: dict[str, StepEvent] = {}
        self.main = Rig("main", rest_state(values.params),
                        build_driver(values.params, values.config, values.saturation))
        self.ghost: Rig | None = None
        self.plant: Plant = PLANTS["paper"]  # the rig its helicopters fly (values.plant, once taken)
        self.applied_ref = np.array(values.ref)
        self.n_ctrl, self.n_rec = periods(0.01 if values.config is None else values.config.period, self.dt)
        self.runs = 0  # resets so far: a new run (and lesson clock) starts with each
        self.clock_lesson = None  # the lesson whose schedule plays on this run
        self.lesson_step = 0  # schedule entries applied so far on this run

    # ------------------------------------------------------------------ reading
    @property
    def values(self) -> InputValues:
        """The inputs the loop applies now (the newest it has taken)."""
        return self._values

    @values.setter
    def values(self, new: InputValues) -> None:
        # The loop assigns newer inputs here: a change that alters the response (a
        # parameter, the controller ...) freezes the steps being measured (step_events).
        for reason, rigs in input_changes(self._values, new):
            self.freeze_steps(reason, rigs)
        self._values = new

    @property
    def t(self) -> float:
        """Simulated time since reset, s."""
        return self.k * self.dt

    def rigs(self) -> list[Rig]:
        return [self.main] if self.ghost is None else [self.main, self.ghost]

    def held_thrust(self, name: str) -> float | None:
        """Mean thrust the rig ``name`` ("main", "ghost") gets now; None without it.
        Read by GUI threads for a bumpless controller change: ``u`` is replaced whole by
        the loop, so the read is one consistent (if a tick old) value."""
        rig = self.main if name == "main" else self.ghost
        return None if rig is None else float(np.mean(rig.u))

    # ------------------------------------------------------------------ the loop's commands
    @property
    def bench(self) -> bool:
        """Whether its helicopters fly with rotor dynamics or encoders (stepped one dt at a time)."""
        return not (self.plant.actuators.ideal and self.plant.sensors.ideal)

    def set_plant(self, name: str) -> None:
        """Fly the rig ``name`` (a key of PLANTS); a change starts the rotors from the thrust they give now."""
        plant = PLANTS[name]
        if plant is self.plant:
            return
        self.plant = plant
        for rig in self.rigs():
            rig.fly(plant, rig.thrust.copy())

    def reset(self, x0: np.ndarray, lesson) -> None:
        """Back to ``x0`` at t = 0 with an empty record; ``lesson``'s clock restarts (the
        bench's rotors at the lesson's start thrust, as ``run_lesson`` starts them)."""
        thrust = lesson.initial_thrust() if lesson is not None else 0.0
        for rig in self.rigs():
            rig.reset(x0, self.plant, thrust)
            rig.hooks = FlightHooks.of(lesson)
        self.k = 0
        self.owed = 0.0
        self.history.clear()
        self.steps.clear()
        self.applied_ref = np.full(3, np.nan)  # re-notes a step on every axis away from rest
        self.runs += 1
        self.clock_lesson = lesson
        self.lesson_step = -1  # the first sample writes the start setpoints (entry 0 or 1)

    def set_controller(self, driver, period_s: float) -> None:
        self.main.controller = driver
        self.n_ctrl, self.n_rec = periods(period_s, self.dt)

    def set_ghost(self, driver) -> None:
        """Start (or with None, drop) the ghost, from the main rig's state: a fair side-by-side run."""
        m = self.main
        self.ghost = None if driver is None else Rig("ghost", m.x.copy(), driver, m.u.copy(), m.u_cmd.copy())
        if self.ghost is not None:
            self.ghost.fly(self.plant, m.thrust.copy())
            self.ghost.hooks = FlightHooks.of(self.clock_lesson)

    def kick(self, d_elevation_rate: float, d_pitch_rate: float, d_travel_rate: float = 0.0) -> None:
        """A push: sudden changes of the rates (rad/s) of both rigs; it freezes the steps."""
        for rig in self.rigs():
            rig.x[3] += d_travel_rate
            rig.x[4] += d_elevation_rate
            rig.x[5] += d_pitch_rate
        self.freeze_steps("push")

    # ------------------------------------------------------------------ the record
    def freeze_steps(self, reason: str, rigs=("main", "ghost")) -> None:
        """Stop measuring every step now (for ``rigs``): ``reason`` altered the response."""
        for axis, ev in self.steps.items():
            self.steps[axis] = ev.freeze(rigs, self.t, reason)

    @property
    def ramping(self) -> bool:
        """Whether the setpoints follow a flown test's ramps (sample by sample) rather than
        the inputs."""
        return self.main.hooks is not None and self.main.hooks.ramps

    def apply_ref(self, ref: np.ndarray, note_steps: bool = True) -> None:
        """Take ``ref`` as the setpoints from now on; a change is a step to measure (unless
        ``note_steps`` is False: a ramp's sample, which the studio measures itself)."""
        if np.array_equal(ref, self.applied_ref):
            return
        if not note_steps:
            self.applied_ref = ref
            return
        for i, axis in enumerate(AXES):
            if ref[i] == self.applied_ref[i]:
                continue
            y = math.degrees(self.main.x[i])
            r = math.degrees(ref[i])
            if abs(r - y) > _STEP_EPS_DEG:
                self.steps[axis] = StepEvent(self.t, y, r)
            else:
                self.steps.pop(axis, None)
        self.applied_ref = ref

    def record(self) -> None:
        """One history row (before the coming step): the thrust applied over that step."""
        m, g = self.main, self.ghost
        u = m.applied(self.dt, self.t)
        if g is not None:
            gu = g.applied(self.dt, self.t)
            ghost = (g.x[0], g.x[1], g.x[2], gu[0], gu[1])
        else:
            ghost = (np.nan,) * 5
        self.history.append((self.t, *m.x, *self.applied_ref, *u, *m.u_cmd, *ghost))
