"""Instant runs: wall time of ``run_test`` for 60 s of simulated time (the design studio, issue 15).

The 60 s ``verification`` test (five setpoint changes and a torque pulse on the hooked
path; 30 000 RK4 steps, 6 000 controller samples), per controller kind, on the paper's
rig and on the bench (rotor lag: the plant is stepped every 2 ms). Prints the median of
``--repeats`` runs after one warm-up, the load average before and after (the machine is
shared, and a busy one is slower), and the target: 60 s in at most 0.2 s.

Run: ``python benchmarks/bench_studio.py [--repeats N] [--kinds flc,pid,lqr]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from uotcs_core.experiments.studio.run import run_test

TARGET_S = 0.2


def median_time(kind: str, plant: str, repeats: int) -> tuple[float, float, float, float]:
    """Medians of the whole run_test's wall time, of its simulation alone and of its CPU
    time, and the best wall time (the least disturbed run on a shared machine) [s]."""
    run_test("verification", kind, plant=plant)  # warm-up: numba's cache, the LQR's designs
    walls, sims, cpus = [], [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run = run_test("verification", kind, plant=plant)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        sims.append(run.elapsed_s)
    return statistics.median(walls), statistics.median(sims), statistics.median(cpus), min(walls)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed runs per case (default 7)")
    parser.add_argument("--kinds", default="flc,pid,lqr,flc-linear,pid2dof", help="controller kinds, comma-separated")
    args = parser.parse_args(argv)
    print(f"cores: {os.cpu_count()}, load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"run_test('verification', KIND): 60 s simulated, median of {args.repeats} (target <= {TARGET_S:g} s)")
    for plant in ("paper", "bench"):
        for kind in args.kinds.split(","):
            wall, sim, cpu, best = median_time(kind, plant, args.repeats)
            verdict = "ok" if wall <= TARGET_S else "over"
            print(
                f"  {plant:5s} {kind:10s} {wall:6.3f} s per 60 s ({60 / wall:5.0f}x real time; simulation "
                f"{sim:.3f} s, metrics and specs {wall - sim:.3f} s; CPU {cpu:.3f} s; best {best:.3f} s) {verdict}"
            )
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())} (1, 5, 15 min)")


if __name__ == "__main__":
    main()
