"""Compiled (numba) kernels: accelerations and fixed-step RK4 for one or many helicopters.

Private: the checked public wrappers live in ``dynamics`` and ``simulation``. Everything
here works on float64 arrays in fixed layouts so that numba compiles each function once
(``cache=True`` keeps the machine code between runs):

* ``p``  (n_params,)        parameters in ``PARAM_NAMES`` order
* ``x``  (6,)               state (travel, elevation, pitch, their rates) [rad, rad/s]
* ``u``  (2,)               applied thrust (Ff, Fb) [N]
* ``fr`` (3,)               viscous joint friction [N m s/rad]
* ``lo``, ``hi`` (3,)       mechanical stops [rad] (±inf = none)
"""

from __future__ import annotations

import types

import numba
import numpy as np

from . import _generated_dynamics as gen
from . import _numba_cache

# No fast-math: reassociation and fused multiply-adds depend on the CPU, and published
# numbers must be identical on any machine with the same package versions (issue 10).
# Measured cost on the 2-core machine: see benchmarks/bench_core.py.
_FASTMATH = False
_jit = numba.njit(cache=True, error_model="numpy", fastmath=_FASTMATH)
# Batches of independent helicopters split across cores (prange); order-independent, so
# results are identical to the serial loop.
_pjit = numba.njit(cache=True, error_model="numpy", fastmath=_FASTMATH, parallel=True)

_all_terms = _jit(gen.all_terms)


def _serial_twin(func):
    """``func`` under a name of its own, for its serial dispatcher. numba keys a function's
    on-disk cache on its module, name and line, not on the compile flags: a serial and a
    parallel dispatcher of one function shared one cache entry, so whichever was compiled
    first served both (the "serial" batch kernel woke threads; the parallel one ran at the
    serial one's speed)."""
    twin = types.FunctionType(
        func.__code__, func.__globals__, func.__name__ + "_serial", func.__defaults__, func.__closure__
    )
    twin.__qualname__ = func.__qualname__ + "_serial"
    twin.__doc__ = func.__doc__
    return twin


@numba.njit(cache=True, error_model="numpy", fastmath=_FASTMATH, inline="always")
def _rhs(t, u0, u1, f0, f1, f2, x3, x4, x5):
    """B u − C q̇ − g − b q̇ from the terms ``t`` (``all_terms``), the thrusts, the joint
    friction and the rates (shared by every kernel, so all of them do the same operations)."""
    return (
        t[12] * u0 + t[13] * u1 - t[6] - t[9] - f0 * x3,
        t[14] * u0 + t[15] * u1 - t[7] - t[10] - f1 * x4,
        t[16] * u0 + t[17] * u1 - t[8] - t[11] - f2 * x5,
    )


@numba.njit(cache=True, error_model="numpy", fastmath=_FASTMATH, inline="always")
def _solve(t, r0, r1, r2):
    """q̈ from D q̈ = r, D symmetric with its upper triangle in ``t[0:6]``: by cofactors
    (shared by every kernel, so all of them do the same operations)."""
    d00, d01, d02, d11, d12, d22 = t[0], t[1], t[2], t[3], t[4], t[5]
    c00 = d11 * d22 - d12 * d12
    c01 = d02 * d12 - d01 * d22
    c02 = d01 * d12 - d02 * d11
    c11 = d00 * d22 - d02 * d02
    c12 = d01 * d02 - d00 * d12
    c22 = d00 * d11 - d01 * d01
    inv_det = 1.0 / (d00 * c00 + d01 * c01 + d02 * c02)
    return (
        (c00 * r0 + c01 * r1 + c02 * r2) * inv_det,
        (c01 * r0 + c11 * r1 + c12 * r2) * inv_det,
        (c02 * r0 + c12 * r1 + c22 * r2) * inv_det,
    )


@_jit
def accel(p, x0, x1, x2, x3, x4, x5, u0, u1, fr):
    """q̈ from D q̈ = B u − C q̇ − g − b q̇ (3x3 symmetric solve by cofactors)."""
    t = _all_terms(p, x0, x1, x2, x3, x4, x5)
    r0, r1, r2 = _rhs(t, u0, u1, fr[0], fr[1], fr[2], x3, x4, x5)
    return _solve(t, r0, r1, r2)


def _accel_rows(P, Q, QD, U, FR, out):
    """Accelerations of n helicopters: P (n, n_params) ... out (n, 3)."""
    for k in numba.prange(Q.shape[0]):
        a = accel(P[k], Q[k, 0], Q[k, 1], Q[k, 2], QD[k, 0], QD[k, 1], QD[k, 2], U[k, 0], U[k, 1], FR[k])
        out[k, 0] = a[0]
        out[k, 1] = a[1]
        out[k, 2] = a[2]


