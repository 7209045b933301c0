"""What a real bench adds to the paper's ideal rig: rotor dynamics and encoders.

The paper's rig is ideal: the thrust follows the command at once and the controller reads
the exact angles and rates. A table-top bench has neither. Both parts are off by default
(``Actuators()``, ``Sensors()`` are the paper's), and each is a small array-native block
the simulation wires between the controller and the plant::

    controller ─► saturation ─► Actuators (dead zone, first-order lag) ─► plant
        ▲                                                                   │
        └──────── Sensors (encoder quantisation, filtered-difference rate) ◄┘

==================  =======  ===============================================================
field               unit     meaning
==================  =======  ===============================================================
rotor_tau_s         s        time constant of each rotor's thrust (first-order lag); 0 = none
dead_zone_N         N        commands below this give no thrust (static friction of the motor)
counts_per_rev      counts   encoder resolution (travel, elevation, pitch); 0 = exact angle
rate_filter_s       s        time constant of the rate estimate's low-pass; 0 = exact rates
thrust_curve        1        shape of the rotor's voltage→thrust map: 0 = linear, 1 = quadratic
full_scale_N        N        thrust at full voltage (the map's end point)
thrust_asymmetry    1        a: the front rotor gives (1 + a), the back (1 − a) times the map's thrust
==================  =======  ===============================================================

A real bench's controller commands volts, and a propeller's thrust grows with the square
of its speed, so roughly with the square of the voltage. With ``thrust_curve`` = c > 0 the
controller's command u is a voltage V = u · V_max / ``full_scale_N`` (the linear calibration
F = K_f·V that bench manuals give, K_f = ``full_scale_N`` / V_max) and the rotor gives
F = ``full_scale_N`` · ((1 − c)·s + c·s·|s|), s = V / V_max = u / ``full_scale_N``:
equal at 0 and full scale, weaker in between (at half voltage a quadratic rotor gives a
quarter of full thrust, the calibration promises half). The integral action of every
controller has to make up the difference; the linear analysis uses the map's slope at
the operating point. Only the shape matters, so V_max itself is not a parameter.

With encoders the rate is what a bench computes: the difference of two quantised angles
over the sample period, through a first-order low-pass (``rate_filter_s``). The preset
values and their sources are in docs/controllers.md ("The bench rig").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Actuators",
    "Sensors",
    "Plant",
    "PLANTS",
    "plant",
    "bench_of",
    "load_bench",
    "BENCH_KEYS",
    "Source",
    "BENCH_SOURCES",
]

BENCH_KEYS = (
    "rotor_tau_s",
    "dead_zone_N",
    "counts_per_rev",
    "rate_filter_s",
    "friction",
    "thrust_curve",
    "full_scale_N",
    "thrust_asymmetry",
)


@dataclass(frozen=True)
class Actuators:
    """Rotor dynamics between the saturated command and the thrust (module table)."""

    rotor_tau_s: float = 0.0
    dead_zone_N: float = 0.0
    thrust_curve: float = 0.0
    full_scale_N: float = 0.5  # the paper's Fmax
    # Twin motors are never quite twins (winding, propeller pitch): one pulls more for the
    # same command. The controllers' integral action and the pitch loop have to absorb it.
    thrust_asymmetry: float = 0.0

    def __post_init__(self):
        for name, lo, hi in (
            ("rotor_tau_s", 0.0, 1.0),
            ("dead_zone_N", 0.0, 0.5),
            ("thrust_curve", 0.0, 1.0),
            ("full_scale_N", 0.01, 5.0),
            ("thrust_asymmetry", -0.5, 0.5),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"actuators.{name} must be a number from {lo:g} to {hi:g}, got {v!r}")

    @property
    def ideal(self) -> bool:
        return (
            self.rotor_tau_s == 0.0
            and self.dead_zone_N == 0.0
            and self.thrust_curve == 0.0
            and self.thrust_asymmetry == 0.0
        )

    @property
    def motor_gains(self) -> np.ndarray:
        """(2,) each rotor's thrust over the map's (front, back): 1 ± ``thrust_asymmetry``."""
        return np.array([1.0 + self.thrust_asymmetry, 1.0 - self.thrust_asymmetry])

    def target(self, command) -> np.ndarray:
        """The thrust [N] the rotors settle at under ``command`` [N as calibrated]: the dead
        zone, then the voltage→thrust map (module docstring), then each motor's own gain
        (``thrust_asymmetry``; ``command``'s last axis is (front, back))."""
        command = np.asarray(command, dtype=float)
        target = np.where(command < self.dead_zone_N, 0.0, command) if self.dead_zone_N else command
        if self.thrust_curve:
            c, full = self.thrust_curve, self.full_scale_N
            s = target / full
            target = full * ((1.0 - c) * s + c * s * np.abs(s))
        if self.thrust_asymmetry:
            target = target * self.motor_gains
        return target

    def command_for(self, thrust: float) -> float:
        """The command [N as calibrated] whose settled thrust is ``thrust`` ≥ 0 (beyond the
        dead zone): the map's inverse."""
        c, full = self.thrust_curve, self.full_scale_N
        if not c:
            return float(thrust)
        s = (-(1.0 - c) + math.sqrt((1.0 - c) ** 2 + 4.0 * c * thrust / full)) / (2.0 * c)
        return full * s

    def slope(self, command: float) -> float:
        """d thrust / d command at ``command`` [N]: 1 without a map (the linear analysis)."""
        if not self.thrust_curve:
            return 1.0
        return (1.0 - self.thrust_curve) + 2.0 * self.thrust_curve * abs(command) / self.full_scale_N

    def start(self, thrust, tau=None) -> "ActuatorState":
        """The rotors spinning at ``thrust`` [N] (one rig (2,) or n rows (n, 2)); ``tau``
        [s], one per row, replaces ``rotor_tau_s`` (a Monte Carlo of rigs)."""
        return ActuatorState(self, np.array(thrust, dtype=float), tau)


class ActuatorState:
    """The rotors' thrust as it lags the command; ``step`` advances it by ``dt``."""

    def __init__(self, actuators: Actuators, thrust: np.ndarray, tau=None):
        self.a, self.thrust = actuators, thrust
        self.tau = actuators.rotor_tau_s if tau is None else np.asarray(tau, dtype=float)[:, None]
        self._decay = None

    def step(self, command, dt: float) -> np.ndarray:
        """Advance ``dt`` [s] under a held ``command`` [N]; returns the mean thrust over the
        step (what the plant's RK4 step holds), exact for a first-order lag."""
        target = self.a.target(command)
        tau = self.tau
        if np.ndim(tau) == 0 and tau == 0.0:
            self.thrust = target.copy()
            return self.thrust
        if self._decay is None:
            self._decay = np.exp(-dt / tau) if np.ndim(tau) else math.exp(-dt / tau)
        start = self.thrust
        self.thrust = target + (start - target) * self._decay
        return target + (start - target) * (tau / dt) * (1.0 - self._decay)


@dataclass(frozen=True)
class Sensors:
    """What the controller reads (module table)."""

    counts_per_rev: tuple[int, int, int] = (0, 0, 0)
    rate_filter_s: float = 0.0

    def __post_init__(self):
        counts = tuple(self.counts_per_rev)
        if len(counts) != 3 or any(
            isinstance(c, bool) or not isinstance(c, int) or not 0 <= c <= 1 << 24 for c in counts
        ):
            raise ValueError(
                "sensors.counts_per_rev must be 3 whole numbers from 0 (exact) to 16777216 "
                f"(travel, elevation, pitch), got {self.counts_per_rev!r}"
            )
        object.__setattr__(self, "counts_per_rev", counts)
        v = self.rate_filter_s
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= 1.0:
            raise ValueError(f"sensors.rate_filter_s must be a number from 0 to 1 s, got {v!r}")

    @property
    def ideal(self) -> bool:
        return not any(self.counts_per_rev) and self.rate_filter_s == 0.0

    def start(self, counts=None) -> "SensorState":
        """``counts`` (n, 3), one row per rig, replaces ``counts_per_rev`` (a Monte Carlo)."""
        return SensorState(self, counts)


class SensorState:
    """Encoder counts and the rate estimate; ``measure(x, dt)`` once per controller sample."""

    def __init__(self, sensors: Sensors, counts=None):
        self.s = sensors
        counts = np.array(sensors.counts_per_rev if counts is None else counts, dtype=float)
        self._step = np.where(counts > 0, 2 * np.pi / np.where(counts > 0, counts, 1.0), 0.0)
        # asked at every controller sample: worked out once
        self._quantised, self._divisor = self._step > 0, np.where(self._step > 0, self._step, 1.0)
        self._every_axis = bool(np.all(self._quantised))
        self._ideal, self._counting = sensors.ideal, any(sensors.counts_per_rev)
        self._last = self._rate = None

    def _quantise(self, q: np.ndarray) -> np.ndarray:
        # rint is what np.round does with no decimals (half to even), without its wrappers
        counted = np.rint(q / self._divisor) * self._step
        return counted if self._every_axis else np.where(self._quantised, counted, q)

    def measure(self, x, dt: float) -> np.ndarray:
        """The state as the controller sees it: quantised angles, estimated rates."""
        x = np.asarray(x, dtype=float)
        if self._ideal:
            return x
        q = self._quantise(x[..., :3])
        if self._last is None:  # the first sample: nothing to difference yet, the rig is taken at rest
            raw = np.zeros_like(q) if self._counting else x[..., 3:]
            self._rate = raw
        else:
            raw = (q - self._last) / dt if self._counting else x[..., 3:]
            tau = self.s.rate_filter_s
            self._rate = raw if tau == 0.0 else self._rate + dt / (tau + dt) * (raw - self._rate)
        self._last = q
        return np.concatenate([q, self._rate], axis=-1)

    def restart(self, x, rows) -> np.ndarray:
        """Rows ``rows`` (a boolean mask over the n rows of ``x`` (n, 6)) start again, as
        on a new rig: their reading is a first sample (see ``measure``), and their next
        ``measure`` differences from it. The other rows keep their history. Returns the
        reading of the restarted rows, (rows.sum(), 6). (A batch of episodes that end at
        different times, e.g. the Gymnasium vector environment, restarts rows this way.)
        """
        x = np.asarray(x, dtype=float)
        rows = np.asarray(rows, dtype=bool)
        if self.s.ideal:
            return x[rows]
        q = self._quantise(x[rows, :3])
        first = np.zeros_like(q) if any(self.s.counts_per_rev) else x[rows, 3:]
        # copies: after a first sample without encoders ``_rate`` is a view of the caller's x
        last = np.full(x.shape[:-1] + (3,), np.nan) if self._last is None else np.array(self._last)
        rate = np.full(x.shape[:-1] + (3,), np.nan) if self._rate is None else np.array(self._rate)
        last[rows], rate[rows] = q, first
        self._last, self._rate = last, rate
        return np.concatenate([q, first], axis=-1)


@dataclass(frozen=True)
class Plant:
    """A named rig preset: the actuators, sensors and joint friction added to the paper's model."""

    name: str
    description: str
    actuators: Actuators = field(default_factory=Actuators)
    sensors: Sensors = field(default_factory=Sensors)
    friction: tuple[float, float, float] = (0.0, 0.0, 0.0)  # viscous, N m s/rad (travel, elevation, pitch)
    label: str = ""  # how a menu names it, e.g. "bench (rotor lag, encoders)"

    def __post_init__(self):
        fr = tuple(float(v) for v in self.friction)
        if len(fr) != 3 or not all(math.isfinite(v) and 0.0 <= v <= 0.5 for v in fr):
            raise ValueError(f"friction must be 3 numbers from 0 to 0.5 N m s/rad, got {self.friction!r}")
        object.__setattr__(self, "friction", fr)

    def as_table(self) -> dict:
        """The ``[bench]`` table of a parameter file (``bench_of`` reads it back)."""
        a = self.actuators
        return {
            "rotor_tau_s": a.rotor_tau_s,
            "dead_zone_N": a.dead_zone_N,
            "counts_per_rev": list(self.sensors.counts_per_rev),
            "rate_filter_s": self.sensors.rate_filter_s,
            "friction": list(self.friction),
            "thrust_curve": a.thrust_curve,
            "full_scale_N": a.full_scale_N,
            "thrust_asymmetry": a.thrust_asymmetry,
        }


PLANTS: dict[str, Plant] = {
    "paper": Plant(
        "paper",
        "the paper's ideal rig: thrust follows the command at once, exact angles and rates",
        label="paper (ideal)",
    ),
    "bench": Plant(
        "bench",
        "a table-top bench: 50 ms rotor lag, 0.01 N dead zone, 4096-count encoders "
        "(8192 on travel), rate by a filtered difference (10 ms)",
        Actuators(rotor_tau_s=0.05, dead_zone_N=0.01),
        Sensors(counts_per_rev=(8192, 4096, 4096), rate_filter_s=0.01),
        label="bench (rotor lag, encoders)",
    ),
}


@dataclass(frozen=True)
class Source:
    """Where a number of the bench preset comes from: a document (``cites``) or an estimate
    (``estimate_range``: the values it could reasonably take, each end an axis of the verdict
    study, ``uotcs_core.experiments.verdict.study_plants``)."""

    field: str
    value: object
    unit: str
    cites: str = ""
    estimate_range: tuple | None = None
    reasoning: str = ""

    @property
    def is_estimate(self) -> bool:
        return self.estimate_range is not None


_QUANSER_SPEC = (
    "Quanser 3 DOF Helicopter, product specification (as listed by its distributors, e.g. "
    'https://www.yottavolt.com/shop/3-dof-helicopter/), and Quanser Inc., "3 DOF Helicopter User '
    'Manual: Experiment Set Up and Configuration" (2012), section 2, system specifications'
)
#: Every number of the ``bench`` preset, sourced (docs/controllers.md, "The bench rig", shows this table).
BENCH_SOURCES: tuple[Source, ...] = (
    Source(
        "counts_per_rev",
        (8192, 4096, 4096),
        "counts/rev (travel, elevation, pitch)",
        cites=_QUANSER_SPEC + ": pitch and elevation encoders 4096 counts/rev in quadrature, travel 8192",
        reasoning="the rig class the paper's is modelled on; a lab with cheaper encoders: the study also flies "
        "1024 counts",
    ),
    Source(
        "rotor_tau_s",
        0.05,
        "s",
        estimate_range=(0.05, 0.125),
        reasoning="the motor's mechanical time constant J R / (Kt Ke) with R = 0.83 Ω and Kt = Ke = 0.0182 N m/A "
        "(the Pittman motors of " + "the Quanser 3 DOF Helicopter, same specification) and a rotor-plus-"
        "propeller inertia J we estimate at 2e-5 to 5e-5 kg m² (a 20.3 cm propeller of 10-15 g as a rod, "
        "plus the rotor): 0.05-0.125 s; the study sweeps 0-0.2 s",
    ),
    Source(
        "dead_zone_N",
        0.01,
        "N",
        estimate_range=(0.0, 0.02),
        reasoning="a brush motor's start-up threshold, 0-4 % of Fmax; no datasheet gives it",
    ),
    Source(
        "rate_filter_s",
        0.01,
        "s",
        estimate_range=(0.01, 0.02),
        reasoning="our choice for the rate estimate (difference of two encoder readings per sample through a "
        "first-order low-pass), of the order of the 10 ms sample period",
    ),
    Source(
        "thrust_curve",
        0.0,
        "-",
        estimate_range=(0.0, 1.0),
        reasoning="off in the preset (the controller commands thrust as calibrated); a propeller's thrust grows "
        "with the square of its speed, so 1 (the quadratic map) is the other end",
    ),
    Source(
        "full_scale_N",
        0.5,
        "N",
        cites="the paper's Fmax = 0.5 N per motor (SPEC §3), the end point of the voltage map; the map's K_f = "
        "full_scale_N / V_max enters only through the map's shape, so V_max is no parameter",
    ),
    Source(
        "thrust_asymmetry",
        0.0,
        "-",
        cites="none in the preset: the paper's rotors are twins (SPEC §3); a lab whose motors differ sets it "
        "in a parameter file's [bench] table or a test's [rig]",
    ),
    Source(
        "friction",
        (0.0, 0.0, 0.0),
        "N m s/rad",
        cites="the paper's model has no joint friction (its eq. 9-11); identified per rig by `uotcs identify`",
    ),
)


def plant(name) -> Plant:
    """The preset ``name`` ("paper" or "bench"), or a Plant as it is; ValueError naming the allowed ones."""
    if isinstance(name, Plant):
        return name
    if name not in PLANTS:
        raise ValueError(f"unknown plant {name!r}; allowed: {', '.join(PLANTS)}")
    return PLANTS[name]


def bench_of(table: dict, source: str = "[bench]") -> Plant:
    """A Plant from a parameter file's ``[bench]`` table; ValueError naming a bad key."""
    unknown = sorted(set(table) - set(BENCH_KEYS))
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {unknown}; valid keys are {list(BENCH_KEYS)}")
    try:
        return Plant(
            "file",
            f"the rig of {source}",
            Actuators(
                table.get("rotor_tau_s", 0.0),
                table.get("dead_zone_N", 0.0),
                table.get("thrust_curve", 0.0),
                table.get("full_scale_N", 0.5),
                table.get("thrust_asymmetry", 0.0),
            ),
            Sensors(tuple(table.get("counts_per_rev", (0, 0, 0))), table.get("rate_filter_s", 0.0)),
            tuple(table.get("friction", (0.0, 0.0, 0.0))),
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {exc}") from None


def load_bench(path) -> Plant | None:
    """The ``[bench]`` table of a parameter file as a Plant, or None if it has none."""
    import tomllib
    from pathlib import Path

    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    return bench_of(data["bench"], f"{path} [bench]") if "bench" in data else None
