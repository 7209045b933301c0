"""The lab's memory while tabs answer its PNG request with a decompression bomb (issue 29, item 3).

    python benchmarks/bench_png_bomb.py [--tabs 1 4] [--side 6000 9000] [--workers 1]

For each (tab count, side) pair, a fresh ``uotcs-lab`` (``soak_reliability.LabProcess``)
and that many raw websocket tabs (``soak_reliability.Tab``): each tab presses "download
PNG of the view", tells the lab its canvas is 1280x720, and answers the lab's render
request with a PNG whose header says side x side RGBA -- all zeros, so a few hundred kB
on the wire and side² x 4 bytes decoded (144 MB at 6000, 324 MB at 9000). The lab's RSS
(lab and worker processes) is printed before, at its peak (sampled every 20 ms from the
first click to 6 s after the last answer) and after, with what each tab was told and
whether a download came.

Every loop is bounded in count and time and talks only to 127.0.0.1.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
import zlib
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from soak_reliability import LabProcess, Tab  # noqa: E402

PNG_BUTTON = "download PNG of the view"
CANVAS = (1280, 720)  # what the bench's tabs say their canvas is (device pixels)


def _chunk(name: bytes, body: bytes) -> bytes:
    return len(body).to_bytes(4, "big") + name + body + zlib.crc32(name + body).to_bytes(4, "big")


def png_of_zeros(width: int, height: int, *, extra: int = 0) -> bytes:
    """A valid 8-bit RGBA PNG of ``width`` x ``height`` transparent pixels, compressed row
    by row (a 9000² one never exists decoded here), with ``extra`` bytes of a private
    ancillary chunk (to make a large file of an honest size)."""
    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big") + bytes([8, 6, 0, 0, 0])
    z, row, parts = zlib.compressobj(9), bytes(1 + 4 * width), []
    for _ in range(height):
        parts.append(z.compress(row))
    parts.append(z.flush())
    out = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", b"".join(parts))
    if extra:
        out += _chunk(b"prVt", bytes(extra))
    return out + _chunk(b"IEND", b"")


def answer_canvas(tab: Tab, since: float, size=CANVAS, timeout: float = 10.0) -> bool:
    """Answer the lab's question for the canvas's on-screen size (a localStorage read)."""
    found = tab.wait_for(lambda m: m.get("type") == "LocalStorageGetItemRequestMessage", timeout, since=since)
    if found is None:
        return False
    tab.send(
        {
            "type": "LocalStorageGetItemResponseMessage",
            "value": json.dumps([size[0], size[1], 1]),
            "error": None,
            "request_uuid": found[1]["request_uuid"],
        }
    )
    return True


def answer_render(tab: Tab, payload: bytes, since: float, timeout: float = 15.0) -> dict | None:
    """Answer the lab's render request with ``payload``; returns the request (None: none came)."""
    found = tab.wait_for(lambda m: m.get("type") == "GetRenderRequestMessage", timeout, since=since)
    if found is None:
        return None
    tab.send({"type": "GetRenderResponseMessage", "payload": payload, "render_uuid": found[1]["render_uuid"]})
    return found[1]


def ask_png(tab: Tab, payload: bytes) -> dict | None:
    """Press the PNG button and answer both of the lab's questions; returns the render request."""
    t0 = time.monotonic()
    tab.set(tab.uuid(PNG_BUTTON), True)
    answer_canvas(tab, t0)
    return answer_render(tab, payload, t0)


def downloads(tab: Tab, since: float = 0.0) -> list[str]:
    """The file names the lab sent the tab as downloads."""
    return [m["filename"] for _, m in tab.find(lambda m: m.get("type") == "FileTransferStartDownload", since)]


def scenario(tabs: int, side: int, workers: int) -> dict:
    lab = LabProcess(max_sessions=tabs + 2, extra=("--workers", str(workers)))
    opened: list[Tab] = []
    try:
        opened = [Tab(lab.port) for _ in range(tabs)]
        for t in opened:
            t.uuid(PNG_BUTTON)
        time.sleep(3.0)  # every tab built
        bomb = png_of_zeros(side, side)
        rss0, peak, stop = lab.rss_mb(), [0.0], threading.Event()

        def sample() -> None:
            while not stop.is_set():
                peak[0] = max(peak[0], lab.rss_mb())
                time.sleep(0.02)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        t0 = time.monotonic()
        askers = [threading.Thread(target=ask_png, args=(t, bomb)) for t in opened]
        for a in askers:
            a.start()
        for a in askers:
            a.join()
        time.sleep(6.0)
        stop.set()
        sampler.join()
        return {
            "bytes": len(bomb),
            "rss0": rss0,
            "peak": peak[0],
            "after": lab.rss_mb(),
            "notices": [n for t in opened for n in t.notices("", since=t0)],
            "downloads": sum(len(downloads(t, t0)) for t in opened),
            "tracebacks": lab.tracebacks(),
        }
    finally:
        for t in opened:
            t.close()
        lab.stop()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tabs", type=int, nargs="+", default=[1, 4])
    p.add_argument("--side", type=int, nargs="+", default=[6000, 9000], help="the bomb's side per --tabs entry, px")
    p.add_argument("--workers", type=int, default=1)
    args = p.parse_args(argv)
    if (
        len(args.tabs) != len(args.side)
        or not all(1 <= n <= 8 for n in args.tabs)
        or not all(16 <= s <= 12000 for s in args.side)
    ):
        p.error("give one --side (16 to 12000 px) for each --tabs (1 to 8)")
    for n, side in zip(args.tabs, args.side):
        load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
        r = scenario(n, side, args.workers)
        print(
            f"--- {n} tab(s) answering with a {side}x{side} RGBA PNG of {r['bytes'] / 1024:.0f} kB "
            f"({side * side * 4 / 1e6:.0f} MB decoded); --workers {args.workers}; load average {load}"
        )
        print(f"lab RSS   before {r['rss0']:.0f} MB, peak {r['peak']:.0f} MB, 6 s after {r['after']:.0f} MB")
        print(
            f"tabs      {r['downloads']} download(s); notices: {sorted(set(r['notices']))[:2]}; "
            f"tracebacks {r['tracebacks']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
