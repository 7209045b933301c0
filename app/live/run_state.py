"""What the loop makes of a session's inputs: its helicopters, clock and recorded run.

A :class:`RunState` belongs to the loop thread: once its session is registered with
the loop, only that thread changes it (the views read it from the same thread when the
loop pushes them). Other threads reach it only through commands queued on the session's
inputs (a reset, a push, a new controller, a history snapshot).

Each helicopter's plant side is a ``uotcs_core.stepper.RigState`` -- on the bench rig
(``InputValues.plant``) with its rotors and encoders, flying a studio test with its faults
and torques, or a mystery round's hidden fault -- the very object ``simulate`` steps a
headless run with.

What the main rig's controller read and sent at each sample goes to ``log``, the health
monitor's log (``uotcs_core.experiments.monitor.LogRecorder``; ``app.panels.diagnose``
reads it on another thread): a rig's own log, as ``diagnosis.rig_log`` makes it of a
headless run. It restarts with each run and whenever the rig it describes changes.
"""

from __future__ import annotations

import math

import numpy as np

from uotcs_core.experiments.diagnosis import Model
from uotcs_core.experiments.monitor import LogRecorder
from uotcs_core.model.bench import PLANTS, Plant
from uotcs_core.model.limits import LAB_STOPS
from uotcs_core.model.params import Params
from uotcs_core.signals import AXES
from uotcs_core.stepper import RigState

from .drivers import build_driver
from .flight_hooks import FlightHooks
from .history import HISTORY_SECONDS, RECORD_PERIOD, History
from .inputs import InputValues, rest_state
from .step_events import StepEvent, input_changes

__all__ = ["Rig", "RunState", "periods", "monitor_key", "monitor_model"]

_STEP_EPS_DEG = 0.05  # a setpoint change smaller than this is no step worth measuring


