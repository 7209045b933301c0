"""The studio tab's tables as HTML: the specs, the run list, a run's per-event metrics,
the linear analysis (poles with ωn and ζ, margins, notes) and a flight's check.

They are also the text alternative of the studio's charts: every number a chart shows is
in one of these tables. Everything here is plain functions of the core's results (no
viser), each cell escaped; the numbers are the headless API's, formatted once here.
"""

from __future__ import annotations

import math
from html import escape

from uotcs_core.control import ControllerConfig
from uotcs_core.experiments.lessons.schema import metric_label
from uotcs_core.experiments.studio.run import anti_windup_words

from ..live.own_controller import OwnConfig

__all__ = [
    "STUDIO_CSS",
    "fmt",
    "specs_table",
    "runlist_table",
    "events_table",
    "poles_table",
    "margins_table",
    "notes_list",
    "flight_table",
    "gains_text",
]

# One small style block of the studio's own (classes "lab-studio-…", clear of viser's).
STUDIO_CSS = """<style>
.lab-studio { border-collapse: collapse; width: 100%; font-size: 0.8em; margin: 0.2em 0 0.6em 0; }
/* never wider than the panel (issue 24): a cell's long word may break, a heading's may not */
.lab-studio td { overflow-wrap: anywhere; }
.lab-studio th { overflow-wrap: normal; hyphens: auto; }
.lab-studio caption { text-align: left; font-weight: 600; padding: 0.2em 0; color: #222; }
.lab-studio th, .lab-studio td { border: 1px solid #ccc; padding: 2px 4px; vertical-align: top; text-align: left; }
.lab-studio th { background: #f1f3f5; color: #111; }
.lab-studio ul { margin: 0; padding-left: 1.1em; }
.lab-studio .lab-pass { color: #1b5e20; font-weight: 600; }
.lab-studio .lab-fail { color: #b00020; font-weight: 600; }
.lab-studio-note { font-size: 0.8em; color: #333; padding: 0 0.3em; }
</style>"""


