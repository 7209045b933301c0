"""Identification from a logged run: make the model match a real rig (``uotcs identify``).

A run (the lab's CSV, ``uotcs test --out``'s ``trajectory.csv``, or any CSV with the columns
below) records the motor commands and the angles. The run is cut into windows of
``WINDOW_S`` seconds; in each, the model flies the logged commands (clipped to the motors'
range, through the bench's dead zone, thrust curve and the rotors' lag) from the window's
start, and ``scipy.optimize.least_squares`` moves the free parameters until the predicted
elevation and pitch match the measured ones (output error, in degrees). Each window's start
(elevation and pitch, their rates) is fitted too (four numbers per window, solved by
Gauss–Newton inside each evaluation and projected out of the parameters' Jacobian): a start
read off quantised angles would be off by a count and its rate by degrees per second, and
over a window that error is larger than the parameters' effect. Windows, not one replay of
the whole run: the channels are nearly undamped, and a 60 s open-loop replay drifts away for
any parameter error. All windows are simulated side by side (``stepper.step_rows``).

Only what the angles can tell apart is free (``FREE``; the rest keep the base rig's values):
the counterweight arm ``Lw`` (the elevation's gravity balance), the elevation inertia
(``Ixa = Iya``), the pitch pendulum ``h`` and inertia (``Izh = Ixh``), viscous friction on
elevation and pitch, and the rotors' lag (only with the commands logged). The fit reports a
95 % interval for each (``identify_uncertainty``), the pairs it cannot tell apart, the ones
on a bound, and a verdict; a parameter the run does not determine keeps the base rig's value
and the others are fitted again without it. The last ``HOLDOUT`` of the run (or a second run
file) is not fitted to: the model predicts it and its error is printed beside the fit's.

Columns read (header names; the lab's and ``uotcs run``'s CSV have them): ``t_s``,
``elevation_deg``, ``pitch_deg`` and the commands ``Ff_cmd_N``, ``Fb_cmd_N`` (or, if the
log has no commands, the thrust ``Ff_N``, ``Fb_N``; then no rotor lag can be seen), and
``travel_deg`` if present. Samples must be evenly spaced by a whole multiple of 2 ms. Leading
``#`` lines are comments; one may record the rig the run was flown on (``identify_rig``).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.bench import Actuators, Plant, Sensors
from ..model.limits import LAB_STOPS
from ..model.params import Params
from ..signals import DEFAULT_FMAX
from ..simulation import DEFAULT_DT
from .identify_uncertainty import (
    LOOSE_TOLERANCE,
    REL_TOLERANCE,
    Estimate,
    channel_intervals,
    correlated,
    covariance,
    t95,
    table2,
)

__all__ = [
    "Run",
    "Identified",
    "Free",
    "read_run",
    "check_run",
    "identify",
    "FREE",
    "WINDOW_S",
    "HOLDOUT",
    "describe",
    "plot",
]


@dataclass(frozen=True)
class Free:
    """A fitted parameter: its search bounds, a typical size (the scale of the search), its
    unit, the axis whose motion shows it, and ``floor``: a 95 % interval this narrow counts
    as determined even when the value is near zero (a negligible friction or lag)."""

    name: str
    lo: float
    hi: float
    scale: float
    unit: str
    axis: str
    floor: float = 0.0
    physical_lo: bool = False  # the lower bound is physics (no negative friction), not a search limit
    tolerance: float = REL_TOLERANCE  # determined: the 95 % interval within ±this fraction of the value


FREE = (
    Free("Lw", 0.05, 0.6, 0.2, "m", "elevation"),
    Free("Ixa", 1e-3, 0.5, 0.03, "kg m²", "elevation"),
    Free("h", 1e-4, 0.1, 0.01, "m", "pitch"),
    Free("Izh", 1e-4, 0.1, 0.005, "kg m²", "pitch"),
    Free("friction_elevation", 0.0, 0.5, 0.01, "N m s/rad", "elevation", 0.002, True, LOOSE_TOLERANCE),
    Free("friction_pitch", 0.0, 0.5, 0.01, "N m s/rad", "pitch", 0.001, True, LOOSE_TOLERANCE),
    Free("rotor_tau_s", 0.0, 0.5, 0.05, "s", "rotors", 0.005, True, LOOSE_TOLERANCE),
)
NAMES = tuple(f.name for f in FREE)
LABELS = {"Ixa": "Ixa = Iya", "Izh": "Izh = Ixh"}

WINDOW_S = 3.0  # each prediction starts from its window's (fitted) start and runs this long
MIN_WINDOWS = 12  # a shorter run gets shorter windows (at least MIN_WINDOW_S), for the sandwich's sake
MIN_WINDOW_S = 1.0
HOLDOUT = 0.25  # the last quarter of a run is predicted, not fitted (without a second run file)
RESIDUAL_PERIOD_S = 0.01  # residuals every 10 ms (a 2 ms log is simulated at 2 ms, compared at 10 ms)
OUTLIER = 4.0  # a window whose rms error is this many times the median is left out (a push, a contact)
OUTLIER_FLOOR_DEG = 0.01  # ... and more than OUTLIER times this (an exact log's errors are all ~0)
STOP_MARGIN_DEG = 1.0  # windows that come this close to a mechanical stop are left out
SETTLE_S = 0.5  # the rotors' thrust when the log starts is unknown: the first window starts this late
QUIET_COUNTS = 2  # a sample whose angle moves less than this many counts over QUIET_S is not compared
QUIET_S = 0.5
QUIET_EXACT_DEG = 0.05  # ... and, with exact angles (no encoder given), less than this
_NUIS_STEP = np.array([0.01, 0.01, 0.1, 0.1])  # deg, deg, deg/s, deg/s: the start's finite differences
_NUIS_BOUND = np.array([3.0, 3.0, 30.0, 30.0])  # how far a window's fitted start may move from the measured one
_FD = 1e-4  # finite-difference step of a parameter, in its scale
GN_STEPS = 2  # Gauss–Newton steps for the windows' starts
KEPT_SD = 0.25  # a base value the run does not show is taken as known to ±25 % (1 sd) for the others' intervals
KEPT_CAP = 0.5  # ... and one it could not determine to what the run said of it, at most ±50 %


@dataclass(frozen=True)
class Run:
    """A logged run: ``t`` (n,) [s], ``q`` (n, 3) angles [rad], ``u`` (n, 2) commands [N]
    (the thrust when ``has_commands`` is False); ``columns`` the header, ``rig`` the rig
    of its header line (``identify_rig.RunRig``) or None, ``thrust`` (n, 2) the logged
    applied thrust when the log has it beside the commands."""

    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    has_commands: bool
    columns: tuple = ()
    rig: object = None
    source: str = ""
    thrust: np.ndarray | None = None


def read_run(path) -> Run:
    """Read a CSV run; ``ValueError`` naming the missing column or the bad row."""
    from .identify_rig import RIG_PREFIX, parse_rig

    path = Path(path)
    with path.open(newline="", encoding="utf-8") as fh:
        lines = fh.read().splitlines()
    skip, rig = 0, None
    while skip < len(lines) and lines[skip].startswith("#"):
        if lines[skip].startswith(RIG_PREFIX):
            rig = parse_rig(lines[skip], f"{path}: line {skip + 1}")
        skip += 1
    rows = list(csv.reader(lines[skip:]))
    if len(rows) < 3:
        raise ValueError(f"{path}: needs a header and at least two samples, got {len(rows)} line(s)")
    header = [h.strip() for h in rows[0]]
    has_commands = "Ff_cmd_N" in header and "Fb_cmd_N" in header
    thrust = ("Ff_cmd_N", "Fb_cmd_N") if has_commands else ("Ff_N", "Fb_N")
    need = ("t_s", "elevation_deg", "pitch_deg") + thrust
    missing = [c for c in need if c not in header]
    if missing:
        raise ValueError(
            f"{path}: no column(s) {missing}; a run needs t_s, elevation_deg, pitch_deg and "
            "Ff_cmd_N, Fb_cmd_N (or Ff_N, Fb_N)"
        )
    optional = tuple(c for c in ("travel_deg", "Ff_N", "Fb_N") if c in header and c not in need)
    cols = {c: header.index(c) for c in need + optional}
    try:  # every field a number: one conversion (a 60 s log at 2 ms is 30000 rows)
        table = np.array([[row[i] for i in cols.values()] for row in rows[1:]], dtype=float)
        data = {c: table[:, k] for k, c in enumerate(cols)}
    except (ValueError, IndexError):  # find the field that is not, for the message
        data = {c: np.empty(len(rows) - 1) for c in cols}
        for k, row in enumerate(rows[1:]):
            for c, i in cols.items():
                try:
                    data[c][k] = float(row[i])
                except (ValueError, IndexError):
                    raise ValueError(
                        f"{path}: line {k + 2 + skip}, column {c}: "
                        f"{row[i] if i < len(row) else '(missing)'!r} is not a number"
                    ) from None
    t = data["t_s"] - data["t_s"][0]
    step = np.diff(t)
    if not (np.all(step > 0) and np.ptp(step) < 1e-6 * max(step[0], 1e-9)):
        raise ValueError(f"{path}: t_s must be evenly spaced and increasing")
    if abs(step[0] / DEFAULT_DT - round(step[0] / DEFAULT_DT)) > 1e-6:
        raise ValueError(f"{path}: the sample period {step[0]:g} s is not a whole multiple of 2 ms")
    travel = data.get("travel_deg", np.zeros_like(t))
    q = np.radians(np.column_stack([travel, data["elevation_deg"], data["pitch_deg"]]))
    u = np.column_stack([data[thrust[0]], data[thrust[1]]])
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(u))):
        raise ValueError(f"{path}: angles and thrust must be finite numbers")
    applied = None
    if has_commands and "Ff_N" in data and "Fb_N" in data:
        applied = np.column_stack([data["Ff_N"], data["Fb_N"]])
    return Run(t, q, u, has_commands, tuple(header), rig, str(path), applied)


# ---------------------------------------------------------------------------- unit sanity
def _moves(run: Run, axis: int, counts: int) -> tuple[bool, float]:
    """Whether an angle moves: the range of its 1 s moving average (noise averaged away) is at
    least 0.5° and 3 encoder counts. Returns (moves, range [deg])."""
    period = float(run.t[1] - run.t[0])
    n = max(1, min(len(run.t), int(round(1.0 / period))))
    smooth = np.convolve(np.degrees(run.q[:, axis]), np.ones(n) / n, mode="valid")
    span = float(np.ptp(smooth))
    count = 360.0 / counts if counts else 0.0
    return span >= max(0.5, 3.0 * count), span


def check_run(run: Run, f_max: float = DEFAULT_FMAX, counts=(0, 0, 0)) -> tuple[list[str], set]:
    """What would make a fit of ``run`` meaningless. Refusals are a ``ValueError`` with the
    reason (radians in the ``_deg`` columns, a time column in ms, thrust in another unit,
    nothing that moves); the rest are returned as warnings, with the set of axes
    ("elevation", "pitch", "rotors") whose parameters the run cannot show."""
    where = run.source or "the run"
    warnings, frozen = [], set()
    period = float(run.t[1] - run.t[0])
    if period > 0.1 + 1e-12:
        ms = f"; if t_s is in milliseconds, this is a {period:g} ms run: divide t_s by 1000" if period >= 1.0 else ""
        raise ValueError(f"{where}: t_s steps by {period:g} s; identify needs samples every 2 ms to 100 ms{ms}")
    e, p = np.degrees(run.q[:, 1]), np.degrees(run.q[:, 2])
    peak = max(float(np.max(np.abs(e))), float(np.max(np.abs(p))))
    if peak <= math.pi / 2 + 1e-9 and max(np.ptp(e), np.ptp(p)) > 0.01:
        raise ValueError(
            f"{where}: elevation_deg and pitch_deg stay within ±{peak:.3g}: these look like radians "
            f"(as degrees elevation {np.degrees(e.min()):.1f}…{np.degrees(e.max()):.1f}°, pitch "
            f"{np.degrees(p.min()):.1f}…{np.degrees(p.max()):.1f}°); the _deg columns need degrees"
        )
    names = ("Ff_cmd_N", "Fb_cmd_N") if run.has_commands else ("Ff_N", "Fb_N")
    big = float(np.max(np.abs(run.u)))
    if big > 10.0 * f_max:
        raise ValueError(
            f"{where}: {names[0]}/{names[1]} reach {big:.4g}, {big / f_max:.0f}× the thrust limit "
            f"{f_max:g} N: not newtons (grams, millinewtons, percent?)"
        )
    if run.thrust is not None and np.any(np.isfinite(run.thrust)):
        top = float(np.nanmax(run.thrust))
        if top > f_max * 1.02 + 1e-6:
            warnings.append(
                f"Ff_N/Fb_N (the thrust applied) reach {top:.3g} N, beyond the limit {f_max:g} N the "
                "commands are clipped to: give the rig's --fmax"
            )
    beyond = float(np.mean((run.u > f_max + 1e-9) | (run.u < -1e-9)))
    if beyond > 0.5:
        warnings.append(
            f"{names[0]}/{names[1]} are outside the motors' range 0…{f_max:g} N in {100 * beyond:.0f} % "
            "of the samples (clipped to it): is the thrust limit (--fmax) the rig's?"
        )
    e_moves, e_span = _moves(run, 1, counts[1])
    p_moves, p_span = _moves(run, 2, counts[2])
    if not e_moves and not p_moves:
        raise ValueError(
            f"{where}: neither the elevation (range {e_span:.2g}°) nor the pitch (range {p_span:.2g}°) "
            "moves: there is nothing to identify (fly uotcs test identification)"
        )
    for moves, span, axis, what in (
        (e_moves, e_span, "elevation", "Lw, Ixa and the elevation friction"),
        (p_moves, p_span, "pitch", "h, Izh and the pitch friction"),
    ):
        if not moves:
            frozen.add(axis)
            warnings.append(
                f"the {axis} never moves (range {span:.2g}°): {what} cannot be seen and keep the base rig's values"
            )
    if run.has_commands and float(np.max(np.ptp(run.u, axis=0))) < 1e-6:
        frozen.add("rotors")
        warnings.append("the commands never change: the rotors' lag cannot be seen and keeps the base rig's value")
    return warnings, frozen


# ---------------------------------------------------------------------------- the windowed replay
def _on_grid(deg: np.ndarray, q: float) -> bool:
    """Whether the angles [deg] are what an encoder of step ``q`` reads (multiples of it)."""
    return bool(np.mean(np.abs(deg / q - np.round(deg / q)) < 1e-4) > 0.99)


def _thrust_steps(u: np.ndarray, every: int, actuators: Actuators, tau: float, mapped: bool) -> np.ndarray:
    """(n·every, 2): the mean thrust over every 2 ms step of the logged commands ``u`` (n, 2),
    each held for its sample: the dead zone and thrust curve (``mapped``), then the first-
    order lag from rotors settled at the first command (``bench.ActuatorState.step``'s
    arithmetic, as a linear filter)."""
    from scipy.signal import lfilter

    target = np.repeat(actuators.target(u) if mapped else u, every, axis=0)
    if tau <= 0.0:
        return np.ascontiguousarray(target)
    dt = DEFAULT_DT
    d = math.exp(-dt / tau)
    out = np.empty_like(target)
    for j in range(2):
        after, _ = lfilter([1.0 - d], [1.0, -d], target[:, j], zi=[d * target[0, j]])
        start = np.concatenate([[target[0, j]], after[:-1]])
        out[:, j] = target[:, j] + (start - target[:, j]) * (tau / dt) * (1.0 - d)
    return out


def _rates(q: np.ndarray, period: float) -> np.ndarray:
    """Angular rates from the (quantised) angles: the derivative of a cubic over ±0.1 s
    (Savitzky–Golay); only a first guess of each window's start rate, which is fitted."""
    from scipy.signal import savgol_filter

    half = max(3, int(round(0.1 / period)))
    n = min(2 * half + 1, len(q) - (1 - len(q) % 2))
    return savgol_filter(q, n, min(3, n - 1), deriv=1, delta=period, axis=0, mode="interp")


