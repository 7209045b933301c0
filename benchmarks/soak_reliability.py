"""Hostile tabs against a real ``uotcs-lab``: the figures of issue 12, and a longer soak.

    python benchmarks/soak_reliability.py [--flood-seconds 10] [--rate 2000] [--churn 400] [--workers 1]

Starts ``uotcs-lab`` as a subprocess on a free loopback port and attacks it with raw
websocket clients that speak viser's protocol (``tests/test_reliability.py`` runs the
same scenarios, shorter, in the suite):

* every input widget gets values no such widget can send; each must be refused with
  the widget's real value sent back, and the server must print no traceback;
* one tab floods a dropdown at ``--rate`` messages a second while another tab's scene
  rate is measured and its speed slider is moved (each change must show up on its
  status line, and quickly);
* upload parts aimed at a slider; reconnect-and-guess the instructor token; a page of
  a foreign origin; ``--churn`` connect/close cycles, then the session count and RSS.

Every loop is bounded in count and time and talks only to 127.0.0.1.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgspec
import zstandard

if str(Path(__file__).resolve().parent) not in sys.path:  # also when loaded by file (tests/test_reliability.py)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_lab import child_pids  # noqa: E402  (the lab's worker processes)
from uotcs_lab.viser_compat import wire_markdown  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "reliability-token-0123456789"
FRIEND = "http://friend.example:8000"  # given to the lab with --allow-origin
SPEED = "speed (x real time)"
INPUT_KINDS = {
    "GuiSliderMessage": "number",
    "GuiNumberMessage": "number",
    "GuiDropdownMessage": "choice",
    "GuiButtonGroupMessage": "choice",
    "GuiCheckboxMessage": "bool",
    "GuiTextMessage": "text",
    "GuiButtonMessage": "button",
}
# Values no widget of the kind can send (so every one of them must be refused).
HOSTILE = {
    "number": ["abc", None, [1, 2], {"k": 1}, True, 1e308, -1e308, float("nan"), float("inf"), "x" * 20000],
    "choice": ["no such option", "<img src=x onerror=alert(1)>", None, 7, [1], {"k": 1}, True, "x" * 20000],
    "bool": ["yes", None, 1, 0.5, [True], {"k": 1}, "x" * 20000],
    "text": [None, 7, 1.5, True, [1, 2], {"k": 1}, "x" * 20000],
    "button": ["click", None, 7, False, [True], {"k": 1}, "x" * 20000],
}


def camera_message() -> dict:
    return {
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


# --------------------------------------------------------------------------- the lab
class LabProcess:
    """``uotcs-lab`` on a free loopback port, its stderr kept in a file."""

    def __init__(self, max_sessions: int = 8, extra=()):
        self.err = tempfile.NamedTemporaryFile("w+", prefix="uotcs-lab-stderr-", suffix=".txt", delete=False)
        self.proc = subprocess.Popen(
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
                "--instructor-token",
                TOKEN,
                "--allow-origin",
                FRIEND,
                *extra,
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=self.err,
            text=True,
        )
        deadline = time.monotonic() + 120
        for line in self.proc.stdout:
            found = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
            if found and "ready" in line:
                self.port = int(found.group(1))
                break
            if time.monotonic() > deadline:
                break
        else:
            raise RuntimeError(f"uotcs-lab exited before serving: {self.stderr()[-2000:]}")
        # Keep reading stdout so that the pipe never fills.
        threading.Thread(target=lambda: [None for _ in self.proc.stdout], daemon=True).start()

    def stderr(self) -> str:
        with open(self.err.name, encoding="utf-8", errors="replace") as f:
            return f.read()

    def tracebacks(self) -> int:
        return self.stderr().count("Traceback")

    def log_bytes(self) -> int:
        return os.path.getsize(self.err.name)

    def rss_mb(self) -> float:
        """Resident memory of the lab and of its worker processes (``--workers``), MB."""
        kb = 0
        for pid in [self.proc.pid, *child_pids(self.proc.pid)]:
            try:
                with open(f"/proc/{pid}/status") as f:
                    kb += next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
            except (OSError, StopIteration):
                pass
        return kb / 1024.0

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        os.unlink(self.err.name)


# --------------------------------------------------------------------------- a tab
class Tab:
    """A raw viser client: sends what it is told, records what arrives and when."""

    def __init__(self, port: int, *, origin: str | None = None, camera: bool = True):
        import viser
        from websockets.sync.client import connect

        self.ws = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            origin=origin,
            max_size=None,
            compression=None,
            open_timeout=15,
        )
        self.messages: list[tuple[float, dict]] = []
        self.pose_times: list[float] = []
        self.lock = threading.Lock()
        self.close_code = None
        self._dctx = zstandard.ZstdDecompressor()
        threading.Thread(target=self._read, daemon=True).start()
        if camera:
            try:
                self.send(camera_message())
            except Exception:  # refused at once (a foreign origin): close_code says why
                pass

    def _read(self) -> None:
        try:
            for raw in self.ws:
                now = time.monotonic()
                n_inner, n_comp = int.from_bytes(raw[0:8], "little"), int.from_bytes(raw[8:16], "little")
                batch = msgspec.msgpack.decode(self._dctx.decompress(raw[16 : 16 + n_comp], max_output_size=n_inner))
                pose = any(
                    m.get("type") == "SetOrientationMessage" and m.get("name", "").startswith("/heli")
                    for m in batch["messages"]
                )
                with self.lock:
                    self.messages.extend((now, m) for m in batch["messages"])
                    if pose:
                        self.pose_times.append(now)
        except Exception:
            pass
        self.close_code = getattr(self.ws, "close_code", None) or -1

    def send(self, message: dict) -> None:
        self.ws.send(msgspec.msgpack.encode(message))

    def set(self, uuid: str, value) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    def find(self, predicate, since: float = 0.0):
        with self.lock:
            return [(t, m) for t, m in self.messages if t >= since and predicate(m)]

    def wait_for(self, predicate, timeout: float = 10.0, since: float = 0.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = self.find(predicate, since)
            if found:
                return found[0]
            time.sleep(0.01)
        return None

    def widgets(self, timeout: float = 15.0) -> dict[str, dict]:
        """uuid -> creation message of every input widget, once the speed slider exists."""
        self.wait_for(lambda m: m.get("props", {}).get("label") == SPEED, timeout)
        time.sleep(0.5)  # the rest of the tab's widgets come in the same burst
        return {m["uuid"]: m for _, m in self.find(lambda m: m.get("type") in INPUT_KINDS)}

    def uuid(self, label: str, timeout: float = 10.0) -> str:
        found = self.wait_for(lambda m: m.get("type") in INPUT_KINDS and m["props"].get("label") == label, timeout)
        assert found is not None, f"no widget {label!r} within {timeout:g} s ({self.state()})"
        return found[1]["uuid"]

    def state(self) -> str:
        """What the tab got so far, for a failure to say why (a session half built, a queue or
        "preparing" notice, nothing at all, a closed connection)."""
        got = self.find(lambda m: True)
        texts = [wire_markdown(m) or "" for _, m in got]
        return (
            f"{len(got)} messages, {sum(1 for _, m in got if m.get('type') in INPUT_KINDS)} input widgets, "
            f"queued: {any('in the queue' in t for t in texts)}, preparing: "
            f"{any('Preparing the simulator' in t for t in texts)}, closed: {self.close_code}"
        )

    def notices(self, text: str = "", since: float = 0.0) -> list[str]:
        return [
            m["props"]["title"] + ": " + m["props"]["body"]
            for _, m in self.find(
                lambda m: (
                    m.get("type") == "NotificationShowMessage"
                    and (text in m["props"]["body"] or text in m["props"]["title"])
                ),
                since,
            )
        ]

    def scene_rate(self, t0: float, t1: float) -> float:
        with self.lock:
            return sum(1 for t in self.pose_times if t0 <= t < t1) / (t1 - t0)

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass


def status_shows(m: dict, text: str) -> bool:
    md = wire_markdown(m) if m.get("type") == "GuiUpdateMessage" else None
    return md is not None and md.startswith("t = ") and text in md


def answer_time(tab: Tab, speed_uuid: str, value: float, timeout: float = 5.0) -> float:
    """Seconds from moving the speed slider to ``value`` until the status line says so."""
    t0 = time.monotonic()
    tab.set(speed_uuid, value)
    found = tab.wait_for(lambda m: status_shows(m, f"at {value:g}×"), timeout, since=t0)
    return math.inf if found is None else found[0] - t0


# --------------------------------------------------------------------------- scenarios
def widget_battery(tab: Tab, pace_s: float = 0.04) -> dict:
    """Every hostile value of its kind to every input widget of ``tab``."""
    widgets = tab.widgets()
    t0 = time.monotonic()

    sent = 0
    for uuid, m in widgets.items():
        for value in HOSTILE[INPUT_KINDS[m["type"]]]:
            tab.set(uuid, value)
            sent += 1
        time.sleep(pace_s)  # within the message budget: refusals, not flood drops, are under test
    time.sleep(1.0)
    # Each refused value is answered with the widget's real value: the last one must be
    # the value it was created with (nothing a page sent stayed in the server's state).
    changed = []
    for uuid, m in widgets.items():
        if m["type"] in ("GuiButtonMessage", "GuiButtonGroupMessage"):
            continue  # a click holds no value to send back
        echoes = tab.find(
            lambda x, u=uuid: (
                x.get("type") == "GuiUpdateMessage" and x.get("uuid") == u and "value" in x.get("updates", {})
            ),
            since=t0,
        )
        sent_values = HOSTILE[INPUT_KINDS[m["type"]]]
        # Changed: a hostile value came back as the widget's value, or no refusal sent the value
        # back. (Some widgets also move by themselves meanwhile, e.g. a replay's clock.)
        if not echoes or any(_same(e[1]["updates"]["value"], v) for e in echoes for v in sent_values):
            changed.append(m["props"].get("label"))
    return {"widgets": len(widgets), "sent": sent, "notices": len(tab.notices("", since=t0)), "changed": changed}


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def flood(tab: Tab, uuid: str, options, rate: float, seconds: float) -> int:
    """Alternate ``uuid`` between ``options`` at ``rate`` messages a second (bounded)."""
    frames = [
        msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": o}}) for o in options
    ]
    t0, n, chunk = time.monotonic(), 0, max(1, int(rate / 100))
    while (now := time.monotonic()) - t0 < seconds:
        due = int((now - t0) * rate)
        while n < due:
            for _ in range(chunk):
                tab.ws.send(frames[n % len(frames)])
                n += 1
        time.sleep(0.005)
    return n


def flood_figures(lab: LabProcess, *, rate: float, seconds: float, changes: int = 4) -> dict:
    """Tab A's scene rate before and during tab B's flood, and A's speed changes meanwhile
    (and, for a baseline on this machine as busy as it is now, two changes before the flood)."""
    a, b = Tab(lab.port), Tab(lab.port)
    try:
        speed = a.uuid(SPEED)
        target = b.uuid("elevation controller")
        options = next(m for _, m in b.find(lambda m: m.get("uuid") == target))["props"]["options"][:2]
        time.sleep(2.5)  # both tabs built (a tab's first seconds carry its whole GUI and meshes)
        t0 = time.monotonic()
        time.sleep(2.0)
        base = a.scene_rate(t0, time.monotonic())
        base_answers = [answer_time(a, speed, v) for v in (1.25, 1.0)]
        sent = {}
        flooder = threading.Thread(target=lambda: sent.setdefault("n", flood(b, target, options, rate, seconds)))
        flooder.start()
        time.sleep(0.5)
        t1 = time.monotonic()
        answers = []
        values = [2.0, 0.5, 1.5, 1.0][:changes]
        for v in values:
            answers.append(answer_time(a, speed, v))
            time.sleep(max(0.0, (seconds - 1.0) / len(values) - answers[-1]) if math.isfinite(answers[-1]) else 0)
        flooder.join()
        during = a.scene_rate(t1, time.monotonic())
        return {
            "base_hz": base,
            "during_hz": during,
            "base_answers_s": base_answers,
            "answers_s": answers,
            "sent": sent.get("n", 0),
            "flood_notices": len(b.notices("Too many messages")),
        }
    finally:
        a.close()
        b.close()


def sessions_now(lab: LabProcess) -> int:
    """The lab's session count, read from the instructor tools of a fresh tab (minus it)."""
    tab = Tab(lab.port)
    try:
        field, unlock = tab.uuid("instructor token"), tab.uuid("unlock instructor tools")
        tab.set(field, TOKEN)
        tab.set(unlock, True)

        def counts() -> list[int]:
            texts = (wire_markdown(m) or "" for _, m in tab.find(lambda m: True))
            return [int(c.group(1)) for t in texts if (c := re.search(r"(\d+) session\(s\) connected", t))]

        # The asking tab is a session itself: a first count of 0 was drawn before the desk
        # knew it (seen once in CI), and the overview is redrawn live; wait for one with it.
        deadline = time.monotonic() + 10
        while not (seen := counts()) or seen[-1] < 1:
            assert time.monotonic() < deadline, (seen, tab.notices())
            time.sleep(0.05)
        return seen[-1] - 1
    finally:
        tab.close()


