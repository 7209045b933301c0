"""viser's private names live in ``uotcs_lab.viser_compat`` only (app/, and tests/ and
benchmarks/ too: they ask its helpers), and the lab runs on
public viser alone when they may not be used: the normal path (viser 1.1.1) and the
fallback (another reported version, or an internal gone) against a real ``Lab`` and a
raw websocket tab."""

from __future__ import annotations

import ast
import logging
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest
import viser

from uotcs_lab import viser_compat
from uotcs_lab.main import Lab
from uotcs_lab.viser_compat import client_address
from _labtools import wait_until as _wait

ROOT = Path(__file__).resolve().parents[1]
APP = ROOT / "app"
VISER = Path(viser.__file__).parent
LOCKED = 'title = "Locked"\n[controls]\nlocked = ["elevation_setpoint"]\n'


@pytest.fixture
def fresh_compat(monkeypatch):
    """viser_compat with no remembered check and nothing logged yet."""
    monkeypatch.setattr(viser_compat, "_checked", {})
    monkeypatch.setattr(viser_compat, "_logged", set())
    return viser_compat


# --------------------------------------------------------------------------- the grep
def _private_names(paths) -> set[str]:
    """Every _name (not __dunder__) a set of modules defines: functions, classes,
    variables and attributes assigned anywhere in them."""
    names = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                names.add(node.id)
            elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                names.add(node.attr)
    return {n for n in names if n.startswith("_") and not n.startswith("__") and n != "_"}


