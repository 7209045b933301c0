"""Studio tests and lessons, each as the other: a lesson's test for the studio, and a
test as a lesson the browser lab can fly live ("fly it").

* ``lesson_as_test(lesson)``: the lesson's rig, start and setpoint schedule as a
  :class:`StudioTest` whose specs are the lesson's outcomes that the studio measures the
  same way (overshoot, settling and rise time of a step, "<" or "<=" a limit).
* ``flight_lesson(test, design)``: a :class:`Lesson` that flies ``test`` with ``design``
  on the lab's loop. The loop plays a lesson's setpoint schedule at the controller samples,
  on the lesson's rig, saturation, friction and start (``run_lesson`` is the same run
  headless). The lesson carries the test (``Lesson.flight``): its ramps, torque pulses
  and faults play live through the same hooks ``simulate`` takes (``app.flight_hooks``),
  so every test flies live exactly as ``run_test`` flies it headless. A rig without its
  stops or with changed actuators has no live counterpart in the lab: such a test is
  refused, with the reason.
"""

from __future__ import annotations

from dataclasses import replace

from ...control import ControllerConfig
from ...model.bench import PLANTS, plant as bench_plant
from ...model.limits import LAB_STOPS
from ..lessons.schema import Controls, InitialState, ScheduleEntry
from ..lessons import Lesson
from .specs import Spec, check_specs
from .tests import SetpointChange, StudioTest
from .run import travel_kind_for

__all__ = ["lesson_as_test", "flight_lesson", "flight_problem", "FLIGHT_NAME"]

FLIGHT_NAME = "studio-flight"
# lesson outcome metric -> studio spec metric (the same definition, through step_metrics)
_SPEC_OF = {"overshoot_pct": "overshoot_pct", "settling_time_s": "settling_time_s", "rise_time_s": "rise_time_s"}


# ---------------------------------------------------------------------------- lesson -> test
def lesson_as_test(lesson: Lesson) -> StudioTest:
    """The lesson as a studio test (ValueError if it has none: a linear-model lesson, or a
    schedule the studio cannot measure)."""
    if lesson.linear:
        raise ValueError(f"lesson {lesson.name!r} runs on the linearised model; the studio tests the nonlinear rig")
    i = lesson.initial
    changes = tuple(
        SetpointChange(axis, e.t_s, getattr(e, f"{axis}_deg"))
        for e in lesson.schedule
        for axis in ("travel", "elevation", "pitch")
        if getattr(e, f"{axis}_deg") is not None
    )
    if any(c.axis == "travel" for c in changes):  # the travel loop sets the pitch
        changes = tuple(c for c in changes if c.axis != "pitch")
    test = StudioTest(
        f"lesson:{lesson.name}",
        lesson.title,
        lesson.summary,
        duration_s=lesson.duration_s,
        params=lesson.params,
        initial=(i.travel_deg, i.elevation_deg, i.pitch_deg),
        held=i.held,
        plant=bench_plant(lesson.plant),
        saturation=lesson.saturation,
        friction=tuple(lesson.friction),
        changes=changes,
    )
    return replace(test, specs=_lesson_specs(lesson, test))


def _lesson_specs(lesson: Lesson, test: StudioTest) -> tuple[Spec, ...]:
    """The outcomes "metric < / <= limit" of a step, as specs at that step's event."""
    events = test.events()
    out = []
    for o in lesson.outcomes:
        if o.metric not in _SPEC_OF or o.op not in ("<", "<=") or o.of != "main" or o.after_step < 1:
            continue
        t_step = lesson.schedule[o.after_step - 1].t_s
        event = next(
            (
                e.index
                for e in events
                if isinstance(e.item, SetpointChange) and e.item.axis == o.axis and abs(e.t_s - t_step) < 1e-9
            ),
            None,
        )
        if event is None:
            continue
        spec = Spec(_SPEC_OF[o.metric], o.axis, float(o.value), event, o.describe())
        try:
            check_specs([spec], test, events)
        except ValueError:  # e.g. a "step" to where the rig already was
            continue
        out.append(spec)
    return tuple(out)


# ---------------------------------------------------------------------------- test -> lesson
def flight_problem(test: StudioTest, design: ControllerConfig) -> str | None:
    """Why the lab cannot fly ``test`` live exactly as ``run_test`` flies it (None: it can)."""
    if test.stops is not LAB_STOPS and test.stops != LAB_STOPS:
        return "it runs without the rig's mechanical stops (the live lab always has them)"
    if PLANTS.get(test.plant.name) != test.plant:
        return f"its rig {test.plant.name!r} changes the preset's actuators or sensors (the live lab flies the presets)"
    if not test.travel and getattr(design, "travel", "off") != "off":
        return "the design has a travel loop, the test no travel setpoint: choose 'travel controller: off'"
    return None


def flight_lesson(test: StudioTest, design: ControllerConfig, *, title: str | None = None) -> Lesson:
    """``test`` flown by ``design`` as a lesson for the lab's loop; ValueError with the
    reason (``flight_problem``) if the lab cannot fly it as the instant run does.

    The design gets the travel loop ``run_test`` adds to it when the test turns the rig.
    """
    problem = flight_problem(test, design)
    if problem is not None:
        raise ValueError(f"test {test.name!r} cannot be flown live: {problem}; its instant run is the reference")
    if test.travel and design.travel == "off":
        design = replace(design, travel=travel_kind_for(design))
    rig = test.rig()
    travel, elevation, pitch = test.start_deg()
    times = sorted({c.t_s for c in test.changes})
    schedule = tuple(ScheduleEntry(t, **{f"{c.axis}_deg": c.to_deg for c in test.changes if c.t_s == t}) for t in times)
    # The lab installs base_params turned into the model: the first model with the balanced
    # Lw is the rig itself; the second model's massless parts are set again, Lw kept.
    base = test.params.replace(Lw=rig.Lw)
    return Lesson(
        name=FLIGHT_NAME,
        path=None,
        title=title or f"Studio flight: {test.title}",
        summary=test.summary,
        group="studio",
        intro=(
            f"The studio flies the test **{test.title}** live, exactly as its instant run: the same rig, "
            "start, setpoints and controller, sample for sample. Nothing is locked: pause, speed and reset "
            "(which flies it again) change nothing of the numbers; any other change makes it another "
            "run, and the studio's check of the flight says so."
        ),
        tasks=(),
        questions=(),
        scenario=None,
        curve=None,
        base_params=base,
        model=test.model,
        params=rig,
        initial=InitialState(travel, elevation, pitch, test.held),
        controller=design,
        compare=None,
        saturation=test.saturation,
        friction=tuple(test.friction),
        schedule=schedule,
        duration_s=test.duration_s,
        controls=Controls(),
        outcomes=(),
        plant=test.plant.name,
        flight=test,
    )
