"""What moves the reduced study's numbers between machines, and the LAPACK tolerance of
tests/test_fairfight.py (``LAPACK_REL``); docs/reproduction.md, "Reproducible on another machine".

    python benchmarks/reproducibility.py tolerance          # ~1 min on the 2-core box
    python benchmarks/reproducibility.py study --under OPENBLAS_CORETYPE=Sandybridge
    python benchmarks/reproducibility.py study --under GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA
    python benchmarks/reproducibility.py study --under NUMBA_CPU_NAME=generic
    python benchmarks/reproducibility.py study --fastmath

``study``: the smoke study of tests/data/fairfight_smoke (``fair_fight(n_rigs=4,
budget="smoke")``) in a subprocess with the setting (numba's cache in a temporary folder,
so the kernels are compiled for it; ``--fastmath``: the project's _kernels.py with
``_FASTMATH = True``), compared with the checked-in file: how many values moved, and by how
much, under "LQR" and elsewhere.

``tolerance``:

1. The LQR gain K of the fair fight (nominal rig, default weights, at the 0° setpoint)
   under OpenBLAS cores other than the one it picked (OPENBLAS_CORETYPE, one subprocess
   each; only cores this CPU can run are worth trying): how far K moves.
2. K's sensitivity to its inputs: A and B of the augmented system moved by one ulp per
   entry (random signs, 200 draws).
3. The study's LQR numbers (nominal manoeuvre and 4 perturbed rigs, as
   ``fair_fight(n_rigs=4, budget="smoke")`` has them) when each entry of K moves by
   ``--delta`` relative, one at a time; the moves summed are the worst case over all sign
   patterns (linearised), then checked by one run with those signs at ``--budget``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np

import uotcs_core.control.lqr as lqr
from uotcs_core.control import ControllerConfig
from uotcs_core.experiments import fairfight as ff

CORES = (
    "Haswell",
    "Zen",
    "Sandybridge",
    "Nehalem",
    "Core2",
    "Prescott",
    "Atom",
    "Barcelona",
    "Bulldozer",
    "Piledriver",
    "Excavator",
    "Penryn",
)
_K_CODE = (
    "import json; from uotcs_core.experiments import fairfight as ff; from uotcs_core.control.lqr import "
    "lqr_gain; P, _, ref, _ = ff.manoeuvre(); print(json.dumps(lqr_gain(P, float(ref[1]), {}, "
    "travel=False)[0].tolist()))"
)


def _gain() -> np.ndarray:
    P, _, ref, _ = ff.manoeuvre()
    return lqr.lqr_gain(P, float(ref[1]), {}, travel=False)[0]


def core_spread(cores) -> float:
    K0 = _gain()
    worst = 0.0
    for core in cores:
        res = subprocess.run(
            [sys.executable, "-c", _K_CODE],
            capture_output=True,
            text=True,
            env={**os.environ, "OPENBLAS_CORETYPE": core},
        )
        if res.returncode != 0:
            print(f"  {core:12s} did not run here")
            continue
        rel = float(np.max(np.abs(np.array(json.loads(res.stdout)) - K0) / np.abs(K0)))
        worst = max(worst, rel)
        print(f"  {core:12s} max |dK/K| = {rel:.2e}")
    return worst


def input_sensitivity(draws: int = 200) -> float:
    from scipy.linalg import solve_continuous_are as care

    seen = {}

    def spy(A, B, Q, R):
        seen.update(A=A, B=B, Q=Q, R=R)
        return care(A, B, Q, R)

    lqr.solve_continuous_are = spy
    try:
        K0 = _gain()
    finally:
        lqr.solve_continuous_are = care
    A, B, Q, R = seen["A"], seen["B"], seen["Q"], seen["R"]
    rng, worst = np.random.default_rng(0), 0.0
    for _ in range(draws):
        A1 = A + rng.choice([-1.0, 1.0], A.shape) * np.spacing(np.abs(A)) * (A != 0)
        B1 = B + rng.choice([-1.0, 1.0], B.shape) * np.spacing(np.abs(B)) * (B != 0)
        K = np.linalg.solve(R, B1.T @ care(A1, B1, Q, R))
        worst = max(worst, float(np.max(np.abs(K - K0) / np.abs(K0))))
    return worst


def _flat(d, where=""):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _flat(v, f"{where}.{k}")
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _flat(v, f"{where}[{i}]")
    elif isinstance(d, float):
        yield where, d


def lqr_numbers(scale=None) -> dict[str, float]:
    """The study's LQR values with K × (1 + scale) (scale (2, 6) or None)."""
    original = lqr.lqr_gain

    def moved(*args, **kw):
        K, F0 = original(*args, **kw)
        return (K if scale is None else K * (1.0 + scale)), F0

    lqr.lqr_gain = moved
    try:
        cfg = ControllerConfig("lqr", "lqr")
        run = ff.run_manoeuvre(cfg)
        nominal = {
            "objective": float(ff.objective(run)[0]),
            "metrics": ff._step_metrics(run, 0),
            "thrust_rate": float(ff.manoeuvre_metrics(run)["thrust_rate"][0]),
        }
        robust = ff.robustness({"LQR": cfg}, 4, 0.2, 0)["LQR"]
    finally:
        lqr.lqr_gain = original
    return dict(_flat(ff._jsonable({"controllers.LQR": nominal, "robustness.controllers.LQR": robust})))


