"""The paper's constants and the task's defaults, asserted against values written here from
the paper (Tassa, Erez & Smart 2007, §3-4, and the public ports of the authors' code), never
imported from the code under test: dt = 0.05 s, horizon N = 40, kn / kt = 25 (kn = 7.5,
kt = 0.3), unit link lengths and masses, reward weights cx = 2, cu = 0.04 (eq. 8)."""

from __future__ import annotations

import pathlib

import pytest
import torch

PAPER = {"dt": 0.05, "N": 40, "kn": 7.5, "kt": 0.3, "cx": 2.0, "cu": 0.04, "length": 1.0,
         "mass": 1.0}


def test_swimmer_defaults_are_the_papers():
    from rhddp.swimmer import Swimmer

    sw = Swimmer(5)
    assert sw.dt == PAPER["dt"]
    assert sw.kn == PAPER["kn"] and sw.kt == PAPER["kt"]
    assert sw.kn / sw.kt == pytest.approx(25.0, rel=1e-12)
    assert torch.all(sw.link_length == PAPER["length"])
    assert torch.all(sw.link_mass == PAPER["mass"])


def test_reward_defaults_are_eq_8_with_the_papers_weights():
    from rhddp.swimmer import Swimmer, SwimmerTask, reward_from_offset

    g = torch.Generator().manual_seed(0)
    p = torch.randn(64, 2, generator=g, dtype=torch.float64) * 3
    u = torch.randn(64, 4, generator=g, dtype=torch.float64)
    p2 = (p**2).sum(-1)
    eq8 = -PAPER["cx"] * p2 / torch.sqrt(p2 + 1.0) - PAPER["cu"] * (u**2).sum(-1)
    torch.testing.assert_close(reward_from_offset(p, u), eq8, rtol=1e-14, atol=0)
    task = SwimmerTask(Swimmer(5), coordinates="internal")
    assert (task.cx, task.cu) == (PAPER["cx"], PAPER["cu"])


def test_receding_horizon_default_is_the_papers_two_seconds():
    from rhddp.settings import RecedingSettings

    st = RecedingSettings()
    assert st.horizon == PAPER["N"]
    assert st.horizon * PAPER["dt"] == pytest.approx(2.0)
    assert (st.cx, st.cu) == (PAPER["cx"], PAPER["cu"])


def test_the_pipeline_and_the_env_run_the_papers_task_by_default():
    from hydra import compose, initialize_config_dir

    from experiments.config import validate

    conf = pathlib.Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(version_base="1.3", config_dir=str(conf)):
        cfg = validate(compose("config"))
    assert cfg.swimmer.dt == PAPER["dt"]
    assert (cfg.swimmer.kn, cfg.swimmer.kt) == (PAPER["kn"], PAPER["kt"])
    assert (cfg.reward.cx, cfg.reward.cu) == (PAPER["cx"], PAPER["cu"])
    assert cfg.receding.horizon == PAPER["N"]

    from rhddp.envs import TaskConfig

    tc = TaskConfig()
    assert (tc.cx, tc.cu) == (PAPER["cx"], PAPER["cu"])
    import gymnasium as gym

    import rhddp.envs  # noqa: F401  (registers rhddp/Swimmer-v0)

    env = gym.make("rhddp/Swimmer-v0")
    sw = env.unwrapped.swimmer
    assert (sw.dt, sw.kn, sw.kt) == (PAPER["dt"], PAPER["kn"], PAPER["kt"])
    env.close()
