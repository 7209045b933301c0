"""Linear analysis of a studio test's loop at its operating point, for every controller kind.

The rig is linearised at the test's operating point (``operating_point``: the elevation
the test is about, travel 0, at rest, each motor at the trim thrust); the controller is
written as a linear system of the same signals it flies on (setpoints r and the measured
state x in, the thrust out), and the two are closed:

* PID / PD / 2-DOF PID from their gains: u = kp (b r − y) + ki/s (r − y) − kd · (ẏ − c ṙ)/(tf s + 1)
  (derivative on the measured rate through the first-order filter ``tf``);
* the FLC through its linear twin (``control.flc.LinearSurface``): U = a ke e − b kde ẏ,
  u = S ko (1 + ki/s) U — exact for ``flc-linear``, for ``flc`` only for small errors (below);
* LQR from its gain (``control.lqr.lqr_gain`` at the setpoint): u = u₀ − K [x − x_r; ∫e];
* the travel cascade as an outer loop setting the pitch setpoint, the eq. (8) feedforward
  as a setpoint path (it moves no pole).

The loops are broken at the rig's input, in the collective c = (Ff + Fb)/2 ("elevation")
and differential d = (Fb − Ff)/2 ("pitch") channels, one at a time with the other closed;
for the decoupled PID/FLC loops this is the textbook SISO loop C(s)·share·G(s). Margins
follow python-control's ``stability_margins`` conventions (the gain margin closest to 1,
the phase margin smallest in size) and are checked against it in the tests.

What the analysis leaves out (the notes say it for each case): the saturation (valid
only while both motors stay inside [0, Fmax] around the trim), the anti-windup (off
while nothing saturates), the sampling (a controller sampled every T adds a phase lag of
about ω T / 2 at ω), the bench's dead zone and encoder steps (its rotor lag and rate
filter are in), the LQR's ±5° integration band and its re-design at each setpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import signal
from scipy.optimize import brentq

from ...control import AXIS_KINDS, ControllerConfig, build_controller, kind
from ...control.flc import FuzzyAxis, LinearSurface
from ...control.helicopter import HelicopterController
from ...control.lqr import LQRController, lqr_gain
from ...model.bench import plant as bench_plant
from ...model.equilibrium import trim_thrust
from ...model.linearization import linearize
from .tests import StudioTest, get_test

__all__ = [
    "LoopAnalysis",
    "Margins",
    "analyze",
    "operating_point",
    "margins",
    "twin_validity",
    "twin_departure",
    "LOOPS",
]

LOOPS = ("elevation", "pitch")
_EPS_T = 1e-9


# ---------------------------------------------------------------------------- small state-space algebra
@dataclass
class _SS:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    names: tuple = ()  # what each state is, in words ("derivative filter"), one per row of A


def _axis_block(axis, period: float) -> _SS:
    """One axis controller as a linear system: inputs (r, y, ẏ), output u [N] — the block
    its kind registered (``control.kinds``; the FLC's is its tangent plane at the origin:
    exact for ``flc-linear``, for ``flc`` only for small errors)."""
    name = getattr(axis, "kind", None)
    linear = kind(name).linear if name in AXIS_KINDS else None
    if linear is None:
        raise TypeError(f"no linear model of {type(axis).__name__}" + (f" (kind {name!r})" if name else ""))
    return _SS(*linear(axis, period))


def _blockdiag(*ms):
    rows = sum(m.shape[0] for m in ms)
    cols = sum(m.shape[1] for m in ms)
    out = np.zeros((rows, cols))
    i = j = 0
    for m in ms:
        out[i : i + m.shape[0], j : j + m.shape[1]] = m
        i, j = i + m.shape[0], j + m.shape[1]
    return out


def _sel(*idx, n=9) -> np.ndarray:
    """Rows picking entries of w = (r_λ, r_ε, r_θ, λ, ε, θ, λ̇, ε̇, θ̇)."""
    M = np.zeros((len(idx), n))
    for k, i in enumerate(idx):
        M[k, i] = 1.0
    return M


def _helicopter_block(ctrl: HelicopterController, rig, elevation: float) -> _SS:
    """The whole controller: inputs w = (r (3), x (6)), outputs v = (c, d) [N per motor]."""
    e_blk, p_blk = _axis_block(ctrl.elevation, ctrl.period), _axis_block(ctrl.pitch, ctrl.period)
    s = float(ctrl.mixer.share)
    Me, Mp = _sel(1, 4, 7), _sel(2, 5, 8)  # (r, y, ẏ) of elevation and pitch
    if ctrl.travel is not None:
        t_blk = _axis_block(ctrl.travel.axis, ctrl.period)
        Mt = _sel(0, 3, 6)
        # the pitch setpoint is −(travel output) = −(C_t x_t + D_t Mt w): it replaces r_θ
        Mp = Mp.copy()
        Mp[0] = -(t_blk.D @ Mt)[0]
        r_of_xt = -t_blk.C
        ne, npt, nt = e_blk.A.shape[0], p_blk.A.shape[0], t_blk.A.shape[0]
        A = _blockdiag(e_blk.A, p_blk.A, t_blk.A)
        A[ne : ne + npt, ne + npt :] = p_blk.B[:, :1] @ r_of_xt
        B = np.vstack([e_blk.B @ Me, p_blk.B @ Mp, t_blk.B @ Mt])
        C = np.vstack(
            [
                np.hstack([e_blk.C, np.zeros((1, npt + nt))]),
                np.hstack([np.zeros((1, ne)), p_blk.C, p_blk.D[:, :1] @ r_of_xt]),
            ]
        )
        D = np.vstack([e_blk.D @ Me, p_blk.D @ Mp])
        names = _named("elevation", e_blk) + _named("pitch", p_blk) + _named("travel", t_blk)
    else:
        A = _blockdiag(e_blk.A, p_blk.A)
        B = np.vstack([e_blk.B @ Me, p_blk.B @ Mp])
        C = _blockdiag(e_blk.C, p_blk.C)
        D = np.vstack([e_blk.D @ Me, p_blk.D @ Mp])
        names = _named("elevation", e_blk) + _named("pitch", p_blk)
    C, D = s * C, s * D  # c = s u_e, d = s u_p
    if ctrl._ff_params is not None:  # the eq. (8) feedforward moves with the elevation setpoint
        h = 1e-6
        slope = (trim_thrust(rig, elevation + h) - trim_thrust(rig, elevation - h)) / (2 * h)
        D = D + np.outer([1.0, 0.0], _sel(1)[0]) * (slope if trim_thrust(rig, elevation) > 0 else 0.0)
    return _SS(A, B, C, D, names)


def _named(axis: str, block: _SS) -> tuple:
    return tuple(f"{axis} {name}" for name in block.names)


def _lqr_block(ctrl: LQRController, rig, elevation: float) -> _SS:
    """u = F0(r_ε) − K [x − x_r ; z] in (c, d): ż = (ε − ε_r, θ − θ_r) or (ε − ε_r, λ − λ_r)."""
    K, F0 = lqr_gain(rig, elevation, ctrl.gains[0], travel=ctrl.travel)
    keep = [0, 1, 2, 3, 4, 5] if ctrl.travel else [1, 2, 4, 5]
    # x − x_r as a function of w: state minus the setpoint (rates have none)
    dx = np.zeros((6, 9))
    dx[:, 3:] = np.eye(6)
    dx[0, 0] = dx[1, 1] = dx[2, 2] = -1.0
    if ctrl.travel:
        dx[2, 2] = 0.0  # the pitch setpoint is level under travel control
    S = dx[keep]
    errors = [1, 0] if ctrl.travel else [1, 2]
    Bz = dx[errors]
    Kx, Kz = K[:, : len(keep)], K[:, len(keep) :]
    h = 1e-6
    slope = (max(0.0, trim_thrust(rig, elevation + h)) - max(0.0, trim_thrust(rig, elevation - h))) / (2 * h)
    to_cd = np.array([[0.5, 0.5], [-0.5, 0.5]])  # (Ff, Fb) -> (c, d)
    D = to_cd @ (-Kx @ S + np.outer([1.0, 1.0], _sel(1)[0]) * slope)
    integrals = tuple(f"LQR integral of the {('travel', 'elevation', 'pitch')[i]} error" for i in errors)
    return _SS(np.zeros((2, 2)), Bz, to_cd @ -Kz, D, integrals)


# ---------------------------------------------------------------------------- the operating point
def operating_point(test: StudioTest) -> tuple[float, float]:
    """(elevation, pitch) [deg] the test's loop is analysed at: the setpoint of its first
    elevation change (or the start, if it never changes it), the pitch setpoint then."""
    first = next((c for c in sorted(test.changes, key=lambda c: c.t_s) if c.axis == "elevation"), None)
    e = first.to_deg if first is not None else test.start_deg()[1]
    t = first.t_s + first.ramp_s if first is not None else 0.0
    p = test.setpoint("pitch", t)
    return float(e), 0.0 if math.isnan(p) else math.degrees(p)


# ---------------------------------------------------------------------------- margins
@dataclass(frozen=True)
class Margins:
    """Gain margin (ratio; inf = none), phase margin [deg], their frequencies [rad/s]."""

    gain: float
    phase_deg: float
    w_gain: float  # phase crossover: where the gain margin is read
    w_phase: float  # gain crossover: where the phase margin is read

    @property
    def gain_db(self) -> float:
        return 20 * math.log10(self.gain) if self.gain > 0 else -math.inf


def _trim(c) -> np.ndarray:
    """Polynomial coefficients without the round-off "leading terms" ss2tf leaves
    (below 1e-12 of the largest), which would read as a high-order term."""
    c = np.asarray(c, dtype=float)
    big = np.flatnonzero(np.abs(c) > 1e-12 * np.max(np.abs(c))) if np.any(c) else []
    return c[big[0] :] if len(big) else np.zeros(1)


def _tf_eval(num, den, w):
    s = 1j * np.asarray(w, dtype=float)
    return np.polyval(num, s) / np.polyval(den, s)


def margins(num, den, w_lo: float = 1e-3, w_hi: float = 1e3, n: int = 4000) -> Margins:
    """Margins of the loop num/den: crossings on a log grid, refined by Brent's method."""
    w = np.logspace(math.log10(w_lo), math.log10(w_hi), n)
    L = _tf_eval(num, den, w)

    def im(x):
        return float(_tf_eval(num, den, x).imag)

    def mag1(x):
        return float(abs(_tf_eval(num, den, x))) - 1.0

    gms, wgs = [], []
    for k in np.flatnonzero(np.sign(L.imag[:-1]) * np.sign(L.imag[1:]) < 0):
        x = brentq(im, w[k], w[k + 1], xtol=1e-14, rtol=1e-13)
        val = complex(_tf_eval(num, den, x))
        # a sign change through a pole on the jω axis (|L| -> ∞) is not a crossing
        if val.real < 0 and abs(val.imag) <= 1e-6 * abs(val) and math.isfinite(abs(val)):
            gms.append(1.0 / abs(val.real)), wgs.append(x)
    pms, wps = [], []
    mag = np.abs(L) - 1.0
    for k in np.flatnonzero(np.sign(mag[:-1]) * np.sign(mag[1:]) < 0):
        x = brentq(mag1, w[k], w[k + 1], xtol=1e-14, rtol=1e-13)
        val = complex(_tf_eval(num, den, x))
        if abs(abs(val) - 1.0) < 1e-6:
            pms.append(float(np.remainder(np.degrees(np.angle(val)), 360.0) - 180.0)), wps.append(x)
    if gms:
        k = int(np.argmin(np.abs(np.log(gms))))
        gm, wg = gms[k], wgs[k]
    else:
        gm, wg = math.inf, math.nan
    if pms:
        k = int(np.argmin(np.abs(pms)))
        pm, wp = pms[k], wps[k]
    else:
        pm, wp = math.inf, math.nan
    return Margins(gm, pm, wg, wp)


