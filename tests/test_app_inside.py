"""The "Inside" tab without a browser: a real ``Lab`` on a free loopback port driven by raw
websocket tabs (tests/conftest.py). The rule-table presets and edits reach the session's
fuzzy controllers, a bad edit changes nothing, the 3D surface is the rule base evaluated
on its grid, and the MathML prints the core's D(q), g(q) and K / (T s² + 1) numbers."""

from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest

from uotcs_lab.panels.equations import SIGNIFICANT, compute, format_angle, format_number, live_mathml
from uotcs_lab.panels.inside import SURFACE_N, parse_rows, row_text, surface_mesh
from uotcs_lab.live.limits import RefusedChange
from uotcs_core.model.dynamics import gravity, mass_matrix
from uotcs_core.model.equilibrium import trim_thrust
from uotcs_core.control.fuzzy import ELEVATION_CENTERS, MACVICAR_WHELAN, PAPER_TABLE, PITCH_CENTERS, RuleBase
from uotcs_core.model.linearization import channels, linearize, operating_point
from uotcs_core.model.params import Params
from _labtools import notified as _notified
from _labtools import open_session
from _labtools import wait_until as _wait


@pytest.fixture
def tab(lab, raw_tab):
    """A fresh tab, its session and its Inside panel."""
    t, s = open_session(lab, raw_tab)
    return t, s, s.view.handles["inside"]


def _flc_table(s) -> np.ndarray:
    """The table the main rig's elevation FLC evaluates now (built by the session)."""
    return np.asarray(s.run.main.controller.controller.elevation.rulebase.table)


# ------------------------------------------------------------------ rule table
def test_the_tab_shows_the_applied_table_and_is_refreshed(tab):
    t, s, panel = tab
    np.testing.assert_array_equal(panel.cells(), MACVICAR_WHELAN)  # the default FLC's table
    assert not panel.closed and s.view.inside is panel  # the loop refreshes it through the tab's view
    assert "MacVicar-Whelan" in panel.status.content


@pytest.mark.parametrize(
    "label, name, table", [("Paper table", "paper", PAPER_TABLE), ("MacVicar-Whelan", "mvw", MACVICAR_WHELAN)]
)
def test_preset_buttons_set_the_49_cells_and_the_session(tab, label, name, table):
    t, s, panel = tab
    if name == "mvw":  # start from the other table, so that the click changes something
        t.click(t.widget_uuid("load and apply"), "Paper table")
        assert _wait(lambda: s.inputs.snapshot().config.rule_table == "paper")
    t.click(t.widget_uuid("load and apply"), label)
    assert _wait(lambda: s.inputs.snapshot().config.rule_table == name)
    assert _wait(lambda: np.array_equal(panel.cells(), table))  # the cells follow the session's change
    np.testing.assert_array_equal(panel.applied, table)
    assert _wait(lambda: np.array_equal(_flc_table(s), table))  # the loop installed the new FLC


def test_an_edited_cell_is_applied_to_the_fuzzy_controller(tab):
    t, s, panel = tab
    row = list(MACVICAR_WHELAN[3])
    row[3] = -1  # (ZR, ZR): no rule
    t.set_widget(t.widget_uuid("e = ZR"), row_text(row).lower().replace(" ", ", "))  # case and commas are fine
    assert _wait(lambda: "outline" in panel.grid.content)  # the preview marks the edit
    t.click(t.widget_uuid("apply edited table"))
    want = np.array(MACVICAR_WHELAN)
    want[3, 3] = -1
    assert _wait(lambda: np.array_equal(_flc_table(s), want))
    np.testing.assert_array_equal(np.array(s.inputs.snapshot().config.rule_table), want)
    assert "custom (1 cell differs from MacVicar-Whelan)" in panel.status.content


