"""``uotcs identify``: a run of the designed experiment on a known rig gives that rig back,
within intervals that contain the truth; the acceptance run does less well and says so; a run
that shows little keeps the base rig; the whole rig is written, each field marked fitted or
assumed; the rig a run was flown on travels in its CSV's header; units that look wrong are
refused or warned about with the reason.

The small study: one seed of ``benchmarks/bench_identify.py``'s 0.1° rows (the issue-26 rig,
4096-count encoders, 80 ms lag), the identification experiment and the verification run. The
parameters written and the Table 2 channels must be within ``BOUNDS`` and ``CHANNELS``, the
bounds docs/identification.md states for 0.1° (measured by the benchmark over three seeds).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from _cli import run_uotcs
from uotcs_core import Params, load_params
from uotcs_core.experiments import identify_design
from uotcs_core.experiments.identify import check_run, read_run
from uotcs_core.experiments.identify_rig import RIG_PREFIX, parse_rig, rig_header
from uotcs_core.experiments.identify_study import Case, errors, fit, fly, known_plant, study_markdown, truth_plant
from uotcs_core.model.bench import PLANTS, load_bench
from uotcs_core.simulation import csv_text

pytestmark = pytest.mark.xdist_group("identify")  # one worker: the module's fit once

CASE = Case("identification", 0.1)
#: |error| [%] up to 0.1° that docs/identification.md states, per experiment
BOUNDS = {
    "identification": {
        "Lw": 0.05,
        "Ixa": 1,
        "h": 0.05,
        "Izh": 0.5,
        "friction_elevation": 5,
        "friction_pitch": 0.5,
        "rotor_tau_s": 0.5,
    },
    "verification": {
        "Lw": 0.05,
        "Ixa": 2,
        "h": 0.1,
        "Izh": 4,
        "friction_elevation": 8,
        "friction_pitch": 7,
        "rotor_tau_s": 3.5,
    },
}
CHANNELS = {"identification": 0.2, "verification": 1.5}  # |error| [%] of Table 2's K and T
COLUMNS = ("t_s", "travel_deg", "elevation_deg", "pitch_deg", "Ff_N", "Fb_N", "Ff_cmd_N", "Fb_cmd_N")


def _write(path, run, header: str = "") -> None:
    cols = {
        "t_s": run.t,
        "travel_deg": np.degrees(run.q[:, 0]),
        "elevation_deg": np.degrees(run.q[:, 1]),
        "pitch_deg": np.degrees(run.q[:, 2]),
        "Ff_N": run.thrust[:, 0],
        "Fb_N": run.thrust[:, 1],
        "Ff_cmd_N": run.u[:, 0],
        "Fb_cmd_N": run.u[:, 1],
    }
    path.write_text(header + csv_text(cols, COLUMNS), encoding="utf-8")


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """The designed experiment flown by the PID on the study's rig, as its encoders log it."""
    run, flown, _ = fly(CASE)
    path = tmp_path_factory.mktemp("run") / "run.csv"
    _write(path, run)
    return path, flown


@pytest.fixture(scope="module")
def identified(logged):
    """The fit, once for the module (the least squares is most of these tests' time)."""
    path, flown = logged
    run = read_run(path)
    return run, fit(CASE, run), flown


@pytest.fixture(scope="module")
def verification():
    """The acceptance run at the same noise, fitted the same way."""
    case = Case("verification", 0.1)
    run, flown, _ = fly(case)
    result = fit(case, run)
    return errors(result, flown, case), result


def _holds_the_bounds(e, result, experiment):
    for name, p in e["params"].items():
        assert p["status"] == "determined", (name, result.verdict)
        assert abs(p["written_pct"]) <= BOUNDS[experiment][name], (name, p)
    covered = sum(p["covered"] for p in e["params"].values())  # the truth inside the 95 % interval
    assert covered == 7 if experiment == "identification" else covered >= 6, e["params"]
    for axis in ("elevation", "pitch"):
        for k in ("K_pct", "T_pct"):
            assert abs(e["channels"][axis][k]) <= CHANNELS[experiment], (axis, k, e["channels"])


