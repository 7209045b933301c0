"""Fault diagnosis (issue 27): a health monitor on the nonlinear model, fed by what a rig logs.

The monitor sees only what the rig records: the encoder readings (quantised, every
controller sample), the rates the bench estimates from them (difference of two readings
over the sample, through ``rate_filter_s``' low-pass) and the *commanded* thrusts
(``u_cmd``; the applied thrust is not measured on a real rig). The known parts of the rig
between command and thrust -- saturation to [0, Fmax], the dead zone, the first-order
rotor lag (``model.bench.Actuators``) -- are modelled exactly (``thrust_model``). So it
runs on the bench plant's log (``fly`` makes one, ``RigLog``) and on a logged run's CSV
(``read_log``; ``uotcs diagnose RUN.csv``).

The residual: a generalized-momentum observer
---------------------------------------------

With p = D(q) q̇ the Euler-Lagrange model gives ṗ = τ + C(q, q̇)ᵀ q̇ − g(q) − F_v q̇ + d,
where d is whatever torque the model does not know (a fault, a push). The observer

    r(t) = K [ p(t) − p(0) − ∫₀ᵗ (τ + Cᵀq̇ − g − F_v q̇ + r) ds ],   τ = B(q) F(u_cmd)

has ṙ = K (d − r): r is d through a first-order low-pass, on each joint, in N m. Chosen over
parity equations on the encoder signals because

* it needs **no acceleration**: the encoders give angles, and their second difference is
  the quantisation step over dt² (15 rad/s² per count at 10 ms on elevation), while the
  faults to be seen move the rig by 1e-2 rad/s²; the momentum needs one difference, and
  the integral of the known torques none;
* it uses the **nonlinear model as it is** (``model.dynamics``: D, ∂D/∂q for Cᵀq̇ = ½ q̇ᵀ
  ∂D/∂q_i q̇ by complex step, g, B), at any angle and through manoeuvres, no linearisation;
* its output is a **joint torque**, so every fault is a direction the model computes (the
  columns of B(q) times the thrust, −λ̇ on travel, ∂(g − B F)/∂q_j for a bias) and both
  isolation and size are linear least squares in N m.

Parity checks on the encoder signals are used only for what the model cannot see: a
**jump** of a reading (its second difference beyond ``jump_counts`` counts, which no torque
of the rig can give in one sample) dates an abrupt bias, and is the only evidence of a
travel-encoder bias (gravity does not depend on the travel).

Discretely (``residuals``): p from the bench's own rate estimate, with D at the angle
filtered alike; the integrand at each sample interval's midpoint (mean rotor thrust over
the interval, exact for the lag), passed through the same rate filter and half-sample
average, so that both sides carry the same delay (otherwise every change of thrust
leaves a transient of its rate times the filter's delay); r_k = r_{k−1} + a (d̂_k − r_{k−1}), a = 1 − exp(−K dt), is the
integral form above differenced. The rate in Cᵀq̇ is smoothed (``QUADRATIC_RATE_TAU_S``):
the square of an encoder's count flicker does not average out. On exact angles (a
``simulate`` trajectory, 2 ms) the post-filtered residual of a fault-free run stays below
3e-8 N m in hover, steps and ramps, and below 1.5e-5 N m (1.1 σ of pitch, that smoothing's
lag) while the verification run descends at 14°/s turning at 7°/s; a torque pulse comes
back to 1e-5 of its size (tests/test_diagnosis.py).

The quantisation noise enters r as K s²D e/(s + K) (e the reading error: differentiated
twice), so r is post-filtered by two more lags: ``rf`` = d through K/(s + K) · 1/(T s + 1)²,
K = 2 /s, T = 0.3 s (``OBSERVER_GAIN``, ``POST_TAU_S``). On the bench plant with the study's
noise the fault-free rf has σ = 1.1e-4, 2.1e-4, 1.2e-5 N m (travel, elevation, pitch): a
front rotor losing 30 % in level flight is 8.5e-3 N m on elevation (40 σ) and 2.5e-3 on
pitch (210 σ); a 2° elevation-encoder bias 5.2e-3 N m (25 σ).

Detection, isolation, size, onset (``diagnose``)
------------------------------------------------

* **Thresholds** from the fault-free residual statistics (``calibrate``): an alarm when
  |rf_j| > h σ_j on any joint, h = 6, outside the first ``WARMUP_S`` and the samples near a
  mechanical stop (its force is not modelled). The fault-free rf is close to Gaussian (its
  upcrossings of 3 σ and 4 σ match Rice's formula, benchmarks/bench_diagnosis.py), so the
  design is Rice's rate 2 Σ_j ν0_j exp(−h²/2) with the measured ν0 ≈ 3.5 /s per joint:
  **about 1e-3 alarms per hour** at 6 σ (one per ~900 h of flight), before the isolation's
  checks below reject most of what passes it. Measured: no fault reported in 20 fault-free
  runs nor in a soak of 107 more (1.0 h monitored in all), no upcrossing of 5 σ outside
  the pushes (Rice: 0.3 expected).
* **Isolation**: over the event (from where the residual left 2 σ, and up to
  ``ONSET_SEARCH_S`` before, to ``FIT_S`` after the alarm) each hypothesis' torque, switched
  on at an onset searched over the event and passed through the same filters, is fitted to
  rf by weighted least squares (weights 1/σ_j); the best one must explain ``EXPLAINED_MIN``
  of the event's weighted residual (or leave no more than ``NOISE_LEFT`` times the noise)
  and give a physical size (a loss, not a gain; a bearing that brakes). The hypotheses:
  the front or back rotor gives less than commanded (direction −B(q)[:, i] F_i: elevation
  and pitch with the ratio Laf : ∓Lh, the two rotors opposite in pitch; a step and a ramp
  of loss, a fade), extra travel friction (−λ̇ on travel), an elevation or pitch encoder
  bias (the model evaluated at the wrong angle: ∂(g − B F)/∂q_j, gravity's slope at the
  held angle), and a stuck encoder (only if that reading did not change over the event:
  the residual is then minus the model's torque on that joint -- the model says the rig
  moves, the encoder says it does not). A fault must persist: at the end of the window the
  residual projected on it is at least half its peak, and a rotor's loss or a bias still
  there at the end of the log; an event that fails is a transient (a push:
  ``Report.disturbances``), not a fault.
* **Size**: least squares of rf on the fault's direction: a rotor's loss [%] sample by
  sample, reported as its median over the log's last ``FINAL_S`` (a fade still growing
  there: extrapolated by the filters' lag); friction [N m s/rad] and bias [deg] over
  everything after the onset (a bias by gravity: 4 times closer than its jump, which
  ``Fault.jump`` keeps); a stuck encoder: the angle it holds [deg].
* **Onset**: the step (or, for a fade, the ramp) through the filters that fits the event
  best, searched from 1.5 s before the residual left the noise to the first sample past
  the threshold: the observer's lag undone by the model of its own filters. A bias with a
  jump: the jump's sample (a smaller jump of the size gravity found dates it too). A stuck
  encoder: the last change of its reading.

Limits (by design; docs/diagnosis.md): at a held angle an encoder bias and a constant
torque on that joint (a wrong counterweight, a changed mass) are the same to any model --
the jump tells an abrupt bias, and a bias found by gravity alone says so on the CLI; a
stuck encoder is seen only once the model expects motion (the rig is commanded to move),
a bearing only while its joint turns; one fault at a time (a later one is looked for after
the first's share is taken out; after a stuck encoder the state is unknown and the monitor
stops); the thresholds are the bench's (4096-count encoders): coarser encoders need
``calibrate`` again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.signal import lfilter

from ..model import dynamics as dyn
from ..model.bench import Actuators, Sensors, plant as bench_plant
from ..model.limits import LAB_STOPS, Stops
from ..model.params import Params
from ..signals import AXES, DEFAULT_FMAX

__all__ = [
    "RigLog",
    "SensorNoise",
    "fly",
    "rig_log",
    "read_log",
    "trajectory_log",
    "Model",
    "thrust_model",
    "residuals",
    "Residuals",
    "ObserverState",
    "Thresholds",
    "Fault",
    "Report",
    "Hypothesis",
    "HYPOTHESES",
    "diagnose",
    "detect_jumps",
    "signature",
    "calibrate",
    "NoiseStats",
    "expected_faults",
    "score",
    "OBSERVER_GAIN",
    "POST_TAU_S",
]


# ---------------------------------------------------------------------------- what the rig logs
@dataclass(frozen=True)
class RigLog:
    """What a rig records, one row per controller sample: ``t`` (n,) [s], ``q`` (n, 3) the
    encoder readings [rad], ``u_cmd`` (n, 2) the commanded thrusts [N]."""

    t: np.ndarray
    q: np.ndarray
    u_cmd: np.ndarray
    ref: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def to_csv(self, path, f_max: float = DEFAULT_FMAX, rate_filter_s: float = 0.01):
        """Write the log as a run's CSV (``CSV_COLUMNS``): the angles as the encoders read
        them, the rates as the bench estimates them (``rate_filter_s``), Ff_N/Fb_N the
        commands as sent (clipped to [0, ``f_max``]: a rig does not measure its thrust)."""
        from pathlib import Path

        from ..simulation import csv_text
        from ..signals import CSV_COLUMNS

        dt = float(self.t[1] - self.t[0])
        raw = np.zeros_like(self.q)
        raw[1:] = np.diff(self.q, axis=0) / dt
        rate = _lowpass(raw, dt / (rate_filter_s + dt) if rate_filter_s > 0 else 1.0)
        ref = self.ref if self.ref is not None else np.full_like(self.q, np.nan)
        sent = np.clip(self.u_cmd, 0.0, f_max)
        deg = np.degrees
        cols = {
            "t_s": self.t,
            "travel_deg": deg(self.q[:, 0]),
            "elevation_deg": deg(self.q[:, 1]),
            "pitch_deg": deg(self.q[:, 2]),
            "travel_ref_deg": deg(ref[:, 0]),
            "elevation_ref_deg": deg(ref[:, 1]),
            "pitch_ref_deg": deg(ref[:, 2]),
            "Ff_N": sent[:, 0],
            "Fb_N": sent[:, 1],
            "travel_rate_deg_s": deg(rate[:, 0]),
            "elevation_rate_deg_s": deg(rate[:, 1]),
            "pitch_rate_deg_s": deg(rate[:, 2]),
            "Ff_cmd_N": self.u_cmd[:, 0],
            "Fb_cmd_N": self.u_cmd[:, 1],
        }
        path = Path(path)
        path.write_text(csv_text({c: cols[c] for c in CSV_COLUMNS}), encoding="utf-8")
        return path


class SensorNoise:
    """Angle noise before the encoders: white Gaussian, ``sigma`` [rad] per axis (3,), one
    draw per controller sample ``k = round(t / period)``, the same for every call at that
    time (a run and its log see the same noise). Wraps a fault hook (or none)."""

    def __init__(self, sigma, period: float, duration: float, seed: int = 0, inner=None):
        self.sigma = np.asarray(sigma, dtype=float).reshape(3)
        self.period, self.inner = float(period), inner
        n = int(round(duration / period)) + 2
        self._table = np.random.default_rng(seed).standard_normal((n, 3)) * self.sigma

    def reset(self):
        if self.inner is not None and hasattr(self.inner, "reset"):
            self.inner.reset()

    def measure(self, t, x):
        k = min(int(round(t / self.period)), len(self._table) - 1)
        x = np.array(x, dtype=float)
        x[:3] += self._table[k]
        return x if self.inner is None else self.inner.measure(t, x)

    def thrust(self, t, u):
        return u if self.inner is None else self.inner.thrust(t, u)

    def friction(self, t, fr):
        return fr if self.inner is None else self.inner.friction(t, fr)


def fly(
    test,
    controller="flc",
    *,
    plant="bench",
    noise_counts: float = 0.5,
    seed: int = 0,
    params: Params | None = None,
    duration: float | None = None,
):
    """Fly a studio test as ``studio_run.run_test`` does, with angle noise of ``noise_counts``
    encoder counts (standard deviation, before the encoders; 0.05° for an exact encoder)
    in the loop, for ``duration`` [s] (default the test's); returns the trajectory (the
    true state) and the rig's log (what its encoders read, and the commands)."""
    from ..simulation import simulate
    from .studio.run import _sampled, build_for
    from .studio.tests import get_test

    test = get_test(test) if isinstance(test, str) else test
    if params is not None:
        test = replace(test, params=params)
    if plant is not None:
        test = replace(test, plant=bench_plant(plant))
    design, built = build_for(test, controller)
    rig, F0 = test.rig(), test.initial_thrust()
    T = test.duration_s if duration is None else float(duration)
    sensors = test.plant.sensors
    hook = _noise_hook(test, built.period, T, noise_counts, seed)
    traj = simulate(
        rig,
        test.x0(),
        T,
        controller=built,
        reference=_sampled(test, built.period, T),
        saturation=test.saturation,
        friction=test.total_friction(),
        stops=test.stops,
        actuators=test.plant.actuators,
        sensors=sensors,
        rotor_start=(F0, F0),
        disturbance=test.disturbance(),
        fault=hook,
    )
    traj.meta.update(test=test.name)
    return traj, rig_log(traj, sensors, _noise_hook(test, built.period, T, noise_counts, seed))


