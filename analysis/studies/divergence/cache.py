"""The divergence study's files and their reuse: :func:`run` writes each link count and
seed's rows once (``d<links>_s<seed>.parquet``), the weight check's (``weights.parquet``),
``params.json`` and last ``done.json``; a file whose parameters match is reused, so an
interrupted study resumes, and a study can be run in parts (:data:`PER_FILE`). :func:`read`,
:func:`read_dirs`, :func:`read_weights` and :func:`params_of` are what the figure scripts
read."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path

import pandas as pd

from analysis.studies.divergence.measure import run_one, weight_check
from analysis.studies.divergence.study import Study
from experiments.rundir import atomic_path

log = logging.getLogger("analysis.studies.divergence")


def _json(value):
    return json.loads(json.dumps(value))  # as JSON reads it back (tuples become lists)


#: Fields a file's name holds (``d<links>_s<seed>``): studies differing only in these share
#: files, so a study can be run in parts (``--links 10 --seeds 2`` in another process).
PER_FILE = ("links", "seeds")


def _same(old: dict, new: dict, ignore: tuple[str, ...] = ()) -> bool:
    """The parameters of an earlier run equal ``new`` (but for ``ignore``); a field added to
    :class:`Study` since counts as equal when ``new`` has its default (what the earlier run
    did)."""
    defaults = _json(asdict(Study()))
    old = {**{k: v for k, v in defaults.items() if k not in old}, **old}
    return ({k: v for k, v in old.items() if k not in ignore}
            == {k: v for k, v in new.items() if k not in ignore})


def run(out: Path, study: Study | None = None, *, compute: bool = True) -> Path:
    """Run (or reuse) ``study`` (default ``Study()``) into ``out``; returns ``out``.
    ``compute=False``: nothing is computed, the files finished so far are marked for reading
    (``done.json`` with ``"partial": true``; the next call with ``compute=True`` completes
    the study)."""
    import torch

    study = Study() if study is None else study
    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    params = _json(asdict(study))
    pfile = out / "params.json"
    stored = json.loads(pfile.read_text()) if pfile.is_file() else None
    if stored is not None and not _same(stored, params, PER_FILE):
        for old in out.glob("d*_s*.parquet"):  # another study: its files are not ours
            old.unlink()
        stored = None
    union = dict(params)
    if stored is not None:  # the same study in parts: the files of every part
        union.update({k: sorted(set(stored.get(k, [])) | set(params[k])) for k in PER_FILE})
    pfile.write_text(json.dumps(union, indent=2) + "\n")
    done = out / "done.json"
    if done.is_file():
        marker = json.loads(done.read_text())
        if _same(marker.get("params", {}), params) and not marker.get("partial"):
            return out
    done.unlink(missing_ok=True)
    missing = []
    for d in study.links:  # fewest links first: early results while the rest runs
        for seed in study.seeds:
            path = out / f"d{d}_s{seed}.parquet"
            if path.is_file():
                continue
            if not compute:
                missing.append(path.name)
                continue
            df = run_one(study, d, seed, out)
            with atomic_path(path) as tmp:  # whole files only: an interrupted run resumes here
                df.to_parquet(tmp, index=False)
    weights = out / "weights.parquet"
    if study.weight_check and not weights.is_file() and compute:
        size = 21 if 21 in study.sizes else max(study.sizes)
        frames = [weight_check(study, d, study.seeds[0], size, out)
                  for d in study.links if d <= 5]
        if frames:
            with atomic_path(weights) as tmp:
                pd.concat(frames, ignore_index=True).to_parquet(tmp, index=False)
    df = read(out)
    col = "wall_s" if "wall_s" in df else "build_s"  # files of an earlier version: builds only
    wall = float(df.groupby(["n_links", "seed"])[col].first().sum())
    # the pipeline's completion marker: analysis.common.run_dirs then reads this directory
    done.write_text(json.dumps({"params": params, "wall_time_s": round(wall, 1),
                                "rows": len(df), "partial": bool(missing),
                                "missing": missing}, indent=2) + "\n")
    if missing:
        log.warning("divergence study %s drawn without %s (not computed yet)", out, missing)
    return out


def read(out: Path) -> pd.DataFrame:
    """Every episode row of the study in ``out``."""
    return read_dirs([out])


def read_dirs(dirs) -> pd.DataFrame:
    """Every episode row of the studies in ``dirs``."""
    files = [p for d in dirs for p in sorted(Path(d).glob("d*_s*.parquet"))]
    if not files:
        raise SystemExit(f"no divergence-study files in {[str(d) for d in dirs]}")
    return pd.concat([pd.read_parquet(p) for p in files], ignore_index=True)


def read_weights(dirs) -> pd.DataFrame | None:
    """The target-weight check's rows (None if no study in ``dirs`` has one)."""
    files = [Path(d) / "weights.parquet" for d in dirs if (Path(d) / "weights.parquet").is_file()]
    return pd.concat([pd.read_parquet(p) for p in files], ignore_index=True) if files else None


def params_of(dirs) -> dict:
    """The :class:`Study` parameters of the first of ``dirs``."""
    return json.loads((Path(list(dirs)[0]) / "params.json").read_text())
