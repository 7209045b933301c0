"""Fixtures for the browser tests: one lab, one headless Chromium, helpers for viser's DOM.

Chromium is Debian's (``/usr/bin/chromium``, never Playwright's download). Without it
(or without the ``playwright`` package) the tests skip with the reason printed -- unless
``UOTCS_REQUIRE_BROWSER=1`` (set in CI), where they fail instead.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import pytest

CHROMIUM = os.environ.get("UOTCS_CHROMIUM", "/usr/bin/chromium")
FLAGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    # WebGL stays on SwiftShader; only the page's compositing moves to Skia on the CPU.
    # Compositing every panel and plot change through emulated GL cost the GPU process
    # ~0.3 cores a page (benchmarks/bench_browser_cpu.py --as-tests, before this flag was
    # here: 0.86 cores, and 0.55-0.61 with --flag=--disable-gpu-compositing).
    "--disable-gpu-compositing",
]
VIEWPORT = {"width": 1100, "height": 760}
# The 3D view's frame rate and resolution in the tests' pages (0: as the lab draws it).
# See spare_the_software_gpu.
SCENE_FPS = float(os.environ.get("UOTCS_TEST_FPS", "5"))
SCENE_DPR = float(os.environ.get("UOTCS_TEST_DPR", "0.5"))


def spare_the_software_gpu(ctx, fps: float = SCENE_FPS, dpr: float = SCENE_DPR) -> None:
    """Draw the 3D view at ``fps`` frames a second and ``dpr`` pixels per CSS pixel (0: as is).

    Here WebGL runs in software (SwiftShader). viser renders on demand, each scene update
    opening 250 ms of continuous frames, so with the rig moving a page drew as fast as
    the GPU process could: 1.5-1.6 cores at 1100x760 whatever the scene rate, starving
    the other test worker (`python benchmarks/bench_browser_cpu.py`; with these
    settings it prints the GPU process at ~0.6). Only three.js's render loop is slowed
    (react-three-fiber's loop is the requestAnimationFrame callback that reads
    `frameloop`); the page's other frames -- the panel, Playwright's stability checks --
    run as usual. The lab's own `?fixedDpr=` (a viser dev setting) lowers the resolution.
    Pictures still change within a frame or two of the state, which is what the tests
    look at; the screenshots for the docs (make_screenshots.py) are drawn in full.
    """
    if fps > 0:
        ctx.add_init_script(f"""(() => {{
          const raf = window.requestAnimationFrame.bind(window);
          const gap = 1000 / {fps}; let last = 0;
          window.__sceneFramesThrottled = 0;
          window.requestAnimationFrame = (cb) => {{
            if (!String(cb).includes("frameloop")) return raf(cb);
            window.__sceneFramesThrottled++;
            return raf(function tick(t) {{ if (t - last >= gap - 1) {{ last = t; cb(t); }} else {{ raf(tick); }} }});
          }}; }})();""")
    if dpr > 0:
        ctx.add_init_script(f"""(() => {{
          const u = new URL(location.href);
          if (u.protocol.startsWith("http") && !u.searchParams.has("fixedDpr")) {{
            u.searchParams.set("fixedDpr", "{dpr}"); history.replaceState(history.state, "", u); }} }})();""")


def _missing() -> str | None:
    if not os.path.exists(CHROMIUM):
        return f"{CHROMIUM} not found (apt-get install -y chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install playwright)"
    return None


@pytest.fixture(scope="session")
def chromium_ready():
    reason = _missing()
    if reason is not None:
        if os.environ.get("UOTCS_REQUIRE_BROWSER") == "1":
            pytest.fail(f"browser tests required (UOTCS_REQUIRE_BROWSER=1) but {reason}")
        print(f"\nSKIP browser tests: {reason}")
        pytest.skip(reason)
    return CHROMIUM


@pytest.fixture(scope="module")
def lab(chromium_ready):
    from uotcs_lab.main import Lab

    from lab_page import TEST_LIGHTING

    lab = Lab("127.0.0.1", 0, max_sessions=4, lighting=TEST_LIGHTING)
    assert lab.ready.wait(30), "the lab's loop did not start"
    yield lab
    lab.stop()


@pytest.fixture(scope="module")
def browser(chromium_ready):
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="uotcs-chromium-")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=chromium_ready, headless=True, args=FLAGS, viewport=VIEWPORT, accept_downloads=True
        )
        spare_the_software_gpu(ctx)
        yield ctx
        ctx.close()
    shutil.rmtree(profile, ignore_errors=True)
