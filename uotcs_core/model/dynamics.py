"""Equations of motion D(q) q̈ + C(q, q̇) q̇ + g(q) = τ of the UOTCS helicopter (paper eq. 3).

The terms come from ``_generated_dynamics`` (derived symbolically from the DH table by
``uotcs_core.derivation``); this module is the checked public face. Every function
accepts leading batch axes: ``q`` of shape (..., 3), ``u`` of shape (..., 2).
``params`` is a ``Params`` or an array of parameter rows (..., n_params) in
``PARAM_NAMES`` order (``Params.as_array()``), e.g. for Monte Carlo studies.

Units: q [rad], q̇ [rad/s], u = (Ff, Fb) [N], torques [N m], D [kg m²], energy [J].
``friction`` is the optional viscous joint friction (b_travel, b_elevation, b_pitch)
[N m s/rad]; the paper's model has none (default 0).
"""

from __future__ import annotations

import numba
import numpy as np

from . import _generated_dynamics as gen
from . import _kernels
from .params import PARAM_NAMES, Params

__all__ = [
    "mass_matrix",
    "coriolis",
    "gravity",
    "thrust_matrix",
    "generalized_forces",
    "accelerations",
    "energy",
    "kinetic_energy",
    "potential_energy",
    "param_rows",
]

N_PARAMS = len(PARAM_NAMES)


def param_rows(params, batch_shape=()) -> np.ndarray:
    """Parameters as float rows broadcast to ``batch_shape + (n_params,)``."""
    if isinstance(params, Params):
        rows = params.as_array()
    else:
        rows = np.asarray(params, dtype=float)
        if rows.shape[-1:] != (N_PARAMS,):
            raise ValueError(
                f"params must be a Params or rows of {N_PARAMS} values {PARAM_NAMES}, got shape {rows.shape}"
            )
    return np.broadcast_to(rows, tuple(batch_shape) + (N_PARAMS,))


def _dtype(*values):
    """float64, or complex128 when any input is complex (complex-step differentiation)."""
    return np.result_type(*(np.asarray(v).dtype for v in values), np.float64)


def _vector(name, value, size, dtype=float):
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim == 0 or arr.shape[-1] != size:
        raise ValueError(f"{name} must have a last axis of length {size}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist() if arr.size <= 12 else 'non-finite values'}")
    return arr


def _friction(friction, shape):
    if friction is None:
        return np.zeros(shape + (3,))
    fr = _vector("friction", friction, 3)
    if np.any(fr < 0):
        raise ValueError(f"friction coefficients must be >= 0 N m s/rad, got {fr.tolist()}")
    return np.broadcast_to(fr, shape + (3,))


def _columns(params, *arrays):
    """Broadcast the arrays' batch shapes; return (batch_shape, p (n_params, ...), arrays...)."""
    shape = np.broadcast_shapes(*(a.shape[:-1] for a in arrays))
    p = param_rows(params, shape)
    return shape, np.moveaxis(p, -1, 0), [np.broadcast_to(a, shape + a.shape[-1:]) for a in arrays]


def _stack(values, shape, dtype=float):
    return np.stack([np.broadcast_to(np.asarray(v, dtype=dtype), shape) for v in values], axis=-1)


def mass_matrix(params, q) -> np.ndarray:
    """Inertia matrix D(q), shape (..., 3, 3), symmetric positive definite."""
    q = _vector("q", q, 3, dtype=_dtype(q))
    shape, p, (q,) = _columns(params, q)
    d = _stack(gen.mass_matrix_upper(p, q[..., 0], q[..., 1], q[..., 2]), shape, q.dtype)
    idx = ((0, 1, 2), (1, 3, 4), (2, 4, 5))
    return np.stack([d[..., list(row)] for row in idx], axis=-2)


def coriolis(params, q, qd) -> np.ndarray:
    """Coriolis and centripetal torques C(q, q̇) q̇ [N m], shape (..., 3)."""
    dtype = _dtype(q, qd)
    q, qd = _vector("q", q, 3, dtype), _vector("qd", qd, 3, dtype)
    shape, p, (q, qd) = _columns(params, q, qd)
    return _stack(gen.coriolis_vector(p, *np.moveaxis(q, -1, 0), *np.moveaxis(qd, -1, 0)), shape, dtype)


