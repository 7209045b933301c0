"""The lab's one real-time thread: it steps every session's helicopters as one batch.

Each tick (40 Hz by default):

1. every session hands over its queued commands and an input snapshot
   (``Session.take_inputs``); the loop applies the commands (reset, push, new controller);
2. the wall time since the last tick, times the session's speed, becomes a whole number
   of controller periods owed (an accumulator keeps the fractions), so the simulator step
   ``dt`` never changes with the speed -- only the number of steps does;
3. all helicopters owing steps advance together: sample the controllers at their period
   (zero-order hold, noise on the measured angles, then saturation), record history
   samples, one ``step_batch`` call for every row, repeat until nobody owes steps;
4. scene poses go out at ``scene_hz``, plots at ``plot_hz`` and the lesson panel (its
   progress, outcomes, and widgets following changes made by code) at ``lesson_hz``,
   staggered across the sessions so that no tick carries all of them.

A session started from a lesson plays the lesson's schedule on its own clock, the
simulated time since its last reset: at every controller sample the loop asks
``lesson.progress(t)`` and, when a new entry has taken effect, writes
``lesson.reference(t)`` into the session's setpoints (an axis without a scheduled
setpoint keeps its own). So a step lands on the controller sample at its ``t_s``,
exactly as in the headless ``run_lesson``, whatever the speed or the tick rate.

A tick that comes more than ``max_lag`` late (a stalled machine) drops the excess time
instead of racing to catch up: the simulation slows down for a moment rather than
spiralling. The drop is counted in ``stats``. Views push to viser's per-client buffers,
which never block, and a view busy with a rebuild is skipped for that frame, so one slow
tab cannot hold up the others.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from uotcs_core.simulation import DEFAULT_DT, Stops, step_batch

from .history import HISTORY_SECONDS, RECORD_PERIOD, History, Snapshot, StepEvent
from .limits import LIMITS

if TYPE_CHECKING:  # the session module imports this one, not the other way round
    from .session import Inputs, Session

__all__ = ["LabLoop", "History", "Rig", "Snapshot", "StepEvent", "STOPS", "RECORD_PERIOD", "HISTORY_SECONDS"]

AXES = ("travel", "elevation", "pitch")
STOPS = Stops()  # the rig's mechanical range (the setpoint limits stay inside it)
_REF_LO = np.radians([LIMITS[a].lo for a in AXES])
_REF_HI = np.radians([LIMITS[a].hi for a in AXES])


@dataclass
class Rig:
    """One simulated helicopter of a session: the main one or the compare-mode ghost."""

    name: str
    x: np.ndarray
    controller: object  # app.session's driver: reset(), update(t, x, ref, manual)
    u: np.ndarray = field(default_factory=lambda: np.zeros(2))  # applied thrust, held (ZOH)
    u_cmd: np.ndarray = field(default_factory=lambda: np.zeros(2))  # before saturation

    def reset(self, x0: np.ndarray) -> None:
        self.x = x0.copy()
        self.u = np.zeros(2)
        self.u_cmd = np.zeros(2)
        self.controller.reset()


_STEP_EPS_DEG = 0.05  # a setpoint change smaller than this is no step worth measuring


class LabLoop:
    """Steps all registered sessions in real time on one thread.

    Parameters
    ----------
    dt : float
        Simulator step, s (fixed; the speed changes the number of steps).
    tick_hz, scene_hz, plot_hz, lesson_hz : float
        Loop rate, scene-pose, plot and lesson-panel push rates, Hz.
    max_lag : float
        Largest wall-clock interval one tick catches up, s.
    clock : callable
        Monotonic clock in s (tests pass a fake one and call :meth:`tick` directly).
    """

    def __init__(self, *, dt: float = DEFAULT_DT, tick_hz: float = 40.0, scene_hz: float = 40.0,
                 plot_hz: float = 10.0, lesson_hz: float = 2.0, max_lag: float = 0.1, clock=time.perf_counter):
        self.dt = float(dt)
        self.tick_hz = float(tick_hz)
        self.scene_every = max(1, round(tick_hz / scene_hz))
        self.plot_every = max(1, round(tick_hz / plot_hz))
        self.lesson_every = max(1, round(tick_hz / lesson_hz))
        self.max_lag = float(max_lag)
        self.clock = clock
        self._sessions: list[Session] = []
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last: float | None = None
        self.ticks = 0
        # CPU seconds of this thread per phase (thread_time, so other load does not count).
        self.stats = {"tick_s_mean": 0.0, "tick_s_max": 0.0, "dropped_s": 0.0, "overruns": 0,
                      "batch_calls": 0, "rows_stepped": 0, "cpu_step_s": 0.0, "cpu_push_s": 0.0}

    # ------------------------------------------------------------------ registry
    def add(self, session: Session) -> None:
        if session.dt != self.dt:
            raise ValueError(f"session dt = {session.dt} s differs from the loop's dt = {self.dt} s")
        with self._lock:
            self._sessions.append(session)

    def remove(self, session: Session) -> None:
        with self._lock:
            if session in self._sessions:
                self._sessions.remove(session)

    def sessions(self) -> list[Session]:
        with self._lock:
            return list(self._sessions)

    # ------------------------------------------------------------------ thread
    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="uotcs-lab-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def _run(self) -> None:
        import numba

        # The batch is small (tens of rows x a few steps, ~0.1 ms of work) and runs 40
        # times a second: waking numba's worker pool for its prange costs more than the
        # work, and on a busy 2-core machine the worker may wait milliseconds for a core.
        # The setting is per thread, so other users of the kernels keep their threads.
        numba.set_num_threads(1)
        period = 1.0 / self.tick_hz
        deadline = self.clock()
        while not self._stop.is_set():
            start = self.clock()
            try:
                self.tick(start)
            except Exception:  # keep serving everyone else; the traceback names the culprit
                traceback.print_exc()
            took = self.clock() - start
            st = self.stats
            st["tick_s_mean"] += 0.02 * (took - st["tick_s_mean"])
            st["tick_s_max"] = max(st["tick_s_max"], took)
            deadline += period
            now = self.clock()
            if now > deadline + period:  # more than a whole tick behind: start afresh
                st["overruns"] += 1
                deadline = now
            self._stop.wait(max(0.0, deadline - now))

    # ------------------------------------------------------------------ one tick
    def tick(self, now: float | None = None) -> None:
        """Advance every session by the wall time since the previous tick, then push views."""
        now = self.clock() if now is None else now
        wall_dt = 0.0 if self._last is None else now - self._last
        self._last = now
        if wall_dt > self.max_lag:
            self.stats["dropped_s"] += wall_dt - self.max_lag
            wall_dt = self.max_lag
        sessions = self.sessions()
        work = []
        for s in sessions:
            inputs = s.take_inputs()
            n = self._begin(s, inputs, wall_dt)
            if n > 0:
                work.append([s, inputs, n])
        c0 = time.thread_time()
        self._advance(work)
        c1 = time.thread_time()
        self._push(sessions)
        self.stats["cpu_step_s"] += c1 - c0
        self.stats["cpu_push_s"] += time.thread_time() - c1
        self.ticks += 1

    def _begin(self, s: Session, inp: Inputs, wall_dt: float) -> int:
        """Apply the queued commands; return the steps owed (whole controller periods)."""
        extra = 0
        for cmd in inp.commands:
            extra += self._apply(s, cmd)
        if not np.array_equal(inp.ref, s.applied_ref):
            _note_steps(s, inp.ref)
            s.applied_ref = inp.ref
        if inp.playing:
            s.owed += inp.speed * wall_dt / (s.n_ctrl * self.dt)
        else:
            s.owed = 0.0
        periods = int(s.owed)
        s.owed -= periods
        return periods * s.n_ctrl + extra

    def _apply(self, s: Session, cmd: tuple) -> int:
        kind = cmd[0]
        if kind == "reset":  # after the ("controller", ...) built for it
            x0 = s.start_state()
            for rig in s.rigs():
                rig.reset(x0)
            s.k = 0
            s.owed = 0.0
            s.history.clear()
            s.steps.clear()
            s.applied_ref = np.full(3, np.nan)  # re-notes a step on every axis away from rest
            s.runs += 1
            s.clock_lesson = s.lesson  # the lesson clock restarts at 0 with the run
            s.lesson_step = -1  # the first sample writes the start setpoints (entry 0 or 1)
        elif kind == "step":
            return round(cmd[1] / (s.n_ctrl * self.dt)) * s.n_ctrl
        elif kind == "snapshot":
            cmd[1].fill(s.history)
        elif kind == "push":
            for rig in s.rigs():
                rig.x[4] += cmd[1]
                rig.x[5] += cmd[2]
        elif kind == "controller":
            s.main.controller = cmd[1]
            s.n_ctrl, s.n_rec = cmd[2]
        elif kind == "ghost_controller" and s.ghost is not None:
            s.ghost.controller = cmd[1]
        elif kind == "compare":
            # The ghost starts from the main helicopter's state: a fair side-by-side run.
            m = s.main
            s.ghost = None if cmd[1] is None else Rig("ghost", m.x.copy(), cmd[1], m.u.copy(), m.u_cmd.copy())
        return 0

    def _advance(self, work: list) -> None:
        """Step every session in ``work`` ([session, inputs, steps owed]) to completion."""
        while work:
            n = None
            for item in work:
                s, inp, remaining = item
                if s.k % s.n_ctrl == 0:
                    if s.clock_lesson is not None:
                        inp = item[1] = _play_schedule(s, inp)
                    self._control(s, inp)
                if s.k % s.n_rec == 0:
                    _record(s)
                chunk = min(remaining, s.n_ctrl - s.k % s.n_ctrl)
                n = chunk if n is None else min(n, chunk)
            rows = [(s, inp, rig) for s, inp, _ in work for rig in s.rigs()]
            P = np.stack([inp.p_row for _, inp, _ in rows])
            X = np.stack([rig.x for _, _, rig in rows])
            U = np.stack([rig.u for _, _, rig in rows])
            FR = np.stack([inp.friction for _, inp, _ in rows])
            X = step_batch(P, X, U, self.dt, n, FR, stops=STOPS)
            self.stats["batch_calls"] += 1
            self.stats["rows_stepped"] += len(rows) * n
            bad = set()
            finite = np.isfinite(X).all(axis=1)
            for (s, _, rig), x, ok in zip(rows, X, finite):
                rig.x = x
                if not ok:
                    bad.add(id(s))
            for item in work:
                item[0].k += n
                item[2] -= n
                if id(item[0]) in bad:
                    self._diverged(item[0])
            work[:] = [w for w in work if w[2] > 0 and id(w[0]) not in bad]

    def _control(self, s: Session, inp: Inputs) -> None:
        t = s.t
        for rig in s.rigs():
            x_meas = rig.x.copy()
            if inp.noise_rad > 0.0:
                x_meas[:3] += s.rng.normal(0.0, inp.noise_rad, 3)
            try:
                u_cmd = np.asarray(rig.controller.update(t, x_meas, inp.ref, inp.manual_u), dtype=float)
            except Exception as exc:  # a controller bug must not stop the other tabs
                traceback.print_exc()
                u_cmd = np.zeros(2)
                s.set_playing(False, override=True)
                _notify(s, "Controller error, paused", f"{type(exc).__name__}: {exc}")
            if u_cmd.shape != (2,) or not (math.isfinite(u_cmd[0]) and math.isfinite(u_cmd[1])):
                u_cmd = np.zeros(2)
            rig.u_cmd = u_cmd
            rig.u = np.asarray(inp.saturation.apply(u_cmd), dtype=float)

    def _diverged(self, s: Session) -> None:
        s.set_playing(False, override=True)
        s.request_reset(override=True)
        _notify(s, "Simulation diverged", "The state became infinite; the rig was reset and paused.")

    # ------------------------------------------------------------------ views
    def _push(self, sessions: list[Session]) -> None:
        tick = self.ticks
        for i, s in enumerate(sessions):
            view = s.view
            if view is None:
                continue
            try:
                if (tick + i) % self.scene_every == 0:
                    view.push_scene()
                if (tick + i) % self.plot_every == 0:
                    view.push_plots()
                # The lesson panel is attached by app.panels (None: a view without one).
                lesson = getattr(view, "lesson", None)
                if lesson is not None and (tick + i) % self.lesson_every == 0:
                    lesson.push()
            except Exception:  # e.g. the tab closed mid-push; the disconnect removes it
                traceback.print_exc()


def _note_steps(s: Session, ref: np.ndarray) -> None:
    for i, axis in enumerate(AXES):
        if ref[i] == s.applied_ref[i]:
            continue
        y = math.degrees(s.main.x[i])
        r = math.degrees(ref[i])
        if abs(r - y) > _STEP_EPS_DEG:
            s.steps[axis] = StepEvent(s.t, y, r)
        else:
            s.steps.pop(axis, None)


def _play_schedule(s: Session, inp: Inputs) -> Inputs:
    """At a controller sample: apply the lesson's schedule entry that took effect now."""
    lesson = s.clock_lesson
    k = lesson.progress(s.t)
    prev = s.lesson_step
    if k == prev:
        return inp
    s.lesson_step = k
    # Within the lab's setpoint range (fig. 6's linear-model steps of 1 rad exceed it).
    target = np.clip(lesson.reference(s.t), _REF_LO, _REF_HI)
    move = np.isfinite(target)
    if 0 <= prev < k:
        # Only the axes the new entries name: "the others keep their values", also a
        # value the student set on an unlocked slider in between.
        named = [any(getattr(e, f"{a}_deg") is not None for e in lesson.schedule[prev:k]) for a in AXES]
        move &= np.array(named)
    with s.lock:
        ref = np.where(move, target, s.ref)
        s.ref = ref
        s.version += 1
    if not np.array_equal(ref, s.applied_ref):
        _note_steps(s, ref)
        s.applied_ref = ref
    return dataclasses.replace(inp, ref=ref.copy())


def _record(s: Session) -> None:
    m, g = s.main, s.ghost
    ghost = (g.x[0], g.x[1], g.x[2], g.u[0], g.u[1]) if g is not None else (np.nan,) * 5
    s.history.append((s.t, *m.x, *s.applied_ref, *m.u, *m.u_cmd, *ghost))


def _notify(s: Session, title: str, body: str) -> None:
    if s.client is not None:
        try:
            s.client.add_notification(title, body, color="red", auto_close_seconds=8.0)
        except Exception:
            traceback.print_exc()
