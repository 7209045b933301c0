"""A fair fight: PID and FLC tuned for one objective, and a Monte Carlo robustness study.

The paper compares its tuned FLC with a PID whose gains it does not give. Here both are
tuned by ``scipy.optimize.differential_evolution`` for the same objective and budget, and
every controller then flies the same set of perturbed rigs.

Manoeuvre (``MANOEUVRE`` = the fig. 13 scenario): elevation −30° → 0° (fig. 11) with a
simultaneous pitch step 0 → 5°, from rest at −30° with Lw balanced there by eq. (8),
saturation on (each motor in [0, ``DEFAULT_FMAX``] N), 25 s, anti-windup on for every
controller (PID back-calculation, FLC and LQR conditional integration).

Objective, on the 100 Hz record (one sample per controller period), angles in degrees::

    J = ITAE_elev + ITAE_pitch + w (OS² + US², both axes) + w_F · mean |dF/dt|
    ITAE = ∫₀ᵀ t |r − y| dt [deg s²];  OS, US: over- and undershoot in % of the step

``OVERSHOOT_WEIGHT`` w = 1 deg s² per %²: a 10 % overshoot (or a 10 % dip the wrong way
first) costs 100, about the ITAE of a whole 30° elevation response settling in ~6 s.
``EFFORT_WEIGHT`` w_F prices the motors' work: the mean thrust rate of both motors [N/s]
(a controller that chatters the motors to win a few deg s² pays for it).

Equal treatment: both kinds search the same effective linear gains (kp, ki, kd within the
PID's own range, on a log scale over four decades) and each one more shape parameter pair
— the PID its derivative filter tf and tracking time tt, the FLC its output gain ko (how
deep into the rule surface it works) — with the same evaluation budget and seeds.

Robustness: every mass, inertia and length (Laf, Lc, Lh, h) is multiplied by an
independent U(1 − spread, 1 + spread) factor and Lw is re-balanced by eq. (8) at −30° per
rig (the instructor rebalances a rig before a run), so every rig starts at rest in
equilibrium; on the bench each rig also gets its own rotor lag (± spread) and encoder
resolution (2048, 4096 or 8192 counts). Controllers are designed on the nominal rig (LQR
gain and trim) and never see the perturbation; all controllers fly the same rigs.

``batch_closed_loop`` is ``simulate`` for n helicopters at once: the closed-loop stepper
(``uotcs_core.stepper``: all rows in one kernel call per controller period) and the very
controllers the scenarios and the lab use (``build_controller`` with n rows: every law
is written once, on arrays), so every row equals the scalar run bit for bit
(tests/test_fairfight.py).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Callable

import numba
import numpy as np

from ..control import DEFAULT_FMAX, ControllerConfig, build_controller, gain_specs
from ..control.flc import ACTUATOR_SCALE, LinearSurface, rule_base
from ..model.dynamics import N_PARAMS
from ..model.bench import Plant
from ..model.bench import plant as bench_plant
from ..model.equilibrium import counterweight_length
from ..metrics import step_metrics
from ..model.params import PARAM_NAMES, Params
from .scenarios import get_scenario, rig
from ..signals import CONTROLLED_AXES
from ..simulation import DEFAULT_DT, Saturation
from ..stepper import RigState, advance

__all__ = [
    "BatchRun",
    "batch_closed_loop",
    "manoeuvre",
    "run_manoeuvre",
    "manoeuvre_metrics",
    "objective",
    "TuneResult",
    "tune",
    "perturbed_rigs",
    "robustness",
    "fair_fight",
    "MANOEUVRE",
    "OVERSHOOT_WEIGHT",
    "EFFORT_WEIGHT",
    "VARIED",
    "TUNED_GAINS",
    "SEARCH_BOUNDS",
    "SEEDS",
    "BUDGETS",
    "flc_gains",
    "effective_gains",
]

MANOEUVRE = "fig13"
OVERSHOOT_WEIGHT = 1.0  # deg s² per %², overshoot and undershoot alike
EFFORT_WEIGHT = 100.0  # deg s² per N/s of mean thrust rate (the default PID's ~0.05 N/s costs ~5)
SEEDS = (0, 1, 2)  # the published study is repeated for each; its spread is reported
PENALTY = 1e9  # J of a diverged run: finite, so that DE's population statistics stay finite
VARIED = (
    "mp",
    "mc",
    "ma",
    "mh",
    "Ixc",
    "Izc",
    "Ixp",
    "Izp",
    "Ixa",
    "Iya",
    "Iza",
    "Ixh",
    "Iyh",
    "Izh",
    "Laf",
    "Lc",
    "Lh",
    "h",
)
#: What the search moves per axis: the same effective gains for all, one more shape pair each
#: (the FLC's linear twin the FLC's; the 2-DOF PID the PID's and its setpoint weights b, c).
TUNED_GAINS = {
    "pid": ("kp", "ki", "kd", "tf", "tt"),
    "flc": ("kp", "ki", "kd", "ko"),
    "flc-linear": ("kp", "ki", "kd", "ko"),
    "pid2dof": ("kp", "ki", "kd", "tf", "tt", "b", "c"),
}
#: Search bounds: log10 (four decades below the PID's own cap of 50 for the effective gains),
#: except the setpoint weights (``LINEAR_GAINS``), searched on their own range [0, 1].
SEARCH_BOUNDS = {
    "kp": (math.log10(50) - 4, math.log10(50)),
    "ki": (math.log10(50) - 4, math.log10(50)),
    "kd": (math.log10(50) - 4, math.log10(50)),
    "tf": (-3.0, 0.0),
    "tt": (-2.0, 2.0),
    "ko": (math.log10(200) - 4, math.log10(200)),
    "b": (0.0, 1.0),
    "c": (0.0, 1.0),
}
LINEAR_GAINS = frozenset({"b", "c"})  # searched as they are (0 is allowed), not on a log scale
_PID_LIKE = ("pid", "pid2dof")  # kinds whose gains are the effective gains themselves
# The same budget for both kinds: ~40 members (DE's popsize is per dimension, so it is
# derived) for 40 generations, ~1700 evaluations; measured 30-50 s each on the 2-core box.
BUDGETS = {
    "full": {"members": 40, "maxiter": 40},
    "quick": {"members": 12, "maxiter": 6},
    "smoke": {"members": 6, "maxiter": 2},
}  # smoke: the reproducibility test's reduced study
_RUNAWAY = 1e6  # rad, rad/s (as simulation)


@dataclass
class BatchRun:
    """n runs sampled once per controller period: ``t`` (m,) [s], ``x`` (n, m, 6) [rad,
    rad/s], ``u`` (n, m, 2) applied thrust [N] (held to the next sample), ``ref`` (3,)
    [rad], ``diverged`` (n,): the state became non-finite or ran away; that row is frozen
    from then on and its record is meaningless."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    ref: np.ndarray
    diverged: np.ndarray


