"""The rig as a Gymnasium environment: ``UOTCS/Helicopter-v0``.

The agent is the controller of fig. 3b: every controller period ``h`` it reads the rig and
sets the two motor thrusts, which the simulator holds for ``h`` (zero-order hold, RK4 at
2 ms), exactly as ``simulation.simulate`` flies a controller.

Action: (Ff, Fb), the front and back motor thrusts [N], a Box in [0, f_max]² (f_max =
0.5 N by default). A value outside is clipped, like the rig's saturation block.

Observation (float64, the simulator's precision; ``gymnasium.wrappers.DtypeObservation``
gives float32 if a learner wants it). On ``plant="bench"`` the angles and rates are what
the bench's encoders give (quantised angles, filtered-difference rates), as a bench
controller sees them; on ``"paper"`` they are exact.

=====  ===============  =======  ==================  ==============================================
index  name             unit     bounds              meaning
=====  ===============  =======  ==================  ==============================================
0      travel           rad      [−π, π)             wrapped: the rig turns freely about its post
1      elevation        rad      ±(45° + 1°)         the stops at ±45° (+1°: an encoder count)
2      pitch            rad      ±(60° + 1°)         the stops at ±60°
3–5    travel_rate,     rad/s    unbounded           as read
       elevation_rate,
       pitch_rate
6      elevation_error  rad      ±(45° + 46°)        setpoint − elevation
7      pitch_error      rad      ±(45° + 61°)        setpoint − pitch
=====  ===============  =======  ==================  ==============================================

Reward of a step, from the true state at its end and the setpoint held over it, errors
e [rad], the clipped command u [N]::

    r = −h · (w_elevation e_ε² + w_pitch e_θ² + w_effort (Ff² + Fb²))   − w_stop · (T − t) if terminated

so an episode's return approximates −∫ cost dt and does not depend on ``h``. Defaults
(``weights`` overrides any of them): w_elevation = w_pitch = 1 /rad², w_effort = 0.1 /N²
(the ≈ 0.1 N per motor that holds the rig level then costs 0.002 /s, a tie-breaker beside
the step's 0.27 /s at the start), w_stop = 1 /s: ending at a stop costs each second lost
as if the rig were 57° off, so crashing early never pays.

Termination: an angle at a mechanical stop (``model.limits.LAB_STOPS``: elevation ±45°,
pitch ±60°; checked at each controller sample) or a non-finite state (the state is then
left at its last finite value). Truncation: at the time limit T.

Options (constructor keywords, also through ``gymnasium.make``):

===========  =========  ============================================================================
option       default    meaning
===========  =========  ============================================================================
plant        "paper"    "paper" (ideal rig) or "bench" (50 ms rotor lag, dead zone, encoders:
                        ``model.bench.PLANTS``), or a ``model.bench.Plant``
task         "fig11"    "fig11" (elevation −30° → 0° from rest, the fig. 11 rig) or "random"
                        (random setpoints every 5 s); ``envs.tasks``
period       0.01       controller period h [s], a whole multiple of 2 ms (0.01 s = 5 RK4 steps)
time_limit   by task    T [s], the episode's length: 25 s for fig11, 20 s for random
f_max        0.5        thrust limit per motor [N]
weights      see above  reward weights {"elevation", "pitch", "effort", "stop"}
params       fig. 11    a ``Params``: another rig (default: Lw balanced at −30°)
===========  =========  ============================================================================

``reset(seed=…)`` makes an episode reproducible (only the random task draws anything).
``info`` holds ``t_s`` [s], ``state`` (the true state, 6, rad and rad/s) and ``setpoint``
(elevation, pitch) [rad].
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..signals import DEFAULT_FMAX
from .rigs import EnvConfig, Rigs, observation_bounds

__all__ = ["HelicopterEnv"]


class HelicopterEnv(gym.Env):
    """One UOTCS rig (module docstring: spaces, reward, options)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        plant="paper",
        task="fig11",
        period: float = 0.01,
        time_limit: float | None = None,
        f_max: float = DEFAULT_FMAX,
        weights: dict | None = None,
        params=None,
    ):
        self.config = EnvConfig(
            plant=plant, task=task, period=period, time_limit=time_limit, f_max=f_max, weights=weights, params=params
        )
        low, high = observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = spaces.Box(0.0, self.config.f_max, shape=(2,), dtype=np.float64)
        self._rigs = Rigs(1, self.config)
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"HelicopterEnv.reset takes no options, got {sorted(options)}")
        self._rigs.restart(np.ones(1, dtype=bool), [self.np_random])
        self._started = True
        return self._rigs.obs[0].copy(), self._info()

    def step(self, action):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        u = np.asarray(action, dtype=float)
        if u.shape != (2,):
            raise ValueError(f"action must be 2 thrusts (Ff, Fb) in N, got shape {u.shape}")
        reward, terminated, truncated = self._rigs.step(u[None])
        return self._rigs.obs[0].copy(), float(reward[0]), bool(terminated[0]), bool(truncated[0]), self._info()

    def _info(self) -> dict:
        return {k: (v[0].copy() if np.ndim(v) > 1 else float(v[0])) for k, v in self._rigs.info().items()}
