"""What one student has asked for: the validated inputs of a session, versioned.

GUI callbacks (viser's thread pool, the student's and the instructor's) call the ``set_*``
and ``request_*`` methods of :class:`StudentInputs`. Each one checks the *whole* change
(locks included) and, if it is allowed, publishes a new :class:`InputValues` -- an
immutable snapshot with a bigger ``version`` -- together with the commands the loop must
carry out (reset, push, a new controller …). Checking and publishing happen under one
lock, so a check can never be overtaken by another thread's change (an instructor's lock
arriving between "is gains locked?" and "apply the gains").

The loop thread calls :meth:`StudentInputs.take` once per tick: it gets the newest values
and the queued commands only when the version moved on. Everyone else reads
:meth:`StudentInputs.snapshot`, one consistent value (never half of an edit).

The lock is held while a controller is built (~0.3 ms); :meth:`take` only *tries* it,
so a slow edit in one tab never delays the loop that serves every tab: the loop keeps the
values it has and takes the newer ones a tick later.

Units: the core's (rad, N, s); degrees only in the ``*_deg`` arguments.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from dataclasses import dataclass
from typing import Callable

import numpy as np

from uotcs_core import Params
from uotcs_core.controls import CONTROL_NAMES
from uotcs_core.model.bench import PLANTS
from uotcs_core.model.equilibrium import counterweight_length, resting_elevation
from uotcs_core.model.limits import LAB_STOPS
from uotcs_core.signals import AXES, DEFAULT_FMAX, LIMITS
from uotcs_core.simulation import Saturation

from .controller_checks import check_flyable
from .drivers import build_driver, default_config
from .history import Snapshot
from .limits import ControlLocked, RefusedChange, check_control_names

__all__ = [
    "StudentInputs",
    "InputValues",
    "initial_values",
    "rest_state",
    "start_state",
    "DEFAULT_CONFIG",
    "SINGLE_STEP",
]

DEFAULT_CONFIG = object()  # "use default_config()" (None already means manual thrust)
SINGLE_STEP = 0.1  # s of simulated time per "single step" press


def _frozen(a) -> np.ndarray:
    # The snapshot is shared by threads: nobody may change an array of it in place.
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class InputValues:
    """One consistent snapshot of a session's inputs (replaced whole, never changed)."""

    version: int
    base_params: Params  # the first model's values (kept while the second model runs)
    model: str  # "first" or "second"
    params: Params  # what the plant flies: base_params or its second model
    p_row: np.ndarray  # params.as_array(), for the batch kernel
    plant: str  # the rig flown: "paper" (ideal) or "bench" (rotor lag, encoders), a key of PLANTS
    config: object  # ControllerConfig of the main rig, None for manual thrust
    compare_on: bool
    compare_config: object  # the ghost's ControllerConfig (None while compare mode is off)
    saturation: Saturation
    friction: np.ndarray  # N m s/rad per joint
    noise_rad: float  # std of the noise on the measured angles
    manual_u: np.ndarray  # (Ff, Fb) N in manual mode
    speed: float  # simulated s per wall-clock s
    playing: bool
    ref: np.ndarray  # setpoints (travel, elevation, pitch), rad
    lesson: object  # the uotcs_core Lesson the session was started from, or None
    locked: frozenset  # CONTROL_NAMES the setters refuse
    # a mystery fault round's hidden faults (studio_faults objects; app.mystery_round): they
    # ride on the rig from each reset on, whatever lesson it flies; never shown to the tab
    hidden_faults: tuple = ()


def rest_state(params: Params) -> np.ndarray:
    """Where the rig lies with its motors off: balanced by Lw, or on its stop."""
    lo, hi = LAB_STOPS.arrays()
    x0 = np.zeros(6)
    x0[1] = min(max(resting_elevation(params), lo[1]), hi[1])
    return x0


def start_state(values: InputValues) -> np.ndarray:
    """Where a reset puts the rig: the lesson's start, or at rest."""
    return values.lesson.x0() if values.lesson is not None else rest_state(values.params)


