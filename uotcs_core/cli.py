"""``uotcs`` — the headless command line: experiments, linearisation, calibration, lessons, report,
the design studio's tests and linear analysis.

Every option is checked before any work starts. A mistake on the command line (a bad
value, a bad path, no permission, an unknown name) ends in one line on stderr that names
the option, the value and what is allowed, with exit status 2 and no traceback; so do a
full disk and too little memory. A crash that is the program's own fault still shows its
traceback, so that it can be reported.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from .model.params import Params, load_params, save_params
from .cli_checks import UsageError, input_dir, input_file, number, output_dir, output_file
from .signals import ELEVATION_STOP_DEG, LIMITS, PITCH_STOP_DEG

__all__ = ["main", "build_parser", "UsageError"]

_STATE = ("λ", "ε", "θ", "λ̇", "ε̇", "θ̇")
MAX_DURATION_S = 600.0  # 10 min of 2 ms steps: ~30 MB per curve; 1e9 s would need TiB
MAX_RIGS = 10_000


def _scenario_name(text: str) -> str:
    from .experiments.scenarios import SCENARIOS

    if text not in SCENARIOS:
        raise argparse.ArgumentTypeError(f"unknown scenario {text!r}; allowed: {', '.join(SCENARIOS)}")
    return text


def _rig_of(args) -> Params:
    """The rig of ``--params`` (checked and parsed) and ``--second-model``."""
    params = Params()
    if args.params is not None:
        path = input_file("--params", args.params)
        try:
            params = load_params(path)
        except (ValueError, TypeError) as exc:  # the parser's messages name the key and the value
            raise UsageError("--params", args.params, str(exc)) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError("--params", args.params, f"cannot be read ({exc})") from None
    return params.second_model() if args.second_model else params


def _params(args) -> Params:
    return args.rig


def _plant_of(args):
    """--plant if given; else the [bench] table of --params; else the paper's ideal rig."""
    from .model.bench import load_bench

    if getattr(args, "plant", None) is not None:
        return args.plant
    if args.params is not None:
        try:
            found = load_bench(args.params)
        except ValueError as exc:
            raise UsageError("--params", args.params, str(exc)) from None
        if found is not None:
            return found
    return "paper"