class Rig:
    """One simulated helicopter of a session: the main one or the compare-mode ghost.

    Its plant side (state, held thrust, the bench's rotors and encoders, a flown test's
    faults and torques) is a one-row ``uotcs_core.stepper.RigState``, stepped by the loop
    with every other rig of the lab; here are only the controller and the test's ramps.
    """

    def __init__(self, name: str, x: np.ndarray, controller, *, dt: float, k: int = 0):
        self.name = name
        self.controller = controller  # an app.drivers driver: reset(), update(t, x, ref, manual)
        self.hooks: FlightHooks | None = None  # a studio test's ramps, pulses and faults, while flying one
        self.state = RigState(Params(), x, dt=dt, stops=LAB_STOPS, k=k)

    # the state as the views read it (``advance`` replaces it whole: one read is one state)
    @property
    def x(self) -> np.ndarray:
        return self.state.x[0]

    @x.setter
    def x(self, value) -> None:
        self.state.x = np.array(value, dtype=float).reshape(1, 6)

    @property
    def u(self) -> np.ndarray:
        """The applied thrust, held (ZOH), after the saturation [N]."""
        return self.state.u[0]

    @property
    def u_cmd(self) -> np.ndarray:
        """The controller's command, before the saturation [N]."""
        return self.state.u_cmd[0]

    @property
    def rotors(self):
        """The bench's ActuatorState, None on the ideal rig."""
        return self.state.rotors

    @property
    def sensors(self):
        """The bench's SensorState, None on the ideal rig."""
        return self.state.sensors

    @property
    def thrust(self) -> np.ndarray:
        """The thrust the rotors give now (the scene's thrust arrows)."""
        return self.state.thrust[0]

    def configure(self, values: InputValues, plant: Plant) -> None:
        """The session's parameters, friction and saturation (taken by the loop)."""
        st = self.state
        st.set_params(values.p_row)
        st.set_friction(np.add(values.friction, plant.friction))
        st.saturation = values.saturation

    def reset(self, x0: np.ndarray, plant: Plant | None = None, thrust: float = 0.0) -> None:
        self.x = x0
        self.state.u = np.zeros((1, 2))
        self.state.u_cmd = np.zeros((1, 2))
        self.controller.reset()
        if plant is not None:
            self.fly(plant, np.full(2, float(thrust)))

    def fly(self, plant: Plant, thrust) -> None:
        """Fly ``plant`` from now on: on the bench, rotors spinning at ``thrust`` (N) and
        encoders read afresh; on the ideal rig neither."""
        self.state.fly(plant.actuators, plant.sensors, np.array(thrust, dtype=float))

    def fly_test(self, hooks: FlightHooks | None) -> None:
        """Fly a studio test's hooks (None: the free lab)."""
        self.hooks = hooks
        self.state.set_hooks(None if hooks is None else hooks.fault, None if hooks is None else hooks.disturbance)

    def measured(self, period: float, t: float) -> np.ndarray:
        """What the controller reads at the sample at ``t``, ``period`` s after the last (a
        copy): the state, through a flown test's faulty encoder, then the bench's encoders."""
        return self.state.read(t, period)[0]

    def applied(self, t: float) -> np.ndarray:
        """The thrust the plant gets over the coming step (from ``t``)."""
        return self.state.applied(t)[0]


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
        self.owed = 0.0  # controller periods owed to real time (fractional)
        self.history = History(capacity=int(HISTORY_SECONDS / RECORD_PERIOD))
        self.steps: dict[str, StepEvent] = {}
        self.main = Rig(
            "main", rest_state(values.params), build_driver(values.params, values.config, values.saturation), dt=self.dt
        )
        self.ghost: Rig | None = None
        self.plant: Plant = PLANTS["paper"]  # the rig its helicopters fly (values.plant, once taken)
        self.main.configure(values, self.plant)
        self.applied_ref = np.array(values.ref)
        self.n_ctrl, self.n_rec = periods(0.01 if values.config is None else values.config.period, self.dt)
        self.runs = 0  # resets so far: a new run (and lesson clock) starts with each
        self.log = LogRecorder()  # the health monitor's log of the main rig (see the module doc)
        self._log_key: tuple | None = None  # the rig the log's segment describes (monitor_key)
        self._log_version = -1  # the inputs' version that key was taken from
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
        for rig in self.rigs():
            rig.configure(new, self.plant)

    @property
    def k(self) -> int:
        """Simulator steps since reset (the stepper counts them as it steps the rigs)."""
        return self.main.state.k

    @k.setter
    def k(self, value: int) -> None:
        for rig in self.rigs():
            rig.state.k = int(value)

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
            rig.configure(self.values, plant)

    def reset(self, x0: np.ndarray, lesson) -> None:
        """Back to ``x0`` at t = 0 with an empty record; ``lesson``'s clock restarts (the
        bench's rotors at the lesson's start thrust, as ``run_lesson`` starts them)."""
        thrust = lesson.initial_thrust() if lesson is not None else 0.0
        for rig in self.rigs():
            rig.reset(x0, self.plant, thrust)
            rig.fly_test(FlightHooks.of(lesson, self.values.hidden_faults))
        self.k = 0
        self.owed = 0.0
        self.history.clear()
        self.steps.clear()
        self.applied_ref = np.full(3, np.nan)  # re-notes a step on every axis away from rest
        self.runs += 1
        self._log_key, self._log_version = None, -1  # the log starts afresh at the first sample
        self.clock_lesson = lesson
        self.lesson_step = -1  # the first sample writes the start setpoints (entry 0 or 1)

    def set_controller(self, driver, period_s: float) -> None:
        self.main.controller = driver
        self.n_ctrl, self.n_rec = periods(period_s, self.dt)

    def set_ghost(self, driver) -> None:
        """Start (or with None, drop) the ghost, from the main rig's state: a fair side-by-side run."""
        m = self.main
        self.ghost = None if driver is None else Rig("ghost", m.x.copy(), driver, dt=self.dt, k=self.k)
        if self.ghost is not None:
            g = self.ghost
            g.configure(self.values, self.plant)
            g.state.u, g.state.u_cmd = m.state.u.copy(), m.state.u_cmd.copy()
            g.fly(self.plant, m.thrust.copy())
            g.fly_test(FlightHooks.of(self.clock_lesson, self.values.hidden_faults))

    def kick(self, d_elevation_rate: float, d_pitch_rate: float, d_travel_rate: float = 0.0) -> None:
        """A push: sudden changes of the rates (rad/s) of both rigs; it freezes the steps."""
        for rig in self.rigs():
            x = rig.x.copy()  # replaced whole, as the stepper does (GUI threads read it)
            x[3] += d_travel_rate
            x[4] += d_elevation_rate
            x[5] += d_pitch_rate
            rig.x = x
        self.freeze_steps("push")

    # ------------------------------------------------------------------ the record
    def note_sample(self, seen: np.ndarray, u_cmd: np.ndarray) -> None:
        """At a controller sample of the main rig: what its controller read (``seen``) and
        sent (``u_cmd``) into the monitor's log, a new segment first if the rig changed."""
        v = self.values
        if v.version != self._log_version:
            self._log_version = v.version
            key = monitor_key(v, self.n_ctrl)
            if key != self._log_key:
                reason = "" if self._log_key is None else _changed(self._log_key, key)
                self._log_key = key
                self.log.restart(monitor_model(v), self.n_ctrl * self.dt, self.t, reason)
        self.log.append(self.t, seen, u_cmd)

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
        u = m.applied(self.t)
        if g is not None:
            gu = g.applied(self.t)
            ghost = (g.x[0], g.x[1], g.x[2], gu[0], gu[1])
        else:
            ghost = (np.nan,) * 5
        self.history.append((self.t, *m.x, *self.applied_ref, *u, *m.u_cmd, *ghost))


# What the health monitor models of a session's rig (``diagnosis.Model``): a change of any
# of these starts its log afresh. Labels say which one changed.
_KEY_LABELS = (
    "the rig's parameters",
    "the rig (paper or bench)",
    "the friction",
    "the saturation",
    "the controller's period",
)


def monitor_key(values: InputValues, n_ctrl: int) -> tuple:
    sat = values.saturation
    return (values.p_row.tobytes(), values.plant, tuple(values.friction), (sat.enabled, sat.f_max), n_ctrl)


def _changed(old: tuple, new: tuple) -> str:
    return ", ".join(label for label, a, b in zip(_KEY_LABELS, old, new) if a != b) + " changed"


def monitor_model(values: InputValues) -> Model:
    """The rig of ``values`` as the health monitor models it: its parameters, the plant's
    rotors and rate filter, the friction in force, the saturation, the lab's stops."""
    sat = values.saturation
    plant = PLANTS[values.plant]
    return Model.of(
        values.params,
        values.plant,
        sat.f_max if sat.enabled else math.inf,
        np.add(values.friction, plant.friction),
        LAB_STOPS,
    )
