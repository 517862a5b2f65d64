"""The divergence study (paper §4, docs/studies/divergence.md) and its diagnostics, all of
them pipeline runs (``python -m experiments.run -m experiment=divergence_study sweep=...``)
read back through :mod:`experiments.readers`.

- :mod:`.sweep`: the study of the results page as the pipeline's four sweeps of
  ``experiment=divergence_study``, and its rows read back from the runs (:data:`.sweep.LIMITS`,
  the limit settings it labels its rows with);
- :mod:`.checks`: the study's checks as sweeps of the same preset (``sweep=divergence_check_*``);
- :mod:`.quotes`: the numbers the study page quotes from the diagnostics' JSON files;
- ``python -m analysis.studies.divergence``: the command line (:mod:`.__main__`: the sweeps,
  or ``--rlpy`` the RLPy/GRL variant's, ``experiment=divergence_rlpy``).

The diagnostics, one module and command each (``python -m
analysis.studies.divergence.<name>``): :mod:`.online_ceiling` (online receding-horizon DDP,
``experiment=divergence_online``), :mod:`.refine_check`, :mod:`.branch_check`,
:mod:`.fold_check`, :mod:`.jump_crossings` (the torque crossings under the angular-velocity
limit, taken apart from the steps of the episodes that crossed), :mod:`.limit_rules` (limit
rules that act before a joint is fast) and :mod:`.limited_library` (trajectories swum under
the limit).
"""

import os

# before any numba import, for every submodule too (Python runs this file first)
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # see benchmarks/bench_ddp.py
