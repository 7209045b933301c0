"""The identification experiment (``uotcs test identification``): what it flies, and why.

``uotcs identify`` fits seven numbers (``identify.FREE``): the counterweight arm ``Lw``, the
elevation inertia ``Ixa``, the pendulum ``h``, the pitch inertia ``Izh``, the viscous friction
on elevation and pitch and the rotors' lag. A run determines a number only if changing it
changes the angles by more than the encoders can resolve (one count of a 4096-count encoder is
0.088°, its quantisation error 0.025° rms). The acceptance run (``verification``: a few big
steps, one pitch step, a push at the end) moves the pitch once and slowly: its pitch inertia,
pitch friction and lag are known ten times less well than from this experiment, and the push
(a torque the log does not record) pulls the elevation inertia off (docs/identification.md).

The experiment, from a held start at 0° (the trim thrust), closed loop (any design flies it:
the excitation is in the setpoints, so the lab, the Studio and the bench fly the same thing):

* **0–60 s, excitation.** The elevation setpoint is a PRBS7 (a maximum-length shift-register
  sequence, flat spectrum up to 1/(2 bit) Hz) of ±``ELEVATION_AMP_DEG`` with ``ELEVATION_BIT_S``
  bits about three levels (−12°, 0°, +12°, 20 s each: the gravity balance, i.e. ``Lw``, seen at
  several angles); the pitch setpoint a PRBS9 of ±``PITCH_AMP_DEG`` with ``PITCH_BIT_S`` bits.
  Every setpoint step makes the controller move the thrust sum (elevation) and difference
  (pitch) quickly: the rotors' lag and both inertias are seen in the first 0.1–0.5 s after
  each step, the friction in the swings that follow.
* **60–80 s, validation.** A different manoeuvre (the verification's steps, without its
  push): ``uotcs identify`` holds the last quarter of a run out of the fit by default and
  prints how well the fitted model predicts it.

The amplitudes and bit lengths are those of the Cramér–Rao table in docs/identification.md
(``benchmarks/bench_identify.py --design``): larger elevation steps shrink the elevation
inertia's and friction's intervals (±12° halves them against ±6°) up to where the motors
saturate a fifth of the time; the elevation stays within ±30° of level (the stops are at ±45°),
the pitch within ±10° (stops ±60°). This module is data only (no simulation), so that
``studio_tests`` can build the test from it.
"""

from __future__ import annotations

__all__ = ["DURATION_S", "EXCITATION_S", "changes", "prbs", "VALIDATION"]

DURATION_S = 80.0
EXCITATION_S = 60.0  # the excitation ends here; the validation manoeuvre follows
START_S = 1.0  # the held start is held this long first
ELEVATION_LEVELS_DEG = (-12.0, 0.0, 12.0)  # each for a third of the excitation
ELEVATION_AMP_DEG = 12.0
ELEVATION_BIT_S = 2.0
PITCH_AMP_DEG = 8.0
PITCH_BIT_S = 1.0
#: (axis, t_s, to_deg) of the validation manoeuvre: the verification test's steps, no push
VALIDATION = (
    ("elevation", 60.0, 15.0),
    ("pitch", 64.0, 5.0),
    ("pitch", 68.0, 0.0),
    ("elevation", 70.0, -10.0),
    ("elevation", 76.0, 0.0),
)


def prbs(n: int, bits: int = 7, tap: int = 6, seed: int = 0b1011011) -> list[int]:
    """``n`` bits (0/1) of the maximum-length sequence of the shift register x^bits + x^tap + 1
    (period 2^bits − 1): PRBS7 by default, PRBS9 with ``bits=9, tap=5``."""
    state, mask, out = seed, (1 << bits) - 1, []
    for _ in range(n):
        bit = ((state >> (bits - 1)) ^ (state >> (tap - 1))) & 1
        state = ((state << 1) | bit) & mask
        out.append(bit)
    return out


def changes() -> tuple[tuple[str, float, float], ...]:
    """The setpoint changes (axis, t_s, to_deg) of the identification test, in time order;
    a bit that repeats the one before is no change."""
    span = EXCITATION_S - START_S
    out = []
    last = {}

    def add(axis, t, deg):
        if last.get(axis) != deg:
            out.append((axis, round(t, 9), deg))
            last[axis] = deg

    for k, bit in enumerate(prbs(int(span / ELEVATION_BIT_S))):
        t = START_S + k * ELEVATION_BIT_S
        level = ELEVATION_LEVELS_DEG[
            min(int((t - START_S) / (span / len(ELEVATION_LEVELS_DEG))), len(ELEVATION_LEVELS_DEG) - 1)
        ]
        add("elevation", t, level + (ELEVATION_AMP_DEG if bit else -ELEVATION_AMP_DEG))
    for k, bit in enumerate(prbs(int(span / PITCH_BIT_S), bits=9, tap=5, seed=0b110100111)):
        add("pitch", START_S + k * PITCH_BIT_S, PITCH_AMP_DEG if bit else -PITCH_AMP_DEG)
    add("pitch", EXCITATION_S, 0.0)
    for axis, t, deg in VALIDATION:
        add(axis, t, deg)
    return tuple(sorted(out, key=lambda c: (c[1], c[0])))
