"""Every use of viser's private names, in one place, behind small named functions.

The lab needs a few things viser 1.1.1 offers no public API for: a widget's uuid (to
mask the token field with CSS, to know which widget a raw GUI message aims at), the
per-tab GUI message handler (the lesson gate drops messages for locked widgets before
viser runs any callback), the share-request handler (refused, with a notice), whether a
tab is still open, and two hot helpers replaced by faster equivalents.

They are used only where :func:`internals_usable` says so: the running viser is one of
``TESTED_VERSIONS`` and every module-level internal below still exists. Anywhere else
every function here falls back to plain public viser -- slower, never broken:

* :func:`speed_up` applies nothing (and takes back what it applied before);
* :func:`install_gate` installs nothing: locked controls are then refused by the session
  (``Session`` setters raise ``ControlLocked``), which holds whatever a page sends;
* :func:`refuse_share_requests` still replaces ``server.request_share_url`` (public),
  which viser's own share handler calls; the share button is hidden by the theme;
* :func:`widget_uuid` returns None (no public uuid), :func:`is_removed` False,
  :func:`client_is_connected` None ("unknown"), :func:`client_address` None;
* :func:`keep_widget_keys_from_the_camera` installs nothing: arrow keys on a focused
  slider then also orbit the 3D camera, as in plain viser (issue 24);
  :func:`quiet_software_webgl_notice` neither: viser's software-WebGL notice stays up;
* :func:`guard_messages` and :func:`isolate_callbacks` install nothing: viser then
  decodes and casts what a page sends itself, checks no Origin, and runs callbacks on
  its shared pool (the session's setters still check every value they are given);
* :func:`get_render_png` asks viser's public ``get_render``, which decodes the tab's
  picture before anything can look at it, and checks only the decoded size.

The fallback is logged once (logger ``"uotcs_lab"``), never printed.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import functools
import importlib
import time
import weakref
from typing import Any

import viser

from .server.isolation import TabWorker
from .logs import LOG as log
from .logs import SessionLog
from .server.message_guard import GuardPolicy, TabGuard
from .notify import NOT_APPLIED, notify
from .server.origins import origin_refusal

__all__ = [
    "TESTED_VERSIONS",
    "internals_usable",
    "widget_uuid",
    "is_removed",
    "client_is_connected",
    "client_address",
    "refuse_share_requests",
    "speed_up",
    "speed_ups_active",
    "install_gate",
    "guard_messages",
    "isolate_callbacks",
    "sent_value",
    "SentEvent",
    "recording_servers",
    "connection_adopter",
    "call_on_server_loop",
    "keep_widget_keys_from_the_camera",
    "quiet_software_webgl_notice",
    "get_render_png",
    # for tests and benchmarks
    "input_widgets",
    "receive_value",
    "widget_callbacks",
    "share_tunnel_open",
    "scene_message_buffer",
    "wire_markdown",
    "wire_tabs",
]

TESTED_VERSIONS = ("1.1.1",)

# Module-level internals this file touches: (module, dotted attribute). Attributes of
# objects made at run time (a server's, a client's) are checked where they are used.
_INTERNALS = (
    ("viser._messages", "ShareUrlRequest"),
    ("viser._messages", "GuiUpdateMessage"),
    ("viser._messages", "GetRenderRequestMessage"),
    ("viser._messages", "GetRenderResponseMessage"),
    ("viser._scene_handles", "_set_pose_vector"),
    ("viser._scene_api", "cast_vector"),
    ("viser._assignable_props_api", "AssignablePropsBase._cast_value_recursive"),
    ("viser._gui_api", "GuiApi._handle_gui_updates"),
    ("viser.infra._infra", "_message_consumer"),
    ("viser.infra._infra", "WebsockServer"),
)
_checked: dict[str, str | None] = {}  # viser version -> why the internals are not usable (None: usable)
_logged: set = set()  # fallback reasons (and serve() options) already logged


def _attr(module: str, dotted: str):
    obj = importlib.import_module(module)
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def _why_not() -> str | None:
    version = getattr(viser, "__version__", "?")
    if version not in _checked:
        reason = None
        if version not in TESTED_VERSIONS:
            reason = f"viser {version} is not a tested version ({', '.join(TESTED_VERSIONS)})"
        else:
            for module, dotted in _INTERNALS:
                try:
                    _attr(module, dotted)
                except (ImportError, AttributeError):
                    reason = f"viser {version} has no {module}.{dotted}"
                    break
        _checked[version] = reason
    return _checked[version]


def _fallback(reason: str) -> None:
    """Log a fallback the first time it happens for this reason."""
    if reason not in _logged:
        _logged.add(reason)
        log.warning(
            "%s: running on public viser only -- no speed-ups, locked controls refused by the "
            "session (no message gate), share requests refused without a notice, the token field "
            "unmasked, keys on a focused widget move the 3D camera too",
            reason,
        )


def internals_usable() -> bool:
    """The one check: may this viser's internals be used? (Logs the first "no".)"""
    reason = _why_not()
    if reason is not None:
        _fallback(reason)
    return reason is None


