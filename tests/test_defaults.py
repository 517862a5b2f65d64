"""Every default has one home: the library's settings dataclasses.

The pipeline's config (composed with no overrides), the environments and the docs' defaults
tables read the same values as those dataclasses; and changing a default in its one line
there changes it everywhere (a subprocess imports the library with that line edited).
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from experiments.config import RunConfig, receding_settings, to_library, validate
from rhddp.ddp.settings import DDPSettings
from rhddp.settings import Limits, RecedingSettings, default_ddp
from rhddp.swimmer.params import DivergenceBounds, RewardWeights, SwimmerParams

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"

#: Config group -> (the library default it must equal, the home docs/pipeline.md names).
HOMES = {
    "swimmer": (SwimmerParams(), "rhddp.swimmer.params.SwimmerParams"),
    "reward": (RewardWeights(), "rhddp.settings.RewardWeights"),
    "evaluate.limits": (Limits(), "rhddp.controller.Limits"),
    "evaluate.bounds": (DivergenceBounds(), "rhddp.swimmer.params.DivergenceBounds"),
    "receding": (RecedingSettings(), "rhddp.receding.RecedingSettings"),
}
#: The fields of default_ddp() that it sets itself; the others are DDPSettings' defaults.
DDP_OWN = {f.name for f in dataclasses.fields(DDPSettings)
           if getattr(default_ddp(), f.name) != getattr(DDPSettings(), f.name)}


def _compose(*overrides: str) -> RunConfig:
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return validate(compose("config", overrides=list(overrides)))


def _selected(group: str, option: str) -> dict:
    """The values that the group option's file sets (beyond the schema's defaults)."""
    own = OmegaConf.to_container(OmegaConf.load(CONF / group / f"{option}.yaml"))
    return {k: v for k, v in own.items() if k != "defaults"}


# ---------------------------------------------------------------------- the config
def test_the_schema_defaults_are_the_library_defaults():
    spec = OmegaConf.to_object(OmegaConf.structured(RunConfig))
    assert to_library(spec.swimmer) == SwimmerParams()
    assert to_library(spec.solver) == default_ddp()
    assert to_library(spec.reward) == RewardWeights()
    assert to_library(spec.evaluate.limits) == Limits()
    assert to_library(spec.evaluate.bounds) == DivergenceBounds()
    assert receding_settings(spec) == RecedingSettings()


def test_the_composed_config_is_the_library_defaults():
    """With no overrides, each group is its library default but for what its option's file
    sets: nothing, except the Q-model of solver=derivatives and 150 receding steps."""
    spec = _compose()
    assert to_library(spec.swimmer) == SwimmerParams(**_selected("swimmer", "default"))
    assert to_library(spec.solver) == dataclasses.replace(
        default_ddp(), **_selected("solver", "collocation"))
    assert to_library(spec.reward) == RewardWeights()
    assert to_library(spec.evaluate.limits) == Limits()
    assert to_library(spec.evaluate.bounds) == DivergenceBounds()
    assert receding_settings(spec) == dataclasses.replace(
        RecedingSettings(), **_selected("receding", "default"))
    assert _selected("solver", "collocation") == {} and _selected("swimmer", "default") == {}


def test_the_derivative_solver_differs_only_in_its_q_model():
    spec = _compose("solver=derivatives")
    assert to_library(spec.solver) == dataclasses.replace(default_ddp(), q_model="derivatives")


def test_the_receding_loop_uses_default_ddp():
    st = RecedingSettings()
    assert st.ddp == default_ddp() and st.first_iterations == default_ddp().max_iterations
    assert (st.cx, st.cu) == (RewardWeights().cx, RewardWeights().cu)


def test_conf_files_do_not_restate_library_defaults():
    """A value in a library-backed group's file that equals the library default is a second
    home for it: the file should leave it out."""
    defaults = {"swimmer": SwimmerParams(), "solver": default_ddp(),
                "receding": RecedingSettings()}
    for group, default in defaults.items():
        for path in sorted((CONF / group).glob("*.yaml")):
            for key, value in _selected(group, path.stem).items():
                assert value != getattr(default, key), f"conf/{group}/{path.name}: {key}"
    cfg = OmegaConf.load(CONF / "config.yaml")
    assert "reward" not in cfg and "limits" not in cfg.get("evaluate", {})


# ---------------------------------------------------------------------- the environments
def test_the_env_task_reads_the_library_defaults():
    from rhddp.envs.core import TaskConfig

    task = TaskConfig()
    assert (task.cx, task.cu) == (RewardWeights().cx, RewardWeights().cu)
    assert dataclasses.asdict(task.bounds) == dataclasses.asdict(DivergenceBounds())


def test_the_env_swimmer_reads_the_library_defaults():
    pytest.importorskip("gymnasium")
    from rhddp.envs.swimmer_env import SwimmerEnv

    sw, p = SwimmerEnv(n_links=3).swimmer, SwimmerParams()
    assert (sw.kn, sw.kt, sw.dt) == (p.kn, p.kt, p.dt)
    assert sw.link_length.tolist() == [p.link_length] * 3
    assert sw.link_mass.tolist() == [p.link_mass] * 3


# ---------------------------------------------------------------------- the docs
def _table(path: Path, heading: str) -> dict[str, tuple[object, str]]:
    """``key -> (value, the rest of the row)`` of the first table after ``heading`` (a row
    of several keys, `` `kn`, `kt` ``, under its first)."""
    text = path.read_text().split(heading, 1)[1]
    rows: dict[str, tuple[object, str]] = {}
    for line in text.splitlines()[1:]:
        if rows and not line.startswith("|"):
            break
        m = re.match(r"^\| `([\w.]+)`(?:, `[\w.]+`)* \| ([^|]+?) \| (.*) \|$", line)
        if m:
            try:
                value = json.loads(m[2])
            except json.JSONDecodeError:
                value = m[2]
            rows[m[1]] = (value, m[3])
    return rows


def test_the_pipeline_docs_table_is_the_library_defaults():
    rows = _table(REPO / "docs" / "pipeline.md", "### Where the defaults live")
    spec = OmegaConf.to_object(OmegaConf.structured(RunConfig))
    homes = {**HOMES, "solver": (default_ddp(), None)}
    want = set()
    for group, (default, home) in homes.items():
        node = spec
        for part in group.split("."):
            node = getattr(node, part)
        for f in dataclasses.fields(node):  # every key of the group, as the config has it
            key = f"{group}.{f.name}"
            want.add(key)
            assert key in rows, f"docs/pipeline.md: no row for {key}"
            value, rest = rows[key]
            lib = getattr(default, f.name)
            assert value == (list(lib) if isinstance(lib, tuple) else lib), key
            if group == "solver":
                home = ("rhddp.receding.default_ddp" if f.name in DDP_OWN
                        else "rhddp.ddp.DDPSettings")
            assert rest.startswith(f"`{home}`"), f"{key}: home {home}"
    assert set(rows) == want, "rows for keys the config does not have"


def test_the_env_docs_table_is_the_library_defaults():
    rows = _table(REPO / "docs" / "envs.md", "## Parameters")
    p, w = SwimmerParams(), RewardWeights()
    assert rows["link_length"][0] == p.link_length == p.link_mass
    assert rows["dt"][0] == p.dt
    assert rows["kn"][0] == f"{p.kn}, {p.kt}"  # the row `kn`, `kt`
    assert rows["cx"][0] == f"{w.cx}, {w.cu}"


# ---------------------------------------------------------------------- one line, everywhere
#: (module, the line of a default as written there, the same line with another value).
EDITS = [
    ("rhddp.ddp.settings", "    mu_growth: float = 2.0\n", "    mu_growth: float = 3.0\n"),
    ("rhddp.settings", "    cu: float = 0.04\n", "    cu: float = 0.05\n"),
    ("rhddp.swimmer.params", "    kn: float = 7.5\n", "    kn: float = 8.5\n"),
    ("rhddp.swimmer.params", "    max_energy: float = 1e3\n", "    max_energy: float = 2e3\n"),
    ("rhddp.settings", "tol_control=1e-4)", "tol_control=2e-4)"),
    ("rhddp.settings", "    warm_iterations: int = 10\n", "    warm_iterations: int = 12\n"),
]

_PROBE = r"""
import importlib.util, json, sys
from pathlib import Path

