"""Instant runs of a studio test, their per-event metrics, and the run list.

``run_test(test, controller)`` flies one test headless (the nonlinear model, the test's
rig, faults and disturbances; 60 s of simulated time in a fraction of a second) and
judges it against its specifications. A :class:`RunList` keeps runs side by side, exports
them (CSV, JSON) and gives back the design of any of them, so that a student can go back
to the controller that worked.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ...control import ControllerConfig, build_controller
from ...metrics import step_metrics
from ...model.bench import plant as bench_plant
from ...model.params import Params
from ...signals import AXES, DEFAULT_DT
from ...simulation import Trajectory, simulate
from .specs import RECOVERY_BAND_DEG, SpecResult, check_specs, evaluate_specs
from .tests import Event, SetpointChange, StudioTest, get_test

__all__ = [
    "TestRun",
    "RunList",
    "run_test",
    "judge",
    "RunTimeout",
    "measured_metrics",
    "event_metrics",
    "run_metrics",
    "controller_of",
    "config_to_dict",
    "config_from_dict",
    "travel_kind_for",
]


# ---------------------------------------------------------------------------- what each event measures
def _changes_axis(event: Event, axis: str) -> bool:
    return isinstance(event.item, SetpointChange) and event.item.axis == axis


def measured_metrics(event: Event, test: StudioTest) -> dict[str, tuple[str, ...]]:
    """The metric names an event measures per axis (``StudioTest.measured_metrics``)."""
    return test.measured_metrics(event)


def _window(traj: Trajectory, t0: float, t1: float):
    k0 = int(np.searchsorted(traj.t, t0 - 1e-9))
    k1 = int(np.searchsorted(traj.t, t1 + 1e-9, side="right"))
    return slice(k0, max(k1, k0 + 2))


def _final(t, y) -> float:
    """Time average of y over the window's last min(1 s, 5 %): ``step_metrics``' final value."""
    tail = min(1.0, 0.05 * float(t[-1] - t[0]))
    if tail <= 0:
        return float(y[-1])
    t_a = float(t[-1]) - tail
    keep = t > t_a
    tt = np.concatenate(([t_a], t[keep]))
    yy = np.concatenate(([np.interp(t_a, t, y)], y[keep]))
    return float(np.sum(0.5 * (yy[1:] + yy[:-1]) * np.diff(tt)) / tail)


def _recovery(t, e, band) -> float:
    outside = np.flatnonzero(np.abs(e) > band)
    if outside.size == 0:
        return 0.0
    k = int(outside[-1])
    return math.inf if k == len(t) - 1 else float(t[k + 1] - t[0])


def event_metrics(test: StudioTest, event: Event, traj: Trajectory) -> dict[str, dict[str, float]]:
    """{axis: {metric: value}} of one event over its window (degrees, seconds)."""
    w = _window(traj, event.t_s, event.end_s)
    t = traj.t[w]
    # the sample at the window's end already belongs to the next event's setpoints
    own = t < event.end_s - 1e-9 if event.end_s < traj.t[-1] - 1e-9 else np.ones(len(t), dtype=bool)
    out = {}
    for j, axis in enumerate(AXES):
        ref = np.degrees(traj.ref[w, j])
        if not np.all(np.isfinite(ref[own])):
            continue
        y = np.degrees(traj.x[w, j])
        e = ref - y
        if _changes_axis(event, axis):
            target = event.item.to_deg
            if abs(target - y[0]) > 1e-6:
                sm = step_metrics(t, y, t_step=float(t[0]), y_final_ref=target)
                m = {
                    "overshoot_pct": sm.overshoot_pct,
                    "settling_time_s": sm.settling_time_s,
                    "rise_time_s": sm.rise_time_s,
                    "steady_state_error_deg": abs(sm.steady_state_error),
                }
            else:  # a "change" to where the rig already is: nothing to overshoot or settle
                m = {
                    "overshoot_pct": 0.0,
                    "settling_time_s": 0.0,
                    "rise_time_s": 0.0,
                    "steady_state_error_deg": abs(target - _final(t, y)),
                }
            if event.kind == "ramp":
                during = t <= event.t_s + event.item.ramp_s + 1e-9
                m["tracking_error_deg"] = float(np.max(np.abs(e[during & own])))
            out[axis] = m
        elif not test.moving(axis, event.t_s, event.end_s):  # the axis holds its setpoint through the window
            tt, ee = t[own], e[own]
            out[axis] = {
                "steady_state_error_deg": abs(_final(tt, ee)),
                "max_deviation_deg": float(np.max(np.abs(ee))),
                "recovery_time_s": _recovery(tt, ee, RECOVERY_BAND_DEG),
            }
    return out


def run_metrics(test: StudioTest, traj: Trajectory) -> dict[str, dict[str, float]]:
    """Whole-run metrics: peak thrust (axis "motors") and time on the stops (per joint, "any")."""
    dt = float(traj.t[1] - traj.t[0])
    out = {"motors": {"peak_thrust_N": float(np.max(traj.u))}}
    on = np.zeros((len(traj.t), 3), dtype=bool)
    if test.stops is not None:
        lo, hi = test.stops.arrays()
        q = traj.x[:, :3]
        on = (q <= lo + 1e-9) | (q >= hi - 1e-9)
    # each sample stands for the step that follows it; the last one for nothing
    for j, axis in enumerate(AXES):
        out[axis] = {"time_on_stop_s": float(np.count_nonzero(on[:-1, j]) * dt)}
    out["any"] = {"time_on_stop_s": float(np.count_nonzero(on[:-1].any(axis=1)) * dt)}
    return out


# ---------------------------------------------------------------------------- designs
def travel_kind_for(config: ControllerConfig) -> str:
    """The travel loop a test that moves the travel adds to a design without one."""
    if config.elevation == "lqr":
        return "lqr"
    return "flc" if config.elevation in ("flc", "flc-linear") else "pid"


def config_to_dict(config: ControllerConfig) -> dict:
    """A ControllerConfig as plain JSON-able data (``config_from_dict`` reads it back)."""
    d = asdict(config)
    if not isinstance(d["rule_table"], str):
        d["rule_table"] = [list(r) for r in d["rule_table"]]
    return d


def config_from_dict(data: dict) -> ControllerConfig:
    data = dict(data)
    if not isinstance(data.get("rule_table", "mvw"), str):
        data["rule_table"] = tuple(tuple(int(v) for v in r) for r in data["rule_table"])
    return ControllerConfig(**data)


def controller_of(spec) -> ControllerConfig | object:
    """A ControllerConfig from a kind ("flc", or "pid,pd" = elevation, pitch), a
    ``FILE.py:Class`` string as a :class:`studio_user.UserSpec`, or the object as it is."""
    from .user import UserSpec, load_user_spec

    if isinstance(spec, (ControllerConfig, UserSpec)):
        return spec
    if isinstance(spec, type):
        return UserSpec(spec, getattr(spec, "__module__", "?"), spec.__name__)
    if isinstance(spec, str):
        if ".py:" in spec or spec.endswith(".py"):
            return load_user_spec(spec)
        kinds = [k.strip() for k in spec.split(",")]
        if len(kinds) not in (1, 2):
            raise ValueError(f"controller {spec!r}: a kind, or two kinds 'ELEVATION,PITCH' (e.g. 'pid,pd')")
        return ControllerConfig(kinds[0], kinds[-1])
    raise TypeError(f"controller must be a ControllerConfig, a kind, 'FILE.py:Class' or a class, got {spec!r}")


def anti_windup_words(design) -> str:
    """ "anti-windup on" or "anti-windup off" for a config; "" for a student's own class.
    Every table of a run says it: the paper's figures fly without it, a design by default
    with it, and the numbers of the same manoeuvre differ by it (issue 23)."""
    anti = getattr(design, "anti_windup", None)
    return "" if anti is None else f"anti-windup {'on' if anti else 'off'}"


def _label(design) -> str:
    from .user import UserSpec

    if isinstance(design, UserSpec):
        return design.label
    kinds = design.elevation if design.elevation == design.pitch else f"{design.elevation},{design.pitch}"
    return kinds + (f" + travel {design.travel}" if design.travel != "off" else "")


# ---------------------------------------------------------------------------- the run
@dataclass
class TestRun:
    """One run of a test: the trajectory, the metrics of every event and of the whole run,
    and the spec results. ``design`` is the ControllerConfig flown (a ``UserSpec`` for a
    student's own class)."""

    __test__ = False  # not a pytest test class

    test: StudioTest
    design: object
    label: str
    plant: str
    trajectory: Trajectory
    events: tuple
    event_metrics: list
    run_metrics: dict
    results: tuple[SpecResult, ...]
    elapsed_s: float = 0.0
    meta: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """All specs passed (a test without specs passes)."""
        return all(r.passed for r in self.results)

    def lines(self) -> list[str]:
        """One PASS/FAIL line per spec (``uotcs test``)."""
        return [r.line() for r in self.results]

    def metric_rows(self) -> list[dict]:
        """Every measured metric: one row per (event, axis, metric); event 0 = the whole run."""
        rows = [
            {"event": 0, "what": "whole run", "axis": a, "metric": k, "value": v}
            for a, m in self.run_metrics.items()
            for k, v in m.items()
        ]
        for ev, m in zip(self.events, self.event_metrics):
            rows += [
                {"event": ev.index, "what": ev.description, "axis": a, "metric": k, "value": v}
                for a, mm in m.items()
                for k, v in mm.items()
            ]
        return rows

    def to_dict(self) -> dict:
        """JSON-able summary: test, design, plant, specs with results, every metric."""
        from .user import UserSpec

        def num(v):
            return float(v) if math.isfinite(v) else None

        design = {"user": self.design.label} if isinstance(self.design, UserSpec) else config_to_dict(self.design)
        return {
            "test": self.test.name,
            "title": self.test.title,
            "label": self.label,
            "plant": self.plant,
            "design": design,
            "passed": self.passed,
            "elapsed_s": self.elapsed_s,
            "specs": [
                {
                    "spec": r.spec.describe(),
                    "metric": r.spec.metric,
                    "axis": r.spec.axis,
                    "max": num(r.spec.max),
                    "event": r.spec.event,
                    "measured": num(r.value),
                    "at_event": r.event,
                    "passed": r.passed,
                }
                for r in self.results
            ],
            "metrics": [{**row, "value": num(row["value"])} for row in self.metric_rows()],
        }


class RunTimeout(TimeoutError):
    """A run took longer than its ``timeout_s`` of wall time and was stopped."""


class _Deadline:
    """The controller, stopped (RunTimeout) once the run has taken ``seconds`` of wall time;
    otherwise the controller itself (same period, same commands)."""

    def __init__(self, inner, seconds: float, what: str):
        self.inner, self.seconds, self.what = inner, float(seconds), what
        self.period = inner.period
        self._end = math.inf

    def reset(self) -> None:
        self._end = time.perf_counter() + self.seconds
        self.inner.reset()

    def update(self, t, x, ref):
        if time.perf_counter() > self._end:
            raise RunTimeout(
                f"{self.what} took longer than {self.seconds:g} s of wall time and was stopped at "
                f"t = {float(t):.2f} s of simulated time"
            )
        return self.inner.update(t, x, ref)


def build_for(test: StudioTest, controller):
    """(design, built controller) of ``controller`` (a config, a kind, a file or a class:
    ``controller_of``) for ``test``'s rig and start; a test that moves the travel adds a
    travel loop to a config without one (``travel_kind_for``)."""
    from .user import UserSpec

    design = controller_of(controller)
    rig, F0 = test.rig(), test.initial_thrust()
    if isinstance(design, UserSpec):
        return design, design.build(rig, test.saturation, F0)
    if test.travel and design.travel == "off":
        design = replace(design, travel=travel_kind_for(design))
    return design, build_controller(rig, design, saturation=test.saturation, initial_thrust=F0)


def run_test(
    test,
    controller="flc",
    *,
    params: Params | None = None,
    plant=None,
    specs=None,
    duration: float | None = None,
    label: str | None = None,
    timeout_s: float | None = None,
) -> TestRun:
    """Run a studio test headless and judge it.

    Parameters
    ----------
    test : StudioTest or str
        A test, or a standard test's name.
    controller : ControllerConfig, str, class or UserSpec
        The design: a config, a kind ("flc", "pid", "lqr"…; "pid,pd" = elevation, pitch),
        ``"path/to/file.py:ClassName"`` or a class with the controller interface
        (``studio_user``). A test that moves the travel adds a travel loop to a config
        without one (``travel_kind_for``).
    params : Params, optional
        The rig's parameters before the test's model and eq. (8) balance (default the test's).
    plant : str or Plant, optional
        "paper" or "bench" (``model.bench.PLANTS``), replacing the test's actuators and sensors.
    specs : sequence of Spec, optional
        Replace the test's specifications (checked against its events).
    duration : float, optional
        Simulated time [s]; default the test's.
    label : str, optional
        Name of the run in a run list (default: the controller's kinds or class).
    timeout_s : float, optional
        Stop the run (RunTimeout) after this much wall time [s]; default no limit.

    Returns
    -------
    TestRun
    """
    test = get_test(test) if isinstance(test, str) else test
    if params is not None:
        test = replace(test, params=params)
    if plant is not None:
        test = replace(test, plant=bench_plant(plant))
    specs = test.specs if specs is None else tuple(specs)
    events = test.events()
    check_specs(specs, test, events)
    design, built = build_for(test, controller)
    rig, F0 = test.rig(), test.initial_thrust()
    T = test.duration_s if duration is None else float(duration)
    if timeout_s is not None:
        built = _Deadline(built, timeout_s, f"the run of {test.name!r} with {_label(design)}")
    t0 = time.perf_counter()
    traj = simulate(
        rig,
        test.x0(),
        T,
        controller=built,
        reference=_sampled(test, built.period, T),
        saturation=test.saturation,
        friction=test.total_friction(),
        stops=test.stops,
        actuators=test.plant.actuators,
        sensors=test.plant.sensors,
        rotor_start=(F0, F0),
        disturbance=test.disturbance(),
        fault=test.fault_hook(),
    )
    elapsed = time.perf_counter() - t0
    traj.meta.update(test=test.name)
    return judge(test, traj, design, specs=specs, duration=duration, label=label, elapsed_s=elapsed)


def judge(
    test: StudioTest,
    traj: Trajectory,
    design,
    *,
    specs=None,
    duration: float | None = None,
    label: str | None = None,
    elapsed_s: float = 0.0,
) -> TestRun:
    """Measure a trajectory of ``test`` (every event, the whole run) and check the specs:
    ``run_test``'s judgement of a run made elsewhere, e.g. flown live in the lab.

    ``traj`` may be sampled more coarsely than ``DEFAULT_DT`` (its own sample times count);
    ``duration``: the run was cut short there (the events it reaches, cut at its end).
    """
    specs = test.specs if specs is None else tuple(specs)
    events = test.events()
    if duration is not None:  # a shorter run: the events it reaches, cut at its end
        T = float(duration)
        events = tuple(replace(e, end_s=min(e.end_s, T)) for e in events if e.t_s < T)
    em = [event_metrics(test, e, traj) for e in events]
    rm = run_metrics(test, traj)
    return TestRun(
        test,
        design,
        label or _label(design),
        test.plant.name,
        traj,
        events,
        em,
        rm,
        evaluate_specs(specs, rm, em),
        elapsed_s,
    )


def _sampled(test: StudioTest, period: float, T: float):
    """``test.reference`` looked up at the controller's sample times, computed once (the
    simulator asks at exactly these times, the same floats; any other time is computed)."""
    dt = DEFAULT_DT
    n_hold = max(1, int(round(period / dt)))
    times = np.arange(int(round(T / dt)) + 1) * dt
    table = {float(t): test.reference(float(t)) for t in np.concatenate([times[::n_hold], times[-1:]])}

    def reference(t):
        r = table.get(t)
        return r if r is not None else test.reference(t)

    return reference


# ---------------------------------------------------------------------------- the run list
RUN_COLUMNS = (
    "run",
    "name",
    "test",
    "controller",
    "plant",
    "spec",
    "metric",
    "axis",
    "max",
    "measured",
    "at_event",
    "result",
)


class RunList:
    """Runs side by side: ``add`` returns the run's id (1, 2, …, never reused)."""

    def __init__(self):
        self._runs: dict[int, tuple[str, TestRun]] = {}
        self._next = 1

    def add(self, run: TestRun, name: str | None = None) -> int:
        k = self._next
        self._runs[k] = (name or f"run {k}: {run.label}", run)
        self._next += 1
        return k

    def remove(self, run_id: int) -> None:
        self._get(run_id)
        del self._runs[run_id]

    def _get(self, run_id: int) -> tuple[str, TestRun]:
        if run_id not in self._runs:
            raise KeyError(f"no run {run_id!r} in the list; runs: {list(self._runs)}")
        return self._runs[run_id]

    def __getitem__(self, run_id: int) -> TestRun:
        return self._get(run_id)[1]

    def __len__(self) -> int:
        return len(self._runs)

    def __iter__(self):
        return iter(self._runs.items())

    def ids(self) -> list[int]:
        return list(self._runs)

    def name(self, run_id: int) -> str:
        return self._get(run_id)[0]

    def design(self, run_id: int) -> ControllerConfig:
        """The ControllerConfig of a run, to fly it again or edit it (ValueError for a
        student's own class: its design is its file)."""
        run = self[run_id]
        if not isinstance(run.design, ControllerConfig):
            raise ValueError(f"run {run_id} flew {run.label}: a class of its own, not a ControllerConfig")
        return run.design

    def rows(self) -> list[dict]:
        """One row per (run, spec), ``RUN_COLUMNS``; a run without specs has one row."""
        out = []
        for k, (name, run) in self._runs.items():
            base = {"run": k, "name": name, "test": run.test.name, "controller": run.label, "plant": run.plant}
            for r in run.results:
                out.append(
                    {
                        **base,
                        "spec": r.spec.describe(),
                        "metric": r.spec.metric,
                        "axis": r.spec.axis,
                        "max": r.spec.max,
                        "measured": r.value,
                        "at_event": "" if r.event is None else r.event,
                        "result": "PASS" if r.passed else "FAIL",
                    }
                )
            if not run.results:
                out.append({**base, **{c: "" for c in RUN_COLUMNS[5:]}})
        return out

    def to_csv(self, path=None) -> str:
        """The rows as CSV text (also written to ``path`` if given)."""
        buf = io.StringIO()
        w = csv.DictWriter(buf, RUN_COLUMNS, lineterminator="\n")
        w.writeheader()
        for row in self.rows():
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        if path is not None:
            Path(path).write_text(buf.getvalue(), encoding="utf-8")
        return buf.getvalue()

    def to_json(self, path=None) -> str:
        """Every run's summary (``TestRun.to_dict``) with its id and name, as JSON text; the
        "environment" key records where the numbers were made (``provenance.environment``)."""
        from ..provenance import environment

        text = (
            json.dumps(
                {
                    "runs": [{"id": k, "name": name, **run.to_dict()} for k, (name, run) in self._runs.items()],
                    "environment": environment(),
                },
                indent=2,
                allow_nan=False,
            )
            + "\n"
        )
        if path is not None:
            Path(path).write_text(text, encoding="utf-8")
        return text

    @staticmethod
    def designs_from_json(text: str) -> dict[int, ControllerConfig]:
        """The ControllerConfigs of an exported run list, by run id (student classes left out)."""
        data = json.loads(text)
        return {r["id"]: config_from_dict(r["design"]) for r in data["runs"] if "user" not in r["design"]}
