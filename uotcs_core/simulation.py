"""Fixed-step simulation of the nonlinear model with a sampled controller.

The blocks, wired like the paper's fig. 3b::

    reference ─► controller (sampled every ``period`` s, zero-order hold)
              ─► saturation (each motor clipped to [0, Fmax], its own block)
              ─► plant (RK4 at ``dt``, optional viscous friction and mechanical stops)

A controller is any object with ``period`` [s], ``reset()`` and
``update(t, x, ref) -> (Ff, Fb)`` (rad, rad/s, N). Open-loop runs pass ``inputs``: a
constant (Ff, Fb) or a function of time sampled every ``input_period``.
Runs are deterministic: the same inputs give bit-identical trajectories.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .model.bench import Actuators, Sensors
from .model.limits import Saturation, Stops
from .model.params import Params
from .signals import CSV_COLUMNS, DEFAULT_DT, INPUT_NAMES, STATE_NAMES
from .stepper import RigState, advance_recorded, disturbance_torques, step_batch

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "CSV_COLUMNS",
    "Saturation",
    "Stops",
    "Trajectory",
    "SimulationDiverged",
    "simulate",
    "simulate_linear",
    "step_batch",
    "disturbance_torques",
    "csv_text",
]

# A state this large is not a helicopter any more (rad, rad/s): stop instead of printing nonsense.
_RUNAWAY = 1e6


class SimulationDiverged(ValueError):
    """The state became non-finite (or ran away); the message names the time and state."""


@dataclass
class Trajectory:
    """A recorded run: every array has one row per sample time ``t`` [s].

    ``x`` (N, 6) state [rad, rad/s] in ``STATE_NAMES`` order; ``u`` (N, 2) applied thrust
    [N] (after saturation), ``u_cmd`` (N, 2) what the controller asked for; ``ref`` (N, 3)
    setpoints (travel, elevation, pitch) [rad] (NaN where there is none).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    ref: np.ndarray
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    def column(self, name: str) -> np.ndarray:
        """One labelled signal in the CSV's units (degrees for angles)."""
        cols = self.columns()
        if name not in cols:
            raise KeyError(f"unknown column {name!r}; valid names are {list(cols)}")
        return cols[name]

    def columns(self) -> dict[str, np.ndarray]:
        deg = np.degrees
        return {
            "t_s": self.t,
            "travel_deg": deg(self.x[:, 0]),
            "elevation_deg": deg(self.x[:, 1]),
            "pitch_deg": deg(self.x[:, 2]),
            "travel_ref_deg": deg(self.ref[:, 0]),
            "elevation_ref_deg": deg(self.ref[:, 1]),
            "pitch_ref_deg": deg(self.ref[:, 2]),
            "Ff_N": self.u[:, 0],
            "Fb_N": self.u[:, 1],
            "travel_rate_deg_s": deg(self.x[:, 3]),
            "elevation_rate_deg_s": deg(self.x[:, 4]),
            "pitch_rate_deg_s": deg(self.x[:, 5]),
            "Ff_cmd_N": self.u_cmd[:, 0],
            "Fb_cmd_N": self.u_cmd[:, 1],
        }

    def to_csv(self, path: str | Path, every: int = 1) -> Path:
        """Write ``CSV_COLUMNS`` (every ``every``-th sample); returns the path. A missing
        setpoint (NaN, e.g. travel when nothing commands it) is written as an empty field."""
        path = Path(path)
        cols = self.columns()
        path.write_text(csv_text({c: cols[c][::every] for c in CSV_COLUMNS}), encoding="utf-8")
        return path


def csv_text(columns: dict[str, np.ndarray], names=CSV_COLUMNS) -> str:
    """The CSV of every run, ``uotcs run``'s and the lab's download: a header of
    ``names``, then one line per sample of ``columns[name]`` with 9 significant digits;
    NaN (a signal that was not there) is an empty field."""
    data = np.column_stack([columns[n] for n in names])
    text = np.char.mod("%.9g", data)
    text[np.isnan(data)] = ""
    lines = [",".join(names)] + [",".join(row) for row in text]
    return "\n".join(lines) + "\n"