def _noise_hook(test, period, T, noise_counts, seed):
    faults = test.fault_hook()
    if not noise_counts:
        return faults
    counts = np.array(test.plant.sensors.counts_per_rev, dtype=float)
    step = np.where(counts > 0, 2 * np.pi / np.where(counts > 0, counts, 1.0), math.radians(0.05))
    return SensorNoise(noise_counts * step, period, T, seed, faults)


def rig_log(traj, sensors: Sensors, hook=None) -> RigLog:
    """The readings a run's controller saw, at its samples: ``hook.measure`` (faults, noise;
    a fresh hook, as the run's was) then the encoders (``sensors``)."""
    period = float(traj.meta["period"])
    every = int(round(period / float(traj.meta["dt"])))
    idx = np.arange(0, len(traj.t) - 1, every)
    state = sensors.start()
    if hook is not None and hasattr(hook, "reset"):
        hook.reset()
    q = np.empty((len(idx), 3))
    for n, i in enumerate(idx):
        seen = traj.x[i].copy() if hook is None else np.asarray(hook.measure(traj.t[i], traj.x[i].copy()))
        q[n] = state.measure(seen, period)[:3]
    return RigLog(
        traj.t[idx].copy(),
        q,
        traj.u_cmd[idx].copy(),
        traj.ref[idx].copy(),
        {"period": period, "test": traj.meta.get("test")},
    )


