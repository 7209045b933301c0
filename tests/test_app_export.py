"""CSV export of a session's run: the columns of ``uotcs run``, degrees and newtons, the
ghost's columns only when compare mode ran, a snapshot taken by the loop thread."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from uotcs_lab.live.history import RECORD_PERIOD
from uotcs_lab.live.loop import LabLoop
from uotcs_lab.panels.export import GHOST_COLUMNS, csv_bytes
from uotcs_lab.live.session import Session
from uotcs_core.control import ControllerConfig
from uotcs_core.simulation import CSV_COLUMNS

from test_app_session import run


def _parse(data: bytes):
    rows = list(csv.reader(io.StringIO(data.decode())))
    values = np.array([[float(v) if v else np.nan for v in r] for r in rows[1:]])
    return tuple(rows[0]), values


def _snapshot(loop, s, t):
    snap = s.inputs.request_snapshot()
    loop.tick(t + 1 / 60)
    return snap.wait(1.0)


def test_csv_has_the_run_columns_in_degrees_and_newtons():
    loop = LabLoop()
    s = Session(loop.dt, config=None)
    loop.add(s)
    s.inputs.set_manual_thrust(0.2, 0.25)
    s.inputs.set_setpoint("elevation", 12.0)
    t = run(loop, 2.0)
    rows = _snapshot(loop, s, t)
    header, v = _parse(csv_bytes(rows))
    assert header == CSV_COLUMNS
    col = {name: v[:, i] for i, name in enumerate(header)}
    assert np.allclose(np.diff(col["t_s"]), RECORD_PERIOD)
    assert len(v) == pytest.approx(2.0 / RECORD_PERIOD, abs=3)
    assert np.all(col["elevation_ref_deg"][-10:] == pytest.approx(12.0))
    assert np.allclose(col["Ff_N"][1:], 0.2) and np.allclose(col["Fb_N"][1:], 0.25)
    assert np.allclose(col["Ff_cmd_N"][1:], 0.2)
    last = rows[-1]
    assert col["elevation_deg"][-1] == pytest.approx(math.degrees(last[2]))
    assert col["pitch_rate_deg_s"][-1] == pytest.approx(math.degrees(last[6]))


def test_ghost_columns_appear_only_after_compare_mode_ran():
    loop = LabLoop()
    s = Session(loop.dt)  # FLC
    loop.add(s)
    t = run(loop, 0.5)
    header, _ = _parse(csv_bytes(_snapshot(loop, s, t)))
    assert header == CSV_COLUMNS
    s.inputs.set_compare(True, ControllerConfig(elevation="pid", pitch="pid"))
    s.inputs.set_setpoint("elevation", 0.0)
    t = run(loop, 1.0, t0=t + 0.1)
    header, v = _parse(csv_bytes(_snapshot(loop, s, t)))
    assert header == CSV_COLUMNS + GHOST_COLUMNS
    ghost = v[:, header.index("ghost_elevation_deg")]
    assert np.isnan(ghost[0]) and np.all(np.isfinite(ghost[-10:]))


def test_empty_run_gives_a_header_only():
    header, v = _parse(csv_bytes(np.empty((0, 19))))
    assert header == CSV_COLUMNS and v.size == 0


def test_the_download_is_written_by_the_cores_csv_writer(tmp_path):
    # One writer: without a ghost the lab's bytes are what Trajectory.to_csv (uotcs run) writes.
    from uotcs_lab.panels.export import trajectory

    loop = LabLoop()
    s = Session(loop.dt)
    loop.add(s)
    s.inputs.set_setpoint("elevation", 5.0)
    rows = _snapshot(loop, s, run(loop, 0.5))
    path = trajectory(rows).to_csv(tmp_path / "run.csv")
    assert csv_bytes(rows) == path.read_bytes()


def test_on_the_bench_ff_n_is_the_lagged_thrust_and_ff_cmd_n_the_command():
    from uotcs_core.model.bench import PLANTS

    loop = LabLoop()
    s = Session(loop.dt, config=None)
    loop.add(s)
    s.inputs.set_plant("bench")
    s.inputs.set_manual_thrust(0.3, 0.2)
    t = run(loop, 1.0)
    header, v = _parse(csv_bytes(_snapshot(loop, s, t)))
    col = {name: v[:, i] for i, name in enumerate(header)}
    t_s, ff, fb = col["t_s"], col["Ff_N"], col["Fb_N"]
    assert t_s[0] == 0.0 and np.allclose(col["Ff_cmd_N"], 0.3) and np.allclose(col["Fb_cmd_N"], 0.2)
    # a first-order lag from rest: each row holds the mean thrust over the 2 ms step after it
    tau, dt = PLANTS["bench"].actuators.rotor_tau_s, loop.dt
    lag = np.exp(-t_s / tau) * tau / dt * (1 - math.exp(-dt / tau))
    assert np.allclose(ff, 0.3 * (1 - lag), rtol=0, atol=1e-9) and np.allclose(fb, 0.2 * (1 - lag), rtol=0, atol=1e-9)
    assert ff[0] < 0.01 and ff[-1] == pytest.approx(0.3, abs=1e-6)
