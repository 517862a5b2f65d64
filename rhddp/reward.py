"""Compatibility path: the swimmer's reward lives in :mod:`rhddp.swimmer.reward`."""

from rhddp.swimmer.reward import (
    CU,
    CX,
    action_cost,
    internal_reward,
    reward_from_offset,
    swimmer_reward,
    target_reward,
    target_reward_derivatives,
)

__all__ = ["CU", "CX", "action_cost", "internal_reward", "reward_from_offset", "swimmer_reward",
           "target_reward", "target_reward_derivatives"]
