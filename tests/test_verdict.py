"""The verdict study (``uotcs verdict``): the win rule, the score, the measured gains, the
new tuned kinds, sentences made from the numbers, and the quick form end to end."""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from _cli import run_uotcs
from uotcs_core.control import ControllerConfig, gain_specs
from uotcs_core.experiments import fairfight as ff
from uotcs_core.experiments import verdict as vd


def test_a_win_needs_every_seed_of_one_below_every_seed_of_the_other():
    assert vd.winner([1.0, 2.0, 3.0], [3.5, 4.0, 9.0]) == "A"
    assert vd.winner([5.0, 6.0], [1.0, 4.9]) == "B"
    assert vd.winner([1.0, 5.0], [4.0, 6.0]) == "none"  # the ranges overlap: no clear winner
    assert vd.winner([2.0], [2.0]) == "none"


def test_the_score_of_a_run_is_itae_plus_shoots_plus_effort():
    t = np.linspace(0.0, 10.0, 10_001)
    ref = np.zeros((len(t), 3))
    ref[:, 0] = np.nan  # travel free: not scored
    x = np.zeros((len(t), 6))
    x[:, 1] = np.radians(-2.0)  # a constant 2° elevation error
    u = np.zeros((len(t), 2))
    u[5000:, 0] = 0.1  # one thrust step of 0.1 N on one motor
    run = SimpleNamespace(
        trajectory=SimpleNamespace(t=t, x=x, ref=ref, u=u),
        event_metrics=[{"elevation": {"overshoot_pct": 3.0, "undershoot_pct": 4.0}}],
    )
    itae = 2.0 * 10.0**2 / 2  # ∫₀¹⁰ t · 2 dt
    effort = ff.EFFORT_WEIGHT * (0.1 / 2) / 10.0  # mean over the motors of the total variation, per second
    assert vd.score_run(run) == pytest.approx(itae + ff.OVERSHOOT_WEIGHT * (9.0 + 16.0) + effort, rel=1e-9)
    x[100, 2] = np.nan
    assert vd.score_run(run) == ff.PENALTY


@pytest.mark.parametrize("kind", ["pid", "pid2dof"])
def test_measured_gains_of_a_pid_are_its_own_gains(kind):
    got = vd.measured_gains(ControllerConfig(kind, kind))
    for axis in ("elevation", "pitch"):
        spec = gain_specs(kind, axis)
        for g in ("kp", "ki", "kd"):
            assert got[axis][g] == pytest.approx(spec[g].default, rel=1e-6), (axis, g)


def test_measured_gains_of_the_flc_are_its_linear_twins_and_see_a_changed_gain():
    paper = vd.measured_gains(ControllerConfig("flc", "flc"))
    for axis in ("elevation", "pitch"):
        formula = ff.effective_gains("flc", axis, {k: s.default for k, s in gain_specs("flc", axis).items()})
        for g in ("kp", "ki", "kd"):
            assert paper[axis][g] == pytest.approx(formula[g], rel=2e-3), (axis, g)
    doubled = vd.measured_gains(ControllerConfig("flc", "flc", gains={"elevation": {"ko": 36.0}}))
    assert doubled["elevation"]["kp"] == pytest.approx(2 * paper["elevation"]["kp"], rel=1e-3)


@pytest.mark.parametrize("kind", ["flc-linear", "pid2dof"])
def test_the_new_kinds_tune_like_the_others(kind):
    r = ff.tune(kind, members=8, maxiter=1, progress=None)
    assert r.config.elevation == kind and r.objective <= r.start_objective
    assert set(r.config.gains.get("elevation", {})) <= set(gain_specs(kind, "elevation"))
    if kind == "pid2dof" and r.config.gains:
        assert 0.0 <= r.config.gains["elevation"]["b"] <= 1.0


def test_the_study_plants_sweep_the_lag_and_vary_one_thing_each():
    plants = vd.study_plants()
    bench = plants["bench"][0]
    lags = sorted(
        p.actuators.rotor_tau_s
        for p, family in plants.values()
        if family == "bench"
        and p.sensors == bench.sensors
        and replace(p.actuators, rotor_tau_s=0.05) == bench.actuators
    )
    assert lags == [0.0, 0.05, 0.1, 0.15, 0.2]
    assert plants["bench, 1024 counts"][0].sensors.counts_per_rev == (2048, 1024, 1024)
    assert plants["bench, voltage map"][0].actuators.thrust_curve == 1.0
    assert plants["paper"][1] == "paper" and all(f == "bench" for n, (_, f) in plants.items() if n != "paper")