def _row_configs(configs, gains: dict) -> list[ControllerConfig]:
    """One config per row: each config's gains with the row's entry of every ``gains`` array."""
    unknown = sorted(set(gains) - {"elevation", "pitch", "lqr"})
    if unknown:
        raise ValueError(f"unknown gain group(s) {unknown}; valid: elevation, pitch, lqr")
    n = len(configs)
    arrays = {
        group: {name: np.broadcast_to(np.asarray(v, dtype=float), (n,)) for name, v in values.items()}
        for group, values in gains.items()
    }
    out = []
    for k, c in enumerate(configs):
        merged = {group: dict(c.gains.get(group, {})) for group in set(c.gains) | set(arrays)}
        for group, values in arrays.items():
            merged[group].update({name: float(v[k]) for name, v in values.items()})
        out.append(replace(c, gains=merged))
    return out


def batch_closed_loop(
    param_rows,
    controller,
    x0,
    ref,
    t_final: float,
    *,
    saturation: Saturation,
    gains: dict | None = None,
    dt: float = DEFAULT_DT,
    period: float | None = None,
    initial_thrust=0.0,
    design: Params | None = None,
    threads: int | None = 1,
    plant: Plant | None = None,
    bench_rows: dict | None = None,
) -> BatchRun:
    """Simulate n helicopters in closed loop at once (the vectorised ``simulate``).

    Parameters
    ----------
    param_rows : Params or array_like (n, n_params)
        The rigs as ``Params.as_array()`` rows; one Params is shared by all rows.
    controller : ControllerConfig or sequence of n ControllerConfig
        Rows must share the axis kinds, rule table, feedforward and period; gains, share
        and anti_windup may differ. Elevation and pitch "flc", "pid" or "pd" (the two may
        differ), or both "lqr"; travel "off".
    x0 : array_like (n, 6) or (6,)
        Initial states [rad, rad/s].
    ref : array_like (3,)
        Constant setpoints (travel, elevation, pitch) [rad]; a NaN pitch means 0.
    t_final : float
        Duration [s], a whole number of controller periods.
    saturation : Saturation
        Thrust limits, applied to the plant and known to the anti-windup.
    gains : dict, optional
        Per-row gain arrays over the configs, ``{"elevation": {"kp": (n,)}, ...}`` (group
        "lqr" for LQR), checked against ``gain_specs``.
    dt, period : float
        RK4 step and controller period [s] (default: the configs' period).
    initial_thrust : float or (n,)
        Held start [N per motor]: the elevation integrator is preset as ``build_controller``.
    design : Params, optional
        Rig the model-based parts (LQR gain and trim, feedforward) are designed on;
        default each row's own rig, as ``build_controller(row_params, ...)``.
    threads : int or None
        numba threads for the plant (None: leave the setting). Default 1: on the shared
        2-core machine a second thread made step calls 5-30x slower whenever the other
        core was busy and only 1.3-1.6x faster when it was idle (measured).

    Returns
    -------
    BatchRun
        Row k at sample j equals ``simulate(...).x[j * period / dt]`` for that rig and config.
    """
    configs, P, X, n = _batch_rows(controller, param_rows, x0, gains or {})
    gains = gains or {}
    c0 = configs[0]
    if c0.travel != "off" or "manual" in (c0.elevation, c0.pitch):
        raise ValueError(
            f"batch_closed_loop supports axes flc, pid, pd, lqr with travel 'off'; got elevation "
            f"{c0.elevation!r}, pitch {c0.pitch!r}, travel {c0.travel!r}"
        )
    if period is not None:
        configs = [replace(c, period=float(period)) for c in configs]
    period = float(configs[0].period)
    hold, steps = int(round(period / dt)), int(round(t_final / period))
    if hold < 1 or abs(hold * dt - period) > 1e-9 * period or steps < 1 or abs(steps * period - t_final) > 1e-9:
        raise ValueError(
            f"need period = k dt and t_final = m period (k, m >= 1), got dt={dt!r}, "
            f"period={period!r}, t_final={t_final!r}"
        )
    ref = np.asarray(ref, dtype=float).reshape(3)
    if not math.isfinite(ref[1]):
        raise ValueError(f"elevation setpoint must be finite, got {float(ref[1])!r}")
    # The same controllers the scenarios and the lab fly, for n rows at once.
    designs = [design] * n if design is not None else [Params(**dict(zip(PARAM_NAMES, map(float, row)))) for row in P]
    controller = build_controller(
        designs,
        _row_configs(configs, gains),
        saturation=saturation,
        initial_thrust=np.broadcast_to(np.asarray(initial_thrust, dtype=float), (n,)),
    )
    controller.reset()
    return _fly(controller, P, X, ref, saturation, period, dt, hold, steps, threads, plant, bench_rows, initial_thrust)


