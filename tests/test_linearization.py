import math

import numpy as np
import pytest

from uotcs_core import Params
from uotcs_core.model.calibration import TABLE2, compare
from uotcs_core.model.dynamics import accelerations
from uotcs_core.model.linearization import channels, linearize, operating_point, transfer_function

from _cli import run_uotcs

P = Params()


def _central_difference(params, x0, u0, h=1e-6):
    def f(x, u):
        return np.concatenate([x[3:], accelerations(params, x[:3], x[3:], u)])

    z0 = np.concatenate([x0, u0])
    J = np.zeros((6, 8))
    for i in range(8):
        dz = np.zeros(8)
        dz[i] = h
        zp, zm = z0 + dz, z0 - dz
        J[:, i] = (f(zp[:6], zp[6:]) - f(zm[:6], zm[6:])) / (2 * h)
    return J[:, :6], J[:, 6:]


@pytest.mark.parametrize(
    "x0, u0",
    [
        ([0, -0.5, 0, 0, 0, 0], [0, 0]),
        ([0.4, 0.2, -0.3, 0.5, -0.2, 1.0], [0.1, 0.3]),  # not an equilibrium, moving
    ],
)
def test_complex_step_matches_central_differences(x0, u0):
    x0, u0 = np.array(x0, float), np.array(u0, float)
    A, B = linearize(P, x0, u0)
    Af, Bf = _central_difference(P, x0, u0)
    np.testing.assert_allclose(A, Af, atol=1e-7)
    np.testing.assert_allclose(B, Bf, atol=1e-7)


def test_table2_entries_within_five_percent():
    rows = compare(P)
    assert len(rows) == len(TABLE2)
    for target, value, err in rows:
        assert abs(err) < 5.0, f"{target.quantity} at {target.elevation_deg}°: paper {target.paper}, ours {value}"


def test_channels_are_exactly_second_order_and_match_transfer_function():
    params, x0, u0 = operating_point(P, math.radians(-30))
    A, B = linearize(params, x0, u0)
    ch = channels(A, B)
    for name, out, inp in (("elevation", 1, 0), ("pitch", 2, 1)):
        c = ch[name]
        assert c.residual < 1e-9
        s = np.array([0.3j, 1.7j, 3.0 + 1j])
        np.testing.assert_allclose(transfer_function(A, B, out, inp, s), c.K / (c.T * s**2 + 1), rtol=1e-9)
    # pitch gain sign flips with the motor
    assert transfer_function(A, B, 2, 0, [1.0])[0].real < 0 < transfer_function(A, B, 2, 1, [1.0])[0].real


def test_elevation_stiffness_closed_form():
    """Under eq. (8) the elevation stiffness is g (2mp+mh) h / cos ε, so K = Laf cos ε / (g M h)."""
    for deg in (-30, -15, 10):
        e = math.radians(deg)
        params, x0, u0 = operating_point(P, e)
        ch = channels(*linearize(params, x0, u0))
        M = 2 * P.mp + P.mh
        assert ch["elevation"].K == pytest.approx(P.Laf * math.cos(e) / (P.g * M * P.h), rel=1e-9)


def test_bad_operating_point():
    with pytest.raises(ValueError, match="shape"):
        linearize(P, np.zeros(5), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        linearize(P, np.full(6, np.nan), np.zeros(2))


def test_cli_linearize_prints_matrices_and_channels():
    proc = run_uotcs("linearize", "--elevation", "-30")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "A =" in out and "B =" in out
    assert "ε(s)/Ff(s) = 2.56" in out and "θ(s)/Fb(s) = 0.9986 / (0.1846 s² + 1)" in out
    bad = run_uotcs("linearize", "--elevation", "120")
    assert bad.returncode == 2 and "--elevation: 120 is out of range; allowed -45 to 45 deg" in bad.stderr
