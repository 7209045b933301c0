"""Mystery faults (issue 27, item 4): a hidden fault for each tab, the student's diagnosis, its score.

An :class:`Assignment` is what an instructor hands out (or a lesson's ``[mystery]`` table
offers): the faults a tab may get (:data:`CHOICES`, and ``"none"``), the range of their
onset and of their sizes, and a seed. Each tab draws its own hidden fault from it
(:meth:`Assignment.draw`, seeded by the seed and the tab's name, so the same tab draws the
same fault in whichever process asks); the fault rides on the rig as a studio fault
(``studio_faults``), from its onset in every run. The student answers with a
:class:`Diagnosis` -- component, kind, onset, size, in the monitor's words (``diagnosis``)
-- and :func:`score` compares it with the truth: the right component, the onset within
``ONSET_TOLERANCE_S`` and the size within ``SIZE_TOLERANCE`` of the true one.

==========================  ===================  ===========  =================================
fault                       component, kind      size         default range (lesson key)
==========================  ===================  ===========  =================================
front rotor thrust loss     front rotor          % of thrust  15 to 40 % (``loss_pct``)
back rotor thrust loss      back rotor           % of thrust  15 to 40 % (``loss_pct``)
travel bearing friction     travel bearing       N m s/rad    0.02 to 0.08 (``friction_Nms``)
elevation encoder bias      elevation encoder    deg          1 to 3, either sign (``bias_deg``)
pitch encoder bias          pitch encoder        deg          1 to 3, either sign (``bias_deg``)
none                        (no fault)
==========================  ===================  ===========  =================================
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .studio.faults import EncoderBias, ExtraFriction, ThrustLoss

__all__ = [
    "Choice",
    "CHOICES",
    "NONE",
    "NO_FAULT",
    "COMPONENTS",
    "KINDS",
    "FAULT_NAMES",
    "SIZE_KEYS",
    "Assignment",
    "Draw",
    "Diagnosis",
    "Score",
    "score",
    "MysteryError",
    "ONSET_TOLERANCE_S",
    "SIZE_TOLERANCE",
    "MAX_ONSET_S",
    "UNITS",
]

ONSET_TOLERANCE_S = 1.0  # a diagnosis' onset within this of the truth is right [s]
SIZE_TOLERANCE = 0.30  # ... and its size within this share of the true size
MAX_ONSET_S = 600.0  # s: the longest run a lesson has
NONE = "none"  # the "fault" of a tab that has none
NO_FAULT = "no fault"  # what a student answers for it


class MysteryError(ValueError):
    """A bad assignment or diagnosis; the message names the value and what is allowed."""


@dataclass(frozen=True)
class Choice:
    """One fault a tab may be given: ``component`` and ``kind`` in the monitor's words,
    its size's ``unit``, the assignment's size range it is drawn from (``sizes``: a key
    of ``SIZE_KEYS``), whether either sign is drawn, and the studio fault it is (``make``:
    size in ``unit``, onset [s] -> a ``studio_faults`` object)."""

    component: str
    kind: str
    unit: str
    sizes: str
    signed: bool
    make: Callable


CHOICES: dict[str, Choice] = {
    "front rotor thrust loss": Choice(
        "front rotor", "thrust loss", "%", "loss_pct", False, lambda size, t: ThrustLoss("front", size / 100.0, t)
    ),
    "back rotor thrust loss": Choice(
        "back rotor", "thrust loss", "%", "loss_pct", False, lambda size, t: ThrustLoss("back", size / 100.0, t)
    ),
    "travel bearing friction": Choice(
        "travel bearing",
        "friction",
        "N m s/rad",
        "friction_Nms",
        False,
        lambda size, t: ExtraFriction(size, t, "travel"),
    ),
    "elevation encoder bias": Choice(
        "elevation encoder", "bias", "deg", "bias_deg", True, lambda size, t: EncoderBias("elevation", size, t)
    ),
    "pitch encoder bias": Choice(
        "pitch encoder", "bias", "deg", "bias_deg", True, lambda size, t: EncoderBias("pitch", size, t)
    ),
}
FAULT_NAMES = (*CHOICES, NONE)  # what an assignment may list
COMPONENTS = (NO_FAULT, *dict.fromkeys(c.component for c in CHOICES.values()))  # what a student may answer
KINDS = tuple(dict.fromkeys(c.kind for c in CHOICES.values()))
UNITS = {c.kind: c.unit for c in CHOICES.values()}  # a kind's size unit
#: Size keys -> (allowed range, default range, unit, how it is rounded when drawn).
SIZE_KEYS = {
    "loss_pct": ((1.0, 90.0), (15.0, 40.0), "%", 0),
    "friction_Nms": ((0.005, 0.5), (0.02, 0.08), "N m s/rad", 3),
    "bias_deg": ((0.2, 30.0), (1.0, 3.0), "deg", 1),
}
_SIZE_LIMITS = {"thrust loss": (0.0, 100.0), "friction": (0.0, 0.5), "bias": (-30.0, 30.0)}  # a diagnosis' sizes


def _number(name: str, value, lo: float, hi: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise MysteryError(f"{name} {value!r} is not a number; allowed: a number from {lo:g} to {hi:g} {unit}")
    v = float(value)
    if not math.isfinite(v) or v < lo or v > hi:
        raise MysteryError(f"{name} {v!r} is out of range; allowed: {lo:g} to {hi:g} {unit}")
    return v


def _pair(name: str, value, lo: float, hi: float, unit: str) -> tuple[float, float]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise MysteryError(f"{name} {value!r} is not a range; allowed: [from, to] within {lo:g} to {hi:g} {unit}")
    a, b = (_number(name, v, lo, hi, unit) for v in value)
    if not a < b:
        raise MysteryError(f"{name} [{a:g}, {b:g}] is empty; allowed: from < to, within {lo:g} to {hi:g} {unit}")
    return a, b


def _word(value) -> str:
    return value if isinstance(value, str) else repr(value)


@dataclass(frozen=True)
class Draw:
    """A tab's hidden fault: ``name`` (a key of ``CHOICES``, or ``NONE``), onset ``t_s`` [s]
    and ``size`` in its choice's unit (0 for none)."""

    name: str
    t_s: float = 0.0
    size: float = 0.0

    @property
    def choice(self) -> Choice | None:
        return CHOICES.get(self.name)

    @property
    def component(self) -> str:
        return NO_FAULT if self.choice is None else self.choice.component

    def faults(self) -> tuple:
        """The studio faults that play it (none for ``NONE``)."""
        return () if self.choice is None else (self.choice.make(self.size, self.t_s),)

    def words(self) -> str:
        if self.choice is None:
            return NO_FAULT
        return f"{self.name} from {self.t_s:.1f} s, size {_size(self.size, self.choice.unit)}"


