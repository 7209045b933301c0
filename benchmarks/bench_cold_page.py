"""A cold lab page in Chromium, drawn as a student's browser draws it: when is the rig drawn
opaque, how long does viser's environment map keep loading, when do the rig's pixels stop
changing (issue 24: pale for ~9 s, complete after 26-33 s)?

    python benchmarks/bench_cold_page.py                  # 1280x720, the lab's default lighting
    python benchmarks/bench_cold_page.py --lighting plain # no environment map
    python benchmarks/bench_cold_page.py --port 8080      # a lab already running there

A fresh browser profile opens the page; screenshots of the rig's region come every ~0.4 s
(none while the page's main thread is busy, e.g. filtering the map), and the page records
every change of the 3D canvas's opacity (viser fades it in once the map is ready), its
computed opacity (the lab's stylesheet keeps it at 1) and whether the loading label shows.
Prints one line per screenshot, the canvas's changes, and a JSON summary. Needs Debian's
chromium and playwright (the test extra); prints the load average, which the times follow.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

CLIP = {"x": 420, "y": 200, "width": 440, "height": 470}  # the rig at 1280x720, clear of notices and label
_PROBE = """(() => { window.__cold = [];
  const look = () => { const c = document.querySelector("canvas[data-engine]"); if (!c) return;
    window.__cold.push([Math.round(performance.now()), c.style.opacity, getComputedStyle(c).opacity,
                        getComputedStyle(document.body, "::after").content !== "none"]); };
  const watch = () => { const c = document.querySelector("canvas[data-engine]");
    if (!c) { setTimeout(watch, 20); return; }
    look();
    new MutationObserver(look).observe(c, {attributes: true, attributeFilter: ["style"]});
    new MutationObserver(look).observe(document.head, {childList: true, subtree: true});
    new MutationObserver(look).observe(document.body, {childList: true, subtree: true}); };
  document.addEventListener("DOMContentLoaded", watch); })();"""


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lighting", choices=("full", "plain"), default="full")
    ap.add_argument("--port", type=int, help="measure the lab already serving on this port of 127.0.0.1")
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--shots", help="save every screenshot into this folder")
    args = ap.parse_args(argv)
    import imageio.v3 as iio
    import numpy as np
    from playwright.sync_api import sync_playwright

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "browser"))
    from conftest import CHROMIUM, FLAGS

    lab = None
    if args.port is None:
        from uotcs_lab.main import Lab

        lab = Lab("127.0.0.1", 0, max_sessions=2, lighting=args.lighting)
        assert lab.ready.wait(60), "the lab did not start"
    port = args.port or lab.port
    print(f"load average {os.getloadavg()[0]:.2f}", flush=True)
    try:
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(
                tempfile.mkdtemp(prefix="uotcs-cold-"),
                executable_path=CHROMIUM,
                headless=True,
                args=FLAGS,
                viewport={"width": 1280, "height": 720},
            )
            ctx.add_init_script(_PROBE)
            page = ctx.pages[0]
            t0 = time.monotonic()
            page.goto(f"http://127.0.0.1:{port}/", wait_until="commit")
            shots = []
            while time.monotonic() - t0 < args.seconds:
                try:
                    png = page.screenshot(clip=CLIP, timeout=60_000)
                except Exception:  # the page stayed busy past the timeout: try again
                    continue
                shots.append((time.monotonic() - t0, iio.imread(io.BytesIO(png))[..., :3].astype(float)))
                page.wait_for_timeout(400)
            changes = page.evaluate("window.__cold")
            ctx.close()
    finally:
        if lab is not None:
            lab.stop()
    final = shots[-1][1]
    rows = []
    for t, a in shots:
        dark = float(np.mean(a.mean(axis=2) < 90))  # the rig's dark parts (base, beam, motors) as drawn
        rows.append((t, dark, float(np.mean(np.abs(a - final).max(axis=2) > 20))))
        print(f"{t:5.1f} s  dark pixels {dark:.3f}  differ from the last screenshot {rows[-1][2]:.3f}")
        if args.shots:
            os.makedirs(args.shots, exist_ok=True)
            iio.imwrite(f"{args.shots}/cold_{t:04.1f}.png", a.astype(np.uint8))
    changed = [t for t, _, d in rows if d > 0.005]
    said = []
    for ms, inline, computed, label in changes:
        if not said or said[-1][1:] != (inline, computed, label):
            said.append((ms, inline, computed, label))
    for ms, inline, computed, label in said:
        print(f"  {ms / 1000:6.2f} s  canvas opacity {inline or '(none)':6} computed {computed:5}  label {label}")
    loading = [ms / 1000 for ms, inline, _, _ in said if inline not in ("", "1")]
    pale = [i for i, (_, _, computed, _) in enumerate(said) if computed not in ("", "1")]
    print(
        json.dumps(
            {
                "lighting": args.lighting if args.port is None else "?",
                "load_average": round(os.getloadavg()[0], 2),
                "pale_from_s": said[pale[0]][0] / 1000 if pale else None,
                "pale_until_s": said[pale[-1] + 1][0] / 1000 if pale and pale[-1] + 1 < len(said) else None,
                "loading_from_s": loading[0] if loading else None,
                "map_in_s": next((ms / 1000 for ms, inline, _, _ in said if inline == "1"), None),
                "label_from_s": next((ms / 1000 for ms, _, _, label in said if label), None),
                "pixels_stable_from_s": next((t for t, _, _ in rows if t > max(changed)), None)
                if changed
                else rows[0][0],
            }
        )
    )


if __name__ == "__main__":
    main()
