"""Calibration of the default parameters to the paper's eq. (8) and Table 2 (SPEC §3).

The paper gives no parameter values; it gives the counterweight position that holds −15°
and the linearised channels at three operating points. ``fit`` finds a physically
plausible rig (bounded masses and lengths of a table-top model, inertias tied the way
the bodies' shapes tie them) that reproduces those numbers; ``compare`` lists paper vs
model. ``uotcs calibrate`` runs both; ``Params()`` holds the rounded result.

Left out on purpose (SPEC §3): the two 0.001 N columns and the 0° elevation time
constant 2.22. Under eq. (8) the elevation stiffness at an operating point is
g (2mp + mh) h / cos ε (− Laf ΣF tan ε), so at F = 0.001 N the channels can differ from
the F = 0 columns by well under 1 %, not the printed 18 %; and T(0°) = 2.22 with K(0°) = 2.95
would need D_εε to drop by 25 % between −15° and 0°, while Lw (the only length that moves)
changes by < 1 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .equilibrium import counterweight_length
from .linearization import channels, linearize, operating_point
from .params import Params

__all__ = ["TABLE2", "LEFT_OUT", "Target", "model_values", "compare", "fit"]


@dataclass(frozen=True)
class Target:
    """One number the paper prints: ``quantity`` at (elevation [deg], thrust per motor [N])."""

    quantity: str  # "elevation K", "elevation T", "pitch K", "pitch T", "Lw"
    elevation_deg: float
    thrust: float
    paper: float
    source: str


TABLE2: tuple[Target, ...] = (
    Target("Lw", -15.0, 0.0, 0.2235, "eq. (8), section 3.1"),
    Target("elevation K", -30.0, 0.0, 2.56, "Table 2"),
    Target("elevation T", -30.0, 0.0, 2.56, "Table 2"),
    Target("pitch K", -30.0, 0.0, 1.0, "Table 2"),
    Target("pitch T", -30.0, 0.0, 0.18, "Table 2"),
    Target("elevation K", -15.0, 0.0, 2.85, "Table 2"),
    Target("elevation T", -15.0, 0.0, 2.85, "Table 2"),
    Target("pitch K", -15.0, 0.0, 0.9, "Table 2 (printed 0.17 s² + 51: typo for 1)"),
    Target("pitch T", -15.0, 0.0, 0.17, "Table 2"),
    Target("elevation K", 0.0, 0.045, 2.95, "Table 2"),
    Target("pitch K", 0.0, 0.045, 0.87, "Table 2"),
    Target("pitch T", 0.0, 0.045, 0.16, "Table 2"),
)

LEFT_OUT = (
    (
        "(−30°, 0.001 N) and (−15°, 0.001 N) columns",
        "a 1 mN thrust changes the channels by < 1 % under eq. (8), not the printed 10–18 %",
    ),
    (
        "elevation T at (0°, 0.045 N) = 2.22",
        "with K = 2.95 it needs D_εε 25 % below its −15° value, but only Lw moves (< 1 %)",
    ),
)


def model_values(params: Params, elevation_deg: float, thrust: float) -> dict[str, float]:
    """The model's numbers at an operating point, Lw balanced by eq. (8) as in Table 2."""
    e = math.radians(elevation_deg)
    op_params, x0, u0 = operating_point(params, e, thrust)
    A, B = linearize(op_params, x0, u0)
    ch = channels(A, B)
    return {
        "Lw": counterweight_length(params, e, thrust, thrust),
        "elevation K": ch["elevation"].K,
        "elevation T": ch["elevation"].T,
        "pitch K": abs(ch["pitch"].K),
        "pitch T": ch["pitch"].T,
    }


def compare(params: Params) -> list[tuple[Target, float, float]]:
    """(target, model value, error %) for every Table 2 / eq. (8) number we reproduce."""
    cache: dict[tuple[float, float], dict[str, float]] = {}
    rows = []
    for t in TABLE2:
        key = (t.elevation_deg, t.thrust)
        if key not in cache:
            cache[key] = model_values(params, *key)
        value = cache[key][t.quantity]
        rows.append((t, value, 100.0 * (value - t.paper) / t.paper))
    return rows


# Free variables with plausible bounds for a table-top rig (SI units). Inertias are tied
# the way the shapes tie them: the beam and the rotor bar are slender rods, so their two
# transverse inertias are equal (Ixa = Iya, Ixh = Izh).
_FREE = (
    # name, lower, upper, nominal
    ("Laf", 0.40, 0.80, 0.60),
    ("Lc", 0.0, 0.25, 0.08),
    ("Lh", 0.10, 0.30, 0.18),
    ("h", 0.005, 0.08, 0.02),
    ("mp", 0.10, 0.60, 0.30),
    ("mc", 1.0, 5.0, 2.8),
    ("ma", 0.20, 1.00, 0.45),
    ("mh", 0.10, 0.80, 0.35),
    ("Ixa", 0.005, 0.10, 0.035),
    ("Izh", 5e-4, 0.02, 0.004),
    ("Izc", 5e-4, 0.02, 0.003),
    ("Ixp", 5e-5, 2e-3, 2e-4),
)


def _params_from(v: np.ndarray, base: Params) -> Params:
    values = dict(zip((f[0] for f in _FREE), v))
    values["Iya"] = values["Ixa"]
    values["Ixh"] = values["Izh"]
    return base.replace(**values)


def fit(base: Params | None = None, *, prior_weight: float = 0.01) -> Params:
    """Least-squares fit of the free parameters to ``TABLE2`` (relative errors), with a
    weak pull toward the nominal rig so the answer is unique and plausible."""
    base = base or Params()
    lo = np.array([f[1] for f in _FREE])
    hi = np.array([f[2] for f in _FREE])
    nominal = np.array([f[3] for f in _FREE])

    def residuals(v):
        try:
            p = _params_from(v, base)
            errors = [(value - t.paper) / t.paper for t, value, _ in compare(p)]
        except ValueError:
            return np.full(len(TABLE2) + len(v), 10.0)
        return np.concatenate([errors, prior_weight * np.log(v / nominal)])

    result = least_squares(residuals, nominal, bounds=(lo, hi), x_scale=nominal)
    p = _params_from(result.x, base)
    return p.replace(Lw=counterweight_length(p, math.radians(-15.0)))


def rounded(params: Params, digits: int = 3) -> Params:
    """Round every field to ``digits`` significant figures (how defaults are written down),
    then set Lc (to four figures) so that eq. (8) still gives the paper's Lw = 0.2235 m at
    −15°: the resting angle moves by ~3° per 0.3 mm of Lw (the rotor body hangs only h
    below the beam axis), so the rounding must not be allowed to shift it."""

    def r(x, n=digits):
        return float(f"{x:.{n}g}") if x else 0.0

    p = params.replace(**{k: r(v) for k, v in params.as_dict().items()})
    e = math.radians(-15.0)
    m_rotor = 2 * p.mp + p.mh
    lc = (p.mc * 0.2235 - m_rotor * (p.Laf + p.h * math.tan(e))) / p.ma
    return p.replace(Lc=r(lc, 4), Lw=0.2235)