# ------------------------------------------------------------------ widgets and tabs
def widget_uuid(handle) -> str | None:
    """The uuid viser gives ``handle`` in its messages, or None where it cannot be known."""
    if not internals_usable():
        return None
    impl = getattr(handle, "_impl", None)
    uuid = getattr(impl, "uuid", None)
    return uuid if isinstance(uuid, str) else None


def is_removed(handle) -> bool:
    """Whether ``handle`` was removed (False where it cannot be known)."""
    if not internals_usable():
        return False
    return bool(getattr(getattr(handle, "_impl", None), "removed", False))


def client_is_connected(client) -> bool | None:
    """Whether ``client``'s tab is still open; None where it cannot be known.

    A tab registers before its panels are built, so "not in the server's clients" means
    it closed. viser 1.1.1 gives a client no public way to reach its server.
    """
    if not internals_usable():
        return None
    server = getattr(client, "_viser_server", None)
    if server is None:
        return None
    return client.client_id in server.get_clients()


# ------------------------------------------------------------------ share requests
def _no_share(*_args, **_kwargs):
    log.warning("a share URL was requested and refused (sharing is disabled)")
    return None


def refuse_share_requests(server) -> bool:
    """Refuse every share request (a public tunnel through share.viser.studio).

    Public part, on any version: ``server.request_share_url`` is replaced by a refusal
    (viser 1.1.1's ShareUrlRequest handler looks it up at call time). Where the
    internals may be used, viser's handler is also replaced by one that tells the tab
    why. Returns whether the notice is in place.
    """
    server.request_share_url = _no_share
    if not internals_usable():
        return False
    from viser import _messages

    ws = getattr(server, "_websock_server", None)
    if ws is None or not hasattr(ws, "unregister_handler"):
        _fallback(f"viser {viser.__version__}: a server without _websock_server")
        return False
    try:
        ws.unregister_handler(_messages.ShareUrlRequest)
    except (AssertionError, KeyError, ValueError):
        pass  # nothing registered: nothing to take away

    def refuse(client_id, _msg) -> None:
        notify(
            server.get_clients().get(client_id),
            "Sharing is disabled",
            "This lab has no login, so public share links are turned off.",
            seconds=6.0,
        )

    ws.register_handler(_messages.ShareUrlRequest, refuse)
    return True


# ------------------------------------------------------------------ speed-ups
_originals: dict[str, object] = {}


def speed_ups_active() -> bool:
    return bool(_originals)


