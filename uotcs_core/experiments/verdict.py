"""The verdict on FLC vs PID: one generated study whose conclusions are written by code.

The paper concludes that its fuzzy controllers beat PID. Whether that holds depends on
the PID's tuning, the rig and the manoeuvre, so this study varies all three and states
what its own numbers say, nothing more:

- **controllers** (``KINDS``): the FLC, its linear twin (the FLC with the rule surface
  replaced by its tangent plane at the origin: what the rules add), the PID and the
  2-DOF PID, each at the paper's / default gains and tuned by the fair fight's tuner
  (``fairfight.tune``: same objective, search budget, effective-gain bounds and seeds);
  LQR as a reference, designed on the nominal rig, never tuned.
- **plants** (``study_plants``): the paper's ideal rig, the bench preset, the bench with
  its rotor lag swept over ``LAGS_MS``, with 1024-count encoders, with the voltage→thrust
  map on, and at both ends of every other estimated number of the preset
  (``model.bench.BENCH_SOURCES``: dead zone, rate filter). Each design is tuned on the paper rig or on the bench preset and
  flown on the plants of its family (a lab designs on its best model and then meets what
  the model leaves out).
- **manoeuvres**: tuned on fig. 13 (``TUNED_ON``), scored also on held-out ones
  (``HELD_OUT``) with the studio's standard tests.
- **seeds**: every tuned row for each of ``SEEDS``.

The score of a run is the tuning objective's form (``fairfight`` module docstring): ITAE
of every axis with a setpoint [deg s²] + w (overshoot² + undershoot², % of each step) +
w_F · mean |dF/dt|; lower is better. **A win** (``winner``): kind A beats kind B in a cell
only when every seed of A scores below every seed of B (their seed ranges do not
overlap); otherwise the cell says "no clear winner". The margin printed is the ratio of
the two kinds' median scores.

Every sentence of conclusion (``conclusions``) is built from the matrix; the docs quote
them as ``uotcs verdict`` writes them (verdict.md).
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path
from typing import Callable

import numpy as np

from ..control import ControllerConfig, KIND_TITLES, build_controller
from ..model.bench import PLANTS, Plant
from ..signals import CONTROLLED_AXES
from . import fairfight as ff

__all__ = [
    "KINDS",
    "REFERENCE",
    "TUNED_ON",
    "HELD_OUT",
    "SEEDS",
    "LAGS_MS",
    "QUICK",
    "study_plants",
    "score_run",
    "measured_gains",
    "winner",
    "verdict",
    "conclusions",
    "verdict_markdown",
    "plot_verdict",
    "write_verdict",
]

KINDS = ("flc", "flc-linear", "pid", "pid2dof")
REFERENCE = "lqr"
# The fair fight's manoeuvre (fairfight.MANOEUVRE: fig. 13's steps, every design with anti-windup on):
# named apart from the paper's figure fig13 (`uotcs run fig13`, anti-windup off).
TUNED_ON = f"{ff.MANOEUVRE} manoeuvre"
HELD_OUT = ("step_m30_0", "step_m15_20", "travel90", "disturbance")  # the studio tests (fig. 11's, fig. 8's manoeuvres)
SEEDS = ff.SEEDS
LAGS_MS = (0, 50, 100, 150, 200)
TUNING_PLANTS = ("paper", "bench")
#: The quick form: a smoke budget on two seeds, two plants (one per family: the bench
#: designs fly the 200 ms lag), two manoeuvres; about a minute of one core. The tests fly
#: it on the paper rig only (``uotcs verdict --quick --plant paper``: a third of that), the
#: bench family's jobs apart, and the matrix over both families with stand-in jobs.
QUICK = {
    "budget": "smoke",
    "seeds": (0, 1),
    "plants": ("paper", "bench, lag 200 ms"),
    "manoeuvres": (TUNED_ON, "step_m30_0"),
}
#: The pairs the verdict is about: (A, B, what the comparison asks).
PAIRS = (
    ("flc", "pid", "FLC vs PID"),
    ("flc", "pid2dof", "FLC vs 2-DOF PID"),
    ("flc", "flc-linear", "FLC vs its linear twin (do the rules help?)"),
)
_DELTA = 1e-4  # rad (rad/s): the error used to measure a controller's gains (FLC surface linear there)
_SETTLE = 1000  # samples of a constant rate before kd is read (10 s: the PID's tf <= 1 s has settled)


def study_plants() -> dict[str, tuple[Plant, str]]:
    """The plants of the study: name -> (plant, the plant its designs are tuned on)."""
    bench = PLANTS["bench"]

    def variant(name, description, **changes):
        actuators = replace(
            bench.actuators, **{k: v for k, v in changes.items() if k in ("rotor_tau_s", "thrust_curve", "dead_zone_N")}
        )
        sensors = replace(
            bench.sensors, **{k: v for k, v in changes.items() if k in ("counts_per_rev", "rate_filter_s")}
        )
        return replace(bench, name=name, description=description, actuators=actuators, sensors=sensors)

    out = {"paper": (PLANTS["paper"], "paper"), "bench": (bench, "bench")}
    for lag in LAGS_MS:
        if lag / 1000.0 != bench.actuators.rotor_tau_s:
            name = f"bench, lag {lag} ms"
            out[name] = (variant(name, f"the bench with a {lag} ms rotor lag", rotor_tau_s=lag / 1000.0), "bench")
    out["bench, 1024 counts"] = (
        variant(
            "bench, 1024 counts",
            "the bench with 1024-count encoders (2048 on travel)",
            counts_per_rev=(2048, 1024, 1024),
        ),
        "bench",
    )
    out["bench, voltage map"] = (
        variant("bench, voltage map", "the bench with the quadratic voltage→thrust map", thrust_curve=1.0),
        "bench",
    )
    # The ends of every estimated number of the preset (model.bench.BENCH_SOURCES) not covered above.
    out["bench, no dead zone"] = (
        variant("bench, no dead zone", "the bench without its dead zone", dead_zone_N=0.0),
        "bench",
    )
    out["bench, dead zone 0.02 N"] = (
        variant("bench, dead zone 0.02 N", "the bench with a 0.02 N dead zone", dead_zone_N=0.02),
        "bench",
    )
    out["bench, rate filter 20 ms"] = (
        variant("bench, rate filter 20 ms", "the bench with a 20 ms rate filter", rate_filter_s=0.02),
        "bench",
    )
    return out


# --- scoring ------------------------------------------------------------------------------------


def score_run(run) -> float:
    """The score of a studio test run (``studio_run.TestRun``): the objective's form on
    its record (module docstring); ``fairfight.PENALTY`` if it left the finite."""
    tr = run.trajectory
    t = tr.t
    J = 0.0
    for idx in range(3):
        r = tr.ref[:, idx]
        if not np.isfinite(r).all():
            continue  # no setpoint on this axis (travel free, or pitch set by the travel loop)
        f = t * np.abs(np.degrees(r - tr.x[:, idx]))
        J += float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))
    for event in run.event_metrics:
        for m in event.values():
            for key in ("overshoot_pct", "undershoot_pct"):
                v = m.get(key)
                if v is not None and math.isfinite(v):
                    J += ff.OVERSHOOT_WEIGHT * v**2
    # mean |dF/dt| of both motors: total variation over the run's length (the thrust is held between samples)
    J += ff.EFFORT_WEIGHT * float(np.mean(np.sum(np.abs(np.diff(tr.u, axis=0)), axis=0)) / (t[-1] - t[0]))
    return J if math.isfinite(J) else ff.PENALTY


def _score(config: ControllerConfig, plant: Plant, manoeuvre: str) -> float:
    if manoeuvre == TUNED_ON:
        return float(ff.objective(ff.run_manoeuvre(config, plant=plant))[0])
    from .studio.run import run_test

    return score_run(run_test(manoeuvre, config, plant=plant))


def measured_gains(config: ControllerConfig) -> dict:
    """The feedback gains of a design measured on its own axis controllers: kp [N/rad] =
    ∂u/∂(−y), kd [N s/rad] = ∂u/∂(−ẏ), ki [N/(rad s)] = the integral's growth per second
    per rad of error, for a small error at zero (u: the axis's output before the mixer).
    Equal reach is checked on these, whatever a kind calls its gains."""
    rig = ff.manoeuvre()[0]
    out = {}
    for axis in CONTROLLED_AXES:

        def fresh():
            c = getattr(build_controller(rig, config), axis)
            c.reset()
            c.update(0.0, 0.0, 0.0, config.period)  # a first sample at rest (2-DOF PID: where it took over)
            return c

        dt = config.period
        base = float(fresh().update(0.0, 0.0, 0.0, dt))
        kp = (float(fresh().update(0.0, -_DELTA, 0.0, dt)) - base) / _DELTA
        c = fresh()
        for _ in range(_SETTLE):  # a constant rate, until the derivative's filter has settled
            u = float(c.update(0.0, 0.0, -_DELTA, dt))
        kd = (u - base) / _DELTA
        c = fresh()
        u1 = float(c.update(0.0, -_DELTA, 0.0, dt))
        c.track(u1, dt)
        ki = (float(c.update(0.0, -_DELTA, 0.0, dt)) - u1) / (_DELTA * dt)
        out[axis] = {"kp": kp, "ki": ki, "kd": kd}
    return out


# --- the study ------------------------------------------------------------------------------------


def _tune_job(args):
    kind, plant, seed, budget = args
    r = ff.tune(kind, seed=seed, progress=None, plant=plant, **ff.BUDGETS[budget])
    return kind, plant, seed, r.config, r.objective, r.seconds


def _score_job(args):
    name, config, plant_name, manoeuvres = args
    plant = study_plants()[plant_name][0]
    return name, plant_name, {m: _score(config, plant, m) for m in manoeuvres}


def _map(fn, jobs, workers: int, progress, what: str):
    out, t0 = [], time.perf_counter()
    if workers <= 1:
        results = map(fn, jobs)
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
        results = pool.map(fn, jobs)
    try:
        for k, r in enumerate(results, 1):
            out.append(r)
            if progress is not None:
                progress(f"verdict: {what} {k}/{len(jobs)} ({time.perf_counter() - t0:.0f} s)")
    finally:
        if workers > 1:
            pool.shutdown()
    return out


def winner(a: list[float], b: list[float]) -> str:
    """ "A", "B" or "none": A wins when all its scores are below all of B's (lower is
    better), and the other way round; overlapping seed ranges are no clear winner."""
    if max(a) < min(b):
        return "A"
    if max(b) < min(a):
        return "B"
    return "none"


def verdict(
    *,
    quick: bool = False,
    budget: str | None = None,
    seeds=None,
    plants=None,
    manoeuvres=None,
    workers: int | None = None,
    progress: Callable[[str], None] | None = print,
) -> dict:
    """Run the study (module docstring); returns a JSON-ready dict (``write_verdict``)."""
    from .provenance import environment

    q = QUICK if quick else {}
    budget = budget or q.get("budget", "full")
    seeds = tuple(seeds or q.get("seeds", SEEDS))
    all_plants = study_plants()
    plants = tuple(plants or q.get("plants", tuple(all_plants)))
    manoeuvres = tuple(manoeuvres or q.get("manoeuvres", (TUNED_ON,) + HELD_OUT))
    bad = [p for p in plants if p not in all_plants]
    if bad or budget not in ff.BUDGETS or not seeds or TUNED_ON not in manoeuvres:
        raise ValueError(
            f"plants {bad} unknown (allowed: {', '.join(all_plants)}), or budget {budget!r} not one of "
            f"{list(ff.BUDGETS)}, or no seeds, or the manoeuvres {manoeuvres} lack {TUNED_ON!r}"
        )
    from .studio.tests import STANDARD_TESTS

    unknown = [m for m in manoeuvres if m != TUNED_ON and m not in STANDARD_TESTS]
    if unknown:
        raise ValueError(f"unknown manoeuvre(s) {unknown}; allowed: {TUNED_ON}, {', '.join(STANDARD_TESTS)}")
    workers = workers or min(2, os.cpu_count() or 1)
    t0 = time.perf_counter()
    families = sorted({all_plants[p][1] for p in plants}, key=TUNING_PLANTS.index)
    tuned = _map(
        _tune_job, [(k, f, s, budget) for f in families for k in KINDS for s in seeds], workers, progress, "tuning"
    )
    designs = {}  # name -> (config, family or None for every family, kind, seed or None)
    for kind in KINDS + (REFERENCE,):
        designs[f"{kind} (paper gains)"] = (ControllerConfig(kind, kind), None, kind, None)
    for kind, family, seed, config, J, seconds in tuned:
        designs[f"{kind} (tuned on {family}, seed {seed})"] = (config, family, kind, seed)
    jobs = [
        (name, cfg, p, manoeuvres)
        for name, (cfg, family, _, _) in designs.items()
        for p in plants
        if family is None or all_plants[p][1] == family
    ]
    scored = _map(_score_job, jobs, workers, progress, "scoring")
    scores = {}
    for name, p, by_m in scored:
        scores.setdefault(name, {})[p] = by_m
    t1 = time.perf_counter()

    cells = {}
    for p in plants:
        family = all_plants[p][1]
        for m in manoeuvres:
            tuned_scores = {k: [scores[f"{k} (tuned on {family}, seed {s})"][p][m] for s in seeds] for k in KINDS}
            paper = {k: scores[f"{k} (paper gains)"][p][m] for k in KINDS + (REFERENCE,)}
            pairs = {}
            for a, b, _ in PAIRS:
                w = winner(tuned_scores[a], tuned_scores[b])
                pairs[f"{a}|{b}"] = {
                    "winner": {"A": a, "B": b, "none": None}[w],
                    "ratio": float(np.median(tuned_scores[b]) / np.median(tuned_scores[a])),
                }
            best = min(KINDS, key=lambda k: float(np.median(tuned_scores[k])))
            clear = all(winner(tuned_scores[best], tuned_scores[k]) == "A" for k in KINDS if k != best)
            cells[f"{p}|{m}"] = {
                "plant": p,
                "manoeuvre": m,
                "tuned": tuned_scores,
                "paper_gains": paper,
                "pairs": pairs,
                "best": best if clear else None,
                "best_median": best,
            }
    gains = {
        name: measured_gains(cfg)
        for name, (cfg, family, kind, seed) in designs.items()
        if seed in (None, seeds[0]) and kind != REFERENCE
    }
    result = {
        "kinds": list(KINDS),
        "reference": REFERENCE,
        "seeds": list(seeds),
        "budget": budget,
        "plants": {
            p: {
                "description": all_plants[p][0].description,
                "tuned_on": all_plants[p][1],
                "bench": all_plants[p][0].as_table(),
            }
            for p in plants
        },
        "manoeuvres": {m: ("tuned on" if m == TUNED_ON else "held out") for m in manoeuvres},
        "pairs": [{"a": a, "b": b, "question": q} for a, b, q in PAIRS],
        "rule": "A wins a cell when every seed of A scores below every seed of B (lower is better); "
        "otherwise no clear winner. Margin: median score of B / median score of A.",
        "cells": cells,
        "designs": {
            name: {
                "kind": kind,
                "tuned_on": family,
                "seed": seed,
                "config": {k: v for k, v in asdict(cfg).items() if k in ("elevation", "pitch", "gains")},
            }
            for name, (cfg, family, kind, seed) in designs.items()
        },
        "measured_gains": gains,
        "seconds": {"tuning_and_scoring": t1 - t0, "total": time.perf_counter() - t0},
        "environment": environment(),
    }
    result["conclusions"] = conclusions(result)
    return ff._jsonable(result)


# --- words from the numbers ----------------------------------------------------------------------------


def _title(kind: str) -> str:
    return KIND_TITLES.get(kind, kind)


def conclusions(result: dict) -> list[str]:
    """Sentences of conclusion, each made from the study's own cells."""
    cells = result["cells"]
    n = len(cells)
    out = []
    for pair in result["pairs"]:
        a, b = pair["a"], pair["b"]
        key = f"{a}|{b}"
        wins_a = [c for c in cells.values() if c["pairs"][key]["winner"] == a]
        wins_b = [c for c in cells.values() if c["pairs"][key]["winner"] == b]
        ties = n - len(wins_a) - len(wins_b)

        def where(cs):
            return "; ".join(
                f"{c['plant']} / {c['manoeuvre']} ({max(c['pairs'][key]['ratio'], 1 / c['pairs'][key]['ratio']):.2f}×)"
                for c in cs
            )

        s = (
            f"{pair['question']}, both tuned alike over {len(result['seeds'])} seeds: the {_title(a)} wins "
            f"{len(wins_a)} of {n} plant/manoeuvre cells, the {_title(b)} {len(wins_b)}, and {ties} "
            f"have no clear winner (the seeds' ranges overlap)."
        )
        if wins_a:
            s += f" The {_title(a)} wins on: {where(wins_a)}."
        if wins_b:
            s += f" The {_title(b)} wins on: {where(wins_b)}."
        out.append(s)
    bests = [c["best"] for c in cells.values() if c["best"] is not None]
    if bests:
        counts = {k: bests.count(k) for k in result["kinds"] if bests.count(k)}
        out.append(
            "Best of all four tuned kinds, where one beats every other on every seed: "
            + ", ".join(f"{_title(k)} in {v} cell{'s' if v != 1 else ''}" for k, v in counts.items())
            + f"; {n - len(bests)} of {n} cells have no single clear best."
        )
    else:
        out.append(f"No tuned kind beats all the others on every seed in any of the {n} cells.")
    g = result["measured_gains"]
    lo, hi = (10.0**v for v in ff.SEARCH_BOUNDS["kp"])  # the same range for kp, ki and kd
    outside = [
        f"{name} {axis} {k} = {v:.3g}"
        for name, by_axis in g.items()
        if "(tuned" in name
        for axis, gains in by_axis.items()
        for k, v in gains.items()
        if not lo <= v <= hi
    ]
    tuned_names = [name for name in g if "(tuned" in name]
    if tuned_names:
        out.append(
            f"Equal reach: the search gave every kind the same range of effective gains, {lo:.3g} to {hi:.3g}; "
            + (
                f"measured on the controllers, all {len(tuned_names)} tuned designs (first seed) lie inside it."
                if not outside
                else "measured on the controllers, these lie outside it: " + "; ".join(outside) + "."
            )
        )
    fl = [k for k in g if k.startswith("flc (tuned")]
    pi = [k for k in g if k.startswith("pid (tuned")]
    if fl and pi:
        f0, p0 = g[fl[0]]["elevation"], g[pi[0]]["elevation"]
        out.append(
            f"Measured on the controllers themselves (elevation, first seed, tuned on {result['designs'][fl[0]]['tuned_on']}): "
            f"the tuned FLC's proportional gain is {f0['kp']:.3g} N/rad and its derivative gain "
            f"{f0['kd']:.3g} N s/rad, the tuned PID's {p0['kp']:.3g} and {p0['kd']:.3g}."
        )
    return out