@pytest.mark.parametrize(
    "text, message",
    [
        ("NB NM NS PX PS PM PB", "row e = ZR, column ė = ZR: 'PX' is not a set"),
        ("NB NM NS ZR PS PM", "row e = ZR has 6 entries; it needs 7"),
    ],
)
def test_an_invalid_edit_is_refused_and_nothing_changes(tab, text, message):
    t, s, panel = tab
    before, applied = s.inputs.snapshot().config, panel.applied.copy()
    t.set_widget(t.widget_uuid("e = ZR"), text)
    assert _wait(lambda: panel.rows[3].value == text)
    t.click(t.widget_uuid("apply edited table"))
    _notified(t, message)
    time.sleep(0.3)
    assert s.inputs.snapshot().config == before
    np.testing.assert_array_equal(panel.applied, applied)
    np.testing.assert_array_equal(_flc_table(s), applied)


def test_a_table_changed_in_the_controller_tab_is_followed(tab):
    t, s, panel = tab
    t.set_widget(t.widget_uuid("fuzzy rule table"), "paper (Table 3)")
    assert _wait(lambda: s.inputs.snapshot().config.rule_table == "paper")
    assert _wait(lambda: np.array_equal(panel.cells(), PAPER_TABLE), timeout=3.0)  # the 2 Hz refresh


def test_parse_rows_names_the_bad_cell_and_refuses_an_empty_table():
    rows = [row_text(r) for r in PAPER_TABLE]
    np.testing.assert_array_equal(parse_rows(rows), PAPER_TABLE)
    with pytest.raises(RefusedChange, match=r"row e = PM, column ė = NS: 'Q' is not a set"):
        parse_rows(rows[:5] + ["NB NM Q ZR PB ZR PB"] + rows[6:])
    with pytest.raises(RefusedChange, match="no rule at all"):
        parse_rows(["none - -- none none none none"] * 7)
    with pytest.raises(RefusedChange, match="needs 7 rows"):
        parse_rows(rows[:6])


# ------------------------------------------------------------------ surface
def test_the_surface_mesh_is_the_rule_base_on_its_grid(tab):
    t, s, panel = tab
    t.set_widget(t.widget_uuid("show the surface in 3D"), True)
    assert _wait(lambda: panel.surface_vertices is not None)
    grid = np.linspace(-1.0, 1.0, SURFACE_N)
    E, DE = np.meshgrid(grid, grid, indexing="ij")
    v = panel.surface_vertices
    np.testing.assert_array_equal(v[:, :2], np.column_stack([E.ravel(), DE.ravel()]))
    np.testing.assert_array_equal(v[:, 2], RuleBase(MACVICAR_WHELAN, ELEVATION_CENTERS).evaluate(E, DE).ravel())

    def is_mesh(m):
        return m.get("type") == "GlbMessage" and m.get("name") == "/inside_surface/mesh"

    t.wait_for(is_mesh)
    time.sleep(1.2)  # two refreshes of the panel: built once per change, not per frame
    assert sum(map(is_mesh, list(t.messages))) == 1
    t.set_widget(t.widget_uuid("surface of the"), "pitch")
    assert _wait(lambda: panel._surface_key is not None and panel._surface_key[0] == "pitch")
    want = RuleBase(MACVICAR_WHELAN, PITCH_CENTERS).evaluate(E, DE).ravel()
    np.testing.assert_array_equal(panel.surface_vertices[:, 2], want)
    t.set_widget(t.widget_uuid("show the surface in 3D"), False)
    assert _wait(lambda: panel.surface_vertices is None)


def test_surface_mesh_faces_up_and_down():
    verts, faces, colors = surface_mesh(RuleBase(PAPER_TABLE, ELEVATION_CENTERS), n=5)
    assert verts.shape == (50, 3) and colors.shape == (50, 4) and faces.shape == (64, 3)
    a, b, c = (verts[faces[:32, k]] for k in range(3))
    assert (np.cross(b - a, c - a)[:, 2] > 0).all()  # the first copy faces +u
    assert faces[32:].min() == 25  # the second copy uses the second set of vertices


# ------------------------------------------------------------------ equations
def _value(cell: str) -> float:
    nums = [n.replace("−", "-") for n in re.findall(r"<mn>(.*?)</mn>", cell)]
    if len(nums) == 3 and nums[1] == "10":  # mantissa × 10^exponent
        return float(nums[0]) * 10.0 ** int(nums[2])
    return float(nums[0])


