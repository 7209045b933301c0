"""The class overview's rows as JSON, for the course service (``app.classroom.course_service``).

Worker processes of one lab hand each other ``Row`` objects as pickles (``app.server.class_hub``):
they trust each other. A student's lab on JupyterHub sends its rows to the course service
over HTTP, and the service must trust nothing it receives -- a pickle from a student would
run the student's code in the instructor's service. So the rows travel as plain JSON
(:func:`rows_to_json`) and come back through :func:`rows_from_json`, which rebuilds only
the dataclasses the overview knows, checks every field's type, bounds every string and
list, and checks the values the overview later looks up (an outcome's metric, axis and
operator; a diagnosis as ``Diagnosis.checked`` takes it; a draw's fault). Anything else is
a :class:`WireError` naming the field and what is allowed, and nothing of the message is kept.
"""

from __future__ import annotations

import math

from uotcs_core.experiments.lessons import METRICS, OutcomeStatus
from uotcs_core.experiments.lessons.schema import OPS, OUTCOME_AXES, Outcome
from uotcs_core.experiments.mystery import CHOICES, NONE, Diagnosis, Draw, MysteryError, Score

from .overview import Progress, Row, RoundResult

__all__ = ["WireError", "rows_to_json", "rows_from_json", "MAX_ROWS", "MAX_TEXT"]

MAX_ROWS = 64  # a student's lab has a few tabs (its --max-sessions caps them far lower)
MAX_STATUSES = 64  # outcomes of one lesson
MAX_TEXT = 200  # characters of any text: a lesson's title, a tab's id, an outcome's label
STATES = ("waiting", "measuring", "done")


class WireError(ValueError):
    """A row the service cannot take: which field, what it was, and what is allowed."""


# ------------------------------------------------------------------ out
def _outcome(o: Outcome) -> dict:
    value = list(o.value) if isinstance(o.value, tuple) else o.value
    return {
        "axis": o.axis,
        "metric": o.metric,
        "op": o.op,
        "value": value,
        "after_step": o.after_step,
        "of": o.of,
        "label": o.label,
    }


def _status(s: OutcomeStatus) -> dict:
    return {
        "outcome": _outcome(s.outcome),
        "state": s.state,
        "value": s.value,
        "passed": s.passed,
        "t_start": s.t_start,
        "t_end": s.t_end,
    }


def _progress(p: Progress | None) -> dict | None:
    if p is None:
        return None
    fields = {k: getattr(p, k) for k in ("name", "title", "run", "step", "steps", "t", "duration")}
    return {**fields, "statuses": [_status(s) for s in p.statuses]}


def _plain(obj, names: tuple) -> dict | None:
    return None if obj is None else {k: getattr(obj, k) for k in names}


_DIAGNOSIS = ("component", "kind", "t_s", "size")
_SCORE = ("component", "kind", "onset", "size", "correct", "onset_error_s", "size_error")
_DRAW = ("name", "t_s", "size")


def _round(r: RoundResult | None) -> dict | None:
    if r is None:
        return None
    return {
        "round": r.round,
        "answer": _plain(r.answer, _DIAGNOSIS),
        "score": _plain(r.score, _SCORE),
        "truth": _plain(r.truth, _DRAW),
        "ended": r.ended,
    }


def rows_to_json(rows) -> list[dict]:
    """``rows`` (``Row``) as JSON-able dicts (NaN and inf stay floats: Python's json writes them)."""
    return [
        {"tab": r.tab, "progress": _progress(r.progress), "name": r.name, "mystery": _round(r.mystery)} for r in rows
    ]


# ------------------------------------------------------------------ in
def _get(d, key: str, where: str):
    if not isinstance(d, dict):
        raise WireError(f"{where}: a {type(d).__name__}; allowed: an object")
    if key not in d:
        raise WireError(f"{where}.{key} is missing")
    return d[key]


def _text(d, key: str, where: str, allowed=None) -> str:
    v = _get(d, key, where)
    if not isinstance(v, str) or len(v) > MAX_TEXT:
        shown = f"{len(v)} characters" if isinstance(v, str) else type(v).__name__
        raise WireError(f"{where}.{key}: {shown}; allowed: text of at most {MAX_TEXT} characters")
    if allowed is not None and v not in allowed:
        raise WireError(f"{where}.{key} {v[:40]!r} is unknown; allowed: {', '.join(allowed)}")
    return v


