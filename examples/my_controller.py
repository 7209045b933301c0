"""An example of your own controller for the UOTCS design studio.

Run it on any studio test, headless:

    uotcs test step_m30_0 --controller examples/my_controller.py:MyController
    uotcs test disturbance --controller examples/my_controller.py:MyController --out results

or from Python: ``run_test("step_m30_0", "examples/my_controller.py:MyController")``
(``uotcs_core.experiments.studio.run``). docs/studio.md describes the interface.

The law: a PID on each axis, per motor, plus the gravity trim of eq. (8) at the elevation
setpoint, so the integral only has to remove what the model gets wrong:

    collective  c = F_trim(ε_r) + kp e_ε + ki ∫e_ε dt − kd ε̇        (each motor)
    differential d = kp_θ e_θ + ki_θ ∫e_θ dt − kd_θ θ̇
    Ff = c − d,  Fb = c + d                                          (Q_θ = Lh (Fb − Ff))

The integrals stop while a motor sits at a thrust limit, and the elevation integral works
only within 5° of the setpoint (anti-windup by conditional integration).
"""

import math

from uotcs_core.model.equilibrium import trim_thrust


class MyController:
    period = 0.01  # s: the sample period (a multiple of 2 ms, at most 0.1 s)

    # gains per motor (N/rad, N/(rad s), N s/rad), found by a small sweep on fig11, verification,
    # disturbance and fig8 (all their specifications pass)
    kp, ki, kd = 1.0, 0.25, 1.6
    kp_pitch, ki_pitch, kd_pitch = 1.2, 1.4, 0.7
    integral_band = math.radians(5.0)  # rad: the elevation integral works only this close to the setpoint

    def __init__(self, params, saturation):
        self.params = params  # the rig (uotcs_core.Params): used for the trim thrust
        self.f_min, self.f_max = saturation.f_min, saturation.f_max
        self._trim = (None, 0.0)  # (setpoint, trim thrust): computed again only when the setpoint moves
        self.reset()

    def trim(self, r_elevation):
        """Per-motor thrust that holds the rig at the setpoint (eq. 8), 0 if the counterweight does."""
        if self._trim[0] != r_elevation:
            self._trim = (r_elevation, max(0.0, trim_thrust(self.params, r_elevation)))
        return self._trim[1]

    def reset(self):
        self.i_elevation = 0.0
        self.i_pitch = 0.0
        self.saturated = False

    def update(self, t, x, ref):
        _, elevation, pitch, _, elevation_rate, pitch_rate = x
        r_elevation = ref[1]
        r_pitch = 0.0 if math.isnan(ref[2]) else ref[2]  # NaN: no pitch setpoint
        e, e_pitch = r_elevation - elevation, r_pitch - pitch
        # anti-windup: integrate only while nothing is clipped, and the elevation only near
        # its setpoint (the trim already carries the weight; the integral trims what is left)
        if not self.saturated:
            if abs(e) < self.integral_band:
                self.i_elevation += e * self.period
            self.i_pitch += e_pitch * self.period
        c = self.trim(r_elevation) + self.kp * e + self.ki * self.i_elevation - self.kd * elevation_rate
        d = self.kp_pitch * e_pitch + self.ki_pitch * self.i_pitch - self.kd_pitch * pitch_rate
        Ff, Fb = c - d, c + d
        self.saturated = not (self.f_min < Ff < self.f_max and self.f_min < Fb < self.f_max)
        return Ff, Fb
