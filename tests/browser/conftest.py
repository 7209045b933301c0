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
FLAGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--no-first-run", "--disable-quic"]
VIEWPORT = {"width": 1100, "height": 760}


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

    lab = Lab("127.0.0.1", 0, max_sessions=4)
    assert lab.ready.wait(30), "the lab's loop did not start"
    yield lab
    lab.stop()


@pytest.fixture(scope="module")
def browser(chromium_ready):
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="uotcs-chromium-")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=chromium_ready, headless=True, args=FLAGS,
            viewport=VIEWPORT, accept_downloads=True)
        yield ctx
        ctx.close()
    shutil.rmtree(profile, ignore_errors=True)
