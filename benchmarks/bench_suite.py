"""How long README's test command takes here, and where the machine's CPU goes meanwhile.

    python benchmarks/bench_suite.py              # one run of README's test command
    python benchmarks/bench_suite.py --runs 3     # three in a row: report the range
    python benchmarks/bench_suite.py -- -m "browser or timing" -p no:xdist   # other pytest args

For each run: the wall time, the whole machine's busy CPU over it (from /proc/stat, in
core-seconds and mean cores: on a 2-core machine a mean near 2 means the suite is bound by
CPU, not by how the tests are shared out), the part of it Chromium's processes took
(sampled from /proc twice a second, so a process living less than half a second is
missed), the load average before and after, and pytest's own summary line. Needs the
test extra installed (README's command installs it first; this runs only the pytest part).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

from bench_browser_cpu import chromium_processes  # the same reading of /proc

ROOT = Path(__file__).resolve().parents[1]
README_PYTEST = [sys.executable, "-m", "pytest", "-q", "-n", "2", "--dist", "loadgroup"]


def busy_ticks() -> int:
    """Jiffies the machine's CPUs were not idle (user, nice, system, irq, softirq, steal)."""
    fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    user, nice, system, idle, iowait, irq, softirq, steal = (int(v) for v in fields[:8])
    return user + nice + system + irq + softirq + steal


def _chromium_seconds() -> dict[int, float]:
    return {pid: cpu for pid, (_, cpu) in chromium_processes().items()}


def one_run(extra: list[str]) -> dict:
    tick = os.sysconf("SC_CLK_TCK")
    load0 = os.getloadavg()
    b0, t0 = busy_ticks(), time.monotonic()
    before = _chromium_seconds()  # Chromium already running is not the suite's
    seen: dict[int, float] = {}
    proc = subprocess.Popen(
        README_PYTEST + extra, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    lines: list[str] = []

    def sample() -> None:
        for pid, cpu in _chromium_seconds().items():
            seen[pid] = cpu - before.get(pid, 0.0)

    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    while proc.poll() is None:
        sample()
        time.sleep(0.5)
    reader.join()
    wall, busy = time.monotonic() - t0, (busy_ticks() - b0) / tick
    summary = next((ln.strip() for ln in reversed(lines) if re.search(r"\d+ (passed|failed)", ln)), "(no summary)")
    failed = [ln.rstrip() for ln in lines if ln.startswith(("FAILED ", "ERROR "))]
    return {
        "wall_s": wall,
        "busy_core_s": busy,
        "chromium_core_s": sum(seen.values()),
        "load_before": load0,
        "load_after": os.getloadavg(),
        "summary": summary,
        "code": proc.returncode,
        "failed": failed,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1, help="runs in a row (default 1)")
    ap.add_argument("pytest_args", nargs="*", help="after --: extra arguments for pytest")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs {args.runs}: allowed 1 or more")
    walls = []
    for i in range(args.runs):
        r = one_run(args.pytest_args)
        walls.append(r["wall_s"])
        print(
            f"run {i + 1}: {r['wall_s']:.1f} s wall ({int(r['wall_s'] // 60)}:{r['wall_s'] % 60:04.1f}), "
            f"machine busy {r['busy_core_s']:.0f} core-s = {r['busy_core_s'] / r['wall_s']:.2f} cores on average, "
            f"Chromium {r['chromium_core_s']:.0f} core-s; load average "
            f"{r['load_before'][0]:.2f} before, {r['load_after'][0]:.2f} after; pytest: {r['summary']}",
            flush=True,
        )
        if r["code"] != 0:
            print(f"pytest exited with {r['code']}", *r["failed"], sep="\n", file=sys.stderr)
            return 1
    if args.runs > 1:
        print(
            f"wall over {args.runs} runs: {min(walls):.1f}-{max(walls):.1f} s (median {sorted(walls)[len(walls) // 2]:.1f})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