class _Replay:
    """The windows of one run (or one part of it), simulated side by side for parameter
    vectors ``theta`` (``FREE`` order)."""

    def __init__(
        self, run: Run, base: Params, actuators: Actuators, first: int, last: int, window_s: float, counts=(0, 0, 0)
    ):
        self.run, self.base, self.actuators = run, base, actuators
        self.period = float(run.t[1] - run.t[0])
        self.every = int(round(self.period / DEFAULT_DT))
        self.w = max(2, int(round(window_s / self.period)))
        self.stride = max(1, int(round(RESIDUAL_PERIOD_S / self.period)))
        self.offsets = np.arange(self.stride, self.w + 1, self.stride)
        self.rates = _rates(run.q, self.period)
        lo, hi = (np.asarray(v, dtype=float) for v in LAB_STOPS.arrays())
        margin = math.radians(STOP_MARGIN_DEG)
        starts, self.left_out = [], []
        first = max(first, int(math.ceil(SETTLE_S / self.period - 1e-9)))
        for s in range(first, last - self.w, self.w):
            seg = run.q[s : s + self.w + 1, 1:3]
            if np.any(seg < lo[1:] + margin) or np.any(seg > hi[1:] - margin):
                self.left_out.append((float(run.t[s]), float(run.t[s + self.w]), "on or near a mechanical stop"))
                continue
            starts.append(s)
        self.starts = np.array(starts, dtype=int)
        self.meas = (
            np.degrees(run.q[self.starts[:, None] + self.offsets[None, :]][:, :, 1:3])
            if starts
            else np.empty((0, len(self.offsets), 2))
        )
        # A sample is not compared where its angle stays within QUIET_COUNTS encoder counts over
        # QUIET_S around it: the encoder reads a motion below a count as none, so the fit would
        # add damping or inertia to explain a stillness that is the encoder's (this error is not
        # random: it biased the acceptance run's settling tails beyond their intervals).
        from scipy.ndimage import maximum_filter1d, minimum_filter1d

        deg = np.degrees(run.q[:, 1:3])
        count = np.array(
            [
                360.0 / c if c and _on_grid(deg[:, k], 360.0 / c) else QUIET_EXACT_DEG / QUIET_COUNTS
                for k, c in enumerate(counts[1:3])
            ]
        )  # exact angles (a simulated log): no encoder steps
        span = max(1, int(round(QUIET_S / self.period)))
        local = maximum_filter1d(deg, span, axis=0) - minimum_filter1d(deg, span, axis=0)
        sample = self.starts[:, None] + self.offsets[None, :]
        moving_at = local[sample] >= QUIET_COUNTS * count if len(starts) else np.zeros((0, len(self.offsets), 2), bool)
        moving = moving_at.any(axis=1)  # (W, 2): the axis moves somewhere in the window
        quiet = ~moving.any(axis=1)
        if quiet.any():
            self.left_out.append(
                (
                    math.nan,
                    math.nan,
                    f"{int(quiet.sum())} window(s) in which neither angle moves {QUIET_COUNTS} encoder counts",
                )
            )
            self.starts, self.meas = self.starts[~quiet], self.meas[~quiet]
            moving, moving_at = moving[~quiet], moving_at[~quiet]
        self.weight = moving_at.reshape(len(self.starts), 2 * len(self.offsets)).astype(float)
        self.fixed_start = ~moving  # (W, 2): that axis' start is the measured one
        self._thrust = {}
        self.rows = 0  # windows simulated, for the count of "simulations"

    @property
    def W(self) -> int:
        return len(self.starts)

    def keep(self, mask) -> None:
        """Keep only the windows of ``mask`` (the others are left out as outliers)."""
        mask = np.asarray(mask, dtype=bool)
        self.starts, self.meas = self.starts[mask], self.meas[mask]
        self.weight, self.fixed_start = self.weight[mask], self.fixed_start[mask]

    def times(self) -> np.ndarray:
        """(W, m) sample times of the compared samples."""
        return self.run.t[self.starts[:, None] + self.offsets[None, :]]

    def thrust(self, tau: float) -> np.ndarray:
        key = float(tau)
        if key not in self._thrust:
            if len(self._thrust) > 16:
                self._thrust.clear()
            mapped = self.run.has_commands
            self._thrust[key] = _thrust_steps(self.run.u, self.every, self.actuators, tau if mapped else 0.0, mapped)
        return self._thrust[key]

    def params_row(self, theta) -> tuple[np.ndarray, np.ndarray, float]:
        g = dict(zip(NAMES, (float(v) for v in theta)))
        p = self.base.replace(Lw=g["Lw"], Ixa=g["Ixa"], Iya=g["Ixa"], h=g["h"], Izh=g["Izh"], Ixh=g["Izh"])
        return (
            p.as_array(),
            np.array([self.travel_friction, g["friction_elevation"], g["friction_pitch"]]),
            g["rotor_tau_s"],
        )

    travel_friction = 0.0

    def simulate(self, thetas: np.ndarray, starts: np.ndarray, windows: np.ndarray) -> np.ndarray:
        """Predicted (elevation, pitch) [deg] (R, m, 2) of R rows: parameters ``thetas`` (R, 7),
        start offsets ``starts`` (R, 4) [deg, deg, deg/s, deg/s], windows ``windows`` (R,). A
        row that diverges is NaN."""
        from ..stepper import step_rows

        R = len(thetas)
        self.rows += R
        P = np.empty((R, len(self.base.as_array())))
        FR = np.empty((R, 3))
        taus = np.empty(R)
        cache = {}
        for r in range(R):
            key = thetas[r].tobytes()
            if key not in cache:
                cache[key] = self.params_row(thetas[r])
            P[r], FR[r], taus[r] = cache[key]
        uniq, tau_id = np.unique(taus, return_inverse=True)
        TH = np.stack([self.thrust(t) for t in uniq])
        s = self.starts[windows]
        X = np.zeros((R, 6))
        X[:, :3] = self.run.q[s]
        X[:, 3:] = self.rates[s]
        X[:, 1:3] += np.radians(starts[:, :2])
        X[:, 4:6] += np.radians(starts[:, 2:])
        LO, HI = np.full((R, 3), -np.inf), np.full((R, 3), np.inf)
        U = np.empty((R, 2))
        out = np.full((R, len(self.offsets), 2), np.nan)
        flat = TH.reshape(-1, 2)
        first = tau_id * TH.shape[1] + s * self.every  # row of ``flat`` of each row's first step
        record = {int(o) * self.every: k for k, o in enumerate(self.offsets)}
        with np.errstate(all="ignore"):
            for j in range(self.w * self.every):
                np.take(flat, first + j, axis=0, out=U)
                step_rows(P, X, U, FR, DEFAULT_DT, 1, LO, HI)
                k = record.get(j + 1)
                if k is not None:
                    out[:, k] = X[:, 1:3]
                    bad = ~np.isfinite(X).all(axis=1) | (np.abs(X[:, 1:3]) > 10.0).any(axis=1)
                    if bad.any():  # diverged: keep it NaN, restart it harmlessly at rest
                        out[bad, k:] = np.nan
                        X[bad] = 0.0
                        P[bad] = self.base.as_array()
        return np.degrees(out)

    # -- a window's start, fitted (Gauss–Newton), and the residual
    def solve(self, theta: np.ndarray):
        """(starts (W, 4), residual (W, m·2), sensitivity to the start (W, m·2, 4)) at ``theta``:
        two Gauss–Newton steps from the measured starts (the dependence is nearly linear)."""
        W = self.W
        idx = np.arange(W)
        rows_t = np.tile(theta, (5 * W, 1))
        offs = np.zeros((5 * W, 4))
        for k in range(4):
            offs[(k + 1) * W : (k + 2) * W, k] = _NUIS_STEP[k]
        sim = self.simulate(rows_t, offs, np.tile(idx, 5)).reshape(5, W, -1, 2)
        r0 = (sim[0] - self.meas).reshape(W, -1) * self.weight
        S = np.stack([((sim[k + 1] - sim[0]) / _NUIS_STEP[k]).reshape(W, -1) for k in range(4)], axis=2)
        fixed = np.concatenate([self.fixed_start, self.fixed_start], axis=1)  # (W, 4): angle, angle, rate, rate
        S = np.where(np.isfinite(S), S, 0.0) * self.weight[:, :, None] * ~fixed[:, None, :]
        starts = np.zeros((W, 4))
        r = r0
        for _ in range(GN_STEPS):
            rr = np.where(np.isfinite(r), r, 0.0)
            A = np.einsum("wmi,wmj->wij", S, S) + 1e-9 * np.eye(4) + fixed[:, :, None] * np.eye(4)
            b = np.einsum("wmi,wm->wi", S, rr)
            starts = np.clip(starts - np.linalg.solve(A, b[..., None])[..., 0], -_NUIS_BOUND, _NUIS_BOUND)
            sim = self.simulate(np.tile(theta, (W, 1)), starts, idx)
            r = (sim - self.meas).reshape(W, -1) * self.weight
        self.last_sim = sim  # (W, m, 2) the predictions, every sample (the plot's)
        return starts, r, S

    def rms(self, r: np.ndarray) -> dict:
        """axis -> rms of the residuals ``r`` (W, m·2) over the samples compared."""
        w = self.weight.reshape(-1, 2)
        r = r.reshape(-1, 2)
        n = w.sum(axis=0)  # an axis with no sample compared: nan
        return {
            axis: float(np.sqrt(np.sum(r[:, k] ** 2) / n[k])) if n[k] else math.nan
            for k, axis in enumerate(("elevation", "pitch"))
        }

    def window_rms(self, r: np.ndarray) -> np.ndarray:
        """(W,) rms of each window's residuals over its samples compared."""
        return np.sqrt(np.sum(r**2, axis=1) / np.maximum(self.weight.sum(axis=1), 1.0))

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """(W, m·2) residuals [deg] with each window's start fitted (0 where not compared); a
        diverged sample counts 30°."""
        _, r, _ = self.solve(theta)
        return np.where(np.isfinite(r), r, 30.0)

    def jacobian(self, theta: np.ndarray, free: np.ndarray, starts, S) -> np.ndarray:
        """(W, m·2, n_free) d residual / d theta[free], the starts' directions projected out
        (Kaufman's variable projection)."""
        W = self.W
        cols = np.flatnonzero(free)
        rows = [np.tile(theta, (W, 1))]
        steps = []
        for j in cols:
            f = FREE[j]
            h = _FD * f.scale
            th = theta.copy()
            th[j] = theta[j] + h if theta[j] + h <= f.hi else theta[j] - h
            steps.append(th[j] - theta[j])
            rows.append(np.tile(th, (W, 1)))
        sim = self.simulate(
            np.concatenate(rows), np.tile(starts, (len(rows), 1)), np.tile(np.arange(W), len(rows))
        ).reshape(len(rows), W, -1)
        J = np.stack([(sim[k + 1] - sim[0]) / steps[k] for k in range(len(cols))], axis=2)
        J = np.where(np.isfinite(J), J, 0.0) * self.weight[:, :, None]
        Q = np.linalg.qr(S)[0]  # (W, m2, 4)
        return J - np.einsum("wmi,wik->wmk", Q, np.einsum("wmi,wmk->wik", Q, J))


