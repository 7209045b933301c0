"""Gymnasium speed: env-steps per second of the native vector env and of SyncVectorEnv.

    python benchmarks/bench_gym.py [--seconds 2] [--sizes 1 64 1024] [--periods 0.01 0.002]

For each controller period and N, steps ``HelicopterVectorEnv(N)`` and
``gymnasium.vector.SyncVectorEnv`` over N ``HelicopterEnv`` with random thrusts (so rows
hit the stops and autoreset, as in exploration) and prints env-steps per second (N times
vector steps per second; the median of three timed windows), with the load average, since
the figures are only worth the machine they ran on. Target (issue 14): >= 1 M env-steps/s
at N = 1024 on 2 cores. Period 0.01 s is 5 RK4 steps per env step, 0.002 s is one.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
from gymnasium.vector import SyncVectorEnv

from uotcs_core.envs import HelicopterEnv, HelicopterVectorEnv


def _rate(envs, n: int, seconds: float, rng) -> float:
    """Env-steps per second over ``seconds`` (median of 3 windows), after a warm-up."""
    actions = rng.uniform(0.0, envs.single_action_space.high, (64, n, 2))
    envs.reset(seed=0)
    for a in actions[:8]:  # warm-up: numba cache, threads
        envs.step(a)
    rates = []
    for _ in range(3):
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds / 3:
            for a in actions[:16]:
                envs.step(a)
            steps += 16
        rates.append(steps * n / (time.perf_counter() - t0))
    return statistics.median(rates)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="timing per figure [s] (default 2)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024], help="numbers of envs N")
    ap.add_argument("--periods", type=float, nargs="+", default=[0.01, 0.002], help="controller periods [s]")
    ap.add_argument("--no-sync", action="store_true", help="skip SyncVectorEnv (slow at large N)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    print(f"cores: {os.cpu_count()}, load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"{'period':>8} {'N':>6} {'native vector env':>20} {'SyncVectorEnv':>16} {'ratio':>7}   (env-steps/s)")
    for period in args.periods:
        for n in args.sizes:
            native = _rate(HelicopterVectorEnv(n, period=period, task="random"), n, args.seconds, rng)
            if args.no_sync:
                sync_text, ratio = "-", "-"
            else:
                sync = _rate(
                    SyncVectorEnv([lambda: HelicopterEnv(period=period, task="random")] * n), n, args.seconds, rng
                )
                sync_text, ratio = f"{sync:,.0f}", f"{native / sync:.0f}x"
            print(f"{period * 1e3:6.0f}ms {n:6d} {native:20,.0f} {sync_text:>16} {ratio:>7}", flush=True)
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())} (1, 5, 15 min)")


if __name__ == "__main__":
    main()