def _size(value: float, unit: str) -> str:
    return f"{value:.3g} {unit}" if unit != "%" else f"{value:.3g} %"


@dataclass(frozen=True)
class Assignment:
    """What a round draws from: ``faults`` (names of ``FAULT_NAMES``), the onset range
    ``onset_s`` [s], the size ranges ``sizes`` ((key, lo, hi) for each of ``SIZE_KEYS``),
    the ``seed``, the lesson it goes with (a name, or None) and the round's id. Build it
    with :meth:`checked`."""

    faults: tuple[str, ...]
    onset_s: tuple[float, float]
    sizes: tuple[tuple[str, float, float], ...]
    seed: int = 0
    lesson: str | None = None
    round: str = ""

    @classmethod
    def checked(cls, faults, onset_s, sizes=None, seed=0, lesson=None, round="") -> "Assignment":
        """An assignment from plain values (a page's, a lesson's, another process's), each
        checked: MysteryError naming the value and what is allowed."""
        if not isinstance(faults, (tuple, list)) or not faults:
            raise MysteryError(f"faults {faults!r}: allowed: a non-empty list of {', '.join(FAULT_NAMES)}")
        for f in faults:
            if f not in FAULT_NAMES:
                raise MysteryError(f"fault {_word(f)!r} is not one of the faults; allowed: {', '.join(FAULT_NAMES)}")
        onset = _pair("onset_s", onset_s, 0.0, MAX_ONSET_S, "s")
        given = dict(sizes or {}) if not isinstance(sizes, tuple) else {k: (lo, hi) for k, lo, hi in sizes}
        for key in given:
            if key not in SIZE_KEYS:
                raise MysteryError(f"size range {_word(key)!r} is unknown; allowed: {', '.join(SIZE_KEYS)}")
        ranges = tuple(
            (key, *_pair(key, given.get(key, default), *allowed, unit))
            for key, (allowed, default, unit, _) in SIZE_KEYS.items()
        )
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**32:
            raise MysteryError(f"seed {seed!r}; allowed: a whole number from 0 to {2**32 - 1}")
        if lesson is not None and not isinstance(lesson, str):
            raise MysteryError(f"lesson {lesson!r}; allowed: a lesson's name")
        if not isinstance(round, str) or len(round) > 40:
            raise MysteryError(f"round {round!r}; allowed: a name of at most 40 characters")
        # in FAULT_NAMES' order: the same set draws the same faults however it was listed
        return cls(tuple(f for f in FAULT_NAMES if f in faults), onset, ranges, int(seed), lesson, round)

    def size_range(self, key: str) -> tuple[float, float]:
        return next((lo, hi) for k, lo, hi in self.sizes if k == key)

    def draw(self, tab: str) -> Draw:
        """The hidden fault of the tab named ``tab``: the same for the same seed and name,
        in any process (the name's CRC, not Python's salted hash)."""
        rng = np.random.default_rng([self.seed, zlib.crc32(str(tab).encode("utf-8"))])
        name = self.faults[int(rng.integers(len(self.faults)))]
        t = round(float(rng.uniform(*self.onset_s)), 1)
        choice = CHOICES.get(name)
        if choice is None:
            return Draw(NONE)
        lo, hi = self.size_range(choice.sizes)
        size = round(float(rng.uniform(lo, hi)), SIZE_KEYS[choice.sizes][3])
        if choice.signed and rng.integers(2):
            size = -size
        return Draw(name, t, size)

    def words(self) -> str:
        """The set, for the instructor and the lesson panel (never a tab's draw)."""
        return f"{', '.join(self.faults)}; onset {self.onset_s[0]:g} to {self.onset_s[1]:g} s"


