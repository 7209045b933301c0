"""The equations behind the picture, as MathML (viser's markdown has no LaTeX; Chromium
renders MathML natively through ``gui.add_html``).

Two blocks:

* a static one, written once: the equations of motion (paper eq. 3) and the
  counterweight balance (eq. 8) in symbols (``assets/equations.html``);
* a live one: D(q) and g(q) at the session's current state, and the linearised
  elevation and pitch channels K / (T s² + 1) (Table 2's form) at the current operating
  point -- the current elevation at rest, zero travel and pitch, both motors at the trim
  thrust that holds that elevation with the current counterweight Lw.

The builders are pure functions of ``(params, x)``; :class:`EquationsPanel` reads the
session and rewrites the live block when a printed number changes. Numbers are printed
with :data:`SIGNIFICANT` significant digits by :func:`format_number`, which the tests
use to check the page against the core. The lab's loop refreshes the live block
(through the Inside tab's panel, at ``LabLoop.inside_hz``); there is no timer thread here.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from uotcs_core.model.dynamics import gravity, mass_matrix
from uotcs_core.model.equilibrium import counterweight_length, trim_thrust
from uotcs_core.model.linearization import SecondOrder, channels, linearize, operating_point

from ..assets_files import read_asset
from .numbers import significant, to_resolution

__all__ = [
    "EquationsPanel",
    "Equations",
    "compute",
    "live_mathml",
    "STATIC_MATHML",
    "format_number",
    "format_angle",
    "SIGNIFICANT",
    "ANGLE_RESOLUTION_DEG",
]

SIGNIFICANT = 4
ANGLE_RESOLUTION_DEG = 0.01  # angles print on this grid: a rig at rest reads "0°", not "−0.0004966°"
_ZERO = 1e-12  # |value| below this prints as 0: D and g carry round-off of ~1e-16 there


# ------------------------------------------------------------------ MathML helpers
def _mi(name: str) -> str:
    return f"<mi>{name}</mi>"


def _mo(op: str) -> str:
    return f"<mo>{op}</mo>"


def _row(*parts: str) -> str:
    return "<mrow>" + "".join(parts) + "</mrow>"


def _sub(base: str, index: str) -> str:
    return f"<msub>{base}{index}</msub>"


def _frac(num: str, den: str) -> str:
    return f"<mfrac>{num}{den}</mfrac>"


def _bracketed(rows, cls: str = "") -> str:
    """A bracketed matrix (a column vector for one-element rows) of MathML cells; the
    brackets are drawn by lab.css (``lab-bracket``), which needs no math font."""
    attr = f' class="{cls}"' if cls else ""
    body = "".join("<mtr>" + "".join(f"<mtd>{c}</mtd>" for c in r) + "</mtr>" for r in rows)
    return f'<mrow class="lab-bracket"><mtable{attr}>{body}</mtable></mrow>'


def _math(*parts: str) -> str:
    return '<math display="block">' + "".join(parts) + "</math>"


def format_number(value: float, digits: int = SIGNIFICANT) -> str:
    """``value`` with ``digits`` significant digits as plain text: a true minus sign
    (U+2212), ``×10^n`` for magnitudes below 1e-4 or from 1e6, and 0 for round-off."""
    v = float(value)
    if not math.isfinite(v):
        return "∞" if math.isinf(v) else "?"
    if abs(v) < _ZERO:
        return "0"
    text = f"{v:.{digits}g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}×10^{int(exponent)}"
    return text.replace("-", "−")


def format_angle(deg: float) -> str:
    """An angle in degrees on the :data:`ANGLE_RESOLUTION_DEG` grid ("−15.01", "0")."""
    return to_resolution(deg, ANGLE_RESOLUTION_DEG)


def _mn(value: float) -> str:
    text = format_number(value)
    if "×10^" not in text:
        return f"<mn>{text}</mn>"
    mantissa, exponent = text.split("×10^")
    return _row(f"<mn>{mantissa}</mn>", _mo("×"), f"<msup><mn>10</mn><mn>{exponent}</mn></msup>")


_Q = _mi("q")


STATIC_MATHML = read_asset("equations.html")


# ------------------------------------------------------------------ live numbers
@dataclass(frozen=True)
class Equations:
    """The numbers the live block prints (core units: rad, N, m, kg m², N m)."""

    q: np.ndarray
    D: np.ndarray
    g: np.ndarray
    elevation: float  # rad, the operating point's elevation
    thrust: float  # N per motor, trim at that elevation with the current Lw
    Lw: float
    channels: dict[str, SecondOrder] | None  # None when no trim exists there
    Lw_balance: float | None  # eq. 8 with no thrust; None when no positive Lw exists
    note: str = ""


def compute(params, x) -> Equations:
    """D(q), g(q) at the state ``x`` (6 values) and the channels at its operating point."""
    x = np.asarray(x, dtype=float)
    q = x[:3].copy()
    D = mass_matrix(params, q)
    g = gravity(params, q)
    elevation = float(q[1])
    note = ""
    try:
        thrust = trim_thrust(params, elevation)
        op = operating_point(params, elevation, thrust, balance=False)
        chans = channels(*linearize(*op))
        if thrust < 0:
            note = (
                "The trim thrust is negative: the counterweight is too heavy to hold this "
                "elevation with upward thrust; the channels are those of that (virtual) point."
            )
    except ValueError as exc:  # e.g. an elevation beyond ±89°: no trim, no channels
        thrust, chans, note = math.nan, None, f"No operating point here: {exc}"
    try:
        lw_balance = counterweight_length(params, elevation)
    except ValueError:
        lw_balance = None
    return Equations(q, D, g, elevation, float(thrust), float(params.Lw), chans, lw_balance, note)


def _channel(name: str, symbol: str, motor: str, ch: SecondOrder) -> str:
    s = _mi("s")
    lhs = _row(
        _sub(_mi("G"), _mi(symbol)),
        _row(_mo("("), s, _mo(")")),
        _mo("="),
        _frac(
            _row(_mi(symbol), _row(_mo("("), s, _mo(")"))),
            _row(_sub(_mi("F"), _mi(motor)), _row(_mo("("), s, _mo(")"))),
        ),
    )
    rhs = _frac(
        f'<mn class="K">{format_number(ch.K)}</mn>',
        _row(
            f'<mn class="T">{format_number(ch.T)}</mn>', _mo("⁢"), f"<msup>{s}<mn>2</mn></msup>", _mo("+"), "<mn>1</mn>"
        ),
    )
    omega = (
        f"ω = 1/√T = {format_number(ch.natural_frequency)} rad/s (undamped: poles at ±jω)"
        if ch.T > 0
        else "T ≤ 0: not an oscillator here"
    )
    return (
        f'<div class="G-{name}">{_math(lhs, _mo("="), rhs)}'
        f"<div class='lab-note'>{name}: K in rad/N, T in s²; {omega}</div></div>"
    )


def live_mathml(eq: Equations) -> str:
    """The live block for ``eq``: D(q), g(q), the operating point and its two channels."""
    deg = [format_angle(math.degrees(v)) for v in eq.q]
    D = _bracketed([[_mn(v) for v in row] for row in eq.D], "D")
    g = _bracketed([[_mn(v)] for v in eq.g], "g")
    parts = [
        f"<div class='lab-eq'><b>At the current state</b> q = (λ, ε, θ) = "
        f"(<span class='q'>{deg[0]}°, {deg[1]}°, {deg[2]}°</span>):",
        _math(_mi("D"), _row(_mo("("), _Q, _mo(")")), _mo("="), D),
        "<div class='lab-note'>kg m², symmetric; no entry depends on λ, and "
        "D<sub>λε</sub>, D<sub>εθ</sub> vanish at zero pitch</div>",
        _math(_mi("g"), _row(_mo("("), _Q, _mo(")")), _mo("="), g),
        "<div class='lab-note'>N m, g = ∂V/∂q</div>",
        f"<b>Linearised at the operating point</b> ε₀ = {deg[1]}°, λ = θ = 0, at rest, "
        f"F<sub>f</sub> = F<sub>b</sub> = <span class='F0'>{significant(eq.thrust, 3, zero_below=1e-6)}</span> N "
        f"(trim), L<sub>w</sub> = <span class='Lw'>{format_number(eq.Lw)}</span> m:",
    ]
    if eq.channels is not None:
        parts.append(_channel("elevation", "ε", "f", eq.channels["elevation"]))
        parts.append(_channel("pitch", "θ", "b", eq.channels["pitch"]))
    if eq.note:
        parts.append(f"<div class='lab-warn'>{eq.note}</div>")
    if eq.Lw_balance is not None:
        parts.append(
            f"<div class='lab-small'>Eq. (8): L<sub>w</sub> = "
            f"<span class='Lw8'>{format_number(eq.Lw_balance)}</span> m balances ε₀ with the "
            f"motors off.</div>"
        )
    else:
        parts.append("<div class='lab-small'>Eq. (8): no positive L<sub>w</sub> balances ε₀ with the motors off.</div>")
    return "".join(parts) + "</div>"


class EquationsPanel:
    """Static and live equations of one session (its state, parameters, operating point).

    :meth:`refresh` only *reads* the session: ``session.inputs.snapshot().params`` is an immutable
    ``Params`` replaced whole by the GUI setters, and ``session.run.main.x`` is replaced whole
    by the loop after every batch step (a "push" adds to the rates in place, which the
    printed numbers do not use), so a copy of each is a consistent value. It may be
    called from any thread; an internal lock keeps two refreshes from interleaving.
    """

    def __init__(self, gui, session):
        self.session = session
        self._lock = threading.Lock()
        self._key = None
        self._eq: Equations | None = None
        gui.add_html(STATIC_MATHML)
        self.live = gui.add_html("<div class='lab-eq-pending'><i>computing…</i></div>")
        self.button = gui.add_button("refresh the equations", hint="They also refresh themselves twice a second")
        self.button.on_click(lambda _event: self.refresh(force=True))
        self.refresh(force=True)

    @property
    def equations(self) -> Equations | None:
        """The numbers on the page now (``None`` before the first refresh)."""
        return self._eq

    def refresh(self, force: bool = False) -> bool:
        """Recompute from the session's current state; returns whether the page changed.

        Skipped while the state and parameters are what was printed (a paused or resting
        rig costs nothing); a motion below 0.001° changes no printed digit either.
        """
        with self._lock:
            params = self.session.inputs.snapshot().params
            x = np.array(self.session.run.main.x, dtype=float)
            key = (params, tuple(np.round(np.degrees(x[:3]), 3)))
            if not force and key == self._key:
                return False
            self._key = key
            self._eq = compute(params, x)
            html = live_mathml(self._eq)
            if html == self.live.content:
                return False
            self.live.content = html
            return True