def _state(x0) -> np.ndarray:
    x = np.array(x0, dtype=float).reshape(-1)
    if x.shape == (3,):
        x = np.concatenate([x, np.zeros(3)])
    if x.shape != (6,):
        raise ValueError(f"x0 must be (travel, elevation, pitch[, rates]) in rad: 3 or 6 values, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"x0 must be finite, got {x.tolist()}")
    return x


def _as_function(value, n, name) -> Callable[[float], np.ndarray]:
    if callable(value):
        return lambda t: np.asarray(value(t), dtype=float).reshape(n)
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must be {n} numbers or a function of time, got {arr.shape}")
    return lambda t: arr


def _steps_per(period: float, dt: float, name: str) -> int:
    ratio = period / dt
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"{name} = {period!r} s must be a whole multiple of dt = {dt!r} s")
    return n


def _diverged(t: float, x: np.ndarray) -> SimulationDiverged:
    state = ", ".join(f"{n}={v:.4g}" for n, v in zip(STATE_NAMES, x))
    return SimulationDiverged(f"diverged at t = {t:.3f} s: state {state} (rad, rad/s)")


def simulate(
    params: Params,
    x0,
    t_final: float,
    *,
    controller=None,
    inputs=(0.0, 0.0),
    input_period: float | None = None,
    reference=(np.nan, np.nan, np.nan),
    dt: float = DEFAULT_DT,
    saturation: Saturation | None = None,
    friction=None,
    stops: Stops | None = None,
    actuators: Actuators | None = None,
    sensors: Sensors | None = None,
    rotor_start=(0.0, 0.0),
    disturbance=None,
    fault=None,
) -> Trajectory:
    """Simulate from ``x0`` for ``t_final`` seconds.

    Parameters
    ----------
    params : Params
    x0 : (3,) or (6,) initial angles [rad] (and rates [rad/s]).
    t_final : float, duration [s].
    controller : object with ``period``, ``reset()``, ``update(t, x, ref)``; or None for open loop.
    inputs : open-loop thrust (Ff, Fb) [N], constant or a function of t (ignored with a controller).
    input_period : sample period of a time-varying ``inputs`` [s] (default ``dt``).
    reference : setpoints (travel, elevation, pitch) [rad], constant or a function of t.
    dt : RK4 step [s] (default 2 ms).
    saturation : thrust limits; default ``Saturation()`` with a controller, none open loop.
    friction : viscous joint friction (3,) [N m s/rad], default zero (the paper's model).
    stops : mechanical stops, default none.
    actuators, sensors : the bench's rotor lag and encoders (``model.bench``); default the
        paper's ideal rig. ``rotor_start`` (Ff, Fb) [N]: the rotors' thrust at t = 0.
    disturbance : ``disturbance(t) -> (3,)`` external joint torques (travel, elevation,
        pitch) [N m], sampled at the start of every RK4 step and held over it; an object
        with ``samples(t) -> (n, 3)`` is asked once for all step times instead.
    fault : an object with ``measure(t, x) -> x`` (the state the sensors see),
        ``thrust(t, u) -> u`` (the thrust the rotors really give, after the saturation and
        the rotor lag) and ``friction(t, fr) -> fr`` (the joint friction in force), asked
        at every controller sample (every step with rotor lag). With neither (the
        default) the run is the same, bit for bit, as without these hooks.
    """
    if not isinstance(params, Params):
        raise TypeError(f"params must be a Params, got {type(params).__name__}")
    if not (math.isfinite(dt) and 0.0 < dt <= 0.05):
        raise ValueError(f"dt must be in (0, 0.05] s, got {dt!r}")
    if not (math.isfinite(t_final) and t_final > 0.0):
        raise ValueError(f"t_final must be a positive number of seconds, got {t_final!r}")
    x = _state(x0)
    fr = np.zeros(3) if friction is None else np.asarray(friction, dtype=float).reshape(3)
    if not np.all(np.isfinite(fr)) or np.any(fr < 0):
        raise ValueError(f"friction must be 3 finite values >= 0 N m s/rad, got {fr.tolist()}")
    ref_of = _as_function(reference, 3, "reference")
    n_total = int(round(t_final / dt))
    if controller is not None:
        n_hold = _steps_per(float(getattr(controller, "period", dt)), dt, "controller period")
        saturation = Saturation() if saturation is None else saturation
        controller.reset()
        command = controller.update
    else:
        u_of = _as_function(inputs, 2, "inputs")
        command = lambda t, x, r: u_of(t)  # noqa: E731
        # a constant input needs one kernel call for the whole run (a fault still needs asking)
        n_hold = (
            _steps_per(input_period or dt, dt, "input_period") if callable(inputs) or fault is not None else n_total
        )
    period = n_hold * dt
    sat = saturation if saturation is not None else Saturation(enabled=False)
    actuators = actuators if actuators is not None else Actuators()
    sensors = sensors if sensors is not None else Sensors()
    rig = RigState(
        params,
        x,
        dt=dt,
        friction=fr,
        stops=stops,
        saturation=sat,
        actuators=actuators,
        sensors=sensors,
        rotor_start=np.asarray(rotor_start, dtype=float).reshape(2),
        fault=fault,
        disturbance=disturbance,
    )
    t = np.arange(n_total + 1) * dt
    X, U, UC, R = (
        np.empty((n_total + 1, 6)),
        np.empty((n_total + 1, 2)),
        np.empty((n_total + 1, 2)),
        np.empty((n_total + 1, 3)),
    )
    X[0] = x
    i = 0
    while i < n_total:
        r = ref_of(t[i])
        u_cmd = np.asarray(command(t[i], rig.read(t[i], period)[0], r), dtype=float).reshape(2)
        if not (math.isfinite(u_cmd[0]) and math.isfinite(u_cmd[1])):  # np.all(np.isfinite()), faster
            raise _diverged(t[i], rig.x[0])
        rig.hold(u_cmd, t[i])
        n = min(n_hold, n_total - i)
        UC[i : i + n], R[i : i + n] = u_cmd, r
        bad = advance_recorded(rig, n, X[i + 1 : i + 1 + n], U[i : i + n])
        if bad >= 0:
            raise _diverged(t[i + 1 + bad], X[i + bad])
        if np.abs(rig.x).max() > _RUNAWAY:
            raise _diverged(t[i + n], rig.x[0])
        i += n
    # The last row repeats the held input so every column has N rows.
    U[-1], UC[-1], R[-1] = U[-2], UC[-2], ref_of(t[-1])
    meta = {"dt": dt, "period": period, "saturation": sat, "params": params}
    if disturbance is not None or fault is not None:
        meta.update(torque=disturbance_torques(disturbance, t[:-1]), fault=fault)
    if not (actuators.ideal and sensors.ideal):
        meta.update(actuators=actuators, sensors=sensors)
    return Trajectory(t=t, x=X, u=U, u_cmd=UC, ref=R, meta=meta)