edits = json.loads(sys.argv[1])
for name in dict.fromkeys(e[0] for e in edits):  # in order: ddp settings first
    spec = importlib.util.find_spec(name)
    src = Path(spec.origin).read_text()
    for _, old, new in (e for e in edits if e[0] == name):
        assert src.count(old) == 1, f"{name}: the line {old!r} is not there once"
        src = src.replace(old, new)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    exec(compile(src, spec.origin, "exec"), module.__dict__)

from hydra import compose, initialize_config_dir
from experiments.config import receding_settings, to_library, validate
with initialize_config_dir(version_base="1.3", config_dir=str(Path("conf").resolve())):
    spec = validate(compose("config"))
st = receding_settings(spec)
out = {"config": {"swimmer.kn": spec.swimmer.kn, "reward.cu": spec.reward.cu,
                  "evaluate.bounds.max_energy": spec.evaluate.bounds.max_energy,
                  "solver.tol_control": spec.solver.tol_control,
                  "solver.mu_growth": spec.solver.mu_growth,
                  "receding.warm_iterations": spec.receding.warm_iterations},
       "pipeline": {"ddp.tol_control": st.ddp.tol_control, "ddp.mu_growth": st.ddp.mu_growth,
                    "warm_iterations": st.warm_iterations, "cu": st.cu,
                    "bounds.max_energy": to_library(spec.evaluate.bounds).max_energy}}