# ---------------------------------------------------------------------------- the residual generator
def _lowpass(x, a, y0=None):
    """y_k = y_{k-1} + a (x_k - y_{k-1}) along the samples (axis -2); y_{-1} = ``y0`` (default 0)."""
    if y0 is None:
        return lfilter([a], [1.0, -(1.0 - a)], x, axis=-2)
    zi = (1.0 - a) * np.asarray(y0, dtype=float)[..., None, :]
    return lfilter([a], [1.0, -(1.0 - a)], x, axis=-2, zi=zi)[0]


def _ddq(params, q, j, h=1e-20):
    """Complex-step derivatives of D(q) with respect to q_j: (..., 3, 3)."""
    qc = q.astype(complex)
    qc[..., j] += 1j * h
    return dyn.mass_matrix(params, qc).imag / h


@dataclass(frozen=True)
class Model:
    """What the monitor knows of the rig: parameters, rotors (saturation, dead zone, lag),
    the rate estimate's filter, the nominal friction and the stops."""

    params: Params = field(default_factory=Params)
    actuators: Actuators = field(default_factory=lambda: bench_plant("bench").actuators)
    rate_filter_s: float = 0.01
    f_max: float = DEFAULT_FMAX
    friction: tuple = (0.0, 0.0, 0.0)
    stops: Stops | None = LAB_STOPS

    @classmethod
    def of(cls, params=None, plant="bench", f_max=DEFAULT_FMAX, friction=None, stops=LAB_STOPS):
        p = bench_plant(plant)
        fr = p.friction if friction is None else tuple(float(v) for v in friction)
        return cls(params or Params(), p.actuators, p.sensors.rate_filter_s, f_max, fr, stops)

    @classmethod
    def of_test(cls, test, plant=None):
        """The rig of a studio test (its parameters, balance, saturation, friction and
        stops; ``plant`` replaces its actuators and sensors)."""
        from .studio.tests import get_test

        test = get_test(test) if isinstance(test, str) else test
        p = test.plant if plant is None else bench_plant(plant)
        f_max = test.saturation.f_max if test.saturation.enabled else math.inf
        fr = tuple(float(v) for v in np.asarray(test.friction, dtype=float) + np.asarray(p.friction, dtype=float))
        return cls(test.rig(), p.actuators, p.sensors.rate_filter_s, f_max, fr, test.stops)


def thrust_model(model: Model, u_cmd, dt: float, start=None):
    """The rotors' mean thrust over each sample interval [N] (..., n, 2): the command held
    over the interval, saturated, through the dead zone and the first-order lag (exact)."""
    return _thrust_over(model, u_cmd, dt, start)[0]


def _thrust_over(model: Model, u_cmd, dt: float, start=None):
    """``thrust_model``'s mean thrust, and the rotors' thrust at the start of the interval
    after the last (..., 1, 2): where a log continued later picks up (``start`` there)."""
    target = model.actuators.target(np.clip(u_cmd, 0.0, model.f_max))
    tau = model.actuators.rotor_tau_s
    if tau == 0.0:
        return target, target[..., -1:, :]
    A = math.exp(-dt / tau)
    c = tau / dt * (1.0 - A)
    shape = target[..., :1, :].shape
    F0 = target[..., :1, :] if start is None else np.broadcast_to(np.asarray(start, dtype=float), shape)
    # the thrust at the start of each interval: F_{k+1} = A F_k + (1 - A) target_k
    after, _ = lfilter([1.0 - A], [1.0, -A], target, axis=-2, zi=A * F0)
    Fstart = np.concatenate([np.broadcast_to(F0, shape), after[..., :-1, :]], axis=-2)
    return target + (Fstart - target) * c, after[..., -1:, :]


#: The residual's filters: the observer gain K [1/s] and the post-filter (two first-order
#: lags of POST_TAU_S each) that takes the quantisation noise out.
OBSERVER_GAIN = 2.0
POST_TAU_S = 0.3
#: The rate in the observer's quadratic (Coriolis) term is smoothed this much [s].
QUADRATIC_RATE_TAU_S = 0.03


@dataclass
class Residuals:
    """The observer's output on a log: ``r`` (n, 3) the generalized-momentum residual
    [N m] (travel, elevation, pitch), ``rf`` the same through the post-filter; the
    signals at the sample intervals that the fault signatures are built from."""

    t: np.ndarray
    dt: float
    r: np.ndarray
    rf: np.ndarray
    q: np.ndarray  # readings [rad]
    rate: np.ndarray  # the bench's rate estimate [rad/s]
    qm: np.ndarray  # interval midpoints [rad] (row k: the interval k-1 -> k)
    qd: np.ndarray  # interval mean rates [rad/s]
    thrust: np.ndarray  # modelled mean thrust over the interval [N]
    model: "Model" = None
    gains: tuple = (OBSERVER_GAIN, POST_TAU_S)
    B: np.ndarray = None  # thrust matrix at the midpoints (n, 3, 2) [m]
    beta: np.ndarray = None  # the model's torque tau + C^T qd - g - friction qd (n, 3) [N m]
    state: "ObserverState" = None  # where the observer stands after the last row (to go on)

    def filtered(self, torque, observer_only: bool = False) -> np.ndarray:
        """A joint torque at the intervals (n, 3) [N m] as it shows in ``rf`` (through the
        same filters), or in ``r`` with ``observer_only``."""
        return _filters(self, torque, observer_only)


def _alphas(res_dt, model, gains):
    K, Tp = gains
    aL = res_dt / (model.rate_filter_s + res_dt) if model.rate_filter_s > 0 else 1.0
    return aL, 1.0 - math.exp(-K * res_dt), 1.0 - math.exp(-res_dt / Tp)