def speed_up() -> bool:
    """Replace two hot helpers of viser 1.1.1 by equivalents that do the same, faster.

    Measured with 30 tabs: the loop thread and viser's event loop share one GIL, and
    two checks in viser's setters took a third of it:

    * every ``handle.wxyz = ...`` / ``handle.position = ...`` first tests whether the
      value changed with ``np.allclose`` on 3-4 numbers (~30 us each, 6 nodes x 30 tabs
      x 30 Hz); the replacement makes the same test (same tolerances) on plain floats;
    * every property assignment casts by comparing its type hint with freshly built
      ``npt.NDArray[...]`` aliases (~10 us per array of a uPlot data tuple); the
      replacement compares with aliases built once.

    Returns whether they are in place. On any other viser they are off (and taken back
    if an earlier call applied them).
    """
    if not internals_usable():
        _undo_speed_ups()
        return False
    if _originals:
        return True
    import numpy as np
    import numpy.typing as npt
    import viser._assignable_props_api as props_api
    import viser._scene_handles as handles
    from viser._scene_api import cast_vector

    def _set_pose_vector(current, value, length, queue, make_message) -> None:
        value_cast = cast_vector(value, length)
        # np.allclose(a, b): |a - b| <= atol + rtol * |b| elementwise, atol=1e-8, rtol=1e-5.
        if all(abs(a - b) <= 1e-8 + 1e-5 * abs(b) for a, b in zip(value_cast, current.tolist())):
            return
        current[:] = value_cast
        queue(make_message(value_cast))

    casts = {
        npt.NDArray[np.float16]: np.float16,
        npt.NDArray[np.float32]: np.float32,
        npt.NDArray[np.float64]: np.float64,
    }
    uint8 = npt.NDArray[np.uint8]
    original = props_api.AssignablePropsBase._cast_value_recursive

    def _cast_value_recursive(self, hint, value, prop_name):
        try:
            dtype = casts.get(hint)
        except TypeError:  # an unhashable hint is no array hint
            dtype = None
        if dtype is not None:
            return np.asarray(value).astype(dtype)
        if hint == uint8 and "color" in prop_name:
            return original(self, hint, value, prop_name)
        if isinstance(value, np.ndarray):
            return value
        args = getattr(hint, "__args__", None)
        if (
            isinstance(value, tuple)
            and getattr(hint, "__origin__", None) is tuple
            and args is not None
            and len(args) == 2
            and args[1] is ...
        ):
            return tuple(_cast_value_recursive(self, args[0], item, prop_name) for item in value)
        return value

    _originals["pose"] = handles._set_pose_vector
    _originals["cast"] = original
    handles._set_pose_vector = _set_pose_vector
    props_api.AssignablePropsBase._cast_value_recursive = _cast_value_recursive
    return True


def _undo_speed_ups() -> None:
    if not _originals:
        return
    import viser._assignable_props_api as props_api
    import viser._scene_handles as handles

    handles._set_pose_vector = _originals.pop("pose")
    props_api.AssignablePropsBase._cast_value_recursive = _originals.pop("cast")


# ------------------------------------------------------------------ the lesson gate
def install_gate(client, refusal) -> bool:
    """Drop GUI messages for refused widgets before viser dispatches them.

    ``refusal(uuid, value)`` returns None to let the message through, or the text of
    the notification to show instead. viser 1.1.1 registers ``GuiApi._handle_gui_updates``
    on each tab's connection; the gate takes its place and calls it for every other
    message. Returns False where it cannot be installed: the session's own locks are
    then the guard (they refuse every locked change; the gate adds the widgets that
    change no session state, such as the DH-frames toggle).
    """
    if not internals_usable():
        return False
    from viser import _messages

    conn = getattr(client, "_websock_connection", None)
    original = getattr(client.gui, "_handle_gui_updates", None)
    handlers = getattr(conn, "_incoming_handlers", {}).get(_messages.GuiUpdateMessage, [])
    inputs = getattr(client.gui, "_gui_input_handle_from_uuid", None)
    if original is None or original not in handlers or not isinstance(inputs, dict):
        _fallback(f"viser {viser.__version__}: a tab's GUI message handler is not where 1.1.1 has it")
        return False

    async def gated(client_id, message) -> None:
        text = refusal(message.uuid, message.updates.get("value"))
        if text is None:
            await original(client_id, message)
            return
        notify(client, NOT_APPLIED, text, seconds=6.0)
        # A page that changed the widget anyway shows the value that holds again.
        # (Buttons, upload buttons and button groups hold no value to show.)
        impl = getattr(inputs.get(message.uuid), "_impl", None)
        if impl is not None and not impl.is_button:
            conn.queue_message(_messages.GuiUpdateMessage(message.uuid, {"value": impl.value}))

    conn.unregister_handler(_messages.GuiUpdateMessage, original)
    conn.register_handler(_messages.GuiUpdateMessage, gated)
    return True


# ------------------------------------------------------------------ the message door
# viser 1.1.1 reads each websocket in infra._infra._message_consumer (looked up when a
# connection starts): recv, decode, dispatch. The lab's consumer hands every raw frame
# of a guarded connection to its TabGuard first (app.message_guard); connections of
# other servers in the process keep viser's own.
_guards: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()  # websockets connection -> TabGuard
_viser_consumer = None


