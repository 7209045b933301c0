"""``uotcs identify``: a run simulated from a known rig (encoders, noise) gives that rig back.

Stated bounds (docs/controllers.md, "Identification"), for 12 s of a PID run with 4096-count
encoders and 0.02° of noise: Lw within 1 %, the pendulum h within 5 %, the elevation and
pitch channels' K within 3 %, the pitch channel's T within 5 %, the elevation channel's T
within 15 % (its inertia trades off against its friction), the rotor lag within 30 %, the
pitch friction within 60 % (both are small effects, seen through noisy rates).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _cli import run_uotcs
from uotcs_core import Params, load_params
from uotcs_core.control import ControllerConfig, build_controller
from uotcs_core.experiments.identify import identify, read_run
from uotcs_core.model.bench import Actuators, Sensors, load_bench
from uotcs_core.model.linearization import channels, linearize, operating_point
from uotcs_core.simulation import Saturation, simulate

TRUE = Params().replace(Lw=0.215, Ixa=0.042, Iya=0.042, h=0.014, Izh=0.0068, Ixh=0.0068)
FRICTION, TAU = (0.0, 0.02, 0.01), 0.05


def _excitation(t):
    return (math.nan, math.radians(-10.0 if t < 6 else 10.0), math.radians(5.0 if (t % 4) < 2 else -5.0))


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    sat = Saturation()
    controller = build_controller(TRUE, ControllerConfig("pid", "pid"), saturation=sat)
    run = simulate(TRUE, [0.0, math.radians(-15.0), 0.0], 12.0, controller=controller, reference=_excitation,
                   saturation=sat, friction=FRICTION, actuators=Actuators(rotor_tau_s=TAU),
                   sensors=Sensors((8192, 4096, 4096), 0.01))
    step = 2 * math.pi / 4096
    noise = np.random.default_rng(5).normal(0.0, math.radians(0.02), run.x[:, 1:3].shape)
    run.x[:, 1:3] = np.round((run.x[:, 1:3] + noise) / step) * step  # what the encoders read
    path = tmp_path_factory.mktemp("run") / "run.csv"
    run.to_csv(path, every=5)
    return path


def _channels(p):
    return channels(*linearize(*operating_point(p, math.radians(-15.0))))


@pytest.fixture(scope="module")
def identified(logged):
    """The fit, once for the module (the least squares is most of these tests' time)."""
    run = read_run(logged)
    return run, identify(run)


def test_a_known_rig_is_recovered_within_the_stated_bounds(identified):
    _, result = identified
    p = result.params
    assert p.Lw == pytest.approx(TRUE.Lw, rel=0.01)
    assert p.h == pytest.approx(TRUE.h, rel=0.05)
    fit, true = _channels(p), _channels(TRUE)
    assert fit["pitch"].K == pytest.approx(true["pitch"].K, rel=0.03)
    assert fit["pitch"].T == pytest.approx(true["pitch"].T, rel=0.05)
    assert fit["elevation"].K == pytest.approx(true["elevation"].K, rel=0.03)
    assert fit["elevation"].T == pytest.approx(true["elevation"].T, rel=0.15)
    assert result.rotor_tau_s == pytest.approx(TAU, rel=0.3)
    assert result.friction[2] == pytest.approx(FRICTION[2], rel=0.6)
    assert result.rms_deg["pitch"] < result.start_rms_deg["pitch"] / 3


def test_the_command_writes_a_parameter_file_that_runs(logged, identified, tmp_path, monkeypatch):
    import uotcs_core.experiments.identify as module

    run, result = identified
    asked = []

    def same_fit(got, base=None, progress=None, f_max=module.DEFAULT_FMAX):
        # The command must ask the fit the module's fixture made (the same samples, the
        # default rig and motor range): then its answer is that fit's, computed once.
        asked.append(True)
        assert np.array_equal(got.t, run.t) and np.array_equal(got.q, run.q) and np.array_equal(got.u, run.u)
        assert got.has_commands == run.has_commands
        assert (base or Params()) == Params() and f_max == module.DEFAULT_FMAX
        if progress is not None:
            progress("identify: (the module's fit)")
        return result

    monkeypatch.setattr(module, "identify", same_fit)
    out = tmp_path / "rig.toml"
    res = run_uotcs("identify", str(logged), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert asked, "the command did not fit"
    assert load_params(out) == result.params  # what the fit found, all of it, in the file
    assert load_params(out).Lw == pytest.approx(TRUE.Lw, rel=0.01)
    bench = load_bench(out)
    assert bench.actuators.rotor_tau_s == pytest.approx(TAU, rel=0.3)
    assert (tmp_path / "rig.png").stat().st_size > 10_000
    ran = run_uotcs("run", "fig11", "--out", str(tmp_path / "f"), "--duration", "2", "--params", str(out))
    assert ran.returncode == 0, ran.stderr


@pytest.mark.parametrize("text, words", [
    ("t_s,elevation_deg\n0,1\n0.01,2\n", "no column(s) ['pitch_deg', 'Ff_N', 'Fb_N']"),
    ("t_s,elevation_deg,pitch_deg,Ff_N,Fb_N\n0,1,0,0,0\n0.01,x,0,0,0\n", "line 3, column elevation_deg: 'x'"),
    ("t_s,elevation_deg,pitch_deg,Ff_N,Fb_N\n0,1,0,0,0\n0.003,1,0,0,0\n0.006,1,0,0,0\n", "whole multiple of 2 ms"),
])
def test_a_bad_run_is_one_line(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    res = run_uotcs("identify", str(path), "--out", str(tmp_path / "rig.toml"))
    assert res.returncode == 2 and words in res.stderr and res.stderr.count("\n") == 1
    assert not (tmp_path / "rig.toml").exists()
