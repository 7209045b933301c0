"""Looking inside the fuzzy controllers and the model: the "Inside" tab.

* **Rule table**: seven text rows ``e = NB`` … ``e = PB``, each the outputs for ė = NB …
  PB (``--`` or ``none``: no rule), under a coloured grid that previews the edit as it is
  typed. "apply edited table" checks all 49 cells and hands the table to the session as
  ``ControllerConfig.rule_table``; a bad cell is refused with a notification naming row
  and column, and nothing is applied. Presets apply at once, by name ("paper" / "mvw"),
  so the Controller tab's menu still matches. Not 49 dropdowns: in headless Chromium they
  load as fast (within 0.3 s) but stand 1536 px tall (the rows: 232 px) and show no grid.
* **Membership functions** (uPlot) and the **control surface** u(e, ė) of the applied
  table: a vertex-coloured mesh in this tab's own scene, built once per change of table
  or axis, never per frame; a dot marks where the FLC works now. It has a place of its
  own: when shown (and at every preset view) it is laid out beside the rig on the screen,
  clear of the rig's whole range of motion, and the camera frames both
  (``app.framing.surface_layout``).
* **Equations** (``equations``).

Threads: GUI callbacks only validate and call ``StudentInputs.set_controller``, never
step physics. The lab's loop thread refreshes the panel twice a second (the tab's
``View.push_inside``); it only *reads* the session (an inputs snapshot, the rig's state
replaced whole by the loop). A panel drops out when its tab closes.
"""

from __future__ import annotations

import dataclasses
import html
import threading

import numpy as np
import trimesh
import viser.transforms as vtf
import viser.uplot as up

from ..scene import framing

from uotcs_core.control import ControllerConfig, gain_specs
from uotcs_core.control.flc import rule_base
from uotcs_core.control.fuzzy import (
    ELEVATION_CENTERS,
    MACVICAR_WHELAN,
    PAPER_TABLE,
    PITCH_CENTERS,
    SET_NAMES,
    RuleBase,
    membership,
    output_membership,
)

from .. import viser_compat
from ..live.limits import RefusedChange
from ..live.session import Session
from .common import guarded
from .equations import EquationsPanel

__all__ = [
    "InsidePanel",
    "PRESETS",
    "CENTERS",
    "parse_rows",
    "row_text",
    "resolve_table",
    "surface_mesh",
    "SURFACE_N",
    "SURFACE_SIZE",
    "SURFACE_HALF_EXTENTS",
]

PRESETS = {"Paper table": ("paper", PAPER_TABLE), "MacVicar-Whelan": ("mvw", MACVICAR_WHELAN)}
CENTERS = {"elevation": ELEVATION_CENTERS, "pitch": PITCH_CENTERS}
NO_RULE = "--"
SURFACE_N = 43  # grid points per input: 43 = 3*14 + 1 holds 0 and every set peak k/3 (the kinks)
SURFACE_SIZE = (0.22, 0.22, 0.13)  # m per unit of e, ė and u
# The box kept in sight and clear of the rig: the surface and its axis labels.
SURFACE_HALF_EXTENTS = (SURFACE_SIZE[0] * 1.25, SURFACE_SIZE[1] * 1.25, SURFACE_SIZE[2] * 1.5)
# RdBu, NB (blue) .. PB (red): cells, lines and the surface share it.
_PALETTE = np.array(
    [[33, 102, 172], [103, 169, 207], [209, 229, 240], [247, 247, 247], [253, 219, 199], [239, 138, 98], [178, 24, 43]],
    dtype=float,
)
_CELLS = tuple("#%02x%02x%02x" % tuple(int(c) for c in rgb) for rgb in _PALETTE)
_LINES = ("#2166ac", "#4393c3", "#92c5de", "#555555", "#f4a582", "#d6604d", "#b2182b")


def row_text(row) -> str:
    """One table row as the text of its edit field, e.g. ``"ZR NS NS ZR PS PM PM"``."""
    return " ".join(NO_RULE if int(o) < 0 else SET_NAMES[int(o)] for o in row)


def _tokens(text: str) -> list[str]:
    return str(text).replace(",", " ").replace(";", " ").split()  # commas allowed: "NB, NM, …"


def _cell(token: str) -> int | None:
    """Output index of one typed cell, -1 for no rule, None if not a set name."""
    t = token.upper()
    if t in ("--", "-", "NONE"):
        return -1
    return SET_NAMES.index(t) if t in SET_NAMES else None