def test_every_number_of_the_bench_is_sourced_and_every_estimate_is_an_axis_of_the_study():
    from uotcs_core.model.bench import BENCH_SOURCES, BENCH_KEYS

    bench = vd.study_plants()["bench"][0]
    table = bench.as_table()
    assert {s.field for s in BENCH_SOURCES} == set(BENCH_KEYS)
    flown = [p.as_table() for p, family in vd.study_plants().values() if family == "bench"]
    for s in BENCH_SOURCES:
        assert (s.cites != "") != s.is_estimate, s.field  # a document, or an estimate with its range
        value = table[s.field]
        assert (list(s.value) if isinstance(s.value, tuple) else s.value) == value, s.field
        if s.is_estimate:
            assert s.reasoning, s.field
            # the bench is flown with this number at or beyond both ends of its range, all else the preset's
            values = [t[s.field] for t in flown if all(t[k] == table[k] for k in table if k != s.field)]
            lo, hi = s.estimate_range
            assert min(values) <= lo and max(values) >= hi, (s.field, values, s.estimate_range)


def _result(flc, pid):
    """A study's skeleton with one cell: the seeds' scores of the FLC and the PID."""
    tuned = {"flc": flc, "flc-linear": [50.0, 60.0], "pid": pid, "pid2dof": [1.0, 2.0]}
    pairs = {
        f"{a}|{b}": {
            "winner": {"A": a, "B": b, "none": None}[vd.winner(tuned[a], tuned[b])],
            "ratio": float(np.median(tuned[b]) / np.median(tuned[a])),
        }
        for a, b, _ in vd.PAIRS
    }
    cell = {"plant": "bench", "manoeuvre": "fig11", "tuned": tuned, "pairs": pairs, "best": "pid2dof"}
    return {
        "cells": {"bench|fig11": cell},
        "seeds": [0, 1],
        "kinds": list(vd.KINDS),
        "pairs": [{"a": a, "b": b, "question": q} for a, b, q in vd.PAIRS],
        "measured_gains": {},
        "designs": {},
    }


def test_the_conclusions_are_made_from_the_cells():
    fl_wins = vd.conclusions(_result([10.0, 12.0], [20.0, 30.0]))[0]
    assert "the FLC (fuzzy) wins 1 of 1" in fl_wins and "bench / fig11 (2.27×)" in fl_wins
    tie = vd.conclusions(_result([10.0, 25.0], [20.0, 30.0]))[0]
    assert "wins 0 of 1" in tie and "the PID 0, and 1 have no clear winner" in tie
    pid_wins = vd.conclusions(_result([40.0, 50.0], [20.0, 30.0]))[0]
    assert "the PID 1" in pid_wins and "The PID wins on: bench / fig11 (1.80×)" in pid_wins


def test_bad_study_inputs_name_what_is_allowed(tmp_path):
    with pytest.raises(ValueError, match="allowed: paper, bench"):
        vd.verdict(plants=("moon",), progress=None)
    with pytest.raises(ValueError, match="unknown manoeuvre"):
        vd.verdict(manoeuvres=(vd.TUNED_ON, "loop-the-loop"), progress=None)
    assert run_uotcs("verdict", "--workers", "0").returncode == 2
    r = run_uotcs("verdict", "--quick", "--plant", "paper", "--plant", "moon", "--out", str(tmp_path / "v"))
    assert r.returncode == 2 and "--plant 'moon': not a plant of the study; allowed: 'paper', 'bench'" in r.stderr
    assert not (tmp_path / "v").exists()  # refused before any work or output


def _fake_score(name: str, plant: str, manoeuvre: str) -> float:
    """A score that names its design, plant and manoeuvre (and ties now and then)."""
    return float(zlib.crc32(f"{name}|{plant}|{manoeuvre}".encode()) % 97 + 1)