def _matrix(html: str, cls: str) -> np.ndarray:
    body = re.search(rf'<mtable class="{cls}"[^>]*>(.*?)</mtable>', html).group(1)
    return np.array(
        [[_value(c) for c in re.findall(r"<mtd>(.*?)</mtd>", r)] for r in re.findall(r"<mtr>(.*?)</mtr>", body)]
    )


def _printed(html: str, channel: str, name: str) -> float:
    block = re.search(rf'<div class="G-{channel}">(.*?)</div>', html).group(1)
    return float(re.search(rf'<mn class="{name}">(.*?)</mn>', block).group(1).replace("−", "-"))


def _as_printed(printed, true) -> bool:
    """``printed`` is ``true`` to SIGNIFICANT digits (0 for round-off)."""
    printed, true = np.broadcast_arrays(np.asarray(printed, float), np.asarray(true, float))
    half_ulp = 0.5 * 10.0 ** (np.floor(np.log10(np.maximum(np.abs(true), 1e-300))) - (SIGNIFICANT - 1))
    return bool(np.all(np.where(np.abs(true) < 1e-12, printed == 0, np.abs(printed - true) <= 1.0001 * half_ulp)))


@pytest.fixture
def held(tab):
    """The tab's rig moved to a pitched, elevated state by its controller, then paused."""
    t, s, panel = tab
    s.inputs.set_speed(4.0)
    s.inputs.set_setpoint("elevation", 20.0)
    s.inputs.set_setpoint("pitch", 10.0)
    assert _wait(lambda: s.run.main.x[1] > math.radians(5.0) and abs(s.run.main.x[2]) > math.radians(3.0), 15.0)
    s.inputs.set_playing(False)

    def settled() -> bool:  # the loop may finish the tick it is in: wait until k stays put
        k = s.run.k
        time.sleep(0.1)
        return s.run.k == k

    assert _wait(settled)
    panel.equations.refresh(force=True)
    return s, panel.equations.live.content


def test_the_mathml_prints_D_and_g_at_the_session_state(held):
    s, html = held
    q = s.run.main.x[:3]
    D, g = _matrix(html, "D"), _matrix(html, "g")[:, 0]
    assert _as_printed(D, mass_matrix(s.inputs.snapshot().params, q))
    assert _as_printed(g, gravity(s.inputs.snapshot().params, q))
    assert abs(D[0, 1]) > 0  # pitched: the travel-elevation coupling shows


def test_the_transfer_functions_match_channels_at_the_operating_point(held):
    s, html = held
    elevation = s.run.main.x[1]
    op = operating_point(
        s.inputs.snapshot().params, elevation, trim_thrust(s.inputs.snapshot().params, elevation), balance=False
    )
    want = channels(*linearize(*op))
    for channel in ("elevation", "pitch"):
        assert _as_printed(_printed(html, channel, "K"), want[channel].K)
        assert _as_printed(_printed(html, channel, "T"), want[channel].T)
    assert f"{format_angle(math.degrees(elevation))}°" in html


def test_the_equations_refresh_by_themselves_while_the_rig_moves(tab):
    t, s, panel = tab
    first = panel.equations.live.content
    s.inputs.set_setpoint("elevation", 25.0)
    assert _wait(lambda: panel.equations.live.content != first, timeout=5.0)


def test_format_number_and_a_point_without_trim():
    assert format_angle(-0.0004966) == "0" and format_angle(-15.0123) == "−15.01"  # below 0.01°: 0
    eq = compute(Params(), np.array([0.0, -1e-7, 0.0, 0.0, 0.0, 0.0]))
    assert "ε₀ = 0°" in live_mathml(eq) and "−0.0" not in live_mathml(eq).split("At the current")[1][:200]
    assert format_number(-0.000123456) == "−0.0001235"
    assert format_number(1.5e-7) == "1.5×10^−7"
    assert format_number(3e-17) == "0"
    eq = compute(Params(), np.array([0.0, math.radians(89.5), 0.0, 0.0, 0.0, 0.0]))  # beyond eq. 8's ±89°
    assert eq.channels is None and "No operating point" in eq.note
    assert '<mtable class="D"' in live_mathml(eq)