def initial_values(params: Params | None = None, config=DEFAULT_CONFIG) -> InputValues:
    """A new session's inputs: the calibrated rig (or ``params``) at rest, its setpoints
    where it lies, the default FLC (``config=None``: manual thrust), playing."""
    base = params if params is not None else Params()
    ref = np.zeros(3)
    ref[1] = rest_state(base)[1]
    return InputValues(
        version=0,
        base_params=base,
        model="first",
        params=base,
        p_row=_frozen(base.as_array()),
        plant="paper",
        config=default_config() if config is DEFAULT_CONFIG else config,
        compare_on=False,
        compare_config=None,
        saturation=Saturation(enabled=True, f_max=DEFAULT_FMAX),
        friction=_frozen(np.zeros(3)),
        noise_rad=0.0,
        manual_u=_frozen(np.zeros(2)),
        speed=1.0,
        playing=True,
        ref=_frozen(ref),
        lesson=None,
        locked=frozenset(),
    )


class StudentInputs:
    """The inputs of one session; see the module docstring for the threading rules.

    ``thrust_now(rig)`` returns the mean thrust the rig "main" or "ghost" gets now (or
    None without one): a rebuilt controller starts from it, so a new gain takes over
    without a bump. It reads the loop's state, one tick stale at worst.
    """

    def __init__(self, values: InputValues, *, thrust_now: Callable[[str], float | None] = lambda rig: None):
        self._lock = threading.Lock()
        self._values = values
        self._commands: list[tuple] = []
        self._thrust_now = thrust_now

    # ------------------------------------------------------------------ reading
    def snapshot(self) -> InputValues:
        """The inputs now: one consistent value (a reference read; no lock needed)."""
        return self._values

    @property
    def version(self) -> int:
        return self._values.version

    def take(self, seen: int) -> tuple[InputValues, list] | None:
        """For the loop: ``(values, commands)`` if the version moved past ``seen``, else
        None. None too while an edit holds the lock: the loop tries again next tick."""
        if self._values.version == seen or not self._lock.acquire(blocking=False):
            return None
        try:
            commands, self._commands = self._commands, []
            return self._values, commands
        finally:
            self._lock.release()

    # ------------------------------------------------------------------ writing (lock held)
    def _publish(self, old: InputValues, commands=(), **changes) -> InputValues:
        new = dataclasses.replace(old, version=old.version + 1, **changes)
        self._values = new
        self._commands.extend(commands)
        return new

    @staticmethod
    def _allow(v: InputValues, name: str, what: str = "", override: bool = False) -> None:
        if not override and name in v.locked:
            raise ControlLocked(name, what)

    def _install(self, v: InputValues, *, reset: bool = False, **changes) -> InputValues:
        """Publish ``changes`` to what the controllers depend on (params, model, saturation,
        controller and ghost choice, lesson): all controllers are built first, so that a
        failure (RefusedChange) leaves everything as it was."""
        n = dataclasses.replace(v, **changes)
        params = n.base_params.second_model() if n.model == "second" else n.base_params
        # Bumpless: a rebuilt controller starts holding what its rig gets now; a reset starts afresh.
        start = n.lesson.initial_thrust() if n.lesson is not None else 0.0
        hold = (lambda rig: start) if reset else (lambda rig: self._thrust_now(rig) or 0.0)
        main = build_driver(params, n.config, n.saturation, hold("main"))
        ghost = build_driver(params, n.compare_config, n.saturation, hold("ghost")) if n.compare_on else None
        check_flyable(params, n.config, float(n.ref[1]))  # hardening: an LQR that cannot be designed is refused now
        if n.compare_on:
            check_flyable(params, n.compare_config, float(n.ref[1]))
        commands = [("controller", main, _period(n.config))]
        if n.compare_on != v.compare_on:
            commands.append(("compare", ghost))
        elif ghost is not None:
            commands.append(("ghost_controller", ghost))
        changes.update(params=params, p_row=_frozen(params.as_array()))
        if reset:
            commands.append(("reset", start_state(dataclasses.replace(n, params=params)), n.lesson))
        return self._publish(v, commands, **changes)

    # ------------------------------------------------------------------ lessons and locks
    def apply_lesson(self, lesson) -> None:
        """Start over from a lesson (``uotcs_core.experiments.lessons.Lesson``): its rig,
        controller (and ghost), saturation, friction, start state, first setpoints and
        locks (every control it hides or locks). The loop then plays its schedule from
        t = 0. Sensor noise is off and the run plays, so the outcomes mean what they say.

        Raises RefusedChange (and changes nothing) if a controller cannot be built."""
        ref = lesson.setpoints(0)
        manual = lesson.manual_thrust()
        hidden = frozenset(n for n in CONTROL_NAMES if not lesson.controls.is_editable(n))
        with self._lock:
            v = self._values
            self._install(
                v,
                reset=True,
                base_params=lesson.base_params,
                model=lesson.model,
                plant=lesson.plant,
                config=lesson.controller,
                compare_on=lesson.compare is not None,
                compare_config=lesson.compare.config if lesson.compare is not None else None,
                saturation=lesson.saturation,
                lesson=lesson,
                friction=_frozen(lesson.friction),
                ref=_frozen(np.where(np.isfinite(ref), ref, lesson.x0()[:3])),  # no setpoint: hold the start
                manual_u=v.manual_u if manual is None else _frozen(np.clip(manual, 0.0, LIMITS["thrust"].hi)),
                noise_rad=0.0,
                playing=True,
                locked=hidden,
            )

    def clear_lesson(self) -> None:
        """Back to the free lab: the calibrated rig at rest, the default controller, no
        ghost, no schedule, nothing locked."""
        base = Params()
        with self._lock:
            self._install(
                self._values,
                reset=True,
                base_params=base,
                model="first",
                plant="paper",
                config=default_config(),
                compare_on=False,
                compare_config=None,
                saturation=Saturation(enabled=True, f_max=DEFAULT_FMAX),
                lesson=None,
                friction=_frozen(np.zeros(3)),
                ref=_frozen(rest_state(base)[:3]),
                manual_u=_frozen(np.zeros(2)),
                noise_rad=0.0,
                playing=True,
                locked=frozenset(),
            )

    def set_locks(self, names) -> None:
        """Lock exactly the controls ``names`` (from ``CONTROL_NAMES``); the others are free."""
        locked = check_control_names(names)
        with self._lock:
            if locked != self._values.locked:  # unchanged: no version bump, so no scene re-send
                self._publish(self._values, locked=locked)

    # ------------------------------------------------------------------ the loop's own writes
    def follow_schedule(self, move: np.ndarray, target: np.ndarray) -> InputValues:
        """The lesson schedule moves the setpoints of the axes in ``move`` to ``target``
        (rad); the others keep theirs. Returns the values now (the loop's thread)."""
        with self._lock:
            v = self._values
            return self._publish(v, ref=_frozen(np.where(move, target, v.ref)))

    # ------------------------------------------------------------------ GUI-facing setters
    def set_setpoint(self, axis: str, value_deg: float) -> None:
        """Setpoint of ``axis`` ('travel', 'elevation' or 'pitch'), deg."""
        if axis not in AXES:
            raise RefusedChange(f"unknown axis {axis!r}; use one of {AXES}")
        with self._lock:
            v = self._values
            self._allow(v, f"{axis}_setpoint", f"{axis} setpoint = {value_deg!r} deg")
            rad = math.radians(LIMITS[axis].check(f"{axis} setpoint", value_deg))
            ref = v.ref.copy()
            ref[AXES.index(axis)] = rad
            self._publish(v, ref=_frozen(ref))

    def set_playing(self, playing: bool, *, override: bool = False) -> None:
        """Play or pause (``override``: also when "run" is locked; for the loop itself)."""
        with self._lock:
            self._allow(self._values, "run", "play" if playing else "pause", override)
            self._publish(self._values, playing=bool(playing))

    def set_speed(self, speed: float) -> None:
        """Simulated seconds per wall-clock second, 0.25 to 4."""
        with self._lock:
            self._allow(self._values, "run", f"speed = {speed!r}")
            self._publish(self._values, speed=LIMITS["speed"].check("speed", speed))

    def set_saturation(self, *, enabled: bool | None = None, f_max: float | None = None) -> None:
        """Per-motor thrust limits [0, f_max] N, on or off (the controllers' anti-windup
        is rebuilt to know them)."""
        with self._lock:
            v = self._values
            self._allow(v, "saturation", f"enabled = {enabled!r}, Fmax = {f_max!r} N")
            fm = v.saturation.f_max if f_max is None else LIMITS["f_max"].check("Fmax", f_max)
            en = v.saturation.enabled if enabled is None else bool(enabled)
            self._install(v, saturation=Saturation(enabled=en, f_max=fm))

    def set_friction(self, **values: float) -> None:
        """Viscous joint friction, e.g. ``set_friction(elevation=0.02)``, N m s/rad."""
        with self._lock:
            v = self._values
            self._allow(v, "friction", ", ".join(f"{a} = {x!r}" for a, x in values.items()))
            new = v.friction.copy()
            for axis, value in values.items():
                if axis not in AXES:
                    raise RefusedChange(f"unknown joint {axis!r}; use one of {AXES}")
                new[AXES.index(axis)] = LIMITS["friction"].check(f"{axis} friction", value)
            self._publish(v, friction=_frozen(new))

    def set_noise(self, std_deg: float) -> None:
        """Standard deviation of the noise on the measured angles, deg."""
        with self._lock:
            self._allow(self._values, "noise", f"{std_deg!r} deg")
            rad = math.radians(LIMITS["noise"].check("sensor noise", std_deg))
            self._publish(self._values, noise_rad=rad)

    def set_manual_thrust(self, Ff: float | None = None, Fb: float | None = None) -> None:
        """Thrust of the front and back motor used in manual mode, N."""
        with self._lock:
            v = self._values
            self._allow(v, "thrust", f"Ff = {Ff!r}, Fb = {Fb!r} N")
            u = v.manual_u.copy()
            if Ff is not None:
                u[0] = LIMITS["thrust"].check("Ff", Ff)
            if Fb is not None:
                u[1] = LIMITS["thrust"].check("Fb", Fb)
            self._publish(v, manual_u=_frozen(u))

    def set_params(self, **changes: float) -> None:
        """Change first-model parameters (e.g. ``Lw``); the controllers are rebuilt for them."""
        with self._lock:
            self._set_params(self._values, changes)

    def _set_params(self, v: InputValues, changes: dict) -> None:
        if "Lw" in changes:
            self._allow(v, "counterweight", f"Lw = {changes['Lw']!r} m")
            LIMITS["Lw"].check("counterweight Lw", changes["Lw"])
        try:
            base = v.base_params.replace(**changes)
        except (TypeError, ValueError) as exc:
            raise RefusedChange(str(exc)) from None
        self._install(v, base_params=base)

    def set_model(self, model: str) -> None:
        """'first' (full model) or 'second' (massless main beam and pendulum link)."""
        if model not in ("first", "second"):
            raise RefusedChange(f"model {model!r} is not allowed; use 'first' or 'second'")
        with self._lock:
            self._allow(self._values, "model", f"model = {model!r}")
            self._install(self._values, model=model)

    def set_plant(self, name: str) -> None:
        """The rig flown: "paper" (ideal) or "bench" (rotor lag, dead zone, encoders); locked
        with "model". The loop starts the bench's rotors from the thrust they give now."""
        if not isinstance(name, str) or name not in PLANTS:
            raise RefusedChange(f"rig {name!r} is not allowed; use one of {', '.join(map(repr, PLANTS))}")
        with self._lock:
            self._allow(self._values, "model", f"rig = {name!r}")
            self._publish(self._values, plant=name)

    def balance_at_setpoint(self) -> float:
        """Set Lw by eq. (8) so that the rig balances at the elevation setpoint with no
        thrust; returns the new Lw in m."""
        with self._lock:
            v = self._values
            self._allow(v, "counterweight", "balance at the setpoint")
            elevation = float(v.ref[1])
            try:
                lw = float(counterweight_length(v.params, elevation))
            except ValueError as exc:
                raise RefusedChange(f"cannot balance at {math.degrees(elevation):.1f} deg: {exc}") from None
            self._set_params(v, {"Lw": lw})
        return lw

    def set_controller(self, config) -> None:
        """Controller of the main helicopter; built (and so checked) before it is used.

        A change of a gain only needs "gains" unlocked; any other change (a kind, an
        option, the rule table) needs "controller"."""
        with self._lock:
            v = self._values
            changed = _changed_fields(v.config, config)
            if changed - {"gains"}:
                self._allow(v, "controller", ", ".join(sorted(changed - {"gains"})))
            elif changed:
                self._allow(v, "gains")
            self._install(v, config=config)

    def set_compare(self, enabled: bool, config=None) -> None:
        """Run (or stop) a ghost helicopter with controller ``config`` beside the main one."""
        with self._lock:
            self._allow(self._values, "compare", "ghost on" if enabled else "ghost off")
            self._install(self._values, compare_on=bool(enabled), compare_config=config)

    def request_reset(self, *, override: bool = False) -> None:
        """Back to the start at t = 0 with an empty history and fresh controllers
        (parameters and settings are kept; a lesson's schedule starts again)."""
        with self._lock:
            self._allow(self._values, "run", "reset", override)
            self._install(self._values, reset=True)

    def set_hidden_faults(self, faults) -> None:
        """Fly ``faults`` (``studio_faults`` objects; () for none) hidden on the rig from a
        reset now on (a mystery fault round, ``app.mystery_round``: the instructor's or a
        lesson's, so no lock refuses it)."""
        faults = tuple(faults)
        with self._lock:
            self._install(self._values, reset=True, hidden_faults=faults)

    def request_snapshot(self, *, override: bool = False) -> Snapshot:
        """Ask the loop for a consistent copy of the history (the CSV download; refused
        when "export" is locked, unless ``override``); wait on the returned object."""
        snapshot = Snapshot()
        with self._lock:
            self._allow(self._values, "export", "CSV download", override)
            self._publish(self._values, [("snapshot", snapshot)])
        return snapshot

    def request_single_step(self) -> None:
        """Advance ``SINGLE_STEP`` s of simulated time (meant for a paused session)."""
        with self._lock:
            self._allow(self._values, "run", "single step")
            self._publish(self._values, [("step", SINGLE_STEP)])

    def push(
        self, elevation_rate_deg_s: float = 30.0, pitch_rate_deg_s: float = 0.0, travel_rate_deg_s: float = 0.0
    ) -> None:
        """An impulsive disturbance: a sudden change of the elevation, pitch and travel rates."""
        with self._lock:
            self._allow(
                self._values,
                "disturbance",
                f"push {elevation_rate_deg_s!r}, {pitch_rate_deg_s!r}, {travel_rate_deg_s!r} deg/s",
            )
            de = LIMITS["push"].check("elevation push", elevation_rate_deg_s)
            dp = LIMITS["push"].check("pitch push", pitch_rate_deg_s)
            dt = LIMITS["push"].check("travel push", travel_rate_deg_s)
            self._publish(self._values, [("push", math.radians(de), math.radians(dp), math.radians(dt))])


def _period(config) -> float:
    """The controller period in s (manual thrust is sampled at 100 Hz)."""
    return 0.01 if config is None else float(config.period)


def _changed_fields(old, new) -> set[str]:
    """Names of the ``ControllerConfig`` fields that differ (None = manual thrust)."""
    if old is None or new is None:
        return set() if old is new else {"elevation"}
    return {f.name for f in dataclasses.fields(new) if getattr(old, f.name) != getattr(new, f.name)}