async def _guarded_consumer(websocket, handle_message, message_class) -> None:
    guard = _guards.get(websocket)
    if guard is None:
        return await _viser_consumer(websocket, handle_message, message_class)
    while True:
        raw = await websocket.recv()
        verdict = guard.admit(raw)
        if verdict is None:
            continue
        kind, updates = verdict
        try:
            message = message_class.deserialize(raw)
        except Exception as exc:  # fields of the wrong name or number: refused, never a traceback
            guard.unreadable(kind, exc)
            continue
        if updates is not None:
            message.updates = updates  # the checked value, in the widget's type
        handle_message(message)


def _owned_widget(server, client_id: int, uuid: str):
    client = server._connected_clients.get(client_id)
    handle = None if client is None else client.gui._gui_input_handle_from_uuid.get(uuid)
    if handle is None or handle._impl.removed:
        return None
    return handle


def guard_messages(server, policy: GuardPolicy | None = None) -> bool:
    """Put a :class:`~app.message_guard.TabGuard` in front of every websocket of
    ``server`` and refuse websockets from foreign origins (``app.origins``).

    Returns False (nothing installed) where the internals may not be used.
    """
    global _viser_consumer
    if not internals_usable():
        return False
    import viser.infra._infra as infra
    from viser import _messages

    policy = policy or GuardPolicy()
    ws = getattr(server, "_websock_server", None)
    if ws is None or not isinstance(getattr(ws, "_client_connect_cb", None), list):
        _fallback(f"viser {viser.__version__}: a server without the 1.1.1 websocket internals")
        return False
    if _viser_consumer is None:
        _viser_consumer = infra._message_consumer
        infra._message_consumer = _guarded_consumer

    async def admit_connection(conn) -> None:
        live = ws._live_connections.get(conn.client_id)
        if live is None:
            return
        headers = live.request.headers if live.request is not None else {}
        refusal = origin_refusal(headers.get("Origin"), headers.get("Host"), policy.allowed_origins)
        if refusal is not None:
            if policy.origin_log.ready() is not None:  # one line a minute, however many tries
                log.warning("refused a websocket: %s", refusal)
            await live.close(1008, "origin not allowed")
            return
        cid = conn.client_id

        def resync(uuid: str) -> None:
            handle = _owned_widget(server, cid, uuid)
            if handle is not None and not handle._impl.is_button:
                conn.queue_message(_messages.GuiUpdateMessage(uuid, {"value": handle._impl.value}))

        address = live.remote_address[0] if live.remote_address else "?"
        _guards[live] = TabGuard(
            policy,
            client=lambda: server._connected_clients.get(cid),
            find_widget=lambda uuid: _owned_widget(server, cid, uuid),
            resync=resync,
            address=address,
            log=SessionLog(log, {"session": cid}),
        )

    ws._client_connect_cb.insert(0, admit_connection)  # before viser's own: a refused tab gets nothing
    return True


def client_address(client) -> str | None:
    """The peer address of ``client``'s websocket (a proxy's, behind one); None if unknown."""
    if not internals_usable():
        return None
    server = getattr(client, "_viser_server", None)
    live = getattr(getattr(server, "_websock_server", None), "_live_connections", {}).get(client.client_id)
    address = getattr(live, "remote_address", None)
    return address[0] if address else None


# ------------------------------------------------------------------ one tab, one thread
@dataclasses.dataclass(frozen=True)
class SentEvent(viser.GuiEvent):
    """A GuiEvent that carries the value the page sent (read when the message came in)."""

    sent_value: Any = None


def sent_value(event, handle):
    """The value the student sent with ``event``; ``handle.value`` where it is not known."""
    return event.sent_value if isinstance(event, SentEvent) else handle.value


class _TabExecutor:
    """Stands in for viser's pool in one tab's GuiApi/SceneApi: every callback goes
    through the tab's TabWorker, keyed so that a newer change of the same widget
    replaces a waiting one (a button group's options are kept apart: "Play" then
    "Reset" are two requests)."""

    def __init__(self, worker: TabWorker):
        self.worker = worker

    def submit(self, fn, *args, **kwargs):
        if len(args) == 1 and not kwargs and isinstance(args[0], viser.GuiEvent):
            ev = args[0]
            target = ev.target
            value = getattr(target, "value", None)
            key = (fn, id(target), ev.client_id, value if isinstance(target, viser.GuiButtonGroupHandle) else None)
            return self.worker.submit(key, fn, SentEvent(ev.client, ev.client_id, target, value))
        return self.worker.submit(object(), functools.partial(fn, *args, **kwargs))


