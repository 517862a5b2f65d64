"""Run directories: completion marker, skip-if-finished, error records, atomic writes.

A run directory (Hydra's ``hydra.run.dir`` / ``hydra.sweep.dir/subdir``, named by
:func:`experiments.config.run_key`, so the same config always lands in the same place) holds:

- ``done.json``: the completion marker, written **last** (atomically): run id, config hash,
  wall time, a summary of the results. A run whose directory has it is skipped.
- ``error.txt``: the traceback of a run that raised; in a sweep the other runs go on.
- ``attempts/<k>/``: what an earlier, unfinished attempt (killed, or failed) had left; a new
  attempt moves it there before starting, so nothing is overwritten.
- Hydra's own ``.hydra/`` and ``<entry point>.log`` (the log is appended to).

Every output file is written to a temporary name in the same directory and renamed into
place (:func:`atomic_path`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
import traceback
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from experiments.config import config_hash

log = logging.getLogger(__name__)

DONE = "done.json"
ERROR = "error.txt"
ATTEMPTS = "attempts"


@dataclass(frozen=True)
class RunContext:
    """Where a run writes and how it is identified.

    dir: the run directory; run_id: ``<name>/<run directory name>``, the ``run_id`` column;
    config_hash: :func:`experiments.config.config_hash`; multirun: part of a sweep (a
    failure is then recorded and not raised).
    """

    dir: Path
    run_id: str
    config_hash: str
    multirun: bool


def context(cfg: DictConfig, output_dir: str | os.PathLike | None = None) -> RunContext:
    """The run's context: ``output_dir`` if given (tests), else Hydra's output directory."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    multirun = False
    if output_dir is None:
        hc = HydraConfig.get()
        output_dir = hc.runtime.output_dir
        multirun = hc.mode == RunMode.MULTIRUN
    out = Path(output_dir)
    return RunContext(dir=out, run_id=f"{cfg.name}/{out.name}", config_hash=config_hash(cfg),
                      multirun=multirun)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # A fresh name, not a file: the writer creates it (with the usual permissions).
    tmp = path.parent / f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def write_text(path: str | os.PathLike, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: str | os.PathLike, data: dict[str, Any]) -> Path:
    return write_text(path, json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")


def _keep(p: Path) -> bool:
    """Files of the current attempt that Hydra wrote before the task started."""
    return p.name in (".hydra", ATTEMPTS) or (p.is_file() and p.suffix == ".log")


def archive_attempt(run_dir: Path) -> Path | None:
    """Move an unfinished earlier attempt's files into ``attempts/<k>/``; return that folder."""
    leftovers = [p for p in run_dir.iterdir() if not _keep(p)] if run_dir.is_dir() else []
    if not leftovers:
        return None
    root = run_dir / ATTEMPTS
    root.mkdir(exist_ok=True)
    k = 1 + max((int(p.name) for p in root.iterdir() if p.name.isdigit()), default=0)
    dest = root / str(k)
    dest.mkdir()
    for p in leftovers:
        p.replace(dest / p.name)
    log.warning("moved an unfinished earlier attempt's files to %s", dest)
    return dest


def finished(run_dir: Path) -> dict[str, Any] | None:
    """The completion marker's content, or None if the run has not finished."""
    marker = Path(run_dir) / DONE
    if not marker.is_file():
        return None
    return json.loads(marker.read_text())


def guarded(ctx: RunContext, work: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """Run ``work`` once per run directory, with the completion marker written last.

    1. If the directory holds a finished run of the same config, skip (return its marker).
       A finished run of another config there is an error; nothing is touched.
    2. Move an unfinished attempt's files into ``attempts/<k>/``.
    3. Call ``work()``, which writes the outputs and returns a JSON-able summary.
    4. On an exception: write ``error.txt``; raise it in a single run, return a summary with
       ``status: failed`` in a sweep (so the sweep goes on).
    5. Write ``done.json`` and return its content.
    """
    ctx.dir.mkdir(parents=True, exist_ok=True)
    done = finished(ctx.dir)
    if done is not None:
        if done.get("config_hash") == ctx.config_hash:
            log.info("run %s already finished (%s): skipping", ctx.run_id, ctx.dir / DONE)
            return {**done, "skipped": True}
        msg = (f"{ctx.dir} holds a finished run of another config (hash "
               f"{done.get('config_hash')}, this one {ctx.config_hash}); not touching it")
        if not ctx.multirun:
            raise RuntimeError(msg)
        log.error(msg)
        return {"status": "failed", "run_id": ctx.run_id, "error": msg}
    archive_attempt(ctx.dir)
    tic = time.perf_counter()
    try:
        summary = work()
    except Exception as exc:
        write_text(ctx.dir / ERROR, f"run {ctx.run_id} failed at {time.strftime('%c')}\n\n"
                   + traceback.format_exc())
        log.error("run %s failed: %s: %s (traceback in %s)", ctx.run_id, type(exc).__name__,
                  exc, ctx.dir / ERROR)
        if not ctx.multirun:
            raise
        return {"status": "failed", "run_id": ctx.run_id, "error": f"{type(exc).__name__}: {exc}"}
    done = {"status": "done", "run_id": ctx.run_id, "config_hash": ctx.config_hash,
            "wall_time_s": round(time.perf_counter() - tic, 3),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **summary}
    write_json(ctx.dir / DONE, done)
    return done
