"""Fixtures and helpers shared by the interaction tests (``test_interact.py``, the app;
``test_interact_session.py``, the session), loaded there through ``pytest_plugins``.

The library is session-scoped so that one run builds it once for both files.
PYTEST_DONT_REWRITE: the test modules import its helpers before pytest loads it as a plugin,
too late to rewrite it, and it holds no asserts.
"""

from __future__ import annotations

import pytest
import torch

from rhddp.controller import Control
from rhddp.interact import InteractionSession
from rhddp.receding import RecedingSettings
from rhddp.swimmer import Swimmer
from rhddp.swimmer.tasks import build_library


class Constant:
    """A controller that always returns ``value`` (NaN for a diverging one); counts resets."""

    def __init__(self, m: int, value: float = 0.0) -> None:
        self.m, self.value, self.resets, self.calls = m, value, 0, 0

    def __call__(self, z: torch.Tensor) -> Control:
        self.calls += 1
        return Control(u=torch.full((z.shape[0], self.m), self.value, dtype=z.dtype),
                       index=torch.full((z.shape[0],), -1, dtype=torch.long))

    def reset(self) -> None:
        self.resets += 1


@pytest.fixture(scope="session")
def swimmer() -> Swimmer:
    return Swimmer(3)


@pytest.fixture(scope="session")
def library(swimmer):
    """A one-trajectory 3-link library (straight start, target 5 m ahead): ~10 s to build."""
    torch.set_num_threads(1)
    lib, _ = build_library(swimmer, 1, RecedingSettings(horizon=40, steps=120,
                                                        warm_iterations=1), seed=0)
    return lib


def session_with(swimmer, controllers, **kw) -> InteractionSession:
    return InteractionSession(swimmer, controllers, **kw)


def ahead(session, dx: float, dy: float) -> tuple[float, float]:
    """A world point offset ``(dx, dy)`` from the nose (the nose points along −x)."""
    n = session.swimmer.nose(session.x)
    return float(n[0]) + dx, float(n[1]) + dy
