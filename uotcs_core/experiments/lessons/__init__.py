"""Lessons: instructor presets in ``lessons/*.toml``, validated on load, runnable headless.

A lesson fixes a rig (parameter overrides, model, eq. (8) balance), a start, a controller
(and optionally a second one for the lab's ghost), the saturation, a time-tagged setpoint
schedule, which lab controls are shown or locked, markdown text, and expected outcomes
the student can check. A lesson may name a scenario (``scenario = "fig11"``, ``curve =
"a1"``): it then inherits that curve's rig, start, steps and controller from
``uotcs_core.scenarios`` and overrides only what it sets. The keys are declared in
``lesson_schema`` and documented in ``docs/lessons.md``.

For the browser lab:

* ``load_lesson(name_or_path)`` / ``load_lessons(directory)`` -> lessons, errors;
  ``list_lessons()``. Every problem is a :class:`LessonError` (a ``ValueError``).
* A :class:`Lesson` carries what to install: ``base_params`` + ``model`` (``params`` is
  the result), ``x0()``, ``initial_thrust()``, ``controller``, ``compare``,
  ``saturation``, ``friction``, ``manual_thrust()``, ``controls``; and what to play:
  ``reference(t)`` (rad, NaN = no setpoint on that axis), ``progress(t)``.
* ``outcome_status(lesson, outcome, t, x, u, t_now=...)`` measures one expected outcome
  on a (growing) record, so the lab can tick it off live; ``run_lesson`` uses the same
  function on a headless run, so the lab and ``check`` agree.

Command line: ``uotcs lesson check [NAME_OR_PATH ...]`` validates, runs and prints the
outcomes (all shipped lessons by default; exit status 1 on any failure); ``uotcs lesson
list``; ``uotcs lesson gains KIND AXIS`` prints the gains a ``[controller.gains.AXIS]``
table may set.
"""

from __future__ import annotations

import math
import re
import time
import tomllib
from bisect import bisect_right
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ...control import ControllerConfig, Mixer, build_controller
from ...model.bench import plant as bench_plant
from ...model.equilibrium import resting_elevation, trim_thrust
from .schema import (
    MAX_LESSON_CHARS,
    AXES,
    CONTROL_NAMES,
    EPS,
    METRICS,
    MISSING,
    TOP_KEYS,
    Compare,
    Controls,
    InitialState,
    LessonError,
    Outcome,
    ScheduleEntry,
    check_table,
    checked_outcomes,
    compare_config,
    controller_config,
    inherited_defaults,
    rig_params,
    schedule_entries,
)
from ...metrics import step_metrics
from ...model.limits import LAB_STOPS
from ...model.params import Params
from ...signals import LIMITS
from ...simulation import Saturation, Trajectory, simulate, simulate_linear

__all__ = [
    "LESSON_DIR",
    "shipped_lessons_dir",
    "check_lesson",
    "lesson_path",
    "CONTROL_NAMES",
    "METRICS",
    "LessonError",
    "Lesson",
    "ScheduleEntry",
    "Outcome",
    "Controls",
    "Compare",
    "InitialState",
    "OutcomeStatus",
    "LessonRun",
    "load_lesson",
    "load_lessons",
    "list_lessons",
    "parse_lesson",
    "run_lesson",
    "outcome_status",
    "evaluate_outcomes",
]


def shipped_lessons_dir() -> Path:
    """The folder of the lessons that ship with the package (``uotcs_core.lesson_files``:
    the repository's ``lessons/`` in a checkout, package data in a wheel)."""
    from importlib.resources import files

    folder = files("uotcs_core.lesson_files")
    # A wheel installs unzipped, so this is a real folder; a zipped import would not be.
    if not isinstance(folder, Path):
        raise RuntimeError(
            f"the shipped lessons are not in a folder on disk ({folder!r}); install the "
            "package unzipped (pip install uotcs-lab)"
        )
    return folder


LESSON_DIR = shipped_lessons_dir()
STOPS = LAB_STOPS  # the rig's mechanical range, as in the lab


