"""Batched DDP with derivative or collocation Q-models (docs/design.md §4, paper §2.2).

Self-contained: nothing here imports the swimmer. A problem is anything that satisfies
:class:`Problem` (see :mod:`rhddp.ddp.problem` for the optional capabilities). Names are
imported lazily (PEP 562): ``rhddp.ddp.settings`` can be read without importing torch.
"""

from rhddp._lazy import lazy_exports

_EXPORTS = {
    "DDPHistory": ".result",
    "DDPResult": ".result",
    "DDPStatus": ".result",
    "solve": ".solver",
    "ModelCache": ".cache",
    "DDPSettings": ".settings",
    "QModel": ".settings",
    "Problem": ".problem",
    "LinearQuadraticProblem": ".problem",
    "StepJacobians": ".problem",
    "RewardDerivatives": ".problem",
    "FinalRewardDerivatives": ".problem",
    "Restrictable": ".problem",
    "OpenLoopRollout": ".problem",
    "PolicyRollout": ".problem",
    "CloudSamples": ".problem",
    "capability": ".problem",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
