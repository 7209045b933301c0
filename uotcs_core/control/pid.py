"""PID and PD axis controllers (derivative on measurement, filtered; anti-windup).

One axis: the elevation controller commands the collective u_e, the pitch controller the
differential u_p (see ``helicopter.Mixer``); both in N, angles in rad.

    u = kp e + ki ∫e dt − kd · d/dt[y]_filtered,   e = r − y

* Derivative on the measurement, not on the error: a setpoint step gives no derivative
  kick. The measured rate passes a first-order filter with time constant ``tf`` (s).
* Anti-windup by back-calculation: the mixer reports the output that survived the thrust
  saturation and the integrator is pulled toward it with time constant ``tt``
  (Åström & Hägglund): d/dt I = ki e + (u_achieved − u_commanded) / tt.

Default gains come from ``tuning.pole_placement_pid`` on the linearised channel (the
paper does not give its PID gains; docs/controllers.md explains the choice).
"""

from __future__ import annotations

import numpy as np

from .base import GainSpec, check_gain_rows, select

__all__ = ["PID", "PID2DOF", "pid_specs", "pid2dof_specs", "TRACKING_OFF"]

#: A tracking time constant this long [s] turns the back-calculation anti-windup off.
TRACKING_OFF = 1e12


def pid_specs(kp: float, ki: float, kd: float, *, with_integral: bool = True) -> dict[str, GainSpec]:
    """Gain table of a PID (or, without the integral, a PD) with these defaults."""
    specs = {
        "kp": GainSpec(kp, 0.0, 50.0, "N/rad", "proportional gain"),
        "ki": GainSpec(ki, 0.0, 50.0, "N/(rad s)", "integral gain"),
        "kd": GainSpec(kd, 0.0, 50.0, "N s/rad", "derivative gain"),
        "tf": GainSpec(0.02, 0.0, 1.0, "s", "derivative filter time constant"),
        "tt": GainSpec(1.0, 0.01, TRACKING_OFF, "s", "anti-windup tracking time constant (huge = off)"),
    }
    if not with_integral:
        del specs["ki"], specs["tt"]
    return specs


def pid2dof_specs(kp: float, ki: float, kd: float) -> dict[str, GainSpec]:
    """Gain table of a 2-DOF PID: the PID's, plus the setpoint weights b (P) and c (D)."""
    return {
        **pid_specs(kp, ki, kd),
        "b": GainSpec(0.5, 0.0, 1.0, "-", "setpoint weight of the P term (1 = plain PID)"),
        "c": GainSpec(0.0, 0.0, 1.0, "-", "setpoint weight of the D term (0 = derivative on measurement)"),
    }


class PID:
    """PID (or PD with ``ki = 0``) for one axis; ``update`` per sample, ``track`` after
    the saturation has been applied. Gains, inputs and state are floats or arrays of rows
    (base.py); a row with ``ki = 0`` never integrates."""

    def __init__(self, kp, ki=0.0, kd=0.0, tf=0.02, tt=1.0, *, name="pid"):
        g = check_gain_rows(name, {"kp": kp, "ki": ki, "kd": kd, "tf": tf, "tt": tt}, pid_specs(0, 0, 0))
        self.kp, self.ki, self.kd, self.tf, self.tt = g["kp"], g["ki"], g["kd"], g["tf"], g["tt"]
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros_like(self.ki, dtype=float) if np.ndim(self.ki) else 0.0
        self._rate = None
        self._e = self._last_u = 0.0

    def update(self, ref, y, y_rate, dt: float):
        """Command for this sample from the setpoint, the measurement and its rate."""
        if self._rate is None:
            self._rate = np.array(y_rate, dtype=float) if np.ndim(y_rate) else y_rate
        else:
            a = dt / (self.tf + dt)  # backward-Euler first-order filter
            self._rate = select(self.tf == 0.0, y_rate, self._rate + a * (y_rate - self._rate))
        e = ref - y
        u = self.kp * e + self.integral - self.kd * self._rate
        self._e = e
        self._last_u = u
        return u

    def preset(self, u, rows=True) -> None:
        """Start with output ``u`` [N] at zero error (bumpless start from a held state);
        ``rows`` (bool or mask) says which rows start held."""
        self.integral = select(rows, select(self.ki > 0, u, 0.0), self.integral)

    def track(self, u_achieved, dt: float) -> None:
        """Advance the integrator, pulled back by what the saturation removed."""
        grown = self.integral + dt * (self.ki * self._e + (u_achieved - self._last_u) / self.tt)
        self.integral = select(self.ki == 0.0, self.integral, grown)


