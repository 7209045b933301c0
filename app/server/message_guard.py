"""The one door for everything a tab sends: budget, kind, widget, type -- before viser.

Each websocket of the lab gets a :class:`TabGuard` (``viser_compat.guard_messages``
hands it every raw frame before viser decodes it, on viser's event loop). A frame
passes only if

1. the tab's message budget allows it (:class:`~app.isolation.TokenBucket`,
   ``MESSAGE_RATE`` a second with bursts of ``MESSAGE_BURST``): the excess is dropped
   before it is even decoded, with one notice and one log line per tab per minute;
2. it is msgpack naming a message kind a viser page sends (``CLIENT_KINDS``) that the lab
   uses: each of viser 1.1.1's sixteen is checked (``CHECKED_KINDS``), handed on as it is
   (``PASSED_KINDS``) or refused (``DROPPED_KINDS``, with the reason); uploads are refused
   (the lab has no upload field), as is every server-to-page kind;
3. a GUI change names a widget of *this* tab, changes its ``value`` and nothing else,
   and the value is one that widget could have sent (``app.widget_values``); the value
   handed on is the checked one, in the widget's type; a camera message holds finite
   numbers, and the answers to the lab's own requests (the view's picture, a
   localStorage read) hold bytes or text of the kind asked for.

viser builds a message from a frame with no type check of its fields, and some of its
handlers act on kinds the lab never uses: ``GuiFormDirtyMessage`` (a page edited a form)
is relayed, unchecked, to every other tab *and kept* in the broadcast buffer that every
tab opened later replays -- 300 of them from one tab reached every other tab and each
new one (issue 29). So a kind is handed on only when the lab needs it.

A refusal never raises: the tab gets a notice naming the value and what is allowed
(a budget of ``NOTICE_RATE`` a second), the widget shows its real value again, and the
log gets one line with the value cut short (a budget per tab, the rest counted).
Plain Python: the viser side (finding widgets, re-sending values) comes in as callables.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field
from numbers import Real
from typing import Callable

import msgspec
import viser

from .isolation import Throttle, TokenBucket, short
from ..logs import LOG
from ..notify import NOT_APPLIED, notify
from ..live.typed_numbers import SETTLE_S
from .widget_values import BadWidgetValue, checked_value

__all__ = [
    "GuardPolicy",
    "TabGuard",
    "CLIENT_KINDS",
    "CHECKED_KINDS",
    "PASSED_KINDS",
    "DROPPED_KINDS",
    "UPLOAD_KINDS",
    "MESSAGE_RATE",
    "MESSAGE_BURST",
]

# What viser 1.1.1's page sends (client/src), kind by kind, and what the door does with it.
CHECKED_KINDS = {
    "ViewerCameraMessage": "the tab's camera: finite vectors, a canvas of 0 to 16384 pixels (camera_problem)",
    "GuiUpdateMessage": "a change of a control of this tab: its value only, one that control can send",
    "GetRenderResponseMessage": "the picture of the view (the PNG download asks for it): bytes and the request's id",
    "LocalStorageGetItemResponseMessage": "the page's answer to a localStorage read (the canvas size for the PNG)",
}
PASSED_KINDS = {
    "ShareUrlRequest": "the share button (hidden): the lab's own handler refuses it with a notice",
}
DROPPED_KINDS = {
    "GuiButtonHoldMessage": "a button held down; no button of this lab acts on holding",
    "GuiFormSubmitMessage": "a form sent; this lab has no form",
    "GuiFormDirtyMessage": "a form edited; this lab has no form (viser would relay it to every tab)",
    "ShareUrlDisconnect": "a share link closed; sharing is off",
    "ScenePointerMessage": "a click or box in the 3D view; this lab listens to none",
    "SceneNodeClickMessage": "a click on a 3D part; no part is clickable",
    "SceneNodeDragMessage": "a drag of a 3D part; no part is draggable",
    "TransformControlsUpdateMessage": "a move of a 3D gizmo; this lab has none",
    "TransformControlsDragStartMessage": "a drag of a 3D gizmo; this lab has none",
    "TransformControlsDragEndMessage": "a drag of a 3D gizmo; this lab has none",
    "CommandTriggerMessage": "a command of viser's palette; this lab adds none",
}
CLIENT_KINDS = frozenset(CHECKED_KINDS) | frozenset(PASSED_KINDS) | frozenset(DROPPED_KINDS)
UPLOAD_KINDS = frozenset({"FileTransferStartUpload", "FileTransferPart"})
MAX_ID = 64  # characters of a request's id (viser's are 32 hex digits)
MAX_STORED = 65536  # characters of a localStorage value the lab reads (its canvas size: ~40)

# A student dragging a slider while orbiting the camera sends ~120 messages a second;
# a flood sends thousands. 200/s (bursts of 400) leaves the student room and caps what
# one tab can make the server decode.
MESSAGE_RATE, MESSAGE_BURST = 200.0, 400.0
# Bytes too: a render of the view (the largest honest message, a PNG of a few MB) fits a
# burst; 200 frames of 50 MB a second (viser's frame limit) would keep the event loop
# decoding for everyone.
BYTE_RATE, BYTE_BURST = 4e6, 32e6
NOTICE_RATE, NOTICE_BURST = 20.0, 40.0  # refusal notices per tab
LOG_RATE, LOG_BURST = 0.2, 10.0  # refusal log lines per tab (one every 5 s after a burst of 10)
_CAMERA_VECTORS = {"wxyz": 4, "position": 3, "look_at": 3, "up_direction": 3}


@dataclass
class GuardPolicy:
    """The lab-wide settings of every tab's guard."""

    allowed_origins: tuple = ()
    rate: float = MESSAGE_RATE
    burst: float = MESSAGE_BURST
    origin_log: Throttle = field(default_factory=lambda: Throttle(60.0))  # refused origins, lab-wide