# ---------------------------------------------------------------------------- the fit
@dataclass
class Identified:
    """What ``identify`` found (see ``describe`` for the text, ``identify_rig.write_identified``
    for the file)."""

    params: Params
    friction: tuple[float, float, float]
    rotor_tau_s: float
    estimates: list
    correlations: list
    channels: dict
    rms_deg: dict  # axis -> rms error of the fit on the data it fitted [deg]
    start_rms_deg: dict  # axis -> the base rig's, on the same windows [deg]
    heldout_rms_deg: dict | None  # axis -> the fitted model's on the data not fitted to [deg]
    base_heldout_rms_deg: dict | None
    heldout_what: str
    bench: Plant  # every bench field: the lag and friction as written, the others as given
    bench_source: str  # where the bench fields that were not fitted come from
    base_source: str  # where the parameters that were not fitted come from
    verdict: list
    warnings: list
    left_out: list
    evaluations: int
    seconds: float
    window_s: float
    fit_windows: int
    heldout_windows: int
    plot_data: dict = field(default_factory=dict, repr=False)


def _fit(replay: _Replay, theta0: np.ndarray, free: np.ndarray, progress, count: list):
    """Least squares over theta[free] from theta0; returns (theta, starts, residual, J, reduced
    residual, S, predictions (W, m, 2)): J and the reduced residual with each window's start
    projected out."""
    from scipy.optimize import least_squares

    cols = np.flatnonzero(free)
    scale = np.array([FREE[j].scale for j in cols])
    lo = np.array([FREE[j].lo for j in cols]) / scale
    hi = np.array([FREE[j].hi for j in cols]) / scale
    cache = {}

    def theta_of(z):
        th = theta0.copy()
        th[cols] = z * scale
        return th

    def fun(z):
        th = theta_of(z)
        starts, r, S = replay.solve(th)
        r = np.where(np.isfinite(r), r, 30.0)
        cache.clear()
        cache.update(z=z.copy(), starts=starts, S=S)
        count[0] += 1
        if progress is not None and count[0] % 5 == 0:
            progress(f"identify: {count[0]} evaluations, rms {math.sqrt(float(np.mean(r**2))):.3f}°")
        return r.ravel()

    def jac(z):
        if "z" not in cache or not np.array_equal(cache["z"], z):
            fun(z)
        J = replay.jacobian(theta_of(z), free, cache["starts"], cache["S"])
        return J.reshape(-1, len(cols)) * scale

    if len(cols):
        z0 = np.clip(theta0[cols] / scale, lo + 1e-9, hi - 1e-9)
        least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0, max_nfev=60, xtol=1e-6, ftol=1e-8)
        theta = theta_of(cache["z"]) if "z" in cache else theta0
    else:
        theta = theta0
    starts, r, S = replay.solve(theta)
    r = np.where(np.isfinite(r), r, 30.0)
    J = replay.jacobian(theta, free, starts, S) if len(cols) else np.zeros((replay.W, r.shape[1], 0))
    Q = np.linalg.qr(S)[0]
    r_red = r - np.einsum("wmi,wi->wm", Q, np.einsum("wmi,wm->wi", Q, r))
    return theta, starts, r, J, r_red, S, replay.last_sim