# Thread start-up costs ~10 µs: small batches run serially.
accel_rows_serial = _jit(_serial_twin(_accel_rows))
accel_rows_parallel = _pjit(_accel_rows)
PARALLEL_MIN = 256
PARALLEL_CHUNK = 16  # rows per work item of the parallel batches (simulation.step_batch)


# The RK4 steps keep the state and the four slopes in registers (tuples of floats), not
# in scratch arrays: with arrays, which LLVM must assume may overlap, a step cost ~0.9 µs
# (the same code inside a parallel gufunc, whose arguments do not alias, ~0.5 µs). The
# arithmetic is the same, operation for operation, so the results are bit for bit.
@_jit
def _slope(p, s, u0, u1, fr):
    """(q̇, q̈) at the state ``s`` (a 6-tuple)."""
    a = accel(p, s[0], s[1], s[2], s[3], s[4], s[5], u0, u1, fr)
    return (s[3], s[4], s[5], a[0], a[1], a[2])


@_jit
def _shifted(s, h, k):
    """``s + h·k`` for 6-tuples (an RK4 stage's state)."""
    return (s[0] + h * k[0], s[1] + h * k[1], s[2] + h * k[2], s[3] + h * k[3], s[4] + h * k[4], s[5] + h * k[5])


@_jit
def _rk4_store(x, s, dt, k1, k2, k3, k4, lo, hi):
    """x = s + dt/6·(k1 + 2 k2 + 2 k3 + k4), then the stops."""
    w = dt / 6.0
    x[0] = s[0] + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    x[1] = s[1] + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    x[2] = s[2] + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    x[3] = s[3] + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    x[4] = s[4] + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    x[5] = s[5] + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    _stops(x, lo, hi)


@_jit
def _stops(x, lo, hi):
    """The mechanical stops, after a step: an inelastic contact (angle clamped, the
    velocity into the stop removed)."""
    for j in range(3):
        if x[j] < lo[j]:
            x[j] = lo[j]
            if x[j + 3] < 0.0:
                x[j + 3] = 0.0
        elif x[j] > hi[j]:
            x[j] = hi[j]
            if x[j + 3] > 0.0:
                x[j + 3] = 0.0


@_jit
def _rk4_step(p, x, u, fr, dt, lo, hi):
    """One RK4 step in place, then the stops (an inelastic contact: angle clamped,
    the velocity into the stop removed)."""
    s = (x[0], x[1], x[2], x[3], x[4], x[5])
    u0, u1, h = u[0], u[1], 0.5 * dt
    k1 = _slope(p, s, u0, u1, fr)
    k2 = _slope(p, _shifted(s, h, k1), u0, u1, fr)
    k3 = _slope(p, _shifted(s, h, k2), u0, u1, fr)
    k4 = _slope(p, _shifted(s, dt, k3), u0, u1, fr)
    _rk4_store(x, s, dt, k1, k2, k3, k4, lo, hi)


@_jit
def rk4_record(p, x, u, fr, dt, lo, hi, out):
    """``out.shape[0]`` RK4 steps of one helicopter with constant ``u``; row i of ``out``
    is the state after step i+1. ``x`` is updated in place. Returns the index of the first
    non-finite row, or -1."""
    for n in range(out.shape[0]):
        _rk4_step(p, x, u, fr, dt, lo, hi)
        finite = True
        for i in range(6):
            out[n, i] = x[i]
            if not np.isfinite(x[i]):
                finite = False
        if not finite:
            return n
    return -1


# --- with a disturbance torque (the studio's tests): separate functions, so that the
# kernels above, and every published number they give, are untouched.
@_jit
def accel_tau(p, x, u, fr, tau):
    """``accel`` with an external generalised torque ``tau`` (3,) [N m] on the joints:
    D q̈ = B u − C q̇ − g − b q̇ + τ."""
    t = _all_terms(p, x[0], x[1], x[2], x[3], x[4], x[5])
    r0, r1, r2 = _rhs(t, u[0], u[1], fr[0], fr[1], fr[2], x[3], x[4], x[5])
    return _solve(t, r0 + tau[0], r1 + tau[1], r2 + tau[2])


@_jit
def _slope_tau(p, s, u, fr, tau):
    a = accel_tau(p, s, u, fr, tau)
    return (s[3], s[4], s[5], a[0], a[1], a[2])