def test_every_cell_is_scored_by_the_designs_of_its_plants_family(monkeypatch):
    """The whole matrix (every plant of both families, every manoeuvre) with the tuning and
    the flying stood in for: which designs are tuned, which fly on which plant, and that
    each cell holds its own plant's and manoeuvre's scores of its family's designs. (The
    quick form below flies for real, on one plant.)"""
    tuned, flown = [], []

    def tune_job(args):
        kind, family, seed, budget = args
        tuned.append(args)
        return kind, family, seed, ControllerConfig(kind, kind), 1.0, 0.0

    def score_job(args):
        name, config, plant, manoeuvres = args
        flown.append((name, plant))
        return name, plant, {m: _fake_score(name, plant, m) for m in manoeuvres}

    monkeypatch.setattr(vd, "_tune_job", tune_job)
    monkeypatch.setattr(vd, "_score_job", score_job)
    res = vd.verdict(budget="smoke", seeds=(0, 1), workers=1, progress=None)
    plants = vd.study_plants()
    family = {p: f for p, (_, f) in plants.items()}
    assert sorted(tuned) == sorted((k, f, s, "smoke") for f in ("paper", "bench") for k in vd.KINDS for s in (0, 1))
    paper_gains = [f"{k} (paper gains)" for k in vd.KINDS + (vd.REFERENCE,)]
    expect_flown = [(n, p) for n in paper_gains for p in plants] + [
        (f"{k} (tuned on {family[p]}, seed {s})", p) for p in plants for k in vd.KINDS for s in (0, 1)
    ]
    assert sorted(flown) == sorted(expect_flown)  # a tuned design flies only on its family's plants
    assert list(res["plants"]) == list(plants) and list(res["manoeuvres"]) == [vd.TUNED_ON, *vd.HELD_OUT]
    assert {p: v["tuned_on"] for p, v in res["plants"].items()} == family
    assert set(res["cells"]) == {f"{p}|{m}" for p in plants for m in res["manoeuvres"]}
    for key, cell in res["cells"].items():
        p, m = key.split("|")
        assert (cell["plant"], cell["manoeuvre"]) == (p, m)
        for k in vd.KINDS:
            assert cell["tuned"][k] == [_fake_score(f"{k} (tuned on {family[p]}, seed {s})", p, m) for s in (0, 1)]
        assert cell["paper_gains"] == {n.split(" ")[0]: _fake_score(n, p, m) for n in paper_gains}
        for a, b, _ in vd.PAIRS:
            pair = cell["pairs"][f"{a}|{b}"]
            assert pair["winner"] == {"A": a, "B": b, "none": None}[vd.winner(cell["tuned"][a], cell["tuned"][b])]
            assert pair["ratio"] == pytest.approx(np.median(cell["tuned"][b]) / np.median(cell["tuned"][a]))
        medians = {k: np.median(cell["tuned"][k]) for k in vd.KINDS}
        assert medians[cell["best_median"]] == min(medians.values())
        clear = all(
            vd.winner(cell["tuned"][cell["best_median"]], cell["tuned"][k]) == "A"
            for k in vd.KINDS
            if k != cell["best_median"]
        )
        assert cell["best"] == (cell["best_median"] if clear else None)
    assert set(res["measured_gains"]) == {n for n in paper_gains if not n.startswith(vd.REFERENCE)} | {
        f"{k} (tuned on {f}, seed 0)" for k in vd.KINDS for f in ("paper", "bench")
    }
    assert res["conclusions"] == vd.conclusions(res)


def test_the_bench_familys_jobs_tune_on_the_bench_and_fly_its_variants():
    """What the quick form below leaves out (it flies the paper rig only), for real: a tuning
    job of the bench family and the scoring of its design on a bench variant."""
    kind, family, seed, config, J, seconds = vd._tune_job(("flc", "bench", 0, "smoke"))
    assert (kind, family, seed, config.elevation) == ("flc", "bench", 0, "flc") and math.isfinite(J)
    plants = vd.study_plants()
    assert J == pytest.approx(ff.objective(ff.run_manoeuvre(config, plant=plants["bench"][0]))[0], rel=1e-9)
    name, plant, scores = vd._score_job(
        ("flc (tuned on bench, seed 0)", config, "bench, lag 200 ms", vd.QUICK["manoeuvres"])
    )
    assert (name, plant, list(scores)) == (
        "flc (tuned on bench, seed 0)",
        "bench, lag 200 ms",
        list(vd.QUICK["manoeuvres"]),
    )
    lagged = plants["bench, lag 200 ms"][0]
    assert scores[vd.TUNED_ON] == ff.objective(ff.run_manoeuvre(config, plant=lagged))[0] != J  # flown on the lag
    assert all(math.isfinite(v) and v != ff.PENALTY for v in scores.values()), scores