# ---------------------------------------------------------------------------- the twin's range
def twin_validity(axis: FuzzyAxis, tolerance: float = 0.1) -> tuple[float, float]:
    """(|e| [rad], |ė| [rad/s]) up to which the fuzzy surface stays within ``tolerance``
    (relative) of its linear twin along each input axis (clipping at ±1 included)."""
    twin = LinearSurface(axis.rulebase)
    out = []
    for which, gain, slope in ((0, axis.ke, twin.a), (1, axis.kde, twin.b)):
        xs = np.linspace(1e-3, 3.0, 3000)
        F = np.array(
            [float(axis.rulebase.evaluate(x, 0.0) if which == 0 else axis.rulebase.evaluate(0.0, x)) for x in xs]
        )
        bad = np.flatnonzero(np.abs(F - slope * xs) > tolerance * np.abs(slope * xs))
        x_ok = xs[bad[0] - 1] if bad.size and bad[0] > 0 else (0.0 if bad.size else xs[-1])
        out.append(x_ok / gain if gain > 0 else math.inf)
    return out[0], out[1]


def twin_departure(rulebase, radius: float = 0.01, n: int = 360) -> tuple[float, float]:
    """How far the rules are from their twin near the origin, in any direction of the
    normalised inputs (ê, dê) at ``radius``: (largest |F − twin| / (radius · |∇twin|),
    the angle [deg] where it is). The min/max rules make the surface a cone at the origin,
    not a plane: the slopes along each input (the twin's) do not give the diagonals."""
    twin = LinearSurface(rulebase)
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    x, y = radius * np.cos(phi), radius * np.sin(phi)
    F = np.array([float(rulebase.evaluate(a, b)) for a, b in zip(x, y)])
    dev = np.abs(F - (twin.a * x + twin.b * y)) / (radius * math.hypot(twin.a, twin.b))
    k = int(np.argmax(dev))
    return float(dev[k]), float(np.degrees(phi[k]))


