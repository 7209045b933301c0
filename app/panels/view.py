"""One tab's view of its session: the 3D helicopter(s), the camera presets, the charts.

:class:`SessionView` is the tab's ``app.session.View``: the loop thread calls its
:meth:`~SessionView.push_scene` (40 Hz), :meth:`~SessionView.push_plots` (10 Hz),
:meth:`~SessionView.push_lesson` and :meth:`~SessionView.push_inside` (2 Hz each). GUI callbacks call :meth:`params_changed` and :meth:`show_ghost`, which may
rebuild meshes; they hold the view's lock while they do, and the loop skips the frame
instead of waiting, so a rebuild in one tab never delays the others.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from ..scene import framing
from ..live.limits import RefusedChange
from ..scene.rig_limits import FREE, limit_facts
from ..scene.rig import HelicopterScene
from ..live.session import Session
from .common import guarded
from .plots import LivePlots
from .run import status_text

__all__ = ["SessionView", "build_display_panel", "GHOST_OPACITY", "PRESETS", "apply_camera"]

GHOST_OPACITY = 0.35
PRESETS = ("front", "side", "top", "overview")  # the buttons, in order; "overview" frames a new tab
_REFRAME_ASPECT = 0.02  # a canvas whose width/height changed by more than this is framed again
_MOVED_M = 1e-3  # a camera this far from the pose a preset set has been moved by the student
LIMIT_HOLD_S = 1.5  # s the status line keeps a limit's reason after it ends (a flicker stays readable)


def _lens(client) -> tuple[float, float] | None:
    """(vertical fov in rad, canvas aspect) from the tab's last camera message, or None
    when the page has sent none usable (a doctored message may hold anything)."""
    try:
        fov, aspect = float(client.camera.fov), float(client.camera.aspect)
    except (TypeError, ValueError, ZeroDivisionError, AssertionError):
        return None
    ok = math.isfinite(fov) and math.isfinite(aspect) and 0.0 < fov < math.pi and 0.05 < aspect < 20.0
    return (fov, aspect) if ok else None


def _lens_or_refuse(client) -> tuple[float, float]:
    lens = _lens(client)
    if lens is None:
        raise RefusedChange(
            "the page has not reported its canvas (field of view and size) yet, so the "
            "view cannot be framed; allowed: a field of view in (0, 180°) and a canvas of "
            "a sensible shape — reload the page if this stays"
        )
    return lens


def apply_camera(client, pose: framing.CameraPose) -> None:
    """Move ``client``'s camera to ``pose`` in one message batch (free orbit continues)."""
    with client.atomic():
        client.camera.up_direction = pose.up
        client.camera.position = pose.position
        client.camera.look_at = pose.look_at  # after position: setting position drags look_at along


