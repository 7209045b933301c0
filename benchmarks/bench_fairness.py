"""CPU fairness: another tab's scene and controls while tabs press "simulate" without pause (issue 29, item 2).

    python benchmarks/bench_fairness.py [--flooders 1 5] [--workers 1] [--seconds 12] [--rate 20]

For each count of flooding tabs, a fresh ``uotcs-lab`` (``soak_reliability.LabProcess``)
and one watching tab (raw websockets, ``soak_reliability.Tab``):

1. *cold*: one tab presses "simulate" once (the lab's first run: the studio's imports and
   kernels); the watcher's longest gap between two scene frames (see below) and its
   slowest echo in the 4 s after the click, and how long the run took;
2. *idle*: once that run is done, the watcher's scene rate (frames carrying a pose of the
   rig, per second) and its setpoint echoes (seconds from a click on "step elevation to
   (deg)" until the elevation slider's new value comes back: viser's callback pool, the
   tab's worker and the callback, the path of every control) over ``--seconds``, and the
   CPU of each lab process (of its studio process in brackets);
3. *flood*: ``--flooders`` tabs each press "simulate" ``--rate`` times a second (inside
   the message budget, so every click reaches the lab) for ``--seconds``; the watcher's
   rate and echoes meanwhile, each flooder's completed runs and the server's CPU.

With ``--workers 2`` every flooder is put on the watcher's worker process: connections
are handed to the worker with the fewest open ones (lowest number first), so an idle
filler tab opened before each flooder takes the other worker's turn. Each worker's CPU
is printed, so the placement shows. The load average is printed before and after.

Every loop is bounded in count and time and talks only to 127.0.0.1.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import threading
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_lab import child_pids, cpu_seconds  # noqa: E402
from bench_memory import runs_done  # noqa: E402
from soak_reliability import LabProcess, Tab  # noqa: E402
from uotcs_lab.viser_compat import wire_markdown  # noqa: E402  (viser's private wire names stay there)

STEP = "step elevation to (deg)"
SLIDER = "elevation setpoint (deg)"
TARGETS = ("-15", "20")
ECHO_TIMEOUT_S = 5.0
PROBE_EVERY_S = 0.4


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def echo_time(tab: Tab, step: str, slider: str, target: str, timeout: float = ECHO_TIMEOUT_S) -> float:
    """Seconds from a click on the step button ``target`` until the slider says so (inf: never)."""
    t0 = time.monotonic()
    tab.set(step, target)
    found = tab.wait_for(
        lambda m: (
            m.get("type") == "GuiUpdateMessage"
            and m.get("uuid") == slider
            and m.get("updates", {}).get("value") == float(target)
        ),
        timeout,
        since=t0,
    )
    return math.inf if found is None else found[0] - t0


def slider_value(tab: Tab, uuid: str) -> float:
    """The slider's value as the tab last heard it (its creation, then its updates)."""
    value = None
    for _, m in tab.find(lambda m: m.get("uuid") == uuid):
        if m.get("type") == "GuiSliderMessage":
            value = m.get("value")
        elif "value" in m.get("updates", {}):
            value = m["updates"]["value"]
    return value


def probe(tab: Tab, seconds: float) -> dict:
    """The watcher over ``seconds``: scene rate, echoes, longest gap between scene frames."""
    step, slider = tab.uuid(STEP), tab.uuid(SLIDER)
    t0 = time.monotonic()
    echoes = []
    while time.monotonic() - t0 < seconds:
        # the other target than the slider shows: viser sends no update of an unchanged value
        target = TARGETS[1] if slider_value(tab, slider) == float(TARGETS[0]) else TARGETS[0]
        echoes.append(echo_time(tab, step, slider, target))
        time.sleep(max(0.0, PROBE_EVERY_S - (echoes[-1] if math.isfinite(echoes[-1]) else 0.0)))
    t1 = time.monotonic()
    with tab.lock:
        poses = [t for t in tab.pose_times if t0 <= t < t1]
    gaps = [b - a for a, b in zip([t0, *poses], [*poses, t1])]
    return {"hz": len(poses) / (t1 - t0), "echoes": echoes, "gap": max(gaps)}


