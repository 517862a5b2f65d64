"""The d-link swimmer (docs/design.md §2, §3): physics, internal coordinates, reward, task.

- physics: ``params`` (the defaults, torch-free), ``model`` (:class:`Swimmer`: parameters,
  validation, stepping, backend dispatch), ``constants`` (:class:`SwimmerConstants`, the derived
  constants that ``dynamics``, ``geometry`` and ``kernel`` take), ``dynamics`` (the torch
  equations of motion), ``geometry`` (kinematics and energies), ``kernel`` (the same equations
  compiled by numba, reached through ``Swimmer.kernel``);
- task: ``coordinates`` (internal coordinates), ``reward`` (eq. 8), ``task``
  (:class:`SwimmerTask`, a DDP problem), ``hooks`` (its compiled solver hooks);
- closed loop: ``divergence`` (the one divergence check);
- the method's view of it: ``system`` (:class:`SwimmerSystem`, the swimmer as a
  :class:`rhddp.system.System`, registered for :func:`rhddp.system.as_system`), ``tasks``
  (the library's starts and targets, :func:`build_library`).

Names are imported lazily (PEP 562): ``import rhddp.swimmer.params`` does not import torch.
"""

from rhddp._lazy import lazy_exports
from rhddp.system import register_adapter

# the method's functions take a Swimmer itself (rhddp.system.as_system)
register_adapter("rhddp.swimmer.model.Swimmer", "rhddp.swimmer.system:SwimmerSystem")

_EXPORTS = {
    # defaults (torch-free)
    "SwimmerParams": ".params",
    "RewardWeights": ".params",
    "DivergenceBounds": ".params",
    "CX": ".params",
    "CU": ".params",
    # the physical model
    "Swimmer": ".model",
    "BACKENDS": ".model",
    # internal coordinates
    "internal_dim": ".coordinates",
    "internal_slices": ".coordinates",
    "to_internal": ".coordinates",
    "from_internal": ".coordinates",
    # reward
    "target_reward": ".reward",
    "target_reward_derivatives": ".reward",
    "action_cost": ".reward",
    "reward_from_offset": ".reward",
    "swimmer_reward": ".reward",
    "internal_reward": ".reward",
    # the task
    "SwimmerTask": ".task",
    # when a simulated swimmer has diverged
    "Divergence": ".divergence",
    "check_divergence": ".divergence",
    # the swimmer as the method's system; its tasks
    "SwimmerSystem": ".system",
    "swimmer_metadata": ".system",
    "apply_limits": ".system",
    "base_task": ".tasks",
    "sample_tasks": ".tasks",
    "branch_tasks": ".tasks",
    "branch_starts": ".tasks",
    "branch_min_step": ".tasks",
    "build_library": ".tasks",
    "library_settings": ".tasks",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