def churn(lab: LabProcess, cycles: int, seconds: float = 120.0) -> int:
    """Open and close tabs; returns how many cycles ran (bounded by ``seconds``)."""
    t0, n = time.monotonic(), 0
    while n < cycles and time.monotonic() - t0 < seconds:
        tab = Tab(lab.port)
        time.sleep(0.05 if n % 4 else 0.6)  # some close before their session is built, some after
        tab.close()
        n += 1
    return n


def upload(tab: Tab, target: str, parts: int, part_bytes: int) -> None:
    transfer = "t-" + os.urandom(4).hex()
    tab.send(
        {
            "type": "FileTransferStartUpload",
            "source_component_uuid": target,
            "transfer_uuid": transfer,
            "filename": "x.bin",
            "mime_type": "application/octet-stream",
            "part_count": parts,
            "size_bytes": parts * part_bytes,
        }
    )
    chunk = os.urandom(part_bytes)
    for i in range(parts):
        tab.send(
            {
                "type": "FileTransferPart",
                "source_component_uuid": target,
                "transfer_uuid": transfer,
                "part_index": i,
                "content": chunk,
            }
        )
        time.sleep(0.01)


def guess_tokens(lab: LabProcess, tries: int) -> list[str]:
    """One wrong token per fresh connection; returns the notices each try got."""
    out = []
    for i in range(tries):
        tab = Tab(lab.port)
        try:
            field, unlock = tab.uuid("instructor token"), tab.uuid("unlock instructor tools")
            t0 = time.monotonic()
            tab.set(field, f"wrong-guess-{i:04d}-xxxxxxxx")
            tab.set(unlock, True)
            found = tab.wait_for(lambda m: m.get("type") == "NotificationShowMessage", 5.0, since=t0)
            out.append("" if found is None else found[1]["props"]["body"])
        finally:
            tab.close()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--flood-seconds", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=2000.0)
    p.add_argument("--churn", type=int, default=400)
    p.add_argument("--workers", type=int, default=1, help="uotcs-lab --workers (lab processes behind the port)")
    args = p.parse_args(argv)
    lab = LabProcess(max_sessions=12, extra=("--workers", str(args.workers)))
    print(f"uotcs-lab --workers {args.workers}; load average {' '.join(open('/proc/loadavg').read().split()[:3])}")
    try:
        time.sleep(1.0)
        tab = Tab(lab.port)
        battery = widget_battery(tab)
        tab.close()
        print(
            f"hostile values: {battery['sent']} to {battery['widgets']} widgets, {battery['notices']} notices, "
            f"state changed on {len(battery['changed'])} {battery['changed']}"
        )
        f = flood_figures(lab, rate=args.rate, seconds=args.flood_seconds)
        print(
            f"flood: {f['sent']} messages in {args.flood_seconds:g} s from one tab; the other tab's scene "
            f"{f['base_hz']:.1f} -> {f['during_hz']:.1f} Hz ({100 * f['during_hz'] / max(f['base_hz'], 1e-9):.0f} %), "
            f"answers {', '.join(f'{a:.2f}' for a in f['answers_s'])} s (before it "
            f"{', '.join(f'{a:.2f}' for a in f['base_answers_s'])}), lost changes "
            f"{sum(1 for a in f['answers_s'] if not math.isfinite(a))}, flood notices {f['flood_notices']}"
        )
        tab = Tab(lab.port)
        slider = tab.uuid(SPEED)
        rss0 = lab.rss_mb()
        upload(tab, slider, 100, 1 << 20)
        time.sleep(1.0)
        print(
            f"uploads: 100 x 1 MB at a slider: RSS {rss0:.0f} -> {lab.rss_mb():.0f} MB, "
            f"{len(tab.notices('Uploads are refused'))} notice(s)"
        )
        tab.close()
        notes = guess_tokens(lab, 12)
        print(
            f"token guesses by reconnecting: {sum(n.startswith('wrong instructor token;') for n in notes)} compared, "
            f"{sum('too many' in n for n in notes)} refused of {len(notes)}"
        )
        foreign = Tab(lab.port, origin="http://evil.example")
        time.sleep(1.0)
        print(f"foreign origin: closed with code {foreign.close_code}, {len(foreign.messages)} messages received")
        time.sleep(65)  # the guesses' lockout passes before the count is read (it needs the token)
        churn(lab, 20)
        time.sleep(2.0)
        rss1 = lab.rss_mb()
        n = churn(lab, args.churn)
        time.sleep(3.0)
        print(f"churn: {n} cycles, sessions afterwards {sessions_now(lab)}, RSS {rss1:.0f} -> {lab.rss_mb():.0f} MB")
        print(f"server log: {lab.log_bytes() / 1024:.0f} kB, {lab.tracebacks()} tracebacks")
    finally:
        lab.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
