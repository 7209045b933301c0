"""Core speed: accelerations per second (one helicopter, a batch of 10,000) and the
real-time factor of a 20 s open-loop run at dt = 2 ms.

    python benchmarks/bench_core.py

Targets (issue 2): a 20 s run in <= 0.1 s; >= 5 million helicopter-accelerations per
second in a batch on a 2-core machine. Prints medians of repeated timings.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from uotcs_core import Params
from uotcs_core.model import dynamics
from uotcs_core.simulation import simulate, step_batch


def _median_time(fn, repeats=7):
    fn()  # warm-up (compiles / loads the numba cache)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    params = Params()
    rng = np.random.default_rng(0)
    q1, qd1, u1 = np.array([0.1, -0.3, 0.2]), np.array([0.1, 0.2, -0.1]), np.array([0.05, 0.06])
    n_single = 2000
    t = _median_time(lambda: [dynamics.accelerations(params, q1, qd1, u1) for _ in range(n_single)], 3)
    print(
        f"accelerations(), one helicopter per call: {t / n_single * 1e6:8.2f} us/call "
        f"({n_single / t:,.0f} /s, public checked API)"
    )

    n = 10_000
    Q = rng.uniform(-1, 1, (n, 3))
    QD = rng.uniform(-1, 1, (n, 3))
    U = rng.uniform(0, 0.2, (n, 2))
    t = _median_time(lambda: dynamics.accelerations(params, Q, QD, U))
    print(f"accelerations(), batch of {n:,}:           {n / t / 1e6:8.2f} million helicopter-accelerations/s")

    from uotcs_core.model import _kernels

    P = np.ascontiguousarray(np.broadcast_to(params.as_array(), (n, len(params.as_array()))))
    FR, out = np.zeros((n, 3)), np.empty((n, 3))
    t = _median_time(lambda: _kernels.accel_rows_serial(P, Q, QD, U, FR, out))
    print(f"  of which the compiled kernel on one core: {n / t / 1e6:8.2f} million/s (parallel above: both cores)")

    X = np.column_stack([Q, QD])
    steps = 20
    t = _median_time(lambda: step_batch(params, X, U, n_steps=steps))
    print(
        f"step_batch RK4, batch of {n:,} x {steps} steps: {4 * n * steps / t / 1e6:8.2f} million "
        f"helicopter-accelerations/s ({n * steps / t / 1e6:.2f} million RK4 steps/s)"
    )

    # The lane kernel (blocks of LANES rigs side by side) on one core and on both; per rig and
    # 5 RK4 steps, what one Gymnasium env step at the default 10 ms period costs.
    n_gym = 1024
    Pg, Xg, Ug = P[:n_gym].copy(), X[:n_gym].copy(), U[:n_gym].copy()
    FRg, LO, HI = np.zeros((n_gym, 3)), np.full((n_gym, 3), -np.inf), np.full((n_gym, 3), np.inf)
    for name, kernel in (("one core", _kernels.rk4_batch_serial), ("both cores", _kernels.rk4_batch)):
        t = _median_time(lambda: kernel(Pg, Xg, Ug, FRg, 0.002, 5, LO, HI), 21)
        print(f"batch RK4 kernel, {n_gym} rigs x 5 steps, {name}: {t / n_gym * 1e6:6.3f} us per rig")

    x0 = [0.0, -0.5, 0.2, 0.0, 0.0, 0.0]
    t = _median_time(lambda: simulate(params, x0, 20.0, inputs=(0.05, 0.06)))
    print(f"20 s open-loop run, constant thrust:        {t * 1e3:8.2f} ms (real-time factor {20.0 / t:,.0f}x)")
    t = _median_time(
        lambda: simulate(params, x0, 20.0, inputs=lambda s: (0.05 + 0.01 * np.sin(s), 0.06), input_period=0.01)
    )
    print(f"20 s open-loop run, thrust sampled at 100 Hz: {t * 1e3:6.2f} ms (real-time factor {20.0 / t:,.0f}x)")


if __name__ == "__main__":
    main()