def isolate_callbacks(client, log_=log) -> TabWorker | None:
    """Run ``client``'s widget callbacks one at a time on viser's pool, the latest
    change per widget winning (``app.isolation.TabWorker``). Call before the tab's
    widgets exist. Returns the worker, or None where the internals may not be used."""
    if not internals_usable():
        return None
    pool = getattr(client.gui, "_thread_executor", None)
    if pool is None or not hasattr(pool, "submit"):
        _fallback(f"viser {viser.__version__}: a tab's GUI without the 1.1.1 thread pool")
        return None
    worker = TabWorker(pool, log_)
    client.gui._thread_executor = _TabExecutor(worker)
    if hasattr(client.scene, "_thread_executor"):
        client.scene._thread_executor = _TabExecutor(worker)
    return worker


# ------------------------------------------------------------------ the view's picture
def get_render_png(client, width: int, height: int, *, timeout: float, check) -> bytes:
    """The PNG of ``client``'s view that its page renders at ``width`` x ``height`` (its own
    camera), as the bytes the page sent, once ``check(data)`` (a problem in words, or
    None) has passed them: viser 1.1.1's ``ClientHandle.get_render`` decodes every answer
    with imageio on the caller's thread, before anyone can look at it, so this is its
    round trip up to the payload (the same request, flushes and waits) without the decode.

    Raises ``app.png_check.PictureRefused`` (the check's words), TimeoutError after
    ``timeout`` s, RuntimeError if the tab closed first. Where the internals may not be
    used: public ``get_render`` (decoded there), its size checked, encoded again."""
    from .server.png_check import PictureRefused

    if not internals_usable():
        import imageio.v3 as iio

        _fallback(f"viser {viser.__version__}: the view's picture decoded before it is checked")
        image = client.get_render(height, width, transport_format="png", timeout=timeout)
        if image.shape[:2] != (height, width):
            raise PictureRefused(
                f"a picture of {image.shape[1]}x{image.shape[0]} pixels; allowed: the "
                f"{width}x{height} pixels that were asked"
            )
        return iio.imwrite("<bytes>", image, extension=".png")
    import threading
    import uuid

    messages = importlib.import_module("viser._messages")
    cast_vector = importlib.import_module("viser._scene_api").cast_vector
    connection, server = client._websock_connection, client._viser_server
    render_uuid = uuid.uuid4().hex
    arrived = threading.Event()
    payload: list = []
    unregister_lock = threading.Lock()
    registered = [True]

    def unregister_once() -> bool:
        # As viser's own: the answer (event loop) and this thread's give-up race to remove
        # the handler, and removing it twice raises.
        with unregister_lock:
            if not registered[0]:
                return False
            registered[0] = False
        connection.unregister_handler(messages.GetRenderResponseMessage, got)
        return True

    def got(_client_id, message) -> None:  # on viser's event loop: keep the bytes, nothing more
        if message.render_uuid != render_uuid or not unregister_once():
            return
        payload.append(message.payload)
        arrived.set()

    if client.client_id not in server.get_clients():
        raise RuntimeError("the tab closed before the picture was asked for")
    connection.register_handler(messages.GetRenderResponseMessage, got)
    server.flush()  # scene updates made before the click go out before the request
    camera = client.camera
    connection.queue_message(
        messages.GetRenderRequestMessage(
            format="image/png",
            height=height,
            width=width,
            quality=80,
            wxyz=cast_vector(camera.wxyz, 4),
            position=cast_vector(camera.position, 3),
            fov=camera.fov,
            render_uuid=render_uuid,
        )
    )
    client.flush()
    deadline = time.monotonic() + timeout
    while not arrived.wait(0.1):
        gone = client.client_id not in server.get_clients()
        if gone or time.monotonic() > deadline:
            if unregister_once():
                if gone:
                    raise RuntimeError("the tab closed before it sent the picture")
                raise TimeoutError(f"the tab sent no picture within {timeout:g} s")
            arrived.wait()  # the answer won the race: take it
            break
    data = payload[0]
    problem = check(data)
    if problem is not None:
        raise PictureRefused(problem)
    return bytes(data)


