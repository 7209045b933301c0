"""The lab's one real-time thread: it steps every session's helicopters as one batch.

Each tick (40 Hz by default):

1. every session whose inputs have a newer version hands them over with its queued
   commands (``StudentInputs.take``); the loop applies the commands (reset, push, new
   controller) to the session's run state (``RunState``, which only this thread changes);
2. the wall time since the last tick, times the session's speed, becomes a whole number
   of controller periods owed (an accumulator keeps the fractions), so the simulator step
   ``dt`` never changes with the speed -- only the number of steps does;
3. all helicopters owing steps advance together: sample the controllers at their period
   (what the rig reads, noise on the measured angles, the command held by the rig's
   ``RigState``: saturation, a flown test's faults), record history samples, then one
   ``uotcs_core.stepper.advance`` of every rig to the next sample due, repeat until nobody
   owes steps. The stepper is the one ``simulate`` runs on: ideal rigs in one kernel call,
   bench rigs (``InputValues.plant``) one ``dt`` at a time so that their rotors' thrust
   follows its lag, a rig flying a studio test with torque pulses or faults
   (``app.flight_hooks``) on its own;
4. every periodic update of every tab goes out from here, through the session's
   ``View``: scene poses at ``scene_hz``, plots at ``plot_hz``, the lesson panel (its
   progress, outcomes, and widgets following changes made by code) at ``lesson_hz`` and
   the Inside tab's equations at ``inside_hz``, staggered across the sessions so that
   no tick carries all of them. There is no other scheduler thread (a worker of
   ``uotcs-lab --workers`` adds its class beat, ``Lab._class_beat``: calls to the parent's
   hub, which must never hold up a tick).

A session started from a lesson plays the lesson's schedule on its own clock, the
simulated time since its last reset: at every controller sample the loop asks
``lesson.progress(t)`` and, when a new entry has taken effect, writes
``lesson.reference(t)`` into the session's setpoints (``StudentInputs.follow_schedule``;
an axis without a scheduled setpoint keeps its own). So a step lands on the controller sample at its ``t_s``,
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

import numpy as np

from uotcs_core.signals import AXES, DEFAULT_DT, LIMITS
from uotcs_core.stepper import advance

from ..server.guards import RealTimeMeter, runaway_bounds, runaway_problem
from ..logs import LOG
from ..notify import notify
from .run_state import RunState
from .session import Session

__all__ = ["LabLoop"]

_REF_LO = np.radians([LIMITS[a].lo for a in AXES])
_REF_HI = np.radians([LIMITS[a].hi for a in AXES])


class LabLoop:
    """Steps all registered sessions in real time on one thread.

    Parameters
    ----------
    dt : float
        Simulator step, s (fixed; the speed changes the number of steps).
    tick_hz, scene_hz, plot_hz, lesson_hz, inside_hz : float
        Loop rate, and the rates of the views' scene, plot, lesson and Inside-tab pushes, Hz.
    max_lag : float
        Largest wall-clock interval one tick catches up, s.
    clock : callable
        Monotonic clock in s (tests pass a fake one and call :meth:`tick` directly).
    """

    def __init__(
        self,
        *,
        dt: float = DEFAULT_DT,
        tick_hz: float = 40.0,
        scene_hz: float = 40.0,
        plot_hz: float = 10.0,
        lesson_hz: float = 2.0,
        inside_hz: float = 2.0,
        max_lag: float = 0.1,
        clock=time.perf_counter,
    ):
        self.dt = float(dt)
        self.tick_hz = float(tick_hz)
        self.scene_every, self.plot_every, self.lesson_every, self.inside_every = (
            max(1, round(tick_hz / hz)) for hz in (scene_hz, plot_hz, lesson_hz, inside_hz)
        )
        self.max_lag = float(max_lag)
        self.clock = clock
        self._sessions: list[Session] = []
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last: float | None = None
        self.ticks = 0
        self.realtime = RealTimeMeter()  # simulated over wall time, for the status lines
        # CPU seconds of this thread per phase (thread_time, so other load does not count).
        self.stats = {
            "tick_s_mean": 0.0,
            "tick_s_max": 0.0,
            "dropped_s": 0.0,
            "overruns": 0,
            "batch_calls": 0,
            "hooked_calls": 0,
            "rows_stepped": 0,
            "cpu_step_s": 0.0,
            "cpu_push_s": 0.0,
        }

    # ------------------------------------------------------------------ registry
    def add(self, session: Session) -> None:
        if session.run.dt != self.dt:
            raise ValueError(f"session dt = {session.run.dt} s differs from the loop's dt = {self.dt} s")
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
                LOG.exception("a tick of the lab's loop failed")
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
        cpu0 = time.thread_time()
        wall_dt = 0.0 if self._last is None else now - self._last
        self._last = now
        dropped = max(0.0, wall_dt - self.max_lag)
        if wall_dt > self.max_lag:
            self.stats["dropped_s"] += wall_dt - self.max_lag
            wall_dt = self.max_lag
        sessions = self.sessions()
        work = []
        for s in sessions:
            n = self._begin(s, wall_dt)
            if n > 0:
                work.append([s, n])
        c0 = time.thread_time()
        self._advance(work)
        c1 = time.thread_time()
        self._push(sessions)
        self.stats["cpu_step_s"] += c1 - c0
        self.stats["cpu_push_s"] += time.thread_time() - c1
        self.ticks += 1
        # hardening: the status lines say so when the lab falls behind real time (app.guards)
        self.realtime.note(wall_dt + dropped, dropped, time.thread_time() - cpu0)
        note = self.realtime.note_text()
        for s in sessions:
            s.realtime_note = note

    def _begin(self, s: Session, wall_dt: float) -> int:
        """Take newer inputs and their commands; return the steps owed (whole controller periods)."""
        run = s.run
        extra = 0
        taken = s.inputs.take(run.values.version)
        if taken is not None:
            run.values, commands = taken
            run.set_plant(run.values.plant)  # before a reset, which restarts the rotors
            for cmd in commands:
                extra += self._apply(run, cmd)
        v = run.values
        if not run.ramping:  # a flown test's ramp sets them at every sample (``_control``)
            run.apply_ref(v.ref)
        if v.playing:
            run.owed += v.speed * wall_dt / (run.n_ctrl * self.dt)
        else:
            run.owed = 0.0
        periods = int(run.owed)
        run.owed -= periods
        return periods * run.n_ctrl + extra

    def _apply(self, run: RunState, cmd: tuple) -> int:
        """Carry out one command queued by the inputs; returns extra steps owed."""
        kind = cmd[0]
        if kind == "reset":  # after the ("controller", ...) built for it
            run.reset(cmd[1], cmd[2])
        elif kind == "step":
            return round(cmd[1] / (run.n_ctrl * self.dt)) * run.n_ctrl
        elif kind == "snapshot":
            cmd[1].fill(run.history)
        elif kind == "push":
            run.kick(*cmd[1:])  # (elevation, pitch, travel) rate kicks, rad/s
        elif kind == "controller":
            run.set_controller(cmd[1], cmd[2])
        elif kind == "ghost_controller" and run.ghost is not None:
            run.ghost.controller = cmd[1]
        elif kind == "compare":
            run.set_ghost(cmd[1])
        return 0

    def _advance(self, work: list) -> None:
        """Step every session in ``work`` ([session, steps owed]) to completion: at each
        round, every rig of every session to the next controller sample due, in one
        ``advance`` of the closed-loop stepper (ideal rigs in one kernel call)."""
        while work:
            n = min(self._sample(s, remaining) for s, remaining in work)
            states = [rig.state for s, _ in work for rig in s.run.rigs()]
            calls = advance(states, n)
            st = self.stats
            st["batch_calls"] += calls["plain"] + calls["bench"]
            st["hooked_calls"] += calls["hooked"]
            st["rows_stepped"] += len(states) * n
            bad = set()
            for item in work:
                item[1] -= n
                if not all(np.isfinite(rig.x).all() for rig in item[0].run.rigs()):
                    bad.add(id(item[0]))
                    self._diverged(item[0])
                elif self._ran_away(item[0]):  # hardening: rates no rig can reach pause the session
                    bad.add(id(item[0]))
            work[:] = [w for w in work if w[1] > 0 and id(w[0]) not in bad]

    def _sample(self, s: Session, remaining: int) -> int:
        """Controller and record samples due now; returns the steps to the next one."""
        run = s.run
        if run.k % run.n_ctrl == 0:
            if run.clock_lesson is not None:
                _play_schedule(s)
            self._control(s)
        if run.k % run.n_rec == 0:
            run.record()
        return min(remaining, run.n_ctrl - run.k % run.n_ctrl)

    def _control(self, s: Session) -> None:
        run = s.run
        v = run.values
        ref = v.ref
        if run.ramping:  # a flown test's setpoints, sample by sample, as simulate asks them
            ref = run.main.hooks.reference(run.t, v.ref)
            run.apply_ref(ref, note_steps=False)
        for rig in run.rigs():
            # the bench's encoders (after a flown test's encoder fault), or the state itself
            x_meas = rig.measured(run.n_ctrl * self.dt, run.t)
            if v.noise_rad > 0.0:
                x_meas[:3] += run.rng.normal(0.0, v.noise_rad, 3)
            try:
                rig.controller.manual = v.manual_u
                u_cmd = np.asarray(rig.controller.update(run.t, x_meas, ref), dtype=float)
            except Exception as exc:  # a controller bug must not stop the other tabs
                s.log.exception("the %s rig's controller failed; the session is paused", rig.name)
                u_cmd = np.zeros(2)
                s.inputs.set_playing(False, override=True)
                notify(s.client, "Controller error, paused", f"{type(exc).__name__}: {exc}")
            if u_cmd.shape != (2,) or not (math.isfinite(u_cmd[0]) and math.isfinite(u_cmd[1])):
                u_cmd = np.zeros(2)
            rig.state.hold(u_cmd, run.t)  # saturated; a flown test's faults asked as in simulate
            if rig is run.main:  # the health monitor's log: what the controller read and sent
                run.note_sample(x_meas, u_cmd)

    def _ran_away(self, s: Session) -> bool:
        """Pause ``s`` (and say why) if one of its rigs moves faster than a rig can (``app.guards``)."""
        bounds = runaway_bounds(s.run.values.params)
        for rig in s.run.rigs():
            problem = runaway_problem(rig.x, bounds)
            if problem is not None:
                s.log.warning("runaway: %s; the session is paused", problem)
                s.inputs.set_playing(False, override=True)
                notify(
                    s.client,
                    "Runaway stopped, paused",
                    f"The {rig.name} rig: {problem}. Press Reset to put it "
                    "back at rest; lower the gains, turn the saturation on or lengthen Lw before playing again.",
                    seconds=None,
                )
                return True
        return False

    def _diverged(self, s: Session) -> None:
        s.log.warning("the simulation diverged; the rig was reset and paused")
        s.inputs.set_playing(False, override=True)
        s.inputs.request_reset(override=True)
        notify(s.client, "Simulation diverged", "The state became infinite; the rig was reset and paused.")

    # ------------------------------------------------------------------ views
    def _push(self, sessions: list[Session]) -> None:
        """Every periodic update of every tab, each at its rate, staggered across sessions
        (and the Inside tab half a period after the lesson panel) so no tick carries all."""
        for i, s in enumerate(sessions):
            view = s.view
            if view is None:
                continue
            beat = self.ticks + i
            try:
                if beat % self.scene_every == 0:
                    view.push_scene()
                if beat % self.plot_every == 0:
                    view.push_plots()
                if beat % self.lesson_every == 0:
                    view.push_lesson()
                if (beat + self.inside_every // 2) % self.inside_every == 0:
                    view.push_inside()
            except Exception:  # e.g. the tab closed mid-push; the disconnect removes it
                s.log.exception("a push to the tab failed")


def _play_schedule(s: Session) -> None:
    """At a controller sample: apply the lesson's schedule entry that took effect now."""
    run = s.run
    lesson = run.clock_lesson
    k = lesson.progress(run.t)
    prev = run.lesson_step
    if k == prev:
        return
    run.lesson_step = k
    # Within the lab's setpoint range (fig. 6's linear-model steps of 1 rad exceed it).
    target = np.clip(lesson.reference(run.t), _REF_LO, _REF_HI)
    move = np.isfinite(target)
    if 0 <= prev < k:
        # Only the axes the new entries name: "the others keep their values", also a
        # value the student set on an unlocked slider in between.
        named = [any(getattr(e, f"{a}_deg") is not None for e in lesson.schedule[prev:k]) for a in AXES]
        move &= np.array(named)
    # Only the setpoints: other inputs published meanwhile come with their commands at the next take.
    ref = s.inputs.follow_schedule(move, target).ref
    run.values = dataclasses.replace(run.values, ref=ref)
    run.apply_ref(ref)
