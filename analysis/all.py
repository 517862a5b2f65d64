"""Regenerate every figure: run the experiments they need (reusing finished runs), then
every figure script, then ``docs/results.md``.

    python -m analysis.all            # the default profile: ~40 min on 2 cores
    python -m analysis.all --quick    # a few minutes: fewer, shorter runs
    python -m analysis.all --profile full   # the presets at full size (hours)
    python -m analysis.all --no-run --only fig1b   # redraw one figure from the last runs
    make figures                      # = python -m analysis.all

Experiments go through the pipeline's entry points, in this process, into the run directories
the command line would use (:mod:`analysis.jobs`): ``<out>/run/fig1/<run key>/`` and so on; a
run whose directory holds a finished run is reused, so a second call only redraws. Each
profile names its runs ``<preset name><suffix>`` (``fig1``, ``fig1-quick``, ...), so profiles
never mix. The default profile draws into ``docs/figures/`` and renders ``docs/results.md``;
another profile ``p`` into ``docs/figures/p/`` (results page included). The run directories
each script read go to ``<out>/analysis/manifest<suffix>.json``; a script run on its own
(or its notebook) reads ``manifest.json``, the default profile's, unless given ``--data`` or
``--manifest``.

Experiments of a profile (the presets are in ``conf/experiment/``):

- ``fig1``: experiment=fig1 (3 links, N = 40, plans kept at three moments) -> Fig. 1a;
- ``fig1b``: experiment=fig1b (3 links, far targets: the limit cycle) -> Fig. 1b;
- ``fig2``: experiment=fig2 (5 links swimming to targets 5 m away) -> Fig. 2a;
- ``divergence``: the pipeline's sweeps of ``experiment=divergence_study``
  (:mod:`analysis.studies.divergence.sweep`: nested libraries per link count and library
  seed, three base trajectories, limits none / angular velocity 2 rad/s / torque 10 N m,
  blow-ups, integrator check, raw-metric and target-weight checks; ``python -m
  experiments.run -m`` on the joblib launcher, one process per core) -> divergence vs.
  library size;
- ``variant``: the same study, smaller, with the RLPy/GRL ports' equations and RLPy's reward, with
  the exact equations and eq. (8), and with each of the two changes alone: the pipeline's
  sweeps of ``experiment=divergence_rlpy`` (``sweep=divergence_rlpy`` and
  ``divergence_rlpy_substeps``) once per :data:`VARIANTS` entry (:func:`variant_commands`)
  -> :mod:`analysis.divergence_rlpy`;
- ``links``: experiment=links for each link count -> time to target, final error;
- ``solver``: the pipeline's solver runs (:mod:`experiments.solver_runs`: ``python -m
  experiments.solver_runs -m experiment=<e> sweep=<e>`` for each of :data:`SOLVER_SWEEPS`, on
  the basic launcher: one timed run at a time) -> DDP convergence from scratch, solver speed.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import logging
import os
import re
import runpy
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("TQDM_DISABLE", "1")
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # see benchmarks/bench_ddp.py

from analysis.common import FIGURES, OUTPUTS, REPO  # noqa: E402
from analysis.studies.divergence import sweep as study_sweep  # noqa: E402

log = logging.getLogger("analysis.all")

#: The figure scripts, in order, and the experiments each reads.
SCRIPTS = {
    "fig1a": ("fig1",),
    "fig1b": ("fig1b",),
    "fig2a": ("fig2",),
    "fig2b": (),
    "divergence": ("divergence",),
    "divergence_rlpy": ("variant",),
    "sweeps": ("fig1", "fig1b", "fig2", "links"),
    "convergence": ("solver",),
    "links": ("links",),
    "speed": ("solver",),
}
@dataclass(frozen=True)
class Profile:
    """The experiments of one profile, as overrides of the presets."""

    suffix: str
    fig1: tuple[str, ...] = ("experiment=fig1",)
    fig1b: tuple[str, ...] = ("experiment=fig1b",)
    fig2: tuple[str, ...] = ("experiment=fig2",)
    #: the divergence study's overrides: ``common`` to its four sweeps, and per sweep
    #: (:data:`analysis.studies.divergence.sweep.SWEEPS`); none: the study at full size
    divergence: dict[str, tuple[str, ...]] = field(default_factory=dict)
    #: the RLPy/GRL variant's sweeps' overrides: ``common`` to both, and per sweep of
    #: :data:`VARIANT_SWEEPS` (none: the presets as they are)
    variant: dict[str, tuple[str, ...]] = field(default_factory=dict)
    links: tuple[str, ...] = ("experiment=links",)
    link_counts: tuple[int, ...] = (3, 4, 5, 6, 7, 8, 9, 10)
    #: the solver runs' overrides per sweep of :data:`SOLVER_SWEEPS` (none: the presets)
    solver: dict[str, tuple[str, ...]] = field(default_factory=dict)
    common: tuple[str, ...] = ("runtime.record=false",)


PROFILES: dict[str, Profile] = {
    # The presets as they are: the brief's full grid (hours on 2 cores).
    "full": Profile(suffix="-full", solver={"solver_convergence": ("measure.problems=4",)}),
    # 38.9 min on 2 cores from scratch (2026-12-24; docs/pipeline.md, "Time per part"): the
    # divergence study 32.8 min, the RLPy/GRL variant's eight sweeps 4.5 min, the rest under
    # 2 min; 240 receding steps for time to target.
    "default": Profile(
        suffix="",
        links=("experiment=links", "receding.steps=240", "evaluate.steps=300"),
    ),
    # A few minutes: everything, small.
    "quick": Profile(
        suffix="-quick",
        fig1=("experiment=fig1", "receding.steps=200", "receding.plan_steps=[40,100,160]",
              "evaluate.steps=100"),
        fig1b=("experiment=fig1b", "library.size=3", "receding.steps=160"),
        fig2=("experiment=fig2", "library.size=2", "receding.steps=120", "evaluate.episodes=4",
              "evaluate.steps=200"),
        divergence={
            "common": ("receding.steps=80", "evaluate.episodes=64", "evaluate.steps=300",
                       "targets.jump_steps=[100,200]"),
            **{sw: ("swimmer.n_links=3,5", "library.seed=0,1", "library.size=1,6,21")
               for sw in ("divergence_study", "divergence_study_substeps",
                          "divergence_study_raw")}},
        variant={"common": ("receding.steps=80", "evaluate.episodes=64", "evaluate.steps=300",
                            "targets.jump_steps=[100,200]", "swimmer.n_links=3",
                            "library.size=1,6")},
        links=("experiment=links", "receding.steps=120", "evaluate.steps=150"),
        link_counts=(3, 4, 5),
        solver={"solver_convergence": ("swimmer.n_links=3", "measure.iterations=60"),
                "solver_speed": ("swimmer.n_links=3,5,7,10", "measure.iterations=2"),
                "receding_speed": ("swimmer.n_links=3,5,10", "measure.steps=4")},
    ),
    # Seconds: the tests' dataset (tiny preset with overrides).
    "tiny": Profile(
        suffix="-tiny",
        fig1=("experiment=tiny", "receding.plan_steps=[2,4,6]", "library.size=1"),
        fig1b=("experiment=tiny", "receding.steps=16"),
        fig2=("experiment=tiny", "swimmer.n_links=5", "targets=fixed", "library.size=1"),
        divergence={
            "common": ("receding.steps=12", "evaluate.episodes=8", "evaluate.steps=40",
                       "targets.jump_steps=[15,30]", "library.refine_episodes=8",
                       "library.grow=[2]", "swimmer.n_links=3", "library.seed=0"),
            "divergence_study": ("library.base=ahead,behind", "library.size=1,2"),
            "divergence_study_substeps": ("library.base=ahead,behind", "library.size=1,2",
                                          "evaluate.substeps=2"),
            "divergence_study_raw": ("library.size=1,2", "evaluate.substeps=1,2"),
            "divergence_study_weights": ("library.size=2",)},
        # the variant: a short horizon, so that its builds take about a second each (the test
        # checks the four runs' plumbing, not their numbers)
        variant={"common": ("receding.horizon=10", "receding.steps=6", "evaluate.episodes=8",
                            "evaluate.steps=40", "targets.jump_steps=[15,30]",
                            "swimmer.n_links=3", "library.size=1,2"),
                 "divergence_rlpy_substeps": ("evaluate.substeps=2",)},
        links=("experiment=tiny", "targets=fixed", "library.size=1"),
        link_counts=(3, 4),
        solver={"solver_convergence": ("swimmer.n_links=3", "measure.problems=1",
                                       "measure.iterations=8", "measure.horizon=10"),
                "solver_speed": ("swimmer.n_links=3,4", "measure.iterations=1",
                                 "measure.horizon=10"),
                "receding_speed": ("swimmer.n_links=3", "measure.steps=2", "measure.horizon=10")},
    ),
}


def _name(overrides: tuple[str, ...], base: str, p: Profile, out: Path) -> list[str]:
    return [*overrides, *p.common, f"name={base}{p.suffix}", f"out_dir={out}"]


#: The RLPy/GRL variant and its three comparisons (:mod:`analysis.divergence_rlpy`): key,
#: ``variant.equations``, ``variant.reward_form``. The exact twin first: its trajectories are
#: the divergence study's rest starts, already in the store.
VARIANTS = (("exact", "exact", "paper"), ("rlpy_reward", "exact", "rlpy"),
            ("rlpy", "rlpy", "rlpy"), ("rlpy_equations", "rlpy", "paper"))
#: The variant's sweeps (``conf/sweep/``), each run once per :data:`VARIANTS` entry.
VARIANT_SWEEPS = ("divergence_rlpy", "divergence_rlpy_substeps")


def variant_dir(out: Path, key: str, suffix: str = "") -> Path:
    return Path(out) / "run" / f"divergence_rlpy-{key}{suffix}"


def variant_commands(p: Profile, out: Path, *, jobs: int = 2
                     ) -> list[tuple[str, str, list[str]]]:
    """``(key, sweep, command)`` of every variant multirun: ``python -m experiments.run -m
    experiment=divergence_rlpy sweep=<sweep>`` with the entry's ``variant.*`` and the profile's
    overrides, named ``divergence_rlpy-<key><suffix>``, on the joblib launcher with ``jobs``
    processes (1: the basic launcher)."""
    return [(key, sw, [sys.executable, "-m", "experiments.run", "-m",
                       "experiment=divergence_rlpy", f"sweep={sw}",
                       *p.variant.get("common", ()), *p.variant.get(sw, ()),
                       f"variant.equations={eq}", f"variant.reward_form={rw}",
                       f"name=divergence_rlpy-{key}{p.suffix}", f"out_dir={out}",
                       "runtime.threads=1", *study_sweep.launcher(jobs)])
            for key, eq, rw in VARIANTS for sw in VARIANT_SWEEPS]


def run_variant(p: Profile, out: Path) -> dict[str, float]:
    """The variant's multiruns (:func:`variant_commands`), one after the other, on as many
    processes as there are cores (``RHDDP_STUDY_JOBS``); finished runs are reused. Each
    multirun's log goes to ``<out>/analysis/divergence_rlpy-<key>_<sweep><suffix>.log``.
    Returns the seconds each variant took."""
    jobs = study_sweep.jobs()
    times: dict[str, float] = {}
    for key, sw, cmd in variant_commands(p, out, jobs=jobs):
        logs = out / "analysis" / f"divergence_rlpy-{key}_{sw}{p.suffix}.log"
        times[key] = times.get(key, 0.0) + _multirun(cmd, logs, f"the variant's sweep {sw}",
                                                     variant_dir(out, key, p.suffix))
        log.info("variant %s: sweep %s done (%.0f s so far)", key, sw, times[key])
    return times


def run_experiments(p: Profile, out: Path, *, study_so_far: bool = False
                    ) -> dict[str, list[str]]:
    """Run (or reuse) every experiment of profile ``p``; the run directories per experiment.
    ``study_so_far``: the divergence study is not run, its files finished so far are read."""
    from analysis.jobs import run_job
    from experiments.readers import finished_runs

    dirs: dict[str, list[str]] = {k: [] for k in ("fig1", "fig1b", "fig2", "divergence",
                                                   "variant", "links", "solver")}
    for key in ("fig1", "fig1b", "fig2"):
        dirs[key].append(str(run_job("run", _name(getattr(p, key), key, p, out))))
    tic = time.perf_counter()
    if not study_so_far:
        run_study(p, out)
    study_dir = study_sweep.sweep_dir(out, p.suffix)
    dirs["divergence"] = [str(d) for d in finished_runs([study_dir])]
    log.info("divergence study: %d runs in %s (%.0f s)", len(dirs["divergence"]), study_dir,
             time.perf_counter() - tic)
    tic = time.perf_counter()
    if not study_so_far:
        run_variant(p, out)
    dirs["variant"] = [str(d) for key, _, _ in VARIANTS
                       for d in finished_runs([variant_dir(out, key, p.suffix)])]
    log.info("variant: %d runs (%.0f s)", len(dirs["variant"]), time.perf_counter() - tic)
    for d in p.link_counts:
        dirs["links"].append(str(run_job("run", _name((*p.links, f"swimmer.n_links={d}"),
                                                      "links", p, out))))
    tic = time.perf_counter()
    dirs["solver"] = [str(d) for d in finished_runs(run_solver(p, out))]
    log.info("solver runs: %d (%.0f s)", len(dirs["solver"]), time.perf_counter() - tic)
    return dirs


#: The solver runs' presets and sweeps (``conf/experiment/<e>.yaml``, ``conf/sweep/<e>.yaml``)
SOLVER_SWEEPS = ("solver_convergence", "solver_speed", "receding_speed")


def solver_commands(p: Profile, out: Path) -> list[list[str]]:
    """``python -m experiments.solver_runs -m experiment=<e> sweep=<e>`` for each of
    :data:`SOLVER_SWEEPS` with the profile's overrides, named ``<e><suffix>`` under ``out``,
    on the basic launcher (one process: the timed runs do not share the cores)."""
    return [[sys.executable, "-m", "experiments.solver_runs", "-m", f"experiment={e}",
             f"sweep={e}", *p.solver.get(e, ()), f"name={e}{p.suffix}", f"out_dir={out}",
             "runtime.threads=1"] for e in SOLVER_SWEEPS]


def run_solver(p: Profile, out: Path) -> list[Path]:
    """Run (or reuse) the solver sweeps; their sweep directories. Each multirun's log goes to
    ``<out>/analysis/<sweep><suffix>.log``."""
    dirs = []
    for e, cmd in zip(SOLVER_SWEEPS, solver_commands(p, out), strict=True):
        sweep_dir = out / "solver_runs" / f"{e}{p.suffix}"
        _multirun(cmd, out / "analysis" / f"{e}{p.suffix}.log", f"the solver sweep {e}",
                  sweep_dir)
        dirs.append(sweep_dir)
    return dirs


#: What a finished multirun's stamp depends on besides its command line: the configs and the
#: code that compose, validate and name its jobs. A change there reruns the multirun (which
#: still reuses every finished run whose config it names).
STAMP_SOURCES = ("conf", "experiments", "rhddp")
_SWEEP_LINE = re.compile(r"sweep .+?: (\d+) jobs: (\d+) runs finished, (\d+) failed")


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """A digest of the ``.py`` and ``.yaml`` files under :data:`STAMP_SOURCES`."""
    h = hashlib.sha1()
    for root in STAMP_SOURCES:
        for f in sorted((REPO / root).rglob("*")):
            if f.is_file() and f.suffix in (".py", ".yaml"):
                h.update(str(f.relative_to(REPO)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def _finished(sweep_dir: Path) -> dict[str, str]:
    from experiments.readers import finished_runs

    return {r.name: json.loads((r / "done.json").read_text()).get("config_hash", "")
            for r in finished_runs([sweep_dir])}


def _stamp_holds(stamp: Path, key: dict, sweep_dir: Path) -> bool:
    """Whether ``stamp`` records this multirun (same command and sources) as complete and
    every run it listed is still there, finished, with the same config hash."""
    try:
        st = json.loads(stamp.read_text())
    except (OSError, ValueError):
        return False
    if st.get("key") != key:
        return False
    for name, h in st.get("runs", {}).items():
        done = sweep_dir / name / "done.json"
        try:
            if json.loads(done.read_text()).get("config_hash", "") != h:
                return False
        except (OSError, ValueError):
            return False
    return True


def _multirun(cmd: list[str], logs: Path, what: str, sweep_dir: Path) -> float:
    """Run one multirun command from the repository; its output to ``logs``; its seconds.

    A multirun whose jobs all finished leaves a stamp beside its log (``<log>.complete.json``:
    its command line, :func:`source_digest` and the finished runs of ``sweep_dir``); while the
    stamp holds (:func:`_stamp_holds`) the command is not started again, so a second call
    costs no job composition and validation (minutes for the study's 810 jobs)."""
    tic = time.perf_counter()
    stamp = logs.with_name(logs.name + ".complete.json")
    key = {"command": cmd[1:], "sources": source_digest()}
    if _stamp_holds(stamp, key, sweep_dir):
        log.info("%s: complete (%s), not rerun", what, stamp)
        return 0.0
    proc = subprocess.run(cmd, cwd=REPO, env={**os.environ, "TQDM_DISABLE": "1"},
                          capture_output=True, text=True)
    logs.parent.mkdir(parents=True, exist_ok=True)
    logs.write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        raise SystemExit(f"{what} failed:\n{' '.join(cmd)}\n"
                         f"{proc.stdout[-3000:]}{proc.stderr[-3000:]}")
    m = _SWEEP_LINE.search(proc.stdout + proc.stderr)
    if m and int(m[1]) == int(m[2]) and int(m[3]) == 0:
        from experiments.rundir import write_json

        write_json(stamp, {"key": key, "runs": _finished(sweep_dir)})
    else:
        stamp.unlink(missing_ok=True)
    return time.perf_counter() - tic


def run_study(p: Profile, out: Path) -> dict[str, float]:
    """The divergence study's four sweeps (:func:`analysis.studies.divergence.sweep.commands`)
    with the profile's overrides, one after the other, each on as many processes as there are
    cores (``RHDDP_STUDY_JOBS`` sets another number); finished runs are reused. Each sweep's
    log goes to ``<out>/analysis/<sweep><suffix>.log``. Returns the seconds each sweep took."""
    jobs = study_sweep.jobs()
    common = p.divergence.get("common", ())
    times = {}
    for sw, cmd in zip(study_sweep.SWEEPS, study_sweep.commands((), p.suffix, out, jobs=jobs),
                       strict=True):
        i = cmd.index(f"sweep={sw}") + 1
        cmd[i:i] = [*common, *p.divergence.get(sw, ())]
        times[sw] = _multirun(cmd, out / "analysis" / f"{sw}{p.suffix}.log",
                              f"the divergence study's sweep {sw}",
                              study_sweep.sweep_dir(out, p.suffix))
        log.info("divergence study: sweep %s %.0f s", sw, times[sw])
    return times


def write_manifest(path: Path, dirs: dict[str, list[str]]) -> dict[str, list[str]]:
    manifest = {script: [d for key in keys for d in dirs[key]] for script, keys in SCRIPTS.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def run_scripts(manifest: dict[str, list[str]], figures: Path, manifest_path: Path,
                only: list[str] | None = None) -> dict[str, float]:
    """Run each figure script as ``python -m analysis.<script>`` would (in this process)."""
    times = {}
    for script in SCRIPTS:
        if only and script not in only:
            continue
        argv = [f"analysis.{script}", "--figures", str(figures), "--manifest", str(manifest_path)]
        if manifest[script]:
            argv += ["--data", *manifest[script]]
        tic = time.perf_counter()
        saved = sys.argv
        try:
            sys.argv = argv
            runpy.run_module(f"analysis.{script}", run_name="__main__", alter_sys=True)
        finally:
            sys.argv = saved
        times[script] = time.perf_counter() - tic
        log.info("figure script %s: %.1f s", script, times[script])
    return times


def runs_compute(manifest: dict[str, list[str]]) -> dict[str, float]:
    """How many runs the figures rest on and their compute time (their ``done.json``)."""
    dirs = {d for v in manifest.values() for d in v}
    walls = [json.loads((Path(d) / "done.json").read_text()).get("wall_time_s", 0.0)
             for d in dirs if (Path(d) / "done.json").is_file()]
    return {"runs": len(walls), "runs_compute_s": round(float(sum(walls)), 1)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.all",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", choices=sorted(PROFILES), default="default")
    ap.add_argument("--quick", action="store_const", dest="profile", const="quick",
                    help="= --profile quick (a few minutes)")
    ap.add_argument("--out", type=Path, default=OUTPUTS, help="pipeline output root")
    ap.add_argument("--figures", type=Path, default=None,
                    help="default: docs/figures (other profiles: docs/figures/<profile>)")
    ap.add_argument("--results", type=Path, default=None,
                    help="the results page to render ('-': none; default: docs/results.md, "
                         "other profiles: <figures>/results.md)")
    ap.add_argument("--only", nargs="+", choices=sorted(SCRIPTS), help="only these scripts")
    ap.add_argument("--no-run", action="store_true",
                    help="do not run experiments: redraw from the manifest's runs")
    ap.add_argument("--study-so-far", action="store_true",
                    help="run the other experiments but draw the divergence study from its "
                         "files finished so far (a later call completes it)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s] %(message)s",
                        datefmt="%H:%M:%S")
    import torch

    torch.set_num_threads(1)
    p = PROFILES[a.profile]
    out = a.out.resolve()
    default = a.profile == "default"
    if a.figures is None:
        a.figures = FIGURES if default else FIGURES / a.profile
    if a.results is None:
        a.results = REPO / "docs" / "results.md" if default else a.figures / "results.md"
    manifest_path = out / "analysis" / f"manifest{p.suffix}.json"
    tic = time.perf_counter()
    if a.no_run:
        manifest = json.loads(manifest_path.read_text())
    else:
        dirs = run_experiments(p, out, study_so_far=a.study_so_far)
        manifest = write_manifest(manifest_path, dirs)
    t_exp = time.perf_counter() - tic
    a.figures.mkdir(parents=True, exist_ok=True)
    run_scripts(manifest, a.figures, manifest_path, a.only)
    from analysis import common, results

    common.update_numbers(a.figures, "run", {
        "profile": a.profile, "experiments_s": round(t_exp, 1),
        "total_s": round(time.perf_counter() - tic, 1),
        **runs_compute(manifest)})
    if str(a.results) != "-":
        results.render(a.figures / common.NUMBERS, a.results, figures=a.figures)
        log.info("results page: %s", a.results)
        for name in results.STUDY_PAGES:
            page = results.render_study(name, a.figures / common.NUMBERS,
                                        a.results.parent / "studies" / f"{name}.md")
            log.info("study page: %s", page)
        if default:
            results.render_readme(a.figures / common.NUMBERS, REPO / "README.md")
    log.info("profile %s: experiments %.0f s, all %.0f s; figures in %s", a.profile, t_exp,
             time.perf_counter() - tic, a.figures)


if __name__ == "__main__":
    main()

