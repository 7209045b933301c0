"""How the lab prints a number: to the digits that mean something, never round-off.

Two rules, used by every panel that shows a value it did not get typed in:

* :func:`significant` -- a measured or derived value to a few significant digits
  ("1.52", "0.0446", "−3.2"), with a true minus sign;
* :func:`to_resolution` -- a value on a fixed display grid (angles to 0.01°, times to
  0.1 s): what rounds to zero on that grid prints as "0", never "−0.00" or "3.85e-17".
"""

from __future__ import annotations

import math

__all__ = ["significant", "to_resolution", "MINUS"]

MINUS = "−"  # U+2212: the same width as "+", and read as a sign, not a hyphen


def _signed(text: str) -> str:
    return text.replace("-", MINUS)


def significant(value: float, digits: int = 3, zero_below: float = 1e-12) -> str:
    """``value`` to ``digits`` significant digits; "0" when ``|value| < zero_below``.

    Magnitudes from 1e-4 to 1e6 print positionally ("0.000123", "152000"), beyond that
    as "1.2×10^-5". Non-finite values print as "∞", "−∞" or "?".
    """
    v = float(value)
    if math.isnan(v):
        return "?"
    if math.isinf(v):
        return ("" if v > 0 else MINUS) + "∞"
    if abs(v) < zero_below:
        return "0"
    text = f"{v:.{digits}g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        exp = int(exponent)
        if -4 <= exp < 6:  # Python's g switches to e-notation early for large values
            text = f"{v:.{max(digits - 1 - exp, 0)}f}"
        else:
            text = f"{mantissa}×10^{exp}"
    return _signed(text)


def to_resolution(value: float, resolution: float) -> str:
    """``value`` rounded to a grid of ``resolution`` (e.g. 0.01), with the decimals the
    grid has; what rounds to zero prints as "0"."""
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ValueError(f"resolution must be a positive number, got {resolution!r}")
    v = float(value)
    if not math.isfinite(v):
        return significant(v)
    steps = round(v / resolution)
    if steps == 0:
        return "0"
    decimals = max(0, -math.floor(math.log10(resolution) + 1e-9))
    return _signed(f"{steps * resolution:.{decimals}f}")
