"""The replay controls above the charts: a timeline, play/pause/live, speed, export.

Scrubbing the timeline pauses the run and shows the record at that time: the 3D rig and
the ghost (posed through ``HelicopterScene.set_state``, as live) and the charts' window
ending there. A replay that paused a playing run says so (a notice, then the status
line) and "back to live" plays the run on. The callbacks only hand values to the tab's :class:`app.replay.Replay`;
the loop thread does the rest (:meth:`ReplayPanel.pose`, :meth:`ReplayPanel.push`).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from ..live.limits import ControlLocked, RefusedChange
from ..notify import NOT_APPLIED, notify
from ..live.replay import Replay
from ..live.session import Session
from .common import guarded
from .export import csv_bytes, rig_line

__all__ = ["ReplayPanel", "REPLAY_BUTTONS", "TIMELINE_LABEL"]

TIMELINE_LABEL = "replay at (s)"
REPLAY_BUTTONS = ("play replay", "pause replay", "back to live")
_TIMELINE_STEP = 0.1  # s
_LIVE_TIMELINE_EVERY = 10  # plot pushes (1 Hz) between timeline moves while the run plays


class _RowsRequest:
    """Rows of the replayed span, asked by a GUI thread and filled by the loop thread."""

    def __init__(self):
        self.done = threading.Event()
        self.rows: np.ndarray | None = None
        self.span: tuple[float, float] | None = None


class ReplayPanel:
    """Replay widgets of one tab and the loop-thread side of its :class:`Replay`."""

    def __init__(self, gui, session: Session, replay: Replay):
        self.session, self.replay = session, replay
        client, inputs = session.client, session.inputs
        self._requests: list[_RowsRequest] = []
        self._req_lock = threading.Lock()
        self._pushes = 0
        self._shown_text = None
        self.timeline = gui.add_slider(
            TIMELINE_LABEL,
            0.0,
            1.0,
            _TIMELINE_STEP,
            0.0,
            hint="Drag to pause the run and replay the record: rig, ghost and plots",
        )
        self.buttons = gui.add_button_group("replay", REPLAY_BUTTONS)
        self.speed = gui.add_slider(
            "replay speed (x)", 0.25, 4.0, 0.25, 1.0, marks=((0.25, "¼"), (1.0, "1"), (2.0, "2"), (4.0, "4"))
        )
        self.download = gui.add_button(
            "download replayed span (CSV)", hint="The samples from the earliest to the latest time replayed"
        )

        def pause_run() -> bool:
            playing = inputs.snapshot().playing
            try:
                inputs.set_playing(False)
            except RefusedChange as exc:  # "run" locked by a lesson: a replay would stop its schedule
                notify(client, NOT_APPLIED, exc)
                return False
            if playing:  # said once, when it happens; the status line keeps saying it (status_line)
                t = session.run.t
                replay.paused_the_run(t)
                notify(
                    client,
                    "Replay",
                    f"The replay paused the live run at t = {t:.1f} s; “back to live” plays it on from there.",
                    color="blue",
                    seconds=6.0,
                )
            return True

        def back_to_live() -> None:
            # A student who left a running run to look back expects "back to live" to find it
            # running again, as a live broadcast's "live" button does -- not frozen with a
            # status that says "paused" for no reason they gave (issue 24). A run they had
            # paused themselves stays paused: the replay did not pause it.
            if replay.leave() is None:
                return
            try:
                inputs.set_playing(True)
            except RefusedChange as exc:  # "run" locked meanwhile (a lesson's step, the instructor)
                notify(client, NOT_APPLIED, exc)

        @self.timeline.on_update
        def _(event) -> None:
            if event.client is None:  # set by push(): the loop moving the timeline
                return
            value = self.timeline.value
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                notify(client, NOT_APPLIED, f"replay time {value!r}: allowed a number of seconds of the run")
                return
            if pause_run():
                replay.seek(value)

        @self.buttons.on_click
        def _(event) -> None:
            choice = event.target.value
            if choice == REPLAY_BUTTONS[0]:
                if pause_run():
                    replay.play()
            elif choice == REPLAY_BUTTONS[1]:
                replay.pause()
            elif choice == REPLAY_BUTTONS[2]:
                back_to_live()
            else:
                notify(client, NOT_APPLIED, f"replay button {choice!r}; allowed: {', '.join(REPLAY_BUTTONS)}")

        @self.speed.on_update
        def _(event) -> None:
            if event.client is None:
                return
            try:
                replay.set_speed(self.speed.value)
            except RefusedChange as exc:
                notify(client, NOT_APPLIED, exc)
                self.speed.value = replay.speed

        self.download.on_click(guarded(client, self._send_csv))

    # ------------------------------------------------------------------ GUI thread
    def request_rows(self) -> _RowsRequest:
        """Ask the loop for the replayed span's rows (wait on ``done``)."""
        req = _RowsRequest()
        with self._req_lock:
            self._requests.append(req)
        return req

    def _send_csv(self) -> None:
        if "export" in self.session.inputs.snapshot().locked:
            raise ControlLocked("export", "the replayed span's CSV")
        req = self.request_rows()
        if not req.done.wait(5.0):
            raise TimeoutError("the simulation loop did not answer within 5 s")
        if req.span is None:
            raise RefusedChange("nothing replayed yet: drag the timeline or press 'play replay' first")
        lo, hi = req.span
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.session.client.send_file_download(
            f"uotcs_replay_{lo:.1f}-{hi:.1f}s_{stamp}.csv",
            # with the rig's line, as the run's own CSV: the span is identification data too (`uotcs identify`)
            csv_bytes(req.rows, rig_line(self.session.inputs.snapshot())),
            save_immediately=True,
        )

    # ------------------------------------------------------------------ loop thread
    def status_line(self) -> str | None:
        """What the replay does to the live run, for the status line under the run
        buttons (``app.panels.run.status_text``); None while the tab shows the live run."""
        shown = self.replay.shown
        if shown is None:
            return None
        held = self.replay.held_at
        if held is not None:
            return (
                f"**Replay** at t = {shown:.1f} s: the replay paused the live run at t = {held:.1f} s; "
                "*back to live* plays it on from there."
            )
        return (
            f"**Replay** at t = {shown:.1f} s: the live run stays paused at t = {self.session.run.t:.1f} s, "
            "as it was; press Play to go on."
        )

    def pose(self, scene, ghost_scene, client) -> bool:
        """While replaying, pose the rig(s) from the record and return True (the live
        pose is then not drawn); False while live."""
        run = self.session.run
        t = self.replay.advance(run)
        if t is None:
            return False
        row = run.history.state_at(t)
        if row is None:
            return False
        c = _COL
        f_max = run.values.saturation.f_max
        with client.atomic():
            scene.set_state(row[c["q"]], thrust=(row[c["Ff"]], row[c["Fb"]]), f_max=f_max)
            if ghost_scene is not None:
                ghost_ran = np.isfinite(row[c["gq"]]).all()
                q, u = (row[c["gq"]], row[c["gu"]]) if ghost_ran else (row[c["q"]], (row[c["Ff"]], row[c["Fb"]]))
                ghost_scene.set_state(q, thrust=tuple(u), f_max=f_max)
        return True

    def push(self) -> None:
        """Answer row requests; move the timeline to the time shown (text changes only)."""
        run = self.session.run
        with self._req_lock:
            requests, self._requests = self._requests, []
        span = self.replay.span
        for req in requests:
            req.span = span
            req.rows = run.history.between(*span) if span is not None else None
            req.done.set()
        self._pushes += 1
        shown = self.replay.shown
        if shown is None and run.values.playing and self._pushes % _LIVE_TIMELINE_EVERY:
            return
        h = run.history
        end = h.t_last if len(h) else 0.0
        t = end if shown is None else shown
        top = max(_TIMELINE_STEP, math.ceil(end / _TIMELINE_STEP) * _TIMELINE_STEP)
        text = (f"{top:.1f}", f"{t:.1f}")
        if text == self._shown_text:
            return
        self._shown_text = text
        if abs(self.timeline.max - top) > 1e-9:
            self.timeline.max = round(top, 1)
        self.timeline.value = round(min(t, top), 1)


def _columns() -> dict:
    from ..live.history import History

    i = History.COLUMNS.index
    return {
        "q": [i("travel"), i("elevation"), i("pitch")],
        "Ff": i("Ff"),
        "Fb": i("Fb"),
        "gq": [i("ghost_travel"), i("ghost_elevation"), i("ghost_pitch")],
        "gu": [i("ghost_Ff"), i("ghost_Fb")],
    }


_COL = _columns()
