"""Capacity of the browser lab: N concurrent sessions driven by raw websocket clients.

    python benchmarks/bench_lab.py [--sessions 30] [--seconds 20] [--workers 1] [--max-sessions N]

Starts ``uotcs-lab`` as a subprocess on a free loopback port (timing how long it takes
until it serves), connects N websocket clients that speak viser's protocol just enough
to count as tabs (subprotocol ``viser-v<version>``, then one ``ViewerCameraMessage``:
viser creates a ``ClientHandle`` -- and the lab a session -- on a tab's first camera
message), and measures for each client over the window:

* scene update rate: websocket frames carrying at least one pose update of the
  helicopter's joint nodes (``/heli/travel...``), per second;
* simulated time advanced per wall-clock second (real-time factor), read from the
  session's status line ("t = 12.3 s") that the lab sends to the tab;
* server CPU (utime + stime of the server process and its worker processes from /proc),
  in cores;
* wire traffic per client: the bytes of every websocket frame the server sent it
  (compressed messages and raw binary arrays alike), mean and max over the clients,
  Mbit/s (target, issue 13: <= 0.5 Mbit/s a tab).

The clients run in this process (asyncio), the server in its own, so the CPU figures
are the server's alone (the clients' CPU is not counted, but it is taken from the same
two cores). Targets: 30 sessions real time with >= 30 Hz updates (issue 4), 60 with
``--workers 2`` (issue 13). The load average before and after is printed with the figures.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import zstandard

from uotcs_lab.viser_compat import wire_markdown

ROOT = Path(__file__).resolve().parents[1]
_STATUS = re.compile(r"t = \s*([0-9.]+) s")


def camera_message(width: int = 1280, height: int = 720) -> bytes:
    """A tab's first camera report, as viser's frontend sends it (plain msgpack)."""
    return msgspec.msgpack.encode(
        {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [1.0, -1.5, 0.5],
            "fov": 0.9,
            "near": 0.01,
            "far": 100.0,
            "image_height": height,
            "image_width": width,
            "look_at": [0.0, 0.0, 0.0],
            "up_direction": [0.0, 0.0, 1.0],
        }
    )


def decode_frame(raw: bytes, dctx: zstandard.ZstdDecompressor) -> list[dict]:
    """The messages of one server->client frame (viser's hybrid zstd + msgpack format)."""
    n_inner = int.from_bytes(raw[0:8], "little")
    n_compressed = int.from_bytes(raw[8:16], "little")
    inner = dctx.decompress(raw[16 : 16 + n_compressed], max_output_size=n_inner)
    return msgspec.msgpack.decode(inner)["messages"]


@dataclass
class ClientStats:
    frames: int = 0
    pose_frames: int = 0
    bytes: int = 0
    sim_t: list = field(default_factory=list)  # (wall, simulated t) from the status line
    error: str | None = None


# What a student does: step the elevation setpoint now and then (and, if the lab runs
# manual thrust, open the throttles) -- so that the helicopters actually move.
ELEVATION_SLIDER = "elevation setpoint (deg)"
THRUST_SLIDERS = ("Ff front motor (N)", "Fb back motor (N)")
STEP_EVERY_S = 6.0
STEP_VALUES = (-10.0, 20.0)


def gui_update(uuid: str, value) -> bytes:
    """A tab moving one widget (client -> server GuiUpdateMessage)."""
    return msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})


def _note(messages: list[dict], stats: ClientStats, now: float, scene_prefix: str, sliders: dict | None = None) -> None:
    pose = False
    for m in messages:
        kind = m.get("type")
        if kind in ("SetOrientationMessage", "SetPositionMessage") and m.get("name", "").startswith(scene_prefix):
            pose = True
        elif kind == "GuiSliderMessage" and sliders is not None:
            sliders[m["props"]["label"]] = m["uuid"]
        elif kind == "GuiUpdateMessage":
            content = wire_markdown(m)
            if content is not None:
                found = _STATUS.search(content)
                if found:
                    stats.sim_t.append((now, float(found.group(1))))
    if pose:
        stats.pose_frames += 1


async def run_client(
    url: str, version: str, stats: ClientStats, t_start: float, t_end: float, scene_prefix: str = "/heli/travel"
) -> None:
    """One fake tab: connect, announce a camera, count what arrives inside [t_start, t_end]."""
    import websockets

    dctx = zstandard.ZstdDecompressor()
    sliders: dict[str, str] = {}
    next_step, n_steps, throttles = 0.0, 0, False
    try:
        async with websockets.connect(
            url, subprotocols=[f"viser-v{version}"], max_size=None, compression=None, open_timeout=20
        ) as ws:
            await ws.send(camera_message())
            while True:
                now = time.perf_counter()
                if now >= t_end:
                    return
                try:
                    raw = await asyncio.wait_for(ws.recv(), timeout=t_end - now)
                except asyncio.TimeoutError:
                    return
                now = time.perf_counter()
                counting = now >= t_start
                if counting:
                    stats.frames += 1
                    stats.bytes += len(raw)
                _note(decode_frame(raw, dctx), stats if counting else ClientStats(), now, scene_prefix, sliders)
                if not throttles and all(k in sliders for k in THRUST_SLIDERS):
                    for label in THRUST_SLIDERS:
                        await ws.send(gui_update(sliders[label], 0.12))
                    throttles = True
                if ELEVATION_SLIDER in sliders and now >= next_step:
                    value = STEP_VALUES[n_steps % len(STEP_VALUES)]
                    await ws.send(gui_update(sliders[ELEVATION_SLIDER], value))
                    n_steps += 1
                    next_step = now + STEP_EVERY_S
    except Exception as exc:  # report, do not hide: a refused client is a finding
        stats.error = f"{type(exc).__name__}: {exc}"