def _number(d, key: str, where: str) -> float:
    v = _get(d, key, where)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise WireError(f"{where}.{key}: a {type(v).__name__}; allowed: a number")
    return float(v)


def _whole(d, key: str, where: str, lo: int = 0, hi: int = 10**9) -> int:
    v = _get(d, key, where)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise WireError(f"{where}.{key}: {v!r:.40}; allowed: a whole number from {lo} to {hi}")
    return v


def _flag(d, key: str, where: str, optional: bool = False) -> bool | None:
    v = _get(d, key, where)
    if not (isinstance(v, bool) or (optional and v is None)):
        raise WireError(f"{where}.{key}: {v!r:.40}; allowed: true or false" + (" or null" if optional else ""))
    return v


def _list(v, where: str, most: int) -> list:
    if not isinstance(v, list) or len(v) > most:
        shown = f"{len(v)} items" if isinstance(v, list) else type(v).__name__
        raise WireError(f"{where}: {shown}; allowed: a list of at most {most}")
    return v


def _outcome_in(d, where: str) -> Outcome:
    op = _text(d, "op", where, OPS)
    raw = _get(d, "value", where)
    if op == "between":
        pair = _list(raw, f"{where}.value", 2)
        if len(pair) != 2:
            raise WireError(f"{where}.value: {len(pair)} numbers; allowed: two for 'between'")
        value = tuple(_number({"v": x}, "v", f"{where}.value") for x in pair)
    else:
        value = _number(d, "value", where)
    return Outcome(
        _text(d, "axis", where, OUTCOME_AXES),
        _text(d, "metric", where, tuple(METRICS)),
        op,
        value,
        _whole(d, "after_step", where, 0, 1000),
        _text(d, "of", where, ("main", "compare")),
        _text(d, "label", where),
    )


def _status_in(d, where: str) -> OutcomeStatus:
    return OutcomeStatus(
        _outcome_in(_get(d, "outcome", where), f"{where}.outcome"),
        _text(d, "state", where, STATES),
        _number(d, "value", where),
        _flag(d, "passed", where, optional=True),
        _number(d, "t_start", where),
        _number(d, "t_end", where),
    )


def _progress_in(d, where: str) -> Progress | None:
    if d is None:
        return None
    statuses = _list(_get(d, "statuses", where), f"{where}.statuses", MAX_STATUSES)
    duration = _number(d, "duration", where)
    if not math.isfinite(duration) or duration < 0:
        raise WireError(f"{where}.duration: {duration}; allowed: a finite time from 0 s")
    return Progress(
        _text(d, "name", where),
        _text(d, "title", where),
        _whole(d, "run", where),
        _whole(d, "step", where, 0, 10**6),
        _whole(d, "steps", where, 0, 10**6),
        _number(d, "t", where),
        duration,
        tuple(_status_in(s, f"{where}.statuses[{k}]") for k, s in enumerate(statuses)),
    )


def _round_in(d, where: str) -> RoundResult | None:
    if d is None:
        return None
    answer = _get(d, "answer", where)
    if answer is not None:
        a = f"{where}.answer"
        try:
            answer = Diagnosis.checked(
                _text(answer, "component", a),
                _text(answer, "kind", a),
                _number(answer, "t_s", a),
                _number(answer, "size", a),
            )
        except MysteryError as exc:
            raise WireError(f"{a}: {exc}") from None
    score = _get(d, "score", where)
    if score is not None:
        s = f"{where}.score"
        score = Score(
            *(bool(_flag(score, k, s)) for k in _SCORE[:5]),
            _number(score, "onset_error_s", s),
            _number(score, "size_error", s),
        )
    truth = _get(d, "truth", where)
    if truth is not None:
        t = f"{where}.truth"
        truth = Draw(_text(truth, "name", t, (NONE, *CHOICES)), _number(truth, "t_s", t), _number(truth, "size", t))
    return RoundResult(_text(d, "round", where), answer, score, truth, bool(_flag(d, "ended", where)))


def rows_from_json(data) -> list[Row]:
    """The rows a lab sent (:func:`rows_to_json`'s form), rebuilt and checked; WireError otherwise."""
    rows = []
    for k, d in enumerate(_list(data, "rows", MAX_ROWS)):
        where = f"rows[{k}]"
        rows.append(
            Row(
                _text(d, "tab", where),
                _progress_in(_get(d, "progress", where), f"{where}.progress"),
                False,
                _text(d, "name", where),
                _round_in(_get(d, "mystery", where), f"{where}.mystery"),
            )
        )
    return rows
