"""The 3D scene: meshes from Params, node poses from the DH frames, spin, arrows, views.

Fast (no browser): a real ``viser.ViserServer`` on 127.0.0.1 with no client stands in for
the browser, and the poses are read back from the scene's own handles.
"""

from __future__ import annotations

import types

import numpy as np
import viser.transforms as vtf
import pytest
import viser

from uotcs_lab.scene import meshes
from uotcs_lab.scene.rig import HelicopterScene, joint_poses, link_poses
from uotcs_core.model.kinematics import FRAME_NAMES, frames
from uotcs_core.model.params import Params

P = Params()
RNG_QS = np.random.default_rng(7).uniform([-np.pi, -0.9, -1.2], [np.pi, 0.9, 1.2], size=(12, 3))


@pytest.fixture(scope="module")
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


@pytest.fixture
def heli(server, request):
    h = HelicopterScene(server.scene, P, prefix=f"/t_{request.node.name.replace('[', '_').replace(']', '')}")
    yield h
    h.remove()


def _matrix(handle) -> np.ndarray:
    w, x, y, z = (float(v) for v in handle.wxyz)
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = handle.position
    return T


def world_pose(scene, prefix: str, path: str) -> np.ndarray:
    """Compose the poses of every node from ``prefix`` down to ``path``, as viser does."""
    T = np.eye(4)
    parts = path[len(prefix) :].strip("/").split("/")
    node = prefix
    T = T @ _matrix(scene.get_handle_by_name(node))
    for part in parts if parts != [""] else []:
        node = f"{node}/{part}"
        T = T @ _matrix(scene.get_handle_by_name(node))
    return T


# -- meshes -----------------------------------------------------------------------------------
def test_parts_are_closed_nonempty_and_uniquely_named():
    parts = meshes.build_parts(P)
    keys = [(p.link, p.name) for p in parts]
    assert len(keys) == len(set(keys))
    for part in parts:
        assert len(part.mesh.faces) > 0, part.name
        assert part.mesh.is_watertight and part.mesh.is_volume, part.name
        assert len(part.color) == 3 and all(0 <= c <= 255 for c in part.color)


def test_meshes_do_not_import_viser():
    source = open(meshes.__file__, encoding="utf-8").read()
    assert "import viser" not in source


def _geometry(params: Params) -> dict:
    return {(p.link, p.name): p.mesh.vertices for p in meshes.build_parts(params)}


@pytest.mark.parametrize(
    "field, value, changed",
    [
        ("Laf", 0.55, {("elevation", "beam"), ("elevation", "pitch_bearing")}),
        ("Lh", 0.2, {("body", "rotor_bar"), ("front_propeller", "blades"), ("back_propeller", "blades")}),
        ("h", 0.04, {("body", "link")}),
        ("Lw", 0.26, set()),  # within the rod: the node moves, no mesh changes
        ("Lw", 0.5, {("elevation", "beam")}),  # beyond it: the rod grows
    ],
)
def test_lengths_change_exactly_the_parts_that_depend_on_them(field, value, changed):
    before, after = _geometry(P), _geometry(P.replace(**{field: value}))
    differ = {k for k in before if before[k].shape != after[k].shape or not np.array_equal(before[k], after[k])}
    assert differ == changed


def test_fixed_parts_can_be_left_out():
    links = {p.link for p in meshes.build_parts(P, fixed=False)}
    assert "world" not in links


