"""Tests for uotcs_core.experiments.scenarios and the ``uotcs list | run`` commands.

* every scenario runs headless on a short horizon, with finite trajectories, the CSV
  columns of SPEC §6 and the setpoints the scenario declares;
* fig. 11 (the issue's acceptance) runs in full;
* the paper's qualitative claims that our reproduction keeps (docs/controllers.md lists
  the ones it does not keep; those are deliberately not asserted here).
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from uotcs_core import Params
from uotcs_core.model.equilibrium import counterweight_length, trim_thrust
from uotcs_core.experiments.scenarios import SCENARIOS, get_scenario, rig, run_curve, run_scenario
from uotcs_core.simulation import CSV_COLUMNS

from _cli import run_uotcs

SPEC_COLUMNS = (
    "t_s",
    "travel_deg",
    "elevation_deg",
    "pitch_deg",
    "travel_ref_deg",
    "elevation_ref_deg",
    "pitch_ref_deg",
    "Ff_N",
    "Fb_N",
)
SPEC_NAMES = ("fig6", "fig7a", "fig7b", "fig8", "fig9", "fig10", "fig11", "fig12", "fig13", "fig14", "fig15", "fig16")
SHORT = 3.0  # s


def _uotcs(*args):
    return run_uotcs(*args)


@pytest.fixture(scope="module")
def short_runs():
    return {name: run_scenario(name, duration=SHORT) for name in SCENARIOS}


@pytest.fixture(scope="module")
def fig11():
    return run_scenario("fig11")


def _full(name, *labels):
    sc = get_scenario(name)
    return {label: run_curve(sc, sc.curve(label)) for label in labels}


@pytest.fixture(scope="module")
def fig8():
    return _full("fig8", "a1", "a2", "a3", "a4", "b1", "b2", "b3", "b4")


@pytest.fixture(scope="module")
def fig13():
    return _full("fig13", "a1", "a2", "b1", "b2", "a1_second", "b1_second")


# ------------------------------------------------------------------------------ every scenario


def test_the_spec_names_every_scenario():
    assert tuple(SCENARIOS) == SPEC_NAMES
    for name, sc in SCENARIOS.items():
        labels = [c.label for c in sc.curves]
        assert labels and len(set(labels)) == len(labels), name
        assert set(sc.paper) <= set(labels), name  # paper numbers only for curves that exist


def test_unknown_scenario_names_the_valid_ones():
    with pytest.raises(ValueError, match="unknown scenario 'nope'") as info:
        get_scenario("nope")
    assert all(name in str(info.value) for name in SPEC_NAMES)
    with pytest.raises(KeyError, match="curves"):
        get_scenario("fig11").curve("z9")


@pytest.mark.parametrize("name", SPEC_NAMES)
def test_scenario_runs_headless_with_finite_trajectories(short_runs, name):
    sc = get_scenario(name)
    results = short_runs[name]
    assert list(results) == [c.label for c in sc.curves]
    for label, res in results.items():
        traj = res.trajectory
        assert traj.t[-1] == pytest.approx(SHORT)
        assert np.all(np.isfinite(traj.x)) and np.all(np.isfinite(traj.u)), label
        assert np.all(np.isfinite(traj.u_cmd)), label
        assert tuple(traj.columns())[: len(SPEC_COLUMNS)] == SPEC_COLUMNS
        assert traj.meta["scenario"] == name and traj.meta["curve"] == label
        if res.curve.saturation:
            assert np.all(traj.u >= 0.0) and np.all(traj.u <= 0.5 + 1e-12), label  # per motor [0, Fmax]


@pytest.mark.parametrize("name", SPEC_NAMES)
def test_scenario_setpoints_match_the_scenario(short_runs, name):
    sc = get_scenario(name)
    for label, res in short_runs[name].items():
        traj, curve = res.trajectory, res.curve
        assert math.degrees(traj.x[0, 1]) == pytest.approx(sc.start_elevation), label
        assert np.all(traj.x[0, [0, 2, 3, 4, 5]] == 0.0), label  # at rest, level pitch
        cols = traj.columns()
        assert np.all(np.isnan(cols["travel_ref_deg"])), label  # the paper never commands travel
        assert np.allclose(cols["elevation_ref_deg"], sc.elevation_ref), label
        pitch = sc.pitch_ref if curve.pitch_step else 0.0
        assert np.allclose(cols["pitch_ref_deg"], pitch), label


def test_scenario_rigs():
    # group one keeps the default counterweight, which holds −15° at zero thrust (eq. 8)
    fig8 = get_scenario("fig8")
    lw = rig(fig8).Lw
    assert lw == pytest.approx(0.2235, rel=5e-3)
    assert lw == pytest.approx(counterweight_length(Params(), math.radians(-15.0)), rel=5e-3)
    # the −30° experiments balance the rig there: it rests at −30° with the motors off
    fig11 = get_scenario("fig11")
    assert trim_thrust(rig(fig11), math.radians(-30.0)) == pytest.approx(0.0, abs=1e-12)
    # the second model: massless main beam and pendulum link, the rest unchanged
    second = rig(fig11, "second")
    assert second.ma == second.mh == 0.0 and second.mc == rig(fig11).mc


def test_second_model_curves_run_on_the_second_model(short_runs):
    for name in ("fig13", "fig15", "fig16"):
        for label, res in short_runs[name].items():
            params = res.trajectory.meta["params"]
            assert (params.ma == 0.0) == (res.curve.model == "second"), (name, label)


def test_held_start_holds_the_initial_thrust(short_runs):
    # fig 7a: level start held by the trim thrust, only pitch steps: the collective is the trim
    traj = short_runs["fig7a"]["a"].trajectory
    params = traj.meta["params"]
    F0 = trim_thrust(params, 0.0)
    assert F0 > 0
    assert traj.u_cmd[0].sum() == pytest.approx(2 * F0, rel=1e-9)
    assert abs(math.degrees(traj.x[-1, 1])) < 2.0  # elevation stays near level while pitching


def test_runs_are_deterministic():
    a = run_scenario("fig11", duration=2.0)["a1"].trajectory
    b = run_scenario("fig11", duration=2.0)["a1"].trajectory
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)


# ------------------------------------------------------------------- fig 11: the acceptance


@pytest.mark.parametrize("label", ["a1", "a3"])
def test_fig11_flc_reaches_level_without_overshoot(fig11, label):
    res = fig11[label]
    assert math.degrees(res.trajectory.x[0, 1]) == pytest.approx(-30.0)
    m = res.metrics["elevation"]
    assert m.step_size == pytest.approx(30.0)
    assert m.overshoot_pct <= 5.0
    assert m.settling_time_s <= 10.0
    assert abs(m.steady_state_error) < 0.1  # deg


def test_fig11_gain_half_and_one_barely_differ(fig11):
    a1, a2 = fig11["a1"].metrics["elevation"], fig11["a2"].metrics["elevation"]
    assert abs(a1.overshoot_pct - a2.overshoot_pct) < 10.0
    assert abs(a1.settling_time_s - a2.settling_time_s) < 2.0


def test_fig11_saturation_is_active_for_the_flc(fig11):
    """a1 and a3 differ only by the saturation: it must actually clip something."""
    traj = fig11["a1"].trajectory
    assert np.any(traj.u_cmd != traj.u)
    assert np.any(fig11["a3"].trajectory.u < 0.0)  # without limits the FLC asks for negative thrust


def test_fig11_flc_overshoots_less_than_pid(fig11):
    for flc, pid in (("a1", "b1"), ("a3", "b3")):
        assert fig11[flc].metrics["elevation"].overshoot_pct + 5.0 < fig11[pid].metrics["elevation"].overshoot_pct


# ---------------------------------------------------------------------- the paper's qualitative claims


def _el(results, label):
    return results[label].metrics["elevation"]


def test_fig8_pitching_raises_elevation_overshoot_only_with_saturation(fig8):
    # with saturation (gain ½ and 1): the pitch step costs elevation overshoot
    assert _el(fig8, "b1").overshoot_pct > _el(fig8, "a1").overshoot_pct + 5.0
    assert _el(fig8, "b2").overshoot_pct > _el(fig8, "a2").overshoot_pct + 5.0
    assert _el(fig8, "b1").settling_time_s > _el(fig8, "a1").settling_time_s
    # without saturation the coupling is weak
    for a, b in (("a3", "b3"), ("a4", "b4")):
        assert abs(_el(fig8, b).overshoot_pct - _el(fig8, a).overshoot_pct) < 2.0
        assert abs(_el(fig8, b).settling_time_s - _el(fig8, a).settling_time_s) < 1.0


def test_fig13_second_model_is_faster_with_less_overshoot(fig13):
    for first, second in (("a1", "a1_second"), ("b1", "b1_second")):
        assert _el(fig13, second).settling_time_s <= _el(fig13, first).settling_time_s
        assert _el(fig13, second).overshoot_pct < _el(fig13, first).overshoot_pct


def test_fig13_flc_overshoots_less_than_pid(fig13):
    assert _el(fig13, "a1").overshoot_pct + 5.0 < _el(fig13, "b1").overshoot_pct


def test_fig14_pd_pitch_lowers_the_pid_elevation_overshoot(fig13):
    pd = _full("fig14", "b1")["b1"]
    assert pd.metrics["elevation"].overshoot_pct + 5.0 < _el(fig13, "b1").overshoot_pct


def test_fig15_pd_leaves_a_pitch_error_fig16_pid_does_not():
    pd = _full("fig15", "b1")["b1"].metrics["pitch"]
    pid = _full("fig16", "b1")["b1"].metrics["pitch"]
    assert pd.step_size == pid.step_size == pytest.approx(-5.0)
    assert abs(pd.steady_state_error) > 0.1 * 5.0  # > 0.5° of a 5° step
    assert abs(pid.steady_state_error) < 0.01 * 5.0


# --------------------------------------------------------------------------------------------- CLI


def test_cli_run_fig11_writes_csv_and_metrics(tmp_path):
    out = tmp_path / "fig11"
    proc = _uotcs("run", "fig11", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    labels = [c.label for c in get_scenario("fig11").curves]
    for label in labels:
        with open(out / f"{label}.csv", newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
        header = rows[0]
        assert tuple(header[: len(SPEC_COLUMNS)]) == SPEC_COLUMNS
        assert tuple(header) == CSV_COLUMNS
        data = {name: [r[i] for r in rows[1:]] for i, name in enumerate(header)}
        assert set(data["travel_ref_deg"]) == {""}  # no travel setpoint: empty field, not "nan"
        table = np.array([[float(v) for v in r] for r in zip(*(data[c] for c in header if c != "travel_ref_deg"))])
        assert np.all(np.isfinite(table))
        t = np.array(data["t_s"], float)
        assert t[0] == 0.0 and t[-1] == pytest.approx(25.0) and np.allclose(np.diff(t), 0.01)  # 100 Hz
        elevation = np.array(data["elevation_deg"], float)
        assert elevation[0] == pytest.approx(-30.0)
        assert set(data["elevation_ref_deg"]) == {"0"}

    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["scenario"] == "fig11"
    assert list(metrics["curves"]) == labels
    for label, entry in metrics["curves"].items():
        el = entry["elevation"]
        assert isinstance(el["overshoot_pct"], float) and isinstance(el["settling_time_s"], float), label
        # the numbers agree with the CSV they sit beside (100 Hz samples of the same run)
        with open(out / f"{label}.csv", newline="", encoding="utf-8") as fh:
            y = np.array([float(r["elevation_deg"]) for r in csv.DictReader(fh)])
        assert el["overshoot_pct"] == pytest.approx(max(0.0, y.max()) / 30.0 * 100.0, abs=0.2)
    assert metrics["curves"]["a1"]["paper"] == {"overshoot_pct": 0.0, "settling_time_s": 8.0}
    assert metrics["curves"]["a1"]["elevation"]["overshoot_pct"] <= 5.0
    assert metrics["curves"]["a1"]["elevation"]["settling_time_s"] <= 10.0


def test_cli_run_unknown_scenario_exits_2_naming_the_valid_ones(tmp_path):
    proc = _uotcs("run", "nope", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2
    assert "nope" in proc.stderr
    for name in SPEC_NAMES:
        assert name in proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_list_lists_every_scenario():
    proc = _uotcs("list")
    assert proc.returncode == 0, proc.stderr
    listed = [line.split()[0] for line in proc.stdout.splitlines() if line.strip()]
    assert listed == list(SPEC_NAMES)
    assert "a1, a2, a3, b1, b3" in proc.stdout  # the fig 11 curves