def _classify(theta, free, cov, dof):
    """(status, half width, reason) per free parameter (``identify_uncertainty``)."""
    out = {}
    tq = t95(dof)
    cols = np.flatnonzero(free)
    for k, j in enumerate(cols):
        f = FREE[j]
        hw = tq * math.sqrt(cov[k, k]) if np.isfinite(cov[k, k]) else math.inf
        v = float(theta[j])
        tol = max(f.tolerance * abs(v), f.floor)
        near = 1e-3 * f.scale
        at_lo = v <= f.lo + near and not f.physical_lo
        at_hi = v >= f.hi - near
        if at_lo or at_hi:
            out[j] = (
                "on bound",
                hw,
                f"it ends on the search's {'lower' if at_lo else 'upper'} bound "
                f"{f.lo if at_lo else f.hi:g} {f.unit}: this run cannot determine it",
            )
        elif hw <= tol:
            out[j] = ("determined", hw, "")
        else:
            rel = f"±{100 * hw / abs(v):.0f} %" if v else f"±{hw:.2g} {f.unit}"
            out[j] = (
                "undetermined",
                hw,
                f"this run does not determine it ({rel} at 95 %, more than ±{100 * f.tolerance:.0f} %)",
            )
    return out


def identify(
    run: Run,
    base: Params | None = None,
    progress=None,
    f_max: float = DEFAULT_FMAX,
    *,
    plant: Plant | None = None,
    base_source: str = "the calibrated default rig",
    bench_source: str = "none given: an ideal bench assumed",
    validate: Run | None = None,
    holdout: float = HOLDOUT,
    window_s: float = WINDOW_S,
) -> Identified:
    """Fit ``FREE`` to ``run`` (module docstring).

    ``base`` is the rig the fit starts from and whose values the parameters it cannot
    determine keep; ``plant`` the bench's fields it does not fit (dead zone, thrust curve,
    full scale, encoders, rate filter; its friction and lag are the base values of those
    parameters), named by ``bench_source``. The commands are clipped to [0, ``f_max``] N.
    ``validate``: a second run the fitted model predicts (then all of ``run`` is fitted);
    else the last ``holdout`` of ``run`` is held out (0: none).
    """
    t_start = time.perf_counter()
    base = base or Params()
    plant = plant or Plant("ideal", "no bench fields given")
    counts = plant.sensors.counts_per_rev
    warnings, frozen = check_run(run, f_max, counts)
    if not run.has_commands:
        frozen.add("rotors")
        warnings.append(
            "the log has no commands (Ff_cmd_N, Fb_cmd_N): Ff_N, Fb_N are replayed as the thrust, so the "
            "rotors' lag is not fitted"
        )
    if validate is not None:
        vw, _ = check_run(validate, f_max, counts)
        warnings += [f"validation run: {w}" for w in vw]
    clip = lambda r: Run(r.t, r.q, np.clip(r.u, 0.0, f_max), r.has_commands, r.columns, r.rig, r.source, r.thrust)
    run = clip(run)
    n = len(run.t)
    split = n if validate is not None or holdout <= 0 else int(round((1.0 - holdout) * n))
    fit_s = float(run.t[split - 1] - run.t[0])
    window_s = max(MIN_WINDOW_S, min(window_s, fit_s / MIN_WINDOWS))
    actuators = Actuators(0.0, plant.actuators.dead_zone_N, plant.actuators.thrust_curve, plant.actuators.full_scale_N)
    replay = _Replay(run, base, actuators, 0, split, window_s, counts)
    replay.travel_friction = plant.friction[0]
    if replay.W < 2:
        raise ValueError(
            f"{run.source or 'the run'}: {fit_s:.1f} s to fit leave {replay.W} window(s) of "
            f"{window_s:g} s off the stops with an angle moving; identify needs a longer run"
        )
    base_theta = np.array(
        [base.Lw, base.Ixa, base.h, base.Izh, plant.friction[1], plant.friction[2], plant.actuators.rotor_tau_s]
    )
    free = np.array([FREE[j].axis not in frozen for j in range(len(FREE))])
    start = base_theta.copy()
    start[NAMES.index("Ixa")] = max(start[NAMES.index("Ixa")], 2 * FREE[1].lo)
    start[NAMES.index("Izh")] = max(start[NAMES.index("Izh")], 2 * FREE[3].lo)
    for name, least in (("friction_elevation", 1e-3), ("friction_pitch", 1e-3), ("rotor_tau_s", 0.02)):
        j = NAMES.index(name)
        if free[j]:
            start[j] = max(start[j], least)
    count = [0]
    if progress is not None:
        progress(f"identify: {replay.W} windows of {window_s:g} s to fit; {int(free.sum())} parameters")
    start_rms = replay.rms(replay.residual(base_theta))

    theta, starts, r, J, r_red, S, sim = _fit(replay, start, free, progress, count)
    left_out = list(replay.left_out)
    wrms = replay.window_rms(r)
    med = max(float(np.median(wrms)), OUTLIER_FLOOR_DEG)
    bad = wrms > OUTLIER * med
    if bad.any() and (~bad).sum() >= 2:
        times = replay.times()
        for w in np.flatnonzero(bad):
            left_out.append(
                (
                    float(run.t[replay.starts[w]]),
                    float(times[w, -1]),
                    f"its error ({wrms[w]:.3g}° rms) is {wrms[w] / med:.0f}× the median window's: something "
                    "the log does not record (a push, a contact, a fault)",
                )
            )
        replay.keep(~bad)
        start_rms = replay.rms(replay.residual(base_theta))
        theta, starts, r, J, r_red, S, sim = _fit(replay, theta, free, progress, count)

    # -- uncertainty, verdict, and a refit without what the run cannot determine
    # A parameter that is not fitted keeps its base value, which may be off: KEPT_SD of it (1 sd)
    # for one the run does not show at all, what the run said of it for one it could not determine.
    # The others' intervals (and Table 2's) include what that does to them.
    kept_sd = np.array([KEPT_SD * max(abs(base_theta[j]), FREE[j].scale) for j in range(len(FREE))])

    def uncertainty():
        """The covariance over all of FREE at the current fit: the free parameters' (sandwich),
        plus what the kept parameters' possible error does to them (a consider covariance:
        their base value is uncertain by kept_sd, the free ones absorb part of it)."""
        full = np.zeros((len(FREE), len(FREE)))
        cols, kept = np.flatnonzero(free), np.flatnonzero(~free)
        full[kept, kept] = kept_sd[kept] ** 2
        if not len(cols):
            return full, 1
        cov, info = covariance([(J[w], r_red[w]) for w in range(replay.W)])
        full[np.ix_(cols, cols)] = cov
        if len(kept):
            Jk = replay.jacobian(theta, ~free, starts, S)
            A_ff = np.einsum("wmi,wmj->ij", J, J)
            A_fk = np.einsum("wmi,wmj->ij", J, Jk)
            M = np.linalg.lstsq(A_ff, A_fk, rcond=None)[0]
            Sc = np.diag(kept_sd[kept] ** 2)
            full[np.ix_(cols, cols)] += M @ Sc @ M.T
            full[np.ix_(cols, kept)] = -M @ Sc
            full[np.ix_(kept, cols)] = (-M @ Sc).T
        return full, info["dof"]

    first_cov = None
    said = {}  # name -> (fitted, half width) when it was last free
    statuses = {}
    for _round in range(5):
        full, dof = uncertainty()
        cols = np.flatnonzero(free)
        if first_cov is None and len(cols):
            first_cov = (full[np.ix_(cols, cols)], [NAMES[j] for j in cols])
        status = _classify(theta, free, full[np.ix_(cols, cols)], dof)
        for j, (st, hw, why) in status.items():
            said[NAMES[j]] = (float(theta[j]), hw)
            statuses[j] = (st, hw, why)
        drop = [j for j, (st, _, _) in status.items() if st != "determined"]
        if not drop or _round == 4:
            break
        for j in drop:
            cap = KEPT_CAP * max(abs(base_theta[j]), FREE[j].scale)
            sd = math.sqrt(full[j, j]) if np.isfinite(full[j, j]) else cap
            kept_sd[j] = min(math.hypot(sd, theta[j] - base_theta[j]), cap)
        free = free.copy()
        free[drop] = False
        theta = theta.copy()
        theta[drop] = base_theta[drop]
        if progress is not None:
            progress(
                f"identify: {', '.join(NAMES[j] for j in drop)} not determined: kept at the base rig's value; "
                "fitting the others again"
            )
        theta, starts, r, J, r_red, S, sim = _fit(replay, theta, free, progress, count)

    estimates = []
    for j, f in enumerate(FREE):
        if f.axis in frozen:
            reason = {"rotors": "the log has no commands, or they never change"}.get(
                f.axis, f"the {f.axis} never moves"
            )
            estimates.append(
                Estimate(
                    f.name, f.unit, float(base_theta[j]), float(base_theta[j]), None, math.nan, "not fitted", reason
                )
            )
            continue
        st, hw, why = statuses[j]
        fitted, hw = said[f.name]
        value = float(theta[j]) if st == "determined" else float(base_theta[j])
        estimates.append(Estimate(f.name, f.unit, value, float(base_theta[j]), fitted, hw, st, why))
    value = np.array([e.value for e in estimates])
    params = base.replace(Lw=value[0], Ixa=value[1], Iya=value[1], h=value[2], Izh=value[3], Ixh=value[3])
    friction = (float(plant.friction[0]), float(value[4]), float(value[5]))
    tau = float(value[6])

    # correlations: of the first fit, with every parameter the run could see free
    correlations = correlated(*first_cov) if first_cov is not None else []

    # Table 2 channels and their intervals (the final covariance: the kept parameters' part included)
    tq = t95(dof)

    def params_of(th):
        return base.replace(Lw=th[0], Ixa=th[1], Iya=th[1], h=th[2], Izh=th[3], Ixh=th[3])

    sd = channel_intervals(params_of, value, full, np.array([f.scale * 1e-4 for f in FREE]))
    fit_ch, base_ch = table2(params), table2(base)
    channels = {
        ax: {
            "K": fit_ch[ax][0],
            "T": fit_ch[ax][1],
            "dK": tq * sd[ax][0],
            "dT": tq * sd[ax][1],
            "base_K": base_ch[ax][0],
            "base_T": base_ch[ax][1],
        }
        for ax in fit_ch
    }

    # -- the data not fitted to
    fit_sim = {"t": replay.times(), "meas": replay.meas, "sim": sim}
    heldout = base_heldout = None
    held_what, held_w, held_sim = "none", 0, None
    other = clip(validate) if validate is not None else (run if split < n else None)
    if other is not None:
        first = 0 if validate is not None else split
        held = _Replay(other, base, actuators, first, len(other.t), window_s, counts)
        held.travel_friction = plant.friction[0]
        held_w = held.W
        if validate is not None:
            held_what = f"{validate.source or 'the validation run'} ({other.t[-1]:.0f} s)"
        else:
            held_what = f"the last {run.t[-1] - run.t[split]:.0f} s of the run ({run.t[split]:.0f}–{run.t[-1]:.0f} s)"
        if held.W and held.weight.any():
            rh = held.residual(value)
            hrms = held.window_rms(rh)
            odd = hrms > OUTLIER * med
            if odd.any() and (~odd).any():  # what the log does not record cannot be predicted either
                times = held.times()
                for w in np.flatnonzero(odd):
                    left_out.append(
                        (
                            float(other.t[held.starts[w]]),
                            float(times[w, -1]),
                            f"held out, not counted: its error ({hrms[w]:.3g}° rms) is {hrms[w] / med:.0f}× "
                            "the median fitted window's: something the log does not record (a push, a "
                            "contact, a fault)",
                        )
                    )
                held.keep(~odd)
                rh = rh[~odd]
            held_w = held.W
            heldout = held.rms(rh)
            held_sim = {
                "t": held.times(),
                "meas": held.meas,
                "sim": held.last_sim[~odd] if odd.any() and (~odd).any() else held.last_sim,
            }
            base_heldout = held.rms(held.residual(base_theta))
            left_out += [(a, b, f"held out: {why}") for a, b, why in held.left_out]
        else:
            warnings.append(
                f"the held-out part ({held_what}) has no window to compare (off the stops, an angle "
                "moving): nothing was predicted"
            )
    rms_fit = replay.rms(r)

    # -- the bench: the fitted lag and friction, the other fields as given
    a, s = plant.actuators, plant.sensors
    bench = Plant(
        "identified",
        "the rig identified from a logged run",
        Actuators(min(tau, 1.0), a.dead_zone_N, a.thrust_curve, a.full_scale_N),
        Sensors(s.counts_per_rev, s.rate_filter_s),
        friction,
    )

    verdict = _verdict(estimates, correlations)
    plot_data = {"fit": fit_sim, "heldout": held_sim}
    return Identified(
        params,
        friction,
        tau,
        estimates,
        correlations,
        channels,
        rms_fit,
        start_rms,
        heldout,
        base_heldout,
        held_what,
        bench,
        bench_source,
        base_source,
        verdict,
        warnings,
        left_out,
        replay.rows,
        time.perf_counter() - t_start,
        window_s,
        replay.W,
        held_w,
        plot_data,
    )