class PID2DOF(PID):
    """2-DOF PID: u = kp [b (r − y₀) − (y − y₀)] + ki ∫(r − y) dt − kd · d/dt[y − c r]_filtered.

    With b = 1, c = 0 it is ``PID``. The setpoint weights change how the loop answers a
    setpoint change, not how it rejects a disturbance (Åström & Hägglund, ch. 3): b ≈ 0.5
    halves the proportional kick of a step. y₀ is the angle at the first sample after a
    reset (where the controller took over): the weight acts on the setpoint's *change*, so
    the law does not depend on where 0° is (with y₀ = 0 and a step to r = 0, b would do
    nothing). The setpoint's rate is its difference between samples, through ``tf``.
    """

    def __init__(self, kp, ki=0.0, kd=0.0, tf=0.02, tt=1.0, b=0.5, c=0.0, *, name="pid2dof"):
        super().__init__(kp, ki, kd, tf, tt, name=name)
        w = check_gain_rows(
            name, {"b": b, "c": c}, {k: v for k, v in pid2dof_specs(0, 0, 0).items() if k in ("b", "c")}
        )
        self.b, self.c = w["b"], w["c"]
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._last_ref = self._origin = None

    def update(self, ref, y, y_rate, dt: float):
        if self._origin is None:
            self._origin = np.array(y, dtype=float) if np.ndim(y) else y
        ref_rate = 0.0 if self._last_ref is None else (ref - self._last_ref) / dt
        self._last_ref = ref
        # PID's law on the weighted signals: P on b (r − y₀) − (y − y₀), D on y − c r
        u = super().update(self.b * ref + (1.0 - self.b) * self._origin, y, y_rate - self.c * ref_rate, dt)
        self._e = ref - y  # the integral acts on the true error
        return u


def pid_linear_block(axis: PID, period: float):
    """A PID, PD or 2-DOF PID axis as a linear system: inputs (r, y, ẏ), output u [N];
    (A, B, C, D, state names) — the integrator, the derivative's filter and, with a
    setpoint weight c, the setpoint-rate filter."""
    b, c = (axis.b, axis.c) if isinstance(axis, PID2DOF) else (1.0, 0.0)
    tf = axis.tf if axis.tf > 0 or c == 0 else period  # an unfiltered setpoint derivative: one sample
    A, B, C, D, names = [], [], [], np.array([axis.kp * b, -axis.kp, 0.0]), []
    if axis.ki > 0:  # İ = ki (r − y), u += I
        A.append(0.0), B.append([axis.ki, -axis.ki, 0.0]), C.append(1.0), names.append("integrator")
    if tf > 0:  # z = ẏ/(tf s + 1) and, with c, q = r/(tf s + 1): ẏ − c ṙ ≈ z − c (r − q)/tf
        A.append(-1.0 / tf), B.append([0.0, 0.0, 1.0 / tf]), C.append(-axis.kd), names.append("derivative filter")
        if c:
            A.append(-1.0 / tf), B.append([1.0 / tf, 0.0, 0.0]), C.append(-axis.kd * c / tf)
            D = D + np.array([axis.kd * c / tf, 0.0, 0.0])
            names.append("setpoint-rate filter")
    else:
        D = D + np.array([0.0, 0.0, -axis.kd])
    n = len(A)
    return (
        np.diag(A) if n else np.zeros((0, 0)),
        np.array(B).reshape(n, 3),
        np.array(C).reshape(1, n),
        D[None, :],
        tuple(names),
    )