# ---------------------------------------------------------------------------- the analysis
@dataclass
class LoopAnalysis:
    """The result: operating point, closed-loop poles (and what each belongs to), margins
    and Bode data per loop, notes.

    ``bode[loop]`` = (ω [rad/s], L(jω) of the broken loop, T(jω) from that axis' setpoint
    to its angle with every loop closed), complex arrays.
    """

    test: str
    label: str
    plant: str
    elevation_deg: float
    pitch_deg: float
    thrust_N: float
    poles: np.ndarray
    loops: dict
    bode: dict
    loop_tf: dict  # loop -> (num, den) of L(s)
    closed_tf: dict  # loop (and "travel" with a travel loop) -> (num, den) of T(s), setpoint -> angle
    notes: list = field(default_factory=list)
    origins: tuple = ()  # per pole, the state it belongs to ("pitch derivative filter"), "" for a mix

    def pole_rows(self) -> list[tuple[complex, float, float]]:
        """(pole, ωn [rad/s], ζ) for each closed-loop pole, the slowest first; one of
        each complex pair."""
        rows = []
        for p in sorted((p for p in self.poles if p.imag >= -1e-12), key=lambda p: (abs(p), -p.imag)):
            wn = abs(p)
            rows.append((complex(p), wn, -p.real / wn + 0.0 if wn > 0 else math.nan))
        return rows

    def bode_db(self, loop: str) -> dict[str, list]:
        """Bode data of one loop as plain lists (for plots and JSON): ω [rad/s], |L| [dB],
        ∠L [deg, unwrapped], |T| [dB] and ∠T [deg] (None where there is no T)."""
        w, L, T = self.bode[loop]

        def db(z):
            return [float(v) if np.isfinite(v) else None for v in 20 * np.log10(np.abs(z))]

        def deg(z):
            return [float(v) if np.isfinite(v) else None for v in np.degrees(np.unwrap(np.angle(z)))]

        return {"w_rad_s": w.tolist(), "loop_db": db(L), "loop_deg": deg(L), "closed_db": db(T), "closed_deg": deg(T)}

    def to_dict(self) -> dict:
        """JSON-able summary: the operating point, poles (ωn, ζ), margins, notes."""

        def num(v):
            return float(v) if math.isfinite(v) else None

        return {
            "test": self.test,
            "controller": self.label,
            "plant": self.plant,
            "elevation_deg": self.elevation_deg,
            "pitch_deg": self.pitch_deg,
            "thrust_N": self.thrust_N,
            "stable": self.stable,
            "poles": [{"re": p.real, "im": abs(p.imag), "wn": wn, "zeta": num(z)} for p, wn, z in self.pole_rows()],
            "margins": {
                k: {
                    "gain": num(m.gain),
                    "gain_db": num(m.gain_db),
                    "w_gain": num(m.w_gain),
                    "phase_deg": num(m.phase_deg),
                    "w_phase": num(m.w_phase),
                }
                for k, m in self.loops.items()
            },
            "notes": list(self.notes),
        }

    @property
    def stable(self) -> bool:
        return bool(np.all(self.poles.real < -1e-9))

    def lines(self) -> list[str]:
        """What ``uotcs analyze`` prints."""
        out = [
            f"{self.test}: {self.label} on the {self.plant} rig, linearised at elevation {self.elevation_deg:g}°, "
            f"pitch {self.pitch_deg:g}°, {self.thrust_N:.4g} N per motor",
            "closed-loop poles (one of each complex pair):",
            f"  {'pole [1/s]':>26}  {'ωn [rad/s]':>10}  {'ζ':>7}",
        ]
        for p, wn, z in self.pole_rows():
            text = f"{p.real:.4g}" + (f" ± {abs(p.imag):.4g}j" if abs(p.imag) > 1e-9 else "")
            out.append(f"  {text:>26}  {wn:10.4g}  {z:7.3f}")
        out.append("stable" if self.stable else "NOT stable: a pole with real part >= 0")
        out.append("loop margins (broken at the rig's input, the other loop closed):")
        for name, m in self.loops.items():
            gm = (
                "inf (no phase crossover)"
                if math.isinf(m.gain)
                else f"{m.gain:.4g} ({m.gain_db:.2f} dB) at {m.w_gain:.4g} rad/s"
                + (" [a gain *reduction* margin: unstable if the loop gain falls below this]" if m.gain < 1 else "")
            )
            pm = (
                "inf (no gain crossover)" if math.isinf(m.phase_deg) else f"{m.phase_deg:.2f}° at {m.w_phase:.4g} rad/s"
            )
            out.append(f"  {name:9s} gain margin {gm}; phase margin {pm}")
        out += [f"note: {n}" for n in self.notes]
        return out