def _verdict(estimates, correlations) -> list[str]:
    yes = [LABELS.get(e.name, e.name) for e in estimates if e.determined]
    no = [LABELS.get(e.name, e.name) for e in estimates if e.status in ("undetermined", "on bound")]
    unseen = [LABELS.get(e.name, e.name) for e in estimates if e.status == "not fitted"]
    lines = [
        f"verdict: this run determines {', '.join(yes) if yes else 'none of the parameters'}"
        + (f"; it does not determine {', '.join(no)}: they keep the base rig's values" if no else "")
        + (f"; not fitted (nothing in the run shows them): {', '.join(unseen)}" if unseen else "")
    ]
    unsure = {e.name for e in estimates if e.status in ("undetermined", "on bound")}
    for a, b, rho in correlations:
        pair = f"{LABELS.get(a, a)} and {LABELS.get(b, b)}"
        if a in unsure or b in unsure:
            lines.append(f"{pair} cannot be told apart by this run (correlation {rho:+.2f})")
        else:
            lines.append(
                f"{pair} are correlated in this run ({rho:+.2f}); each is still determined (its interval "
                "allows for the other)"
            )
    for e in estimates:
        if e.status == "on bound":
            lines.append(
                f"{LABELS.get(e.name, e.name)} ends on a bound of the search ({e.fitted:.4g} {e.unit}): kept "
                f"at the base rig's {e.base:.4g} {e.unit}"
            )
    return lines


