"""Numbers a student types: parsed exactly as written, or refused with the allowed range.

viser's number boxes (Mantine's NumberInput) drop the letters of "1e6" and send 16; a
text box sends what was typed, one keystroke at a time. So

* the gain fields are text boxes (:func:`add_typed_number`) whose text is parsed here:
  plain and scientific notation ("0.5", "-2", "5e-1", "1E3") are numbers; anything
  else ("abc", "1,5", "0x10", "1_000", "nan") is refused, never read another way;
* a typed value is taken once the typing has paused for :data:`SETTLE_S` (the prefix
  "1" of "1e6" is never applied); a refusal names the text and the allowed range, and
  the field goes back to the last valid value;
* a slider's companion box sends every prefix ("0" on the way to "0.3"): a refusal of
  a typed widget waits for the same pause (:func:`refuse`), and a valid value that
  arrives meanwhile cancels it, so typing is never interrupted by a refusal of half a
  number.

The waiting is a list of due callbacks for the whole lab (:class:`Settler`), one entry
per widget at most, run by the loop's lesson beat: a flood of keystrokes costs no thread.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
import re
import threading
import time
from typing import Any, Callable

from .limits import RefusedChange
from ..notify import NOT_APPLIED, notify

__all__ = ["parse_number", "format_number", "add_typed_number", "refuse", "settled", "Settler", "SETTLE", "SETTLE_S"]

SETTLE_S = 0.8  # s of no typing after which a typed value is taken (or refused)
MAX_CHARS = 40  # longer text is no number anyone types
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_LOG = logging.getLogger("uotcs_lab")


def format_number(value: float) -> str:
    """A value as a field shows it: 4 significant digits ("1.524", "0.0025", "1.5e+04")."""
    return f"{float(value):.4g}"


def parse_number(text, what: str, lo: float, hi: float, unit: str = "") -> float:
    """The number ``text`` says, if it lies in [``lo``, ``hi``]; else RefusedChange naming
    ``what``, the text and the range. The unicode minus (−) counts as a minus."""
    span = f"{lo:g} to {hi:g}" + (f" {unit}" if unit else "")
    raw = text if isinstance(text, str) else repr(text)
    shown = raw if len(raw) <= MAX_CHARS else raw[:MAX_CHARS] + "…"
    clean = raw.strip().replace("−", "-")
    if len(clean) > MAX_CHARS or not _NUMBER.fullmatch(clean):
        hint = "; write the decimal point as '.'" if "," in clean else ""
        raise RefusedChange(
            f"{what} = {shown!r} is not a number{hint}; allowed: a number from {span}, e.g. 0.05 or 5e-2"
        )
    value = float(clean)
    if not math.isfinite(value) or not lo <= value <= hi:
        raise RefusedChange(f"{what} = {shown!r} is out of range; allowed {span}")
    return value


class Settler:
    """Callbacks due once their widget has been quiet for a while; no thread of its own.

    ``later(key, delay, fn)`` replaces whatever ``key`` had waiting; ``cancel(key)``
    drops it; :meth:`run_due` runs what is due. The lab's loop calls ``run_due`` at
    every tab's lesson beat (``LessonPanel.push``), so a due value is taken within a
    few tens of ms on a busy lab and half a second on a quiet one: the loop stays the
    one periodic thread. An exception in one callback is logged and the others still run.
    """

    def __init__(self, clock=time.monotonic):
        self.clock = clock
        self._lock = threading.Lock()
        self._due: dict[Any, tuple[float, int, Callable[[], None]]] = {}
        self._heap: list[tuple[float, int, Any]] = []
        self._count = itertools.count()

    def later(self, key, delay: float, fn: Callable[[], None]) -> None:
        with self._lock:
            entry = (self.clock() + delay, next(self._count), fn)
            self._due[key] = entry
            heapq.heappush(self._heap, (entry[0], entry[1], key))

    def cancel(self, key) -> None:
        with self._lock:
            self._due.pop(key, None)

    def pending(self, key) -> bool:
        with self._lock:
            return key in self._due

    def _pop_due(self) -> list[Callable[[], None]]:
        now, out = self.clock(), []
        with self._lock:
            while self._heap and self._heap[0][0] <= now:
                _, n, key = heapq.heappop(self._heap)
                entry = self._due.get(key)
                if entry is not None and entry[1] == n:  # not replaced or cancelled since
                    out.append(self._due.pop(key)[2])
            if not self._due:
                self._heap.clear()  # only stale entries left
        return out

    def run_due(self) -> int:
        """Run every callback that is due (outside the lock); returns how many ran."""
        due = self._pop_due()
        for fn in due:
            try:
                fn()
            except Exception:  # one widget's callback must not stop the others'
                _LOG.exception("a typed value could not be taken")
        return len(due)


SETTLE = Settler()  # the lab's one timer


def _typed(handle) -> bool:
    # Widgets whose values are typed (or dragged) character by character.
    from viser import GuiNumberHandle, GuiSliderHandle, GuiTextHandle

    return isinstance(handle, (GuiSliderHandle, GuiNumberHandle, GuiTextHandle))


def _restore(client, handle, exc, current: Callable[[], Any]) -> None:
    notify(client, NOT_APPLIED, exc)
    try:
        handle.value = current()
    except RuntimeError:  # the tab closed meanwhile
        pass


def refuse(client, handle, exc: Exception, current: Callable[[], Any], settler: Settler = SETTLE) -> None:
    """Tell the tab that ``exc`` refused its value and put ``current()`` back in the
    widget: at once for a click or a choice, after the typing pause for a typed widget."""
    if not _typed(handle):
        _restore(client, handle, exc, current)
        return
    settler.later(("refuse", id(handle)), SETTLE_S, lambda: _restore(client, handle, exc, current))


def settled(handle, settler: Settler = SETTLE) -> None:
    """A valid value arrived for ``handle``: a refusal of an earlier prefix is void."""
    settler.cancel(("refuse", id(handle)))


def add_typed_number(
    gui,
    client,
    label: str,
    value: float,
    *,
    lo: float,
    hi: float,
    unit: str,
    apply: Callable[[float], None],
    current: Callable[[], float],
    hint: str = "",
    settler: Settler = SETTLE,
):
    """A text field for a number in [``lo``, ``hi``] ``unit``: the typed text is parsed
    (:func:`parse_number`) after the typing pause and passed to ``apply``; a refusal
    (of the text or by ``apply``) is a notification, and the field shows ``current()``
    again. Returns the viser text handle."""
    span = f"{lo:g} to {hi:g} {unit}".strip()
    handle = gui.add_text(
        label,
        format_number(value),
        hint=(hint + "; " if hint else "") + f"{span}; scientific notation such as 2.5e-3 is fine",
    )
    name = label.split(" (")[0]

    def take(text) -> None:
        try:
            apply(parse_number(text, name, lo, hi, unit))
        except ValueError as exc:  # RefusedChange, or a design the controller cannot be built from
            _restore(client, handle, exc, lambda: format_number(current()))

    @handle.on_update
    def _(event) -> None:
        if event.client is None:
            return  # set from Python (a restore): nothing typed
        text = handle.value  # what this message sent; a later one replaces the wait
        settler.later(("take", id(handle)), SETTLE_S, lambda: take(text))

    return handle