def _plant(test: StudioTest, plant, e_op: float, p_op: float):
    """(A, B in (c, d), measured-state C, rig, F0, notes) of the rig at the operating point."""
    rig = test.rig()
    F0_raw = trim_thrust(rig, e_op, p_op)
    F0 = max(0.0, F0_raw)
    A, B = linearize(
        rig, np.array([0.0, e_op, p_op, 0.0, 0.0, 0.0]), np.array([F0, F0]), friction=test.total_friction()
    )
    B = B @ np.array([[1.0, -1.0], [1.0, 1.0]])  # inputs (c, d): Ff = c − d, Fb = c + d
    C = np.eye(6)
    travel_states = [0, 3]
    names = ["travel", "elevation", "pitch", "travel rate", "elevation rate", "pitch rate"]
    notes = []
    if F0_raw < 0:
        notes.append(
            f"the counterweight holds {math.degrees(e_op):g}° down by itself: no trim thrust, "
            "so this point is not an equilibrium"
        )
    a, s = plant.actuators, plant.sensors
    if a.thrust_asymmetry:  # each motor's own gain, on its column (B's inputs are (c, d) since above)
        to_cd, from_cd = np.array([[1.0, -1.0], [1.0, 1.0]]), np.array([[0.5, 0.5], [-0.5, 0.5]])
        B = B @ from_cd @ np.diag(a.motor_gains) @ to_cd
        notes.append(
            f"the front rotor gives {a.motor_gains[0]:.3g}, the back {a.motor_gains[1]:.3g} times its "
            "command (linearised at the twin rotors' trim)"
        )
    if a.thrust_curve:  # the voltage→thrust map, by its slope at the trim command
        k = a.slope(a.command_for(F0))
        B = B * k
        notes.append(f"the rotors' voltage→thrust map is taken by its slope at the trim command ({k:.3g} N/N)")
    if a.rotor_tau_s > 0:  # each motor's thrust lags its command: F = u/(τ s + 1), in (c, d) too
        tau = a.rotor_tau_s
        A = np.block([[A, B], [np.zeros((2, 6)), -np.eye(2) / tau]])
        B = np.vstack([np.zeros((6, 2)), np.eye(2) / tau])
        C = np.hstack([C, np.zeros((6, 2))])
        names += ["rotor lag of the collective thrust", "rotor lag of the differential thrust"]
    if s.rate_filter_s > 0:  # the rate the controller reads: ẏ/(τf s + 1)
        tf, n = s.rate_filter_s, A.shape[0]
        A = np.block([[A, np.zeros((n, 3))], [np.eye(n)[3:6] / tf, -np.eye(3) / tf]])
        travel_states.append(n)  # the filter of the travel rate
        B = np.vstack([B, np.zeros((3, 2))])
        C = np.vstack([np.hstack([np.eye(3), np.zeros((3, n))]), np.hstack([np.zeros((3, n)), np.eye(3)])])
        names += [f"sensor's {axis}-rate filter" for axis in ("travel", "elevation", "pitch")]
    if a.dead_zone_N > 0 or any(s.counts_per_rev):
        notes.append(
            "the bench's dead zone and encoder steps are left out (not linear); its rotor lag and rate filter are in"
        )
    return A, B, C, rig, F0, notes, travel_states, names


