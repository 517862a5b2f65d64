"""rhddp: Receding-Horizon Differential Dynamic Programming (Tassa, Erez & Smart, NIPS 2007).

Conventions shared by every module: tensors carry leading batch dimensions, then time (where
there is one), then the state/action dimension; ``n`` is the state dimension, ``m`` the action
dimension, ``N`` the horizon; rewards are maximized.
"""

from rhddp.coordinates import from_internal, internal_dim, internal_slices, to_internal
from rhddp.reward import internal_reward, reward_from_offset, swimmer_reward, target_reward
from rhddp.swimmer import Swimmer

__all__ = [
    "Swimmer",
    "from_internal",
    "internal_dim",
    "internal_reward",
    "internal_slices",
    "reward_from_offset",
    "swimmer_reward",
    "target_reward",
    "to_internal",
]