def echo_words(echoes: list[float]) -> str:
    done = [e for e in echoes if math.isfinite(e)]
    lost = len(echoes) - len(done)
    if not done:
        return f"none of {len(echoes)} came back within {ECHO_TIMEOUT_S:g} s"
    return f"median {statistics.median(done):.3f} s, max {max(done):.3f} s of {len(echoes)}" + (
        f", {lost} not within {ECHO_TIMEOUT_S:g} s" if lost else ""
    )


def flood(tab: Tab, uuid: str, rate: float, seconds: float, stop: threading.Event) -> int:
    """Press ``uuid`` ``rate`` times a second for ``seconds`` (bounded); returns the clicks sent."""
    t0, n = time.monotonic(), 0
    while not stop.is_set() and (now := time.monotonic()) - t0 < seconds:
        while n < int((now - t0) * rate) + 1:
            tab.set(uuid, True)
            n += 1
        time.sleep(0.005)
    return n


def own_cpu(pid: int) -> float:
    """utime + stime of process ``pid`` alone, s (0 once it has gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lab_cpu(lab: LabProcess, workers: int) -> list[tuple[int, float, float]]:
    """(pid, its own CPU s, its child processes' CPU s: the studio's) of each lab process:
    the lab's, or each worker's."""
    pids = child_pids(lab.proc.pid) if workers > 1 else [lab.proc.pid]
    return [(pid, own_cpu(pid), cpu_seconds(pid) - own_cpu(pid)) for pid in pids]


def cpu_words(before, after, seconds: float) -> str:
    """Cores of each lab process over a window, and of its studio process in brackets."""
    then = {pid: (own, kids) for pid, own, kids in before}
    return ", ".join(
        f"{(own - then.get(pid, (0, 0))[0]) / seconds:.2f} ({(kids - then.get(pid, (0, 0))[1]) / seconds:.2f})"
        for pid, own, kids in after
    )


def scenario(flooders: int, workers: int, seconds: float, rate: float, cold_seconds: float = 4.0) -> dict:
    """The three phases (module docstring); ``cold_seconds``: how long the watcher is probed
    during the first run (0: not at all, only the run awaited; ``cold`` is then None)."""
    lab = LabProcess(max_sessions=2 * flooders + 4, extra=("--workers", str(workers)))
    tabs: list[Tab] = []
    try:
        watcher = Tab(lab.port)
        tabs.append(watcher)
        watcher.widgets()
        first = []
        for _ in range(flooders + 1):  # the cold run's tab and the flooders, on the watcher's worker
            if workers > 1:
                filler = Tab(lab.port)
                tabs.append(filler)
                filler.uuid(SLIDER)  # its hand-out is done and counted before the next tab's
            tab = Tab(lab.port)
            tabs.append(tab)
            first.append(tab)
        simulate = [t.uuid("simulate") for t in first]
        time.sleep(3.0)  # every tab built (a tab's first seconds carry its whole GUI and meshes)
        # The lab's first run, while the watcher measures: the studio's imports and kernels
        # (in the studio's process, warmed since the first tab was built, if it is done).
        cold_tab, cold_uuid = first[0], simulate[0]
        t_click = time.monotonic()
        cold_tab.set(cold_uuid, True)
        cold = probe(watcher, cold_seconds) if cold_seconds > 0 else None
        done = cold_tab.wait_for(lambda m: (wire_markdown(m) or "").startswith("Run 1: "), 60.0, since=t_click)
        cold_run_s = math.inf if done is None else done[0] - t_click
        time.sleep(1.0)
        cpu0, w0 = lab_cpu(lab, workers), time.monotonic()
        idle = probe(watcher, seconds)  # nothing else happens: the baseline
        idle_cpu = cpu_words(cpu0, lab_cpu(lab, workers), time.monotonic() - w0)
        before = {t: runs_done(t) for t in first[1:]}
        stop, sent = threading.Event(), {}
        threads = [
            threading.Thread(target=lambda t=t, u=u: sent.setdefault(t, flood(t, u, rate, seconds + 1.5, stop)))
            for t, u in zip(first[1:], simulate[1:])
        ]
        cpu0, w0 = lab_cpu(lab, workers), time.monotonic()
        for th in threads:
            th.start()
        time.sleep(1.0)  # the flood under way
        during = probe(watcher, seconds)
        stop.set()
        for th in threads:
            th.join()
        flood_cpu = cpu_words(cpu0, lab_cpu(lab, workers), time.monotonic() - w0)
        time.sleep(1.0)
        runs = [runs_done(t) - before[t] for t in first[1:]]
        busy = sum(len(t.notices("busy")) for t in first[1:])
        return {
            "idle": idle,
            "cold": cold,
            "cold_run_s": cold_run_s,
            "during": during,
            "runs": runs,
            "clicks": sum(sent.values()),
            "busy_notices": busy,
            "idle_cpu": idle_cpu,
            "flood_cpu": flood_cpu,
            "tracebacks": lab.tracebacks(),
        }
    finally:
        for t in tabs:
            t.close()
        lab.stop()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--flooders", type=int, nargs="+", default=[1, 5])
    p.add_argument("--workers", type=int, default=1, help="uotcs-lab --workers (lab processes behind the port)")
    p.add_argument("--seconds", type=float, default=12.0, help="each measurement window, s")
    p.add_argument("--rate", type=float, default=20.0, help="clicks on 'simulate' a second, per flooding tab")
    args = p.parse_args(argv)
    if not all(1 <= n <= 10 for n in args.flooders):
        p.error(f"--flooders {args.flooders}: allowed 1 to 10 tabs each")
    if not 1 <= args.rate <= 150:
        p.error(f"--rate {args.rate:g}: allowed 1 to 150 clicks a second (the door lets 200 messages a second through)")
    ok = True
    for n in args.flooders:
        load0 = loadavg()
        r = scenario(n, args.workers, args.seconds, args.rate)
        idle, during, cold = r["idle"], r["during"], r["cold"]
        ratio = during["hz"] / max(idle["hz"], 1e-9)
        done = [e for e in during["echoes"] if math.isfinite(e)]
        worst = max(during["echoes"]) if during["echoes"] else math.inf
        met = ratio >= 0.8 and worst < 0.3
        ok &= met
        print(
            f"--- {n} flooding tab(s), --workers {args.workers}, {args.rate:g} clicks/s each; "
            f"load average before {load0}, after {loadavg()}"
        )
        print(
            f"first run (cold)      longest scene gap {cold['gap']:.3f} s; echo {echo_words(cold['echoes'])}; "
            f"the run took {r['cold_run_s']:.2f} s"
        )
        print(
            f"watcher idle          scene {idle['hz']:.1f} Hz; setpoint echo {echo_words(idle['echoes'])}; "
            f"lab CPU {r['idle_cpu']} cores"
        )
        print(
            f"watcher during flood  scene {during['hz']:.1f} Hz ({100 * ratio:.0f} % of idle), longest gap "
            f"{during['gap']:.3f} s; setpoint echo {echo_words(during['echoes'])}"
        )
        print(
            f"flooders              {r['clicks']} clicks, runs completed {r['runs']}, 'busy' notices "
            f"{r['busy_notices']}; lab CPU {r['flood_cpu']} cores; "
            f"tracebacks {r['tracebacks']}"
        )
        print(
            f"target (>= 80 % of idle rate, every echo < 0.3 s): {'MET' if met else 'NOT MET'}"
            + ("" if done else " (no echo came back)")
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
