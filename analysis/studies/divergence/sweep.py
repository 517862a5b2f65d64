"""The divergence study as the pipeline's sweeps (``experiment=divergence_study``,
docs/pipeline.md "The divergence study"): what :mod:`analysis.all` runs (:func:`commands`) and
the study's table read back from the runs' episodes tables through :mod:`experiments.readers`
(:func:`read`), in the columns the figure script :mod:`analysis.divergence` draws from.

    python -m experiments.run -m experiment=divergence_study sweep=divergence_study
    python -m experiments.run -m experiment=divergence_study sweep=divergence_study_substeps
    python -m experiments.run -m experiment=divergence_study sweep=divergence_study_raw
    python -m experiments.run -m experiment=divergence_study sweep=divergence_study_weights

The rows of :func:`read` (one per episode of a main-grid run): ``n_links``, ``seed`` (the
library seed), ``base``, ``library_size``, ``metric``, ``limits`` (a label of
:data:`LIMITS`), ``episode``, ``diverged``, ``reason``
(a :class:`rhddp.system.Divergence` code), ``diverged_step``, ``reached``, ``final_distance``,
``blow_up``, ``blow_up_reason`` and, for the runs without limits in the folded metric, the
same episodes' ``diverged_substeps`` and ``blow_up_substeps`` with the plant in 5 substeps.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

#: The study's sweeps, in the order :func:`commands` runs them (the grid, then its checks,
#: the smallest first).
SWEEPS = ("divergence_study", "divergence_study_weights", "divergence_study_raw",
          "divergence_study_substeps")
#: The preset's name, the run directories' parent: ``<out_dir>/run/<NAME><suffix>/``.
NAME = "divergence_study"
#: The study's limit settings, ``(label, torque limit, joint angular-velocity limit)``: the
#: ``limits`` group's ``none``, ``angular_velocity`` and ``torque`` (conf/limits/).
LIMITS = (("none", None, None), ("angular velocity 2 rad/s", None, 2.0),
          ("torque 10 N m", 10.0, None))


def jobs() -> int:
    """Processes side by side for the study's multiruns: ``RHDDP_STUDY_JOBS``, else one per
    core."""
    return int(os.environ.get("RHDDP_STUDY_JOBS", os.cpu_count() or 1))


def launcher(jobs: int) -> list[str]:
    """The launcher overrides of a multirun of ``jobs`` processes: the joblib launcher, or
    (``jobs`` 1) the basic one, in one process."""
    return ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={jobs}"] if jobs > 1 else []


def commands(overrides: Sequence[str], suffix: str, out: Path, *, jobs: int = 2
             ) -> list[list[str]]:
    """The four Hydra multiruns of a profile: ``python -m experiments.run -m
    experiment=divergence_study sweep=<each>`` with the profile's ``overrides``, named
    ``divergence_study<suffix>`` under ``out``, on the joblib launcher with ``jobs`` processes
    (1: the basic launcher, in one process)."""
    return [[sys.executable, "-m", "experiments.run", "-m", f"experiment={NAME}",
             f"sweep={sw}", *overrides, f"name={NAME}{suffix}", f"out_dir={out}",
             "runtime.threads=1", *launcher(jobs)] for sw in SWEEPS]


def sweep_dir(out: Path, suffix: str) -> Path:
    return Path(out) / "run" / f"{NAME}{suffix}"


def _limits_label(torque: float, angvel: float) -> str:
    for label, t, w in LIMITS:
        if ((t is None and math.isnan(torque)) or t == torque) and \
                ((w is None and math.isnan(angvel)) or w == angvel):
            return label
    return f"torque {torque} N m, angular velocity {angvel} rad/s"


def _codes(messages: pd.Series) -> np.ndarray:
    from rhddp.system import Divergence

    code = {d.message: int(d) for d in Divergence}
    return messages.map(lambda m: code.get(m, 0)).to_numpy(np.int64)


def _episodes(dirs: Iterable[str | os.PathLike]) -> pd.DataFrame:
    from experiments.readers import finished_runs, read_runs

    runs = finished_runs(dirs)
    if not runs:
        raise SystemExit(f"no finished divergence-study runs in {[str(d) for d in dirs]}")
    df = read_runs(runs, "episodes")
    # the same config in two sweeps (a check repeating a main-grid run): one copy
    return df.drop_duplicates(["config_hash", "episode"], ignore_index=True)


def _frame(df: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame({
        "n_links": df.n_links.to_numpy(), "seed": df.library_seed.to_numpy(),
        "base": df.library_base.to_numpy(), "library_size": df.library_size.to_numpy(),
        "metric": df.metric.to_numpy(),
        "limits": [_limits_label(t, w) for t, w in
                   zip(df.torque_limit, df.angular_velocity_limit, strict=True)],
        "episode": df.episode.to_numpy(), "diverged": df.diverged.to_numpy(bool),
        "reason": _codes(df.reason), "diverged_step": df.diverged_step.to_numpy(),
        "reached": np.isfinite(df.time_to_target.to_numpy()),
        "final_distance": df.final_distance.to_numpy(), "blow_up": df.blow_up.to_numpy(bool),
        "blow_up_reason": _codes(df.blow_up_reason), "substeps": df.substeps.to_numpy(),
        "target_weight": df.target_weight.to_numpy(), "config_hash": df.config_hash.to_numpy(),
    })


KEY = ["n_links", "seed", "base", "library_size", "metric", "limits", "episode"]


def read(dirs: Iterable[str | os.PathLike]) -> pd.DataFrame:
    """The study's rows (module docstring) from the sweep directories ``dirs``."""
    f = _frame(_episodes(list(dirs)))
    plain = f.substeps == f.substeps.min()
    main = f[plain & (f.target_weight == 1.0)].drop(columns=["substeps", "target_weight"])
    fine = f[~plain & (f.target_weight == 1.0)][[*KEY, "diverged", "blow_up"]].rename(
        columns={"diverged": "diverged_substeps", "blow_up": "blow_up_substeps"})
    out = main.merge(fine, on=KEY, how="left") if len(fine) else main
    return out.reset_index(drop=True)


