"""Gymnasium environments of the swimmer task (paper §3; see ``docs/envs.md``).

Importing this package registers ``rhddp/Swimmer-v0``::

    import gymnasium as gym
    import rhddp.envs  # noqa: F401

    env = gym.make("rhddp/Swimmer-v0", n_links=5)
    envs = gym.make_vec("rhddp/Swimmer-v0", num_envs=1024, vectorization_mode="vector_entry_point",
                        n_links=10)

The single environment is :class:`SwimmerEnv`, the batched one :class:`SwimmerVectorEnv`.
"""

from __future__ import annotations

import gymnasium as gym

from rhddp.envs.core import EnvTask, TaskConfig
from rhddp.envs.swimmer_env import SwimmerEnv
from rhddp.envs.vector_env import SwimmerVectorEnv

ENV_ID = "rhddp/Swimmer-v0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="rhddp.envs.swimmer_env:SwimmerEnv",
        vector_entry_point="rhddp.envs.vector_env:SwimmerVectorEnv",
    )

__all__ = ["ENV_ID", "SwimmerEnv", "EnvTask", "SwimmerVectorEnv", "TaskConfig"]