# ------------------------------------------------------------------ scripts in the page
def _run_in_page(client, source: str, what: str) -> bool:
    """Run ``source`` in ``client``'s page through viser's private RunJavascriptMessage
    (viser has no public call for it). False where the internals may not be used."""
    if client is None or not internals_usable():
        return False
    make = getattr(importlib.import_module("viser._messages"), "RunJavascriptMessage", None)
    queue = getattr(getattr(client, "_websock_connection", None), "queue_message", None)
    if make is None or queue is None:
        _fallback(f"viser {viser.__version__}: no script message to {what}")
        return False
    queue(make(source=source))
    return True


def set_page_title(client, title: str) -> bool:
    """Name ``client``'s browser tab ``title``. Returns False, and the tab keeps its
    title, where the internals may not be used."""
    import json

    # JSON: a string literal, whatever it holds.
    return _run_in_page(client, f"document.title = {json.dumps(str(title))};", "set a tab's title")


# viser 1.1.1's client (client/src/CameraControls.tsx) moves the camera while one of its
# CAMERA_MOVEMENT_KEYS is held -- arrows orbit, W/A/S/D/Q/E fly -- listening for keydown
# on `document` (bubble phase) and skipping only text fields (INPUT, TEXTAREA, SELECT,
# contentEditable: utils/isFormElement.ts). A Mantine slider's thumb is a <div
# role=slider>, and buttons, checkboxes, tabs are not text fields either: arrow keys that
# stepped a setpoint or the replay timeline also orbited the view (issue 24: 9-25 % of
# its pixels changed, the front view lost). This listener sits on <body>, in the bubble
# phase: React (19, listening on its root <div> inside <body>, portals included) has
# already given the key to the widget -- the slider steps, Mantine's preventDefault
# holds -- and only the propagation on to `document` (the camera), <html> and `window`
# stops, for these keys alone and only when the key's target is an element of the page
# other than the 3D canvas: with nothing focused (<body>) the keys still fly the camera,
# as viser intends. A listener on `window` in the capture phase would stop the event
# before the widget saw it. Keyups pass: the camera's keyup only forgets a held key.
# Keys with Ctrl/Alt/Meta pass too (mod+K opens viser's command palette).
_WIDGET_KEYS_JS = """(() => {
  if (window.__uotcsWidgetKeys) return;
  window.__uotcsWidgetKeys = true;
  const keys = new Set(["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", "Home", "End", "PageUp",
                        "PageDown", "KeyW", "KeyA", "KeyS", "KeyD", "KeyQ", "KeyE"]);
  document.body.addEventListener("keydown", (event) => {
    if (!(keys.has(event.code) || keys.has(event.key)) || event.ctrlKey || event.metaKey || event.altKey) return;
    const target = event.target;
    if (!(target instanceof Element) || target === document.body || target === document.documentElement
        || target.tagName === "CANVAS") return;
    event.stopPropagation();
  });
})();"""


def keep_widget_keys_from_the_camera(client) -> bool:
    """Keys pressed on a focused widget of ``client``'s page (slider, button, tab,
    dropdown, ...) work the widget and no longer move the 3D camera; the camera still
    orbits by mouse and touch (see ``_WIDGET_KEYS_JS``). Returns False, and the page
    keeps viser's behaviour, where the internals may not be used."""
    return _run_in_page(client, _WIDGET_KEYS_JS, "keep widgets' keys from the camera")