def _filters(res, torque, observer_only=False):
    """d -> r: the half-sample average, the rate filter L, the observer K/(s+K); then the
    post-filter (unless ``observer_only``)."""
    aL, aK, aP = _alphas(res.dt, res.model, res.gains)
    d = np.array(torque, dtype=float)
    avg = d.copy()
    avg[..., 1:, :] = 0.5 * (d[..., 1:, :] + d[..., :-1, :])
    r = _lowpass(_lowpass(avg, aL), aK)
    return r if observer_only else _lowpass(_lowpass(r, aP), aP)


def resting_thrust(params, q0) -> np.ndarray:
    """The rotors' thrust at the log's start (..., 1, 2) [N]: what holds the rig at rest
    at its first reading (0 where the counterweight holds it, e.g. at rest at -30 deg or
    on the lower stop); a log does not record the rotors' own state."""
    q0 = np.asarray(q0, dtype=float)
    lever = dyn.thrust_matrix(params, q0)[..., 1, :].sum(-1)
    F = np.maximum(0.0, dyn.gravity(params, q0)[..., 1] / np.where(np.abs(lever) > 1e-12, lever, np.inf))
    return np.repeat(F[..., None, None], 2, axis=-1)


@dataclass(frozen=True)
class ObserverState:
    """Where the observer stands after a log's last row: what ``residuals(..., state=)``
    needs to continue it on the rows that follow, as if the log had been one (bit for bit:
    the same recursions from the same numbers). Each field (..., 3) or (..., 2) [SI]."""

    dt: float
    q: np.ndarray  # the last reading
    fstart: np.ndarray  # the rotors' thrust at the next interval's start (..., 1, 2)
    thrust: np.ndarray  # the last interval's mean thrust
    rate: np.ndarray  # the filters' last outputs: the bench's rate estimate ...
    smooth: np.ndarray  # ... the quadratic term's smoothed rate, the momentum's angle,
    angle: np.ndarray
    momentum: np.ndarray  # ... the momentum, the integrand and its filtered half-sample average,
    beta: np.ndarray
    beta_f: np.ndarray
    r: np.ndarray  # ... the residual and its two post-filter lags
    post: np.ndarray
    rf: np.ndarray
    rows: int  # rows seen so far


def _prev(state, name, first):
    return first if state is None else getattr(state, name)[..., None, :]


def residuals(
    model: Model,
    t,
    q,
    u_cmd,
    gains=(OBSERVER_GAIN, POST_TAU_S),
    rotor_start=None,
    jumps=(),
    state: ObserverState | None = None,
) -> Residuals:
    """The generalized-momentum observer on a log (module docstring), array-native: ``q``
    (..., n, 3) readings [rad], ``u_cmd`` (..., n, 2) commands [N], ``t`` (n,) evenly spaced.
    ``jumps`` [(axis, sample, size [rad])] (one log): encoder jumps left out of the rates.
    ``state``: the ``.state`` of the residuals of the rows before these (a log that goes on;
    ``t`` may then be a single row): the result is that of the whole log's rows here."""
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    u_cmd = np.asarray(u_cmd, dtype=float)
    first = state is None
    dt = float(t[1] - t[0]) if first else state.dt
    p = model.params
    aL, aK, aP = _alphas(dt, model, gains)
    # Each recursion continues from the row before this log's first (at a log's start:
    # that first row itself, so differences are 0 and averages the row).
    qx = np.concatenate([_prev(state, "q", q[..., :1, :]), q], axis=-2)
    raw = np.diff(qx, axis=-2) / dt
    for j, k, size in jumps:  # a jump of the reading is no motion
        raw[..., k, j] -= size / dt
    rate = _lowpass(raw, aL, None if first else state.rate)  # the bench's estimate (starts at rest)
    qm = 0.5 * (qx[..., 1:, :] + qx[..., :-1, :])
    if first:
        start = resting_thrust(p, q[..., 0, :]) if rotor_start is None else rotor_start
    F, fstart = _thrust_over(model, u_cmd, dt, start if first else state.fstart)
    thrust = np.concatenate([_prev(state, "thrust", F[..., :1, :]), F[..., :-1, :]], axis=-2)
    # the integrand beta = tau + C^T qd - g - friction qd over each interval (midpoint values)
    B = dyn.thrust_matrix(p, qm)
    # the quadratic (Coriolis) term from a smoother rate: the square of the encoder's count
    # flicker would not average out (a bias of ~1e-3 N m on elevation at 20 deg)
    sm = _lowpass(raw, 1.0 - math.exp(-dt / QUADRATIC_RATE_TAU_S), None if first else state.smooth)
    dT = np.stack([0.5 * np.einsum("...i,...ij,...j->...", sm, _ddq(p, qm, j), sm) for j in range(3)], -1)
    beta = np.einsum("...ij,...j->...i", B, thrust) + dT - dyn.gravity(p, qm) - np.asarray(model.friction) * raw
    if first:
        beta[..., :1, :] = 0.0
    # the measured momentum: D at the same (filtered) angle as the filtered rate
    qL = _lowpass(qm, aL, q[..., 0, :] if first else state.angle)
    P = np.einsum("...ij,...j->...i", dyn.mass_matrix(p, qL), rate)
    Px = np.concatenate([_prev(state, "momentum", P[..., :1, :]), P], axis=-2)
    m = np.diff(Px, axis=-2) / dt
    res = Residuals(t, dt, None, None, q, rate, qm, raw, thrust, model, tuple(gains), B, beta)
    bx = np.concatenate([_prev(state, "beta", beta[..., :1, :]), beta], axis=-2)
    beta_f = _lowpass(0.5 * (bx[..., 1:, :] + bx[..., :-1, :]), aL, None if first else state.beta_f)
    dhat = m - beta_f
    if first:
        dhat[..., :1, :] = 0.0
    res.r = _lowpass(dhat, aK, None if first else state.r)
    post = _lowpass(res.r, aP, None if first else state.post)
    res.rf = _lowpass(post, aP, None if first else state.rf)
    last = lambda a: a[..., -1, :].copy()  # noqa: E731
    res.state = ObserverState(
        dt,
        last(q),
        fstart.copy(),
        last(F),
        last(rate),
        last(sm),
        last(qL),
        last(P),
        last(beta),
        last(beta_f),
        last(res.r),
        last(post),
        last(res.rf),
        q.shape[-2] + (0 if first else state.rows),
    )
    return res


# ---------------------------------------------------------------------------- detection, isolation, size
@dataclass(frozen=True)
class Thresholds:
    """The monitor's limits, from the fault-free residual statistics of the bench plant
    (``calibrate``): ``sigma`` (3,) [N m], the standard deviation of the post-filtered
    residual per joint; an alarm is ``|rf_j| > h * sigma_j``; an encoder jump is a second
    difference of more than ``jump_counts`` counts."""

    sigma: tuple = (1.09e-4, 2.14e-4, 1.18e-5)  # benchmarks/bench_diagnosis.py --calibrate
    h: float = 6.0
    h_low: float = 2.0
    jump_counts: float = 10.0
    counts_per_rev: tuple = (8192, 4096, 4096)