def _batch_rows(controller, param_rows, x0, gains):
    """The configs, parameter rows and states of a batch, checked and broadcast to n rows."""
    configs = [controller] if isinstance(controller, ControllerConfig) else list(controller)
    if not configs or not all(isinstance(c, ControllerConfig) for c in configs):
        raise TypeError("controller must be a ControllerConfig or a non-empty sequence of them")
    P = param_rows.as_array() if isinstance(param_rows, Params) else np.asarray(param_rows, dtype=float)
    X = np.array(x0, dtype=float, ndmin=2)
    sizes = {len(configs), len(P) if P.ndim == 2 else 1, len(X)}
    sizes |= {np.size(v) for group in gains.values() for v in group.values()}
    if len(sizes - {1}) > 1:
        raise ValueError(
            f"batch sizes disagree: {len(configs)} configs, param_rows {P.shape}, x0 {X.shape}, "
            f"gain arrays {sorted(sizes)}"
        )
    sizes -= {1}
    n = sizes.pop() if sizes else 1
    if X.shape not in ((1, 6), (n, 6)) or not np.isfinite(X).all():
        raise ValueError(f"x0 must be finite with shape ({n}, 6) or (6,), got {np.shape(x0)}")
    if P.ndim > 2 or P.shape[-1:] != (N_PARAMS,):
        raise ValueError(f"param_rows must be a Params or shape (n, {N_PARAMS}) in PARAM_NAMES order, got {P.shape}")
    X, P = np.ascontiguousarray(np.broadcast_to(X, (n, 6))), np.ascontiguousarray(np.broadcast_to(P, (n, N_PARAMS)))
    return (configs * n if len(configs) == 1 else configs), P, X, n


