"""Validation before work: every value a later stage rejects fails at validation (the compose
API); a bad library file fails both entry points before any directory exists; a group or key
typo names what exists (subprocesses: what a user sees)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from experiments.checks import config_groups, unknown_override
from experiments.config import ConfigError, RunConfig, validate
from rhddp.library import TrajectoryLibrary
from rhddp.swimmer import Swimmer
from rhddp.swimmer.system import swimmer_metadata

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "TQDM_DISABLE": "1", "OMP_WAIT_POLICY": "PASSIVE", "PYTHONPATH": str(ROOT)}
ENV.pop("HYDRA_FULL_ERROR", None)


@pytest.fixture(scope="module", autouse=True)
def hydra_conf():
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "conf")):
        yield


# values each later stage rejects (numpy's SeedSequence, torch's manual_seed, the int64
# seed column, the samplers, the target schedules, the library's settings), and keys
# that `+key=value` would add and OmegaConf would drop
BAD = [
    (["seed=-1"], "seed must be"),
    (["seed=9223372036854775808"], "seed must be"),
    (["library.seed=-1"], "library.seed must be"),
    (["evaluate.seed=-1"], "evaluate.seed must be"),
    (["receding.seed=-1"], "receding.seed must be"),
    (["library.distance=[1.0,inf]"], "library.distance"),
    (["targets.distance=[2.0,inf]"], "targets.distance"),
    (["targets.jump_radius=[0.0,1.0]"], "targets.jump_radius"),
    (["targets.jump_steps=[10,10]"], "targets.jump_steps must not repeat"),
    (["targets.jump_steps=[300]"], "targets.jump_steps must be < evaluate.steps=300"),
    (["experiment=tiny", "targets.jump_steps=[20]"], "targets.jump_steps must be <"),
    (["targets.jump_steps=[0]"], "targets.jump_steps must be >= 1"),
    (["receding.init_noise=inf"], "receding.init_noise"),
    (["receding.steps=0"], "receding.steps"),
    (["receding.warm_iterations=0"], "receding.warm_iterations"),
    (["receding.plan_steps=[150]"], "receding.plan_steps"),
    (["library.size=0"], "library.size"),
    (["evaluate.steps=0"], "evaluate.steps"),
    (["evaluate.record_episodes=-1"], "evaluate.record_episodes"),
    (["evaluate.trail_steps=0"], "evaluate.trail_steps"),
    (["evaluate.reach_radius=0"], "evaluate.reach_radius"),
    (["evaluate.bounds.max_energy=0"], "evaluate.bounds.max_energy"),
    (["evaluate.limits.angular_velocity=0"], "evaluate.limits.angular_velocity"),
    (["targets.speed=0"], "targets.speed"),
    (["targets.angle=4"], "targets.angle"),
    (["solver.max_iterations=0"], "solver.max_iterations"),
    (["solver.alpha_min=2"], "solver.alpha_min"),
    (["solver.collocation_pattern=full"], "solver.collocation_pattern"),
    (["out_dir="], "out_dir"),
    (["+solvr=derivatives"], "unknown key solvr"),
    (["+swimmer.nlinks=3"], r"unknown key swimmer\.nlinks \(did you mean swimmer\.n_links"),
]


@pytest.mark.parametrize(("overrides", "message"), BAD, ids=[" ".join(o) for o, _ in BAD])
def test_bad_value_is_rejected_at_validation(overrides, message):
    cfg = compose("config", overrides=overrides)
    with pytest.raises(ConfigError, match=message) as info:
        validate(cfg)
    assert "\n" not in str(info.value)


def test_seed_names_the_seed_not_its_interpolations():
    with pytest.raises(ConfigError, match=r"^invalid config: seed must be .* got -1$"):
        validate(compose("config", overrides=["seed=-1"]))


def test_the_largest_seed_passes():
    spec = validate(compose("config", overrides=[f"seed={2**63 - 1}"]))
    assert spec.library.seed == spec.evaluate.seed == 2**63 - 1


def cli(entry: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", f"experiments.{entry}", *args], cwd=ROOT,
                          env=ENV, capture_output=True, text=True, timeout=120)


def _one_error_line(res: subprocess.CompletedProcess) -> str:
    assert res.returncode == 1, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    return lines[0]


def test_negative_seed_fails_before_any_directory(tmp_path):
    tic = time.perf_counter()
    line = _one_error_line(cli("run", "seed=-1", f"out_dir={tmp_path}"))
    assert line.startswith("error: invalid config: seed must be")
    assert not any(tmp_path.iterdir())
    assert time.perf_counter() - tic < 30


# ---------------------------------------------------------------------- library files
def _library(n_links: int) -> TrajectoryLibrary:
    g = torch.Generator().manual_seed(0)
    P, nz = 12, 2 * n_links + 3
    return TrajectoryLibrary(
        z=torch.randn(P, nz, generator=g, dtype=torch.float64),
        u=torch.zeros(P, n_links - 1, dtype=torch.float64),
        K=torch.zeros(P, n_links - 1, nz, dtype=torch.float64),
        metadata=swimmer_metadata(Swimmer(n_links), cx=2.0, cu=0.04))


def _bad_file(kind: str, tmp: Path) -> tuple[Path, str]:
    """A bad library file of ``kind`` and a part of the message it must get."""
    good = _library(3).save(tmp / "good.npz")
    path = tmp / f"{kind}.npz"
    data = good.read_bytes()
    if kind == "links":  # a 3-link library for the 4-link swimmer the commands ask for
        path = good
        return path, "n_links=3"
    if kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
        return path, "is not a library file"
    if kind == "corrupt":  # inside the first array's data: the zip's CRC check fails
        b = bytearray(data)
        b[200:400] = bytes(x ^ 0xFF for x in b[200:400])
        path.write_bytes(bytes(b))
        return path, "corrupt"
    if kind == "not-zip":
        path.write_text("not a library\n")
        return path, "not an .npz (zip) archive"
    if kind == "other-npz":
        np.savez(path, a=np.zeros(3))
        return path, "lacks"
    if kind == "missing":
        return tmp / "nowhere.npz", "no library file"
    raise ValueError(kind)


KINDS = ["links", "truncated", "corrupt", "not-zip", "other-npz", "missing"]
#: Both entry points read the file through the same validation (experiments/checks.py); each
#: case is a fresh process (~2.5 s of imports), so the default suite runs every kind through
#: `evaluate` and two through `interact` (a wrong swimmer and a damaged archive); the rest
#: are marked slow.
INTERACT_DEFAULT = ("links", "truncated")
CASES = [pytest.param(kind, entry, id=f"{kind}-{entry}",
                      marks=() if entry == "evaluate" or kind in INTERACT_DEFAULT
                      else pytest.mark.slow)
         for kind in KINDS for entry in ("evaluate", "interact")]


@pytest.mark.parametrize("kind, entry", CASES)
def test_bad_library_file_fails_before_any_directory(tmp_path, entry, kind):
    files, out = tmp_path / "files", tmp_path / "out"
    files.mkdir()
    path, message = _bad_file(kind, files)
    if entry == "evaluate":
        args = ["experiment=tiny", "swimmer.n_links=4", f"evaluate.library_file={path}"]
        key = "evaluate.library_file"
    else:
        args = ["swimmer.n_links=4", f"library.file={path}", "view.backend=Agg",
                "max_frames=1"]
        key = "library.file"
    line = _one_error_line(cli(entry, *args, f"out_dir={out}"))
    assert line.startswith(f"error: invalid {key}: ") and str(path) in line, line
    assert message in line, line
    assert "allow_pickle" not in line
    assert not out.exists(), sorted(out.rglob("*"))


# ---------------------------------------------------------------------- typos
def test_unknown_group_names_the_groups():
    groups = config_groups("config")
    assert groups == ["swimmer", "solver", "receding", "library", "targets", "evaluate",
                      "limits", "experiment", "sweep"]
    message = unknown_override("solvr=derivatives", RunConfig, groups)
    assert "unknown config group or key 'solvr' (did you mean 'solver'?)" in message
    assert ("groups: swimmer, solver, receding, library, targets, evaluate, limits, "
            "experiment, sweep") in message
    for fine in ("solver=derivatives", "swimmer.n_links=4", "experiment=tiny", "seed=3",
                 "hydra/launcher=local", "hydra.verbose=true", "evaluate.limits.torque=1",
                 "swimmer.link_length=[1,2,3]"):
        assert unknown_override(fine, RunConfig, groups) is None, fine
    nested = unknown_override("evaluate.limits.torqe=1", RunConfig, groups)
    assert "'evaluate.limits' has no key 'torqe' (did you mean 'evaluate.limits.torque'?)" \
        in nested


@pytest.mark.parametrize("override", ["solvr=derivatives", "+solvr=derivatives"])
def test_group_typo_on_the_command_line(tmp_path, override):
    line = _one_error_line(cli("run", override, f"out_dir={tmp_path}"))
    assert "unknown config group or key 'solvr'" in line and "groups: swimmer, solver" in line
    assert "To append" not in line
    assert not any(tmp_path.iterdir())


def test_interact_group_typo(tmp_path):
    line = _one_error_line(cli("interact", "solver=derivatives", f"out_dir={tmp_path}"))
    assert "unknown config group or key 'solver'; groups: swimmer;" in line
    assert not any(tmp_path.iterdir())
