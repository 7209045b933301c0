"""The derived model against independent computations from ``frames`` and SPEC §2."""

import numpy as np
import pytest

from uotcs_core import Params
from uotcs_core.model import dynamics as dyn
from uotcs_core.model.kinematics import BODIES, THRUSTS, frames
from uotcs_core.simulation import simulate

P = Params()
MODELS = {"first": P, "second": P.second_model()}
H = 1e-6


def _random_q(rng, n):
    return np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.2, 1.2, n), rng.uniform(-1.2, 1.2, n)])


def _fd_jacobians(params, q, frame):
    """Jv and Jω of ``frame`` by central differences of frames()."""
    Jv = np.zeros((3, 3))
    Jw = np.zeros((3, 3))
    R0 = frames(params, q)[frame][:3, :3]
    for i in range(3):
        dq = np.zeros(3)
        dq[i] = H
        Tp, Tm = frames(params, q + dq)[frame], frames(params, q - dq)[frame]
        Jv[:, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * H)
        W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * H) @ R0.T
        Jw[:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    return Jv, Jw, R0


def _potential_from_frames(params, q):
    return sum(getattr(params, b.mass) * params.g * frames(params, q)[b.frame][2, 3] for b in BODIES)


@pytest.mark.parametrize("model", MODELS)
def test_mass_matrix_symmetric_positive_definite(model):
    rng = np.random.default_rng(0)
    D = dyn.mass_matrix(MODELS[model], _random_q(rng, 500))
    np.testing.assert_allclose(D, np.swapaxes(D, -1, -2), atol=1e-15)
    assert np.all(np.linalg.eigvalsh(D) > 0)


@pytest.mark.parametrize("model", MODELS)
def test_mass_matrix_equals_sum_over_bodies_from_frames(model):
    params = MODELS[model]
    rng = np.random.default_rng(1)
    for q in _random_q(rng, 8):
        D = np.zeros((3, 3))
        for body in BODIES:
            Jv, Jw, R = _fd_jacobians(params, q, body.frame)
            inertia = np.diag([getattr(params, n) for n in body.inertia])
            D += getattr(params, body.mass) * Jv.T @ Jv + Jw.T @ R @ inertia @ R.T @ Jw
        np.testing.assert_allclose(dyn.mass_matrix(params, q), D, rtol=1e-7, atol=1e-10)


def test_gravity_is_gradient_of_potential_from_frames():
    """g(q) = ∂V/∂q, i.e. the generalised gravity force is −∂V/∂q = −g(q)."""
    rng = np.random.default_rng(2)
    for q in _random_q(rng, 8):
        grad = [
            (_potential_from_frames(P, q + H * e) - _potential_from_frames(P, q - H * e)) / (2 * H) for e in np.eye(3)
        ]
        np.testing.assert_allclose(dyn.gravity(P, q), grad, atol=1e-8)
        assert dyn.potential_energy(P, q) == pytest.approx(_potential_from_frames(P, q), abs=1e-12)


def test_thrust_is_jacobian_transpose_of_rotor_forces_from_frames():
    rng = np.random.default_rng(3)
    for q in _random_q(rng, 8):
        u = rng.uniform(0, 1, 2)
        tau = np.zeros(3)
        for (_, frame), F in zip(THRUSTS, u):
            Jv, _, R = _fd_jacobians(P, q, frame)
            tau += Jv.T @ (R @ np.array([0.0, 0.0, F]))
        np.testing.assert_allclose(dyn.generalized_forces(P, q, u), tau, atol=1e-8)


@pytest.mark.parametrize("model", MODELS)
def test_gravity_and_thrust_match_spec_closed_forms(model):
    p = MODELS[model]
    rng = np.random.default_rng(4)
    q = _random_q(rng, 200)
    u = rng.uniform(0, 1, (200, 2))
    lam, eps, th = q.T
    Ff, Fb = u.T
    M = 2 * p.mp + p.mh
    g_eps = p.g * (
        M * (p.Laf * np.cos(eps) + p.h * np.sin(eps) * np.cos(th))
        + p.ma * p.Lc * np.cos(eps)
        - p.mc * p.Lw * np.cos(eps)
    )
    g_th = p.g * p.h * M * np.cos(eps) * np.sin(th)
    np.testing.assert_allclose(dyn.gravity(p, q), np.column_stack([0 * lam, g_eps, g_th]), atol=1e-13)
    Q_lam = -p.Laf * np.cos(eps) * np.sin(th) * (Ff + Fb) + p.Lh * np.sin(eps) * (Fb - Ff)
    Q_eps = p.Laf * (Ff + Fb) * np.cos(th)
    Q_th = p.Lh * (Fb - Ff)
    np.testing.assert_allclose(dyn.generalized_forces(p, q, u), np.column_stack([Q_lam, Q_eps, Q_th]), atol=1e-13)


def test_coriolis_equals_lagrangian_identity():
    """C(q,q̇)q̇ = Ḋ q̇ − ½ ∂(q̇ᵀ D q̇)/∂q, with derivatives of D by finite differences."""
    rng = np.random.default_rng(5)
    for q in _random_q(rng, 8):
        qd = rng.uniform(-2, 2, 3)
        dD = [(dyn.mass_matrix(P, q + H * e) - dyn.mass_matrix(P, q - H * e)) / (2 * H) for e in np.eye(3)]
        Ddot = sum(dDi * qdi for dDi, qdi in zip(dD, qd))
        expected = Ddot @ qd - 0.5 * np.array([qd @ dDi @ qd for dDi in dD])
        np.testing.assert_allclose(dyn.coriolis(P, q, qd), expected, atol=1e-8)


def test_coriolis_is_quadratic_and_passive():
    q, qd = np.array([0.2, -0.4, 0.3]), np.array([0.5, -1.0, 2.0])
    np.testing.assert_allclose(dyn.coriolis(P, q, 3 * qd), 9 * dyn.coriolis(P, q, qd), rtol=1e-12)
    np.testing.assert_allclose(dyn.coriolis(P, q, np.zeros(3)), 0, atol=0)


def _energy_drift(p, dt, x0=(0.3, -0.6, 0.5, 0.4, 0.3, -1.0)):
    traj = simulate(p, x0, 60.0, dt=dt)
    E = dyn.energy(p, traj.x[:, :3], traj.x[:, 3:])
    kinetic_scale = np.max(dyn.kinetic_energy(p, traj.x[:, :3], traj.x[:, 3:]))
    assert np.ptp(traj.x[:, 1]) > 0.1  # it really moved
    return np.max(np.abs(E - E[0])) / max(abs(E[0]), kinetic_scale)


def test_energy_conserved_60s_without_thrust_or_friction():
    assert _energy_drift(P, dt=0.002) < 1e-6


def test_energy_drift_of_second_model_shrinks_like_rk4():
    """The lighter second model pitches faster; its drift must fall as dt⁴ (and so is a
    time-step error, not a modelling one)."""
    p = P.second_model()
    coarse, fine = _energy_drift(p, 0.002), _energy_drift(p, 0.001)
    assert fine < 1e-6
    assert 8 < coarse / fine < 40  # dt⁴ = 16, give or take the phase of the error


def test_friction_dissipates_energy():
    x0 = [0.3, -0.6, 0.5, 0.4, 0.3, -1.0]
    traj = simulate(P, x0, 10.0, friction=(0.01, 0.01, 0.01))
    E = dyn.energy(P, traj.x[:, :3], traj.x[:, 3:])
    assert np.all(np.diff(E) <= 1e-12) and E[-1] < E[0] - 1e-3


def test_batch_axes_match_single_calls_and_numpy_path():
    rng = np.random.default_rng(6)
    q = rng.uniform(-1, 1, (4, 5, 3))
    qd = rng.uniform(-1, 1, (4, 5, 3))
    u = rng.uniform(0, 0.3, (5, 2))  # broadcast over the first axis
    a = dyn.accelerations(P, q, qd, u)
    assert a.shape == (4, 5, 3)
    for i in range(4):
        for j in range(5):
            np.testing.assert_allclose(a[i, j], dyn.accelerations(P, q[i, j], qd[i, j], u[j]), rtol=1e-13)
    fr = np.zeros((4, 5, 3))
    np.testing.assert_allclose(
        a, dyn._accelerations_numpy(P, q, qd, np.broadcast_to(u, (4, 5, 2)), fr), rtol=1e-10, atol=1e-12
    )
    # many parameter sets at once (Monte Carlo)
    rows = np.stack([P.as_array(), P.second_model().as_array()])
    a2 = dyn.accelerations(rows, q[0, :2], qd[0, :2], u[:2])
    np.testing.assert_allclose(a2[1], dyn.accelerations(P.second_model(), q[0, 1], qd[0, 1], u[1]))


def test_equation_of_motion_residual_is_zero():
    rng = np.random.default_rng(7)
    q, qd, u = rng.uniform(-1, 1, (20, 3)), rng.uniform(-1, 1, (20, 3)), rng.uniform(0, 0.5, (20, 2))
    qdd = dyn.accelerations(P, q, qd, u)
    lhs = np.einsum("nij,nj->ni", dyn.mass_matrix(P, q), qdd) + dyn.coriolis(P, q, qd) + dyn.gravity(P, q)
    np.testing.assert_allclose(lhs, dyn.generalized_forces(P, q, u), atol=1e-12)


def test_bad_inputs():
    with pytest.raises(ValueError, match="q must have a last axis of length 3"):
        dyn.accelerations(P, [0, 0], [0, 0, 0], [0, 0])
    with pytest.raises(ValueError, match="u must be finite"):
        dyn.accelerations(P, [0, 0, 0], [0, 0, 0], [np.nan, 0])
    with pytest.raises(ValueError, match="friction coefficients must be >= 0"):
        dyn.accelerations(P, [0, 0, 0], [0, 0, 0], [0, 0], friction=[-1, 0, 0])
    with pytest.raises(ValueError, match="params must be a Params or rows of 20"):
        dyn.accelerations(np.ones(3), [0, 0, 0], [0, 0, 0], [0, 0])
