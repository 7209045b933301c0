"""Mamdani fuzzy inference for the elevation and pitch controllers (paper section 3).

Both controllers map a normalised error ``e`` and change of error ``de`` to a normalised
output ``u``; the gains of fig. 4 (ke1, ke2, koe ...) live in the controller, not here.

=========  ==========================================================================
item       definition (SPEC section 4)
=========  ==========================================================================
sets       NB NM NS ZR PS PM PB (``SET_NAMES``; indices 0..6)
inputs     triangles peaked at k/3, k = -3..3, feet at the neighbouring peaks; NB and PB
           are shoulders, so inputs beyond +-1 are clipped to +-1
outputs    set i is a triangle peaked at centre c_i with feet at c_(i-1), c_(i+1);
           NB and PB peak at -1 and +1 (half triangles inside the universe [-1, 1])
rules      7x7 table, rows e NB..PB, columns de NB..PB, entries output index 0..6 or
           -1 for "no rule"
inference  AND = min, implication = min (clip), aggregation = max, centroid over [-1, 1]
=========  ==========================================================================

Output centres. ``ELEVATION_CENTERS`` are equally spaced (the paper: PS, PM, PB = 1/3,
2/3, 1). ``PITCH_CENTERS`` = (-1, -0.4, -0.1, 0, 0.1, 0.4, 1): fig. 5b says only that the
pitch sets are narrower near zero "to decrease the gain of the controller near the set
point"; its numbers are not legible, so we take SPEC's example. 0.1 -> 0.4 -> 1 grows by
roughly equal ratios (the drawn shape), PB still ends the universe (full authority for
large errors), and for moderate errors the gain halves: with ``MACVICAR_WHELAN``,
u(1/3, 0) = 0.167 against 0.333 for elevation. Beware: with min-implication and a
centroid, a weakly fired PS set is clipped to a flat strip over [0, c_PM], so the slope
right at the origin is 3 (c_PM^2 - c_PS^2) / (2 c_PS): 2.25 for pitch against 1.5 for
elevation. Narrow sets near zero raise the gain for tiny errors and lower it for moderate
ones. Because the output triangles are asymmetric, a fully fired set i alone defuzzifies
to (c_(i-1) + c_i + c_(i+1)) / 3, not to c_i, and ``|u|`` never exceeds 8/9 (elevation)
or 0.8 (pitch).

No rule. ``PAPER_TABLE`` has "none" at (ZR, ZR). Exactly at e = de = 0 only that cell fires,
the aggregate set is empty and the centroid is 0/0; ``evaluate`` returns 0.0 there, which
is what the paper's "none" means for a regulator (no action at the set point).
scikit-fuzzy's ``defuzz`` raises ``EmptyMembershipError`` at that point instead (and
``skfuzzy.control`` leaves the output unset); the tests check that it does and that this
module returns 0.0. Any distance away from the origin a lone NS or PS rule fires, so the
paper's surface jumps there (see ``PAPER_TABLE``).

Shape. Min-implication with centroid is not monotonic everywhere even for
``MACVICAR_WHELAN``: where an end set is clipped lower its centroid moves inward, so u dips
by up to 0.03 (elevation) / 0.04 (pitch) as e grows. scikit-fuzzy and MATLAB do the same.

Speed. Each input has at most two active sets, so at most four rules fire. The aggregate
is piecewise linear; between neighbouring output centres it is
max(min(a, 1 - t), min(b, t)), whose area and first moment have a closed form. ``evaluate``
is therefore exact (no sampling) and compiled with numba; ``tests/_fuzzy_oracle.py`` has the
slow, sampled textbook version kept for the tests.
"""

from __future__ import annotations

import re

import numba
import numpy as np

__all__ = [
    "SET_NAMES",
    "ELEVATION_CENTERS",
    "PITCH_CENTERS",
    "PAPER_TABLE",
    "MACVICAR_WHELAN",
    "RuleBase",
    "membership",
    "output_membership",
    "table_to_text",
]