def test_the_designed_run_determines_every_parameter_within_the_stated_bounds(identified):
    run, result, flown = identified
    _holds_the_bounds(errors(result, flown, CASE), result, "identification")
    # the noise (0.1°) and the encoders' quantisation: what is left is the data's, not the model's
    for axis in ("elevation", "pitch"):
        assert 0.09 < result.rms_deg[axis] < 0.12
        assert result.heldout_rms_deg[axis] < 1.1 * result.rms_deg[axis]
        assert result.base_heldout_rms_deg[axis] > 10 * result.heldout_rms_deg[axis]
    assert result.heldout_what == "the last 20 s of the run (60–80 s)" and result.heldout_windows == 6
    assert result.verdict[0] == (
        "verdict: this run determines Lw, Ixa = Iya, h, Izh = Ixh, friction_elevation, friction_pitch, rotor_tau_s"
    )


def test_the_verification_run_holds_its_wider_bounds_and_names_the_push(verification):
    e, result = verification
    _holds_the_bounds(e, result, "verification")
    # the push at 52 s (a torque the log does not record) is named, not predicted
    assert any(a <= 52.0 <= b and "does not record" in why for a, b, why in result.left_out), result.left_out
    assert result.heldout_rms_deg["elevation"] < 0.15 and result.heldout_rms_deg["pitch"] < 0.15


def test_the_designed_experiment_determines_the_pitch_and_the_lag_far_better(identified, verification):
    ident = {x.name: x.half_width for x in identified[1].estimates}
    verif = {x.name: x.half_width for x in verification[1].estimates}
    for name in ("Izh", "friction_pitch", "rotor_tau_s"):
        assert ident[name] * 4 < verif[name], name
    for name in ("Lw", "Ixa", "h", "friction_elevation"):
        assert ident[name] < verif[name], name
    table = study_markdown([errors(identified[1], identified[2], CASE), verification[0]]).splitlines()
    assert table[0].startswith("| experiment | noise | counts | lag | Lw | Ixa | h | Izh |") and len(table) == 4
    assert table[2].startswith("| identification | 0.1° | 4096 | 80 ms |") and "7/7" in table[2]


def test_a_run_that_shows_little_keeps_the_base_rig_and_says_so(tmp_path):
    """The fig. 8 step (25 s): one elevation step, the pitch held level. The pitch's parameters
    are not fitted, the elevation's inertia, friction and the lag not determined: all keep the
    base rig's values, the verdict names them, and the balance Lw's interval allows for them.
    Validated on a second run (the ramps), which the plot shows in a column of its own."""
    from uotcs_core.experiments.identify import plot

    case = Case("step_m15_20", 0.1)
    run, flown, _ = fly(case)
    other, _, _ = fly(Case("ramp", 0.1, seed=1))  # the same rig (no eq. (8) balance), another manoeuvre
    result = fit(case, run, validate=other)
    assert result.heldout_what == "ramp, 0.1°, 4096 counts, lag 80 ms (40 s)" and result.heldout_windows >= 10
    assert result.heldout_rms_deg["elevation"] < 1.0 < result.base_heldout_rms_deg["elevation"]
    assert plot(run, result, tmp_path / "v.png", validate=other).stat().st_size > 10_000
    by = {x.name: x for x in result.estimates}
    assert by["Lw"].determined and abs(by["Lw"].fitted - flown.Lw) <= by["Lw"].half_width
    for name in ("h", "Izh", "friction_pitch"):
        assert by[name].status == "not fitted" and by[name].value == by[name].base
    for name in ("Ixa", "friction_elevation", "rotor_tau_s"):
        assert by[name].status in ("undetermined", "on bound"), (name, by[name])
    base = Params()
    assert result.params.Ixa == base.Ixa and result.params.h == base.h and result.friction[1] == 0.0
    assert result.rotor_tau_s == 0.0
    assert (
        "it does not determine Ixa = Iya, friction_elevation, rotor_tau_s: they keep the base rig's values"
        in result.verdict[0]
    )
    assert "not fitted (nothing in the run shows them): h, Izh = Ixh, friction_pitch" in result.verdict[0]
    assert any("the pitch never moves" in w for w in result.warnings)
    # Table 2 is the base rig's, and its intervals say how little this run knows of it
    assert result.channels["elevation"]["dT"] > 0.1 * result.channels["elevation"]["T"]


