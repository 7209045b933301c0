"""Candidate evaluations per second of ``fairfight.batch_closed_loop`` (the tuner's cost).

One evaluation = one 25 s fig. 11/13 manoeuvre (12 500 RK4 steps, 2 500 controller
samples) of one helicopter. Batches of 64 and 256 for the FLC and the PID, best of
``REPEATS`` (the machine is shared: the best run is the least disturbed one), with one
numba thread (the default) and with all of them. Also the scalar ``simulate`` for scale.

Run: ``python benchmarks/bench_fairfight.py``.
"""

import os
import time

import numba
import numpy as np

from uotcs_core.experiments import fairfight as ff
from uotcs_core.control import DEFAULT_FMAX, ControllerConfig, build_controller
from uotcs_core.model.dynamics import N_PARAMS
from uotcs_core.simulation import Saturation, simulate

REPEATS = 2


def rate(kind: str, n: int, threads: int) -> float:
    params, x0, ref, duration = ff.manoeuvre()
    rows = np.broadcast_to(params.as_array(), (n, N_PARAMS))
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        ff.batch_closed_loop(
            rows,
            ControllerConfig(kind, kind),
            x0,
            ref,
            duration,
            saturation=Saturation(f_max=DEFAULT_FMAX),
            threads=threads,
        )
        best = min(best, time.perf_counter() - t0)
    return n / best


def scalar_rate(kind: str) -> float:
    params, x0, ref, duration = ff.manoeuvre()
    sat = Saturation(f_max=DEFAULT_FMAX)
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        simulate(
            params,
            x0,
            duration,
            controller=build_controller(params, ControllerConfig(kind, kind), saturation=sat),
            reference=ref,
            saturation=sat,
        )
        best = min(best, time.perf_counter() - t0)
    return 1.0 / best


def main() -> None:
    ff.run_manoeuvre(ControllerConfig())  # compile / load the numba caches outside the timing
    print(
        f"{os.cpu_count()} CPUs, numba {numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads), "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    for kind in ("flc", "pid"):
        print(f"{kind}: scalar simulate {scalar_rate(kind):6.1f} evaluations/s")
        for n in (64, 256):
            for threads in (1, numba.config.NUMBA_NUM_THREADS):
                print(f"{kind}: batch {n:3d}, {threads} thread(s): {rate(kind, n, threads):6.1f} evaluations/s")


if __name__ == "__main__":
    main()
