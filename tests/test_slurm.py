"""``hydra/launcher=slurm``: job states without SLURM accounting (experiments/slurm.py), and a
sweep through a real one-node SLURM cluster (``scripts/slurm-cluster``) against the local
launcher (slow).

The fast tests put stand-ins for ``sacct`` and ``squeue`` on ``PATH``; the slow one brings the
cluster up (installing Debian's ``slurm-wlm`` and ``munge`` on first use, as root) and skips
with its reason where that cannot be done.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import slurm

ROOT = Path(__file__).resolve().parents[1]


def _fake_tools(tmp_path: Path, squeue_lines: list[str], accounting: bool = False) -> Path:
    """A bin directory with ``sacct`` (accounting disabled unless ``accounting``) and
    ``squeue`` printing ``squeue_lines``; each call appends its argv to ``calls.log``."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "calls.log"
    sacct = ("echo 'JobID|State|NodeList'" if accounting else
             "echo 'Slurm accounting storage is disabled' >&2; exit 1")
    (bin_dir / "sacct").write_text(f"#!/bin/sh\necho sacct \"$@\" >> {log}\n{sacct}\n")
    body = "\n".join(f"echo '{line}'" for line in squeue_lines)
    (bin_dir / "squeue").write_text(f"#!/bin/sh\necho squeue \"$@\" >> {log}\n{body}\n")
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    return bin_dir


def test_squeue_states_reads_listed_jobs_and_marks_the_others_gone(tmp_path, monkeypatch):
    bin_dir = _fake_tools(tmp_path, ["7_0|RUNNING|vm", "7_1|PENDING|", "9|COMPLETED|vm"])
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    states = slurm.squeue_states(["7_0", "7_1", "7_2", "9", "11"])
    assert {k: v["State"] for k, v in states.items()} == {
        "7_0": "RUNNING", "7_1": "PENDING", "7_2": slurm.GONE, "9": "COMPLETED",
        "11": slurm.GONE}
    assert states["7_0"]["NodeList"] == "vm"


def _watcher():
    from submitit.slurm.slurm import SlurmInfoWatcher

    return SlurmInfoWatcher(delay_s=0)


def test_fallback_asks_squeue_once_accounting_is_disabled(tmp_path, monkeypatch, caplog):
    bin_dir = _fake_tools(tmp_path, ["5_0|RUNNING|vm"])
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    assert slurm.use_squeue_fallback()
    assert slurm.use_squeue_fallback()  # idempotent
    w = _watcher()
    w.register_job("5_0")
    w.register_job("5_1")
    with caplog.at_level(logging.INFO, logger="experiments.slurm"):
        for _ in range(3):
            w.update()
    calls = (tmp_path / "calls.log").read_text().splitlines()
    assert sum(c.startswith("sacct") for c in calls) == 1  # probed once, never again
    assert sum(c.startswith("squeue") for c in calls) == 3
    assert w.get_state("5_0", mode="cache") == "RUNNING"
    # a task squeue no longer lists has finished (submitit then reads its result file or
    # reports it failed) instead of reading UNKNOWN, i.e. running, forever
    assert w.is_done("5_1", mode="cache")
    assert not w.is_done("5_0", mode="cache")
    said = [r.getMessage() for r in caplog.records if "accounting is disabled" in r.getMessage()]
    assert len(said) == 1


def test_fallback_leaves_clusters_with_accounting_to_sacct(tmp_path, monkeypatch):
    bin_dir = _fake_tools(tmp_path, ["5_0|RUNNING|vm"], accounting=True)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    slurm.use_squeue_fallback()
    w = _watcher()
    w.register_job("5_0")
    w.update()
    w.update()
    calls = (tmp_path / "calls.log").read_text().splitlines()
    assert not any(c.startswith("squeue") for c in calls)
    assert sum(c.startswith("sacct") for c in calls) == 3  # the probe, then submitit's own


# ------------------------------------------------------------------ a real cluster (slow)
SWEEP = ["experiment=tiny", "sweep=smoke"]
#: Columns that differ between any two runs of the same job (none of them a result).
VOLATILE = {"run_id"}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    if os.geteuid() != 0:
        pytest.skip("the one-node cluster's daemons run as root")
    if shutil.which("slurmctld") is None and shutil.which("apt-get") is None:
        pytest.skip("no slurmctld and no apt-get to install it")
    state = tmp_path_factory.mktemp("slurm")
    env = dict(os.environ, RHDDP_SLURM_DIR=str(state))
    up = subprocess.run([str(ROOT / "scripts" / "slurm-cluster"), "up"], env=env,
                        capture_output=True, text=True, timeout=600)
    if up.returncode != 0:
        pytest.skip(f"could not bring the cluster up: {up.stderr.strip()[-300:]}")
    yield dict(env, SLURM_CONF=str(state / "slurm.conf"))
    subprocess.run([str(ROOT / "scripts" / "slurm-cluster"), "down"], env=env,
                   capture_output=True, timeout=120)


def _sweep(out: Path, launcher: str, env: dict) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "experiments.run", "-m", *SWEEP, f"hydra/launcher={launcher}",
           f"hydra.sweep.dir={out}"]
    return subprocess.run(cmd, cwd=ROOT, env=dict(env, TQDM_DISABLE="1"), capture_output=True,
                          text=True, timeout=900)


@pytest.mark.slow
def test_a_sweep_on_slurm_equals_the_same_sweep_on_the_local_launcher(cluster, tmp_path):
    from experiments.sinks.parquet_sink import read_sweep

    on_slurm = _sweep(tmp_path / "slurm", "slurm", cluster)
    said = on_slurm.stdout + on_slurm.stderr  # Hydra logs to stdout
    assert on_slurm.returncode == 0, said[-2000:]
    assert "4 runs finished, 0 failed" in said
    # sacct's complaint and submitit's "Bypassing sacct error" are gone; one line says why
    assert "Bypassing sacct error" not in said
    assert "accounting storage is disabled" not in on_slurm.stderr
    assert said.count("SLURM accounting is disabled") == 1
    local = _sweep(tmp_path / "local", "local", cluster)
    assert local.returncode == 0, (local.stdout + local.stderr)[-2000:]
    a, b = (read_sweep(tmp_path / d) for d in ("slurm", "local"))
    keys = ["library.size", "n_links", "episode"]
    a, b = (t.drop(columns=sorted(VOLATILE)).sort_values(keys).reset_index(drop=True)
            for t in (a, b))
    assert len(a) == len(b) == 8
    import pandas.testing as pdt

    pdt.assert_frame_equal(a, b)