def _fly(controller, P, X, ref, saturation, period, dt, hold, steps, threads, plant, bench_rows, initial_thrust):
    """The batch's closed loop, one controller period at a time; the record of every row."""
    n = len(X)
    previous = numba.get_num_threads()
    numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS) if threads else previous)
    try:
        rec, rec_u = np.empty((n, steps + 1, 6)), np.empty((n, steps + 1, 2))
        rec[:, 0] = X
        diverged = np.zeros(n, dtype=bool)
        rows = bench_rows or {}  # per-rig rotor lag and encoder counts (a Monte Carlo of benches)
        # The bench's rotors start at the held thrust (0 from rest), its encoders count.
        start = np.repeat(np.broadcast_to(np.asarray(initial_thrust, float), (n,))[:, None], 2, axis=1)
        rigs = RigState(
            P,
            X,
            dt=dt,
            friction=None if plant is None else plant.friction,
            saturation=saturation,
            actuators=None if plant is None else plant.actuators,
            sensors=None if plant is None else plant.sensors,
            rotor_start=start,
            rotor_tau=rows.get("rotor_tau_s"),
            counts=rows.get("counts_per_rev"),
        )
        for j in range(steps):
            rigs.hold(controller.update(j * period, rigs.read(j * period, period), ref))
            rec_u[:, j] = rigs.u
            before = rigs.x
            advance([rigs], hold)
            X_new = rigs.x
            bad = ~np.isfinite(X_new).all(axis=1) | (np.abs(X_new).max(axis=1) > _RUNAWAY)
            if bad.any():  # freeze the row: NaN must not reach the controllers (the fuzzy input rejects it)
                diverged |= bad
                X_new[bad] = before[bad]
            rec[:, j + 1] = X_new
        rec_u[:, -1] = rec_u[:, -2]
    finally:
        numba.set_num_threads(previous)
    return BatchRun(t=np.arange(steps + 1) * period, x=rec, u=rec_u, ref=ref, diverged=diverged)


# --- the manoeuvre and the objective ----------------------------------------------------------


def manoeuvre(base: Params | None = None):
    """(rig, x0, ref, duration) of the fig. 11/13 manoeuvre: rest at −30° → (0°, 5°)."""
    sc = get_scenario(MANOEUVRE)
    x0 = np.array([0.0, math.radians(sc.start_elevation), 0.0, 0.0, 0.0, 0.0])
    ref = np.array([math.nan, math.radians(sc.elevation_ref), math.radians(sc.pitch_ref)])
    return rig(sc, base=base), x0, ref, sc.duration


def run_manoeuvre(
    controller, param_rows=None, *, gains=None, design=None, plant: Plant | None = None, bench_rows: dict | None = None
) -> BatchRun:
    """The manoeuvre for a batch (default: the nominal rig), saturation [0, ``DEFAULT_FMAX``]."""
    params, x0, ref, duration = manoeuvre()
    return batch_closed_loop(
        params if param_rows is None else param_rows,
        controller,
        x0,
        ref,
        duration,
        gains=gains,
        design=design,
        saturation=Saturation(f_max=DEFAULT_FMAX),
        plant=plant,
        bench_rows=bench_rows,
    )


def manoeuvre_metrics(run: BatchRun) -> dict[str, np.ndarray]:
    """Per row: ``{axis}_overshoot_pct``, ``{axis}_undershoot_pct`` [%], ``{axis}_itae``
    [deg s², from t = 0] and ``thrust_rate`` [N/s, the mean |dF/dt| of both motors]."""
    out = {}
    for axis, idx in (("elevation", 1), ("pitch", 2)):
        y, r = np.degrees(run.x[:, :, idx]), math.degrees(run.ref[idx])
        size = r - y[:, 0]
        s = np.sign(size)[:, None]
        out[f"{axis}_overshoot_pct"] = 100 * np.maximum(0.0, np.max(s * (y - r), axis=1)) / np.abs(size)
        out[f"{axis}_undershoot_pct"] = 100 * np.maximum(0.0, np.max(-s * (y - y[:, :1]), axis=1)) / np.abs(size)
        f = run.t * np.abs(r - y)
        out[f"{axis}_itae"] = np.sum(0.5 * (f[:, 1:] + f[:, :-1]) * np.diff(run.t), axis=1)
    period = float(run.t[1] - run.t[0])
    out["thrust_rate"] = np.mean(np.abs(np.diff(run.u[:, :-1], axis=1)), axis=(1, 2)) / period
    return out


