"""The pipeline's Hydra configs through the compose API: every group option and preset
composes and validates; bad values and typos fail with a message naming the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import ConfigCompositionException, MissingConfigException
from hydra.types import RunMode
from omegaconf import OmegaConf

from experiments.callbacks import _by_group_choice, job_config, sweep_jobs
from experiments.config import (
    MAX_LINKS,
    MIN_LINKS,
    ConfigError,
    RunConfig,
    config_hash,
    run_key,
    validate,
)

CONF = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("swimmer", "solver", "receding", "library", "targets", "evaluate")


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.fixture(scope="module", autouse=True)
def hydra_conf():
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        yield


@pytest.fixture(scope="module")
def master():
    """The default config as a multirun master: cheap per-case overrides via job_config."""
    return _multirun_config([])


def test_every_group_has_options():
    for group in (*GROUPS, "experiment", "sweep"):
        assert options(group), f"conf/{group}/ is empty"


def test_defaults_are_the_main_job():
    spec = validate(compose("config"))
    assert isinstance(spec, RunConfig)
    assert spec.name == "main" and spec.swimmer.n_links == 3 and spec.library.size == 6
    assert spec.solver.q_model.value == "collocation" and spec.runtime.threads == 1


@pytest.mark.parametrize(("group", "option"),
                         [(g, o) for g in GROUPS for o in options(g)])
def test_group_option_composes(group, option):
    cfg = compose("config", overrides=[f"{group}={option}"])
    validate(cfg)
    own = OmegaConf.load(CONF / group / f"{option}.yaml")
    for key in own:
        if key == "defaults" or OmegaConf.is_interpolation(own, key):
            continue
        got = OmegaConf.to_container(cfg[group], enum_to_str=True)[key]
        want = OmegaConf.to_container(own, resolve=False)[key]
        if isinstance(want, dict):  # a nested node: the file's keys, the others from defaults
            got = {k: got[k] for k in want}
        assert got == want, f"{group}={option}: {key}"


def _header(path: Path) -> list[str]:
    return path.read_text().splitlines()[:6]


@pytest.mark.parametrize("name", options("experiment"))
def test_experiment_preset(name):
    head = _header(CONF / "experiment" / f"{name}.yaml")
    assert head[0] == "# @package _global_"
    assert any("python -m experiments." in line and f"experiment={name}" in line
               for line in head), "the header must give the command that runs the preset"
    cfg = compose("config", overrides=[f"experiment={name}"])
    spec = validate(cfg, job=_job(cfg))
    assert spec.name == name


def _job(cfg) -> str | None:
    """The entry point a config is for: a ``measure`` section is a solver run's."""
    return "solver_runs" if cfg.get("measure") is not None else None


def test_tiny_experiment_is_tiny():
    spec = validate(compose("config", overrides=["experiment=tiny"]))
    # N = 40: at N = 10 standing still is the finite-horizon optimum (tests/test_receding.py)
    assert (spec.receding.horizon, spec.receding.steps, spec.library.size) == (40, 10, 2)
    assert (spec.evaluate.episodes, spec.evaluate.steps) == (2, 20)


def _multirun_config(overrides: list[str]):
    return GlobalHydra.instance().hydra.compose_config(
        "config", overrides, run_mode=RunMode.MULTIRUN)


@pytest.mark.parametrize("name", options("sweep"))
def test_sweep_preset(name):
    head = _header(CONF / "sweep" / f"{name}.yaml")
    assert head[0] == "# @package _global_"
    assert any(f"sweep={name}" in line for line in head)
    cfg = _multirun_config([f"sweep={name}"])
    assert cfg.hydra.mode == RunMode.MULTIRUN
    params = cfg.hydra.sweeper.params
    assert params
    jobs = sweep_jobs(cfg)
    sizes = [len(str(v).split(",")) for v in params.values()]
    assert len(jobs) == math.prod(sizes)
    loader, bases = GlobalHydra.instance().hydra.config_loader, {}
    fast = lambda job: job_config(cfg, job) or _by_group_choice(cfg, job, loader, bases)  # noqa: E731
    seen: set[str] = set()
    for job in jobs:  # every swept value is valid (the callback checks every job)
        if not set(job) <= seen:
            job_cfg = fast(list(job))
            validate(job_cfg, job=_job(job_cfg))
            seen |= set(job)
    # the fast paths agree with a full composition (a group choice such as limits=none
    # composed once per choice, the leaf values applied to a copy)
    for job in (list(jobs[0]), list(jobs[-1])):
        assert config_hash(fast(job)) == config_hash(compose("config", overrides=job))


def test_paper_sweep_is_the_issue_grid():
    cfg = _multirun_config(["sweep=paper"])
    jobs = sweep_jobs(cfg)
    assert len(jobs) == 8 * 3 * 3
    values = {k: sorted({int(o.split("=")[1]) for j in jobs for o in j if o.startswith(k + "=")})
              for k in ("swimmer.n_links", "receding.horizon", "library.size")}
    assert values == {"swimmer.n_links": list(range(3, 11)), "receding.horizon": [20, 40, 60],
                      "library.size": [1, 6, 21]}


def test_command_line_sweep_overrides_the_preset():
    cfg = _multirun_config(["sweep=paper", "swimmer.n_links=3,4"])
    assert len(sweep_jobs(cfg)) == 2 * 3 * 3