@dataclass(frozen=True)
class Lesson:
    """A validated lesson; build it with ``load_lesson`` (fields as in docs/lessons.md).

    ``params`` = ``base_params`` (first-model values, Lw already balanced) turned into
    the ``model``; angles in degrees, as in the file. ``linear``: the curve runs on the
    linearised model at the start (fig. 6), which the lab cannot show live. ``plant``:
    the rig flown, "paper" (ideal) or "bench" (``uotcs_core.model.bench.PLANTS``).
    ``flight``: the design studio's test this lesson flies (``studio_lessons.flight_lesson``),
    whose ramps, torque pulses and faults the run plays too; None for a lesson from a file.
    ``mystery``: the set a tab's hidden fault is drawn from (``mystery.Assignment``), or None.
    """

    name: str
    path: Path | None
    title: str
    summary: str
    group: str
    intro: str
    tasks: tuple[str, ...]
    questions: tuple[str, ...]
    scenario: str | None
    curve: str | None
    base_params: Params
    model: str
    params: Params
    initial: InitialState
    controller: ControllerConfig
    compare: Compare | None
    saturation: Saturation
    friction: tuple[float, float, float]
    schedule: tuple[ScheduleEntry, ...]
    duration_s: float
    controls: Controls
    outcomes: tuple[Outcome, ...]
    linear: bool = False
    plant: str = "paper"
    flight: object = None
    mystery: object = None  # the [mystery] table: a mystery.Assignment (seed 0) or None

    def x0(self) -> np.ndarray:
        """Start state (travel, elevation, pitch, rates) in rad, rad/s."""
        i = self.initial
        return np.radians([i.travel_deg, i.elevation_deg, i.pitch_deg, 0.0, 0.0, 0.0])

    def initial_thrust(self) -> float:
        """Per-motor thrust [N] that holds a ``held`` start (0 when the rig starts at rest)."""
        i = self.initial
        if not i.held:
            return 0.0
        return max(0.0, trim_thrust(self.params, math.radians(i.elevation_deg), math.radians(i.pitch_deg)))

    def manual_thrust(self) -> tuple[float, float] | None:
        """(Ff, Fb) [N] when both axes are manual (the lab's thrust sliders), else None."""
        c = self.controller
        if c.elevation != "manual" or c.pitch != "manual":
            return None
        u_e, u_p = (c.gains.get(a, {}).get("u", 0.0) for a in ("elevation", "pitch"))
        return Mixer(c.share).mix(u_e, u_p)

    @property
    def step_times(self) -> tuple[float, ...]:
        return self._times

    def setpoints(self, k: int) -> np.ndarray:
        """Setpoints (travel, elevation, pitch) [rad] after ``k`` schedule entries (k = 0:
        before the first); NaN = no setpoint (travel without a travel controller, pitch
        under a travel controller)."""
        return self._refs[k].copy()

    def _all_setpoints(self) -> tuple[np.ndarray, ...]:
        """The setpoints after 0, 1, … n entries, in one pass (linear in the schedule)."""
        travel_on = self.controller.travel != "off"
        i = self.initial
        ref = [
            math.radians(i.travel_deg) if travel_on else math.nan,
            math.radians(i.elevation_deg),
            math.nan if travel_on else math.radians(i.pitch_deg),
        ]
        out = [np.array(ref)]
        for entry in self.schedule:
            for j, axis in enumerate(AXES):
                v = getattr(entry, f"{axis}_deg")
                if v is not None:
                    ref[j] = math.radians(v)
            out.append(np.array(ref))
        return tuple(out)

    def progress(self, t: float) -> int:
        """How many schedule entries have taken effect at time ``t`` [s]."""
        return bisect_right(self.step_times, float(t) + EPS)

    def reference(self, t: float) -> np.ndarray:
        """The scheduled setpoints at time ``t`` [s] since the start, rad (piecewise constant)."""
        return self._refs[self.progress(t)]

    def window(self, after_step: int) -> tuple[float, float]:
        """(start, end) [s] of the measuring window of step ``after_step``."""
        times = (0.0,) + self.step_times + (self.duration_s,)
        return times[after_step], times[after_step + 1]

    def __post_init__(self):
        # Cached for reference(t), which the simulator calls every controller period.
        object.__setattr__(self, "_times", tuple(e.t_s for e in self.schedule))
        object.__setattr__(self, "_refs", self._all_setpoints())


