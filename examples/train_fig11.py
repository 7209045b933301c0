"""Train a linear policy on the fig. 11 step and compare it with the FLC and the PID.

    python examples/train_fig11.py [--iterations 40] [--population 48] [--seed 0] [--out FILE]

Needs the ``gym`` extra (``pip install 'uotcs-lab[gym]'``); numpy only, no deep learning.

The policy is linear in the observation (``uotcs_core.envs``, 8 values) with a bias,
clipped by the rig's saturation: ``(Ff, Fb) = clip(W obs + b, 0, f_max)``. It is trained
by the cross-entropy method on ``UOTCS/Helicopter-v0`` (task fig11, the paper plant):
each iteration flies a population of candidate (W, b) as the rows of one native vector
env, keeps the best fifth by return and refits a Gaussian to them. The search runs in the
mixer's coordinates (a collective and a differential thrust, as the lab's controllers
command them), where elevation and pitch barely interact, so the Gaussian can be diagonal.

Then the trained policy, ``ControllerConfig("flc", "flc")`` and ``ControllerConfig("pid",
"pid")`` are flown by ``uotcs_core.simulation.simulate`` on the same rig (fig. 11's, the
lab's stops, 0.5 N saturation, 25 s) and measured by ``uotcs_core.metrics.step_metrics``;
each one's return is that of the same flight through the env. The weights go to a JSON file.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from uotcs_core.control import ControllerConfig, build_controller
from uotcs_core.envs import OBSERVATION_NAMES, HelicopterEnv, HelicopterVectorEnv, observation
from uotcs_core.experiments.scenarios import get_scenario, rig
from uotcs_core.metrics import step_metrics
from uotcs_core.model.limits import LAB_STOPS, Saturation
from uotcs_core.simulation import simulate

N_OBS = len(OBSERVATION_NAMES)
PERIOD = 0.01  # s: the lab controllers' period
TRAIN_TIME_S = 15.0  # the step settles well within it; the comparison flies the full 25 s
HERE = Path(__file__).resolve().parent


def to_motors(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidate rows θ (m, 2 + 2·N_OBS) in mixer coordinates → W (m, 2, N_OBS), b (m, 2).

    θ = (collective bias, differential bias, collective gains, differential gains);
    Ff = collective − differential, Fb = collective + differential (Fb > Ff pitches up).
    """
    c0, d0 = theta[:, 0], theta[:, 1]
    kc, kd = theta[:, 2 : 2 + N_OBS], theta[:, 2 + N_OBS :]
    W = np.stack([kc - kd, kc + kd], axis=1)
    b = np.stack([c0 - d0, c0 + d0], axis=1)
    return W, b


def returns(theta: np.ndarray, time_limit: float = TRAIN_TIME_S) -> np.ndarray:
    """Return of each candidate's first fig11 episode, all flown as one vector env."""
    W, b = to_motors(theta)
    envs = HelicopterVectorEnv(len(theta), task="fig11", period=PERIOD, time_limit=time_limit)
    obs, _ = envs.reset(seed=0)
    total, alive = np.zeros(len(theta)), np.ones(len(theta), dtype=bool)
    while alive.any():
        obs, reward, terminated, truncated, _ = envs.step(np.einsum("kij,kj->ki", W, obs) + b)
        total += np.where(alive, reward, 0.0)
        alive &= ~(terminated | truncated)  # later steps of a row belong to its next episode
    return total


