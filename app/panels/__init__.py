"""The lab's GUI, one tab at a time: every widget lives in ``client.gui`` and every
scene node in ``client.scene``, so no tab can see or change another's session.

:func:`build_session_ui` lays out one tab and returns its :class:`SessionView`. The
stylesheet ``assets/lab.css`` goes into each of the tab's two panels, so that its HTML
blocks keep their look when the other panel is collapsed.
"""

from __future__ import annotations

from uotcs_core.experiments.lessons import LESSON_DIR

from . import slider_boxes
from ..assets_files import style_tag
from ..live.replay import Replay
from ..live.session import Session
from .controller import ControllerPanel
from .export import build_export_panel
from .lesson import LessonPanel
from .plots import LivePlots
from .replay import ReplayPanel
from .rig import build_rig_panel
from .run import build_run_panel, build_setpoint_panel
from .view import SessionView, build_display_panel

__all__ = ["build_session_ui", "SessionView"]

PLOT_PANEL_WIDTH = 390  # px


def build_session_ui(client, session: Session, desk=None, lesson_dir=LESSON_DIR, own=None) -> SessionView:
    """Scene, controls and charts for ``session`` in ``client``'s tab.

    ``desk``: the lab's ``app.instructor.InstructorDesk`` (None: no instructor folder);
    ``lesson_dir``: the folder the lesson picker offers; ``own``: the lab's
    ``app.own_controller.OwnController`` (``uotcs-lab --controller``) or None.
    """
    gui = client.gui
    view = SessionView(client, session)
    handles = {}
    gui.add_html(style_tag())
    slider_boxes.install(gui, client)  # a slider's box takes text as typed, or refuses it naming the range
    if desk is not None:  # the instructor's broadcasts stay on top until dismissed
        desk.build_inbox(gui, session)
        desk.build_name(gui, session)  # the student's name, for the instructor's class overview
    # The lesson's picker, progress and outcomes sit above everything else.
    lesson = LessonPanel(
        gui,
        session,
        view,
        overrides=desk.overrides_now if desk is not None else None,
        reasons=desk.lock_reasons if desk is not None else None,
        directory=lesson_dir,
    )
    with gui.add_folder(None):  # the run's buttons, speed and status: no header of their own (issue 24: height)
        handles["run"] = build_run_panel(gui, session)
    view.status = handles["run"]["status"]
    tabs = gui.add_tab_group()
    with tabs.add_tab("Setpoints"):
        handles["setpoints"] = build_setpoint_panel(gui, session)
    with tabs.add_tab("Lesson"):
        lesson.build_text(gui)
    with tabs.add_tab("Controller"):
        handles["controller"] = ControllerPanel(gui, session, view, own=own)
    with tabs.add_tab("Rig"):
        handles["rig"] = build_rig_panel(gui, session, view)
    with tabs.add_tab("View"):
        handles["display"] = build_display_panel(gui, view)
        handles["export"] = build_export_panel(gui, session)
    with tabs.add_tab("Studio"):  # tests, specs, instant runs, the run list, linear analysis
        from .studio import StudioPanel

        handles["studio"] = StudioPanel(gui, session, view, own=own)
    with tabs.add_tab("Inside"):
        from .inside import InsidePanel  # rule table, membership, surface u(e, ė), equations

        handles["inside"] = InsidePanel(gui, session, view)
    if desk is not None:
        with tabs.add_tab("Instructor"):  # one click away; its tools exist only once unlocked
            desk.build_folder(gui, session)
    # The charts get their own panel on the left, so that they stay in sight while the
    # controls on the right scroll; the 3D view sits between them.
    plots = gui.add_panel()
    with plots.add_tab("Plots") as plots_tab:
        gui.add_html(style_tag())
        replay = Replay()  # the charts' window and the scene follow it while replaying
        view.plots = LivePlots(gui, session, replay=replay, container=plots_tab)
        view.replay = view.plots.replay_panel = ReplayPanel(gui, session, replay)
    with plots.add_tab("Diagnose"):  # the health monitor beside the charts; a mystery round's diagnosis
        from .diagnose import DiagnosePanel

        handles["diagnose"] = DiagnosePanel(gui, session, view, desk=desk)
    plots.dock_left()
    plots.set_width(PLOT_PANEL_WIDTH)
    gui.main_panel.dock_right()
    view.handles = handles
    lesson.attach(handles)
    lesson.every_second.append(handles["diagnose"].tick)  # the monitor follows the run once a second
    view.lesson = lesson  # from here on the loop pushes its progress and outcomes
    view.inside = handles["inside"]  # and refreshes the Inside tab's live blocks
    return view