def _finite(v) -> bool:
    return isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(float(v))


def _typing_on_the_way(handle, value) -> bool:
    """A finite number out of a slider's (or number field's) range: possibly a prefix of
    what the student is still typing into its box."""
    return isinstance(handle, (viser.GuiSliderHandle, viser.GuiNumberHandle)) and _finite(value)


def answer_problem(kind: str, m: dict) -> str | None:
    """Why an answer to one of the lab's requests cannot be used (viser hands its fields on
    unchecked: a picture given as text, a localStorage value given as a number), or None."""
    if kind == "GetRenderResponseMessage":
        if not isinstance(m.get("payload"), (bytes, bytearray)):
            return f"a picture of the view given as {short(m.get('payload'), 40)}; allowed: the image's bytes"
        uuid = m.get("render_uuid")
    else:
        for key in ("value", "error"):
            v = m.get(key)
            if v is not None and not (isinstance(v, str) and len(v) <= MAX_STORED):
                return (
                    f"a localStorage answer whose {key} is {short(v, 40)}; allowed: text of at most "
                    f"{MAX_STORED} characters, or nothing"
                )
        uuid = m.get("request_uuid")
    if not (isinstance(uuid, str) and 0 < len(uuid) <= MAX_ID):
        return f"an answer to the request {short(uuid, 40)}; allowed: the id of a request of this lab"
    return None


def camera_problem(m: dict) -> str | None:
    """Why a camera message cannot be used (viser would store it unchecked), or None."""
    for key, n in _CAMERA_VECTORS.items():
        v = m.get(key)
        if not isinstance(v, (list, tuple)) or len(v) != n or not all(_finite(x) for x in v):
            return f"camera field {key} = {short(v)}; allowed: {n} finite numbers"
    for key in ("fov", "near", "far"):
        if not _finite(m.get(key)):
            return f"camera field {key} = {short(m.get(key))}; allowed: a finite number"
    for key in ("image_height", "image_width"):
        v = m.get(key)
        if not _finite(v) or not 0 <= v <= 16384:  # 0 while the page's canvas is hidden
            return f"camera field {key} = {short(v)}; allowed: a number of pixels from 0 to 16384"
    return None