# ---------------------------------------------------------------------------- what it says
def describe(result: Identified) -> list[str]:
    """The lines ``uotcs identify`` prints."""
    out = [
        f"fit: {result.fit_windows} windows of {result.window_s:g} s (each from its own fitted start), "
        f"{result.evaluations} window simulations in {result.seconds:.1f} s"
    ]
    out.append(f"{'parameter':20s} {'the run says (95 %)':>32s} {'base rig':>10s}  written")
    for e in result.estimates:
        label = LABELS.get(e.name, e.name)
        said = e.interval_text() if e.fitted is not None else "not fitted"
        written = (
            f"{e.value:.4g} (fitted)"
            if e.determined
            else f"{e.value:.4g} (base: {'not fitted' if e.fitted is None else e.status})"
        )
        out.append(f"{label:20s} {said:>32s} {e.base:>10.4g}  {written}")
    for axis, c in result.channels.items():
        out.append(
            f"Table 2 {axis} (−15°): K = {c['K']:.4g} ± {c['dK']:.2g} rad/N, T = {c['T']:.4g} ± {c['dT']:.2g} s² "
            f"(base rig K = {c['base_K']:.4g}, T = {c['base_T']:.4g})"
        )

    def deg(v):
        return f"{v:.3f}" if math.isfinite(v) else "– (not compared)"

    f, b = result.rms_deg, result.start_rms_deg
    out.append(
        f"rms error [deg]: on the data fitted to elevation {deg(f['elevation'])}, pitch {deg(f['pitch'])} "
        f"(base rig {deg(b['elevation'])}, {deg(b['pitch'])})"
    )
    if result.heldout_rms_deg is not None:
        h, hb = result.heldout_rms_deg, result.base_heldout_rms_deg
        out.append(
            f"rms error [deg]: on {result.heldout_what}, not fitted to: elevation {deg(h['elevation'])}, "
            f"pitch {deg(h['pitch'])} (base rig {deg(hb['elevation'])}, {deg(hb['pitch'])})"
        )
    elif result.heldout_what != "none":
        out.append(f"rms error on {result.heldout_what}, not fitted to: nothing to compare there")
    else:
        out.append("rms error on data not fitted to: none held out (give --validate RUN2.csv or --holdout)")
    for t0, t1, why in result.left_out:
        out.append(f"left out {t0:.1f}–{t1:.1f} s: {why}" if math.isfinite(t0) else f"left out: {why}")
    out += result.verdict
    return out