def simulate_linear(
    A,
    B,
    x_op,
    u_op,
    x0,
    t_final: float,
    *,
    controller,
    reference,
    dt: float = DEFAULT_DT,
    saturation: Saturation | None = None,
) -> Trajectory:
    """Closed loop on the linear model ẋ = A (x − x_op) + B (u − u_op) (paper eq. 9).

    Exact zero-order-hold discretisation over ``dt`` (matrix exponential), the controller
    sampled every ``controller.period`` like ``simulate``. Used for the paper's fig. 6.
    """
    from scipy.linalg import expm

    A, B = np.asarray(A, float), np.asarray(B, float)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * dt, B * dt
    E = expm(M)
    Ad, Bd = E[:n, :n], E[:n, n:]
    sat = saturation if saturation is not None else Saturation(enabled=False)
    ref_of = _as_function(reference, 3, "reference")
    n_total = int(round(t_final / dt))
    n_hold = _steps_per(float(controller.period), dt, "controller period")
    t = np.arange(n_total + 1) * dt
    X, U, UC, R = (
        np.empty((n_total + 1, n)),
        np.empty((n_total + 1, m)),
        np.empty((n_total + 1, m)),
        np.empty((n_total + 1, 3)),
    )
    dx = np.asarray(x0, float) - x_op
    X[0] = x0
    controller.reset()
    for i in range(n_total):
        if i % n_hold == 0:
            r = ref_of(t[i])
            u_cmd = np.asarray(controller.update(t[i], x_op + dx, r), float)
            u = sat.apply(u_cmd)
        dx = Ad @ dx + Bd @ (u - u_op)
        if not np.all(np.isfinite(dx)) or np.max(np.abs(dx)) > _RUNAWAY:
            raise _diverged(t[i + 1], x_op + dx)
        X[i + 1], U[i], UC[i], R[i] = x_op + dx, u, u_cmd, r
    U[-1], UC[-1], R[-1] = U[-2], UC[-2], R[-2]
    return Trajectory(t=t, x=X, u=U, u_cmd=UC, ref=R, meta={"dt": dt, "linear": True})
