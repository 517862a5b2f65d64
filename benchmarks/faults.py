"""Fault and bad-input campaign of the pipeline: nothing lost, nothing corrupt.

Three parts, all on ``experiment=tiny`` runs in a scratch directory:

1. **Kills.** ``--kills`` runs, each SIGKILLed once at a seeded moment, then resumed with the
   same command. The moment is either a seeded time after the start (classified afterwards
   by what the run had written: the library build, the evaluation, the recording) or a
   seeded write of the run's own: the ``k``-th parquet table or the recording, killed by an
   in-process hook right after the temporary file is written and before its rename (the
   worst moment of an atomic write).
2. **Concurrency.** Two invocations of the same run at once; two overlapping sweeps into one
   sweep directory at once (``seed=0,1`` and ``seed=1,2``), then both again one after the
   other, which must finish the union.
3. **Bad input.** Every bad override and bad library file of docs/pipeline.md's "Bad input"
   table: each must exit 1 with one ``error:`` line, and before any directory exists.

After everything, every run directory is checked: every ``*.parquet`` (attempts included)
reads with its documented schema, every ``library.npz`` loads, every ``done.json`` agrees
with its ``config.yaml`` hash, and every run that had finished still has its ``done.json``
unchanged (results lost). The report is a Markdown table (docs/pipeline.md, "Fault
campaign")::

    OMP_WAIT_POLICY=PASSIVE python benchmarks/faults.py --kills 12 --seed 0   # ~5-8 min
    python benchmarks/faults.py --kills 2 --no-concurrency --bad-subset       # seconds

``run_campaign`` is also called by ``tests/test_faults.py`` with a small size.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# Runs an entry point with a fault hook: RHDDP_FAULT="table:<k>" SIGKILLs the process right
# after the k-th parquet table (0-based) is written to its temporary file, "recording" after
# the recording's temporary file is saved, "store:<k>" after the k-th file of a trajectory
# store entry (its .npz, then its .json, entry after entry) is written and fsynced; all before
# the rename that publishes the file.
WRAPPER = r"""
import os, runpy, signal, sys
fault = os.environ.get("RHDDP_FAULT", "")
if fault:
    kind, _, k = fault.partition(":")
    if kind == "table":
        import pyarrow.parquet as pq
        real, count = pq.write_table, [0]
        def write_table(table, where, *a, **kw):
            real(table, where, *a, **kw)
            if count[0] == int(k):
                os.kill(os.getpid(), signal.SIGKILL)
            count[0] += 1
        pq.write_table = write_table
    elif kind == "store":
        import experiments.store as st
        real_replace, count = st._fsync_replace, [0]
        def replace(tmp, path):  # the k-th file of a store entry: written, not yet renamed
            if count[0] == int(k):
                os.kill(os.getpid(), signal.SIGKILL)
            count[0] += 1
            real_replace(tmp, path)
        st._fsync_replace = replace
    elif kind == "recording":
        import rerun as rr
        real_save = rr.RecordingStream.save
        def save(self, path, *a, **kw):
            real_save(self, path, *a, **kw)  # the sink is open: episodes are being logged
            os.kill(os.getpid(), signal.SIGKILL)
        rr.RecordingStream.save = save