def start_lab(max_sessions: int, extra_args=()) -> tuple[subprocess.Popen, int, float]:
    """Start ``uotcs-lab`` on a free port; return (process, port, seconds until it printed ready)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-u",
            "-m",
            "uotcs_lab.main",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--max-sessions",
            str(max_sessions),
            *extra_args,
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    for line in proc.stdout:
        found = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        if found and "ready" in line:
            return proc, int(found.group(1)), time.perf_counter() - t0
    raise RuntimeError(f"uotcs-lab exited before serving (code {proc.wait()})")


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process and of its child processes (``--workers``) from /proc, in s."""
    total = 0.0
    for p in [pid, *child_pids(pid)]:
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except FileNotFoundError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def child_pids(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry.name))
            except (FileNotFoundError, ProcessLookupError, IndexError):
                pass
    return found


async def measure(port: int, pid: int, n: int, seconds: float, warmup: float) -> dict:
    import viser

    url = f"ws://127.0.0.1:{port}"
    stats = [ClientStats() for _ in range(n)]
    t0 = time.perf_counter()
    t_start, t_end = t0 + warmup, t0 + warmup + seconds
    tasks = [asyncio.create_task(run_client(url, viser.__version__, s, t_start, t_end)) for s in stats]
    await asyncio.sleep(max(0.0, t_start - time.perf_counter()))
    cpu0, w0 = cpu_seconds(pid), time.perf_counter()
    await asyncio.gather(*tasks)
    cpu1, w1 = cpu_seconds(pid), time.perf_counter()
    rates = [s.pose_frames / seconds for s in stats]
    rtfs = []
    for s in stats:
        if len(s.sim_t) >= 2:
            (wa, ta), (wb, tb) = s.sim_t[0], s.sim_t[-1]
            if wb > wa:
                rtfs.append((tb - ta) / (wb - wa))
    return {
        "sessions": n,
        "seconds": seconds,
        "errors": [s.error for s in stats if s.error],
        "update_hz_min": min(rates),
        "update_hz_mean": sum(rates) / n,
        "rtf_min": min(rtfs) if rtfs else float("nan"),
        "rtf_mean": sum(rtfs) / len(rtfs) if rtfs else float("nan"),
        "server_cpu_cores": (cpu1 - cpu0) / (w1 - w0),
        "mbit_s_per_client": sum(s.bytes for s in stats) * 8 / seconds / n / 1e6,
        "mbit_s_max": max(s.bytes for s in stats) * 8 / seconds / 1e6,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sessions", type=int, default=30)
    ap.add_argument("--seconds", type=float, default=20.0, help="measurement window, s")
    ap.add_argument("--warmup", type=float, default=8.0, help="time for all tabs to connect, s")
    ap.add_argument("--workers", type=int, default=1, help="uotcs-lab --workers (lab processes behind the port)")
    ap.add_argument(
        "--max-sessions",
        type=int,
        default=None,
        help="uotcs-lab --max-sessions (default: --sessions, so that every tab gets a place)",
    )
    args = ap.parse_args(argv)
    if not 1 <= args.sessions <= 200:
        ap.error(f"--sessions {args.sessions} is out of range; allowed 1 to 200")
    max_sessions = args.sessions if args.max_sessions is None else args.max_sessions
    proc, port, t_ready = start_lab(max_sessions=max_sessions, extra_args=("--workers", str(args.workers)))
    load_before = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    try:
        result = asyncio.run(measure(port, proc.pid, args.sessions, args.seconds, args.warmup))
    finally:
        proc.terminate()
        proc.wait(10)
    print(f"lab ready after            {t_ready:.2f} s (process start to printed URL)")
    print(
        f"sessions                   {result['sessions']} (errors: {len(result['errors'])}; "
        f"{args.workers} worker process(es); load average before {load_before})"
    )
    for e in result["errors"][:3]:
        print(f"  client error: {e}")
    print(f"scene updates per client   min {result['update_hz_min']:.1f} Hz, mean {result['update_hz_mean']:.1f} Hz")
    print(f"real-time factor           min {result['rtf_min']:.3f}, mean {result['rtf_mean']:.3f}")
    print(f"server CPU                 {result['server_cpu_cores']:.2f} cores (of {os.cpu_count()}; all its processes)")
    print(f"load average after         {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
    print(
        f"traffic per client         mean {result['mbit_s_per_client']:.3f} Mbit/s, "
        f"max {result['mbit_s_max']:.3f} Mbit/s (wire bytes of every frame)"
    )
    ok = (
        not result["errors"]
        and result["update_hz_min"] >= 30.0
        and result["rtf_min"] >= 0.95
        and result["mbit_s_max"] <= 0.5
    )
    print("target (>= 30 Hz, real time, <= 0.5 Mbit/s, every session):", "MET" if ok else "NOT MET")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
