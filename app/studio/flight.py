""" "Fly it": a studio test flown live on the tab's 3D rig, and the check that the flight
is the instant run.

The studio installs ``studio_lessons.flight_lesson(test, design)`` in the tab (the lesson
panel's ``install``): the loop plays its setpoint steps at the controller samples on the
test's rig, start, saturation and friction, as ``run_test`` does headless. A job on the
studio's pool (``watch_flight``) waits, bounded, until the flight's simulated time has
passed the test's end, takes a copy of the tab's history through the loop
(``request_snapshot``) and ``check_flight`` compares it with the instant run at the
record's sample times (50 Hz): the states, thrusts and commands sample for sample, and
every spec measured on both sample sets (``studio_run.judge``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from uotcs_core.experiments.studio.run import TestRun, judge
from uotcs_core.signals import DEFAULT_DT
from uotcs_core.simulation import Trajectory

from ..live.history import RECORD_PERIOD, History

__all__ = [
    "FlightCheck",
    "FlightAbandoned",
    "watch_flight",
    "check_flight",
    "record_trajectory",
    "instant_at",
    "flight_timeout",
]

_EPS = 1e-9
_X = slice(1, 7)
_REF = slice(History.COLUMNS.index("travel_ref"), History.COLUMNS.index("pitch_ref") + 1)
_U = slice(History.COLUMNS.index("Ff"), History.COLUMNS.index("Fb") + 1)
_UC = slice(History.COLUMNS.index("Ff_cmd"), History.COLUMNS.index("Fb_cmd") + 1)
MIN_SPEED = 0.25  # the slowest the lab plays (LIMITS["speed"])


class FlightAbandoned(RuntimeError):
    """The flight did not reach its end as the studio started it (the message says why)."""


@dataclass(frozen=True)
class FlightCheck:
    """A flight against its instant run, both judged at the live record's sample times."""

    run_id: int
    instant: TestRun  # the instant run's trajectory at those times
    flight: TestRun  # the live record
    samples: int
    max_difference: float  # largest |state difference| over the samples [rad, rad/s]
    identical: bool  # states, thrusts and commands equal bit for bit, and so every spec


def flight_timeout(duration_s: float) -> float:
    """Wall time a flight may take before its check gives up [s]: the test at the slowest
    speed, and half a minute of pauses."""
    return duration_s / MIN_SPEED + 30.0


def watch_flight(session, lesson, timeout_s: float, poll_s: float = 0.2) -> np.ndarray:
    """Wait (on a studio job) until ``session`` has flown ``lesson`` to its end; the
    history rows of the flight (t < duration). FlightAbandoned if another lesson was
    loaded, or the time ran out (e.g. paused)."""
    deadline = time.monotonic() + timeout_s
    T = lesson.duration_s
    while True:
        if session.inputs.snapshot().lesson is not lesson:
            raise FlightAbandoned("another lesson (or the free lab) was loaded during the flight")
        run = session.run
        if run.clock_lesson is lesson and run.t >= T + RECORD_PERIOD:
            break
        if time.monotonic() > deadline:
            raise FlightAbandoned(
                f"the flight did not reach its end ({T:g} s) within {timeout_s:.0f} s of wall "
                "time (paused?): press 'fly it' again"
            )
        time.sleep(poll_s)
    rows = session.inputs.request_snapshot(override=True).wait(5.0)
    rows = rows[rows[:, 0] < T - _EPS]
    expected = int(round(T / RECORD_PERIOD))
    if len(rows) != expected or (len(rows) and rows[0, 0] != 0.0):
        raise FlightAbandoned(
            f"the record holds {len(rows)} of the flight's {expected} samples (reset at the "
            "moment of the check?): press 'fly it' again"
        )
    return rows


def record_trajectory(test, rows: np.ndarray) -> Trajectory:
    """The live record as a Trajectory of ``test``: where the test has no setpoint (the lab
    holds the start there, which no controller reads) the setpoint is NaN, as headless."""
    ref = rows[:, _REF].copy()
    test_ref = np.array([test.reference(float(t)) for t in rows[:, 0]])
    ref[np.isnan(test_ref)] = np.nan
    return Trajectory(
        t=rows[:, 0].copy(),
        x=rows[:, _X].copy(),
        u=rows[:, _U].copy(),
        u_cmd=rows[:, _UC].copy(),
        ref=ref,
        meta={"live": True},
    )


def instant_at(run: TestRun, t: np.ndarray) -> Trajectory:
    """The instant run's trajectory at the times ``t`` (multiples of its step)."""
    tr = run.trajectory
    k = np.round(np.asarray(t) / DEFAULT_DT).astype(int)
    return Trajectory(t=tr.t[k], x=tr.x[k], u=tr.u[k], u_cmd=tr.u_cmd[k], ref=tr.ref[k], meta={"every": k})


def check_flight(run_id: int, run: TestRun, rows: np.ndarray, design) -> FlightCheck:
    """Compare a flight's record ``rows`` with the instant run ``run`` it flew."""
    live = record_trajectory(run.test, rows)
    inst = instant_at(run, live.t)
    specs = [r.spec for r in run.results]
    flight = judge(run.test, live, design, specs=specs, label=f"{run.label} (flown live)")
    instant = judge(run.test, inst, design, specs=specs, label=run.label)
    same = (
        np.array_equal(live.t, inst.t)
        and np.array_equal(live.x, inst.x)
        and np.array_equal(live.u, inst.u)
        and np.array_equal(live.u_cmd, inst.u_cmd)
    )
    diff = float(np.max(np.abs(live.x - inst.x))) if len(live.t) else float("nan")
    return FlightCheck(run_id, instant, flight, len(live.t), diff, bool(same))