def test_the_command_writes_the_whole_rig_each_field_marked(logged, identified, tmp_path, monkeypatch):
    import uotcs_core.experiments.identify as module

    path, _ = logged
    run, result, _ = identified
    base = tmp_path / "bench.toml"  # what the lab knows of its bench: the default rig, dead zone, encoders
    from uotcs_core.model.params import save_params

    save_params(Params(), base, bench=known_plant(CASE).as_table())
    asked = []

    def same_fit(got, base=None, progress=None, f_max=0.5, **kw):
        # The command must ask the fit the module's fixture made: then its answer is that fit's.
        asked.append(kw)
        assert np.array_equal(got.t, run.t) and np.array_equal(got.q, run.q) and np.array_equal(got.u, run.u)
        assert base == Params() and f_max == 0.5 and kw["plant"].as_table() == known_plant(CASE).as_table()
        assert kw["holdout"] == 0.25 and kw["validate"] is None
        return dataclasses.replace(result, base_source=kw["base_source"], bench_source=kw["bench_source"])

    monkeypatch.setattr(module, "identify", same_fit)
    out = tmp_path / "rig.toml"
    res = run_uotcs("identify", str(path), "--params", str(base), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert asked, "the command did not fit"
    assert load_params(out) == result.params  # what the fit found, all of it, in the file
    bench = load_bench(out)
    assert bench.actuators.rotor_tau_s == pytest.approx(0.08, rel=0.02)
    assert bench.actuators.dead_zone_N == 0.01 and bench.sensors.counts_per_rev == (8192, 4096, 4096)
    assert bench.sensors.rate_filter_s == 0.01 and bench.friction[1] == pytest.approx(0.01, rel=0.1)
    text = out.read_text()
    lines = {line.split(" =")[0]: line for line in text.splitlines() if " = " in line}
    assert "fitted: 0.218" in lines["Lw"] and "assumed: --params" in lines["mc"]
    for key in ("dead_zone_N", "counts_per_rev", "rate_filter_s", "thrust_curve", "full_scale_N"):
        assert f"assumed: --params {base} [bench]" in lines[key], key
    assert "fitted:" in lines["rotor_tau_s"] and "elevation fitted" in lines["friction"]
    assert "# verdict: this run determines" in text
    assert "on the last 20 s of the run (60–80 s), not fitted to" in res.stdout  # the held-out error, printed
    assert (tmp_path / "rig.png").stat().st_size > 10_000
    ran = run_uotcs("run", "fig11", "--out", str(tmp_path / "f"), "--duration", "2", "--params", str(out))
    assert ran.returncode == 0, ran.stderr


def test_the_rig_a_run_was_flown_on_travels_in_its_header(tmp_path):
    plant = truth_plant(CASE)
    line = rig_header(Params().replace(Lw=0.21), plant, friction=(0.0, 0.02, 0.01), f_max=0.4, source="here")
    assert line.startswith(RIG_PREFIX) and line.endswith("\n") and line.count("\n") == 1
    rig = parse_rig(line.rstrip("\n"))
    assert rig.params == Params().replace(Lw=0.21) and rig.f_max == 0.4 and rig.source == "here"
    assert rig.plant.actuators == plant.actuators and rig.plant.sensors == plant.sensors
    assert rig.plant.friction == (0.0, 0.02, 0.01)
    path = tmp_path / "run.csv"
    path.write_text(line + "# another comment\nt_s,elevation_deg,pitch_deg,Ff_N,Fb_N\n0,1,0,0,0\n0.01,x,0,0,0\n")
    with pytest.raises(ValueError, match="line 5, column elevation_deg"):  # the file's own line numbers
        read_run(path)
    bad = tmp_path / "bad.csv"
    bad.write_text(RIG_PREFIX + '{"params": {"Lw": -1}, "bench": {}}\nt_s,elevation_deg\n')
    res = run_uotcs("identify", str(bad), "--out", str(tmp_path / "rig.toml"))
    assert res.returncode == 2 and "Params.Lw must be > 0" in res.stderr and res.stderr.count("\n") == 1


def test_the_labs_csv_records_the_rig_and_identify_reads_it():
    from uotcs_lab.live.loop import LabLoop
    from uotcs_lab.panels.export import csv_bytes, rig_line
    from uotcs_lab.live.session import Session

    loop = LabLoop()
    s = Session(loop.dt)
    loop.add(s)
    s.inputs.set_plant("bench")
    s.inputs.set_params(Lw=0.215)
    s.inputs.set_friction(elevation=0.03)
    for k in range(30):
        loop.tick(k / 60)
    snap = s.inputs.request_snapshot()
    loop.tick(31 / 60)
    data = csv_bytes(snap.wait(1.0), rig_line(s.inputs.snapshot())).decode()
    first, columns = data.splitlines()[:2]
    assert first.startswith(RIG_PREFIX) and columns.startswith("t_s,travel_deg")
    rig = parse_rig(first)
    bench = PLANTS["bench"]
    assert rig.params.Lw == 0.215 and rig.source == "uotcs-lab" and rig.f_max == 0.5
    assert rig.plant.actuators == bench.actuators and rig.plant.sensors == bench.sensors
    assert rig.plant.friction == (0.0, 0.03, 0.0)


def test_identify_takes_the_bench_fields_from_the_header_when_no_params_say_them(logged, tmp_path, monkeypatch):
    import uotcs_core.experiments.identify as module

    path, _ = logged
    headed = tmp_path / "headed.csv"
    header = rig_header(Params().replace(mc=2.9), truth_plant(CASE), f_max=0.45, source="uotcs-lab")
    headed.write_text(header + path.read_text(), encoding="utf-8")
    seen = {}

    def spy(run, base=None, progress=None, f_max=0.5, **kw):
        seen.update(base=base, f_max=f_max, **kw)
        raise ValueError("stop here: the test only looks at what the fit was asked")

    monkeypatch.setattr(module, "identify", spy)
    res = run_uotcs("identify", str(headed), "--out", str(tmp_path / "rig.toml"))
    assert res.returncode == 2 and "stop here" in res.stderr
    assert seen["base"].mc == 2.9 and seen["f_max"] == 0.45
    assert seen["plant"].actuators.dead_zone_N == 0.01 and seen["plant"].sensors.counts_per_rev == (8192, 4096, 4096)
    assert seen["bench_source"] == "the run's header (uotcs-lab)"


# ---------------------------------------------------------------------------- units that look wrong
HEAD = "t_s,elevation_deg,pitch_deg,Ff_cmd_N,Fb_cmd_N\n"


def _rows(t, e, p, ff, fb) -> str:
    return HEAD + "".join(f"{a:.6g},{b:.6g},{c:.6g},{d:.6g},{f:.6g}\n" for a, b, c, d, f in zip(t, e, p, ff, fb))


_T = np.arange(0, 20, 0.01)
_MOVE = 10 * np.sin(0.5 * _T), 5 * np.sin(2 * _T), 0.1 + 0.02 * np.sin(_T), 0.1 + 0.02 * np.cos(_T)


@pytest.mark.parametrize(
    "text, words",
    [
        (_rows(_T, np.radians(_MOVE[0]), np.radians(_MOVE[1]), *_MOVE[2:]), "these look like radians"),
        (
            _rows(_T * 1000, *_MOVE),
            "t_s steps by 10 s; identify needs samples every 2 ms to 100 ms; if t_s is in "
            "milliseconds, this is a 10 ms run: divide t_s by 1000",
        ),
        (
            _rows(_T, _MOVE[0], _MOVE[1], 1000 * _MOVE[2], 1000 * _MOVE[3]),
            "not newtons (grams, millinewtons, percent?)",
        ),
        (_rows(_T, 0 * _T + 5, 0 * _T, *_MOVE[2:]), "neither the elevation (range 0°) nor the pitch (range 0°) moves"),
    ],
)
def test_units_that_look_wrong_are_refused_with_the_reason(tmp_path, text, words):
    path = tmp_path / "run.csv"
    path.write_text(text)
    res = run_uotcs("identify", str(path), "--out", str(tmp_path / "rig.toml"))
    assert res.returncode == 2 and words in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert not (tmp_path / "rig.toml").exists()


def test_thrust_beyond_the_limit_is_warned_about(tmp_path):
    path = tmp_path / "run.csv"
    t = _T
    path.write_text(
        "t_s,elevation_deg,pitch_deg,Ff_cmd_N,Fb_cmd_N,Ff_N,Fb_N\n"
        + "".join(
            f"{a:.6g},{b:.6g},{c:.6g},{d:.6g},{d:.6g},{f:.6g},{f:.6g}\n"
            for a, b, c, d, f in zip(t, _MOVE[0], _MOVE[1], 0.6 + 0 * t, 0.8 + 0 * t)
        )
    )
    warnings, frozen = check_run(read_run(path), 0.5)
    assert any("Ff_N/Fb_N (the thrust applied) reach 0.8 N, beyond the limit 0.5 N" in w for w in warnings)
    assert any("outside the motors' range 0…0.5 N in 100 % of the samples" in w for w in warnings)
    assert "rotors" in frozen  # constant commands: no lag to see


@pytest.mark.parametrize(
    "text, words",
    [
        ("t_s,elevation_deg\n0,1\n0.01,2\n", "no column(s) ['pitch_deg', 'Ff_N', 'Fb_N']"),
        ("t_s,elevation_deg,pitch_deg,Ff_N,Fb_N\n0,1,0,0,0\n0.01,x,0,0,0\n", "line 3, column elevation_deg: 'x'"),
        ("t_s,elevation_deg,pitch_deg,Ff_N,Fb_N\n0,1,0,0,0\n0.003,1,0,0,0\n0.006,1,0,0,0\n", "whole multiple of 2 ms"),
    ],
)
def test_a_bad_run_is_one_line(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    res = run_uotcs("identify", str(path), "--out", str(tmp_path / "rig.toml"))
    assert res.returncode == 2 and words in res.stderr and res.stderr.count("\n") == 1
    assert not (tmp_path / "rig.toml").exists()


# ---------------------------------------------------------------------------- the experiment as data
def test_the_experiment_is_one_design_in_the_studio_and_the_lesson():
    from uotcs_core.experiments.lessons import load_lesson
    from uotcs_core.experiments.studio.tests import get_test

    test = get_test("identification")
    assert [(c.axis, c.t_s, c.to_deg) for c in test.changes] == list(identify_design.changes())
    assert test.duration_s == identify_design.DURATION_S and test.held and test.start_deg() == (0.0, 0.0, 0.0)
    lesson = load_lesson("identification")
    flat = [
        (axis, e.t_s, deg)
        for e in lesson.schedule
        for axis, deg in zip(("travel", "elevation", "pitch"), (e.travel_deg, e.elevation_deg, e.pitch_deg))
        if deg is not None
    ]
    assert sorted(flat, key=lambda c: (c[1], c[0])) == list(identify_design.changes())
    assert lesson.plant == "bench" and lesson.duration_s == test.duration_s
    # within the rig's stops and limits: the setpoints stay ±30° from level, the pitch ±10°
    assert max(abs(c.to_deg) for c in test.changes if c.axis == "elevation") <= 24
    assert max(abs(c.to_deg) for c in test.changes if c.axis == "pitch") <= 8
    bits = identify_design.prbs(127)
    assert sum(bits) == 64 and identify_design.prbs(254)[127:] == bits  # PRBS7: 64 ones per period of 127
    assert math.isclose(identify_design.EXCITATION_S / identify_design.DURATION_S, 1 - 0.25)
