"""The identification study (issue 26): ``uotcs identify`` against a rig whose truth is known.

Every run flies a standard test with the PID on the issue's perturbed bench rig
(``identify_study.TRUTH``: Lw 0.218 m, h 0.0135 m, Ixa 0.040, Izh 0.0066 kg m², rotor lag
80 ms, friction 0.01/0.005 N m s/rad, a 0.01 N dead zone, a 10 ms rate filter); the log is what
its encoders read every 10 ms (Gaussian noise of the given size added to each angle, then the
quantiser) with the controller's commands. ``identify`` fits it from the calibrated default
rig, knowing the bench's dead zone, encoders and rate filter (not its friction or lag), and
holds the last quarter out of the fit. Against the truth:

* **the study** (default): the designed experiment (``identification``) and the acceptance run
  (``verification``), each at noise 0, 0.02, 0.1 and 0.5° (4096 counts, lag 80 ms; three seeds
  for noise > 0), with 1024-count encoders (0.02°), and with lags of 40 and 150 ms (0.02°).
  The table gives each written parameter's error [%] (the worst seed; "(kept)" = not
  determined, the base rig's value written), the Table 2 channels' errors [%] (worst seed),
  how many determined parameters had the truth inside their 95 % interval, and the rms errors
  on the data fitted to and held out.
* ``--design``: the Cramér–Rao bounds (``identify_study.fisher``) of both tests and of the
  identification test's excitation at half and 1.5× its size: why its amplitude is what it is.
* ``--timing N``: ``uotcs identify`` (in-process: read, fit, write, plot) on the 60 s
  ``verification`` run written by ``uotcs test verification --controller pid --plant bench
  --out`` (2 ms samples), N times.

``--update-docs`` writes the tables into docs/identification.md between their
``<!-- generated:identify-... -->`` markers, with the date, the command and the load.

Run: ``python benchmarks/bench_identify.py [--quick] [--design] [--timing 5] [--update-docs]``
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

from uotcs_core.experiments.identify import NAMES
from uotcs_core.experiments.identify_study import Case, fisher, study, study_markdown, with_excitation

DOCS = Path(__file__).resolve().parents[1] / "docs" / "identification.md"
NOISES = (0.0, 0.02, 0.1, 0.5)
SEEDS = (0, 1, 2)


def cases(quick: bool) -> list[Case]:
    out = []
    for exp in ("identification", "verification"):
        for noise in NOISES:
            for seed in SEEDS[:1] if quick or noise == 0.0 else SEEDS:
                out.append(Case(exp, noise, seed=seed))
        if not quick:
            out.append(Case(exp, 0.02, counts=1024))
            out += [Case(exp, 0.02, lag_s=lag) for lag in (0.04, 0.15)]
    return out


def coverage_line(rows) -> str:
    from collections import Counter

    def count(exp, noisy=None):
        det = [
            p
            for r in rows
            for p in r["params"].values()
            if r["case"].experiment == exp
            and p["status"] == "determined"
            and (noisy is None or (r["case"].noise_deg > 0) == noisy)
        ]
        return f"{sum(p['covered'] for p in det)} of {len(det)}"

    def misses(exp):
        missed = Counter(
            n
            for r in rows
            if r["case"].experiment == exp
            for n, p in r["params"].items()
            if p["status"] == "determined" and not p["covered"]
        )
        return ", ".join(f"{n} {k}×" for n, k in missed.most_common()) or "none"

    return (
        f"The truth lay inside the 95 % interval of {count('identification')} determined parameters of the "
        f"identification runs (outside: {misses('identification')}) and {count('verification')} of the "
        f"verification runs (outside: {misses('verification')}; {count('verification', False)} with the "
        "encoders' quantisation alone)."
    )


def design_markdown(progress) -> str:
    from uotcs_core.experiments.studio.tests import get_test

    ident = get_test("identification")
    variants = [
        ("verification", None, "verification (60 s; 45 s fitted)"),
        ("identification", None, "identification (80 s; 60 s fitted)"),
        ("identification", with_excitation(ident, 0.5), "identification, setpoints × 0.5"),
        ("identification", with_excitation(ident, 1.5), "identification, setpoints × 1.5"),
    ]
    head = ["experiment", "encoders, noise"] + list(NAMES) + ["elevation range", "|pitch| ≤", "saturated"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    effect_rows = []
    for exp, test, label in variants:
        for counts, noise in ((4096, 0.0), (4096, 0.1), (1024, 0.0)):
            f = fisher(Case(exp, noise, counts=counts), test=test)
            lo, hi, pitch = f["range_deg"]
            lines.append(
                f"| {label} | {counts}, {noise:g}° | "
                + " | ".join(f"±{1.96 * f['sd_pct'][n]:.2g}" for n in NAMES)
                + f" | {lo:.0f}° … {hi:.0f}° | {pitch:.0f}° | {100 * f['saturated']:.0f} % |"
            )
            if counts == 4096 and noise == 0.0 and test is None:
                effect_rows.append((label, f))
            progress(f"design: {label}, {counts} counts, {noise:g}°")
    eff = ["| experiment | " + " | ".join(NAMES) + " |", "|" + "---|" * (len(NAMES) + 1)]
    for label, f in effect_rows:
        eff.append(f"| {label} | " + " | ".join(f"{f['effect_deg'][n]:.3g}" for n in NAMES) + " |")
    return (
        "95 % Cramér–Rao half-widths [% of the value] (white noise of q/√12 plus the noise given):\n\n"
        + "\n".join(lines)
        + "\n\nThe rms change of the predicted angles [°] for a 10 % change of each "
        "parameter (encoder quantisation: 0.025° rms at 4096 counts):\n\n" + "\n".join(eff)
    )


def _encoder_log(src: Path, dst: Path, noise_deg: float = 0.02, seed: int = 0) -> None:
    """``src`` (a trajectory.csv: exact angles) as the bench's encoders log it: 0.02° of noise,
    then 8192/4096/4096 counts; its rig line kept."""
    import numpy as np

    from uotcs_core.simulation import csv_text

    lines = src.read_text(encoding="utf-8").splitlines(keepends=True)
    header = "".join(line for line in lines if line.startswith("#"))
    names = lines[len(header.splitlines())].strip().split(",")
    data = np.genfromtxt(src, delimiter=",", skip_header=len(header.splitlines()) + 1)
    cols = {n: data[:, i] for i, n in enumerate(names)}
    rng = np.random.default_rng(seed)
    for name, counts in (("travel_deg", 8192), ("elevation_deg", 4096), ("pitch_deg", 4096)):
        step = 360.0 / counts
        noisy = cols[name] + (rng.normal(0.0, noise_deg, len(data)) if name != "travel_deg" else 0.0)
        cols[name] = np.round(noisy / step) * step
    dst.write_text(header + csv_text(cols, tuple(names)), encoding="utf-8")


def timing_markdown(n: int, progress) -> str:
    import contextlib
    import io

    from uotcs_core.cli import main

    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
        tmp = Path(tmp)
        assert main(["test", "verification", "--controller", "pid", "--plant", "bench", "--out", str(tmp / "v")]) in (
            0,
            1,
        )
        _encoder_log(tmp / "v" / "trajectory.csv", tmp / "run.csv")
        times, loads = [], []
        for k in range(n):
            loads.append(os.getloadavg()[0])
            t0 = time.perf_counter()
            code = main(["identify", str(tmp / "run.csv"), "--out", str(tmp / f"rig{k}.toml")])
            times.append(time.perf_counter() - t0)
            assert code == 0
            progress(f"timing: run {k + 1}: {times[-1]:.1f} s (load {loads[-1]:.1f})")
    times.sort()
    return (
        f"`uotcs identify` on a 60 s run: `uotcs test verification --controller pid --plant bench --out`'s "
        f"trajectory.csv (30001 samples of 2 ms) as the bench's encoders log it (0.02° of noise, 4096 counts); "
        f"45 s fitted in 14 windows, 15 s held out; reading, fitting, writing and plotting, {n} runs in one "
        f"process: {times[0]:.1f} s fastest, {times[len(times) // 2]:.1f} s median, {times[-1]:.1f} s slowest, "
        f"on {os.cpu_count()} cores at load average {min(loads):.1f}–{max(loads):.1f} (other work on the machine)."
    )


def _replace_block(text: str, name: str, body: str) -> str:
    start, end = f"<!-- generated:{name} -->", f"<!-- /generated:{name} -->"
    if start not in text:
        raise SystemExit(f"{DOCS}: no {start} marker")
    return re.sub(re.escape(start) + r".*?" + re.escape(end), lambda m: f"{start}\n{body}\n{end}", text, flags=re.S)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed, no encoder or lag variants")
    parser.add_argument("--design", action="store_true", help="also the Cramér–Rao design table")
    parser.add_argument("--timing", type=int, default=0, metavar="N", help="also time uotcs identify N times")
    parser.add_argument("--no-study", action="store_true", help="skip the study")
    parser.add_argument("--update-docs", action="store_true", help="write the tables into docs/identification.md")
    args = parser.parse_args(argv)

    def progress(text):
        print(text, file=sys.stderr, flush=True)

    command = "python benchmarks/bench_identify.py " + " ".join(argv if argv is not None else sys.argv[1:])
    blocks = {}
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    if not args.no_study:
        rows = study(cases(args.quick), progress)
        seconds = sorted(r["seconds"] for r in rows)
        blocks["identify-study"] = (
            study_markdown(rows) + "\n\n" + coverage_line(rows) + " Fit times "
            f"{seconds[0]:.1f}–{seconds[-1]:.1f} s per run."
        )
    if args.design:
        blocks["identify-design"] = design_markdown(progress)
    if args.timing:
        blocks["identify-timing"] = timing_markdown(args.timing, progress)
    stamp = (
        f"*`{command.strip()}`, {time.strftime('%Y-%m-%d')}, {time.perf_counter() - t0:.0f} s on "
        f"{os.cpu_count()} cores, load average {load0:.1f} → {os.getloadavg()[0]:.1f}.*"
    )
    for name, body in blocks.items():
        print(f"\n## {name}\n\n{body}\n\n{stamp}")
    if args.update_docs:
        text = DOCS.read_text(encoding="utf-8")
        for name, body in blocks.items():
            text = _replace_block(text, name, body + "\n\n" + stamp)
        DOCS.write_text(text, encoding="utf-8")
        print(f"updated {DOCS}")


if __name__ == "__main__":
    main()