def objective(run: BatchRun) -> np.ndarray:
    """J per row (module docstring); ``PENALTY`` for a row that diverged."""
    m = manoeuvre_metrics(run)
    shoot = sum(m[f"{a}_{k}_pct"] ** 2 for a in CONTROLLED_AXES for k in ("overshoot", "undershoot"))
    J = m["elevation_itae"] + m["pitch_itae"] + OVERSHOOT_WEIGHT * shoot + EFFORT_WEIGHT * m["thrust_rate"]
    return np.where(run.diverged | ~np.isfinite(J), PENALTY, J)


def _step_metrics(run: BatchRun, k: int) -> dict:
    """``step_metrics`` of row k on both axes (the report's definitions), JSON-ready."""
    return {
        axis: step_metrics(
            run.t, np.degrees(run.x[k, :, idx]), t_step=0.0, y_final_ref=math.degrees(run.ref[idx])
        ).as_dict()
        for axis, idx in (("elevation", 1), ("pitch", 2))
    }


# --- tuning --------------------------------------------------------------------------------------


@dataclass
class TuneResult:
    """Best gains and, for comparison, the start (the paper's FLC / the default PID gains)."""

    kind: str
    config: ControllerConfig
    objective: float
    metrics: dict
    start_config: ControllerConfig
    start_objective: float
    start_metrics: dict
    history: list = field(default_factory=list)  # best J after each generation
    evaluations: int = 0
    seconds: float = 0.0


def _slopes(axis: str) -> tuple[float, float]:
    """The FLC surface's slopes at the origin (its linear twin): U ≈ a ê + b dê."""
    twin = LinearSurface(rule_base(axis))
    return twin.a, twin.b


def flc_gains(axis: str, kp, ki, kd, ko) -> dict:
    """FLC gains (ke, kde, ko, ki) whose linear twin has effective gains kp [N/rad], ki
    [N/(rad s)], kd [N s/rad]: u ≈ S ko (a ke e + b kde ė) + S ko ki ∫U. Clipped to the FLC's ranges."""
    a, b = _slopes(axis)
    spec = gain_specs("flc", axis)
    unit = ACTUATOR_SCALE * ko
    return {
        "ke": np.minimum(kp / (unit * a), spec["ke"].hi),
        "kde": np.minimum(kd / (unit * b), spec["kde"].hi),
        "ko": ko,
        "ki": np.minimum(ki / kp, spec["ki"].hi),
    }


def effective_gains(kind: str, axis: str, gains: dict) -> dict:
    """(kp, ki, kd) of a PID, or of an FLC's linear twin (``flc_gains`` inverted)."""
    if kind in _PID_LIKE:
        return {k: float(gains[k]) for k in ("kp", "ki", "kd")}
    a, b = _slopes(axis)
    unit = ACTUATOR_SCALE * gains["ko"]
    kp = unit * a * gains["ke"]
    return {"kp": float(kp), "ki": float(gains["ki"] * kp), "kd": float(unit * b * gains["kde"])}


def _effective_of(kind: str, config: ControllerConfig, axis: str) -> dict:
    """The effective (kp, ki, kd) of one axis of a config (defaults for gains it leaves out)."""
    gains = {k: s.default for k, s in gain_specs(kind, axis).items()} | config.gains.get(axis, {})
    return effective_gains(kind, axis, gains)


def _start(kind: str, axis: str) -> dict:
    """The search's start: the default PID, or the paper's FLC, in the search's variables."""
    specs = gain_specs(kind, axis)
    defaults = {k: s.default for k, s in specs.items()}
    if kind in _PID_LIKE:
        return {k: defaults[k] for k in TUNED_GAINS[kind]}
    return {**effective_gains("flc", axis, defaults), "ko": defaults["ko"]}


