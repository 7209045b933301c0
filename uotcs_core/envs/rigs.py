"""n rigs of one configuration, stepped together: the engine under both environments.

The single environment is this with n = 1 and the vector environment with n = N, so the
two cannot drift apart: a row of the batch is one rig alone, bit for bit (the batch kernel
``simulation.step_batch`` guarantees it for the physics, and everything here is row-wise).
No Gymnasium in this module: it only needs the core.

One step of the controller period ``h`` (``EnvConfig.period``) is what ``simulation.simulate``
does between two controller samples: the command clipped to [0, f_max] (``Saturation``),
held; on the bench the rotors' lag stepped every RK4 step ``dt`` = 2 ms and the encoders
read at the end; the mechanical stops ``LAB_STOPS`` applied by the kernel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ..experiments.scenarios import get_scenario, rig
from ..model.bench import Plant, plant as bench_plant
from ..model.limits import LAB_STOPS, Saturation
from ..model.params import Params
from ..signals import DEFAULT_DT, DEFAULT_FMAX, ELEVATION_STOP_DEG, LIMITS, PITCH_STOP_DEG
from ..stepper import RigState, advance
from .tasks import Task, task as get_task

__all__ = [
    "EnvConfig",
    "Rigs",
    "observation",
    "OBSERVATION_NAMES",
    "OBSERVATION_UNITS",
    "observation_bounds",
    "DEFAULT_WEIGHTS",
]

OBSERVATION_NAMES = (
    "travel",
    "elevation",
    "pitch",
    "travel_rate",
    "elevation_rate",
    "pitch_rate",
    "elevation_error",
    "pitch_error",
)
OBSERVATION_UNITS = ("rad",) * 3 + ("rad/s",) * 3 + ("rad",) * 2

#: Reward weights (module docstring of ``helicopter``): tracking [1/rad²], effort [1/N²],
#: stop [1/s] (the cost of each second an episode loses by ending at a stop).
DEFAULT_WEIGHTS = {"elevation": 1.0, "pitch": 1.0, "effort": 0.1, "stop": 1.0}

# An encoder reads to the nearest count: at a stop the reading may lie up to half a count
# past it, so the observation's box has this margin on every angle.
_MARGIN = math.radians(1.0)
_LO, _HI = LAB_STOPS.arrays()


def observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the observation (8,), in ``OBSERVATION_NAMES`` order and units."""
    e_stop, p_stop = math.radians(ELEVATION_STOP_DEG) + _MARGIN, math.radians(PITCH_STOP_DEG) + _MARGIN
    e_ref, p_ref = math.radians(LIMITS["elevation"].hi), math.radians(LIMITS["pitch"].hi)
    high = np.array([math.pi, e_stop, p_stop, np.inf, np.inf, np.inf, e_ref + e_stop, p_ref + p_stop])
    return -high, high


def observation(measured, setpoint) -> np.ndarray:
    """The observation rows (n, 8) from what the sensors read (n, 6) [rad, rad/s] and the
    setpoints (n, 2) (elevation, pitch) [rad]: travel wrapped to [−π, π) (the rig turns
    freely), the other angles and the rates as read, then setpoint − angle."""
    measured = np.asarray(measured, dtype=float)
    setpoint = np.asarray(setpoint, dtype=float)
    lead = np.broadcast_shapes(measured.shape[:-1], setpoint.shape[:-1])
    m = np.ascontiguousarray(np.broadcast_to(measured, lead + (6,))).reshape(-1, 6)
    sp = np.ascontiguousarray(np.broadcast_to(setpoint, lead + (2,))).reshape(-1, 2)
    out = np.empty((m.shape[0], 8))
    _observe(m, sp, out)
    return out.reshape(lead + (8,))


# The per-row arithmetic after the physics, one compiled loop instead of ~30 numpy calls
# (they cost as much as the physics at N = 1024: benchmarks/bench_gym.py). Row by row the
# same operations as the numpy they replaced, so the numbers did not change.
@numba.njit(cache=True, error_model="numpy")
def _observe(m, sp, out):
    for r in range(m.shape[0]):
        out[r, 0] = np.remainder(m[r, 0] + math.pi, 2 * math.pi) - math.pi
        for i in range(1, 6):
            out[r, i] = m[r, i]
        out[r, 6] = sp[r, 0] - m[r, 1]
        out[r, 7] = sp[r, 1] - m[r, 2]


