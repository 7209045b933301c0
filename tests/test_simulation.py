import csv
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uotcs_core import Params
from uotcs_core.model.dynamics import accelerations
from uotcs_core.simulation import CSV_COLUMNS, Saturation, SimulationDiverged, Stops, simulate, step_batch

P = Params()
X0 = [0.0, -0.3, 0.2, 0.1, 0.2, -0.3]


def _open_loop_u(t):
    return (0.05 + 0.02 * math.sin(1.3 * t), 0.06 + 0.02 * math.cos(0.7 * t))


def test_rk4_matches_dop853_on_an_open_loop_run():
    # piecewise-constant thrust held over 10 ms so both integrators see the same input;
    # 6 s cover a full elevation swing (the ptp check below), which is what the check needs
    traj = simulate(P, X0, 6.0, inputs=_open_loop_u, input_period=0.01)

    def held(t):
        return _open_loop_u(math.floor(t / 0.01 + 1e-9) * 0.01)

    def rhs(t, x):
        return np.concatenate([x[3:], accelerations(P, x[:3], x[3:], held(t))])

    # integrate segment by segment so DOP853 never steps across an input jump
    x = np.array(X0, float)
    ref = [x.copy()]
    for k in range(600):
        sol = solve_ivp(rhs, (k * 0.01, (k + 1) * 0.01), x, method="DOP853", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        ref.append(x.copy())
    ref = np.array(ref)
    ours = traj.x[::5]
    assert np.max(np.abs(ours[:, :3] - ref[:, :3])) < 1e-6
    assert np.ptp(ref[:, 1]) > 0.1


def test_deterministic():
    a = simulate(P, X0, 5.0, inputs=_open_loop_u)
    b = simulate(P, X0, 5.0, inputs=_open_loop_u)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)


class _Recorder:
    """A controller that asks for a large thrust and records when it is sampled."""

    def __init__(self, period):
        self.period = period
        self.times = []

    def reset(self):
        self.times.clear()

    def update(self, t, x, ref):
        self.times.append(t)
        return (5.0, -1.0) if len(self.times) % 2 else (0.1, 0.2)


def test_controller_zero_order_hold_and_saturation():
    ctrl = _Recorder(period=0.01)
    traj = simulate(P, [0, -0.5, 0], 1.0, controller=ctrl, saturation=Saturation(f_max=0.3))
    np.testing.assert_allclose(ctrl.times, np.arange(100) * 0.01, atol=1e-12)
    # held for 5 RK4 steps each, clipped to [0, 0.3]
    assert np.all(traj.u[:5] == [0.3, 0.0]) and np.all(traj.u[5:10] == [0.1, 0.2])
    assert np.all(traj.u_cmd[:5] == [5.0, -1.0])
    unsat = simulate(P, [0, -0.5, 0], 1.0, controller=ctrl, saturation=Saturation(enabled=False))
    assert np.all(unsat.u[:5] == [5.0, -1.0])


def test_period_must_be_multiple_of_dt():
    with pytest.raises(ValueError, match="whole multiple of dt"):
        simulate(P, X0, 1.0, controller=_Recorder(0.003))


def test_stops_hold_the_beam():
    stops = Stops(elevation=(math.radians(-35), math.radians(35)))
    traj = simulate(P, [0, math.radians(-34), 0], 5.0, stops=stops)  # rests at −15°: rises, no stop
    assert traj.x[:, 1].min() >= math.radians(-35) - 1e-15
    heavy = simulate(P, [0, 0, 0], 5.0, inputs=(2.0, 2.0), stops=stops)  # big thrust: hits the top stop
    assert heavy.x[-1, 1] == pytest.approx(math.radians(35)) and heavy.x[-1, 4] == 0.0
    free = simulate(P, [0, 0, 0], 5.0, inputs=(2.0, 2.0))
    assert free.x[-1, 1] > math.radians(40)


def test_divergence_names_time_and_state():
    class Wild:
        period = 0.01

        def reset(self):
            pass

        def update(self, t, x, ref):
            return (1e300 * (t > 0.5), 0.0)

    with pytest.raises(SimulationDiverged, match=r"diverged at t = 0\.5\d\d s: state travel=.*elevation="):
        simulate(P, X0, 2.0, controller=Wild(), saturation=Saturation(enabled=False))


def test_csv_has_spec_columns_in_degrees(tmp_path):
    traj = simulate(P, X0, 1.0, reference=(0.0, 0.1, 0.0))
    path = traj.to_csv(tmp_path / "run.csv")
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(CSV_COLUMNS)
    assert len(rows) == len(traj)
    assert float(rows[0]["elevation_deg"]) == pytest.approx(math.degrees(-0.3), abs=1e-6)
    assert float(rows[0]["elevation_ref_deg"]) == pytest.approx(math.degrees(0.1), abs=1e-6)
    with pytest.raises(KeyError, match="valid names"):
        traj.column("elev")


def test_step_batch_equals_simulate():
    x0 = np.array(X0)
    traj = simulate(P, x0, 0.2, inputs=(0.05, 0.07))
    X = step_batch(P, np.stack([x0, x0]), [[0.05, 0.07], [0.0, 0.0]], n_steps=100)
    # same RK4 step, compiled into two kernels (fast-math may round differently)
    np.testing.assert_allclose(X[0], traj.x[-1], rtol=1e-12, atol=1e-14)
    assert not np.allclose(X[1], traj.x[-1])


