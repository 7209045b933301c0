"""N rigs as one Gymnasium ``VectorEnv``, stepped by the batch kernel in one call.

``HelicopterVectorEnv(num_envs, **options)`` takes the options of ``HelicopterEnv`` and
behaves as ``gymnasium.vector.SyncVectorEnv`` over ``num_envs`` of them, step for step
(the tests compare observations, rewards, terminations, truncations and infos): sub-env
k is seeded ``seed + k`` by ``reset(seed=seed)`` (or by ``seed[k]`` from a list), keeps its
own random generator across autoresets, and ``options={"reset_mask": mask}`` resets only
some. Only the speed differs: one ``step_batch`` call for all rows instead of N Python
environments (``benchmarks/bench_gym.py``).

Autoreset (``autoreset_mode``, Gymnasium 1.x's three; ``metadata["autoreset_mode"]``):

* ``NEXT_STEP`` (default): the step after an episode ends resets that row, ignoring its
  action, and returns its first observation with reward 0, not terminated or truncated.
* ``SAME_STEP``: the ending step resets at once; ``info["final_obs"]`` and
  ``info["final_info"]`` (with masks ``_final_obs``, ``_final_info``) hold the last ones.
* ``DISABLED``: the caller resets ended rows with ``reset(options={"reset_mask": …})``;
  stepping one first is an error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..signals import DEFAULT_FMAX
from .rigs import EnvConfig, Rigs, observation_bounds

__all__ = ["HelicopterVectorEnv"]


class HelicopterVectorEnv(VectorEnv):
    """``num_envs`` UOTCS rigs (options: ``helicopter`` module docstring)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        plant="paper",
        task="fig11",
        period: float = 0.01,
        time_limit: float | None = None,
        f_max: float = DEFAULT_FMAX,
        weights: dict | None = None,
        params=None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
    ):
        self.config = EnvConfig(
            plant=plant, task=task, period=period, time_limit=time_limit, f_max=f_max, weights=weights, params=params
        )
        self._rigs = Rigs(num_envs, self.config)
        self.num_envs = self._rigs.n
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"unknown autoreset_mode {autoreset_mode!r}; valid: {[m.value for m in AutoresetMode]}"
            ) from None
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        low, high = observation_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float64)
        self.single_action_space = spaces.Box(0.0, self.config.f_max, shape=(2,), dtype=np.float64)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs
        self._ended = np.zeros(self.num_envs, dtype=bool)  # terminated or truncated at the last step
        self._started = False

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        """The seed of each row's generator (as ``SyncVectorEnv`` reports its sub-envs')."""
        return tuple(self._seeds)

    def _seed_rows(self, seed, rows: np.ndarray) -> None:
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + k for k in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed as a list needs num_envs = {self.num_envs} values, got {len(seeds)}")
        for k in np.flatnonzero(rows):
            # as Env.reset: a seed makes a new generator, None keeps the one there is
            if seeds[k] is not None or self._rngs[k] is None:
                self._rngs[k], self._seeds[k] = seeding.np_random(seeds[k])

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        rows = np.ones(self.num_envs, dtype=bool)
        if "reset_mask" in options:
            rows = options.pop("reset_mask")
            if (
                not isinstance(rows, np.ndarray)
                or rows.dtype != np.bool_
                or rows.shape != (self.num_envs,)
                or not rows.any()
            ):
                raise ValueError(
                    f"options['reset_mask'] must be a numpy bool array of shape ({self.num_envs},) "
                    "with at least one True"
                )
            if not self._started and not rows.all():
                raise ValueError("the first reset must reset every row (no reset_mask)")
        if options:
            raise ValueError(f"reset takes no options but reset_mask, got {sorted(options)}")
        self._seed_rows(seed, rows)
        self._rigs.restart(rows, self._rngs)
        self._ended[rows] = False
        self._started = True
        return self._rigs.obs.copy(), self._info(rows)

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2) (Ff, Fb in N), got {actions.shape}")
        rigs, ended = self._rigs, self._ended
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and ended.any():
            raise RuntimeError(
                f"rows {np.flatnonzero(ended).tolist()} have ended: reset them with "
                "reset(options={'reset_mask': ...}) before stepping (autoreset_mode DISABLED)"
            )
        restart = ended if mode == AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, dtype=bool)
        if restart.any():  # their actions are ignored: they only must not trip the finiteness check
            actions = np.where(restart[:, None], 0.0, actions)
        reward, terminated, truncated = rigs.step(actions)
        infos = {}
        if restart.any():
            rigs.restart(restart, self._rngs)
            reward[restart] = 0.0
            terminated[restart] = truncated[restart] = False
        if mode == AutoresetMode.SAME_STEP:
            done = terminated | truncated
            if done.any():
                final_obs = np.full(self.num_envs, None, dtype=object)
                for k in np.flatnonzero(done):
                    final_obs[k] = rigs.obs[k].copy()
                infos = {
                    "final_obs": final_obs,
                    "_final_obs": done.copy(),
                    "final_info": self._info(done),
                    "_final_info": done.copy(),
                }
                rigs.restart(done, self._rngs)
        self._ended = terminated | truncated
        infos.update(self._info(np.ones(self.num_envs, dtype=bool)))
        return rigs.obs.copy(), reward, terminated, truncated, infos

    def _info(self, rows: np.ndarray) -> dict:
        """The rows' info in the layout ``SyncVectorEnv`` builds (a value and a ``_key``
        mask per key; rows outside ``rows`` zero)."""
        out = {}
        every = rows.all()
        for key, value in self._rigs.info().items():
            if not every:
                value = np.where(rows.reshape((-1,) + (1,) * (value.ndim - 1)), value, 0.0)
            out[key], out[f"_{key}"] = value, rows.copy()
        return out
