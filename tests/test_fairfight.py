"""The fair fight: batch closed loop = scalar simulate, tuning, robustness, report section."""

import json
import math

import numpy as np
import pytest

from uotcs_core.experiments import fairfight as ff
from uotcs_core.experiments import fairfight_report as ffr
from uotcs_core.control import DEFAULT_FMAX, ControllerConfig, build_controller
from uotcs_core.model.equilibrium import trim_thrust
from uotcs_core.metrics import step_metrics
from uotcs_core.simulation import Saturation, simulate

SAT = Saturation(f_max=DEFAULT_FMAX)
PARAMS, X0, REF, T = ff.manoeuvre()
HOLD = 5  # RK4 steps per controller period: the batch records every 5th scalar sample


def _scalar(cfg, params=PARAMS, F0=0.0, t_final=T):
    controller = build_controller(params, cfg, saturation=SAT, initial_thrust=F0)
    return simulate(params, X0, t_final, controller=controller, reference=REF, saturation=SAT)


@pytest.mark.parametrize(
    "configs, F0",
    [
        (
            [
                ControllerConfig("flc", "flc"),
                ControllerConfig("flc", "flc", anti_windup=False, share=1.0),
                ControllerConfig("flc", "flc", gains={"elevation": {"ke": 1.2, "ki": 0.0}, "pitch": {"ko": 40.0}}),
            ],
            0.0,
        ),
        (
            [
                ControllerConfig("pid", "pid"),
                ControllerConfig("pid", "pid", anti_windup=False),
                ControllerConfig("pid", "pid", gains={"elevation": {"kp": 3.0, "tf": 0.0}, "pitch": {"ki": 0.0}}),
            ],
            0.0,
        ),
        ([ControllerConfig("pid", "pd"), ControllerConfig("pid", "pd", gains={"pitch": {"kd": 2.0}})], 0.0),
        ([ControllerConfig("flc", "flc"), ControllerConfig("flc", "flc", gains={"elevation": {"ki": 0.0}})], 0.3),
        ([ControllerConfig("pid", "pid"), ControllerConfig("pid", "pid", anti_windup=False, share=1.0)], 0.3),
        (
            [
                ControllerConfig("pid", "pid", feedforward=True),
                ControllerConfig("pid", "pid", feedforward=True, share=1.0),
            ],
            0.3,
        ),
        ([ControllerConfig("lqr", "lqr"), ControllerConfig("lqr", "lqr", gains={"lqr": {"q_angle": 30.0}})], 0.0),
    ],
    ids=["flc", "pid", "pd", "flc-held", "pid-held", "pid-feedforward-held", "lqr"],
)
def test_each_batch_row_equals_the_scalar_simulation(configs, F0):
    run = ff.batch_closed_loop(PARAMS, configs, X0, REF, T, saturation=SAT, initial_thrust=F0)
    assert run.x.shape == (len(configs), int(T / 0.01) + 1, 6) and not run.diverged.any()
    for k, cfg in enumerate(configs):
        tr = _scalar(cfg, F0=F0)
        assert np.max(np.abs(run.x[k, :, :3] - tr.x[::HOLD, :3])) < 1e-9, cfg
        assert np.max(np.abs(run.u[k, :-1] - tr.u[:-1:HOLD])) < 1e-9


def test_rows_may_be_different_rigs():
    rows = ff.perturbed_rigs(2, 0.2, seed=5)
    cfg = ControllerConfig("pid", "pid")
    run = ff.batch_closed_loop(rows, cfg, X0, REF, 5.0, saturation=SAT)
    for k, row in enumerate(rows):
        params = PARAMS.replace(**dict(zip(PARAMS.as_dict(), row)))
        assert np.max(np.abs(run.x[k] - _scalar(cfg, params, t_final=5.0).x[::HOLD])) < 1e-9