def _controller_gains(kind: str, axis: str, values: dict) -> dict:
    return values if kind in _PID_LIKE else flc_gains(axis, values["kp"], values["ki"], values["kd"], values["ko"])


def _to_search(name: str, value):
    """A gain's value in the search's variable (log10, or as it is for ``LINEAR_GAINS``)."""
    return value if name in LINEAR_GAINS else np.log10(value)


def _from_search(name: str, value):
    return value if name in LINEAR_GAINS else 10.0**value


def tune(
    kind: str = "pid",
    *,
    members: int | None = None,
    maxiter: int | None = None,
    seed: int = 0,
    progress: Callable[[str], None] | None = print,
    plant="paper",
) -> TuneResult:
    """Tune the elevation and pitch loops of a kind of ``TUNED_GAINS`` on the manoeuvre.

    Differential evolution with ``vectorized=True`` (each generation is ONE batch run),
    ~``members`` population members, ``maxiter`` generations (default ``BUDGETS["full"]``),
    ``seed`` fixed, no polishing, started from the default gains (DE keeps its best
    member, so the result is never worse than the start). Both kinds search the same
    effective gains over ``SEARCH_BOUNDS`` (log10) plus their shape parameters
    (``TUNED_GAINS``). ``progress`` gets one line per generation; ``plant`` names the rig.
    """
    rig_plant = bench_plant(plant)
    if kind not in TUNED_GAINS:
        raise ValueError(f"unknown kind {kind!r}; valid: {list(TUNED_GAINS)}")
    from scipy.optimize import differential_evolution

    members = BUDGETS["full"]["members"] if members is None else members
    maxiter = BUDGETS["full"]["maxiter"] if maxiter is None else maxiter
    if not (isinstance(members, int) and members >= 5 and isinstance(maxiter, int) and maxiter >= 0):
        raise ValueError(f"need integers members >= 5 and maxiter >= 0, got members={members!r}, maxiter={maxiter!r}")
    start = ControllerConfig(kind, kind)
    names = [(axis, name) for axis in CONTROLLED_AXES for name in TUNED_GAINS[kind]]
    bounds = [SEARCH_BOUNDS[name] for _, name in names]
    x0 = np.clip([_to_search(g, _start(kind, a)[g]) for a, g in names], [b[0] for b in bounds], [b[1] for b in bounds])
    count, t0, history = [0], time.perf_counter(), []

    def gains_of(S):  # (n_vars, m) search values -> per-row controller gain arrays
        S = np.asarray(S, dtype=float).reshape(len(names), -1)
        values = {axis: {} for axis in CONTROLLED_AXES}
        for (axis, name), row in zip(names, S):
            values[axis][name] = _from_search(name, row)
        m = S.shape[1]
        return {axis: _controller_gains(kind, axis, values[axis]) for axis in CONTROLLED_AXES}, m

    def cost(S):
        gains, m = gains_of(S)
        count[0] += m
        return objective(
            run_manoeuvre(
                start, np.broadcast_to(manoeuvre()[0].as_array(), (m, N_PARAMS)), gains=gains, plant=rig_plant
            )
        )

    def callback(intermediate_result):
        history.append(float(intermediate_result.fun))
        if progress is not None:
            progress(
                f"tune {kind}: generation {len(history)}/{maxiter}  best J = {history[-1]:.2f}  "
                f"({count[0]} evaluations, {time.perf_counter() - t0:.1f} s)"
            )

    res = differential_evolution(
        cost,
        bounds,
        popsize=math.ceil(members / len(names)),
        maxiter=maxiter,
        rng=seed,
        x0=x0,
        vectorized=True,
        updating="deferred",
        polish=False,
        callback=callback,
    )
    best = gains_of(res.x)[0]
    best = ControllerConfig(
        kind,
        kind,
        gains={a: {k: float(np.asarray(v).reshape(-1)[0]) for k, v in best[a].items()} for a in CONTROLLED_AXES},
    )
    runs = run_manoeuvre([best, start], plant=rig_plant)
    J = objective(runs)
    if J[0] > J[1]:  # never hand back worse than the start (the start's log10 round trip is off by an ulp)
        best, J[0] = start, J[1]
    return TuneResult(
        kind,
        best,
        float(J[0]),
        _step_metrics(runs, 0),
        start,
        float(J[1]),
        _step_metrics(runs, 1),
        history,
        count[0],
        time.perf_counter() - t0,
    )