def _origins(A: np.ndarray, poles: np.ndarray, names) -> tuple:
    """The state each closed-loop pole belongs to, by its participation factors
    |v_k w_k| (right times left eigenvector, unit-free: a state's scale does not
    matter): the name of the state with 60 % of it or more, "" for a pole of several."""
    if len(names) != A.shape[0]:
        return ("",) * len(poles)
    values, V = np.linalg.eig(A)
    if not np.all(np.isfinite(V)) or np.linalg.cond(V) > 1e10:  # a defective matrix: no clean split
        return ("",) * len(poles)
    P = np.abs(V * np.linalg.inv(V).T)
    P = P / P.sum(axis=0, keepdims=True)
    free = np.ones(len(values), dtype=bool)
    out = []
    for p in poles:  # each pole to the nearest eigenvalue not yet taken (a pole may be repeated)
        i = int(np.argmin(np.where(free, np.abs(values - p), np.inf)))
        free[i] = False
        k = int(np.argmax(P[:, i]))
        out.append(names[k] if P[k, i] >= 0.6 else "")
    return tuple(out)


def analyze(
    test, controller="flc", *, plant=None, w_lo: float = 1e-3, w_hi: float = 1e3, n_freq: int = 600
) -> LoopAnalysis:
    """Poles, margins and Bode data of ``controller`` flying ``test`` near its operating point.

    Parameters
    ----------
    test : StudioTest or str
    controller : ControllerConfig or str
        A config or a kind ("flc", "pid,pd", …). Students' own classes have no linear model.
    plant : str or Plant, optional
        "paper" or "bench" (default the test's).
    w_lo, w_hi, n_freq : the Bode grid [rad/s].
    """
    from .run import controller_of, travel_kind_for

    test = get_test(test) if isinstance(test, str) else test
    if plant is not None:
        test = replace(test, plant=bench_plant(plant))
    config = controller_of(controller)
    if not isinstance(config, ControllerConfig):
        raise ValueError(
            "linear analysis needs a built-in controller kind (flc, flc-linear, pid, pd, pid2dof, lqr, "
            "manual); a class of your own has no linear model here"
        )
    if test.travel and config.travel == "off":
        config = replace(config, travel=travel_kind_for(config))
    e_deg, p_deg = operating_point(test)
    e_op, p_op = math.radians(e_deg), math.radians(p_deg)
    A, Bv, Cm, rig, F0, notes, travel_states, names = _plant(test, test.plant, e_op, p_op)
    ctrl = build_controller(rig, config, saturation=test.saturation)
    K = _lqr_block(ctrl, rig, e_op) if isinstance(ctrl, LQRController) else _helicopter_block(ctrl, rig, e_op)
    # Without a travel loop the travel angle feeds nothing back (no stiffness, and its rate
    # enters only quadratically): drop λ and λ̇, so the poles are those of the loops.
    travel_loop = config.travel != "off"
    n_p = A.shape[0]
    keep = [i for i in range(n_p) if travel_loop or i not in travel_states]
    A, Bv, Cm = A[np.ix_(keep, keep)], Bv[keep], Cm[:, keep]
    names = [names[i] for i in keep] + list(K.names)
    n_p, n_c = A.shape[0], K.A.shape[0]
    Kr, Kx = K.B[:, :3], K.B[:, 3:] @ Cm
    Dr, Dx = K.D[:, :3], K.D[:, 3:] @ Cm
    # closed loop, state (xp, xc), input r (3)
    Acl = np.block([[A + Bv @ Dx, Bv @ K.C], [Kx, K.A]])
    Bcl = np.vstack([Bv @ Dr, Kr])
    poles = np.linalg.eigvals(Acl)
    origins = _origins(Acl, poles, names)
    w = np.logspace(math.log10(w_lo), math.log10(w_hi), n_freq)
    loops, bode, loop_tf, closed_tf = {}, {}, {}, {}
    out_row = {name: keep.index(idx) for name, idx in (("elevation", 1), ("pitch", 2))}
    for j, name in enumerate(LOOPS):
        o = 1 - j
        # the loop broken at input j: the other channel closed, the controller's j output returned
        Aol = np.block([[A + np.outer(Bv[:, o], Dx[o]), np.outer(Bv[:, o], K.C[o])], [Kx, K.A]])
        Bol = np.concatenate([Bv[:, j], np.zeros(n_c)])[:, None]
        Col = -np.concatenate([Dx[j], K.C[j]])[None, :]
        num, den = signal.ss2tf(Aol, Bol, Col, np.zeros((1, 1)))
        loop_tf[name] = (_trim(num[0]), _trim(den))
        loops[name] = margins(*loop_tf[name], w_lo=w_lo, w_hi=w_hi)
        r_in = 2 if name == "pitch" and not travel_loop else 1 if name == "elevation" else None
        Ccl = np.zeros((1, n_p + n_c))
        Ccl[0, out_row[name]] = 1.0
        if r_in is not None:
            cn, cd = signal.ss2tf(Acl, Bcl[:, r_in : r_in + 1], Ccl, np.zeros((1, 1)))
            closed_tf[name] = (_trim(cn[0]), _trim(cd))
            T = _tf_eval(cn[0], cd, w)
        else:  # under travel control the pitch setpoint is the travel loop's: no r -> θ path
            T = np.full(w.shape, np.nan + 0j)
        bode[name] = (w, _tf_eval(*loop_tf[name], w), T)
    if travel_loop:  # the travel setpoint -> travel angle, through the cascade (or the LQR)
        Ccl = np.zeros((1, n_p + n_c))
        Ccl[0, keep.index(0)] = 1.0
        cn, cd = signal.ss2tf(Acl, Bcl[:, :1], Ccl, np.zeros((1, 1)))
        closed_tf["travel"] = (_trim(cn[0]), _trim(cd))
    notes += _validity_notes(test, config, ctrl, F0, e_deg)
    return LoopAnalysis(
        test.name,
        _kind_label(config),
        test.plant.name,
        e_deg,
        p_deg,
        F0,
        poles,
        loops,
        bode,
        loop_tf,
        closed_tf,
        notes,
        origins,
    )