def parse_rows(texts) -> np.ndarray:
    """The 7x7 table typed in the seven row fields (rows e NB..PB, columns ė NB..PB).

    Raises
    ------
    RefusedChange
        Naming the first bad row and column, or if the table holds no rule at all.
    """
    texts = list(texts)
    if len(texts) != 7:
        raise RefusedChange(f"the rule table needs 7 rows (e = NB … PB), got {len(texts)}")
    table = np.empty((7, 7), dtype=np.int64)
    for i, text in enumerate(texts):
        tokens = _tokens(text)
        if len(tokens) != 7:
            raise RefusedChange(
                f"row e = {SET_NAMES[i]} has {len(tokens)} entries; it needs 7, "
                f"one per ė = NB … PB (use {NO_RULE} for no rule)"
            )
        for j, token in enumerate(tokens):
            o = _cell(token)
            if o is None:
                raise RefusedChange(
                    f"row e = {SET_NAMES[i]}, column ė = {SET_NAMES[j]}: {token!r} is not a "
                    f"set; use {' '.join(SET_NAMES)} or {NO_RULE} for no rule"
                )
            table[i, j] = o
    if (table < 0).all():
        raise RefusedChange("the table has no rule at all; the controller would do nothing")
    return table


def resolve_table(rule_table) -> np.ndarray:
    """The 7x7 array of a ``ControllerConfig.rule_table`` ("mvw", "paper" or a table)."""
    if isinstance(rule_table, str):
        return np.array(rule_base("elevation", rule_table).table)  # the core names the valid ones
    return np.array(RuleBase(rule_table, ELEVATION_CENTERS).table)


def _table_name(table: np.ndarray) -> str:
    """The preset's label, or how far the table is from the nearer preset."""
    diffs = {label: int((table != preset).sum()) for label, (_, preset) in PRESETS.items()}
    near = min(diffs, key=diffs.get)
    n = diffs[near]
    return near if n == 0 else f"custom ({n} cell{'s differ' if n > 1 else ' differs'} from {near})"


def grid_html(texts, applied: np.ndarray) -> str:
    """The typed table as a coloured grid (lab.css ``lab-rules``); cells that differ
    from ``applied`` are outlined, cells that are not a set are shown in red."""
    head = "".join(f"<th>{s}</th>" for s in SET_NAMES)
    rows = []
    for i, text in enumerate(texts):
        tokens = (_tokens(text) + [""] * 7)[:7]
        cells = []
        for j, token in enumerate(tokens):
            o = _cell(token) if token else None
            if o is None:
                label, cls = html.escape((token or "?") + "?"), ["lab-bad"]
            elif o < 0:
                label, cls = "–", ["lab-no-rule"]
            else:
                label, cls = SET_NAMES[o], [f"lab-set-{o}"]  # coloured as _CELLS[o]
            if o is None or o != applied[i, j]:
                cls.append("lab-outlined")
            cells.append(f"<td class='{' '.join(cls)}'>{label}</td>")
        rows.append(f"<tr><th class='lab-row'>{SET_NAMES[i]}</th>{''.join(cells)}</tr>")
    return f"<table class='lab-rules'><tr><th class='lab-corner'>e \\ ė</th>{head}</tr>{''.join(rows)}</table>"


def membership_legend() -> str:
    """One swatch per set, in the membership charts' line colours (lab.css ``lab-line-k``
    is ``_LINES[k]``)."""
    items = " ".join(f"<span class='lab-line-{k}'>■</span> {n}" for k, n in enumerate(SET_NAMES))
    return f"<div class='lab-legend'>{items}</div>"