@dataclass(frozen=True)
class Fault:
    """One diagnosed fault: ``component`` and ``kind`` (e.g. "front rotor", "thrust loss"),
    the onset ``t_s`` [s], the ``size`` in ``unit``; ``alarm_s`` the first sample past the
    threshold, ``detected_s`` when it was isolated; ``explained`` the share of the event's
    residual the fault explains (0-1)."""

    component: str
    kind: str
    t_s: float
    size: float
    unit: str
    alarm_s: float
    detected_s: float
    explained: float = 1.0
    axis: int | None = None
    jump: float | None = None  # a bias: the jump of the reading at its onset, in ``unit``

    def line(self) -> str:
        return f"fault: {self.component} {self.kind} at {self.t_s:.2f} s, size {_fmt(self.size)} {self.unit}"


def _fmt(x: float) -> str:
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


WARMUP_S = 2.0  # no alarm before this: the filters settle, the rotors' start is unknown
STOP_MARGIN_DEG = 0.5  # a reading this close to a mechanical stop: the stop's force is not modelled
STOP_GATE_S = 2.0  # ... nor for this long after (the residual's filters forget the contact)
FIT_S = 2.0  # the hypotheses are fitted over this much of the event
FINAL_S = 2.0  # a rotor's loss is sized over the log's last FINAL_S
FADE_S = 2.0  # a loss that takes longer than this from 10 % to 90 % of its size is a fade
EXPLAINED_MIN = 0.8  # a hypothesis must explain this share of the event's residual (weighted) ...
NOISE_LEFT = 2.0  # ... or leave no more than this many times the noise's mean square
GLITCH_S = 1.0  # an encoder jump undone within this long is a glitch, not a bias
ONSET_SEARCH_S = 1.5  # a fault's onset is searched from this long before the residual left the noise
MAX_PERIOD_S = 0.02  # a log sampled more coarsely does not show the commands as they were sent


@dataclass(frozen=True)
class Hypothesis:
    name: str  # "front rotor thrust loss"
    component: str
    kind: str
    unit: str
    scale: float  # size unit per model unit (e.g. 100 for %)
    axis: int | None = None


HYPOTHESES = (
    Hypothesis("front", "front rotor", "thrust loss", "%", 100.0),
    Hypothesis("back", "back rotor", "thrust loss", "%", 100.0),
    Hypothesis("friction_travel", "travel bearing", "friction", "N m s/rad", 1.0, 0),
    *(Hypothesis(f"bias_{a}", f"{a} encoder", "bias", "deg", 180.0 / math.pi, j) for j, a in enumerate(AXES) if j),
    *(Hypothesis(f"stuck_{a}", f"{a} encoder", "stuck", "deg", 1.0, j) for j, a in enumerate(AXES)),
)


@dataclass
class Report:
    """What ``diagnose`` found: the faults (in time order), transient disturbances it
    saw and did not call faults (axis, time [s], peak residual [N m]), the residuals."""

    faults: list
    disturbances: list
    residuals: Residuals
    jumps: list
    valid: np.ndarray

    def lines(self) -> list[str]:
        return [f.line() for f in self.faults] or ["no fault detected"]


def _stop_valid(model: Model, t, q, dt):
    valid = t >= t[0] + WARMUP_S - 1e-9  # (a log that starts later: the lab's after a change)
    if model.stops is None:
        return valid
    lo, hi = model.stops.arrays()
    m = math.radians(STOP_MARGIN_DEG)
    near = np.any((q <= lo + m) | (q >= hi - m), axis=-1)
    if near.any():
        gate = int(round(STOP_GATE_S / dt))
        last = np.where(near, np.arange(len(t)), -(10**9))
        last = np.maximum.accumulate(last)
        valid &= np.arange(len(t)) - last > gate
    return valid


JUMP_FIT_S = 0.1  # the jump is sized by a smooth motion fitted over this much before and after
SMALL_JUMP_S = 3.0  # a bias the model found is dated by a smaller jump up to this long before its fitted onset ...
SMALL_JUMP_COUNTS = 4.0  # ... of at least this many counts


def _jump_size(y, k, dt) -> float:
    """The step at sample k of a reading y: least squares of y_i = a + D [i >= k] + b s + c s²
    (s = t_i - t_k: the rig's motion, smooth) over JUMP_FIT_S either side."""
    m = max(3, int(round(JUMP_FIT_S / dt)))
    i = np.arange(max(0, k - m), min(len(y), k + m))
    s = (i - k) * dt
    A = np.column_stack([np.ones_like(s), (i >= k).astype(float), s, s * s])
    coef, *_ = np.linalg.lstsq(A, y[i], rcond=None)
    return float(coef[1])


def _small_jump(y, dt, k_on, size, count):
    """[(sample, jump)] of the one step in reading y within SMALL_JUMP_S before k_on whose
    size is within 40 % of ``size`` (a bias of that size found by the model) and at least
    SMALL_JUMP_COUNTS counts: the bias's onset, when the parity check alone would not have
    called it (10 counts); [] if there is none."""
    k_lo = max(2, k_on - int(round(SMALL_JUMP_S / dt)))
    if k_on - k_lo < 2:
        return []
    d2 = y[k_lo : k_on + 1] - 2 * y[k_lo - 1 : k_on] + y[k_lo - 2 : k_on - 1]
    k = k_lo + int(np.argmax(np.sign(size) * d2))
    jump = _jump_size(y, k, dt)
    if abs(jump - size) <= 0.4 * abs(size) and abs(jump) >= SMALL_JUMP_COUNTS * count:
        return [(k, jump)]
    return []


def detect_jumps(model: Model, q, dt, thresholds: Thresholds):
    """Encoder jumps (a parity check on each encoder): a reading whose second difference
    is more than ``jump_counts`` counts, which no torque of the rig can give in one sample
    (1 rad/s² moves an encoder 1e-4 rad in 10 ms, a tenth of a count). Returns
    [(axis, sample, size [rad]), ...] without the jumps undone within ``GLITCH_S``."""
    counts = np.asarray(thresholds.counts_per_rev, dtype=float)
    step = np.where(counts > 0, 2 * np.pi / np.where(counts > 0, counts, 1.0), 1e-4)
    d2 = np.zeros_like(q)
    d2[2:] = q[2:] - 2 * q[1:-1] + q[:-2]
    lo, hi = model.stops.arrays() if model.stops is not None else (np.full(3, -np.inf), np.full(3, np.inf))
    m = math.radians(STOP_MARGIN_DEG)
    near = (q <= lo + m) | (q >= hi - m)
    found = []
    for j in range(3):
        ks = np.flatnonzero(
            (np.abs(d2[:, j]) > thresholds.jump_counts * step[j])
            & ~near[:, j]
            & ~np.roll(near[:, j], 1)
            & ~np.roll(near[:, j], 2)
        )
        last = -10
        for k in ks:
            if k == last + 1:  # the second difference after a jump is the jump undone
                continue
            last = k
            found.append([j, int(k), _jump_size(q[:, j], k, dt)])
    keep = []
    glitch = int(round(GLITCH_S / dt))
    for i, (j, k, size) in enumerate(found):
        undone = any(j2 == j and 0 < k2 - k <= glitch and abs(size + s2) < 0.3 * abs(size) for j2, k2, s2 in found)
        redone = any(j2 == j and 0 < k - k2 <= glitch and abs(size + s2) < 0.3 * abs(size) for j2, k2, s2 in found)
        if not (undone or redone):
            keep.append((j, k, size))
    return keep


