"""How well a run determines what ``uotcs identify`` fits: intervals, correlations, a verdict.

The intervals come **from the Jacobian at the optimum** (no bootstrap, no Monte Carlo: one
Jacobian costs what one step of the fit costs). ``identify`` fits each prediction window's
start (angles and rates of elevation and pitch) beside the parameters, so the Jacobian used is
the parameters' after those four numbers per window have been projected out (the Schur
complement: what the parameters do that a different start could not mimic). Residuals of one
window are correlated (encoder steps, a slightly wrong model), so the covariance is the
**sandwich** A⁻¹ (Σ_w g_w g_wᵀ) A⁻¹ · G/(G−1) over the G windows (A = Σ J_wᵀ J_w,
g_w = J_wᵀ r_w), which does not shrink with correlated samples; each parameter's variance is
the larger of it and the classical s² A⁻¹. The 95 % interval is ± t(0.975, G−1) standard
deviations. ``benchmarks/bench_identify.py`` measures how often the truth falls inside
(docs/identification.md).

A parameter is **determined** when it is not on a bound of the search and its 95 % interval
is within ±``REL_TOLERANCE`` (25 %) of its value for a length or an inertia, ±``LOOSE_TOLERANCE``
(50 %) for a friction or the lag, whose values differ most between rigs (a factor of two is
already more than a guess knows), or narrower than its ``floor`` (a friction or lag this close
to zero is known to be negligible). ``identify`` keeps the base rig's value for
every parameter that is not, and fits the others again without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Estimate",
    "covariance",
    "correlated",
    "REL_TOLERANCE",
    "LOOSE_TOLERANCE",
    "CORRELATION_LIMIT",
    "table2",
    "channel_intervals",
    "t95",
]

REL_TOLERANCE = 0.25  # a determined length or inertia: its 95 % interval is within ±25 % of its value
LOOSE_TOLERANCE = 0.5  # a determined friction or lag: within ±50 % (a factor that varies most between rigs)
CORRELATION_LIMIT = 0.9  # pairs beyond this "cannot be told apart by this run"


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter: ``value`` is what the identified rig uses (the fit's when
    determined, else the base rig's); ``fitted`` and ``half_width`` (95 %) are what the
    run said about it (None / nan when it was not fitted at all)."""

    name: str
    unit: str
    value: float
    base: float
    fitted: float | None
    half_width: float
    status: str  # "determined", "undetermined", "on bound", "not fitted"
    reason: str = ""

    @property
    def determined(self) -> bool:
        return self.status == "determined"

    def interval_text(self) -> str:
        if self.fitted is None:
            return "not fitted"
        hw = f"{self.half_width:.2g}" if math.isfinite(self.half_width) else "∞"
        return f"{self.fitted:.4g} ± {hw} {self.unit} (95 %)"

    def status_text(self) -> str:
        if self.status == "determined":
            return f"determined: {self.interval_text()}"
        if self.status == "not fitted":
            return f"not fitted ({self.reason})"
        return f"{self.reason}; the run says {self.interval_text()}"


def t95(dof: int) -> float:
    """The two-sided 95 % quantile of Student's t with ``dof`` degrees of freedom."""
    from scipy.special import stdtrit  # t's quantile, without importing scipy.stats (seconds)

    return float(stdtrit(max(int(dof), 1), 0.975))