def test_gain_arrays_override_configs_per_row():
    run = ff.batch_closed_loop(
        PARAMS, ControllerConfig("pid", "pid"), X0, REF, 5.0, saturation=SAT, gains={"elevation": {"kp": [1.0, 2.0]}}
    )
    tr = _scalar(ControllerConfig("pid", "pid", gains={"elevation": {"kp": 2.0}}), t_final=5.0)
    assert np.max(np.abs(run.x[1] - tr.x[::HOLD])) < 1e-9


def test_vectorised_metrics_equal_step_metrics():
    run = ff.run_manoeuvre([ControllerConfig("flc", "flc"), ControllerConfig("flc", "flc", anti_windup=False)])
    m = ff.manoeuvre_metrics(run)
    for k in range(2):
        for axis, idx in (("elevation", 1), ("pitch", 2)):
            ref = step_metrics(run.t, np.degrees(run.x[k, :, idx]), t_step=0.0, y_final_ref=math.degrees(REF[idx]))
            assert m[f"{axis}_itae"][k] == pytest.approx(ref.itae, rel=1e-12)
            assert m[f"{axis}_overshoot_pct"][k] == pytest.approx(ref.overshoot_pct, rel=1e-12, abs=1e-12)
            assert m[f"{axis}_undershoot_pct"][k] == pytest.approx(ref.undershoot_pct, rel=1e-12, abs=1e-12)
    J = ff.objective(run)
    shoot = sum(m[f"{a}_{k}_pct"][0] ** 2 for a in ("elevation", "pitch") for k in ("overshoot", "undershoot"))
    rate = np.mean(np.abs(np.diff(run.u[0, :-1], axis=0))) / 0.01  # N/s, both motors
    assert m["thrust_rate"][0] == pytest.approx(rate, rel=1e-12)
    assert J[0] == pytest.approx(
        m["elevation_itae"][0] + m["pitch_itae"][0] + ff.OVERSHOOT_WEIGHT * shoot + ff.EFFORT_WEIGHT * rate
    )
    assert m["pitch_undershoot_pct"][0] > 10  # the paper's FLC dips the wrong way first: now it costs


def test_tiny_tune_is_no_worse_than_its_start_and_deterministic():
    lines = []
    a = ff.tune("pid", members=6, maxiter=2, seed=3, progress=lines.append)
    b = ff.tune("pid", members=6, maxiter=2, seed=3, progress=None)
    assert a.objective <= a.start_objective
    assert a.start_config == ControllerConfig("pid", "pid")
    assert a.config == b.config and a.objective == b.objective and a.history == b.history
    assert len(lines) == len(a.history) == 2 and "generation 1/2" in lines[0]
    flc = ff.tune("flc", members=8, maxiter=1, seed=0, progress=None)
    assert flc.objective <= flc.start_objective and set(flc.config.gains["pitch"]) == {"ke", "kde", "ko", "ki"}


def test_perturbed_rigs_vary_masses_only_and_rest_at_minus_30():
    rows = ff.perturbed_rigs(8, 0.2, seed=1)
    names = list(PARAMS.as_dict())
    nominal = PARAMS.as_array()
    ratio = rows / nominal
    for j, name in enumerate(names):
        if name in ff.VARIED:
            assert np.all((ratio[:, j] >= 0.8) & (ratio[:, j] <= 1.2)) and np.ptp(ratio[:, j]) > 0
        elif name != "Lw":
            assert np.all(ratio[:, j] == 1.0), name
    for row in rows:  # Lw re-balanced: at rest at −30° with the motors off
        assert abs(trim_thrust(PARAMS.replace(**dict(zip(names, row))), math.radians(-30.0))) < 1e-12