# viser 1.1.1's client (client/src/BrowserWarning.tsx) shows "Software WebGL rendering
# detected" with autoClose: false whenever the renderer is SwiftShader, llvmpipe or the
# like -- on every classroom laptop without a GPU, on every page load, over the top of the
# 3D view (issue 24). The lab keeps it once per browser: the first time it stays
# ``_WEBGL_NOTE_MS`` and closes itself; after that (localStorage) it is closed as it
# appears. Found by its title; its close button is Mantine's, as a student would click.
_WEBGL_NOTE_MS = 8000
_WEBGL_NOTE_JS = (
    """(() => {
  if (window.__uotcsWebglNote) return;
  window.__uotcsWebglNote = true;
  const KEY = "uotcs-lab.software-webgl-noted", TITLE = "Software WebGL rendering detected";
  let seen = false;
  try { seen = window.localStorage.getItem(KEY) === "1"; } catch (e) {}
  const close = (note) => {
    const button = note.querySelector(".mantine-Notification-closeButton, button");
    if (button) button.click(); else note.remove();
  };
  const check = () => {
    for (const note of document.querySelectorAll(".mantine-Notification-root")) {
      if (!note.textContent.includes(TITLE) || note.__uotcsNoted) continue;
      note.__uotcsNoted = true;
      if (seen) { close(note); continue; }
      try { window.localStorage.setItem(KEY, "1"); } catch (e) {}
      setTimeout(() => close(note), %d);
    }
  };
  new MutationObserver(check).observe(document.body, {childList: true, subtree: true});
  check();
})();"""
    % _WEBGL_NOTE_MS
)


def quiet_software_webgl_notice(client) -> bool:
    """viser's "Software WebGL rendering detected" notice shows once per browser, for
    ``_WEBGL_NOTE_MS``, and never again over the view (see ``_WEBGL_NOTE_JS``). Returns
    False, and the page keeps viser's notice, where the internals may not be used."""
    return _run_in_page(client, _WEBGL_NOTE_JS, "keep the software-WebGL notice to once per browser")


# ------------------------------------------------------------------ worker processes
@contextlib.contextmanager
def recording_servers(**serve_options):
    """While inside, record every websockets ``serve`` viser starts (in a list yielded):
    :func:`connection_adopter` needs the one of a server made meanwhile. ``serve_options``
    are given to that ``serve`` over viser's own (``HttpDoor.serve_options``: the
    connection class, the handshake and ping timeouts). Outside :func:`internals_usable`
    it records and gives nothing."""
    made: list = []
    if not internals_usable():
        yield made
        return
    import inspect

    import websockets.asyncio.server as wss

    original = wss.serve
    # websockets' own class (an outer `with`'s recording is a subclass of it): the options it
    # names; what it does not name goes on to asyncio's create_server, which would refuse it.
    real = next((c for c in original.__mro__ if c.__module__ == wss.__name__), original)
    known = {name for name, p in inspect.signature(real.__init__).parameters.items() if p.kind is not p.VAR_KEYWORD}
    unknown = sorted(set(serve_options) - set(known))
    if unknown and ("serve", tuple(unknown)) not in _logged:  # an older websockets: the lab runs without them
        _logged.add(("serve", tuple(unknown)))
        log.warning(
            "websockets %s: its serve() takes no %s: no per-address connection limit, idle connections "
            "closed only after websockets' own timeouts",
            getattr(importlib.import_module("websockets"), "__version__", "?"),
            ", ".join(unknown),
        )
    given = {k: v for k, v in serve_options.items() if k in known}

    class _Recorded(original):  # viser calls websockets.asyncio.server.serve(...) by attribute
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **{**kwargs, **given})
            made.append(self)

    wss.serve = _Recorded
    try:
        yield made
    finally:
        wss.serve = original


def connection_adopter(server, recorded: list):
    """A function ``adopt(sock, on_close)`` that serves an accepted TCP connection on
    ``server`` as if its own listener had accepted it (``app.workers`` hands a worker
    the connections its parent accepts), calling ``on_close()`` once it closes; or None
    where viser's internals are not the tested ones (the lab then runs in one process)."""
    if not internals_usable() or len(recorded) != 1:
        return None
    ws = getattr(server, "_websock_server", None)
    loop = getattr(ws, "_background_event_loop", None)
    listener = getattr(getattr(recorded[0], "server", None), "server", None)  # the asyncio.Server
    factory = getattr(listener, "_protocol_factory", None)
    if loop is None or factory is None:
        _fallback(f"viser {viser.__version__}: no event loop or protocol factory to hand connections to")
        return None

    def adopt(sock, on_close) -> None:
        def make():
            protocol = factory()
            lost = protocol.connection_lost

            def connection_lost(exc) -> None:
                try:
                    lost(exc)
                finally:
                    on_close()

            protocol.connection_lost = connection_lost
            return protocol

        sock.setblocking(False)
        future = asyncio.run_coroutine_threadsafe(loop.connect_accepted_socket(make, sock), loop)

        def check(done) -> None:
            if done.cancelled() or done.exception() is not None:  # never became a connection
                sock.close()
                on_close()

        future.add_done_callback(check)

    return adopt