# --------------------------------------------------------------------------- building
def parse_lesson(text: str, file="<lesson>", name: str = "lesson") -> Lesson:
    """Validate lesson TOML ``text`` and build the lesson.

    Parameters
    ----------
    text : str
        The file's content.
    file : str or Path
        Where it came from; only used in messages and as ``Lesson.path``.
    name : str
        The lesson's name (``load_lesson`` uses the file stem).

    Returns
    -------
    Lesson

    Raises
    ------
    LessonError
        Bad TOML, an unknown key, a wrong type, an out-of-range value or inconsistent keys;
        the message names ``file``, the dotted key, the value and what is allowed.
    """
    try:
        if len(text) > MAX_LESSON_CHARS:
            raise LessonError(
                file, "(file)", f"{len(text)} characters", "too large", f"at most {MAX_LESSON_CHARS} characters"
            ) from None
        data = tomllib.loads(text)
    except RecursionError:
        raise LessonError(
            file,
            "(file)",
            "(nested arrays or tables)",
            "nested too deeply to read",
            "a lesson as docs/lessons.md describes: tables two or three levels deep",
        ) from None
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        line = int(m.group(1)) if m else 0
        lines = text.splitlines()
        value = lines[line - 1].strip() if 0 < line <= len(lines) else ""
        raise LessonError(
            file,
            f"line {line}",
            value,
            f"not valid TOML ({exc})",
            'TOML syntax, e.g. duration_s = 20.0, title = "Text", [[schedule]]',
        ) from None
    try:
        top = check_table(file, "", data, TOP_KEYS)
    except RecursionError:
        raise LessonError(
            file,
            "(file)",
            "(nested arrays or tables)",
            "nested too deeply",
            "tables two or three levels deep, as docs/lessons.md describes",
        ) from None
    inh = inherited_defaults(file, top)
    if "title" not in top and inh["title"] is None:
        raise LessonError(file, "title", MISSING, "required key is missing", "a string")
    lw_given = "Lw" in top.get("params", {})
    if lw_given and "balance_at_deg" in top:
        raise LessonError(
            file,
            "balance_at_deg",
            top["balance_at_deg"],
            "conflicts with params.Lw",
            "either params.Lw or balance_at_deg",
        )
    if top.get("plant", "paper") != "paper" and inh["linear"]:
        raise LessonError(
            file,
            "plant",
            top["plant"],
            "a linearised-model lesson flies the paper's ideal rig",
            "'paper' (or leave it out) with this scenario",
        )
    model = top.get("model", inh["model"])
    # An explicit Lw replaces a balance inherited from the scenario.
    base, params = rig_params(file, top, model, top.get("balance_at_deg", None if lw_given else inh["balance"]))
    initial = {**inh["initial"], **top.get("initial", {})}
    lim = LIMITS["elevation"]
    initial.setdefault("elevation_deg", min(max(math.degrees(resting_elevation(params)), lim.lo), lim.hi))
    config = controller_config(file, "controller", top.get("controller", {}), inh["controller"])
    sat_on, f_max = inh["saturation"]
    sat = top.get("saturation", {})
    duration = top.get("duration_s", inh["duration"])
    ctl = top.get("controls", {})
    lesson = Lesson(
        name=name,
        path=None if file == "<lesson>" else Path(file),
        title=top.get("title", inh["title"]),
        summary=top.get("summary", inh["summary"]),
        group=top.get("group", "Lessons"),
        intro=top.get("intro", inh["intro"]),
        tasks=top.get("tasks", ()),
        questions=top.get("questions", ()),
        scenario=top.get("scenario"),
        curve=inh["curve"].label if inh["curve"] else None,
        base_params=base,
        model=model,
        params=params,
        initial=InitialState(**initial),
        controller=config,
        compare=compare_config(file, top, inh, config),
        saturation=Saturation(sat.get("enabled", sat_on), sat.get("f_max_N", f_max)),
        friction=tuple(top.get("friction", {}).get(a, 0.0) for a in AXES),
        schedule=schedule_entries(file, top["schedule"], duration, config) if "schedule" in top else inh["schedule"],
        duration_s=duration,
        controls=Controls(frozenset(ctl.get("shown", CONTROL_NAMES)), frozenset(ctl.get("locked", ()))),
        outcomes=(),
        linear=inh["linear"],
        plant=top.get("plant", "paper"),
        mystery=_mystery(file, top["mystery"], duration, name) if "mystery" in top else None,
    )
    # Outcomes are checked against the built lesson: its schedule, setpoints and ghost.
    return replace(lesson, outcomes=checked_outcomes(file, top.get("outcomes", ()), lesson))