@_jit
def _rk4_tau_step(p, x, u, fr, dt, lo, hi, d, row):
    """One RK4 step under the torque ``d``, then the stops; the state goes to ``row``.
    Returns True if it is not finite."""
    s = (x[0], x[1], x[2], x[3], x[4], x[5])
    h = 0.5 * dt
    k1 = _slope_tau(p, s, u, fr, d)
    k2 = _slope_tau(p, _shifted(s, h, k1), u, fr, d)
    k3 = _slope_tau(p, _shifted(s, h, k2), u, fr, d)
    k4 = _slope_tau(p, _shifted(s, dt, k3), u, fr, d)
    _rk4_store(x, s, dt, k1, k2, k3, k4, lo, hi)
    finite = True
    for i in range(6):
        row[i] = x[i]
        if not np.isfinite(x[i]):
            finite = False
    return not finite


@_jit
def rk4_record_tau(p, x, u, fr, dt, lo, hi, out, tau):
    """``rk4_record`` with a disturbance torque held over each step: row i of ``tau``
    (n, 3) [N m] acts during step i. Returns the first non-finite row, or -1."""
    for n in range(out.shape[0]):
        if _rk4_tau_step(p, x, u, fr, dt, lo, hi, tau[n], out[n]):
            return n
    return -1


@_jit
def rk4_record_lag(p, x, target, thrust, c_decay, c_ratio, c_rest, fr, dt, lo, hi, out, tau, U):
    """``rk4_record_tau`` with each rotor's first-order lag stepped inside, as
    ``bench.ActuatorState.step`` does it: thrust -> target + (thrust − target)·decay, and
    the step holds the mean target + (thrust − target)·(τ/dt)·(1 − decay) (``c_ratio`` =
    τ/dt, ``c_rest`` = 1 − decay; ``c_ratio`` < 0: no lag). Row i of ``U`` gets step i's
    thrust. Returns the first non-finite row, or -1."""
    for n in range(out.shape[0]):
        for j in range(2):
            if c_ratio < 0.0:
                thrust[j] = target[j]
                U[n, j] = target[j]
            else:
                start = thrust[j]
                thrust[j] = target[j] + (start - target[j]) * c_decay
                U[n, j] = target[j] + (start - target[j]) * c_ratio * c_rest
        if _rk4_tau_step(p, x, U[n], fr, dt, lo, hi, tau[n], out[n]):
            return n
    return -1


# --- many helicopters: blocks of LANES side by side ---------------------------------------
# One helicopter's RK4 step is one long chain of scalar operations. A block of LANES of them,
# one row of LANES floats per quantity, lets LLVM compute 4-8 lanes per vector instruction
# (measured 0.65 against 2.9 µs per helicopter and 5 steps on one core; benchmarks/
# bench_core.py). Element-wise IEEE operations give the same bits in a vector lane as in a
# scalar register (no fast-math, no fused multiply-add), so the result is the scalar
# kernel's bit for bit (tests/test_simulation.py). Rows of a block:
LANES = gen.LANES
_TRIG = gen.TRIG_ROW  # sin/cos of elevation and pitch of the stage state (4 rows)
_STAGE = _TRIG + 4  # the stage state (6 rows)
_U = _STAGE + 6  # the thrusts (2 rows)
_FR = _U + 2  # the joint friction (3 rows)
_ROWS = _FR + 3
_all_terms_lane = numba.njit(cache=True, error_model="numpy", fastmath=_FASTMATH, inline="always")(gen.all_terms_lane)


# Compiled as functions of their own, called four times a step: inlined into each caller
# (numba's inline="always") the lane terms appeared four times over, and a first run took
# 9 s (serial) and 22 s (parallel) to compile them; as functions, about 3 s each. Each
# stage writes a slope array of its own: an index with a run-time offset (k[off + ...])
# may be negative for all numba knows, and its wrap-around check stopped vectorisation.
@_jit
def _lanes_slope(a, k):
    """The slope of every lane at the stage state into ``k`` (6 rows). Two loops:
    sin and cos are library calls, which would keep the second loop from vectorising."""
    for j in range(LANES):
        a[_TRIG * LANES + j] = np.sin(a[(_STAGE + 1) * LANES + j])
        a[(_TRIG + 1) * LANES + j] = np.cos(a[(_STAGE + 1) * LANES + j])
        a[(_TRIG + 2) * LANES + j] = np.sin(a[(_STAGE + 2) * LANES + j])
        a[(_TRIG + 3) * LANES + j] = np.cos(a[(_STAGE + 2) * LANES + j])
    for j in range(LANES):
        x3 = a[(_STAGE + 3) * LANES + j]
        x4 = a[(_STAGE + 4) * LANES + j]
        x5 = a[(_STAGE + 5) * LANES + j]
        t = _all_terms_lane(a, j, x3, x4, x5)
        r0, r1, r2 = _rhs(
            t,
            a[_U * LANES + j],
            a[(_U + 1) * LANES + j],
            a[_FR * LANES + j],
            a[(_FR + 1) * LANES + j],
            a[(_FR + 2) * LANES + j],
            x3,
            x4,
            x5,
        )
        acc = _solve(t, r0, r1, r2)
        k[j] = x3
        k[LANES + j] = x4
        k[2 * LANES + j] = x5
        k[3 * LANES + j] = acc[0]
        k[4 * LANES + j] = acc[1]
        k[5 * LANES + j] = acc[2]


