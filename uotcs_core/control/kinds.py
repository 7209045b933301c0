"""The registry of axis controller kinds: one entry per kind, read by everything that lists,
builds or analyses kinds (``ControllerConfig``, ``build_controller``, ``gain_specs``, the
CLI's choices, the lab's dropdowns, the lesson schema, the studio's linear analysis).

Adding a kind is one ``register(AxisKind(...))`` plus its own code (issue 25): its title,
its gain table per axis, a builder that makes the axis controller from the checked gains,
and — if the studio may analyse it — its linear block. ``AXIS_KINDS`` and ``KIND_TITLES``
are live views of the registry, so a kind registered later shows everywhere they are read.

``lqr`` is a multivariable controller (``build_controller`` builds it from both axes at
once), so its entry has no axis builder; ``manual`` holds a command.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..registry import Attribute, Names

__all__ = ["AxisKind", "register", "unregister", "kind", "AXIS_KINDS", "KIND_TITLES", "LinearBlock"]

#: A controller axis as a linear system, inputs (r, y, ẏ), output u [N]: (A, B, C, D, state names).
LinearBlock = tuple


@dataclass(frozen=True)
class AxisKind:
    """One kind of axis controller.

    ``specs(axis)`` -> {gain: GainSpec} for "elevation" or "pitch"; ``build(g, anti, axis,
    rule_table, rows)`` -> the axis controller from the checked gain arrays ``g`` (one per
    row when ``rows`` > 1), ``anti`` the rows' anti-windup flags; ``linear(axis_controller,
    period)`` -> its ``LinearBlock`` (None: no linear model, the studio says so).
    """

    name: str
    title: str
    specs: Callable[[str], dict]
    build: Callable | None = None
    linear: Callable | None = None

    def __post_init__(self):
        if not self.name or not isinstance(self.name, str) or any(c.isspace() or c in ",:" for c in self.name):
            raise ValueError(
                f"a kind's name is one word without ',' or ':' (the CLI reads 'pid,pd'), got {self.name!r}"
            )


_KINDS: dict[str, AxisKind] = {}


def register(entry: AxisKind) -> AxisKind:
    """Add ``entry`` (a name already taken is refused: a kind is one thing everywhere)."""
    if entry.name in _KINDS or entry.name in ("off",):
        raise ValueError(f"controller kind {entry.name!r} exists already")
    _KINDS[entry.name] = entry
    return entry


def unregister(name: str) -> None:
    """Remove kind ``name`` (tests add throwaway kinds)."""
    _KINDS.pop(name)


def kind(name: str) -> AxisKind:
    """The entry of kind ``name``; ValueError naming the valid ones."""
    try:
        return _KINDS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown controller {name!r}; valid: {list(_KINDS)}") from None


AXIS_KINDS: Sequence = Names(_KINDS)
#: What a student reads for each kind (plus "off" for a travel loop that is off).
KIND_TITLES: Mapping = Attribute(_KINDS, "title", {"off": "off"})


def rows_or_one(anti, rows: int, on, off):
    """``on`` where a row has anti-windup, else ``off`` (an array over rows, or one value)."""
    return np.where(anti, on, off) if rows > 1 else (on if anti else off)