def _cell_text(cell: dict, key: str) -> str:
    w, r = cell["pairs"][key]["winner"], cell["pairs"][key]["ratio"]
    if w is None:
        return f"≈ ({r:.3g})"
    return f"{_short(w)} {max(r, 1 / r):.2f}×"


def _short(kind: str) -> str:
    return {"flc": "FLC", "flc-linear": "twin", "pid": "PID", "pid2dof": "2DOF"}.get(kind, kind)


def verdict_markdown(result: dict) -> str:
    """The study as markdown: the rule, one matrix per question, the conclusions."""
    plants = list(result["plants"])
    manoeuvres = list(result["manoeuvres"])
    head = (
        "| plant | "
        + " | ".join(f"{m}{' (tuned on)' if result['manoeuvres'][m] == 'tuned on' else ''}" for m in manoeuvres)
        + " |\n|---|"
        + "---|" * len(manoeuvres)
        + "\n"
    )
    lines = [
        f"Budget {result['budget']}, seeds {', '.join(map(str, result['seeds']))}. {result['rule']} "
        "A cell reads winner and margin, or ≈ (no clear winner) and the ratio B/A of the medians.",
        "",
    ]
    for pair in result["pairs"]:
        a, b = pair["a"], pair["b"]
        key = f"{a}|{b}"
        lines.append(f"**{pair['question']}** (A = {_title(a)}, B = {_title(b)})\n")
        rows = [
            f"| {p} | " + " | ".join(_cell_text(result["cells"][f"{p}|{m}"], key) for m in manoeuvres) + " |"
            for p in plants
        ]
        lines.append(head + "\n".join(rows) + "\n")
    lines.append("**Median scores** (lower is better; tuned kinds: median over seeds; LQR at its design)\n")
    kinds = result["kinds"]
    lines.append(
        "| plant | manoeuvre | " + " | ".join(_title(k) for k in kinds) + " | LQR | FLC (paper gains) | "
        "PID (default) |\n|---|---|" + "---|" * (len(kinds) + 3)
    )
    for p in plants:
        for m in manoeuvres:
            c = result["cells"][f"{p}|{m}"]
            vals = [float(np.median(c["tuned"][k])) for k in kinds]
            lines.append(
                f"| {p} | {m} | " + " | ".join(f"{v:.1f}" for v in vals) + f" | {c['paper_gains']['lqr']:.1f} | "
                f"{c['paper_gains']['flc']:.1f} | {c['paper_gains']['pid']:.1f} |"
            )
    lines.append(
        "\n**Measured feedback gains** (on the axis controllers, first seed; kp N/rad, ki N/(rad s), kd N s/rad)\n"
    )
    lines.append("| design | elevation kp | ki | kd | pitch kp | ki | kd |\n|---|---|---|---|---|---|---|")
    for name, g in result["measured_gains"].items():
        e, p = g["elevation"], g["pitch"]
        lines.append(
            f"| {name} | {e['kp']:.3g} | {e['ki']:.3g} | {e['kd']:.3g} | {p['kp']:.3g} | {p['ki']:.3g} | {p['kd']:.3g} |"
        )
    lines.append("\n**What the study concludes** (sentences written by `uotcs verdict` from the numbers above)\n")
    lines.extend(f"- {s}" for s in result["conclusions"])
    env = result.get("environment") or {}
    if env:
        lines.append("\n*Made with " + ", ".join(f"{k} {v}" for k, v in env.items()) + "*")
    return "\n".join(lines) + "\n"