def _kind_label(config: ControllerConfig) -> str:
    kinds = config.elevation if config.elevation == config.pitch else f"{config.elevation},{config.pitch}"
    twin = " (its linear twin)" if "flc" in (config.elevation, config.pitch) else ""
    return kinds + twin + (f" + travel {config.travel}" if config.travel != "off" else "")


def _validity_notes(test, config, ctrl, F0, e_deg) -> list[str]:
    sat = test.saturation
    notes = []
    if sat.enabled:
        notes.append(
            f"linear while both motors stay in [{sat.f_min:g}, {sat.f_max:g}] N: each may move "
            f"{F0 - sat.f_min:.3g} N down and {sat.f_max - F0:.3g} N up from the trim {F0:.3g} N"
        )
    steps = [abs(c.to_deg - test.start_deg()[1]) for c in test.changes if c.axis == "elevation"][:1]
    for name in ("elevation", "pitch"):
        axis = getattr(ctrl, name, None)
        if isinstance(axis, FuzzyAxis) and not isinstance(axis.rulebase, LinearSurface):
            e_ok, de_ok = twin_validity(axis)
            extra = ""
            if name == "elevation" and steps:
                x = min(1.0, axis.ke * math.radians(steps[0]))
                twin = LinearSurface(axis.rulebase)
                ratio = float(axis.rulebase.evaluate(x, 0.0)) / (twin.a * x) if x > 0 else 1.0
                extra = (
                    f"; the test's first {steps[0]:g}° step is "
                    + ("inside" if steps[0] <= math.degrees(e_ok) else "beyond")
                    + f" it: there the rules give {ratio:.2f} of the twin's output"
                )
            dev, angle = twin_departure(axis.rulebase)
            notes.append(
                f"{name} FLC = its linear twin within 10 % for |e| <= {math.degrees(e_ok):.3g}° and "
                f"|de/dt| <= {math.degrees(de_ok):.3g}°/s, each alone (inputs clipped at |e| = "
                f"{math.degrees(1 / axis.ke):.3g}°){extra}"
            )
            notes.append(
                f"{name} FLC near zero: with both inputs moving the rules differ from the twin by up to "
                f"{100 * dev:.0f} % of its output (normalised inputs at {angle:.0f}° from the error axis), "
                "however small they are: there the twin is a first guess, not a model"
            )
    notes.append(
        f"sampling every {config.period * 1000:g} ms adds about ω·{config.period / 2 * 1000:g} ms of phase "
        "lag (not in the margins)"
    )
    return notes