def test_robustness_shapes_and_the_nominal_case_equals_a_single_run():
    configs = {"FLC": ControllerConfig("flc", "flc"), "LQR": ControllerConfig("lqr", "lqr")}
    out = ff.robustness(configs, n_rigs=8, spread=0.2)
    for r in out.values():
        assert set(r["percentiles"]) == {
            "elevation_overshoot_pct",
            "elevation_settling_time_s",
            "pitch_overshoot_pct",
            "pitch_settling_time_s",
        }
        assert all(len(p) == 3 and p[0] <= p[1] <= p[2] for p in r["percentiles"].values())
        assert all(len(v) == 8 for v in r["values"].values()) and isinstance(r["failures"], int)
    nominal = ff.robustness({"FLC": configs["FLC"]}, n_rigs=2, spread=0.0)["FLC"]
    tr = _scalar(configs["FLC"])
    for axis, idx in (("elevation", 1), ("pitch", 2)):
        m = step_metrics(tr.t[::HOLD], np.degrees(tr.x[::HOLD, idx]), t_step=0.0, y_final_ref=math.degrees(REF[idx]))
        assert nominal["values"][f"{axis}_overshoot_pct"] == pytest.approx([m.overshoot_pct] * 2, abs=1e-9)
        assert nominal["values"][f"{axis}_settling_time_s"] == pytest.approx([m.settling_time_s] * 2, abs=1e-9)
        assert nominal["percentiles"][f"{axis}_settling_time_s"] == pytest.approx([m.settling_time_s] * 3)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: ff.robustness({"FLC": ControllerConfig()}, n_rigs=4, spread=1.0), "1.0"),
        (lambda: ff.robustness({"FLC": ControllerConfig()}, n_rigs=4, spread=-0.1), "-0.1"),
        (lambda: ff.robustness({"FLC": ControllerConfig()}, n_rigs=0), "n_rigs.*0"),
        (lambda: ff.perturbed_rigs(2.5), "2.5"),
        (lambda: ff.tune("lqr"), "'lqr'"),
        (lambda: ff.fair_fight(("pid", "pd")), "'pd'"),
        (lambda: ff.tune("pid", members=2), "members=2"),
        (
            lambda: ff.batch_closed_loop(PARAMS, ControllerConfig(travel="flc"), X0, REF, 1.0, saturation=SAT),
            "travel 'flc'",
        ),
        (
            lambda: ff.batch_closed_loop(
                PARAMS,
                ControllerConfig("pid", "pid"),
                X0,
                REF,
                1.0,
                saturation=SAT,
                gains={"elevation": {"kp": [1.0, 99.0]}},
            ),
            "kp = 99.0",
        ),
        (lambda: ff.batch_closed_loop(PARAMS, ControllerConfig(), X0, REF, 1.005, saturation=SAT), "t_final=1.005"),
        (
            lambda: ff.batch_closed_loop(
                PARAMS, [ControllerConfig(), ControllerConfig("pid", "pid")], X0, REF, 1.0, saturation=SAT
            ),
            "same elevation",
        ),
    ],
)
def test_bad_inputs_raise_value_errors_naming_the_value(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_report_section_is_generated_from_a_run(tmp_path):
    res = ff.fair_fight(("pid",), n_rigs=2, budget="quick", progress=None)
    json.dumps(res, allow_nan=False)  # the cache is plain JSON
    (tmp_path / "r.json").write_text(json.dumps(res))
    text = ffr.report_section(tmp_path / "r.json")
    assert text.startswith("## A fair fight: tuned PID vs FLC, and robustness")
    for name in ("FLC (paper gains)", "PID (default)", "PID (tuned)", "LQR"):
        assert f"| {name} |" in text
    assert f"{res['controllers']['PID (tuned)']['objective']:.1f}" in text
    assert "paper's conclusion" in text and "quick budget" in text and "None" not in text


def test_the_tune_command_parses_its_options():
    from uotcs_core.cli import build_parser

    args = build_parser().parse_args(["tune", "--kind", "pid", "--rigs", "16", "--quick", "--out", "x"])
    assert (args.kind, args.rigs, args.quick, args.out, args.seed) == ("pid", 16, True, "x", 0)
    assert callable(args.func)


# Numbers that pass through LAPACK/BLAS: the LQR's (control/lqr.py: the gain K from scipy's
# solve_continuous_are, np.linalg.solve and a matrix product, on A, B from linearize, whose
# complex-step accelerations solve with LAPACK too). OpenBLAS picks its kernels by the CPU,
# and they round differently: under 11 other cores (OPENBLAS_CORETYPE=Zen, Sandybridge,
# ... Penryn) K moved by at most 5.0e-15 relative per entry against Haswell's (the one
# picked on the AMD EPYC that made the file), and the study, run under Sandybridge and
# under Prescott, moved in 39 values, all under "LQR" (by <= 1.1e-12). Nothing else in
# the study calls LAPACK or BLAS. The figures here: ``python benchmarks/reproducibility.py
# tolerance`` and ``... study --under OPENBLAS_CORETYPE=Sandybridge`` (and the others below).
LAPACK_KEYS = frozenset({"LQR"})
# The tolerance: a one-ulp change of A and B moves K by up to 1.2e-14 relative (LAPACK's
# own rounding is of that order); allow |dK/K| <= 2.5e-14 in every entry (twice that, 5x
# the largest difference between cores). Per 1e-14 in every entry with the worst signs
# (one entry at a time, summed) the most sensitive LQR number, the pitch undershoot (a
# 0.196 % dip), moves 1.74e-11 relative and every other one <= 2.7e-13; at 2.5e-14 that is
# 4.3e-11 (3.4e-11 measured with those signs). 5e-11 covers it. Seen so far: 1.1e-12
# between OpenBLAS cores, 5.2e-12 against the file this one replaced (made on a machine it
# did not record).
LAPACK_REL = 5e-11
# Everything else is the numba kernels, numpy and libm: 1e-12 (as before), and to the bit
# when the file was made in this very environment (provenance.environment(): versions, C
# library, CPU, numba's target, OpenBLAS cores). Across machines libm moves them (and,
# not tried, numpy's AVX-512 power/log10 loops the tuning would use there): glibc's non-FMA
# sin/cos/exp (``study --under GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA``) moved 13
# values, by <= 3.3e-13. Fast-math (``study --fastmath``) moved them <= 4.6e-13: under
# 1e-12, which is why the canary in tests/test_reproducible.py guards the kernels' flags.
IGNORED_KEYS = frozenset({"seconds", "environment"})


def test_the_checked_in_reduced_study_is_reproduced_to_the_last_digits():
    """Published numbers must be the same on any machine with these package versions: no
    fast-math reassociation, deterministic reductions, seeds recorded; LAPACK's within
    LAPACK_REL. Made by ``uotcs tune --budget smoke --rigs 4 --out tests/data/fairfight_smoke``
    (its PNGs not kept)."""
    from pathlib import Path

    from uotcs_core.experiments.provenance import environment

    checked_in = json.loads((Path(__file__).parent / "data" / "fairfight_smoke" / "fairfight.json").read_text())
    fresh = json.loads(json.dumps(ff.fair_fight(n_rigs=4, budget="smoke", seed=0, progress=None)))
    same_environment = checked_in.get("environment") == environment()

    def compare(a, b, where="result", lapack=False):
        if isinstance(a, dict):
            assert set(a) - IGNORED_KEYS == set(b) - IGNORED_KEYS, where
            for k in (k for k in a if k not in IGNORED_KEYS):
                compare(a[k], b[k], f"{where}.{k}", lapack or k in LAPACK_KEYS)
        elif isinstance(a, list):
            assert len(a) == len(b), where
            for i, (x, y) in enumerate(zip(a, b)):
                compare(x, y, f"{where}[{i}]", lapack)
        elif isinstance(a, float) and isinstance(b, float):
            if same_environment:  # the file's own machine and packages: a fast-math build fails here too
                assert a == b, f"{where}: {a!r} != {b!r} in the environment the file was made in"
            else:
                assert a == pytest.approx(b, rel=LAPACK_REL if lapack else 1e-12, abs=1e-12), where
        else:
            assert a == b, where

    compare(fresh, checked_in)