def _mystery(file, table: dict, duration: float, name: str):
    """The [mystery] table as an Assignment (its onsets before the run ends)."""
    from ..mystery import Assignment

    lo, hi = table["onset_s"]
    if hi >= duration:
        raise LessonError(
            file,
            "mystery.onset_s",
            list(table["onset_s"]),
            "ends after the run",
            f"a range [from, to] with to < duration_s = {duration:g} s",
        )
    return Assignment.checked(
        table["faults"],
        (lo, hi),
        {k: v for k, v in table.items() if k in ("loss_pct", "friction_Nms", "bias_deg")},
        lesson=name,
    )


# --------------------------------------------------------------------------- loading
def lesson_path(name_or_path, directory: str | Path = LESSON_DIR) -> Path:
    """The file of a lesson name (``directory/NAME.toml``) or path; LessonError if there is none."""
    text = str(name_or_path)
    path = Path(text)
    if path.suffix == ".toml" or "/" in text or "\\" in text:
        if not path.is_file():
            raise LessonError(path, "(file)", text, "no such lesson file", "an existing .toml file")
        return path
    path = Path(directory) / f"{text}.toml"
    if not path.is_file():
        raise LessonError(
            directory,
            "lesson",
            text,
            "unknown lesson",
            "one of " + (", ".join(list_lessons(directory)) or "(none)") + ", or a path to a .toml file",
        )
    return path


def load_lesson(name_or_path, directory: str | Path = LESSON_DIR) -> Lesson:
    """Load and validate one lesson.

    Parameters
    ----------
    name_or_path : str or Path
        A lesson name (``directory/NAME.toml``) or a path to a ``.toml`` file.
    directory : str or Path
        Where names are looked up (default ``LESSON_DIR``, the repository's ``lessons/``).

    Returns
    -------
    Lesson

    Raises
    ------
    LessonError
        Unknown name (the message lists the known ones), unreadable file, or an invalid lesson.
    """
    path = lesson_path(name_or_path, Path(directory))
    try:
        size = path.stat().st_size
        if size > 4 * MAX_LESSON_CHARS:  # never read a huge file into memory (4 bytes per character at most)
            raise LessonError(path, "(file)", f"{size} bytes", "too large", f"at most {MAX_LESSON_CHARS} characters")
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LessonError(path, "(file)", str(path), f"cannot be read ({exc})", "a readable UTF-8 text file") from None
    return parse_lesson(text, path, path.stem)