# -- poses ------------------------------------------------------------------------------------
def test_link_frames_are_the_identity_at_rest():
    poses = link_poses(P, np.zeros(3))
    np.testing.assert_allclose(poses["travel"], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(poses["elevation"], np.eye(4), atol=1e-12)
    expected = np.eye(4)
    expected[0, 3] = P.Laf
    np.testing.assert_allclose(poses["pitch"], expected, atol=1e-12)


def _pose_matrix(wxyz, position) -> np.ndarray:
    return _matrix(types.SimpleNamespace(wxyz=wxyz, position=position))


@pytest.mark.parametrize("q", np.vstack([RNG_QS, np.random.default_rng(11).uniform(-7, 7, size=(20, 3))]))
def test_closed_form_joint_poses_compose_to_the_dh_kinematics(q):
    params = P.replace(Laf=0.47) if q[0] > 0 else P  # another Laf too: the bearing moves with it
    ref = link_poses(params, q)  # from frames(), the DH table
    poses = joint_poses(params, q)
    world = np.eye(4)
    for link in ("travel", "elevation", "pitch"):
        world = world @ _pose_matrix(*poses[link])
        np.testing.assert_allclose(world, ref[link], atol=1e-12, err_msg=f"{link} at q={q}")
        assert abs(np.linalg.norm(poses[link][0]) - 1.0) < 1e-12


@pytest.mark.parametrize("bad", [(0.0, 0.1), (0.0, np.nan, 0.0), "abc", (0.0, np.inf, 0.0)])
def test_joint_poses_refuse_bad_angles(bad):
    with pytest.raises(ValueError, match="q must"):
        joint_poses(P, bad)


def _check_nodes_match_frames(heli, scene, params, q):
    F = frames(params, q)
    pose = lambda link: world_pose(scene, heli.prefix, heli.link_path(link))  # noqa: E731
    # Counterweight and motors: the node IS the DH frame (position and axes).
    for link, name in (("counterweight", "O7"), ("front_motor", "O5"), ("back_motor", "O6")):
        np.testing.assert_allclose(pose(link), F[name], atol=1e-9, err_msg=f"{link} vs {name} at q={q}")
    # The rotor body node sits at O4 (its axes are the pitch frame's).
    np.testing.assert_allclose(pose("body")[:3, 3], F["O4"][:3, 3], atol=1e-9)
    # The pitch node's x axis is the beam axis z2 through the bearing.
    np.testing.assert_allclose(pose("pitch")[:3, 0], F["O2"][:3, 2], atol=1e-9)


@pytest.mark.parametrize("q", RNG_QS)
def test_nodes_land_where_frames_says(heli, server, q):
    heli.set_state(q)
    _check_nodes_match_frames(heli, server.scene, P, q)


def test_poses_follow_new_params(heli, server):
    new = P.replace(Laf=0.5, Lh=0.17, h=0.03, Lw=0.27, Lc=0.1)
    heli.set_state(RNG_QS[0])
    heli.set_params(new)
    _check_nodes_match_frames(heli, server.scene, new, RNG_QS[0])
    heli.set_state(RNG_QS[1])
    _check_nodes_match_frames(heli, server.scene, new, RNG_QS[1])


def test_dh_frames_land_on_frames_and_toggle(heli, server):
    assert not heli.frames_visible
    heli.show_frames(True)
    assert heli.frames_visible
    for q in RNG_QS[:4]:
        heli.set_state(q)
        F = frames(P, q)
        paths = _dh_paths(heli)
        assert sorted(paths) == sorted(FRAME_NAMES)
        for name, path in paths.items():
            np.testing.assert_allclose(world_pose(server.scene, heli.prefix, path), F[name], atol=1e-9, err_msg=name)
    heli.show_frames(False)
    assert not heli.frames_visible


def _dh_paths(heli) -> dict[str, str]:
    # Fig. 2: each DH frame is fixed to one link of the rig.
    links = {
        "O0": "world",
        "O1": "travel",
        "O2": "elevation",
        "O3": "elevation",
        "O7": "elevation",
        "O4": "pitch",
        "O5": "pitch",
        "O6": "pitch",
    }
    return {name: f"{heli.link_path(link)}/dh_{name}" for name, link in links.items()}


def test_lw_alone_moves_the_counterweight_node_and_sends_no_mesh(heli, server):
    mesh_paths = [f"{heli.link_path(p.link)}/{p.name}" for p in meshes.build_parts(P)]
    before = {path: server.scene.get_handle_by_name(path) for path in mesh_paths}
    cw_before = world_pose(server.scene, heli.prefix, heli.link_path("counterweight"))
    heli.set_params(P.replace(Lw=0.25))
    assert all(server.scene.get_handle_by_name(p) is before[p] for p in mesh_paths)
    cw_after = world_pose(server.scene, heli.prefix, heli.link_path("counterweight"))
    np.testing.assert_allclose(cw_after[:3, 3] - cw_before[:3, 3], [-(0.25 - P.Lw), 0, 0], atol=1e-12)
    # Laf does resend the beam.
    heli.set_params(P.replace(Lw=0.25, Laf=0.5))
    beam = f"{heli.link_path('elevation')}/beam"
    assert server.scene.get_handle_by_name(beam) is not before[beam]


# -- propellers and arrows --------------------------------------------------------------------
def _phase_step(heli, thrust, dt=0.05):
    heli.set_state(np.zeros(3), thrust, f_max=1.0, now=100.0)
    start = np.array(heli.propeller_phase)
    heli.set_state(np.zeros(3), thrust, f_max=1.0, now=100.0 + dt)
    step = (np.array(heli.propeller_phase) - start + np.pi) % (2 * np.pi) - np.pi
    return step


def test_propellers_turn_faster_with_more_thrust(heli):
    slow, fast = _phase_step(heli, (0.1, 0.1)), _phase_step(heli, (0.8, 0.8))
    assert 0 < slow[0] < fast[0]
    assert 0 > slow[1] > fast[1]  # the back rotor counter-rotates
    np.testing.assert_allclose(_phase_step(heli, (0.0, 0.0)), 0.0)
    front_only = _phase_step(heli, (0.5, 0.0))
    assert front_only[0] > 0 and front_only[1] == 0


def test_a_propeller_is_drawn_turned_by_its_phase_about_its_axis(heli):
    heli.set_state(np.zeros(3), (0.6, 0.3), f_max=1.0, now=100.0)
    heli.set_state(np.zeros(3), (0.6, 0.3), f_max=1.0, now=100.07)
    for name, phase in zip(("front_propeller", "back_propeller"), heli.propeller_phase):
        node = heli._links[name]
        expected = vtf.SO3.from_z_radians(phase).as_matrix()
        np.testing.assert_allclose(_matrix(node)[:3, :3], expected, atol=1e-12)
        assert 0.0 < phase < 2 * np.pi


def test_arrows_scale_with_force_and_hide_at_zero(heli):
    heli.set_state(np.zeros(3), (0.0, 0.0))
    assert not heli._arrows.visible
    heli.set_state(np.zeros(3), (0.25, 0.5), f_max=1.0)
    lengths = np.linalg.norm(np.diff(heli._arrows.points, axis=1)[:, 0], axis=1)
    assert heli._arrows.visible
    np.testing.assert_allclose(lengths / lengths[0], [1.0, 2.0], rtol=1e-5)


# -- validation, visibility, ghost ------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs", [{"opacity": 0.0}, {"opacity": 1.5}, {"color_scheme": "pink"}, {"prefix": "heli"}, {"prefix": "/"}]
)
def test_constructor_rejects_bad_options(server, kwargs):
    with pytest.raises(ValueError):
        HelicopterScene(server.scene, P, **kwargs)


