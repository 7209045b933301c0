"""The worked example (examples/train_fig11.py) and the Gymnasium benchmark run and print
what docs/gym.md shows, with shortened training and timing."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")

ROOT = Path(__file__).resolve().parents[1]


def _run(*argv) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *map(str, argv)], capture_output=True, text=True, timeout=600, cwd=ROOT)


@pytest.mark.slow
def test_the_example_trains_compares_and_writes_the_weights(tmp_path):
    out = tmp_path / "policy.json"
    proc = _run(ROOT / "examples" / "train_fig11.py", "--iterations", "3", "--population", "8", "--out", out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert sum(line.startswith("iteration ") for line in lines) == 3
    head = next(i for i, line in enumerate(lines) if line.startswith("controller"))
    for word in ("overshoot %", "settling s", "rise s", "IAE deg s", "effort N2 s", "return"):
        assert word in lines[head]
    rows = {line[:22].strip(): line[22:].split() for line in lines[head + 2 : head + 5]}
    assert set(rows) == {"FLC (flc, flc)", "PID (pid, pid)", "linear policy (CEM)"}
    assert all(len(v) == 6 for v in rows.values())
    # the FLC and PID rows are fig. 11 as the lab flies it (stops, anti-windup on): fixed numbers
    assert rows["FLC (flc, flc)"][:2] == ["0.0", "6.74"]
    assert rows["PID (pid, pid)"][:2] == ["12.6", "9.22"]
    data = json.loads(out.read_text())
    assert len(data["W"]) == 2 and all(len(r) == 8 for r in data["W"]) and len(data["b"]) == 2
    assert data["observation"][6] == "elevation_error" and data["training"]["iterations"] == 3
    assert set(data["fig11"]) == set(rows)


def test_the_example_refuses_a_training_too_small():
    proc = _run(ROOT / "examples" / "train_fig11.py", "--iterations", "0")
    assert proc.returncode == 2 and "--iterations" in proc.stderr


def test_the_benchmark_prints_its_table_with_the_load_average():
    proc = _run(ROOT / "benchmarks" / "bench_gym.py", "--seconds", "0.06", "--sizes", "1", "3", "--periods", "0.01")
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = proc.stdout
    assert "load average before:" in text and "load average after:" in text
    rows = [line.split() for line in text.splitlines() if line.strip().startswith("10ms")]
    assert [r[1] for r in rows] == ["1", "3"]
    assert all(float(r[2].replace(",", "")) > 0 and float(r[3].replace(",", "")) > 0 for r in rows)


def test_the_saved_policy_still_flies_the_table_docs_gym_md_shows():
    """The committed weights, flown today, give the numbers docs/gym.md and the JSON show."""
    spec = importlib.util.spec_from_file_location("train_fig11", ROOT / "examples" / "train_fig11.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    data = json.loads((ROOT / "examples" / "fig11_policy.json").read_text())
    rows = example.compare(np.array(data["W"]), np.array(data["b"]))
    assert example.table(rows) in (ROOT / "docs" / "gym.md").read_text(encoding="utf-8")
    for name, metrics, ret in rows:
        assert metrics.overshoot_pct == pytest.approx(data["fig11"][name]["overshoot_pct"], abs=1e-6)
        assert ret == pytest.approx(data["fig11"][name]["return"], abs=1e-9)
