"""The verdict study in full (``uotcs verdict``), timed, and what the docs say of it.

Runs the whole study (4 kinds x 3 seeds x 2 tuning plants at the full budget, then every
design on its plants and manoeuvres) into ``docs/verdict/`` and prints its wall time and
the load average before and after. With ``--publish`` it then writes what the docs say,
all generated from ``docs/verdict/verdict.json``: the verdict section of
docs/reproduction.md (``uotcs report --section verdict``) and the generated blocks of
README.md and docs/controllers.md (``verdict.GENERATED``); tests/test_verdict.py checks
that every one of them matches the JSON.

Run: ``python benchmarks/bench_verdict.py [--publish] [--render-only] [--quick]``
(``--render-only``: publish the existing JSON without running the study again).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from uotcs_core.experiments import verdict as vd
from uotcs_core.experiments.report import write_report

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "verdict"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--publish", action="store_true", help="write the docs' generated parts from the JSON")
    ap.add_argument(
        "--render-only", action="store_true", help="do not run the study; publish docs/verdict/verdict.json"
    )
    ap.add_argument("--quick", action="store_true", help="the quick form (into /tmp, never published)")
    args = ap.parse_args()
    if not args.render_only:
        out = Path("/tmp/uotcs-verdict-quick") if args.quick else OUT
        load0 = os.getloadavg()
        t0 = time.perf_counter()
        result = vd.verdict(quick=args.quick)
        seconds = time.perf_counter() - t0
        for path in vd.write_verdict(result, out).values():
            print(f"wrote {path}")
        print(
            f"uotcs verdict{' --quick' if args.quick else ''}: {seconds:.0f} s wall on {os.cpu_count()} CPUs; "
            f"load average before {load0[0]:.2f}, after {os.getloadavg()[0]:.2f}"
        )
        if args.quick:
            return 0
    if args.publish or args.render_only:
        import json

        result = json.loads((OUT / "verdict.json").read_text(encoding="utf-8"))
        print(f"wrote {write_report(ROOT / 'docs', sections=['verdict'])}")
        for path in vd.publish(result, ROOT):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