def surface_mesh(rulebase: RuleBase, n: int = SURFACE_N) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (e, ė, u), faces and RGBA colours of u(e, ė) on an n x n grid.

    Vertex ``i * n + j`` is (e_i, ė_j, u(e_i, ė_j)), normalised; these n² face up, and a
    copy faces down (a GLB from trimesh has no double-sided material).
    """
    e = np.linspace(-1.0, 1.0, n)
    E, DE = np.meshgrid(e, e, indexing="ij")
    U = rulebase.evaluate(E, DE)
    top = np.column_stack([E.ravel(), DE.ravel(), U.ravel()])
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    quads = np.column_stack([a, a + n, a + n + 1, a + 1])  # counter-clockwise seen from +u
    up_faces = np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    faces = np.vstack([up_faces, up_faces[:, ::-1] + n * n])
    colors = np.tile(_colormap(U.ravel()), (2, 1))
    return np.vstack([top, top]), faces, colors


def _colormap(u: np.ndarray) -> np.ndarray:
    """RdBu, u = -1 blue to +1 red (RGBA uint8), stretched by a square root: most of a
    surface lies within |u| < 0.5, where the plain map is too pale under the lights."""
    u = np.clip(u, -1.0, 1.0)
    x = (np.sign(u) * np.sqrt(np.abs(u)) + 1.0) * 3.0
    k = np.minimum(x.astype(int), 5)
    f = (x - k)[:, None]
    rgb = _PALETTE[k] * (1.0 - f) + _PALETTE[k + 1] * f
    return np.column_stack([rgb, np.full(len(u), 255.0)]).astype(np.uint8)


def _uplot(gui, title: str, x: np.ndarray, mu: np.ndarray):
    """A chart of the seven sets' degrees ``mu`` (shape (len(x), 7)) against ``x``."""
    series = (up.Series(label="value"),) + tuple(
        up.Series(label=name, stroke=color, width=2.0) for name, color in zip(SET_NAMES, _LINES)
    )
    scales = {"x": up.Scale(time=False, auto=True), "y": up.Scale(auto=False, range=(0.0, 1.1))}
    return gui.add_uplot((x,) + tuple(mu.T), series, title=title, aspect=2.4, scales=scales, legend={"show": False})