class SessionView:
    """Scene and charts of one session, drawn in its own tab (``client.scene``)."""

    def __init__(self, client, session: Session):
        self.client = client
        self.session = session
        self.lock = threading.Lock()
        self.scene = HelicopterScene(client.scene, session.inputs.snapshot().params, prefix="/heli")
        self.ghost_scene: HelicopterScene | None = None
        self.plots: LivePlots | None = None
        self.handles: dict = {}  # the tab's widgets by panel, once the tab is built
        self.lesson = None  # app.panels.lesson.LessonPanel, once the tab is built
        self.inside = None  # app.panels.inside.InsidePanel, once the tab is built
        self.status = None
        self.replay = None  # app.panels.replay.ReplayPanel, once the tab is built
        self._frames = False
        self._pushed = None
        self._status_text = ""
        self.limits = FREE  # the limits the main rig is on, as last drawn (loop thread)
        self._limits_said = (FREE, 0.0)  # the last limits with a reason, and when they were seen
        self._framed = None  # (preset, aspect, pose, reported) of the last preset this view applied
        self.camera_pose: framing.CameraPose | None = None  # the last pose this view sent
        self._camera_lock = threading.Lock()
        self._sent_at = 0.0  # time.time() when this view last sent the camera a pose

    # ------------------------------------------------------------------ GUI threads
    def params_changed(self) -> None:
        """Rebuild the geometry after Lw, the model or another parameter changed."""
        with self.lock:
            params = self.session.inputs.snapshot().params
            self.scene.set_params(params)
            if self.ghost_scene is not None:
                self.ghost_scene.set_params(params)
            self._pushed = None

    def show_ghost(self, visible: bool) -> None:
        """Create (or drop) the translucent compare-mode helicopter."""
        with self.lock:
            if visible and self.ghost_scene is None:
                self.ghost_scene = HelicopterScene(
                    self.client.scene,
                    self.session.inputs.snapshot().params,
                    prefix="/ghost",
                    opacity=GHOST_OPACITY,
                    color_scheme="ghost",
                    show_fixed=False,
                )
                self.ghost_scene.show_frames(False)
            elif not visible and self.ghost_scene is not None:
                self.ghost_scene.remove()
                self.ghost_scene = None
            self._pushed = None

    def show_frames(self, visible: bool) -> None:
        with self.lock:
            self._frames = bool(visible)
            self.scene.show_frames(self._frames)

    # ------------------------------------------------------------------ camera
    def states(self) -> list:
        """Joint angles of the rigs on show: the main one, then the ghost if it is drawn."""
        run = self.session.run  # the loop replaces rig.x whole: a read sees one state
        out = [np.array(run.main.x[:3], dtype=float)]
        ghost = run.ghost
        if self.ghost_scene is not None and ghost is not None:
            out.append(np.array(ghost.x[:3], dtype=float))
        return out

    def lens(self) -> tuple[float, float]:
        """(vertical fov in rad, canvas width / height) the page reported last; refused
        (``RefusedChange``) when it reported none usable."""
        return _lens_or_refuse(self.client)

    def apply_view(self, name: str) -> framing.CameraPose:
        """Frame the whole rig (ghost, and the Inside tab's surface if shown) from preset
        ``name``, for this tab's canvas as its last camera message describes it."""
        if name not in framing.VIEWS:
            raise ValueError(f"unknown viewpoint {name!r}; valid viewpoints are {', '.join(PRESETS)}")
        fov, aspect = _lens_or_refuse(self.client)
        params = self.session.inputs.snapshot().params
        states = self.states()
        surface = self.inside.surface_box() if self.inside is not None else None
        if surface is None:
            pose = framing.preset_pose(name, params, states, fov=fov, aspect=aspect)
        else:
            rig = np.vstack(
                [framing.sweep_points(params, None if name == "top" else states[0][0])]
                + [framing.rig_points(params, q) for q in states]
            )
            direction, up = framing.view_direction(name, float(states[0][0]))
            centre, axes, pose = framing.surface_layout(
                rig, surface, direction, up, fov=fov, aspect=aspect, clear_of=framing.sweep_points(params, None)
            )
            self.inside.place_surface(centre, axes)
        with self._camera_lock:
            self._framed = (name, aspect, pose, False)  # False: the page has not reported it yet
            self.camera_pose = pose
            apply_camera(self.client, pose)
            self._sent_at = time.time()  # viser's clock for camera states (update_timestamp)
        return pose

    def frame_surface(self) -> framing.CameraPose:
        """Lay the Inside tab's surface out beside the rig for the camera's direction of
        sight now, and frame both."""
        cam = self.client.camera
        fov, aspect = _lens_or_refuse(self.client)
        params = self.session.inputs.snapshot().params
        states = self.states()
        rig = np.vstack([framing.sweep_points(params, states[0][0])] + [framing.rig_points(params, q) for q in states])
        centre, axes, pose = framing.surface_layout(
            rig,
            self.inside.surface_box(),
            np.subtract(cam.look_at, cam.position),
            (0.0, 0.0, 1.0),
            fov=fov,
            aspect=aspect,
            clear_of=framing.sweep_points(params, None),
        )
        self.inside.place_surface(centre, axes)
        self.set_camera(pose)
        return pose

    def set_camera(self, pose: framing.CameraPose) -> None:
        """Move the camera to a pose that is no preset (a changed canvas is not reframed)."""
        with self._camera_lock:
            self._framed = None
            self.camera_pose = pose
            apply_camera(self.client, pose)
            self._sent_at = time.time()

    def camera_changed(self) -> None:
        """The tab's camera message: when the canvas changed shape (window resized, a panel
        collapsed or docked) while the camera still stands where a preset put it, frame
        that preset again for the new shape."""
        cam = self.client.camera
        lens = _lens(self.client)
        with self._camera_lock:
            if self._framed is None or lens is None:
                return
            if cam.update_timestamp <= self._sent_at:
                # viser sets the camera it sends locally at once: a callback of a report that
                # came before the pose went out would read our own pose here and take it for
                # the page's (seen as a spurious "the student took over" in the suite).
                return
            name, aspect, pose, reached = self._framed
            there = (
                np.linalg.norm(np.subtract(cam.position, pose.position)) <= _MOVED_M
                and np.linalg.norm(np.subtract(cam.look_at, pose.look_at)) <= _MOVED_M
            )
            if reached and not there:
                self._framed = None  # the student took over the camera: leave it to them
                return
            # Until the page reports the pose, its messages may still show the camera before it.
            self._framed = (name, aspect, pose, reached or there)
        if abs(lens[1] / aspect - 1.0) > _REFRAME_ASPECT:
            self.apply_view(name)

    def export_pose(self, width: int, height: int) -> dict:
        """``get_render`` keywords for a PNG of ``width`` x ``height``: the current view,
        pulled back along its line of sight if any part of a rig would be cut off."""
        cam = self.client.camera
        lens = _lens(self.client)
        if lens is None:
            return {}  # nothing usable to frame with: the render takes the page's own camera
        fov = lens[0]
        params = self.session.inputs.snapshot().params
        points = np.vstack([framing.rig_points(params, q) for q in self.states()])
        now = framing.CameraPose(tuple(cam.position), tuple(cam.look_at), tuple(cam.up_direction))
        pose = framing.export_pose(now, points, fov=fov, aspect=width / height)
        return {"position": pose.position, "wxyz": pose.wxyz(), "fov": fov}

    # ------------------------------------------------------------------ loop thread (app.session.View)
    def push_scene(self) -> None:
        """Pose the helicopter(s) from the loop-owned state, in one atomic update."""
        if not self.lock.acquire(blocking=False):
            return  # a rebuild is running in a GUI thread: skip this frame
        try:
            run = self.session.run
            if self.replay is not None and self.replay.pose(self.scene, self.ghost_scene, self.client):
                self._pushed = None  # replaying the record: the live pose is drawn again after
                return
            ghost = run.ghost if self.ghost_scene is not None else None
            key = (run.k, run.values.version, ghost is not None)
            if key == self._pushed:
                return  # paused and unchanged: send nothing
            self._pushed = key
            saturation = run.values.saturation
            f_max = saturation.f_max
            facts = limit_facts(run.main.u_cmd, run.main.u, saturation, run.main.x[:3])
            with self.client.atomic():
                self.scene.set_state(run.main.x[:3], thrust=tuple(run.main.thrust), f_max=f_max)
                if ghost is not None:  # every push: the ghost flies its own simulation
                    self.ghost_scene.set_state(ghost.x[:3], thrust=tuple(ghost.thrust), f_max=f_max)
                if facts.key != self.limits.key:
                    self.scene.show_limits(facts)
                self.limits = facts
            if facts.any:
                self._limits_said = (facts, time.monotonic())
        finally:
            self.lock.release()

    def push_plots(self) -> None:
        if self.plots is not None:
            self.plots.push()
        if self.status is not None:
            said, seen = self._limits_said
            text = status_text(self.session, said if time.monotonic() - seen < LIMIT_HOLD_S else FREE)
            if text != self._status_text:
                self._status_text = text
                self.status.content = text

    def push_lesson(self) -> None:
        if self.lesson is not None:
            self.lesson.push()

    def push_inside(self) -> None:
        if self.inside is not None:
            self.inside.tick()

    def close(self) -> None:
        if self.lesson is not None:
            self.lesson.headless.cancel_waiting()  # a headless run still waiting will not run
        with self.lock:
            for scene in (self.scene, self.ghost_scene):
                if scene is not None:
                    try:
                        scene.remove()
                    except Exception:  # the tab is gone; nothing left to tidy
                        self.session.log.exception("could not remove the scene of a closed tab")


def build_display_panel(gui, view: SessionView) -> dict:
    """Viewpoint presets and the DH-frames toggle; frames the tab's first picture."""
    client = view.client
    viewpoints = gui.add_button_group(
        "viewpoint", PRESETS, hint="Preset cameras that frame the whole rig; drag to orbit freely afterwards"
    )

    @viewpoints.on_click
    def _(event) -> None:
        guarded(client, lambda: view.apply_view(event.target.value))(event)

    client.camera.on_update(lambda _camera: guarded(client, view.camera_changed)(None))

    frames = gui.add_checkbox("show DH frames O0–O7", False, hint="The frames of the paper's fig. 2")

    @frames.on_update
    def _(event) -> None:
        view.show_frames(frames.value)

    guarded(client, lambda: view.apply_view("overview"))(None)
    return {"viewpoints": viewpoints, "frames": frames}
