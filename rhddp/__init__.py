"""rhddp: Receding-Horizon Differential Dynamic Programming (Tassa, Erez & Smart, NIPS 2007).

Conventions shared by every module (docs/design.md): tensors carry leading batch dimensions,
then time (where there is one), then the state/action dimension; ``n`` is the state
dimension, ``m`` the action dimension, ``N`` the horizon; rewards are maximized.

The paper's pipeline, in the order data flows through it::

    Swimmer -> SwimmerTask -> solve (DDPSettings) -> receding_horizon (RecedingSettings)
            -> build_library -> TrajectoryLibrary -> LibraryController (Limits) -> simulate

Everything from ``receding_horizon`` on is written against :class:`rhddp.system.System` (a
plant with its stored coordinates); the swimmer is one (:mod:`rhddp.swimmer.system`), the
cart-pole another (:mod:`rhddp.cartpole.system`); ``build_library`` is the swimmer's.

Names are imported lazily (PEP 562): ``import rhddp.ddp`` does not import the swimmer.
Importing the package sets ``OMP_WAIT_POLICY=PASSIVE`` unless the variable is set already
(:mod:`rhddp._threads`; too late for a process that imported torch before rhddp).
"""

# first, before anything imports torch: OMP_WAIT_POLICY=PASSIVE unless the user chose a policy
from rhddp import _threads  # noqa: F401
from rhddp._lazy import lazy_exports

_EXPORTS = {
    # the swimmer: physics, coordinates, reward, task
    "Swimmer": "rhddp.swimmer",
    "SwimmerTask": "rhddp.swimmer",
    "from_internal": "rhddp.swimmer",
    "internal_dim": "rhddp.swimmer",
    "internal_slices": "rhddp.swimmer",
    "to_internal": "rhddp.swimmer",
    "internal_reward": "rhddp.swimmer",
    "reward_from_offset": "rhddp.swimmer",
    "swimmer_reward": "rhddp.swimmer",
    "target_reward": "rhddp.swimmer",
    # the solver
    "solve": "rhddp.ddp",
    "DDPSettings": "rhddp.ddp",
    "DDPResult": "rhddp.ddp",
    "DDPStatus": "rhddp.ddp",
    "QModel": "rhddp.ddp",
    # receding horizon, library, control, closed loop
    "receding_horizon": "rhddp.receding",
    "RecedingSettings": "rhddp.settings",
    "build_library": "rhddp.swimmer.tasks",
    "library_settings": "rhddp.swimmer.tasks",
    "refine_library": "rhddp.refine",
    "MPCController": "rhddp.mpc",
    "TrajectoryLibrary": "rhddp.library",
    "LibraryController": "rhddp.controller",
    "Limits": "rhddp.settings",
    "simulate": "rhddp.simulate",  # the module, callable as its simulate()
    # what the method needs from a plant
    "System": "rhddp.system",
    "StoredCoordinates": "rhddp.system",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