# --- robustness ---------------------------------------------------------------------------------------


def perturbed_rigs(n_rigs: int = 200, spread: float = 0.2, seed: int = 0) -> np.ndarray:
    """(n_rigs, n_params) rows: ``VARIED`` × U(1 ± spread), Lw re-balanced by eq. (8) at −30°."""
    if isinstance(n_rigs, bool) or not isinstance(n_rigs, (int, np.integer)) or n_rigs < 1:
        raise ValueError(f"n_rigs must be an integer >= 1, got {n_rigs!r}")
    if isinstance(spread, bool) or not isinstance(spread, (int, float)) or not 0.0 <= spread < 1.0:
        raise ValueError(f"spread must be a fraction in [0, 1) (0.2 = ±20 %), got {spread!r}")
    nominal, e0 = manoeuvre()[0], math.radians(get_scenario(MANOEUVRE).balance_at)
    rows = []
    for f in np.random.default_rng(seed).uniform(1.0 - spread, 1.0 + spread, size=(n_rigs, len(VARIED))):
        p = nominal.replace(**{name: getattr(nominal, name) * fk for name, fk in zip(VARIED, f)})
        rows.append(p.replace(Lw=counterweight_length(p, e0)).as_array())
    return np.array(rows)


def robustness(
    configs: dict[str, ControllerConfig],
    n_rigs: int = 200,
    spread: float = 0.2,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    plant: str = "paper",
) -> dict:
    """Fly every controller over the same ``perturbed_rigs``, one batch per controller.

    Returns ``{name: {"values": {metric: [n_rigs]}, "percentiles": {metric: [p5, p50, p95]},
    "failures": int, "diverged": int}}`` for ``{elevation,pitch}_{overshoot_pct,
    settling_time_s}`` (``step_metrics``, 2 % band, 100 Hz record). Percentiles are order
    statistics (no interpolation) so that a rig that never settles (inf) stays inf; a
    failure is a rig that never settles on an axis (or diverged).
    """
    if not configs:
        raise ValueError("configs must name at least one controller")
    P, nominal, out = perturbed_rigs(n_rigs, spread, seed), manoeuvre()[0], {}
    rig_plant, bench_rows = bench_plant(plant), None
    if not rig_plant.actuators.ideal or not rig_plant.sensors.ideal:
        # every bench its own rotor lag and encoders (a stream of its own: the rigs stay the same)
        rng = np.random.default_rng([seed, 1])
        counts = rng.choice([2048, 4096, 8192], size=(n_rigs, 1))
        bench_rows = {
            "rotor_tau_s": rig_plant.actuators.rotor_tau_s * rng.uniform(1 - spread, 1 + spread, n_rigs),
            "counts_per_rev": np.hstack([2 * counts, counts, counts]),
        }
    for name, cfg in configs.items():
        t0 = time.perf_counter()
        run = run_manoeuvre(cfg, P, design=nominal, plant=rig_plant, bench_rows=bench_rows)
        values = {f"{a}_{m}": np.empty(n_rigs) for a in CONTROLLED_AXES for m in ("overshoot_pct", "settling_time_s")}
        for k in range(n_rigs):
            for a, m in _step_metrics(run, k).items():
                for key in ("overshoot_pct", "settling_time_s"):
                    v = m[key]
                    values[f"{a}_{key}"][k] = math.inf if run.diverged[k] or v is None else v
        failed = ~np.isfinite(values["elevation_settling_time_s"]) | ~np.isfinite(values["pitch_settling_time_s"])
        out[name] = {
            "values": {k: v.tolist() for k, v in values.items()},
            "percentiles": {
                k: np.percentile(v, (5, 50, 95), method="inverted_cdf").tolist() for k, v in values.items()
            },
            "failures": int(failed.sum()),
            "diverged": int(run.diverged.sum()),
        }
        if progress is not None:
            progress(
                f"robustness {name}: {n_rigs} rigs in {time.perf_counter() - t0:.1f} s, "
                f"{out[name]['failures']} failures"
            )
    return out


# --- the whole study, its report section, plots and CLI ---------------------------------------------


