"""The trajectory store (experiments/store.py): keys, finished entries, computing each entry
once under concurrent processes, taking over from a killed one, SIGKILLs while writing, and the
command line."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from experiments import store as st
from experiments.store import TrajectoryStore, key_of

ROOT = Path(__file__).resolve().parents[1]


def test_keys_are_stable_and_change_with_any_value():
    spec = {"n_links": 5, "start": np.array([0.0, 0.1]), "target": (5.0, -1.0), "dt": 0.05}
    k = key_of(spec)
    assert len(k) == 64 and k == key_of(dict(reversed(list(spec.items()))))
    assert key_of({**spec, "dt": 0.05 + 1e-19}) == k  # rounds to the same float64
    for change in ({"dt": np.nextafter(0.05, 1.0)}, {"start": np.array([0.0, 0.1, 0.0])},
                   {"target": (5.0, 1.0)}, {"n_links": 6}):
        assert key_of({**spec, **change}) != k, change
    with pytest.raises(TypeError, match="cannot key a object"):
        key_of({"x": object()})


def test_a_torch_tensor_keys_like_its_array():
    torch = pytest.importorskip("torch")
    a = np.array([[1.0, 2.5], [3.0, -0.0]])
    assert key_of({"x": torch.tensor(a)}) == key_of({"x": a})


def test_put_then_get_and_a_truncated_entry_is_not_read(tmp_path):
    s = TrajectoryStore(tmp_path)
    k = key_of("a")
    arrays = {"X": np.random.default_rng(0).normal(size=(11, 4)), "sweeps": np.arange(10),
              "share": np.array(0.25), "T": np.asfortranarray(np.ones((3, 2)))}
    s.put(k, arrays, spec="a")
    got = s.get(k)
    assert set(got) == {"X", "sweeps", "share", "T"}
    for name, a in arrays.items():  # shapes kept, a 0-d array included
        assert got[name].shape == a.shape and np.array_equal(got[name], a), name
    assert s.meta(k)["spec"] == "a" and s.verify() == []
    npz = tmp_path / "objects" / k[:2] / f"{k}.npz"
    npz.write_bytes(npz.read_bytes()[:-10])
    assert s.get(k) is None
    assert [p.what for p in s.verify()] == ["arrays do not match their recorded hash"]
    with pytest.raises(ValueError, match="not a store key"):
        s.get("../../etc/passwd")


def test_compute_solves_only_what_is_missing_in_one_batch(tmp_path):
    s = TrajectoryStore(tmp_path)
    keys = [key_of(i) for i in range(4)]
    calls = []

    def solve(rows):
        calls.append(list(rows))
        return [{"v": np.full(3, float(i))} for i in rows]

    s.compute(keys[:2], solve)
    out = s.compute(keys + [keys[3]], solve)  # a key twice: computed once
    assert [sorted(c) for c in calls] == [[0, 1], [2, 3]]  # (in the keys' order)
    assert [float(a["v"][0]) for a in out] == [0, 1, 2, 3, 3]
    s.compute(keys, solve)
    assert len(calls) == 2


def _slow_compute(root: str, log: str, keys: list[str], delay: float) -> None:
    def solve(rows):
        with open(log, "a") as f:
            for i in rows:
                f.write(keys[i] + "\n")
        time.sleep(delay)
        return [{"v": np.array([i])} for i in rows]

    TrajectoryStore(root).compute(keys, solve, poll=0.05)


def test_concurrent_processes_compute_each_entry_once(tmp_path):
    keys = [key_of(i) for i in range(6)]
    log = tmp_path / "solved.log"
    ctx = mp.get_context("spawn")
    # overlapping requests: every key is asked for by two or three processes
    asks = [keys[:4], keys[2:], keys[::2]]
    procs = [ctx.Process(target=_slow_compute, args=(str(tmp_path / "s"), str(log), a, 0.5))
             for a in asks]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    solved = log.read_text().split()
    assert sorted(solved) == sorted(keys)  # each exactly once
    assert TrajectoryStore(tmp_path / "s").verify() == []


def test_a_killed_computer_is_taken_over(tmp_path):
    keys = [key_of("x"), key_of("y")]
    ctx = mp.get_context("spawn")
    p = ctx.Process(target=_slow_compute, args=(str(tmp_path / "s"), str(tmp_path / "a.log"),
                                                keys, 60.0))
    p.start()
    deadline = time.time() + 30
    while not (tmp_path / "a.log").exists() and time.time() < deadline:
        time.sleep(0.05)
    assert (tmp_path / "a.log").exists(), "the first process never started solving"
    os.kill(p.pid, signal.SIGKILL)
    p.join(10)
    tic = time.time()
    out = TrajectoryStore(tmp_path / "s").compute(keys, lambda rows: [{"v": np.array([7])}
                                                                      for _ in rows])
    assert [int(a["v"][0]) for a in out] == [7, 7]
    assert time.time() - tic < 10  # the dead holder's lock was released by the kernel


_WRITER = """
import sys, numpy as np
from experiments.store import TrajectoryStore, key_of
s = TrajectoryStore(sys.argv[1])
rng = np.random.default_rng(int(sys.argv[2]))
for i in range(10**6):
    s.put(key_of([sys.argv[2], i]), {"X": rng.normal(size=(200, 500))}, spec=i)
