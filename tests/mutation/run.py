"""Mutation testing of the decision modules with mutmut 3 (docs/testing.md, ``make mutation``).

For each module below, a copy of the repository's ``rhddp/``, ``tests/``, ``conf/``,
``conftest.py`` and ``pyproject.toml`` is kept in ``<workdir>/<module>/`` (default
``outputs/mutation/``); mutmut mutates that copy only (its ``mutants/`` folder) and runs, for
each mutant, the selected tests that call the mutated function (forked from one pytest process;
the first failing test kills it). The repository's own ``rhddp/`` is never written.

Results are kept between runs: a second run tests only the mutants without a result (mutmut
resets those whose function or whose tests changed). ``--fresh`` starts over.

Equivalent mutants are listed in ``tests/mutation/equivalent.toml`` with their mutated line and
the argument; a listed mutant whose diff no longer shows that line counts as a survivor again.
The score of a module is ``killed / (mutants - equivalent)``; a timeout counts as killed, a
mutant that no selected test reaches ("no tests") as a survivor.

Usage: ``python tests/mutation/run.py [module ...] [--jobs 2] [--fresh] [--report-only]``.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EQUIVALENT = Path(__file__).with_name("equivalent.toml")
COPIED = ("rhddp", "tests", "conf", "conftest.py", "pyproject.toml")

# Tests far slower than the rest of their file (seconds each; numba compiles, jacfwd, a
# subprocess): left out of every selection; faster tests of the same rules stay in.
SLOW = (
    "tests/test_ddp_cache.py::test_float32_re_solves_reuse_the_model",
    "tests/test_ddp_cache.py::test_shifted_model_equals_the_model_built_at_the_shifted_nominal",
    "tests/test_ddp_cache.py::test_partial_rebuilds_equal_full_rebuilds",
    "tests/test_ddp_standalone.py::test_solving_a_linear_quadratic_problem_leaves_the_swimmer_unimported",
    "tests/test_coordinates.py::test_step_internal_jacobians_match_jacfwd",
    # failed on the unmutated tree (2026-12-20: |Vx error| 1.3e-7 > a flat 1e-7; fixed in
    # f81da69 by the 1/h² tolerance) while mutmut needs a passing selection; the reported
    # scores were computed without it
    "tests/test_ddp_lqr.py::test_one_iteration_is_riccati[collocation small cloud]",
)
DDP = ("test_ddp_rules", "test_ddp_lqr", "test_ddp_batch", "test_ddp_reference", "test_ddp_swimmer",
       "test_ddp_cache", "test_ddp_standalone")


@dataclass(frozen=True)
class Module:
    path: str
    tests: tuple[str, ...]
    #: tests left out of this module's selection (beyond SLOW), with the reason in a comment
    deselect: tuple[str, ...] = ()
    #: remove the numba decorators of the copy's module (mutmut does not mutate decorated
    #: functions); numba compiles the same Python, so the plain functions decide the same
    strip_njit: bool = False
    #: the tests written for this module's survivors (tests/test_mutation_kills_*.py)
    kills: str = ""
    env: dict[str, str] = field(default_factory=dict)


MODULES = {
    "solver": Module("rhddp/ddp/solver.py", DDP, kills="ddp"),
    "forward": Module("rhddp/ddp/forward.py", DDP, kills="ddp"),
    "backward": Module("rhddp/ddp/backward.py", (*DDP, "test_ddp_backward_kernel"), kills="ddp"),
    "divergence": Module(
        "rhddp/swimmer/divergence.py",
        ("test_divergence_rules", "test_simulate", "test_limits_rules"),
        # these also step the Gymnasium environment, whose compiled step calls the (here
        # plain, trampolined) check functions from numba code, which cannot call Python
        deselect=("tests/test_divergence_rules.py::test_each_bound_fires_just_past_its_threshold",
                  "tests/test_divergence_rules.py::test_velocity_and_energy_are_judged_after_the_step"),
        strip_njit=True, kills="simulate",
    ),
    "simulate": Module("rhddp/simulate.py",
                       ("test_simulate", "test_divergence_rules", "test_limits_rules"),
                       kills="simulate"),
    "library": Module("rhddp/library.py", ("test_library", "test_periodic", "test_controller"),
                      kills="library"),
    "controller": Module(
        "rhddp/controller.py",
        ("test_controller", "test_limits_rules", "test_periodic", "test_simulate"),
        kills="library",
    ),
    "reward": Module("rhddp/swimmer/reward.py",
                     ("test_reward_derivatives", "test_paper_constants", "test_rlpy_variant",
                      "test_coordinates", "test_simulate"), kills="reward"),
    "coordinates": Module("rhddp/swimmer/coordinates.py",
                          ("test_coordinates", "test_swimmer_errors", "test_simulate",
                           "test_periodic", "test_library"),
                          kills="coordinates"),
}

KILLED = {"killed", "timeout"}


def _status(code: int | None) -> str:
    """mutmut's status of a worker's exit code (mutmut.stats.status_by_exit_code)."""
    if code in (1, 3):
        return "killed"
    if code in (24, -24, 36, 152, 255):
        return "timeout"
    return {0: "survived", 5: "no tests", 33: "no tests", None: "not checked",
            34: "skipped", 37: "caught by type check", -9: "segfault", -11: "segfault"}.get(
                code, "suspicious")


def _sync(src: Path, dst: Path) -> None:
    """Copy ``src`` to ``dst``, writing only files whose content differs (mutmut sees the
    others unchanged) and removing files gone from ``src``."""
    if src.is_file():
        if not dst.exists() or not filecmp.cmp(src, dst, shallow=False):
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
        return
    dst.mkdir(parents=True, exist_ok=True)
    names = {p.name for p in src.iterdir() if p.name != "__pycache__" and p.suffix != ".pyc"}
    for p in dst.iterdir():
        if p.name not in names and p.name != "__pycache__":
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    for name in names:
        _sync(src / name, dst / name)


def _strip_njit(path: Path) -> None:
    text = path.read_text()
    new = re.sub(r"^@numba\.njit\(.*\)\n", "", text, flags=re.M)
    if new != text:
        path.write_text(new)


def _unescaped_ids(pyproject: Path) -> None:
    """Let pytest show non-ASCII parameter ids as they are (``[one +2π]``) in the copy.

    mutmut records the tests' node ids once and hands them back to pytest in the same
    process; an escaped id (``[one +2\\u03c0]``) is then "not found" and every mutant its
    test reaches would count as suspicious."""
    text = pyproject.read_text()
    line = "disable_test_id_escaping_and_forfeit_all_rights_to_community_support = true\n"
    if line not in text:
        head = "[tool.pytest.ini_options]\n"
        assert head in text, pyproject
        pyproject.write_text(text.replace(head, head + line))


def _tests(mod: Module) -> list[str]:
    """The module's test selection: its files and its kill tests. The selection is part of
    mutmut's cached state: changing it re-runs every mutant, editing a selected file only
    the mutants its tests reach."""
    return [f"tests/{t}.py" for t in (*mod.tests, f"test_mutation_kills_{mod.kills}")]


def prepare(name: str, mod: Module, work: Path) -> None:
    """The module's working copy with its mutmut configuration (setup.cfg)."""
    for item in COPIED:
        _sync(ROOT / item, work / item)
    if mod.strip_njit:
        _strip_njit(work / mod.path)
    _unescaped_ids(work / "pyproject.toml")
    deselect = [a for t in (*SLOW, *mod.deselect) for a in ("--deselect", t)]
    lines = [
        "[mutmut]",
        "source_paths = rhddp/",
        f"only_mutate = {mod.path}",
        "also_copy = conftest.py\n    conf",
        # exception messages are not decisions: lines raising, and message continuation lines
        "do_not_mutate_patterns = ^\\s*raise \\w+\n    ^\\s*f?\"[^\"]*\"\\)?$",
        # one argument per line (mutmut splits a setup.cfg value into lines only)
        "pytest_add_cli_args = " + "\n    ".join(["-p", "no:cacheprovider", "-m", "not slow",
                                                  *deselect]),
        "pytest_add_cli_args_test_selection = " + "\n    ".join(_tests(mod)),
    ]
    cfg = work / "setup.cfg"
    text = "\n".join(lines) + "\n"
    if not cfg.exists() or cfg.read_text() != text:
        cfg.write_text(text)