@pytest.mark.parametrize(("launcher", "target"), [
    ("local", "JoblibLauncher"), ("joblib", "JoblibLauncher"), ("slurm", "SlurmLauncher"),
    ("submitit_slurm", "SlurmLauncher"), ("submitit_local", "LocalLauncher"),
])
def test_launchers(launcher, target):
    cfg = compose("config", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith(target)
    if launcher == "slurm":
        assert "export TQDM_DISABLE=1" in cfg.hydra.launcher.setup


def test_seed_feeds_library_and_evaluate(master):
    spec = validate(compose("config", overrides=["seed=7"]))
    assert spec.seed == spec.library.seed == spec.evaluate.seed == 7
    spec = validate(job_config(master, ["seed=7", "library.seed=3"]))
    assert (spec.library.seed, spec.evaluate.seed) == (3, 7)


def test_link_counts(master):
    for n in range(MIN_LINKS, MAX_LINKS + 1):
        assert validate(job_config(master, [f"swimmer.n_links={n}"])).swimmer.n_links == n


@pytest.mark.parametrize(("override", "key"), [
    (["swimmer.n_links=1"], "swimmer.n_links"),
    (["swimmer.n_links=11"], "swimmer.n_links"),
    (["swimmer.dt=-0.05"], "swimmer.dt"),
    (["swimmer.kt=10"], "swimmer.kn"),
    (["swimmer.link_length=[1.0,2.0]"], "swimmer.link_length"),
    (["swimmer.link_mass=-1"], "swimmer.link_mass"),
    (["receding.horizon=0"], "receding.horizon"),
    (["receding.plan_steps=[500]"], "receding.plan_steps"),
    (["library.size=0"], "library.size"),
    (["library.distance=[3.0,1.0]"], "library.distance"),
    (["targets.kind=jumps", "targets.jump_steps=[]"], "targets.jump_steps"),
    (["targets.jump_steps=[1000]"], "targets.jump_steps"),
    (["evaluate.episodes=0"], "evaluate.episodes"),
    (["evaluate.limits.torque=-1"], "evaluate.limits.torque"),
    (["solver.mu_shrink=2"], "solver.mu_shrink"),
    (["runtime.threads=0"], "runtime.threads"),
])
def test_bad_values_fail_with_the_key(master, override, key):
    cfg = job_config(master, override)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(cfg)


def test_evaluate_needs_a_library(master):
    with pytest.raises(ConfigError, match="evaluate.library_file"):
        validate(master, job="evaluate")
    validate(job_config(master, ["evaluate.library_file=x.npz"]), job="evaluate")


@pytest.mark.parametrize(("override", "exc", "message"), [
    ("swimmer.nlinks=3", ConfigCompositionException, "nlinks"),
    ("swimmer.n_links=three", ConfigCompositionException, "n_links"),
    ("solver.q_model=newton", ConfigCompositionException, "newton"),
    ("swimmer=nope", MissingConfigException, "swimmer/nope"),
    ("solverr=collocation", ConfigCompositionException, "solverr"),
])
def test_typos_fail_at_composition(override, exc, message):
    with pytest.raises(exc, match=message):
        compose("config", overrides=[override])


def test_config_hash(master):
    base = compose("config", overrides=["experiment=tiny"])
    same = compose("config", overrides=["experiment=tiny", "runtime.threads=2", "out_dir=/x",
                                        "runtime.progress=false"])
    other = compose("config", overrides=["experiment=tiny", "swimmer.n_links=4"])
    assert config_hash(master) != config_hash(base)
    assert config_hash(base) == config_hash(same) != config_hash(other)
    assert len(config_hash(base)) == 8
    assert run_key("", base) == f"defaults_{config_hash(base)}"
    assert run_key("swimmer.n_links=4", other) == f"swimmer.n_links=4_{config_hash(other)}"


def test_job_config_falls_back_for_group_choices():
    cfg = _multirun_config(["experiment=tiny"])
    assert job_config(cfg, ["library=paper"]) is None
    assert job_config(cfg, ["experiment=tiny", "seed=3"]).library.seed == 3
    fast = job_config(cfg, ["experiment=tiny", "swimmer.n_links=5"])
    full = compose("config", overrides=["experiment=tiny", "swimmer.n_links=5"])
    assert config_hash(fast) == config_hash(full)


def test_hydra_composes_again_only_the_jobs_the_callback_has_not_validated(monkeypatch):
    """Hydra's basic sweeper composes every job once more before launching
    (``validate_batch_is_legal``); after the pipeline callback validated a sweep's jobs it
    skips those (``experiments.callbacks._skip_hydra_recomposition``), and still composes any
    other job."""
    from types import SimpleNamespace

    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    import experiments.callbacks as cb

    monkeypatch.setattr(cb, "_VALIDATED", {("a=1",), ("a=2",)})
    cb._skip_hydra_recomposition()
    cb._skip_hydra_recomposition()  # installed once
    composed = []
    loader = SimpleNamespace(load_sweep_config=lambda master_config, sweep_overrides:
                             composed.append(sweep_overrides))
    fake = SimpleNamespace(hydra_context=SimpleNamespace(config_loader=loader), config=object())
    BasicSweeper.validate_batch_is_legal(fake, [["a=1"], ["a=3"], ["a=2"], ["b=1"]])
    assert composed == [["a=3"], ["b=1"]]
    composed.clear()
    BasicSweeper.validate_batch_is_legal(fake, [["a=1"], ["a=2"]])
    assert composed == []
