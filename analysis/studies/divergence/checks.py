"""The divergence study's library checks as pipeline sweeps (docs/studies/divergence.md):
libraries built another way than the study's, on the study's episodes, each a sweep of
``experiment=divergence_study`` with its own name (its runs under ``<out>/run/<name>/``, apart
from the study's):

- ``divergence_check_rest`` (``conf/sweep/divergence_check_rest.yaml``): the base and 20 rest
  starts, no refinement (the study's rest starts, read from the trajectory store);
- ``divergence_check_branch``: the base, 10 rest starts and 10 branches
  (``library.branch_fraction=0.5``);
- ``divergence_check_random``: the study's growth, its refined starts at uniformly drawn
  training episodes (``library.refine_pick=random``);
- ``divergence_check_fold``: the study's 10-link libraries of seed 0 with other folds of the
  policy's angle difference (``evaluate.fold_from``, ``evaluate.fold``);
- ``divergence_check_crossings``: the study's 10-link libraries under the angular-velocity
  limit, with the study's bounds and with the torque bound lifted, the steps of the episodes
  whose torque crossed 100 N m kept (:mod:`.jump_crossings`);
- ``divergence_check_limit_rules`` and ``divergence_check_torque_substeps``: other rules of
  the angular-velocity limit (``evaluate.limit_rule``), and torque-limited single
  trajectories in 1 and 5 RK4 substeps (:mod:`.limit_rules`);
- ``divergence_check_limited``: libraries swum under the angular-velocity limit
  (``library.limits``) against the study's (:mod:`.limited_library`).

:func:`run` runs (or resumes) them through the pipeline (``python -m experiments.run -m``,
the joblib launcher, one process per core; a complete multirun is stamped as
:mod:`analysis.all` stamps the study's) and :func:`rows` reads one back as the study's rows
(:func:`analysis.studies.divergence.sweep.read`). :mod:`.refine_check` and :mod:`.branch_check`
and :mod:`.fold_check` compare them with each other and with the study's own libraries.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

CHECKS = ("divergence_check_rest", "divergence_check_branch", "divergence_check_random",
          "divergence_check_fold", "divergence_check_crossings", "divergence_check_limit_rules",
          "divergence_check_torque_substeps", "divergence_check_limited")


def command(name: str, out: Path, jobs: int, extra: tuple[str, ...] = ()) -> list[str]:
    """The multirun of check ``name`` (:data:`CHECKS`) into ``out``; ``extra``: overrides after
    the sweep's (a smaller check)."""
    if name not in CHECKS:
        raise ValueError(f"check must be one of {CHECKS}, got {name!r}")
    from analysis.studies.divergence.sweep import launcher

    return [sys.executable, "-m", "experiments.run", "-m", "experiment=divergence_study",
            f"sweep={name}", *extra, f"out_dir={out}", "runtime.threads=1", *launcher(jobs)]


def sweep_dir(name: str, out: Path) -> Path:
    return Path(out) / "run" / name


def run(names, out: Path, jobs: int | None = None, extra: tuple[str, ...] = ()) -> None:
    """Run (or reuse) the checks ``names`` (``extra`` overrides each); each multirun's log
    goes to ``<out>/analysis/<name>.log`` (:func:`analysis.all._multirun`)."""
    from analysis.all import _multirun
    from analysis.studies.divergence import sweep

    jobs = sweep.jobs() if jobs is None else jobs
    for name in names:
        _multirun(command(name, out, jobs, tuple(extra)), Path(out) / "analysis" / f"{name}.log",
                  f"the check {name}", sweep_dir(name, out))


def runs(name: str, out: Path) -> list[tuple[Path, object]]:
    """Check ``name``'s finished runs and their validated configs
    (:func:`experiments.readers.run_config`), in order."""
    from experiments.readers import finished_runs, run_config

    return [(r, run_config(r)) for r in finished_runs([sweep_dir(name, out)])]


def rows(name: str, out: Path, keys: tuple[str, ...] = ()) -> pd.DataFrame:
    """Check ``name``'s episodes as the study's rows (one RK4 substep, target weight 1), with
    a column per dotted config key of ``keys`` (``evaluate.fold_from``: ``fold_from``) read
    from each run's validated config (:func:`runs`)."""
    import operator

    from analysis.studies.divergence import sweep
    from experiments.readers import read_done

    df = sweep.read([sweep_dir(name, out)])
    if not keys:
        return df
    by_hash = {read_done(r)["config_hash"]: [operator.attrgetter(k)(c) for k in keys]
               for r, c in runs(name, out)}
    for i, k in enumerate(keys):
        df[k.rsplit(".", 1)[-1]] = [by_hash[h][i] for h in df.config_hash]
    return df


def study_rows(out: Path) -> pd.DataFrame:
    """The study's own rows (``<out>/run/divergence_study``)."""
    from analysis.studies.divergence import sweep

    return sweep.read([sweep.sweep_dir(out, "")])


def summary(df: pd.DataFrame) -> dict[str, float | int]:
    """Episodes, diverged and reached counts of rows ``df``."""
    return {"episodes": int(len(df)), "diverged": int(df.diverged.sum()),
            "reached": int(df.reached.sum())}