def read_weights(dirs: Iterable[str | os.PathLike]) -> pd.DataFrame | None:
    """The target-weight check's rows (``target_weight`` and ``metric`` columns): the runs of
    ``sweep=divergence_study_weights`` (None if there are none)."""
    f = _frame(_episodes(list(dirs)))
    w = f[f.target_weight != 1.0]
    if w.empty:
        return None
    size, links = int(w.library_size.iloc[0]), set(w.n_links)
    keep = ((f.library_size == size) & f.n_links.isin(links) & (f.seed == w.seed.iloc[0])
            & (f.base == w.base.iloc[0]) & (f.limits == w.limits.iloc[0])
            & f.metric.isin(set(w.metric)) & (f.substeps == f.substeps.min()))
    return f[keep].reset_index(drop=True)


def params(dirs: Iterable[str | os.PathLike]) -> dict:
    """The study's parameters (the names the figure script and the pages read):
    its factors from the rows, its episodes and receding steps from a run's ``config.yaml``."""
    from experiments.readers import finished_runs

    dirs = list(dirs)
    runs = finished_runs(dirs)
    cfg = yaml.safe_load((runs[0] / "config.yaml").read_text())
    df = read(dirs)
    metrics = sorted(set(df.metric) - {"raw"}, key=lambda m: (m != "folded", m))
    return {
        "links": sorted(int(v) for v in df.n_links.unique()),
        "seeds": sorted(int(v) for v in df.seed.unique()),
        "bases": [b for b in ("ahead", "aside", "behind") if b in set(df.base)],
        "sizes": sorted(int(v) for v in df.library_size.unique()),
        "horizon": cfg["receding"]["horizon"], "receding_steps": cfg["receding"]["steps"],
        "episodes": cfg["evaluate"]["episodes"], "episode_steps": cfg["evaluate"]["steps"],
        "jump_steps": list(cfg["targets"]["jump_steps"]), "metrics": metrics,
        "refine": cfg["library"]["refine_fraction"] > 0, "branches": False,
        "grow": list(cfg["library"]["grow"]),
        "refine_fraction": cfg["library"]["refine_fraction"],
    }