def _viser_private_uses(source: str, private: set[str]) -> list[tuple[int, str]]:
    """(line, name) of every touch of viser's private names in ``source``: imports of
    viser._modules or _names, ``x._name`` on anything but self/cls, and "_name" strings
    (getattr)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and node.attr in private:
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                found.append((node.lineno, node.attr))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in private:
            found.append((node.lineno, node.value))
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("viser.") and "._" in "." + a.name]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "viser":
            if "._" in "." + node.module:
                found.append((node.lineno, node.module))
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("_")]
    return found


def _app_sources():
    return [p for p in sorted(APP.rglob("*.py")) if p.name != "viser_compat.py"]


THIS = "tests/test_viser_compat.py"
# Files of others' work in progress when the fence reached tests/ (issue 25, item 4): their
# accesses, to move behind viser_compat's helpers (input_widgets, widget_uuid, wire_markdown).
# TODO(issue 25 item 4, the viser fence covers tests and benchmarks): move them, drop the entry.
NOT_YET_FENCED = {
    "tests/test_app_instructor.py": "192: h._impl.props, client.gui._gui_input_handle_from_uuid; 206-207: '_markdown'",
}
# The tests of viser_compat itself that must touch what it patches: they call the replaced
# internals, check one is taken back or remove one, and hold the scan's own samples.
INSIDE_THE_FENCE = {
    "test_no_private_viser_name_outside_viser_compat": "the names the scan must know",
    "test_tests_and_benchmarks_ask_viser_compat_too": "the names the scan must know",
    "test_the_scan_would_see_the_old_kinds_of_touch": "the scan's samples",
    "test_viser_speedups_behave_like_the_originals": "calls the two replaced helpers",
    "test_an_untested_version_falls_back_to_public_viser": "the replaced helper is given back",
    "test_a_missing_internal_falls_back_too": "removes an internal",
}


def _test_and_bench_sources():
    """tests/ and benchmarks/, less the files still exempt (NOT_YET_FENCED)."""
    paths = sorted((ROOT / "tests").rglob("*.py")) + sorted((ROOT / "benchmarks").rglob("*.py"))
    return [p for p in paths if str(p.relative_to(ROOT)) not in NOT_YET_FENCED]


def _uses_outside(source: str, private: set[str], allowed_functions) -> list[tuple[int, str]]:
    """:func:`_viser_private_uses` less those inside the top-level ``allowed_functions``."""
    spans = [
        (n.lineno, n.end_lineno)
        for n in ast.parse(source).body
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name in allowed_functions
    ]
    return [
        (line, name) for line, name in _viser_private_uses(source, private) if not any(a <= line <= b for a, b in spans)
    ]


def test_no_private_viser_name_outside_viser_compat():
    private = _private_names(VISER.rglob("*.py"))
    assert {"_impl", "_websock_connection", "_prop_hints", "_messages"} <= private  # the scan sees them
    found = {
        str(p.relative_to(ROOT)): uses
        for p in _app_sources()
        if (uses := _viser_private_uses(p.read_text(encoding="utf-8"), private))
    }
    assert found == {}, f"private viser names outside app/viser_compat.py: {found}"


def test_tests_and_benchmarks_ask_viser_compat_too():
    # A name the lab also gives its own objects (lab.loop._thread) is the lab's there: tests
    # may look at the lab's insides, not at viser's.
    lab_own = _private_names([p for p in (ROOT / "uotcs_core").rglob("*.py")] + _app_sources())
    private = _private_names(VISER.rglob("*.py")) - lab_own
    assert {
        "_impl",
        "_gui_input_handle_from_uuid",
        "_websock_interface",
        "_markdown",
        "_tab_labels",
        "_share_tunnel",
        "_messages",
    } <= private  # the scan sees them
    found = {}
    for p in _test_and_bench_sources():
        rel = str(p.relative_to(ROOT))
        uses = _uses_outside(p.read_text(encoding="utf-8"), private, INSIDE_THE_FENCE if rel == THIS else ())
        if uses:
            found[rel] = uses
    assert found == {}, f"private viser names outside app/viser_compat.py (ask a helper there): {found}"
    assert {
        n.name for n in ast.parse((ROOT / THIS).read_text(encoding="utf-8")).body if isinstance(n, ast.FunctionDef)
    } >= set(INSIDE_THE_FENCE)  # no stale allowance


def test_the_plain_grep_finds_none_either():
    pattern = re.compile(
        r"viser\._(?!_)|from viser import _|\._impl\b|\._websock|_prop_hints|_viser_server"
        r"|_gui_input_handle_from_uuid"
    )
    fenced = _app_sources() + [p for p in _test_and_bench_sources() if str(p.relative_to(ROOT)) != THIS]
    hits = [
        f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
        for p in fenced
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if pattern.search(line)
    ]
    assert hits == []


def test_the_scan_would_see_the_old_kinds_of_touch():
    private = _private_names(VISER.rglob("*.py"))
    old = (
        "from viser import _messages\nimport viser._scene_handles as h\nu = handle._impl.uuid\n"
        "c = getattr(client, '_websock_connection', None)\nself._lock = 1\n"
    )
    assert [name for _, name in _viser_private_uses(old, private)] == [
        "_messages",
        "viser._scene_handles",
        "_impl",
        "_websock_connection",
    ]


# --------------------------------------------------------------------------- normal path
def test_on_the_tested_version_the_internals_are_used(fresh_compat, caplog):
    assert viser.__version__ in viser_compat.TESTED_VERSIONS
    with caplog.at_level(logging.WARNING, logger="uotcs_lab"):
        assert viser_compat.internals_usable()
        assert viser_compat.speed_up() and viser_compat.speed_ups_active()
    assert not caplog.records  # nothing to report


def test_viser_speedups_behave_like_the_originals():
    import numpy.typing as npt
    import viser._assignable_props_api as props_api
    import viser._scene_handles as handles

    assert viser_compat.speed_up()
    sent = []
    current = np.array([1.0, 0.0, 0.0, 0.0])
    handles._set_pose_vector(current, (1.0, 0.0, 0.0, 1e-9), 4, sent.append, lambda v: v)
    assert sent == []  # within np.allclose's tolerance: no message
    handles._set_pose_vector(current, (0.0, 1.0, 0.0, 0.0), 4, sent.append, lambda v: v)
    assert sent == [(0.0, 1.0, 0.0, 0.0)] and np.array_equal(current, [0.0, 1.0, 0.0, 0.0])
    cast = props_api.AssignablePropsBase._cast_value_recursive
    out = cast(None, tuple[npt.NDArray[np.float64], ...], (np.arange(3), np.ones(2, np.float32)), "data")
    assert all(a.dtype == np.float64 for a in out)
    assert cast(None, int, 3, "order") == 3


def test_widget_uuid_is_the_uuid_of_the_widgets_messages(raw_tab):
    lab = Lab("127.0.0.1", 0, max_sessions=1, warm=False)
    try:
        tab = raw_tab(lab.port)
        uuid = tab.widget_uuid("pitch setpoint (deg)")
        assert _wait(lambda: lab.live_sessions() and lab.live_sessions()[0].view is not None)
        s = lab.live_sessions()[0]
        assert viser_compat.widget_uuid(s.view.handles["setpoints"]["pitch"]) == uuid
        assert viser_compat.client_is_connected(s.client) is True
        assert not viser_compat.is_removed(s.view.handles["setpoints"]["pitch"])
    finally:
        lab.stop()


# --------------------------------------------------------------------------- fallback
def test_an_untested_version_falls_back_to_public_viser(fresh_compat, monkeypatch, caplog, raw_tab, tmp_path):
    import viser._scene_handles as handles

    from uotcs_core.experiments.lessons import parse_lesson
    from uotcs_lab.classroom.instructor import _mask_css

    assert viser_compat.speed_up()  # as an earlier lab in this process left them
    original = viser_compat._originals["pose"]
    monkeypatch.setattr(viser, "__version__", "9.9.9")  # the raw tab speaks viser-v9.9.9 too
    with caplog.at_level(logging.WARNING, logger="uotcs_lab"):
        lab = Lab("127.0.0.1", 0, max_sessions=2, lesson=parse_lesson(LOCKED, name="locked"))
    try:
        assert lab.ready.wait(30)
        warnings = [r for r in caplog.records if r.name == "uotcs_lab"]
        assert len(warnings) == 1 and "9.9.9" in warnings[0].getMessage()  # logged once, not printed
        assert not viser_compat.speed_ups_active()
        assert handles._set_pose_vector is original  # taken back
        tab = raw_tab(lab.port)
        pitch = tab.widget_uuid("pitch setpoint (deg)")  # the tab gets its GUI
        assert _wait(lambda: lab.live_sessions() and lab.live_sessions()[0].view is not None)
        s = lab.live_sessions()[0]
        # The loop's first tick restarts the lesson, whose first sample writes its start setpoints.
        assert _wait(lambda: s.run.k > 0)
        tab.set_widget(pitch, 4.0)  # moving a slider still changes the session
        assert _wait(lambda: math.isclose(math.degrees(s.inputs.snapshot().ref[2]), 4.0))
        # No gate: the locked control is refused by the session itself.
        before = s.inputs.snapshot().ref[1]
        tab.set_widget(tab.widget_uuid("elevation setpoint (deg)"), 10.0)
        note = tab.wait_for(lambda m: m.get("type") == "NotificationShowMessage" and "locked" in m["props"]["body"])
        assert "not applied" in note["props"]["body"] and s.inputs.snapshot().ref[1] == before
        # Share requests: refused by the public replacement, without a tunnel.
        tab.send({"type": "ShareUrlRequest"})
        time.sleep(0.3)
        assert viser_compat.share_tunnel_open(lab.server) is False and lab.server.request_share_url() is None
        theme = tab.wait_for(lambda m: m.get("type") == "ThemeConfigurationMessage")
        assert theme["show_share_button"] is False
        # The uuid helpers answer "unknown" rather than guess.
        assert viser_compat.widget_uuid(s.view.handles["setpoints"]["pitch"]) is None
        assert viser_compat.client_is_connected(s.client) is None
        assert _mask_css(s.view.handles["setpoints"]["pitch"]) == ""
        # No message door, no per-tab worker, no address: viser's own paths.
        assert not viser_compat.guard_messages(lab.server)
        assert viser_compat.isolate_callbacks(s.client) is None and viser_compat.client_address(s.client) is None
        messages = [r.getMessage() for r in caplog.records if r.name == "uotcs_lab"]
        assert len([m for m in messages if "public viser only" in m]) == 1  # still once
        assert any("share URL was requested and refused" in m for m in messages)
    finally:
        lab.stop()


def test_a_missing_internal_falls_back_too(fresh_compat, monkeypatch, caplog):
    import viser._gui_api as gui_api

    monkeypatch.delattr(gui_api.GuiApi, "_handle_gui_updates")
    with caplog.at_level(logging.WARNING, logger="uotcs_lab"):
        assert not viser_compat.internals_usable()
        assert not viser_compat.internals_usable()
        assert not viser_compat.install_gate(object(), lambda uuid, value: None)
    messages = [r.getMessage() for r in caplog.records if r.name == "uotcs_lab"]
    assert len(messages) == 1 and "_handle_gui_updates" in messages[0]


# --------------------------------------------------------------------------- isolation
@pytest.mark.timing
def test_a_tab_clicking_png_cannot_freeze_another_tabs_controls(raw_tab):
    lab = Lab("127.0.0.1", 0, max_sessions=2, warm=False)
    try:
        a = raw_tab(lab.port)
        elevation = a.widget_uuid("elevation setpoint (deg)")
        assert _wait(lambda: len([s for s in lab.live_sessions() if s.view is not None]) == 1)
        sa = lab.live_sessions()[0]
        b = raw_tab(lab.port)
        png = b.widget_uuid("download PNG of the view")  # a raw tab never sends the picture back
        assert _wait(lambda: len([s for s in lab.live_sessions() if s.view is not None]) == 2)

        def answer(deg: float) -> float:
            """Seconds until A's session holds A's change (inf: not within 8 s)."""
            t0 = time.monotonic()
            a.set_widget(elevation, deg)
            held = _wait(lambda: math.isclose(math.degrees(sa.inputs.snapshot().ref[1]), deg), 8.0)
            return time.monotonic() - t0 if held else math.inf

        base = max(answer(10.0), answer(15.0))  # this machine's pace now, nobody clicking
        for _ in range(40):  # 32 clicks used to hold every one of viser's pool threads for 15 s
            b.click(png)
            time.sleep(0.005)
        time.sleep(0.2)
        # Against the baseline: 3x and 1.5 s for a busy machine's scheduling, far below the
        # render's timeout (RENDER_TIMEOUT_S, 10 s) that a held pool made A wait.
        clicked = answer(20.0)
        assert math.isfinite(base) and clicked <= 3.0 * base + 1.5, (clicked, base)
        b.wait_for(lambda m: m.get("type") == "NotificationShowMessage" and "still being made" in m["props"]["body"])
        assert client_address(sa.client) == "127.0.0.1"
    finally:
        lab.stop()


def test_bind_applies_the_value_the_student_sent():
    from uotcs_lab.panels.common import bind

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        slider = server.gui.add_slider("elevation", -45.0, 45.0, 0.5, -15.0)
        applied = []
        bind(None, slider, applied.append, lambda: -15.0)
        sent = viser_compat.SentEvent(client=object(), client_id=1, target=slider, sent_value=20.0)
        slider.value = -10.0  # code moved the widget before the callback ran (e.g. the lesson follower)
        callbacks = viser_compat.widget_callbacks(slider)
        assert callbacks
        for cb in callbacks:
            cb(sent)
        assert applied == [20.0]  # what the student sent, not what the widget shows by then
        assert viser_compat.sent_value(viser.GuiEvent(None, None, slider), slider) == -10.0
    finally:
        server.stop()
