"""Lesson parsing time against schedule length (issue 12: linear, 50k entries < 1 s).

    python benchmarks/bench_lessons.py

Prints the median of 3 parses per size and the load average.
"""

from __future__ import annotations

import os
import statistics
import time

from uotcs_core.experiments.lessons import parse_lesson


def lesson(n: int) -> str:
    sched = "".join(f"[[schedule]]\nt_s = {i * 0.01:.2f}\nelevation_deg = {(i % 20) - 10}\n" for i in range(n))
    return f'title = "long"\nduration_s = {n * 0.01 + 1:.1f}\n' + sched


def main() -> None:
    print(f"load average {os.getloadavg()[0]:.2f}")
    for n in (2_000, 8_000, 16_000, 50_000):
        text, times = lesson(n), []
        for _ in range(3):
            t0 = time.perf_counter()
            parse_lesson(text, "<lesson>", "x")
            times.append(time.perf_counter() - t0)
        print(
            f"{n:>6} schedule entries ({len(text) / 1e6:.1f} MB): {statistics.median(times):.2f} s "
            f"(min {min(times):.2f}, max {max(times):.2f})"
        )


if __name__ == "__main__":
    main()
