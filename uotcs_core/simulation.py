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

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numba
import numpy as np

from .model import _kernels
from .model.dynamics import N_PARAMS, param_rows
from .model.bench import Actuators, Sensors
from .model.limits import Saturation, Stops
from .model.params import Params
from .signals import CSV_COLUMNS, DEFAULT_DT, INPUT_NAMES, STATE_NAMES

__all__ = ["STATE_NAMES", "INPUT_NAMES", "CSV_COLUMNS", "Saturation", "Stops", "Trajectory",
           "SimulationDiverged", "simulate", "simulate_linear", "step_batch", "step_with_torque",
           "disturbance_torques", "csv_text"]

# A state this large is not a helicopter any more (rad, rad/s): stop instead of printing nonsense.
_RUNAWAY = 1e6


class SimulationDiverged(ValueError):
    """The state became non-finite (or ran away); the message names the time and state."""


_NO_STOPS = (np.full(3, -np.inf), np.full(3, np.inf))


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
            "travel_deg": deg(self.x[:, 0]), "elevation_deg": deg(self.x[:, 1]), "pitch_deg": deg(self.x[:, 2]),
            "travel_ref_deg": deg(self.ref[:, 0]), "elevation_ref_deg": deg(self.ref[:, 1]),
            "pitch_ref_deg": deg(self.ref[:, 2]),
            "Ff_N": self.u[:, 0], "Fb_N": self.u[:, 1],
            "travel_rate_deg_s": deg(self.x[:, 3]), "elevation_rate_deg_s": deg(self.x[:, 4]),
            "pitch_rate_deg_s": deg(self.x[:, 5]),
            "Ff_cmd_N": self.u_cmd[:, 0], "Fb_cmd_N": self.u_cmd[:, 1],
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


def simulate(params: Params, x0, t_final: float, *, controller=None, inputs=(0.0, 0.0),
             input_period: float | None = None, reference=(np.nan, np.nan, np.nan),
             dt: float = DEFAULT_DT, saturation: Saturation | None = None,
             friction=None, stops: Stops | None = None, actuators: Actuators | None = None,
             sensors: Sensors | None = None, rotor_start=(0.0, 0.0), disturbance=None,
             fault=None) -> Trajectory:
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
    p = params.as_array()
    fr = np.zeros(3) if friction is None else np.asarray(friction, dtype=float).reshape(3)
    if not np.all(np.isfinite(fr)) or np.any(fr < 0):
        raise ValueError(f"friction must be 3 finite values >= 0 N m s/rad, got {fr.tolist()}")
    lo, hi = stops.arrays() if stops is not None else _NO_STOPS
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
        n_hold = _steps_per(input_period or dt, dt, "input_period") if callable(inputs) or fault is not None \
            else n_total
    period = n_hold * dt
    sat = saturation if saturation is not None else Saturation(enabled=False)
    actuators = actuators if actuators is not None else Actuators()
    sensors = sensors if sensors is not None else Sensors()
    if disturbance is not None or fault is not None:
        return _simulate_hooked(params, x, t_final, dt, n_hold, command, ref_of, sat, fr, (lo, hi),
                                actuators.start(np.asarray(rotor_start, dtype=float).reshape(2)),
                                sensors.start(), disturbance, fault, ideal=actuators.ideal)
    if not (actuators.ideal and sensors.ideal):
        return _simulate_bench(params, x, t_final, dt, n_hold, command, ref_of, sat, fr, (lo, hi),
                               actuators.start(np.asarray(rotor_start, dtype=float).reshape(2)), sensors.start())

    t = np.arange(n_total + 1) * dt
    X = np.empty((n_total + 1, 6))
    U = np.empty((n_total + 1, 2))
    UC = np.empty((n_total + 1, 2))
    R = np.empty((n_total + 1, 3))
    X[0] = x
    i = 0
    while i < n_total:
        r = ref_of(t[i])
        u_cmd = np.asarray(command(t[i], x.copy(), r), dtype=float).reshape(2)
        if not np.all(np.isfinite(u_cmd)):
            raise _diverged(t[i], x)
        u = sat.apply(u_cmd)
        n = min(n_hold, n_total - i)
        U[i:i + n], UC[i:i + n], R[i:i + n] = u, u_cmd, r
        bad = _kernels.rk4_record(p, x, u, fr, dt, lo, hi, X[i + 1:i + 1 + n])
        if bad >= 0:
            raise _diverged(t[i + 1 + bad], X[i + bad])
        if np.max(np.abs(x)) > _RUNAWAY:
            raise _diverged(t[i + n], x)
        i += n
    # The last row repeats the held input so every column has N rows.
    U[-1], UC[-1], R[-1] = U[-2], UC[-2], ref_of(t[-1])
    return Trajectory(t=t, x=X, u=U, u_cmd=UC, ref=R,
                      meta={"dt": dt, "period": period, "saturation": sat, "params": params})


