"""The studio's expensive clicks cannot starve the lab (issue 29, item 2): app/studio/jobs.py
(one job per tab, tabs in turn, a CPU budget) and app/studio/process.py (the computing in a
process of its own, which no lab outlives), then the lab under tabs flooding "simulate".

Each test fails without the protection it names: FIFO order, a queue without a bound,
no pacing, work prepared for refused clicks, a studio process left behind, jobs on the
lab's own threads (the other tab's scene rate: 19-32 % of idle with five flooders, before).
"""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from _labtools import open_session, wait_until
from uotcs_core.experiments import studio
from uotcs_core.experiments.studio.run import RunTimeout
from uotcs_lab.studio import jobs as studio_jobs
from uotcs_lab.panels.studio import StudioPanel
from uotcs_lab.studio.jobs import BusyError, FairScheduler
from uotcs_lab.studio.process import NICE, StudioProcess, StudioProcessError, _portable

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class FakeProcess:
    """Stands in for the studio's process: ``call`` answers at once and reports ``cpu`` s."""

    def __init__(self, cpu: float = 0.0):
        self.cpu, self.calls = cpu, []

    def call(self, kind, *args, timeout):
        self.calls.append((kind, args))
        return args, self.cpu


# --------------------------------------------------------------------------- the scheduler
def test_tabs_take_turns_rather_than_clicks_first_come_first_served():
    jobs = FairScheduler(FakeProcess(), per_owner=2)
    gate, order = threading.Event(), []

    def job(_compute, name):
        gate.wait(10)
        order.append(name)

    futures = [jobs.submit("A", "a run", job, "A1")]
    assert wait_until(lambda: jobs.stats["started"] == 1)  # A1 runs; the rest wait behind it
    futures += [
        jobs.submit(owner, "a run", job, name) for owner, name in (("A", "A2"), ("B", "B1"), ("B", "B2"), ("C", "C1"))
    ]
    gate.set()
    for f in futures:
        f.result(10)
    # FIFO over the clicks would be A1 A2 B1 B2 C1: tab C behind both of A's and B's
    assert order == ["A1", "B1", "C1", "A2", "B2"]


def test_a_tab_has_at_most_its_bound_of_jobs_and_a_refusal_starts_nothing():
    process = FakeProcess()
    jobs = FairScheduler(process)  # MAX_PER_TAB: one job a tab, waiting or running
    gate = threading.Event()
    first = jobs.submit("A", "a run", lambda compute: (gate.wait(10), compute("run", 1)))
    assert not jobs.admits("A") and jobs.busy("A") and jobs.admits("B")
    with pytest.raises(BusyError):
        jobs.submit("A", "a run", lambda compute: compute("run", 2))
    other = jobs.submit("B", "a run", lambda compute: compute("run", 3))
    assert jobs.ahead("B") == 1  # A's job runs first
    gate.set()
    first.result(10), other.result(10)
    assert [args for _, args in process.calls] == [(1,), (3,)]  # the refused job never ran
    assert jobs.stats["refused"] == 1 and jobs.stats["started"] == 2
    assert wait_until(lambda: jobs.admits("A"))  # free again once its job is done
    jobs.submit("A", "a run", lambda compute: compute("run", 4)).result(10)


def test_a_closed_tabs_waiting_job_never_runs():
    jobs = FairScheduler(FakeProcess(), per_owner=2)
    gate, ran = threading.Event(), []
    jobs.submit("A", "a run", lambda compute: gate.wait(10))
    waiting = jobs.submit("B", "a run", lambda compute: ran.append("B"))
    assert jobs.forget("B") == 1 and waiting.result(1) is None and jobs.admits("B")
    gate.set()
    jobs.submit("C", "a run", lambda compute: ran.append("C")).result(10)
    assert ran == ["C"]


def test_the_budget_paces_the_studios_cpu_seconds_per_wall_second():
    """12 jobs of 0.1 CPU-s each (reported by the studio's process) at 2 cores with a
    burst of 0.1 s: the budget owes (1.2 - 0.1 - 0.1) / 2 = 0.5 s of waiting, however fast
    the machine. Without pacing they take a few ms."""
    jobs = FairScheduler(FakeProcess(cpu=0.1), budget=2.0, burst=0.1, per_owner=12)
    t0 = time.monotonic()
    futures = [jobs.submit("A", "a run", lambda compute: compute("run")) for _ in range(12)]
    for f in futures:
        f.result(30)
    assert time.monotonic() - t0 >= 0.45
    assert jobs.stats["cpu_s"] >= 1.2 and jobs.stats["paced_s"] >= 0.45


def test_the_budget_counts_a_jobs_own_thread_time_too():
    jobs = FairScheduler(FakeProcess(cpu=0.0), budget=1.0, burst=0.0, per_owner=2)

    def busy(_compute):
        end = time.thread_time() + 0.1
        while time.thread_time() < end:  # putting a result into widgets costs the lab's CPU
            pass

    jobs.submit("A", "a run", busy).result(30)
    assert wait_until(lambda: jobs.stats["finished"] == 1)
    assert jobs.stats["cpu_s"] >= 0.1  # paid for, though the studio's process reported nothing