def test_the_quick_verdict_writes_its_matrix_sentences_and_picture(tmp_path):
    # The quick form on its paper plant (the bench family's jobs, and both families at once,
    # are the two tests above); one core: a good neighbour.
    plant = "paper"
    assert plant in vd.QUICK["plants"]
    r = run_uotcs("verdict", "--quick", "--plant", plant, "--workers", "1", "--out", str(tmp_path / "v"))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "verdict: tuning 1/" in r.stderr and "verdict: scoring" in r.stderr  # progress while it runs
    res = json.loads((tmp_path / "v" / "verdict.json").read_text())
    md = (tmp_path / "v" / "verdict.md").read_text()
    assert (tmp_path / "v" / "verdict.png").stat().st_size > 10_000
    assert set(res["manoeuvres"]) == set(vd.QUICK["manoeuvres"]) and res["manoeuvres"][vd.TUNED_ON] == "tuned on"
    assert res["seeds"] == [0, 1] and list(res["plants"]) == [plant] and res["plants"][plant]["tuned_on"] == "paper"
    assert {d["tuned_on"] for d in res["designs"].values()} == {None, "paper"}  # only its family's designs
    assert set(res["cells"]) == {f"{plant}|{m}" for m in vd.QUICK["manoeuvres"]}
    assert {"numpy", "scipy", "numba"} <= set(res["environment"])
    for cell in res["cells"].values():
        for k in vd.KINDS:
            assert len(cell["tuned"][k]) == 2 and all(math.isfinite(v) for v in cell["tuned"][k])
        for key, pair in cell["pairs"].items():
            a, b = key.split("|")
            expect = {"A": a, "B": b, "none": None}[vd.winner(cell["tuned"][a], cell["tuned"][b])]
            assert pair["winner"] == expect
    for sentence in res["conclusions"]:
        assert f"- {sentence}" in md and sentence in r.stdout
    assert res["conclusions"] == vd.conclusions(res)  # the sentences are the numbers' own


def test_what_the_docs_and_lessons_say_is_the_published_study():
    """README's caption and summary, docs/controllers.md, the two lessons and the verdict
    section of docs/reproduction.md are generated from docs/verdict/verdict.json
    (``python benchmarks/bench_verdict.py --render-only`` rewrites them)."""
    from pathlib import Path

    from uotcs_core.experiments.report import verdict_section

    root = Path(__file__).resolve().parents[1]
    result = json.loads((root / "docs" / "verdict" / "verdict.json").read_text(encoding="utf-8"))
    assert result["conclusions"] == vd.conclusions(result)  # the sentences are the numbers' own
    stale = "stale: run `python benchmarks/bench_verdict.py --render-only`"
    for rel, names in vd.GENERATED.items():
        text = (root / rel).read_text(encoding="utf-8")
        for name in names:
            assert vd.read_block(text, name, rel) == vd.block(name, result), f"{rel} {name}: {stale}"
    report = (root / "docs" / "reproduction.md").read_text(encoding="utf-8")
    start, end = "<!-- section:verdict -->\n", "<!-- /section:verdict -->"
    published = report[report.index(start) + len(start) : report.index(end)]
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "verdict").mkdir()
        for f in ("verdict.json", "verdict.png"):
            (Path(tmp) / "verdict" / f).write_bytes((root / "docs" / "verdict" / f).read_bytes())
        assert published == verdict_section(Path(tmp) / "img"), f"docs/reproduction.md: {stale}"
    assert (root / "docs" / "verdict" / "verdict.md").read_text(encoding="utf-8") == vd.verdict_markdown(result)