def plot(run: Run, result: Identified, path, validate: Run | None = None) -> Path:
    """Measured against predicted elevation and pitch: the windows fitted to (orange), and
    those held out (green: the end of the run, or ``validate`` in a column of its own)."""
    from .plotting import _pyplot

    plt = _pyplot()
    columns = [(run, [("fit", "C1", "model, fitted windows")])]
    held = [("heldout", "C2", "model, held out (not fitted to)")]
    if validate is not None:
        columns.append((validate, held))
    else:
        columns[0][1].extend(held)
    fig, axes = plt.subplots(2, len(columns), figsize=(10 if validate is None else 14, 6), sharex="col", squeeze=False)
    for c, (r, parts) in enumerate(columns):
        for row, (idx, name) in enumerate(((1, "elevation"), (2, "pitch"))):
            ax = axes[row, c]
            ax.plot(r.t, np.degrees(r.q[:, idx]), "k-", lw=1.0, label="measured")
            for key, colour, label in parts:
                data = result.plot_data.get(key)
                if not data:
                    continue
                rms = (result.rms_deg if key == "fit" else result.heldout_rms_deg)[name]
                said = f"rms {rms:.3f}°" if math.isfinite(rms) else "not compared: it does not move"
                for w in range(len(data["t"])):
                    ax.plot(
                        data["t"][w],
                        data["sim"][w][:, idx - 1],
                        "--",
                        color=colour,
                        lw=1.1,
                        label=f"{label} ({said})" if w == 0 else None,
                    )
                if key == "heldout" and validate is None:
                    ax.axvspan(float(data["t"][0][0]) - 0.05, float(r.t[-1]), color="C2", alpha=0.08)
            ax.set_ylabel(f"{name} [deg]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower left", framealpha=0.8)
        axes[0, c].set_title(r.source or ("the run" if c == 0 else "the validation run"), fontsize=8)
        axes[-1, c].set_xlabel("time (s)")
    fig.suptitle(
        f"uotcs identify: each {result.window_s:g} s window flies the logged commands from its start; "
        f"held out: {result.heldout_what}",
        fontsize=9,
    )
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