@pytest.mark.parametrize(
    "args, kwargs",
    [
        (((0, 0),), {}),
        (((0, np.nan, 0),), {}),
        (((0, 0, 0), (np.inf, 0)), {}),
        (((0, 0, 0), (1, 2, 3)), {}),
        (((0, 0, 0),), {"f_max": 0.0}),
    ],
)
def test_set_state_rejects_bad_input(heli, args, kwargs):
    with pytest.raises(ValueError):
        heli.set_state(*args, **kwargs)


def test_ghost_is_translucent_and_has_no_table(server):
    ghost = HelicopterScene(server.scene, P, prefix="/ghost", opacity=0.35, color_scheme="ghost", show_fixed=False)
    try:
        assert server.scene.get_handle_by_name("/ghost/table") is None
        beam = server.scene.get_handle_by_name("/ghost/travel/elevation/beam")
        assert beam.opacity == pytest.approx(0.35)
        assert tuple(beam.color) != meshes.COLORS["beam"]
    finally:
        ghost.remove()


def test_visibility_and_remove(server):
    h = HelicopterScene(server.scene, P, prefix="/gone")
    h.set_visible(False)
    assert not server.scene.get_handle_by_name("/gone").visible
    h.remove()
    assert server.scene.get_handle_by_name("/gone") is None
    assert server.scene.get_handle_by_name("/gone/travel/elevation/pitch") is None
    with pytest.raises(RuntimeError):
        h.set_state(np.zeros(3))
    h.remove()  # idempotent