@dataclass(frozen=True)
class Diagnosis:
    """A student's answer: ``component`` (one of ``COMPONENTS``), ``kind`` (``KINDS``),
    onset ``t_s`` [s] and ``size`` in the kind's unit (``UNITS``); the last three mean
    nothing for ``NO_FAULT``. Build it with :meth:`checked`."""

    component: str
    kind: str = ""
    t_s: float = 0.0
    size: float = 0.0

    @classmethod
    def checked(cls, component, kind="", t_s=0.0, size=0.0) -> "Diagnosis":
        if component not in COMPONENTS:
            raise MysteryError(f"component {_word(component)!r} is unknown; allowed: {', '.join(COMPONENTS)}")
        if component == NO_FAULT:
            return cls(NO_FAULT)
        if kind not in KINDS:
            raise MysteryError(f"kind {_word(kind)!r} is unknown; allowed: {', '.join(KINDS)}")
        t = _number("onset", t_s, 0.0, MAX_ONSET_S, "s")
        lo, hi = _SIZE_LIMITS[kind]
        return cls(component, kind, t, _number(f"size of a {kind}", size, lo, hi, UNITS[kind]))

    def words(self) -> str:
        if self.component == NO_FAULT:
            return NO_FAULT
        return f"{self.component} {self.kind} from {self.t_s:.1f} s, size {_size(self.size, UNITS[self.kind])}"


@dataclass(frozen=True)
class Score:
    """How a diagnosis compares with the truth: each part right or not, ``correct`` = the
    component right, the onset within ±``ONSET_TOLERANCE_S`` and the size within
    ±``SIZE_TOLERANCE`` (for a tab with no fault: "no fault" answered); the onset error
    [s] and the size error (a share of the true size), NaN where they mean nothing."""

    component: bool
    kind: bool
    onset: bool
    size: bool
    correct: bool
    onset_error_s: float = math.nan
    size_error: float = math.nan

    def words(self) -> str:
        """What was right and what not, e.g. "component right; kind right; onset within ±1 s
        (+0.5 s); size beyond ±30 % (+42 %)" (the verdict itself is ``correct``)."""
        if math.isnan(self.onset_error_s) and math.isnan(self.size_error):
            return "no fault, rightly" if self.correct else f"component {'right' if self.component else 'wrong'}"
        return "; ".join(
            [
                "component right",
                f"kind {'right' if self.kind else 'wrong'}",
                f"onset {'within' if self.onset else 'beyond'} ±{ONSET_TOLERANCE_S:g} s ({self.onset_error_s:+.1f} s)",
                f"size {'within' if self.size else 'beyond'} ±{SIZE_TOLERANCE:.0%} ({self.size_error:+.0%})",
            ]
        )


def score(truth: Draw, answer: Diagnosis) -> Score:
    """``answer`` against ``truth`` (the rules of :class:`Score`)."""
    if truth.choice is None:
        right = answer.component == NO_FAULT
        return Score(right, right, right, right, right)
    choice = truth.choice
    if answer.component != choice.component:
        return Score(False, answer.kind == choice.kind, False, False, False)
    onset_error = answer.t_s - truth.t_s
    size_error = (answer.size - truth.size) / abs(truth.size)
    onset_ok = abs(onset_error) <= ONSET_TOLERANCE_S + 1e-9
    size_ok = abs(size_error) <= SIZE_TOLERANCE + 1e-9
    return Score(True, answer.kind == choice.kind, onset_ok, size_ok, onset_ok and size_ok, onset_error, size_error)
