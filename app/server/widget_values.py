"""What a page may send for each kind of widget, checked before viser touches the widget.

A browser sends what its widget can produce: a number inside a slider's range, one of
a dropdown's options, a bool from a checkbox. A hand-made message can send anything
(a string to a slider, a list, None, a megabyte of text, a label no dropdown has).
:func:`checked_value` accepts exactly what the widget could have produced and returns
it in the widget's own type; anything else raises :class:`BadWidgetValue` naming the
value and what is allowed -- so viser never casts (and fails on) a foreign value, and
an unknown label never lands in the widget's state. Public viser types only.
"""

from __future__ import annotations

import math
from numbers import Real

import viser

from .isolation import short

__all__ = ["BadWidgetValue", "checked_value", "MAX_TEXT"]

MAX_TEXT = 2000  # characters of a text field (the longest real one: a rule-table row, ~40)


class BadWidgetValue(ValueError):
    """A value no widget of this kind could have sent; nothing was applied."""


def _label(handle) -> str:
    return getattr(handle, "label", None) or type(handle).__name__


def _finite(value) -> bool:
    try:
        return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(float(value))
    except (OverflowError, ValueError):  # an int too big for a float
        return False


def _number(handle, value):
    lo, hi = handle.min, handle.max
    span = f"{'-inf' if lo is None else format(lo, 'g')} to {'inf' if hi is None else format(hi, 'g')}"
    if not _finite(value):
        raise BadWidgetValue(f"{short(value)} for “{_label(handle)}” is not a number; allowed a number from {span}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):  # worded as the core's ranges
        raise BadWidgetValue(f"{short(value)} for “{_label(handle)}” is out of range; allowed {span}")
    return type(handle.value)(value) if isinstance(handle.value, (int, float)) else float(value)


def _choice(handle, value):
    options = tuple(handle.options)
    if not isinstance(value, str) or value not in options:
        shown = ", ".join(options[:12]) + (" …" if len(options) > 12 else "")
        raise BadWidgetValue(
            f"{short(value)} for “{_label(handle)}” is not allowed (not one of its choices); allowed: {shown}"
        )
    return value


def checked_value(handle, value):
    """``value`` as the widget ``handle`` holds it, or BadWidgetValue saying why not.

    Sliders and number fields: a finite number (not a bool) within min..max; dropdowns
    and button groups: one of the options; checkboxes: a bool; text fields: a string of
    at most ``MAX_TEXT`` characters; buttons: ``True`` (a click). Other kinds of widget
    (uploads, vectors, colours) are not used by the lab and accept nothing.
    """
    if isinstance(handle, (viser.GuiSliderHandle, viser.GuiNumberHandle)):
        return _number(handle, value)
    if isinstance(handle, (viser.GuiDropdownHandle, viser.GuiButtonGroupHandle)):
        return _choice(handle, value)
    if isinstance(handle, viser.GuiCheckboxHandle):
        if not isinstance(value, bool):
            raise BadWidgetValue(f"{short(value)} for “{_label(handle)}” is not on/off; allowed: true or false")
        return value
    if isinstance(handle, viser.GuiTextHandle):
        if not isinstance(value, str) or len(value) > MAX_TEXT:
            what = f"a text of {len(value)} characters" if isinstance(value, str) else short(value)
            raise BadWidgetValue(
                f"{what} for “{_label(handle)}” is not allowed; allowed: a text of at most {MAX_TEXT} characters"
            )
        return value
    if isinstance(handle, viser.GuiButtonHandle):
        if value is not True:
            raise BadWidgetValue(f"{short(value)} for the button “{_label(handle)}” is not a click; allowed: true")
        return value
    raise BadWidgetValue(f"“{_label(handle)}” ({type(handle).__name__}) takes no value from a page")
