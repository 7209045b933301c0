"""Fault diagnosis (issue 27): the health monitor on every Studio fault test and on fault-free runs.

Every run flies a standard test on the bench plant (rotor lag 50 ms, dead zone 0.01 N,
encoders of 8192/4096/4096 counts, rate by a filtered difference) with angle noise in the
loop: white Gaussian noise of ``--noise-counts`` encoder counts (standard deviation,
default 0.5: 0.022° on travel, 0.044° on elevation and pitch) added to each angle before
the encoders, new at every controller sample (the bench itself has none: its encoders only
quantise). The monitor (``uotcs_core.experiments.diagnosis``) sees what the rig records:
the encoder readings and the commanded thrusts, every 10 ms.

* **Fault runs**: the five fault tests (fault_rotor_loss, fault_rotor_fade,
  fault_travel_friction, fault_encoder_bias, fault_encoder_stuck) with flc and pid (seed 1).
* **Fault-free runs** (20): the seven tests without faults (takeoff, step_m30_0, step_m15_20,
  travel90, ramp, disturbance, verification) with flc and pid (seed 1), and step_m30_0,
  step_m15_20, disturbance with both again on seed 2. The torque pulses of ``disturbance``
  and ``verification`` are pushes, not faults: a fault reported there is a false alarm.
* **Calibration** (``--calibrate``): the thresholds' sigma from six other fault-free runs
  (step_m30_0, travel90, ramp with flc and pid, seed 100), as ``Thresholds.sigma`` holds them.

* **Soak** (``--soak-hours H``): H hours of further fault-free runs (the seven tests, flc and
  pid in turn, seeds 1000, 1001, ...) for the false-alarm rate.

Prints the markdown tables that docs/diagnosis.md shows, the measured alarm rates next to
the design's (Rice's formula), and the wall time. docs/diagnosis.md's were made with
``python benchmarks/bench_diagnosis.py --calibrate --soak-hours 1`` (147 s on 2 busy cores).

Run: ``python benchmarks/bench_diagnosis.py [--calibrate] [--soak-hours H] [--noise-counts 0.5] [--out FILE.md]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from uotcs_core.experiments.diagnosis import Model, Thresholds, calibrate, diagnose, expected_faults, fly, score
from uotcs_core.experiments.studio.tests import get_test

FAULT_TESTS = (
    "fault_rotor_loss",
    "fault_rotor_fade",
    "fault_travel_friction",
    "fault_encoder_bias",
    "fault_encoder_stuck",
)
CLEAN_TESTS = ("takeoff", "step_m30_0", "step_m15_20", "travel90", "ramp", "disturbance", "verification")
CONTROLLERS = ("flc", "pid")
CLEAN_RUNS = tuple((t, c, 1) for t in CLEAN_TESTS for c in CONTROLLERS) + tuple(
    (t, c, 2) for t in ("step_m30_0", "step_m15_20", "disturbance") for c in CONTROLLERS
)
PUSH_TAIL_S = 5.0
CALIBRATION_RUNS = tuple((t, c, 100) for t in ("step_m30_0", "travel90", "ramp") for c in CONTROLLERS)


def _fly(test_name, controller, seed, noise):
    test = get_test(test_name)
    traj, log = fly(test, controller, plant="bench", noise_counts=noise, seed=seed)
    return test, traj, log, Model.of_test(test, "bench")


def _num(x, fmt="{:+.2f}"):
    return "–" if x is None or not np.isfinite(x) else fmt.format(x)


def fault_table(noise, thresholds, progress=print):
    lines = [
        "| test | controller | injected | reported | alarm delay | isolated after | isolation | onset error "
        "| size error | false alarms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    ok = 0
    for name in FAULT_TESTS:
        for c in CONTROLLERS:
            test, traj, log, model = _fly(name, c, 1, noise)
            exp = expected_faults(test, traj)
            rep = diagnose(log, model, thresholds)
            sc = score(rep, exp)
            for row in sc["rows"]:
                e = row["expected"]
                found = row["found"]
                f = row["fault"]
                jump = f" (its jump: {f.jump:.3g} deg)" if f is not None and f.jump is not None else ""
                ok += found and not sc["false_alarms"]
                unit = e["unit"]
                lines.append(
                    f"| {name} | {c} | {e['component']} {e['kind']} at {e['t_s']:g} s, {e['size']:.3g} {unit} "
                    f"| {'; '.join(x.removeprefix('fault: ') for x in row['reported']) or 'no fault detected'}{jump} "
                    f"| {_num(row.get('alarm_delay_s'), '{:.2f} s')} | {_num(row.get('isolation_delay_s'), '{:.2f} s')} "
                    f"| {'correct' if found else 'WRONG'} | {_num(row.get('onset_error_s'), '{:+.2f} s')} "
                    f"| {_num(row.get('size_error'), '{:+.3g} ' + unit)} | {len(sc['false_alarms'])} |"
                )
            progress(f"  {name} {c}: {'; '.join(rep.lines())}")
    return lines, ok


def clean_table(noise, thresholds, progress=print):
    lines = [
        "| test | controller | seed | simulated | reported | alarms rejected (pushes, noise) | largest \\|rf\\|/σ |",
        "|---|---|---|---|---|---|---|",
    ]
    false, seconds, logs = 0, 0.0, []
    for name, c, seed in CLEAN_RUNS:
        test, traj, log, model = _fly(name, c, seed, noise)
        rep = diagnose(log, model, thresholds)
        z = np.abs(rep.residuals.rf[rep.valid]) / np.asarray(thresholds.sigma)
        false += len(rep.faults)
        seconds += float(log.t[-1] - log.t[0])
        # a push and its residual's tail (5 s) are not noise: left out of the alarm rates
        logs.append((log, model, [(pl.t_s, pl.t_s + pl.duration_s + PUSH_TAIL_S) for pl in test.pulses]))
        rejected = "; ".join(f"{a} at {t:.1f} s ({v:+.2g} N m)" for a, t, v in rep.disturbances) or "none"
        lines.append(
            f"| {name} | {c} | {seed} | {test.duration_s:g} s | {'; '.join(rep.lines())} | {rejected} | {z.max():.1f} |"
        )
        progress(f"  {name} {c} seed {seed}: {'; '.join(rep.lines())}")
    return lines, false, seconds, logs


def soak(hours, noise, thresholds, progress=print):
    """Fault-free runs for ``hours`` of simulated time: the seven tests and both controllers
    in turn, a new noise seed each (1000, 1001, ...); returns (faults reported, runs, logs)."""
    false, runs, logs, simulated = 0, 0, [], 0.0
    cycle = [(t, c) for t in CLEAN_TESTS for c in CONTROLLERS]
    while simulated < hours * 3600.0 - 1e-9:
        name, c = cycle[runs % len(cycle)]
        test, traj, log, model = _fly(name, c, 1000 + runs, noise)
        rep = diagnose(log, model, thresholds)
        false += len(rep.faults)
        if rep.faults:
            progress(f"  soak: FALSE ALARM in {name} {c} seed {1000 + runs}: {'; '.join(rep.lines())}")
        logs.append((log, model, [(pl.t_s, pl.t_s + pl.duration_s + PUSH_TAIL_S) for pl in test.pulses]))
        simulated += test.duration_s
        runs += 1
        if runs % 20 == 0:
            progress(f"  soak: {runs} runs, {simulated / 60:.0f} min simulated, {false} false alarm(s)")
    return false, runs, logs


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--noise-counts",
        type=float,
        default=0.5,
        help="angle noise before the encoders, standard deviation in counts (default 0.5)",
    )
    parser.add_argument(
        "--calibrate",
        action="store_true",
        help="first compute the thresholds' sigma from the calibration runs and use them",
    )
    parser.add_argument(
        "--soak-hours",
        type=float,
        default=0.0,
        help="also fly this many hours of fault-free runs (new seeds) for the false-alarm rate "
        "(default 0; 1 h is about 150 runs)",
    )
    parser.add_argument("--out", help="also write the tables to this markdown file")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    out = [
        f"bench_diagnosis: bench plant, angle noise {args.noise_counts:g} counts (σ) before the encoders; "
        f"{os.cpu_count()} cores, load {load0[0]:.1f} at the start"
    ]
    thresholds = Thresholds()
    if args.calibrate:
        logs = [_fly(*run, args.noise_counts)[2:] for run in CALIBRATION_RUNS]
        thresholds, stats = calibrate(logs, h=thresholds.h)
        out.append(
            f"calibrated sigma [N m] (travel, elevation, pitch): "
            f"{', '.join(f'{s:.3g}' for s in thresholds.sigma)} from {len(logs)} runs "
            f"({stats.hours * 60:.1f} min monitored); Rice nu0 [1/s]: {', '.join(f'{v:.2f}' for v in stats.nu0)}"
        )
    out.append(
        f"thresholds: |rf_j| > {thresholds.h:g} σ_j, σ = ({', '.join(f'{s:.3g}' for s in thresholds.sigma)}) "
        f"N m; encoder jump > {thresholds.jump_counts:g} counts"
    )
    print("\n".join(out), flush=True)
    print("fault runs:", flush=True)
    ftab, ok = fault_table(args.noise_counts, thresholds)
    print("fault-free runs:", flush=True)
    ctab, false, seconds, logs = clean_table(args.noise_counts, thresholds)
    _, stats = calibrate(logs, h=thresholds.h, sigma=thresholds.sigma)  # the alarm rates of these runs
    hours = stats.hours
    rates = ["| level | alarms counted | measured per hour | Rice's formula per hour |", "|---|---|---|---|"]
    for level in sorted(stats.crossings):
        rates.append(
            f"| {level:g} σ | {stats.crossings[level]} | {stats.crossings[level] / hours:.3g} "
            f"| {stats.designed_rate(level):.3g} |"
        )
    soak_lines = []
    if args.soak_hours > 0:
        print(f"soak: {args.soak_hours:g} h of fault-free runs", flush=True)
        s_false, s_runs, s_logs = soak(args.soak_hours, args.noise_counts, thresholds)
        _, s_stats = calibrate(s_logs, h=thresholds.h, sigma=thresholds.sigma)
        soak_lines = [
            "",
            "### Soak: fault-free runs on new seeds",
            "",
            f"{s_runs} runs ({', '.join(CLEAN_TESTS)}; flc and pid in turn; seeds 1000 to {999 + s_runs}), "
            f"{s_stats.hours:.2f} h monitored: **{s_false} fault(s) reported**; upcrossings of "
            + ", ".join(
                f"{lv:g} σ: {s_stats.crossings[lv]} (Rice {s_stats.designed_rate(lv) * s_stats.hours:.3g})"
                for lv in sorted(s_stats.crossings)
            )
            + f"; the largest residual {s_stats.peak:.1f} σ outside the pushes; the largest encoder second "
            f"difference {s_stats.jump_peak_counts:g} counts (a jump is > {thresholds.jump_counts:g}).",
        ]
    n_fault = len(FAULT_TESTS) * len(CONTROLLERS)
    summary = [
        f"fault runs: {ok} of {n_fault} detected and isolated right, without a false alarm",
        f"fault-free runs: {false} false alarm(s) in {len(CLEAN_RUNS)} runs ({seconds / 60:.1f} min simulated, "
        f"{hours * 60:.1f} min monitored; the largest residual {stats.peak:.1f} σ); "
        f"design: {stats.designed_rate(thresholds.h):.2g} alarms per hour at {thresholds.h:g} σ "
        "before the isolation's checks",
        f"wall time {time.perf_counter() - t0:.0f} s; load {load0[0]:.1f} -> {os.getloadavg()[0]:.1f}",
    ]
    text = "\n".join(
        [
            "",
            "### Fault runs",
            "",
            *ftab,
            "",
            "### Fault-free runs",
            "",
            *ctab,
            "",
            "### Alarm rates of the fault-free runs",
            "",
            "Upcrossings of max_j \\|rf_j\\| / σ_j over the monitored samples of the 20 runs (pushes and "
            f"{PUSH_TAIL_S:g} s after them left out), against Rice's formula for a Gaussian residual "
            "(2 ν0_j exp(−h²/2) per joint, ν0 the measured zero upcrossings).",
            "",
            *rates,
            *soak_lines,
            "",
            *summary,
        ]
    )
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write("\n".join(out) + "\n" + text + "\n")


if __name__ == "__main__":
    main()
