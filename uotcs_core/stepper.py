"""The closed loop's plant side, in one place: rigs stepped between controller samples.

Every closed loop of the project -- ``simulation.simulate`` (and through it the studio,
the lessons and the paper's figures), the fair fight's batches, the Gymnasium
environments and the lab's real-time loop -- wires the same blocks::

    controller ─► hold: saturation ─► [fault: thrust, ideal rig]  (zero-order hold)
        ▲        advance: actuators (dead zone, map, lag) ─► [fault: thrust, bench]
        │                 ─► plant (RK4 every dt: friction [fault], stops, torques)
        └─── read: sensors (encoders, rate estimate) ◄── [fault: encoder] ◄───┘

A :class:`RigState` is m rigs of one configuration (one row each; the lab's rig is a
one-row state, a fair-fight batch thousands of rows); a caller's loop is always

    seen = state.read(t, period)      # what the controller reads at this sample
    state.hold(controller(t, seen))   # saturated and held until the next sample
    advance([state, ...], n)          # n RK4 steps of every state given

and the caller's own policy decides what a non-finite or runaway row means (``simulate``
raises, the fair fight freezes the row, an environment ends the episode, the lab pauses the
tab). This module is the only one outside ``model`` that calls the kernels, so "the live
lab is the headless run" holds by construction: the same code steps both.

A plant effect (a new block between the controller and the plant, e.g. a thrust
asymmetry) goes in ``hold``/``_thrust_over`` or in the model's ``bench`` blocks, not in
the callers. Faults and disturbances (the studio's tests) ride on one-row states only:
their hooks take one rig's state (``simulate``'s ``fault``/``disturbance``).

Threads: a state belongs to one thread (the lab's loop; a run's caller). ``advance``
replaces ``x`` whole, never writes into the array it had, so another thread reading
``state.x`` sees one whole state (the lab's GUI threads read the pose).
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

from .model import _kernels
from .model.bench import Actuators, Sensors
from .model.dynamics import N_PARAMS, param_rows
from .model.limits import Saturation, Stops
from .model.params import Params
from .signals import DEFAULT_DT

__all__ = ["RigState", "advance", "advance_recorded", "step_batch", "step_rows", "disturbance_torques", "NO_STOPS"]

NO_STOPS = (np.full(3, -np.inf), np.full(3, np.inf))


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
    lo, hi = stops.arrays() if stops is not None else NO_STOPS
    return _rows(lo, (n, 3)), _rows(hi, (n, 3))


def stop_rows(stops: Stops | None, n: int) -> tuple[np.ndarray, np.ndarray]:
    try:
        return _stop_rows(stops, n)
    except TypeError:  # a Stops built with lists is not hashable: worked out afresh
        return _stop_rows.__wrapped__(stops, n)


def disturbance_torques(disturbance, t) -> np.ndarray:
    """(len(t), 3) disturbance torques [N m] at the step start times ``t`` (zeros for
    None): ``disturbance(t) -> (3,)``, or an object with ``samples(t) -> (n, 3)``."""
    if disturbance is None:
        return np.zeros((len(t), 3))
    if hasattr(disturbance, "samples"):
        tau = np.asarray(disturbance.samples(t), dtype=float)
    else:
        tau = np.array([np.asarray(disturbance(ti), dtype=float).reshape(3) for ti in t])
    if tau.shape != (len(t), 3) or not np.all(np.isfinite(tau)):
        raise ValueError(f"disturbance must give 3 finite torques [N m] per time, got shape {tau.shape}")
    return np.ascontiguousarray(tau)


class RigState:
    """m rigs of one configuration between two controller samples.

    Parameters
    ----------
    params : Params, or (m, n_params) rows (one rig each).
    x : (m, 6) or (6,) state [rad, rad/s].
    dt : RK4 step [s].
    friction : (3,) or (m, 3) viscous joint friction [N m s/rad] before any fault.
    stops : mechanical stops (None: free).
    saturation : the thrust limits of ``hold`` (default: none).
    actuators, sensors : the bench's blocks (``model.bench``); default the paper's ideal rig.
    rotor_start : (2,) or (m, 2) the rotors' thrust at the start [N].
    rotor_tau, counts : per-row rotor lag (m,) [s] and encoder counts (m, 3) (a Monte Carlo
        of benches; replace the blocks' own).
    fault : ``measure(t, x)``, ``thrust(t, u)``, ``friction(t, fr)`` (one rig: m = 1).
    disturbance : joint torques over time (``disturbance_torques``; one rig: m = 1).

    Attributes: ``x`` (m, 6), ``k`` (RK4 steps since the start: the clock of the hooks),
    ``u_cmd`` (m, 2) the last command, ``u`` (m, 2) the held thrust after the saturation
    (and, on the ideal rig, a fault's thrust), ``friction`` (m, 3) and ``friction_now`` (in
    force, after a fault), ``p`` (m, n_params).
    """

    def __init__(
        self,
        params,
        x,
        *,
        dt: float,
        friction=None,
        stops: Stops | None = None,
        saturation: Saturation | None = None,
        actuators: Actuators | None = None,
        sensors: Sensors | None = None,
        rotor_start=(0.0, 0.0),
        rotor_tau=None,
        counts=None,
        fault=None,
        disturbance=None,
        k: int = 0,
    ):
        x = np.array(x, dtype=float, order="C", ndmin=2)
        if x.ndim != 2 or x.shape[1] != 6:
            raise ValueError(f"x must have shape (m, 6), got {x.shape}")
        m = x.shape[0]
        self.m, self.dt, self.x, self.k = m, float(dt), x, int(k)
        self.fault = self.disturbance = None
        self.set_params(params)
        self.set_friction(np.zeros(3) if friction is None else friction)
        self.set_stops(stops)
        self.saturation = saturation if saturation is not None else Saturation(enabled=False)
        self.set_hooks(fault, disturbance)
        self.u_cmd, self.u = np.zeros((m, 2)), np.zeros((m, 2))
        self.fly(
            actuators if actuators is not None else Actuators(),
            sensors if sensors is not None else Sensors(),
            rotor_start,
            rotor_tau,
            counts,
        )

    # ------------------------------------------------------------------ configuration
    def set_params(self, params) -> None:
        rows = params.as_array() if isinstance(params, Params) else params
        rows = (
            rows if isinstance(rows, np.ndarray) and rows.shape == (self.m, N_PARAMS) else param_rows(params, (self.m,))
        )
        self.p = _rows(rows, (self.m, N_PARAMS))

    def set_friction(self, friction) -> None:
        """The joint friction before any fault; a fault's friction is asked afresh at the next sample."""
        self.friction = _rows(friction, (self.m, 3))
        if self.fault is None:
            self.friction_now = self.friction

    def set_hooks(self, fault=None, disturbance=None) -> None:
        """Fly a fault and/or a disturbance from now on (None, None: neither)."""
        if (fault is not None or disturbance is not None) and self.m != 1:
            raise ValueError(f"faults and disturbances act on one rig, got {self.m} rows")
        for hook in ("measure", "thrust", "friction") if fault is not None else ():
            if not callable(getattr(fault, hook, None)):
                raise TypeError(f"fault needs a method {hook}(t, ...); got {type(fault).__name__}")
        self.fault, self.disturbance = fault, disturbance
        self.friction_now = self.friction
        self._next = None

    def set_stops(self, stops: Stops | None) -> None:
        self.stops = stops
        self.lo, self.hi = stop_rows(stops, self.m)

    def fly(self, actuators: Actuators, sensors: Sensors, thrust=(0.0, 0.0), rotor_tau=None, counts=None) -> None:
        """Fly these blocks from now on: the rotors spinning at ``thrust`` [N] (on the bench),
        the encoders read afresh."""
        self.actuators, self.sensors_spec = actuators, sensors
        start = np.array(np.broadcast_to(np.asarray(thrust, dtype=float), (self.m, 2)))
        self.rotors = None if actuators.ideal and rotor_tau is None else actuators.start(start, rotor_tau)
        self.sensors = None if sensors.ideal and counts is None else sensors.start(counts)
        self._next = None

    @property
    def hooked(self) -> bool:
        return self.fault is not None or self.disturbance is not None

    @property
    def thrust(self) -> np.ndarray:
        """(m, 2) the thrust the rotors give now [N] (the held thrust on the ideal rig)."""
        return self.u if self.rotors is None else self.rotors.thrust

    # ------------------------------------------------------------------ one sample
    def read(self, t: float, period: float) -> np.ndarray:
        """(m, 6) what the controller reads at the sample at ``t``, ``period`` s after the
        last (a new array): the state, through a fault's encoder, then the bench's encoders."""
        seen = self.x.copy()  # the sensors keep what they are given (a rate estimate's history)
        if self.fault is not None:
            seen[0] = self.fault.measure(t, seen[0].copy())
        return seen if self.sensors is None else np.array(self.sensors.measure(seen, period))

    def hold(self, u_cmd, t: float | None = None) -> None:
        """Hold the command ``u_cmd`` (m, 2) [N] until the next sample: saturated, and a
        fault's friction (and, on the ideal rig, its thrust) asked at the sample's ``t``."""
        t = self.k * self.dt if t is None else t
        self.u_cmd = u_cmd = np.asarray(u_cmd, dtype=float).reshape(self.m, 2)
        u = self.saturation.apply(u_cmd)
        if self.fault is not None:
            self.friction_now = np.asarray(self.fault.friction(t, self.friction[0]), dtype=float).reshape(1, 3)
            if self.rotors is None:
                u = np.asarray(self.fault.thrust(t, u[0]), dtype=float).reshape(1, 2)
        self.u = u
        self._next = None

    def applied(self, t: float | None = None) -> np.ndarray:
        """(m, 2) the thrust the plant gets over the coming step [N]: the held thrust, or on
        the bench the rotors' mean thrust over it (after a fault's thrust). Asked once per
        step (a recorder may ask first: the answer is kept until the step is taken)."""
        if self.rotors is None:
            return self.u
        if self._next is None:
            thrust = self.rotors.step(self.u, self.dt)
            if self.fault is not None:
                t = self.k * self.dt if t is None else t
                thrust = np.asarray(self.fault.thrust(t, thrust[0]), dtype=float).reshape(1, 2)
            self._next = thrust
        return self._next

    def _stepped(self, n: int = 1) -> None:
        self._next = None
        self.k += n


def _serial_or_parallel(P, X, U, FR, dt, n_steps, LO, HI) -> None:
    # Waking numba's worker threads costs milliseconds on a busy machine: the lab's small,
    # frequent batches (one row per student) run serially, big studies on every core.
    # The kernel works on blocks of LANES rows: one block is one work item.
    n = X.shape[0]
    if n > _kernels.LANES and n * int(n_steps) >= 4 * _kernels.PARALLEL_MIN:
        # One block per work item, not numba's default of one half per core: on a busy
        # machine one core may be taken, and the other then works through the rest instead
        # of waiting (rows are independent, so the result is the same bit for bit).
        with numba.parallel_chunksize(1):
            _kernels.rk4_batch(P, X, U, FR, float(dt), int(n_steps), LO, HI)
    else:
        _kernels.rk4_batch_serial(P, X, U, FR, float(dt), int(n_steps), LO, HI)


def _together(states, arrays):
    """The rows of ``states`` as one block per attribute (no copy for a lone state)."""
    if len(states) == 1:
        s = states[0]
        return [getattr(s, a) for a in arrays]
    return [np.concatenate([getattr(s, a) for s in states]) for a in arrays]


def advance(states, n_steps: int) -> dict[str, int]:
    """``n_steps`` RK4 steps of every state in ``states`` (their commands held): the states
    without hooks in one batch per kind -- ideal rigs in one kernel call, bench rigs one
    ``dt`` at a time so that their rotors' thrust follows its lag -- and each hooked one on
    its own. Each state's ``x`` is replaced (a non-finite row stays for the caller to see).
    Returns the kernel calls made per kind (``plain``, ``bench``, ``hooked``: the lab counts them)."""
    n_steps = int(n_steps)
    calls = {"plain": 0, "bench": 0, "hooked": 0}
    if n_steps <= 0:
        return calls
    plain = [s for s in states if not s.hooked and s.rotors is None]
    bench = [s for s in states if not s.hooked and s.rotors is not None]
    if plain:
        dt = plain[0].dt
        P, U, FR, LO, HI = _together(plain, ("p", "u", "friction_now", "lo", "hi"))
        X = np.concatenate([s.x for s in plain])  # a new array: the old states stay whole
        _serial_or_parallel(P, X, _rows(U), FR, dt, n_steps, LO, HI)
        _scatter(plain, X, n_steps)
        calls["plain"] = 1
    if bench:
        dt = bench[0].dt
        P, FR, LO, HI = _together(bench, ("p", "friction_now", "lo", "hi"))
        X = np.concatenate([s.x for s in bench])
        for _ in range(n_steps):
            U = np.concatenate([s.applied() for s in bench]) if len(bench) > 1 else _rows(bench[0].applied())
            _serial_or_parallel(P, X, U, FR, dt, 1, LO, HI)
            for s in bench:
                s._stepped()
        _scatter(bench, X, 0)
        calls["bench"] = n_steps
    for s in states:
        if s.hooked:
            x = s.x.copy()
            X_out, U_out = np.empty((n_steps, 6)), np.empty((n_steps, 2))
            if _advance_one(s, x[0], n_steps, X_out, U_out) >= 0:
                x[0] = np.nan  # the kernel stopped at the first non-finite step
            s.x = x
            calls["hooked"] += 1
    return calls


def _scatter(states, X, n_steps) -> None:
    a = 0
    for s in states:
        s.x = X[a : a + s.m]
        a += s.m
        if n_steps:
            s._stepped(n_steps)


def advance_recorded(state: RigState, n_steps: int, X_out, U_out) -> int:
    """``advance([state], n_steps)`` for one rig (m = 1), recording: row i of ``X_out``
    (n, 6) the state after step i+1, of ``U_out`` (n, 2) the thrust held over step i.
    Returns the index of the first non-finite step (the kernel stops there), or -1."""
    if state.m != 1:
        raise ValueError(f"a recorded advance is of one rig, got {state.m} rows")
    x = state.x[0].copy()
    bad = _advance_one(state, x, int(n_steps), X_out, U_out)
    state.x = x[None]
    return bad


def _advance_one(s: RigState, x, n: int, X_out, U_out) -> int:
    """The kernels of one rig, recording (``x`` (6,) is stepped in place)."""
    p, fr, lo, hi, dt = s.p[0], s.friction_now[0], s.lo[0], s.hi[0], s.dt
    if not s.hooked:
        if s.rotors is None:  # one kernel call for the sample
            U_out[:n] = s.u[0]
            bad = _kernels.rk4_record(p, x, s.u[0], fr, dt, lo, hi, X_out[:n])
            s._stepped(n)
            return bad
        for k in range(n):  # the rotors' lag between samples: one step at a time
            U_out[k] = s.applied()[0]
            s._stepped()
            if _kernels.rk4_record(p, x, U_out[k], fr, dt, lo, hi, X_out[k : k + 1]) >= 0:
                return k
        return -1
    tau = disturbance_torques(s.disturbance, (s.k + np.arange(n)) * dt)
    if s.rotors is None:  # the thrust (after a fault) held over the sample: one kernel call
        U_out[:n] = s.u[0]
        bad = _kernels.rk4_record_tau(p, x, s.u[0], fr, dt, lo, hi, X_out[:n], tau)
        s._stepped(n)
        return bad
    rotors = s.rotors
    if s.fault is None and np.ndim(rotors.tau) == 0 and s._next is None:  # (a recorder's peek: step by step)
        # The rotors' lag inside the kernel, with the arithmetic of ActuatorState.step (the
        # same numbers, bit for bit; one kernel call per sample).
        lag_tau = float(rotors.tau)
        if lag_tau > 0.0 and rotors._decay is None:
            rotors._decay = math.exp(-dt / lag_tau)
        lag = (rotors._decay, lag_tau / dt, 1.0 - rotors._decay) if lag_tau > 0.0 else (0.0, -1.0, 0.0)
        rotors.thrust = np.array(rotors.thrust, dtype=float)  # stepped in place by the kernel
        target = np.ascontiguousarray(rotors.a.target(s.u[0]))
        bad = _kernels.rk4_record_lag(p, x, target, rotors.thrust[0], *lag, fr, dt, lo, hi, X_out[:n], tau, U_out[:n])
        s._stepped(n)
        s._next = None
        return bad
    for k in range(n):  # a fault's thrust after the lag: one step at a time
        U_out[k] = s.applied()[0]
        s._stepped()
        if _kernels.rk4_record_tau(p, x, U_out[k], fr, dt, lo, hi, X_out[k : k + 1], tau[k : k + 1]) >= 0:
            return k
    return -1


def step_rows(P, X, U, FR, dt: float, n_steps: int, LO, HI, *, serial: bool = True) -> None:
    """``n_steps`` RK4 steps of the rows ``X`` (n, 6), in place, under held thrust ``U``: the
    kernel itself, for a caller that replays a record open loop many rows at a time (the
    identification's windows) and has its arrays in the kernels' layout already (C-contiguous,
    writable float64; no checks, no copies)."""
    if serial:
        _kernels.rk4_batch_serial(P, X, U, FR, float(dt), int(n_steps), LO, HI)
    else:
        _serial_or_parallel(P, X, U, FR, dt, n_steps, LO, HI)


def step_batch(
    p_rows, x, u, dt: float = DEFAULT_DT, n_steps: int = 1, friction=None, stops: Stops | None = None
) -> np.ndarray:
    """Advance n helicopters ``n_steps`` RK4 steps with held thrust; returns the new states
    (``simulation.step_batch``, whose documentation this is)."""
    X = np.array(x, dtype=float, copy=True, order="C")
    if X.ndim != 2 or X.shape[1] != 6:
        raise ValueError(f"x must have shape (n, 6), got {X.shape}")
    n = X.shape[0]
    rows = p_rows if isinstance(p_rows, np.ndarray) and p_rows.shape == (n, N_PARAMS) else param_rows(p_rows, (n,))
    if not (math.isfinite(dt) and dt > 0) or int(n_steps) < 0:
        raise ValueError(f"need dt > 0 and n_steps >= 0, got dt={dt!r}, n_steps={n_steps!r}")
    LO, HI = stop_rows(stops, n)
    _serial_or_parallel(
        _rows(rows, (n, N_PARAMS)),
        X,
        _rows(u, (n, 2)),
        _rows(np.zeros(3) if friction is None else friction, (n, 3)),
        dt,
        n_steps,
        LO,
        HI,
    )
    return X