def signature(res: Residuals, hyp: Hypothesis) -> np.ndarray:
    """The torque (n, 3) [N m] a fault of unit size (in model units: a loss fraction of 1,
    1 N m s/rad, 1 rad of bias, a stuck encoder) adds to the residual, before the filters."""
    n = len(res.t)
    d = np.zeros((n, 3))
    if hyp.name in ("front", "back"):
        i = 0 if hyp.name == "front" else 1
        return -res.B[:, :, i] * res.thrust[:, i : i + 1]
    j = hyp.axis
    if hyp.kind == "friction":
        d[:, j] = -res.qd[:, j]
        return d
    if hyp.kind == "bias":  # the readings are q + b: the model's torque is off by -b dbeta/dq_j
        p, qm, F = res.model.params, res.qm, res.thrust
        h = 1e-20
        qc = qm.astype(complex)
        qc[:, j] += 1j * h
        dg = dyn.gravity(p, qc).imag / h
        dB = dyn.thrust_matrix(p, qc).imag / h
        return dg - np.einsum("kij,kj->ki", dB, F)
    # stuck: the encoder shows no motion, so the momentum it measures on axis j does not
    # change: the residual is minus the model's torque on that joint
    d[:, j] = -res.beta[:, j]
    return d


def _fit(rf, S, w, W, tv=None):
    """Weighted least squares of rf[w] on the filtered signature(s); returns (theta, J)."""
    cols = [S[w]] + ([S[w] * tv[w, None]] if tv is not None else [])
    A = np.stack([c.reshape(-1) * np.tile(W, len(c)) for c in cols], axis=1)
    y = (rf[w] * W).reshape(-1)
    theta, *_ = np.linalg.lstsq(A, y, rcond=None)
    J = float(np.sum((y - A @ theta) ** 2))
    return theta, J


def _step_time(res: Residuals, level: float) -> float:
    """How long the residual's filters take to reach ``level`` (0-1) of a step [s]."""
    n = int(round(10.0 / res.dt))
    stepped = _filters(replace(res, t=np.arange(n) * res.dt), np.ones((n, 3)))[:, 0]
    k = int(np.searchsorted(stepped, min(max(level, 0.0), 0.999)))
    return k * res.dt


def _onset_fit(res, d, rf, W, k_lo, k_hi, k_end, shapes=("step",), stride=1, mask=None):
    """The onset sample k0 in [k_lo, k_hi] (every ``stride``-th) whose fault -- the torque
    ``d`` per unit size switched on at k0 as a "step" and/or growing from it as a "ramp"
    [per s] -- best fits rf over [k_lo, k_end) after the filters (weights W; samples outside
    ``mask`` left out): (k0, sizes per shape, J)."""
    a = max(0, k_lo - 1)
    seg = slice(a, k_end)
    tt = res.t[seg]
    sub = replace(res, t=tt)
    keep = np.ones(k_end - k_lo, dtype=bool) if mask is None else mask[k_lo:k_end]
    y = ((rf[seg] * W)[k_lo - a :])[keep].reshape(-1)
    best = None
    for k0 in list(range(k_lo, k_hi + 1, stride)) + ([k_hi] if (k_hi - k_lo) % stride else []):
        cols = []
        for shape in shapes:
            f = (tt >= res.t[k0] - 1e-9).astype(float) if shape == "step" else np.maximum(0.0, tt - res.t[k0])
            cols.append(((_filters(sub, d[seg] * f[:, None]) * W)[k_lo - a :])[keep].reshape(-1))
        A = np.stack(cols, axis=1)
        if not np.any(A):
            continue
        size, *_ = np.linalg.lstsq(A, y, rcond=None)
        J = float(np.sum((y - A @ size) ** 2))
        if best is None or J < best[2] - 1e-12:
            best = (k0, size, J)
    return best


