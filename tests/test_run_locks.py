"""Run and sweep directory locks (experiments.rundir.acquire): a second invocation of the same
run or sweep refuses at once naming the holder, or waits; it never moves a live run's files;
the lock of a SIGKILLed process is taken over. Holders are other processes (a lock is
reentrant within one)."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from experiments import rundir

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "TQDM_DISABLE": "1", "OMP_WAIT_POLICY": "PASSIVE", "PYTHONPATH": str(ROOT)}
ENV.pop("HYDRA_FULL_ERROR", None)

# Holds a directory's lock until killed, or for argv[3] seconds when given.
HOLDER = """
import sys, time
from experiments import rundir
held = rundir.acquire(sys.argv[1], name=sys.argv[2])
print("held", flush=True)
time.sleep(float(sys.argv[3]) if len(sys.argv) > 3 else 600)
held.release()
"""


class Holder:
    """A subprocess that holds ``directory/name``."""

    def __init__(self, directory: Path, name: str = rundir.LOCK, seconds: float | None = None):
        args = [sys.executable, "-c", HOLDER, str(directory), name]
        args += [] if seconds is None else [str(seconds)]
        self.proc = subprocess.Popen(args, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "held"
        self.pid = self.proc.pid

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.pid, signal.SIGKILL)
        self.proc.wait()


@pytest.fixture
def holder():
    held: list[Holder] = []

    def start(*args, **kwargs) -> Holder:
        held.append(Holder(*args, **kwargs))
        return held[-1]

    yield start
    for h in held:
        h.kill()


def ctx(path: Path, multirun: bool, wait: bool = False) -> rundir.RunContext:
    return rundir.RunContext(dir=path, run_id="x/y", config_hash="abc", multirun=multirun,
                             wait_for_lock=wait)


def snapshot(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*"))
            if p.is_file()}


def test_a_held_lock_is_refused_naming_its_holder(tmp_path, holder):
    h = holder(tmp_path)
    tic = time.perf_counter()
    with pytest.raises(rundir.LockBusyError) as err:
        rundir.acquire(tmp_path)
    assert time.perf_counter() - tic < 1.0, "a busy lock must be refused at once"
    msg = str(err.value)
    assert "\n" not in msg and str(tmp_path.resolve()) in msg
    assert f"pid {h.pid} on {socket.gethostname()}" in msg and "runtime.wait_for_lock" in msg
    info = rundir.busy(tmp_path)
    assert info["pid"] == h.pid and info["host"] == socket.gethostname() and info["started"]


def test_a_live_run_is_never_touched(tmp_path, holder):
    (tmp_path / "library.npz").write_text("half written by the live run")
    holder(tmp_path)
    before = snapshot(tmp_path)
    calls = []
    with pytest.raises(rundir.LockBusyError):  # a single run refuses
        rundir.guarded(ctx(tmp_path, multirun=False), lambda: calls.append(1) or {})
    res = rundir.guarded(ctx(tmp_path, multirun=True), lambda: calls.append(1) or {})
    assert res["status"] == "busy" and "in use by" in res["error"]  # a sweep goes on
    assert not calls and snapshot(tmp_path) == before
    assert not (tmp_path / rundir.ATTEMPTS).exists() and not (tmp_path / rundir.ERROR).exists()


def test_the_lock_of_a_killed_process_is_taken_over(tmp_path, holder, caplog):
    (tmp_path / "library.npz").write_text("left by the killed run")
    h = holder(tmp_path)
    h.kill()  # SIGKILL: no chance to release; the kernel drops its lock
    with caplog.at_level(logging.WARNING, logger="experiments.rundir"):
        tic = time.perf_counter()
        res = rundir.guarded(ctx(tmp_path, multirun=False), lambda: {"answer": 42})
    assert time.perf_counter() - tic < 1.0
    assert res["status"] == "done"
    assert f"took over the lock of {tmp_path.resolve()} from pid {h.pid}" in caplog.text
    # the killed attempt's files were moved aside, the lock's own files were not
    assert (tmp_path / "attempts/1/library.npz").read_text() == "left by the killed run"
    assert not (tmp_path / "attempts/1" / rundir.LOCK).exists()
    assert not (tmp_path / (rundir.LOCK + ".json")).exists(), "holder record left behind"
    assert rundir.busy(tmp_path) is None


def test_wait_for_lock_waits_for_the_holder(tmp_path, holder, caplog):
    holder(tmp_path, seconds=1.5)
    with caplog.at_level(logging.WARNING, logger="experiments.rundir"):
        tic = time.perf_counter()
        res = rundir.guarded(ctx(tmp_path, multirun=False, wait=True), lambda: {"answer": 42})
    assert time.perf_counter() - tic > 0.5 and res["answer"] == 42
    assert "waiting for it" in caplog.text and "took over" not in caplog.text


def test_lock_is_reentrant_in_its_process(tmp_path):
    info = tmp_path / (rundir.LOCK + ".json")
    outer = rundir.acquire(tmp_path)
    inner = rundir.acquire(tmp_path)  # the callback holds it, then the run takes it again
    assert json.loads(info.read_text())["pid"] == os.getpid()
    inner.release()
    assert info.is_file(), "the outer hold lost its record"
    outer.release()
    assert not info.exists()
    probe = subprocess.run([sys.executable, "-c", "import sys; from experiments import rundir; "
                            "rundir.acquire(sys.argv[1]).release()", str(tmp_path)],
                           cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0, probe.stderr


# ---------------------------------------------------------------------- command line
def run_dir(*overrides: str) -> Path:
    """The run directory ``python -m experiments.run <overrides>`` writes into."""
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "conf"),
                               job_name="run"):
        return Path(str(compose("config", overrides=list(overrides),
                                return_hydra_config=True).hydra.run.dir))


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "experiments.run", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def test_second_invocation_refuses_at_once(tmp_path, holder):
    args = ("experiment=tiny", f"out_dir={tmp_path}")
    out = run_dir(*args)
    (out / "config.yaml").parent.mkdir(parents=True)
    (out / "config.yaml").write_text("the live run's")
    h = holder(out)
    before = snapshot(out)
    res = cli(*args, "runtime.threads=2")  # a runtime key does not change the directory
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: run directory")
    assert f"is in use by pid {h.pid}" in lines[0]
    assert snapshot(out) == before and not (out / ".hydra").exists()


def test_overlapping_sweep_refused_and_multirun_yaml_kept(tmp_path, holder):
    sweep = tmp_path / "run/tiny"
    sweep.mkdir(parents=True)
    (sweep / "multirun.yaml").write_text("# the running sweep's\n")
    h = holder(sweep, rundir.SWEEP_LOCK)
    res = cli("-m", "experiment=tiny", "swimmer.n_links=3,4", f"out_dir={tmp_path}")
    assert res.returncode == 1
    assert f"error: sweep directory {sweep.resolve()} is in use by pid {h.pid}" in res.stderr
    assert (sweep / "multirun.yaml").read_text() == "# the running sweep's\n"
    assert sorted(p.name for p in sweep.iterdir()) == sorted(
        ["multirun.yaml", rundir.SWEEP_LOCK, rundir.SWEEP_LOCK + ".json"])


@pytest.mark.slow
def test_concurrent_invocations_of_one_run(tmp_path):
    """A runs; B refuses; C waits; A is SIGKILLed; C takes over A's lock and finishes."""
    # a tiny run made a few seconds long, so that A is still running when C waits
    args = ("experiment=tiny", "receding.steps=80", "evaluate.episodes=64",
            "evaluate.steps=600", f"out_dir={tmp_path / 'out'}")
    out = run_dir(*args)
    cmd = [sys.executable, "-m", "experiments.run", *args]
    a = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    c, c_log = None, tmp_path / "c.log"
    try:
        deadline = time.monotonic() + 120
        while not (out / "config.yaml").is_file():  # A has started its work
            assert a.poll() is None and time.monotonic() < deadline, "A did not start"
            time.sleep(0.05)
        b = cli(*args)
        assert b.returncode == 1 and f"in use by pid {a.pid}" in b.stderr
        assert not (out / rundir.ATTEMPTS).exists()
        with c_log.open("w") as f:
            c = subprocess.Popen([*cmd, "runtime.wait_for_lock=true"], cwd=ROOT, env=ENV,
                                 stdout=f, stderr=subprocess.STDOUT)
        while "waiting for it" not in c_log.read_text():
            assert c.poll() is None and time.monotonic() < deadline, "C did not wait"
            time.sleep(0.05)
        assert a.poll() is None, "A finished before it could be killed: make it longer"
        os.kill(a.pid, signal.SIGKILL)
        a.wait()
        c.wait(timeout=300)
    finally:
        for p in (a, c):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    log = c_log.read_text()
    assert c.returncode == 0, log
    assert f"took over the lock of {out.resolve()} from pid {a.pid}" in log
    assert json.loads((out / "done.json").read_text())["status"] == "done"
    assert (out / "attempts/1/config.yaml").is_file()  # what A had written, kept aside