def gravity(params, q) -> np.ndarray:
    """Gravity torques g(q) = ∂V/∂q [N m], shape (..., 3)."""
    q = _vector("q", q, 3, _dtype(q))
    shape, p, (q,) = _columns(params, q)
    return _stack(gen.gravity_vector(p, *np.moveaxis(q, -1, 0)), shape, q.dtype)


def thrust_matrix(params, q) -> np.ndarray:
    """B(q) with τ = B(q) u for u = (Ff, Fb); shape (..., 3, 2) [m]."""
    q = _vector("q", q, 3, _dtype(q))
    shape, p, (q,) = _columns(params, q)
    b = _stack(gen.thrust_matrix(p, *np.moveaxis(q, -1, 0)), shape, q.dtype)
    return b.reshape(shape + (3, 2))


def generalized_forces(params, q, u) -> np.ndarray:
    """τ = Jᵀ F of the two rotor thrusts (paper eqs. 5-7) [N m], shape (..., 3)."""
    u = _vector("u", u, 2, _dtype(u))
    return np.einsum("...ij,...j->...i", thrust_matrix(params, q), u)


def accelerations(params, q, qd, u, friction=None) -> np.ndarray:
    """Joint accelerations q̈ [rad/s²], shape (..., 3).

    Real inputs run through the compiled kernel; complex inputs (complex-step
    differentiation in ``linearization``) through the numpy path.
    """
    dtype = _dtype(q, qd, u)
    q, qd, u = _vector("q", q, 3, dtype), _vector("qd", qd, 3, dtype), _vector("u", u, 2, dtype)
    shape = np.broadcast_shapes(q.shape[:-1], qd.shape[:-1], u.shape[:-1])
    fr = _friction(friction, shape)
    if shape == () and isinstance(params, Params) and dtype == np.float64:
        # One helicopter: skip the batch plumbing (most of the cost of a single call).
        return np.array(_kernels.accel(params.as_array(), *q, *qd, u[0], u[1], fr))
    if np.issubdtype(dtype, np.complexfloating):
        return _accelerations_numpy(params, q, qd, u, fr)
    n = int(np.prod(shape, dtype=int))
    flat = [
        np.ascontiguousarray(np.broadcast_to(a, shape + a.shape[-1:]).reshape(n, -1))
        for a in (param_rows(params, shape), q, qd, u, fr)
    ]
    out = np.empty((n, 3))
    if n >= _kernels.PARALLEL_MIN:
        with numba.parallel_chunksize(_kernels.PARALLEL_CHUNK):  # see simulation.step_batch
            _kernels.accel_rows_parallel(*flat, out)
    else:
        _kernels.accel_rows_serial(*flat, out)
    return out.reshape(shape + (3,))


def _accelerations_numpy(params, q, qd, u, fr):
    D = mass_matrix(params, q)
    rhs = generalized_forces(params, q, u) - coriolis(params, q, qd) - gravity(params, q) - fr * qd
    return np.linalg.solve(D, rhs[..., None])[..., 0]


def kinetic_energy(params, q, qd) -> np.ndarray:
    """½ q̇ᵀ D(q) q̇ [J]."""
    qd = _vector("qd", qd, 3, _dtype(qd))
    return 0.5 * np.einsum("...i,...ij,...j->...", qd, mass_matrix(params, q), qd)


def potential_energy(params, q) -> np.ndarray:
    """Σ m g z [J], zero when every body is at the elevation pivot's height."""
    q = _vector("q", q, 3, _dtype(q))
    shape, p, (q,) = _columns(params, q)
    return np.broadcast_to(gen.potential_energy(p, *np.moveaxis(q, -1, 0))[0], shape).copy()


def energy(params, q, qd) -> np.ndarray:
    """Total mechanical energy [J]; conserved with zero thrust and no friction."""
    return kinetic_energy(params, q, qd) + potential_energy(params, q)