def covariance(blocks) -> tuple[np.ndarray, dict]:
    """The parameters' covariance from per-window (J_w, r_w), the nuisance already projected
    out (module docstring). Returns (cov, info): info has "classical" and "sandwich" (the
    standard deviations of each), "windows" G and "dof"."""
    blocks = list(blocks)
    p = blocks[0][0].shape[1]
    A = np.zeros((p, p))
    B = np.zeros((p, p))
    rss, n = 0.0, 0
    for J, r in blocks:
        A += J.T @ J
        g = J.T @ r
        B += np.outer(g, g)
        rss += float(r @ r)
        n += int(np.count_nonzero(r))  # the samples compared (0 where an axis is not)
    G = len(blocks)
    scale = np.sqrt(np.maximum(np.diag(A), 1e-300))
    As = A / np.outer(scale, scale)
    try:
        inv = np.linalg.inv(As)
        if not np.all(np.isfinite(inv)) or np.linalg.cond(As) > 1e14:
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        inv = np.linalg.pinv(As, rcond=1e-12)
    Ai = inv / np.outer(scale, scale)
    dof = max(n - p - 4 * G, 1)
    classical = Ai * (rss / dof)
    sandwich = Ai @ B @ Ai * (G / max(G - 1, 1))
    var_c, var_s = np.diag(classical), np.diag(sandwich)
    var = np.maximum(var_c, var_s)
    zero = np.diag(A) <= 1e-300  # a parameter the angles do not depend on at all
    d_s = np.sqrt(np.maximum(var_s, 1e-300))
    corr = sandwich / np.outer(d_s, d_s)
    cov = corr * np.outer(np.sqrt(var), np.sqrt(var))
    cov[zero, :] = cov[:, zero] = 0.0
    cov[zero, zero] = np.inf
    return cov, {
        "classical": np.sqrt(var_c),
        "sandwich": np.sqrt(np.maximum(var_s, 0.0)),
        "windows": G,
        "dof": max(G - 1, 1),
    }


def correlated(cov: np.ndarray, names, limit: float = CORRELATION_LIMIT) -> list[tuple[str, str, float]]:
    """Pairs whose correlation exceeds ``limit`` in size, largest first."""
    sd = np.sqrt(np.diag(cov))
    out = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if not (math.isfinite(sd[i]) and math.isfinite(sd[j])) or sd[i] == 0 or sd[j] == 0:
                continue
            rho = float(cov[i, j] / (sd[i] * sd[j]))
            if abs(rho) > limit:
                out.append((names[i], names[j], rho))
    return sorted(out, key=lambda x: -abs(x[2]))


def table2(params) -> dict[str, tuple[float, float]]:
    """The paper's Table 2 channels K/(T s² + 1) at its operating point (−15°, Lw by eq. 8,
    motors off): {"elevation": (K, T), "pitch": (K, T)}."""
    from ..model.linearization import channels, linearize, operating_point

    ch = channels(*linearize(*operating_point(params, math.radians(-15.0))))
    return {k: (float(c.K), float(c.T)) for k, c in ch.items()}


def channel_intervals(params_of, theta: np.ndarray, cov: np.ndarray, scale: np.ndarray) -> dict:
    """95 % half-widths of Table 2's K and T by the delta method: ``params_of(theta)`` gives
    the Params of a parameter vector, ``cov`` its covariance (the free parameters; rows of
    a parameter kept fixed are zero), ``scale`` the finite-difference step per parameter.
    Returns {"elevation": (dK, dT), "pitch": (dK, dT)} (standard deviations, not yet × t)."""
    base = table2(params_of(theta))
    keys = [(ax, k) for ax in ("elevation", "pitch") for k in (0, 1)]
    G = np.zeros((len(keys), len(theta)))
    for j in range(len(theta)):
        if not np.isfinite(cov[j, j]) or cov[j, j] == 0.0:
            continue
        th = theta.copy()
        th[j] += scale[j]
        moved = table2(params_of(th))
        G[:, j] = [(moved[ax][k] - base[ax][k]) / scale[j] for ax, k in keys]
    finite = np.isfinite(np.diag(cov))
    c = np.where(np.outer(finite, finite), cov, 0.0)
    var = np.einsum("ij,jk,ik->i", G, c, G)
    sd = np.sqrt(np.maximum(var, 0.0))
    return {"elevation": (float(sd[0]), float(sd[1])), "pitch": (float(sd[2]), float(sd[3]))}
