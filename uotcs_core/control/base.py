"""Shared pieces of the controllers: gain specifications and their validation.

Every control law is written once, on arrays: a gain or a state is a float (one rig) or
an array of n rows (n rigs flown at once by the batch studies); the arithmetic is
elementwise, so row k of a batch equals the run of rig k alone, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GainSpec", "check_gains", "check_gain_rows", "stack_rows", "select"]


@dataclass(frozen=True)
class GainSpec:
    """One editable gain: default value, allowed closed range [lo, hi], unit and label."""

    default: float
    lo: float
    hi: float
    unit: str
    label: str


def _refuse_unknown(kind: str, gains: dict, specs: dict) -> None:
    unknown = sorted(set(gains) - set(specs))
    if unknown:
        raise ValueError(f"{kind}: unknown gain(s) {unknown}; valid gains are {list(specs)}")


def check_gains(kind: str, gains: dict, specs: dict[str, GainSpec]) -> dict[str, float]:
    """Defaults filled in; every value finite and in range, else ``ValueError`` naming it."""
    _refuse_unknown(kind, gains, specs)
    out = {}
    for name, spec in specs.items():
        value = gains.get(name, spec.default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{kind} gain {name} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{kind} gain {name} must be finite, got {value!r}")
        if not spec.lo <= value <= spec.hi:
            raise ValueError(
                f"{kind} gain {name} = {value!r} is out of range: allowed "
                f"[{spec.lo:g}, {spec.hi:g}] {spec.unit} ({spec.label})"
            )
        out[name] = value
    return out


def check_gain_rows(kind: str, gains: dict, specs: dict[str, GainSpec]) -> dict:
    """As ``check_gains`` for gains that are floats or arrays of rows: each value is
    returned as a float (or a float array), every element finite and in range, else
    ``ValueError`` naming the gain, the first bad value and its row."""
    _refuse_unknown(kind, gains, specs)
    out = {}
    for name, spec in specs.items():
        value = gains.get(name, spec.default)
        if np.ndim(value) == 0:
            out[name] = check_gains(kind, {name: value}, {name: spec})[name]
            continue
        arr = np.asarray(value, dtype=float).reshape(-1)
        bad = ~np.isfinite(arr) | (arr < spec.lo) | (arr > spec.hi)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"{kind} gain {name} = {float(arr[k])!r} (row {k}) is out of range: allowed "
                f"[{spec.lo:g}, {spec.hi:g}] {spec.unit} ({spec.label})"
            )
        out[name] = arr
    return out


def stack_rows(rows: list[dict]) -> dict:
    """Per-row gain dicts (same keys) as one dict of arrays; one row stays floats."""
    if len(rows) == 1:
        return dict(rows[0])
    return {name: np.array([r[name] for r in rows], dtype=float) for name in rows[0]}


def select(condition, a, b):
    """``np.where(condition, a, b)``, without building arrays when the condition is one
    value (the lab's one-rig controllers call this every sample): the same law, faster."""
    if isinstance(condition, (bool, np.bool_)):
        return a if condition else b
    return np.where(condition, a, b)
