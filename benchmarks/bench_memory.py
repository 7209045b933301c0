"""Memory after Studio tabs close, and under a tab that presses "simulate" without pause (issue 29).

    python benchmarks/bench_memory.py [--tabs 6] [--runs 20] [--flood-seconds 60] [--rate 200] [--workers 1]

Starts ``uotcs-lab`` as a subprocess on a free loopback port (``soak_reliability.LabProcess``)
and drives it with raw websocket tabs (``soak_reliability.Tab``), one after the other:

1. ``--tabs`` Studio tabs each open, press "simulate" ``--runs`` times (each press after
   the previous run's line "Run k: ..." arrived) and close. The lab's resident memory
   (RSS, lab and worker processes) is printed at the start, after every closed tab and
   after a settle, with the growth per closed tab: over all tabs, and from the second
   tab on (the first one also fills the lab's caches: meshes, kernels, lesson files).
2. One tab presses "simulate" ``--rate`` times a second for ``--flood-seconds``: RSS
   before, at the end and after it closed, and how many runs it completed.

A lab that releases closed tabs grows by about nothing per closed tab (freed memory is
reused by the next tab); one that keeps them grows by their runs (~1.4 MB each: 12 501
samples of 14 signals) and their widgets, in a straight line.

Every loop is bounded in count and time and talks only to 127.0.0.1.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from soak_reliability import LabProcess, Tab  # noqa: E402
from uotcs_lab.viser_compat import wire_markdown  # noqa: E402  (viser's private wire names stay there)

_RUN_LINE = re.compile(r"^Run (\d+): \*\*(PASS|FAIL)\*\*")


def runs_done(tab: Tab) -> int:
    """The highest run number the tab's Studio status line announced."""
    best = 0
    for _, m in tab.find(lambda m: m.get("type") in ("GuiUpdateMessage", "GuiMarkdownMessage")):
        text = wire_markdown(m)
        found = _RUN_LINE.match(text) if text else None
        if found:
            best = max(best, int(found.group(1)))
    return best


def studio_tab(lab: LabProcess, runs: int, timeout: float = 60.0) -> int:
    """Open a tab, press "simulate" ``runs`` times (one after the other), close it."""
    tab = Tab(lab.port)
    try:
        simulate = tab.uuid("simulate")
        for k in range(1, runs + 1):
            deadline = time.monotonic() + timeout
            while runs_done(tab) < k and time.monotonic() < deadline:
                tab.set(simulate, True)
                t0 = time.monotonic()
                while runs_done(tab) < k and time.monotonic() - t0 < 3.0 and time.monotonic() < deadline:
                    time.sleep(0.02)
            if runs_done(tab) < k:
                break
        return runs_done(tab)
    finally:
        tab.close()


def press_flood(lab: LabProcess, rate: float, seconds: float) -> dict:
    """One tab pressing "simulate" ``rate`` times a second for ``seconds``."""
    tab = Tab(lab.port)
    try:
        simulate = tab.uuid("simulate")
        time.sleep(2.0)  # the tab's whole GUI arrived
        rss0 = lab.rss_mb()
        t0, n = time.monotonic(), 0
        while (now := time.monotonic()) - t0 < seconds:
            while n < int((now - t0) * rate):
                tab.set(simulate, True)
                n += 1
            time.sleep(0.005)
        time.sleep(2.0)
        rss1 = lab.rss_mb()
        dropped = len(tab.notices("dropped"))
        done = runs_done(tab)
    finally:
        tab.close()
    time.sleep(5.0)
    return {"presses": n, "runs": done, "rss0": rss0, "rss1": rss1, "rss_closed": lab.rss_mb(), "drop_notices": dropped}


def slope(xs, ys) -> float:
    n = len(xs)
    if n < 2:
        return float("nan")
    mx, my = sum(xs) / n, sum(ys) / n
    den = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / den if den else float("nan")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tabs", type=int, default=6, help="Studio tabs opened, run and closed one after the other")
    p.add_argument("--runs", type=int, default=20, help='"simulate" presses per tab')
    p.add_argument("--flood-seconds", type=float, default=60.0, help="0 skips the press flood")
    p.add_argument("--rate", type=float, default=200.0, help='"simulate" presses a second in the flood')
    p.add_argument("--workers", type=int, default=1, help="uotcs-lab --workers")
    args = p.parse_args(argv)
    lab = LabProcess(max_sessions=8, extra=("--workers", str(args.workers)))
    print(
        f"uotcs-lab --workers {args.workers}; load average {' '.join(open('/proc/loadavg').read().split()[:3])}",
        flush=True,
    )
    try:
        time.sleep(2.0)
        start = lab.rss_mb()
        print(f"RSS at start: {start:.0f} MB", flush=True)
        after = []
        for i in range(args.tabs):
            done = studio_tab(lab, args.runs)
            time.sleep(1.5)
            after.append(lab.rss_mb())
            print(f"  tab {i + 1}: {done} runs, closed; RSS {after[-1]:.0f} MB", flush=True)
        time.sleep(5.0)
        settled = lab.rss_mb()
        total = (settled - start) / max(1, args.tabs)
        later = slope(list(range(2, args.tabs + 1)), after[1:])
        print(
            f"after {args.tabs} Studio tabs x {args.runs} runs, closed: RSS {start:.0f} -> {settled:.0f} MB "
            f"(after a 5 s settle); growth per closed tab {total:.1f} MB over all, {later:.1f} MB from the "
            "second tab on",
            flush=True,
        )
        if args.flood_seconds > 0:
            f = press_flood(lab, args.rate, args.flood_seconds)
            print(
                f'"simulate" pressed {f["presses"]} times in {args.flood_seconds:g} s ({args.rate:g}/s): '
                f"{f['runs']} runs; RSS {f['rss0']:.0f} -> {f['rss1']:.0f} MB, {f['rss_closed']:.0f} MB after "
                f'it closed; {f["drop_notices"]} "oldest run dropped" notice(s)',
                flush=True,
            )
        print(f"server log: {lab.log_bytes() / 1024:.0f} kB, {lab.tracebacks()} tracebacks", flush=True)
    finally:
        lab.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