# --------------------------------------------------------------------------- the studio's process
def _nice(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[16])


def test_runs_compute_in_a_niced_process_of_their_own_with_the_headless_numbers():
    process = StudioProcess()
    try:
        test = studio.get_test("step_m30_0")
        run, cpu = process.call("run", test, "pid", "paper", None, 30.0, None, timeout=60)
        pid = process.pid
        assert pid is not None and pid != os.getpid() and cpu > 0
        assert _nice(pid) == min(19, _nice(os.getpid()) + NICE)
        headless = studio.run_test(test, "pid", plant="paper")
        assert [r.value for r in run.results] == [r.value for r in headless.results]
        with pytest.raises(ValueError, match="allowed: warm, run, analyze"):
            process.call("open a file", "/etc/passwd", timeout=5)
        # a job's own error crosses as itself: the panel tells the student its words
        with pytest.raises(ValueError, match="kind"):
            process.call("run", test, "no-such-kind", "paper", None, 30.0, None, timeout=60)
        # a run has a budget of CPU seconds (not wall time: a niced process may wait for the CPU)
        with pytest.raises(RunTimeout, match="took more than 0.05 s of CPU time"):
            process.call("run", studio.get_test("verification"), "lqr", "paper", None, 0.05, None, timeout=60)
        # what the studio's process cannot import comes back in words, and it serves on
        with pytest.raises(StudioProcessError, match="its arguments cannot be read here"):
            process.call("run", Unreadable(), "pid", "paper", None, 30.0, None, timeout=60)
        assert process.pid == pid
        # a job over its time: the process is stopped, the next job gets a new one
        with pytest.raises(TimeoutError, match="within 0.01 s"):
            process.call("run", test, "pid", "paper", None, 30.0, None, timeout=0.01)
        assert wait_until(lambda: not Path(f"/proc/{pid}").exists(), 5)
        process.call("analyze", test, "pid", "paper", 20, timeout=60)
        assert process.starts == 2 and process.pid != pid
    finally:
        process.close()


class Unreadable:
    """A class of this test module: the studio's process cannot import it."""


class NeedsTwo(Exception):
    def __init__(self, a, b):  # pickles, but cannot be made again from its args
        super().__init__(f"{a} and {b}")


def test_an_error_crosses_as_itself_or_as_its_builtin_kind():
    assert isinstance(_portable(ValueError("x")), ValueError)
    again = _portable(type("LocalTimeout", (TimeoutError,), {})("slow"))  # no importable class
    assert type(again) is TimeoutError and "LocalTimeout: slow" in str(again)
    bug = _portable(NeedsTwo(1, 2))
    assert type(bug) is StudioProcessError and "NeedsTwo: 1 and 2" in str(bug)


