"""The helicopter controller of fig. 3b: two axis controllers, a mixer, the saturation.

    ref ─► [travel cascade] ─► pitch setpoint
    elevation controller ─► u_e (collective) ┐
    pitch controller     ─► u_p (differential)├─► Mixer ─► (+ trim feedforward) ─► (Ff, Fb)
                                               ┘
The thrust saturation is its own block in the simulator; the controller only *knows* it
so that its integrators can be told what survived (anti-windup).

Mixer reading of the paper's "gain ½ / gain 1" curves: ``share`` is the part of each
controller output that goes to each motor, Ff = share (u_e − u_p), Fb = share (u_e + u_p).
With ½ the two motors together deliver exactly u_e (and Fb − Ff = u_p); with 1 they deliver
2 u_e, i.e. the loop gain doubles. Positive pitch needs Fb > Ff (Q_θ = Lh (Fb − Ff)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.equilibrium import trim_thrust
from ..model.params import Params
from ..signals import TRAVEL_PITCH_LIMIT_DEG
from ..model.limits import Saturation

__all__ = ["Mixer", "ManualAxis", "TravelCascade", "HelicopterController"]


@dataclass(frozen=True)
class Mixer:
    """``share`` of each axis command per motor: a float, or an array of rows."""

    share: float = 0.5

    def __post_init__(self):
        share = np.asarray(self.share, dtype=float)
        if not (np.all(np.isfinite(share)) and np.all(share > 0.0) and np.all(share <= 2.0)):
            raise ValueError(f"mixer share must be in (0, 2], got {self.share!r} (the paper uses 0.5 and 1)")

    def mix(self, u_e, u_p):
        return self.share * (u_e - u_p), self.share * (u_e + u_p)

    def unmix(self, Ff, Fb):
        return (Ff + Fb) / (2 * self.share), (Fb - Ff) / (2 * self.share)


class ManualAxis:
    """A constant command (N) for one axis: the student holds that stick."""

    def __init__(self, u=0.0):
        if not np.all(np.isfinite(u)):
            raise ValueError(f"manual command must be finite, got {u!r}")
        self.u = np.asarray(u, dtype=float) if np.ndim(u) else float(u)

    def reset(self) -> None:
        pass

    def update(self, ref, y, y_rate, dt):
        return self.u + 0.0 * y  # the rows of y, the value of u

    def track(self, u_achieved, dt) -> None:
        pass


class TravelCascade:
    """Outer loop: a travel controller whose output is the pitch setpoint [rad].

    Tilting the rotors by +θ turns the rig toward −λ (Q_λ = −Laf cos ε sin θ ΣF), so the
    pitch setpoint is the *negated* output of the travel axis controller, limited to
    ±``pitch_limit``; the limit is reported back to the axis controller (anti-windup).
    """

    def __init__(self, axis, pitch_limit: float = math.radians(TRAVEL_PITCH_LIMIT_DEG)):
        if not (math.isfinite(pitch_limit) and 0 < pitch_limit < math.pi / 2):
            raise ValueError(f"pitch_limit must be in (0, 90°) in rad, got {pitch_limit!r}")
        self.axis = axis
        self.pitch_limit = pitch_limit

    def reset(self) -> None:
        self.axis.reset()

    def pitch_reference(self, ref_travel: float, travel, travel_rate, dt: float):
        v = self.axis.update(ref_travel, travel, travel_rate, dt)
        limited = np.clip(v, -self.pitch_limit, self.pitch_limit)
        self.axis.track(limited, dt)
        return -limited


class HelicopterController:
    """Elevation + pitch (+ optional travel cascade) controller sampled every ``period`` s.

    ``update(t, x, ref)``: ``x`` is one state (6,) or n rows (n, 6), ``ref`` the setpoints
    (travel, elevation, pitch) [rad] shared by all rows; returns (Ff, Fb) [N] as (2,) or
    (n, 2), before the saturation block. ``feedforward`` is the rig (or one rig per row)
    whose eq. (8) trim thrust is added; ``initial_thrust`` a float or one per row.
    """

    def __init__(
        self,
        elevation,
        pitch,
        *,
        travel: TravelCascade | None = None,
        mixer: Mixer = Mixer(),
        saturation: Saturation = Saturation(),
        feedforward=None,
        period: float = 0.01,
        initial_thrust=0.0,
    ):
        if not (math.isfinite(period) and 0 < period <= 0.1):
            raise ValueError(f"controller period must be in (0, 0.1] s, got {period!r}")
        self.elevation, self.pitch, self.travel = elevation, pitch, travel
        self.mixer, self.saturation, self.period = mixer, saturation, float(period)
        self._ff_params = [feedforward] if isinstance(feedforward, Params) else feedforward
        self.initial_thrust = (
            np.asarray(initial_thrust, dtype=float) if np.ndim(initial_thrust) else float(initial_thrust)
        )
        self.reset()

    def reset(self) -> None:
        for c in (self.elevation, self.pitch, self.travel):
            if c is not None:
                c.reset()
        self.pitch_ref = 0.0
        self._ff_cache = None
        # A held start (the paper's "initial thrust force"): preset at the first update,
        # when the setpoint — and so the feedforward part of the thrust — is known.
        self._preset_pending = bool(np.any(self.initial_thrust)) and hasattr(self.elevation, "preset")

    def _trim(self, ref_elevation: float):
        """Gravity-trim feedforward per motor at the elevation setpoint (eq. 8 balance)."""
        if self._ff_params is None:
            return 0.0
        if self._ff_cache is None or self._ff_cache[0] != ref_elevation:
            trims = [max(0.0, trim_thrust(p, ref_elevation)) for p in self._ff_params]
            self._ff_cache = (ref_elevation, trims[0] if len(trims) == 1 else np.array(trims))
        return self._ff_cache[1]

    def update(self, t: float, x, ref) -> np.ndarray:
        dt = self.period
        x = np.asarray(x, dtype=float)
        ref_travel, ref_elev, ref_pitch = float(ref[0]), float(ref[1]), float(ref[2])
        if not math.isfinite(ref_elev):
            raise ValueError(f"elevation setpoint must be finite, got {ref_elev!r}")
        if self.travel is not None and math.isfinite(ref_travel):
            ref_pitch = self.travel.pitch_reference(ref_travel, x[..., 0], x[..., 3], dt)
        elif not math.isfinite(ref_pitch):
            ref_pitch = 0.0
        self.pitch_ref = ref_pitch
        ff = self._trim(ref_elev)
        if self._preset_pending:
            self.elevation.preset((self.initial_thrust - ff) / self.mixer.share, self.initial_thrust != 0)
            self._preset_pending = False
        u_e = self.elevation.update(ref_elev, x[..., 1], x[..., 4], dt)
        u_p = self.pitch.update(ref_pitch, x[..., 2], x[..., 5], dt)
        Ff, Fb = self.mixer.mix(u_e, u_p)
        Ff, Fb = Ff + ff, Fb + ff  # the same shape: one value, or one per row
        command = np.empty(getattr(Ff, "shape", ()) + (2,))  # (np.shape's wrapper costs a µs a sample)
        command[..., 0], command[..., 1] = Ff, Fb
        Fs = self.saturation.apply(command)
        ue_a, up_a = self.mixer.unmix(Fs[..., 0] - ff, Fs[..., 1] - ff)
        self.elevation.track(ue_a, dt)
        self.pitch.track(up_a, dt)
        return command
