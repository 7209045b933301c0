"""Shared pieces of the controllers: gain specifications and their validation."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["GainSpec", "check_gains"]


@dataclass(frozen=True)
class GainSpec:
    """One editable gain: default value, allowed closed range [lo, hi], unit and label."""

    default: float
    lo: float
    hi: float
    unit: str
    label: str


def check_gains(kind: str, gains: dict, specs: dict[str, GainSpec]) -> dict[str, float]:
    """Defaults filled in; every value finite and in range, else ``ValueError`` naming it."""
    unknown = sorted(set(gains) - set(specs))
    if unknown:
        raise ValueError(f"{kind}: unknown gain(s) {unknown}; valid gains are {list(specs)}")
    out = {}
    for name, spec in specs.items():
        value = gains.get(name, spec.default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{kind} gain {name} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{kind} gain {name} must be finite, got {value!r}")
        if not spec.lo <= value <= spec.hi:
            raise ValueError(f"{kind} gain {name} = {value!r} is out of range: allowed "
                             f"[{spec.lo:g}, {spec.hi:g}] {spec.unit} ({spec.label})")
        out[name] = value
    return out
