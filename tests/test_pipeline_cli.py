"""The entry points as a user runs them (subprocesses): bad overrides fail before any work,
an interrupted sweep resumes, a failing run does not take its sweep down; the launchers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from experiments.sinks.parquet_sink import read_sweep
from rhddp.library import TrajectoryLibrary
from rhddp.swimmer import Swimmer
from rhddp.swimmer.system import swimmer_metadata

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "TQDM_DISABLE": "1", "OMP_WAIT_POLICY": "PASSIVE", "PYTHONPATH": str(ROOT)}
ENV.pop("HYDRA_FULL_ERROR", None)


def cli(entry: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", f"experiments.{entry}", *args], cwd=ROOT,
                          env=ENV, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def library_file(tmp_path) -> Path:
    """A small hand-made 3-link library (zero gains): evaluating it needs no DDP."""
    g = torch.Generator().manual_seed(0)
    P = 30
    lib = TrajectoryLibrary(
        z=torch.randn(P, 9, generator=g, dtype=torch.float64),
        u=0.1 * torch.randn(P, 2, generator=g, dtype=torch.float64),
        K=torch.zeros(P, 2, 9, dtype=torch.float64), trajectory=torch.arange(P) // 10,
        metadata={**swimmer_metadata(Swimmer(3), cx=2.0, cu=0.04), "horizon": 10, "size": 3},
    )
    return lib.save(tmp_path / "lib.npz")


@pytest.mark.parametrize(("override", "message"), [
    ("swimmer.n_links=1", "swimmer.n_links must be between 3 and 10, got 1"),
    ("swimmer.dt=-0.05", "swimmer.dt must be positive"),
    ("solverr=collocation", "Could not override 'solverr'"),
    ("swimmer=nope", "Could not find 'swimmer/nope'"),
])
def test_bad_override_fails_before_any_work(tmp_path, override, message):
    tic = time.perf_counter()
    res = cli("run", override, f"out_dir={tmp_path}")
    assert res.returncode != 0 and message in res.stderr
    assert "Traceback" not in res.stderr
    assert not any(tmp_path.iterdir()), "a bad config must leave nothing behind"
    assert time.perf_counter() - tic < 60


def test_bad_sweep_job_fails_before_any_job(tmp_path):
    res = cli("run", "-m", "experiment=tiny", "swimmer.n_links=3,1", f"out_dir={tmp_path}")
    assert res.returncode != 0
    assert "sweep job [experiment=tiny swimmer.n_links=1" in res.stderr
    assert not list(tmp_path.rglob("done.json")) and not list(tmp_path.rglob("config.yaml"))


def test_failed_sweep_keeps_an_earlier_sweep_and_leaves_nothing(tmp_path):
    sweep = tmp_path / "earlier/run/tiny"
    sweep.mkdir(parents=True)
    (sweep / "multirun.yaml").write_text("# the earlier sweep's\n")
    for out in (tmp_path / "earlier", tmp_path / "fresh"):
        res = cli("run", "-m", "experiment=tiny", "swimmer.n_links=3,abc", f"out_dir={out}")
        assert res.returncode == 1
        lines = res.stderr.strip().splitlines()  # one line, no callback warning
        assert len(lines) == 1 and lines[0].startswith("error: sweep job [experiment=tiny "
                                                       "swimmer.n_links=abc"), res.stderr
        assert "could not be converted to Integer" in lines[0]
    assert (sweep / "multirun.yaml").read_text() == "# the earlier sweep's\n"
    assert [p.name for p in sweep.iterdir()] == ["multirun.yaml"]
    assert not (tmp_path / "fresh").exists(), "a sweep that never started left files"


def test_sweep_summary_counts_its_own_jobs(tmp_path, library_file):
    sweep = tmp_path / "evaluate/tiny"
    for other, marker in (("an_unrelated_run", "done.json"), ("a_failed_one", "error.txt")):
        (sweep / other).mkdir(parents=True)
        (sweep / other / marker).write_text("{}")
    args = ("evaluate", "-m", "experiment=tiny", f"evaluate.library_file={library_file}",
            "seed=0,1", f"out_dir={tmp_path}")
    res = cli(*args)
    assert res.returncode == 0, res.stderr
    assert "2 jobs: 2 runs finished, 0 failed\n" in res.stdout + res.stderr
    res = cli(*args)  # again: the same jobs, finished before
    assert "2 jobs: 2 runs finished, 0 failed (2 had finished before and were skipped)" in (
        res.stdout + res.stderr)


def test_failing_run_does_not_take_the_sweep_down(tmp_path, library_file):
    res = cli("evaluate", "-m", "experiment=tiny",
              f"evaluate.library_file={library_file},{tmp_path / 'missing.npz'}",
              f"out_dir={tmp_path}")
    assert res.returncode == 0, res.stderr
    runs = sorted(p for p in (tmp_path / "evaluate/tiny").iterdir() if p.is_dir())
    assert len(runs) == 2
    good = [r for r in runs if (r / "done.json").is_file()]
    bad = [r for r in runs if (r / "error.txt").is_file()]
    assert len(good) == len(bad) == 1 and good != bad
    assert "FileNotFoundError" in (bad[0] / "error.txt").read_text()
    assert "1 runs finished, 1 failed" in res.stdout + res.stderr
    assert len(read_sweep(tmp_path / "evaluate/tiny")) == 2  # 2 episodes of the good run


def test_interrupted_sweep_resumes(tmp_path, library_file):
    args = [sys.executable, "-m", "experiments.evaluate", "-m", "experiment=tiny",
            f"evaluate.library_file={library_file}", "evaluate.steps=300",
            "evaluate.episodes=64", "seed=0,1,2", f"out_dir={tmp_path}"]
    sweep = tmp_path / "evaluate/tiny"
    proc = subprocess.Popen(args, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while not list(sweep.glob("*/done.json")) and proc.poll() is None:
            assert time.monotonic() < deadline, "the first run did not finish in time"
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    first = {p: p.stat().st_mtime_ns for p in sweep.glob("*/done.json")}
    assert 1 <= len(first) < 3, "the sweep was not interrupted"
    res = subprocess.run(args, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    done = sorted(sweep.glob("*/done.json"))
    assert len(done) == 3
    for p, mtime in first.items():  # finished runs were skipped, not redone
        assert p.stat().st_mtime_ns == mtime
        assert "already finished" in (p.parent / "evaluate.log").read_text()
    for p in sweep.glob("*/attempts/*"):  # what an unfinished attempt left was kept aside
        assert not (p / "done.json").exists()
    assert sorted(read_sweep(sweep).seed.unique()) == [0, 1, 2]


@pytest.mark.slow
def test_parallel_sweep_with_joblib(tmp_path):
    res = cli("run", "experiment=tiny", "sweep=smoke", "hydra/launcher=local",
              f"out_dir={tmp_path}", timeout=600)
    assert res.returncode == 0, res.stderr
    assert "Joblib.Parallel(n_jobs=2" in res.stdout + res.stderr
    sweep = tmp_path / "run/tiny"
    ep = read_sweep(sweep)
    assert len(ep) == 4 * 2 and ep.run_id.nunique() == 4
    assert sorted(ep.groupby(["n_links", "library_size"]).size().index) == [
        (3, 1), (3, 2), (4, 1), (4, 2)]
    st = read_sweep(sweep, "steps")
    assert len(st) == 4 * 2 * 20
    assert st.groupby("n_links").torque.first().map(len).to_dict() == {3: 2, 4: 3}
    files = sorted(str(p) for p in sweep.glob("*/tables/episodes.parquet"))
    assert pd.read_parquet(files).equals(ep)
    for p in sweep.glob("*/done.json"):
        assert json.loads(p.read_text())["status"] == "done"


@pytest.mark.slow
def test_submitit_local_launcher(tmp_path, library_file):
    res = cli("evaluate", "-m", "experiment=tiny", f"evaluate.library_file={library_file}",
              "seed=0,1", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10",
              f"out_dir={tmp_path}", timeout=600)
    assert res.returncode == 0, res.stderr
    assert len(list((tmp_path / "evaluate/tiny").glob("*/done.json"))) == 2