"""


@pytest.mark.parametrize("seed", [1, 2])
def test_sigkill_while_writing_loses_nothing_finished(tmp_path, seed):
    root = tmp_path / "s"
    rng = np.random.default_rng(seed)
    for round_ in range(2):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(root), f"{seed}{round_}"],
                                cwd=ROOT)
        time.sleep(1.0 + float(rng.uniform(0, 1.5)))
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    s = TrajectoryStore(root)
    entries = list(s.entries())
    assert entries, "the writer finished no entry before it was killed"
    for e in entries:  # everything that reads as finished is whole
        got = s.get(e.key)
        assert got is not None and got["X"].shape == (200, 500), e.key
    # only interrupted writes are wrong, and none of them reads as finished
    problems = s.verify()
    assert all(p.what.startswith(("temporary", "arrays without metadata")) for p in problems)
    finished = {e.key for e in entries}
    assert not {p.key for p in problems if p.what.startswith("arrays")} & finished
    s.prune()
    assert s.verify() == [] and {e.key for e in s.entries()} == finished


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "experiments.store", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def test_command_line_list_verify_prune(tmp_path):
    s = TrajectoryStore(tmp_path)
    for i in range(3):
        s.put(key_of(i), {"v": np.arange(i + 1.0)})
    out = _cli("--root", str(tmp_path), "list")
    assert out.returncode == 0 and "3 entries" in out.stdout
    assert _cli("--root", str(tmp_path), "verify").returncode == 0
    bad = key_of(1)
    (tmp_path / "objects" / bad[:2] / f"{bad}.npz").write_bytes(b"garbage")
    v = _cli("--root", str(tmp_path), "verify")
    assert v.returncode == 1 and bad[:16] in v.stdout and "1 problems" in v.stdout
    dry = _cli("--root", str(tmp_path), "prune", "--dry-run")
    assert "would remove 1" in dry.stdout and s.meta(bad) is not None
    assert _cli("--root", str(tmp_path), "prune").returncode == 0
    assert s.meta(bad) is None and len(list(s.entries())) == 2 and s.verify() == []
    old = json.loads(s._object(key_of(0), ".json").read_text())
    assert old["key"] == key_of(0)
    os.utime(s._object(key_of(0), ".json"), (0, 0))
    _cli("--root", str(tmp_path), "prune", "--older-than", "30")
    assert [e.key for e in s.entries()] == [key_of(2)]


def test_command_line_rejects_bad_input(tmp_path):
    missing = _cli("--root", str(tmp_path / "nowhere"), "list")
    assert missing.returncode == 2 and "no store at" in missing.stderr
    neg = _cli("--root", str(tmp_path), "prune", "--older-than", "-1")
    assert neg.returncode == 2 and "--older-than must be >= 0" in neg.stderr
    assert st.DEFAULT_ROOT == Path("outputs") / "store"