def test_a_killed_lab_leaves_no_studio_process_behind():
    code = textwrap.dedent("""
        import sys
        from uotcs_lab.studio.process import StudioProcess
        p = StudioProcess()
        p.call("warm", timeout=120)
        print(p.pid, flush=True)
        sys.stdin.read()
    """)
    parent = subprocess.Popen(
        [sys.executable, "-c", code], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        child = int(parent.stdout.readline())
        assert Path(f"/proc/{child}").exists()
        parent.send_signal(signal.SIGKILL)  # no clean-up runs: the child sees its stdin close
        parent.wait(10)
        assert wait_until(
            lambda: (
                not Path(f"/proc/{child}").exists()
                or Path(f"/proc/{child}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
            ),
            10,
        )
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


# --------------------------------------------------------------------------- the lab
@pytest.fixture(scope="module")
def lab_options() -> dict:
    return {"max_sessions": 3}


def test_a_flood_of_simulate_clicks_prepares_one_run_at_a_time_and_tells_busy_rarely(
    lab, no_tabs_left, raw_tab, monkeypatch
):
    prepared = []
    chosen = StudioPanel.chosen_test

    def counting(self):
        prepared.append(self)
        return chosen(self)

    monkeypatch.setattr(StudioPanel, "chosen_test", counting)
    t, s = open_session(lab, raw_tab)
    panel = s.view.handles["studio"]
    prepared.clear()  # the panel's build showed the test's specs
    jobs = studio_jobs.scheduler()
    jobs.warm().result(60)
    assert wait_until(lambda: not panel.job.busy, 60)
    simulate = t.widget_uuid("simulate")
    admitted = jobs.stats["admitted"]
    clicks, t0 = 0, time.monotonic()
    while time.monotonic() - t0 < 4.0:  # 50 clicks a second: inside the message budget, all reach the lab
        t.click(simulate)
        clicks += 1
        time.sleep(0.02)
    assert wait_until(lambda: not panel.job.busy, 60)
    runs = panel.runs.ids()[-1]  # the newest run's number (the list keeps the newest MAX_RUNS)
    assert clicks >= 150 and 1 <= runs <= clicks // 4
    # every test prepared became a run: the refused clicks prepared nothing (before: one each)
    assert len([p for p in prepared if p is panel]) == runs == jobs.stats["admitted"] - admitted
    busy = [m for m in list(t.messages) if m.get("type") == "NotificationShowMessage" and "busy" in m["props"]["body"]]
    assert 1 <= len(busy) <= 4.0 / studio_jobs.BUSY_NOTICE_S + 1  # before: one notice per refused click


def test_a_failed_studio_process_is_a_sentence_in_the_tab_and_the_whole_story_in_the_log(
    lab, no_tabs_left, raw_tab, monkeypatch, caplog
):
    class Failing:
        def call(self, kind, *args, timeout):
            raise StudioProcessError('a bug\nTraceback (most recent call last):\n  File "/srv/lab/x.py", line 1')

    t, s = open_session(lab, raw_tab)
    panel = s.view.handles["studio"]
    jobs = studio_jobs.scheduler()
    jobs.warm().result(60)
    monkeypatch.setattr(jobs, "process", Failing())
    with caplog.at_level("ERROR", logger="uotcs_lab"):
        assert panel.start_run().result(30) is None
        assert wait_until(lambda: not panel.job.busy)
        assert panel.start_analysis().result(30) is None
    said = "the studio's process failed (the lab's log says why); press the button again"

    def bodies() -> list[str]:
        return [m["props"]["body"] for m in list(t.messages) if m.get("type") == "NotificationShowMessage"]

    assert wait_until(lambda: bodies().count(said) == 2), bodies()
    assert not any("Traceback" in b or "/srv/lab" in b for b in bodies())
    assert said in panel.status.content
    assert sum("a bug" in r.getMessage() and "x.py" in r.getMessage() for r in caplog.records) == 2


def test_workers_each_run_their_studio_process_and_stop_it_with_them():
    R = _load("soak_reliability")
    B = _load("bench_memory")
    lab = R.LabProcess(max_sessions=4, extra=("--workers", "2"))
    tabs, children = [], []

    def studios() -> list[int]:
        return [
            c
            for w in R.child_pids(lab.proc.pid)
            for c in R.child_pids(w)
            if b"uotcs_lab.studio.process" in Path(f"/proc/{c}/cmdline").read_bytes()
        ]

    try:
        tabs = [R.Tab(lab.port) for _ in range(2)]  # one on each worker (the fewest open connections)
        for t in tabs:
            t.uuid("simulate")
        # each worker's first Studio tab starts (and warms) that worker's own studio process
        assert wait_until(lambda: len(studios()) == 2, 30), studios()
        children = studios()
        assert len({int(Path(f"/proc/{c}/stat").read_text().rsplit(")", 1)[1].split()[1]) for c in children}) == 2
        tabs[0].set(tabs[0].uuid("simulate"), True)  # and a run goes through it (niced: slow on a busy machine)
        assert wait_until(lambda: B.runs_done(tabs[0]) >= 1, 75), tabs[0].notices()
    finally:
        for t in tabs:
            t.close()
        lab.stop()
    assert wait_until(lambda: not any(Path(f"/proc/{c}").exists() for c in children), 10)


@pytest.mark.timing
def test_another_tabs_scene_and_controls_hold_while_five_tabs_flood_simulate():
    """The benchmark's scenario, shorter: the watcher's scene rate during the flood against
    its idle rate measured just before, and its setpoint echoes against its idle ones.
    With five flooders and one worker, before: 9-32 % of the idle rate in eight runs at load
    1-15; after: 62-103 % in twelve (the lower end at load 10-17, where every extra ms of the
    lab's own work costs it a share of two cores a dozen processes want). Half the idle rate
    tells the two apart at any load seen; the benchmark's target on a quiet machine is 80 %."""
    F = _load("bench_fairness")
    # the first run probed for 1 s, not 4 (none of its figures is asserted here): the watcher's
    # first echoes are behind it, and the run is awaited before the idle baseline as ever
    r = F.scenario(flooders=5, workers=1, seconds=5.0, rate=20.0, cold_seconds=1.0)
    idle, during = r["idle"], r["during"]
    # the flood made the studio work (how much depends on the machine's load: tabs' turns are
    # test_tabs_take_turns_rather_than_clicks_first_come_first_served's)
    assert sum(r["runs"]) >= 1 and r["clicks"] >= 400, r
    assert during["hz"] >= 0.5 * idle["hz"], (during["hz"], idle["hz"])
    assert max(during["echoes"]) <= 0.3 + 3 * max(idle["echoes"]), (during["echoes"], idle["echoes"])
    assert r["tracebacks"] == 0