def _jsonable(obj):
    """inf and NaN as None (JSON has neither); tuples as lists."""
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def fair_fight(
    kinds=("pid", "flc"),
    *,
    n_rigs: int = 200,
    spread: float = 0.2,
    seed: int = 0,
    budget: str = "full",
    progress: Callable[[str], None] | None = print,
    plant="paper",
    seeds=None,
) -> dict:
    """Tune ``kinds``, compare every controller on the nominal manoeuvre, run ``robustness``.

    ``seeds`` (default ``(seed,)``): the tuning is repeated for each, and its spread kept
    (``tune_by_seed``); the first seed's tuned controllers fly the nominal manoeuvre and the
    robustness study. Returns a JSON-ready dict (inf stored as None): the cache
    ``report_section``, ``plot_results`` and ``uotcs tune`` read. ``budget``: "full" or
    "quick" (``BUDGETS``).
    """
    seeds = tuple(seeds) if seeds is not None else (seed,)
    seed = seeds[0]
    kinds = tuple(kinds)
    bad = [k for k in kinds if k not in TUNED_GAINS]
    if bad or budget not in BUDGETS:
        raise ValueError(
            f"unknown kind(s) {bad} or budget {budget!r}; valid kinds {list(TUNED_GAINS)}, budgets {list(BUDGETS)}"
        )
    perturbed_rigs(n_rigs, spread, seed)  # fail on bad inputs before the long tuning
    bench_plant(plant)
    t0 = time.perf_counter()
    by_seed = {
        s: {kind: tune(kind, seed=s, progress=progress, plant=plant, **BUDGETS[budget]) for kind in kinds}
        for s in seeds
    }
    tuned = by_seed[seed]
    configs = {
        "FLC (paper gains)": ControllerConfig("flc", "flc"),
        "FLC (tuned)": tuned.get("flc"),
        "PID (default)": ControllerConfig("pid", "pid"),
        "PID (tuned)": tuned.get("pid"),
        "LQR": ControllerConfig("lqr", "lqr"),
    }
    configs = {k: getattr(c, "config", c) for k, c in configs.items() if c is not None}
    nominal = {}
    for name, cfg in configs.items():
        run = run_manoeuvre(cfg, plant=bench_plant(plant))
        nominal[name] = {
            "config": {k: v for k, v in asdict(cfg).items() if k in ("elevation", "pitch", "gains")},
            "objective": float(objective(run)[0]),
            "metrics": _step_metrics(run, 0),
            "thrust_rate": float(manoeuvre_metrics(run)["thrust_rate"][0]),
        }
    t1 = time.perf_counter()
    robust = robustness(configs, n_rigs, spread, seed, progress=progress, plant=plant)
    return _jsonable(
        {
            "manoeuvre": f"{MANOEUVRE}: elevation −30° → 0° with pitch 0 → 5°, Lw by eq. (8) at −30°, "
            f"saturation [0, {DEFAULT_FMAX}] N, 25 s",
            "overshoot_weight": OVERSHOOT_WEIGHT,
            "budget": budget,
            "seed": seed,
            "seeds": list(seeds),
            "plant": bench_plant(plant).name,
            "weights": {"overshoot_undershoot": OVERSHOOT_WEIGHT, "thrust_rate": EFFORT_WEIGHT},
            "search": {
                k: {
                    "variables": list(TUNED_GAINS[k]),
                    "bounds_log10": {g: list(SEARCH_BOUNDS[g]) for g in TUNED_GAINS[k]},
                }
                for k in kinds
            },
            "tune_by_seed": {
                str(s): {
                    k: {
                        "objective": r.objective,
                        "evaluations": r.evaluations,
                        "effective": {a: _effective_of(k, r.config, a) for a in CONTROLLED_AXES},
                    }
                    for k, r in res.items()
                }
                for s, res in by_seed.items()
            },
            "tune": {
                k: {
                    "gains": r.config.gains,
                    "objective": r.objective,
                    "start_objective": r.start_objective,
                    "evaluations": r.evaluations,
                    "generations": len(r.history),
                    "seconds": r.seconds,
                    "history": r.history,
                }
                for k, r in tuned.items()
            },
            "controllers": nominal,
            "robustness": {
                "n_rigs": n_rigs,
                "spread": spread,
                "seed": seed,
                "seconds": time.perf_counter() - t1,
                "controllers": robust,
            },
            "seconds": time.perf_counter() - t0,
        }
    )
