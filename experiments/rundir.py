"""Run directories: completion marker, skip-if-finished, error records, atomic writes.

A run directory (Hydra's ``hydra.run.dir`` / ``hydra.sweep.dir/subdir``, named by
:func:`experiments.config.run_key`, so the same config always lands in the same place) holds:

- ``done.json``: the completion marker, written **last** (atomically): run id, config hash,
  wall time, a summary of the results. A run whose directory has it is skipped.
- ``error.txt``: the traceback of a run that raised; in a sweep the other runs go on.
- ``attempts/<k>/``: what an earlier, unfinished attempt (killed, or failed) had left; a new
  attempt moves it there before starting, so nothing is overwritten.
- ``.lock`` and ``.lock.json``: the run's OS file lock (:func:`acquire`) and who holds it
  (pid, host, start time). A run holds the lock from before it reads anything in the
  directory until it ends; a second invocation of the same run refuses at once, naming the
  holder (or waits, with ``runtime.wait_for_lock=true``). The kernel releases the lock of a
  process that dies (even by SIGKILL), so a killed run's lock is taken over, never waited on.
- Hydra's own ``.hydra/`` and ``<entry point>.log`` (the log is appended to).

Every output file is written to a temporary name in the same directory and renamed into
place (:func:`atomic_path`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout
from omegaconf import DictConfig, OmegaConf

from experiments.config import config_hash

log = logging.getLogger(__name__)

DONE = "done.json"
ERROR = "error.txt"
ATTEMPTS = "attempts"
LOCK = ".lock"  # a run directory's lock; a sweep directory's is SWEEP_LOCK
SWEEP_LOCK = ".multirun.lock"


@dataclass(frozen=True)
class RunContext:
    """Where a run writes and how it is identified.

    dir: the run directory; run_id: ``<name>/<run directory name>``, the ``run_id`` column;
    config_hash: :func:`experiments.config.config_hash`; multirun: part of a sweep (a
    failure is then recorded and not raised); wait_for_lock: wait for another process that
    holds the directory's lock instead of refusing (``runtime.wait_for_lock``).
    """

    dir: Path
    run_id: str
    config_hash: str
    multirun: bool
    wait_for_lock: bool = False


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
                      multirun=multirun, wait_for_lock=wait_for_lock(cfg))


def wait_for_lock(cfg: DictConfig) -> bool:
    return bool(OmegaConf.select(cfg, "runtime.wait_for_lock", default=False))


# ---------------------------------------------------------------------- locks
class LockBusyError(RuntimeError):
    """Another live process holds the lock of a run or sweep directory."""


def _info_path(lock: Path) -> Path:
    return lock.with_name(lock.name + ".json")


def lock_holder(directory: str | os.PathLike, name: str = LOCK) -> dict[str, Any] | None:
    """What the holder of ``directory``'s lock wrote about itself (None: no such record)."""
    try:
        return json.loads(_info_path(Path(directory) / name).read_text())
    except (OSError, ValueError):
        return None


def describe_holder(info: dict[str, Any] | None) -> str:
    if not info:  # between its lock and its record, or a record that is not JSON
        return "another process (it has not said which yet)"
    return (f"pid {info.get('pid')} on {info.get('host')} since {info.get('started')} "
            f"({info.get('command', '?')})")


@dataclass
class DirLock:
    """A held directory lock (reentrant in its process); :meth:`release` or ``with`` ends it."""

    lock: FileLock
    info: Path

    def release(self) -> None:
        if self.lock.lock_counter == 1:  # the last hold: the record goes before the lock
            self.info.unlink(missing_ok=True)
        self.lock.release()

    def __enter__(self) -> DirLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def acquire(directory: str | os.PathLike, *, wait: bool = False, name: str = LOCK,
            what: str = "run directory") -> DirLock:
    """Take the OS file lock ``directory/name`` (the directory is created if missing).

    1. Held by this process already (the callback, then the run): hold it once more.
    2. Free: take it. A holder record left beside it means its holder died without
       releasing it (a lock is released by the kernel when its process ends, SIGKILL
       included, and a holder removes its record first): logged as taken over.
    3. Held by another process: :class:`LockBusyError` naming the holder, or with ``wait``
       block until it is released.
    Then write the record (pid, host, start time, command) beside the lock.
    """
    directory = Path(directory).resolve()
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / name
    # one instance per path in a process: flock locks conflict across open files, also
    # within one process, so a second instance would refuse its own process
    lock = FileLock(path, is_singleton=True)
    try:
        lock.acquire(blocking=False)
    except Timeout:
        holder = describe_holder(lock_holder(directory, name))
        if not wait:
            raise LockBusyError(f"{what} {directory} is in use by {holder}; wait for it with "
                           "runtime.wait_for_lock=true, or choose another name=...") from None
        log.warning("%s %s is in use by %s: waiting for it (runtime.wait_for_lock=true)",
                    what, directory, holder)
        lock.acquire()
    held = DirLock(lock, _info_path(path))
    if lock.lock_counter == 1:
        stale = lock_holder(directory, name)
        if stale is not None:
            log.warning("took over the lock of %s from %s, which ended without releasing it",
                        directory, describe_holder(stale))
        write_json(held.info, {"pid": os.getpid(), "host": socket.gethostname(),
                               "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                               "command": " ".join(sys.argv)})
    return held


def busy(directory: str | os.PathLike, name: str = LOCK) -> dict[str, Any] | None:
    """The holder record if another process holds ``directory``'s lock now, else None.

    Creates nothing; call it only for a lock this process does not hold.
    """
    path = Path(directory).resolve() / name
    if not path.is_file():
        return None
    probe = FileLock(path)
    try:
        probe.acquire(blocking=False)
    except Timeout:
        return lock_holder(directory, name) or {}
    probe.release()
    return None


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
    """Files of the current attempt that Hydra wrote before the task started, and the lock."""
    return (p.name in (".hydra", ATTEMPTS, LOCK, LOCK + ".json")
            or (p.is_file() and p.suffix == ".log"))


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

    0. Take the directory's lock (:func:`acquire`) before reading anything in it; held by
       another live process, the run touches nothing: :class:`LockBusyError` in a single run,
       ``status: busy`` in a sweep (or, with ``ctx.wait_for_lock``, wait for it).
    1. If the directory holds a finished run of the same config, skip (return its marker).
       A finished run of another config there is an error; nothing is touched.
    2. Move an unfinished attempt's files into ``attempts/<k>/``.
    3. Call ``work()``, which writes the outputs and returns a JSON-able summary.
    4. On an exception: write ``error.txt``; raise it in a single run, return a summary with
       ``status: failed`` in a sweep (so the sweep goes on).
    5. Write ``done.json``, release the lock and return the marker's content.
    """
    try:
        held = acquire(ctx.dir, wait=ctx.wait_for_lock)
    except LockBusyError as exc:
        if not ctx.multirun:
            raise
        log.error("%s", exc)
        return {"status": "busy", "run_id": ctx.run_id, "error": str(exc)}
    with held:
        return _guarded(ctx, work)


def _guarded(ctx: RunContext, work: Callable[[], dict[str, Any]]) -> dict[str, Any]:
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