def fmt(value: float, unit: str = "", digits: int = 4) -> str:
    """A measured value for a table: 4 significant digits, ∞ and n/a spelled out."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if math.isinf(value):
        return "∞"
    text = f"{value:.{digits}g}"
    return f"{text} {unit}".strip() if unit else text


def _table(caption: str, head: list[str], rows: list[list[str]], raw: bool = False) -> str:
    """A captioned table; cells are escaped unless ``raw`` (then the caller escaped them)."""
    cell = (lambda c: c) if raw else escape
    th = "".join(f'<th scope="col">{escape(h)}</th>' for h in head)
    body = "".join("<tr>" + "".join(f"<td>{cell(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return (
        f'<table class="lab-studio"><caption>{escape(caption)}</caption><thead><tr>{th}</tr></thead>'
        f"<tbody>{body}</tbody></table>"
    )


def _verdict(passed: bool) -> str:
    return '<span class="lab-pass">PASS</span>' if passed else '<span class="lab-fail">FAIL</span>'


# ---------------------------------------------------------------------------- specs
def specs_table(specs, test_title: str) -> str:
    """The specs in force: number, what, limit with its unit."""
    if not specs:
        return f'<p class="lab-studio-note">No specifications for “{escape(test_title)}”: add some below.</p>'
    rows = [[str(k), s.words(), f"≤ {s.max:g} {s.unit}"] for k, s in enumerate(specs, start=1)]
    return _table(f"Specifications ({test_title})", ["#", "specification", "limit"], rows)


# ---------------------------------------------------------------------------- designs
def gains_text(design) -> str:
    """What a design changes from the defaults: gains and options, e.g. 'elevation kp 2'."""
    if not isinstance(design, ControllerConfig) or isinstance(design, OwnConfig):
        return "in its file"
    parts = [
        f"{group} " + ", ".join(f"{k} {v:g}" for k, v in sorted(g.items()))
        for group, g in sorted(design.gains.items())
        if g
    ]
    default = ControllerConfig()
    for name in ("share", "feedforward", "period"):
        if getattr(design, name) != getattr(default, name):
            parts.append(f"{name} {getattr(design, name)}")
    if design.rule_table != default.rule_table:
        parts.append("rule table " + (design.rule_table if isinstance(design.rule_table, str) else "custom"))
    # always said: the same manoeuvre gives other numbers with and without it (issue 23)
    return "; ".join(parts or ["default gains"]) + "; " + anti_windup_words(design)


# ---------------------------------------------------------------------------- the run list
def runlist_table(entries) -> str:
    """One row per run: ``entries`` = (id, name, TestRun, design, flight note or "")."""
    if not entries:
        return '<p class="lab-studio-note">No runs yet: choose a test and press <b>simulate</b>.</p>'
    rows = []
    for k, name, run, design, flown in entries:
        n_pass = sum(r.passed for r in run.results)
        items = "".join(
            f"<li>{_verdict(r.passed)} {escape(r.spec.words())}: {escape(fmt(r.value, r.spec.unit))}"
            + (f" (event {r.event})" if r.event is not None else "")
            + "</li>"
            for r in run.results
        )
        result = f"{_verdict(run.passed)} {n_pass}/{len(run.results)}<ul>{items}</ul>" if run.results else "no specs"
        rows.append(
            [
                str(k),
                escape(run.test.title),
                escape(run.label) + f"<br>{escape(run.plant)} rig",
                escape(gains_text(design)),
                result,
                escape(flown or ""),
            ]
        )
    return _table(
        "Run list (the text of the overlay chart)",
        ["run", "test", "controller", "gains and options", "specifications", "flown live"],
        rows,
        raw=True,
    )


def events_table(run_id: int, run) -> str:
    """Every metric of one run, per event (event 0 = the whole run)."""
    units = {"pct": "%", "s": "s", "deg": "deg", "N": "N"}
    rows = []
    for r in run.metric_rows():
        unit = units.get(r["metric"].rsplit("_", 1)[-1], "")
        rows.append([str(r["event"]), r["what"], r["axis"], metric_label(r["metric"]), fmt(r["value"], unit)])
    return _table(
        f"Run {run_id}: metrics per event ({run.test.title}, {run.label})",
        ["event", "what", "axis", "metric", "value"],
        rows,
    )


# ---------------------------------------------------------------------------- analysis
def poles_table(analysis) -> str:
    """Closed-loop poles, slowest first (one of each complex pair), with ωn and ζ."""
    rows = []
    for p, wn, z in analysis.pole_rows():
        pole = f"{p.real:.4g}" + (f" ± {abs(p.imag):.4g}j" if abs(p.imag) > 1e-9 else "")
        rows.append([pole, fmt(wn), fmt(z, digits=3)])
    stable = "stable" if analysis.stable else "NOT stable"
    return _table(
        f"Closed-loop poles of {analysis.label} at {analysis.elevation_deg:g}° ({stable})",
        ["pole [1/s]", "ωn [rad/s]", "ζ"],
        rows,
    )


def margins_table(analysis) -> str:
    """Gain and phase margin of each loop, broken at the rig's input."""
    rows = []
    for name, m in analysis.loops.items():
        gm = (
            "∞ (no phase crossover)"
            if math.isinf(m.gain)
            else f"{m.gain:.4g} ({m.gain_db:.2f} dB) at {m.w_gain:.4g} rad/s"
        )
        pm = "∞ (no gain crossover)" if math.isinf(m.phase_deg) else f"{m.phase_deg:.2f}° at {m.w_phase:.4g} rad/s"
        rows.append([name, gm, pm])
    return _table(
        "Loop margins (broken at the rig's input, the other loop closed)", ["loop", "gain margin", "phase margin"], rows
    )


def notes_list(analysis) -> str:
    """Where the linear analysis holds (the FLC's twin, saturation, sampling)."""
    items = "".join(f"<li>{escape(n)}</li>" for n in analysis.notes)
    head = (
        f"{escape(analysis.test)}: {escape(analysis.label)} on the {escape(analysis.plant)} rig, linearised at "
        f"elevation {analysis.elevation_deg:g}°, pitch {analysis.pitch_deg:g}°, {analysis.thrust_N:.4g} N per motor"
    )
    return f'<div class="lab-studio-note"><p>{head}</p><ul>{items}</ul></div>'


# ---------------------------------------------------------------------------- a flight
def flight_table(check) -> str:
    """The flight's specs beside the instant run's, both measured at the record's samples."""
    rows = [
        [
            r_live.spec.words(),
            fmt(r_inst.value, r_inst.spec.unit),
            fmt(r_live.value, r_live.spec.unit),
            "PASS" if r_live.passed else "FAIL",
            "yes" if _same(r_inst.value, r_live.value) else "NO",
        ]
        for r_inst, r_live in zip(check.instant.results, check.flight.results)
    ]
    return _table(
        f"Flight of run {check.run_id}: {check.samples} samples at 50 Hz, largest state difference "
        f"{check.max_difference:.3g} — {'identical' if check.identical else 'NOT identical'}",
        ["specification", "instant run", "flown live", "result", "same"],
        rows,
    )


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))