def call_on_server_loop(server, fn) -> bool:
    """Run ``fn()`` on ``server``'s event loop (the one that serves every connection), from
    any thread: a worker answers its parent's health beat there (``app.worker_process``),
    so a worker whose loop is stuck does not answer. False where it cannot be done (no
    such loop, or it is closed)."""
    if not internals_usable():
        return False
    loop = getattr(getattr(server, "_websock_server", None), "_background_event_loop", None)
    if loop is None:
        return False
    try:
        loop.call_soon_threadsafe(fn)
    except RuntimeError:  # the loop closed (the lab is stopping)
        return False
    return True


# ------------------------------------------------------------------ for tests and benchmarks
# The suite and the benchmarks look inside viser too: a server-side widget by its label, a
# change as viser takes it in, what a raw websocket tab reads from viser's wire messages
# (whose markdown and tab-group props have private names). They ask here, so that this
# file stays the one home of viser's private names (tests/test_viser_compat.py checks
# app/, tests/ and benchmarks/). The lab itself never calls these.
def input_widgets(client) -> list:
    """The handles of every input widget of ``client``'s tab, server side ([] if unknown)."""
    if not internals_usable():
        return []
    return list(getattr(getattr(client, "gui", None), "_gui_input_handle_from_uuid", {}).values())


def receive_value(handle, value, at: float | None = None) -> bool:
    """Do to ``handle`` what viser 1.1.1 does when a page's change of it arrives, before
    any callback runs: take ``value`` (unchecked, as sent) and stamp the change's time
    (``at``, ``time.time()`` by default; ``handle.update_timestamp`` reads it back).
    False, and nothing done, where the internals may not be used."""
    impl = getattr(handle, "_impl", None)
    if impl is None or not internals_usable():
        return False
    impl.value = value
    impl.update_timestamp = time.time() if at is None else float(at)
    return True


def widget_callbacks(handle) -> list:
    """The callbacks viser runs when ``handle`` changes ([] where unknown)."""
    if not internals_usable():
        return []
    return list(getattr(getattr(handle, "_impl", None), "update_cb", ()))


def share_tunnel_open(server) -> bool | None:
    """Whether ``server`` holds a share tunnel (a public URL through share.viser.studio);
    None where viser has no such attribute. Answers on any version: it only reads."""
    if not hasattr(server, "_share_tunnel"):
        return None
    return server._share_tunnel is not None


def scene_message_buffer(server):
    """The buffer of messages ``server``'s scene queues for every tab (``push`` adds one);
    None where the internals may not be used."""
    if not internals_usable():
        return None
    interface = getattr(getattr(server, "scene", None), "_websock_interface", None)
    get = getattr(interface, "get_message_buffer", None)
    return None if get is None else get()


# Wire names of viser 1.1.1's messages (client and server agree on them; a raw tab reads them).
_MARKDOWN_FIELD = "_markdown"
_TAB_LABELS_FIELD, _TAB_CONTAINERS_FIELD = "_tab_labels", "_tab_container_ids"


def wire_markdown(message: dict) -> str | None:
    """The text a decoded wire message gives a markdown widget: a new one's
    (``GuiMarkdownMessage``) or a change's (``GuiUpdateMessage``); None for any other."""
    kind = message.get("type")
    fields = (
        message.get("props")
        if kind == "GuiMarkdownMessage"
        else message.get("updates")
        if kind == "GuiUpdateMessage"
        else None
    )
    text = fields.get(_MARKDOWN_FIELD) if isinstance(fields, dict) else None
    return text if isinstance(text, str) else None


def wire_tabs(props: dict) -> list[tuple[str, str]]:
    """(label, container uuid) of each tab in a tab group's props (or a change of them)
    as sent on the wire; [] for props of any other widget."""
    return list(zip(props.get(_TAB_LABELS_FIELD, ()), props.get(_TAB_CONTAINERS_FIELD, ())))
