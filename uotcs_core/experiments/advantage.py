"""Where the FLC's advantage comes from: the FLC against its linear twins, on two rigs.

The paper's FLC beats its PID on figs 11 and 13. Two twins separate what the fuzzy rules
do from what the controller's structure does:

* ``flc-linear`` — the same controller with the rule surface replaced by its slope at the
  origin (same gains, the same integral of U, the same saturation): what stays is structure;
* ``pid2dof`` — the PID with setpoint weighting (b = 0.5): the integral of U contains −ẏ,
  so the FLC's law acts like a PID whose P term sees only part of a setpoint step.

Every curve flies the paper's curve a1 (saturation on, as the paper's figures) with the
controller swapped, on the ``paper`` (ideal) and the ``bench`` rig. ``scale_ki_table``
shows how the two free constants of our FLC reading were chosen on fig. 11 a1.
``uotcs report --section advantage`` writes the section; every number comes from here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..control import KIND_TITLES, PAPER_GAINS
from ..control.flc import ACTUATOR_SCALE, FuzzyAxis, rule_base
from ..control.helicopter import HelicopterController, Mixer
from .scenarios import get_scenario, run_curve

__all__ = [
    "KINDS",
    "PLANT_NAMES",
    "SCALES",
    "INTEGRAL_GAINS",
    "Row",
    "comparison",
    "scale_ki_table",
    "conclusions",
    "section",
]

KINDS = ("flc", "flc-linear", "pid", "pid2dof")
PLANT_NAMES = ("paper", "bench")
FIGURES = {"fig11": ("elevation",), "fig13": ("elevation", "pitch")}
SCALES = (0.12, 0.15, 0.18, 0.21, 0.24)  # N per controller unit (S)
INTEGRAL_GAINS = (0.25, 0.5, 1.0, 2.0)  # 1/s (ki of the fuzzy output)


@dataclass(frozen=True)
class Row:
    figure: str
    kind: str
    plant: str
    saturation: bool
    metrics: dict  # axis -> (overshoot %, undershoot %, settling s)
    trajectory: object = None


def _metrics(result, axes) -> dict:
    out = {}
    for axis in axes:
        m = result.metrics[axis]
        out[axis] = (m.overshoot_pct, m.undershoot_pct, m.settling_time_s)
    return out


def comparison(plants=PLANT_NAMES, progress=None) -> list[Row]:
    """Figs 11 and 13 (curve a1, and a1 without saturation) for every kind on every rig."""
    rows = []
    for fig, axes in FIGURES.items():
        sc = get_scenario(fig)
        a1 = sc.curve("a1")
        for plant in plants:
            if progress is not None:
                progress(f"advantage: {fig} on the {plant} rig")
            for kind in KINDS:
                for saturation in (True, False):
                    curve = replace(
                        a1, controller=replace(a1.controller, elevation=kind, pitch=kind), saturation=saturation
                    )
                    res = run_curve(sc, curve, plant=plant)
                    rows.append(Row(fig, kind, plant, saturation, _metrics(res, axes), res.trajectory))
    return rows


def _flc_with(scale: float, ki: float):
    """The fig. 11 a1 FLC with another actuator scale S and integral gain ki (unbuilt)."""

    def build(params, saturation, initial_thrust):
        axes = [
            FuzzyAxis(rule_base(a), **{**PAPER_GAINS[a], "ki": ki}, scale=scale, anti_windup=False)
            for a in ("elevation", "pitch")
        ]
        return HelicopterController(*axes, mixer=Mixer(0.5), saturation=saturation, initial_thrust=initial_thrust)

    return build


def scale_ki_table() -> dict:
    """fig. 11 a1 elevation (overshoot %, settling s) for every S × ki (the paper rig)."""
    sc = get_scenario("fig11")
    a1 = sc.curve("a1")
    return {
        (s, k): _metrics(run_curve(sc, a1, controller=_flc_with(s, k)), ("elevation",))["elevation"]
        for s in SCALES
        for k in INTEGRAL_GAINS
    }


def _pick(rows, fig, kind, plant, saturation=True, axis="elevation", index=0):
    for r in rows:
        if (r.figure, r.kind, r.plant, r.saturation) == (fig, kind, plant, saturation):
            return r.metrics[axis][index]
    raise KeyError((fig, kind, plant, saturation))


def conclusions(rows) -> list[str]:
    """What survives, in words decided by the numbers of ``rows``."""

    def os(fig, kind, plant, sat=True, axis="elevation"):
        return _pick(rows, fig, kind, plant, sat, axis)

    out = []
    for plant in PLANT_NAMES:
        flc, twin, pid, pid2 = (os("fig11", k, plant) for k in KINDS)
        flc_free, twin_free = os("fig11", "flc", plant, False), os("fig11", "flc-linear", plant, False)
        beats_pid = flc < pid
        out.append(
            f"**{plant} rig, fig. 11:** the FLC overshoots {flc:.1f} % against the PID's {pid:.1f} % — the paper's "
            f"claim {'holds' if beats_pid else 'does not hold'} here. Its linear twin overshoots {twin:.1f} % with "
            f"saturation and {twin_free:.1f} % without (FLC {flc_free:.1f} %): "
            + (
                "without saturation the twin does what the FLC does, so there the advantage is the structure, "
                "not the rules; "
                if abs(twin_free - flc_free) < 2.0
                else "the rules matter even without saturation; "
            )
            + ("with saturation the rules help. " if twin > flc + 1.0 else "with saturation too the rules add little. ")
            + f"The 2-DOF PID (b = 0.5) overshoots {pid2:.1f} %"
            + (" — setpoint weighting alone removes the PID's overshoot." if pid2 < min(pid, 2.0) else ".")
        )
    flc13 = {p: (os("fig13", "flc", p), os("fig13", "pid", p), os("fig13", "pid2dof", p)) for p in PLANT_NAMES}
    out.append(
        "**fig. 13 (elevation with a pitch step, saturation on):** "
        + "; ".join(f"{p}: FLC {a:.1f} %, PID {b:.1f} %, 2-DOF PID {c:.1f} %" for p, (a, b, c) in flc13.items())
        + "."
    )
    return out


def plot(rows, path) -> Path:
    """``advantage.png``: figs 11 and 13 elevation, the four kinds, paper and bench, saturation on."""
    from .plotting import _pyplot

    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True, sharey="row")
    styles = {"flc": "-", "flc-linear": "--", "pid": "-.", "pid2dof": ":"}
    for i, figure in enumerate(FIGURES):
        for j, plant in enumerate(PLANT_NAMES):
            ax = axes[i, j]
            for r in rows:
                if (r.figure, r.plant, r.saturation) == (figure, plant, True):
                    ax.plot(
                        r.trajectory.t,
                        np.degrees(r.trajectory.x[:, 1]),
                        styles[r.kind],
                        lw=1.3,
                        label=KIND_TITLES[r.kind],
                    )
            ax.axhline(0.0, color="k", lw=0.6)
            ax.set_title(f"{figure} a1, {plant} rig", fontsize=9)
            ax.grid(alpha=0.3)
        axes[i, 0].set_ylabel("elevation [deg]")
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def section(img_dir=None, progress=None) -> str:
    """The markdown section "Where the FLC's advantage comes from" (``uotcs report``);
    with ``img_dir`` its plot is written there as ``advantage.png``."""
    rows = comparison(progress=progress)
    if progress is not None:
        progress("advantage: the S × ki table")
    table = scale_ki_table()
    lines = [
        "## Where the FLC's advantage comes from",
        "",
        "Curve a1 of figs 11 and 13 with the controller swapped, all else equal (the paper's gains, no "
        "anti-windup as in its fig. 3b, saturation [0, 0.5] N per motor unless marked *free*): the FLC, its "
        "linear twin `flc-linear` (the rule surface replaced by its slope at the origin), the PID (pole "
        "placement) and the 2-DOF PID `pid2dof` (the same gains, setpoint weight b = 0.5). `paper` is the "
        "paper's ideal rig; `bench` adds a 50 ms rotor lag, a 0.01 N dead zone and 4096-count encoders with "
        'a filtered-difference rate (docs/controllers.md, "The bench rig"). Overshoot / undershoot in % of '
        "the step, 2 % settling time in s (∞: never settles).",
        "",
    ]
    for fig, axes in FIGURES.items():
        head = " | ".join(f"{a} ({'sat' if s else 'free'})" for a in axes for s in (True, False))
        lines += [f"### {fig}", "", f"| controller | rig | {head} |", "|---|---|" + "---:|" * (2 * len(axes))]
        for kind in KINDS:
            for plant in PLANT_NAMES:
                cells = []
                for a in axes:
                    for s in (True, False):
                        o, u, ts = (_pick(rows, fig, kind, plant, s, a, i) for i in range(3))
                        cells.append(f"{o:.1f} / {u:.1f} % · {_fmt_s(ts)}")
                lines.append(f"| {KIND_TITLES[kind]} | {plant} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += [
        "### How S and ki were chosen",
        "",
        "Our reading of fig. 4 has two constants the paper does not print: the actuator scale S (N per "
        f"controller unit; we use S = {ACTUATOR_SCALE:g}) and the integral gain ki of the fuzzy output "
        "(we use 0.5 1/s). Both were chosen by scoring candidates on fig. 11 a1 — the figure the headline "
        "comparison is made on. Elevation overshoot % / settling s on fig. 11 a1 (paper rig):",
        "",
        "| S \\ ki | " + " | ".join(f"{k:g} 1/s" for k in INTEGRAL_GAINS) + " |",
        "|---:|" + "---:|" * len(INTEGRAL_GAINS),
    ]
    for s in SCALES:
        lines.append(
            f"| {s:g} N | "
            + " | ".join(f"{table[(s, k)][0]:.1f} % · {_fmt_s(table[(s, k)][2])}" for k in INTEGRAL_GAINS)
            + " |"
        )
    zero = [s for s in SCALES if table[(s, 0.5)][0] == 0.0]
    lines += [
        "",
        (
            f"With ki = 0.5, S ≤ {max(zero):g} N gives exactly 0.0 % overshoot and larger S do not; with "
            "ki ≥ 1 the FLC overshoots about as much as the PID. "
            if zero
            else ""
        )
        + "The 0.0 % of fig. 11 a1 depends on these choices: read it as a property of our reading of fig. 4, "
        "not of fuzzy control.",
        "",
        "### What survives",
        "",
    ]
    lines += [f"- {c}" for c in conclusions(rows)] + [""]
    if img_dir is not None:
        Path(img_dir).mkdir(parents=True, exist_ok=True)
        lines += [f"![advantage](img/{plot(rows, Path(img_dir) / 'advantage.png').name})", ""]
    return "\n".join(lines)


def _fmt_s(v) -> str:
    return "∞" if v is None or not math.isfinite(v) else f"{v:.1f} s"