@numba.njit(cache=True, error_model="numpy")
def _score(x, x_before, u, sp, steps, max_steps, period, w_e, w_p, w_u, w_stop, lo, hi, reward, terminated, truncated):
    """One controller step's bookkeeping of every row, in place: a row whose state is not
    finite keeps its last finite state; steps + 1; the reward (tracking and effort cost over
    the period, minus the stop's cost of the time the episode loses); the two flags."""
    for r in range(x.shape[0]):
        finite = True
        for i in range(6):
            if not np.isfinite(x[r, i]):
                finite = False
        if not finite:
            for i in range(6):
                x[r, i] = x_before[r, i]
        steps[r] += 1
        e0 = sp[r, 0] - x[r, 1]
        e1 = sp[r, 1] - x[r, 2]
        cost = w_e * (e0 * e0) + w_p * (e1 * e1) + w_u * (u[r, 0] * u[r, 0] + u[r, 1] * u[r, 1])
        at_stop = False
        for i in range(3):
            if x[r, i] <= lo[i] or x[r, i] >= hi[i]:
                at_stop = True
        terminated[r] = at_stop or not finite
        truncated[r] = steps[r] >= max_steps
        remaining = float(max(max_steps - steps[r], 0)) * period
        reward[r] = (-period * cost if finite else 0.0) - (w_stop * remaining if terminated[r] else 0.0)


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class EnvConfig:
    """The environments' options (``helicopter`` module docstring); checked here, each
    mistake a ValueError naming the option."""

    plant: str | Plant = "paper"
    task: str | Task = "fig11"
    period: float = 0.01
    time_limit: float | None = None
    f_max: float = DEFAULT_FMAX
    weights: dict | None = None
    params: Params | None = None
    # derived
    n_hold: int = field(init=False)  # RK4 steps per controller step
    max_steps: int = field(init=False)  # controller steps to the time limit
    hold_steps: int = field(init=False)  # controller steps over which one setpoint is held

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        set_("plant", bench_plant(self.plant))
        set_("task", get_task(self.task))
        period = _positive("period", self.period)
        n_hold = int(round(period / DEFAULT_DT))
        if n_hold < 1 or abs(period / DEFAULT_DT - n_hold) > 1e-9 * max(1.0, n_hold):
            raise ValueError(
                f"period = {self.period!r} s must be a whole multiple of the RK4 step {DEFAULT_DT} s (e.g. 0.002, 0.01)"
            )
        set_("period", n_hold * DEFAULT_DT)
        set_("n_hold", n_hold)
        limit = self.task.duration_s if self.time_limit is None else _positive("time_limit", self.time_limit)
        set_("time_limit", limit)
        set_("max_steps", max(1, math.ceil(limit / self.period - 1e-9)))
        set_("hold_steps", max(1, math.ceil(self.task.hold_s / self.period - 1e-9)))
        LIMITS["f_max"].check("f_max", self.f_max)
        weights = dict(DEFAULT_WEIGHTS)
        unknown = sorted(set(self.weights or {}) - set(weights))
        if unknown:
            raise ValueError(f"unknown reward weight(s) {unknown}; valid: {list(weights)}")
        for k, v in (self.weights or {}).items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"reward weight {k!r} must be a number >= 0, got {v!r}")
            weights[k] = float(v)
        set_("weights", weights)
        if self.params is not None and not isinstance(self.params, Params):
            raise ValueError(f"params must be a Params (or None: the fig. 11 rig), got {type(self.params).__name__}")
        if self.params is None:
            set_("params", rig(get_scenario("fig11")))


