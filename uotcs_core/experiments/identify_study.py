"""The identification study: how well ``uotcs identify`` recovers a rig whose truth is known.

A perturbed bench rig (``TRUTH``: the issue-26 rig, Lw 0.218 m, h 0.0135 m, Ixa 0.040,
Izh 0.0066 kg m², rotor lag 80 ms, friction 0.01/0.005 N m s/rad, a 0.01 N dead zone,
4096-count encoders) flies a test with the PID (``studio_run.run_test``, the bench's rotors,
encoders and rate filter in the loop); the logged angles are what its encoders read
(quantised, with Gaussian noise of ``noise_deg`` added before the quantiser), logged every
10 ms with the controller's commands. ``identify`` then fits it from the calibrated default
rig, knowing what a lab knows of its bench (dead zone, encoders, rate filter; not the
friction or the lag). The errors of the parameters it writes, of the paper's Table 2
channels, whether the truth lies in its 95 % intervals, and its rms errors on the data
fitted to and held out, are what ``benchmarks/bench_identify.py`` tabulates
(docs/identification.md). ``fisher`` gives the Cramér–Rao bounds the experiment's design is
chosen by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..model.bench import Actuators, Plant, Sensors
from ..model.params import Params
from .identify import FREE, NAMES, Run, _Replay, identify
from .identify_uncertainty import table2

__all__ = [
    "Case",
    "TRUTH",
    "TRUTH_FRICTION",
    "TRUTH_LAG_S",
    "fly",
    "fit",
    "errors",
    "study",
    "fisher",
    "study_markdown",
]

TRUTH = Params().replace(Lw=0.218, h=0.0135, Ixa=0.040, Iya=0.040, Izh=0.0066, Ixh=0.0066)
TRUTH_FRICTION = (0.0, 0.01, 0.005)
TRUTH_LAG_S = 0.08
DEAD_ZONE_N = 0.01
RATE_FILTER_S = 0.01
LOG_EVERY = 5  # 10 ms samples (the controller's period)


@dataclass(frozen=True)
class Case:
    """One run of the study: the test flown, the encoders' counts (elevation and pitch;
    travel has twice as many), the noise [deg] before the quantiser, the rotors' true lag, the seed."""

    experiment: str = "identification"
    noise_deg: float = 0.0
    counts: int = 4096
    lag_s: float = TRUTH_LAG_S
    seed: int = 0

    def label(self) -> str:
        return f"{self.experiment}, {self.noise_deg:g}°, {self.counts} counts, lag {self.lag_s * 1e3:g} ms"


def truth_plant(case: Case) -> Plant:
    return Plant(
        "truth",
        "the study's bench",
        Actuators(rotor_tau_s=case.lag_s, dead_zone_N=DEAD_ZONE_N),
        Sensors((2 * case.counts, case.counts, case.counts), RATE_FILTER_S),
        TRUTH_FRICTION,
    )


def known_plant(case: Case) -> Plant:
    """What the lab knows of its bench: dead zone, encoders, rate filter; no friction, no lag."""
    return Plant(
        "known",
        "the bench's data sheet",
        Actuators(dead_zone_N=DEAD_ZONE_N),
        Sensors((2 * case.counts, case.counts, case.counts), RATE_FILTER_S),
    )


def fly(case: Case, controller="pid") -> tuple[Run, Params, object]:
    """The logged run of ``case``: (Run, the rig flown (the test's balance applied), the trajectory)."""
    from .studio.run import run_test

    result = run_test(case.experiment, controller, params=TRUTH, plant=truth_plant(case))
    traj = result.trajectory
    x = traj.x[::LOG_EVERY]
    q = x[:, :3].copy()
    rng = np.random.default_rng(case.seed)
    counts = np.array([2 * case.counts, case.counts, case.counts], dtype=float)
    step = 2 * math.pi / counts
    q[:, 1:] += rng.normal(0.0, math.radians(case.noise_deg), q[:, 1:].shape)
    q = np.round(q / step) * step
    run = Run(
        traj.t[::LOG_EVERY] - traj.t[0],
        q,
        traj.u_cmd[::LOG_EVERY].copy(),
        True,
        ("t_s", "travel_deg", "elevation_deg", "pitch_deg", "Ff_cmd_N", "Fb_cmd_N"),
        None,
        case.label(),
        traj.u[::LOG_EVERY].copy(),
    )
    return run, traj.meta["params"], traj