def list_lessons(directory: str | Path = LESSON_DIR) -> list[str]:
    """Names of the lesson files in ``directory`` (sorted; not validated)."""
    # natural order, so that the picker lists fig6, fig7a, ..., fig10 as the paper does
    return sorted(
        (p.stem for p in Path(directory).glob("*.toml")),
        key=lambda n: [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", n)],
    )


def load_lessons(directory: str | Path = LESSON_DIR) -> tuple[dict[str, Lesson], dict[str, LessonError]]:
    """Every lesson in ``directory``, for the lab's picker.

    Returns
    -------
    lessons : dict
        Name -> Lesson, for every lesson that loads.
    errors : dict
        Name -> LessonError, for every one that does not (an error card each). A broken
        lesson never stops the others from loading.
    """
    lessons, errors = {}, {}
    for name in list_lessons(directory):
        path = Path(directory) / f"{name}.toml"
        try:
            lessons[name] = load_lesson(path)
        except LessonError as exc:
            errors[name] = exc
        except Exception as exc:  # a bug must become an error card, not take the lab down
            errors[name] = LessonError(
                path,
                "(lesson)",
                name,
                f"could not be loaded ({type(exc).__name__}: {exc})",
                "a lesson as described in docs/lessons.md",
            )
    return lessons, errors


# --------------------------------------------------------------------------- outcomes
@dataclass(frozen=True)
class OutcomeStatus:
    """Where an outcome stands: ``state`` "waiting" (its window has not begun),
    "measuring" (``value``/``passed`` so far) or "done" (final); ``value`` in the
    metric's unit (inf = never, e.g. not settled; NaN = not measurable)."""

    outcome: Outcome
    state: str
    value: float
    passed: bool | None
    t_start: float
    t_end: float

    def text(self) -> str:
        mark = {True: "PASS", False: "FAIL", None: "----"}[self.passed] if self.state == "done" else self.state
        unit = METRICS[self.outcome.metric][0]
        v = "never" if math.isinf(self.value) else f"{self.value:.4g} {unit}"
        return f"{mark:9s} {self.outcome.describe()}: measured {v}"


def _holds(value: float, op: str, target) -> bool:
    if math.isnan(value):
        return False
    if op == "between":
        return target[0] <= value <= target[1]
    return {"<": value < target, "<=": value <= target, ">": value > target, ">=": value >= target}[op]


def _measure(lesson: Lesson, o: Outcome, t, x, u, t0: float) -> float:
    at = t >= t0 - EPS
    if o.axis == "motors":
        if u is None:
            raise ValueError(f"metric {o.metric!r} needs the applied thrust u")
        uw, tw = u[at], t[at]
        if o.metric == "max_thrust_N":
            return float(np.max(uw))
        if o.metric == "effort":
            f = np.sum(uw**2, axis=1)
            return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(tw)))
        sat = lesson.saturation
        if not sat.enabled:
            return 0.0
        limited = np.any((np.abs(uw - sat.f_max) < 1e-6) | (np.abs(uw - sat.f_min) < 1e-6), axis=1)
        return 100.0 * float(np.mean(limited))
    j = AXES.index(o.axis)
    y = np.degrees(x[:, j])
    ref = math.degrees(lesson.setpoints(o.after_step)[j])
    if o.metric in ("max_value", "min_value", "max_abs_error"):
        yw = y[at]
        return float(
            {"max_value": np.max(yw), "min_value": np.min(yw), "max_abs_error": np.max(np.abs(ref - yw))}[o.metric]
        )
    # step_metrics needs a sample at or before t0 (it interpolates there)
    i0 = max(0, int(np.searchsorted(t, t0 + EPS, side="right")) - 1)
    tw, yw = t[i0:], y[i0:]
    y0 = float(np.interp(t0, tw, yw))
    # final_value does not depend on the reference: any nonzero step lets it be measured
    target = ref if math.isfinite(ref) and ref != y0 else y0 + 1.0
    try:
        return float(getattr(step_metrics(tw, yw, t_step=t0, y_final_ref=target), o.metric))
    except ValueError:
        return math.nan


def outcome_status(lesson: Lesson, outcome: Outcome, t, x, u=None, *, t_now: float | None = None) -> OutcomeStatus:
    """Measure ``outcome`` on a record that may still be growing (the lab calls it live).

    Parameters
    ----------
    lesson : Lesson
    outcome : Outcome
        One of ``lesson.outcomes``.
    t : array_like, shape (n,)
        Sample times in s since the lesson started (increasing).
    x : array_like, shape (n, >=3)
        Angles (travel, elevation, pitch) in rad in the first three columns (a
        ``Trajectory.x``, or the lab history's travel/elevation/pitch columns).
    u : array_like, shape (n, 2), optional
        Applied thrust (Ff, Fb) in N; needed for the ``motors`` metrics.
    t_now : float, optional
        Current lesson time, s (default ``t[-1]``): the window is final once it has passed.

    Returns
    -------
    OutcomeStatus
        Measured against the lesson's scheduled setpoints, over ``lesson.window(step)``.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    start, end = lesson.window(outcome.after_step)
    now = (float(t[-1]) if len(t) else 0.0) if t_now is None else float(t_now)
    if len(t) < 2 or t[-1] <= start + EPS or now <= start:
        return OutcomeStatus(outcome, "waiting", math.nan, None, start, end)
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    u = None if u is None else np.asarray(u, dtype=float).reshape(len(t), 2)
    keep = t <= end + EPS
    t, x = t[keep], x[keep]
    u = None if u is None else u[keep]
    value = _measure(lesson, outcome, t, x, u, start)
    state = "done" if now >= end - EPS else "measuring"
    return OutcomeStatus(outcome, state, value, _holds(value, outcome.op, outcome.value), start, end)


def evaluate_outcomes(lesson: Lesson, t, x, u=None, *, compare=None, t_now=None) -> tuple[OutcomeStatus, ...]:
    """Every outcome of ``lesson``, as ``outcome_status`` measures it.

    ``t``, ``x``, ``u`` and ``t_now`` as there, for the main helicopter; ``compare`` =
    ``(x, u)`` of the ghost on the same ``t`` (None: its outcomes stay "waiting").
    """
    out = []
    for o in lesson.outcomes:
        if o.of == "compare":
            cx, cu = compare if compare is not None else (None, None)
            if cx is None:
                out.append(OutcomeStatus(o, "waiting", math.nan, None, *lesson.window(o.after_step)))
                continue
            out.append(outcome_status(lesson, o, t, cx, cu, t_now=t_now))
        else:
            out.append(outcome_status(lesson, o, t, x, u, t_now=t_now))
    return tuple(out)


# --------------------------------------------------------------------------- running
@dataclass
class LessonRun:
    """A headless run: the main trajectory, the ghost's (or None), and the outcomes."""

    lesson: Lesson
    trajectory: Trajectory
    compare: Trajectory | None
    results: tuple[OutcomeStatus, ...]

    @property
    def passed(self) -> bool:
        return all(r.state == "done" and r.passed for r in self.results)