from rhddp.receding import RecedingSettings
from rhddp.swimmer import Swimmer
lib = RecedingSettings()
out["library"] = {"Swimmer.kn": Swimmer(3).kn, "RecedingSettings.cu": lib.cu,
                  "RecedingSettings.warm_iterations": lib.warm_iterations,
                  "RecedingSettings.ddp.tol_control": lib.ddp.tol_control}
from rhddp.envs.core import TaskConfig
from rhddp.envs.swimmer_env import SwimmerEnv
out["env"] = {"TaskConfig.cu": TaskConfig().cu,
              "TaskConfig.bounds.max_energy": TaskConfig().bounds.max_energy,
              "SwimmerEnv.swimmer.kn": SwimmerEnv(n_links=3).swimmer.kn}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def edited():
    """What the config, the pipeline, the library and the envs read after :data:`EDITS`."""
    pytest.importorskip("gymnasium")
    proc = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(EDITS)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.splitlines()[-1])


def test_one_line_reaches_the_config(edited):
    assert edited["config"] == {"swimmer.kn": 8.5, "reward.cu": 0.05,
                                "evaluate.bounds.max_energy": 2000.0,
                                "solver.tol_control": 2e-4, "solver.mu_growth": 3.0,
                                "receding.warm_iterations": 12}
    assert edited["pipeline"] == {"ddp.tol_control": 2e-4, "ddp.mu_growth": 3.0,
                                  "warm_iterations": 12, "cu": 0.05, "bounds.max_energy": 2000.0}


def test_one_line_reaches_the_library(edited):
    assert edited["library"] == {"Swimmer.kn": 8.5, "RecedingSettings.cu": 0.05,
                                 "RecedingSettings.warm_iterations": 12,
                                 "RecedingSettings.ddp.tol_control": 2e-4}


def test_one_line_reaches_the_env(edited):
    assert edited["env"] == {"TaskConfig.cu": 0.05, "TaskConfig.bounds.max_energy": 2000.0,
                             "SwimmerEnv.swimmer.kn": 8.5}
