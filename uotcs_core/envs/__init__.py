"""The rig as a Gymnasium environment (docs/gym.md): ``UOTCS/Helicopter-v0``.

A layer above the simulation: it uses the model, the simulation and the fig. 11 scenario,
and nothing in the lab imports it, so the lab never needs Gymnasium. Gymnasium comes
with the ``gym`` extra (``pip install 'uotcs-lab[gym]'``).

Importing this package registers the id (``register_envs``), so either of::

    import gymnasium as gym
    env = gym.make("uotcs_core.envs:UOTCS/Helicopter-v0")          # imports, then makes

    import uotcs_core.envs
    env = gym.make("UOTCS/Helicopter-v0", plant="bench")
    envs = gym.make_vec("UOTCS/Helicopter-v0", num_envs=1024)        # the native vector env

works. ``register_envs`` is also this package's ``gymnasium.envs`` entry point (pyproject),
the plugin group that Gymnasium before 1.0 loaded by itself at import.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # the lab never gets here; say what to install
    raise ImportError(
        "uotcs_core.envs needs Gymnasium, which the lab does not install: "
        "pip install 'uotcs-lab[gym]'  (or: pip install 'gymnasium>=1.0')"
    ) from exc

from .helicopter import HelicopterEnv
from .rigs import DEFAULT_WEIGHTS, OBSERVATION_NAMES, OBSERVATION_UNITS, EnvConfig, observation
from .tasks import TASKS
from .vector import HelicopterVectorEnv

__all__ = [
    "ENV_ID",
    "HelicopterEnv",
    "HelicopterVectorEnv",
    "register_envs",
    "EnvConfig",
    "observation",
    "OBSERVATION_NAMES",
    "OBSERVATION_UNITS",
    "DEFAULT_WEIGHTS",
    "TASKS",
]

ENV_ID = "UOTCS/Helicopter-v0"


def register_envs() -> None:
    """Register ``UOTCS/Helicopter-v0`` (single and vector entry points); idempotent."""
    if ENV_ID in gymnasium.registry:
        return
    # No max_episode_steps: the environment truncates at its own time limit (an option).
    gymnasium.register(
        id=ENV_ID,
        entry_point="uotcs_core.envs.helicopter:HelicopterEnv",
        vector_entry_point="uotcs_core.envs.vector:HelicopterVectorEnv",
    )


register_envs()