def _say(text: str) -> None:
    """A progress line: on stderr, so that stdout stays the result."""
    print(text, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- commands
def _matrix(name, M, rows, cols) -> str:
    width = 11
    lines = [f"{name} =", " " * 5 + "".join(f"{c:>{width}}" for c in cols)]
    for r, row in zip(rows, M):
        lines.append(f"{r:>4} " + "".join(f"{v:>{width}.4g}" for v in row))
    return "\n".join(lines)


def _channel_text(channel) -> str:
    if channel.T > 0:
        return f"(ω = {channel.natural_frequency:.3f} rad/s)"
    return "(T ≤ 0: no oscillation here; the rig moves away from this point)"


def cmd_linearize(args) -> int:
    from .model.dynamics import accelerations
    from .model.equilibrium import counterweight_length
    from .model.linearization import channels, linearize

    params = _params(args)
    e = math.radians(args.elevation)
    thrust = args.thrust
    if args.lw is None:
        lw = counterweight_length(params, e, thrust, thrust)
        if not LIMITS["Lw"].lo <= lw <= LIMITS["Lw"].hi:
            raise UsageError(
                "--thrust",
                thrust,
                f"balancing {args.elevation:g}° with {thrust:g} N per motor needs "
                f"Lw = {lw:.3g} m, outside the rig's {LIMITS['Lw'].describe()}; give --lw or a "
                "smaller thrust",
            )
        params = params.replace(Lw=lw)
        note = "Lw set by eq. (8) so that this is an equilibrium"
    else:
        params = params.replace(Lw=args.lw)
        note = "Lw given on the command line"
    x0 = np.array([0.0, e, math.radians(args.pitch), 0.0, 0.0, 0.0])
    u0 = np.array([thrust, thrust])
    A, B = linearize(params, x0, u0)
    print(
        f"operating point: travel 0°, elevation {args.elevation:g}°, pitch {args.pitch:g}°, at rest, "
        f"Ff = Fb = {thrust:g} N, Lw = {params.Lw:.4f} m ({note})"
    )
    residual = accelerations(params, x0[:3], x0[3:], u0)
    if np.max(np.abs(residual)) > 1e-9:
        print(f"note: not an equilibrium, q̈(x0, u0) = {np.array2string(residual, precision=4)} rad/s²")
    print(_matrix("A", A, _STATE, _STATE))
    print(_matrix("B", B, _STATE, ("Ff", "Fb")))
    ch = channels(A, B)
    print("transfer functions (paper Table 2 form, one motor's thrust in N, angle in rad):")
    print(f"  elevation  ε(s)/Ff(s) = {ch['elevation']}   {_channel_text(ch['elevation'])}")
    print(f"  pitch      θ(s)/Fb(s) = {ch['pitch']}   {_channel_text(ch['pitch'])}; θ/Ff has the opposite sign")
    for name, c in ch.items():
        if c.residual > 1e-6:
            print(f"  note: the {name} channel is not exactly second order here (relative residual {c.residual:.2g})")
    return 0


def cmd_calibrate(args) -> int:
    from .model import calibration

    base = _params(args)
    out = output_file("--out", args.out) if args.out else None
    _say("calibrate: fitting the free parameters to eq. (8) and Table 2 (least squares, a few seconds) …")
    t0 = time.perf_counter()
    fitted = calibration.rounded(calibration.fit(base))
    _say(f"calibrate: done in {time.perf_counter() - t0:.1f} s")
    print("fitted parameters (3 significant figures):")
    for name, value in fitted.as_dict().items():
        default = getattr(Params(), name)
        mark = "" if math.isclose(value, default, rel_tol=1e-9) else f"   (default {default:g})"
        print(f"  {name:4s} = {value:<10g}{mark}")
    print("\npaper vs this fit:")
    for target, value, err in calibration.compare(fitted):
        print(
            f"  {target.quantity:12s} at {target.elevation_deg:6.1f}°, {target.thrust:5.3f} N: "
            f"paper {target.paper:7.4g}  model {value:7.4g}  ({err:+.2f} %)"
        )
    if out is not None:
        save_params(fitted, out)
        print(f"\nwrote {out}")
    return 0


def default_report_dir() -> Path:
    """The repository's ``docs/`` when run inside the checkout the package comes from,
    else ``./uotcs-report``."""
    root = Path(__file__).resolve().parents[1]
    inside = (root / "pyproject.toml").is_file() and (root / "docs").is_dir()
    try:
        inside = inside and Path.cwd().resolve().is_relative_to(root)
    except OSError:
        inside = False
    return root / "docs" if inside else Path("uotcs-report")


def cmd_report(args) -> int:
    from .experiments.report import REPORT_FILE, write_report

    if args.out is not None and Path(args.out).suffix == ".md":
        raise UsageError(
            "--out",
            args.out,
            f"takes a folder: the report is written as FOLDER/{REPORT_FILE} with its images in FOLDER/img/",
        )
    out = output_dir("--out", args.out if args.out is not None else default_report_dir())
    output_dir("--out", out / "img")
    path = write_report(out, sections=args.section, progress=_say, plant=args.plant)
    print(f"wrote {path} (images in {out / 'img'})")
    return 0


def cmd_list(args) -> int:
    from .experiments.scenarios import SCENARIOS

    for name, sc in SCENARIOS.items():
        print(f"{name:7s} {sc.title}  [curves: {', '.join(c.label for c in sc.curves)}]")
    return 0


def cmd_run(args) -> int:
    import json

    from .experiments.plotting import plot_scenario
    from .experiments.provenance import environment
    from .experiments.scenarios import get_scenario, run_scenario

    base = _params(args)
    out = output_dir("--out", args.out)
    scenario = get_scenario(args.scenario)

    def progress(i, n, label):
        curve = scenario.curve(label)
        aw = "anti-windup on" if curve.controller.anti_windup else "anti-windup off, as the paper"
        _say(f"[{i + 1}/{n}] {scenario.name} curve {label}: {curve.description} ({aw})")

    results = run_scenario(scenario.name, duration=args.duration, base=base, progress=progress, plant=args.plant)
    metrics = {}
    for label, res in results.items():
        res.trajectory.to_csv(out / f"{label}.csv", every=args.every)
        metrics[label] = {
            "description": res.curve.description,
            **{axis: m.as_dict() for axis, m in res.metrics.items()},
            "paper": scenario.paper.get(label, {}),
        }
        summary = ", ".join(
            f"{axis} overshoot {m.overshoot_pct:.1f} % settling {m.settling_time_s:.1f} s"
            for axis, m in res.metrics.items()
        )
        print(f"    {label}: {summary}")
    (out / "metrics.json").write_text(
        json.dumps(
            {"scenario": scenario.name, "title": scenario.title, "curves": metrics, "environment": environment()},
            indent=2,
            allow_nan=False,
        )
        + "\n"
    )
    png = plot_scenario(scenario, results, out / f"{scenario.name}.png")
    print(f"wrote {len(results)} CSV files, metrics.json and {png.name} to {out}")
    return 0


def cmd_tune(args) -> int:
    from .experiments.fairfight_report import run_tune

    out = output_dir("--out", args.out)
    return run_tune(
        kind=args.kind,
        rigs=args.rigs,
        seed=args.seed,
        budget="quick" if args.quick else args.budget,
        out=out,
        progress=_say,
        plant=args.plant,
    )


def cmd_verdict(args) -> int:
    from .experiments.verdict import study_plants, verdict, verdict_markdown, write_verdict

    allowed = study_plants()
    for name in args.plants or ():
        if name not in allowed:
            raise UsageError(
                "--plant", repr(name), "not a plant of the study; allowed: " + ", ".join(map(repr, allowed))
            )
    out = output_dir("--out", args.out)
    result = verdict(quick=args.quick, budget=args.budget, plants=args.plants, workers=args.workers, progress=_say)
    print("\n" + verdict_markdown(result))
    for kind, path in write_verdict(result, out).items():
        print(f"wrote {path}")
    print(f"({result['seconds']['total']:.0f} s in all)")
    return 0


def _identify_rig(args, run):
    """(base Params, its source, bench Plant, its source, thrust limit, warnings) of ``uotcs identify``:
    --params first, then the rig the run's header records, then the calibrated default rig
    (and an ideal bench: no dead zone, exact encoders, no friction or lag)."""
    from .model.bench import Plant, load_bench

    notes, header = [], run.rig
    if args.params is not None or args.second_model:
        base, base_source = args.rig, f"--params {args.params}" if args.params is not None else "--second-model"
    elif header is not None:
        base, base_source = header.params, f"the run's header ({header.source or 'the rig it was flown on'})"
    else:
        base, base_source = args.rig, "the calibrated default rig"
    plant, bench_source = None, ""
    if args.params is not None:
        try:
            plant = load_bench(args.params)
        except ValueError as exc:
            raise UsageError("--params", args.params, str(exc)) from None
        bench_source = f"--params {args.params} [bench]"
    if plant is not None and header is not None:
        mine, theirs = plant.as_table(), header.plant.as_table()
        differ = [
            k
            for k in ("dead_zone_N", "counts_per_rev", "rate_filter_s", "thrust_curve", "full_scale_N")
            if mine[k] != theirs[k]
        ]
        if differ:
            notes.append(f"--params' [bench] and the run's header differ in {', '.join(differ)}: --params is used")
    if plant is None and header is not None:
        plant, bench_source = header.plant, f"the run's header ({header.source or 'the rig it was flown on'})"
    if plant is None:
        plant, bench_source = (
            Plant("ideal", ""),
            "none given (no [bench] in --params, no rig in the run's header): an ideal bench",
        )
    if args.fmax is not None:
        f_max = args.fmax
    elif header is not None and header.f_max is not None:
        f_max = header.f_max
    else:
        f_max = 0.5
    return base, base_source, plant, bench_source, f_max, notes


def cmd_identify(args) -> int:
    from .experiments.identify import check_run, describe, identify, plot, read_run
    from .experiments.identify_rig import write_identified

    source = input_file("RUN.csv", args.run)
    other = input_file("--validate", args.validate) if args.validate is not None else None
    out = output_file("--out", args.out)
    png = output_file("--plot", args.plot if args.plot else out.with_suffix(".png"))
    try:
        run = read_run(source)
    except (ValueError, UnicodeDecodeError) as exc:
        raise UsageError("RUN.csv", args.run, str(exc)) from None
    try:
        validate = read_run(other) if other is not None else None
    except (ValueError, UnicodeDecodeError) as exc:
        raise UsageError("--validate", args.validate, str(exc)) from None
    base, base_source, plant, bench_source, f_max, notes = _identify_rig(args, run)
    for flag, value, r in (("RUN.csv", args.run, run), ("--validate", args.validate, validate)):
        if r is not None:
            try:
                check_run(r, f_max, plant.sensors.counts_per_rev)  # a refusal before any work
            except ValueError as exc:
                raise UsageError(flag, value, str(exc)) from None
    for note in notes:
        _say(f"identify: note: {note}")
    _say(
        f"identify: {len(run.t)} samples over {run.t[-1]:.1f} s; base rig: {base_source}; bench fields: "
        f"{bench_source}; thrust limit {f_max:g} N; fitting (least squares, seconds) …"
    )
    try:
        result = identify(
            run,
            base=base,
            progress=_say,
            f_max=f_max,
            plant=plant,
            base_source=base_source,
            bench_source=bench_source,
            validate=validate,
            holdout=args.holdout,
        )
    except ValueError as exc:
        raise UsageError("RUN.csv", args.run, str(exc)) from None
    write_identified(out, result, command=f"uotcs identify {args.run}")
    plot(run, result, png, validate=validate)
    for warning in result.warnings:
        _say(f"identify: warning: {warning}")
    for line in describe(result):
        print(line)
    print(f"wrote {out} and {png}")
    return 0


def cmd_lesson_list(args) -> int:
    from .experiments.lessons import list_lessons, load_lessons

    directory = input_dir("--lessons", args.lessons) if args.lessons else None
    kwargs = {} if directory is None else {"directory": directory}
    names = list_lessons(**kwargs)
    if not names:
        where = directory if directory is not None else "this installation (the package data is missing)"
        print(f"uotcs lesson list: no lessons found in {where}", file=sys.stderr)
        return 1
    lessons, errors = load_lessons(**kwargs)
    for name in names:
        print(f"{name:26s} {lessons[name].title if name in lessons else 'ERROR ' + str(errors[name])}")
    return 1 if errors else 0


def cmd_lesson_check(args) -> int:
    from .experiments.lessons import check_lesson, lesson_path, list_lessons

    directory = input_dir("--lessons", args.lessons) if args.lessons else None
    kwargs = {} if directory is None else {"directory": directory}
    targets = args.names or list_lessons(**kwargs)
    if not targets:
        raise UsageError("--lessons", directory, "holds no lesson (.toml) files")
    for name in args.names:  # an unknown name is a usage error, before any lesson runs
        lesson_path(name, **kwargs)
    ok = []
    for i, target in enumerate(targets):
        _say(f"[{i + 1}/{len(targets)}] checking {target}")
        ok.append(check_lesson(target, **kwargs))
    print(f"{sum(ok)} of {len(ok)} lesson(s) passed")
    return 0 if all(ok) else 1


def cmd_lesson_gains(args) -> int:
    from .control import gain_specs

    specs = gain_specs(args.kind, args.axis)
    group = "lqr" if args.kind == "lqr" else args.axis
    print(f"[controller.gains.{group}]   # {args.kind} on {args.axis}")
    for name, spec in specs.items():
        print(f"{name} = {spec.default:.4g}".ljust(20) + f"# {spec.lo:g} to {spec.hi:g} {spec.unit}: {spec.label}")
    return 0


# --------------------------------------------------------------------------- the design studio
def _studio_test(text: str):
    """A standard test's name or a test file, loaded (a LessonError names a bad key)."""
    from .experiments.studio.files import load_test

    try:
        return load_test(text)
    except ValueError as exc:
        from .experiments.lessons.schema import LessonError

        if isinstance(exc, LessonError):
            raise
        raise UsageError("TEST", text, str(exc).removeprefix(f"{text}: ")) from None


def _studio_controller(text: str, *, kinds_only: bool = False):
    """``--controller``: a kind (``flc``, ``pid,pd``) or ``FILE.py:Class`` (loaded now)."""
    from .control import AXIS_KINDS
    from .experiments.studio.run import controller_of
    from .experiments.studio.user import ControllerFileError

    is_file = ".py" in text
    if is_file and kinds_only:
        raise UsageError(
            "--controller",
            text,
            "the linear analysis needs a built-in kind "
            f"({', '.join(AXIS_KINDS)}); a class of your own has no linear model",
        )
    if not is_file:
        kinds = [k.strip() for k in text.split(",")]
        bad = [k for k in kinds if k not in AXIS_KINDS]
        if bad or len(kinds) > 2:
            raise UsageError(
                "--controller",
                text,
                f"allowed: a kind ({', '.join(AXIS_KINDS)}), two kinds "
                "ELEVATION,PITCH (e.g. pid,pd), or FILE.py:ClassName",
            )
    try:
        return controller_of(text)
    except ControllerFileError as exc:
        raise UsageError("--controller", text, str(exc)) from None
    except ValueError as exc:  # e.g. lqr on one axis only
        raise UsageError("--controller", text, str(exc)) from None


def _studio_plant(args):
    """--plant if given, else the [bench] table of --params, else None (the test's own rig)."""
    from .model.bench import load_bench

    if args.studio_plant is not None:
        return args.studio_plant
    if args.params is not None:
        try:
            return load_bench(args.params)
        except ValueError as exc:
            raise UsageError("--params", args.params, str(exc)) from None
    return None


def cmd_test(args) -> int:
    from .experiments.studio.run import RunList, anti_windup_words, run_test
    from .experiments.studio.specs import check_specs, load_specs, spec_sheet_csv, spec_sheet_markdown
    from .experiments.studio.tests import STANDARD_TESTS
    from .experiments.studio.user import ControllerFileError
    from .simulation import SimulationDiverged

    if args.list:
        for name, t in STANDARD_TESTS.items():
            print(f"{name:22s} {t.title}")
        return 0
    if args.test is None:
        raise UsageError("TEST", "(missing)", "name a test (see `uotcs test --list`) or a .toml test file")
    test = _studio_test(args.test)
    controller = _studio_controller(args.controller)
    specs = None
    if args.spec is not None:
        specs = load_specs(input_file("--spec", args.spec))
        try:
            check_specs(specs, test)
        except ValueError as exc:
            raise UsageError("--spec", args.spec, f"does not fit test {test.name}: {exc}") from None
    out = output_dir("--out", args.out) if args.out is not None else None
    plant = _studio_plant(args)
    params = args.rig if args.params is not None or args.second_model else None
    _say(f"test {test.name}: {test.title} ({test.duration_s:g} s simulated)")
    try:
        run = run_test(test, controller, params=params, plant=plant, specs=specs)
    except ControllerFileError as exc:
        raise UsageError("--controller", args.controller, str(exc)) from None
    except SimulationDiverged as exc:  # the design failed the test, the command did not
        print(f"FAIL  the run diverged: {exc}")
        return 1
    for line in run.lines():
        print(line)
    if not run.results:
        _say("(the test has no specifications: give some with --spec FILE)")
    n_pass = sum(r.passed for r in run.results)
    aw = anti_windup_words(run.design)
    _say(
        f"{run.label}{f' ({aw})' if aw else ''} on the {run.plant} rig: {n_pass} of {len(run.results)} "
        f"specification(s) passed "
        f"(run in {run.elapsed_s:.2f} s)"
    )
    if out is not None:
        runs = RunList()
        runs.add(run)
        from .experiments.identify_rig import rig_header_of_test

        trajectory = run.trajectory.to_csv(out / "trajectory.csv")  # the rig it was flown on, for uotcs identify:
        trajectory.write_text(rig_header_of_test(run.test) + trajectory.read_text(encoding="utf-8"), encoding="utf-8")
        runs.to_csv(out / "runs.csv")
        runs.to_json(out / "runs.json")
        used = run.results and [r.spec for r in run.results]
        (out / "specs.csv").write_text(spec_sheet_csv(used or (), run.results), encoding="utf-8")
        (out / "specs.md").write_text(spec_sheet_markdown(used or (), run.results), encoding="utf-8")
        _say(f"wrote trajectory.csv, runs.csv, runs.json, specs.csv and specs.md to {out}")
    return 0 if run.passed else 1


def cmd_analyze(args) -> int:
    from .experiments.studio.analysis import analyze

    test = _studio_test(args.test)
    controller = _studio_controller(args.controller, kinds_only=True)
    if args.params is not None or args.second_model:
        from dataclasses import replace

        test = replace(test, params=args.rig)
    for line in analyze(test, controller, plant=_studio_plant(args)).lines():
        print(line)
    return 0


def cmd_diagnose(args) -> int:
    """Fault diagnosis of a logged run (issue 27): one line per fault, or "no fault detected"."""
    from dataclasses import replace

    from .experiments.diagnosis import MAX_PERIOD_S, Model, diagnose, read_log

    source = input_file("RUN.csv", args.run)
    test = _studio_test(args.test) if args.test is not None else None
    plant = _studio_plant(args)
    try:
        log = read_log(source)
    except (ValueError, UnicodeDecodeError) as exc:
        raise UsageError("RUN.csv", args.run, str(exc)) from None
    period = float(log.t[1] - log.t[0])
    if period > MAX_PERIOD_S + 1e-9:
        raise UsageError(
            "RUN.csv",
            args.run,
            f"samples every {period * 1e3:g} ms; the monitor needs them every "
            f"{MAX_PERIOD_S * 1e3:g} ms or faster (the controller's commands as they were sent)",
        )
    if test is not None:
        if args.params is not None or args.second_model:
            test = replace(test, params=args.rig)
        model, rig = Model.of_test(test, plant), f"the rig of test {test.name}"
    else:
        model, rig = (
            Model.of(args.rig, plant or "paper"),
            "the rig of --params" if args.params else "the calibrated rig",
        )
    if args.fmax is not None:
        model = replace(model, f_max=args.fmax)
    lag = model.actuators.rotor_tau_s
    _say(
        f"diagnose: {len(log.t)} samples over {log.t[-1]:.1f} s (every {period * 1e3:g} ms); {rig}, rotor lag "
        f"{lag * 1e3:g} ms, dead zone {model.actuators.dead_zone_N:g} N, thrust limit {model.f_max:g} N"
        + ("" if log.meta.get("has_commands") else "; no Ff_cmd_N, Fb_cmd_N: Ff_N, Fb_N taken as the commands")
    )
    report = diagnose(log, model)
    for line in report.lines():
        print(line)
    for axis, t, peak in report.disturbances:
        _say(
            f"diagnose: a transient torque on {axis} at {t:.2f} s (residual {peak:+.3g} N m) passed: "
            "a push, not a fault"
        )
    if any(f.kind == "bias" and f.jump is None for f in report.faults):
        _say(
            "diagnose: a bias seen by gravity alone is also what a wrong counterweight or mass looks like: "
            "are --params (or --test) the rig of this run?"
        )
    return 0


# --------------------------------------------------------------------------- the parser
class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the usage block is one ``--help`` away)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _global_options(parser: argparse.ArgumentParser, *, here: bool) -> None:
    # On the main parser they carry the defaults; on each subcommand they are SUPPRESSed,
    # so that `uotcs --params F run …` and `uotcs run … --params F` mean the same.
    default = (lambda v: v) if here else (lambda v: argparse.SUPPRESS)
    parser.add_argument(
        "--params",
        metavar="FILE",
        default=default(None),
        help="TOML parameter file in SI units (default: the calibrated rig; see docs/design.md)",
    )
    parser.add_argument(
        "--second-model",
        action="store_true",
        default=default(False),
        help="the paper's second model: massless main beam and pendulum link",
    )