def run_mutmut(name: str, mod: Module, work: Path, jobs: int) -> float | None:
    """``mutmut run`` in the module's copy; its time in seconds, None if it failed."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OMP_WAIT_POLICY="PASSIVE", TQDM_DISABLE="1",
               MPLBACKEND="Agg", **mod.env)
    mutmut = Path(sys.executable).with_name("mutmut")
    t0 = time.monotonic()
    with open(work / "mutmut.log", "w") as log:
        rc = subprocess.run([str(mutmut), "run", "--max-children", str(jobs)], cwd=work, env=env,
                            stdout=log, stderr=subprocess.STDOUT).returncode
    elapsed = time.monotonic() - t0
    if rc != 0:
        tail = (work / "mutmut.log").read_text()[-3000:]
        print(f"[mutation] mutmut failed on {name} (exit {rc}); end of {work / 'mutmut.log'}:\n"
              f"{tail}", flush=True)
        return None
    return elapsed


_SHOW = """
import json, sys
from mutmut.mutation.diff_apply import get_diff_for_mutant
names = json.load(sys.stdin)
print(json.dumps({n: get_diff_for_mutant(n) for n in names}))
"""


def _diffs(work: Path, mutants: list[str]) -> dict[str, str]:
    """mutmut's diff of each mutant (one process for all: mutmut reads its config from the
    working directory)."""
    if not mutants:
        return {}
    out = subprocess.run([sys.executable, "-c", _SHOW], cwd=work, input=json.dumps(mutants),
                         capture_output=True, text=True, check=True,
                         env=dict(os.environ, MUTANT_UNDER_TEST=""))
    return json.loads(out.stdout)


def _added_lines(diff: str) -> list[str]:
    return [ln[1:].strip() for ln in diff.splitlines()
            if ln.startswith("+") and not ln.startswith("+++")]


def collect(name: str, mod: Module, work: Path, equivalent: dict) -> dict:
    """Counts and survivors of one module from mutmut's results in ``work``."""
    meta = json.loads((work / "mutants" / f"{mod.path}.meta").read_text())
    status = {k: _status(v) for k, v in meta["exit_code_by_key"].items()}
    diffs = _diffs(work, [k for k, st in status.items() if st not in KILLED])
    counts = {"mutants": len(status), "killed": 0, "equivalent": 0, "survived": 0,
              "timeout": 0, "no tests": 0, "not checked": 0}
    survivors, stale = [], []
    for key, st in sorted(status.items()):
        if st in KILLED:
            counts["killed"] += 1
            counts["timeout"] += st == "timeout"
            continue
        diff = diffs[key]
        eq = equivalent.get(key)
        if eq is not None and eq["mutant"].strip() in _added_lines(diff):
            counts["equivalent"] += 1
            continue
        if eq is not None:
            stale.append(key)
        counts["survived"] += 1
        counts["no tests"] += st == "no tests"
        counts["not checked"] += st == "not checked"
        survivors.append({"mutant": key, "status": st, "diff": diff})
    live = counts["mutants"] - counts["equivalent"]
    counts["score"] = counts["killed"] / live if live else 1.0
    return {"module": mod.path, **counts, "survivors": survivors, "stale_equivalents": stale}