def truth_values(flown: Params, case: Case) -> dict:
    return {
        "Lw": flown.Lw,
        "Ixa": flown.Ixa,
        "h": flown.h,
        "Izh": flown.Izh,
        "friction_elevation": TRUTH_FRICTION[1],
        "friction_pitch": TRUTH_FRICTION[2],
        "rotor_tau_s": case.lag_s,
    }


def fit(case: Case, run: Run | None = None, **kwargs):
    """``identify`` of ``case``'s run from the default rig (``fly`` unless ``run`` is given)."""
    if run is None:
        run, _, _ = fly(case)
    return identify(run, Params(), plant=known_plant(case), bench_source="the bench's data sheet (study)", **kwargs)


def errors(result, flown: Params, case: Case) -> dict:
    """Per parameter: the written value's and the fit's error [%] against the truth, its status and
    whether the truth lies in its 95 % interval; per Table 2 channel: K's and T's errors [%]."""
    truth = truth_values(flown, case)
    out = {
        "case": case,
        "params": {},
        "channels": {},
        "rms": result.rms_deg,
        "heldout": result.heldout_rms_deg,
        "seconds": result.seconds,
    }
    for e in result.estimates:
        t = truth[e.name]
        fitted = e.fitted if e.fitted is not None else math.nan
        out["params"][e.name] = {
            "written_pct": 100.0 * (e.value / t - 1.0),
            "fitted_pct": 100.0 * (fitted / t - 1.0),
            "half_pct": 100.0 * e.half_width / t,
            "status": e.status,
            "covered": bool(e.fitted is not None and abs(e.fitted - t) <= e.half_width),
        }
    fit_ch, true_ch = table2(result.params), table2(flown)
    for axis in ("elevation", "pitch"):
        out["channels"][axis] = {
            "K_pct": 100.0 * (fit_ch[axis][0] / true_ch[axis][0] - 1.0),
            "T_pct": 100.0 * (fit_ch[axis][1] / true_ch[axis][1] - 1.0),
        }
    return out


def study(cases, progress=None) -> list[dict]:
    """``errors`` of every case (a fly and a fit each)."""
    rows = []
    for i, case in enumerate(cases):
        run, flown, _ = fly(case)
        result = fit(case, run)
        rows.append(errors(result, flown, case))
        if progress is not None:
            progress(
                f"[{i + 1}/{len(cases)}] {case.label()} (seed {case.seed}): {result.seconds:.1f} s; "
                + "; ".join(result.verdict[:1])
            )
    return rows


_SHORT = {
    "Lw": "Lw",
    "Ixa": "Ixa",
    "h": "h",
    "Izh": "Izh",
    "friction_elevation": "b_ε",
    "friction_pitch": "b_θ",
    "rotor_tau_s": "lag",
}


def _cell(p: dict) -> str:
    text = f"{p['written_pct']:+.1f}"
    if p["status"] != "determined":
        text += " (kept)" if p["status"] != "not fitted" else " (n/f)"
    return text