SET_NAMES: tuple[str, ...] = ("NB", "NM", "NS", "ZR", "PS", "PM", "PB")
ELEVATION_CENTERS: tuple[float, ...] = (-1.0, -2 / 3, -1 / 3, 0.0, 1 / 3, 2 / 3, 1.0)
PITCH_CENTERS: tuple[float, ...] = (-1.0, -0.4, -0.1, 0.0, 0.1, 0.4, 1.0)

_INPUT_CENTERS = np.array([-1.0, -2 / 3, -1 / 3, 0.0, 1 / 3, 2 / 3, 1.0])
_NO_RULE = -1


def _frozen(rows) -> np.ndarray:
    arr = np.array(rows, dtype=np.int64)
    arr.flags.writeable = False  # module constants are shared; nobody may edit them in place
    return arr


_NB, _NM, _NS, _ZR, _PS, _PM, _PB = range(7)
#: Table 3 of the paper, transcribed as printed (rows e, columns de). Not antisymmetric (33
#: of 49 cells break T[6-i, 6-j] = 6 - T[i, j]) and far from monotonic: the diagonal is ZR,
#: so u(e, e) ~ 0; u(e, 0) reaches +-1/3 but falls back to 0 for e >= 2/3 and at e = -1;
#: u(0, de) is a relay (+-1/3 with elevation centres); u(e, -e) mostly has the sign of -e.
#: (ZR, ZR) is "none" (-1), so the surface jumps at the origin.
PAPER_TABLE: np.ndarray = _frozen(
    [
        [_ZR, _NS, _NS, _ZR, _PS, _PM, _PM],  # e = NB
        [_NM, _ZR, _NS, _NS, _PS, _PS, _PM],  # e = NM
        [_NM, _NM, _ZR, _NS, _PS, _PS, _PS],  # e = NS
        [_NS, _NS, _NS, _NO_RULE, _PS, _PS, _PS],  # e = ZR
        [_NB, _NM, _NM, _PS, _ZR, _PB, _PS],  # e = PS
        [_NB, _NM, _ZR, _ZR, _PB, _ZR, _PB],  # e = PM
        [_NB, _NB, _ZR, _ZR, _PB, _PB, _ZR],  # e = PB
    ]
)
#: The standard MacVicar-Whelan table: output index = clip(i + j - 3, 0, 6). Antisymmetric.
MACVICAR_WHELAN: np.ndarray = _frozen(np.clip(np.add.outer(range(7), range(7)) - 3, 0, 6))