class TabGuard:
    """The door of one websocket (see the module docstring).

    Parameters
    ----------
    policy : GuardPolicy
    client : callable
        Returns the tab's viser client, or None before viser made one (first camera message).
    find_widget : callable
        ``find_widget(uuid)``: the tab's own input widget with that uuid, or None.
    resync : callable
        ``resync(uuid)``: send the widget's real value to the page again.
    address : str
        The peer's address (for the instructor token's attempt limit, and the log).
    """

    def __init__(
        self,
        policy: GuardPolicy,
        *,
        client: Callable,
        find_widget: Callable,
        resync: Callable,
        address: str = "?",
        log=LOG,
        clock=None,
    ):
        kw = {} if clock is None else {"clock": clock}
        self.policy, self.client, self.find_widget, self.resync = policy, client, find_widget, resync
        self.address, self.log = address, log
        self.bucket = TokenBucket(policy.rate, policy.burst, **kw)
        self.bytes = TokenBucket(BYTE_RATE, BYTE_BURST, **kw)
        self._notices = TokenBucket(NOTICE_RATE, NOTICE_BURST, **kw)
        self._log_lines = TokenBucket(LOG_RATE, LOG_BURST, **kw)
        self._flood = Throttle(60.0, **kw)
        self._uploads = Throttle(60.0, **kw)
        self.received = self.dropped = self.refused = self.unlogged = 0
        self._pending: dict[str, object] = {}  # uuid -> the deferred refusal still due

    # ------------------------------------------------------------------ the door
    def admit(self, raw) -> tuple[str, dict | None] | None:
        """``(kind, updates)`` for a frame to hand on (``updates``: the checked GUI
        change, None for other kinds), or None for a frame dropped or refused."""
        self.received += 1
        if not self.bucket.take() or not self.bytes.take(len(raw)):
            self._flooded()
            return None
        if not isinstance(raw, (bytes, bytearray)):
            return self._refuse("a text frame (viser speaks binary msgpack)")
        try:
            m = msgspec.msgpack.decode(raw)
        except Exception:
            return self._refuse(f"an unreadable frame of {len(raw)} bytes")
        kind = m.get("type") if isinstance(m, dict) else None
        if kind in UPLOAD_KINDS:
            return self._upload()
        if not isinstance(kind, str) or kind not in CLIENT_KINDS:
            return self._refuse(f"a message of kind {short(kind)}, which no page of this lab sends")
        if kind in DROPPED_KINDS:
            return self._refuse(f"a {kind}: {DROPPED_KINDS[kind]}")
        if kind in ("GetRenderResponseMessage", "LocalStorageGetItemResponseMessage"):
            problem = answer_problem(kind, m)
            if problem is not None:
                return self._refuse(problem)
        if kind == "GuiUpdateMessage":
            updates = self._gui_update(m)
            return None if updates is None else (kind, updates)
        if kind == "ViewerCameraMessage":
            problem = camera_problem(m)
            if problem is not None:
                return self._refuse(problem)
        return kind, None

    def unreadable(self, kind: str, exc: Exception) -> None:
        """viser could not build message ``kind`` from a frame that passed the checks."""
        self._refuse(f"a {kind} viser cannot read ({type(exc).__name__}: {short(str(exc), 120)})")

    # ------------------------------------------------------------------ GUI changes
    def _gui_update(self, m: dict) -> dict | None:
        uuid, updates = m.get("uuid"), m.get("updates")
        if not isinstance(uuid, str) or len(uuid) > 64:
            return self._refuse(f"a change of the control {short(uuid)}; allowed: a control of this tab")
        if not isinstance(updates, dict):
            return self._refuse(f"a change given as {short(updates)}; allowed: a control's new value")
        if list(updates) != ["value"]:
            keys = [k for k in updates if k != "value"] or list(updates)
            return self._refuse(f"a change of {short(keys)}; a page may change only a control's value", uuid)
        handle = self.find_widget(uuid)
        if handle is None:  # another tab's, removed meanwhile (a rebuilt gain field), or made up
            return self._refuse(f"a change of {short(uuid)}, no control of this tab", notice=False)
        try:
            value = checked_value(handle, updates["value"])
        except BadWidgetValue as exc:
            if _typing_on_the_way(handle, updates["value"]) and self._defer(uuid, str(exc)):
                return None
            return self._refuse(str(exc), uuid)
        self._pending.pop(uuid, None)  # a value that fits: a deferred refusal is moot
        return {"value": value}

    def _defer(self, uuid: str, what: str) -> bool:
        """Refuse an out-of-range number only once typing has paused (``SETTLE_S``): the
        "0" of "0.3" typed into a slider's box (range 0.05 to 0.5) is on its way to a valid
        value, and putting the old value back at once broke the typing. Nothing is applied
        meanwhile; a value that fits, arriving in time, cancels the refusal."""
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:  # called outside viser's event loop (a unit test): refuse now
            return False
        token = object()
        self._pending[uuid] = token

        def settle():
            if self._pending.get(uuid) is token:
                del self._pending[uuid]
                self._refuse(what, uuid)

        loop.call_later(SETTLE_S, settle)
        return True

    # ------------------------------------------------------------------ refusals
    def _refuse(self, what: str, uuid: str | None = None, *, notice: bool = True) -> None:
        self.refused += 1
        if notice and self._notices.take():
            notify(self.client(), NOT_APPLIED, what if self._complete(what) else f"Refused {what}.")
        if uuid is not None:
            try:
                self.resync(uuid)
            except Exception:  # the widget went away meanwhile: nothing to show again
                pass
        if self._log_lines.take():
            more = f" (and {self.unlogged} more refusals not logged)" if self.unlogged else ""
            self.unlogged = 0
            self.log.warning("refused from %s: %s%s", self.address, what, more)
        else:
            self.unlogged += 1
        return None

    @staticmethod
    def _complete(what: str) -> bool:
        # A widget's refusal is a sentence of its own ("'abc' for “speed” is not a number; allowed: …").
        return "allowed" in what and not what.startswith("a ")

    def _flooded(self) -> None:
        self.dropped += 1
        held = self._flood.ready()
        if held is None:
            return
        rate = (
            f"{self.policy.rate:g} messages or {BYTE_RATE / 1e6:g} MB a second (bursts of "
            f"{self.policy.burst:g} or {BYTE_BURST / 1e6:g} MB)"
        )
        self.log.warning(
            "tab at %s sends more than %s; dropping the excess (%d dropped so far)", self.address, rate, self.dropped
        )
        notify(
            self.client(),
            "Too many messages",
            f"This tab sent more than {rate}; the excess is dropped, and this notice comes at most once a minute. "
            "Allowed: the pace of a person using the controls.",
            seconds=10.0,
        )

    def _upload(self) -> None:
        self.refused += 1
        if self._uploads.ready() is not None:
            self.log.warning("refused an upload from %s (the lab has no upload field)", self.address)
            notify(
                self.client(),
                NOT_APPLIED,
                "Uploads are refused: this lab has no upload field. Allowed: the lab's own controls.",
            )
        return None