def _subcommand(subparsers, name: str, help_text: str, func):
    """One command (or lesson action) with the global options and its handler."""
    p = subparsers.add_parser(name, help=help_text, description=help_text)
    _global_options(p, here=False)
    p.set_defaults(func=func)
    return p


def build_parser() -> argparse.ArgumentParser:
    from .experiments.report import SECTIONS
    from .model.bench import PLANTS

    parser = _Parser(
        prog="uotcs",
        description="UOTCS helicopter: the paper's experiments, headless. "
        "Options may come before or after the command; every command has --help.",
    )
    _global_options(parser, here=True)
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=_Parser, help="what to do (each has --help)"
    )

    def command(name, help_text, func):
        return _subcommand(sub, name, help_text, func)

    def plant_option(p):
        p.add_argument(
            "--plant",
            choices=tuple(PLANTS),
            default=None,
            help="the rig: "
            + "; ".join(f"{k} = {v.description}" for k, v in PLANTS.items())
            + " (default: the [bench] table of --params if it has one, else paper; fig6 flies "
            "the linearised model either way)",
        )

    command("list", "the paper's experiments (scenarios fig6 … fig16) and their curves", cmd_list)

    p = command("run", "run one scenario: a CSV per curve, metrics.json and a PNG plot", cmd_run)
    p.add_argument(
        "scenario", type=_scenario_name, help="scenario name: fig6, fig7a, fig7b, fig8 … fig16 (see `uotcs list`)"
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.add_argument(
        "--duration",
        type=number(0.0, MAX_DURATION_S, "s", lo_open=True),
        metavar="S",
        help=f"simulated time per curve in s, more than 0 up to {MAX_DURATION_S:g} "
        "(default: the scenario's own, 15–25 s)",
    )
    p.add_argument(
        "--every",
        type=number(1, 1000, "", integer=True),
        default=5,
        metavar="N",
        help="write every N-th 2 ms sample to the CSV, 1 to 1000 (default 5: 100 Hz)",
    )
    plant_option(p)

    p = command("linearize", "A, B and the K/(T s²+1) channels of Table 2 at an operating point", cmd_linearize)
    p.add_argument(
        "--elevation",
        type=number(-ELEVATION_STOP_DEG, ELEVATION_STOP_DEG, "deg"),
        required=True,
        metavar="DEG",
        help=f"elevation in deg, ±{ELEVATION_STOP_DEG:g} (the mechanical stops)",
    )
    p.add_argument(
        "--pitch",
        type=number(-PITCH_STOP_DEG, PITCH_STOP_DEG, "deg"),
        default=0.0,
        metavar="DEG",
        help=f"pitch in deg, ±{PITCH_STOP_DEG:g} (the stops; default 0)",
    )
    p.add_argument(
        "--thrust",
        type=number(LIMITS["thrust"].lo, LIMITS["thrust"].hi, "N"),
        default=0.0,
        metavar="N",
        help=f"thrust of each motor in N, {LIMITS['thrust'].describe()} (default 0)",
    )
    p.add_argument(
        "--lw",
        type=number(LIMITS["Lw"].lo, LIMITS["Lw"].hi, "m"),
        metavar="M",
        help=f"counterweight length in m, {LIMITS['Lw'].describe()} (default: eq. (8) balance at "
        "this elevation and thrust)",
    )

    p = command("calibrate", "fit the rig's free parameters to eq. (8) and Table 2 and compare", cmd_calibrate)
    p.add_argument("--out", metavar="FILE", help="also write the fitted set as a TOML file (checked before fitting)")

    p = command(
        "tune",
        "tune PID and/or FLC for one objective, then a Monte Carlo robustness study on the "
        "fig. 11/13 manoeuvre (minutes; --quick for seconds)",
        cmd_tune,
    )
    p.add_argument(
        "--kind", choices=("pid", "flc", "both"), default="both", help="what to tune: pid, flc or both (default both)"
    )
    p.add_argument(
        "--rigs",
        type=number(1, MAX_RIGS, "", integer=True),
        metavar="N",
        help=f"Monte Carlo rigs, 1 to {MAX_RIGS} (default 200; 32 with --quick)",
    )
    p.add_argument(
        "--seed",
        type=number(0, 2**32 - 1, "", integer=True),
        default=0,
        metavar="N",
        help="seed of the optimiser and of the rigs, 0 to 2³²−1 (default 0)",
    )
    p.add_argument(
        "--out",
        default="fairfight",
        metavar="DIR",
        help="folder for fairfight.json and the PNGs (default ./fairfight; checked before tuning)",
    )
    p.add_argument("--quick", action="store_true", help="the same as --budget quick")
    p.add_argument(
        "--budget",
        choices=("full", "quick", "smoke"),
        default="full",
        help="tuning budget: full (40 members × 40 generations, minutes), quick (12 × 6, seconds), smoke "
        "(6 × 2: the reproducibility test's study)",
    )
    plant_option(p)

    p = command(
        "verdict",
        "the verdict on FLC vs PID: FLC, its linear twin, PID and 2-DOF PID tuned alike on three "
        "seeds, flown on the paper rig and bench variants (rotor lag, encoders, voltage map) and on held-out "
        "manoeuvres; a win only beyond the seeds' spread (tens of minutes; --quick within a minute)",
        cmd_verdict,
    )
    p.add_argument(
        "--out",
        default="verdict",
        metavar="DIR",
        help="folder for verdict.json, verdict.md and verdict.png (default ./verdict; checked first)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="the quick form: smoke budget, seeds 0 and 1, two plants, two manoeuvres",
    )
    p.add_argument(
        "--plant",
        dest="plants",
        action="append",
        metavar="NAME",
        help="fly only this plant of the study (repeat for more; quote names such as 'bench, lag 200 ms'; "
        "default: every plant, or the quick form's two); the designs are tuned on its family's rig as usual",
    )
    p.add_argument(
        "--budget",
        choices=("full", "quick", "smoke"),
        default=None,
        help="tuning budget (default full; smoke with --quick)",
    )
    p.add_argument(
        "--workers",
        type=number(1, 8, "", integer=True),
        default=None,
        metavar="N",
        help="processes for tuning and scoring, 1 to 8 (default: 2, or the CPUs if fewer)",
    )

    p = command("report", "regenerate the reproduction report (markdown and its images, together)", cmd_report)
    p.add_argument(
        "--out",
        metavar="DIR",
        help="folder for reproduction.md and img/ (default: the repository's "
        "docs/ when run inside it, else ./uotcs-report)",
    )
    p.add_argument(
        "--section",
        action="append",
        choices=tuple(SECTIONS),
        metavar="NAME",
        help=f"only this section, repeatable: {', '.join(SECTIONS)} (default: all; fairfight takes a few minutes)",
    )
    plant_option(p)

    p = command(
        "identify",
        "fit the rig to a logged run: Lw, inertias, pendulum h, friction, rotor lag, each with a "
        "confidence interval and a verdict; predicts data it was not fitted to (writes the whole rig as a parameter "
        "file and a plot of measured against predicted; docs/identification.md)",
        cmd_identify,
    )
    p.add_argument(
        "run",
        metavar="RUN.csv",
        help="a run: the lab's CSV or `uotcs run`'s, or any CSV with columns "
        "t_s [s], elevation_deg, pitch_deg [deg] and Ff_cmd_N, Fb_cmd_N [N] (or Ff_N, Fb_N; then no "
        "rotor lag); travel_deg if present; evenly spaced, a whole multiple of 2 ms up to 100 ms; a "
        "'# uotcs rig:' header line (the lab's CSV, `uotcs test --out`) gives the rig it was flown on",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="PARAMS.toml",
        help="the identified parameter file: every [params] and [bench] field, each marked fitted or "
        "assumed (checked before fitting)",
    )
    p.add_argument("--plot", metavar="PNG", help="measured against simulated (default: beside --out, .png)")
    p.add_argument(
        "--fmax",
        type=number(LIMITS["f_max"].lo, LIMITS["f_max"].hi, "N"),
        default=None,
        metavar="N",
        help=f"the motors' thrust limit the logged commands are clipped to, {LIMITS['f_max'].describe()} "
        "(default: the run's header's, else 0.5)",
    )
    p.add_argument(
        "--validate",
        metavar="RUN2.csv",
        help="a second run the fitted model predicts (then all of RUN.csv "
        "is fitted); its rms error is printed beside the fit's",
    )
    p.add_argument(
        "--holdout",
        type=number(0.0, 0.5, ""),
        default=0.25,
        metavar="F",
        help="without --validate: the last fraction F of the run is predicted, not fitted, 0 to 0.5 (default 0.25)",
    )

    def studio_options(p, *, spec: bool):
        p.add_argument(
            "--controller",
            default="flc",
            metavar="KIND|FILE.py:Class",
            help="the design: a kind (flc, flc-linear, pid, pd, pid2dof, lqr, manual), two kinds "
            "ELEVATION,PITCH (e.g. pid,pd)"
            + (", or your own class FILE.py:ClassName (docs/studio.md)" if spec else "")
            + " (default flc)",
        )
        p.add_argument(
            "--plant",
            dest="studio_plant",
            choices=tuple(PLANTS),
            default=None,
            help="the rig: " + ", ".join(PLANTS) + " (default: the test's own, or the [bench] table of --params)",
        )

    p = command(
        "test",
        "run a design-studio test headless: one PASS/FAIL line per specification (exit 1 if any fails)",
        cmd_test,
    )
    p.add_argument("test", nargs="?", metavar="TEST", help="a standard test (see --list) or a .toml test file")
    p.add_argument("--list", action="store_true", help="list the standard tests and exit")
    studio_options(p, spec=True)
    p.add_argument("--spec", metavar="FILE", help="a TOML file of [[specs]] replacing the test's specifications")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="also write trajectory.csv, runs.csv, runs.json and the spec sheet "
        "(specs.csv, specs.md) to this folder (created if missing)",
    )

    p = command(
        "analyze",
        "linear analysis at a test's operating point: closed-loop poles (ωn, ζ), gain and "
        "phase margin of the elevation and pitch loops",
        cmd_analyze,
    )
    p.add_argument("test", metavar="TEST", help="a standard test (uotcs test --list) or a .toml test file")
    studio_options(p, spec=False)

    p = command(
        "diagnose",
        "fault diagnosis of a logged run: one line per fault (front/back rotor, travel bearing, "
        "travel/elevation/pitch encoder: when, how big), or 'no fault detected' (docs/diagnosis.md)",
        cmd_diagnose,
    )
    p.add_argument(
        "run",
        metavar="RUN.csv",
        help="a run: the lab's CSV, `uotcs run`'s or `uotcs test --out`'s "
        "trajectory.csv, or any CSV with t_s [s], travel_deg, elevation_deg, pitch_deg [deg] and "
        "Ff_cmd_N, Fb_cmd_N [N] (or Ff_N, Fb_N); evenly spaced, a whole multiple of 2 ms up to 20 ms",
    )
    p.add_argument(
        "--test",
        metavar="TEST",
        help="the rig is this studio test's (parameters, counterweight, plant, "
        "thrust limit): a standard test (uotcs test --list) or a .toml test file (default: --params)",
    )
    p.add_argument(
        "--plant",
        dest="studio_plant",
        choices=tuple(PLANTS),
        default=None,
        help="the rotors and rate filter the monitor models: " + ", ".join(PLANTS) + " (default: the "
        "test's, or the [bench] table of --params, else paper)",
    )
    p.add_argument(
        "--fmax",
        type=number(LIMITS["f_max"].lo, LIMITS["f_max"].hi, "N"),
        default=None,
        metavar="N",
        help=f"the motors' thrust limit the commands are clipped to, {LIMITS['f_max'].describe()} "
        "(default: the test's, else 0.5)",
    )

    lesson = command("lesson", "the lab's lessons: list them, check them headless, show a controller's gains", None)
    lsub = lesson.add_subparsers(
        dest="lesson_command", required=True, metavar="ACTION", parser_class=_Parser, help="list, check or gains"
    )

    def lesson_action(name, help_text, func):
        return _subcommand(lsub, name, help_text, func)

    q = lesson_action("list", "one line per lesson: its name and title", cmd_lesson_list)
    q.add_argument("--lessons", metavar="DIR", help="a folder of your own lessons (default: the shipped ones)")
    q = lesson_action(
        "check",
        "validate lessons, run them headless and tick their expected outcomes (exit 1 if any fails)",
        cmd_lesson_check,
    )
    q.add_argument("names", nargs="*", metavar="NAME", help="lesson names or .toml paths (default: every lesson)")
    q.add_argument("--lessons", metavar="DIR", help="a folder of your own lessons (default: the shipped ones)")
    from .control import AXIS_KINDS, TRAVEL_KINDS

    q = lesson_action("gains", "the gains of a controller kind on an axis: default, range, unit", cmd_lesson_gains)
    q.add_argument("kind", choices=sorted(set(AXIS_KINDS) | set(TRAVEL_KINDS) - {"off"}), help="controller kind")
    q.add_argument("axis", choices=("elevation", "pitch", "travel"), help="the axis")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    where = f"uotcs {args.command}" + (f" {args.lesson_command}" if getattr(args, "lesson_command", None) else "")
    from .experiments.lessons.schema import LessonError
    from .simulation import SimulationDiverged

    try:
        args.rig = _rig_of(args)  # the global options, checked for every command
        if hasattr(args, "plant"):
            args.plant = _plant_of(args)
        return args.func(args)
    except (UsageError, LessonError, SimulationDiverged) as exc:
        message = str(exc)
    except MemoryError:
        message = "not enough memory for this run (try a shorter --duration or fewer --rigs)"
    except BrokenPipeError:  # `uotcs … | head`: the reader left; nothing to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # e.g. the disk filled up while writing
        message = f"{exc.filename + ': ' if exc.filename else ''}{exc.strerror or exc}"
    except KeyboardInterrupt:
        print(f"{where}: interrupted", file=sys.stderr)
        return 130
    print(f"{where}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