def _simulate_bench(params, x, t_final, dt, n_hold, command, ref_of, sat, fr, stops, rotors, sensors):
    """``simulate`` with rotor dynamics and encoders: the plant is stepped one ``dt`` at a
    time so that the thrust can follow its lag between controller samples."""
    p = params.as_array()
    lo, hi = stops
    n_total = int(round(t_final / dt))
    t = np.arange(n_total + 1) * dt
    X, U, UC, R = np.empty((n_total + 1, 6)), np.empty((n_total + 1, 2)), np.empty((n_total + 1, 2)), \
        np.empty((n_total + 1, 3))
    X[0] = x
    period = n_hold * dt
    i = 0
    while i < n_total:
        r = ref_of(t[i])
        u_cmd = np.asarray(command(t[i], sensors.measure(x, period).copy(), r), dtype=float).reshape(2)
        if not np.all(np.isfinite(u_cmd)):
            raise _diverged(t[i], x)
        u = sat.apply(u_cmd)
        for k in range(i, min(i + n_hold, n_total)):
            U[k], UC[k], R[k] = rotors.step(u, dt), u_cmd, r
            if _kernels.rk4_record(p, x, U[k], fr, dt, lo, hi, X[k + 1:k + 2]) >= 0:
                raise _diverged(t[k + 1], X[k])
        if np.max(np.abs(x)) > _RUNAWAY:
            raise _diverged(t[k + 1], x)
        i = k + 1
    U[-1], UC[-1], R[-1] = U[-2], UC[-2], ref_of(t[-1])
    return Trajectory(t=t, x=X, u=U, u_cmd=UC, ref=R,
                      meta={"dt": dt, "period": period, "saturation": sat, "params": params,
                            "actuators": rotors.a, "sensors": sensors.s})


def disturbance_torques(disturbance, t) -> np.ndarray:
    """(len(t), 3) disturbance torques [N m] at the step start times ``t`` (``simulate``'s
    ``disturbance`` hook asked as ``simulate`` asks it; zeros for None)."""
    if disturbance is None:
        return np.zeros((len(t), 3))
    if hasattr(disturbance, "samples"):
        tau = np.asarray(disturbance.samples(t), dtype=float)
    else:
        tau = np.array([np.asarray(disturbance(ti), dtype=float).reshape(3) for ti in t])
    if tau.shape != (len(t), 3) or not np.all(np.isfinite(tau)):
        raise ValueError(f"disturbance must give 3 finite torques [N m] per time, got shape {tau.shape}")
    return np.ascontiguousarray(tau)


