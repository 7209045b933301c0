"""The fair fight's outputs: the report section, the plots and the ``uotcs tune`` command.

The study itself (batch closed loop, tuning, robustness) is ``uotcs_core.fairfight``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..control import ControllerConfig
from ..signals import CONTROLLED_AXES
from .fairfight import BUDGETS, SEEDS, fair_fight, run_manoeuvre
from .provenance import environment

__all__ = ["report_section", "plot_results", "run_tune"]


def _fmt(v, unit=""):
    return "∞" if v is None else f"{v:.1f}{unit}"


def _answer(res: dict) -> str:
    """The one honest sentence, decided by the numbers of this run."""
    c, rb = res["controllers"], res["robustness"]["controllers"]
    if "PID (tuned)" not in c:
        return "No PID was tuned in this run, so the question stays open."
    J = {k: v["objective"] for k, v in c.items()}
    fp, pt, ft = J["FLC (paper gains)"], J["PID (tuned)"], J.get("FLC (tuned)")
    if fp <= pt:
        head = (
            f"**Yes: the paper's conclusion survives a tuned PID** — the tuned PID (J = {pt:.0f}) does not beat "
            f"the FLC with the paper's gains (J = {fp:.0f})"
        )
    elif ft is not None and ft <= pt:
        head = (
            f"**The paper's conclusion survives a tuned PID only in part: the tuned PID (J = {pt:.0f}) beats "
            f"the FLC with the paper's gains (J = {fp:.0f}); the FLC is ahead again only when it is tuned too "
            f"(J = {ft:.0f})**"
        )
    else:
        head = (
            f"**No, the paper's conclusion does not survive a tuned PID: it (J = {pt:.0f}) beats the FLC with "
            f"the paper's gains (J = {fp:.0f})" + (f" and the tuned FLC (J = {ft:.0f})**" if ft is not None else "**")
        )
    n = res["robustness"]["n_rigs"]
    tail = f". Over the {n} perturbed rigs (95th-percentile elevation overshoot; rigs that never settle): " + "; ".join(
        f"{k} {_fmt(rb[k]['percentiles']['elevation_overshoot_pct'][2], ' %')}, {rb[k]['failures']} of {n}"
        for k in ("FLC (paper gains)", "FLC (tuned)", "PID (tuned)")
        if k in rb
    )
    quick = (
        f" ({res.get('budget')} budget: a smoke test, not a verdict)" if res.get("budget") in ("quick", "smoke") else ""
    )
    by_seed = res.get("tune_by_seed", {})
    seeds = ""
    if len(by_seed) > 1 and all({"pid", "flc"} <= set(v) for v in by_seed.values()):
        wins = sum(v["flc"]["objective"] < v["pid"]["objective"] for v in by_seed.values())
        J = {k: [v[k]["objective"] for v in by_seed.values()] for k in ("pid", "flc")}
        wider = "PID" if max(J["pid"]) - min(J["pid"]) > max(J["flc"]) - min(J["flc"]) else "FLC"
        seeds = (
            f" Across the {len(by_seed)} seeds the tuned FLC beats the tuned PID in {wins} of "
            f"{len(by_seed)}; the {wider}'s result depends more on the seed (PID J "
            f"{min(J['pid']):.0f}–{max(J['pid']):.0f}, FLC J {min(J['flc']):.0f}–{max(J['flc']):.0f})."
        )
    return head + tail + "." + quick + seeds


def report_section(results=None, *, img_dir: str | Path | None = None, progress=None, plant: str = "paper") -> str:
    """Markdown section "A fair fight", generated from ``results``: ``fair_fight()``'s dict,
    the path of its JSON, or None to run the full study (~1.5-2 min). With ``img_dir`` the
    ``fairfight_*.png`` plots are written there and linked as ``img/<name>``."""
    if results is None:
        results = fair_fight(progress=progress, plant=plant, seeds=SEEDS)
    elif isinstance(results, (str, Path)):
        results = json.loads(Path(results).read_text(encoding="utf-8"))
    rb = results["robustness"]
    lines = [
        "## A fair fight: tuned PID vs FLC, and robustness",
        "",
        f"Manoeuvre: {results['manoeuvre']}; anti-windup on for every controller; rig: "
        f"`{results.get('plant', 'paper')}`. Objective: J = ITAE_elev + ITAE_pitch [deg s², from t = 0] "
        f"+ {results['overshoot_weight']:g} · (OS² + US², both axes) [over- and undershoot in %] + "
        f"{results['weights']['thrust_rate']:g} · mean |dF/dt| [N/s, both motors], on the 100 Hz record. "
        "Both kinds tuned by differential evolution (scipy; one batch run per generation; seeded; started "
        "from the default gains) — `uotcs tune`, `uotcs_core/experiments/fairfight.py`.",
        "",
        "Equal treatment:",
        "",
        "| | PID | FLC |",
        "|---|---|---|",
        "| objective | J above | J above |",
        f"| budget | {BUDGETS[results['budget']]['members']} members × {BUDGETS[results['budget']]['maxiter']} "
        f"generations | the same |",
        "| effective gains searched (per axis) | kp, ki, kd ∈ [0.005, 50] (log) | the same kp, ki, kd of its "
        "linear twin (u ≈ S·ko·(a·ke·e + b·kde·ė) + S·ko·ki∫U) |",
        "| shape parameters searched | filter tf ∈ [0.001, 1] s, tracking tt ∈ [0.01, 100] s (log) | output "
        "gain ko ∈ [0.02, 200] (log): how deep into the rule surface it works |",
        f"| seeds | {', '.join(str(s) for s in results.get('seeds', [results['seed']]))} | the same |",
        "",
        "| tuned | elevation gains | pitch gains | J: start → tuned | evaluations | time |",
        "|---|---|---|---:|---:|---:|",
    ]
    for kind, tr in results["tune"].items():
        g = {
            a: ", ".join(f"{k} = {v:.3g}" for k, v in tr["gains"][a].items()) if tr["gains"] else "defaults"
            for a in CONTROLLED_AXES
        }
        lines.append(
            f"| {kind.upper()} | {g['elevation']} | {g['pitch']} | {tr['start_objective']:.1f} → "
            f"{tr['objective']:.1f} | {tr['evaluations']} | {tr['seconds']:.0f} s |"
        )
    by_seed = results.get("tune_by_seed", {})
    if len(by_seed) > 1:
        lines += [
            "",
            "Spread over seeds (the tuning repeated; the nominal and robustness rows below use seed "
            f"{results['seed']}):",
            "",
            "| tuned | " + " | ".join(f"J, seed {s}" for s in by_seed) + " | min – max |",
            "|---|" + "---:|" * (len(by_seed) + 1),
        ]
        for kind in results["tune"]:
            Js = [by_seed[s][kind]["objective"] for s in by_seed]
            lines.append(
                f"| {kind.upper()} | " + " | ".join(f"{j:.1f}" for j in Js) + f" | {min(Js):.1f} – {max(Js):.1f} |"
            )
    lines += [
        "",
        "Nominal rig (settling: 2 % band):",
        "",
        "| controller | J | elev. over- / undershoot | elev. settling | elev. ITAE | pitch over- / undershoot "
        "| pitch settling | pitch ITAE | thrust rate |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, c in results["controllers"].items():
        e, p = c["metrics"]["elevation"], c["metrics"]["pitch"]
        lines.append(
            f"| {name} | {c['objective']:.1f} | {_fmt(e['overshoot_pct'])} / {_fmt(e['undershoot_pct'], ' %')} | "
            f"{_fmt(e['settling_time_s'], ' s')} | {e['itae']:.1f} | {_fmt(p['overshoot_pct'])} / "
            f"{_fmt(p['undershoot_pct'], ' %')} | {_fmt(p['settling_time_s'], ' s')} | {p['itae']:.1f} | "
            f"{c['thrust_rate']:.3f} N/s |"
        )
    lines += [
        "",
        f"Robustness: {rb['n_rigs']} rigs, each mass, inertia and length × U(1 ± {rb['spread']:g}) "
        f"(seed {rb['seed']}), Lw re-balanced by eq. (8) at −30° per rig"
        + (
            "; each bench with its own rotor lag (± the same spread) and encoders (2048, 4096 or 8192 counts)"
            if results.get("plant") == "bench"
            else ""
        )
        + "; controllers designed on the nominal rig. Percentiles 5 / 50 / 95 (order statistics); a failure "
        "never settles on an axis.",
        "",
        "| controller | elev. overshoot [%] | elev. settling [s] | pitch overshoot [%] | pitch settling [s] "
        "| failures |",
        "|---|---|---|---|---|---:|",
    ]
    for name, r in rb["controllers"].items():
        cells = [
            " / ".join(_fmt(v) for v in r["percentiles"][f"{a}_{m}"])
            for a in CONTROLLED_AXES
            for m in ("overshoot_pct", "settling_time_s")
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {r['failures']} / {rb['n_rigs']} |")
    lines += ["", _answer(results), ""]
    if img_dir is not None:
        lines += [f"![{png.stem}](img/{png.name})" for png in plot_results(results, img_dir)] + [""]
    return "\n".join(lines)


def plot_results(results: dict, out_dir: str | Path) -> list[Path]:
    """``fairfight_robustness.png`` (boxplots, whiskers 5-95 %) and ``fairfight_responses.png``."""
    from .plotting import _pyplot

    plt, out = _pyplot(), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rb = results["robustness"]["controllers"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
    for ax, (a, m) in zip(
        axes.ravel(), [(a, m) for a in CONTROLLED_AXES for m in ("overshoot_pct", "settling_time_s")]
    ):
        data = [[v for v in r["values"][f"{a}_{m}"] if v is not None] for r in rb.values()]
        ax.boxplot(data, whis=(5, 95))
        fails = [
            f"\n{len(r['values'][f'{a}_{m}']) - len(d)} fail" if m == "settling_time_s" else ""
            for r, d in zip(rb.values(), data)
        ]
        ax.set_xticks(range(1, len(rb) + 1), [k + f for k, f in zip(rb, fails)], fontsize=7)
        ax.set_title(f"{a} {m.replace('_pct', ' [%]').replace('_time_s', ' time [s]')}", fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"{results['robustness']['n_rigs']} rigs, masses and inertias ±{100 * results['robustness']['spread']:.0f} %",
        fontsize=10,
    )
    fig.tight_layout()
    paths = [out / "fairfight_robustness.png", out / "fairfight_responses.png"]
    fig.savefig(paths[0], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, c in results["controllers"].items():
        run = run_manoeuvre(ControllerConfig(**c["config"]))
        for ax, idx in zip(axes, (1, 2)):
            ax.plot(run.t, np.degrees(run.x[0, :, idx]), lw=1.3, label=name)
    for ax, a, idx in zip(axes, CONTROLLED_AXES, (1, 2)):
        ax.axhline(math.degrees(run.ref[idx]), color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{a} [deg]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time [s]")
    fig.suptitle("fig. 11/13 manoeuvre, nominal rig, saturation on", fontsize=10)
    fig.tight_layout()
    fig.savefig(paths[1], dpi=110)
    plt.close(fig)
    return paths


def run_tune(
    *,
    kind: str = "both",
    rigs: int | None = None,
    seed: int = 0,
    budget: str = "full",
    out: Path,
    progress=print,
    plant: str = "paper",
) -> int:
    """``uotcs tune``: the study, ``out/fairfight.json`` (with the "environment" it was made in),
    the section on stdout and the plots."""
    rigs = rigs if rigs is not None else (200 if budget == "full" else 32)
    res = fair_fight(
        ("pid", "flc") if kind == "both" else (kind,),
        n_rigs=rigs,
        seed=seed,
        budget=budget,
        progress=progress,
        plant=plant,
    )
    out = Path(out)
    res = {**res, "environment": environment()}  # where the numbers were made (provenance.py)
    (out / "fairfight.json").write_text(json.dumps(res, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    print("\n" + report_section(res))
    for png in plot_results(res, out):
        print(f"wrote {png}")
    print(f"wrote {out / 'fairfight.json'} ({res['seconds']:.0f} s in all)")
    return 0