def train(iterations: int, population: int, seed: int, log=print) -> tuple[np.ndarray, float]:
    """Cross-entropy method; returns the best candidate θ seen and its return."""
    rng = np.random.default_rng(seed)
    dim = 2 + 2 * N_OBS
    # Start: hover-ish collective (≈ the 0.1 N that holds the rig level), no feedback.
    mean = np.zeros(dim)
    mean[0] = 0.1
    std = np.full(dim, 0.5)  # N/rad, N s/rad: gains of the order of trim thrust per radian
    std[:2] = 0.05  # N
    n_elite = max(2, population // 5)
    best, best_return = mean.copy(), -math.inf
    for i in range(iterations):
        theta = mean + std * rng.standard_normal((population, dim))
        theta[0] = mean  # the current mean is always a candidate: no iteration loses it
        R = returns(theta)
        elite = theta[np.argsort(R)[-n_elite:]]
        if R.max() > best_return:
            best, best_return = theta[np.argmax(R)].copy(), float(R.max())
        # extra noise that fades keeps the search from collapsing on its first elite
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.02 * (1.0 - i / max(1, iterations))
        log(
            f"iteration {i + 1:3d}/{iterations}: best return {R.max():9.4f}, elite mean {np.sort(R)[-n_elite:].mean():9.4f}"
        )
    return best, best_return


class LinearPolicy:
    """The trained policy as a controller ``simulate`` can fly (period, reset, update)."""

    def __init__(self, W: np.ndarray, b: np.ndarray, period: float = PERIOD):
        self.W, self.b, self.period = np.asarray(W, float), np.asarray(b, float), period

    def reset(self) -> None:
        pass

    def update(self, t, x, ref):
        return self.W @ observation(x, np.asarray(ref)[1:]) + self.b


def env_return(controller) -> float:
    """The return of ``controller`` flying one full fig11 episode through the env."""
    env = HelicopterEnv(task="fig11", period=PERIOD)
    obs, info = env.reset(seed=0)
    controller.reset()
    total, done = 0.0, False
    while not done:
        ref = np.array([math.nan, *info["setpoint"]])
        # obs[:6] is the state as read (travel wrapped; these controllers leave travel alone)
        obs, reward, terminated, truncated, info = env.step(controller.update(info["t_s"], obs[:6], ref))
        total += reward
        done = terminated or truncated
    return total


def compare(W, b) -> list[tuple[str, object, float]]:
    """(name, StepMetrics of elevation, env return) for FLC, PID and the policy on fig. 11."""
    scenario = get_scenario("fig11")
    params = rig(scenario)
    x0 = [0.0, math.radians(scenario.start_elevation), 0.0]
    ref = (math.nan, math.radians(scenario.elevation_ref), math.radians(scenario.pitch_ref))
    rows = []
    for name, make in (
        ("FLC (flc, flc)", lambda: build_controller(params, ControllerConfig("flc", "flc"))),
        ("PID (pid, pid)", lambda: build_controller(params, ControllerConfig("pid", "pid"))),
        ("linear policy (CEM)", lambda: LinearPolicy(W, b)),
    ):
        run = simulate(
            params, x0, scenario.duration, controller=make(), reference=ref, saturation=Saturation(), stops=LAB_STOPS
        )
        m = step_metrics(run.t, np.degrees(run.x[:, 1]), t_step=0.0, y_final_ref=scenario.elevation_ref, u=run.u)
        rows.append((name, m, env_return(make())))
    return rows


def table(rows) -> str:
    head = (
        f"{'controller':<22}{'overshoot %':>12}{'settling s':>12}{'rise s':>9}{'IAE deg s':>11}"
        f"{'effort N2 s':>13}{'return':>10}"
    )
    lines = [head, "-" * len(head)]
    for name, m, ret in rows:
        lines.append(
            f"{name:<22}{m.overshoot_pct:12.1f}{m.settling_time_s:12.2f}{m.rise_time_s:9.2f}{m.iae:11.1f}"
            f"{m.effort:13.3f}{ret:10.3f}"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Train a linear policy on fig. 11 (CEM) and compare it with FLC and PID.")
    ap.add_argument("--iterations", type=int, default=40, help="CEM iterations (default 40)")
    ap.add_argument("--population", type=int, default=48, help="candidates per iteration (default 48)")
    ap.add_argument("--seed", type=int, default=0, help="random seed of the search (default 0)")
    ap.add_argument("--out", type=Path, default=HERE / "fig11_policy.json", help="where to write the weights (JSON)")
    args = ap.parse_args(argv)
    if args.iterations < 1 or args.population < 4:
        ap.error("need --iterations >= 1 and --population >= 4")
    t0 = time.perf_counter()
    theta, best = train(args.iterations, args.population, args.seed)
    seconds = time.perf_counter() - t0
    W, b = (a[0] for a in to_motors(theta[None]))
    print(
        f"trained in {seconds:.1f} s ({args.iterations} iterations x {args.population} candidates, "
        f"{TRAIN_TIME_S:g} s episodes): best training return {best:.4f}\n"
    )
    rows = compare(W, b)
    print("fig. 11, elevation -30 deg -> 0 deg, 25 s, paper plant, 0.5 N saturation, the lab's stops")
    print(table(rows))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "policy": "(Ff, Fb) = clip(W @ obs + b, 0, f_max) [N]; obs as uotcs_core.envs.OBSERVATION_NAMES",
                "observation": list(OBSERVATION_NAMES),
                "action": ["Ff_N", "Fb_N"],
                "W": W.round(12).tolist(),
                "b": b.round(12).tolist(),
                "period_s": PERIOD,
                "f_max_N": 0.5,
                "task": "fig11",
                "plant": "paper",
                "training": {
                    "method": "cross-entropy",
                    "iterations": args.iterations,
                    "population": args.population,
                    "seed": args.seed,
                    "episode_s": TRAIN_TIME_S,
                    "best_return": best,
                    "seconds": round(seconds, 1),
                },
                "fig11": {name: {**m.as_dict(), "return": ret} for name, m, ret in rows},
            },
            indent=2,
        )
        + "\n",
        encoding="utf-8",
    )
    print(f"\nweights written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