def _simulate_hooked(params, x, t_final, dt, n_hold, command, ref_of, sat, fr, stops, rotors, sensors,
                     disturbance, fault, *, ideal):
    """``simulate`` with a disturbance torque and/or a fault: the plant holds the torque
    of each step (its own kernel); with rotor lag the thrust is stepped every ``dt``."""
    for hook in ("measure", "thrust", "friction") if fault is not None else ():
        if not callable(getattr(fault, hook, None)):
            raise TypeError(f"fault needs a method {hook}(t, ...); got {type(fault).__name__}")
    p = params.as_array()
    lo, hi = stops
    n_total = int(round(t_final / dt))
    t = np.arange(n_total + 1) * dt
    TAU = disturbance_torques(disturbance, t[:-1])
    X, U, UC, R = np.empty((n_total + 1, 6)), np.empty((n_total + 1, 2)), np.empty((n_total + 1, 2)), \
        np.empty((n_total + 1, 3))
    X[0] = x
    period = n_hold * dt
    # Without a fault the bench's rotor lag runs inside the kernel, with the arithmetic of
    # ActuatorState.step (the same numbers, bit for bit; one kernel call per sample).
    lagged = not ideal and fault is None and np.ndim(rotors.tau) == 0
    if lagged:
        tau = float(rotors.tau)
        if tau > 0.0 and rotors._decay is None:
            rotors._decay = math.exp(-dt / tau)
        lag = (rotors._decay, tau / dt, 1.0 - rotors._decay) if tau > 0.0 else (0.0, -1.0, 0.0)
        rotors.thrust = np.array(rotors.thrust, dtype=float)  # stepped in place by the kernel
    i = 0
    while i < n_total:
        r = ref_of(t[i])
        seen = x if fault is None else np.asarray(fault.measure(t[i], x.copy()), dtype=float)
        read = sensors.measure(seen, period)  # the bench's encoders make a new array; exact ones pass x
        u_cmd = np.asarray(command(t[i], read.copy() if read is x else read, r), dtype=float).reshape(2)
        if not (math.isfinite(u_cmd[0]) and math.isfinite(u_cmd[1])):  # np.all(np.isfinite()), faster
            raise _diverged(t[i], x)
        u = sat.apply(u_cmd)
        f = fr if fault is None else np.asarray(fault.friction(t[i], fr), dtype=float).reshape(3)
        n = min(n_hold, n_total - i)
        if ideal:  # one kernel call per controller sample, as in the healthy run
            U[i:i + n] = u if fault is None else np.asarray(fault.thrust(t[i], u), dtype=float).reshape(2)
            UC[i:i + n], R[i:i + n] = u_cmd, r
            bad = _kernels.rk4_record_tau(p, x, U[i], f, dt, lo, hi, X[i + 1:i + 1 + n], TAU[i:i + n])
            if bad >= 0:
                raise _diverged(t[i + 1 + bad], X[i + bad])
        elif lagged:
            target = rotors.a.target(u)
            UC[i:i + n], R[i:i + n] = u_cmd, r
            bad = _kernels.rk4_record_lag(p, x, target, rotors.thrust, *lag, f, dt, lo, hi, X[i + 1:i + 1 + n],
                                          TAU[i:i + n], U[i:i + n])
            if bad >= 0:
                raise _diverged(t[i + 1 + bad], X[i + bad])
        else:
            for k in range(i, i + n):
                thrust = rotors.step(u, dt)
                U[k] = thrust if fault is None else fault.thrust(t[k], thrust)
                UC[k], R[k] = u_cmd, r
                if _kernels.rk4_record_tau(p, x, U[k], f, dt, lo, hi, X[k + 1:k + 2], TAU[k:k + 1]) >= 0:
                    raise _diverged(t[k + 1], X[k])
        if np.abs(x).max() > _RUNAWAY:
            raise _diverged(t[i + n], x)
        i += n
    U[-1], UC[-1], R[-1] = U[-2], UC[-2], ref_of(t[-1])
    meta = {"dt": dt, "period": period, "saturation": sat, "params": params, "torque": TAU, "fault": fault}
    if not ideal or not sensors.s.ideal:
        meta.update(actuators=rotors.a, sensors=sensors.s)
    return Trajectory(t=t, x=X, u=U, u_cmd=UC, ref=R, meta=meta)


def step_with_torque(p_row, x, u, friction, dt: float, stops: Stops | None, torque) -> np.ndarray:
    """One helicopter ``len(torque)`` RK4 steps with held thrust ``u`` [N] and the joint
    torques ``torque`` (n, 3) [N m], row i held over step i: the kernel ``simulate`` runs
    a disturbed or faulted run with, for the lab's live flight of such a test. ``x`` (6,)
    is advanced in place; returns the states after each step (n, 6). SimulationDiverged
    on a non-finite state."""
    tau = np.ascontiguousarray(torque, dtype=float).reshape(-1, 3)
    out = np.empty((len(tau), 6))
    lo, hi = stops.arrays() if stops is not None else _NO_STOPS
    bad = _kernels.rk4_record_tau(_rows(p_row), x, _rows(u), _rows(friction), float(dt), lo, hi, out, tau)
    if bad >= 0:
        raise _diverged(float("nan"), x)
    return out


