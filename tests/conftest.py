"""Shared fixtures for the lab's tests: a raw websocket "tab" that speaks viser's protocol.

A :class:`RawTab` is what a browser tab is to the server, minus the rendering: it opens
the websocket with viser's subprotocol, sends the first camera message (viser counts a
tab as a client only after it) and decodes every frame the server sends. Server-side
tests use it to drive the real lab quickly, without Chromium.
"""

from __future__ import annotations

import os
import threading
import time

# numba's parallel kernels run on GNU OpenMP, whose idle threads spin for a while after
# every parallel region. Alone on a machine that costs nothing; beside the other test
# worker and Chromium on 2 cores the spinning threads took the CPU from the processes doing
# the work (the Gymnasium tests ran 104 s instead of 13). Passive waiting, set before the
# first parallel kernel loads libgomp, lets each worker sleep when it has nothing to do.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import msgspec
import pytest
import zstandard

from _labtools import camera_message


def _encode(message: dict) -> bytes:
    return msgspec.msgpack.encode(message)


class RawTab:
    """A minimal viser client on ``ws://127.0.0.1:port`` (sync API, reader thread)."""

    def __init__(self, port: int):
        import viser
        from websockets.sync.client import connect

        self.ws = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            compression=None,
            open_timeout=10,
        )
        self.messages: list[dict] = []
        self._lock = threading.Lock()
        self._dctx = zstandard.ZstdDecompressor()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.send(camera_message())

    def _read(self) -> None:
        try:
            for raw in self.ws:
                n_inner = int.from_bytes(raw[0:8], "little")
                n_comp = int.from_bytes(raw[8:16], "little")
                inner = self._dctx.decompress(raw[16 : 16 + n_comp], max_output_size=n_inner)
                with self._lock:
                    self.messages.extend(msgspec.msgpack.decode(inner)["messages"])
        except Exception:  # closed: the test decides whether that matters
            pass

    def send(self, message: dict) -> None:
        self.ws.send(_encode(message))

    def wait_for(self, predicate, timeout: float = 10.0):
        """The first received message satisfying ``predicate``; fails after ``timeout``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                for m in self.messages:
                    if predicate(m):
                        return m
            time.sleep(0.02)
        raise AssertionError(f"no matching message within {timeout} s")

    def widget_uuid(self, label: str, timeout: float = 10.0) -> str:
        m = self.wait_for(lambda m: m.get("props", {}).get("label") == label, timeout)
        return m["uuid"]

    def set_widget(self, uuid: str, value) -> None:
        """What a browser sends when the student moves a widget."""
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    def click(self, uuid: str, value=True) -> None:
        """A button click (a button group passes the clicked option as ``value``)."""
        self.set_widget(uuid, value)

    def close(self) -> None:
        self.ws.close()


@pytest.fixture
def raw_tab():
    """Factory: ``raw_tab(port)`` opens a tab; all are closed after the test."""
    tabs = []

    def make(port: int) -> RawTab:
        tab = RawTab(port)
        tabs.append(tab)
        return tab

    yield make
    for tab in tabs:
        tab.close()


# --------------------------------------------------------------------------- a served lab
@pytest.fixture(scope="module")
def lab_options() -> dict:
    """Keyword arguments of the module's :func:`lab` (override in a test module)."""
    return {"max_sessions": 4}


@pytest.fixture(scope="module")
def lab(lab_options):
    """A real ``uotcs-lab`` on 127.0.0.1 (any free port), ready, for every test of a module."""
    from uotcs_lab.main import Lab

    lab = Lab("127.0.0.1", 0, **lab_options)
    assert lab.ready.wait(30)
    yield lab
    lab.stop()


@pytest.fixture
def no_tabs_left(lab):
    """The tabs of the previous test are gone (the lab's places are limited)."""
    from _labtools import wait_until

    assert wait_until(lambda: not lab.sessions, 10.0), f"sessions left over: {list(lab.sessions)}"


@pytest.fixture
def tab(lab, raw_tab):
    """A fresh tab on ``lab`` and its session, once the tab is fully built."""
    from _labtools import open_session

    return open_session(lab, raw_tab)


# Per-test time limits (pytest-timeout; the default is `timeout` in pyproject.toml): files
# whose long tests get 300 s here, not by a marker in the file, unless a test has its own.
# TODO(issue 25 item 4): others' work in progress when the limits came; the measured long
# tests are test_verdict.py::test_the_quick_verdict_writes_its_matrix_sentences_and_picture
# (58 s at load 5, ~60-120 s) and test_studio_browser.py::test_studio_runs_overlay_and_analysis
# (69 s at load 7): give them @pytest.mark.timeout(300) there and drop this table.
LONG_FILES = {"test_verdict": 300, "test_studio_browser": 300}


def pytest_collection_modifyitems(config, items):
    # With `-n 2` (README's test command) the browser tests share one worker: each page
    # renders in software (SwiftShader: Chromium's GPU process at ~0.6 cores with the 3D
    # view throttled as tests/browser/conftest.py does, ~1.6 without), so pages at once
    # starve each other: with two browser groups the replay test failed in 2 of 3 runs,
    # and the whole suite was no faster (4:50 against 4:28 with one). Tests that assert on
    # rates or latencies (`timing`) go there too, never beside a page -- unless their module
    # keeps its own group (test_reliability: one lab process, its tests in order; xdist would
    # make a third group of both names); those compare with a baseline they measure themselves,
    # so they hold beside a page too. The wheel's tests share one worker too: two
    # `python -m build` runs of the one source tree at once race on its build/ and egg-info folders.
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1]
        own_group = item.get_closest_marker("xdist_group") is not None
        if (item.get_closest_marker("browser") is not None or item.get_closest_marker("timing") is not None) and (
            not own_group
        ):
            item.add_marker(pytest.mark.xdist_group("browser"))
        elif module == "test_packaging":
            item.add_marker(pytest.mark.xdist_group("packaging"))
        if module in LONG_FILES and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(LONG_FILES[module]))