def study_markdown(rows: list[dict]) -> str:
    """The study's table: per case (seeds averaged as the worst |error|), the written parameters'
    and Table 2 channels' errors [%] against the truth."""
    groups: dict = {}
    for row in rows:
        c = row["case"]
        groups.setdefault((c.experiment, c.noise_deg, c.counts, c.lag_s), []).append(row)
    head = (
        ["experiment", "noise", "counts", "lag"]
        + [_SHORT[n] for n in NAMES]
        + ["K_ε", "T_ε", "K_θ", "T_θ", "in 95 %", "rms fit / held out [°]"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (exp, noise, counts, lag), group in groups.items():
        worst = max(group, key=lambda r: max(abs(p["written_pct"]) for p in r["params"].values()))
        cells = [exp, f"{noise:g}°", str(counts), f"{lag * 1e3:g} ms"]
        cells += [_cell(worst["params"][n]) for n in NAMES]
        cells += [
            f"{max((abs(r['channels'][a][k]) for r in group), default=0):.1f}"
            for a, k in (("elevation", "K_pct"), ("elevation", "T_pct"), ("pitch", "K_pct"), ("pitch", "T_pct"))
        ]
        det = [p for r in group for p in r["params"].values() if p["status"] == "determined"]
        cells.append(f"{sum(p['covered'] for p in det)}/{len(det)}")
        rms = [(r["rms"]["elevation"] + r["rms"]["pitch"]) / 2 for r in group]
        held = [(r["heldout"]["elevation"] + r["heldout"]["pitch"]) / 2 for r in group if r["heldout"]]
        cells.append(f"{max(rms):.3f} / {max(held):.3f}" if held else f"{max(rms):.3f} / –")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fisher(case: Case, *, fit_s: float | None = None, window_s: float | None = None, test=None) -> dict:
    """The Cramér–Rao bounds of ``case``'s experiment: the parameters' standard deviations if
    the only error were white noise of the encoders' quantisation (q/√12) and ``case.noise_deg``,
    at the truth, from the Jacobian ``identify`` uses (each window's start projected out), over
    the first ``fit_s`` seconds (default: the part ``identify`` fits, 1 − HOLDOUT). Returns
    {"sd_pct": {name: 100 sd / value}, "effect_deg": {name: rms change of the angles for a
    10 % change}, "sigma_deg", "windows"}; ``test`` replaces the case's test (a design variant)."""
    from .identify import HOLDOUT, MIN_WINDOW_S, MIN_WINDOWS, WINDOW_S
    from .studio.run import run_test

    plant = truth_plant(case)
    result = run_test(test if test is not None else case.experiment, "pid", params=TRUTH, plant=plant)
    traj = result.trajectory
    flown = traj.meta["params"]
    t, x, u = traj.t[::LOG_EVERY], traj.x[::LOG_EVERY], np.clip(traj.u_cmd[::LOG_EVERY], 0.0, 0.5)
    run = Run(t - t[0], x[:, :3].copy(), u, True)
    if fit_s is None:
        n = int(round((1.0 - HOLDOUT) * len(t)))
    else:
        n = min(len(t), int(round(fit_s / (t[1] - t[0]))) + 1)
    span = float(t[n - 1] - t[0])
    ws = window_s or max(MIN_WINDOW_S, min(WINDOW_S, span / MIN_WINDOWS))
    replay = _Replay(
        run, flown, Actuators(dead_zone_N=DEAD_ZONE_N), 0, n, ws, (2 * case.counts, case.counts, case.counts)
    )
    truth = truth_values(flown, case)
    theta = np.array([truth[nm] for nm in NAMES])
    _, _, S = replay.solve(theta)
    J = replay.jacobian(theta, np.ones(len(FREE), bool), np.zeros((replay.W, 4)), S)
    sigma = math.hypot(360.0 / case.counts / math.sqrt(12.0), case.noise_deg)
    A = np.einsum("wmi,wmj->ij", J, J) / sigma**2
    sd = np.sqrt(np.diag(np.linalg.inv(A)))
    flat = J.reshape(-1, len(FREE))
    effect = np.sqrt(np.mean(flat**2, axis=0)) * 0.1 * theta
    return {
        "sd_pct": {nm: float(100 * s / v) for nm, s, v in zip(NAMES, sd, theta)},
        "effect_deg": {nm: float(e) for nm, e in zip(NAMES, effect)},
        "sigma_deg": sigma,
        "windows": replay.W,
        "range_deg": (
            float(np.degrees(x[:, 1].min())),
            float(np.degrees(x[:, 1].max())),
            float(np.degrees(np.abs(x[:, 2]).max())),
        ),
        "saturated": float(np.mean((traj.u_cmd > 0.5) | (traj.u_cmd < 0.0))),
    }


def with_excitation(test, scale: float):
    """``test`` with every setpoint change's distance from level scaled by ``scale`` (a design variant)."""
    return replace(test, changes=tuple(replace(c, to_deg=c.to_deg * scale) for c in test.changes))