@pytest.mark.parametrize("n", [1, 5, 20, 63, 64, 65, 130])
def test_the_lane_kernel_is_the_scalar_kernel_bit_for_bit(n):
    """The batch kernel steps blocks of LANES helicopters side by side (vector instructions);
    each row must be what the one-helicopter kernel gives, to the last bit: rows of their own
    rigs, friction and thrust, both stops hit, a -0.0 angle, padded blocks (20, 63) and
    blocks short enough to go row by row (1, 5, and the tails of 65 and 130)."""
    from uotcs_core.model import _kernels

    rng = np.random.default_rng(n)
    p = np.asarray(Params().as_array(), float)
    Pn = p * rng.uniform(0.8, 1.2, (n, p.size))
    X = np.column_stack(
        [rng.uniform(-3, 3, n), rng.uniform(-0.6, 0.4, n), rng.uniform(-0.5, 0.5, n), rng.normal(0.0, 0.6, (n, 3))]
    )
    X[0, 2] = -0.0
    U = rng.uniform(0.0, 0.8, (n, 2))
    X[0, 1], X[0, 4], U[0] = -0.49, -2.0, 0.0  # falls onto the lower elevation stop and stays
    X[-1, 2], X[-1, 5], U[-1] = 0.69, 3.0, (0.8, 0.0)  # pitched up onto the upper pitch stop
    FR = rng.uniform(0.0, 0.02, (n, 3))
    LO, HI = np.tile([-np.inf, -0.5, -0.7], (n, 1)), np.tile([np.inf, 0.5, 0.7], (n, 1))
    want, paths = X.copy(), np.empty((n, 40, 6))
    for r in range(n):
        _kernels.rk4_record(Pn[r], want[r], U[r], FR[r], 0.002, LO[r], HI[r], paths[r])
    assert np.any(paths[0, :, 1] == -0.5) and (n == 1 or np.any(paths[-1, :, 2] == 0.7))  # the stops hit
    for kernel in (_kernels.rk4_batch_serial, _kernels.rk4_batch):
        got = X.copy()
        kernel(Pn, got, U, FR, 0.002, 40, LO, HI)
        assert np.array_equal(np.signbit(got), np.signbit(want))
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dt": 0.0}, "dt must be in"),
        ({"dt": 0.1}, "dt must be in"),
        ({"t_final": -1.0}, "t_final must be a positive"),
        ({"friction": (0, -1, 0)}, "friction must be"),
        ({"inputs": (1, 2, 3)}, "inputs must be 2 numbers"),
    ],
)
def test_bad_arguments(kwargs, match):
    args = {"t_final": 1.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        simulate(P, X0, **args)
    with pytest.raises(ValueError, match="x0 must be"):
        simulate(P, [0, 0], 1.0)
    with pytest.raises(ValueError, match="f_min < f_max"):
        Saturation(f_max=-1)


def test_step_batch_hands_the_kernels_writable_arrays_only():
    """A read-only input (``np.broadcast_to`` returns one) made numba compile a second,
    3.6x slower version of the batch kernel; step_batch copies such inputs."""
    from uotcs_core.model import _kernels
    from uotcs_core.simulation import step_batch

    for n in (4, 1024):  # the serial and the parallel kernel
        # Arrays already (n, 2) and (n, 3): broadcast_to gives read-only views of them, which
        # ascontiguousarray keeps as they are; and views that are read-only to begin with.
        for u, friction in (
            (np.full((n, 2), 0.2), np.full((n, 3), 0.001)),
            (np.broadcast_to(np.array([[0.2, 0.21]]), (n, 2)), np.zeros(3)),
        ):
            x = np.tile([0.0, -0.3, 0.0, 0.0, 0.0, 0.0], (n, 1))
            out = step_batch(Params(), x, u, n_steps=2, friction=friction)
            np.testing.assert_array_equal(
                out, step_batch(Params(), x, np.array(u), n_steps=2, friction=np.array(friction))
            )
    from numba.core.types import Array

    for kernel in (_kernels.rk4_batch, _kernels.rk4_batch_serial):
        for sig in kernel.signatures:
            assert all(a.mutable for a in sig if isinstance(a, Array)), sig


def test_step_batch_takes_stops_built_with_lists_too():
    # step_batch keeps each (stops, n)'s arrays between calls (a hashable Stops); one built
    # with lists is not hashable and is worked out afresh, with the same result
    x = np.tile([0.0, -0.45, 0.0, 0.0, -2.0, 0.0], (3, 1))
    want = step_batch(P, x, [0.0, 0.0], n_steps=20, stops=Stops(elevation=(-0.5, 0.5)))
    got = step_batch(P, x, [0.0, 0.0], n_steps=20, stops=Stops(elevation=[-0.5, 0.5]))
    np.testing.assert_array_equal(got, want)
    free = step_batch(P, x, [0.0, 0.0], n_steps=20)
    assert free[:, 1].min() < -0.5 <= want[:, 1].min()  # the stop acted
