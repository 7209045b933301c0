"""Speed of uotcs_core.control.fuzzy.RuleBase.evaluate: one scalar call and a batch of 1e6 points.

Targets (issue): one evaluation <= 20 us including Python call overhead, and >= 1e6
evaluations per second in a batch. Run: ``python benchmarks/bench_fuzzy.py``.
"""

import time

import numpy as np

from uotcs_core.control.fuzzy import ELEVATION_CENTERS, MACVICAR_WHELAN, PAPER_TABLE, PITCH_CENTERS, RuleBase

SINGLE_CALLS = 20_000
BATCH = 1_000_000
REPEATS = 5


def bench(name: str, rb: RuleBase, rng: np.random.Generator) -> None:
    e, de = rng.uniform(-1.2, 1.2, (2, BATCH))
    rb.evaluate(0.1, 0.2)  # compile (or load the numba cache) outside the timing
    rb.evaluate(e[:10], de[:10])

    points = [(float(a), float(b)) for a, b in zip(e[:SINGLE_CALLS], de[:SINGLE_CALLS])]
    times = np.empty(SINGLE_CALLS)
    for n, (a, b) in enumerate(points):
        t0 = time.perf_counter_ns()
        rb.evaluate(a, b)
        times[n] = time.perf_counter_ns() - t0

    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        rb.evaluate(e, de)
        best = min(best, time.perf_counter() - t0)

    print(
        f"{name:18s} single: median {np.median(times) / 1e3:6.2f} us "
        f"(p99 {np.percentile(times, 99) / 1e3:6.2f} us)   "
        f"batch 1e6: {BATCH / best / 1e6:6.2f} M evaluations/s ({best * 1e3:.1f} ms)"
    )


def main() -> None:
    rng = np.random.default_rng(0)
    for name, table, centers in [
        ("MVW / elevation", MACVICAR_WHELAN, ELEVATION_CENTERS),
        ("MVW / pitch", MACVICAR_WHELAN, PITCH_CENTERS),
        ("paper / elevation", PAPER_TABLE, ELEVATION_CENTERS),
        ("paper / pitch", PAPER_TABLE, PITCH_CENTERS),
    ]:
        bench(name, RuleBase(table, centers), rng)


if __name__ == "__main__":
    main()
