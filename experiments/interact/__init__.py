"""Real-time interaction (issue 7): drag the target with the mouse, the swimmer follows.

    python -m experiments.interact                          # 3 links, library built on start
    python -m experiments.interact swimmer.n_links=5 library.file=path/to/library.npz
    python -m experiments.interact controller=mpc limits.enabled=true record=session.rrd

Keys: space pause, r reset, + / - speed, l limits, m controller, c clear trail, q quit.
Config: ``conf/interact.yaml`` (schema :class:`InteractConfig`, registered in Hydra's
ConfigStore as ``interact_schema`` on import). See docs/interact.md.

The session logic is the library's (:mod:`rhddp.interact`); this package is the app:

- :mod:`~experiments.interact.config`: the config schema, composition and validation;
- :mod:`~experiments.interact.build`: the swimmer, library, session and camera of a config;
- :mod:`~experiments.interact.bindings`: what the mouse and the keys do, the speed steps;
- :mod:`~experiments.interact.camera`: the visible world box that follows the swimmer;
- :mod:`~experiments.interact.view`: the matplotlib window (imports matplotlib);
- :mod:`~experiments.interact.recorder`: the Rerun recording (imports rerun);
- :mod:`~experiments.interact.app`: ``run(cfg)``; ``__main__``: the ``@hydra.main`` wrapper.
"""

from experiments.interact.app import run
from experiments.interact.bindings import KEYS, SPEEDS, Bindings
from experiments.interact.build import load_library, make_camera, make_session, make_swimmer
from experiments.interact.camera import Camera
from experiments.interact.config import ControllerMode, InteractConfig, compose_spec, validate

__all__ = [
    "KEYS", "SPEEDS", "Bindings", "Camera", "ControllerMode", "InteractConfig", "compose_spec",
    "load_library", "make_camera", "make_session", "make_swimmer", "run", "validate",
]