def _triangles(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Degrees of the 7 triangles peaked at ``c`` (feet at neighbours, shoulders at ends)."""
    x = x[..., None]
    width = np.diff(c)
    # Measured from the feet (x - c[i-1], c[i+1] - x), so the degree is exactly 0 at a
    # neighbouring peak; the no-rule cell relies on that. The end sets have one side only.
    left = np.ones(x.shape[:-1] + (7,))
    right = np.ones(x.shape[:-1] + (7,))
    left[..., 1:] = (x - c[:-1]) / width
    right[..., :-1] = (c[1:] - x) / width
    return np.clip(np.minimum(left, right), 0.0, 1.0)


def membership(x, centers=None) -> np.ndarray:
    """Degrees of membership of ``x`` in the seven input sets, shape ``x.shape + (7,)``.

    ``x`` beyond +-1 is clipped, as the controller does. ``centers`` (7 peaks, strictly
    increasing from -1 to 1) defaults to the uniform input sets k/3.
    """
    c = _INPUT_CENTERS if centers is None else _check_centers(centers)
    return _triangles(np.clip(_as_float_array(x, "x"), -1.0, 1.0), c)


def output_membership(u, centers) -> np.ndarray:
    """Degrees of membership of ``u`` in the seven output sets with the given centres.

    Outside the output universe [-1, 1] every degree is 0 (the sets end there, and the
    centroid integrates over [-1, 1] only). Returns shape ``u.shape + (7,)``.
    """
    c = _check_centers(centers)
    u = _as_float_array(u, "u")
    inside = (u >= -1.0) & (u <= 1.0)
    return np.where(inside[..., None], _triangles(u, c), 0.0)


def _as_float_array(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN; inputs must be numbers (inf is clipped)")
    return arr


def _check_centers(centers) -> np.ndarray:
    try:
        c = np.asarray(centers, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"output centres must be 7 numbers, got {centers!r}") from exc
    if c.shape != (7,):
        raise ValueError(f"output centres must be 7 values (NB..PB), got shape {c.shape}")
    if not np.isfinite(c).all():
        raise ValueError(f"output centres must be finite, got {c.tolist()}")
    if c[0] != -1.0 or c[-1] != 1.0:
        raise ValueError(
            f"output centres must start at -1 and end at 1 (the universe ends), got "
            f"first {c[0].item()!r}, last {c[-1].item()!r}"
        )
    steps = np.diff(c)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0))
        raise ValueError(
            f"output centres must be strictly increasing, but {SET_NAMES[k]} = {c[k].item()!r} "
            f">= {SET_NAMES[k + 1]} = {c[k + 1].item()!r}"
        )
    return c


def _check_table(table) -> np.ndarray:
    arr = np.asarray(table)
    if arr.shape != (7, 7):
        raise ValueError(f"rule table must have shape (7, 7) (rows e NB..PB, columns de NB..PB), got shape {arr.shape}")
    allowed = "output-set indices 0..6 (NB..PB) or -1 for no rule"
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"rule table entries must be integers, {allowed}; got dtype {arr.dtype}")
    bad = ~np.isfinite(arr) | (arr != np.round(arr)) | (arr < -1) | (arr > 6)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise ValueError(
            f"rule table entry [e={SET_NAMES[i]}, de={SET_NAMES[j]}] = {arr[i, j].item()!r} is not "
            f"allowed; entries must be {allowed}"
        )
    return np.ascontiguousarray(arr, dtype=np.int64)


# --- compiled kernels -------------------------------------------------------------------


@numba.njit(cache=True)
def _locate(x):
    """Lower active input set k and the degree of set k + 1 (set k has 1 - degree)."""
    x = min(max(x, -1.0), 1.0)
    s = (x + 1.0) * 3.0  # input peaks are uniform, so the active pair is found directly
    k = min(int(s), 5)
    return k, s - k


@numba.njit(cache=True)
def _segment(a, b):
    """Area and first moment over t in [0, 1] of max(min(a, 1 - t), min(b, t)).

    The falling set (clipped at a) minus the rising set (clipped at b) is non-increasing,
    so the maximum is the falling set left of one crossing ts and the rising one right of it.
    """
    ts = max(1.0 - b, 0.5) if a >= b else min(a, 0.5)
    p = 1.0 - a  # the falling set is flat (= a) on [0, p]
    if ts <= p:
        area = a * ts
        moment = 0.5 * a * ts * ts
    else:
        area = a * p + 0.5 * (a * a - (1.0 - ts) ** 2)
        moment = 0.5 * a * p * p + (ts * ts / 2 - ts**3 / 3) - (p * p / 2 - p**3 / 3)
    if ts >= b:  # the rising set is flat (= b) on [b, 1]
        area += b * (1.0 - ts)
        moment += 0.5 * b * (1.0 - ts * ts)
    else:
        area += 0.5 * (b * b - ts * ts) + b * (1.0 - b)
        moment += (b**3 - ts**3) / 3 + 0.5 * b * (1.0 - b * b)
    return area, moment


@numba.njit(cache=True)
def _infer(e, de, table, centers, height):
    ke, fe = _locate(e)
    kd, fd = _locate(de)
    height[:] = 0.0
    for a in range(2):
        me = fe if a else 1.0 - fe
        for b in range(2):
            o = table[ke + a, kd + b]
            if o >= 0:
                # same consequent: max of the clipped sets = set clipped at the max strength
                height[o] = max(height[o], min(me, fd if b else 1.0 - fd))
    area = 0.0
    moment = 0.0
    for i in range(6):
        if height[i] > 0.0 or height[i + 1] > 0.0:
            seg_area, seg_moment = _segment(height[i], height[i + 1])
            width = centers[i + 1] - centers[i]
            area += width * seg_area
            moment += width * (centers[i] * seg_area + width * seg_moment)
    return moment / area if area > 0.0 else 0.0


@numba.njit(cache=True)
def _infer_scalar(e, de, table, centers):
    return _infer(e, de, table, centers, np.empty(7))


@numba.njit(cache=True)
def _infer_batch(e, de, table, centers, out):
    height = np.empty(7)
    for n in range(e.size):
        out[n] = _infer(e[n], de[n], table, centers, height)


# --- public API -------------------------------------------------------------------------


class RuleBase:
    """A 7x7 Mamdani rule base, compiled once, evaluated exactly.

    Parameters
    ----------
    table : array_like, shape (7, 7)
        Output-set index (0..6 = NB..PB) per (e, de) pair, -1 for no rule; rows e NB..PB,
        columns de NB..PB (``PAPER_TABLE``, ``MACVICAR_WHELAN``).
    output_centers : array_like of 7 floats
        Output-set peaks, strictly increasing from -1 to 1 (``ELEVATION_CENTERS``,
        ``PITCH_CENTERS``).

    Raises
    ------
    ValueError
        If the table or the centres are malformed; the message names the bad value.
    """

    def __init__(self, table, output_centers):
        # Private copies: freezing them must not freeze the caller's arrays.
        self._table = np.array(_check_table(table), dtype=np.int64, order="C")
        self._centers = np.array(_check_centers(output_centers), dtype=float, order="C")
        self._table.flags.writeable = False
        self._centers.flags.writeable = False

    @property
    def table(self) -> np.ndarray:
        """The rule table (read-only int64 array)."""
        return self._table

    @property
    def output_centers(self) -> np.ndarray:
        """The output-set centres (read-only float array)."""
        return self._centers

    def __repr__(self) -> str:
        n = int((self._table >= 0).sum())
        return f"RuleBase({n} rules, output_centers={np.round(self._centers, 4).tolist()})"

    @classmethod
    def from_text(cls, text: str, output_centers) -> "RuleBase":
        """Build a rule base from lines ``IF e IS NS AND de IS ZR THEN u IS NS``.

        Keywords and set names are case-insensitive; parentheses around each clause
        (simpful style) are allowed; ``#`` starts a comment; ``u IS none`` states "no rule"
        explicitly. Pairs without a line have no rule.

        Raises
        ------
        ValueError
            ``"line N: ..."`` for a malformed line, an unknown set or a pair given two
            different outputs; also if the text holds no rule at all.
        """
        return cls(_parse_rules(text), output_centers)

    def to_text(self) -> str:
        """The rule table as text that ``from_text`` reads back (see ``table_to_text``)."""
        return table_to_text(self._table)

    def evaluate(self, e, de):
        """Fuzzy output for normalised error ``e`` and change of error ``de``.

        Parameters
        ----------
        e, de : float or array_like
            Normalised inputs, broadcast against each other; values beyond +-1 (and +-inf)
            are clipped.

        Returns
        -------
        float or numpy.ndarray
            Centroid of the aggregated output set, in [-1, 1]; a float for scalar inputs,
            else an array of the broadcast shape. 0.0 where no rule fires.

        Raises
        ------
        ValueError
            If any input is NaN or the shapes do not broadcast.
        """
        if isinstance(e, (float, int)) and isinstance(de, (float, int)):
            # Fast path for the controller's per-sample call: no array construction.
            if e != e or de != de:
                raise ValueError(f"e and de must not be NaN, got e={e!r}, de={de!r}")
            return _infer_scalar(float(e), float(de), self._table, self._centers)
        ea, da = np.broadcast_arrays(_as_float_array(e, "e"), _as_float_array(de, "de"))
        out = np.empty(ea.shape)
        _infer_batch(
            np.ascontiguousarray(ea).ravel(),
            np.ascontiguousarray(da).ravel(),
            self._table,
            self._centers,
            out.reshape(-1),
        )
        return float(out) if out.ndim == 0 else out


_CLAUSE = r"\(?\s*(\w+)\s+IS\s+(\w+)\s*\)?"
_RULE_RE = re.compile(rf"^IF\s+{_CLAUSE}\s+AND\s+{_CLAUSE}\s+THEN\s+{_CLAUSE}$", re.IGNORECASE)
_EXPECTED = "expected 'IF e IS <set> AND de IS <set> THEN u IS <set>'"


def _set_index(name: str, var: str, lineno: int, allow_none: bool = False) -> int:
    upper = name.upper()
    if allow_none and upper == "NONE":
        return _NO_RULE
    if upper not in SET_NAMES:
        extra = " or none" if allow_none else ""
        raise ValueError(
            f"line {lineno}: unknown set {name!r} for {var}; expected one of {', '.join(SET_NAMES)}{extra}"
        )
    return SET_NAMES.index(upper)


def _parse_rules(text: str) -> np.ndarray:
    if not isinstance(text, str):
        raise ValueError(f"rule text must be a str, got {type(text).__name__}")
    table = np.full((7, 7), _NO_RULE, dtype=np.int64)
    seen: dict[tuple[int, int], tuple[int, int]] = {}  # (i, j) -> (output, line)
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _RULE_RE.match(line)
        if m is None:
            raise ValueError(f"line {lineno}: {_EXPECTED}, got {line!r}")
        (v1, s1), (v2, s2), (v3, s3) = m.group(1, 2), m.group(3, 4), m.group(5, 6)
        names = (v1.lower(), v2.lower())
        if names == ("de", "e"):  # allow either order of the two premises
            (v1, s1), (v2, s2) = (v2, s2), (v1, s1)
        elif names != ("e", "de"):
            raise ValueError(f"line {lineno}: premises must be about e and de, got {v1!r} and {v2!r}; {_EXPECTED}")
        if v3.lower() != "u":
            raise ValueError(f"line {lineno}: the consequent must be about u, got {v3!r}; {_EXPECTED}")
        i, j = _set_index(s1, "e", lineno), _set_index(s2, "de", lineno)
        o = _set_index(s3, "u", lineno, allow_none=True)
        if (i, j) in seen and seen[(i, j)][0] != o:
            prev, prev_line = seen[(i, j)]
            raise ValueError(
                f"line {lineno}: e IS {SET_NAMES[i]} AND de IS {SET_NAMES[j]} already has "
                f"output {_output_name(prev)} (line {prev_line}); a pair takes one output"
            )
        seen[(i, j)] = (o, lineno)
        table[i, j] = o
    if (table == _NO_RULE).all():
        raise ValueError(f"the rule text holds no rule; {_EXPECTED} on each line")
    return table


def _output_name(o: int) -> str:
    return "none" if o == _NO_RULE else SET_NAMES[o]


def table_to_text(table) -> str:
    """Write a rule table as one ``IF e IS .. AND de IS .. THEN u IS ..`` line per pair.

    Row-major (e NB..PB, then de NB..PB); -1 entries are written as ``u IS none``, so
    ``RuleBase.from_text(table_to_text(t), c).table`` equals ``t``.
    """
    arr = _check_table(table)
    lines = ["# e: error, de: change of error, u: output; sets " + " ".join(SET_NAMES)]
    for (i, j), o in np.ndenumerate(arr):
        lines.append(f"IF e IS {SET_NAMES[i]} AND de IS {SET_NAMES[j]} THEN u IS {_output_name(int(o))}")
    return "\n".join(lines) + "\n"