@_jit
def _lanes_stage_state(a, x, k, h):
    """The stage state ``x + h·k`` (``_shifted``) into the block's stage rows."""
    for i in range(6):
        for j in range(LANES):
            a[(_STAGE + i) * LANES + j] = x[i * LANES + j] + h * k[i * LANES + j]


@_jit
def _lanes_step(a, x, k1, k2, k3, k4, dt, lo, hi):
    """One RK4 step of every lane (``_rk4_step``), then the stops (``_stops``)."""
    h = 0.5 * dt
    for i in range(6):  # stage 1 at x itself (not x + 0·k: that would turn -0.0 into 0.0)
        for j in range(LANES):
            a[(_STAGE + i) * LANES + j] = x[i * LANES + j]
    _lanes_slope(a, k1)
    _lanes_stage_state(a, x, k1, h)
    _lanes_slope(a, k2)
    _lanes_stage_state(a, x, k2, h)
    _lanes_slope(a, k3)
    _lanes_stage_state(a, x, k3, dt)
    _lanes_slope(a, k4)
    w = dt / 6.0
    for i in range(6):
        for j in range(LANES):
            x[i * LANES + j] = x[i * LANES + j] + w * (
                k1[i * LANES + j] + 2.0 * k2[i * LANES + j] + 2.0 * k3[i * LANES + j] + k4[i * LANES + j]
            )
    for i in range(3):
        for j in range(LANES):
            if x[i * LANES + j] < lo[i * LANES + j]:
                x[i * LANES + j] = lo[i * LANES + j]
                if x[(i + 3) * LANES + j] < 0.0:
                    x[(i + 3) * LANES + j] = 0.0
            elif x[i * LANES + j] > hi[i * LANES + j]:
                x[i * LANES + j] = hi[i * LANES + j]
                if x[(i + 3) * LANES + j] > 0.0:
                    x[(i + 3) * LANES + j] = 0.0


# Below this many rows a block is stepped row by row: all LANES lanes cost about as much as
# 13 helicopters on the scalar kernel (0.11 against 0.55 µs per rig and step), so padding a
# lone tab of the lab or a single Gymnasium env to a full block would make it slower.
_LANES_FROM = 13


def _rk4_rows(P, X, U, FR, dt, n_steps, LO, HI):
    """``n_steps`` RK4 steps of each of n helicopters, in place on X (n, 6): each block of
    LANES rows copied into its lanes, stepped, copied back (a short last block is padded
    with copies of its first row, stepped and dropped; one of fewer than _LANES_FROM rows
    goes row by row through the scalar kernel, which gives the same bits)."""
    n = X.shape[0]
    n_par = P.shape[1]
    for b in numba.prange((n + LANES - 1) // LANES):
        first = b * LANES
        m = min(LANES, n - first)
        if m < _LANES_FROM:
            for r in range(first, first + m):
                for _ in range(n_steps):
                    _rk4_step(P[r], X[r], U[r], FR[r], dt, LO[r], HI[r])
            continue
        a = np.zeros(_ROWS * LANES)
        x = np.empty(6 * LANES)
        k1, k2, k3, k4 = np.empty(6 * LANES), np.empty(6 * LANES), np.empty(6 * LANES), np.empty(6 * LANES)
        lo = np.empty(3 * LANES)
        hi = np.empty(3 * LANES)
        for j in range(LANES):
            r = first + (j if j < m else 0)
            for i in range(n_par):
                a[i * LANES + j] = P[r, i]
            a[_U * LANES + j] = U[r, 0]
            a[(_U + 1) * LANES + j] = U[r, 1]
            for i in range(3):
                a[(_FR + i) * LANES + j] = FR[r, i]
                lo[i * LANES + j] = LO[r, i]
                hi[i * LANES + j] = HI[r, i]
            for i in range(6):
                x[i * LANES + j] = X[r, i]
        for _ in range(n_steps):
            _lanes_step(a, x, k1, k2, k3, k4, dt, lo, hi)
        for j in range(m):
            for i in range(6):
                X[first + j, i] = x[i * LANES + j]


rk4_batch_serial = _jit(_serial_twin(_rk4_rows))
rk4_batch = _pjit(_rk4_rows)

# Before the first call loads any of them from disk (see _numba_cache for why).
_numba_cache.forget_if_stale(
    [v for v in list(globals().values()) if isinstance(v, numba.core.registry.CPUDispatcher)],
    stamp="uotcs_kernels",
    extra=f"fastmath={_FASTMATH}",
)