def diagnose(
    log: RigLog,
    model: Model,
    thresholds: Thresholds | None = None,
    gains=(OBSERVER_GAIN, POST_TAU_S),
    max_faults: int = 3,
) -> Report:
    """Detect, isolate and size faults in a log (module docstring)."""
    th = thresholds or Thresholds()
    t, q, u = np.asarray(log.t, float), np.asarray(log.q, float), np.asarray(log.u_cmd, float)
    dt = float(t[1] - t[0])
    jumps = detect_jumps(model, q, dt, th)
    res = residuals(model, t, q, u, gains, jumps=jumps)
    valid = _stop_valid(model, t, q, dt)
    W = 1.0 / np.asarray(th.sigma, dtype=float)
    rf = res.rf.copy()
    faults, disturbances = [], []
    n = len(t)
    nfit, nback, coarse = int(round(FIT_S / dt)), int(round(ONSET_SEARCH_S / dt)), max(1, int(round(0.05 / dt)))
    raw_sigs = {h.name: signature(res, h) for h in HYPOTHESES}
    sigs = {name: res.filtered(d) for name, d in raw_sigs.items()}
    counts = np.asarray(th.counts_per_rev, dtype=float)
    count_step = np.where(counts > 0, 2 * np.pi / np.where(counts > 0, counts, 1.0), 1e-4)
    k0 = 0
    while len(faults) < max_faults:
        z = np.abs(rf) * W
        alarm = valid & (z.max(axis=1) > th.h)
        alarm[:k0] = False
        if not alarm.any():
            break
        ka = int(np.argmax(alarm))
        # the event starts where the residual last was within the noise
        quiet = np.flatnonzero((z[:ka].max(axis=1) < th.h_low) | ~valid[:ka])
        ko = max(int(quiet[-1]) + 1 if quiet.size else 0, k0)
        kend = min(n, ka + nfit)
        k_lo = max(k0, ko - nback)
        w = np.zeros(n, dtype=bool)
        w[k_lo:kend] = True
        w &= valid
        J0 = float(np.sum((rf[w] * W) ** 2))
        best = None
        for hyp in HYPOTHESES:
            if hyp.kind == "stuck" and not np.all(q[ko:kend, hyp.axis] == q[ko, hyp.axis]):
                continue  # a stuck encoder does not count
            shapes = ("step", "ramp") if hyp.kind == "thrust loss" else ("step",)
            fit = _onset_fit(res, raw_sigs[hyp.name], rf, W, k_lo, ka, kend, shapes, coarse, valid)
            if fit is None:
                continue
            kf, size, J = fit
            if hyp.kind == "thrust loss" and size[0] + size[1] * (t[kend - 1] - t[kf]) <= 0:
                continue  # a rotor that gives more than commanded is no loss
            if hyp.kind == "friction" and size[0] <= 0:
                continue  # a bearing does not push
            if best is None or J < best[1]:
                best = (hyp, J, size)
        explained = 1.0 - best[1] / J0 if best is not None and J0 > 0 else 0.0
        # what is left must be a small share of the event, or no more than noise (a fault near
        # the threshold: E z^2 = 1 per joint and sample)
        fits = best is not None and (explained >= EXPLAINED_MIN or best[1] <= NOISE_LEFT * 3 * np.count_nonzero(w))
        persistent = True
        if best is not None and best[0].kind != "friction":
            # a fault stays: at the window's end its residual is still at least half its peak
            S = sigs[best[0].name]
            proj = np.abs(np.sum(S * rf * W**2, axis=1)) / np.sqrt(np.maximum(np.sum(S**2 * W**2, axis=1), 1e-300))
            persistent = proj[kend - 1] >= 0.5 * np.max(proj[ko:kend])
        if not fits or not persistent:
            # not a fault of the list: a push (it passes) or something else
            back = np.flatnonzero(z[ka:].max(axis=1) < th.h)
            end = ka + (int(back[0]) if back.size else n - ka)
            j = int(np.argmax(z[ka]))
            seg = rf[ka : end + 1, j]
            disturbances.append((AXES[j], float(t[ko]), float(seg[np.argmax(np.abs(seg))])))
            k0 = end + 1
            continue
        hyp = best[0]
        fault, contribution = _describe(
            res, hyp, raw_sigs[hyp.name], sigs[hyp.name], rf, W, valid, ko, ka, kend, k_lo, jumps, explained, count_step
        )
        if fault is None:  # gone by the end of the log: a transient after all
            j = int(np.argmax(z[ka]))
            disturbances.append((AXES[j], float(t[ko]), float(rf[ka, j])))
            k0 = kend
            continue
        faults.append(fault)
        # what was passed as a transient between the fault's onset and its alarm was the fault
        disturbances = [e for e in disturbances if not fault.t_s - 0.5 <= e[1] <= fault.alarm_s]
        if hyp.kind == "stuck":  # the rig's state is unknown from here on
            break
        rf[k_lo:] -= contribution[k_lo:]
        k0 = kend
    # encoder jumps the model cannot see (travel: gravity does not depend on it)
    for j, k, size in jumps:
        if not any(f.axis == j and f.kind in ("bias", "stuck") for f in faults):
            faults.append(
                Fault(
                    f"{AXES[j]} encoder",
                    "bias",
                    float(t[k]),
                    math.degrees(size),
                    "deg",
                    float(t[k]),
                    float(t[min(n - 1, k + int(round(GLITCH_S / dt)))]),
                    1.0,
                    j,
                    math.degrees(size),
                )
            )
    faults.sort(key=lambda f: f.t_s)
    return Report(faults, disturbances, res, jumps, valid)


def _describe(res, hyp, d, S, rf, W, valid, ko, ka, kend, k_lo, jumps, explained, count_step):
    """The fault's onset, size and kind, and its contribution to the residual (to take
    out before looking for the next); (None, None) if it is gone by the end of the log."""
    t, q, dt, n = res.t, res.q, res.dt, len(res.t)
    alarm_s, detected = float(t[ka]), float(t[kend - 1])
    if hyp.kind == "stuck":
        j = hyp.axis
        moved = np.flatnonzero(q[1 : ka + 1, j] != q[:ka, j])
        onset = float(t[moved[-1] + 1]) if moved.size else float(t[0])
        return Fault(
            hyp.component, "stuck", onset, math.degrees(q[ka, j]), "deg", alarm_s, detected, explained, j
        ), None
    if hyp.kind == "thrust loss":
        step = _onset_fit(res, d, rf, W, k_lo, ka, kend, ("step",), mask=valid)
        ramp = _onset_fit(res, d, rf, W, k_lo, ka, kend, ("ramp",), mask=valid)
        fade = ramp[2] < 0.5 * step[2]
        kind, k_on = ("thrust fade", ramp[0]) if fade else ("thrust loss", step[0])
        after = valid & (np.arange(n) >= k_on)
        # the loss at every sample (a fade grows): the residual projected on the rotor's direction
        num = np.sum(S * rf * W**2, axis=1)
        den = np.sum(S * S * W**2, axis=1)
        frac = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
        tail = after & (t >= t[-1] - FINAL_S)
        size = float(np.median(frac[tail])) if tail.any() else float(frac[kend - 1])
        if fade and np.count_nonzero(tail) > 2:
            # still fading at the end: the filters' output lags a ramp by their delay (1/K + 2 T)
            slope, at_end = np.polyfit(t[tail] - t[-1], frac[tail], 1)
            K, Tp = res.gains
            size = float(at_end + max(0.0, slope) * (1.0 / K + 2.0 * Tp + dt / 2 + res.model.rate_filter_s))
        if size < 0.3 * frac[kend - 1]:
            return None, None
        contribution = S * np.where(after, frac, 0.0)[:, None]
    else:
        kind = hyp.kind
        step = _onset_fit(res, d, rf, W, k_lo, ka, kend, ("step",), mask=valid)
        k_on = step[0]
        on = np.arange(n) >= k_on
        Son = res.filtered(d * on[:, None])
        theta, _ = _fit(rf, Son, valid & (np.arange(n) >= k_lo), W)
        size = float(theta[0])
        if hyp.kind == "bias" and abs(size) < 0.3 * abs(step[1][0]):
            return None, None
        contribution = Son * size
    onset = float(t[k_on])
    jump = None
    if hyp.kind == "bias":
        near = [(k, s) for j, k, s in jumps if j == hyp.axis and abs(t[k] - onset) < FIT_S]
        if not near:  # a jump too small for the parity check alone, but the size gravity says
            near = _small_jump(q[:, hyp.axis], dt, k_on, size, count_step[hyp.axis])
        if near:  # the jump dates it (its size is ±1 count: gravity's least squares sizes it better)
            k, s = near[0]
            onset, jump = float(t[k]), s * hyp.scale
    fault = Fault(hyp.component, kind, onset, size * hyp.scale, hyp.unit, alarm_s, detected, explained, hyp.axis, jump)
    return fault, contribution


# ---------------------------------------------------------------------------- logs from files and runs
def read_log(path) -> RigLog:
    """A run's CSV (``simulation.CSV_COLUMNS``, the lab's download, ``uotcs test --out``'s
    trajectory.csv) as a log, with ``identify.read_run``'s checks (ValueError naming the
    column or line). The monitor needs the commands Ff_cmd_N, Fb_cmd_N (else Ff_N, Fb_N
    are taken as the commands) and the travel too (a log without travel_deg is refused:
    its bearing and the travel's share of the motion would go unseen)."""
    from .identify import read_run

    run = read_run(path)
    if "travel_deg" not in run.columns:  # the header row (read_run skips the leading '#' lines)
        raise ValueError(f"{path}: no column 'travel_deg'; the monitor needs travel_deg, elevation_deg, pitch_deg")
    if len(run.t) < int(round(2 * WARMUP_S / float(run.t[1] - run.t[0]))):
        raise ValueError(f"{path}: {run.t[-1]:.2f} s of samples; the monitor needs at least {2 * WARMUP_S:g} s")
    return RigLog(run.t, run.q, run.u, None, {"file": str(path), "has_commands": run.has_commands})


