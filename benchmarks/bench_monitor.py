"""The health monitor in the lab (issue 27, items 3-4): live = headless, a round's faults, the cost.

* **Live = headless** (``--live``): each Studio fault test (fault_rotor_loss, fault_rotor_fade,
  fault_travel_friction, fault_encoder_bias, fault_encoder_stuck) flown on the bench plant with
  pid through the lab's real-time loop (``LabLoop`` on a fake clock, as tests/test_app_flight_hooks.py
  flies them) and headless (``diagnosis.fly``, no added noise): is the lab's log (``RunState.log``)
  the headless rig log bit for bit, and does the live monitor (``monitor.LiveMonitor``, fed
  once a second of run as the Diagnose tab feeds it) say at every second what ``diagnose`` says
  on the headless log to then (its report as of its last run; "no fault detected" before any
  event)?
* **A round's faults** (``--round N``): ``lessons/mystery_fault.toml`` flown live N times, tab
  "bench k" of seed 1 each with its own draw, and once with no fault; the monitor's verdict at
  the run's end (60 s) scored as a student's diagnosis would be (the right component, onset
  ±1 s, size ±30 %).
* **Cost** (``--cost TABS``): a real lab in this process with TABS websocket tabs, each flying
  (elevation setpoint 0°) with a front rotor losing 30 % from 3 s and the monitor on, for
  ``--seconds`` of wall time (60): the CPU time of the monitor's jobs (the long-work pool: the
  observer on the new rows, the chart, ``diagnose`` when due) per tab and second of run, and
  the loop thread's share (one row into the log a controller sample).

Prints markdown tables (docs/diagnosis.md, "In the lab", shows them) and the wall time.
Run: ``python benchmarks/bench_monitor.py [--live] [--round 12] [--cost 4] [--seconds 60]``
(no option: all three).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import threading
import time

import numpy as np

from uotcs_core.control import ControllerConfig
from uotcs_core.experiments import diagnosis as dg
from uotcs_core.experiments.lessons import load_lesson
from uotcs_core.experiments.monitor import LiveMonitor, LogRecorder, log_of
from uotcs_core.experiments.mystery import COMPONENTS, KINDS, NO_FAULT, NONE, Diagnosis, Draw, score
from uotcs_core.experiments.studio.flights import flight_lesson
from uotcs_core.experiments.studio.tests import get_test
from uotcs_core.model.bench import PLANTS

FAULT_TESTS = (
    "fault_rotor_loss",
    "fault_rotor_fade",
    "fault_travel_friction",
    "fault_encoder_bias",
    "fault_encoder_stuck",
)
PID = ControllerConfig("pid", "pid")


def _fly_live(lesson, seconds: float, hidden=()):
    """``lesson`` flown ``seconds`` through the lab's loop (fake clock, 4x); the session."""
    from uotcs_lab.live.loop import LabLoop
    from uotcs_lab.live.session import Session

    loop = LabLoop()
    s = Session(loop.dt, config=None, seed=3)
    loop.add(s)
    s.inputs.apply_lesson(lesson)
    if hidden:
        s.inputs.set_hidden_faults(hidden)
    s.inputs.set_speed(4.0)
    t, hz = 0.0, 60.0
    loop.tick(t)
    for _ in range(int(round((seconds / 4.0 + 0.3) * hz))):
        t += 1.0 / hz
        loop.tick(t)
    return s


def live_vs_headless() -> list[str]:
    out = [
        "| test | log rows | log = headless rig log | seconds compared | live verdict = diagnose | final verdict |",
        "|---|---|---|---|---|---|",
    ]
    for name in FAULT_TESTS:
        test = get_test(name)
        test = dataclasses.replace(test, plant=PLANTS["bench"])
        seconds = test.duration_s
        s = _fly_live(flight_lesson(test, PID), seconds)
        segment, rows = s.run.log.read()
        _, head = dg.fly(test, "pid", plant="bench", noise_counts=0)
        n = len(head.t)
        same_log = len(rows) >= n and np.array_equal(rows[:n], np.column_stack([head.t, head.q, head.u_cmd]))
        m = LiveMonitor(segment)
        compared = agree = 0
        for k in range(100, n + 1, 100):
            m.feed(rows[k - 100 : k])
            if m.due():
                m.run(log_of(segment, rows[:k]))
            if not m.lines():
                continue  # isolating: the tab says so, no verdict yet
            upto = k if m.report is None else int(round((m.as_of - head.t[0]) / 0.01)) + 1
            truth = dg.diagnose(dg.RigLog(head.t[:upto], head.q[:upto], head.u_cmd[:upto]), segment.model).lines()
            compared += 1
            agree += m.lines() == truth
        out.append(
            f"| {name} | {n} | {'yes' if same_log else 'NO'} | {compared} | {agree} of {compared} | "
            f"{'; '.join(m.lines())} |"
        )
    return out


def _as_answer(report) -> Diagnosis:
    """The monitor's first fault as a student's diagnosis (its words are the form's)."""
    for f in report.faults:
        if f.component in COMPONENTS and f.kind in KINDS:
            return Diagnosis.checked(f.component, f.kind, f.t_s, f.size)
        if f.component in COMPONENTS and f.kind == "thrust fade":
            return Diagnosis.checked(f.component, "thrust loss", f.t_s, f.size)
    return Diagnosis.checked(NO_FAULT)