def test_a_closed_tab_drops_out_of_the_refresh(lab, tab, monkeypatch):
    t, s, panel = tab
    ticks = []
    monkeypatch.setattr(panel, "tick", lambda: ticks.append(1) or True)
    assert _wait(lambda: ticks, timeout=5.0)  # the loop refreshes the open tab
    t.close()
    assert _wait(lambda: s.view is None and s not in lab.loop.sessions(), timeout=5.0)
    time.sleep(0.1)  # a push the loop was in the middle of
    n = len(ticks)
    time.sleep(1.2)
    assert len(ticks) == n and lab.loop._thread.is_alive()  # no refresh any more; the others are served


# ------------------------------------------------------------------ framed views (the View tab)
def _camera(position, look_at, width=1280, height=720, fov=0.9) -> dict:
    from _labtools import camera_message  # not `from conftest`: tests/browser has a conftest too

    return {
        **camera_message(),
        "position": [float(v) for v in position],
        "look_at": [float(v) for v in look_at],
        "image_width": width,
        "image_height": height,
        "fov": fov,
    }


def test_a_preset_frames_the_tabs_canvas_and_follows_its_shape_until_the_student_orbits(tab):
    t, s, panel = tab
    t.click(t.widget_uuid("viewpoint"), "top")
    assert _wait(lambda: s.view._framed is not None and s.view._framed[0] == "top")
    pose = s.view.camera_pose
    sent = t.wait_for(
        lambda m: m.get("type") == "SetCameraPositionMessage" and np.allclose(m["position"], pose.position, atol=1e-6)
    )
    assert sent and abs(s.view._framed[1] - 1280 / 720) < 1e-6
    t.send(_camera(pose.position, pose.look_at))  # the page reports the pose it was given
    t.send(_camera(pose.position, pose.look_at, width=600))  # ... then its canvas narrows
    assert _wait(lambda: s.view._framed is not None and abs(s.view._framed[1] - 600 / 720) < 1e-6)
    narrow = s.view.camera_pose
    assert narrow.position != pose.position  # farther back: the rig is wider than the canvas now
    t.send(_camera(narrow.position, narrow.look_at, width=600))  # the page reports it ...
    assert _wait(lambda: s.view._framed is not None and s.view._framed[3])
    t.send(_camera(np.add(narrow.position, (0.2, 0.0, 0.0)), narrow.look_at, width=600))  # ... then orbits
    assert _wait(lambda: s.view._framed is None)
    t.send(_camera(np.add(narrow.position, (0.2, 0.0, 0.0)), narrow.look_at, width=1280))
    time.sleep(0.3)
    assert s.view.camera_pose is narrow  # the student's camera is left alone


def test_a_late_callback_does_not_take_the_views_own_pose_for_the_pages(tab):
    # viser sets the camera it sends locally at once. A callback of a report that came
    # before the pose went out reads that echo; it must not count as the page having
    # reached the pose, or the page's next (older) report reads as the student orbiting.
    t, s, panel = tab
    old = s.client.camera.position.copy(), s.client.camera.look_at.copy()
    t.click(t.widget_uuid("viewpoint"), "side")
    assert _wait(lambda: s.view._framed is not None and s.view._framed[0] == "side")
    s.view.camera_changed()  # the late callback: client.camera is our own pose now
    assert s.view._framed[3] is False
    t.send(_camera(*old))  # the page, not yet at the pose, reports where it stands
    time.sleep(0.3)
    assert s.view._framed is not None and s.view._framed[0] == "side"
    pose = s.view.camera_pose
    t.send(_camera(pose.position, pose.look_at))  # ... then reaches it
    assert _wait(lambda: s.view._framed is not None and s.view._framed[3])


def test_a_doctored_camera_gets_a_refusal_not_a_traceback(tab):
    t, s, panel = tab
    t.send(_camera((1.0, -1.5, 0.5), (0.0, 0.0, 0.0), fov=4.0))  # more than 180°
    assert _wait(lambda: abs(s.client.camera.fov - 4.0) < 1e-9)
    t.click(t.widget_uuid("viewpoint"), "front")
    note = _notified(t, "field of view")
    assert "allowed" in note["props"]["body"]
    assert s.view.export_pose(640, 480) == {}  # the PNG falls back to the page's own camera
    t.click(t.widget_uuid("look at the surface"))
    assert _notified(t, "the surface is not shown")