def _rel(now, base):
    return {k: (abs(now[k] - v) / abs(v) if v else abs(now[k] - v)) for k, v in base.items()}


ROOT = Path(__file__).resolve().parents[1]
CHECKED_IN = ROOT / "tests" / "data" / "fairfight_smoke" / "fairfight.json"
_STUDY_CODE = """
import importlib.util, json, sys
if {fastmath!r}:  # the project's kernels with _FASTMATH = True, before anything imports them
    import uotcs_core.model
    spec = importlib.util.spec_from_file_location("uotcs_core.model._kernels", {kernels!r})
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    assert module._FASTMATH
from uotcs_core.experiments import fairfight as ff
print(json.dumps(ff.fair_fight(n_rigs=4, budget="smoke", seed=0, progress=None)))
"""


def study(under: list[str], fastmath: bool) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba_cache")}
        env.update(dict(setting.split("=", 1) for setting in under))
        kernels = Path(tmp) / "_kernels.py"
        if fastmath:
            source = (ROOT / "uotcs_core" / "model" / "_kernels.py").read_text(encoding="utf-8")
            kernels.write_text(source.replace("\n_FASTMATH = False\n", "\n_FASTMATH = True\n"), encoding="utf-8")
        code = textwrap.dedent(_STUDY_CODE.format(fastmath=fastmath, kernels=str(kernels)))
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
    if res.returncode != 0:
        print(res.stderr, file=sys.stderr)
        return 1
    fresh = dict(_flat(json.loads(res.stdout.strip().splitlines()[-1])))
    checked_in = dict(_flat(json.loads(CHECKED_IN.read_text(encoding="utf-8"))))
    keys = [k for k in checked_in if ".seconds" not in k and ".environment" not in k]
    rel = _rel({k: fresh[k] for k in keys}, {k: checked_in[k] for k in keys})
    moved = {k: rel[k] for k in keys if fresh[k] != checked_in[k]}
    lqr_moved = {k: r for k, r in moved.items() if ".LQR." in k}
    other = {k: r for k, r in moved.items() if ".LQR." not in k}
    label = " ".join(under + (["fast-math"] if fastmath else [])) or "as installed"
    print(f"{label}: {len(moved)} of {len(keys)} values moved against {CHECKED_IN.relative_to(ROOT)}")
    for name, group in (("under LQR", lqr_moved), ("elsewhere", other)):
        worst = max(group, key=group.get, default=None)
        print(f"  {name}: {len(group)}" + (f", at most {group[worst]:.2e} relative ({worst})" if worst else ""))
    return 0


def tolerance(cores: int, delta: float, budget: float) -> int:
    if cores:
        print("1. K under other OpenBLAS cores:")
        print(f"   largest: {core_spread(CORES[:cores]):.2e}")
    print(f"2. K moved by one-ulp changes of A and B: up to {input_sensitivity():.2e} relative")
    base = lqr_numbers()
    total, signs = dict.fromkeys(base, 0.0), {}
    for i in range(2):
        for j in range(6):
            e = np.zeros((2, 6))
            e[i, j] = delta
            now = lqr_numbers(e)
            for k in base:
                total[k] += abs(now[k] - base[k])
                signs.setdefault(k, np.zeros((2, 6)))[i, j] = np.sign(now[k] - base[k])
    rel = {k: (total[k] / abs(v) if v else total[k]) for k, v in base.items()}
    order = sorted(rel, key=rel.get, reverse=True)
    print(f"3. worst case per {delta:g} in every entry of K (one entry at a time, summed):")
    for k in order[:3]:
        print(f"   {rel[k]:.2e}  {k} (= {base[k]!r})")
    worst = order[0]
    measured = _rel(lqr_numbers(signs[worst] * budget), base)
    print(
        f"   at {budget:g}: {rel[worst] * budget / delta:.2e} linearised, "
        f"{measured[worst]:.2e} measured with those signs ({worst})"
    )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    t = sub.add_parser("tolerance", help="how far LAPACK moves K, and K the study's LQR numbers")
    t.add_argument("--cores", type=int, default=len(CORES), help="how many of the OpenBLAS cores to try")
    t.add_argument("--delta", type=float, default=1e-14, help="relative move of one entry of K")
    t.add_argument("--budget", type=float, default=2.5e-14, help="relative move of every entry of K")
    s = sub.add_parser("study", help="the smoke study under a setting, against the checked-in file")
    s.add_argument("--under", action="append", default=[], metavar="VAR=VALUE", help="an environment variable")
    s.add_argument("--fastmath", action="store_true", help="the kernels compiled with fastmath=True")
    args = ap.parse_args(argv)
    if args.what == "tolerance":
        return tolerance(args.cores, args.delta, args.budget)
    return study(args.under, args.fastmath)


if __name__ == "__main__":
    sys.exit(main())