def round_study(n: int) -> list[str]:
    lesson = load_lesson("mystery_fault")
    a = dataclasses.replace(lesson.mystery, seed=1)
    out = ["| tab | hidden fault | the monitor at 60 s | scored |", "|---|---|---|---|"]
    right = 0
    for k in range(n + 1):  # the last: a tab with no fault, whatever the draws were
        draw = a.draw(f"bench {k}") if k < n else Draw(NONE)
        s = _fly_live(lesson, lesson.duration_s, draw.faults())
        segment, rows = s.run.log.read()
        rows = rows[rows[:, 0] <= lesson.duration_s + 1e-9]
        m = LiveMonitor(segment)
        m.feed(rows)
        report = m.run(log_of(segment, rows))
        sc = score(draw, _as_answer(report))
        right += sc.correct
        out.append(
            f"| {f'bench {k}' if k < n else 'control'} | {draw.words()} | {'; '.join(report.lines())} | "
            f"{'correct' if sc.correct else 'not correct'} ({sc.words()}) |"
        )
    out.append(f"\n{right} of {n + 1} diagnosed right by the monitor.")
    return out


class _Tab:
    """A minimal viser tab on loopback: the first camera message, then it reads everything."""

    def __init__(self, port: int):
        import msgspec
        import viser
        from websockets.sync.client import connect

        self.ws = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            compression=None,
            open_timeout=10,
        )
        self.ws.send(
            msgspec.msgpack.encode(
                {
                    "type": "ViewerCameraMessage",
                    "wxyz": [1.0, 0.0, 0.0, 0.0],
                    "position": [1.0, -1.5, 0.5],
                    "fov": 0.9,
                    "near": 0.01,
                    "far": 100.0,
                    "image_height": 720,
                    "image_width": 1280,
                    "look_at": [0.0, 0.0, 0.0],
                    "up_direction": [0.0, 0.0, 1.0],
                }
            )
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        try:
            for _ in self.ws:
                pass
        except Exception:  # closed at the end
            pass


def cost(tabs: int, seconds: float) -> list[str]:
    from uotcs_core.experiments.studio.faults import ThrustLoss
    from uotcs_lab.main import Lab

    lab = Lab("127.0.0.1", 0, max_sessions=tabs + 1, lighting="plain")
    assert lab.ready.wait(60)
    clients = []
    try:
        clients = [_Tab(lab.port) for _ in range(tabs)]
        deadline = time.monotonic() + 60
        while len([x for x in lab.live_sessions() if x.view is not None]) < tabs and time.monotonic() < deadline:
            time.sleep(0.1)
        sessions = lab.live_sessions()
        faulty = sessions[: tabs // 2]  # half the tabs with a fault (diagnose runs), half without
        for s in sessions:
            s.inputs.set_setpoint("elevation", 0.0)
            if s in faulty:
                s.inputs.set_hidden_faults((ThrustLoss("front", 0.3, 3.0),))
            s.view.handles["diagnose"].switch.value = True
        loop_cpu0 = lab.loop.stats["cpu_step_s"] + lab.loop.stats["cpu_push_s"]
        t0 = time.monotonic()
        time.sleep(seconds)
        wall = time.monotonic() - t0
        panels = {id(s): s.view.handles["diagnose"] for s in sessions}
        rows = []
        for label, group in (("with a fault", faulty), ("without", [s for s in sessions if s not in faulty])):
            ps = [panels[id(s)] for s in group]
            cpu, jobs = np.mean([p.cpu_s for p in ps]), np.mean([p.jobs for p in ps])
            runs = np.mean([p.monitor.runs for p in ps])
            verdicts = sorted({"; ".join(p.monitor.lines()) for p in ps})
            rows.append(
                f"| {label} | {100.0 * cpu / wall:.2f} % ({1e3 * cpu / wall:.1f} ms a second) | "
                f"{jobs / wall:.2f} | {runs:.0f} | {', '.join(verdicts)} |"
            )
        run_s = np.mean([s.run.t for s in sessions])
        loop_cpu = lab.loop.stats["cpu_step_s"] + lab.loop.stats["cpu_push_s"] - loop_cpu0
    finally:
        for c in clients:
            c.ws.close()
        lab.stop()
    # the loop thread's part: one row into the log per controller sample
    rec = LogRecorder()
    rec.restart(dg.Model(), 0.01, 0.0)
    q, u = np.zeros(3), np.zeros(2)
    c0 = time.thread_time()
    for k in range(20000):
        rec.append(k * 0.01, q, u)
    append_us = (time.thread_time() - c0) / 20000 * 1e6
    return [
        f"{tabs} tabs flying for {wall:.0f} s of wall time ({run_s:.0f} s of run each) with the monitor on; half "
        "of them with a front rotor losing 30 % from 3 s:",
        "",
        "| tabs | the monitor's CPU per tab (long-work pool) | jobs a second | diagnoses | verdict |",
        "|---|---|---|---|---|",
        *rows,
        "",
        f"The loop thread's part: one log row a controller sample, {append_us:.2f} µs "
        f"({100 * append_us * 100 / 1e6:.3f} % of a core at 100 Hz); the loop thread in all (stepping, every "
        f"view) took {100.0 * loop_cpu / wall / tabs:.2f} % of a core per tab.",
    ]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--live", action="store_true")
    p.add_argument("--round", type=int, default=0, metavar="N")
    p.add_argument("--cost", type=int, default=0, metavar="TABS")
    p.add_argument("--seconds", type=float, default=60.0)
    args = p.parse_args(argv)
    everything = not (args.live or args.round or args.cost)
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    print(f"bench_monitor: {os.cpu_count()} cores, load {load:.1f} at the start\n")
    if args.live or everything:
        print("#### Live = headless\n\n" + "\n".join(live_vs_headless()) + "\n", flush=True)
    if args.round or everything:
        print("#### A round's faults\n\n" + "\n".join(round_study(args.round or 12)) + "\n", flush=True)
    if args.cost or everything:
        print("#### Cost\n\n" + "\n".join(cost(args.cost or 4, args.seconds)) + "\n", flush=True)
    print(f"bench_monitor: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
