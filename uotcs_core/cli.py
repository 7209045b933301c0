"""``uotcs`` — the headless command line: linearise, calibrate, regenerate the report."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from .params import Params, load_params, save_params

_STATE = ("λ", "ε", "θ", "λ̇", "ε̇", "θ̇")


def _params(args) -> Params:
    params = load_params(args.params) if getattr(args, "params", None) else Params()
    if getattr(args, "second_model", False):
        params = params.second_model()
    return params


def _matrix(name, M, rows, cols) -> str:
    width = 11
    lines = [f"{name} =", " " * 5 + "".join(f"{c:>{width}}" for c in cols)]
    for r, row in zip(rows, M):
        lines.append(f"{r:>4} " + "".join(f"{v:>{width}.4g}" for v in row))
    return "\n".join(lines)


def cmd_linearize(args) -> int:
    from .equilibrium import counterweight_length
    from .linearization import channels, linearize

    params = _params(args)
    e = math.radians(args.elevation)
    thrust = args.thrust
    if args.lw is None:
        params = params.replace(Lw=counterweight_length(params, e, thrust, thrust))
        note = "Lw set by eq. (8) so that this is an equilibrium"
    else:
        params = params.replace(Lw=args.lw)
        note = "Lw given on the command line"
    x0 = np.array([0.0, e, math.radians(args.pitch), 0.0, 0.0, 0.0])
    u0 = np.array([thrust, thrust])
    A, B = linearize(params, x0, u0)
    print(f"operating point: travel 0°, elevation {args.elevation:g}°, pitch {args.pitch:g}°, at rest, "
          f"Ff = Fb = {thrust:g} N, Lw = {params.Lw:.4f} m ({note})")
    from .dynamics import accelerations

    residual = accelerations(params, x0[:3], x0[3:], u0)
    if np.max(np.abs(residual)) > 1e-9:
        print(f"note: not an equilibrium, q̈(x0, u0) = {np.array2string(residual, precision=4)} rad/s²")
    print(_matrix("A", A, _STATE, _STATE))
    print(_matrix("B", B, _STATE, ("Ff", "Fb")))
    ch = channels(A, B)
    print("transfer functions (paper Table 2 form, one motor's thrust in N, angle in rad):")
    print(f"  elevation  ε(s)/Ff(s) = {ch['elevation']}   (ω = {ch['elevation'].natural_frequency:.3f} rad/s)")
    print(f"  pitch      θ(s)/Fb(s) = {ch['pitch']}   (ω = {ch['pitch'].natural_frequency:.3f} rad/s; "
          f"θ/Ff has the opposite sign)")
    for name, c in ch.items():
        if c.residual > 1e-6:
            print(f"  note: the {name} channel is not exactly second order here (relative residual {c.residual:.2g})")
    return 0


def cmd_calibrate(args) -> int:
    from . import calibration

    fitted = calibration.rounded(calibration.fit())
    print("fitted parameters (3 significant figures):")
    for name, value in fitted.as_dict().items():
        default = getattr(Params(), name)
        mark = "" if math.isclose(value, default, rel_tol=1e-9) else f"   (default {default:g})"
        print(f"  {name:4s} = {value:<10g}{mark}")
    print("\npaper vs this fit:")
    for target, value, err in calibration.compare(fitted):
        print(f"  {target.quantity:12s} at {target.elevation_deg:6.1f}°, {target.thrust:5.3f} N: "
              f"paper {target.paper:7.4g}  model {value:7.4g}  ({err:+.2f} %)")
    if args.out:
        save_params(fitted, args.out)
        print(f"\nwrote {args.out}")
    return 0


def cmd_report(args) -> int:
    from .report import write_report

    path = write_report(Path(args.out), sections=args.section)
    print(f"wrote {path}")
    return 0


def cmd_list(args) -> int:
    from .scenarios import SCENARIOS

    for name, sc in SCENARIOS.items():
        print(f"{name:7s} {sc.title}  [curves: {', '.join(c.label for c in sc.curves)}]")
    return 0


def cmd_run(args) -> int:
    import json

    from .plotting import plot_scenario
    from .scenarios import get_scenario, run_scenario

    scenario = get_scenario(args.scenario)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def progress(i, n, label):
        print(f"[{i + 1}/{n}] {scenario.name} curve {label}: {scenario.curve(label).description}", flush=True)

    results = run_scenario(scenario.name, duration=args.duration, base=_params(args), progress=progress)
    metrics = {}
    for label, res in results.items():
        res.trajectory.to_csv(out / f"{label}.csv", every=args.every)
        metrics[label] = {"description": res.curve.description,
                          **{axis: m.as_dict() for axis, m in res.metrics.items()},
                          "paper": scenario.paper.get(label, {})}
        summary = ", ".join(f"{axis} overshoot {m.overshoot_pct:.1f} % settling {m.settling_time_s:.1f} s"
                            for axis, m in res.metrics.items())
        print(f"    {label}: {summary}")
    (out / "metrics.json").write_text(json.dumps({"scenario": scenario.name, "title": scenario.title,
                                                  "curves": metrics}, indent=2, allow_nan=False) + "\n")
    try:
        png = plot_scenario(scenario, results, out / f"{scenario.name}.png")
        print(f"wrote {png}")
    except ImportError as exc:
        print(f"note: no plot ({exc})")
    print(f"wrote {len(results)} CSV files and metrics.json to {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="uotcs", description="UOTCS helicopter: headless model and experiments")
    parser.add_argument("--params", type=Path, help="TOML parameter file (default: the calibrated rig)")
    parser.add_argument("--second-model", action="store_true", help="massless main beam and pendulum link")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("linearize", help="A, B and the K/(T s²+1) channels at an operating point")
    p.add_argument("--elevation", type=float, required=True, help="elevation [deg]")
    p.add_argument("--pitch", type=float, default=0.0, help="pitch [deg] (default 0)")
    p.add_argument("--thrust", type=float, default=0.0, help="thrust per motor [N] (default 0)")
    p.add_argument("--lw", type=float, help="counterweight length [m] (default: eq. (8) balance)")
    p.set_defaults(func=cmd_linearize)

    p = sub.add_parser("calibrate", help="fit the parameters to eq. (8) and Table 2 and compare")
    p.add_argument("--out", type=Path, help="write the fitted set as TOML")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("list", help="the paper's experiments (scenarios) and their curves")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("run", help="run one scenario: a CSV per curve, metrics.json and a PNG plot")
    p.add_argument("scenario", help="e.g. fig11 (see `uotcs list`)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--duration", type=float, help="override the scenario's duration [s]")
    p.add_argument("--every", type=int, default=5, help="write every n-th 2 ms sample (default 5: 100 Hz)")
    p.set_defaults(func=cmd_run)

    from . import fairfight_report

    fairfight_report.register_cli(sub)

    p = sub.add_parser("report", help="regenerate docs/reproduction.md")
    p.add_argument("--out", default="docs/reproduction.md")
    p.add_argument("--section", action="append", help="only these sections (default: all)")
    p.set_defaults(func=cmd_report)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError, KeyError) as exc:
        print(f"uotcs: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