sys.argv = [sys.argv[1], *sys.argv[2:]]
runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
"""

TINY = ["experiment=tiny", "runtime.threads=1"]
TABLES_PER_RUN = 4  # receding, plans, episodes, steps
STORE_FILES_PER_RUN = 4  # the tiny library's two trajectories, an .npz and a .json each

# docs/pipeline.md, "Bad input": (entry point, overrides). Library files are added by kind.
BAD_OVERRIDES: list[tuple[str, list[str]]] = [
    ("run", ["solvr=derivatives"]),
    ("run", ["+solvr=derivatives"]),
    ("run", ["swimmer.nlinks=3"]),
    ("run", ["solver=derivativs"]),
    ("run", ["swimmer.n_links=three"]),
    ("run", ["solver.q_model=newton"]),
    ("run", ["swimmer.n_links=1"]),
    ("run", ["swimmer.n_links=11"]),
    ("run", ["swimmer.dt=-0.05"]),
    ("run", ["library.size=0"]),
    ("run", ["seed=-1"]),
    ("run", ["library.seed=-1"]),
    ("run", ["evaluate.seed=-1"]),
    ("run", ["receding.seed=-1"]),
    ("run", ["library.distance=[1,inf]"]),
    ("run", ["targets.jump_radius=[0,1]"]),
    ("run", ["receding.init_noise=inf"]),
    ("run", ["evaluate.episodes=0"]),
    ("run", ["targets.jump_steps=[10,10]"]),
    ("run", ["targets.jump_steps=[100000]"]),
    ("run", ["solver.mu_shrink=2"]),
    ("run", ["evaluate.metric=manhattan"]),
    ("run", ["evaluate.k=0"]),
    ("run", ["-m", "swimmer.n_links=3,1"]),
    ("run", ["-m", "swimmer.n_links=3,abc"]),
    ("build_library", ["seed=-1"]),
    ("interact", ["solver=derivatives"]),
    ("interact", ["library.seed=-1"]),
]
BAD_FILES = ["links", "truncated", "corrupt", "not-zip", "npy", "pickle", "empty",
             "other-npz", "missing"]


@dataclass
class Report:
    faults: dict[str, int] = field(default_factory=dict)  # moment -> kills
    resumed: int = 0
    resume_failures: list[str] = field(default_factory=list)
    finished: dict[str, str] = field(default_factory=dict)  # run dir -> done.json text
    lost: list[str] = field(default_factory=list)
    corrupt: list[str] = field(default_factory=list)
    tmp_left: int = 0
    concurrency: list[str] = field(default_factory=list)  # failed expectations
    concurrency_cases: int = 0
    bad_tried: int = 0
    bad_rejected: int = 0
    bad_before_dir: int = 0
    bad_one_line: int = 0
    multi_line: list[str] = field(default_factory=list)  # rejected, but not in one line
    bad_failures: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    store_entries: int = 0  # finished trajectory-store entries checked

    @property
    def ok(self) -> bool:
        return not (self.resume_failures or self.lost or self.corrupt or self.concurrency
                    or self.bad_failures)

    def table(self) -> str:
        rows = [
            ("faults injected (SIGKILL)", f"{sum(self.faults.values())} ("
             + ", ".join(f"{k}: {v}" for k, v in sorted(self.faults.items())) + ")"),
            ("runs resumed to completion", f"{self.resumed} of {sum(self.faults.values())}"),
            ("finished results lost", str(len(self.lost))),
            ("corrupt files found", str(len(self.corrupt))),
            ("trajectory-store entries checked (whole, readable)", str(self.store_entries)),
            ("temporary files left by killed writes (never read)", str(self.tmp_left)),
            ("concurrency cases (same run ×2, overlapping sweeps)",
             f"{self.concurrency_cases}, {len(self.concurrency)} failed"),
            ("bad inputs tried", str(self.bad_tried)),
            ("rejected (exit 1)", str(self.bad_rejected)),
            ("rejected before any directory was created", str(self.bad_before_dir)),
            ("rejected with one `error:` line", str(self.bad_one_line)),
            ("wall time", f"{self.wall_s:.0f} s"),
        ]
        lines = ["| | |", "|---|---|", *(f"| {a} | {b} |" for a, b in rows)]
        for name, items in (("resume failures", self.resume_failures), ("lost", self.lost),
                            ("corrupt", self.corrupt), ("concurrency", self.concurrency),
                            ("bad input", self.bad_failures),
                            ("rejected in more than one line", self.multi_line)):
            lines += [f"- {name}: {x}" for x in items]
        return "\n".join(lines)


def _env() -> dict[str, str]:
    env = {**os.environ, "TQDM_DISABLE": "1", "OMP_WAIT_POLICY": "PASSIVE",
           "MPLBACKEND": "Agg"}
    env.pop("HYDRA_FULL_ERROR", None)
    env.pop("RHDDP_FAULT", None)
    env.pop("RHDDP_STORE", None)  # each run's store under its out_dir, checked with it
    return env


def _cmd(entry: str, args: list[str]) -> list[str]:
    return [sys.executable, "-c", WRAPPER, f"experiments.{entry}", *args]


def _run(entry: str, args: list[str], cwd: Path, fault: str = "",
         timeout: float = 300) -> subprocess.CompletedProcess:
    env = _env()
    if fault:
        env["RHDDP_FAULT"] = fault
    return subprocess.run(_cmd(entry, args), cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def _run_dirs(out: Path) -> list[Path]:
    return sorted(p.parent for p in out.glob("run/*/*/config.yaml"))


def _record_finished(out: Path, rep: Report) -> None:
    for d in _run_dirs(out):
        done = d / "done.json"
        if done.is_file() and str(d) not in rep.finished:
            rep.finished[str(d)] = done.read_text()


# ---------------------------------------------------------------------- 1. kills
def _moment(run_dir: Path) -> str:
    """What a run killed by the timer was doing, from what it had written."""
    if not (run_dir / "library.npz").is_file():
        return "build (timer)"
    if not (run_dir / "tables" / "episodes.parquet").is_file():
        return "evaluation (timer)"
    if not (run_dir / "done.json").is_file():
        return "recording/marker (timer)"
    return "after finishing (timer)"


def kills(root: Path, n: int, rng: random.Random, rep: Report, full_s: float,
          kinds: list[str] | None = None, extra: tuple[str, ...] = ()) -> None:
    """``n`` runs, each killed once and resumed; ``kinds`` (timer, table, recording, store):
    the kind of each kill, else drawn from ``rng`` (two in five timers)."""
    out = root / "kills"
    for i in range(n):
        args = [*TINY, *extra, f"name=k{i}", f"seed={i}", f"out_dir={out}"]
        kind = kinds[i] if kinds else rng.choice(["timer", "timer", "table", "recording",
                                                  "store"])
        if kind == "timer":
            proc = subprocess.Popen(_cmd("run", args), cwd=root, env=_env(),
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(0.3, 0.95) * full_s)
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            dirs = sorted((out / "run" / f"k{i}").glob("*/"))
            moment = _moment(dirs[0]) if dirs else "start (timer)"
        else:
            k = rng.randrange(STORE_FILES_PER_RUN if kind == "store" else TABLES_PER_RUN)
            fault = {"table": f"table:{k}", "store": f"store:{k}"}.get(kind, "recording")
            res = _run("run", args, root, fault)
            moment = {"table": f"table write ({k + 1} of {TABLES_PER_RUN})",
                      "store": f"store write ({k + 1} of {STORE_FILES_PER_RUN})"}.get(
                          kind, "recording write")
            if res.returncode != -signal.SIGKILL:
                rep.resume_failures.append(f"k{i}: the {fault} fault did not fire "
                                           f"(exit {res.returncode})")
        rep.faults[moment] = rep.faults.get(moment, 0) + 1
        _record_finished(out, rep)
        res = _run("run", args, root)
        if res.returncode == 0 and list((out / "run" / f"k{i}").glob("*/done.json")):
            rep.resumed += 1
        else:
            rep.resume_failures.append(f"k{i} ({moment}): exit {res.returncode}: "
                                       f"{res.stderr.strip().splitlines()[-1:]}")
        _record_finished(out, rep)


# ---------------------------------------------------------------------- 2. concurrency
def concurrency(root: Path, rep: Report) -> None:
    out = root / "conc"
    args = [*TINY, "name=twice", f"out_dir={out}"]
    procs = [subprocess.Popen(_cmd("run", args), cwd=root, env=_env(), text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    res = [(p.wait(timeout=300), p.communicate()[1]) for p in procs]
    rep.concurrency_cases += 1
    codes = sorted(c for c, _ in res)
    refused = [e for c, e in res if c == 1 and "is in use by pid" in e]
    # either one refused naming the holder, or (if the first finished before the second
    # looked) the second skipped the finished run
    if not (codes == [0, 0] or (codes == [0, 1] and refused)):
        rep.concurrency.append(f"same run twice: exits {codes}: {[e[-200:] for _, e in res]}")
    dirs = list((out / "run" / "twice").glob("*/done.json"))
    if len(dirs) != 1 or list((out / "run" / "twice").glob("*/attempts")):
        rep.concurrency.append("same run twice: not exactly one finished run, or files moved "
                               "to attempts/")
    _record_finished(out, rep)

    # overlapping sweeps into one sweep directory
    sweeps = [["-m", *TINY, "name=overlap", "seed=0,1", f"out_dir={out}"],
              ["-m", *TINY, "name=overlap", "seed=1,2", f"out_dir={out}"]]
    procs = [subprocess.Popen(_cmd("run", a), cwd=root, env=_env(), text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for a in sweeps]
    res = [(p.wait(timeout=600), p.communicate()[1]) for p in procs]
    rep.concurrency_cases += 1
    if any(c not in (0, 1) for c, _ in res) or all(c != 0 for c, _ in res):
        rep.concurrency.append(f"overlapping sweeps: exits {[c for c, _ in res]}")
    for a in sweeps:  # again, one after the other: the union must finish
        r = _run("run", a, root, timeout=600)
        if r.returncode != 0:
            rep.concurrency.append(f"overlapping sweep rerun {a}: exit {r.returncode}")
    n_done = len(list((out / "run" / "overlap").glob("*/done.json")))
    if n_done != 3:
        rep.concurrency.append(f"overlapping sweeps: {n_done} finished runs, expected 3")
    _record_finished(out, rep)


# ---------------------------------------------------------------------- 3. bad input
def _library_file(files: Path) -> Path:
    import torch

    from rhddp import Swimmer
    from rhddp.library import TrajectoryLibrary
    from rhddp.swimmer.system import swimmer_metadata

    g = torch.Generator().manual_seed(0)
    P, nz = 12, 2 * 3 + 3
    lib = TrajectoryLibrary(z=torch.randn(P, nz, generator=g, dtype=torch.float64),
                            u=torch.zeros(P, 2, dtype=torch.float64),
                            K=torch.zeros(P, 2, nz, dtype=torch.float64),
                            metadata=swimmer_metadata(Swimmer(3), cx=2.0, cu=0.04))
    return lib.save(files / "good3.npz")


def bad_files(files: Path) -> dict[str, Path]:
    """One bad library file per kind (for a 4-link swimmer: the good file has 3 links)."""
    import pickle

    import numpy as np

    files.mkdir(parents=True, exist_ok=True)
    good = _library_file(files)
    data = good.read_bytes()
    out = {"links": good, "missing": files / "nowhere.npz"}
    (files / "truncated.npz").write_bytes(data[: len(data) // 2])
    flipped = bytearray(data)
    flipped[200:400] = bytes(x ^ 0xFF for x in flipped[200:400])
    (files / "corrupt.npz").write_bytes(bytes(flipped))
    (files / "not-zip.npz").write_text("not a library\n")
    np.save(files / "array.npy", np.zeros(3))
    (files / "pickle.npz").write_bytes(pickle.dumps({"z": [1, 2]}))
    (files / "empty.npz").write_bytes(b"")
    np.savez(files / "other-npz.npz", a=np.zeros(3))
    out.update({k: files / f"{k}.npz" for k in ("truncated", "corrupt", "not-zip", "pickle",
                                                 "empty", "other-npz")})
    out["npy"] = files / "array.npy"
    return out


def bad_inputs(root: Path, rep: Report, subset: bool = False) -> None:
    cases = list(BAD_OVERRIDES)
    files = bad_files(root / "files")
    for kind in BAD_FILES:
        cases.append(("evaluate", ["experiment=tiny", "swimmer.n_links=4",
                                   f"evaluate.library_file={files[kind]}"]))
        cases.append(("interact", ["swimmer.n_links=4", f"library.file={files[kind]}",
                                   "view.backend=Agg", "max_frames=1"]))
    if subset:  # a typo, a seed, a sweep that does not compose, two bad files
        cases = [cases[0], cases[10], cases[24], cases[len(BAD_OVERRIDES) + 2],
                 cases[len(BAD_OVERRIDES) + 5]]
    for i, (entry, args) in enumerate(cases):
        out = root / "bad" / str(i)
        rep.bad_tried += 1
        try:
            r = _run(entry, [*args, f"out_dir={out}"], root, timeout=120)
        except subprocess.TimeoutExpired:
            rep.bad_failures.append(f"{entry} {args}: not rejected within 120 s")
            continue
        lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
        rejected = r.returncode == 1
        one_line = rejected and len(lines) == 1 and lines[0].startswith("error: ")
        rep.bad_rejected += rejected
        rep.bad_before_dir += rejected and not out.exists()
        rep.bad_one_line += one_line
        if not rejected:
            rep.bad_failures.append(f"{entry} {args}: exit {r.returncode}, stderr "
                                    f"{lines[-3:]}")
        elif out.exists():
            rep.bad_failures.append(f"{entry} {args}: left {sorted(map(str, out.rglob('*')))}")
        elif "allow_pickle" in r.stderr:
            rep.bad_failures.append(f"{entry} {args}: numpy's allow_pickle advice")
        elif not one_line:  # docs/pipeline.md promises one line: listed, for the report
            rep.multi_line.append(f"{entry} {' '.join(args)}: {len(lines)} lines, first "
                                  f"{lines[0][:80]!r}")


# ---------------------------------------------------------------------- checks
def check_files(root: Path, rep: Report) -> None:
    """Every published file of every run directory is whole; every finished run is kept."""
    import pyarrow.parquet as pq
    from omegaconf import OmegaConf

    from experiments.config import config_hash
    from experiments.sinks.parquet_sink import SCHEMAS
    from rhddp.library import TrajectoryLibrary

    for f in root.rglob("*.parquet"):
        try:
            t = pq.read_table(f)
            if f.stem in SCHEMAS and t.schema != SCHEMAS[f.stem]:
                rep.corrupt.append(f"{f}: schema differs")
        except Exception as e:  # noqa: BLE001 (any failure to read is what we count)
            rep.corrupt.append(f"{f}: {e}")
    for f in root.rglob("library.npz"):
        try:
            TrajectoryLibrary.load(f)
        except Exception as e:  # noqa: BLE001
            rep.corrupt.append(f"{f}: {e}")
    for f in root.rglob("done.json"):
        try:
            done = json.loads(f.read_text())
            cfg = OmegaConf.load(f.parent / "config.yaml")
            if done.get("config_hash") != config_hash(cfg) or done.get("status") != "done":
                rep.corrupt.append(f"{f}: hash or status disagrees with config.yaml")
            for p in (done.get("outputs") or {}).values():
                for q in (p.values() if isinstance(p, dict) else [p]):
                    if isinstance(q, str) and not (f.parent / q).exists():
                        rep.corrupt.append(f"{f}: output {q} missing")
        except Exception as e:  # noqa: BLE001
            rep.corrupt.append(f"{f}: {e}")
    from experiments.store import TrajectoryStore

    interrupted = ("temporary file", "arrays without metadata")
    for objects in root.rglob("objects"):  # every trajectory store under root
        store = TrajectoryStore(objects.parent)
        for prob in store.verify():  # an interrupted write is not finished, and never read
            if not prob.what.startswith(interrupted):
                rep.corrupt.append(f"{objects.parent}: {prob.key[:12]}: {prob.what}")
        for e in store.entries():
            if store.get(e.key) is None:
                rep.corrupt.append(f"{objects.parent}: {e.key[:12]}: finished, unreadable")
            rep.store_entries += 1
    rep.tmp_left = len(list(root.rglob("*.tmp")))
    for d, text in rep.finished.items():
        done = Path(d) / "done.json"
        if not done.is_file() or done.read_text() != text:
            rep.lost.append(d)


def run_campaign(root: Path, *, kills_n: int, seed: int = 0, concurrent: bool = True,
                 bad: bool = True, bad_subset: bool = False, kinds: list[str] | None = None,
                 extra: tuple[str, ...] = ()) -> Report:
    """The campaign in ``root``; ``extra``: overrides of every killed run (smaller runs)."""
    rep = Report()
    tic = time.perf_counter()
    rng = random.Random(seed)
    if kills_n:
        full_s = 0.0
        if not kinds or "timer" in kinds:
            t0 = time.perf_counter()  # one clean run sets the timer's scale
            r = _run("run", [*TINY, *extra, "name=clean", f"out_dir={root / 'kills'}"], root)
            if r.returncode != 0:
                raise RuntimeError(f"the clean tiny run failed: {r.stderr[-2000:]}")
            full_s = time.perf_counter() - t0
            _record_finished(root / "kills", rep)
        kills(root, kills_n, rng, rep, full_s, kinds, extra)
    if concurrent:
        concurrency(root, rep)
    if bad:
        bad_inputs(root, rep, subset=bad_subset)
    check_files(root, rep)
    rep.wall_s = time.perf_counter() - tic
    return rep


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=12, help="runs killed and resumed")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-concurrency", action="store_true")
    ap.add_argument("--bad-subset", action="store_true", help="5 bad inputs, not all")
    ap.add_argument("--dir", type=Path, default=None, help="scratch directory (default: temp)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="rhddp-faults-") as tmp:
        root = a.dir or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        rep = run_campaign(root, kills_n=a.kills, seed=a.seed, concurrent=not a.no_concurrency,
                           bad_subset=a.bad_subset)
    print(f"python benchmarks/faults.py --kills {a.kills} --seed {a.seed} "
          f"({time.strftime('%Y-%m-%d')})\n")
    print(rep.table())
    return 0 if rep.ok else 1


if __name__ == "__main__":
    sys.exit(main())