def trajectory_log(traj) -> RigLog:
    """A ``simulate`` trajectory as a log: its angles as they are (the true ones: no
    encoder, no encoder fault) and its commands, at every row."""
    return RigLog(traj.t, traj.x[:, :3], traj.u_cmd, traj.ref, {"period": float(traj.t[1] - traj.t[0])})


# ---------------------------------------------------------------------------- thresholds from fault-free runs
@dataclass
class NoiseStats:
    """The fault-free residual statistics ``calibrate`` draws the thresholds from."""

    sigma: np.ndarray  # (3,) RMS of rf per joint [N m]
    nu0: np.ndarray  # (3,) zero upcrossings of rf per second (Rice's nu0)
    hours: float  # valid monitored time [h]
    crossings: dict  # level (in sigma) -> upcrossings of max_j |rf_j| / sigma_j counted
    peak: float  # largest |rf_j| / sigma_j seen
    jump_peak_counts: float  # largest encoder second difference [counts]

    def designed_rate(self, h: float) -> float:
        """Alarms per hour at level ``h`` by Rice's formula (Gaussian residual): both signs,
        three joints, 2 nu0_j exp(-h^2/2) each."""
        return float(3600.0 * np.sum(2.0 * self.nu0) * math.exp(-0.5 * h * h))


def _upcrossings(x, level):
    above = x > level
    return int(np.count_nonzero(above[1:] & ~above[:-1]))


def calibrate(logs, h: float = 6.0, sigma=None, counts_per_rev=(8192, 4096, 4096)) -> tuple[Thresholds, NoiseStats]:
    """Thresholds from fault-free logs [(RigLog, Model), ...] or [(RigLog, Model, skip)]
    with ``skip`` a list of (t0, t1) [s] left out (a push and its residual's tail): sigma_j
    the RMS of the post-filtered residual over the monitored samples (or ``sigma`` as given,
    to measure a fixed set of thresholds on new runs), the alarm at ``h`` sigma."""
    rows, nu, T, peak, jump, cross = [], [], 0.0, 0.0, 0.0, {}
    step = 2 * np.pi / np.asarray(counts_per_rev, dtype=float)
    for log, model, *skip in logs:
        t, q = np.asarray(log.t, float), np.asarray(log.q, float)
        dt = float(t[1] - t[0])
        res = residuals(model, t, q, log.u_cmd)
        valid = _stop_valid(model, t, q, dt)
        for t0, t1 in skip[0] if skip else ():
            valid &= (t < t0) | (t > t1)
        rows.append(res.rf[valid])
        T += np.count_nonzero(valid) * dt
        d2 = np.abs(q[2:] - 2 * q[1:-1] + q[:-2]) / step
        jump = max(jump, float(d2.max()))
    allrf = np.concatenate(rows)
    sig = np.sqrt(np.mean(allrf**2, axis=0)) if sigma is None else np.asarray(sigma, dtype=float)
    for r in rows:
        z = r / sig
        nu.append([_upcrossings(z[:, j], 0.0) for j in range(3)])
        m = np.abs(z).max(axis=1)
        peak = max(peak, float(m.max()))
        for level in (2.0, 3.0, 4.0, 5.0, h):
            cross[level] = cross.get(level, 0) + _upcrossings(m, level)
    nu0 = np.sum(np.array(nu), axis=0) / T
    stats = NoiseStats(sig, nu0, T / 3600.0, cross, peak, jump)
    return Thresholds(tuple(float(s) for s in sig), h, 2.0, 10.0, tuple(counts_per_rev)), stats


# ---------------------------------------------------------------------------- scoring against a test's faults
def expected_faults(test, traj=None) -> list[dict]:
    """What a test injects, in the monitor's words: component, kind, onset [s], size, unit
    (from the run ``traj``: a stuck encoder's size is the true angle when it stuck, a
    fading rotor's the loss reached at the run's end)."""
    from .studio.faults import EncoderBias, EncoderStuck, ExtraFriction, ThrustLoss

    out = []
    for f in test.faults:
        if isinstance(f, ThrustLoss):  # sized as the loss reached at the log's end
            end = math.inf if traj is None else float(traj.t[-1])
            reached = f.loss * (min(1.0, (end - f.t_s) / f.ramp_s) if f.ramp_s else 1.0)
            out.append(
                dict(
                    component=f"{f.rotor} rotor",
                    kind="thrust fade" if f.ramp_s else "thrust loss",
                    t_s=f.t_s,
                    size=100.0 * reached,
                    unit="%",
                )
            )
        elif isinstance(f, ExtraFriction):
            out.append(
                dict(component=f"{f.axis} bearing", kind="friction", t_s=f.t_s, size=f.friction, unit="N m s/rad")
            )
        elif isinstance(f, EncoderBias):
            out.append(dict(component=f"{f.axis} encoder", kind="bias", t_s=f.t_s, size=f.bias_deg, unit="deg"))
        elif isinstance(f, EncoderStuck):
            j = AXES.index(f.axis)
            size = math.nan if traj is None else math.degrees(float(np.interp(f.t_s, traj.t, traj.x[:, j])))
            out.append(dict(component=f"{f.axis} encoder", kind="stuck", t_s=f.t_s, size=size, unit="deg"))
    return out


def score(report: Report, expected: list[dict]) -> dict:
    """Each expected fault against the report: found (component and kind right), the alarm
    and isolation delays [s] after the true onset, the onset and size errors; and the
    faults reported that were not injected (false alarms)."""
    rows, used = [], set()
    for e in expected:
        match = next(
            (
                i
                for i, f in enumerate(report.faults)
                if i not in used and f.component == e["component"] and f.kind == e["kind"]
            ),
            None,
        )
        same_part = next((f for f in report.faults if f.component == e["component"]), None)
        row = dict(expected=e, found=match is not None, fault=None, reported=[f.line() for f in report.faults])
        if match is not None:
            used.add(match)
            f = report.faults[match]
            row.update(
                fault=f,
                alarm_delay_s=f.alarm_s - e["t_s"],
                isolation_delay_s=f.detected_s - e["t_s"],
                onset_error_s=f.t_s - e["t_s"],
                size_error=f.size - e["size"],
            )
        elif same_part is not None:
            row.update(fault=same_part)
        rows.append(row)
    false = [f for i, f in enumerate(report.faults) if i not in used]
    return {"rows": rows, "false_alarms": false}