class InsidePanel:
    """The "Inside" tab of one session: rule table, membership functions, surface, equations.

    Parameters
    ----------
    gui : viser.GuiApi
        The tab's ``client.gui``, inside the tab group's "Inside" tab.
    session : Session
        Whose rule table is edited and whose state the equations and the dot show.
    view : SessionView
        Gives the client (notifications, its own scene and camera).
    """

    def __init__(self, gui, session: Session, view):
        self.session, self.client, self.view = session, view.client, view
        self._lock = threading.RLock()
        self._placement = None  # (centre, wxyz) of the surface's frame, set by place_surface
        self.closed = False
        self._source = self._cfg().rule_table
        self.applied = resolve_table(self._source)  # what the session uses now
        self.surface_vertices: np.ndarray | None = None  # the shown surface's (e, ė, u) grid
        self._rb: RuleBase | None = None  # and its rule base
        self._surface_key, self._nodes, self._marker = None, [], None
        with gui.add_folder("fuzzy rule table"):
            self.grid = gui.add_html(grid_html([row_text(r) for r in self.applied], self.applied))
            self.rows = []
            for i, name in enumerate(SET_NAMES):
                h = gui.add_text(
                    f"e = {name}",
                    row_text(self.applied[i]),
                    hint=f"Outputs u for ė = NB … PB when e is {name}; {NO_RULE} = no rule",
                )
                h.on_update(self._typed)
                self.rows.append(h)
            self.apply = gui.add_button("apply edited table", hint="Checks all 49 cells, then the FLCs use them")
            self.apply.on_click(guarded(self.client, self.apply_rows))
            self.presets = gui.add_button_group("load and apply", tuple(PRESETS))
            self.presets.on_click(lambda ev: guarded(self.client, lambda: self.load_preset(ev.target.value))(ev))
            self.status = gui.add_markdown("")
        with gui.add_folder("membership functions", expand_by_default=False):
            x = np.union1d(np.linspace(-1.0, 1.0, 121), PITCH_CENTERS)  # every corner exactly
            gui.add_html(membership_legend())
            self.charts = {"input": _uplot(gui, "inputs e, ė (normalised)", x, membership(x))}
            for axis, centers in CENTERS.items():
                self.charts[axis] = _uplot(gui, f"outputs, {axis}", x, output_membership(x, centers))
        with gui.add_folder("control surface u(e, ė)"):
            self.show = gui.add_checkbox(
                "show the surface in 3D", False, hint="Beside the rig, never over it: e and ė across, u up (normalised)"
            )
            self.show.on_update(guarded(self.client, self.update_surface))
            self.axis = gui.add_dropdown("surface of the", tuple(CENTERS), initial_value="elevation")
            self.axis.on_update(guarded(self.client, self.update_surface))
            self.look = gui.add_button("look at the surface")
            self.look.on_click(guarded(self.client, self.look_at_surface))
            gui.add_markdown(
                "Blue: u < 0, red: u > 0. The dot is the controller's normalised "
                "(ke·e, kde·ė) now, on the applied table."
            )
        with gui.add_folder("equations"):
            self.equations = EquationsPanel(gui, session)
        self._set_status()

    def _cfg(self) -> ControllerConfig:
        return self.session.inputs.snapshot().config or ControllerConfig(elevation="manual", pitch="manual")

    # ------------------------------------------------------------------ rule table
    def texts(self) -> list[str]:
        """What the seven row fields hold now."""
        return [h.value for h in self.rows]

    def cells(self) -> np.ndarray:
        """The table typed in the 49 cells now (refused if a cell is not a set)."""
        return parse_rows(self.texts())

    def _typed(self, event) -> None:
        if event.client is not None:  # the panel's own rewrites redraw the grid themselves
            with self._lock:
                self.grid.content = grid_html(self.texts(), self.applied)

    def _show_rows(self, table: np.ndarray) -> None:
        with self._lock:
            for h, row in zip(self.rows, table):
                h.value = row_text(row)
            self.grid.content = grid_html(self.texts(), self.applied)

    def apply_rows(self) -> None:
        """Check the typed table and make it the session's; a bad cell changes nothing."""
        table = self.cells()  # raises RefusedChange naming the row and column
        for label, (name, preset) in PRESETS.items():
            if np.array_equal(table, preset):  # by name: the Controller tab's menu knows it
                return self._apply(name)
        self._apply(tuple(tuple(int(o) for o in row) for row in table))

    def load_preset(self, label: str) -> None:
        """Put a preset into the 49 cells and apply it."""
        if label not in PRESETS:
            raise RefusedChange(f"unknown preset {label!r}; valid: {', '.join(PRESETS)}")
        name, table = PRESETS[label]
        # One lock hold: another click's apply must not land between this apply and its rows
        # (the cells then showed one table while the session used the other).
        with self._lock:
            self._apply(name)  # first: if it is refused, the cells keep what they had
            self._show_rows(table)

    def _apply(self, rule_table) -> None:
        with self._lock:
            self.session.inputs.set_controller(dataclasses.replace(self._cfg(), rule_table=rule_table))
            self.applied = resolve_table(rule_table)
            self.grid.content = grid_html(self.texts(), self.applied)
            self._set_status()
            self.update_surface()

    def _set_status(self) -> None:
        users = [a for a in ("elevation", "pitch", "travel") if getattr(self._cfg(), a) == "flc"]
        where = (
            f"used by the FLC on {', '.join(users)}"
            if users
            else "**not in use**: no axis runs FLC now (Controller tab); it takes effect when one does"
        )
        text = f"Applied: **{_table_name(self.applied)}**, {where}."
        if text != self.status.content:  # viser re-parses markdown on every assignment
            self.status.content = text

    # ------------------------------------------------------------------ surface
    def update_surface(self) -> None:
        """Show, rebuild or hide the surface; builds only when the table or the axis changed."""
        with self._lock:
            if not self.show.value:
                self._remove_surface()
                return
            key = (self.axis.value, self.applied.tobytes())
            if key == self._surface_key:
                return
            first = self._surface_key is None  # newly shown (not a rebuild): lay it out
            self._remove_surface()
            scene = self.client.scene
            self._rb = RuleBase(self.applied, CENTERS[self.axis.value])
            verts, faces, colors = surface_mesh(self._rb)
            self.surface_vertices = verts[: SURFACE_N * SURFACE_N]
            mesh = trimesh.Trimesh(verts, faces, vertex_colors=colors, process=False)
            sx, sy, sz = SURFACE_SIZE
            centre, wxyz = self._placement or ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0))
            root = scene.add_frame("/inside_surface", show_axes=False, position=centre, wxyz=wxyz)
            self._nodes = [
                root,
                scene.add_mesh_trimesh(
                    "/inside_surface/mesh", mesh, scale=SURFACE_SIZE, cast_shadow=False, receive_shadow=False
                ),
            ]
            # The u = 0 square and a u axis at a corner (at the centre it would hide the dot).
            c = [(-sx, -sy), (sx, -sy), (sx, sy), (-sx, sy)]
            lines = [[[*c[k], 0.0], [*c[(k + 1) % 4], 0.0]] for k in range(4)]
            lines.append([[-sx, -sy, -sz], [-sx, -sy, sz]])
            self._nodes.append(
                scene.add_line_segments(
                    "/inside_surface/axes", np.array(lines), (60, 60, 60), thickness=2.0, thickness_units="screen"
                )
            )
            title = f"u(e, ė), {self.axis.value} FLC"  # short: the panel names the table
            for name, text, pos in (
                ("e", "e →", (sx * 1.15, -sy, 0)),
                ("de", "ė →", (sx, sy * 1.15, 0)),
                ("u", "u = +1", (-sx, -sy, sz)),
                ("u0", "−1", (-sx, -sy, -sz)),
                ("title", title, (0, sy, sz * 1.4)),
            ):
                self._nodes.append(scene.add_label(f"/inside_surface/{name}", text, position=pos))
            self._marker = scene.add_icosphere("/inside_surface/now", radius=0.01, color=(20, 20, 20))
            self._nodes.append(self._marker)
            self._surface_key = key
            self._move_marker()
            if first:
                self.view.frame_surface()  # beside the rig, both in sight

    def _remove_surface(self) -> None:
        for node in reversed(self._nodes):
            node.remove()
        self._nodes, self._marker, self._surface_key, self.surface_vertices = [], None, None, None

    def _move_marker(self) -> None:
        """Put the dot at the controller's normalised inputs now (hidden if that axis has no FLC)."""
        if self._marker is None:
            return
        axis, cfg = self.axis.value, self._cfg()
        i = 1 if axis == "elevation" else 2
        if getattr(cfg, axis) != "flc" or (axis == "pitch" and cfg.travel != "off"):
            self._marker.visible = False  # pitch's setpoint comes from the travel loop then
            return
        gains = {k: cfg.gains.get(axis, {}).get(k, spec.default) for k, spec in gain_specs("flc", axis).items()}
        x = np.array(self.session.run.main.x, dtype=float)
        e = float(np.clip(gains["ke"] * (self.session.inputs.snapshot().ref[i] - x[i]), -1, 1))
        de = float(np.clip(gains["kde"] * -x[3 + i], -1, 1))
        sx, sy, sz = SURFACE_SIZE
        self._marker.position = (sx * e, sy * de, sz * self._rb.evaluate(e, de) + 0.005)
        self._marker.visible = True

    def surface_box(self):
        """Half-extents (m) of the surface's box if it is shown, else None."""
        return SURFACE_HALF_EXTENTS if self._surface_key is not None else None

    def surface_corners(self) -> np.ndarray | None:
        """World corners of the surface's box as placed now (None if hidden)."""
        if self._surface_key is None or self._placement is None:
            return None
        centre, wxyz = self._placement
        hx, hy, hz = SURFACE_HALF_EXTENTS
        box = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
        return box @ vtf.SO3(np.asarray(wxyz)).as_matrix().T + np.asarray(centre)

    def place_surface(self, centre, axes) -> None:
        """Put the surface's frame at ``centre`` (m, world) with ``axes`` (3x3, columns e, ė, u)."""
        wxyz = tuple(float(v) for v in vtf.SO3.from_matrix(np.asarray(axes)).wxyz)
        with self._lock:
            self._placement = (tuple(float(v) for v in centre), wxyz)
            if self._nodes:
                self._nodes[0].position, self._nodes[0].wxyz = self._placement

    def look_at_surface(self) -> None:
        """Turn this tab's camera to the surface: the same direction of sight, framed on it."""
        corners = self.surface_corners()
        if corners is None:
            raise RefusedChange("the surface is not shown; tick 'show the surface in 3D' first")
        cam = self.client.camera
        fov, aspect = self.view.lens()
        pose = framing.fit(corners, np.subtract(cam.look_at, cam.position), cam.up_direction, fov, aspect)
        self.view.set_camera(pose)

    # ------------------------------------------------------------------ loop thread
    def refresh(self) -> None:
        """Follow table changes made elsewhere (Controller tab, a lesson), move the dot and
        refresh the equations. Reads the session only."""
        with self._lock:
            source = self._cfg().rule_table
            if source is not self._source:  # a new config object: resolve (and compare) only then
                self._source, table = source, resolve_table(source)
                if not np.array_equal(table, self.applied):
                    self.applied = table
                    self._show_rows(table)
                    self.update_surface()
            self._set_status()
            self._move_marker()
        self.equations.refresh()

    def tick(self) -> bool:
        """One refresh (the loop's ``View.push_inside``); False once the tab has gone (or
        after close())."""
        # None ("unknown", see viser_compat): the panel goes with its session's view.
        self.closed = self.closed or viser_compat.client_is_connected(self.client) is False
        if self.closed:
            return False
        try:
            self.refresh()
        except Exception:  # a bug here must not pass silently, nor stop the other tabs
            self.session.log.exception("the Inside tab's refresh failed")
        return True

    def close(self) -> None:
        """Stop refreshing this panel (its widgets go with the tab)."""
        self.closed = True