def plot_verdict(result: dict, path) -> Path:
    """Heat maps of the FLC-vs-PID and FLC-vs-2-DOF-PID winner over plant x manoeuvre."""
    from .plotting import _pyplot

    plt = _pyplot()
    plants, manoeuvres = list(result["plants"]), list(result["manoeuvres"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 0.45 * len(plants) + 2.2), squeeze=False)
    for ax, (a, b, question) in zip(axes[0], PAIRS[:2]):
        key = f"{a}|{b}"
        grid = np.zeros((len(plants), len(manoeuvres)))
        for i, p in enumerate(plants):
            for j, m in enumerate(manoeuvres):
                c = result["cells"][f"{p}|{m}"]["pairs"][key]
                grid[i, j] = {a: 1.0, b: -1.0, None: 0.0}[c["winner"]]
                text = "≈" if c["winner"] is None else f"{_short(c['winner'])}\n{max(c['ratio'], 1 / c['ratio']):.2f}×"
                ax.text(j, i, text, ha="center", va="center", fontsize=7)
        ax.imshow(grid, cmap="coolwarm_r", vmin=-1.5, vmax=1.5, aspect="auto")
        ax.set_xticks(
            range(len(manoeuvres)),
            [m + ("*" if result["manoeuvres"][m] == "tuned on" else "") for m in manoeuvres],
            fontsize=8,
        )
        ax.set_yticks(range(len(plants)), plants, fontsize=8)
        ax.set_title(f"{question}\nblue: {_short(a)} wins, red: {_short(b)} wins, white: no clear winner", fontsize=9)
    fig.suptitle(f"Who wins where (tuned, {len(result['seeds'])} seeds; * = the manoeuvre tuned on)", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_verdict(result: dict, out_dir) -> dict[str, Path]:
    """verdict.json, verdict.md and verdict.png in ``out_dir``."""
    import json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "verdict.json", "md": out / "verdict.md", "png": out / "verdict.png"}
    paths["json"].write_text(json.dumps(result, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    paths["md"].write_text(verdict_markdown(result), encoding="utf-8")
    plot_verdict(result, paths["png"])
    return paths


# --- what the docs and lessons say, generated ------------------------------------------------------


def headline(result: dict) -> str:
    """The README's first caption: fig. 11 a1 at the paper's gains, FLC against PID and the
    2-DOF PID, with the caveats and the study's count of wins (numbers computed here)."""
    from .scenarios import get_scenario, run_curve

    sc = get_scenario("fig11")
    a1 = sc.curve("a1")
    os = {}
    for kind in ("flc", "pid", "pid2dof"):
        curve = replace(a1, controller=replace(a1.controller, elevation=kind, pitch=kind))
        os[kind] = run_curve(sc, curve).metrics["elevation"].overshoot_pct
    cells = result["cells"].values()
    flc = sum(c["pairs"]["flc|pid"]["winner"] == "flc" for c in cells)
    pid = sum(c["pairs"]["flc|pid"]["winner"] == "pid" for c in cells)
    return (
        f"Fig. 11 by hand: the FLC (solid) against a PID ghost on the same −30° → 0° step — "
        f"{os['flc']:.1f} % vs {os['pid']:.1f} % overshoot, shown live beside the plots. Both fly the paper's "
        f"gains, and the FLC's scale S and integral ki were chosen on this very figure; a 2-DOF PID (setpoint "
        f"weight b = 0.5, the PID's own gains) overshoots {os['pid2dof']:.1f} %. Tuned alike, the FLC beats the "
        f"PID in {flc} and the PID the FLC in {pid} of the verdict study's {len(result['cells'])} rig/manoeuvre "
        f'cells (docs/reproduction.md, "The verdict").'
    )


def short_summary(result: dict) -> str:
    """The verdict in a few lines (README, lessons, controllers.md): per question the wins
    of each side on the paper rig and on the bench variants, and the manoeuvre they share
    when all of one side's wins are on one manoeuvre. The cell-by-cell list is in
    docs/reproduction.md (``conclusions``)."""
    cells = list(result["cells"].values())
    family = {p: v["tuned_on"] for p, v in result["plants"].items()}
    n_bench = sum(f == "bench" for f in family.values())
    parts = []
    for pair in result["pairs"]:
        a, b = pair["a"], pair["b"]
        key = f"{a}|{b}"
        sides = []
        for k in (a, b):
            won = [c for c in cells if c["pairs"][key]["winner"] == k]
            on_paper = sum(family[c["plant"]] == "paper" for c in won)
            text = f"the {_title(k)} {len(won)}"
            if won:
                text += f" ({on_paper} on the paper rig, {len(won) - on_paper} on the bench variants"
                ms = {c["manoeuvre"] for c in won}
                text += f", all on {ms.pop()})" if len(ms) == 1 else ")"
            sides.append(text)
        ties = len(cells) - sum(c["pairs"][key]["winner"] is not None for c in cells)
        parts.append(f"**{pair['question']}**: {sides[0]}, {sides[1]}, no clear winner {ties}")
    return (
        f"The verdict study (`uotcs verdict`; {len(cells)} cells: the paper rig and {n_bench} bench variants × "
        f"{len(result['manoeuvres'])} manoeuvres; every kind tuned alike on fig13 with {len(result['seeds'])} "
        f"seeds, anti-windup on; a cell is won only when every seed of one side beats every seed of the other) "
        f"counts these wins — " + "; ".join(parts) + '. Cell by cell: docs/reproduction.md, "The verdict".'
    )


#: The generated blocks of the docs, the README and the lessons: file -> block names; ``publish`` writes them.
GENERATED = {
    "README.md": ("verdict-caption", "verdict-summary"),
    "docs/controllers.md": ("verdict-summary",),
    "lessons/fair_fight.toml": ("verdict-summary",),
    "lessons/flc_advantage.toml": ("verdict-summary",),
}


def block(name: str, result: dict) -> str:
    return {"verdict-caption": lambda: f"*{headline(result)}*", "verdict-summary": lambda: short_summary(result)}[
        name
    ]()


def _markers(name: str, path: str | None) -> tuple[str, str]:
    """A block's fences: HTML comments in markdown files; in a lesson's text (TOML), markdown
    link references, which render as nothing whatever the lesson's markdown allows."""
    if path is not None and str(path).endswith(".toml"):
        return f"[//]: # (generated:{name})", f"[//]: # (/generated:{name})"
    return f"<!-- generated:{name} -->", f"<!-- /generated:{name} -->"


def replace_block(text: str, name: str, body: str, path: str | None = None) -> str:
    """``text`` with the block ``name`` (fenced as ``_markers`` says) holding ``body``."""
    import re

    start, end = _markers(name, path)
    pattern = re.compile(re.escape(start) + r"\n.*?\n" + re.escape(end), re.S)
    if not pattern.search(text):
        raise ValueError(f"no block {start} … {end} in {path or 'the text'}")
    return pattern.sub(lambda _: f"{start}\n{body}\n{end}", text)


def read_block(text: str, name: str, path: str | None = None) -> str:
    """The body of block ``name`` in ``text``."""
    start, end = _markers(name, path)
    i, j = text.index(start) + len(start) + 1, text.index(end)
    return text[i : j - 1]


def publish(result: dict, root) -> list[Path]:
    """Write the generated blocks of ``GENERATED`` under the repository ``root``."""
    root = Path(root)
    written = []
    for rel, names in GENERATED.items():
        path = root / rel
        text = path.read_text(encoding="utf-8")
        for name in names:
            text = replace_block(text, name, block(name, result), rel)
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written