def report(results: dict[str, dict], workdir: Path) -> str:
    rows = ["| module | mutants | killed | equivalent | survived | score |",
            "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for r in results.values():
        rows.append(f"| `{r['module']}` | {r['mutants']} | {r['killed']} | {r['equivalent']} | "
                    f"{r['survived']} | {100 * r['score']:.1f} % |")
    text = "\n".join(rows)
    details = [f"# Mutation testing ({date.today().isoformat()})", "", text, ""]
    for r in results.values():
        for s in r["survivors"]:
            details += [f"## {s['mutant']} ({s['status']})", "", "```diff", s["diff"], "```", ""]
        for k in r["stale_equivalents"]:
            details.append(f"stale entry in equivalent.toml (its line no longer matches): {k}")
    (workdir / "summary.md").write_text("\n".join(details) + "\n")
    (workdir / "summary.json").write_text(json.dumps(results, indent=1) + "\n")
    return text


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", help=f"modules to test (default: all): {list(MODULES)}")
    ap.add_argument("--workdir", type=Path, default=ROOT / "outputs" / "mutation")
    ap.add_argument("--jobs", type=int, default=2, help="mutants tested at once")
    ap.add_argument("--fresh", action="store_true", help="forget earlier results")
    ap.add_argument("--report-only", action="store_true", help="only summarize earlier results")
    args = ap.parse_args(argv)
    names = args.modules or list(MODULES)
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        ap.error(f"unknown modules {unknown}; choose from {list(MODULES)}")
    equivalent = tomllib.loads(EQUIVALENT.read_text()) if EQUIVALENT.exists() else {}
    results, failed = {}, []
    for name in names:
        mod, work = MODULES[name], args.workdir / name
        if args.fresh and work.exists():
            shutil.rmtree(work)
        if not args.report_only:
            prepare(name, mod, work)
            print(f"[mutation] {name}: mutmut run ({work / 'mutmut.log'}) ...", flush=True)
            elapsed = run_mutmut(name, mod, work, args.jobs)
            if elapsed is None:
                failed.append(name)
                continue
            print(f"[mutation] {name}: done in {elapsed:.0f} s", flush=True)
        if not (work / "mutants" / f"{mod.path}.meta").exists():
            print(f"[mutation] {name}: no results yet", flush=True)
            continue
        results[name] = collect(name, mod, work, equivalent)
    print(report(results, args.workdir))
    print(f"survivors and their diffs: {args.workdir / 'summary.md'}")
    if failed:
        raise SystemExit(f"mutmut failed on {failed}")


if __name__ == "__main__":
    main()