class Rigs:
    """n independent rigs (rows) of one ``EnvConfig``.

    Attributes
    ----------
    x : (n, 6) true state [rad, rad/s]
    steps : (n,) controller steps since each row's reset
    obs : (n, 8) the last observation of each row
    setpoints : (n, n_setpoints, 2) each row's episode setpoints [rad]
    """

    def __init__(self, n: int, config: EnvConfig):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"the number of rigs must be a whole number >= 1, got {n!r}")
        self.n, self.config = int(n), config
        self.steps = np.zeros(self.n, dtype=np.int64)
        self._rows = np.arange(self.n)
        self._sp = np.zeros((self.n, 2))
        self.setpoints = np.zeros((self.n, config.task.n_setpoints, 2))
        self.obs = np.zeros((self.n, 8))
        plant = config.plant
        # the plant side of the loop (uotcs_core.stepper): saturation, rotors, encoders, stops
        self._rigs = RigState(
            config.params,
            np.tile(config.task.start(), (self.n, 1)),
            dt=DEFAULT_DT,
            friction=plant.friction,
            stops=LAB_STOPS,
            saturation=Saturation(f_max=config.f_max),
            actuators=plant.actuators,
            sensors=plant.sensors,
        )

    @property
    def x(self) -> np.ndarray:
        """(n, 6) the true state [rad, rad/s]."""
        return self._rigs.x

    def setpoint(self) -> np.ndarray:
        """The setpoint (n, 2) (elevation, pitch) [rad] in force at each row's time."""
        return self._sp

    def _look_up_setpoints(self) -> None:
        k = np.minimum(self.steps // self.config.hold_steps, self.setpoints.shape[1] - 1)
        self._sp = self.setpoints[self._rows, k]

    def time(self) -> np.ndarray:
        """Each row's time since its reset [s]."""
        return self.steps * self.config.period

    def restart(self, rows: np.ndarray, rngs) -> None:
        """Rows ``rows`` (bool mask) start a new episode; ``rngs[k]`` draws row k's setpoints."""
        rows = np.asarray(rows, dtype=bool)
        for k in np.flatnonzero(rows):
            self.setpoints[k] = self.config.task.draw(rngs[k])
        rigs = self._rigs
        rigs.x[rows] = self.config.task.start()
        self.steps[rows] = 0
        self._look_up_setpoints()
        if rigs.rotors is not None:  # motors off at the start
            rigs.rotors.thrust = np.where(rows[:, None], 0.0, rigs.rotors.thrust)
        measured = rigs.sensors.restart(rigs.x, rows) if rigs.sensors is not None else rigs.x[rows]
        self.obs[rows] = observation(measured, self._sp[rows])

    def step(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every row one controller period under ``action`` (n, 2) [N]; returns
        (reward, terminated, truncated), each (n,). Updates ``x``, ``steps``, ``obs``."""
        u = np.asarray(action, dtype=float)
        if u.shape != (self.n, 2):
            raise ValueError(f"action must have shape ({self.n}, 2) (Ff, Fb in N), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError("action must be finite thrusts in N")
        cfg, rigs = self.config, self._rigs
        rigs.hold(u)
        sp = self._sp  # held over the step
        x_before = rigs.x
        advance([rigs], cfg.n_hold)  # replaces rigs.x: x_before stays as it was
        x = rigs.x
        w = cfg.weights
        reward, terminated, truncated = np.empty(self.n), np.empty(self.n, dtype=bool), np.empty(self.n, dtype=bool)
        _score(
            x,
            x_before,
            rigs.u,
            sp,
            self.steps,
            cfg.max_steps,
            cfg.period,
            w["elevation"],
            w["pitch"],
            w["effort"],
            w["stop"],
            _LO,
            _HI,
            reward,
            terminated,
            truncated,
        )
        if self.setpoints.shape[1] > 1:  # fig11 has one setpoint an episode: nothing to look up
            self._look_up_setpoints()
        measured = rigs.read(0.0, cfg.period)  # (the time is a fault's clock: none here)
        self.obs = np.empty((self.n, 8))
        _observe(measured, self._sp, self.obs)
        return reward, terminated, truncated

    def info(self) -> dict[str, np.ndarray]:
        """Rows of what the observation leaves out: time [s], true state, setpoint [rad]
        (new arrays, the caller's to keep)."""
        return {"t_s": self.time(), "state": self.x.copy(), "setpoint": self._sp.copy()}