def simulate_linear(A, B, x_op, u_op, x0, t_final: float, *, controller, reference,
                    dt: float = DEFAULT_DT, saturation: Saturation | None = None) -> Trajectory:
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
    X, U, UC, R = np.empty((n_total + 1, n)), np.empty((n_total + 1, m)), np.empty((n_total + 1, m)), \
        np.empty((n_total + 1, 3))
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


def _rows(a, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``a`` broadcast to ``shape`` as a C-contiguous, *writable* float64 array, without a
    copy when it already is one. A read-only one (``broadcast_to`` returns read-only views,
    even of an array already of the right shape) makes numba compile the batch kernel a
    second time for read-only arrays, and that version ran 3.6x slower (5.0 against 1.4 ms
    for 1024 rigs x 5 steps): a copy of a few kB is far cheaper, none cheaper still."""
    a = np.asarray(a, dtype=float)
    if shape is not None and a.shape != shape:
        a = np.broadcast_to(a, shape)
    a = np.ascontiguousarray(a)
    return a if a.flags.writeable else a.copy()


@functools.lru_cache(maxsize=32)
def _stop_rows(stops: Stops | None, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(LO, HI), each (n, 3), of ``stops`` (None: no stops). Kept between calls: a Gymnasium
    step or a lab tick asks for the same ones every time, and the kernels only read them."""
    lo, hi = stops.arrays() if stops is not None else _NO_STOPS
    return _rows(lo, (n, 3)), _rows(hi, (n, 3))


def step_batch(p_rows, x, u, dt: float = DEFAULT_DT, n_steps: int = 1, friction=None,
               stops: Stops | None = None) -> np.ndarray:
    """Advance n helicopters ``n_steps`` RK4 steps with held thrust; returns the new states.

    ``p_rows`` (n, n_params) or one Params; ``x`` (n, 6); ``u`` (n, 2) applied thrust [N];
    ``friction`` (n, 3) or (3,) [N m s/rad]. Used by the lab's session loop: one call steps
    every student's helicopter.
    """
    X = np.array(x, dtype=float, copy=True, order="C")
    if X.ndim != 2 or X.shape[1] != 6:
        raise ValueError(f"x must have shape (n, 6), got {X.shape}")
    n = X.shape[0]
    rows = p_rows if isinstance(p_rows, np.ndarray) and p_rows.shape == (n, N_PARAMS) else param_rows(p_rows, (n,))
    P = _rows(rows, (n, N_PARAMS))
    U = _rows(u, (n, 2))
    FR = _rows(np.zeros(3) if friction is None else friction, (n, 3))
    try:
        LO, HI = _stop_rows(stops, n)
    except TypeError:  # a Stops built with lists is not hashable: worked out afresh
        LO, HI = _stop_rows.__wrapped__(stops, n)
    if not (math.isfinite(dt) and dt > 0) or int(n_steps) < 0:
        raise ValueError(f"need dt > 0 and n_steps >= 0, got dt={dt!r}, n_steps={n_steps!r}")
    # Waking numba's worker threads costs milliseconds on a busy machine: the lab's small,
    # frequent batches (one row per student) run serially, big studies on every core.
    # The kernel works on blocks of LANES rows: one block is one work item.
    if n > _kernels.LANES and n * int(n_steps) >= 4 * _kernels.PARALLEL_MIN:
        # One block per work item, not numba's default of one half per core: on a busy
        # machine one core may be taken, and the other then works through the rest instead
        # of waiting (rows are independent, so the result is the same bit for bit).
        with numba.parallel_chunksize(1):
            _kernels.rk4_batch(P, X, U, FR, float(dt), int(n_steps), LO, HI)
    else:
        _kernels.rk4_batch_serial(P, X, U, FR, float(dt), int(n_steps), LO, HI)
    return X
