"""Every message kind a viser 1.1.1 page may send, against a real ``uotcs-lab`` (issue 29, item 8).

The door (``app.message_guard``) checked GUI changes and camera messages; the other
fourteen kinds reached viser as sent, and viser builds a message with no type check of
its fields. Now each kind is checked, passed or dropped (``CHECKED_KINDS``,
``PASSED_KINDS``, ``DROPPED_KINDS``). A doctored message of each dropped kind -- naming a
real button, 3D part, form uuid -- must change nothing, reach no other tab, get its
sender one worded notice, and leave no traceback; the answers to the lab's own requests
must hold the kind of value asked for. The sharpest case: ``GuiFormDirtyMessage``, which
viser relayed to every other tab and kept for every tab opened later.
"""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import pytest

from uotcs_lab.server.message_guard import CHECKED_KINDS, CLIENT_KINDS, DROPPED_KINDS, PASSED_KINDS

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("soak_reliability", ROOT / "benchmarks" / "soak_reliability.py")
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

pytestmark = pytest.mark.xdist_group("message_kinds")  # one lab process, the tests in order


@pytest.fixture(scope="module")
def lab():
    lab = R.LabProcess(max_sessions=6, extra=("--lighting", "plain"))
    yield lab
    lab.stop()


def _doctored(button: str, node: str) -> dict[str, dict]:
    """A well-formed message of each dropped kind, aimed at real things of the tab."""
    ray = {"ray_origin": [0.0, 0.0, 1.0], "ray_direction": [0.0, 0.0, -1.0]}
    return {
        "GuiButtonHoldMessage": {"uuid": button, "frequency": 10.0},
        "GuiFormSubmitMessage": {"uuid": button},
        "GuiFormDirtyMessage": {"uuid": "form-of-a-hostile-tab"},
        "ShareUrlDisconnect": {},
        "ScenePointerMessage": {"event_type": "click", **ray, "screen_pos": [[0.5, 0.5]], "modifier": None},
        "SceneNodeClickMessage": {
            "name": node,
            "instance_index": None,
            **ray,
            "screen_pos": [0.5, 0.5],
            "modifier": None,
            "owner": "",
        },
        "SceneNodeDragMessage": {
            "phase": "start",
            "name": node,
            "instance_index": None,
            "start_position": [0, 0, 0],
            "start_screen_pos": [0.5, 0.5],
            "end_position": [1, 1, 1],
            "end_screen_pos": [0.9, 0.9],
            "button": "left",
            "modifier": None,
            "owner": "",
        },
        "TransformControlsUpdateMessage": {"name": node, "wxyz": [0, 1, 0, 0], "position": [9, 9, 9], "owner": ""},
        "TransformControlsDragStartMessage": {"name": node, "owner": ""},
        "TransformControlsDragEndMessage": {"name": node, "owner": ""},
        "CommandTriggerMessage": {"uuid": button},
    }


def test_every_kind_a_page_may_send_has_a_decision():
    assert len(CLIENT_KINDS) == 16 == len(CHECKED_KINDS) + len(PASSED_KINDS) + len(DROPPED_KINDS)
    assert set(_doctored("b", "/n")) == set(DROPPED_KINDS)
    assert all(why and "; " in why for why in DROPPED_KINDS.values())  # what it is; why the lab drops it


def test_a_doctored_message_of_each_dropped_kind_changes_nothing(lab):
    before = lab.tracebacks()
    a, b = R.Tab(lab.port), R.Tab(lab.port)
    try:
        speed = a.uuid(R.SPEED)
        b.uuid(R.SPEED)
        button = next(u for u, m in a.widgets().items() if m["type"] == "GuiButtonMessage")
        node = "/heli/travel/elevation/pitch/body/rotor_bar"  # a mesh of the tab's scene
        assert a.find(lambda m: m.get("name") == node)
        t0 = time.monotonic()
        for kind, fields in _doctored(button, node).items():
            for _ in range(3):
                a.send({"type": kind, **fields})
        a.send({"type": "GuiFormDirtyMessage", "uuid": "x" * 10000})  # a long one: cut short where shown
        time.sleep(1.5)
        notes = a.notices("", since=t0)
        for kind, why in DROPPED_KINDS.items():
            assert any(f"Refused a {kind}: {why}" in n for n in notes), kind
        assert all(len(n) < 400 for n in notes)
        # Nothing reached the other tab, nor a tab opened later (viser kept form messages for those).
        assert not b.find(lambda m: m.get("type") in ("GuiFormDirtyMessage", "GuiFormSubmitMessage"), since=t0)
        c = R.Tab(lab.port)
        try:
            c.uuid(R.SPEED)
            time.sleep(0.5)
            assert not c.find(lambda m: m.get("type") in ("GuiFormDirtyMessage", "GuiFormSubmitMessage"))
        finally:
            c.close()
        assert not a.find(lambda m: m.get("type") == "GuiFormDirtyMessage", since=t0)  # nor to itself
        assert R.answer_time(a, speed, 1.5) < 5.0  # the tab works on
    finally:
        a.close()
        b.close()
    log = lab.stderr()
    assert lab.tracebacks() == before, log[-3000:]
    assert "refused from 127.0.0.1: a GuiFormDirtyMessage" in log and "x" * 200 not in log


def test_answers_to_the_labs_requests_hold_what_was_asked(lab):
    before = lab.tracebacks()
    tab = R.Tab(lab.port)
    try:
        speed = tab.uuid(R.SPEED)
        t0 = time.monotonic()
        for fields in (
            {"payload": "/etc/passwd", "render_uuid": "a" * 32},  # text where the picture's bytes go
            {"payload": b"\x89PNG", "render_uuid": ["not", "an", "id"]},
            {"payload": b"\x89PNG", "render_uuid": "z" * 5000},
        ):
            tab.send({"type": "GetRenderResponseMessage", **fields})
        for fields in (
            {"value": 12345, "error": None, "request_uuid": "b" * 32},
            {"value": "x" * 70000, "error": None, "request_uuid": "b" * 32},
            {"value": None, "error": {"k": 1}, "request_uuid": "b" * 32},
            {"value": "{}", "error": None, "request_uuid": None},
        ):
            tab.send({"type": "LocalStorageGetItemResponseMessage", **fields})
        # Well-formed answers nobody asked for pass the door; viser drops them (no request of that id).
        tab.send({"type": "GetRenderResponseMessage", "payload": b"\x89PNG", "render_uuid": "c" * 32})
        tab.send(
            {
                "type": "LocalStorageGetItemResponseMessage",
                "value": "[1, 2, 1]",
                "error": None,
                "request_uuid": "d" * 32,
            }
        )
        tab.send({"type": "ShareUrlRequest"})  # passed: the lab's own handler says no
        time.sleep(1.5)
        notes = tab.notices("", since=t0)
        assert sum("a picture of the view given as '/etc/passwd'; allowed: the image's bytes" in n for n in notes) == 1
        assert sum("an answer to the request" in n for n in notes) == 3
        assert sum("a localStorage answer whose" in n for n in notes) == 3
        assert any("Sharing is disabled" in n for n in notes)
        assert len(notes) == 8  # the two well-formed answers: no notice
        assert R.answer_time(tab, speed, 1.5) < 5.0
    finally:
        tab.close()
    assert lab.tracebacks() == before, lab.stderr()[-3000:]
