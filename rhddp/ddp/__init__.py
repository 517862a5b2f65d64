"""Batched DDP with derivative or collocation Q-models (DESIGN §4, paper §2.2)."""

from rhddp.ddp.solver import DDPHistory, DDPResult, DDPSettings, DDPStatus, ModelCache, solve

__all__ = ["DDPHistory", "DDPResult", "DDPSettings", "DDPStatus", "ModelCache", "solve"]
