"""How long ``uotcs-lab`` takes to say each of its start-up lines, warm and cold.

    python benchmarks/bench_startup.py [--repeats 3]

Starts the real command on a free loopback port and times (wall clock, from the
process start) its first line, "preparing …" if it comes, and "ready" (printed only once
the page is served). "cold" runs with an empty numba cache (``NUMBA_CACHE_DIR`` in a
fresh temporary folder), as on a first start; "warm" with the user's cache. The tests
check what is printed, never how fast: the numbers belong here.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time


def _run(env: dict) -> dict[str, float]:
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "uotcs_lab.main", "--port", "0"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    times = {}
    try:
        for line in proc.stdout:
            now = time.perf_counter() - t0
            if "starting" in line:
                times["first line"] = now
            elif "preparing" in line:
                times["preparing"] = now
            elif "ready" in line:
                times["ready"] = now
                break
    finally:
        proc.terminate()
        proc.wait(10)
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    repeats = p.parse_args().repeats
    for kind in ("cold", "warm"):
        runs = []
        for _ in range(repeats):
            env = dict(os.environ)
            with tempfile.TemporaryDirectory(prefix="uotcs-numba-") as cache:
                if kind == "cold":
                    env["NUMBA_CACHE_DIR"] = cache
                runs.append(_run(env))
        for what in ("first line", "preparing", "ready"):
            values = [r[what] for r in runs if what in r]
            if values:
                print(
                    f"{kind:5s} {what:11s} median {statistics.median(values):5.2f} s ({len(values)}/{len(runs)} runs)"
                )


if __name__ == "__main__":
    main()