# -- limits in sight --------------------------------------------------------------------------
def test_limits_colour_the_arrow_and_label_the_motor_and_the_stop(heli, server):
    from uotcs_lab.scene.rig_limits import FREE, limit_facts
    from uotcs_lab.scene.rig import LIMIT_COLOR
    from uotcs_core.model.limits import Saturation

    sat = Saturation(f_max=0.5)
    label = lambda where, link: server.scene.get_handle_by_name(f"{heli.link_path(link)}/limit_{where}")  # noqa: E731
    q = np.radians([0.0, 45.0, 0.0])
    heli.set_state(q, (0.5, 0.2), f_max=0.5)
    heli.show_limits(limit_facts((0.9, 0.2), (0.5, 0.2), sat, q))  # front beyond Fmax, beam on its top stop
    arrows = server.scene.get_handle_by_name(heli.link_path("pitch") + "/thrust")
    colors = np.asarray(arrows.colors).reshape(-1, 3)
    assert colors.shape == (2, 3) and tuple(colors[0]) == LIMIT_COLOR and tuple(colors[1]) != LIMIT_COLOR
    assert label("front_motor", "front_motor").visible and label("front_motor", "front_motor").text == "max 0.5 N"
    assert label("elevation", "travel").visible and label("elevation", "travel").text == "elevation stop +45°"

    q = np.radians([0.0, 10.0, -60.0])
    heli.set_state(q, (0.2, 0.0), f_max=0.5)
    heli.show_limits(limit_facts((0.2, -0.1), (0.2, 0.0), sat, q))  # back held at 0 N, pitch on its low stop
    colors = np.asarray(arrows.colors).reshape(-1, 3)
    assert colors.shape == (1, 3) and tuple(colors[0]) != LIMIT_COLOR  # only the front arrow, not at a limit
    assert label("back_motor", "back_motor").visible and label("back_motor", "back_motor").text == "0 N"
    assert not label("front_motor", "front_motor").visible and not label("elevation", "travel").visible
    assert label("pitch", "pitch").text == "pitch stop −60°"

    heli.show_limits(FREE)
    assert not any(label(w, l).visible for w, l in (("back_motor", "back_motor"), ("pitch", "pitch")))


def test_dh_labels_sit_past_the_tips_of_their_z_axes(heli, server):
    from uotcs_lab.scene.rig import DH_LABEL_AXIS, DH_LABEL_REACH, _DH_FRAMES

    heli.show_frames(True)
    q = RNG_QS[3]
    heli.set_state(q)
    F = frames(P, q)
    for name, path in _dh_paths(heli).items():
        T = world_pose(server.scene, heli.prefix, f"{path}/label")
        expected = F[name][:3, 3] + F[name][:3, DH_LABEL_AXIS.get(name, 2)] * DH_LABEL_REACH * _DH_FRAMES[name][1]
        np.testing.assert_allclose(T[:3, 3], expected, atol=1e-9, err_msg=name)
