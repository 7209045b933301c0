"""What one software-rendered lab page costs Chromium: CPU of its GPU, renderer and other
processes, in cores, while the page shows a running lab (the bound on the test suite's time).

    python benchmarks/bench_browser_cpu.py                       # 1280x720, the lab as it is
    python benchmarks/bench_browser_cpu.py --scene-every 4       # scene at 10 Hz instead of 40
    python benchmarks/bench_browser_cpu.py --quiet               # no scene, plot or panel pushes
    python benchmarks/bench_browser_cpu.py --size 800x500 --fps 10
    python benchmarks/bench_browser_cpu.py --as-tests --size 1100x760  # the browser tests' pages
    python benchmarks/bench_browser_cpu.py --scene-fps 5 --dpr 0.25 --no-shadows --no-environment
    python benchmarks/bench_browser_cpu.py --no-environment      # uotcs-lab --lighting plain
    python benchmarks/bench_browser_cpu.py --flag=--disable-gpu-compositing  # any Chromium switch

It prints, per kind of Chromium process, the cores over the measuring window, and the
core-seconds it took to open the page (and 3 s of it running).

Needs Debian's chromium and playwright (the test extra). Prints the load average too.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path


def chromium_processes() -> dict[int, tuple[str, float]]:
    """Every Chromium process now: pid -> (its --type: gpu-process, renderer..., CPU seconds so far)."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[int, tuple[str, float]] = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if "chromium" not in stat:
            continue
        # Chromium rewrites its children's argv into one space-separated title
        found = re.search(r"--type=(\S+)", cmd.replace("\0", " "))
        fields = stat[stat.rindex(")") + 2 :].split()
        out[int(pid)] = (found.group(1) if found else "browser", (int(fields[11]) + int(fields[12])) / tick)
    return out


def _chromium_cpu() -> dict[str, float]:
    """CPU seconds so far of every Chromium process, summed by its --type."""
    out: dict[str, float] = {}
    for kind, cpu in chromium_processes().values():
        out[kind] = out.get(kind, 0.0) + cpu
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1280x720", help="viewport WIDTHxHEIGHT in px (default 1280x720)")
    ap.add_argument("--seconds", type=float, default=10.0, help="measuring window [s] (default 10)")
    ap.add_argument("--scene-every", type=int, default=None, help="push the scene every N loop ticks (40 Hz ticks)")
    ap.add_argument("--quiet", action="store_true", help="no scene, plot, lesson or Inside pushes at all")
    ap.add_argument("--fps", type=float, default=0.0, help="throttle the page's requestAnimationFrame to this rate")
    ap.add_argument(
        "--as-tests",
        action="store_true",
        help="the page as the browser tests draw it: their frame rate and resolution of the 3D view "
        "(tests/browser/conftest.py: spare_the_software_gpu) and their lighting (lab_page.TEST_LIGHTING)",
    )
    ap.add_argument(
        "--scene-fps", type=float, default=None, help="draw only the 3D view at this rate (as the tests do)"
    )
    ap.add_argument("--dpr", type=float, default=None, help="the 3D view's pixels per CSS pixel (viser's ?fixedDpr=)")
    ap.add_argument("--no-shadows", action="store_true", help="viser's default lights without shadow maps")
    ap.add_argument(
        "--no-environment",
        action="store_true",
        help="no environment map (viser's default HDRI): uotcs-lab --lighting plain",
    )
    ap.add_argument(
        "--flag",
        action="append",
        default=[],
        help="one more Chromium switch beside the tests' own (repeatable), e.g. --flag=--disable-gpu-compositing",
    )
    args = ap.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "browser"))
    from conftest import CHROMIUM, FLAGS, SCENE_DPR, SCENE_FPS, spare_the_software_gpu  # the tests' own launch
    from lab_page import TEST_LIGHTING
    from playwright.sync_api import sync_playwright

    from uotcs_lab.main import Lab

    if args.as_tests and TEST_LIGHTING == "plain":
        args.no_environment = True
    lab = Lab("127.0.0.1", 0, max_sessions=2, lighting="plain" if args.no_environment else "full")
    assert lab.ready.wait(60), "the lab did not start"
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS + args.flag)
            context = browser.new_context(viewport={"width": width, "height": height})
            fps = args.scene_fps if args.scene_fps is not None else (SCENE_FPS if args.as_tests else 0.0)
            dpr = args.dpr if args.dpr is not None else (SCENE_DPR if args.as_tests else 0.0)
            spare_the_software_gpu(context, fps=fps, dpr=dpr)
            page = context.new_page()
            if args.fps:
                page.add_init_script(f"""(() => {{ const raf = window.requestAnimationFrame.bind(window);
                  let last = 0; const gap = 1000 / {args.fps};
                  window.requestAnimationFrame = (cb) => raf(function tick(t) {{
                    if (t - last >= gap - 1) {{ last = t; cb(t); }} else {{ raf(tick); }} }}); }})();""")
            if args.no_shadows:  # before the page opens, as --lighting does
                lab.server.scene.configure_default_lights(True, cast_shadow=False)
            launched, t_load = _chromium_cpu(), time.monotonic()
            page.goto(f"http://127.0.0.1:{lab.port}/")
            page.get_by_text("elevation setpoint (deg)").first.wait_for(timeout=60_000)
            time.sleep(3.0)
            loaded, load_wall = _chromium_cpu(), time.monotonic() - t_load
            never = 10**9
            if args.quiet:
                lab.loop.scene_every = lab.loop.plot_every = lab.loop.lesson_every = lab.loop.inside_every = never
            elif args.scene_every:
                lab.loop.scene_every = args.scene_every
            time.sleep(2.0)
            before, t0 = _chromium_cpu(), time.monotonic()
            time.sleep(args.seconds)
            after, wall = _chromium_cpu(), time.monotonic() - t0
            # How many of three.js's frames the throttle held (0: it did not find the loop)
            throttled = page.evaluate("window.__sceneFramesThrottled ?? null")
            browser.close()
    finally:
        lab.stop()
    cores = {k: (after[k] - before.get(k, 0.0)) / wall for k in after}
    load_cost = sum(loaded.values()) - sum(launched.values())
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(
        f"viewport {width}x{height}, scene every {args.scene_every or 1} tick(s), quiet={args.quiet}, "
        f"rAF {args.fps or 'free'} fps, 3D view at {fps or 'free'} fps and dpr {dpr or 'as the page'}"
        f"{', no shadows' if args.no_shadows else ''}{', no environment map' if args.no_environment else ''}"
        f"{''.join(', ' + f for f in args.flag)}"
    )
    if fps:
        print(f"  3D frames through the throttle: {throttled}")
    print(
        f"  opening the page and 3 s of it: {load_cost:.1f} core-s in {load_wall:.1f} s ("
        + ", ".join(f"{k} {loaded[k] - launched.get(k, 0.0):.1f}" for k in sorted(loaded))
        + ")"
    )
    for kind, c in sorted(cores.items(), key=lambda kv: -kv[1]):
        print(f"  {kind:>10}: {c:5.2f} cores")
    print(f"  {'all':>10}: {sum(cores.values()):5.2f} cores")


if __name__ == "__main__":
    main()
