"""``uotcs test`` and ``uotcs analyze`` doing their work (the bad-input battery is in test_cli.py)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

from _cli import run_uotcs
from uotcs_core.experiments.studio.tests import STANDARD_TESTS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "my_controller.py"


def test_list_names_every_standard_test():
    res = run_uotcs("test", "--list")
    assert res.returncode == 0
    assert [line.split()[0] for line in res.stdout.splitlines()] == list(STANDARD_TESTS)


def test_one_line_per_spec_and_the_exit_status_says_if_all_passed():
    flc = run_uotcs("test", "step_m30_0")
    assert flc.returncode == 0, flc.stderr
    lines = flc.stdout.splitlines()
    assert len(lines) == len(STANDARD_TESTS["step_m30_0"].specs) and all(l.startswith("PASS  ") for l in lines)
    pid = run_uotcs("test", "step_m30_0", "--controller", "pid")
    assert pid.returncode == 1
    assert pid.stdout.splitlines()[0].startswith(
        "FAIL  elevation overshoot_pct <= 10 % (every step/ramp): measured 12."
    )
    assert "4 of 5 specification(s) passed" in pid.stderr


def test_a_spec_file_replaces_the_tests_specs(tmp_path):
    spec = tmp_path / "mine.toml"
    spec.write_text('[[specs]]\nmetric = "overshoot_pct"\nmax = 15\n')
    res = run_uotcs("test", "step_m30_0", "--controller", "pid", "--spec", str(spec))
    assert res.returncode == 0 and res.stdout.count("\n") == 1 and res.stdout.startswith("PASS")
    spec.write_text('[[specs]]\nmetric = "tracking_error_deg"\nmax = 1\n')
    res = run_uotcs("test", "step_m30_0", "--spec", str(spec))
    assert res.returncode == 2 and "--spec" in res.stderr and "does not fit test step_m30_0" in res.stderr


def test_out_writes_the_run_and_the_sheet(tmp_path):
    out = tmp_path / "o"
    res = run_uotcs("test", "disturbance", "--controller", "lqr", "--plant", "paper", "--out", str(out))
    assert res.returncode in (0, 1)
    assert {p.name for p in out.iterdir()} == {"trajectory.csv", "runs.csv", "runs.json", "specs.csv", "specs.md"}
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert len(rows) == len(STANDARD_TESTS["disturbance"].specs) and rows[0]["controller"] == "lqr"
    data = json.loads((out / "runs.json").read_text())
    assert data["runs"][0]["design"]["elevation"] == "lqr" and data["runs"][0]["test"] == "disturbance"
    header, columns = (out / "trajectory.csv").read_text().splitlines()[:2]  # the rig it flew on (uotcs identify)
    assert header.startswith("# uotcs rig: ") and columns.startswith("t_s,travel_deg,elevation_deg")
    assert "| spec | limit | measured | result |" in (out / "specs.md").read_text()


def test_a_test_file_and_your_own_controller(tmp_path):
    f = tmp_path / "climb.toml"
    f.write_text(
        'title = "climb"\nduration_s = 10\n[initial]\nelevation_deg = 0\nheld = true\n'
        '[[reference]]\naxis = "elevation"\nt_s = 1\nto_deg = 10\n'
        '[[specs]]\nmetric = "overshoot_pct"\nmax = 50\n'
    )
    res = run_uotcs("test", str(f), "--controller", f"{EXAMPLE}:MyController")
    assert res.returncode == 0, res.stderr
    assert "my_controller.py:MyController on the paper rig: 1 of 1" in res.stderr
    bug = tmp_path / "bug.py"
    bug.write_text(
        "class C:\n    period = 0.01\n    def reset(self): pass\n    def update(self, t, x, ref):\n"
        "        return 1 / 0\n"
    )
    res = run_uotcs("test", "step_m30_0", "--controller", f"{bug}:C")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 2  # the progress line and the error
    error = res.stderr.strip().splitlines()[-1]
    assert (
        error.startswith("uotcs test: error: --controller") and "bug.py: C.update() raised ZeroDivisionError" in error
    )
    assert "(line 5)" in error and "Traceback" not in res.stderr


def test_analyze_prints_poles_and_margins():
    res = run_uotcs("analyze", "step_m30_0", "--controller", "pid")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "closed-loop poles" in out and "ωn [rad/s]" in out and "ζ" in out
    assert "elevation gain margin" in out and "pitch     gain margin" in out and out.count("phase margin") == 2
    flc = run_uotcs("analyze", "step_m30_0").stdout
    assert "flc (its linear twin)" in flc and "linear twin within 10 %" in flc
    bench = run_uotcs("analyze", "step_m30_0", "--controller", "lqr", "--plant", "bench").stdout
    assert "on the bench rig" in bench and "rotor lag and rate filter are in" in bench


def test_the_installed_command_runs_a_test(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "uotcs_core.cli", "test", "step_m30_0", "--controller", "pd"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode in (0, 1) and proc.stdout.count("\n") == 5 and "Traceback" not in proc.stderr


def test_a_design_that_diverges_fails_the_test(tmp_path):
    spin = tmp_path / "spin.py"
    spin.write_text(
        "class Spin:\n    period = 0.01\n    def reset(self): pass\n"
        "    def update(self, t, x, ref): return (0.0, 2.0)\n"
    )  # full differential, forever
    f = tmp_path / "long.toml"
    f.write_text('title = "long"\nduration_s = 600\nstops = false\n[saturation]\nenabled = false\n')
    res = run_uotcs("test", str(f), "--controller", f"{spin}:Spin")
    assert res.returncode == 1 and res.stdout.startswith("FAIL  the run diverged: diverged at t = ")
