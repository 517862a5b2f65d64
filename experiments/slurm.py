"""Job states for ``hydra/launcher=slurm`` on a cluster without SLURM accounting.

submitit (behind Hydra's ``submitit_slurm`` launcher) learns its jobs' states from ``sacct``.
On a cluster whose accounting is off (``AccountingStorageType=accounting_storage/none``: small
clusters, the one-node cluster of ``scripts/slurm-cluster``), every poll fails: ``sacct``
prints "Slurm accounting storage is disabled" and submitit logs "Bypassing sacct error …,
status may be inaccurate" — both repeated on every poll of a sweep, twice (submitit's logger
and Hydra's). Worse, a job that dies without writing its result (killed, out of memory) then
never reads as finished, and the sweep waits for it forever.

:func:`use_squeue_fallback` makes submitit's watcher try ``sacct`` once; when it fails with
accounting disabled, it logs one line saying so and asks ``squeue`` from then on (``squeue``
lists the controller's jobs, finished ones included for ``MinJobAge`` seconds). A job that
``squeue`` no longer lists is finished: submitit then reads its result file, or reports the job
as failed when it left none. With accounting on, nothing changes.
"""

from __future__ import annotations

import logging
import subprocess
import time

log = logging.getLogger(__name__)

#: What ``sacct`` prints (on stderr, exit status 1) when the cluster keeps no accounting.
ACCOUNTING_DISABLED = "accounting storage is disabled"
#: submitit's finished job state for a job ``squeue`` no longer lists.
GONE = "COMPLETED"


def squeue_states(job_ids: list[str]) -> dict[str, dict[str, str]]:
    """``{job id: {"State": ..., "NodeList": ...}}`` from ``squeue`` for the jobs (plain ids
    ``12`` or array tasks ``12_3``, as submitit registers them); a job ``squeue`` does not list
    is :data:`GONE`."""
    # all of the user's jobs, not ``--jobs=...``: squeue fails on the whole list when one id
    # is one it has already forgotten
    out = subprocess.run(
        ["squeue", "--noheader", "--array", "--states=all", "--me", "--format=%i|%T|%N"],
        capture_output=True, text=True, check=False,
    )
    listed: dict[str, dict[str, str]] = {}
    for line in out.stdout.splitlines():
        parts = line.strip().split("|")
        if len(parts) == 3:
            listed[parts[0]] = {"State": parts[1], "NodeList": parts[2]}
    return {jid: listed.get(jid, {"State": GONE, "NodeList": ""}) for jid in job_ids}


def use_squeue_fallback() -> bool:
    """Install the fallback on submitit's SLURM watcher (idempotent). False if submitit is not
    installed."""
    try:
        from submitit.slurm import slurm
    except ImportError:  # pragma: no cover - submitit is a dependency of the pipeline
        return False
    watcher_cls = slurm.SlurmInfoWatcher
    if getattr(watcher_cls, "_rhddp_fallback", False):
        return True
    original_update = watcher_cls.update

    def update(self) -> None:
        mode = getattr(self, "_rhddp_mode", None)
        if mode is None:
            command = self._make_command()
            if command is None:
                return
            probe = subprocess.run(command, capture_output=True, text=True, check=False)
            mode = "squeue" if ACCOUNTING_DISABLED in probe.stderr.lower() else "sacct"
            self._rhddp_mode = mode
            if mode == "squeue":
                log.info("SLURM accounting is disabled on this cluster (sacct: %r): job states "
                         "come from squeue instead", probe.stderr.strip())
        if mode == "sacct":
            original_update(self)
            return
        to_check = sorted(self._registered - self._finished)
        if not to_check:
            return
        self._num_calls += 1
        self._info_dict.update(squeue_states(to_check))
        self._last_status_check = time.time()
        for job_id in self._registered - self._finished:
            if self.is_done(job_id, mode="cache"):
                self._finished.add(job_id)

    watcher_cls.update = update
    watcher_cls._rhddp_fallback = True
    return True
