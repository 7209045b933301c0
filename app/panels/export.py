"""Downloads: the session's recorded run as CSV, and a PNG of the current 3D view.

The CSV starts with one comment line recording the rig the run was flown on (its parameters,
bench, friction, thrust limit: ``uotcs_core.experiments.identify_rig.rig_header``), which
``uotcs identify`` reads; the columns follow, as ``uotcs run`` writes them.

The PNG is the view as the student sees it: the page's own camera, at the canvas's size
on screen in device pixels (its CSS size times ``devicePixelRatio``, as the page reports
it: :func:`canvas_size`). viser's camera message gives only the canvas's drawing buffer,
which viser's adaptive resolution shrinks to 75 % on a slow GPU (a 373x504 PNG of a
498x672 canvas, issue 24); a render at the on-screen size draws at the page's own
resolution and scales up as the screen does. The page's answer is checked before
anything decodes it (``app.png_check``: the size asked, bytes and pixels; issue 29) and
its bytes are the download: the lab decodes and encodes no picture.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from uotcs_core.experiments.identify_rig import rig_header
from uotcs_core.model.bench import PLANTS
from uotcs_core.signals import AXES, CSV_COLUMNS, STATE_NAMES
from uotcs_core.simulation import Trajectory, csv_text

from .. import viser_compat
from ..live.history import HISTORY_SECONDS, History
from ..server.isolation import start_long
from ..notify import NOT_APPLIED, notify
from ..server.png_check import PictureRefused, png_problem
from ..live.session import Session
from .common import guarded

__all__ = ["build_export_panel", "csv_bytes", "rig_line", "GHOST_COLUMNS"]

# The ghost's CSV columns and the history columns they come from (angles in degrees).
_GHOST = {
    "ghost_travel_deg": "ghost_travel",
    "ghost_elevation_deg": "ghost_elevation",
    "ghost_pitch_deg": "ghost_pitch",
    "ghost_Ff_N": "ghost_Ff",
    "ghost_Fb_N": "ghost_Fb",
}
GHOST_COLUMNS = tuple(_GHOST)
RENDER_TIMEOUT_S = 10.0  # a browser renders the view in well under a second; a tab that never answers is let go
MAX_PNG = (2560, 1440)  # px: a larger canvas is rendered scaled down, its shape kept
MAX_PIXELS = MAX_PNG[0] * MAX_PNG[1]  # the most a picture the lab asks for can hold (app.png_check)
CANVAS_TIMEOUT_S = 2.0  # the page reports its canvas at once; without an answer the camera message's size is used
_CANVAS_KEY = "uotcs-lab.canvas"
# The page writes its canvas's on-screen size where client.local_storage reads it: viser
# 1.1.1's client keeps the server's keys under "viser-user:" (MessageHandler.tsx). Run
# only where viser_compat's internals check passes, i.e. on that client.
_CANVAS_JS = (
    """(() => {
  const canvas = document.querySelector("canvas[data-engine]");
  const box = canvas ? canvas.getBoundingClientRect() : null;
  try {
    window.localStorage.setItem("viser-user:%s",
      JSON.stringify(box ? [box.width, box.height, window.devicePixelRatio] : null));
  } catch (e) {}
})();"""
    % _CANVAS_KEY
)


def trajectory(rows: np.ndarray) -> Trajectory:
    """The main rig's part of history ``rows`` (``History.COLUMNS``) as the core's record."""
    c = {name: rows[:, i] for i, name in enumerate(History.COLUMNS)}

    def stack(*names: str) -> np.ndarray:
        return np.column_stack([c[n] for n in names]) if rows.size else np.empty((0, len(names)))

    return Trajectory(
        c["t"], stack(*STATE_NAMES), stack("Ff", "Fb"), stack("Ff_cmd", "Fb_cmd"), stack(*(f"{a}_ref" for a in AXES))
    )


def rig_line(values) -> str:
    """The CSV's header line: the rig of a session's inputs (``StudentInputs.snapshot()``) --
    what its plant flies (the model applied), the bench preset, the friction it flies with
    (the sliders' plus the bench's), the thrust limit (none with saturation off), the noise."""
    plant = PLANTS[values.plant]
    sat = values.saturation
    return rig_header(
        values.params,
        plant,
        friction=np.add(values.friction, plant.friction),
        f_max=sat.f_max if sat.enabled else None,
        noise_deg=math.degrees(values.noise_rad),
        source="uotcs-lab",
    )


def csv_bytes(rows: np.ndarray, rig: str = "") -> bytes:
    """The run as CSV: ``rig`` (a ``rig_line``) first, then ``CSV_COLUMNS`` (as ``uotcs run``
    writes them) and the ghost's columns if compare mode was on at any time during the run
    (empty where it was off)."""
    cols = trajectory(rows).columns()
    names = CSV_COLUMNS
    ghost = rows[:, History.COLUMNS.index("ghost_elevation")]
    if np.any(np.isfinite(ghost)):
        for name, column in _GHOST.items():
            values = rows[:, History.COLUMNS.index(column)]
            cols[name] = values if name.endswith("_N") else np.degrees(values)
        names = CSV_COLUMNS + GHOST_COLUMNS
    return (rig + csv_text(cols, names)).encode()


def canvas_size(client, timeout: float = CANVAS_TIMEOUT_S) -> tuple[int, int] | None:
    """(width, height) of the page's 3D canvas on screen in device pixels (CSS size times
    ``devicePixelRatio``), as the page reports it; None when it does not say (viser's
    internals not usable, no answer in ``timeout`` s, or an answer that is no canvas)."""
    if not viser_compat._run_in_page(client, _CANVAS_JS, "report the 3D canvas's size"):
        return None
    try:
        reply = client.local_storage.get_item(_CANVAS_KEY, timeout=timeout)
        width, height, dpr = json.loads(reply)
        w, h, dpr = float(width), float(height), float(dpr)
    except (TimeoutError, RuntimeError, TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in (w, h, dpr)) or not (0 < dpr <= 16 and 0 <= w <= 16384 and 0 <= h <= 16384):
        return None
    return round(w * dpr), round(h * dpr)


def png_size(width: float, height: float, most=MAX_PNG) -> tuple[int, int]:
    """``width`` x ``height`` scaled down (never up) to fit ``most``, its shape kept."""
    scale = min(1.0, most[0] / width, most[1] / height) if width > 0 and height > 0 else 1.0
    return max(1, round(width * scale)), max(1, round(height * scale))


def build_export_panel(gui, session: Session) -> dict:
    client = session.client
    csv = gui.add_button(
        "download run as CSV",
        icon=None,
        hint=f"Angles in degrees, thrust in N; every 50 Hz sample of the last {HISTORY_SECONDS / 60:g} min of the run",
    )
    png = gui.add_button("download PNG of the view")

    def send_csv() -> None:
        rig = rig_line(session.inputs.snapshot())  # the rig at the download (a change mid-run is not recorded)
        rows = session.inputs.request_snapshot().wait()
        stamp = time.strftime("%Y%m%d-%H%M%S")
        client.send_file_download(f"uotcs_run_{stamp}.csv", csv_bytes(rows, rig), save_immediately=True)

    def render_png() -> None:
        # On the long-work pool: the wait for the browser's picture holds none of viser's
        # callback threads (32 clicks used to freeze every tab's controls for 15 s).
        size = canvas_size(client)
        if size is None:  # the page did not say: its camera message's size (the drawing buffer)
            size = (client.camera.image_width, client.camera.image_height)
        if not (size[0] >= 1 and size[1] >= 1):
            notify(
                client,
                NOT_APPLIED,
                f"the 3D view is not on screen ({size[0]:g}x{size[1]:g} px); allowed: a "
                "PNG of a view you can see -- open the panel that hides it",
            )
            return
        width, height = png_size(*size)
        try:
            # What the screen shows: the page's own camera, its canvas's shape. The answer is
            # checked before anything decodes it, and nothing does: its bytes are the download.
            data = viser_compat.get_render_png(
                client,
                width,
                height,
                timeout=RENDER_TIMEOUT_S,
                check=lambda d: png_problem(d, width, height, max_pixels=MAX_PIXELS),
            )
        except PictureRefused as exc:
            notify(client, NOT_APPLIED, f"No PNG: the browser sent {exc}")
            return
        except TimeoutError:
            notify(client, NOT_APPLIED, f"the browser did not send a picture within {RENDER_TIMEOUT_S:g} s")
            return
        except RuntimeError:  # the tab closed while it rendered: nobody to send it to
            return
        stamp = time.strftime("%Y%m%d-%H%M%S")
        client.send_file_download(f"uotcs_view_{stamp}.png", data, save_immediately=True)

    def send_png() -> None:
        if start_long(session, render_png) is None:
            notify(client, NOT_APPLIED, "the previous PNG is still being made; allowed: one at a time", seconds=4.0)

    csv.on_click(guarded(client, send_csv))
    png.on_click(guarded(client, send_png))
    return {"csv": csv, "png": png}
