"""The divergence study (paper §4, docs/studies/divergence.md) and its diagnostics.

The study, in modules by role:

- :mod:`.study`: what a study runs (:class:`Study`; :data:`MAIN`, the results page's;
  :data:`QUICK`; :data:`RLPY`, the RLPy/GRL variant as this machinery ran it) and which
  trajectories each library holds (:func:`schedule`, :func:`extras`);
- :mod:`.libraries`: the pooled and refined libraries (:mod:`experiments.library_builder`);
- :mod:`.episodes`: one library on the study's episodes, and the blow-up check;
- :mod:`.measure`: every configuration of one link count and seed, the weight check;
- :mod:`.cache`: the study's files, their reuse and resumption, and reading them back;
- :mod:`.sweep`: the study of the results page as the pipeline's four sweeps of
  ``experiment=divergence_study``, and its rows read back from the runs;
- ``python -m analysis.studies.divergence``: the command line (:mod:`.__main__`: the sweeps,
  or ``--rlpy`` the RLPy/GRL variant's, ``experiment=divergence_rlpy``: pipeline runs too).

The diagnostics, one module and command each (``python -m
analysis.studies.divergence.<name>``):

- pipeline runs, read through :mod:`experiments.readers`: :mod:`.online_ceiling` (online
  receding-horizon DDP, ``experiment=divergence_online``), :mod:`.refine_check`,
  :mod:`.branch_check` and :mod:`.fold_check` (the sweeps of :mod:`.checks`,
  ``sweep=divergence_check_*``);
- still on the study's older machinery above (:mod:`.study`, :mod:`.libraries`,
  :mod:`.episodes`, :mod:`.cache`), each needing something the pipeline does not have:
  :mod:`.jump_crossings` (per-step records of chosen episodes), :mod:`.limit_rules` (limit
  rules that act before a joint is fast) and :mod:`.limited_library` (trajectories swum
  under the limit).
"""

import os

# before any numba import, for every submodule too (Python runs this file first)
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # see benchmarks/bench_ddp.py

from analysis.studies.divergence.cache import (  # noqa: E402
    params_of,
    read,
    read_dirs,
    read_weights,
    run,
)
from analysis.studies.divergence.study import (  # noqa: E402
    BASES,
    LIMITS,
    MAIN,
    QUICK,
    RLPY,
    Study,
    extras,
    schedule,
)

__all__ = ["BASES", "LIMITS", "MAIN", "QUICK", "RLPY", "Study", "extras", "params_of", "read",
           "read_dirs", "read_weights", "run", "schedule"]