def _simulate(lesson: Lesson, config: ControllerConfig, duration: float) -> Trajectory:
    params, x0 = lesson.params, lesson.x0()
    controller = build_controller(params, config, saturation=lesson.saturation, initial_thrust=lesson.initial_thrust())
    if lesson.linear:
        from ...model.linearization import linearize

        A, B = linearize(params, x0, np.zeros(2))
        traj = simulate_linear(
            A,
            B,
            x0,
            np.zeros(2),
            x0,
            duration,
            controller=controller,
            reference=lesson.reference,
            saturation=lesson.saturation,
        )
    else:
        rig = bench_plant(lesson.plant)  # the bench's friction adds to the lesson's (the lab's too)
        f0 = lesson.initial_thrust()
        test = lesson.flight  # a studio test's ramps, pulses and faults, as run_test plays them
        traj = simulate(
            params,
            x0,
            duration,
            controller=controller,
            reference=lesson.reference if test is None else test.reference,
            saturation=lesson.saturation,
            friction=np.add(lesson.friction, rig.friction),
            stops=STOPS,
            actuators=rig.actuators,
            sensors=rig.sensors,
            rotor_start=(f0, f0),
            disturbance=None if test is None else test.disturbance(),
            fault=None if test is None else test.fault_hook(),
        )
    traj.meta.update(lesson=lesson.name)
    return traj


def run_lesson(lesson: Lesson, duration: float | None = None) -> LessonRun:
    """Run a lesson headless, the ghost too, and measure every expected outcome.

    Parameters
    ----------
    lesson : Lesson
    duration : float, optional
        Seconds to simulate (default ``lesson.duration_s``). Shorter runs leave the later
        windows "measuring" (and ``LessonRun.passed`` False).

    Returns
    -------
    LessonRun
        Nonlinear model with the lab's mechanical stops (the linearised one for ``linear``
        lessons) on the lesson's ``plant`` (rotor lag and encoders on the bench), controllers from ``build_controller``, setpoints from ``lesson.reference``.
    """
    T = lesson.duration_s if duration is None else float(duration)
    main_traj = _simulate(lesson, lesson.controller, T)
    ghost = _simulate(lesson, lesson.compare.config, T) if lesson.compare is not None else None
    results = evaluate_outcomes(
        lesson,
        main_traj.t,
        main_traj.x,
        main_traj.u,
        t_now=T,
        compare=(ghost.x, ghost.u) if ghost is not None else None,
    )
    return LessonRun(lesson, main_traj, ghost, results)


# --------------------------------------------------------------------------- command line
def check_lesson(target, directory: str | Path = LESSON_DIR) -> bool:
    """Load ``target`` (a name in ``directory`` or a path), run it headless and print its
    outcomes; returns whether it passed. A broken lesson prints one ERROR line."""
    try:
        lesson = load_lesson(target, directory)
    except LessonError as exc:
        print(f"ERROR {exc}")
        return False
    t0 = time.perf_counter()
    try:
        run = run_lesson(lesson)
    except ValueError as exc:  # e.g. a simulation that diverges
        print(f"ERROR {lesson.name}: loaded, but the run failed: {exc}")
        return False
    print(f"{lesson.name}: {lesson.title} ({lesson.duration_s:g} s simulated in {time.perf_counter() - t0:.2f} s)")
    for r in run.results:
        print(f"  {r.text()}")
    if not lesson.outcomes:
        print("  (no expected outcomes)")
    return run.passed
