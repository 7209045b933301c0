"""The gradebook import files of a small class, as docs/gradebook.md shows them.

Two students (hub user names ``ann`` and ``bob``) fly a lesson with three expected
outcomes and take part in one mystery fault round; a third tab has no name. The rows are
built from the lab's own dataclasses (``Row``, ``Progress``, ``OutcomeStatus``,
``RoundResult``) and the round's scores by ``uotcs_core.experiments.mystery.score``, then
written by ``uotcs_lab.classroom.gradebook``. Prints the Moodle file, the Canvas file and
the tabs left out.

Run: ``python benchmarks/gradebook_example.py``.
"""

from __future__ import annotations

from uotcs_core.experiments.lessons import Outcome, OutcomeStatus
from uotcs_core.experiments.mystery import Diagnosis, Draw, score
from uotcs_lab.classroom.gradebook import canvas_csv, moodle_csv, scores
from uotcs_lab.classroom.overview import Progress, Row, RoundResult

OUTCOMES = (
    Outcome("elevation", "overshoot_pct", "<=", 5.0),
    Outcome("elevation", "settling_time_s", "<=", 10.0),
    Outcome("pitch", "steady_state_error", "between", (-0.5, 0.5)),
)


def _progress(states: list[tuple[str, bool | None]], t: float) -> Progress:
    """The lesson "Elevation step" 60 s long, its three outcomes in ``states`` ((state, passed))."""
    statuses = tuple(OutcomeStatus(o, state, 1.0, passed, 5.0, 60.0) for o, (state, passed) in zip(OUTCOMES, states))
    return Progress("elevation_step", "Elevation step", 1, 1, 1, t, 60.0, statuses)


def class_rows() -> list[Row]:
    truth_ann = Draw("front rotor thrust loss", 12.0, 30.0)
    truth_bob = Draw("pitch encoder bias", 20.0, -2.0)
    answer_ann = Diagnosis.checked("front rotor", "thrust loss", 12.4, 45.0)  # size 50 % off: 3 of 4
    answer_bob = Diagnosis.checked("pitch encoder", "bias", 20.5, -2.2)  # all four right
    round_id = "10:15:00 #1a2b"
    return [
        # ann: 2 of 3 outcomes passed (one failed), a diagnosis with the size wrong
        Row(
            "tab 0.1",
            _progress([("done", True), ("done", True), ("done", False)], 60.0),
            name="ann",
            mystery=RoundResult(round_id, answer_ann, score(truth_ann, answer_ann), truth_ann),
        ),
        # bob's first tab: 1 passed, 1 failed, 1 still measuring (not passed)
        Row("tab 0.2", _progress([("done", True), ("done", False), ("measuring", True)], 40.0), name="bob"),
        # bob's second tab: all 3 passed (his best), and the round's diagnosis all right
        Row(
            "tab 0.3",
            _progress([("done", True), ("done", True), ("done", True)], 60.0),
            name="bob",
            mystery=RoundResult(round_id, answer_bob, score(truth_bob, answer_bob), truth_bob),
        ),
        # a tab without a name: no gradebook can match it
        Row("tab 0.4", _progress([("done", True), ("waiting", None), ("waiting", None)], 10.0)),
    ]


def main() -> None:
    rows = class_rows()
    print("--- uotcs_moodle_grades.csv ---")
    print(moodle_csv(rows).decode("utf-8"), end="")
    print("--- uotcs_canvas_grades.csv ---")
    print(canvas_csv(rows).decode("utf-8"), end="")
    print(f"--- skipped (no name): {', '.join(scores(rows)[2]) or 'none'}")


if __name__ == "__main__":
    main()
